//! The trajectory CSV format, one parser for every tool that takes a
//! trajectory file (`host fk eval --trajectory`, `firmware-sim --trajectory`,
//! the `trajectory_csv` fuzz target).
//!
//! Format: a header line `t,theta_x,theta_y,theta_z` (spaces around the
//! commas allowed), then one row per sample: time (s, never decreasing) and
//! the three angles (rad, at most pi in magnitude: a larger one is taken for
//! degrees). Blank lines and lines starting with `#` are skipped. Every
//! malformed line is a [`CsvError`] naming the origin (the file) and the
//! 1-based line; the quoted parts of the file are printed with control
//! characters escaped ([`crate::files::printable`]).

use crate::error::FileError;
use crate::files::{printable, read_text, TRAJECTORY_MAX_BYTES};
use std::path::Path;

/// The header line.
pub const HEADER: &str = "t,theta_x,theta_y,theta_z";

/// One sample of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// Time (s).
    pub t: f64,
    /// Angles (rad).
    pub theta: [f64; 3],
}

/// What is wrong with a line of a trajectory CSV.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsvProblem {
    /// No header (the text is empty, blank or only comments).
    #[error("empty file: expected the header {HEADER}")]
    Empty,
    /// The first line is not the header.
    #[error("expected the header `{HEADER}`, found `{}`", printable(found))]
    Header {
        /// The line found instead.
        found: String,
    },
    /// A row without exactly four fields.
    #[error("expected 4 fields, found {0}")]
    FieldCount(usize),
    /// A field that is not a number.
    #[error("field {field} (`{}`) is not a number", printable(text))]
    NotANumber {
        /// 1-based field.
        field: usize,
        /// The field.
        text: String,
    },
    /// A field that is NaN or infinite.
    #[error("field {field} (`{}`) is not finite", printable(text))]
    NotFinite {
        /// 1-based field.
        field: usize,
        /// The field.
        text: String,
    },
    /// A time before the previous row's.
    #[error("time {time} is before the previous {previous}")]
    TimeDecreases {
        /// This row's time (s).
        time: f64,
        /// The previous row's time (s).
        previous: f64,
    },
    /// An angle beyond pi rad.
    #[error("an angle exceeds pi rad: are the angles in degrees?")]
    Degrees,
    /// A header and no row.
    #[error("no samples after the header")]
    NoSamples,
}

/// A trajectory CSV that does not parse: where, and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}:{line}: {problem}")]
pub struct CsvError {
    /// The file (or another origin of the text).
    pub origin: String,
    /// 1-based line.
    pub line: usize,
    /// What is wrong.
    pub problem: CsvProblem,
}

/// A trajectory file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryFileError {
    /// It cannot be read, is too large or is not text.
    #[error(transparent)]
    File(#[from] FileError),
    /// It does not parse.
    #[error(transparent)]
    Csv(#[from] CsvError),
}

/// Parses CSV text; `origin` names it in errors.
pub fn parse(text: &str, origin: &str) -> Result<Vec<TrajectoryPoint>, CsvError> {
    let err = |line: usize, problem: CsvProblem| CsvError {
        origin: origin.to_string(),
        line,
        problem,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (hl, header) = lines.next().ok_or_else(|| err(1, CsvProblem::Empty))?;
    if !header.split(',').map(str::trim).eq(HEADER.split(',')) {
        return Err(err(
            hl,
            CsvProblem::Header {
                found: header.to_string(),
            },
        ));
    }
    let mut out: Vec<TrajectoryPoint> = Vec::new();
    for (ln, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 4 {
            return Err(err(ln, CsvProblem::FieldCount(f.len())));
        }
        let mut v = [0.0; 4];
        for (i, (slot, s)) in v.iter_mut().zip(&f).enumerate() {
            let (field, text) = (i + 1, || s.to_string());
            let x: f64 = s.parse().map_err(|_| {
                let text = text();
                err(ln, CsvProblem::NotANumber { field, text })
            })?;
            if !x.is_finite() {
                let text = text();
                return Err(err(ln, CsvProblem::NotFinite { field, text }));
            }
            *slot = x;
        }
        if let Some(prev) = out.last() {
            if v[0] < prev.t {
                let (time, previous) = (v[0], prev.t);
                return Err(err(ln, CsvProblem::TimeDecreases { time, previous }));
            }
        }
        if v[1..].iter().any(|a| a.abs() > std::f64::consts::PI) {
            return Err(err(ln, CsvProblem::Degrees));
        }
        out.push(TrajectoryPoint {
            t: v[0],
            theta: [v[1], v[2], v[3]],
        });
    }
    if out.is_empty() {
        return Err(err(hl, CsvProblem::NoSamples));
    }
    Ok(out)
}

/// Reads ([`read_text`], at most [`TRAJECTORY_MAX_BYTES`]) and parses a
/// trajectory file.
pub fn load(path: &Path) -> Result<Vec<TrajectoryPoint>, TrajectoryFileError> {
    let text = read_text(path, "trajectory CSV", TRAJECTORY_MAX_BYTES)?;
    Ok(parse(&text, &path.display().to_string())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_good_csv_and_reports_line_numbers() {
        let ok = parse(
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
            ("0,0,0,0\n1,0,0,0\n", "f:1: expected the header"),
        ];
        for (text, want) in cases {
            let e = parse(text, "f").unwrap_err().to_string();
            assert!(e.contains(want), "`{text}` gave `{e}`, wanted `{want}`");
        }
    }

    #[test]
    fn errors_are_typed_and_escape_control_characters() {
        let e = parse("t,theta_x,theta_y,theta_z\n0,0,\u{1b}[2J,0\n", "f").unwrap_err();
        assert_eq!(
            (e.line, &e.problem),
            (
                2,
                &CsvProblem::NotANumber {
                    field: 3,
                    text: "\u{1b}[2J".into()
                }
            )
        );
        assert_eq!(e.to_string(), "f:2: field 3 (`\\u{1b}[2J`) is not a number");
        let e = parse("t,theta_x\r,theta_y,theta_z\n", "f").unwrap_err();
        assert!(!e.to_string().contains('\r'), "{e}");
    }
}
