//! The simulated hydraulic shoulder (`host sim`) and the controller
//! (`host run`) over the in-process virtual bus, tracking the sample
//! trajectory: in lockstep (simulated time, one thread: deterministic, tight
//! bounds) and once in real time (two threads on the wall clock, at half
//! speed: tolerant bounds, since a loaded machine deschedules them). The
//! true plant state is checked against the trajectory at the end and the
//! estimate during the run.

use shoulder_bus::master_loop::{run_loop, run_loop_with_clock, LoopConfig};
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_core::control::{ControlLaw, FkMethod};
use shoulder_sim::drives::{run_sim, SimConfig};
use shoulder_sim::model::{PlantLegs, ShoulderModel, Tracking};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The sample trajectory at 500 Hz in lockstep: the same master, drives
/// and frames on the virtual bus, in simulated time.
#[test]
fn sim_and_run_track_the_sample_trajectory_over_the_virtual_bus() {
    let params = shoulder_params::Params::default();
    let model = ShoulderModel::from_params(&params).unwrap();
    let traj = model.sample_trajectory().unwrap();
    let rate = 500.0;
    let bus = VirtualBus::new();
    let mut lb = shoulder_sim::lockstep::shoulder(&bus, &params).unwrap();
    let clock = lb.clock();
    let mut ctl = Tracking::new(
        model
            .controller(ControlLaw::ComputedTorque, FkMethod::ClosedForm, rate)
            .unwrap(),
        traj.clone(),
        0.5,
        false,
    );
    let cfg = LoopConfig::at_rate(rate).with_force_limit(model.plant.force_limit);
    let report = run_loop_with_clock(&mut lb, &mut ctl, &cfg, clock.clone()).unwrap();
    let end_s = clock.now_s();
    let (sim, legs) = lb.into_parts();
    let rms = ctl.rms_error(report.cycles);
    eprintln!(
        "lockstep: cycles {} max error {:.3e} rad rms {:.3e} max force {:.2} N, bring-up {:.4} s, \
         end at {end_s:.4} s simulated, {} plant steps",
        report.cycles, ctl.max_error, rms, report.max_force, report.bring_up_s, sim.steps
    );
    assert_eq!(report.stopped_early, None);
    assert!(!report.stop_timed_out);
    // Nothing is missed, late or malformed: time only passes while the
    // master waits, so the load of the machine cannot starve a cycle.
    let sim_s = traj.end_time() + 0.5;
    assert_eq!(report.cycles, (sim_s * rate).round() as u64);
    assert_eq!(report.missed_cycles, 0);
    assert_eq!(report.late_feedback + report.late_syncs, 0);
    assert_eq!(report.malformed + sim.decode_errors, 0);
    assert_eq!(sim.slips, 0);
    // The plant ran exactly as long as the clock: bring-up, one period
    // before the first SYNC, the cycles, the stop (a few ms), in 0.1 ms steps.
    let plant_s = sim.steps as f64 * 1e-4;
    assert!(
        (plant_s - end_s).abs() <= 1e-4,
        "plant {plant_s} s, clock {end_s} s"
    );
    assert!(end_s > report.bring_up_s + sim_s && end_s < report.bring_up_s + sim_s + 0.05);
    // Tight bounds: `firmware-sim run --rate 500` (the same controller and
    // plant without the bus) stays within 1.03e-4 rad of the trajectory;
    // the bus adds the 0.1 N setpoint quantum (~1e-4 rad, measured in
    // firmware-sim/tests/can.rs).
    // 5x the measured 2.1e-4 / 6.9e-5 rad; without working control the
    // error is of the trajectory's size (0.4 rad).
    assert!(ctl.max_error < 1e-3, "max error {}", ctl.max_error);
    assert!(rms < 3.5e-4, "rms {rms}");
    let theta_end = legs.theta();
    let end = traj.sample(traj.end_time()).theta;
    assert!(
        (theta_end - end).amax() < 1e-3,
        "end {theta_end:?} vs {end:?}"
    );
    assert!(legs.max_angle < 0.45);
    assert!(report.max_force <= 1200.0);
}

/// Two lockstep runs of `host run --lockstep` give byte-identical CSV and
/// the same summary (the seeded sensor noise, the same frames in the same
/// order at the same simulated times).
#[test]
fn two_lockstep_runs_give_identical_output() {
    let exe = env!("CARGO_BIN_EXE_host");
    let dir = std::env::temp_dir().join(format!("shoulder-lockstep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run = |name: &str| {
        let csv = dir.join(format!("{name}.csv"));
        let log = dir.join(format!("{name}.log"));
        let out = std::process::Command::new(exe)
            .args([
                "--iface",
                "virtual",
                "--json",
                "run",
                "--lockstep",
                "--rate",
                "500",
            ])
            .arg("--csv")
            .arg(&csv)
            .arg("--capture")
            .arg(&log)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        (
            std::fs::read(&csv).unwrap(),
            std::fs::read_to_string(&log).unwrap(),
            v,
        )
    };
    let (a, log_a, va) = run("a");
    let (b, log_b, vb) = run("b");
    let _ = std::fs::remove_dir_all(&dir);
    // 4250 cycles and a header.
    assert_eq!(a.iter().filter(|&&c| c == b'\n').count(), 4251);
    assert!(a == b, "the two CSV files differ");
    assert_eq!(va, vb);
    // The captures (candump -L) are the same file, stamped in simulated
    // time: the first frame at 0, the last within the run's span (bring-up,
    // 8.5 s of trajectory, stop), not at a wall-clock epoch.
    assert!(log_a == log_b, "the two captures differ");
    let stamp = |line: &str| -> f64 {
        line.trim_start_matches('(')
            .split(')')
            .next()
            .and_then(|t| t.parse().ok())
            .expect("a candump -L time stamp")
    };
    let lines: Vec<&str> = log_a.lines().collect();
    assert!(lines.len() > 4 * 4250, "{} frames", lines.len());
    let (first, last) = (stamp(lines[0]), stamp(lines[lines.len() - 1]));
    assert!(first < 0.01, "first frame at {first} s");
    assert!((8.5..10.0).contains(&last), "last frame at {last} s");
    assert_eq!(va["captured_frames"].as_u64(), Some(lines.len() as u64));
    assert_eq!(va["lockstep"], true);
    assert_eq!(va["missed_cycles"], 0);
}

/// `scale`: `--time-scale` of both sides (simulated per wall time).
fn track_scaled(rate: f64, law: ControlLaw, fk: FkMethod, scale: f64) {
    let model = ShoulderModel::from_params(&shoulder_params::Params::default()).unwrap();
    let traj = model.sample_trajectory().unwrap();
    let bus = VirtualBus::new();
    let stop = Arc::new(AtomicBool::new(false));
    let mut sim_ep = bus.endpoint();
    let s = stop.clone();
    let dynamics = model.dynamics;
    let plant = model.plant;
    let start = traj.sample(0.0).theta;
    let sim = std::thread::spawn(move || {
        let mut legs = PlantLegs::new(dynamics, plant, start).unwrap();
        let config = SimConfig {
            time_scale: scale,
            ..SimConfig::default()
        };
        let r = run_sim(&mut sim_ep, &mut legs, &config, || {
            s.load(Ordering::Relaxed)
        })
        .unwrap();
        (r, legs.theta(), legs.max_angle)
    });
    let mut ep = bus.endpoint();
    let mut ctl = Tracking::new(
        model.controller(law, fk, rate).unwrap(),
        traj.clone(),
        0.5,
        false,
    );
    let cfg = LoopConfig {
        rate_hz: rate,
        time_scale: scale,
        ..LoopConfig::default()
    };
    let t0 = std::time::Instant::now();
    let report = run_loop(&mut ep, &mut ctl, &cfg).unwrap();
    let wall = t0.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    let (sim, theta_end, max_angle) = sim.join().unwrap();
    let rms = ctl.rms_error(report.cycles);
    assert_eq!(report.stopped_early, None, "the run stopped early");
    // The run took the trajectory's simulated length / S of wall time (an
    // independent check that the scale was applied, and only once).
    let sim_s = traj.end_time() + 0.5;
    assert!(
        wall > sim_s / scale && wall < sim_s / scale + 2.0,
        "wall {wall:.2} s for {sim_s} s simulated at scale {scale}"
    );
    eprintln!(
        "scale {scale}: {rate} Hz {law:?} {fk:?}: cycles {} missed {} late syncs {} max error {:.2e} rad rms {:.2e} latency p50 {:?} p99 {:?} us, max force {:.0} N",
        report.cycles,
        report.missed_cycles,
        report.late_syncs,
        ctl.max_error,
        rms,
        report.latency_quantile(0.5),
        report.latency_quantile(0.99),
        report.max_force
    );
    assert!(!report.stop_timed_out);
    assert_eq!(report.malformed + sim.decode_errors, 0);
    // Real time in a debug build on a shared, loaded 2-core machine: cycles
    // are missed when a thread is descheduled (the drives then hold after 3
    // SYNCs without a setpoint). Release figures on an idle machine are in
    // docs/can.md; these bounds hold under heavy load and still fail at
    // once without working control (the trajectory spans +-0.4 rad).
    assert!(
        report.missed_cycles * 4 <= report.cycles,
        "missed {}",
        report.missed_cycles
    );
    assert!(ctl.max_error < 0.06, "max error {}", ctl.max_error);
    assert!(rms < 0.01, "rms {rms}");
    let end = traj.sample(traj.end_time()).theta;
    assert!(
        (theta_end - end).amax() < 0.01,
        "end {theta_end:?} vs {end:?}"
    );
    assert!(max_angle < 0.45);
    assert!(report.max_force <= 1200.0);
}

/// The one real-time virtual-bus test: two threads on the wall clock, at
/// half speed (`--time-scale 0.5`: the wall time is checked against it).
#[test]
fn sim_and_run_at_half_speed_track_the_sample_trajectory_in_real_time() {
    track_scaled(500.0, ControlLaw::ComputedTorque, FkMethod::ClosedForm, 0.5);
}

#[test]
fn run_and_sim_reject_bad_arguments_with_one_line() {
    let exe = env!("CARGO_BIN_EXE_host");
    let cases: [&[&str]; 18] = [
        &["--iface", "virtual", "sim"],
        &["--iface", "virtual", "run", "--rate", "0"],
        &["--iface", "virtual", "run", "--rate", "nan"],
        &["--iface", "virtual", "run", "--repeat", "0"],
        &["--iface", "shoulder-none0", "run"],
        &["--iface", "shoulder-none0", "sim", "--max-lag-ms", "0"],
        &["--iface", "shoulder-none0", "sim", "--duration", "0"],
        &["--iface", "virtual", "run", "--rt-priority", "0"],
        &["--iface", "virtual", "run", "--time-scale", "0"],
        &["--iface", "virtual", "run", "--time-scale", "nan"],
        &["--iface", "virtual", "run", "--time-scale", "1.5"],
        &["--iface", "virtual", "run", "--time-scale=-0.5"],
        &["--iface", "shoulder-none0", "sim", "--time-scale", "0"],
        &["--iface", "shoulder-none0", "sim", "--time-scale", "NaN"],
        &["--iface", "shoulder-none0", "sim", "--time-scale", "inf"],
        &["--iface", "shoulder-none0", "sim", "--time-scale=-1"],
        &["--iface", "shoulder-none0", "run", "--lockstep"],
        &[
            "--iface",
            "virtual",
            "run",
            "--lockstep",
            "--time-scale",
            "0.5",
        ],
    ];
    for args in cases {
        let out = std::process::Command::new(exe).args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.starts_with("error: "), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        if args.contains(&"--lockstep") {
            assert!(err.contains("--lockstep"), "{args:?}: {err}");
        } else if args.iter().any(|a| a.starts_with("--time-scale")) {
            assert!(err.contains("--time-scale"), "{args:?}: {err}");
        }
    }
}

/// The parameter file's drive force limit is the limit on the bus (the
/// master writes it to the drives at bring-up and saturates at it), and a
/// run that ends in a safe stop on a fault fails for the shell. A 2 N limit
/// is below the forces that hold the platform against gravity, so the
/// setpoints saturate and the sustained-saturation rule stops the run.
#[test]
fn a_run_stopped_by_a_fault_exits_non_zero_and_keeps_the_file_limit() {
    let exe = env!("CARGO_BIN_EXE_host");
    let dir = std::env::temp_dir().join(format!("shoulder-lowlimit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let params = dir.join("low.toml");
    std::fs::write(&params, "[plant]\nforce_limit = 2.0\n").unwrap();
    let out = std::process::Command::new(exe)
        .arg("--params")
        .arg(&params)
        .args([
            "--iface",
            "virtual",
            "--json",
            "run",
            "--lockstep",
            "--rate",
            "500",
        ])
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(
        stderr.starts_with("error: run stopped early") && stderr.lines().count() == 1,
        "{stderr}"
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).expect("the JSON summary is written");
    assert!(v["stopped_early"].is_string(), "{v}");
    let max = v["max_force_n"].as_f64().expect("max_force_n");
    assert!(
        max > 0.0 && max <= 2.0,
        "max force {max} N beyond the 2 N limit"
    );
}
