//! `host fk train|eval|sweep|export`: the learned forward kinematics
//! (seed 000), and the learned engine of `host kin fk --engine FILE`.
//!
//! Progress goes to stderr: a progress bar (epoch, loss, ETA) on a terminal,
//! one plain line per 5 % otherwise. Results go to stdout, as text or, with
//! `--json`, as one JSON object:
//!
//! * `eval`: `{"model", "parameters", "train_time_s", "inference_ns_per_call",
//!   "trajectory": {"source", "samples", "out_of_domain", "per_angle":
//!   [{"emax","sse","mse","mae"} x3], "all": {..}, "paper": {"label",
//!   "per_angle": [[emax, sse, mse, mae] x3]}}, "test": {same without paper}}`;
//! * `train`: `{"out", "model", "parameters", "train_time_s", "epochs",
//!   "gamma", "test": {..}, "trajectory": {..}}`;
//! * `sweep`: `{"rows": [{"label", "parameters", "train_time_s", "test_mse",
//!   "test_mae", "test_emax", "trajectory_emax", "paper": {..}|null}]}`.

use super::args::{check_count, parse_floats, parse_list, parse_sizes};
use super::write_out;
use crate::error::{HostError, Result};
use clap::{Args, Subcommand, ValueEnum};
use serde_json::{json, Value};
use shoulder_core::{kinematics, Pose};
use shoulder_params::Params;
use shoulder_train::anfis_train::AnfisConfig;
use shoulder_train::data::DataConfig;
use shoulder_train::eval::{inference_ns, load_for, model_geometry, paper_row, trajectory_stats};
use shoulder_train::export::{self, Scalar};
use shoulder_train::fit::{self, Fitted, Learner};
use shoulder_train::metrics::ErrorStats;
use shoulder_train::mlp_train::MlpConfig;
use shoulder_train::model::{ActivationKind, Model};
use shoulder_train::paper::{self, TrackingRow, TrainingRow};
use shoulder_train::pnn_train::{PdSchedule, PnnConfig, PnnInputs};
use shoulder_train::rbf_train::RbfConfig;
use shoulder_train::trajectory::{self, TrajectoryPoint};
use shoulder_train::{file, Progress};
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::PathBuf;

/// Learned forward-kinematics commands.
#[derive(Debug, Subcommand)]
pub enum FkCommand {
    /// Train a model and write it to a model file.
    Train {
        /// Model and data settings.
        #[command(flatten)]
        spec: TrainArgs,
        /// Model file to write.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
    },
    /// Evaluate a model on a trajectory and on its test set (Table V).
    Eval {
        /// Model file.
        #[arg(long, value_name = "FILE")]
        model: PathBuf,
        /// CSV trajectory (t,theta_x,theta_y,theta_z; rad); default: the
        /// built-in sample trajectory.
        #[arg(long, value_name = "CSV")]
        trajectory: Option<PathBuf>,
        /// Also run the integer-only path (MLP and ANFIS models) beside the
        /// f32 one.
        #[arg(long)]
        fixed_point: bool,
        /// Also evaluate over the whole workspace: an N^3 grid of poses
        /// (faces and corners included; default N = 101, 1,030,301 poses),
        /// in every precision the model has: worst and 99.9th-percentile
        /// error, answers flagged by the engine or refused by the IK
        /// residual check, worst unflagged error.
        #[arg(long, value_name = "N", num_args = 0..=1, default_missing_value = "101")]
        workspace: Option<usize>,
    },
    /// Train the rows of Table I (MLP) or a spread sweep (Table II, RBF).
    Sweep {
        /// Model type.
        #[arg(long, value_enum)]
        model: ModelKind,
        /// Few samples, few epochs, one row per table: for CI.
        #[arg(long)]
        quick: bool,
        /// Total number of samples (train + validation + test); default 3000
        /// (MLP, RBF), 15,000 (PNN, as in the paper), 2143 (ANFIS: 1500 for
        /// training, as in the paper).
        #[arg(long)]
        samples: Option<usize>,
        /// MLP epochs per row.
        #[arg(long, default_value_t = 300)]
        epochs: usize,
        /// Seed of data and initial weights.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// One table with every FK engine: accuracy, noise, time,
    /// instructions, model size (see `scripts/fk-table.sh`).
    Table(super::fk_table::TableArgs),
    /// Write a model as Rust source with `const` weights.
    Export {
        /// Model file.
        #[arg(long, value_name = "FILE")]
        model: PathBuf,
        /// Rust file to write.
        #[arg(long, value_name = "OUT.rs")]
        rust: PathBuf,
        /// Scalar type of the constants.
        #[arg(long, value_enum, default_value_t = ScalarArg::F32)]
        scalar: ScalarArg,
    },
}

/// Model type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelKind {
    /// Multilayer perceptron (LM + Bayesian regularisation).
    Mlp,
    /// Gaussian RBF network (OLS centre selection).
    Rbf,
    /// Polynomial neural network (GMDH), one per angle.
    Pnn,
    /// ANFIS (3 bell functions per input, 81 rules), one per angle.
    Anfis,
}

/// Settings of `host fk train`.
#[derive(Debug, Clone, Args)]
pub struct TrainArgs {
    /// Model type.
    #[arg(long, value_enum)]
    pub model: ModelKind,
    /// MLP hidden layer sizes: `S` or `S1,S2`.
    #[arg(long, default_value = "12,15", value_name = "S[,S2]")]
    pub hidden: String,
    /// MLP hidden-unit transfer function.
    #[arg(long, value_enum, default_value_t = ActivationArg::Tanh)]
    pub activation: ActivationArg,
    /// MLP: maximum number of Levenberg-Marquardt epochs.
    #[arg(long, default_value_t = 500)]
    pub epochs: usize,
    /// MLP: wall-clock budget in seconds (stops after the epoch that exceeds it).
    #[arg(long, value_name = "S")]
    pub time_limit: Option<f64>,
    /// RBF: spreads to try, comma-separated (normalised units); the best on
    /// the validation set is kept. The RBF defaults (400 centres of 2000
    /// candidates, spreads 0.3, 0.5, 0.8, 4000 samples) are the recipe of
    /// the 4-400-3 model of docs/learned-fk.md.
    #[arg(long, default_value = "0.3,0.5,0.8", value_name = "S[,S..]")]
    pub spread: String,
    /// RBF: largest number of centres.
    #[arg(long, default_value_t = 400)]
    pub centres: usize,
    /// RBF: number of training inputs offered as candidate centres.
    #[arg(long, default_value_t = 2000)]
    pub candidates: usize,
    /// RBF: smallest ridge of the output least squares, relative to the
    /// largest squared singular value; larger decades are tried until the
    /// f32 rounding bound fits 1e-5 (normalised).
    #[arg(long, default_value_t = RbfConfig::default().ridge)]
    pub ridge: f64,
    /// PNN: polynomial of the partial descriptions.
    #[arg(long, value_enum, default_value_t = PdArg::BiquadraticToBicubic)]
    pub pd: PdArg,
    /// PNN: largest number of layers (`numl`, at most 25).
    #[arg(long, default_value_t = 10)]
    pub layers: usize,
    /// PNN: partial descriptions kept per layer (`rempd`, at most 15).
    #[arg(long, default_value_t = 14)]
    pub keep: usize,
    /// PNN: network inputs: `lengths` (the paper's), `squared` (plus the
    /// closed form's q_i, affine in l_i^2) or `planar` (plus its end-point
    /// coordinates P1x, P1y, P2x, P2y) or `rotation` (plus the rotation
    /// entries R12, R13, R22, R23 the closed form solves for).
    #[arg(long, value_enum, default_value_t = PnnInputsArg::Lengths)]
    pub pnn_inputs: PnnInputsArg,
    /// PNN: fit every candidate PD on this many training samples first and
    /// refit only the best 2 x rempd on all of them (faster; default: every
    /// candidate on all samples, as in the paper). At least 80; as many as
    /// the training samples or more means no screening.
    #[arg(long, value_name = "SAMPLES")]
    pub pnn_screen: Option<usize>,
    /// PNN: ridge of every partial description's least squares, relative
    /// to the mean diagonal of its normal equations (0 to 1e-2; default
    /// 1e-12, a whisper). Larger bounds the coefficients of the deep
    /// layers, whose inputs are nearly collinear (docs/learned-fk-iii.md).
    #[arg(long, default_value_t = shoulder_train::pnn_train::PNN_RIDGE_WHISPER, value_name = "R")]
    pub pnn_ridge: f64,
    /// PNN: growth of the ridge with depth: layer l fits with
    /// `--pnn-ridge x G^l` (capped at 1e-2; 0.1 to 10, default 1: the same
    /// ridge in every layer).
    #[arg(long, default_value_t = 1.0, value_name = "G")]
    pub pnn_ridge_growth: f64,
    /// ANFIS: hybrid-learning epochs (the paper: 2).
    #[arg(long, default_value_t = AnfisConfig::default().epochs)]
    pub anfis_epochs: usize,
    /// Total number of samples (train + validation + test); default 4000
    /// for RBF (the documented 400-centre recipe), 3000 for the others.
    /// ANFIS in the paper: 1500 training samples (`--samples 2143`); PNN:
    /// about 15,000.
    #[arg(long)]
    pub samples: Option<usize>,
    /// Fractions held out for validation and test.
    #[arg(long, default_value = "0.15,0.15", value_name = "VAL,TEST")]
    pub split: String,
    /// Gaussian noise on the leg lengths, standard deviation (m).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// The training box as a multiple of the workspace cube (1 to 1.5):
    /// above 1 the workspace's faces and corners are interior to the
    /// training data (docs/learned-fk-iii.md, "The whole workspace").
    #[arg(long = "box", default_value_t = 1.0, value_name = "SCALE")]
    pub box_scale: f64,
    /// How the training angles are drawn in the box: `uniform` (the
    /// paper's), `arcsine` (denser towards the faces and corners) or
    /// `mixed` (half of each).
    #[arg(long, default_value = "uniform", value_name = "uniform|arcsine|mixed")]
    pub sampling: String,
    /// Seed of the data and of the initial weights.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Fewest screening samples `--pnn-screen` takes: 4 per coefficient of the
/// largest PD (the trainer does not screen below 4 per coefficient of the
/// PD at hand, so fewer would silently mean no screening).
pub const PNN_SCREEN_MIN: usize = 80;

/// PNN network inputs (CLI form of [`PnnInputs`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PnnInputsArg {
    /// The four leg lengths (the paper's inputs).
    Lengths,
    /// Lengths plus q_i = (lb^2 + rho^2 - l_i^2) / 2.
    Squared,
    /// Lengths plus the end-point coordinates P1x, P1y, P2x, P2y.
    Planar,
    /// Lengths plus the rotation entries R12, R13, R22, R23.
    Rotation,
}

impl PnnInputsArg {
    /// The trainer's form.
    pub fn to_inputs(self) -> PnnInputs {
        match self {
            PnnInputsArg::Lengths => PnnInputs::Lengths,
            PnnInputsArg::Squared => PnnInputs::Squared,
            PnnInputsArg::Planar => PnnInputs::Planar,
            PnnInputsArg::Rotation => PnnInputs::Rotation,
        }
    }
}

/// PNN partial-description polynomial (CLI form).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PdArg {
    /// `c0 + c1 x1 + c2 x2`.
    Bilinear,
    /// Bilinear plus the three quadratic terms.
    Biquadratic,
    /// Biquadratic plus the four cubic terms.
    Bicubic,
    /// Biquadratic in the first layer, bicubic after.
    BiquadraticToBicubic,
    /// Full quadratic of three inputs in every layer (not in the paper).
    Triquadratic,
    /// Full cubic of three inputs in every layer (not in the paper).
    Tricubic,
}

impl PdArg {
    fn schedule(self) -> PdSchedule {
        match self {
            PdArg::Bilinear => PdSchedule::Bilinear,
            PdArg::Biquadratic => PdSchedule::Biquadratic,
            PdArg::Bicubic => PdSchedule::Bicubic,
            PdArg::BiquadraticToBicubic => PdSchedule::BiquadraticToBicubic,
            PdArg::Triquadratic => PdSchedule::Triquadratic,
            PdArg::Tricubic => PdSchedule::Tricubic,
        }
    }
}

/// Scalar type of exported constants (`shoulder_train::export::Scalar`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ScalarArg {
    /// Single precision (MCU with a single-precision FPU).
    F32,
    /// Double precision.
    F64,
}

impl From<ScalarArg> for Scalar {
    fn from(s: ScalarArg) -> Self {
        match s {
            ScalarArg::F32 => Scalar::F32,
            ScalarArg::F64 => Scalar::F64,
        }
    }
}

/// Hidden-unit transfer function (`shoulder_train::model::ActivationKind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ActivationArg {
    /// Hyperbolic tangent.
    Tanh,
    /// Logistic sigmoid.
    Logistic,
}

impl From<ActivationArg> for ActivationKind {
    fn from(a: ActivationArg) -> Self {
        match a {
            ActivationArg::Tanh => ActivationKind::Tanh,
            ActivationArg::Logistic => ActivationKind::Logistic,
        }
    }
}

/// Most training epochs (`--epochs`, `fk sweep --epochs`): about a day of
/// LM epochs on the 12-15 MLP at 3000 samples; more is a typo, not a plan.
pub const MAX_EPOCHS: usize = 100_000;
/// Most RBF centres (`--centres`): the OLS selection keeps an N x centres
/// matrix; 5000 centres of 2,000,000 samples is 80 GB.
pub const MAX_CENTRES: usize = 5000;
/// Longest `--time-limit` (s): a week.
pub const MAX_TIME_LIMIT_S: f64 = 7.0 * 86_400.0;
/// Largest `--noise` standard deviation (m): 1 cm, 10 000 x the LVDT
/// resolution (docs/design.md §2) and a tenth of the legs' stroke.
pub const MAX_NOISE_M: f64 = 0.01;

impl TrainArgs {
    /// `--samples`, or the model's default.
    pub fn samples(&self) -> usize {
        self.samples.unwrap_or(match self.model {
            ModelKind::Rbf => 4000,
            _ => 3000,
        })
    }

    /// Every numeric option in its range, whichever model uses it (an
    /// option the model ignores is still checked: a typo is refused, not
    /// silently unused).
    pub fn check(&self) -> Result<()> {
        let max = shoulder_train::data::MAX_SAMPLES;
        check_count("--samples", self.samples(), 1, max)?;
        check_count("--epochs", self.epochs, 1, MAX_EPOCHS)?;
        if let Some(t) = self.time_limit {
            if !(t.is_finite() && t > 0.0 && t <= MAX_TIME_LIMIT_S) {
                return Err(HostError::arg(
                    "--time-limit",
                    format!("must be a positive number of seconds, at most {MAX_TIME_LIMIT_S}"),
                ));
            }
        }
        check_count("--centres", self.centres, 1, MAX_CENTRES)?;
        check_count("--candidates", self.candidates, 1, max)?;
        if !(self.ridge.is_finite() && (0.0..1.0).contains(&self.ridge)) {
            return Err(HostError::arg(
                "--ridge",
                "must be in [0, 1) (relative to the largest squared singular value)",
            ));
        }
        check_count("--layers", self.layers, 1, 25)?;
        check_count("--keep", self.keep, 2, 15)?;
        if let Some(n) = self.pnn_screen {
            if n < PNN_SCREEN_MIN {
                return Err(HostError::arg(
                    "--pnn-screen",
                    format!(
                        "{n} samples cannot fit a PD: at least {PNN_SCREEN_MIN} \
                         (4 x the 20 terms of a tricubic)"
                    ),
                ));
            }
            check_count("--pnn-screen", n, PNN_SCREEN_MIN, max)?;
        }
        if !(self.pnn_ridge.is_finite() && (0.0..=1e-2).contains(&self.pnn_ridge)) {
            return Err(HostError::arg(
                "--pnn-ridge",
                "must be in [0, 1e-2] (relative to the mean diagonal of the normal equations)",
            ));
        }
        if !(self.pnn_ridge_growth.is_finite() && (0.1..=10.0).contains(&self.pnn_ridge_growth)) {
            return Err(HostError::arg("--pnn-ridge-growth", "must be in [0.1, 10]"));
        }
        check_count("--anfis-epochs", self.anfis_epochs, 1, 1000)?;
        if !(self.noise.is_finite() && (0.0..=MAX_NOISE_M).contains(&self.noise)) {
            return Err(HostError::arg(
                "--noise",
                format!("must be a standard deviation in [0, {MAX_NOISE_M}] m"),
            ));
        }
        Ok(())
    }

    fn data_config(&self) -> Result<DataConfig> {
        let split = parse_list::<2>("--split", &self.split)?;
        Ok(DataConfig {
            samples: self.samples(),
            seed: self.seed,
            noise_std: self.noise,
            val_fraction: split[0],
            test_fraction: split[1],
            box_scale: self.box_scale,
            sampling: shoulder_train::data::Sampling::parse(&self.sampling)
                .ok_or_else(|| HostError::arg("--sampling", "must be uniform, arcsine or mixed"))?,
        })
    }

    fn learner(&self) -> Result<Learner> {
        self.check()?;
        Ok(match self.model {
            ModelKind::Mlp => Learner::Mlp(MlpConfig {
                hidden: parse_sizes(&self.hidden)?,
                activation: self.activation.into(),
                epochs: self.epochs,
                seed: self.seed,
                time_limit_s: self.time_limit.unwrap_or(f64::INFINITY),
            }),
            ModelKind::Pnn => Learner::Pnn(PnnConfig {
                schedule: self.pd.schedule(),
                layers: self.layers,
                keep: self.keep,
                inputs: self.pnn_inputs.to_inputs(),
                screen: self.pnn_screen,
                ridge: self.pnn_ridge,
                ridge_growth: self.pnn_ridge_growth,
            }),
            ModelKind::Anfis => Learner::Anfis(AnfisConfig {
                epochs: self.anfis_epochs,
                ..AnfisConfig::default()
            }),
            ModelKind::Rbf => Learner::Rbf {
                config: RbfConfig {
                    max_centres: self.centres,
                    candidates: self.candidates,
                    ridge: self.ridge,
                    ..RbfConfig::default()
                },
                spreads: parse_floats("--spread", &self.spread)?,
            },
        })
    }
}

/// Reports training progress on stderr: a bar on a terminal, plain lines
/// otherwise.
struct Reporter {
    bar: Option<indicatif::ProgressBar>,
    label: String,
    last_line: usize,
    kind: ModelKind,
}

impl Reporter {
    fn new(label: &str, kind: ModelKind) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(1);
            let style = indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} {msg} ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> ");
            b.set_style(style);
            b.set_prefix(label.to_string());
            b
        });
        Reporter {
            bar,
            label: label.to_string(),
            last_line: 0,
            kind,
        }
    }

    /// What one step is: an MLP epoch, an RBF centre, or the network of
    /// one angle (PNN and ANFIS train one network per angle).
    fn unit(&self) -> &'static str {
        match self.kind {
            ModelKind::Mlp => "epoch",
            ModelKind::Rbf => "centre",
            ModelKind::Pnn | ModelKind::Anfis => "angle network",
        }
    }

    fn loss(&self, p: &Progress) -> String {
        match self.kind {
            ModelKind::Mlp => format!(
                "train mse {:.3e} val mse {:.3e} rad^2",
                p.train_mse, p.val_mse
            ),
            // `rbf_train::train`: the fraction of the targets' energy the
            // selected centres leave unexplained.
            ModelKind::Rbf => format!("unexplained energy fraction {:.3e}", p.train_mse),
            ModelKind::Pnn | ModelKind::Anfis => {
                let angle = ["theta_x", "theta_y", "theta_z"]
                    .get(p.step.wrapping_sub(1))
                    .copied()
                    .unwrap_or("?");
                format!(
                    "({angle}) done: train mse {:.3e} val mse {:.3e} rad^2",
                    p.train_mse, p.val_mse
                )
            }
        }
    }

    fn update(&mut self, p: Progress) {
        if let Some(b) = &self.bar {
            if p.step <= 1 {
                b.reset();
            }
            b.set_length(p.total as u64);
            b.set_position(p.step as u64);
            b.set_message(self.loss(&p));
        } else {
            let every = (p.total / 20).max(1);
            if p.step == 1 || p.step >= self.last_line + every || p.step == p.total {
                self.last_line = p.step;
                eprintln!(
                    "{}: {} {}/{} {}",
                    self.label,
                    self.unit(),
                    p.step,
                    p.total,
                    self.loss(&p)
                );
            }
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

fn stats_json(s: &ErrorStats) -> Value {
    serde_json::to_value(s).unwrap_or(Value::Null)
}

fn paper_json(p: &TrackingRow) -> Value {
    json!({"label": p.label, "per_angle": p.per_angle})
}

const ANGLES: [&str; 3] = ["theta_x", "theta_y", "theta_z"];

fn stats_table(s: &mut String, st: &ErrorStats, paper: Option<&TrackingRow>) {
    if let Some(p) = paper {
        let _ = writeln!(
            s,
            "  {:<8} {:>9} {:>8} {:>9} {:>8} {:>9} {:>8} {:>9} {:>8}",
            "angle", "Emax", "paper", "SSE", "paper", "MSE", "paper", "MAE", "paper"
        );
        for (k, a) in st.per_angle.iter().enumerate() {
            let q = p.per_angle[k];
            let _ = writeln!(
                s,
                "  {:<8} {:>9.2e} {:>8.2e} {:>9.2e} {:>8.2e} {:>9.2e} {:>8.2e} {:>9.2e} {:>8.2e}",
                ANGLES[k], a.emax, q[0], a.sse, q[1], a.mse, q[2], a.mae, q[3]
            );
        }
        let ratio = p.worst_emax() / st.all.emax;
        let _ = writeln!(
            s,
            "  worst-angle Emax {:.3e} rad vs paper {:.3e} rad: {:.1}x better",
            st.all.emax,
            p.worst_emax(),
            ratio
        );
    } else {
        let _ = writeln!(
            s,
            "  {:<8} {:>9} {:>9} {:>9} {:>9}",
            "angle", "Emax", "SSE", "MSE", "MAE"
        );
        for (k, a) in st.per_angle.iter().enumerate() {
            let _ = writeln!(
                s,
                "  {:<8} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e}",
                ANGLES[k], a.emax, a.sse, a.mse, a.mae
            );
        }
        let a = st.all;
        let _ = writeln!(
            s,
            "  {:<8} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e}",
            "all", a.emax, a.sse, a.mse, a.mae
        );
    }
    if st.out_of_domain > 0 {
        let _ = writeln!(s, "  {} samples flagged out of domain", st.out_of_domain);
    }
}

fn test_stats(model: &Model) -> Result<ErrorStats> {
    let g = model_geometry(model)?;
    let data = shoulder_train::data::generate(&g, &fit::data_config_of(model))?;
    Ok(ErrorStats::of_model(
        model,
        data.test.iter().map(|s| (s.lengths, s.theta)),
    ))
}

/// The `eval` report of a model; with `fixed`, the integer path's figures
/// in it (one JSON document with `--json`).
fn eval_report(
    model: &Model,
    traj: &[TrajectoryPoint],
    source: &str,
    json: bool,
    fixed: Option<&shoulder_train::fixed_eval::FixedReport>,
) -> Result<String> {
    let paper = paper_row(model);
    let ts = trajectory_stats(model, traj)?;
    let test = test_stats(model)?;
    let g = model_geometry(model)?;
    let inputs: Vec<[f64; 4]> = traj
        .iter()
        .map(|p| {
            kinematics::inverse_kinematics(&g, &Pose::new(p.theta[0], p.theta[1], p.theta[2])).0
        })
        .collect();
    let ns = inference_ns(model, &inputs);
    if json {
        let mut tj = stats_json(&ts);
        if let Value::Object(m) = &mut tj {
            m.insert("source".into(), json!(source));
            m.insert("paper".into(), paper_json(&paper));
        }
        return Ok(json!({
            "model": model.describe(),
            "parameters": model.parameter_count(),
            "train_time_s": model.training.train_time_s,
            "training": model.training.notes,
            "inference_ns_per_call": ns,
            "trajectory": tj,
            "test": stats_json(&test),
            "fixed_point": fixed.map(|r| json!({
                "frac": r.frac, "emax_f32": r.emax_f32, "emax_fixed": r.emax_fixed
            })),
        })
        .to_string()
            + "\n");
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "model      {} ({} parameters)\ntraining   {}\n           {:.1} s, train mse {:.3e} rad^2, val mse {:.3e} rad^2",
        model.describe(),
        model.parameter_count(),
        model.training.notes,
        model.training.train_time_s,
        model.training.train_mse,
        model.training.val_mse
    );
    let _ = writeln!(s, "inference  {:.0} ns per call (host, f64)", ns);
    let _ = writeln!(
        s,
        "trajectory {source}, {} samples; beside: seed 000 Table V, {}",
        ts.samples, paper.label
    );
    stats_table(&mut s, &ts, Some(&paper));
    let _ = writeln!(s, "test set   {} samples (rad, rad^2)", test.samples);
    stats_table(&mut s, &test, None);
    Ok(s)
}

/// Runs one `fk` command.
pub fn run(
    cmd: &FkCommand,
    params: &Params,
    json: bool,
    out: &mut dyn std::io::Write,
) -> Result<()> {
    let text = match cmd {
        FkCommand::Train { spec, out: path } => {
            // A path that cannot be written is refused before the training.
            shoulder_params::files::check_output(path)?;
            let learner = spec.learner()?;
            let data = spec.data_config()?;
            let mut rep = Reporter::new("train", spec.model);
            let fitted = fit::fit(&params.geometry, &data, &learner, &mut |p| rep.update(p));
            rep.finish();
            let Fitted { model, test, .. } = fitted?;
            file::save(&model, path)?;
            let ts = trajectory_stats(&model, &trajectory::builtin())?;
            if json {
                json!({
                    "out": path.display().to_string(),
                    "model": model.describe(),
                    "parameters": model.parameter_count(),
                    "train_time_s": model.training.train_time_s,
                    "epochs": model.training.steps,
                    "gamma": model.training.gamma,
                    "test": stats_json(&test),
                    "trajectory": stats_json(&ts),
                })
                .to_string()
                    + "\n"
            } else {
                let mut s = String::new();
                let _ = writeln!(
                    s,
                    "wrote {} : {} ({} parameters)\n{}\ntraining time {:.2} s",
                    path.display(),
                    model.describe(),
                    model.parameter_count(),
                    model.training.notes,
                    model.training.train_time_s
                );
                if let Some(g) = model.training.gamma {
                    let _ = writeln!(
                        s,
                        "effective parameters gamma {:.1} of {}",
                        g,
                        model.parameter_count()
                    );
                }
                let _ = writeln!(
                    s,
                    "test set: mse {:.3e} rad^2, mae {:.3e} rad, emax {:.3e} rad",
                    test.all.mse, test.all.mae, test.all.emax
                );
                let _ = writeln!(
                    s,
                    "sample trajectory: worst-angle emax {:.3e} rad (paper {:.3e} rad)",
                    ts.all.emax,
                    paper_row(&model).worst_emax()
                );
                s
            }
        }
        FkCommand::Eval {
            model,
            trajectory: csv,
            fixed_point,
            workspace,
        } => {
            let m = load_for(model, params)?;
            let (traj, source) = match csv {
                Some(p) => (trajectory::load_csv(p)?, p.display().to_string()),
                None => (trajectory::builtin(), "built-in sample".to_string()),
            };
            let fixed = if *fixed_point {
                Some(shoulder_train::fixed_eval::fixed_point_report(
                    &m,
                    &model_geometry(&m)?,
                    &traj,
                )?)
            } else {
                None
            };
            let ws = match workspace {
                Some(n) => {
                    check_count("--workspace", *n, 2, shoulder_train::workspace::MAX_GRID)?;
                    Some(shoulder_train::workspace::evaluate(
                        &m,
                        &model_geometry(&m)?,
                        *n,
                    )?)
                }
                None => None,
            };
            let mut text = eval_report(&m, &traj, &source, json, fixed.as_ref())?;
            if let Some(rows) = &ws {
                if json {
                    if let Ok(Value::Object(mut o)) = serde_json::from_str::<Value>(&text) {
                        o.insert("workspace".into(), json!(rows));
                        text = Value::Object(o).to_string() + "\n";
                    }
                } else {
                    let _ = writeln!(
                        text,
                        "workspace grid ({} poses, faces and corners included), error = largest angle (rad):\n  precision  emax       p99.9      flagged  refused  emax unflagged"
                    , rows.first().map_or(0, |r| r.poses));
                    for r in rows {
                        let _ = writeln!(
                            text,
                            "  {:<9}  {:.3e}  {:.3e}  {:>7}  {:>7}  {:.3e}",
                            r.precision, r.emax, r.p999, r.flagged, r.refused, r.emax_unflagged
                        );
                    }
                    let bad: Vec<&str> = rows
                        .iter()
                        .filter(|r| !r.unflagged_within_bound)
                        .map(|r| r.precision)
                        .collect();
                    let bound = shoulder_train::workspace::UNFLAGGED_BOUND;
                    let _ = if bad.is_empty() {
                        writeln!(
                            text,
                            "  no unflagged answer worse than {bound:.0e} rad on the grid: yes (every precision)"
                        )
                    } else {
                        writeln!(
                            text,
                            "  no unflagged answer worse than {bound:.0e} rad on the grid: NO ({})",
                            bad.join(", ")
                        )
                    };
                }
            }
            if let (Some(r), false) = (&fixed, json) {
                text.push_str(&format!(
                    "integer path (Q{}.{}, lengths in um) against f32, trajectory Emax per angle (rad):\n  f32   {:.3e} {:.3e} {:.3e}\n  fixed {:.3e} {:.3e} {:.3e}\n",
                    31 - r.frac, r.frac, r.emax_f32[0], r.emax_f32[1], r.emax_f32[2], r.emax_fixed[0], r.emax_fixed[1], r.emax_fixed[2]
                ));
            }
            text
        }
        FkCommand::Export {
            model,
            rust,
            scalar,
        } => {
            shoulder_params::files::check_output(rust)?;
            let bytes = std::fs::read(model).map_err(|source| HostError::Io {
                path: model.clone(),
                source,
            })?;
            let name = model
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let m = file::from_bytes(&bytes, &model.display().to_string())?;
            let src = export::rust_source_of_file(&bytes, &name, (*scalar).into())?;
            shoulder_params::files::write_atomic(rust, src.as_bytes())?;
            if json {
                json!({"model": m.describe(), "rust": rust.display().to_string()}).to_string()
                    + "\n"
            } else {
                format!("wrote {} ({})\n", rust.display(), m.describe())
            }
        }
        FkCommand::Sweep {
            model,
            quick,
            samples,
            epochs,
            seed,
        } => sweep(params, *model, *quick, *samples, *epochs, *seed, json)?,
        FkCommand::Table(args) => super::fk_table::run(args, params, json)?,
    };
    write_out(out, &text)
}

struct SweepRow {
    label: String,
    fitted: Fitted,
    traj_emax: f64,
    paper: Option<TrainingRow>,
}

fn sweep(
    params: &Params,
    kind: ModelKind,
    quick: bool,
    samples: Option<usize>,
    epochs: usize,
    seed: u64,
    json: bool,
) -> Result<String> {
    if let Some(n) = samples {
        check_count("--samples", n, 1, shoulder_train::data::MAX_SAMPLES)?;
    }
    check_count("--epochs", epochs, 1, MAX_EPOCHS)?;
    let samples = samples.unwrap_or(match kind {
        ModelKind::Pnn => 15_000,
        ModelKind::Anfis => 2143,
        _ => 3000,
    });
    let (samples, epochs) = if quick {
        (samples.min(600), epochs.min(15))
    } else {
        (samples, epochs)
    };
    let data = DataConfig {
        samples,
        seed,
        ..DataConfig::default()
    };
    let traj = trajectory::builtin();
    let mut rows = Vec::new();
    let mut run_one = |label: String, learner: Learner, paper: Option<TrainingRow>| -> Result<()> {
        let mut rep = Reporter::new(&label, kind);
        let fitted = fit::fit(&params.geometry, &data, &learner, &mut |p| rep.update(p));
        rep.finish();
        let fitted = fitted?;
        let traj_emax = trajectory_stats(&fitted.model, &traj)?.all.emax;
        eprintln!(
            "{label}: {:.1} s, test mse {:.3e}",
            fitted.model.training.train_time_s, fitted.test.all.mse
        );
        rows.push(SweepRow {
            label,
            fitted,
            traj_emax,
            paper,
        });
        Ok(())
    };
    match kind {
        ModelKind::Mlp => {
            let table: Vec<TrainingRow> = if quick {
                vec![paper::TABLE_I_ONE[0], paper::TABLE_I_TWO[0]]
            } else {
                paper::TABLE_I_ONE
                    .iter()
                    .chain(&paper::TABLE_I_TWO)
                    .copied()
                    .collect()
            };
            for row in table {
                let learner = Learner::Mlp(MlpConfig {
                    hidden: row.hidden.to_vec(),
                    epochs,
                    seed,
                    ..MlpConfig::default()
                });
                run_one(row.label.to_string(), learner, Some(row))?;
            }
        }
        ModelKind::Rbf => {
            let spreads: &[f64] = if quick {
                &[0.8, 1.6]
            } else {
                &[0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.3]
            };
            let centres = if quick { 40 } else { 200 };
            for (i, &spread) in spreads.iter().enumerate() {
                let learner = Learner::Rbf {
                    config: RbfConfig {
                        max_centres: centres,
                        ..RbfConfig::default()
                    },
                    spreads: vec![spread],
                };
                // The paper reports its two best spreads as RBF1 and RBF2;
                // they are shown beside every row for scale.
                let paper = paper::TABLE_II.get(i.min(1)).copied();
                run_one(format!("spread={spread}"), learner, paper)?;
            }
        }
        ModelKind::Pnn => {
            // Table III: numl 10, rempd 14, about 15,000 samples.
            let (layers, keep) = if quick { (3, 6) } else { (10, 14) };
            for (row, _) in paper::TABLE_III {
                let schedule = match row.label {
                    "bilinear" => PdSchedule::Bilinear,
                    "biquadratic" => PdSchedule::Biquadratic,
                    "bicubic" => PdSchedule::Bicubic,
                    _ => PdSchedule::BiquadraticToBicubic,
                };
                run_one(
                    row.label.to_string(),
                    Learner::Pnn(PnnConfig {
                        schedule,
                        layers,
                        keep,
                        inputs: PnnInputs::Lengths,
                        screen: None,
                        ridge: shoulder_train::pnn_train::PNN_RIDGE_WHISPER,
                        ridge_growth: 1.0,
                    }),
                    Some(row),
                )?;
            }
        }
        ModelKind::Anfis => {
            // Table IV: 2 epochs; then the curve with more.
            let epochs: &[usize] = if quick { &[1, 2] } else { &[2, 5, 10, 20, 40] };
            for &e in epochs {
                let paper = (e == 2).then_some(paper::TABLE_IV.0);
                run_one(
                    format!("{e} epochs"),
                    Learner::Anfis(AnfisConfig {
                        epochs: e,
                        ..AnfisConfig::default()
                    }),
                    paper,
                )?;
            }
        }
    }
    if json {
        let rows: Vec<Value> = rows
            .iter()
            .map(|r| {
                json!({
                    "label": r.label,
                    "parameters": r.fitted.model.parameter_count(),
                    "train_time_s": r.fitted.model.training.train_time_s,
                    "train_mse": r.fitted.model.training.train_mse,
                    "test_mse": r.fitted.test.all.mse,
                    "test_sse": r.fitted.test.all.sse,
                    "test_mae": r.fitted.test.all.mae,
                    "test_emax": r.fitted.test.all.emax,
                    "trajectory_emax": r.traj_emax,
                    "paper": r.paper.map(|p| json!({
                        "label": p.label, "time_s": p.time_s, "mse": p.mse,
                        "sse": p.sse, "mae": p.mae})),
                })
            })
            .collect();
        return Ok(json!({"quick": quick, "samples": samples, "rows": rows}).to_string() + "\n");
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} sweep, {} samples (70/15/15), seed {seed}{}; ours: test set, paper: training (Table {})",
        match kind {
            ModelKind::Mlp => "MLP",
            ModelKind::Rbf => "RBF",
            ModelKind::Pnn => "PNN",
            ModelKind::Anfis => "ANFIS",
        },
        samples,
        if quick { ", quick" } else { "" },
        match kind {
            ModelKind::Mlp => "I",
            ModelKind::Rbf => "II",
            ModelKind::Pnn => "III, mean of the per-angle MSEs",
            ModelKind::Anfis => "IV, mean of the per-angle MSEs",
        },
    );
    let _ = writeln!(
        s,
        "{:<13} {:>6} {:>9} {:>8} {:>9} {:>8} {:>9} {:>8} {:>9} {:>9}",
        "network",
        "params",
        "time s",
        "paper",
        "MSE",
        "paper",
        "MAE",
        "paper",
        "test Emax",
        "traj Emax"
    );
    for r in &rows {
        let t = &r.fitted;
        let (pt, pm, pa) = r
            .paper
            .map(|p| {
                (
                    format!("{:.1e}", p.time_s),
                    format!("{:.1e}", p.mse),
                    format!("{:.1e}", p.mae),
                )
            })
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "{:<13} {:>6} {:>9.2} {:>8} {:>9.2e} {:>8} {:>9.2e} {:>8} {:>9.2e} {:>9.2e}",
            r.label,
            t.model.parameter_count(),
            t.model.training.train_time_s,
            pt,
            t.test.all.mse,
            pm,
            t.test.all.mae,
            pa,
            t.test.all.emax,
            r.traj_emax
        );
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct T {
        #[command(flatten)]
        spec: TrainArgs,
    }

    /// `fk train --model rbf` with no other option is the 4-400-3 recipe of
    /// docs/learned-fk.md (`--centres 400 --samples 4000 --candidates 2000
    /// --spread 0.3,0.5,0.8`); the other models keep 3000 samples.
    #[test]
    fn rbf_defaults_are_the_documented_recipe() {
        let t = T::try_parse_from(["t", "--model", "rbf"]).expect("parses");
        let Learner::Rbf { config, spreads } = t.spec.learner().expect("learner") else {
            panic!("not an RBF learner")
        };
        assert_eq!((config.max_centres, config.candidates), (400, 2000));
        assert_eq!(spreads, [0.3, 0.5, 0.8]);
        assert_eq!(t.spec.data_config().expect("data").samples, 4000);
        let m = T::try_parse_from(["t", "--model", "mlp"]).expect("parses");
        assert_eq!(m.spec.data_config().expect("data").samples, 3000);
        let s = T::try_parse_from(["t", "--model", "rbf", "--samples", "900"]).expect("parses");
        assert_eq!(s.spec.data_config().expect("data").samples, 900);
    }

    /// The progress line names what a step is and what the figure means.
    #[test]
    fn progress_text_says_what_the_numbers_are() {
        let p = Progress {
            step: 2,
            total: 3,
            train_mse: 1e-9,
            val_mse: 2e-9,
        };
        let r = Reporter::new("x", ModelKind::Anfis);
        assert_eq!(r.unit(), "angle network");
        let text = r.loss(&p);
        assert!(
            text.starts_with("(theta_y) done: train mse 1.000e-9"),
            "{text}"
        );
        assert!(text.ends_with("rad^2"), "{text}");
        let r = Reporter::new("x", ModelKind::Rbf);
        assert_eq!(r.unit(), "centre");
        assert!(r.loss(&p).starts_with("unexplained energy fraction"));
    }
}
