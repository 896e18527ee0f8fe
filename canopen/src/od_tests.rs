//! The drive's SDO server against the object dictionary table: every entry
//! behaves as its row says.

use super::drive::{DriveConfig, DriveNode, DriveSample};
use super::nmt::{Nmt, NmtCommand};
use super::od::{self, OdDefault, OdEntry, OdError};
use super::sdo::{abort, ObjectAddress, SdoData, SdoRequest, SdoResponse};
use super::sdo_client::{Outcome, SdoClient, SdoError};
use super::{CanFrame, NodeId};
use std::vec::Vec;

fn n(i: u8) -> NodeId {
    NodeId::new(i).unwrap()
}

const SAMPLE: DriveSample<f64> = DriveSample {
    position_m: 0.3,
    force_n: 0.0,
};

/// A drive of node `i` in Pre-operational.
fn drive(i: u8) -> DriveNode {
    let mut d = DriveNode::new(DriveConfig::new(n(i)));
    let _ = d.poll::<CanFrame>(0);
    d
}

fn sdo(d: &mut DriveNode, req: SdoRequest) -> SdoResponse {
    let f: CanFrame = req.encode(d.node()).unwrap();
    let r = d.on_frame(&f, 0, &SAMPLE);
    assert_eq!(r.frames.len(), 1, "{req:?}");
    SdoResponse::decode(&r.frames[0]).unwrap()
}

fn nmt(d: &mut DriveNode, command: NmtCommand) {
    let f: CanFrame = Nmt {
        command,
        target: Some(d.node()),
    }
    .encode()
    .unwrap();
    let _ = d.on_frame(&f, 0, &SAMPLE);
}

/// The bytes of `a` read with the SDO client (expedited or segmented).
pub(crate) fn upload(d: &mut DriveNode, a: ObjectAddress) -> Result<Vec<u8>, SdoError> {
    let mut c = SdoClient::<512>::new(d.node(), 100_000);
    let mut f: CanFrame = c.upload(a, 0).unwrap();
    for _ in 0..1000 {
        let r = d.on_frame(&f, 0, &SAMPLE);
        assert_eq!(r.frames.len(), 1, "one answer");
        let step = c.on_frame(&r.frames[0], 0);
        match (step.done, step.frame) {
            (Some(Ok(Outcome::Uploaded(n))), None) => return Ok(c.data()[..n].to_vec()),
            (Some(Err(e)), _) => return Err(e),
            (None, Some(next)) => f = next,
            other => panic!("{other:?}"),
        }
    }
    panic!("no end")
}

/// The value of `e` read over SDO, checked for the entry's size.
fn read(d: &mut DriveNode, e: &OdEntry) -> i64 {
    if let OdDefault::Str(t) = e.default {
        // A string: compared here, read as 0.
        assert_eq!(upload(d, e.address()).unwrap(), t.as_bytes(), "{}", e.name);
        return 0;
    }
    let a = e.address();
    match sdo(d, SdoRequest::Upload(a)) {
        SdoResponse::Upload(b, v) if b == a => {
            assert_eq!(Some(v.len()), e.data_type.size(), "{} size", e.name);
            let raw = v.as_u32();
            if e.data_type.is_signed() {
                let shift = 32 - 8 * v.len() as u32;
                (((raw << shift) as i32) >> shift) as i64
            } else {
                raw as i64
            }
        }
        other => panic!("read {}: {other:?}", e.name),
    }
}

fn write(d: &mut DriveNode, e: &OdEntry, v: i64) -> SdoResponse {
    let data = e.encode(v).unwrap();
    sdo(d, SdoRequest::Download(e.address(), data))
}

/// What a fresh drive reads: the table's default, but the position, which
/// the drive samples at every frame: [`SAMPLE`]'s 0.3 m in µm.
fn default(e: &OdEntry, node: NodeId) -> i64 {
    if e.address() == od::object::POSITION {
        return 300_000;
    }
    e.default_for(node).unwrap_or(0)
}

/// A PDO communication or mapping parameter: written under CiA 301's
/// rules of their own (`pdo_tests.rs`), not by the generic walks here.
fn pdo_parameter(e: &OdEntry) -> bool {
    (0x1400..=0x1BFF).contains(&e.index)
}

/// An allowed value other than the default.
fn other_value(e: &OdEntry, node: NodeId) -> i64 {
    let (min, max) = e.limits().unwrap();
    if default(e, node) == max {
        min
    } else {
        max
    }
}

/// The writable entries, the cycle period last (`0x1019` may be written
/// only while it is 0, CiA 301).
fn writable() -> impl Iterator<Item = &'static OdEntry> {
    let mut v: Vec<_> = od::entries()
        .filter(|e| e.access.writable() && !pdo_parameter(e))
        .collect();
    v.sort_by_key(|e| e.address() == od::object::CYCLE_PERIOD);
    v.into_iter()
}

#[test]
fn every_entry_reads_its_default_at_power_on_and_after_reset_node() {
    for i in [1, 2, 4] {
        let node = n(i);
        let mut d = drive(i);
        for e in od::entries() {
            assert!(e.access.readable(), "a write-only entry: test it here");
            assert_eq!(read(&mut d, e), default(e, node), "{} of node {i}", e.name);
        }
        // Every writable entry to another value, then reset node.
        for e in writable() {
            let v = other_value(e, node);
            assert_eq!(write(&mut d, e, v), SdoResponse::Download(e.address()));
            assert_eq!(read(&mut d, e), v, "{}", e.name);
        }
        nmt(&mut d, NmtCommand::ResetNode);
        for e in od::entries() {
            assert_eq!(read(&mut d, e), default(e, node), "{} after reset", e.name);
        }
    }
}

#[test]
fn reset_communication_restores_the_communication_area_only() {
    let node = n(3);
    let mut d = drive(3);
    let written: Vec<(&OdEntry, i64)> = writable().map(|e| (e, other_value(e, node))).collect();
    for &(e, v) in &written {
        assert_eq!(write(&mut d, e, v), SdoResponse::Download(e.address()));
    }
    nmt(&mut d, NmtCommand::ResetCommunication);
    let mut kept = 0;
    for &(e, v) in &written {
        let want = if (0x1000..=0x1FFF).contains(&e.index) {
            default(e, node)
        } else {
            kept += 1;
            v
        };
        assert_eq!(read(&mut d, e), want, "{}", e.name);
    }
    assert_eq!(
        kept, 6,
        "the force limit, the force setpoint, 0x6040, 0x6042, 0x6043, 0x6394:01"
    );
}

#[test]
fn writes_follow_the_tables_access_length_and_range() {
    let node = n(2);
    let mut d = drive(2);
    let mut refused_ranges = 0;
    for e in od::entries() {
        let a = e.address();
        let Some(size) = e.data_type.size() else {
            // A string is const: every write refused, segmented or not.
            for req in [
                SdoRequest::Download(a, SdoData::u8(0)),
                SdoRequest::DownloadInit(a, Some(3)),
            ] {
                assert_eq!(sdo(&mut d, req), SdoResponse::Abort(a, abort::READ_ONLY));
            }
            continue;
        };
        let before = read(&mut d, e);
        if pdo_parameter(e) && e.access.writable() {
            continue;
        }
        // Writing the present value: allowed exactly when writable.
        let want = if e.access.writable() {
            SdoResponse::Download(a)
        } else {
            SdoResponse::Abort(a, abort::READ_ONLY)
        };
        assert_eq!(write(&mut d, e, before), want, "{}", e.name);
        assert_eq!(
            e.decode_write(e.encode(before).unwrap().bytes()).err(),
            (!e.access.writable()).then_some(OdError::ReadOnly)
        );
        // Every other length: refused (read-only comes first).
        for len in (1..=4).filter(|&l| l != size) {
            let data = SdoData::new(&[0x55; 4][..len]).unwrap();
            let code = if e.access.writable() {
                abort::LENGTH_MISMATCH
            } else {
                abort::READ_ONLY
            };
            assert_eq!(
                sdo(&mut d, SdoRequest::Download(a, data)),
                SdoResponse::Abort(a, code),
                "{} with {len} bytes",
                e.name
            );
        }
        assert_eq!(read(&mut d, e), before, "{}", e.name);
        if !e.access.writable() {
            continue;
        }
        // The range's ends are accepted, one beyond them refused with the
        // table's code, and the refusal changes nothing.
        let (min, max) = e.limits().unwrap();
        let (lo, hi) = e.data_type.bounds().unwrap();
        for v in [min, max] {
            assert_eq!(
                write(&mut d, e, v),
                SdoResponse::Download(a),
                "{} {v}",
                e.name
            );
            assert_eq!(read(&mut d, e), v);
        }
        assert_eq!(write(&mut d, e, before), SdoResponse::Download(a));
        for (v, err) in [
            (min - 1, OdError::ValueTooLow),
            (max + 1, OdError::ValueTooHigh),
        ] {
            if v < lo || v > hi {
                continue;
            }
            let data = e.encode(v).unwrap();
            assert_eq!(e.decode_write(data.bytes()), Err(err), "{} {v}", e.name);
            assert_eq!(
                sdo(&mut d, SdoRequest::Download(a, data)),
                SdoResponse::Abort(a, err.abort_code()),
                "{} {v}",
                e.name
            );
            assert_eq!(err.abort_code(), abort::VALUE_RANGE);
            assert_eq!(read(&mut d, e), before, "{} after {v}", e.name);
            refused_ranges += 1;
        }
        // The table's default is what a fresh drive has.
        assert_eq!(before, default(e, node), "{}", e.name);
    }
    // 0x1003:00 above, 0x1005 below and above, 0x1016:01 below and above,
    // 0x1019 above, 0x1029:01 above, 0x2000 above, 0x2002 below and above;
    // 0x6042, 0x6043 (one mode each) and 0x6394:01 below and above.
    assert_eq!(refused_ranges, 16);
}

#[test]
fn addresses_outside_the_table_abort_as_cia301_says() {
    let mut d = drive(1);
    let mut objects = 0;
    for index in 0x0000..=0x6FFFu16 {
        let a = ObjectAddress::new(index, 0);
        let want = match od::object(index) {
            Ok(o) => {
                objects += 1;
                // The sub-index after the last one.
                let last = o.subs[o.subs.len() - 1].sub;
                let b = ObjectAddress::new(index, last + 1);
                for req in [
                    SdoRequest::Upload(b),
                    SdoRequest::Download(b, SdoData::u8(0)),
                ] {
                    assert_eq!(sdo(&mut d, req), SdoResponse::Abort(b, abort::NO_SUBINDEX));
                }
                continue;
            }
            Err(e) => e.abort_code(),
        };
        assert_eq!(want, abort::NO_OBJECT);
        for req in [
            SdoRequest::Upload(a),
            SdoRequest::Download(a, SdoData::u32(1)),
        ] {
            assert_eq!(sdo(&mut d, req), SdoResponse::Abort(a, want), "{a:?}");
        }
    }
    assert_eq!(objects, od::OBJECTS.len());
}
