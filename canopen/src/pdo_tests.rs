//! The PDO parameters of a drive (`0x1400`, `0x1600`, `0x1800`, `0x1A00`)
//! through its SDO server: the defaults give today's frames, a remapped
//! TPDO is decoded by a bit-level decoder written here, the RPDO through
//! its mapping, and every refusal has CiA 301's abort code.

use super::drive::{DriveCommand, DriveNode};
use super::fixture_tests::{bits, drive, f, on, read, start, write, NODE, SAMPLE};
use super::pdo::{status, Feedback};
use super::sdo::abort;
use super::{CanFrame, NodeId};
use embedded_can::Frame;
use std::vec::Vec;

fn sync(d: &mut DriveNode, counter: u8) -> Vec<CanFrame> {
    on(d, f(0x080, &[counter]))
}

#[test]
fn the_default_parameters_give_todays_frames() {
    let mut d = drive();
    // The values a tool reads: COB-IDs, types, the mappings.
    assert_eq!(read(&mut d, 0x1400, 1), 0x200);
    assert_eq!(read(&mut d, 0x1400, 2), 0xFF);
    assert_eq!(read(&mut d, 0x1600, 0), 4);
    let want_rpdo = [0x0003_0010, 0x0003_0010, 0x2002_0010, 0x0003_0010];
    for (sub, want) in (1..=4).zip(want_rpdo) {
        assert_eq!(read(&mut d, 0x1600, sub), want, "0x1600:{sub}");
    }
    assert_eq!(read(&mut d, 0x1800, 1), 0x183);
    assert_eq!(read(&mut d, 0x1800, 2), 1);
    assert_eq!(read(&mut d, 0x1A00, 0), 4);
    let want_tpdo = [0x2003_0008, 0x2004_0014, 0x2005_0004, 0x2006_0010];
    for (sub, want) in (1..=4).zip(want_tpdo) {
        assert_eq!(read(&mut d, 0x1A00, sub), want, "0x1A00:{sub}");
    }
    start(&mut d);
    // The TPDO is the feedback frame of the fixed codec, byte for byte.
    let out = sync(&mut d, 17);
    assert_eq!(out.len(), 1);
    let fb = Feedback::saturating(
        NodeId::new(NODE).unwrap(),
        17,
        SAMPLE.position_m,
        SAMPLE.force_n,
        status::HOLD,
    )
    .unwrap();
    let codec: CanFrame = fb.encode().unwrap();
    assert_eq!((out[0].raw_id(), out[0].data()), (0x183, codec.data()));
    // And decoded bit by bit through the mapping read above.
    let data = out[0].data();
    assert_eq!(bits(data, 0, 8), 17);
    assert_eq!(bits(data, 8, 20), 287_714);
    assert_eq!(bits(data, 28, 4), u64::from(status::HOLD));
    assert_eq!(bits(data, 32, 16) as u16 as i16, -1234);
    // The RPDO: drive 3 takes the third field; the others are dummies, so
    // their values do not matter (even beyond the force range).
    let mut sp = [0u8; 8];
    sp[0..2].copy_from_slice(&30_000i16.to_le_bytes());
    sp[4..6].copy_from_slice(&(-500i16).to_le_bytes());
    let r = d.on_frame(&f(0x200, &sp), 0, &SAMPLE);
    assert!(r.error.is_none() && r.frames.is_empty());
    assert_eq!(d.command::<f64>(), DriveCommand::Force(-50.0));
    assert_eq!(read(&mut d, 0x2002, 0) as u16 as i16, -500);
}

#[test]
fn a_remapped_tpdo_is_sent_as_mapped() {
    let mut d = drive();
    // python-canopen's save(): not valid, type, count 0, entries, count, valid.
    assert_eq!(write(&mut d, 0x1800, 1, 0x8000_0183, 4), None);
    assert_eq!(write(&mut d, 0x1800, 2, 2, 1), None);
    assert_eq!(write(&mut d, 0x1A00, 0, 0, 1), None);
    let layout = [
        (0x2006u16, 16u8), // force
        (0x2004, 32),      // position, all 32 bits
        (0x2005, 8),       // status
        (0x2003, 8),       // counter
    ];
    for (i, &(index, len)) in layout.iter().enumerate() {
        let entry = (u32::from(index) << 16) | u32::from(len);
        assert_eq!(write(&mut d, 0x1A00, i as u8 + 1, entry, 4), None);
    }
    assert_eq!(write(&mut d, 0x1A00, 0, 4, 1), None);
    assert_eq!(write(&mut d, 0x1800, 1, 0x183, 4), None);
    start(&mut d);
    // Transmission type 2: every second SYNC.
    assert!(sync(&mut d, 1).is_empty());
    let out = sync(&mut d, 2);
    assert_eq!(out.len(), 1);
    let data = out[0].data();
    assert_eq!((out[0].raw_id(), data.len()), (0x183, 8));
    assert_eq!(bits(data, 0, 16) as u16 as i16, -1234);
    assert_eq!(bits(data, 16, 32), 287_714);
    assert_eq!(bits(data, 48, 8), u64::from(status::HOLD));
    assert_eq!(bits(data, 56, 8), 2);
    assert!(sync(&mut d, 3).is_empty());
    assert_eq!(sync(&mut d, 4).len(), 1);
    // A shorter odd layout: status (4 bits), then force with 12 bits.
    assert_eq!(write(&mut d, 0x1800, 1, 0x8000_0183, 4), None);
    assert_eq!(write(&mut d, 0x1A00, 0, 0, 1), None);
    assert_eq!(write(&mut d, 0x1A00, 1, 0x2005_0004, 4), None);
    assert_eq!(write(&mut d, 0x1A00, 2, 0x2006_000C, 4), None);
    assert_eq!(write(&mut d, 0x1A00, 0, 2, 1), None);
    assert_eq!(write(&mut d, 0x1800, 2, 1, 1), None);
    assert_eq!(write(&mut d, 0x1800, 1, 0x283, 4), None);
    let out = sync(&mut d, 5);
    let data = out[0].data();
    assert_eq!((out[0].raw_id(), data.len()), (0x283, 2));
    assert_eq!(bits(data, 0, 4), u64::from(status::HOLD));
    // -1234 in 12 bits, two's complement.
    assert_eq!(bits(data, 4, 12), (-1234i64 as u64) & 0xFFF);
    // Not valid: nothing on SYNC.
    assert_eq!(write(&mut d, 0x1800, 1, 0x8000_0283, 4), None);
    assert!(sync(&mut d, 6).is_empty());
    // Reset communication brings today's TPDO back.
    let _ = on(&mut d, f(0x000, &[0x82, NODE]));
    assert_eq!(read(&mut d, 0x1800, 1), 0x183);
    assert_eq!(read(&mut d, 0x1A00, 2), 0x2004_0014);
    start(&mut d);
    let out = sync(&mut d, 7);
    assert_eq!((out[0].raw_id(), out[0].data().len()), (0x183, 6));
}

#[test]
fn a_remapped_rpdo_is_read_through_its_mapping() {
    let mut d = drive();
    // The setpoint alone, in a 2-byte frame on 0x303, synchronous.
    assert_eq!(write(&mut d, 0x1400, 1, 0x8000_0200, 4), None);
    assert_eq!(write(&mut d, 0x1600, 0, 0, 1), None);
    assert_eq!(write(&mut d, 0x1600, 1, 0x2002_0010, 4), None);
    for sub in 2..=4 {
        assert_eq!(write(&mut d, 0x1600, sub, 0, 4), None);
    }
    assert_eq!(write(&mut d, 0x1600, 0, 1, 1), None);
    assert_eq!(write(&mut d, 0x1400, 2, 1, 1), None);
    assert_eq!(write(&mut d, 0x1400, 1, 0x303, 4), None);
    start(&mut d);
    // 0x200 is now nothing to this drive.
    let _ = on(&mut d, f(0x200, &[0x10, 0, 0x10, 0, 0x10, 0, 0x10, 0]));
    assert_eq!(d.command::<f64>(), DriveCommand::Hold);
    // Synchronous: stored at reception, acting at the next SYNC.
    let r = d.on_frame(&f(0x303, &(1000i16).to_le_bytes()), 0, &SAMPLE);
    assert!(r.error.is_none());
    assert_eq!(d.command::<f64>(), DriveCommand::Hold);
    let _ = sync(&mut d, 1);
    assert_eq!(d.command::<f64>(), DriveCommand::Force(100.0));
    // Event driven (0xFE): at once.
    assert_eq!(write(&mut d, 0x1400, 2, 0xFE, 1), None);
    let _ = on(&mut d, f(0x303, &(-20i16).to_le_bytes()));
    assert_eq!(d.command::<f64>(), DriveCommand::Force(-2.0));
    // Too short: ignored, EMCY 0x8210 on the next poll.
    let r = d.on_frame(&f(0x303, &[1]), 0, &SAMPLE);
    assert!(r.error.is_some_and(|e| e.is_malformed()));
    let out: Vec<CanFrame> = d.poll::<CanFrame>(1).into_iter().collect();
    assert!(out
        .iter()
        .any(|g| g.raw_id() == 0x083 && g.data()[0..2] == [0x10, 0x82]));
    assert_eq!(d.command::<f64>(), DriveCommand::Force(-2.0));
    // Longer than mapped: the mapped bytes are taken.
    let _ = on(&mut d, f(0x303, &[0x64, 0, 0xFF, 0xFF]));
    assert_eq!(d.command::<f64>(), DriveCommand::Force(10.0));
    // Its own setpoint beyond the protocol's ±2000 N: ignored, EMCY.
    let r = d.on_frame(&f(0x303, &20_001i16.to_le_bytes()), 0, &SAMPLE);
    assert!(r.error.is_some_and(|e| e.is_malformed()));
    assert_eq!(d.command::<f64>(), DriveCommand::Force(10.0));
    // Reset node: today's RPDO again.
    let _ = on(&mut d, f(0x000, &[0x81, NODE]));
    assert_eq!(read(&mut d, 0x1400, 1), 0x200);
    assert_eq!(read(&mut d, 0x1400, 2), 0xFF);
    assert_eq!(read(&mut d, 0x1600, 3), 0x2002_0010);
    assert_eq!(read(&mut d, 0x2002, 0), 0);
}

#[test]
fn every_refused_write_has_the_cia301_abort_code() {
    let mut d = drive();
    // While valid: no mapping write at all.
    assert_eq!(
        write(&mut d, 0x1A00, 0, 0, 1),
        Some(abort::UNSUPPORTED_ACCESS)
    );
    assert_eq!(
        write(&mut d, 0x1A00, 1, 0x2006_0010, 4),
        Some(abort::UNSUPPORTED_ACCESS)
    );
    assert_eq!(
        write(&mut d, 0x1600, 0, 0, 1),
        Some(abort::UNSUPPORTED_ACCESS)
    );
    // The identifier of a valid PDO changes only through "not valid".
    assert_eq!(write(&mut d, 0x1800, 1, 0x283, 4), Some(abort::VALUE_RANGE));
    assert_eq!(write(&mut d, 0x1800, 1, 0x183, 4), None, "the same: fine");
    // 29-bit ids and stray bits, valid or not.
    for v in [0xA000_0183u32, 0x2000_0183, 0x8000_0983, 0x0000_1183] {
        assert_eq!(
            write(&mut d, 0x1800, 1, v, 4),
            Some(abort::VALUE_RANGE),
            "{v:#x}"
        );
    }
    // Not valid: now the mapping may change, but an entry only at count 0.
    assert_eq!(write(&mut d, 0x1800, 1, 0x8000_0183, 4), None);
    assert_eq!(
        write(&mut d, 0x1A00, 1, 0x2006_0010, 4),
        Some(abort::UNSUPPORTED_ACCESS)
    );
    assert_eq!(write(&mut d, 0x1A00, 0, 0, 1), None);
    for (entry, code) in [
        (0x6000_0010u32, abort::NO_OBJECT),
        (0x2004_0110, abort::NO_SUBINDEX),
        (0x1000_0020, abort::NO_MAP),    // not mappable
        (0x2003_0009, abort::NO_MAP),    // longer than its type
        (0x2003_0000, abort::NO_MAP),    // length 0
        (0x2004_0021, abort::NO_MAP),    // 33 bits of a u32
        (0x0001_0001, abort::NO_OBJECT), // BOOLEAN: no dummy here
        (0x0003_0110, abort::NO_OBJECT), // a dummy has sub-index 0
    ] {
        assert_eq!(write(&mut d, 0x1A00, 1, entry, 4), Some(code), "{entry:#x}");
    }
    // Nothing was stored by the refusals.
    assert_eq!(read(&mut d, 0x1A00, 1), 0x2003_0008);
    // Sub-index 0: more than 8, more than 64 bits, an empty entry.
    assert_eq!(write(&mut d, 0x1A00, 0, 9, 1), Some(abort::MAP_LENGTH));
    for sub in 1..=3 {
        assert_eq!(write(&mut d, 0x1A00, sub, 0x2004_0020, 4), None);
    }
    assert_eq!(write(&mut d, 0x1A00, 0, 3, 1), Some(abort::MAP_LENGTH));
    assert_eq!(write(&mut d, 0x1A00, 0, 2, 1), None, "64 bits: fine");
    assert_eq!(write(&mut d, 0x1A00, 0, 0, 1), None);
    assert_eq!(write(&mut d, 0x1A00, 2, 0, 4), None);
    assert_eq!(write(&mut d, 0x1A00, 0, 2, 1), Some(abort::NO_MAP));
    assert_eq!(read(&mut d, 0x1A00, 0), 0);
    // A valid identifier CiA 301 restricts (SDO, heartbeat, NMT, ...).
    for id in [
        0x000u32, 0x07F, 0x101, 0x180, 0x581, 0x601, 0x6E0, 0x701, 0x7FF,
    ] {
        assert_eq!(
            write(&mut d, 0x1800, 1, id, 4),
            Some(abort::VALUE_RANGE),
            "{id:#x}"
        );
        assert_eq!(
            write(&mut d, 0x1800, 1, 0x8000_0000 | id, 4),
            None,
            "{id:#x} not valid"
        );
    }
    // Transmission types not implemented.
    for t in [0u32, 241, 0xFC, 0xFD, 0xFE, 0xFF] {
        assert_eq!(
            write(&mut d, 0x1800, 2, t, 1),
            Some(abort::VALUE_RANGE),
            "TPDO {t}"
        );
    }
    for t in [241u32, 250, 253] {
        assert_eq!(
            write(&mut d, 0x1400, 2, t, 1),
            Some(abort::VALUE_RANGE),
            "RPDO {t}"
        );
    }
    for t in [0u32, 240, 0xFE, 0xFF] {
        assert_eq!(write(&mut d, 0x1400, 2, t, 1), None, "RPDO {t}");
    }
    // An RPDO maps writable objects and dummies only.
    assert_eq!(write(&mut d, 0x1400, 1, 0x8000_0200, 4), None);
    assert_eq!(write(&mut d, 0x1600, 0, 0, 1), None);
    assert_eq!(
        write(&mut d, 0x1600, 1, 0x2004_0014, 4),
        Some(abort::NO_MAP)
    );
    assert_eq!(write(&mut d, 0x1600, 1, 0x0007_0020, 4), None, "u32 dummy");
    assert_eq!(
        write(&mut d, 0x1600, 1, 0x0007_0021, 4),
        Some(abort::NO_MAP)
    );
    // Sub-index 0 and the count object are one byte; 0x1400:00 is const.
    assert_eq!(write(&mut d, 0x1600, 0, 0, 4), Some(abort::LENGTH_MISMATCH));
    assert_eq!(write(&mut d, 0x1400, 0, 2, 1), Some(abort::READ_ONLY));
    assert_eq!(write(&mut d, 0x1600, 9, 0, 4), Some(abort::NO_SUBINDEX));
}
