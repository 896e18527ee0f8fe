//! PDO communication and mapping parameters (CiA 301 §7.5.2.35-38): the
//! state a drive keeps for its RPDO and its TPDO, the checks CiA 301 puts
//! on their writes, and the packing of mapped objects into a PDO's bytes
//! and back.
//!
//! A mapping entry is `index << 16 | sub-index << 8 | length in bits`
//! ([`map_entry`]). The mapped objects are laid one after the other from
//! bit 0 of byte 0, each with its low `length` bits, least significant bit
//! first (CiA 301 §7.4.8: the PDO data are little-endian, bit by bit). An
//! entry may take fewer bits than its object's type has (the 20-bit
//! position of a `UNSIGNED32`, the 4-bit status of a `UNSIGNED8`): the
//! value is the low bits, sign-extended from the mapped length for a
//! signed type when it is received. Index `0x0002..=0x0007`, sub-index 0,
//! is a dummy entry (the data type objects `INTEGER8`..`UNSIGNED32`, CiA 301
//! §7.4.3): received bits skipped, zeros sent.
//!
//! At most [`MAX_ENTRIES`] entries and 64 bits; no allocation.
//!
//! The abort codes of a refused write, as CANopenNode's `CO_PDO.c` applies
//! CiA 301's re-mapping procedure:
//!
//! | write | refused when | abort |
//! |---|---|---|
//! | mapping sub-index 0 or an entry | the PDO is valid (COB-ID bit 31 clear) | `0x06010000` |
//! | a mapping entry | sub-index 0 is not 0 | `0x06010000` |
//! | a mapping entry | no such object / sub-index | `0x06020000` / `0x06090011` |
//! | a mapping entry | not mappable (flag, direction: an RPDO maps writable objects), length 0 or above the type's | `0x06040041` |
//! | mapping sub-index 0 | more than 8 entries, or more than 64 bits | `0x06040042` |
//! | mapping sub-index 0 | one of its entries empty | `0x06040041` |
//! | COB-ID | a 29-bit id (bit 29), bits 11..28 set, a restricted identifier while valid, another identifier while valid | `0x06090030` |

use crate::od::{self, DataType, OdError};
use crate::sdo::abort;

/// The most entries a mapping has (sub-indices 1..=8).
pub const MAX_ENTRIES: usize = 8;
/// The most bits a PDO carries (8 bytes).
pub const MAX_BITS: u32 = 64;

/// COB-ID bit 31: the PDO is not valid (not sent, not received).
pub const COB_ID_INVALID: u32 = 1 << 31;
/// COB-ID bit 30 of a TPDO: no RTR allowed.
pub const COB_ID_NO_RTR: u32 = 1 << 30;
/// COB-ID bit 29: a 29-bit identifier (not supported).
pub const COB_ID_EXTENDED: u32 = 1 << 29;

pub use crate::od_types::map_entry;

/// The object and length of a mapping entry.
pub const fn split_entry(entry: u32) -> (u16, u8, u8) {
    ((entry >> 16) as u16, (entry >> 8) as u8, entry as u8)
}

/// The data type of a dummy entry `index:sub` (`0x0002..=0x0007`, sub 0).
pub const fn dummy_type(index: u16, sub: u8) -> Option<DataType> {
    if sub != 0 {
        return None;
    }
    match index {
        0x0002 => Some(DataType::I8),
        0x0003 => Some(DataType::I16),
        0x0004 => Some(DataType::I32),
        0x0005 => Some(DataType::U8),
        0x0006 => Some(DataType::U16),
        0x0007 => Some(DataType::U32),
        _ => None,
    }
}

/// Which way a PDO goes, seen from the drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Received (RPDO): maps writable objects.
    Receive,
    /// Transmitted (TPDO): maps readable objects.
    Transmit,
}

/// An identifier CiA 301 §7.3.5 keeps from PDOs (NMT, SYNC/EMCY range of
/// the predefined set below `0x080`, TIME range, SDO, heartbeat, LSS).
pub const fn restricted_id(id: u16) -> bool {
    matches!(id, 0x000..=0x07F | 0x101..=0x180 | 0x581..=0x5FF | 0x601..=0x67F | 0x6E0..=0x6FF | 0x701..=0x7FF)
}

/// Whether the COB-ID `new` may replace `current` (CiA 301 §7.5.2.35):
/// 11-bit ids only; a valid one must not be restricted, and the identifier
/// of a valid PDO changes only through "not valid".
pub const fn check_cob_id(current: u32, new: u32) -> Result<(), u32> {
    if new & COB_ID_EXTENDED != 0 || new & 0x1FFF_F800 != 0 {
        return Err(abort::VALUE_RANGE);
    }
    if new & COB_ID_INVALID == 0 {
        let id = (new & 0x7FF) as u16;
        if restricted_id(id) {
            return Err(abort::VALUE_RANGE);
        }
        if current & COB_ID_INVALID == 0 && (current & 0x7FF) != (new & 0x7FF) {
            return Err(abort::VALUE_RANGE);
        }
    }
    Ok(())
}

/// The data type of the object a (non-empty) entry maps, checked: exists,
/// mappable, in `dir`'s direction, `1..=` its type's bits long.
pub fn check_entry(entry: u32, dir: Direction) -> Result<DataType, u32> {
    let (index, sub, bits) = split_entry(entry);
    let data_type = match dummy_type(index, sub) {
        Some(t) => t,
        None => {
            let e = od::find(index, sub).map_err(OdError::abort_code)?;
            let ok = match dir {
                Direction::Receive => e.access.writable(),
                Direction::Transmit => e.access.readable(),
            };
            if !e.pdo_mappable || !ok {
                return Err(abort::NO_MAP);
            }
            e.data_type
        }
    };
    match data_type.size() {
        Some(size) if bits >= 1 && bits as usize <= 8 * size => Ok(data_type),
        _ => Err(abort::NO_MAP),
    }
}

/// One PDO: its communication parameter (COB-ID, transmission type) and
/// its mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pdo {
    /// Which way it goes.
    pub dir: Direction,
    /// COB-ID (`0x1400:01` / `0x1800:01`), bit 31 "not valid".
    pub cob_id: u32,
    /// Transmission type (`0x1400:02` / `0x1800:02`).
    pub transmission: u8,
    count: u8,
    entries: [u32; MAX_ENTRIES],
}

/// Why a received PDO was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnpackError {
    /// Fewer bytes than the mapping needs (`needed`).
    TooShort {
        /// The bytes the mapping needs.
        needed: u8,
    },
}

impl Pdo {
    /// The power-on PDO of node `node` from the table: communication
    /// object `comm` (`0x1400`, `0x1800`), mapping object `map` (`0x1600`,
    /// `0x1A00`).
    pub fn from_table(dir: Direction, comm: u16, map: u16, node: crate::NodeId) -> Self {
        let value = |index: u16, sub: u8| {
            od::find(index, sub)
                .ok()
                .and_then(|e| e.default_for(node))
                .unwrap_or(0)
        };
        let mut entries = [0u32; MAX_ENTRIES];
        for (i, e) in entries.iter_mut().enumerate() {
            *e = value(map, i as u8 + 1) as u32;
        }
        Pdo {
            dir,
            cob_id: value(comm, 1) as u32,
            transmission: value(comm, 2) as u8,
            count: value(map, 0) as u8,
            entries,
        }
    }

    /// A PDO with these parameters and the first [`MAX_ENTRIES`] of
    /// `entries` as its mapping (not checked: see [`check_entry`]).
    pub fn new(dir: Direction, cob_id: u32, transmission: u8, entries: &[u32]) -> Self {
        let mut e = [0u32; MAX_ENTRIES];
        let n = entries.len().min(MAX_ENTRIES);
        e[..n].copy_from_slice(&entries[..n]);
        Pdo {
            dir,
            cob_id,
            transmission,
            count: n as u8,
            entries: e,
        }
    }

    /// The PDO is valid (COB-ID bit 31 clear) and maps something.
    pub fn active(&self) -> bool {
        self.cob_id & COB_ID_INVALID == 0 && self.count > 0
    }

    /// The 11-bit identifier.
    pub fn id(&self) -> u16 {
        (self.cob_id & 0x7FF) as u16
    }

    /// The number of mapped objects (sub-index 0).
    pub fn count(&self) -> u8 {
        self.count
    }

    /// Mapping entry `sub` (1..=8); 0 beyond.
    pub fn entry(&self, sub: u8) -> u32 {
        match sub {
            1..=8 => self.entries[sub as usize - 1],
            _ => 0,
        }
    }

    /// The entries in use.
    pub fn mapped(&self) -> &[u32] {
        &self.entries[..(self.count as usize).min(MAX_ENTRIES)]
    }

    /// The bits the mapping carries.
    pub fn bits(&self) -> u32 {
        self.mapped().iter().map(|&e| u32::from(e as u8)).sum()
    }

    /// The bytes the mapping carries (bits rounded up).
    pub fn len(&self) -> u8 {
        self.bits().div_ceil(8) as u8
    }

    /// No object is mapped.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Writes COB-ID `v` ([`check_cob_id`]).
    pub fn set_cob_id(&mut self, v: u32) -> Result<(), u32> {
        check_cob_id(self.cob_id, v)?;
        self.cob_id = v;
        Ok(())
    }

    /// Writes mapping entry `sub` (1..=8): only while the PDO is not valid
    /// and sub-index 0 is 0; 0 empties the entry.
    pub fn set_entry(&mut self, sub: u8, v: u32) -> Result<(), u32> {
        if self.cob_id & COB_ID_INVALID == 0 || self.count != 0 {
            return Err(abort::UNSUPPORTED_ACCESS);
        }
        if !(1..=MAX_ENTRIES as u8).contains(&sub) {
            return Err(abort::NO_SUBINDEX);
        }
        if v != 0 {
            check_entry(v, self.dir)?;
        }
        self.entries[sub as usize - 1] = v;
        Ok(())
    }

    /// Writes sub-index 0: only while the PDO is not valid; the first `n`
    /// entries must be mappable and together at most 64 bits.
    pub fn set_count(&mut self, n: u8) -> Result<(), u32> {
        if self.cob_id & COB_ID_INVALID == 0 {
            return Err(abort::UNSUPPORTED_ACCESS);
        }
        if n as usize > MAX_ENTRIES {
            return Err(abort::MAP_LENGTH);
        }
        let mut bits = 0u32;
        for &e in &self.entries[..n as usize] {
            if e == 0 {
                return Err(abort::NO_MAP);
            }
            check_entry(e, self.dir)?;
            bits += u32::from(e as u8);
        }
        if bits > MAX_BITS {
            return Err(abort::MAP_LENGTH);
        }
        self.count = n;
        Ok(())
    }

    /// The PDO's bytes: each mapped object's value (`value(index, sub)`;
    /// dummies are 0) in its bits. Gives the buffer and the length.
    pub fn pack(&self, mut value: impl FnMut(u16, u8) -> i64) -> ([u8; 8], usize) {
        let mut word = 0u64;
        let mut offset = 0u32;
        for &e in self.mapped() {
            let (index, sub, bits) = split_entry(e);
            let v = if dummy_type(index, sub).is_some() {
                0
            } else {
                value(index, sub) as u64
            };
            let mask = if bits >= 64 {
                u64::MAX
            } else {
                (1u64 << bits) - 1
            };
            if offset < 64 {
                word |= (v & mask) << offset;
            }
            offset += u32::from(bits);
        }
        (word.to_le_bytes(), self.len() as usize)
    }

    /// Reads a received PDO: `store(index, sub, value)` for every mapped
    /// object but the dummies, the value sign-extended from its mapped
    /// length for a signed type. Extra bytes beyond the mapping are
    /// ignored; fewer are an error and nothing is stored.
    pub fn unpack(
        &self,
        data: &[u8],
        mut store: impl FnMut(u16, u8, i64),
    ) -> Result<(), UnpackError> {
        let needed = self.len();
        if data.len() < needed as usize {
            return Err(UnpackError::TooShort { needed });
        }
        let mut b = [0u8; 8];
        let n = data.len().min(8);
        b[..n].copy_from_slice(&data[..n]);
        let word = u64::from_le_bytes(b);
        let mut offset = 0u32;
        for &e in self.mapped() {
            let (index, sub, bits) = split_entry(e);
            let bits32 = u32::from(bits);
            let raw = if bits32 >= 64 {
                word
            } else {
                (word >> offset) & ((1u64 << bits32) - 1)
            };
            offset += bits32;
            if dummy_type(index, sub).is_some() {
                continue;
            }
            let signed = od::find(index, sub).is_ok_and(|e| e.data_type.is_signed());
            let v = if signed && (1..64).contains(&bits32) && (raw >> (bits32 - 1)) & 1 == 1 {
                (raw | !((1u64 << bits32) - 1)) as i64
            } else {
                raw as i64
            };
            store(index, sub, v);
        }
        Ok(())
    }
}
