//! `firmware-sim can`: the firmware's controller as the controller node on
//! the in-process virtual bus, against the simulated shoulder, in real
//! time. Checked against truth the bus loop does not produce itself: the
//! plant's true angles at the end (from the simulation) against the
//! trajectory, and the lockstep run of the same setup (`firmware_sim::run`).

use firmware_sim::{can_node, Precision, Setup};
use shoulder_core::control::ControlLaw;
use shoulder_core::{trajectory, Geometry};
use shoulder_host::can::virtual_bus::VirtualBus;
use shoulder_host::cli::can_shoulder::VirtualSim;
use shoulder_host::master_loop::LoopConfig;
use shoulder_host::Params;
use std::process::Command;

const RATE_HZ: f64 = 500.0;
const DURATION_S: f64 = 3.0;

fn setup(params: &Params, realtime: bool) -> Setup {
    let mut controller = params.controller_params::<f64>();
    controller.period = 1.0 / RATE_HZ;
    controller.law = ControlLaw::ComputedTorque;
    Setup {
        geometry: params.geometry.to_core(),
        dynamics: params.dynamics.to_core(),
        model_error: params.control.model_error,
        plant: params.plant_params(),
        controller,
        precision: Precision::F32,
        realtime,
        duration: DURATION_S,
    }
}

#[test]
fn the_firmware_controller_tracks_over_the_virtual_bus() {
    let params = Params::default();
    let geometry = Geometry::<f64>::new(&params.geometry.to_core()).unwrap();
    let traj = trajectory::sample(&geometry).unwrap();
    let lockstep = firmware_sim::run(&setup(&params, false), &traj, &mut |_| {}).unwrap();

    let bus = VirtualBus::new();
    let sim = VirtualSim::start(&bus, &params, None).unwrap();
    let mut ep = bus.endpoint();
    let run = can_node::run_on_bus(
        &setup(&params, true),
        &traj,
        &mut ep,
        &LoopConfig::default(),
    )
    .unwrap();
    let (sim_report, legs) = sim.stop().unwrap();
    let (s, r) = (&run.summary, &run.report);
    eprintln!(
        "{}bus: missed {} late SYNCs {} latency p50 {:?} p99 {:?} us; lockstep max error {:.2e}; \
         sim slipped {:.3} s",
        s.to_text(),
        r.missed_cycles,
        r.late_syncs,
        r.latency_quantile(0.5),
        r.latency_quantile(0.99),
        lockstep.max_error(),
        sim_report.slipped_s
    );
    assert_eq!(r.stopped_early, None);
    assert!(!r.stop_timed_out);
    assert_eq!(r.malformed + sim_report.decode_errors, 0);
    let cycles = (DURATION_S * RATE_HZ).round() as u64;
    assert_eq!(r.cycles, cycles);
    assert_eq!(s.cycles, cycles);
    // One sample (one controller cycle) per completed bus cycle.
    assert_eq!(run.samples.len() as u64, cycles - r.missed_cycles);
    assert_eq!(s.deadline_misses, r.missed_cycles);
    assert_eq!(r.sync_late_us.len() as u64, cycles);
    assert!(s.compute.p50_us > 0.0 && s.compute.max_us >= s.compute.p99_us);
    // Debug build, real time, shared machine: the bounds of the host's
    // virtual-bus test (host/tests/can_shoulder.rs).
    assert!(r.missed_cycles * 4 <= cycles, "missed {}", r.missed_cycles);
    assert!(s.max_error() < 0.06, "estimate error {}", s.max_error());
    // The truth: where the plant is after the run (the drives hold it
    // where the last setpoint left it) against the trajectory's end.
    let end = traj.sample(DURATION_S).theta;
    let th = legs.theta();
    assert!(
        (th - end).amax() < 0.02,
        "plant {th:?} vs trajectory {end:?}"
    );
    // The lockstep run of the same controller is the reference; over the
    // bus the error may grow (jitter, missed cycles), not by orders.
    assert!(lockstep.max_error() < 0.02);
}

#[test]
fn the_can_command_writes_summary_csv_and_plots_and_rejects_bad_input() {
    let dir = std::env::temp_dir().join(format!("fsim-can-{}", std::process::id()));
    let out = dir.join("out");
    let exe = env!("CARGO_BIN_EXE_firmware-sim");
    let o = Command::new(exe)
        .args([
            "can",
            "--iface",
            "virtual",
            "--rate",
            "500",
            "--duration",
            "1",
        ])
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.contains("CAN virtual: bring-up"), "{text}");
    assert!(text.contains("start jitter"), "{text}");
    for f in [
        "summary_can_ct.json",
        "timeseries_can_ct.csv",
        "closed_loop_can.png",
        "closed_loop_can.svg",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary_can_ct.json")).unwrap())
            .unwrap();
    assert_eq!(v["bus"]["cycles"], 500);
    assert_eq!(v["summary"]["cycles"], 500);
    assert_eq!(v["bus"]["stop_confirmed"], true);
    let rows = std::fs::read_to_string(out.join("timeseries_can_ct.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    let missed = v["bus"]["missed_cycles"].as_u64().unwrap() as usize;
    assert_eq!(rows, 500 - missed);
    for (args, needle) in [
        (&["can", "--iface", "shoulder-none0"][..], "shoulder-none0"),
        (&["can", "--rate", "0"][..], "rate"),
        (&["can", "--controller", "both"][..], "both"),
    ] {
        let o = Command::new(exe)
            .args(args)
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
