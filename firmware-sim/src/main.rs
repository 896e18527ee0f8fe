//! `firmware-sim run`: the closed-loop simulation. See the library docs.

use clap::{Parser, Subcommand, ValueEnum};
use firmware_sim::{Precision, Sample, Setup, SimError, Summary};
use shoulder_core::control::{ControlLaw, FkMethod};
use shoulder_core::{trajectory, Geometry};
use shoulder_host::Params;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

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
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum LawArg {
    /// Computed torque (seed 001 eq. (18)).
    Ct,
    /// PD with the same gains.
    Pd,
    /// Both, one after the other, plotted side by side.
    Both,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FkArg {
    ClosedForm,
    LeastSquares,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PrecisionArg {
    F32,
    F64,
}

#[derive(Debug, clap::Args)]
struct RunArgs {
    /// Control law.
    #[arg(long, value_enum, default_value_t = LawArg::Ct)]
    controller: LawArg,
    /// FK engine in the loop.
    #[arg(long, value_enum, default_value_t = FkArg::ClosedForm)]
    fk: FkArg,
    /// `sample` (the project's sample trajectory) or a CSV file of via
    /// points `t,theta_x,theta_y,theta_z`.
    #[arg(long, default_value = "sample")]
    trajectory: String,
    /// Control rate (Hz); default from the parameter file (1000).
    #[arg(long)]
    rate: Option<f64>,
    /// Pace by the wall clock and measure jitter and deadline misses.
    #[arg(long)]
    realtime: bool,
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
    }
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

fn run_closed_loop(params: &Params, args: &RunArgs) -> Result<(), SimError> {
    let geometry = Geometry::<f64>::new(&params.geometry.to_core())
        .map_err(|e| SimError::Config(e.to_string()))?;
    let traj = if args.trajectory == "sample" {
        trajectory::sample(&geometry)
            .map_err(|e| SimError::Config(format!("sample trajectory: {e}")))?
    } else {
        let text = std::fs::read_to_string(&args.trajectory)
            .map_err(|e| io_err(Path::new(&args.trajectory), e))?;
        firmware_sim::parse_trajectory_csv(&text, &args.trajectory, &geometry)?
    };
    let mut controller = params.controller_params::<f64>();
    if let Some(rate) = args.rate {
        if !(rate.is_finite() && rate > 0.0 && rate <= 100_000.0) {
            return Err(SimError::Config("--rate must be in (0, 100000] Hz".into()));
        }
        controller.period = 1.0 / rate;
    }
    controller.fk = match args.fk {
        FkArg::ClosedForm => FkMethod::ClosedForm,
        FkArg::LeastSquares => FkMethod::LeastSquares,
    };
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
    let laws: Vec<ControlLaw> = match args.controller {
        LawArg::Ct => vec![ControlLaw::ComputedTorque],
        LawArg::Pd => vec![ControlLaw::Pd],
        LawArg::Both => vec![ControlLaw::ComputedTorque, ControlLaw::Pd],
    };
    std::fs::create_dir_all(&args.out).map_err(|e| io_err(&args.out, e))?;
    let mut runs: Vec<(Summary, Vec<Sample>)> = Vec::new();
    for law in laws {
        let setup = Setup {
            geometry: params.geometry.to_core(),
            dynamics: params.dynamics.to_core(),
            model_error,
            plant: params.plant_params(),
            controller: shoulder_core::ControllerParams { law, ..controller },
            precision: match args.precision {
                PrecisionArg::F32 => Precision::F32,
                PrecisionArg::F64 => Precision::F64,
            },
            realtime: args.realtime,
            duration,
        };
        let mut samples = Vec::new();
        let summary = firmware_sim::run(&setup, &traj, &mut |s| samples.push(*s))?;
        print!("{}", summary.to_text());
        let name = law.as_str();
        let csv = args.out.join(format!("timeseries_{name}.csv"));
        firmware_sim::write_csv(&csv, &samples)?;
        let json = args.out.join(format!("summary_{name}.json"));
        let text = serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n";
        std::fs::write(&json, text).map_err(|e| io_err(&json, e))?;
        runs.push((summary, samples));
    }
    if !args.no_plots {
        let titled: Vec<(String, &[Sample])> = runs
            .iter()
            .map(|(s, x)| {
                let name = if s.controller == "ct" {
                    "computed torque"
                } else {
                    "PD"
                };
                (
                    format!("{name} ({:+.0} % model)", s.model_error * 100.0),
                    x.as_slice(),
                )
            })
            .collect();
        firmware_sim::plots::write(&args.out, "closed_loop", &titled)?;
    }
    if runs.len() == 2 {
        let (ct, pd) = (&runs[0].0, &runs[1].0);
        println!(
            "PD / computed torque: max error {:.0}x, RMS error {:.0}x",
            pd.max_error() / ct.max_error(),
            rms_norm(pd) / rms_norm(ct)
        );
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
