//! Argument parsing shared by the command groups: number lists and the
//! control law and FK engine choices (spelled, parsed and explained by the
//! core's name tables, [`ControlLaw::ALL`] and [`FkMethod::ALL`]).

use crate::error::{HostError, Result};
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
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

/// `--law`: the names and help of [`ControlLaw::ALL`] (the core's table).
pub fn law_parser() -> impl TypedValueParser<Value = ControlLaw> {
    let names = ControlLaw::ALL.map(|l| PossibleValue::new(l.as_str()).help(l.help()));
    PossibleValuesParser::new(names).map(|s| ControlLaw::from_name(&s).unwrap_or_default())
}

/// `--fk`, `--method`: the names and help of [`FkMethod::ALL`] (the core's
/// table).
pub fn fk_parser() -> impl TypedValueParser<Value = FkMethod> {
    let names = FkMethod::ALL.map(|m| PossibleValue::new(m.as_str()).help(m.help()));
    PossibleValuesParser::new(names).map(|s| FkMethod::from_name(&s).unwrap_or_default())
}
