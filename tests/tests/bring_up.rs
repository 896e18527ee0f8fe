//! Bring-up against the simulated drives on the in-process bus, in
//! lockstep (deterministic), configured by bus files: an identity that
//! differs from the configuration, an EMCY during bring-up, a drive
//! without the manufacturer objects (refused as "shoulder", brought up and
//! run as "generic"). Every check reads the frames that were on the bus
//! (an endpoint of its own records them), not the master's intentions.

use embedded_can::Frame;
use shoulder_bus::master_loop::{
    run_loop_with_clock, ControlError, CycleController, LoopConfig, LoopError, LoopReport,
};
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::{Received, Transport};
use shoulder_canopen::drive::{Identity, SIM_VENDOR_ID};
use shoulder_canopen::master::MasterFault;
use shoulder_canopen::sdo::{abort, ObjectAddress};
use shoulder_core::control::{ControlLaw, FkMethod};
use shoulder_params::bus::{BusConfig, DEFAULT_BUS_TOML};
use shoulder_params::Params;
use shoulder_sim::drives::SimDrive;
use shoulder_sim::model::{ShoulderModel, Tracking};
use std::path::Path;
use std::time::Duration;

const RATE: f64 = 500.0;

/// The tracking controller, for `duration` s.
struct Short {
    inner: Tracking,
    duration: f64,
}

impl CycleController for Short {
    fn duration(&self) -> f64 {
        self.duration
    }
    fn update(&mut self, t: f64, l: &[f64; 4], f: &[f64; 4]) -> Result<[f64; 4], ControlError> {
        self.inner.update(t, l, f)
    }
    fn missed_cycle(&mut self) {
        self.inner.missed_cycle()
    }
    fn hold_forces(&self) -> Option<[f64; 4]> {
        self.inner.hold_forces()
    }
}

/// The frames on the bus: (identifier, data).
type Frames = Vec<(u16, Vec<u8>)>;

/// One lockstep run of `duration` s with these drives and this bus file:
/// the loop's result and every frame on the bus (id, data).
fn run(
    drives: [SimDrive; 4],
    bus_toml: &str,
    duration: f64,
) -> (Result<LoopReport, LoopError>, Frames) {
    let params = Params::default();
    let bus_file = BusConfig::parse(bus_toml, Path::new("test.toml")).expect("bus file");
    let bus = VirtualBus::new();
    let mut spy = bus.endpoint();
    let mut lb = shoulder_sim::lockstep::shoulder_with(&bus, &params, drives).expect("sim");
    let model = ShoulderModel::from_params(&params).expect("model");
    let controller = model
        .controller(ControlLaw::ComputedTorque, FkMethod::ClosedForm, RATE)
        .expect("controller");
    let trajectory = model.sample_trajectory().expect("trajectory");
    let mut ctl = Short {
        inner: Tracking::new(controller, trajectory, 0.0, false),
        duration,
    };
    let mut config = LoopConfig::at_rate(RATE).with_force_limit(model.plant.force_limit);
    bus_file.apply(&mut config.master);
    let clock = lb.clock();
    let r = run_loop_with_clock(&mut lb, &mut ctl, &config, clock);
    // Let the drives answer the last frames.
    lb.idle(Duration::from_millis(50)).expect("idle");
    let mut frames = Vec::new();
    while let Ok(Some(rx)) = spy.recv(Duration::ZERO) {
        if let Received::Frame(f) = rx {
            let id = match f.frame.id() {
                embedded_can::Id::Standard(s) => s.as_raw(),
                embedded_can::Id::Extended(_) => continue,
            };
            frames.push((id, f.frame.data().to_vec()));
        }
    }
    (r, frames)
}

/// Index of the first NMT command `cmd` addressed to `node` (or to all).
fn nmt(frames: &[(u16, Vec<u8>)], cmd: u8, node: u8) -> Option<usize> {
    frames
        .iter()
        .position(|(id, d)| *id == 0 && d.len() == 2 && d[0] == cmd && (d[1] == node || d[1] == 0))
}

/// Every drive got an NMT stop after its last NMT start (if it got one),
/// and the drives' last heartbeats say Stopped (0x04) or at most
/// pre-operational: none was left Operational.
fn assert_all_stopped(frames: &[(u16, Vec<u8>)]) {
    for n in 1..=4u8 {
        let stop = frames
            .iter()
            .rposition(|(id, d)| *id == 0 && d == &[0x02, n])
            .unwrap_or_else(|| panic!("no NMT stop addressed to node {n}"));
        if let Some(start) = frames.iter().rposition(|(id, d)| {
            *id == 0 && d.len() == 2 && d[0] == 0x01 && (d[1] == n || d[1] == 0)
        }) {
            assert!(stop > start, "node {n}: NMT stop before its start");
        }
        let last_hb = frames
            .iter()
            .rev()
            .find(|(id, _)| *id == 0x700 + u16::from(n))
            .map(|(_, d)| d[0]);
        assert_ne!(last_hb, Some(0x05), "node {n} left Operational");
    }
}

fn bring_up_error(r: Result<LoopReport, LoopError>) -> (MasterFault, String) {
    match r {
        Err(e @ LoopError::BringUp(f)) => (f, e.to_string()),
        Err(e) => panic!("other error: {e}"),
        Ok(rep) => panic!("bring-up passed: {:?}", rep.stopped_early),
    }
}

#[test]
fn a_wrong_vendor_id_is_refused_naming_node_object_and_values_and_every_drive_is_stopped() {
    let mut drives = [SimDrive::default(); 4];
    drives[2].identity = Some(Identity {
        vendor: 0x0000_1234,
        ..Identity::default()
    });
    let (r, frames) = run(drives, DEFAULT_BUS_TOML, 1.0);
    let (f, text) = bring_up_error(r);
    assert_eq!(
        f,
        MasterFault::IdentityMismatch {
            node: shoulder_canopen::NodeId::new(3).unwrap(),
            address: ObjectAddress::new(0x1018, 1),
            expected: SIM_VENDOR_ID,
            read: 0x1234,
        }
    );
    for want in ["drive 3", "0x1018:01", "0x00001234", "0x0053484C"] {
        assert!(text.contains(want), "{want} not in {text:?}");
    }
    assert_all_stopped(&frames);
    // Nothing was started, nothing was commanded.
    assert_eq!(nmt(&frames, 0x01, 1), None, "NMT start sent");
    assert!(!frames.iter().any(|(id, _)| *id == 0x200), "setpoints sent");
}

#[test]
fn a_wrong_product_code_is_refused_too_and_a_zero_in_the_file_is_not_checked() {
    let mut drives = [SimDrive::default(); 4];
    drives[0].identity = Some(Identity {
        product: 0x999,
        ..Identity::default()
    });
    let (r, frames) = run(drives, DEFAULT_BUS_TOML, 1.0);
    let (f, _) = bring_up_error(r);
    assert!(matches!(
        f,
        MasterFault::IdentityMismatch {
            read: 0x999,
            expected: 0x408,
            ..
        }
    ));
    assert_all_stopped(&frames);
    // The same drive with product_code = 0 in the file: not checked.
    let text = DEFAULT_BUS_TOML.replacen("product_code = 0x00000408", "product_code = 0", 1);
    let (r, _) = run(drives, &text, 0.1);
    let rep = r.expect("brought up");
    assert_eq!(rep.stopped_early, None);
}

#[test]
fn an_emcy_during_bring_up_is_refused_and_every_drive_is_stopped() {
    let mut drives = [SimDrive::default(); 4];
    drives[1].emcy_at_boot = Some(0x5000);
    let (r, frames) = run(drives, DEFAULT_BUS_TOML, 1.0);
    let (f, text) = bring_up_error(r);
    assert_eq!(
        f,
        MasterFault::BringUpEmcy {
            node: shoulder_canopen::NodeId::new(2).unwrap(),
            code: 0x5000
        }
    );
    assert!(
        text.contains("EMCY 0x5000") && text.contains("drive 2"),
        "{text}"
    );
    // The EMCY really was on the bus before the stop.
    let emcy = frames
        .iter()
        .position(|(id, d)| *id == 0x082 && d[..2] == [0x00, 0x50])
        .expect("EMCY on the bus");
    assert!(nmt(&frames, 0x02, 2).expect("stop") > emcy);
    assert_all_stopped(&frames);
}

#[test]
fn a_drive_without_0x2000_configured_as_shoulder_is_refused_and_every_drive_is_stopped() {
    let mut drives = [SimDrive::default(); 4];
    drives[3].generic = true;
    let (r, frames) = run(drives, DEFAULT_BUS_TOML, 1.0);
    let (f, text) = bring_up_error(r);
    assert!(
        matches!(f, MasterFault::SdoAbort { address, code, .. }
            if address == ObjectAddress::new(0x2001, 1) && code == abort::NO_OBJECT),
        "{f:?}"
    );
    assert!(
        text.contains("drive 4") && text.contains("0x2001:01"),
        "{text}"
    );
    assert_all_stopped(&frames);
}

#[test]
fn a_drive_without_0x2000_configured_as_generic_is_brought_up_and_run() {
    let mut drives = [SimDrive::default(); 4];
    drives[3].generic = true;
    // The fourth [[drive]] table says generic.
    let mut parts: Vec<&str> = DEFAULT_BUS_TOML.split("[[drive]]").collect();
    let last = parts
        .pop()
        .unwrap()
        .replacen("\"shoulder\"", "\"generic\"", 1);
    let text = parts.join("[[drive]]") + "[[drive]]" + &last;
    let (r, frames) = run(drives, &text, 1.0);
    let rep = r.expect("brought up");
    assert_eq!(rep.stopped_early, None, "{:?}", rep.fault);
    assert!(rep.cycles >= 490, "{} cycles", rep.cycles);
    // No SDO to node 4 touched 0x2000..0x2001; node 1 got both.
    let sdo_index = |node: u16| -> Vec<u16> {
        frames
            .iter()
            .filter(|(id, d)| *id == 0x600 + node && d.len() == 8)
            .map(|(_, d)| u16::from_le_bytes([d[1], d[2]]))
            .collect()
    };
    assert!(
        sdo_index(4).iter().all(|i| *i < 0x2000),
        "{:x?}",
        sdo_index(4)
    );
    assert!(sdo_index(4).contains(&0x1006));
    assert!(sdo_index(1).contains(&0x2000) && sdo_index(1).contains(&0x2001));
    // Node 4's feedback arrived all along, and it was stopped at the end.
    let fb4 = frames.iter().filter(|(id, _)| *id == 0x184).count() as u64;
    assert!(fb4 + 2 >= rep.cycles, "{fb4} feedback of {}", rep.cycles);
    assert!(nmt(&frames, 0x02, 4).is_some());
}

#[test]
fn init_sdos_of_the_bus_file_are_written_in_order_after_the_masters_own() {
    let text = DEFAULT_BUS_TOML.replacen(
        "product_code = 0x00000408",
        "product_code = 0x00000408\nsdo = [ { index = 0x1029, sub = 1, type = \"u8\", value = 1 }, { index = 0x2000, type = \"u16\", value = 9000 } ]",
        1,
    );
    let (r, frames) = run([SimDrive::default(); 4], &text, 0.1);
    r.expect("brought up");
    let to1: Vec<&Vec<u8>> = frames
        .iter()
        .filter(|(id, _)| *id == 0x601)
        .map(|(_, d)| d)
        .collect();
    let pos = |bytes: &[u8]| to1.iter().position(|d| d.as_slice() == bytes);
    // CiA 301 expedited download: 0x2F one byte, 0x2B two bytes.
    let e1029 = pos(&[0x2F, 0x29, 0x10, 0x01, 0x01, 0, 0, 0]).expect("0x1029:01 written");
    let e2000 = pos(&[0x2B, 0x00, 0x20, 0x00, 0x28, 0x23, 0, 0]).expect("0x2000 = 9000 written");
    let own = pos(&[0x23, 0x06, 0x10, 0x00]).or_else(|| {
        to1.iter()
            .position(|d| d[1..4] == [0x06, 0x10, 0x00] && d[0] & 0xE0 == 0x20)
    });
    let own = own.expect("0x1006 written");
    assert!(own < e1029 && e1029 < e2000);
    // The drive answered each write (download response 0x60).
    let answers = frames
        .iter()
        .filter(|(id, d)| *id == 0x581 && d[0] == 0x60 && d[1..4] == [0x29, 0x10, 0x01])
        .count();
    assert_eq!(answers, 1);
}

#[test]
fn the_built_in_default_is_can_bus_toml() {
    let built_in = BusConfig::load_or_default(None).expect("default");
    let file = BusConfig::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../can/bus.toml"))
        .expect("can/bus.toml");
    assert_eq!(built_in, file);
    let mut m = LoopConfig::at_rate(RATE).master;
    let before = m;
    file.apply(&mut m);
    assert_eq!(m, before, "can/bus.toml changes the master's defaults");
}

/// The force-tracking threshold has its margin: on the whole sample
/// trajectory (lockstep, 500 Hz) the largest |measured − commanded| force
/// of a drive following its setpoints stays below a fifth of
/// `FORCE_ERROR_RAW` (docs/reliability.md), and the run reports no HOLD,
/// no FAULT and reads every safety object back as written.
#[test]
fn the_whole_sample_trajectory_stays_far_below_the_force_tracking_threshold() {
    let (r, frames) = run([SimDrive::default(); 4], DEFAULT_BUS_TOML, 8.5);
    let rep = r.expect("run");
    assert_eq!(rep.stopped_early, None, "{:?}", rep.fault);
    let s = rep.master_stats;
    eprintln!(
        "max force error {:.1} N, readbacks {}, timeouts {}, hold {}, fault {}, limited {}",
        f64::from(s.max_force_error_raw) * 0.1,
        s.readbacks,
        s.readback_timeouts,
        s.hold_reports,
        s.fault_reports,
        s.limited
    );
    assert!(
        u32::from(s.max_force_error_raw) * 5 < u32::from(shoulder_canopen::master::FORCE_ERROR_RAW),
        "{}",
        s.max_force_error_raw
    );
    assert_eq!(
        (s.hold_reports, s.fault_reports, s.readback_timeouts),
        (0, 0, 0)
    );
    // One read-back every 20 cycles, each answered.
    assert!(
        s.readbacks + 1 >= rep.cycles / 20,
        "{} of {}",
        s.readbacks,
        rep.cycles
    );
    let requests = frames
        .iter()
        .filter(|(id, d)| (0x601..=0x604).contains(id) && d[0] == 0x40)
        .count() as u64;
    // 4 identity/scale reads x 4 drives at bring-up... plus the read-backs.
    assert!(requests >= s.readbacks, "{requests}");
}
