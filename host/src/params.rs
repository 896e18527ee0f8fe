//! The parameter file (TOML): every parameter of the machine in one place.
//!
//! `host params` prints the defaults; any section or key may be left out and
//! takes its default. Unknown keys are an error (a typo must not silently
//! fall back to a default). Sections are added by the modules that own them.

use crate::error::{HostError, Result};
use serde::{Deserialize, Serialize};
use shoulder_core::fk::FkOptions;
use shoulder_core::geometry::GeometryParams;
use shoulder_core::Geometry;
use std::path::{Path, PathBuf};

/// `[geometry]`: DESIGN.md §1, metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometrySection {
    /// Distance from C to each base point (m).
    pub lb: f64,
    /// Distance from C to the platform centre C1 (m).
    pub lp: f64,
    /// Half distance between P1 and P2 (m).
    pub ld: f64,
    /// Offset of P1, P2 below C1 (m).
    pub lk: f64,
    /// Angle between C-A4 and y0 (rad).
    pub alpha: f64,
    /// Workspace half-width per angle (rad).
    pub workspace_limit: f64,
}

impl Default for GeometrySection {
    fn default() -> Self {
        let p = GeometryParams::default();
        GeometrySection {
            lb: p.lb,
            lp: p.lp,
            ld: p.ld,
            lk: p.lk,
            alpha: p.alpha,
            workspace_limit: p.workspace_limit,
        }
    }
}

impl GeometrySection {
    /// The core's raw parameter struct.
    pub fn to_core(&self) -> GeometryParams {
        GeometryParams {
            lb: self.lb,
            lp: self.lp,
            ld: self.ld,
            lk: self.lk,
            alpha: self.alpha,
            workspace_limit: self.workspace_limit,
        }
    }
}

/// `[fk]`: tolerances of the forward kinematics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FkSection {
    /// Largest RMS leg residual of consistent lengths (m).
    pub max_residual: f64,
    /// Largest Jacobian condition number of a pose that is not near-singular.
    pub max_condition: f64,
    /// Least-squares iteration limit.
    pub max_iterations: u8,
}

impl Default for FkSection {
    fn default() -> Self {
        let o = FkOptions::<f64>::default();
        FkSection {
            max_residual: o.max_residual,
            max_condition: o.max_condition,
            max_iterations: o.max_iterations,
        }
    }
}

/// The whole parameter file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// `[geometry]`
    pub geometry: GeometrySection,
    /// `[fk]`
    pub fk: FkSection,
}

impl Params {
    /// Reads and validates a parameter file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| HostError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates parameter text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self> {
        let params: Params = toml::from_str(text).map_err(|e| HostError::ParamSyntax {
            path: origin.to_path_buf(),
            message: one_line(&e.to_string()),
        })?;
        params.validate(origin)?;
        Ok(params)
    }

    /// Loads `path` when given, the defaults otherwise.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self> {
        match path {
            Some(p) => Self::load(p),
            None => Ok(Params::default()),
        }
    }

    /// Checks every section; the first problem found is the error.
    pub fn validate(&self, origin: &Path) -> Result<()> {
        let bad = |message: String| HostError::ParamValue {
            path: origin.to_path_buf(),
            message,
        };
        Geometry::<f64>::new(&self.geometry.to_core())
            .map_err(|e| bad(format!("[geometry] {e}")))?;
        let fk = &self.fk;
        if !(fk.max_residual.is_finite() && fk.max_residual > 0.0) {
            return Err(bad("[fk] max_residual must be a positive number (m)".into()));
        }
        if !(fk.max_condition.is_finite() && fk.max_condition >= 1.0) {
            return Err(bad("[fk] max_condition must be a number >= 1".into()));
        }
        if fk.max_iterations == 0 {
            return Err(bad("[fk] max_iterations must be at least 1".into()));
        }
        Ok(())
    }

    /// The validated geometry in scalar `T`.
    pub fn geometry<T: shoulder_core::Real>(&self) -> Result<Geometry<T>> {
        Geometry::new(&self.geometry.to_core()).map_err(|e| HostError::ParamValue {
            path: PathBuf::from("<params>"),
            message: format!("[geometry] {e}"),
        })
    }

    /// The FK options in scalar `T`.
    pub fn fk_options<T: shoulder_core::Real>(&self) -> FkOptions<T> {
        FkOptions {
            max_residual: T::c(self.fk.max_residual),
            max_condition: T::c(self.fk.max_condition),
            max_iterations: self.fk.max_iterations,
            ..FkOptions::default()
        }
    }

    /// The parameter file text of these parameters, with a header comment.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self).unwrap_or_default();
        format!(
            "# Hydraulic Shoulder parameter file (units: m, rad, kg, N, s).\n\
             # Every key is optional and defaults to the value shown.\n\n{body}"
        )
    }
}

/// The first line of a (possibly multi-line) message, trimmed.
fn one_line(s: &str) -> String {
    let joined: Vec<&str> = s.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    joined.join(" ")
}
