//! Figures of closed-loop runs (PNG and SVG, plotters), in the manner of
//! seed 001 Figs. 3-7: one column per run (computed torque and PD side by
//! side), rows: desired and actual angles, tracking error, leg lengths,
//! actuator forces.

use crate::{Sample, SimError};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// At most this many points per series (the runs have one per cycle).
const MAX_POINTS: usize = 2000;

const AXIS_COLOURS: [RGBColor; 4] = [
    RGBColor(200, 30, 30),
    RGBColor(30, 140, 30),
    RGBColor(30, 60, 200),
    RGBColor(150, 90, 0),
];

/// Writes `<stem>.png` and `<stem>.svg` in `dir` for the runs given as
/// `(title, samples)`.
pub fn write(dir: &Path, stem: &str, runs: &[(String, &[Sample])]) -> Result<(), SimError> {
    let cols = runs.len().max(1) as u32;
    let rows = runs.iter().map(|(_, s)| panels(s).len()).max().unwrap_or(4) as u32;
    let size = (700 * cols, 350 * rows);
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    let fail = |path: &Path, e: String| SimError::Io {
        path: path.display().to_string(),
        source: std::io::Error::other(e),
    };
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw(&root, runs).map_err(|e| fail(&png, e))?;
        root.present().map_err(|e| fail(&png, e.to_string()))?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw(&root, runs).map_err(|e| fail(&svg, e))?;
        root.present().map_err(|e| fail(&svg, e.to_string()))?;
    }
    Ok(())
}

type Series = (String, Vec<(f64, f64)>, RGBColor, u32);

fn decimate(samples: &[Sample], f: impl Fn(&Sample) -> f64) -> Vec<(f64, f64)> {
    let step = samples.len().div_ceil(MAX_POINTS).max(1);
    samples.iter().step_by(step).map(|s| (s.t, f(s))).collect()
}

fn panels(samples: &[Sample]) -> Vec<(&'static str, &'static str, Vec<Series>)> {
    let names = ["x", "y", "z"];
    let light = |c: RGBColor| RGBColor(c.0 / 2 + 127, c.1 / 2 + 127, c.2 / 2 + 127);
    let mut angles = Vec::new();
    let mut errors = Vec::new();
    for k in 0..3 {
        let c = AXIS_COLOURS[k];
        angles.push((
            format!("desired theta_{}", names[k]),
            decimate(samples, |s| s.desired[k]),
            light(c),
            3,
        ));
        angles.push((
            format!("actual theta_{}", names[k]),
            decimate(samples, |s| s.actual[k]),
            c,
            1,
        ));
        errors.push((
            format!("e_{}", names[k]),
            decimate(samples, |s| s.error()[k] * 1e3),
            c,
            1,
        ));
    }
    let mut lengths = Vec::new();
    let mut forces = Vec::new();
    for (i, &c) in AXIS_COLOURS.iter().enumerate() {
        lengths.push((
            format!("l{}", i + 1),
            decimate(samples, |s| s.lengths[i] * 1e3),
            c,
            1,
        ));
        forces.push((
            format!("F{}", i + 1),
            decimate(samples, |s| s.forces[i]),
            c,
            1,
        ));
    }
    let mut panels = vec![
        ("angles", "rad", angles),
        ("tracking error", "mrad", errors),
        ("leg lengths", "mm", lengths),
        ("actuator forces (measured)", "N", forces),
    ];
    // The hydraulic plant's chamber pressures (A solid, B thin and light).
    if samples.iter().any(|s| s.pressures.is_some()) {
        let mut pressures = Vec::new();
        for (i, &c) in AXIS_COLOURS.iter().enumerate() {
            for (j, side) in ["A", "B"].iter().enumerate() {
                let colour = if j == 0 { c } else { light(c) };
                let mut pts = decimate(samples, |s| {
                    s.pressures.map_or(f64::NAN, |p| p[i][j] * 1e-6)
                });
                pts.retain(|&(_, y)| y.is_finite());
                pressures.push((format!("p{side}{}", i + 1), pts, colour, 1));
            }
        }
        panels.push(("chamber pressures", "MPa", pressures));
    }
    panels
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    runs: &[(String, &[Sample])],
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let columns = root.split_evenly((1, runs.len().max(1)));
    for (col, (title, samples)) in columns.iter().zip(runs) {
        let panels = panels(samples);
        let rows = col.split_evenly((panels.len(), 1));
        let t_end = samples.last().map(|s| s.t).unwrap_or(1.0).max(1e-3);
        for (area, (name, unit, series)) in rows.iter().zip(panels) {
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for (_, pts, _, _) in &series {
                for &(_, y) in pts {
                    if y.is_finite() {
                        lo = lo.min(y);
                        hi = hi.max(y);
                    }
                }
            }
            if !(lo.is_finite() && hi.is_finite()) {
                lo = -1.0;
                hi = 1.0;
            }
            let pad = ((hi - lo) * 0.08).max(1e-9);
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{title}: {name}"), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc("t (s)")
                .y_desc(unit)
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(|e| e.to_string())?;
            for (label, pts, colour, width) in series {
                chart
                    .draw_series(LineSeries::new(pts, colour.stroke_width(width)))
                    .map_err(|e| e.to_string())?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                    });
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}
