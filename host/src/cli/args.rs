//! Argument parsing shared by the command groups: number lists and the
//! names of the control law and the FK engine (one spelling for every
//! command; they map onto the core's enums).

use crate::error::{HostError, Result};
use clap::ValueEnum;
use shoulder_core::control::{ControlLaw, FkMethod};

/// Parses `N` comma-separated finite numbers.
pub fn parse_list<const N: usize>(arg: &'static str, text: &str) -> Result<[f64; N]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(HostError::arg(
            arg,
            format!("expected {N} comma-separated numbers, got {}", parts.len()),
        ));
    }
    let mut v = [0.0; N];
    for (slot, p) in v.iter_mut().zip(parts) {
        let x: f64 = p
            .parse()
            .map_err(|_| HostError::arg(arg, format!("`{p}` is not a number")))?;
        if !x.is_finite() {
            return Err(HostError::arg(arg, format!("`{p}` is not finite")));
        }
        *slot = x;
    }
    Ok(v)
}

/// Parses comma-separated layer sizes (`--hidden`).
pub fn parse_sizes(text: &str) -> Result<Vec<usize>> {
    text.split(',')
        .map(|p| {
            p.trim()
                .parse::<usize>()
                .map_err(|_| HostError::arg("--hidden", format!("`{p}` is not a layer size")))
        })
        .collect()
}

/// Parses comma-separated finite numbers of any count.
pub fn parse_floats(arg: &'static str, text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| HostError::arg(arg, format!("`{p}` is not a number")))
        })
        .collect()
}

/// Control law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LawArg {
    /// Computed torque (docs/control.md).
    Ct,
    /// PD with the same gains.
    Pd,
}

impl From<LawArg> for ControlLaw {
    fn from(l: LawArg) -> Self {
        match l {
            LawArg::Ct => ControlLaw::ComputedTorque,
            LawArg::Pd => ControlLaw::Pd,
        }
    }
}

/// Forward-kinematics solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FkArg {
    /// The exact closed form.
    ClosedForm,
    /// Damped Gauss-Newton on all four legs, seeded by the closed form (in
    /// the loop: by the previous estimate).
    LeastSquares,
}

impl From<FkArg> for FkMethod {
    fn from(f: FkArg) -> Self {
        match f {
            FkArg::ClosedForm => FkMethod::ClosedForm,
            FkArg::LeastSquares => FkMethod::LeastSquares,
        }
    }
}
