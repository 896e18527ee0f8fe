//! `firmware-sim run`: the closed-loop simulation; `firmware-sim can`: the
//! same controller as the controller node on a CAN bus. See the library docs.

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand, ValueEnum};
use firmware_sim::{can_node, Precision, Sample, Setup, SimError, Summary};
use shoulder_bus::master_loop::LoopConfig;
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::VIRTUAL;
use shoulder_core::control::ControlLaw;
use shoulder_core::trajectory::Reference;
use shoulder_core::{trajectory, Geometry};
use shoulder_params::fkm::FkChoice;

/// Gauss-Newton steps after a learned FK estimate unless `--fk-refine`
/// says otherwise: one step (the documented recipe, docs/control.md).
const DEFAULT_FK_REFINE: u8 = 1;
use shoulder_params::motion::{Motion, START_TOLERANCE};
use shoulder_params::Params;
use shoulder_sim::miswire::Miswiring;
use shoulder_sim::virtual_sim::VirtualSim;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Writes `text` to stdout without panicking: a reader that went away
/// (`| head`) ends the output, not the program (a `can` run still stops
/// safely and writes its files); any other write error is said on stderr.
fn emit(text: &str) {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("error: writing to stdout: {e}");
        }
    }
}

/// `println!` through [`emit`].
macro_rules! out {
    ($($arg:tt)*) => {
        emit(&format!("{}\n", format_args!($($arg)*)))
    };
}

/// Runs the Hydraulic Shoulder controller against the simulated machine.
#[derive(Debug, Parser)]
#[command(name = "firmware-sim", version, about)]
struct Cli {
    /// Parameter file (TOML, see `host params`).
    #[arg(long, global = true, value_name = "FILE")]
    params: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Closed-loop run on a trajectory; writes summary, time series, plots.
    Run(RunArgs),
    /// The same controller as the controller node on a CAN bus (the MCU on
    /// the bus): NMT bring-up, SYNC, feedback, setpoints, safe stop, against
    /// `host --iface IFACE sim` (or the in-process simulated shoulder with
    /// `--iface virtual`); writes the same summary, time series, plots.
    Can(CanArgs),
    /// Frequency response of one drive's force loop with the piston held
    /// (the `[hydraulic]` section): Bode plot, -3 dB bandwidth, delay.
    Bode(BodeArgs),
}

/// `bode`: where to write the plot.
#[derive(Debug, clap::Args)]
struct BodeArgs {
    /// Output PNG.
    #[arg(long, default_value = "force_bode.png")]
    out: PathBuf,
    /// Sine amplitude of the force command (N).
    #[arg(long, default_value_t = 100.0)]
    amplitude: f64,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// `run --controller`: one law of the core's table, or both of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Laws {
    One(ControlLaw),
    Both,
}

/// The extra choice of `run --controller`.
const BOTH: &str = "both";

impl std::fmt::Display for Laws {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Laws::One(l) => l.fmt(f),
            Laws::Both => f.write_str(BOTH),
        }
    }
}

impl Laws {
    fn list(self) -> Vec<ControlLaw> {
        match self {
            Laws::One(l) => vec![l],
            Laws::Both => ControlLaw::ALL.to_vec(),
        }
    }
}

/// The names and help of [`ControlLaw::ALL`] (the core's table), and
/// `both` when `with_both`.
fn laws_parser(with_both: bool) -> impl TypedValueParser<Value = Laws> {
    let both = PossibleValue::new(BOTH).help("Both, one after the other, plotted side by side");
    let names = ControlLaw::ALL
        .map(|l| PossibleValue::new(l.as_str()).help(l.help()))
        .into_iter()
        .chain(with_both.then_some(both));
    PossibleValuesParser::new(names)
        .map(|s| ControlLaw::from_name(&s).map_or(Laws::Both, Laws::One))
}

/// `--fk`: a name of [`shoulder_core::control::FkMethod::ALL`] (the core's table) or a model file.
fn fk_parser(s: &str) -> Result<FkChoice, String> {
    FkChoice::parse(s)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PrecisionArg {
    F32,
    F64,
}

#[derive(Debug, clap::Args)]
struct RunArgs {
    /// Control law.
    #[arg(long, value_parser = laws_parser(true), default_value_t = Laws::One(ControlLaw::ComputedTorque))]
    controller: Laws,
    /// Pace by the wall clock and measure jitter and deadline misses.
    #[arg(long)]
    realtime: bool,
    #[command(flatten)]
    common: CommonArgs,
}

#[derive(Debug, clap::Args)]
struct CanArgs {
    /// CAN interface: `virtual` (in-process bus with the simulated shoulder
    /// on it) or a SocketCAN interface such as vcan0 (start
    /// `host --iface vcan0 sim` first).
    #[arg(long, default_value = "virtual")]
    iface: String,
    /// Control law.
    #[arg(long, value_parser = laws_parser(false), default_value_t = Laws::One(ControlLaw::ComputedTorque))]
    controller: Laws,
    /// Lockstep: the controller node and the simulated shoulder in
    /// simulated time on one thread (deterministic, as fast as the machine
    /// allows); `--iface virtual` only.
    #[arg(long)]
    lockstep: bool,
    /// The bus configuration (TOML: drives, identities, profiles, init
    /// SDOs, timeouts; docs/can.md of the workspace); default: the
    /// built-in `can/bus.toml`.
    #[arg(long, value_name = "FILE")]
    bus: Option<PathBuf>,
    #[command(flatten)]
    common: CommonArgs,
}

/// Options shared by `run` and `can`.
#[derive(Debug, clap::Args)]
struct CommonArgs {
    /// FK engine in the loop: `closed-form`, `least-squares`, or a trained
    /// model `FILE.fkm` (`host fk train`), whose estimates are checked
    /// through the IK and refined by least squares when they cannot be
    /// vouched for.
    #[arg(long, value_parser = fk_parser, default_value = "closed-form", value_name = "ENGINE|FILE.fkm")]
    fk: FkChoice,
    /// With `--fk FILE.fkm`: run the model's integer-only path (lengths in
    /// um, angles in urad; MLP and ANFIS models) instead of its float one.
    #[arg(long)]
    fixed_point: bool,
    /// With `--fk FILE.fkm`: refine every estimate by this many
    /// Gauss-Newton steps (learned-plus-refined FK; 0: the bare model, only
    /// the estimates that cannot be vouched for refined, to convergence).
    /// Default 1, the documented recipe for a learned FK in the loop
    /// (docs/control.md, "Learned FK in the loop").
    #[arg(long, value_parser = clap::value_parser!(u8).range(0..=20))]
    fk_refine: Option<u8>,
    /// `sample` (the project's sample trajectory) or a trajectory CSV: via
    /// points, or samples of any length (`# trajectory: samples`, or the
    /// rate columns), through a C2 spline; checked against the machine
    /// before the start (docs/control.md, "Trajectories").
    #[arg(long, default_value = "sample")]
    trajectory: String,
    /// Control rate (Hz); default from the parameter file (1000).
    #[arg(long)]
    rate: Option<f64>,
    /// Relative error of the controller's masses and inertias (0.2 = +20 %).
    #[arg(long, allow_hyphen_values = true)]
    uncertainty: Option<f64>,
    /// Simulated duration (s); default: the trajectory plus 0.5 s.
    #[arg(long)]
    duration: Option<f64>,
    /// Scalar of the controller.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F32)]
    precision: PrecisionArg,
    /// Output directory (created).
    #[arg(long)]
    out: PathBuf,
    /// Skip the plots.
    #[arg(long)]
    no_plots: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        // An operator stop (SIGINT, SIGTERM, SIGHUP) ends `can` safely, with
        // its outputs, and exits 128 + the signal as a shell expects.
        Ok(()) if shoulder_bus::signals::STOP.requested() => {
            let sig = shoulder_bus::signals::received().unwrap_or(libc::SIGINT);
            eprintln!(
                "stopped by the operator ({})",
                shoulder_bus::signals::name(sig)
            );
            ExitCode::from((128 + sig).clamp(0, 255) as u8)
        }
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> Result<(), String> {
    let params = Params::load_or_default(cli.params.as_deref()).map_err(|e| e.to_string())?;
    match &cli.command {
        Command::Run(args) => run_closed_loop(&params, args).map_err(|e| e.to_string()),
        Command::Can(args) => run_on_can(&params, args).map_err(|e| e.to_string()),
        Command::Bode(args) => run_bode(&params, args).map_err(|e| e.to_string()),
    }
}

fn run_bode(params: &Params, args: &BodeArgs) -> Result<(), SimError> {
    let pp = params.plant_params();
    let hp = pp.hydraulic;
    hp.validate(pp.force_limit, pp.dt).map_err(|e| {
        let e = shoulder_plant::PlantError::from(e);
        SimError::Config(format!("[hydraulic] {e}"))
    })?;
    if !(args.amplitude.is_finite() && args.amplitude > 0.0 && args.amplitude <= pp.force_limit) {
        return Err(SimError::Config(format!(
            "--amplitude must be in (0, {}] N",
            pp.force_limit
        )));
    }
    let h = pp.dt / hp.substeps as f64;
    let every = hp.substeps_per_drive_update(pp.dt);
    let b = firmware_sim::bode::sweep(&hp, h, every, args.amplitude, pp.force_lag);
    firmware_sim::bode::plot(&args.out, &b)?;
    if args.json {
        out!("{}", serde_json::to_string_pretty(&b).unwrap_or_default());
    } else {
        let bw = b
            .bandwidth_hz
            .map_or("above 1000 Hz".into(), |f| format!("{f:.1} Hz"));
        out!(
            "force loop, piston held, +-{} N: -3 dB at {bw}",
            args.amplitude
        );
        out!(
            "equivalent delay {:.2} ms at 10 Hz, {:.2} ms at 50 Hz (first-order lag {:.2} ms: -3 dB at {:.1} Hz)",
            b.delay_10hz * 1e3,
            b.delay_50hz * 1e3,
            pp.force_lag * 1e3,
            1.0 / (2.0 * std::f64::consts::PI * pp.force_lag)
        );
        out!(
            "linearised time constant {:.2} ms",
            hp.force_loop_time_constant() * 1e3
        );
        out!("wrote {}", args.out.display());
    }
    Ok(())
}

fn io_err(path: &Path, source: std::io::Error) -> SimError {
    SimError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn rms_norm(s: &Summary) -> f64 {
    s.rms_error_rad.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// What `run` and `can` build from the common options: the trajectory, the
/// controller settings (law still to choose), the model error, the duration.
struct Common {
    traj: Motion,
    controller: shoulder_core::ControllerParams<f64>,
    model_error: f64,
    duration: f64,
    learned: Option<firmware_sim::LearnedLoop>,
}

fn common(params: &Params, args: &CommonArgs) -> Result<Common, SimError> {
    let geometry = Geometry::<f64>::new(&params.geometry.to_core())
        .map_err(|e| SimError::Config(e.to_string()))?;
    let traj = if args.trajectory == "sample" {
        Motion::from(
            trajectory::samples::tracking(&geometry)
                .map_err(|e| SimError::Config(format!("sample trajectory: {e}")))?,
        )
    } else {
        firmware_sim::load_trajectory_csv(Path::new(&args.trajectory), &geometry)?
    };
    let mut controller = params.controller_params::<f64>();
    if let Some(rate) = args.rate {
        if !(rate.is_finite() && rate > 0.0 && rate <= 100_000.0) {
            return Err(SimError::Config("--rate must be in (0, 100000] Hz".into()));
        }
        params
            .check_control_rate(rate)
            .map_err(|m| SimError::Config(format!("--rate: {m}")))?;
        controller.period = 1.0 / rate;
    }
    controller.fk = args.fk.method();
    let learned = match &args.fk {
        FkChoice::Model(path) => {
            let mut l = firmware_sim::LearnedLoop::new(
                shoulder_params::fkm::load_for(path, params)
                    .map_err(|e| SimError::Config(e.to_string()))?,
                args.precision == PrecisionArg::F32,
                args.fixed_point,
            );
            l.refine_steps = args.fk_refine.unwrap_or(DEFAULT_FK_REFINE);
            Some(l)
        }
        FkChoice::Method(_) if args.fixed_point || args.fk_refine.is_some() => {
            return Err(SimError::Config(
                "--fixed-point and --fk-refine need a model: --fk FILE.fkm".into(),
            ))
        }
        FkChoice::Method(_) => None,
    };
    // Checked against the machine before anything moves.
    shoulder_params::motion::check_motion(&traj, params, 1.0 / controller.period).map_err(
        |message| shoulder_params::trajectory_csv::TrajectoryFileError::Rejected {
            origin: args.trajectory.clone(),
            message,
        },
    )?;
    let model_error = args.uncertainty.unwrap_or(params.control.model_error);
    if !(model_error.is_finite() && model_error > -1.0 && model_error < 10.0) {
        return Err(SimError::Config("--uncertainty must be in (-1, 10)".into()));
    }
    let duration = args
        .duration
        .unwrap_or(traj.end_time() - traj.start_time() + 0.5);
    if !(duration.is_finite() && duration > 0.0 && duration <= 3600.0) {
        return Err(SimError::Config("--duration must be in (0, 3600] s".into()));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| io_err(&args.out, e))?;
    Ok(Common {
        traj,
        controller,
        model_error,
        duration,
        learned,
    })
}

fn precision(p: PrecisionArg) -> Precision {
    match p {
        PrecisionArg::F32 => Precision::F32,
        PrecisionArg::F64 => Precision::F64,
    }
}

fn run_closed_loop(params: &Params, args: &RunArgs) -> Result<(), SimError> {
    let Common {
        traj,
        controller,
        model_error,
        duration,
        learned,
    } = common(params, &args.common)?;
    let laws = args.controller.list();
    let args_out = &args.common.out;
    let mut runs: Vec<(Summary, Vec<Sample>)> = Vec::new();
    for law in laws {
        let setup = Setup {
            geometry: params.geometry.to_core(),
            dynamics: params.dynamics_params(),
            model_error,
            plant: params.plant_params(),
            controller: shoulder_core::ControllerParams { law, ..controller },
            precision: precision(args.common.precision),
            realtime: args.realtime,
            duration,
            supervision: Some(params.supervision.to_core()),
            learned: learned.clone(),
        };
        let mut samples = Vec::new();
        let summary = firmware_sim::run(&setup, &traj, &mut |s| samples.push(*s))?;
        emit(&summary.to_text());
        let name = law.as_str();
        let csv = args_out.join(format!("timeseries_{name}.csv"));
        firmware_sim::write_csv(&csv, &samples)?;
        let json = args_out.join(format!("summary_{name}.json"));
        let text = serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n";
        shoulder_params::files::write_atomic(&json, text.as_bytes())?;
        runs.push((summary, samples));
    }
    if !args.common.no_plots {
        let titled: Vec<(String, &[Sample])> = runs
            .iter()
            .map(|(s, x)| {
                let name = ControlLaw::from_name(s.controller)
                    .unwrap_or_default()
                    .title();
                (
                    format!("{name} ({:+.0} % model)", s.model_error * 100.0),
                    x.as_slice(),
                )
            })
            .collect();
        firmware_sim::plots::write(args_out, "closed_loop", &titled)?;
    }
    if runs.len() == 2 {
        let (ct, pd) = (&runs[0].0, &runs[1].0);
        out!(
            "PD / computed torque: max error {:.0}x, RMS error {:.0}x",
            pd.max_error() / ct.max_error(),
            rms_norm(pd) / rms_norm(ct)
        );
    }
    out!("wrote {}", args_out.display());
    // A motion fault stopped a run: its outputs are written; the shell
    // sees a failure naming the fault.
    if let Some((s, _)) = runs.iter().find(|(s, _)| s.motion_fault.is_some()) {
        return Err(SimError::Config(format!(
            "the {} run was stopped at cycle {}: {}",
            s.controller,
            s.motion_fault_cycle.unwrap_or(0),
            s.motion_fault.as_deref().unwrap_or("motion fault")
        )));
    }
    Ok(())
}

fn run_on_can(params: &Params, args: &CanArgs) -> Result<(), SimError> {
    if args.lockstep {
        shoulder_sim::lockstep::check_lockstep(&args.iface, 1.0)?;
    }
    shoulder_bus::signals::install();
    let c = common(params, &args.common)?;
    // `laws_parser(false)`: one law.
    let law = args.controller.list()[0];
    let setup = Setup {
        geometry: params.geometry.to_core(),
        dynamics: params.dynamics_params(),
        model_error: c.model_error,
        plant: params.plant_params(),
        controller: shoulder_core::ControllerParams {
            law,
            ..c.controller
        },
        precision: precision(args.common.precision),
        realtime: !args.lockstep,
        duration: c.duration,
        supervision: Some(params.supervision.to_core()),
        learned: c.learned.clone(),
    };
    let bus_file = shoulder_params::bus::BusConfig::load_or_default(args.bus.as_deref())?;
    let mut config = LoopConfig::default().with_force_limit(setup.plant.force_limit);
    bus_file.apply(&mut config.master);
    let drives = shoulder_sim::virtual_sim::sim_drives(&bus_file);
    let (run, plant) = if args.iface == VIRTUAL {
        // The in-process shoulder starts where `host sim` does.
        let geometry = Geometry::<f64>::new(&params.geometry.to_core())
            .map_err(|e| SimError::Config(e.to_string()))?;
        let home = trajectory::samples::tracking(&geometry)
            .map_err(|e| SimError::Config(format!("sample trajectory: {e}")))?
            .sample(0.0)
            .theta;
        shoulder_params::motion::check_start(&c.traj, &home, START_TOLERANCE).map_err(|m| {
            SimError::Config(format!(
                "--trajectory must start where the simulated shoulder starts (the sample \
                 trajectory's start): {m}"
            ))
        })?;
        let bus = VirtualBus::new();
        if args.lockstep {
            let mut lb = shoulder_sim::lockstep::shoulder_with(&bus, params, drives)?;
            let clock = lb.clock();
            let run = can_node::run_on_bus_with_clock(&setup, &c.traj, &mut lb, &config, clock)?;
            let (sim_report, legs) = lb.into_parts();
            (run, Some((sim_report, legs.theta())))
        } else {
            let sim =
                VirtualSim::start_configured(&bus, params, None, 1.0, drives, Miswiring::none())?;
            let mut ep = bus.endpoint();
            let run = can_node::run_on_bus(&setup, &c.traj, &mut ep, &config);
            let (sim_report, legs) = sim.stop()?;
            (run?, Some((sim_report, legs.theta())))
        }
    } else {
        let mut bus = shoulder_bus::open(&args.iface)?;
        (
            can_node::run_on_bus(&setup, &c.traj, bus.as_mut(), &config)?,
            None,
        )
    };
    let s = &run.summary;
    let r = &run.report;
    emit(&s.to_text());
    let us = |p: f64| r.latency_quantile(p).map_or("-".into(), |v| v.to_string());
    out!(
        "  CAN {}: bring-up {:.3} s; missed cycles {}, late feedback {}, late SYNCs {}, \
         malformed {}; SYNC-to-setpoint p50 {} us, p99 {} us, max {} us",
        args.iface,
        r.bring_up_s,
        r.missed_cycles,
        r.late_feedback,
        r.late_syncs,
        r.malformed,
        us(0.5),
        us(0.99),
        us(1.0)
    );
    out!(
        "  tracking is the FK estimate vs desired (the controller sees only the bus); {}; {}",
        match &r.stopped_early {
            Some(why) => format!("stopped early: {why}"),
            None => "completed".into(),
        },
        if r.stop_timed_out {
            "safe stop NOT confirmed by every drive"
        } else {
            "safe stop confirmed by all drives"
        }
    );
    if let Some((sr, th)) = &plant {
        let end = c.traj.desired(c.traj.end_time()).theta;
        out!(
            "  plant (true): final angles {:.4} {:.4} {:.4} rad, trajectory end {:.4} {:.4} {:.4} rad; \
             slipped {:.3} s",
            th[0], th[1], th[2], end[0], end[1], end[2], sr.slipped_s
        );
    }
    let out = &args.common.out;
    let name = law.as_str();
    firmware_sim::write_csv(
        &out.join(format!("timeseries_can_{name}.csv")),
        &run.samples,
    )?;
    let bus = serde_json::json!({
        "iface": args.iface, "lockstep": args.lockstep, "bring_up_s": r.bring_up_s, "cycles": r.cycles,
        "missed_cycles": r.missed_cycles, "late_feedback": r.late_feedback,
        "late_syncs": r.late_syncs, "malformed": r.malformed,
        "latency_us": {"p50": r.latency_quantile(0.5), "p99": r.latency_quantile(0.99),
                       "max": r.latency_quantile(1.0)},
        "stopped_early": r.stopped_early, "stop_confirmed": !r.stop_timed_out,
        "stopped_by_operator": r.stopped_by_operator,
        "stopped_immediately": r.stopped_immediately,
        "plant_final_theta_rad": plant.as_ref().map(|(_, th)| [th[0], th[1], th[2]]),
    });
    let json = out.join(format!("summary_can_{name}.json"));
    let text = serde_json::to_string_pretty(&serde_json::json!({"summary": s, "bus": bus}))
        .unwrap_or_default()
        + "\n";
    shoulder_params::files::write_atomic(&json, text.as_bytes())?;
    if !args.common.no_plots {
        let title = format!("{} over CAN ({}), FK estimate", law.title(), args.iface);
        firmware_sim::plots::write(out, "closed_loop_can", &[(title, run.samples.as_slice())])?;
    }
    out!("wrote {}", out.display());
    if r.stopped_by_operator {
        // The safe stop and the outputs are done; main reports the signal.
        return Ok(());
    }
    if r.stopped_early.is_some() || r.stop_timed_out {
        return Err(SimError::Config(format!(
            "the run on the bus did not complete cleanly: {}",
            r.stopped_early
                .as_deref()
                .unwrap_or("the stop was not confirmed by every drive")
        )));
    }
    Ok(())
}
