//! `host kin fk --lengths-file` / `--precision` (issue 16, batch
//! evaluation) through the host's command line in process. The truth is
//! the round trip: the IK (f64) of known poses gives the lengths, and every
//! engine must return those poses, within its precision's (closed form) or
//! model's (learned) accuracy. The binary's stdin and stderr are tested in
//! `host/tests/fkcli.rs`.

use clap::Parser;
use serde_json::Value;
use shoulder_core::fk::VOUCH_RMS;
use shoulder_core::{kinematics, Geometry, Pose};
use shoulder_host::cli::{run, Cli};
use shoulder_params::GeometrySection;
use shoulder_train::anfis_train::AnfisConfig;
use shoulder_train::data::DataConfig;
use shoulder_train::fit::{self, Learner};
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fkcli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// Known poses inside the workspace (|theta| <= 0.4 rad of pi/6 = 0.52):
/// a 5 x 5 x 5 grid.
fn poses() -> Vec<[f64; 3]> {
    let a = [-0.4, -0.2, 0.0, 0.15, 0.4];
    let mut v = Vec::new();
    for x in a {
        for y in a {
            for z in a {
                v.push([x, y, z]);
            }
        }
    }
    v
}

/// A lengths file of `poses` (their f64 IK), with a header; `extra` lines
/// are inserted before sample `at`.
fn lengths_file(dir: &Path, poses: &[[f64; 3]], extra: &[(usize, &str)]) -> PathBuf {
    let g = Geometry::<f64>::default();
    let mut s = String::from("l1,l2,l3,l4\n");
    for (i, p) in poses.iter().enumerate() {
        for (at, text) in extra {
            if *at == i {
                s.push_str(text);
                s.push('\n');
            }
        }
        let l = kinematics::inverse_kinematics(&g, &Pose::new(p[0], p[1], p[2])).0;
        // `{}` of an f64 reads back to the same f64.
        s.push_str(&format!("{},{},{},{}\n", l[0], l[1], l[2], l[3]));
    }
    let f = dir.join("lengths.csv");
    std::fs::write(&f, s).expect("write lengths");
    f
}

fn host(args: &[&str]) -> (Result<(), String>, String) {
    let cli =
        Cli::try_parse_from(std::iter::once("host").chain(args.iter().copied())).expect("parses");
    let mut out = Vec::new();
    let r = run(&cli, &mut out).map_err(|e| e.to_string());
    (r, String::from_utf8(out).expect("UTF-8 output"))
}

/// The JSON lines of a run, parsed one by one.
fn json_lines(text: &str) -> Vec<Value> {
    text.lines()
        .map(|l| serde_json::from_str(l).expect("each line is one JSON document"))
        .collect()
}

fn theta(v: &Value) -> [f64; 3] {
    let a = v["theta"].as_array().expect("theta");
    [0, 1, 2].map(|k| a[k].as_f64().expect("number"))
}

/// Worst |answer - pose| over the JSON lines, which must be one per pose,
/// in order, with status `ok`; except that a learned engine's status
/// carries the IK residual check: `unvouched` exactly when the RMS of (the
/// f64 IK of the printed answer) minus the lengths, computed here, is above
/// `VOUCH_RMS` (1 % margin either side for the printed rounding).
fn worst_error(lines: &[Value], poses: &[[f64; 3]], first_line: u64) -> f64 {
    assert_eq!(lines.len(), poses.len());
    let g = Geometry::<f64>::default();
    let mut worst = 0.0f64;
    for (i, (v, p)) in lines.iter().zip(poses).enumerate() {
        assert_eq!(v["line"].as_u64(), Some(first_line + i as u64));
        let t = theta(v);
        if v["method"] == "learned" {
            let want = kinematics::inverse_kinematics(&g, &Pose::new(p[0], p[1], p[2])).0;
            let back = kinematics::inverse_kinematics(&g, &Pose::new(t[0], t[1], t[2])).0;
            let rms = ((0..4).map(|k| (back[k] - want[k]).powi(2)).sum::<f64>() / 4.0).sqrt();
            if rms < 0.99 * VOUCH_RMS {
                assert_eq!(v["status"], "ok", "{v} rms {rms:e}");
            } else if rms > 1.01 * VOUCH_RMS {
                assert_eq!(v["status"], "unvouched", "{v} rms {rms:e}");
            }
        } else {
            assert_eq!(v["status"], "ok", "{v}");
        }
        for k in 0..3 {
            worst = worst.max((t[k] - p[k]).abs());
        }
    }
    worst
}

#[test]
fn closed_form_and_least_squares_return_the_poses_in_f64_and_f32() {
    let dir = scratch("analytic");
    let poses = poses();
    let f = lengths_file(&dir, &poses, &[]);
    let f = f.to_str().expect("path");
    for method in ["closed-form", "least-squares"] {
        // f64: the round trip is exact to rounding; f32: the closed form's
        // f32 floor is 7.2e-7 rad on the sample trajectory
        // (docs/learned-fk-ii.md), a few times that near the edges.
        for (precision, tol) in [("f64", 1e-9), ("f32", 2e-5)] {
            let (r, out) = host(&[
                "--json",
                "kin",
                "fk",
                "--lengths-file",
                f,
                "--method",
                method,
                "--precision",
                precision,
            ]);
            assert_eq!(r, Ok(()));
            let lines = json_lines(&out);
            for v in &lines {
                assert_eq!(v["method"], method);
                assert_eq!(v["precision"], precision);
            }
            // The header is line 1.
            let e = worst_error(&lines, &poses, 2);
            eprintln!("{method} {precision}: worst {e:.3e} rad");
            assert!(e < tol, "{method} {precision}: {e:e}");
            if precision == "f32" {
                assert!(e > 0.0, "an f32 answer equal to the f64 pose everywhere");
            }
        }
    }
    // CSV: the header, then one row per sample with the same angles as JSON.
    let (r, csv) = host(&["kin", "fk", "--lengths-file", f]);
    assert_eq!(r, Ok(()));
    let mut rows = csv.lines();
    assert_eq!(
        rows.next(),
        Some("line,l1,l2,l3,l4,theta_x,theta_y,theta_z,rms_residual,status")
    );
    let rows: Vec<&str> = rows.collect();
    assert_eq!(rows.len(), poses.len());
    for (row, p) in rows.iter().zip(&poses) {
        let c: Vec<&str> = row.split(',').collect();
        assert_eq!(c.len(), 10);
        assert_eq!(c[9], "ok");
        for k in 0..3 {
            let t: f64 = c[5 + k].parse().expect("angle");
            assert!((t - p[k]).abs() < 1e-9, "{row}");
        }
        let rms: f64 = c[8].parse().expect("residual");
        assert!(rms < 1e-12, "{row}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_line_is_reported_by_number_and_the_other_lines_are_answered() {
    let dir = scratch("bad");
    let poses = poses();
    // Line 1 header, samples from line 2; the bad line goes before sample
    // 3, so it is line 5 and the samples after it move down one line.
    let f = lengths_file(&dir, &poses, &[(3, "0.3,0.3,abc,0.3")]);
    let (r, out) = host(&[
        "--json",
        "kin",
        "fk",
        "--lengths-file",
        f.to_str().expect("path"),
    ]);
    let err = r.expect_err("a bad line fails the command");
    assert!(err.contains("--lengths-file"), "{err}");
    assert!(err.contains("1 bad line"), "{err}");
    assert!(err.contains("first: line 5"), "{err}");
    let lines = json_lines(&out);
    assert_eq!(lines.len(), poses.len());
    let numbers: Vec<u64> = lines
        .iter()
        .map(|v| v["line"].as_u64().expect("line"))
        .collect();
    let want: Vec<u64> = (0..poses.len() as u64)
        .map(|i| if i < 3 { i + 2 } else { i + 3 })
        .collect();
    assert_eq!(numbers, want);
    for (v, p) in lines.iter().zip(&poses) {
        let t = theta(v);
        for k in 0..3 {
            assert!((t[k] - p[k]).abs() < 1e-9);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_learned_engine_answers_in_f64_f32_and_fixed_point() {
    let dir = scratch("learned");
    // ANFIS (an integer path exists): its documented trajectory Emax is
    // 8.7e-5 rad at 2143 samples (docs/learned-fk-ii.md); 1200 samples, 2
    // epochs here, inside the grid of `poses` (|theta| <= 0.4 rad).
    let fitted = fit::fit(
        &GeometrySection::default(),
        &DataConfig {
            samples: 1200,
            seed: 3,
            ..DataConfig::default()
        },
        &Learner::Anfis(AnfisConfig::default()),
        &mut |_| {},
    )
    .expect("trains");
    let model = dir.join("anfis.fkm");
    shoulder_train::file::save(&fitted.model, &model).expect("saves");
    let poses = poses();
    let f = lengths_file(&dir, &poses, &[]);
    let mut answers = Vec::new();
    for precision in ["f64", "f32", "fixed"] {
        let (r, out) = host(&[
            "--json",
            "kin",
            "fk",
            "--lengths-file",
            f.to_str().expect("path"),
            "--engine",
            model.to_str().expect("path"),
            "--precision",
            precision,
        ]);
        assert_eq!(r, Ok(()), "{precision}");
        let lines = json_lines(&out);
        let e = worst_error(&lines, &poses, 2);
        eprintln!(
            "anfis {precision}: worst {e:.3e} rad over {} poses",
            poses.len()
        );
        assert!(e < 5e-3, "anfis {precision}: {e:e}");
        answers.push(lines.iter().map(theta).collect::<Vec<_>>());
    }
    // Three different arithmetics: f32 and fixed are not the f64 answers
    // printed again; fixed point is whole microradians.
    assert_ne!(answers[0], answers[1]);
    assert_ne!(answers[0], answers[2]);
    for t in answers[2].iter().flatten() {
        assert!((t * 1e6 - (t * 1e6).round()).abs() < 1e-6, "{t}");
    }
    // A PNN has no integer path: one clear error, nothing printed.
    let (r, out) = host(&[
        "kin",
        "fk",
        "--lengths",
        "0.28,0.28,0.28,0.28",
        "--engine",
        concat!(env!("CARGO_MANIFEST_DIR"), "/data/tiny_pnn.fkm"),
        "--precision",
        "fixed",
    ]);
    let err = r.expect_err("no integer PNN");
    assert!(
        err.contains("--precision") && err.contains("MLP and ANFIS"),
        "{err}"
    );
    assert!(out.is_empty());
    // Nor has the closed form.
    let (r, _) = host(&[
        "kin",
        "fk",
        "--lengths",
        "0.28,0.28,0.28,0.28",
        "--precision",
        "fixed",
    ]);
    assert!(r
        .expect_err("no integer closed form")
        .contains("--precision"));
    let _ = std::fs::remove_dir_all(&dir);
}
