use super::*;

/// Every bring-up step names an entry of the dictionary that allows
/// what the step does, and every write the master makes with its
/// default configuration passes the dictionary's checks.
#[test]
fn the_steps_are_dictionary_entries_used_as_their_access_allows() {
    let m = Master::new(MasterConfig::default());
    let plan = steps(&DriveSetup::SHOULDER);
    assert_eq!(plan.len(), 9, "today's nine transfers per drive");
    for (s, step) in plan.iter().enumerate() {
        match *step {
            Step::Read(e) => assert!(e.access.readable() && e.access != od::Access::Const),
            Step::Check(e) => assert_eq!(e.access, od::Access::Const, "{}", e.name),
            Step::Write(e) => assert!(e.access.writable(), "{}", e.name),
            Step::Init(_) => panic!("no init SDO by default"),
            Step::Pdo(_) => panic!("no re-mapping by default"),
        }
        let (Step::Read(e) | Step::Check(e) | Step::Write(e)) = *step else {
            unreachable!()
        };
        assert_eq!(od::find(e.index, e.sub), Ok(e), "{}", e.name);
        let master = Master {
            step: (0, s),
            ..m.clone()
        };
        let (_, req) = master.sdo_request().expect("a request");
        match (req, step) {
            (SdoRequest::Upload(a), Step::Read(e) | Step::Check(e)) => {
                assert_eq!(a, e.address())
            }
            (SdoRequest::Download(a, d), Step::Write(e)) => {
                assert_eq!(a, e.address());
                let v = e.decode_write(d.bytes()).expect("the drive accepts it");
                assert_eq!(Some(v), master.configured(e), "{}", e.name);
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
