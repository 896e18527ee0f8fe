//! Frequency response of one drive's force loop with the piston held
//! (`firmware-sim bode`): a sine sweep of the force command on one
//! hydraulic leg ([`shoulder_plant::hydraulic::LegHydraulics`]), the
//! fundamental of the force by correlation over whole periods, the -3 dB
//! bandwidth and the equivalent delay, beside the first-order lag of the
//! force-source model. docs/control.md, "Force-loop bandwidth".

use crate::SimError;
use plotters::prelude::*;
use serde::Serialize;
use shoulder_plant::hydraulic::{HydraulicParams, LegHydraulics};
use std::f64::consts::PI;
use std::path::Path;

/// One frequency of the sweep.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct BodePoint {
    /// Frequency (Hz).
    pub hz: f64,
    /// Magnitude of force / command (1).
    pub magnitude: f64,
    /// Phase of force against command (deg, negative: lag).
    pub phase_deg: f64,
}

/// The sweep and its figures.
#[derive(Debug, Clone, Serialize)]
pub struct Bode {
    /// The points, rising frequency.
    pub points: Vec<BodePoint>,
    /// Frequency where the magnitude first falls below 1/sqrt(2) (Hz).
    pub bandwidth_hz: Option<f64>,
    /// Equivalent delay `-phase / omega` at 10 Hz (s).
    pub delay_10hz: f64,
    /// Equivalent delay at 50 Hz (s).
    pub delay_50hz: f64,
    /// The force-source model's lag it is compared with (s).
    pub first_order_lag: f64,
}

/// Runs the sweep: 48 frequencies from 1 to 1000 Hz, command `bias +
/// amplitude sin(2 pi f t)` (N), piston held at mid-stroke, sub-step `h`.
pub fn sweep(p: &HydraulicParams, h: f64, every: u32, amplitude: f64, lag: f64) -> Bode {
    let n = 48;
    let mut points = Vec::with_capacity(n);
    for k in 0..n {
        let hz = 10f64.powf(3.0 * k as f64 / (n - 1) as f64);
        let mut point = one_frequency(p, h, every, amplitude, hz);
        // Unwrap: the lag grows with frequency.
        if let Some(prev) = points.last().map(|q: &BodePoint| q.phase_deg) {
            while point.phase_deg > prev + 180.0 {
                point.phase_deg -= 360.0;
            }
        }
        points.push(point);
    }
    let bandwidth_hz = crossing(&points);
    Bode {
        bandwidth_hz,
        delay_10hz: delay_at(&points, 10.0),
        delay_50hz: delay_at(&points, 50.0),
        points,
        first_order_lag: lag,
    }
}

fn one_frequency(p: &HydraulicParams, h: f64, every: u32, amplitude: f64, hz: f64) -> BodePoint {
    let period = 1.0 / hz;
    let settle = (5.0 * period).max(0.1);
    let periods = (0.2 / period).ceil().max(10.0);
    let steps_settle = (settle / h).round() as usize;
    let steps = (periods * period / h).round() as usize;
    let mut leg = LegHydraulics::new(p, 0.0);
    let x = 0.5 * p.stroke;
    let w = 2.0 * PI * hz;
    let (mut s, mut c) = (0.0, 0.0);
    for i in 0..steps_settle + steps {
        let t = i as f64 * h;
        leg.step(p, amplitude * (w * t).sin(), x, 0.0, h, every);
        if i >= steps_settle {
            // The force at the end of the step, at time t + h.
            let f = leg.hydraulic_force(p);
            let te = t + h;
            s += f * (w * te).sin();
            c += f * (w * te).cos();
        }
    }
    let scale = 2.0 / steps as f64;
    let (s, c) = (s * scale, c * scale);
    BodePoint {
        hz,
        magnitude: (s * s + c * c).sqrt() / amplitude,
        phase_deg: c.atan2(s).to_degrees(),
    }
}

/// First -3 dB crossing, interpolated in log frequency.
fn crossing(points: &[BodePoint]) -> Option<f64> {
    let target = 0.5f64.sqrt();
    points.windows(2).find_map(|w| {
        let (a, b) = (w[0], w[1]);
        (a.magnitude >= target && b.magnitude < target).then(|| {
            let r = (a.magnitude - target) / (a.magnitude - b.magnitude);
            10f64.powf(a.hz.log10() + r * (b.hz.log10() - a.hz.log10()))
        })
    })
}

/// Equivalent delay `-phase / omega` at `hz` (phase interpolated, s).
fn delay_at(points: &[BodePoint], hz: f64) -> f64 {
    let i = points
        .iter()
        .position(|p| p.hz >= hz)
        .unwrap_or(points.len() - 1);
    let (a, b) = (points[i.saturating_sub(1)], points[i]);
    let r = if b.hz > a.hz {
        (hz.log10() - a.hz.log10()) / (b.hz.log10() - a.hz.log10())
    } else {
        0.0
    };
    let phase = a.phase_deg + r * (b.phase_deg - a.phase_deg);
    -phase.to_radians() / (2.0 * PI * hz)
}

/// Writes the Bode plot (magnitude in dB and phase; the hydraulic drive
/// and the first-order lag) as a PNG.
pub fn plot(path: &Path, bode: &Bode) -> Result<(), SimError> {
    let fail = |e: String| SimError::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e),
    };
    let root = BitMapBackend::new(path, (900, 800)).into_drawing_area();
    draw(&root, bode).map_err(fail)?;
    root.present().map_err(|e| fail(e.to_string()))
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    b: &Bode,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let rows = root.split_evenly((2, 1));
    let tau = b.first_order_lag;
    let lag = |hz: f64| {
        let wt = 2.0 * PI * hz * tau;
        (-(10.0 * (1.0 + wt * wt).log10()), -wt.atan().to_degrees())
    };
    let hyd_db: Vec<(f64, f64)> = b
        .points
        .iter()
        .map(|p| (p.hz, 20.0 * p.magnitude.log10()))
        .collect();
    let hyd_ph: Vec<(f64, f64)> = b.points.iter().map(|p| (p.hz, p.phase_deg)).collect();
    let fo_db: Vec<(f64, f64)> = b.points.iter().map(|p| (p.hz, lag(p.hz).0)).collect();
    let fo_ph: Vec<(f64, f64)> = b.points.iter().map(|p| (p.hz, lag(p.hz).1)).collect();
    let title_bw = b
        .bandwidth_hz
        .map_or("none".to_string(), |f| format!("{f:.0} Hz"));
    let panels = [
        (
            format!("force loop, piston held: |F / F_cmd| (dB), -3 dB at {title_bw}"),
            hyd_db,
            fo_db,
            -30.0..5.0,
            "dB",
        ),
        (
            "phase (deg)".to_string(),
            hyd_ph,
            fo_ph,
            -270.0..10.0,
            "deg",
        ),
    ];
    for (area, (title, hyd, fo, range, unit)) in rows.iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d((1.0f64..1000.0).log_scale(), range)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("frequency (Hz)")
            .y_desc(unit)
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(hyd, RGBColor(30, 60, 200).stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("hydraulic drive (valve, cylinder, PI)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(30, 60, 200)));
        chart
            .draw_series(LineSeries::new(fo, RGBColor(200, 30, 30)))
            .map_err(|e| e.to_string())?
            .label(format!("first-order lag {:.1} ms", tau * 1e3))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(200, 30, 30)));
        chart
            .configure_series_labels()
            .background_style(WHITE)
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}
