//! The `host` binary as a user meets it: outputs checked against the core
//! computed independently here, and every bad input a one-line error with a
//! non-zero exit code.

#![allow(clippy::needless_range_loop)] // index loops mirror the math

use serde_json::Value;
use shoulder_core::{kinematics, Geometry, Pose};
use std::process::{Command, Output};

fn host(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_host"))
        .args(args)
        .output()
        .expect("the host binary runs")
}

fn json(args: &[&str]) -> Value {
    let out = host(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// One line on stderr, starting with "error:", non-zero exit, no panic.
fn assert_clean_error(out: &Output, needle: &str) {
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(!err.contains("RUST_BACKTRACE"), "{err}");
    assert!(err.contains(needle), "expected `{needle}` in: {err}");
}

#[test]
fn ik_then_fk_round_trip_through_the_cli() {
    let v = json(&["kin", "ik", "--theta", "10,-5,20", "--deg", "--json"]);
    let lengths = floats(&v["lengths"]);
    let g = Geometry::<f64>::default();
    let want = kinematics::inverse_kinematics(
        &g,
        &Pose::new(10f64.to_radians(), -5f64.to_radians(), 20f64.to_radians()),
    );
    for i in 0..4 {
        assert!((lengths[i] - want.0[i]).abs() < 1e-15);
    }
    let arg: Vec<String> = lengths.iter().map(|x| format!("{x:.17}")).collect();
    let arg = arg.join(",");
    for method in ["closed-form", "least-squares"] {
        let v = json(&["kin", "fk", "--lengths", &arg, "--method", method, "--json"]);
        assert_eq!(v["status"], "ok");
        let t = floats(&v["theta"]);
        assert!((t[0] - 10f64.to_radians()).abs() < 1e-12);
        assert!((t[1] + 5f64.to_radians()).abs() < 1e-12);
        assert!((t[2] - 20f64.to_radians()).abs() < 1e-12);
    }
}

#[test]
fn jacobian_json_matches_core() {
    let v = json(&["kin", "jacobian", "--theta", "0.1,0.2,-0.3", "--json"]);
    let g = Geometry::<f64>::default();
    let p = Pose::new(0.1, 0.2, -0.3);
    let jt = kinematics::jacobian_theta(&g, &p);
    for i in 0..4 {
        let row = floats(&v["j_theta"][i]);
        for k in 0..3 {
            assert!((row[k] - jt[(i, k)]).abs() < 1e-15);
        }
    }
    let c = v["condition"].as_f64().expect("number");
    assert!(c > 6.0 && c < 15.0);
}

#[test]
fn text_output_is_readable() {
    let out = host(&["kin", "ik", "--theta", "0,0,0"]);
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert_eq!(s.lines().count(), 4);
    assert!(s.contains("l1 = 0.287714"), "{s}");
}

#[test]
fn params_file_round_trips_and_changes_the_geometry() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = host(&["params"]);
    assert!(out.status.success());
    let path = dir.path().join("p.toml");
    let text = String::from_utf8_lossy(&out.stdout).replace("lb = 0.2", "lb = 0.3");
    std::fs::write(&path, text).expect("write");
    let p = path.to_str().expect("utf8 path");
    let v = json(&["kin", "ik", "--theta", "0,0,0", "--params", p, "--json"]);
    let l = floats(&v["lengths"])[0];
    // Independent: a1 = (0.15, -0.2598), P1 = (0, -0.05, 0.24).
    let want =
        ((0.3f64 * 0.5).powi(2) + (0.3 * 3f64.sqrt() / 2.0 - 0.05).powi(2) + 0.24f64.powi(2))
            .sqrt();
    assert!((l - want).abs() < 1e-12, "{l} vs {want}");
}

#[test]
fn bad_inputs_get_one_line_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).expect("write");
        p.to_str().expect("utf8").to_string()
    };
    assert_clean_error(&host(&["kin", "ik", "--theta", "1,2"]), "expected 3");
    assert_clean_error(&host(&["kin", "ik", "--theta", "a,b,c"]), "not a number");
    assert_clean_error(
        &host(&["kin", "fk", "--lengths", "nan,1,1,1"]),
        "not finite",
    );
    assert_clean_error(
        &host(&[
            "kin",
            "fk",
            "--lengths",
            "0.3,0.3,0.3,0.3",
            "--method",
            "magic",
        ]),
        "magic",
    );
    assert_clean_error(
        &host(&[
            "kin",
            "ik",
            "--theta",
            "0,0,0",
            "--params",
            "/nonexistent/p.toml",
        ]),
        "/nonexistent/p.toml",
    );
    let typo = write("typo.toml", "[geometry]\nlbb = 0.2\n");
    assert_clean_error(
        &host(&["kin", "ik", "--theta", "0,0,0", "--params", &typo]),
        "lbb",
    );
    let garbage = write("garbage.toml", "\u{0}\u{1}not toml [[[");
    assert_clean_error(
        &host(&["kin", "ik", "--theta", "0,0,0", "--params", &garbage]),
        "garbage.toml",
    );
    let neg = write("neg.toml", "[geometry]\nld = -0.05\n");
    assert_clean_error(
        &host(&["kin", "ik", "--theta", "0,0,0", "--params", &neg]),
        "ld",
    );
    let alpha = write("alpha.toml", "[geometry]\nalpha = 3.0\n");
    assert_clean_error(&host(&["params", "--params", &alpha]), "alpha");
    let wrongtype = write("type.toml", "[fk]\nmax_iterations = \"many\"\n");
    assert_clean_error(&host(&["params", "--params", &wrongtype]), "max_iterations");
    for out in [
        host(&["kin", "ik", "--theta", "1,2"]),
        host(&["kin", "fk", "--lengths", "1"]),
    ] {
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
    }
}

#[test]
fn invalid_lengths_report_status_not_failure() {
    // Lengths no leg can have are a valid question with a clear answer.
    let v = json(&["kin", "fk", "--lengths", "5,0.3,0.3,0.3", "--json"]);
    assert_eq!(v["status"], "invalid_input");
    let v = json(&["kin", "fk", "--lengths", "0.28,0.28,0.30,0.28", "--json"]);
    assert_eq!(v["status"], "inconsistent");
}

#[test]
fn outputs_that_cannot_be_written_are_refused_before_the_work() {
    // A training run of 200,000 samples and 1,000 epochs would take minutes:
    // the missing directory must be found first.
    let out = host(&[
        "fk",
        "train",
        "--model",
        "mlp",
        "--hidden",
        "20",
        "--samples",
        "200000",
        "--epochs",
        "1000",
        "--out",
        "/nonexistent-dir/m.fkm",
    ]);
    assert_clean_error(&out, "does not exist");
    let out = host(&[
        "fk",
        "export",
        "--model",
        "/nonexistent-model.fkm",
        "--rust",
        "/nonexistent-dir/m.rs",
    ]);
    assert_clean_error(&out, "/nonexistent-dir");
}
