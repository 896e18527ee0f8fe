//! Robust stability of computed torque with an uncertain model (seed 001
//! §VI): conditions (44) and the ultimate bound `d` of eq. (43), re-derived
//! where the extraction is garbled (`docs/control.md`, "Robust gains").
//!
//! With `M0 Kp = kp I`, `M0 Kv = kv I` (eq. (42)) and `e = theta_d - theta`
//! the error obeys `M e_dd = -kp e - kv e_dot + eta`,
//! `eta = dM theta_d_dd + dN` (eq. (27)). With `r = alpha e + e_dot`, the
//! Lyapunov function of eq. (29)-(30) is `V = k/2 |e|^2 + 1/2 r^T M r`,
//! `k = kp + alpha kv`, and
//!
//! `V_dot = -alpha kp |e|^2 - kv |e_dot|^2 + alpha r^T M e_dot
//!          + 1/2 r^T M_dot r + r^T eta`.
//!
//! Bounds used (eq. (28), symbols made explicit):
//! `m_l I <= M <= m_u I`; `|dM| <= delta_m`; `|dN| <= a0 + a1|x| + a2|x|^2`;
//! `|C| <= a3 + a4|x|` (matrix norm of the Christoffel matrix, so
//! `1/2 r^T M_dot r = r^T C r`, eq. (35)); `|theta_d_dd| <= acc_max`;
//! `|r| <= sqrt(1 + alpha^2) |x|`. They give eq. (40),
//! `V_dot <= |x| (g0 - g1 |x| + g2 |x|^2)`, with
//!
//! * `g0 = sqrt(1+alpha^2) (a0 + delta_m acc_max)`,
//! * `g1 = min(alpha kp, kv) - sqrt(1+alpha^2) a1 - (1+alpha^2) a3
//!   - alpha (1 + sqrt(1+alpha^2)) m_u / 2`,
//! * `g2 = sqrt(1+alpha^2) a2 + (1+alpha^2) a4`,
//!
//! and `lambda_l |x|^2 <= V <= lambda_u |x|^2` with
//! `lambda_l = m_l k / (2 (k + m_l (1+alpha^2)))`,
//! `lambda_u = (k + m_u (1+alpha^2)) / 2`.
//!
//! The theorem's conditions (44) and bound (43) then read as printed.

/// The bounds of eq. (28), plus the desired acceleration bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustBounds {
    /// Smallest eigenvalue bound of `M` over the workspace (kg m^2).
    pub m_l: f64,
    /// Largest eigenvalue bound of `M` (kg m^2).
    pub m_u: f64,
    /// Bound of `|M - M0|` (kg m^2).
    pub delta_m: f64,
    /// `|dN| <= a0 + a1 |x| + a2 |x|^2`: constant term (N m).
    pub a0: f64,
    /// Linear term.
    pub a1: f64,
    /// Quadratic term.
    pub a2: f64,
    /// `|C| <= a3 + a4 |x|`: constant term.
    pub a3: f64,
    /// Linear term.
    pub a4: f64,
    /// `sup |theta_d_dd|` (rad/s^2).
    pub acc_max: f64,
}

/// Gains of the robust analysis (scalar, eq. (42)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustGains {
    /// Lyapunov cross-term weight `alpha > 0`.
    pub alpha: f64,
    /// Torque position gain `kp = M0 Kp` (N m/rad).
    pub kp: f64,
    /// Torque velocity gain `kv = M0 Kv` (N m s/rad).
    pub kv: f64,
}

/// Outcome of the check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustReport {
    /// `k = kp + alpha kv`.
    pub k: f64,
    /// `lambda_1(Q) = min(alpha kp, kv)`.
    pub lambda_q: f64,
    /// Lower eigenvalue bound of the Lyapunov matrix.
    pub lambda_l: f64,
    /// Upper eigenvalue bound of the Lyapunov matrix.
    pub lambda_u: f64,
    /// `gamma_0` of eq. (41).
    pub gamma0: f64,
    /// `gamma_1` of eq. (41).
    pub gamma1: f64,
    /// `gamma_2` of eq. (41).
    pub gamma2: f64,
    /// The three conditions of eq. (44), in the printed order.
    pub conditions: [bool; 3],
    /// Ultimate bound `d` of eq. (43) of `|x| = |(e, e_dot)|`, when the
    /// first condition holds.
    pub d: Option<f64>,
    /// Outer radius `(g1 + sqrt(g1^2 - 4 g0 g2)) / (2 g2)` of the region where
    /// `V_dot < 0` (infinite when `g2 = 0`).
    pub outer_radius: Option<f64>,
}

impl RobustReport {
    /// `true` when all three conditions hold.
    pub fn robust(&self) -> bool {
        self.conditions.iter().all(|c| *c)
    }
}

/// Why the check could not run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobustError {
    /// A bound or gain is negative, NaN or infinite; carries its name.
    Invalid(&'static str),
    /// `m_l > m_u`.
    InertiaBounds,
}

impl core::fmt::Display for RobustError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RobustError::Invalid(n) => write!(f, "`{n}` must be a finite non-negative number"),
            RobustError::InertiaBounds => f.write_str("m_l must not exceed m_u"),
        }
    }
}

impl std::error::Error for RobustError {}

/// Checks conditions (44) and computes the ultimate bound (43) for an
/// initial error norm `x0 = |(e(0), e_dot(0))|`.
pub fn check(b: &RobustBounds, g: &RobustGains, x0: f64) -> Result<RobustReport, RobustError> {
    let named = [
        ("m_l", b.m_l),
        ("m_u", b.m_u),
        ("delta_m", b.delta_m),
        ("a0", b.a0),
        ("a1", b.a1),
        ("a2", b.a2),
        ("a3", b.a3),
        ("a4", b.a4),
        ("acc_max", b.acc_max),
        ("alpha", g.alpha),
        ("kp", g.kp),
        ("kv", g.kv),
        ("x0", x0),
    ];
    for (n, v) in named {
        if !(v.is_finite() && v >= 0.0) {
            return Err(RobustError::Invalid(n));
        }
    }
    for (n, v) in [
        ("m_l", b.m_l),
        ("alpha", g.alpha),
        ("kp", g.kp),
        ("kv", g.kv),
    ] {
        if v <= 0.0 {
            return Err(RobustError::Invalid(n));
        }
    }
    if b.m_l > b.m_u {
        return Err(RobustError::InertiaBounds);
    }
    let a2 = g.alpha * g.alpha;
    let sq = (1.0 + a2).sqrt();
    let k = g.kp + g.alpha * g.kv;
    let lambda_q = (g.alpha * g.kp).min(g.kv);
    let lambda_l = b.m_l * k / (2.0 * (k + b.m_l * (1.0 + a2)));
    let lambda_u = (k + b.m_u * (1.0 + a2)) / 2.0;
    let gamma0 = sq * (b.a0 + b.delta_m * b.acc_max);
    let gamma1 = lambda_q - sq * b.a1 - (1.0 + a2) * b.a3 - 0.5 * g.alpha * (1.0 + sq) * b.m_u;
    let gamma2 = sq * b.a2 + (1.0 + a2) * b.a4;
    let ratio = (lambda_u / lambda_l).sqrt();
    let disc = gamma1 * gamma1 - 4.0 * gamma0 * gamma2;
    let c1 = gamma1 > 0.0 && disc > 0.0;
    let (c2, c3, d, outer) = if c1 {
        let root = disc.sqrt();
        let d = 2.0 * gamma0 / (gamma1 + root) * ratio;
        let c2 = gamma1 * gamma1 + gamma1 * root > 2.0 * gamma0 * gamma2 * (1.0 + ratio);
        let c3 = gamma1 + root > 2.0 * gamma2 * x0 * ratio;
        let outer = if gamma2 > 0.0 {
            (gamma1 + root) / (2.0 * gamma2)
        } else {
            f64::INFINITY
        };
        (c2, c3, Some(d), Some(outer))
    } else {
        (false, false, None, None)
    };
    Ok(RobustReport {
        k,
        lambda_q,
        lambda_l,
        lambda_u,
        gamma0,
        gamma1,
        gamma2,
        conditions: [c1, c2, c3],
        d,
        outer_radius: outer,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_model_gives_zero_bound() {
        let b = RobustBounds {
            m_l: 0.01,
            m_u: 0.08,
            delta_m: 0.0,
            a0: 0.0,
            a1: 0.0,
            a2: 0.0,
            a3: 0.0,
            a4: 0.0,
            acc_max: 2.0,
        };
        let g = RobustGains {
            alpha: 1.0,
            kp: 100.0,
            kv: 10.0,
        };
        let r = check(&b, &g, 0.1).unwrap();
        assert!(r.robust());
        assert_eq!(r.d, Some(0.0));
    }

    #[test]
    fn larger_gains_shrink_the_bound() {
        let b = RobustBounds {
            m_l: 0.01,
            m_u: 0.08,
            delta_m: 0.016,
            a0: 0.3,
            a1: 0.05,
            a2: 0.01,
            a3: 0.02,
            a4: 0.01,
            acc_max: 2.0,
        };
        let small = check(
            &b,
            &RobustGains {
                alpha: 1.0,
                kp: 20.0,
                kv: 5.0,
            },
            0.1,
        )
        .unwrap();
        let big = check(
            &b,
            &RobustGains {
                alpha: 1.0,
                kp: 200.0,
                kv: 50.0,
            },
            0.1,
        )
        .unwrap();
        assert!(big.robust());
        assert!(big.d.unwrap() < small.d.unwrap_or(f64::INFINITY));
        assert!(check(
            &b,
            &RobustGains {
                alpha: 1.0,
                kp: -1.0,
                kv: 5.0
            },
            0.1
        )
        .is_err());
    }
}
