//! The vocabulary of the object dictionary ([`crate::od`], which
//! re-exports all of it): data types, access, defaults, ranges, scales,
//! entries and objects, the refusals and their abort codes, and the PDO
//! mapping entry format. No allocation, no floating point.

use crate::sdo::{abort, ObjectAddress, SdoData};
use crate::NodeId;
use core::fmt;

/// A PDO mapping entry (CiA 301 §7.5.2.36): the object `index:sub`, `bits`
/// long, as `index << 16 | sub << 8 | bits`.
pub const fn map_entry(index: u16, sub: u8, bits: u8) -> u32 {
    ((index as u32) << 16) | ((sub as u32) << 8) | bits as u32
}

/// The data type of an entry (CiA 301 §7.1.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataType {
    /// `INTEGER8`.
    I8,
    /// `INTEGER16`.
    I16,
    /// `INTEGER32`.
    I32,
    /// `UNSIGNED8`.
    U8,
    /// `UNSIGNED16`.
    U16,
    /// `UNSIGNED32`.
    U32,
    /// `VISIBLE_STRING`: ASCII, as many bytes as it has (segmented SDO).
    VisibleString,
}

impl DataType {
    /// The size in bytes of a value; `None` for a string (its length is
    /// its value's).
    pub const fn size(self) -> Option<usize> {
        match self {
            DataType::I8 | DataType::U8 => Some(1),
            DataType::I16 | DataType::U16 => Some(2),
            DataType::I32 | DataType::U32 => Some(4),
            DataType::VisibleString => None,
        }
    }

    /// The CiA 301 data type index (the `DataType=` of an EDS, CiA 306).
    pub const fn code(self) -> u16 {
        match self {
            DataType::I8 => 0x0002,
            DataType::I16 => 0x0003,
            DataType::I32 => 0x0004,
            DataType::U8 => 0x0005,
            DataType::U16 => 0x0006,
            DataType::U32 => 0x0007,
            DataType::VisibleString => 0x0009,
        }
    }

    /// `true` for the signed integer types.
    pub const fn is_signed(self) -> bool {
        matches!(self, DataType::I8 | DataType::I16 | DataType::I32)
    }

    /// The least and greatest value of an integer type; `None` for a string.
    pub const fn bounds(self) -> Option<(i64, i64)> {
        match self {
            DataType::I8 => Some((i8::MIN as i64, i8::MAX as i64)),
            DataType::I16 => Some((i16::MIN as i64, i16::MAX as i64)),
            DataType::I32 => Some((i32::MIN as i64, i32::MAX as i64)),
            DataType::U8 => Some((0, u8::MAX as i64)),
            DataType::U16 => Some((0, u16::MAX as i64)),
            DataType::U32 => Some((0, u32::MAX as i64)),
            DataType::VisibleString => None,
        }
    }

    /// The short name the docs use (`u8`, `i16`, ..., `string`).
    pub const fn name(self) -> &'static str {
        match self {
            DataType::I8 => "i8",
            DataType::I16 => "i16",
            DataType::I32 => "i32",
            DataType::U8 => "u8",
            DataType::U16 => "u16",
            DataType::U32 => "u32",
            DataType::VisibleString => "string",
        }
    }
}

/// Who may read and write an entry (CiA 301 §7.4.5; CiA 306 `AccessType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Access {
    /// Read-only: the device's state (it may change, an SDO cannot).
    Ro,
    /// Write-only.
    Wo,
    /// Read and write.
    Rw,
    /// Read-only and constant: the value is the table's default.
    Const,
}

impl Access {
    /// An SDO upload is allowed.
    pub const fn readable(self) -> bool {
        !matches!(self, Access::Wo)
    }

    /// An SDO download is allowed.
    pub const fn writable(self) -> bool {
        matches!(self, Access::Wo | Access::Rw)
    }

    /// The CiA 306 spelling (`ro`, `wo`, `rw`, `const`), which the docs use.
    pub const fn name(self) -> &'static str {
        match self {
            Access::Ro => "ro",
            Access::Wo => "wo",
            Access::Rw => "rw",
            Access::Const => "const",
        }
    }
}

/// The default (power-on) value of an entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OdDefault {
    /// An integer.
    Value(i64),
    /// The node id plus this (CiA 306 `$NODEID+n`).
    NodeIdPlus(i64),
    /// A string (for [`DataType::VisibleString`]).
    Str(&'static str),
    /// `own` on the node whose id is `node`, `other` on every other node:
    /// the RPDO mapping of the broadcast setpoints, where drive `n` maps
    /// its own field (sub-index `n`) and dummies elsewhere. CiA 306 has no
    /// expression for it; the EDS gives `other` and says so in a comment
    /// (module `eds`).
    NodeSelect {
        /// The node that has `own`.
        node: u8,
        /// Its value.
        own: i64,
        /// Every other node's value.
        other: i64,
    },
}

impl OdDefault {
    /// The integer default of node `node`; `None` for a string.
    pub const fn for_node(self, node: NodeId) -> Option<i64> {
        match self {
            OdDefault::Value(v) => Some(v),
            OdDefault::NodeIdPlus(v) => Some(v + node.get() as i64),
            OdDefault::Str(_) => None,
            OdDefault::NodeSelect {
                node: n,
                own,
                other,
            } => Some(if n == node.get() { own } else { other }),
        }
    }
}

/// The allowed values of an integer entry, both ends included.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Range {
    /// The least value.
    pub min: i64,
    /// The greatest value.
    pub max: i64,
}

/// The physical meaning of an integer entry: one unit of the value is
/// `num / den` of `unit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Scale {
    /// Numerator.
    pub num: u32,
    /// Denominator (not 0).
    pub den: u32,
    /// The unit symbol (`ms`, `N`, ...).
    pub unit: &'static str,
}

impl Scale {
    /// One unit of the value is one `unit`.
    pub const fn unit(unit: &'static str) -> Self {
        Scale {
            num: 1,
            den: 1,
            unit,
        }
    }
}

/// One entry (index, sub-index) of the dictionary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct OdEntry {
    /// The object's index.
    pub index: u16,
    /// The sub-index.
    pub sub: u8,
    /// The name (CiA 301's where the object is a CiA 301 one).
    pub name: &'static str,
    /// The data type.
    pub data_type: DataType,
    /// Read and write access.
    pub access: Access,
    /// The power-on value.
    pub default: OdDefault,
    /// The allowed values where they are fewer than the type's; `None`: any
    /// value of the type.
    pub range: Option<Range>,
    /// The entry may be mapped into a PDO.
    pub pdo_mappable: bool,
    /// Unit and scale, where the value is a physical quantity.
    pub scale: Option<Scale>,
}

/// The sub-index 0 of an array or record at `index`: the highest
/// sub-index supported, `n` (a `const` `u8`).
pub const fn count(index: u16, n: u8) -> OdEntry {
    OdEntry {
        index,
        sub: 0,
        name: "Highest sub-index supported",
        data_type: DataType::U8,
        access: Access::Const,
        default: OdDefault::Value(n as i64),
        range: None,
        pdo_mappable: false,
        scale: None,
    }
}

impl OdEntry {
    /// `index:sub`.
    pub const fn address(&self) -> ObjectAddress {
        ObjectAddress::new(self.index, self.sub)
    }

    /// The default of node `node` as an integer; `None` for a string.
    pub const fn default_for(&self, node: NodeId) -> Option<i64> {
        self.default.for_node(node)
    }

    /// The integer default, for `const` items (where a wrong table is a
    /// compile error).
    ///
    /// # Panics
    ///
    /// When the default is not an [`OdDefault::Value`].
    pub const fn const_default(&self) -> i64 {
        match self.default {
            OdDefault::Value(v) => v,
            _ => panic!("the default is not a plain integer"),
        }
    }

    /// The least and greatest value allowed: the range, or the type's
    /// bounds; `None` for a string.
    pub const fn limits(&self) -> Option<(i64, i64)> {
        match (self.range, self.data_type.bounds()) {
            (Some(r), Some(_)) => Some((r.min, r.max)),
            (None, b) => b,
            (Some(_), None) => None,
        }
    }

    /// Whether an SDO upload may read the entry.
    pub const fn check_read(&self) -> Result<(), OdError> {
        if self.access.readable() {
            Ok(())
        } else {
            Err(OdError::WriteOnly)
        }
    }

    /// Whether `value` is allowed: [`OdError::ValueTooLow`] or
    /// [`OdError::ValueTooHigh`] outside [`OdEntry::limits`].
    pub const fn check_value(&self, value: i64) -> Result<(), OdError> {
        match self.limits() {
            Some((min, _)) if value < min => Err(OdError::ValueTooLow),
            Some((_, max)) if value > max => Err(OdError::ValueTooHigh),
            Some(_) => Ok(()),
            None => Err(OdError::LengthMismatch),
        }
    }

    /// The value an SDO download of `data` writes, checked in the order of
    /// the drive's SDO server: access ([`OdError::ReadOnly`]), length
    /// ([`OdError::LengthMismatch`]), range ([`OdEntry::check_value`]).
    pub fn decode_write(&self, data: &[u8]) -> Result<i64, OdError> {
        if !self.access.writable() {
            return Err(OdError::ReadOnly);
        }
        let Some(size) = self.data_type.size() else {
            return Err(OdError::LengthMismatch);
        };
        if data.len() != size {
            return Err(OdError::LengthMismatch);
        }
        let mut b = [0u8; 4];
        b[..size].copy_from_slice(data);
        let raw = u32::from_le_bytes(b);
        let value = if self.data_type.is_signed() {
            // Sign-extend from the top bit of the value's size.
            let shift = 32 - 8 * size as u32;
            (((raw << shift) as i32) >> shift) as i64
        } else {
            raw as i64
        };
        self.check_value(value)?;
        Ok(value)
    }

    /// The SDO data of `value` (the low bytes of its two's complement, as
    /// many as the type has); `None` for a string (segmented, not
    /// supported).
    pub fn encode(&self, value: i64) -> Option<SdoData> {
        let size = self.data_type.size()?;
        SdoData::new(&(value as u32).to_le_bytes()[..size])
    }

    /// `value` brought within [`OdEntry::limits`] (unchanged for a string
    /// entry, which has none).
    pub const fn saturate(&self, value: i64) -> i64 {
        match self.limits() {
            Some((min, _)) if value < min => min,
            Some((_, max)) if value > max => max,
            _ => value,
        }
    }
}

/// What kind of object an index is (CiA 301 §7.4.3; CiA 306 `ObjectType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjectKind {
    /// A simple variable: sub-index 0 only.
    Var,
    /// Sub-indices 1.. of one type, sub-index 0 their count.
    Array,
    /// Sub-indices 1.. of any types, sub-index 0 their count.
    Record,
}

impl ObjectKind {
    /// The CiA 301 object code (`0x7` VAR, `0x8` ARRAY, `0x9` RECORD).
    pub const fn code(self) -> u8 {
        match self {
            ObjectKind::Var => 0x7,
            ObjectKind::Array => 0x8,
            ObjectKind::Record => 0x9,
        }
    }
}

/// One object (index) of the dictionary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct OdObject {
    /// The index.
    pub index: u16,
    /// The object's name (for a variable the same as its entry's).
    pub name: &'static str,
    /// Variable, array or record.
    pub kind: ObjectKind,
    /// The entries, sorted by sub-index.
    pub subs: &'static [OdEntry],
}

impl OdObject {
    /// A simple variable: the one entry `entry` (sub-index 0).
    pub const fn var(entry: &'static OdEntry) -> Self {
        OdObject {
            index: entry.index,
            name: entry.name,
            kind: ObjectKind::Var,
            subs: core::slice::from_ref(entry),
        }
    }

    /// The entry at sub-index `sub`.
    pub fn sub(&self, sub: u8) -> Result<&'static OdEntry, OdError> {
        let subs: &'static [OdEntry] = self.subs;
        subs.binary_search_by_key(&sub, |e| e.sub)
            .map(|i| &subs[i])
            .map_err(|_| OdError::NoSubIndex)
    }
}

/// Why the dictionary refuses an access. [`OdError::abort_code`] is the SDO
/// abort code the drive answers with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OdError {
    /// No object at this index.
    NoObject,
    /// The object has no such sub-index.
    NoSubIndex,
    /// A write to a `ro` or `const` entry.
    ReadOnly,
    /// A read of a `wo` entry.
    WriteOnly,
    /// The data's length is not the type's.
    LengthMismatch,
    /// A value above the entry's range.
    ValueTooHigh,
    /// A value below the entry's range.
    ValueTooLow,
    /// A value within the range that the entry still refuses (a field of a
    /// packed value).
    ValueRange,
}

impl OdError {
    /// The SDO abort code the drives answer with (CiA 301 §7.2.4.3.17).
    ///
    /// A value out of range is the general "value range of parameter
    /// exceeded" `0x06090030` whichever end it passed, as the drives have
    /// always answered (docs/can.md); [`OdError::detailed_abort_code`] has
    /// the specific codes.
    pub const fn abort_code(self) -> u32 {
        match self {
            OdError::NoObject => abort::NO_OBJECT,
            OdError::NoSubIndex => abort::NO_SUBINDEX,
            OdError::ReadOnly => abort::READ_ONLY,
            OdError::WriteOnly => abort::WRITE_ONLY,
            OdError::LengthMismatch => abort::LENGTH_MISMATCH,
            OdError::ValueTooHigh | OdError::ValueTooLow | OdError::ValueRange => {
                abort::VALUE_RANGE
            }
        }
    }

    /// The most specific CiA 301 abort code: as [`OdError::abort_code`] but
    /// "value too high" `0x06090031` and "value too low" `0x06090032`.
    pub const fn detailed_abort_code(self) -> u32 {
        match self {
            OdError::ValueTooHigh => abort::VALUE_TOO_HIGH,
            OdError::ValueTooLow => abort::VALUE_TOO_LOW,
            e => e.abort_code(),
        }
    }
}

impl fmt::Display for OdError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(abort::describe(self.detailed_abort_code()))
    }
}

#[cfg(feature = "std")]
impl std::error::Error for OdError {}
