//! `host --iface IFACE sim` (the simulated hydraulic shoulder: four drives
//! around the plant model, real time) and `host --iface IFACE run` (the
//! controller: NMT bring-up, SYNC at the control rate, tracking of the
//! sample trajectory or `--trajectory FILE`, safe stop, summary).
//!
//! With `--iface virtual`, `run` starts the simulated shoulder itself on
//! the in-process bus (nothing else can reach that bus).
//!
//! `run --json` prints one object: `{"rate_hz", "law", "fk", "bring_up_s",
//! "cycles", "missed_cycles", "late_feedback", "late_syncs", "malformed",
//! "latency_us": {"p50", "p99", "max"}, "max_error_rad", "rms_error_rad",
//! "max_force_n", "saturated", "fk_fallbacks", "stopped_early",
//! "stop_confirmed", "bus_errors", "captured_frames", "rt_priority",
//! "time_scale", "lockstep"}`.
//!
//! `--time-scale S` (both commands, 0 < S <= 1, default 1): simulated time
//! is S x wall time ([`shoulder_bus::clock::SimClock`]), for machines that cannot keep
//! up in real time (emulators). `run` then sends SYNC every `1 / rate / S`
//! wall seconds, gives the master and the controller simulated time (the
//! controller's dt stays `1 / rate`); `sim` integrates the plant to S x the
//! elapsed wall time and gives the drives simulated time. Give both the
//! same S: otherwise heartbeats and setpoint timeouts trip. Durations,
//! `--max-lag-ms`, `bring_up_s`, slips are simulated time; latencies and
//! `seconds` are wall time.
//!
//! `run --lockstep` (with `--iface virtual` only): the master loop and the
//! simulated shoulder in simulated time on one thread
//! ([`shoulder_sim::lockstep`]): the same master, drives, frames and bus, but time
//! advances only while the master waits, so the run does not depend on the
//! machine's load and gives the same CSV every time. Latencies and
//! lateness are then simulated time (0).
//!
//! `sim` runs until `--duration` passes or it gets SIGINT/SIGTERM (Ctrl-C),
//! then prints its report (`--json`: one object `{"seconds", "steps",
//! "step_s", "max_lag_ms", "slipped_s", "slips", "frames_in", "frames_out",
//! "decode_errors", "hold_steps", "theta_rad", "lengths_m", "time_scale"}`; the "waiting
//! for the master" notice then goes to stderr).

use super::args::law_parser;
use super::write_out;
use crate::error::{HostError, Result};
use clap::Args;
use serde_json::json;
use shoulder_bus::candump::format_line;
use shoulder_bus::clock::SimClock;
use shoulder_bus::master_loop::{run_loop_stoppable, LoopConfig, LoopReport};
use shoulder_bus::signals;
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::{Received, Transport, VIRTUAL};
use shoulder_core::control::ControlLaw;
use shoulder_core::trajectory::Reference;
use shoulder_params::bus::BusConfig;
use shoulder_params::files::{check_outputs, write_atomic, OutputFile};
use shoulder_params::fkm::engine::{LearnedEngine, Precision};
use shoulder_params::fkm::FkChoice;
use shoulder_params::motion::{check_motion, check_start, load_motion, Motion, START_TOLERANCE};
use shoulder_params::trajectory_csv::TrajectoryFileError;
use shoulder_params::Params;
use shoulder_sim::miswire::Miswiring;
use shoulder_sim::model::{ShoulderModel, Tracking};
use shoulder_sim::virtual_sim::{run_shoulder, sim_config, sim_drives, VirtualSim};
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// `sim` options.
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    /// Stop after this many (simulated) seconds (default: run until
    /// interrupted).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Simulated time per wall time, 0 < S <= 1: run the same physics and
    /// protocol S times slower than real time (slow machines, emulators).
    /// `sim` and `run` must be given the same S.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub time_scale: f64,
    /// The plant may lag the wall clock by at most this much before it
    /// slips (its time falls behind; counted in the report).
    #[arg(long, value_name = "MS", default_value_t = 20.0)]
    pub max_lag_ms: f64,
    /// Run the simulation thread with the Linux SCHED_FIFO policy at this
    /// priority (1-99; root or CAP_SYS_NICE), ahead of normal threads.
    #[arg(long, value_name = "PRIO")]
    pub rt_priority: Option<u8>,
    /// The bus configuration (TOML: drives, identities, profiles, init
    /// SDOs, timeouts; docs/can.md); default: the built-in `can/bus.toml`.
    #[arg(long, value_name = "FILE")]
    pub bus: Option<PathBuf>,
    /// A miswiring fault of the simulated machine (repeatable;
    /// docs/bringup.md): legs-swapped:I,J, force-inverted:I,
    /// lvdt-offset:I:M, lvdt-scale:I:S, nodes-swapped:I,J, stuck:I.
    #[arg(long, value_name = "FAULT")]
    pub miswire: Vec<String>,
}

/// `run` options.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Control rate (Hz).
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Control law.
    #[arg(long, value_parser = law_parser(), default_value_t = ControlLaw::ComputedTorque)]
    pub law: ControlLaw,
    /// FK engine: `closed-form`, `least-squares`, or a trained model
    /// `FILE.fkm` (checked through the IK, refined when it cannot be
    /// vouched for).
    #[arg(long, value_parser = FkChoice::parse, default_value = "closed-form", value_name = "ENGINE|FILE.fkm")]
    pub fk: FkChoice,
    /// With `--fk FILE.fkm`: the model's integer-only path (MLP, ANFIS)
    /// instead of its f64 one.
    #[arg(long)]
    pub fixed_point: bool,
    /// Hold the trajectory's end this long before stopping (s).
    #[arg(long, default_value_t = 0.5)]
    pub settle: f64,
    /// Run the trajectory this many times back to back (it must end where
    /// it starts; the sample trajectory does, 8 s each).
    #[arg(long, default_value_t = 1)]
    pub repeat: u32,
    /// Track this trajectory CSV (via points, or samples of any length
    /// through a C2 spline; `host traj check FILE` shows its peaks) instead
    /// of the sample trajectory; checked against the machine before the
    /// bus is touched.
    #[arg(long, value_name = "FILE")]
    pub trajectory: Option<PathBuf>,
    /// Write one CSV row per cycle: t, desired and estimated angles, forces.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Record every frame of the run as a candump -L log.
    #[arg(long, value_name = "FILE")]
    pub capture: Option<PathBuf>,
    /// Run the control loop (and, with `--iface virtual`, the simulation)
    /// with the Linux SCHED_FIFO policy at this priority (1-99; root or
    /// CAP_SYS_NICE), ahead of normal threads.
    #[arg(long, value_name = "PRIO")]
    pub rt_priority: Option<u8>,
    /// Simulated time per wall time, 0 < S <= 1: run the same physics and
    /// protocol S times slower than real time (slow machines, emulators).
    /// `sim` and `run` must be given the same S.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub time_scale: f64,
    /// Lockstep: run the master and the simulated shoulder in simulated
    /// time on one thread (deterministic, as fast as the machine allows);
    /// `--iface virtual` only.
    #[arg(long)]
    pub lockstep: bool,
    /// The bus configuration (TOML: drives, identities, profiles, init
    /// SDOs, timeouts; docs/can.md); default: the built-in `can/bus.toml`.
    #[arg(long, value_name = "FILE")]
    pub bus: Option<PathBuf>,
    /// With `--iface virtual`: a miswiring fault of the simulated machine
    /// (repeatable; see `sim --miswire`).
    #[arg(long, value_name = "FAULT")]
    pub miswire: Vec<String>,
}

fn model(params: &Params) -> Result<ShoulderModel> {
    Ok(ShoulderModel::from_params(params)?)
}

/// `--time-scale`: a number in [0.001, 1].
fn time_scale(s: f64) -> Result<f64> {
    shoulder_bus::clock::check_time_scale(s).map_err(|_| {
        HostError::arg(
            "--time-scale",
            "must be a number in [0.001, 1] (simulated per wall time)",
        )
    })?;
    Ok(s)
}

/// Longest `sim --duration` (s): a year.
pub const MAX_SIM_DURATION_S: f64 = 365.0 * 86_400.0;

/// `sim`.
pub fn sim(
    iface: &str,
    params: &Params,
    args: &SimArgs,
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    if iface == VIRTUAL {
        return Err(HostError::arg(
            "--iface",
            "the virtual bus lives inside one process: `host --iface virtual run` starts the \
             simulated shoulder itself; for two processes use a vcan interface",
        ));
    }
    let time_scale = time_scale(args.time_scale)?;
    let model = model(params)?;
    let bus_file = BusConfig::load_or_default(args.bus.as_deref())?;
    let mut config = sim_config(&model);
    config.time_scale = time_scale;
    config.drives = sim_drives(&bus_file);
    if !(args.max_lag_ms.is_finite() && args.max_lag_ms > 0.0 && args.max_lag_ms <= 1000.0) {
        return Err(HostError::arg("--max-lag-ms", "must be in (0, 1000] ms"));
    }
    config.max_lag = (args.max_lag_ms * 1e-3).max(config.step);
    config.duration = match args.duration {
        None => None,
        // A year at most: a backstop, not a plan (`host sim` runs until
        // Ctrl-C without it).
        Some(d) if d.is_finite() && d > 0.0 && d <= MAX_SIM_DURATION_S => Some(d),
        Some(_) => {
            return Err(HostError::arg(
                "--duration",
                format!("must be a positive number of seconds, at most {MAX_SIM_DURATION_S}"),
            ))
        }
    };
    config.miswire = Miswiring::parse(&args.miswire)?;
    config.validate().map_err(shoulder_sim::SimError::Config)?;
    let mut bus = shoulder_bus::open(iface)?;
    let ready = format!("sim: four drives (nodes 1-4) on {iface}, waiting for the master\n");
    if json {
        // stdout carries the one JSON object; the notice goes to stderr.
        eprint!("{ready}");
    } else {
        write_out(out, &ready)?;
    }
    shoulder_bus::clock::configure(args.rt_priority)
        .map_err(|e| HostError::arg("--rt-priority", e.to_string()))?;
    signals::install();
    let (r, legs) = run_shoulder(bus.as_mut(), &model, &config, &|| signals::STOP.requested())?;
    let th = legs.theta();
    if json {
        let v = json!({
            "seconds": r.seconds, "steps": r.steps, "step_s": config.step,
            "max_lag_ms": r.max_lag_s * 1e3, "slipped_s": r.slipped_s, "slips": r.slips,
            "frames_in": r.frames_in, "frames_out": r.frames_out,
            "decode_errors": r.decode_errors, "hold_steps": r.hold_ticks,
            "sync_losses": r.sync_losses,
            "theta_rad": [th[0], th[1], th[2]], "lengths_m": r.lengths,
            "time_scale": config.time_scale,
        });
        return write_out(out, &(v.to_string() + "\n"));
    }
    write_out(
        out,
        &format!(
            "sim: {:.1} s, {} frames in, {} out, {} decode errors, {} SYNC-loss holds; {} plant steps, \
             max lag {:.1} ms, slipped {:.3} s ({} times); final angles {:.4} {:.4} {:.4} rad\n",
            r.seconds,
            r.frames_in,
            r.frames_out,
            r.decode_errors,
            r.sync_losses,
            r.steps,
            r.max_lag_s * 1e3,
            r.slipped_s,
            r.slips,
            th[0],
            th[1],
            th[2]
        ),
    )
}

fn recorder(
    mut ep: Box<dyn Transport>,
    path: PathBuf,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Result<(u64, OutputFile)>> {
    std::thread::spawn(move || {
        let io = |source| HostError::Io {
            path: path.clone(),
            source,
        };
        let mut w = OutputFile::create(&path)?;
        let iface = ep.name().to_string();
        let mut n = 0u64;
        loop {
            match ep.recv(Duration::from_millis(20))? {
                Some(Received::Frame(f)) => {
                    n += 1;
                    writeln!(w, "{}", format_line(&f, &iface)).map_err(io)?;
                }
                Some(Received::Error(..)) => {}
                None if stop.load(Ordering::Relaxed) => break,
                None => {}
            }
        }
        w.flush().map_err(io)?;
        Ok((n, w))
    })
}

/// `run`.
pub fn run(
    iface: &str,
    params: &Params,
    args: &RunArgs,
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 2000.0) {
        return Err(HostError::arg("--rate", "must be a number in (0, 2000] Hz"));
    }
    params
        .check_control_rate(args.rate)
        .map_err(|m| HostError::arg("--rate", m))?;
    if !(args.settle.is_finite() && (0.0..=60.0).contains(&args.settle)) {
        return Err(HostError::arg("--settle", "must be 0..=60 s"));
    }
    let time_scale = time_scale(args.time_scale)?;
    if args.lockstep {
        shoulder_sim::lockstep::check_lockstep(iface, time_scale)?;
    }
    let miswire = Miswiring::parse(&args.miswire)?;
    if !miswire.is_none() && iface != VIRTUAL {
        return Err(HostError::arg(
            "--miswire",
            "needs --iface virtual (give it to `host sim` for a vcan interface)",
        ));
    }
    let model = model(params)?;
    let controller = model.controller(args.law, args.fk.method(), args.rate)?;
    let learned = match &args.fk {
        FkChoice::Model(path) => {
            let m = shoulder_params::fkm::load_for(path, params)?;
            let p = if args.fixed_point {
                Precision::Fixed
            } else {
                Precision::F64
            };
            Some(
                LearnedEngine::new(&m, p)
                    .map_err(|e| HostError::arg("--fixed-point", e.to_string()))?,
            )
        }
        FkChoice::Method(_) if args.fixed_point => {
            return Err(HostError::arg("--fixed-point", "needs --fk FILE.fkm"))
        }
        FkChoice::Method(_) => None,
    };
    if !(1..=1000).contains(&args.repeat) {
        return Err(HostError::arg("--repeat", "must be 1..=1000"));
    }
    let trajectory = trajectory(&model, params, args, iface)?;
    // Every cycle checked against the motion limits (`[supervision]`).
    let mut tracking = Tracking::new(controller, trajectory, args.settle, args.csv.is_some())
        .repeat(args.repeat)
        .supervised(model.supervisor(args.rate)?);
    if let Some(e) = learned {
        tracking = tracking.with_learned(e, shoulder_core::fk::VOUCH_RMS);
    }
    let bus_file = BusConfig::load_or_default(args.bus.as_deref())?;
    let mut config = LoopConfig {
        time_scale,
        ..LoopConfig::at_rate(args.rate).with_force_limit(model.plant.force_limit)
    };
    bus_file.apply(&mut config.master);
    let drives = sim_drives(&bus_file);
    // Every output path is checked before the bus is touched.
    check_outputs([args.csv.as_deref(), args.capture.as_deref()])?;
    // The operator stop: SIGINT, SIGTERM, SIGHUP end the run through the
    // safe stop, with every output written.
    signals::install();
    let stop = &signals::STOP;

    shoulder_bus::clock::configure(args.rt_priority)
        .map_err(|e| HostError::arg("--rt-priority", e.to_string()))?;
    let stop_rec = Arc::new(AtomicBool::new(false));
    let (report, sim_thread, rec) = if args.lockstep {
        let bus = VirtualBus::new();
        let rec = args
            .capture
            .clone()
            .map(|p| recorder(Box::new(bus.endpoint()), p, stop_rec.clone()));
        let mut lb = shoulder_sim::lockstep::shoulder_configured(&bus, params, drives, miswire)?;
        let clock = lb.clock();
        let report = run_loop_stoppable(&mut lb, &mut tracking, &config, clock, stop);
        (report, None, rec)
    } else if iface == VIRTUAL {
        let bus = VirtualBus::new();
        let rec = args
            .capture
            .clone()
            .map(|p| recorder(Box::new(bus.endpoint()), p, stop_rec.clone()));
        let sim = VirtualSim::start_configured(
            &bus,
            params,
            args.rt_priority,
            time_scale,
            drives,
            miswire,
        )?;
        let mut ep = bus.endpoint();
        let report = SimClock::start(time_scale)
            .map_err(|e| shoulder_bus::master_loop::LoopError::config("--time-scale", e))
            .and_then(|c| run_loop_stoppable(&mut ep, &mut tracking, &config, c, stop));
        (report, Some(sim), rec)
    } else {
        let mut bus = shoulder_bus::open(iface)?;
        let rec = match &args.capture {
            Some(p) => Some(recorder(
                shoulder_bus::open(iface)?,
                p.clone(),
                stop_rec.clone(),
            )),
            None => None,
        };
        let report = SimClock::start(time_scale)
            .map_err(|e| shoulder_bus::master_loop::LoopError::config("--time-scale", e))
            .and_then(|c| run_loop_stoppable(bus.as_mut(), &mut tracking, &config, c, stop));
        (report, None, rec)
    };
    let sim_result = sim_thread.map(VirtualSim::stop);
    // Let the recorder see the last frames.
    std::thread::sleep(Duration::from_millis(50));
    stop_rec.store(true, Ordering::Relaxed);
    let captured = match rec.map(|h| h.join()) {
        Some(Ok(r)) => Some(r?),
        Some(Err(_)) => return Err(HostError::ThreadPanicked("capture")),
        None => None,
    };
    // A run that did not get through bring-up leaves an existing capture
    // file as it was (the temporary file is dropped).
    let report = report?;
    let captured = match captured {
        Some((n, file)) => {
            file.commit()?;
            Some(n)
        }
        None => None,
    };
    if let Some(r) = sim_result {
        r?;
    }
    if let Some(path) = &args.csv {
        write_csv(path, &tracking)?;
    }
    summary(args, &report, &tracking, captured, json, out)?;
    if report.stopped_by_operator {
        let signal = signals::received().unwrap_or(libc::SIGINT);
        return Err(HostError::Interrupted {
            signal,
            detail: format!(
                "{}; {}",
                report.stopped_early.as_deref().unwrap_or("stopped"),
                if report.stop_timed_out {
                    "the stop was NOT confirmed by every drive"
                } else {
                    "all drives stopped (holding)"
                }
            ),
        });
    }
    // The summary (and CSV) are written either way; a run that ended in a
    // safe stop on a fault is a failure for the shell (exit code 1).
    match &report.stopped_early {
        Some(why) => Err(HostError::Check(format!(
            "run stopped early (safe stop): {why}"
        ))),
        None => Ok(()),
    }
}

/// The trajectory of `run`: the sample or `--trajectory FILE` (the one
/// loader of every command), checked against the machine at the run's
/// rate, starting where the in-process shoulder starts, closed if repeated.
fn trajectory(
    model: &ShoulderModel,
    params: &Params,
    args: &RunArgs,
    iface: &str,
) -> Result<Motion> {
    let sample = model.sample_trajectory()?;
    let Some(path) = &args.trajectory else {
        return Ok(sample.into());
    };
    let motion = load_motion(path, &model.geometry)?;
    let origin = path.display().to_string();
    let rejected = |message: String| TrajectoryFileError::Rejected {
        origin: origin.clone(),
        message,
    };
    check_motion(&motion, params, args.rate).map_err(rejected)?;
    if iface == VIRTUAL {
        let home = sample.sample(0.0).theta;
        check_start(&motion, &home, START_TOLERANCE).map_err(|m| {
            rejected(format!(
                "{m}: the simulated shoulder starts at the sample trajectory's start"
            ))
        })?;
    }
    if args.repeat > 1 {
        let end = motion.desired(motion.end_time()).theta;
        check_start(&motion, &end, START_TOLERANCE).map_err(|m| {
            rejected(format!(
                "--repeat needs a trajectory that ends where it starts: {m}"
            ))
        })?;
    }
    Ok(motion)
}

fn write_csv(path: &std::path::Path, t: &Tracking) -> Result<()> {
    let mut s = String::from("t,tx_d,ty_d,tz_d,tx,ty,tz,f1,f2,f3,f4\n");
    for (time, d, e, f) in &t.log {
        s += &format!(
            "{time:.6},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e},{:.3},{:.3},{:.3},{:.3}\n",
            d[0], d[1], d[2], e[0], e[1], e[2], f[0], f[1], f[2], f[3]
        );
    }
    Ok(write_atomic(path, s.as_bytes())?)
}

fn summary(
    args: &RunArgs,
    r: &LoopReport,
    t: &Tracking,
    captured: Option<u64>,
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    let p50 = r.latency_quantile(0.5);
    let p99 = r.latency_quantile(0.99);
    let max = r.latency_quantile(1.0);
    let rms = t.rms_error(r.cycles);
    if json {
        let v = json!({
            "rate_hz": args.rate, "law": args.law.as_str(), "fk": args.fk.to_string(), "fk_refined": t.fk_refined, "bring_up_s": r.bring_up_s,
            "cycles": r.cycles, "missed_cycles": r.missed_cycles, "late_feedback": r.late_feedback,
            "late_syncs": r.late_syncs, "malformed": r.malformed,
            "latency_us": {"p50": p50, "p99": p99, "max": max},
            "max_error_rad": t.max_error, "rms_error_rad": rms, "max_force_n": r.max_force,
            "saturated": r.saturated, "fk_fallbacks": t.fk_fallbacks,
            "stopped_early": r.stopped_early, "stop_confirmed": !r.stop_timed_out,
            "bus_errors": r.bus_errors.iter().map(|c| c.to_string()).collect::<Vec<_>>(),
            "captured_frames": captured, "rt_priority": args.rt_priority,
            "time_scale": args.time_scale, "lockstep": args.lockstep,
            "skipped_cycles": r.skipped_cycles, "stalls": r.stalls,
            "stopped_by_operator": r.stopped_by_operator,
            "stopped_immediately": r.stopped_immediately,
            "signal": signals::received().filter(|_| r.stopped_by_operator).map(signals::name),
        });
        return write_out(out, &(v.to_string() + "\n"));
    }
    let us = |v: Option<u32>| v.map_or("-".to_string(), |v| v.to_string());
    let mut s = format!(
        "bring-up {:.3} s; {} cycles at {} Hz ({}, {}); missed {} late feedback {} late SYNCs {} malformed {}\n\
         SYNC-to-setpoint latency p50 {} us, p99 {} us, max {} us\n\
         tracking (FK estimate vs desired): max {:.3e} rad, RMS {:.3e} rad; FK fallbacks {}\n\
         max force {:.1} N, saturated setpoints {}\n",
        r.bring_up_s,
        r.cycles,
        args.rate,
        args.law.as_str(),
        args.fk,
        r.missed_cycles,
        r.late_feedback,
        r.late_syncs,
        r.malformed,
        us(p50),
        us(p99),
        us(max),
        t.max_error,
        rms,
        t.fk_fallbacks,
        r.max_force,
        r.saturated
    );
    if r.skipped_cycles > 0 {
        s += &format!(
            "skipped {} cycle slots after {} stalls\n",
            r.skipped_cycles, r.stalls
        );
    }
    match &r.stopped_early {
        Some(why) => s += &format!("stopped early: {why}\n"),
        None => s += "completed\n",
    }
    s += if r.stop_timed_out {
        "safe stop: NOT confirmed by every drive\n"
    } else {
        "safe stop: all drives stopped (holding)\n"
    };
    if let Some(n) = captured {
        s += &format!("captured {n} frames\n");
    }
    write_out(out, &s)
}
