//! Master and four drives in lockstep over an ideal in-memory bus.

use super::drive::{DriveCommand, DriveConfig, DriveNode, DriveSample, DriveState};
use super::master::{Master, MasterConfig, MasterFault, Phase};
use super::message::Message;
use super::nmt::NmtState;
use super::od::object;
use super::pdo::status;
use super::sdo::{abort, SdoData, SdoRequest, SdoResponse};
use super::{CanFrame, NodeId};
use std::vec::Vec;

fn n(i: u8) -> NodeId {
    NodeId::new(i).unwrap()
}

struct Bus {
    master: Master,
    drives: Vec<DriveNode>,
    log: Vec<CanFrame>,
    now: u64,
    /// Drives that are cut off the bus (their frames are lost both ways).
    cut: Vec<usize>,
    master_silent: bool,
    /// Applied to every frame a drive sends (a drive that misbehaves).
    rewrite: Option<fn(CanFrame) -> CanFrame>,
}

impl Bus {
    fn new() -> Self {
        Self::with(MasterConfig::default())
    }

    fn with(config: MasterConfig) -> Self {
        Bus {
            master: Master::new(config),
            drives: (1..=4)
                .map(|i| DriveNode::new(DriveConfig::new(n(i))))
                .collect(),
            log: Vec::new(),
            now: 0,
            cut: Vec::new(),
            master_silent: false,
            rewrite: None,
        }
    }

    fn sample(i: usize) -> DriveSample<f64> {
        DriveSample {
            position_m: 0.28 + 0.001 * i as f64,
            force_n: 10.0 * i as f64,
        }
    }

    /// Delivers `frames` from `src` (None = master) to everybody else,
    /// recursively, until the bus is quiet.
    fn deliver(&mut self, mut queue: Vec<(Option<usize>, CanFrame)>) {
        while !queue.is_empty() {
            let (src, mut f) = queue.remove(0);
            if let (Some(_), Some(r)) = (src, self.rewrite) {
                f = r(f);
            }
            if src.is_some_and(|s| self.cut.contains(&s)) || (src.is_none() && self.master_silent) {
                continue;
            }
            self.log.push(f);
            if src.is_some() {
                self.master.on_frame(&f, self.now);
            }
            for i in 0..4 {
                if Some(i) == src || self.cut.contains(&i) {
                    continue;
                }
                let mut sample = Self::sample(i);
                if let DriveCommand::Force(f) = self.drives[i].command::<f64>() {
                    // An ideal force loop: the load cell reads the setpoint.
                    sample.force_n = f;
                }
                let r = self.drives[i].on_frame(&f, self.now, &sample);
                assert_eq!(r.error, None, "drive {} on {f:?}", i + 1);
                queue.extend(r.frames.into_iter().map(|g| (Some(i), g)));
            }
        }
    }

    fn step_us(&mut self, dt: u64) {
        self.now += dt;
        let mut q = Vec::new();
        for i in 0..4 {
            q.extend(
                self.drives[i]
                    .poll::<CanFrame>(self.now)
                    .into_iter()
                    .map(|g| (Some(i), g)),
            );
        }
        let (out, _) = self.master.poll::<CanFrame>(self.now);
        q.extend(out.into_iter().map(|g| (None, g)));
        self.deliver(q);
    }

    fn run_until(&mut self, limit_us: u64, mut done: impl FnMut(&Bus) -> bool) {
        let end = self.now + limit_us;
        while self.now < end && !done(self) {
            self.step_us(100);
        }
    }

    fn bring_up(&mut self) {
        self.step_us(0);
        self.master.begin(self.now);
        self.run_until(1_000_000, |b| {
            matches!(b.master.phase(), Phase::Operational | Phase::Fault(_))
        });
        assert_eq!(self.master.phase(), Phase::Operational);
    }

    fn cycle(&mut self, forces: [f64; 4]) {
        let sync: CanFrame = self.master.sync(self.now).unwrap();
        self.deliver(std::vec![(None, sync)]);
        assert!(self.master.cycle_complete());
        let (sp, _) = self
            .master
            .setpoints::<CanFrame, f64>(&forces, self.now)
            .unwrap();
        self.deliver(sp.into_iter().map(|f| (None, f)).collect());
        self.step_us(1000);
    }
}

#[test]
fn bring_up_configures_every_drive_and_goes_operational() {
    let mut bus = Bus::new();
    bus.bring_up();
    for (i, d) in bus.drives.iter().enumerate() {
        assert_eq!(d.state(), DriveState::Operational);
        assert_eq!(d.heartbeat_ms(), 100);
        assert_eq!(bus.master.identities()[i].serial, 1001 + i as u32);
    }
    // Every frame on the bus decodes; the sequence starts with reset
    // communication, then four boot-ups, then SDO.
    let msgs: Vec<Message> = bus
        .log
        .iter()
        .map(|f| Message::decode(f).unwrap())
        .collect();
    let boot_ups = msgs
        .iter()
        .filter(|m| matches!(m, Message::Heartbeat(h) if h.state == NmtState::BootUp))
        .count();
    assert_eq!(
        boot_ups, 8,
        "power-on boot-up and the one after reset communication"
    );
    let sdo = msgs
        .iter()
        .filter(|m| matches!(m, Message::SdoRequest(..)))
        .count();
    // Per drive: 6 reads (vendor, product, serial, the error register,
    // two scales) and 4 writes (heartbeat period, consumer, force limit,
    // cycle period); the CiA 408 enabling: read 0x6041, write 0x6040,
    // read 0x6041 (ACTIVE at once).
    assert_eq!(sdo, 4 * (6 + 4 + 3));
}

#[test]
fn setpoints_reach_each_drive_and_feedback_echoes_the_counter() {
    // Drive 4 is saturated throughout: the sustained-saturation fault is off.
    let mut bus = Bus::with(MasterConfig {
        saturation_cycles: 0,
        ..MasterConfig::default()
    });
    bus.bring_up();
    for k in 0..300 {
        let f = k as f64;
        bus.cycle([f, -f, 2.0 * f, 5000.0]);
        let c = bus.master.current_counter().unwrap();
        assert_eq!(c as usize, (k % 240) + 1);
        for (i, fb) in bus.master.feedback().iter().enumerate() {
            let fb = fb.unwrap();
            assert_eq!(fb.counter, c);
            assert!((fb.position::<f64>() - Bus::sample(i).position_m).abs() < 1e-6);
        }
        let want = [f, -f, 2.0 * f, 1200.0];
        for (d, w) in bus.drives.iter().zip(want) {
            match d.command::<f64>() {
                DriveCommand::Force(x) => assert!((x - w).abs() < 0.051, "{x} vs {w}"),
                DriveCommand::Hold => panic!("drive holds"),
            }
        }
    }
    let s = bus.master.stats();
    assert_eq!(
        (s.syncs, s.complete_cycles, s.late_feedback, s.malformed),
        (300, 300, 0, 0)
    );
    // Drive 4's status reports the saturation from the second cycle on.
    let fb4 = bus.master.feedback()[3].unwrap();
    assert_eq!(fb4.status & status::LIMITED, 0, "master saturates first");
    assert_ne!(fb4.status & status::ENABLED, 0);
}

#[test]
fn missing_setpoints_make_the_drive_hold() {
    let mut bus = Bus::new();
    bus.bring_up();
    bus.cycle([1.0; 4]);
    for _ in 0..3 {
        let sync: CanFrame = bus.master.sync(bus.now).unwrap();
        bus.deliver(std::vec![(None, sync)]);
    }
    assert!(matches!(
        bus.drives[0].command::<f64>(),
        DriveCommand::Force(_)
    ));
    let sync: CanFrame = bus.master.sync(bus.now).unwrap();
    bus.deliver(std::vec![(None, sync)]);
    assert_eq!(bus.drives[0].command::<f64>(), DriveCommand::Hold);
    let sync: CanFrame = bus.master.sync(bus.now).unwrap();
    bus.deliver(std::vec![(None, sync)]);
    assert_ne!(bus.master.feedback()[0].unwrap().status & status::HOLD, 0);
}

#[test]
fn master_heartbeat_lost_sends_emcy_and_holds() {
    let mut bus = Bus::new();
    bus.bring_up();
    bus.cycle([1.0; 4]);
    bus.master_silent = true;
    let before = bus.log.len();
    bus.run_until(200_000, |b| {
        b.drives
            .iter()
            .all(|d| d.state() != DriveState::Operational)
    });
    for d in &bus.drives {
        assert_eq!(d.state(), DriveState::PreOperational);
        assert_eq!(d.command::<f64>(), DriveCommand::Hold);
    }
    let emcys = bus.log[before..]
        .iter()
        .filter(|f| matches!(Message::decode(*f), Ok(Message::Emcy(e)) if e.code == 0x8130))
        .count();
    assert_eq!(emcys, 4);
    // The master sees them leave Operational.
    assert!(matches!(bus.master.phase(), Phase::Fault(_)));
}

#[test]
fn a_silent_drive_is_a_master_fault() {
    let mut bus = Bus::new();
    bus.bring_up();
    bus.cut.push(2);
    bus.run_until(500_000, |b| matches!(b.master.phase(), Phase::Fault(_)));
    assert_eq!(
        bus.master.phase(),
        Phase::Fault(MasterFault::HeartbeatLost { node: n(3) })
    );
}

#[test]
fn shutdown_stops_all_drives() {
    let mut bus = Bus::new();
    bus.bring_up();
    bus.cycle([3.0; 4]);
    bus.master.shutdown(bus.now);
    bus.run_until(100_000, |b| b.master.phase() == Phase::Stopped);
    assert_eq!(bus.master.phase(), Phase::Stopped);
    assert!(!bus.master.stop_timed_out());
    for d in &bus.drives {
        assert_eq!(d.state(), DriveState::Stopped);
        assert_eq!(d.command::<f64>(), DriveCommand::Hold);
    }
}

#[test]
fn boot_timeout_names_the_missing_drive() {
    let mut bus = Bus::new();
    bus.cut.push(1);
    bus.step_us(0);
    bus.master.begin(0);
    bus.run_until(3_000_000, |b| matches!(b.master.phase(), Phase::Fault(_)));
    assert_eq!(
        bus.master.phase(),
        Phase::Fault(MasterFault::BootTimeout { missing: 0b0010 })
    );
}

fn sdo(d: &mut DriveNode, req: SdoRequest) -> SdoResponse {
    let f: CanFrame = req.encode(d.node()).unwrap();
    let r = d.on_frame(&f, 0, &Bus::sample(0));
    assert_eq!(r.frames.len(), 1);
    SdoResponse::decode(&r.frames[0]).unwrap()
}

#[test]
fn sdo_server_reads_writes_and_aborts() {
    let mut d = DriveNode::new(DriveConfig::new(n(2)));
    let _ = d.poll::<CanFrame>(0);
    let a = object::FORCE_LIMIT;
    assert_eq!(
        sdo(&mut d, SdoRequest::Upload(a)),
        SdoResponse::Upload(a, SdoData::u16(12000))
    );
    assert_eq!(
        sdo(&mut d, SdoRequest::Download(a, SdoData::u16(8000))),
        SdoResponse::Download(a)
    );
    assert_eq!(d.force_limit::<f64>(), 800.0);
    assert_eq!(
        sdo(&mut d, SdoRequest::Download(a, SdoData::u16(20001))),
        SdoResponse::Abort(a, abort::VALUE_RANGE)
    );
    assert_eq!(
        sdo(&mut d, SdoRequest::Download(a, SdoData::u32(100))),
        SdoResponse::Abort(a, abort::LENGTH_MISMATCH)
    );
    let v = object::VENDOR_ID;
    assert_eq!(
        sdo(&mut d, SdoRequest::Download(v, SdoData::u32(1))),
        SdoResponse::Abort(v, abort::READ_ONLY)
    );
    let x = super::sdo::ObjectAddress::new(0x6000, 0);
    assert_eq!(
        sdo(&mut d, SdoRequest::Upload(x)),
        SdoResponse::Abort(x, abort::NO_OBJECT)
    );
    let y = super::sdo::ObjectAddress::new(0x1018, 9);
    assert_eq!(
        sdo(&mut d, SdoRequest::Upload(y)),
        SdoResponse::Abort(y, abort::NO_SUBINDEX)
    );
    // Reset node restores the power-on force limit and sends a boot-up.
    let reset: CanFrame = super::nmt::Nmt {
        command: super::nmt::NmtCommand::ResetNode,
        target: Some(n(2)),
    }
    .encode()
    .unwrap();
    let r = d.on_frame(&reset, 0, &Bus::sample(0));
    assert!(r.frames.iter().any(
        |f| matches!(Message::decode(f), Ok(Message::Heartbeat(h)) if h.state == NmtState::BootUp)
    ));
    assert_eq!(d.force_limit::<f64>(), 1200.0);
    assert_eq!(d.state(), DriveState::PreOperational);
}

#[test]
fn pdos_are_ignored_outside_operational_and_malformed_setpoints_flagged() {
    let mut d = DriveNode::new(DriveConfig::new(n(1)));
    let _ = d.poll::<CanFrame>(0);
    let sync = CanFrame::standard(0x80, &[1]).unwrap();
    assert!(d.on_frame(&sync, 0, &Bus::sample(0)).frames.is_empty());
    let start = CanFrame::standard(0, &[1, 1]).unwrap();
    let _ = d.on_frame(&start, 0, &Bus::sample(0));
    assert_eq!(d.state(), DriveState::Operational);
    let bad = CanFrame::standard(0x200, &[0; 7]).unwrap();
    let r = d.on_frame(&bad, 0, &Bus::sample(0));
    assert!(r.error.unwrap().is_malformed());
    assert_eq!(d.command::<f64>(), DriveCommand::Hold);
    let out = d.poll::<CanFrame>(10);
    assert!(out
        .iter()
        .any(|f| matches!(Message::decode(f), Ok(Message::Emcy(e)) if e.code == 0x8210)));
    // Another node's NMT does not concern drive 1.
    let stop2 = CanFrame::standard(0, &[2, 2]).unwrap();
    let _ = d.on_frame(&stop2, 0, &Bus::sample(0));
    assert_eq!(d.state(), DriveState::Operational);
}

/// A SYNC without counter (CiA 301's default form, from a tool on the bus)
/// is answered by every drive with counter echo 0; the master, whose own
/// SYNCs carry a counter 1..=240, counts each such answer as out of order
/// and keeps the feedback of its own SYNC.
#[test]
fn a_sync_without_counter_is_answered_with_echo_0_which_the_master_refuses() {
    let mut bus = Bus::new();
    bus.bring_up();
    bus.cycle([0.0; 4]);
    let sync: CanFrame = bus.master.sync(bus.now).unwrap();
    assert_eq!(
        embedded_can::Frame::data(&sync).len(),
        1,
        "the master sends the counter form"
    );
    bus.deliver(std::vec![(None, sync)]);
    let c = bus.master.current_counter().unwrap();
    let before = bus.master.stats().out_of_order;
    let log = bus.log.len();
    let empty = CanFrame::standard(0x080, &[]).unwrap();
    bus.deliver(std::vec![(None, empty)]);
    let echoes: Vec<u8> = bus.log[log..]
        .iter()
        .filter_map(|f| match Message::decode(f) {
            Ok(Message::Feedback(fb)) => Some(fb.counter),
            _ => None,
        })
        .collect();
    assert_eq!(echoes, [0, 0, 0, 0]);
    assert_eq!(bus.master.stats().out_of_order, before + 4);
    for fb in bus.master.feedback() {
        assert_eq!(fb.unwrap().counter, c);
    }
}

/// A bring-up that fails after three drives went Operational (the fourth
/// cut off the bus once configured): state timeout, and every drive gets
/// an addressed NMT stop, so none stays Operational (issue 14: "three
/// drives stayed Operational").
#[test]
fn a_bring_up_failing_in_starting_stops_every_drive_it_started() {
    let mut bus = Bus::new();
    bus.step_us(0);
    bus.master.begin(bus.now);
    bus.run_until(1_000_000, |b| b.master.phase() == Phase::Starting);
    assert_eq!(bus.master.phase(), Phase::Starting);
    bus.cut.push(3);
    bus.run_until(200_000, |b| {
        (0..3).all(|i| b.drives[i].state() == DriveState::Operational)
    });
    assert!((0..3).all(|i| bus.drives[i].state() == DriveState::Operational));
    bus.run_until(2_000_000, |b| matches!(b.master.phase(), Phase::Fault(_)));
    assert_eq!(
        bus.master.phase(),
        Phase::Fault(MasterFault::StateTimeout { missing: 0b1000 })
    );
    bus.step_us(100);
    for i in 0..3 {
        assert_eq!(
            bus.drives[i].state(),
            DriveState::Stopped,
            "drive {}",
            i + 1
        );
    }
    for node in 1..=4u8 {
        let stop = bus.log.iter().any(|f| {
            Message::decode(f).is_ok_and(|m| {
                matches!(m, Message::Nmt(c)
                if c.command == super::nmt::NmtCommand::Stop && c.target == Some(n(node)))
            })
        });
        assert!(stop, "no NMT stop to node {node}");
    }
}

/// An SDO abort during configuration (the first drive refuses its force
/// limit): NMT stop to every drive, at once.
#[test]
fn an_sdo_abort_in_bring_up_stops_every_drive() {
    let mut bus = Bus::with(MasterConfig {
        // Beyond 0x2000's range the master saturates; a generic init SDO
        // the drive does not have is refused instead.
        setup: {
            let mut s = [super::master::DriveSetup::SHOULDER; 4];
            let _ = s[0].init.push(super::master::InitSdo {
                address: super::sdo::ObjectAddress::new(0x6100, 0),
                data: SdoData::u16(1),
            });
            s
        },
        ..MasterConfig::default()
    });
    bus.step_us(0);
    bus.master.begin(bus.now);
    bus.run_until(1_000_000, |b| matches!(b.master.phase(), Phase::Fault(_)));
    assert!(
        matches!(bus.master.phase(), Phase::Fault(MasterFault::SdoAbort { code, .. }) if code == abort::NO_OBJECT),
        "{:?}",
        bus.master.phase()
    );
    let before = bus.log.len();
    bus.step_us(100);
    let stops = bus.log[before..]
        .iter()
        .filter(|f| {
            Message::decode(*f).is_ok_and(|m| {
                matches!(m, Message::Nmt(c)
            if c.command == super::nmt::NmtCommand::Stop && c.target.is_some())
            })
        })
        .count();
    assert_eq!(stops, 4);
    assert!(bus.drives.iter().all(|d| d.state() == DriveState::Stopped));
}

/// Force (16 bits), position (32 bits), counter echo (8 bits): 7 bytes,
/// no status.
fn remapped() -> super::master::PdoSetup {
    use super::pdo_map::map_entry;
    let mut entries = [0u32; 8];
    entries[..3].copy_from_slice(&[
        map_entry(0x2006, 0, 16),
        map_entry(0x2004, 0, 32),
        map_entry(0x2003, 0, 8),
    ]);
    super::master::PdoSetup {
        cob_id: 0x182,
        transmission: 1,
        entries,
        count: 3,
    }
}

fn remap_config() -> MasterConfig {
    let mut c = MasterConfig::default();
    c.setup[1].tpdo = Some(remapped());
    c
}

/// Drive 2 re-mapped by the master: the SDOs on the bus are CiA 301's
/// (§7.2.4.3.3 expedited download `0x23` 4 bytes / `0x2F` 1 byte, upload
/// `0x40`; §7.5.2.35-38 the procedure), the drive then sends 7-byte
/// feedback, and the master decodes it to the drive's sample.
#[test]
fn a_remapped_tpdo_is_configured_by_cia301_sdos_and_decoded() {
    let mut bus = Bus::with(remap_config());
    bus.bring_up();
    let to2: Vec<[u8; 8]> = bus
        .log
        .iter()
        .filter(|f| {
            embedded_can::Frame::id(*f)
                == embedded_can::Id::Standard(embedded_can::StandardId::new(0x602).unwrap())
        })
        .map(|f| {
            let mut b = [0u8; 8];
            b.copy_from_slice(embedded_can::Frame::data(f));
            b
        })
        .filter(|b| matches!((b[1], b[2]), (0x00, 0x18) | (0x00, 0x1A)))
        .collect();
    let want: [[u8; 8]; 12] = [
        [0x23, 0x00, 0x18, 0x01, 0x82, 0x01, 0x00, 0x80], // COB-ID 0x80000182
        [0x2F, 0x00, 0x1A, 0x00, 0, 0, 0, 0],             // 0x1A00:00 = 0
        [0x23, 0x00, 0x1A, 0x01, 0x10, 0x00, 0x06, 0x20], // 0x20060010
        [0x23, 0x00, 0x1A, 0x02, 0x20, 0x00, 0x04, 0x20], // 0x20040020
        [0x23, 0x00, 0x1A, 0x03, 0x08, 0x00, 0x03, 0x20], // 0x20030008
        [0x2F, 0x00, 0x1A, 0x00, 3, 0, 0, 0],             // 0x1A00:00 = 3
        [0x2F, 0x00, 0x18, 0x02, 1, 0, 0, 0],             // transmission type 1
        [0x23, 0x00, 0x18, 0x01, 0x82, 0x01, 0x00, 0x00], // COB-ID 0x182
        [0x40, 0x00, 0x1A, 0x00, 0, 0, 0, 0],
        [0x40, 0x00, 0x1A, 0x01, 0, 0, 0, 0],
        [0x40, 0x00, 0x1A, 0x02, 0, 0, 0, 0],
        [0x40, 0x00, 0x1A, 0x03, 0, 0, 0, 0],
    ];
    assert_eq!(to2, want);
    // Nobody else was re-mapped.
    for id in [0x601u16, 0x603, 0x604] {
        assert!(!bus.log.iter().any(|f| {
            let d = embedded_can::Frame::data(f);
            embedded_can::Frame::id(f)
                == embedded_can::Id::Standard(embedded_can::StandardId::new(id).unwrap())
                && d[2] == 0x1A
        }));
    }
    bus.cycle([100.0, -200.0, 300.0, 0.0]);
    bus.cycle([100.0, -200.0, 300.0, 0.0]);
    let fb2: Vec<&CanFrame> = bus
        .log
        .iter()
        .filter(|f| {
            embedded_can::Frame::id(*f)
                == embedded_can::Id::Standard(embedded_can::StandardId::new(0x182).unwrap())
        })
        .collect();
    assert!(fb2.len() >= 2);
    assert!(fb2.iter().all(|f| embedded_can::Frame::data(*f).len() == 7));
    let fb = bus.master.feedback()[1].expect("drive 2 feedback");
    // Drive 2's sample: 0.281 m, and the ideal force loop reads back the
    // setpoint -200 N.
    assert_eq!(fb.position_raw, 281_000);
    assert_eq!(fb.force_raw, -2000);
    // The bytes: force -2000 = 0xF830 LE first, then 281000 = 0x000449A8
    // LE, then the echo.
    let d = embedded_can::Frame::data(*fb2.last().unwrap());
    assert_eq!(&d[..6], &[0x30, 0xF8, 0xA8, 0x49, 0x04, 0x00]);
    assert_eq!(d[6], fb.counter);
    assert_eq!(bus.master.phase(), Phase::Operational);
    let fb1 = bus.master.feedback()[0].expect("drive 1 feedback");
    assert_eq!(fb1.position_raw, 280_000);
}

/// A drive that reads back another mapping entry than was written: the
/// bring-up fails naming node, object and both values; NMT stop to all.
#[test]
fn a_pdo_readback_mismatch_fails_bring_up_and_stops_every_drive() {
    let mut bus = Bus::with(remap_config());
    // Drive 2's upload answer of 0x1A00:02 says 20 bits instead of 32.
    bus.rewrite = Some(|f| {
        let d = embedded_can::Frame::data(&f);
        if embedded_can::Frame::id(&f)
            == embedded_can::Id::Standard(embedded_can::StandardId::new(0x582).unwrap())
            && d[..4] == [0x43, 0x00, 0x1A, 0x02]
        {
            let mut b = [0u8; 8];
            b.copy_from_slice(d);
            b[4] = 0x14;
            return <CanFrame as embedded_can::Frame>::new(
                embedded_can::StandardId::new(0x582).unwrap(),
                &b,
            )
            .unwrap();
        }
        f
    });
    bus.step_us(0);
    bus.master.begin(bus.now);
    bus.run_until(1_000_000, |b| matches!(b.master.phase(), Phase::Fault(_)));
    assert_eq!(
        bus.master.phase(),
        Phase::Fault(MasterFault::PdoMismatch {
            node: n(2),
            address: super::sdo::ObjectAddress::new(0x1A00, 2),
            expected: 0x2004_0020,
            read: 0x2004_0014,
        })
    );
    bus.step_us(100);
    assert!(bus.drives.iter().all(|d| d.state() == DriveState::Stopped));
}

/// A drive that keeps an error from the last run (its error register's
/// generic bit, set by a malformed setpoint frame and kept over reset
/// communication, CiA 301 §7.5.2.2): the next bring-up reads `0x1001`,
/// refuses naming the drive and the register, and stops every drive.
#[test]
fn a_drive_with_an_error_in_its_register_is_refused_at_bring_up() {
    let mut bus = Bus::new();
    bus.bring_up();
    bus.cycle([0.0; 4]);
    // Too short for drive 2's mapping: ignored, EMCY 0x8210, register bit 0.
    let short = CanFrame::standard(0x200, &[0, 0]).unwrap();
    let r = bus.drives[1].on_frame(&short, bus.now, &Bus::sample(1));
    assert!(r.error.is_some());
    bus.cycle([0.0; 4]);
    bus.log.clear();
    bus.master.begin(bus.now);
    bus.run_until(1_000_000, |b| matches!(b.master.phase(), Phase::Fault(_)));
    assert_eq!(
        bus.master.phase(),
        Phase::Fault(MasterFault::ErrorRegister {
            node: n(2),
            value: crate::emcy::register::GENERIC
        })
    );
    bus.step_us(1000);
    for i in 1..=4u8 {
        let stop = CanFrame::standard(0x000, &[0x02, i]).unwrap();
        assert!(bus.log.contains(&stop), "NMT stop to {i}");
    }
}

/// The fast feedback path ([`Master::on_frame`] for a power-on TPDO1)
/// against the general path (the same master with it off) and an
/// independent decoding of each frame: 20,000 random frames (seed
/// 0x5eed_f00d), most of them TPDO1 of the four drives with random
/// lengths, remote flags, counters (current, recent or any) and fields
/// (forces also out of range), the rest random identifiers; after each,
/// the event, the feedback, the stats and the phase must agree, and a
/// frame that the reference decodes as the drive's first valid feedback
/// of the cycle must be stored exactly as decoded.
#[test]
fn fast_feedback_is_the_general_path() {
    use embedded_can::{Frame, StandardId};
    let mut bus = Bus::new();
    bus.bring_up();
    for _ in 0..3 {
        bus.cycle([10.0, 20.0, 30.0, 40.0]);
    }
    let mut fast = bus.master.clone();
    let mut slow = bus.master.clone().without_fast_path();
    let mut state = 0x5eed_f00du64;
    let mut next = move || {
        // xorshift64*
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 32
    };
    let mut now = bus.now;
    let mut stored = 0;
    for k in 0..20_000u32 {
        if k % 8 == 0 {
            now += 1000;
            let a: Option<CanFrame> = fast.sync(now);
            let b: Option<CanFrame> = slow.sync(now);
            assert_eq!(a, b, "frame {k}");
        }
        let r = next();
        let id = if r % 10 < 8 {
            0x180 + (r >> 8) as u16 % 6
        } else {
            (r >> 8) as u16 & 0x7FF
        };
        let len = if next() % 4 == 0 {
            next() as usize % 9
        } else {
            6
        };
        let mut data = [0u8; 8];
        for b in data.iter_mut() {
            *b = next() as u8;
        }
        let cur = fast.current_counter().unwrap_or(0);
        data[0] = match next() % 4 {
            0 | 1 => cur,
            2 => cur.wrapping_sub(1 + next() as u8 % 3),
            _ => data[0],
        };
        if next() % 2 == 0 {
            // Mostly forces in range.
            let f = ((next() % 40_001) as i32 - 20_000) as i16;
            data[4..6].copy_from_slice(&f.to_le_bytes());
        }
        let sid = StandardId::new(id).unwrap();
        let frame = if next() % 20 == 0 {
            CanFrame::new_remote(sid, len).unwrap()
        } else {
            CanFrame::new(sid, &data[..len]).unwrap()
        };
        let first = fast.feedback();
        let before = (0..4).map(|i| first[i].is_some()).collect::<Vec<_>>();
        let ea = fast.on_frame(&frame, now);
        let eb = slow.on_frame(&frame, now);
        assert_eq!(ea, eb, "frame {k}: {frame:?}");
        assert_eq!(fast.feedback(), slow.feedback(), "frame {k}");
        assert_eq!(fast.stats(), slow.stats(), "frame {k}");
        assert_eq!(fast.phase(), slow.phase(), "frame {k}");
        // The reference decoding: bytes to fields by hand.
        let node = id.wrapping_sub(0x180);
        let force = i16::from_le_bytes([data[4], data[5]]);
        let valid = (1..=4).contains(&node)
            && !frame.is_remote_frame()
            && len == 6
            && data[0] == cur
            && cur != 0
            && force.unsigned_abs() <= 20_000
            && fast.phase() == Phase::Operational;
        let i = node.wrapping_sub(1) as usize;
        if valid && !before[i] {
            let fb = fast.feedback()[i].expect("stored");
            assert_eq!(fb.node, n(node as u8));
            assert_eq!(fb.counter, data[0]);
            let pos = u32::from(data[1]) | u32::from(data[2]) << 8 | u32::from(data[3] & 0xF) << 16;
            assert_eq!(fb.position_raw, pos, "frame {k}");
            assert_eq!(fb.status, data[3] >> 4, "frame {k}");
            assert_eq!(fb.force_raw, force, "frame {k}");
            stored += 1;
        }
        if fast.phase() != Phase::Operational {
            // A fault (e.g. two different frames of one drive): start again
            // from the operational master.
            fast = bus.master.clone();
            slow = bus.master.clone().without_fast_path();
            now = bus.now;
        }
    }
    assert!(stored > 500, "only {stored} frames stored");
}
