//! Mechanism geometry: the parameters of docs/design.md §1, validated, with the
//! derived base points cached.

use crate::real::Real;
use nalgebra::Vector3;

/// Why a set of geometry parameters was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeometryError {
    /// A parameter is NaN or infinite. Carries the parameter's name.
    NotFinite(&'static str),
    /// A length parameter is zero or negative. Carries the parameter's name.
    NotPositive(&'static str),
    /// `alpha` is outside the open interval (0, pi/2).
    AlphaOutOfRange,
    /// `lp - lk` is not positive: the platform end points would not lie above
    /// the rotation centre.
    PlatformBelowCentre,
    /// The workspace limit is outside the open interval (0, pi/2).
    WorkspaceLimitOutOfRange,
}

impl core::fmt::Display for GeometryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            GeometryError::NotFinite(name) => {
                write!(f, "geometry parameter `{name}` is not finite")
            }
            GeometryError::NotPositive(name) => {
                write!(f, "geometry parameter `{name}` must be positive")
            }
            GeometryError::AlphaOutOfRange => f.write_str("`alpha` must lie in (0, pi/2) rad"),
            GeometryError::PlatformBelowCentre => f.write_str("`lp - lk` must be positive"),
            GeometryError::WorkspaceLimitOutOfRange => {
                f.write_str("`workspace_limit` must lie in (0, pi/2) rad")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for GeometryError {}

/// The geometry of the shoulder (docs/design.md §1), in metres and radians.
///
/// Built only through [`Geometry::new`] (or [`Default`]), so every value is
/// finite and physically possible, and the cached base points agree with the
/// parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry<T: Real> {
    lb: T,
    lp: T,
    ld: T,
    lk: T,
    alpha: T,
    workspace_limit: T,
    base: [Vector3<T>; 4],
}

/// Raw geometry parameters in `f64`, as read from a parameter file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometryParams {
    /// Distance from the rotation centre C to each base point A_i (m).
    pub lb: f64,
    /// Distance from C to the platform centre C1 (m).
    pub lp: f64,
    /// Half distance between the platform end points P1, P2 (m).
    pub ld: f64,
    /// Offset of P1, P2 below C1 along the platform z axis (m).
    pub lk: f64,
    /// Angle between C-A4 and the y0 axis (rad).
    pub alpha: f64,
    /// Workspace limit: each angle must lie in `[-limit, +limit]` (rad).
    pub workspace_limit: f64,
}

impl Default for GeometryParams {
    fn default() -> Self {
        GeometryParams {
            lb: 0.20,
            lp: 0.25,
            ld: 0.05,
            lk: 0.01,
            alpha: core::f64::consts::PI / 6.0,
            workspace_limit: core::f64::consts::PI / 6.0,
        }
    }
}

impl<T: Real> Default for Geometry<T> {
    /// The default manipulator of docs/design.md §1.
    fn default() -> Self {
        match Geometry::new(&GeometryParams::default()) {
            Ok(g) => g,
            // The defaults are valid; this arm is unreachable.
            Err(_) => unreachable!("default geometry is valid"),
        }
    }
}

impl<T: Real> Geometry<T> {
    /// Validates the parameters and builds the geometry.
    pub fn new(p: &GeometryParams) -> Result<Self, GeometryError> {
        let named = [
            ("lb", p.lb),
            ("lp", p.lp),
            ("ld", p.ld),
            ("lk", p.lk),
            ("alpha", p.alpha),
            ("workspace_limit", p.workspace_limit),
        ];
        for (name, v) in named {
            if !v.is_finite() {
                return Err(GeometryError::NotFinite(name));
            }
        }
        for (name, v) in [("lb", p.lb), ("lp", p.lp), ("ld", p.ld)] {
            if v <= 0.0 {
                return Err(GeometryError::NotPositive(name));
            }
        }
        if p.lk < 0.0 {
            return Err(GeometryError::NotPositive("lk"));
        }
        let half_pi = core::f64::consts::FRAC_PI_2;
        if p.alpha <= 0.0 || p.alpha >= half_pi {
            return Err(GeometryError::AlphaOutOfRange);
        }
        if p.lp - p.lk <= 0.0 {
            return Err(GeometryError::PlatformBelowCentre);
        }
        if p.workspace_limit <= 0.0 || p.workspace_limit >= half_pi {
            return Err(GeometryError::WorkspaceLimitOutOfRange);
        }
        let s = p.lb * libm::sin(p.alpha);
        let c = p.lb * libm::cos(p.alpha);
        let v = |x: f64, y: f64| Vector3::new(T::c(x), T::c(y), T::zero());
        Ok(Geometry {
            lb: T::c(p.lb),
            lp: T::c(p.lp),
            ld: T::c(p.ld),
            lk: T::c(p.lk),
            alpha: T::c(p.alpha),
            workspace_limit: T::c(p.workspace_limit),
            base: [v(s, -c), v(-s, -c), v(-s, c), v(s, c)],
        })
    }

    /// The parameters this geometry was built from, in `f64`.
    pub fn params(&self) -> GeometryParams {
        GeometryParams {
            lb: self.lb.to_f64(),
            lp: self.lp.to_f64(),
            ld: self.ld.to_f64(),
            lk: self.lk.to_f64(),
            alpha: self.alpha.to_f64(),
            workspace_limit: self.workspace_limit.to_f64(),
        }
    }

    /// `lb`: distance from C to each base point (m).
    pub fn lb(&self) -> T {
        self.lb
    }
    /// `lp`: distance from C to the platform centre C1 (m).
    pub fn lp(&self) -> T {
        self.lp
    }
    /// `ld`: half distance between P1 and P2 (m).
    pub fn ld(&self) -> T {
        self.ld
    }
    /// `lk`: offset of P1, P2 below C1 along the platform z axis (m).
    pub fn lk(&self) -> T {
        self.lk
    }
    /// `alpha`: angle between C-A4 and y0 (rad).
    pub fn alpha(&self) -> T {
        self.alpha
    }
    /// Half-width of the workspace cube: each angle in `[-limit, limit]` (rad).
    pub fn workspace_limit(&self) -> T {
        self.workspace_limit
    }
    /// `lp - lk`: height of P1, P2 above C in the platform frame (m).
    pub fn platform_height(&self) -> T {
        self.lp - self.lk
    }
    /// Base point `a_i` (index 0..4 for legs 1..4) in the base frame (m).
    pub fn base_point(&self, leg: usize) -> Vector3<T> {
        self.base[leg & 3]
    }
    /// All four base points, legs 1..4.
    pub fn base_points(&self) -> &[Vector3<T>; 4] {
        &self.base
    }
    /// Platform end point of leg `leg` (0..4) in the platform frame centred
    /// at C (not C1): `(0, -ld, lp - lk)` for legs 1, 2 and `(0, ld, lp - lk)`
    /// for legs 3, 4.
    pub fn platform_point_local(&self, leg: usize) -> Vector3<T> {
        let y = if leg < 2 { -self.ld } else { self.ld };
        Vector3::new(T::zero(), y, self.platform_height())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_impossible_geometry() {
        let ok = GeometryParams::default();
        let cases: [(GeometryParams, GeometryError); 6] = [
            (
                GeometryParams { lb: f64::NAN, ..ok },
                GeometryError::NotFinite("lb"),
            ),
            (
                GeometryParams { lp: -1.0, ..ok },
                GeometryError::NotPositive("lp"),
            ),
            (
                GeometryParams { ld: 0.0, ..ok },
                GeometryError::NotPositive("ld"),
            ),
            (
                GeometryParams { alpha: 2.0, ..ok },
                GeometryError::AlphaOutOfRange,
            ),
            (
                GeometryParams { lk: 0.3, ..ok },
                GeometryError::PlatformBelowCentre,
            ),
            (
                GeometryParams {
                    workspace_limit: 0.0,
                    ..ok
                },
                GeometryError::WorkspaceLimitOutOfRange,
            ),
        ];
        for (p, want) in cases {
            assert_eq!(Geometry::<f64>::new(&p), Err(want));
        }
    }
}
