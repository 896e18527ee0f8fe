//! `host kin fk --lengths-file CSV|-` and `--precision f64|f32|fixed`: many
//! samples through one FK engine in one process.
//!
//! Input: one sample per line, four leg lengths `l1,l2,l3,l4` (m); blank
//! lines and lines starting with `#` are skipped; the first other line is a
//! header (and skipped) when none of its fields is a number. At most
//! [`MAX_LENGTHS_FILE_BYTES`]; `-` reads stdin, answering line by line.
//!
//! Output, one line per sample in input order: CSV with the header
//! `line,l1,l2,l3,l4,theta_x,theta_y,theta_z,rms_residual,status`, or with
//! `--json` one JSON object per line (JSON lines):
//! `{"line": n, "lengths": [..4], "method": "closed-form"|"least-squares"|
//! "learned", "precision": "f64"|"f32"|"fixed", "theta": [tx, ty, tz],
//! "rms_residual": m, "status": s}`. `line` is the input line number (from
//! 1), so an answer can be matched to its sample. Angles in rad, written as
//! the engine computed them (f64 and f32: the shortest text that reads back
//! to the same value of that type; fixed: whole microradians).
//! `rms_residual` is the RMS of (IK of the answer, in f64) minus the input
//! lengths, for every engine. `status` is the engine's own (`fk::FkStatus`
//! names for the analytic solvers, `ok`/`out_of_domain`/`unvouched`/
//! `invalid_input` for a learned one, whose status carries the IK residual
//! check: `unvouched` when `rms_residual` is above `fk::VOUCH_RMS`).
//!
//! A bad line (not four numbers, a length outside `(0, 10]` m, not UTF-8,
//! longer than [`MAX_LINE_BYTES`]) is reported on stderr as one line
//! `error: SOURCE line N: ...` and the run goes on: every good line is
//! answered. If any line was bad the command then ends with one summary
//! error (exit code 1).
//!
//! Least squares answers every line on its own (no seed from the previous
//! line), so a line's answer does not depend on the lines before it.

use super::args::{check_lengths, parse_list};
use super::write_out;
use crate::error::{HostError, Result};
use serde_json::json;
use shoulder_core::control::FkMethod;
use shoulder_core::fk::{self, FkOptions};
use shoulder_core::{kinematics, Geometry, LegLengths, Pose};
use shoulder_params::Params;
use shoulder_train::engine::{LearnedEngine, Precision};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;

/// Largest `--lengths-file` (bytes): 256 MiB, about five million samples.
pub const MAX_LENGTHS_FILE_BYTES: u64 = 256 << 20;
/// Longest input line (bytes); four lengths in any notation fit in far less.
pub const MAX_LINE_BYTES: usize = 1024;

/// The CSV header of the output.
pub const CSV_HEADER: &str = "line,l1,l2,l3,l4,theta_x,theta_y,theta_z,rms_residual,status";

/// One FK engine at one precision.
pub enum Evaluator {
    /// Closed form or least squares in f64.
    F64(FkMethod, Geometry<f64>, FkOptions<f64>),
    /// Closed form or least squares in f32 (the core's code in f32).
    F32(FkMethod, Geometry<f32>, FkOptions<f32>),
    /// A trained model.
    Learned(LearnedEngine),
}

/// One answer.
#[derive(Debug, Clone, Copy)]
pub struct Answer {
    /// Angles (rad).
    pub theta: [f64; 3],
    /// The engine's status name.
    pub status: &'static str,
}

impl Evaluator {
    /// The analytic solver `method` in `precision`; fixed point is refused
    /// (the integer path is a learned engine's).
    pub fn analytic(method: FkMethod, precision: Precision, params: &Params) -> Result<Self> {
        Ok(match precision {
            Precision::F64 => Evaluator::F64(
                method,
                params.geometry::<f64>()?,
                params.fk_options::<f64>(),
            ),
            Precision::F32 => Evaluator::F32(
                method,
                params.geometry::<f32>()?,
                params.fk_options::<f32>(),
            ),
            Precision::Fixed => {
                return Err(HostError::arg(
                    "--precision",
                    format!(
                        "fixed: {} has no integer path; the integer path is a learned \
                         engine's (--engine FILE with an MLP or ANFIS model)",
                        method.as_str()
                    ),
                ))
            }
        })
    }

    /// The method name of the output.
    pub fn method(&self) -> &'static str {
        match self {
            Evaluator::F64(m, ..) | Evaluator::F32(m, ..) => m.as_str(),
            Evaluator::Learned(_) => "learned",
        }
    }

    /// The precision of the output.
    pub fn precision(&self) -> Precision {
        match self {
            Evaluator::F64(..) => Precision::F64,
            Evaluator::F32(..) => Precision::F32,
            Evaluator::Learned(e) => e.precision(),
        }
    }

    /// The answer for four lengths (m).
    pub fn eval(&self, l: &LegLengths<f64>) -> Answer {
        match self {
            Evaluator::F64(m, g, o) => {
                let s = match m {
                    FkMethod::ClosedForm => fk::closed_form(g, l, o),
                    FkMethod::LeastSquares => fk::least_squares(g, l, None, o),
                };
                Answer {
                    theta: s.pose.to_array(),
                    status: s.status.as_str(),
                }
            }
            Evaluator::F32(m, g, o) => {
                let l = LegLengths(l.0.map(|v| v as f32));
                let s = match m {
                    FkMethod::ClosedForm => fk::closed_form(g, &l, o),
                    FkMethod::LeastSquares => fk::least_squares(g, &l, None, o),
                };
                Answer {
                    theta: s.pose.to_array().map(f64::from),
                    status: s.status.as_str(),
                }
            }
            Evaluator::Learned(e) => {
                let (theta, status) = e.eval(&l.0);
                Answer {
                    theta,
                    status: status.as_str(),
                }
            }
        }
    }
}

/// An angle as the engine computed it.
fn angle_text(v: f64, p: Precision) -> String {
    match p {
        Precision::F64 => format!("{v}"),
        Precision::F32 => format!("{}", v as f32),
        Precision::Fixed => format!("{v:.6}"),
    }
}

/// The output line of one sample (with its newline).
pub fn row(
    line: usize,
    l: &LegLengths<f64>,
    ev: &Evaluator,
    g: &Geometry<f64>,
    json: bool,
) -> String {
    let a = ev.eval(l);
    let back = kinematics::inverse_kinematics(g, &Pose::new(a.theta[0], a.theta[1], a.theta[2]));
    let rms = (back
        .0
        .iter()
        .zip(&l.0)
        .map(|(b, x)| (b - x) * (b - x))
        .sum::<f64>()
        / 4.0)
        .sqrt();
    let p = ev.precision();
    if json {
        // f32 answers are exact in f64; fixed ones are whole urad.
        let theta = match p {
            Precision::Fixed => a.theta.map(|v| (v * 1e6).round() / 1e6),
            _ => a.theta,
        };
        json!({
            "line": line,
            "lengths": l.0,
            "method": ev.method(),
            "precision": p.as_str(),
            "theta": theta,
            "rms_residual": rms,
            "status": a.status,
        })
        .to_string()
            + "\n"
    } else {
        let t = a.theta.map(|v| angle_text(v, p));
        format!(
            "{line},{},{},{},{},{},{},{},{rms:.3e},{}\n",
            l.0[0], l.0[1], l.0[2], l.0[3], t[0], t[1], t[2], a.status
        )
    }
}

/// One sample given with `--lengths` at a precision other than f64: the
/// batch output of that one line.
pub fn single(l: &LegLengths<f64>, ev: &Evaluator, params: &Params, json: bool) -> Result<String> {
    let g = params.geometry::<f64>()?;
    let r = row(1, l, ev, &g, json);
    Ok(if json {
        r
    } else {
        format!("{CSV_HEADER}\n{r}")
    })
}

/// Parses one input line: `Ok(None)` for a line that is no sample (blank,
/// comment), `Err` with the reason for a bad one.
fn parse_line(text: &str) -> std::result::Result<Option<LegLengths<f64>>, String> {
    let t = text.trim();
    if t.is_empty() || t.starts_with('#') {
        return Ok(None);
    }
    let l = parse_list::<4>("--lengths-file", t).map_err(|e| match e {
        HostError::Argument { message, .. } => message,
        e => e.to_string(),
    })?;
    check_lengths(l).map(Some)
}

/// A header: no field is a number.
fn is_header(text: &str) -> bool {
    !text
        .split(',')
        .any(|f| f.trim().parse::<f64>().is_ok_and(f64::is_finite))
}

/// Runs `--lengths-file`: every line of `path` (`-`: stdin) through `ev`.
pub fn run_file(
    path: &Path,
    ev: &Evaluator,
    params: &Params,
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    let g = params.geometry::<f64>()?;
    let stdin = path.as_os_str() == "-";
    let source = if stdin {
        "<stdin>".to_string()
    } else {
        path.display().to_string()
    };
    let io = |source| HostError::Io {
        path: path.to_path_buf(),
        source,
    };
    let reader: Box<dyn Read> = if stdin {
        Box::new(std::io::stdin().lock())
    } else {
        Box::new(std::fs::File::open(path).map_err(io)?)
    };
    // `take`: a pipe or /dev/zero has no length to check first.
    let mut reader = BufReader::new(reader.take(MAX_LENGTHS_FILE_BYTES + 1));
    let oerr = |source| HostError::Io {
        path: "<stdout>".into(),
        source,
    };
    let mut out = std::io::BufWriter::new(out);
    if !json {
        write_out(&mut out, &format!("{CSV_HEADER}\n"))?;
    }
    let mut buf = Vec::new();
    let (mut n, mut read, mut samples) = (0usize, 0u64, 0usize);
    let (mut bad, mut first_bad) = (0usize, 0usize);
    let mut seen_content = false;
    loop {
        buf.clear();
        let got = reader.read_until(b'\n', &mut buf).map_err(io)?;
        if got == 0 {
            break;
        }
        read += got as u64;
        if read > MAX_LENGTHS_FILE_BYTES {
            out.flush().map_err(oerr)?;
            return Err(shoulder_params::FileError::TooLarge {
                path: path.to_path_buf(),
                what: "lengths file".into(),
                limit: MAX_LENGTHS_FILE_BYTES,
            }
            .into());
        }
        n += 1;
        let parsed = if buf.len() > MAX_LINE_BYTES {
            Err(format!("longer than {MAX_LINE_BYTES} bytes"))
        } else {
            match std::str::from_utf8(&buf) {
                Err(_) => Err("not UTF-8 text".to_string()),
                Ok(text) => {
                    let header = !seen_content
                        && !text.trim().is_empty()
                        && !text.trim_start().starts_with('#')
                        && is_header(text);
                    if !text.trim().is_empty() && !text.trim_start().starts_with('#') {
                        seen_content = true;
                    }
                    if header {
                        Ok(None)
                    } else {
                        parse_line(text)
                    }
                }
            }
        };
        match parsed {
            Ok(None) => {}
            Ok(Some(l)) => {
                samples += 1;
                write_out(&mut out, &row(n, &l, ev, &g, json))?;
            }
            Err(why) => {
                bad += 1;
                if first_bad == 0 {
                    first_bad = n;
                }
                // The answers so far go out before the error line.
                out.flush().map_err(oerr)?;
                eprintln!("error: {source} line {n}: {why}");
            }
        }
    }
    out.flush().map_err(oerr)?;
    if bad > 0 {
        return Err(HostError::arg(
            "--lengths-file",
            format!(
                "{bad} bad line{} in {source} (first: line {first_bad}, errors above); \
                 the other {samples} samples were answered",
                if bad == 1 { "" } else { "s" }
            ),
        ));
    }
    Ok(())
}
