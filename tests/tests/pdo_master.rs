//! The master re-maps the drives' feedback TPDO from the bus file
//! (`[drive.tpdo]`) and runs through that mapping: simulated drives on the
//! in-process bus, lockstep. The frames checked are the ones on the bus
//! (an endpoint of the test records them).

use embedded_can::Frame;
use shoulder_bus::master_loop::{run_loop_with_clock, LoopConfig, LoopError, LoopReport};
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::{Received, Transport};
use shoulder_core::control::{ControlLaw, FkMethod};
use shoulder_params::bus::{BusConfig, DEFAULT_BUS_TOML};
use shoulder_params::Params;
use shoulder_sim::drives::SimDrive;
use shoulder_sim::model::{ShoulderModel, Tracking};
use std::path::Path;
use std::time::Duration;

const RATE: f64 = 500.0;

/// Force (16 bits), position (32 bits), counter echo (8 bits): 7 bytes,
/// no status.
const TPDO: &str = "[drive.tpdo]\nmap = [ { index = 0x2006, bits = 16 }, \
    { index = 0x2004, bits = 32 }, { index = 0x2003, bits = 8 } ]\n";

/// The default bus file with [`TPDO`] for every drive.
fn remapped_file() -> String {
    let mut text = DEFAULT_BUS_TOML.to_string();
    for n in 1..=4 {
        let at = format!("product_code = 0x00000408\n\n[[drive]]\nnode = {}", n + 1);
        if n < 4 {
            assert!(text.contains(&at), "{at}");
            text = text.replacen(
                &at,
                &format!(
                    "product_code = 0x00000408\n{TPDO}\n[[drive]]\nnode = {}",
                    n + 1
                ),
                1,
            );
        } else {
            text.push_str(TPDO);
        }
    }
    text
}

type Frames = Vec<(u16, Vec<u8>)>;

/// The whole sample trajectory in lockstep with this bus file: the loop's
/// result, the largest pose error (rad), the frames on the bus.
fn run(bus_toml: &str) -> (Result<LoopReport, LoopError>, f64, Frames) {
    let params = Params::default();
    let bus_file = BusConfig::parse(bus_toml, Path::new("test.toml")).expect("bus file");
    let bus = VirtualBus::new();
    let mut spy = bus.endpoint();
    let mut lb = shoulder_sim::lockstep::shoulder_with(&bus, &params, [SimDrive::default(); 4])
        .expect("sim");
    let model = ShoulderModel::from_params(&params).expect("model");
    let controller = model
        .controller(ControlLaw::ComputedTorque, FkMethod::ClosedForm, RATE)
        .expect("controller");
    let trajectory = model.sample_trajectory().expect("trajectory");
    let mut ctl = Tracking::new(controller, trajectory, 0.0, false);
    let mut config = LoopConfig::at_rate(RATE).with_force_limit(model.plant.force_limit);
    bus_file.apply(&mut config.master);
    let clock = lb.clock();
    let r = run_loop_with_clock(&mut lb, &mut ctl, &config, clock);
    lb.idle(Duration::from_millis(50)).expect("idle");
    let mut frames = Vec::new();
    while let Ok(Some(rx)) = spy.recv(Duration::ZERO) {
        if let Received::Frame(f) = rx {
            if let embedded_can::Id::Standard(s) = f.frame.id() {
                frames.push((s.as_raw(), f.frame.data().to_vec()));
            }
        }
    }
    (r, ctl.max_error, frames)
}

/// Every drive re-mapped by the bus file alone: the bring-up writes
/// CiA 301's frames, the drives send 7-byte feedback, and the run tracks
/// the trajectory as the default layout's run does.
#[test]
fn drives_remapped_by_the_bus_file_run_and_track_as_the_default_layout() {
    let (r0, err0, _) = run(DEFAULT_BUS_TOML);
    let rep0 = r0.expect("default run");
    let (r1, err1, frames) = run(&remapped_file());
    let rep1 = r1.expect("remapped run");
    assert_eq!(rep1.stopped_early, None, "{:?}", rep1.fault);
    eprintln!(
        "bring-up {:.4} s (default {:.4} s); max pose error {err1:.3e} rad (default {err0:.3e}); cycles {} / {}",
        rep1.bring_up_s, rep0.bring_up_s, rep1.cycles, rep0.cycles
    );
    assert_eq!(rep1.cycles, rep0.cycles);
    // Same sensors, same quantisation (the 32-bit position carries the
    // same µm). The runs are not identical: the re-mapping makes the
    // bring-up 24 ms longer (12 more SDOs per drive), so the control starts
    // at another phase of the heartbeats and of the plant held by the
    // drives (measured: 1.712e-4 against 1.826e-4 rad, 6 %). Within 10 %:
    // a wrong decoding (a field shifted, a sign lost) breaks the tracking
    // by orders of magnitude or stops the run.
    assert!(err0 > 0.0);
    assert!((err1 - err0).abs() <= 0.10 * err0, "{err1} vs {err0}");
    // The re-mapping of node 3, as CiA 301 frames it (§7.2.4.3.3:
    // expedited download 0x23 = 4 bytes, 0x2F = 1 byte; upload 0x40;
    // §7.5.2.35-38 the order) and the drive's answers (0x60; 0x4F / 0x43).
    let to3: Vec<&[u8]> = frames
        .iter()
        .filter(|(id, d)| *id == 0x603 && (d[2] == 0x18 || d[2] == 0x1A))
        .map(|(_, d)| d.as_slice())
        .collect();
    let want: [&[u8]; 12] = [
        &[0x23, 0x00, 0x18, 0x01, 0x83, 0x01, 0x00, 0x80],
        &[0x2F, 0x00, 0x1A, 0x00, 0, 0, 0, 0],
        &[0x23, 0x00, 0x1A, 0x01, 0x10, 0x00, 0x06, 0x20],
        &[0x23, 0x00, 0x1A, 0x02, 0x20, 0x00, 0x04, 0x20],
        &[0x23, 0x00, 0x1A, 0x03, 0x08, 0x00, 0x03, 0x20],
        &[0x2F, 0x00, 0x1A, 0x00, 3, 0, 0, 0],
        &[0x2F, 0x00, 0x18, 0x02, 1, 0, 0, 0],
        &[0x23, 0x00, 0x18, 0x01, 0x83, 0x01, 0x00, 0x00],
        &[0x40, 0x00, 0x1A, 0x00, 0, 0, 0, 0],
        &[0x40, 0x00, 0x1A, 0x01, 0, 0, 0, 0],
        &[0x40, 0x00, 0x1A, 0x02, 0, 0, 0, 0],
        &[0x40, 0x00, 0x1A, 0x03, 0, 0, 0, 0],
    ];
    assert_eq!(to3, want);
    let from3: Vec<&[u8]> = frames
        .iter()
        .filter(|(id, d)| *id == 0x583 && (d[2] == 0x18 || d[2] == 0x1A))
        .map(|(_, d)| d.as_slice())
        .collect();
    assert_eq!(from3.len(), 12);
    assert!(from3[..8].iter().all(|d| d[0] == 0x60));
    assert_eq!(from3[8], &[0x4F, 0x00, 0x1A, 0x00, 3, 0, 0, 0]);
    assert_eq!(from3[10], &[0x43, 0x00, 0x1A, 0x02, 0x20, 0x00, 0x04, 0x20]);
    // Every feedback frame is 7 bytes; its last byte is the counter echo
    // of a SYNC (0x080, counter in byte 0) sent before it.
    let fb: Vec<&Vec<u8>> = frames
        .iter()
        .filter(|(id, _)| (0x181..=0x184).contains(id))
        .map(|(_, d)| d)
        .collect();
    assert!(
        fb.len() as u64 >= 4 * rep1.cycles - 4,
        "{} feedback",
        fb.len()
    );
    assert!(fb.iter().all(|d| d.len() == 7));
}
