//! `firmware-sim can`: the firmware's controller as the controller node on
//! the in-process virtual bus, against the simulated shoulder, in lockstep
//! (simulated time: deterministic, so the bounds are tight). Checked against
//! truth the bus loop does not produce itself: the plant's true angles at
//! the end (from the simulation) against the trajectory, and, cycle by
//! cycle, the lockstep run of the same setup without the bus
//! (`firmware_sim::run`: its own plant loop, the true angles). The real-time
//! virtual-bus path is covered by `host/tests/can_shoulder.rs`.

use firmware_sim::{can_node, Precision, Sample, Setup};
use shoulder_bus::master_loop::LoopConfig;
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_core::control::ControlLaw;
use shoulder_core::{trajectory, Geometry};
use shoulder_params::Params;
use std::process::Command;

const RATE_HZ: f64 = 500.0;
const DURATION_S: f64 = 3.0;

fn setup(params: &Params, realtime: bool) -> Setup {
    let mut controller = params.controller_params::<f64>();
    controller.period = 1.0 / RATE_HZ;
    controller.law = ControlLaw::ComputedTorque;
    Setup {
        geometry: params.geometry.to_core(),
        dynamics: params.dynamics_params(),
        model_error: params.control.model_error,
        plant: params.plant_params(),
        controller,
        precision: Precision::F32,
        realtime,
        duration: DURATION_S,
        supervision: Some(params.supervision.to_core()),
        learned: None,
    }
}

/// The largest component of `a - b` over every pair of samples.
fn max_diff(a: &[Sample], b: &[Sample], pick: impl Fn(&Sample) -> [f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| {
            let (p, q) = (pick(x), pick(y));
            (0..3).map(move |i| (p[i] - q[i]).abs())
        })
        .fold(0.0, f64::max)
}

/// One lockstep run on the bus and one without it (`firmware_sim::run`, its
/// setpoints rounded to `step` N), with `params`.
fn both(
    params: &Params,
    step: Option<f64>,
) -> (Vec<Sample>, Vec<Sample>, can_node::BusRun, [f64; 3]) {
    let geometry = Geometry::<f64>::new(&params.geometry.to_core()).unwrap();
    let traj = trajectory::samples::tracking(&geometry).unwrap();
    let mut direct = Vec::new();
    firmware_sim::run_quantised(&setup(params, false), &traj, step, &mut |s| direct.push(*s))
        .unwrap();
    let bus = VirtualBus::new();
    let mut lb = shoulder_sim::lockstep::shoulder(&bus, params).unwrap();
    let clock = lb.clock();
    let config = LoopConfig::default().with_force_limit(params.plant.force_limit);
    let run =
        can_node::run_on_bus_with_clock(&setup(params, false), &traj, &mut lb, &config, clock)
            .unwrap();
    let (_, legs) = lb.into_parts();
    let th = legs.theta();
    (run.samples.clone(), direct, run, [th[0], th[1], th[2]])
}

#[test]
fn the_firmware_controller_tracks_over_the_virtual_bus_as_without_it() {
    // Without sensor noise the two runs see the same plant through the
    // same 1 um / 0.1 N sensor quanta (which the feedback TPDO carries
    // exactly); what the bus adds is the 0.1 N quantum of the setpoint
    // RPDO, and the bring-up (17 ms) plus one period before the first SYNC,
    // during which the drives hold the plant at rest on the gravity forces.
    let mut quiet = Params::default();
    quiet.sensors.length_noise = 0.0;
    quiet.sensors.force_noise = 0.0;
    let (bus, exact, run, th) = both(&quiet, Some(0.1));
    let (s, r) = (&run.summary, &run.report);
    let cycles = (DURATION_S * RATE_HZ).round() as u64;
    assert_eq!(r.stopped_early, None);
    assert!(!r.stop_timed_out);
    assert_eq!(r.malformed, 0);
    assert_eq!(r.cycles, cycles);
    assert_eq!(s.cycles, cycles);
    // Lockstep: every cycle completes, one sample per cycle, at the times
    // of the direct run.
    assert_eq!(r.missed_cycles, 0);
    assert_eq!(s.deadline_misses, 0);
    assert_eq!(bus.len() as u64, cycles);
    assert_eq!(exact.len() as u64, cycles);
    assert!(!s.realtime);
    let dt = bus
        .iter()
        .zip(&exact)
        .map(|(a, b)| (a.t - b.t).abs())
        .fold(0.0, f64::max);
    assert!(dt < 1e-9, "sample times differ by {dt} s");
    // Against the direct loop that rounds its setpoints to the same 0.1 N:
    // the same controller fed the same readings at the same times, so the
    // estimates agree to rounding (measured: bit for bit), far below the
    // 1 um LVDT quantum (~1e-5 rad). A frame lost, late, stale or
    // misdecoded, a setpoint applied a step early or late, a drive sampling
    // at another step: each shows here.
    let vs_exact = max_diff(&bus, &exact, |x| x.estimate);
    let vs_exact_truth = max_diff(&bus, &exact, |x| x.actual);
    // Against the plain direct loop (exact setpoints): the 0.05 N rounding
    // of each setpoint is a torque disturbance of a few mN m that the
    // controller's stiffness turns into ~1e-4 rad (measured 1.1e-4 rad; with
    // the rounding in the direct loop too, 0 above, so the rounding is the
    // whole difference): bounded at 2.5e-4 rad, about twice the measured
    // figure and 1600x below the trajectory's 0.4 rad.
    let (_, plain, _, _) = both(&quiet, None);
    let vs_plain = max_diff(&bus, &plain, |x| x.actual);
    let plain_err = plain
        .iter()
        .flat_map(|x| x.error())
        .map(f64::abs)
        .fold(0.0, f64::max);
    let bus_err = s.max_error();
    eprintln!(
        "no noise: bus estimate vs direct (0.1 N setpoints) estimate {vs_exact:.3e} rad, truth \
         {vs_exact_truth:.3e} rad; vs direct (exact setpoints) truth {vs_plain:.3e} rad; max \
         tracking error bus {bus_err:.3e} direct {plain_err:.3e} rad; plant end {th:?}"
    );
    assert!(vs_exact < 1e-9, "bus vs direct estimate {vs_exact}");
    assert!(
        vs_exact_truth < 5e-5,
        "bus estimate vs direct truth {vs_exact_truth}"
    );
    assert!(vs_plain < 2.5e-4, "bus vs plain direct truth {vs_plain}");
    assert!(bus_err < plain_err + 2.5e-4, "{bus_err} vs {plain_err}");
    // The plant (truth of the bus run) where the direct run's plant is.
    let last = exact.last().unwrap().actual;
    for i in 0..3 {
        assert!((th[i] - last[i]).abs() < 1e-3, "plant {th:?} vs {last:?}");
    }
}

#[test]
fn with_sensor_noise_the_bus_run_tracks_as_the_direct_run() {
    // Default sensors: 1 um LVDT and 0.2 N force noise, drawn per sensor
    // read: the bus run reads the sensors every plant step, the direct run
    // once per cycle, so the two noise sequences differ; the errors must
    // stay of the same size (the direct run's 1.1e-4 rad level), not grow.
    let (bus, direct, run, _) = both(&Params::default(), None);
    assert_eq!(run.report.missed_cycles, 0);
    let vs_truth = max_diff(&bus, &direct, |x| x.actual);
    let direct_err = direct
        .iter()
        .flat_map(|x| x.error())
        .map(f64::abs)
        .fold(0.0, f64::max);
    eprintln!(
        "noise: bus estimate vs direct truth {vs_truth:.3e} rad; max error bus {:.3e} direct \
         {direct_err:.3e} rad",
        run.summary.max_error()
    );
    assert!(
        vs_truth < 4.0 * direct_err.max(1e-5),
        "{vs_truth} vs {direct_err}"
    );
    assert!(run.summary.max_error() < 4.0 * direct_err.max(1e-5));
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
            "--lockstep",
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
    assert!(text.contains("lockstep"), "{text}");
    // Lockstep: no jitter line (no wall-clock pacing).
    assert!(!text.contains("start jitter"), "{text}");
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
    assert_eq!(v["bus"]["missed_cycles"], 0);
    assert_eq!(v["bus"]["lockstep"], true);
    assert_eq!(rows, 500);
    for (args, needle) in [
        (&["can", "--iface", "shoulder-none0"][..], "shoulder-none0"),
        (&["can", "--rate", "0"][..], "rate"),
        (&["can", "--controller", "both"][..], "both"),
        (
            &["can", "--iface", "shoulder-none0", "--lockstep"][..],
            "--lockstep",
        ),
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

/// A bus file for the real-time runs below, in `dir`: the drives run in
/// threads of this process, and on a loaded machine (parallel tests, 2
/// cores) a drive thread is descheduled for longer than the default
/// stale-feedback rule allows (5 cycles, 10 ms at 500 Hz), which ends the
/// run with a fault before the signal arrives. These tests are about the
/// signal, so the rule's threshold is the one the VM tier uses for the same
/// reason (25 cycles); the rule itself is unchanged.
fn loaded_machine_bus_file(dir: &std::path::Path) -> std::path::PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let bus_file = dir.join("bus.toml");
    std::fs::write(
        &bus_file,
        shoulder_params::bus::default_bus_toml_with_stale_cycles(25),
    )
    .unwrap();
    bus_file
}

#[test]
fn sigint_stops_the_can_run_safely_and_keeps_its_outputs() {
    // Real time on the in-process bus, 30 s asked; SIGINT after 1.5 s. The
    // run must end by the safe stop (not a kill): exit 130, the summary
    // written and saying so, the drives' stop confirmed, the time series
    // complete rows up to the stop.
    let dir = std::env::temp_dir().join(format!("fsim-sigint-{}", std::process::id()));
    let out = dir.join("out");
    let bus_file = loaded_machine_bus_file(&dir);
    let child = Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
        .args([
            "can",
            "--iface",
            "virtual",
            "--rate",
            "500",
            "--duration",
            "30",
        ])
        .args(["--no-plots", "--out", out.to_str().unwrap()])
        .args(["--bus", bus_file.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("stopped by the operator (SIGINT)"), "{err}");
    let summary = std::fs::read_to_string(out.join("summary_can_ct.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(v["bus"]["stopped_by_operator"], true, "{summary}");
    assert_eq!(v["bus"]["stop_confirmed"], true, "{summary}");
    let cycles = v["bus"]["cycles"].as_u64().unwrap();
    assert!(
        (100..15_000).contains(&cycles),
        "{cycles} cycles before the stop"
    );
    let csv = std::fs::read_to_string(out.join("timeseries_can_ct.csv")).unwrap();
    let mut rows = csv.lines();
    let width = rows.next().unwrap().split(',').count();
    let mut n = 0;
    for r in rows {
        assert_eq!(r.split(',').count(), width, "a cut row: {r}");
        n += 1;
    }
    assert!(n > 100, "{n} rows");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `firmware-sim can` (real time, in-process bus) given `signals` (ms after
/// the start, signal): exit code, stderr, the summary's `bus` object, the
/// number of time-series rows (each checked whole).
fn can_with_signals(
    tag: &str,
    signals: &[(u64, i32)],
) -> (Option<i32>, String, serde_json::Value, usize) {
    let dir = std::env::temp_dir().join(format!("fsim-sig-{tag}-{}", std::process::id()));
    let out = dir.join("out");
    let bus_file = loaded_machine_bus_file(&dir);
    let child = Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
        .args([
            "can",
            "--iface",
            "virtual",
            "--rate",
            "500",
            "--duration",
            "30",
        ])
        .args(["--no-plots", "--out", out.to_str().unwrap()])
        .args(["--bus", bus_file.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut last = 0;
    for &(at, sig) in signals {
        std::thread::sleep(std::time::Duration::from_millis(at - last));
        last = at;
        // SAFETY: kill(2) on our own child.
        unsafe { libc::kill(child.id() as i32, sig) };
    }
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let summary = std::fs::read_to_string(out.join("summary_can_ct.json")).unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(&summary).unwrap_or_default();
    let csv = std::fs::read_to_string(out.join("timeseries_can_ct.csv")).unwrap_or_default();
    let mut rows = csv.lines();
    let width = rows.next().map_or(0, |h| h.split(',').count());
    let mut n = 0;
    for r in rows {
        assert_eq!(r.split(',').count(), width, "{tag}: a cut row: {r}");
        assert!(
            r.split(',').all(|x| x.parse::<f64>().is_ok()),
            "{tag}: a row that is not numbers: {r}"
        );
        n += 1;
    }
    let _ = std::fs::remove_dir_all(&dir);
    (o.status.code(), err, v["bus"].clone(), n)
}

#[test]
fn sigterm_and_sighup_stop_the_can_run_as_sigint_does() {
    for (tag, sig, name) in [
        ("term", libc::SIGTERM, "SIGTERM"),
        ("hup", libc::SIGHUP, "SIGHUP"),
    ] {
        let (code, err, bus, rows) = can_with_signals(tag, &[(1500, sig)]);
        assert_eq!(code, Some(128 + sig), "{name}: {err}");
        assert!(
            err.contains(&format!("stopped by the operator ({name})")),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(bus["stopped_by_operator"], true, "{name}: {bus}");
        assert_eq!(bus["stop_confirmed"], true, "{name}: {bus}");
        assert_eq!(bus["stopped_immediately"], false, "{name}: {bus}");
        assert!(rows > 100, "{name}: {rows} rows");
    }
}

#[test]
fn a_second_ctrl_c_stops_the_can_run_at_once_with_its_outputs() {
    // The second SIGINT 1 ms after the first, during the ramp: the loop
    // sends NMT stop and does not wait for the confirmation (the same
    // loop as `host run`, whose capture shows the NMT stop:
    // host/tests/operator_stop.rs); summary and time series still whole.
    let (code, err, bus, rows) =
        can_with_signals("int2", &[(1500, libc::SIGINT), (1501, libc::SIGINT)]);
    assert_eq!(code, Some(130), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(bus["stopped_by_operator"], true, "{bus}");
    assert_eq!(bus["stopped_immediately"], true, "{bus}");
    assert!(rows > 100, "{rows} rows");
}
