//! Node ids and COB-IDs of the predefined connection set (CiA 301 §7.3.5),
//! with the one change of this layout: the broadcast setpoint RPDO on
//! [`RPDO_SETPOINTS`].

use super::{DecodeError, Malformed};

/// A CANopen node id, 1..=127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u8);

impl NodeId {
    /// `None` unless `1 <= id <= 127`.
    pub const fn new(id: u8) -> Option<Self> {
        if id >= 1 && id <= 127 {
            Some(NodeId(id))
        } else {
            None
        }
    }

    /// The raw id.
    pub const fn get(self) -> u8 {
        self.0
    }
}

/// The master's node id (its heartbeat is `0x700 + 0x7F = 0x77F`).
pub const MASTER_NODE_ID: NodeId = NodeId(0x7F);

/// Number of drives on the bus (node ids 1..=4).
pub const DRIVES: usize = 4;

/// NMT command frame.
pub const NMT: u16 = 0x000;
/// SYNC frame.
pub const SYNC: u16 = 0x080;
/// EMCY base (`+ node`).
pub const EMCY_BASE: u16 = 0x080;
/// TPDO1 base (`+ node`): drive feedback.
pub const TPDO1_BASE: u16 = 0x180;
/// The broadcast setpoint RPDO (RPDO1 function code, node 0).
pub const RPDO_SETPOINTS: u16 = 0x200;
/// SDO server-to-client base (`+ node`): responses.
pub const SDO_TX_BASE: u16 = 0x580;
/// SDO client-to-server base (`+ node`): requests.
pub const SDO_RX_BASE: u16 = 0x600;
/// Heartbeat base (`+ node`).
pub const HEARTBEAT_BASE: u16 = 0x700;

/// What an 11-bit identifier means in this layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CobId {
    /// `0x000`.
    Nmt,
    /// `0x080`.
    Sync,
    /// `0x080 + n`.
    Emcy(NodeId),
    /// `0x180 + n`.
    Feedback(NodeId),
    /// `0x200`.
    Setpoints,
    /// `0x580 + n`.
    SdoResponse(NodeId),
    /// `0x600 + n`.
    SdoRequest(NodeId),
    /// `0x700 + n`.
    Heartbeat(NodeId),
}

impl CobId {
    /// Classifies an identifier; ids the layout does not use are
    /// [`Malformed::UnknownId`].
    pub fn classify(id: u16) -> Result<Self, DecodeError> {
        let unknown = DecodeError::Malformed(Malformed::UnknownId { id });
        let node = |base: u16| NodeId::new((id - base) as u8).ok_or(unknown);
        Ok(match id {
            NMT => CobId::Nmt,
            SYNC => CobId::Sync,
            0x081..=0x0FF => CobId::Emcy(node(EMCY_BASE)?),
            0x181..=0x1FF => CobId::Feedback(node(TPDO1_BASE)?),
            RPDO_SETPOINTS => CobId::Setpoints,
            0x581..=0x5FF => CobId::SdoResponse(node(SDO_TX_BASE)?),
            0x601..=0x67F => CobId::SdoRequest(node(SDO_RX_BASE)?),
            0x701..=0x77F => CobId::Heartbeat(node(HEARTBEAT_BASE)?),
            _ => return Err(unknown),
        })
    }

    /// The raw identifier.
    pub const fn raw(self) -> u16 {
        match self {
            CobId::Nmt => NMT,
            CobId::Sync => SYNC,
            CobId::Emcy(n) => EMCY_BASE + n.0 as u16,
            CobId::Feedback(n) => TPDO1_BASE + n.0 as u16,
            CobId::Setpoints => RPDO_SETPOINTS,
            CobId::SdoResponse(n) => SDO_TX_BASE + n.0 as u16,
            CobId::SdoRequest(n) => SDO_RX_BASE + n.0 as u16,
            CobId::Heartbeat(n) => HEARTBEAT_BASE + n.0 as u16,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classify_inverts_raw_for_every_id() {
        for id in 0..=0x7FFu16 {
            if let Ok(c) = CobId::classify(id) {
                assert_eq!(c.raw(), id);
            }
        }
        assert!(CobId::classify(0x180).is_err());
        assert!(CobId::classify(0x700).is_err());
        assert!(CobId::classify(0x201).is_err());
        assert_eq!(CobId::classify(0x77F), Ok(CobId::Heartbeat(MASTER_NODE_ID)));
    }
}
