//! Trajectories for evaluation: the core's built-in sample trajectory and
//! CSV files.
//!
//! CSV format: a header line `t,theta_x,theta_y,theta_z` (spaces around the
//! commas allowed), then one row per sample: time (s, non-decreasing) and the
//! three angles (rad). Blank lines and lines starting with `#` are skipped.
//! Every malformed line is an error naming the file and line number.

use crate::error::{Result, TrainError};
use shoulder_core::trajectory::samples::{fk_eval_sample, FK_EVAL_POINTS};

/// One sample of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// Time (s).
    pub t: f64,
    /// Angles (rad).
    pub theta: [f64; 3],
}

/// The built-in trajectory: the core's FK-evaluation motion
/// (`shoulder_core::trajectory::samples::fk_eval_sample`), 200 samples.
pub fn builtin() -> Vec<TrajectoryPoint> {
    (0..FK_EVAL_POINTS)
        .map(|k| {
            let (t, p) = fk_eval_sample::<f64>(k);
            TrajectoryPoint {
                t,
                theta: p.to_array(),
            }
        })
        .collect()
}

/// Parses CSV text; `origin` names it in errors.
pub fn parse_csv(text: &str, origin: &str) -> Result<Vec<TrajectoryPoint>> {
    // Messages quote fields of the file: control characters are escaped.
    let err = |line: usize, m: String| TrainError::TrajectoryCsv {
        origin: origin.to_string(),
        line,
        message: shoulder_params::files::printable(&m),
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (hl, header) = lines.next().ok_or_else(|| {
        err(
            1,
            "empty file: expected the header t,theta_x,theta_y,theta_z".into(),
        )
    })?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols != ["t", "theta_x", "theta_y", "theta_z"] {
        return Err(err(
            hl,
            format!("expected the header `t,theta_x,theta_y,theta_z`, found `{header}`"),
        ));
    }
    let mut out: Vec<TrajectoryPoint> = Vec::new();
    for (ln, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 4 {
            return Err(err(ln, format!("expected 4 fields, found {}", f.len())));
        }
        let mut v = [0.0; 4];
        for (i, (slot, s)) in v.iter_mut().zip(&f).enumerate() {
            let x: f64 = s
                .parse()
                .map_err(|_| err(ln, format!("field {} (`{}`) is not a number", i + 1, s)))?;
            if !x.is_finite() {
                return Err(err(ln, format!("field {} (`{}`) is not finite", i + 1, s)));
            }
            *slot = x;
        }
        if let Some(prev) = out.last() {
            if v[0] < prev.t {
                return Err(err(
                    ln,
                    format!("time {} is before the previous {}", v[0], prev.t),
                ));
            }
        }
        if v[1..].iter().any(|a| a.abs() > std::f64::consts::PI) {
            return Err(err(
                ln,
                "an angle exceeds pi rad: are the angles in degrees?".into(),
            ));
        }
        out.push(TrajectoryPoint {
            t: v[0],
            theta: [v[1], v[2], v[3]],
        });
    }
    if out.is_empty() {
        return Err(err(hl, "no samples after the header".into()));
    }
    Ok(out)
}

/// Reads a CSV trajectory file.
pub fn load_csv(path: &std::path::Path) -> Result<Vec<TrajectoryPoint>> {
    let text = shoulder_params::files::read_text(
        path,
        "trajectory CSV",
        shoulder_params::files::TRAJECTORY_MAX_BYTES,
    )?;
    parse_csv(&text, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_good_csv_and_reports_line_numbers() {
        let ok = parse_csv(
            "# c\nt, theta_x,theta_y,theta_z\n0,0.1,0.2,0.3\n\n0.01,-0.1,0,1e-3\n",
            "f",
        )
        .unwrap();
        assert_eq!(ok.len(), 2);
        assert_eq!(ok[1].theta, [-0.1, 0.0, 1e-3]);
        let cases = [
            ("", "f:1: empty"),
            ("t,x,y,z\n", "f:1: expected the header"),
            ("t,theta_x,theta_y,theta_z\n", "no samples"),
            (
                "t,theta_x,theta_y,theta_z\n0,1,2\n",
                "f:2: expected 4 fields",
            ),
            (
                "t,theta_x,theta_y,theta_z\n0,0,0,0\n1,0,abc,0\n",
                "f:3: field 3 (`abc`)",
            ),
            (
                "t,theta_x,theta_y,theta_z\n0,0,NaN,0\n",
                "f:2: field 3 (`NaN`) is not finite",
            ),
            (
                "t,theta_x,theta_y,theta_z\n1,0,0,0\n0.5,0,0,0\n",
                "f:3: time 0.5",
            ),
            ("t,theta_x,theta_y,theta_z\n0,30,0,0\n", "degrees"),
        ];
        for (text, want) in cases {
            let e = parse_csv(text, "f").unwrap_err().to_string();
            assert!(e.contains(want), "`{text}` gave `{e}`, wanted `{want}`");
        }
    }

    #[test]
    fn builtin_has_the_papers_sample_count() {
        let b = builtin();
        assert_eq!(b.len(), 200);
        assert!(b.windows(2).all(|w| w[1].t > w[0].t));
    }
}
