//! The drive's electronic data sheet (EDS, CiA 306 v1.3), written from the
//! object dictionary table ([`od::OBJECTS`]) into any [`core::fmt::Write`].
//!
//! Sections: `[FileInfo]`, `[DeviceInfo]` (1 Mbit/s only, bit-wise mapping
//! granularity, one RPDO and one TPDO, simple boot-up slave), `[DummyUsage]`
//! (the data types `0x0002..=0x0007` that [`crate::pdo_map`] takes as dummy
//! entries), `[Comments]`, the three object lists (mandatory `0x1000`,
//! `0x1001`, `0x1018`; optional: the rest of `0x1000..=0x1FFF` and
//! `0x6000..`; manufacturer: `0x2000..=0x5FFF`) and one section per object
//! and per sub-index. A default that depends on the node id is written
//! `$NODEID+0x...` (CiA 306 §4.6.3.2, as [`OdDefault::NodeIdPlus`]); an
//! [`OdDefault::NodeSelect`] default, which CiA 306 cannot express, is
//! written as the value of the other nodes and explained under
//! `[Comments]`. Access `rww` marks an entry an RPDO writes (writable and
//! PDO-mappable), as CiA 306 has it.
//!
//! `host eds` prints it; `can/shoulder-drive.eds` is a checked-in copy
//! (`tests/tests/eds.rs`). Integers only, no allocation.

use crate::od::{self, Access, DataType, ObjectKind, OdDefault, OdEntry, OdObject};
use core::fmt::{self, Write};

/// The file name the EDS is written under.
pub const FILE_NAME: &str = "shoulder-drive.eds";

/// The date written as creation and modification date (CiA 306:
/// `mm-dd-yyyy`): the day the PDO objects were added; change it with the
/// dictionary.
pub const DATE: &str = "12-17-2026";

/// Where an object is listed (CiA 306 §4.5.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectList {
    /// `[MandatoryObjects]`: `0x1000`, `0x1001`, `0x1018`.
    Mandatory,
    /// `[OptionalObjects]`: the rest of `0x1000..=0x1FFF` and `0x6000..`.
    Optional,
    /// `[ManufacturerObjects]`: `0x2000..=0x5FFF`.
    Manufacturer,
}

impl ObjectList {
    /// The list of object `index`.
    pub const fn of(index: u16) -> Self {
        match index {
            0x1000 | 0x1001 | 0x1018 => ObjectList::Mandatory,
            0x2000..=0x5FFF => ObjectList::Manufacturer,
            _ => ObjectList::Optional,
        }
    }

    const fn section(self) -> &'static str {
        match self {
            ObjectList::Mandatory => "MandatoryObjects",
            ObjectList::Optional => "OptionalObjects",
            ObjectList::Manufacturer => "ManufacturerObjects",
        }
    }
}

/// The CiA 306 `AccessType` of an entry: `rww` for a writable, mappable
/// one (an RPDO writes it), else the access's own name.
pub const fn access_type(e: &OdEntry) -> &'static str {
    match e.access {
        Access::Rw if e.pdo_mappable => "rww",
        a => a.name(),
    }
}

/// An integer as the EDS writes it: `UNSIGNED32` in hex (`0x00000200`),
/// the other types in decimal.
struct Int(DataType, i64);

impl fmt::Display for Int {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            DataType::U32 => write!(f, "0x{:08X}", self.1),
            _ => write!(f, "{}", self.1),
        }
    }
}

fn default_value<W: Write>(w: &mut W, e: &OdEntry) -> fmt::Result {
    match e.default {
        OdDefault::Value(v) => write!(w, "{}", Int(e.data_type, v)),
        OdDefault::NodeIdPlus(v) => write!(w, "$NODEID+0x{v:X}"),
        OdDefault::Str(t) => w.write_str(t),
        OdDefault::NodeSelect { other, .. } => write!(w, "{}", Int(e.data_type, other)),
    }
}

fn entry_section<W: Write>(w: &mut W, o: &OdObject, e: &OdEntry) -> fmt::Result {
    if o.kind == ObjectKind::Var {
        writeln!(w, "[{:04X}]", e.index)?;
    } else {
        writeln!(w, "[{:04X}sub{:X}]", e.index, e.sub)?;
    }
    writeln!(w, "ParameterName={}", e.name)?;
    writeln!(w, "ObjectType=0x7")?;
    writeln!(w, "DataType=0x{:04X}", e.data_type.code())?;
    writeln!(w, "AccessType={}", access_type(e))?;
    w.write_str("DefaultValue=")?;
    default_value(w, e)?;
    writeln!(w)?;
    writeln!(w, "PDOMapping={}", u8::from(e.pdo_mappable))?;
    if let Some(r) = e.range {
        writeln!(w, "LowLimit={}", Int(e.data_type, r.min))?;
        writeln!(w, "HighLimit={}", Int(e.data_type, r.max))?;
    }
    writeln!(w)
}

fn object_section<W: Write>(w: &mut W, o: &OdObject) -> fmt::Result {
    if o.kind == ObjectKind::Var {
        return entry_section(w, o, &o.subs[0]);
    }
    writeln!(w, "[{:04X}]", o.index)?;
    writeln!(w, "ParameterName={}", o.name)?;
    writeln!(w, "ObjectType=0x{:X}", o.kind.code())?;
    writeln!(w, "SubNumber={}", o.subs.len())?;
    writeln!(w)?;
    for e in o.subs {
        entry_section(w, o, e)?;
    }
    Ok(())
}

fn list<W: Write>(w: &mut W, which: ObjectList) -> fmt::Result {
    let of = || {
        od::OBJECTS
            .iter()
            .filter(move |o| ObjectList::of(o.index) == which)
    };
    writeln!(w, "[{}]", which.section())?;
    writeln!(w, "SupportedObjects={}", of().count())?;
    for (i, o) in of().enumerate() {
        writeln!(w, "{}=0x{:04X}", i + 1, o.index)?;
    }
    writeln!(w)
}

/// The entries whose default depends on the node otherwise than
/// `$NODEID+n`.
fn node_select() -> impl Iterator<Item = &'static OdEntry> {
    od::entries().filter(|e| matches!(e.default, OdDefault::NodeSelect { .. }))
}

/// Writes the EDS.
pub fn write<W: Write>(w: &mut W) -> fmt::Result {
    let identity = |e: &OdEntry| e.default_for(crate::MASTER_NODE_ID).unwrap_or(0);
    writeln!(w, "[FileInfo]")?;
    writeln!(w, "FileName={FILE_NAME}")?;
    writeln!(w, "FileVersion=1")?;
    writeln!(w, "FileRevision=0")?;
    writeln!(w, "EDSVersion=4.0")?;
    writeln!(
        w,
        "Description=Hydraulic Shoulder drive (simulated): CiA 301, one RPDO, one TPDO"
    )?;
    writeln!(w, "CreationTime=12:00AM")?;
    writeln!(w, "CreationDate={DATE}")?;
    writeln!(w, "CreatedBy=shoulder-canopen eds")?;
    writeln!(w, "ModificationTime=12:00AM")?;
    writeln!(w, "ModificationDate={DATE}")?;
    writeln!(w, "ModifiedBy=shoulder-canopen eds")?;
    writeln!(w)?;
    writeln!(w, "[DeviceInfo]")?;
    writeln!(w, "VendorName=Hydraulic Shoulder project")?;
    writeln!(w, "VendorNumber=0x{:08X}", identity(&od::VENDOR_ID))?;
    writeln!(
        w,
        "ProductName={}",
        match od::DEVICE_NAME.default {
            OdDefault::Str(t) => t,
            _ => "",
        }
    )?;
    writeln!(w, "ProductNumber=0x{:08X}", identity(&od::PRODUCT_CODE))?;
    writeln!(w, "RevisionNumber=0x{:08X}", identity(&od::REVISION))?;
    writeln!(w, "OrderCode=")?;
    for rate in [10, 20, 50, 125, 250, 500, 800, 1000] {
        writeln!(w, "BaudRate_{rate}={}", u8::from(rate == 1000))?;
    }
    writeln!(w, "SimpleBootUpMaster=0")?;
    writeln!(w, "SimpleBootUpSlave=1")?;
    writeln!(w, "Granularity=1")?;
    writeln!(w, "DynamicChannelsSupported=0")?;
    writeln!(w, "GroupMessaging=0")?;
    writeln!(w, "NrOfRXPDO=1")?;
    writeln!(w, "NrOfTXPDO=1")?;
    writeln!(w, "LSS_Supported=0")?;
    writeln!(w)?;
    writeln!(w, "[DummyUsage]")?;
    for i in 1..=7u16 {
        let used = crate::pdo_map::dummy_type(i, 0).is_some();
        writeln!(w, "Dummy{i:04X}={}", u8::from(used))?;
    }
    writeln!(w)?;
    writeln!(w, "[Comments]")?;
    writeln!(w, "Lines={}", 1 + node_select().count())?;
    writeln!(
        w,
        "Line1=Generated from shoulder_canopen::od::OBJECTS. Defaults CiA 306 cannot express:"
    )?;
    for (i, e) in node_select().enumerate() {
        if let OdDefault::NodeSelect { node, own, other } = e.default {
            writeln!(
                w,
                "Line{}={:04X}sub{:X}: 0x{own:08X} on node {node}, 0x{other:08X} (the DefaultValue) on the others",
                i + 2,
                e.index,
                e.sub
            )?;
        }
    }
    writeln!(w)?;
    for which in [
        ObjectList::Mandatory,
        ObjectList::Optional,
        ObjectList::Manufacturer,
    ] {
        list(w, which)?;
        for o in od::OBJECTS
            .iter()
            .filter(|o| ObjectList::of(o.index) == which)
        {
            object_section(w, o)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::string::String;

    #[test]
    fn sections_and_values_as_cia306_writes_them() {
        let mut s = String::new();
        write(&mut s).unwrap();
        for want in [
            "[1800sub1]\nParameterName=COB-ID used by TPDO\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=$NODEID+0x180\nPDOMapping=0\n",
            "[2002]\nParameterName=Force setpoint\nObjectType=0x7\nDataType=0x0003\nAccessType=rww\nDefaultValue=0\nPDOMapping=1\nLowLimit=-20000\nHighLimit=20000\n",
            "[1018]\nParameterName=Identity object\nObjectType=0x9\nSubNumber=5\n",
            "[1600sub3]\nParameterName=Application object\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x00030010\n",
            "[MandatoryObjects]\nSupportedObjects=3\n1=0x1000\n2=0x1001\n3=0x1018\n",
            "BaudRate_1000=1\n",
            "BaudRate_500=0\n",
            "Dummy0001=0\nDummy0002=1\n",
            "Dummy0007=1\n",
            "NrOfRXPDO=1\nNrOfTXPDO=1\n",
            "Line4=1600sub3: 0x20020010 on node 3, 0x00030010 (the DefaultValue) on the others\n",
        ] {
            assert!(s.contains(want), "missing:\n{want}");
        }
        // Every object once, every entry once.
        let objects = s.lines().filter(|l| {
            l.len() == 6 && l.starts_with('[') && l[1..5].chars().all(|c| c.is_ascii_hexdigit())
        });
        assert_eq!(objects.count(), od::OBJECTS.len());
        assert_eq!(
            s.matches("ParameterName=").count(),
            od::OBJECTS
                .iter()
                .map(|o| o.subs.len() + usize::from(o.kind != ObjectKind::Var))
                .sum::<usize>()
        );
    }
}
