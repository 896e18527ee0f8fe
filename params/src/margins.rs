//! Stability margins of the sampled control loop of one angle
//! ([`shoulder_core::sampling::SampledLoop`]: computed torque makes each
//! angle's error a double integrator behind the drive lag, the hold and the
//! filtered rate estimate), from its open-loop frequency response
//! (docs/control.md, "Gains and margins").
//!
//! The plant over one period, the command `u` held: state `(e, e', a)`,
//! `x+ = Phi x + Gamma u`, output `e` (the exact solution of `e'' = -a`,
//! `a' = (u - a) / tau_d`). The controller
//! `C(z) = Kp + Kv (1 - alpha) (1 - 1/z) / (T (1 - alpha / z))` and `d`
//! periods of delay close it: `e = P u`, `u = z^-d C e`, so the open loop is
//! `L(z) = -z^-d C(z) P(z)` (the closed loop is `1 + L = 0`), evaluated on
//! `z = exp(j w T)` up to the Nyquist frequency.

use nalgebra::Complex;
use shoulder_core::sampling::SampledLoop;

/// The margins of one sampled loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    /// Gain crossover `|L| = 1` (rad/s).
    pub crossover: f64,
    /// Phase margin (degrees): `180 + arg L` at the crossover.
    pub phase_margin_deg: f64,
    /// Delay margin (s): the extra pure delay that uses up the phase margin.
    pub delay_margin: f64,
    /// Frequency above the crossover where the phase reaches -180 degrees
    /// (rad/s; `None` if it does not below the Nyquist frequency).
    pub phase_crossover: Option<f64>,
    /// Gain margin: the factor on `Kp`, `Kv` that makes the loop unstable
    /// (`1 / |L|` at the phase crossover; infinite without one).
    pub gain_margin: f64,
}

/// The open-loop response `L(exp(j w T))` of `l` at period `t` (s).
pub fn open_loop(l: &SampledLoop, t: f64, w: f64) -> Complex<f64> {
    let z = Complex::from_polar(1.0, w * t);
    let zi = 1.0 / z;
    // Phi, Gamma of the lagged double integrator over one held period.
    let (p13, p23, p33, gam) = if l.drive_lag > 0.0 {
        let tau = l.drive_lag;
        let g = 1.0 - (-t / tau).exp();
        (
            -tau * (t - tau * g),
            -tau * g,
            1.0 - g,
            [-t * t / 2.0 + tau * (t - tau * g), -t + tau * g, g],
        )
    } else {
        // No lag: the acceleration is the command itself, a = u.
        (-t * t / 2.0, -t, 0.0, [0.0, 0.0, 1.0])
    };
    // (zI - Phi) x = Gamma, upper triangular: back substitution.
    let one = Complex::new(1.0, 0.0);
    let x3 = gam[2] * one / (z - p33);
    let x2 = (gam[1] + p23 * x3) / (z - 1.0);
    let x1 = (gam[0] + t * x2 + p13 * x3) / (z - 1.0);
    let alpha = if l.velocity_filter > 0.0 {
        (-t / l.velocity_filter).exp()
    } else {
        0.0
    };
    let c = l.kp + l.kv * (1.0 - alpha) * (1.0 - zi) / (t * (1.0 - alpha * zi));
    -(zi.powi(l.delay as i32)) * c * x1
}

/// The margins of `l` at period `t` (s): a log scan of 4,000 frequencies
/// from 0.1 rad/s to Nyquist, each crossing bisected. `None` when the loop
/// gain never falls through 1 (no crossover in the band).
pub fn margins(l: &SampledLoop, t: f64) -> Option<Margins> {
    let nyq = core::f64::consts::PI / t * (1.0 - 1e-9);
    let (w0, n) = (0.1f64, 4000);
    let ws: Vec<f64> = (0..=n)
        .map(|i| w0 * (nyq / w0).powf(i as f64 / n as f64))
        .collect();
    // Unwrapped phase along the scan (degrees).
    let mut phase = Vec::with_capacity(ws.len());
    let mut prev: Option<f64> = None;
    for &w in &ws {
        let mut p = open_loop(l, t, w).arg().to_degrees();
        if let Some(q) = prev {
            while p - q > 180.0 {
                p -= 360.0;
            }
            while p - q < -180.0 {
                p += 360.0;
            }
        }
        prev = Some(p);
        phase.push(p);
    }
    let mag = |w: f64| open_loop(l, t, w).norm();
    let bisect = |mut a: f64, mut b: f64, f: &dyn Fn(f64) -> f64| {
        let fa = f(a);
        for _ in 0..80 {
            let m = 0.5 * (a + b);
            if (f(m) > 0.0) == (fa > 0.0) {
                a = m;
            } else {
                b = m;
            }
        }
        0.5 * (a + b)
    };
    let i = (1..ws.len()).find(|&i| mag(ws[i - 1]) >= 1.0 && mag(ws[i]) < 1.0)?;
    let crossover = bisect(ws[i - 1], ws[i], &|w| mag(w) - 1.0);
    // The unwrapped phase at a frequency inside scan interval k.
    let phase_at = |w: f64, k: usize| {
        let mut p = open_loop(l, t, w).arg().to_degrees();
        while p - phase[k] > 180.0 {
            p -= 360.0;
        }
        while p - phase[k] < -180.0 {
            p += 360.0;
        }
        p
    };
    let pm = 180.0 + phase_at(crossover, i);
    let phase_crossover = (i..ws.len())
        .find(|&k| phase[k] <= -180.0)
        .map(|k| bisect(ws[k - 1], ws[k], &|w| phase_at(w, k) + 180.0));
    Some(Margins {
        crossover,
        phase_margin_deg: pm,
        delay_margin: pm.to_radians() / crossover,
        phase_crossover,
        gain_margin: phase_crossover.map_or(f64::INFINITY, |w| 1.0 / mag(w)),
    })
}
