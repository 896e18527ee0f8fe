//! `host robust`: the robust-stability check of seed 001 §VI (conditions
//! (44), ultimate bound `d` of eq. (43)) for gains in the theorem's
//! structure `M0 Kp = kp I`, `M0 Kv = kv I` (eq. (42)).
//!
//! The bounds of eq. (28) are either given one by one or estimated from the
//! model of the parameter file for a relative model error `u` (the nominal
//! model's masses and inertias are `(1 + u)` times the machine's, so
//! `dM = -u M`, `dN = -u N`):
//!
//! * `m_l`, `m_u`: extreme eigenvalues of `M` over a grid of the workspace;
//! * `|C(theta, w)| <= c |w|` with `c` the largest `|C(theta, w)|` over the
//!   grid and unit rates `w` (C is linear in the rates);
//! * with `|theta_dot| <= v_d + |x|` (`v_d = sup |theta_d_dot|`):
//!   `delta_m = |u| m_u`, `a0 = |u| (G_max + c v_d^2)`, `a1 = 2 |u| c v_d`,
//!   `a2 = |u| c`, `a3 = c v_d`, `a4 = c`.
//!
//! JSON: `{"bounds": {...}, "gains": {"alpha", "kp", "kv"}, "x0",
//! "report": {"k", "lambda_q", "lambda_l", "lambda_u", "gamma0", "gamma1",
//! "gamma2", "conditions": [b, b, b], "robust": b, "d": x|null,
//! "outer_radius": x|null}}`.

use super::write_out;
use crate::error::{HostError, Result};
use clap::Args;
use nalgebra::Vector3;
use serde_json::json;
use shoulder_core::dynamics::{Dynamics, JointState};
use shoulder_core::trajectory;
use shoulder_params::robust::{self, RobustBounds, RobustGains, RobustReport};
use shoulder_params::Params;
use std::fmt::Write as _;

/// Arguments of `host robust`.
#[derive(Debug, Args)]
pub struct RobustArgs {
    /// Torque position gain kp = M0 Kp (N m/rad). Default: the [control]
    /// Kp times the smallest eigenvalue of M at home.
    #[arg(long)]
    kp: Option<f64>,
    /// Torque velocity gain kv = M0 Kv (N m s/rad). Default as for kp.
    #[arg(long)]
    kv: Option<f64>,
    /// Lyapunov weight alpha > 0. Default: the value in (0, 20] that
    /// minimises d.
    #[arg(long)]
    alpha: Option<f64>,
    /// Norm of the initial error state |(e(0), e_dot(0))|.
    #[arg(long, default_value_t = 0.0)]
    x0: f64,
    /// Relative model error u for the bounds estimated from the model.
    #[arg(long, default_value_t = 0.2, allow_hyphen_values = true)]
    uncertainty: f64,
    /// sup |theta_d_dot| (rad/s). Default: that of the sample trajectory.
    #[arg(long)]
    vel_max: Option<f64>,
    /// sup |theta_d_dd| (rad/s^2). Default: that of the sample trajectory.
    #[arg(long)]
    acc_max: Option<f64>,
    /// Override a bound: m_l,m_u,delta_m,a0,a1,a2,a3,a4 (all eight).
    #[arg(long, value_name = "LIST", allow_hyphen_values = true)]
    bounds: Option<String>,
}

/// `v` finite, non-negative (`positive`: above 0) and at most `max`; the
/// maxima are far beyond the machine (kp of the defaults: about 3 N m/rad;
/// the sample trajectory: 1.3 rad/s, 4 rad/s^2) but keep the squares and
/// products of eqs. (43)-(44) finite.
fn check_num(arg: &'static str, v: f64, positive: bool, max: f64) -> Result<f64> {
    if !v.is_finite() || v < 0.0 || (positive && v == 0.0) || v > max {
        return Err(HostError::arg(
            arg,
            format!(
                "must be a finite {} number, at most {max:e}",
                if positive { "positive" } else { "non-negative" }
            ),
        ));
    }
    Ok(v)
}

/// Largest `--kp`, `--kv` (N m/rad, N m s/rad).
const MAX_GAIN: f64 = 1e6;
/// Largest `--alpha`, `--x0`.
const MAX_ALPHA: f64 = 1e6;
/// Largest `--vel-max` (rad/s) and `--acc-max` (rad/s^2).
const MAX_RATE: f64 = 1e4;

/// Bounds of eq. (28) estimated from the model (see the module docs).
pub fn bounds_from_model(
    d: &Dynamics<f64>,
    uncertainty: f64,
    vel_max: f64,
    acc_max: f64,
) -> RobustBounds {
    let lim = d.geometry().workspace_limit();
    let n = 7;
    let (mut m_l, mut m_u, mut g_max, mut c_max) = (f64::INFINITY, 0.0f64, 0.0f64, 0.0f64);
    let dirs = [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        Vector3::new(1.0, 1.0, 0.0).normalize(),
        Vector3::new(1.0, 0.0, 1.0).normalize(),
        Vector3::new(0.0, 1.0, 1.0).normalize(),
        Vector3::new(1.0, -1.0, 1.0).normalize(),
        Vector3::new(1.0, 1.0, -1.0).normalize(),
    ];
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let f = |q: usize| -lim + 2.0 * lim * q as f64 / (n - 1) as f64;
                let th = Vector3::new(f(i), f(j), f(k));
                let t = d.terms(&JointState::at_rest(th));
                let eig = t.m.symmetric_eigenvalues();
                m_l = m_l.min(eig.min());
                m_u = m_u.max(eig.max());
                g_max = g_max.max(t.g.norm());
                for w in &dirs {
                    let c = d.coriolis_matrix(&JointState {
                        theta: th,
                        theta_dot: *w,
                    });
                    c_max = c_max.max(c.norm());
                }
            }
        }
    }
    let u = uncertainty.abs();
    RobustBounds {
        m_l,
        m_u,
        delta_m: u * m_u,
        a0: u * (g_max + c_max * vel_max * vel_max),
        a1: 2.0 * u * c_max * vel_max,
        a2: u * c_max,
        a3: c_max * vel_max,
        a4: c_max,
        acc_max,
    }
}

/// Runs `host robust`.
pub fn run(
    args: &RobustArgs,
    params: &Params,
    json: bool,
    out: &mut dyn std::io::Write,
) -> Result<()> {
    let d = params.dynamics::<f64>()?;
    let g = params.geometry::<f64>()?;
    let u = args.uncertainty;
    if !(u.is_finite() && u > -1.0 && u < 10.0) {
        return Err(HostError::arg("--uncertainty", "must be in (-1, 10)"));
    }
    let x0 = check_num("--x0", args.x0, false, MAX_ALPHA)?;
    // Desired-motion bounds: the sample trajectory's unless given.
    let (mut vd, mut ad) = (0.0f64, 0.0f64);
    if args.vel_max.is_none() || args.acc_max.is_none() {
        let traj = trajectory::samples::tracking(&g).map_err(HostError::Trajectory)?;
        let mut t = 0.0;
        while t <= traj.end_time() {
            let s = traj.sample(t);
            vd = vd.max(s.theta_dot.norm());
            ad = ad.max(s.theta_dd.norm());
            t += 1e-3;
        }
    }
    let vd = match args.vel_max {
        Some(v) => check_num("--vel-max", v, false, MAX_RATE)?,
        None => vd,
    };
    let ad = match args.acc_max {
        Some(v) => check_num("--acc-max", v, false, MAX_RATE)?,
        None => ad,
    };
    let mut bounds = bounds_from_model(&d, u, vd, ad);
    if let Some(text) = &args.bounds {
        let v = super::args::parse_list::<8>("--bounds", text)?;
        bounds = RobustBounds {
            m_l: v[0],
            m_u: v[1],
            delta_m: v[2],
            a0: v[3],
            a1: v[4],
            a2: v[5],
            a3: v[6],
            a4: v[7],
            acc_max: ad,
        };
    }
    let m_home = d
        .mass_matrix(&Vector3::zeros())
        .symmetric_eigenvalues()
        .min();
    let c = &params.control;
    let kp = match args.kp {
        Some(v) => check_num("--kp", v, true, MAX_GAIN)?,
        None => c.kp.iter().fold(f64::INFINITY, |m, x| m.min(*x)) * m_home,
    };
    let kv = match args.kv {
        Some(v) => check_num("--kv", v, true, MAX_GAIN)?,
        None => c.kv.iter().fold(f64::INFINITY, |m, x| m.min(*x)) * m_home,
    };
    let bad = HostError::Robust;
    let report_for = |alpha: f64| robust::check(&bounds, &RobustGains { alpha, kp, kv }, x0);
    let (alpha, report): (f64, RobustReport) = match args.alpha {
        Some(a) => {
            let a = check_num("--alpha", a, true, MAX_ALPHA)?;
            (a, report_for(a).map_err(bad)?)
        }
        None => {
            // Scan alpha on a log grid for the smallest d (robust first).
            let mut best: Option<(f64, RobustReport)> = None;
            for i in 0..=400 {
                let a = 10f64.powf(-4.0 + 5.3 * i as f64 / 400.0);
                let r = report_for(a).map_err(bad)?;
                let better = match &best {
                    None => true,
                    Some((_, b)) => match (r.robust(), b.robust()) {
                        (true, false) => true,
                        (false, true) => false,
                        _ => {
                            let (rd, bd) =
                                (r.d.unwrap_or(f64::INFINITY), b.d.unwrap_or(f64::INFINITY));
                            rd < bd || (rd == bd && r.gamma1 > b.gamma1)
                        }
                    },
                };
                if better {
                    best = Some((a, r));
                }
            }
            best.ok_or_else(|| HostError::Check("no alpha evaluated".into()))?
        }
    };
    let text = if json {
        json!({
            "bounds": {
                "m_l": bounds.m_l, "m_u": bounds.m_u, "delta_m": bounds.delta_m,
                "a0": bounds.a0, "a1": bounds.a1, "a2": bounds.a2,
                "a3": bounds.a3, "a4": bounds.a4, "acc_max": bounds.acc_max,
                "vel_max": vd, "uncertainty": u,
            },
            "gains": {"alpha": alpha, "kp": kp, "kv": kv},
            "x0": x0,
            "report": {
                "k": report.k, "lambda_q": report.lambda_q,
                "lambda_l": report.lambda_l, "lambda_u": report.lambda_u,
                "gamma0": report.gamma0, "gamma1": report.gamma1, "gamma2": report.gamma2,
                "conditions": report.conditions, "robust": report.robust(),
                "d": report.d, "outer_radius": report.outer_radius.filter(|r| r.is_finite()),
            },
        })
        .to_string()
            + "\n"
    } else {
        let mut s = String::new();
        let b = &bounds;
        let _ = writeln!(
            s,
            "bounds (eq. 28, model error {:+.0} %): m_l {:.4e} m_u {:.4e} delta_m {:.4e} kg m^2",
            u * 100.0,
            b.m_l,
            b.m_u,
            b.delta_m
        );
        let _ = writeln!(
            s,
            "  |dN| <= {:.4e} + {:.4e}|x| + {:.4e}|x|^2;  |C| <= {:.4e} + {:.4e}|x|",
            b.a0, b.a1, b.a2, b.a3, b.a4
        );
        let _ = writeln!(
            s,
            "  sup|theta_d_dot| {vd:.3} rad/s, sup|theta_d_dd| {:.3} rad/s^2",
            b.acc_max
        );
        let _ = writeln!(
            s,
            "gains: kp {kp:.4} N m/rad, kv {kv:.4} N m s/rad, alpha {alpha:.4}"
        );
        let r = &report;
        let _ = writeln!(
            s,
            "gamma0 {:.4e}  gamma1 {:.4e}  gamma2 {:.4e}  lambda_l {:.4e}  lambda_u {:.4e}",
            r.gamma0, r.gamma1, r.gamma2, r.lambda_l, r.lambda_u
        );
        let names = [
            "gamma1 > 2 sqrt(gamma0 gamma2)",
            "gamma1^2 + gamma1 sqrt(D) > 2 gamma0 gamma2 (1 + sqrt(lu/ll))",
            "gamma1 + sqrt(D) > 2 gamma2 |x0| sqrt(lu/ll)",
        ];
        for (n, ok) in names.iter().zip(r.conditions) {
            let _ = writeln!(s, "  (44) {n}: {}", if ok { "holds" } else { "FAILS" });
        }
        match r.d {
            Some(d) if r.robust() => {
                let _ = writeln!(
                    s,
                    "robust: ultimate bound d = {d:.4e} (|(e, e_dot)|, eq. 43)"
                );
            }
            _ => {
                let _ = writeln!(
                    s,
                    "not shown robust: raise kp, kv (gamma1) or tighten the bounds"
                );
            }
        }
        s
    };
    write_out(out, &text)
}
