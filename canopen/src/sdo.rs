//! Expedited SDO (CiA 301 §7.2.4.3): reads and writes of up to 4 bytes.
//!
//! Requests go client (master) to server (drive n) on `0x600 + n`,
//! responses on `0x580 + n`; all 8 bytes are sent. Byte 0 is the command
//! specifier, bytes 1..2 the index (little-endian), byte 3 the sub-index,
//! bytes 4..7 the data or the abort code. Segmented and block transfers are
//! not supported: their frames decode as
//! [`Incomplete::SegmentedSdo`].

use super::cob_id::{SDO_RX_BASE, SDO_TX_BASE};
use super::{data_frame, exact_data, DecodeError, EncodeError, Incomplete, NodeId, Signal};

/// SDO abort codes (CiA 301 table 22) used here.
pub mod abort {
    /// SDO protocol timed out.
    pub const TIMEOUT: u32 = 0x0504_0000;
    /// Client/server command specifier not valid or unknown.
    pub const BAD_COMMAND: u32 = 0x0504_0001;
    /// Attempt to read a write-only object.
    pub const WRITE_ONLY: u32 = 0x0601_0001;
    /// Attempt to write a read-only object.
    pub const READ_ONLY: u32 = 0x0601_0002;
    /// Object does not exist in the object dictionary.
    pub const NO_OBJECT: u32 = 0x0602_0000;
    /// Data type does not match, length of service parameter does not match.
    pub const LENGTH_MISMATCH: u32 = 0x0607_0010;
    /// Sub-index does not exist.
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    /// Value range of parameter exceeded.
    pub const VALUE_RANGE: u32 = 0x0609_0030;
    /// Value of parameter written too high.
    pub const VALUE_TOO_HIGH: u32 = 0x0609_0031;
    /// Value of parameter written too low.
    pub const VALUE_TOO_LOW: u32 = 0x0609_0032;
    /// Data cannot be transferred because of the present device state.
    pub const DEVICE_STATE: u32 = 0x0800_0022;

    /// A short description of an abort code.
    pub fn describe(code: u32) -> &'static str {
        match code {
            TIMEOUT => "SDO protocol timed out",
            BAD_COMMAND => "command specifier not valid",
            WRITE_ONLY => "object is write-only",
            READ_ONLY => "object is read-only",
            NO_OBJECT => "object does not exist",
            LENGTH_MISMATCH => "length does not match",
            NO_SUBINDEX => "sub-index does not exist",
            VALUE_RANGE => "value range exceeded",
            VALUE_TOO_HIGH => "value too high",
            VALUE_TOO_LOW => "value too low",
            DEVICE_STATE => "not allowed in the present device state",
            _ => "other abort code",
        }
    }
}

/// An object dictionary address.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ObjectAddress {
    /// Index.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
}

impl ObjectAddress {
    /// `index:sub`.
    pub const fn new(index: u16, sub: u8) -> Self {
        ObjectAddress { index, sub }
    }
}

/// 1 to 4 data bytes of an expedited transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoData {
    len: u8,
    bytes: [u8; 4],
}

impl SdoData {
    /// A `u8` value.
    pub const fn u8(v: u8) -> Self {
        SdoData {
            len: 1,
            bytes: [v, 0, 0, 0],
        }
    }
    /// A `u16` value.
    pub const fn u16(v: u16) -> Self {
        let b = v.to_le_bytes();
        SdoData {
            len: 2,
            bytes: [b[0], b[1], 0, 0],
        }
    }
    /// A `u32` value.
    pub const fn u32(v: u32) -> Self {
        SdoData {
            len: 4,
            bytes: v.to_le_bytes(),
        }
    }
    /// The first `len` (1..=4) bytes of `bytes`; `None` otherwise.
    pub fn new(bytes: &[u8]) -> Option<Self> {
        if bytes.is_empty() || bytes.len() > 4 {
            return None;
        }
        let mut b = [0; 4];
        b[..bytes.len()].copy_from_slice(bytes);
        Some(SdoData {
            len: bytes.len() as u8,
            bytes: b,
        })
    }
    /// The number of bytes.
    pub fn len(&self) -> usize {
        self.len as usize
    }
    /// Always `false` (an expedited transfer carries at least one byte).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes[..self.len as usize]
    }
    /// The value as an unsigned integer (little-endian, zero-extended).
    pub fn as_u32(&self) -> u32 {
        u32::from_le_bytes(self.bytes)
    }
}

/// A request from the client.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoRequest {
    /// Read an object (initiate upload, `0x40`).
    Upload(ObjectAddress),
    /// Write an object (expedited initiate download, `0x23`..`0x2F`).
    Download(ObjectAddress, SdoData),
    /// Abort a transfer (`0x80`).
    Abort(ObjectAddress, u32),
}

/// A response from the server.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoResponse {
    /// The value read (expedited upload response, `0x43`..`0x4F`).
    Upload(ObjectAddress, SdoData),
    /// The write was accepted (`0x60`).
    Download(ObjectAddress),
    /// The transfer was refused (`0x80`, abort code).
    Abort(ObjectAddress, u32),
}

fn frame8(cs: u8, addr: ObjectAddress, data: [u8; 4]) -> [u8; 8] {
    let i = addr.index.to_le_bytes();
    [cs, i[0], i[1], addr.sub, data[0], data[1], data[2], data[3]]
}

fn split(d: &[u8]) -> (u8, ObjectAddress, [u8; 4]) {
    (
        d[0],
        ObjectAddress::new(u16::from_le_bytes([d[1], d[2]]), d[3]),
        [d[4], d[5], d[6], d[7]],
    )
}

/// Expedited data of a command byte with e = 1: `s` says whether `n` (the
/// number of unused bytes, bits 2..3) is valid.
fn expedited(cs: u8, data: [u8; 4]) -> SdoData {
    let len = if cs & 0x01 != 0 {
        4 - ((cs >> 2) & 0x3)
    } else {
        4
    };
    SdoData {
        len,
        bytes: data_masked(data, len),
    }
}

fn data_masked(mut data: [u8; 4], len: u8) -> [u8; 4] {
    for b in data.iter_mut().skip(len as usize) {
        *b = 0;
    }
    data
}

const fn expedited_cs(base: u8, len: u8) -> u8 {
    base | 0x03 | ((4 - len) << 2)
}

impl SdoRequest {
    /// The frame to drive `node` (`0x600 + n`).
    pub fn encode<F: embedded_can::Frame>(&self, node: NodeId) -> Result<F, EncodeError> {
        let d = match *self {
            SdoRequest::Upload(a) => frame8(0x40, a, [0; 4]),
            SdoRequest::Download(a, data) => frame8(
                expedited_cs(0x20, data.len),
                a,
                data_masked(data.bytes, data.len),
            ),
            SdoRequest::Abort(a, code) => frame8(0x80, a, code.to_le_bytes()),
        };
        data_frame(SDO_RX_BASE + node.get() as u16, &d)
    }

    /// Decodes a request frame.
    pub fn decode<F: embedded_can::Frame>(frame: &F) -> Result<Self, DecodeError> {
        let (cs, a, data) = split(exact_data(frame, 8)?);
        match cs >> 5 {
            1 if cs & 0x02 != 0 => Ok(SdoRequest::Download(a, expedited(cs, data))),
            // Segmented download initiate, download or upload segment.
            0 | 1 | 3 => Err(DecodeError::Incomplete(Incomplete::SegmentedSdo)),
            2 => Ok(SdoRequest::Upload(a)),
            4 => Ok(SdoRequest::Abort(a, u32::from_le_bytes(data))),
            _ => Err(DecodeError::out_of_range(Signal::SdoCommand, cs as i32)),
        }
    }
}

impl SdoResponse {
    /// The frame from drive `node` (`0x580 + n`).
    pub fn encode<F: embedded_can::Frame>(&self, node: NodeId) -> Result<F, EncodeError> {
        let d = match *self {
            SdoResponse::Upload(a, data) => frame8(
                expedited_cs(0x40, data.len),
                a,
                data_masked(data.bytes, data.len),
            ),
            SdoResponse::Download(a) => frame8(0x60, a, [0; 4]),
            SdoResponse::Abort(a, code) => frame8(0x80, a, code.to_le_bytes()),
        };
        data_frame(SDO_TX_BASE + node.get() as u16, &d)
    }

    /// Decodes a response frame.
    pub fn decode<F: embedded_can::Frame>(frame: &F) -> Result<Self, DecodeError> {
        let (cs, a, data) = split(exact_data(frame, 8)?);
        match cs >> 5 {
            2 if cs & 0x02 != 0 => Ok(SdoResponse::Upload(a, expedited(cs, data))),
            // Segmented upload initiate, upload or download segment.
            0..=2 => Err(DecodeError::Incomplete(Incomplete::SegmentedSdo)),
            3 => Ok(SdoResponse::Download(a)),
            4 => Ok(SdoResponse::Abort(a, u32::from_le_bytes(data))),
            _ => Err(DecodeError::out_of_range(Signal::SdoCommand, cs as i32)),
        }
    }

    /// The address this response answers.
    pub fn address(&self) -> ObjectAddress {
        match *self {
            SdoResponse::Upload(a, _) | SdoResponse::Download(a) | SdoResponse::Abort(a, _) => a,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::od::object;
    use crate::CanFrame;
    use embedded_can::Frame;

    fn n(i: u8) -> NodeId {
        NodeId::new(i).unwrap()
    }

    #[test]
    fn command_bytes_match_cia301() {
        let a = object::HEARTBEAT_PERIOD;
        let cases: [(SdoRequest, [u8; 8]); 4] = [
            (
                SdoRequest::Upload(object::VENDOR_ID),
                [0x40, 0x18, 0x10, 1, 0, 0, 0, 0],
            ),
            (
                SdoRequest::Download(a, SdoData::u16(100)),
                [0x2B, 0x17, 0x10, 0, 100, 0, 0, 0],
            ),
            (
                SdoRequest::Download(a, SdoData::u32(0x11223344)),
                [0x23, 0x17, 0x10, 0, 0x44, 0x33, 0x22, 0x11],
            ),
            (
                SdoRequest::Download(a, SdoData::u8(7)),
                [0x2F, 0x17, 0x10, 0, 7, 0, 0, 0],
            ),
        ];
        for (req, bytes) in cases {
            let f: CanFrame = req.encode(n(2)).unwrap();
            assert_eq!(f.raw_id(), 0x602);
            assert_eq!(f.data(), &bytes);
            assert_eq!(SdoRequest::decode(&f), Ok(req));
        }
        let r = SdoResponse::Upload(object::VENDOR_ID, SdoData::u32(0xCAFE));
        let f: CanFrame = r.encode(n(2)).unwrap();
        assert_eq!(f.raw_id(), 0x582);
        assert_eq!(f.data(), &[0x43, 0x18, 0x10, 1, 0xFE, 0xCA, 0, 0]);
        assert_eq!(SdoResponse::decode(&f), Ok(r));
        let r = SdoResponse::Abort(a, abort::READ_ONLY);
        let f: CanFrame = r.encode(n(2)).unwrap();
        assert_eq!(f.data(), &[0x80, 0x17, 0x10, 0, 2, 0, 1, 6]);
        assert_eq!(SdoResponse::decode(&f), Ok(r));
    }

    #[test]
    fn segmented_is_incomplete_and_garbage_is_malformed() {
        // Segmented upload response initiate (0x41, size indicated).
        let f = CanFrame::standard(0x581, &[0x41, 0, 0x10, 0, 20, 0, 0, 0]).unwrap();
        assert_eq!(
            SdoResponse::decode(&f),
            Err(DecodeError::Incomplete(Incomplete::SegmentedSdo))
        );
        let f = CanFrame::standard(0x581, &[0xE0, 0, 0, 0, 0, 0, 0, 0]).unwrap();
        assert!(SdoResponse::decode(&f).unwrap_err().is_malformed());
        let f = CanFrame::standard(0x601, &[0x40, 0, 0x10, 0]).unwrap();
        assert!(SdoRequest::decode(&f).unwrap_err().is_malformed());
    }

    #[test]
    fn unspecified_size_means_four_bytes() {
        let f = CanFrame::standard(0x601, &[0x22, 0x17, 0x10, 0, 1, 2, 3, 4]).unwrap();
        match SdoRequest::decode(&f) {
            Ok(SdoRequest::Download(_, d)) => assert_eq!(d.bytes(), &[1, 2, 3, 4]),
            other => panic!("{other:?}"),
        }
    }
}
