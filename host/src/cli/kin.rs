//! `host kin ik|fk|jacobian`.
//!
//! JSON schemas (one object per call, angles in rad, lengths in m):
//! * `ik`: `{"theta": [tx, ty, tz], "lengths": [l1, l2, l3, l4], "in_workspace": bool}`
//! * `fk`: `{"lengths": [..4], "method": "closed-form"|"least-squares",
//!   "theta": [tx, ty, tz], "residuals": [..4], "rms_residual": m,
//!   "status": "ok"|"outside_workspace"|"near_singular"|"inconsistent"|
//!   "not_converged"|"invalid_input", "iterations": n, "condition": c}`;
//!   with `--engine FILE` (a trained model, see `cli::fk`):
//!   `{"lengths", "method": "learned", "engine": "mlp 4-12-15-3 tanh",
//!   "theta", "residuals", "rms_residual", "status": "ok"|"out_of_domain"|
//!   "unvouched"|"invalid_input"}` (`unvouched`: the RMS of the residuals
//!   is above `fk::VOUCH_RMS`, 57.5 um, so the answer may be off by more
//!   than 5e-3 rad; docs/learned-fk-iii.md)
//!   with `--lengths-file` (or `--precision f32|fixed`): JSON lines, one
//!   object per sample (schema in [`super::kin_batch`]).
//! * `jacobian`: `{"theta": [..3], "j": [[..3] x4], "j_theta": [[..3] x4],
//!   "condition": c, "condition_theta": c}` (rows are legs 1..4).

use super::args::{check_lengths, fk_parser, parse_list};
use super::kin_batch::{self, Evaluator};
use super::write_out;
use crate::error::{HostError, Result};
use clap::{Subcommand, ValueEnum};
use serde_json::json;
use shoulder_core::control::FkMethod;
use shoulder_core::{fk, kinematics, LegLengths, Pose};
use shoulder_params::Params;
use shoulder_train::engine::{LearnedEngine, Precision};
use shoulder_train::eval::load_for;
use std::fmt::Write as _;
use std::path::Path;

/// Kinematics commands.
#[derive(Debug, Subcommand)]
pub enum KinCommand {
    /// Inverse kinematics: the four leg lengths of an orientation.
    Ik {
        /// Angles tx,ty,tz (rad, or degrees with --deg).
        #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
        theta: String,
        /// The angles are in degrees.
        #[arg(long)]
        deg: bool,
    },
    /// Forward kinematics: the orientation of four leg lengths.
    Fk {
        /// Leg lengths l1,l2,l3,l4 (m).
        #[arg(
            long,
            value_name = "L1,L2,L3,L4",
            allow_hyphen_values = true,
            required_unless_present = "lengths_file",
            conflicts_with = "lengths_file"
        )]
        lengths: Option<String>,
        /// Many samples: a CSV file (`-`: stdin) of one `l1,l2,l3,l4` line
        /// per sample (header optional); one output line per sample (CSV,
        /// or JSON lines with --json). A bad line is reported on stderr
        /// with its line number and the others are answered; the exit code
        /// is then 1.
        #[arg(long, value_name = "CSV")]
        lengths_file: Option<std::path::PathBuf>,
        /// Arithmetic of the engine: f64, f32 (the core's code in single
        /// precision) or fixed (the integer-only path of an MLP or ANFIS
        /// --engine; lengths rounded to the um).
        #[arg(long, value_enum, default_value_t = PrecisionArg::F64)]
        precision: PrecisionArg,
        /// Solver.
        #[arg(long, value_parser = fk_parser(), default_value_t = FkMethod::ClosedForm)]
        method: FkMethod,
        /// Use a trained model file (`host fk train`) as the FK engine
        /// instead of `--method`.
        #[arg(long, value_name = "FILE")]
        engine: Option<std::path::PathBuf>,
    },
    /// The Jacobians J (l_dot = J omega) and J_theta (l_dot = J_theta theta_dot).
    Jacobian {
        /// Angles tx,ty,tz (rad, or degrees with --deg).
        #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
        theta: String,
        /// The angles are in degrees.
        #[arg(long)]
        deg: bool,
    },
}

/// `--precision` (CLI form of [`Precision`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PrecisionArg {
    /// Double precision.
    F64,
    /// Single precision, the core's code (as on a Cortex-M4F).
    F32,
    /// The integer-only path (MLP and ANFIS models).
    Fixed,
}

impl From<PrecisionArg> for Precision {
    fn from(p: PrecisionArg) -> Self {
        match p {
            PrecisionArg::F64 => Precision::F64,
            PrecisionArg::F32 => Precision::F32,
            PrecisionArg::Fixed => Precision::Fixed,
        }
    }
}

fn parse_theta(text: &str, deg: bool) -> Result<Pose<f64>> {
    let mut t = parse_list::<3>("--theta", text)?;
    if deg {
        for a in &mut t {
            *a = a.to_radians();
        }
    }
    // One turn either way: the angles are the platform's orientation
    // (docs/design.md §1); beyond that they only repeat, and 1e300 rad is
    // a typo whose sine is noise.
    if t.iter().any(|a| a.abs() > std::f64::consts::TAU) {
        return Err(HostError::arg(
            "--theta",
            "each angle must be within one turn (|theta| <= 2 pi rad, 360 deg)",
        ));
    }
    Ok(Pose::new(t[0], t[1], t[2]))
}

pub use super::args::MAX_LENGTH_M;

fn parse_lengths(text: &str) -> Result<LegLengths<f64>> {
    check_lengths(parse_list::<4>("--lengths", text)?).map_err(|m| HostError::arg("--lengths", m))
}

/// Runs one kinematics command.
pub fn run(
    cmd: &KinCommand,
    params: &Params,
    json: bool,
    out: &mut dyn std::io::Write,
) -> Result<()> {
    let g = params.geometry::<f64>()?;
    if let KinCommand::Fk {
        lengths,
        lengths_file,
        precision,
        method,
        engine,
    } = cmd
    {
        let precision = Precision::from(*precision);
        // A single sample in f64 keeps its report (iterations, condition);
        // anything else goes through the batch engine.
        if lengths_file.is_some() || precision != Precision::F64 {
            let ev = match engine {
                Some(path) => {
                    let model = load_for(path, params)?;
                    let engine = LearnedEngine::new(&model, precision).map_err(|e| {
                        HostError::arg("--precision", format!("{}: {e}", precision.as_str()))
                    })?;
                    // The status carries the IK residual check (`unvouched`).
                    Evaluator::Learned(engine.checked(&model, fk::VOUCH_RMS)?)
                }
                None => Evaluator::analytic(*method, precision, params)?,
            };
            return match (lengths_file, lengths) {
                (Some(file), _) => kin_batch::run_file(file, &ev, params, json, out),
                (None, Some(text)) => write_out(
                    out,
                    &kin_batch::single(&parse_lengths(text)?, &ev, params, json)?,
                ),
                (None, None) => Err(HostError::arg(
                    "--lengths",
                    "give --lengths or --lengths-file",
                )),
            };
        }
        if let (Some(path), Some(text)) = (engine, lengths) {
            return write_out(out, &engine_fk(path, &parse_lengths(text)?, params, json)?);
        }
    }
    let text = match cmd {
        KinCommand::Ik { theta, deg } => {
            let pose = parse_theta(theta, *deg)?;
            let l = kinematics::inverse_kinematics(&g, &pose);
            let inside = kinematics::in_workspace(&g, &pose);
            if json {
                json!({"theta": pose.to_array(), "lengths": l.0, "in_workspace": inside})
                    .to_string()
                    + "\n"
            } else {
                let mut s = String::new();
                for (i, li) in l.0.iter().enumerate() {
                    let _ = writeln!(s, "l{} = {:.9} m", i + 1, li);
                }
                if !inside {
                    s.push_str("warning: the pose is outside the workspace\n");
                }
                s
            }
        }
        KinCommand::Fk {
            lengths, method, ..
        } => {
            let l = parse_lengths(lengths.as_deref().unwrap_or_default())?;
            let opts = params.fk_options::<f64>();
            let sol = match method {
                FkMethod::ClosedForm => fk::closed_form(&g, &l, &opts),
                FkMethod::LeastSquares => fk::least_squares(&g, &l, None, &opts),
            };
            if json {
                json!({
                    "lengths": l.0,
                    "method": method.as_str(),
                    "theta": sol.pose.to_array(),
                    "residuals": sol.residuals,
                    "rms_residual": sol.rms_residual(),
                    "status": sol.status.as_str(),
                    "iterations": sol.iterations,
                    "condition": sol.condition,
                })
                .to_string()
                    + "\n"
            } else {
                let p = sol.pose;
                let mut s = String::new();
                let _ = writeln!(s, "method    {}", method.as_str());
                let _ = writeln!(
                    s,
                    "theta     {:.9} {:.9} {:.9} rad ({:.5} {:.5} {:.5} deg)",
                    p.theta_x,
                    p.theta_y,
                    p.theta_z,
                    p.theta_x.to_degrees(),
                    p.theta_y.to_degrees(),
                    p.theta_z.to_degrees()
                );
                let r = sol.residuals;
                let _ = writeln!(
                    s,
                    "residuals {:.3e} {:.3e} {:.3e} {:.3e} m",
                    r[0], r[1], r[2], r[3]
                );
                let _ = writeln!(s, "status    {}", sol.status.as_str());
                let _ = writeln!(
                    s,
                    "iterations {}  condition {:.3}",
                    sol.iterations, sol.condition
                );
                s
            }
        }
        KinCommand::Jacobian { theta, deg } => {
            let pose = parse_theta(theta, *deg)?;
            let j = kinematics::jacobian(&g, &pose);
            let jt = kinematics::jacobian_theta(&g, &pose);
            let cond = kinematics::condition_number(&j);
            let cond_t = kinematics::condition_number(&jt);
            let rows = |m: &nalgebra::Matrix4x3<f64>| -> Vec<[f64; 3]> {
                (0..4).map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]]).collect()
            };
            if json {
                json!({
                    "theta": pose.to_array(),
                    "j": rows(&j),
                    "j_theta": rows(&jt),
                    "condition": cond,
                    "condition_theta": cond_t,
                })
                .to_string()
                    + "\n"
            } else {
                let mut s = String::from("J (l_dot = J omega, omega in the base frame), m/rad:\n");
                for r in rows(&j) {
                    let _ = writeln!(s, "  {:>12.6} {:>12.6} {:>12.6}", r[0], r[1], r[2]);
                }
                s.push_str("J_theta (l_dot = J_theta theta_dot), m/rad:\n");
                for r in rows(&jt) {
                    let _ = writeln!(s, "  {:>12.6} {:>12.6} {:>12.6}", r[0], r[1], r[2]);
                }
                let _ = writeln!(s, "condition number of J: {cond:.4}");
                let _ = writeln!(s, "condition number of J_theta: {cond_t:.4}");
                s
            }
        }
    };
    write_out(out, &text)
}

/// `host kin fk --engine FILE`: the learned model as the FK engine.
pub fn engine_fk(
    path: &Path,
    lengths: &LegLengths<f64>,
    params: &Params,
    json: bool,
) -> Result<String> {
    let model = load_for(path, params)?;
    // The engine's status carries the IK residual check: an answer it
    // cannot vouch for is `unvouched` (docs/learned-fk-iii.md).
    let engine = LearnedEngine::new(&model, Precision::F64)?.checked(&model, fk::VOUCH_RMS)?;
    let (theta, status) = engine.eval(&lengths.0);
    let g = params.geometry::<f64>()?;
    let back = kinematics::inverse_kinematics(&g, &Pose::new(theta[0], theta[1], theta[2]));
    let residuals: Vec<f64> = back.0.iter().zip(&lengths.0).map(|(a, b)| a - b).collect();
    let rms = (residuals.iter().map(|r| r * r).sum::<f64>() / 4.0).sqrt();
    Ok(if json {
        json!({
            "lengths": lengths.0,
            "method": "learned",
            "engine": model.describe(),
            "theta": theta,
            "residuals": residuals,
            "rms_residual": rms,
            "status": status.as_str(),
        })
        .to_string()
            + "\n"
    } else {
        format!(
            "method    learned ({})\ntheta     {:.9} {:.9} {:.9} rad ({:.5} {:.5} {:.5} deg)\n\
             residuals {:.3e} {:.3e} {:.3e} {:.3e} m\nstatus    {}\n",
            model.describe(),
            theta[0],
            theta[1],
            theta[2],
            theta[0].to_degrees(),
            theta[1].to_degrees(),
            theta[2].to_degrees(),
            residuals[0],
            residuals[1],
            residuals[2],
            residuals[3],
            status.as_str()
        )
    })
}
