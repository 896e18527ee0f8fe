//! The lowest control rate at which the sampled control loop is stable
//! (docs/control.md, "Sampling-rate bound").
//!
//! Per angle, computed torque (and PD near the nominal pose, where
//! `M(theta) ~ M0(0)`) makes the tracking error a double integrator driven
//! by the commanded acceleration: `e'' = -a`. The loop around it, as the
//! controller and the drives run it:
//!
//! * at each sample `k` (period `T`) the controller measures `e_k`,
//!   estimates the rate by the filtered backward difference
//!   `v_k = alpha v_(k-1) + (1 - alpha) (e_k - e_(k-1)) / T`,
//!   `alpha = exp(-T / tau_f)` (the controller's `velocity_filter`), and
//!   commands `u_k = Kp e_k + Kv v_k`;
//! * the command reaches the plant one period late (`delay` = 1: computed
//!   after the SYNC, applied until the next setpoint; the conservative
//!   reading of "sent within the cycle") and is held over the period;
//! * the drive follows it with a first-order lag `a' = (u - a) / tau_d`
//!   (the plant's `force_lag`).
//!
//! Between two samples the lagged double integrator has an exact solution
//! for a constant command, so one period is a linear map `x_(k+1) = A x_k`
//! of the state `(e, e', a, e_(k-1), v_(k-1), u_(k-1))`. The loop is stable
//! when the spectral radius of `A` is below 1. [`spectral_radius`] evaluates
//! it (Gelfand's formula on `A^(2^40)`, by squaring with renormalisation);
//! [`min_stable_rate`] scans the period upwards to the first unstable one
//! and bisects the edge. The result is the rate below which the loop
//! diverges; it depends only on the gains, the velocity filter and the
//! drive lag, so a changed gain in the parameter file changes it.

/// Number of states of the one-period map.
pub const STATES: usize = 6;

/// The sampled loop of one angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampledLoop {
    /// Position gain (1/s^2).
    pub kp: f64,
    /// Velocity gain (1/s).
    pub kv: f64,
    /// Time constant of the velocity filter (s, 0: none).
    pub velocity_filter: f64,
    /// Time constant of the drive's force lag (s, 0: none).
    pub drive_lag: f64,
    /// Whole periods between the sample and the command reaching the
    /// drive (0 or 1).
    pub delay: u8,
}

impl SampledLoop {
    /// The one-period map at period `t` (s): `x_(k+1) = A x_k`, state
    /// `(e, e', a, e_(k-1), v_(k-1), u_(k-1))`.
    pub fn matrix(&self, t: f64) -> [[f64; STATES]; STATES] {
        let mut a = [[0.0; STATES]; STATES];
        for j in 0..STATES {
            let mut x = [0.0; STATES];
            x[j] = 1.0;
            let y = self.step(t, &x);
            for i in 0..STATES {
                a[i][j] = y[i];
            }
        }
        a
    }

    /// One period from state `x` (the map [`SampledLoop::matrix`] is made of).
    pub fn step(&self, t: f64, x: &[f64; STATES]) -> [f64; STATES] {
        let [e, de, acc, e_prev, v_prev, u_prev] = *x;
        let alpha = if self.velocity_filter > 0.0 {
            libm::exp(-t / self.velocity_filter)
        } else {
            0.0
        };
        let v = alpha * v_prev + (1.0 - alpha) * (e - e_prev) / t;
        let u_now = self.kp * e + self.kv * v;
        let u = if self.delay == 0 { u_now } else { u_prev };
        // e'' = -a, a' = (u - a) / tau, u constant over [0, t].
        let (e1, de1, a1) = if self.drive_lag > 0.0 {
            let tau = self.drive_lag;
            let g = 1.0 - libm::exp(-t / tau);
            let d = acc - u;
            (
                e + de * t - u * t * t / 2.0 - d * tau * (t - tau * g),
                de - u * t - d * tau * g,
                u + d * (1.0 - g),
            )
        } else {
            (e + de * t - u * t * t / 2.0, de - u * t, u)
        };
        [e1, de1, a1, e, v, u_now]
    }

    /// Spectral radius of the one-period map at period `t` (s).
    pub fn spectral_radius(&self, t: f64) -> f64 {
        spectral_radius(&self.matrix(t))
    }

    /// Whether the loop is stable at period `t` (s).
    pub fn stable(&self, t: f64) -> bool {
        self.spectral_radius(t) < 1.0
    }

    /// The lowest stable rate (Hz): the loop is stable from 1 MHz down to
    /// just above it and unstable just below it. `None` if the gains are
    /// not positive finite numbers or the loop is unstable already at
    /// 1 MHz or still stable at 0.01 Hz (no edge found).
    pub fn min_stable_rate(&self) -> Option<f64> {
        let ok = |x: f64| x.is_finite() && x >= 0.0;
        let valid = ok(self.kp)
            && ok(self.kv)
            && self.kp > 0.0
            && ok(self.velocity_filter)
            && ok(self.drive_lag)
            && self.delay <= 1;
        if !valid {
            return None;
        }
        let mut lo = 1e-6;
        if !self.stable(lo) {
            return None;
        }
        let mut hi = lo;
        loop {
            hi *= 1.02;
            if hi > 100.0 {
                return None;
            }
            if !self.stable(hi) {
                break;
            }
            lo = hi;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.stable(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(1.0 / hi)
    }
}

/// The lowest stable rate (Hz) over the three angles' gains: the largest of
/// the per-angle bounds. `None` if any angle has no bound
/// ([`SampledLoop::min_stable_rate`]).
pub fn min_stable_rate(
    kp: &[f64; 3],
    kv: &[f64; 3],
    velocity_filter: f64,
    drive_lag: f64,
) -> Option<f64> {
    let mut worst: f64 = 0.0;
    for i in 0..3 {
        let l = SampledLoop {
            kp: kp[i],
            kv: kv[i],
            velocity_filter,
            drive_lag,
            delay: 1,
        };
        worst = worst.max(l.min_stable_rate()?);
    }
    Some(worst)
}

fn mul(a: &[[f64; STATES]; STATES], b: &[[f64; STATES]; STATES]) -> [[f64; STATES]; STATES] {
    let mut c = [[0.0; STATES]; STATES];
    for i in 0..STATES {
        for k in 0..STATES {
            let aik = a[i][k];
            if aik != 0.0 {
                for j in 0..STATES {
                    c[i][j] += aik * b[k][j];
                }
            }
        }
    }
    c
}

/// Spectral radius of `a` by Gelfand's formula, `||A^n||^(1/n)` with
/// `n = 2^40` (squared 40 times, renormalised each time so that nothing
/// overflows). Accurate to ~1e-10 relative for the small matrices here
/// (the constant of the norm bound enters as `C^(1/n)`); infinite for a
/// non-finite matrix.
pub fn spectral_radius(a: &[[f64; STATES]; STATES]) -> f64 {
    let norm = |m: &[[f64; STATES]; STATES]| {
        m.iter()
            .map(|r| r.iter().map(|x| x.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    let mut m = *a;
    // log(rho) = lim log ||A^n|| / n; A^(2^s) = m * exp(acc * 2^s)-style
    // bookkeeping: after s squarings, A^(2^s) = m * exp(log_scale).
    let mut log_scale = 0.0f64;
    let mut n = 1.0f64;
    for _ in 0..40 {
        let s = norm(&m);
        if !s.is_finite() {
            return f64::INFINITY;
        }
        if s == 0.0 {
            return 0.0;
        }
        for r in m.iter_mut() {
            for x in r.iter_mut() {
                *x /= s;
            }
        }
        log_scale += libm::log(s);
        m = mul(&m, &m);
        log_scale *= 2.0;
        n *= 2.0;
    }
    let s = norm(&m);
    if s == 0.0 {
        return 0.0;
    }
    libm::exp((log_scale + libm::log(s)) / n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spectral_radius_of_known_matrices() {
        let mut a = [[0.0; STATES]; STATES];
        for (i, d) in [0.5, -0.9, 0.1, 0.0, 0.3, 0.2].iter().enumerate() {
            a[i][i] = *d;
        }
        a[0][1] = 5.0; // not normal: the norm overestimates, the radius does not
        assert!((spectral_radius(&a) - 0.9).abs() < 1e-9);
        // A rotation by 30 degrees scaled by 1.01.
        let mut r = [[0.0; STATES]; STATES];
        let (s, c) = (0.5f64, 0.75f64.sqrt());
        r[0][0] = 1.01 * c;
        r[0][1] = -1.01 * s;
        r[1][0] = 1.01 * s;
        r[1][1] = 1.01 * c;
        assert!((spectral_radius(&r) - 1.01).abs() < 1e-9);
    }

    #[test]
    fn default_gains_have_a_bound() {
        let f = min_stable_rate(&[2500.0; 3], &[100.0; 3], 1e-3, 3e-3).unwrap();
        assert!(f > 10.0 && f < 1000.0, "{f}");
        // Higher gains need a faster loop.
        let g = min_stable_rate(&[10000.0; 3], &[200.0; 3], 1e-3, 3e-3).unwrap();
        assert!(g > f, "{g} {f}");
    }
}
