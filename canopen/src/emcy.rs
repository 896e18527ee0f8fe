//! EMCY (`0x080 + n`, 8 bytes): error code (`u16`), error register (`u8`,
//! object `0x1001`), 5 bytes of manufacturer detail (CiA 301 §7.2.7).

use super::cob_id::EMCY_BASE;
use super::{data_frame, exact_data, DecodeError, EncodeError, NodeId};

/// The error codes the drives of this layout send (CiA 301 table 21 and the
/// device-specific range `0xFF00`).
pub mod code {
    /// Error reset or no error.
    pub const NO_ERROR: u16 = 0x0000;
    /// Generic error.
    pub const GENERIC: u16 = 0x1000;
    /// Device hardware (a sensor fault).
    pub const HARDWARE: u16 = 0x5000;
    /// CAN overrun (frames lost).
    pub const CAN_OVERRUN: u16 = 0x8110;
    /// Life guard or heartbeat error (the master's heartbeat was lost).
    pub const HEARTBEAT: u16 = 0x8130;
    /// Recovered from bus-off.
    pub const BUS_OFF_RECOVERED: u16 = 0x8140;
    /// PDO not processed due to a length error.
    pub const PDO_LENGTH: u16 = 0x8210;
    /// Device specific: a setpoint beyond the force limit was saturated.
    pub const FORCE_LIMIT: u16 = 0xFF01;
}

/// Error register bits (object `0x1001`).
pub mod register {
    /// Generic error (set whenever any error is present).
    pub const GENERIC: u8 = 0x01;
    /// Communication error.
    pub const COMMUNICATION: u8 = 0x10;
    /// Manufacturer-specific.
    pub const MANUFACTURER: u8 = 0x80;
}

/// An emergency message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Emcy {
    /// The producing node.
    pub node: NodeId,
    /// The error code (see [`code`]).
    pub code: u16,
    /// The error register (see [`register`]).
    pub register: u8,
    /// Manufacturer-specific detail.
    pub detail: [u8; 5],
}

impl Emcy {
    /// The frame.
    pub fn encode<F: embedded_can::Frame>(&self) -> Result<F, EncodeError> {
        let c = self.code.to_le_bytes();
        let d = self.detail;
        data_frame(
            EMCY_BASE + self.node.get() as u16,
            &[c[0], c[1], self.register, d[0], d[1], d[2], d[3], d[4]],
        )
    }

    /// Decodes an EMCY of `node`.
    pub fn decode<F: embedded_can::Frame>(node: NodeId, frame: &F) -> Result<Self, DecodeError> {
        let d = exact_data(frame, 8)?;
        Ok(Emcy {
            node,
            code: u16::from_le_bytes([d[0], d[1]]),
            register: d[2],
            detail: [d[3], d[4], d[5], d[6], d[7]],
        })
    }

    /// A short description of the error code.
    pub fn describe(&self) -> &'static str {
        match self.code {
            code::NO_ERROR => "error reset",
            code::HEARTBEAT => "heartbeat lost",
            code::CAN_OVERRUN => "CAN overrun",
            code::BUS_OFF_RECOVERED => "recovered from bus-off",
            code::PDO_LENGTH => "PDO length error",
            code::HARDWARE => "hardware fault",
            code::FORCE_LIMIT => "force limit",
            c if c & 0xF000 == 0x1000 => "generic error",
            _ => "other error",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CanFrame;
    use embedded_can::Frame;

    #[test]
    fn little_endian_layout() {
        let e = Emcy {
            node: NodeId::new(4).unwrap(),
            code: code::HEARTBEAT,
            register: register::GENERIC | register::COMMUNICATION,
            detail: [1, 2, 3, 4, 5],
        };
        let f: CanFrame = e.encode().unwrap();
        assert_eq!(f.raw_id(), 0x84);
        assert_eq!(f.data(), &[0x30, 0x81, 0x11, 1, 2, 3, 4, 5]);
        assert_eq!(Emcy::decode(e.node, &f), Ok(e));
    }
}
