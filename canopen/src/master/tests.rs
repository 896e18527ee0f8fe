use super::bringup::steps;
use super::*;

/// Every bring-up step names an entry of the dictionary that allows
/// what the step does, and every write the master makes with its
/// default configuration passes the dictionary's checks.
#[test]
fn the_steps_are_dictionary_entries_used_as_their_access_allows() {
    let m = Master::new(MasterConfig::default());
    let plan = steps(&DriveSetup::SHOULDER);
    // Today's nine transfers, the error register, the six steps of the
    // CiA 408 enabling (three of them, the fault reset, only for a drive
    // found in a FAULT state).
    assert_eq!(plan.len(), 16);
    for (s, step) in plan.iter().enumerate() {
        match *step {
            Step::Read(e) => assert!(e.access.readable() && e.access != od::Access::Const),
            Step::Check(e) => assert_eq!(e.access, od::Access::Const, "{}", e.name),
            Step::Write(e) => assert!(e.access.writable(), "{}", e.name),
            Step::ErrorRegister | Step::Enable(_) => {}
            Step::Init(_) => panic!("no init SDO by default"),
            Step::Pdo(..) => panic!("no re-mapping by default"),
        }
        let master = Master {
            step: (0, s),
            ..m.clone()
        };
        let (_, req) = master.sdo_request().expect("a request");
        match req {
            SdoRequest::Upload(a) => {
                let e = od::find(a.index, a.sub).expect("an entry");
                assert!(e.access.readable(), "{}", e.name);
                if let Step::Read(w) | Step::Check(w) = *step {
                    assert_eq!(a, w.address());
                }
            }
            SdoRequest::Download(a, d) => {
                let e = od::find(a.index, a.sub).expect("an entry");
                assert!(e.access.writable(), "{}", e.name);
                let v = e.decode_write(d.bytes()).expect("the drive accepts it");
                if let Step::Write(w) = *step {
                    assert_eq!(a, w.address());
                    assert_eq!(Some(v), master.configured(e), "{}", e.name);
                }
            }
            other => panic!("{other:?}"),
        }
    }
}

/// A generic drive's plan touches no manufacturer object; a checked
/// revision is read; init SDOs come last, in order.
#[test]
fn generic_plan_has_no_manufacturer_objects_and_init_sdos_last() {
    let mut setup = DriveSetup {
        profile: DriveProfile::Generic,
        ..DriveSetup::SHOULDER
    };
    setup.identity.revision = 0x0001_0000;
    let a = InitSdo {
        address: ObjectAddress::new(0x1029, 1),
        data: SdoData::u8(1),
    };
    let b = InitSdo {
        address: ObjectAddress::new(0x6043, 0),
        data: SdoData::u16(2),
    };
    setup.init.push(a).expect("room");
    setup.init.push(b).expect("room");
    let plan = steps(&setup);
    for step in &plan {
        if let Step::Read(e) | Step::Check(e) | Step::Write(e) = step {
            assert!(e.index < 0x2000, "{}", e.name);
        }
    }
    assert!(plan.contains(&Step::Read(&od::REVISION)));
    assert_eq!(&plan[plan.len() - 2..], &[Step::Init(0), Step::Init(1)]);
    let mut full = InitSdos::EMPTY;
    for _ in 0..MAX_INIT_SDOS {
        full.push(a).expect("room");
    }
    assert_eq!(full.push(b), Err(b));
    assert_eq!(full.as_slice().len(), MAX_INIT_SDOS);
}

fn rpdo(cob_id: u32, entries: &[u32]) -> PdoSetup {
    let mut e = [0u32; pdo_map::MAX_ENTRIES];
    e[..entries.len()].copy_from_slice(entries);
    PdoSetup {
        cob_id,
        transmission: 0xFF,
        entries: e,
        count: entries.len() as u8,
    }
}

fn frames(m: &Master, forces: [f64; 4]) -> std::vec::Vec<(u16, std::vec::Vec<u8>)> {
    use embedded_can::Frame;
    let (f, _) = m.encode_setpoints::<crate::CanFrame, f64>(&forces).unwrap();
    f.iter()
        .map(|f| (crate::standard_id(f).unwrap(), f.data().to_vec()))
        .collect()
}

/// The power-on RPDO layout gives the one broadcast of docs/can.md (four
/// little-endian i16 of 0.1 N at bytes 0, 2, 4, 6); re-mapped RPDOs give
/// one frame per COB-ID with the fields where CiA 301 §7.4.8 packs them.
#[test]
fn setpoints_go_out_through_the_rpdo_mappings() {
    let forces = [100.0, -0.1, 1199.94, -1200.0];
    let m = Master::new(MasterConfig::default());
    assert_eq!(
        frames(&m, forces),
        [(0x200, vec![0xE8, 0x03, 0xFF, 0xFF, 0xDF, 0x2E, 0x20, 0xD1])]
    );
    // Drives 1, 2, 4 alone on 0x201, 0x202, 0x204; drive 3 on 0x203 with
    // the control word first (D|H|M = 0x0007, ACTIVE) and its force after.
    let mut c = MasterConfig::default();
    for (i, s) in c.setup.iter_mut().enumerate() {
        s.rpdo = Some(rpdo(0x201 + i as u32, &[0x2002_0010]));
    }
    c.setup[2].rpdo = Some(rpdo(0x203, &[0x6040_0010, 0x2002_0010]));
    assert!(c
        .setup
        .iter()
        .all(|s| s.rpdo.unwrap().check_rpdo(c.drives[0]).is_ok()));
    assert_eq!(c.setpoint_conflict(), None);
    let m = Master::new(c);
    assert_eq!(
        frames(&m, forces),
        [
            (0x201, vec![0xE8, 0x03]),
            (0x202, vec![0xFF, 0xFF]),
            (0x203, vec![0x07, 0x00, 0xDF, 0x2E]),
            (0x204, vec![0x20, 0xD1]),
        ]
    );
    // The broadcast in reverse order: drive n's field at bytes 8 - 2n.
    let mut c = MasterConfig::default();
    for (i, s) in c.setup.iter_mut().enumerate() {
        let mut e = [0x0003_0010u32; 4];
        e[3 - i] = 0x2002_0010;
        s.rpdo = Some(rpdo(0x200, &e));
    }
    assert_eq!(c.setpoint_conflict(), None);
    assert_eq!(
        frames(&Master::new(c), forces),
        [(0x200, vec![0x20, 0xD1, 0xDF, 0x2E, 0xFF, 0xFF, 0xE8, 0x03])]
    );
    // Drive 2 on the broadcast with its force in drive 1's bits.
    let mut c = MasterConfig::default();
    c.setup[1].rpdo = Some(rpdo(0x200, &[0x2002_0010]));
    let k = c.setpoint_conflict().expect("overlap");
    assert_eq!((k.node.get(), k.other.get(), k.cob_id), (2, 1, 0x200));
}

/// The setpoint plan (worked out once) against packing every drive's
/// mapping per cycle with [`Pdo::pack`], the drives of one COB-ID OR-ed
/// (the code before the plan), on 500 random layouts (seed 15): forces,
/// control words and dummies of 8 and 16 bits on two COB-IDs, four
/// random forces each.
#[test]
fn the_setpoint_plan_packs_as_the_mappings_do() {
    use crate::pdo_map::split_entry;
    use embedded_can::Frame;
    let mut state: u64 = 15;
    let mut next = |n: u64| {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1);
        (state >> 33) % n
    };
    let kinds = [0x2002_0010u32, 0x6040_0010, 0x0005_0008, 0x0003_0010];
    for _ in 0..500 {
        let mut c = MasterConfig::default();
        for s in c.setup.iter_mut() {
            let mut e = std::vec::Vec::new();
            let mut bits = 0;
            while bits < 64 && (e.is_empty() || next(3) > 0) {
                let k = kinds[next(4) as usize];
                if bits + (k & 0xFF) > 64 {
                    break;
                }
                bits += k & 0xFF;
                e.push(k);
            }
            s.rpdo = Some(rpdo(0x200 + next(2) as u32, &e));
            s.scales.force_mn = [100, 100, 30, 1000][next(4) as usize];
        }
        let forces = [0; 4].map(|_| next(5000) as f64 * 0.5 - 1250.0);
        let m = Master::new(c);
        // The reference: each mapping packed with its force and the
        // control word, OR-ed per COB-ID, as long as the longest.
        let (sp, _) = RawSetpoints::saturating(&forces, m.force_limit::<f64>()).unwrap();
        let mut want: std::vec::Vec<(u16, u64, usize)> = std::vec::Vec::new();
        for (i, pdo) in c.rpdos().iter().enumerate() {
            let (wire, _) = c.setup[i].scales.force_to_wire(sp.raw()[i]);
            let (bytes, len) = pdo.pack(|index, sub| match (index, sub) {
                (0x2002, 0) => wire.into(),
                (0x6040, 0) => m.control_word().into(),
                _ => 0,
            });
            let w = u64::from_le_bytes(bytes);
            match want.iter_mut().find(|g| g.0 == pdo.id()) {
                Some(g) => (g.1, g.2) = (g.1 | w, g.2.max(len)),
                None => want.push((pdo.id(), w, len)),
            }
            assert!(pdo.mapped().iter().all(|&e| split_entry(e).2 > 0));
        }
        let want: std::vec::Vec<(u16, std::vec::Vec<u8>)> = want
            .iter()
            .map(|&(id, w, len)| (id, w.to_le_bytes()[..len].to_vec()))
            .collect();
        let (got, _) = m.encode_setpoints::<crate::CanFrame, f64>(&forces).unwrap();
        let got: std::vec::Vec<(u16, std::vec::Vec<u8>)> = got
            .iter()
            .map(|f| (crate::standard_id(f).unwrap(), f.data().to_vec()))
            .collect();
        assert_eq!(got, want, "{c:?}");
    }
}

/// A frame on a re-mapped setpoint identifier comes from a second master.
#[test]
fn another_sender_on_a_remapped_setpoint_id_is_a_conflict() {
    let mut c = MasterConfig::default();
    c.setup[0].rpdo = Some(rpdo(0x201, &[0x2002_0010]));
    let mut m = Master::new(c);
    m.begin(0);
    let f = crate::CanFrame::standard(0x201, &[0, 0]).unwrap();
    m.on_frame(&f, 10);
    assert_eq!(m.fault(), Some(MasterFault::CobIdConflict { id: 0x201 }));
    // The same frame with the default layout: another node's RPDO.
    let mut m = Master::new(MasterConfig::default());
    m.begin(0);
    m.on_frame(&f, 10);
    assert_eq!(m.fault(), None);
}

/// Bad RPDO descriptions, each refused with its reason.
#[test]
fn rpdo_checks() {
    let n = NodeId::new(1).unwrap();
    let bad = [
        (rpdo(0x1FF, &[0x2002_0010]), PdoSetupError::RpdoCobId(0x1FF)),
        (rpdo(0x580, &[0x2002_0010]), PdoSetupError::RpdoCobId(0x580)),
        (rpdo(0x200, &[0x0003_0010]), PdoSetupError::Missing(0x2002)),
        (rpdo(0x200, &[0x2002_000C]), PdoSetupError::SetpointBits(12)),
        (
            rpdo(0x200, &[0x2002_0010, 0x2002_0010]),
            PdoSetupError::Twice(0x2002),
        ),
        (
            rpdo(0x200, &[0x2002_0010, 0x6042_0008]),
            PdoSetupError::Entry {
                sub: 2,
                abort: crate::sdo::abort::NO_MAP,
            },
        ),
        (rpdo(0x200, &[]), PdoSetupError::Count(0)),
    ];
    for (r, want) in bad {
        assert_eq!(r.check_rpdo(n), Err(want), "{r:?}");
    }
    let mut r = rpdo(0x200, &[0x2002_0010]);
    r.transmission = 241;
    assert_eq!(r.check_rpdo(n), Err(PdoSetupError::RpdoTransmission(241)));
    for t in [0, 1, 240, 0xFE, 0xFF] {
        r.transmission = t;
        assert_eq!(r.check_rpdo(n), Ok(()));
    }
}
