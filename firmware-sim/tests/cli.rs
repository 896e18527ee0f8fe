//! `firmware-sim run` as a user meets it: outputs written and consistent
//! with each other, bad input a one-line error.

use std::process::{Command, Output};

fn sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
        .args(args)
        .output()
        .expect("the firmware-sim binary runs")
}

fn clean_error(out: &Output, needle: &str) {
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.starts_with("error:") && err.contains(needle), "{err}");
}

#[test]
fn short_run_writes_summary_csv_and_plots() {
    let dir = std::env::temp_dir().join(format!("fsim-cli-{}", std::process::id()));
    let traj = dir.join("traj.csv");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        &traj,
        "t,theta_x,theta_y,theta_z\n0,0,0,0\n0.3,0.05,-0.05,0.1\n",
    )
    .unwrap();
    let out_dir = dir.join("out");
    let out = sim(&[
        "run",
        "--controller",
        "both",
        "--trajectory",
        traj.to_str().unwrap(),
        "--duration",
        "0.4",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "summary_ct.json",
        "summary_pd.json",
        "timeseries_ct.csv",
        "closed_loop.png",
        "closed_loop.svg",
    ] {
        assert!(out_dir.join(f).exists(), "{f}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary_ct.json")).unwrap())
            .unwrap();
    assert_eq!(summary["cycles"], 400);
    // The CSV's error columns agree with the summary's maximum.
    let csv = std::fs::read_to_string(out_dir.join("timeseries_ct.csv")).unwrap();
    let mut max_ex: f64 = 0.0;
    for line in csv.lines().skip(1) {
        let cols: Vec<f64> = line.split(',').map(|c| c.parse().unwrap()).collect();
        max_ex = max_ex.max(cols[7].abs());
    }
    let want = summary["max_error_rad"][0].as_f64().unwrap();
    assert!(
        (max_ex - want).abs() <= 1e-9 + 1e-6 * want,
        "{max_ex} vs {want}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_is_one_line() {
    let dir = std::env::temp_dir().join(format!("fsim-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.to_str().unwrap();
    for (file, text, needle) in [
        (
            "bad.csv",
            "t,theta_x,theta_y,theta_z\n0,0,0,0\n1,0.1,abc,0\n",
            ":3:",
        ),
        // The header is required (the project's one trajectory CSV format).
        (
            "headless.csv",
            "0,0,0,0\n1,0.1,0,0\n",
            ":1: expected the header",
        ),
        (
            "outside.csv",
            "t,theta_x,theta_y,theta_z\n0,0,0,0\n1,0.9,0,0\n",
            "workspace",
        ),
    ] {
        let path = dir.join(file);
        std::fs::write(&path, text).unwrap();
        let traj = path.to_str().unwrap();
        clean_error(&sim(&["run", "--trajectory", traj, "--out", out]), needle);
    }
    clean_error(
        &sim(&["run", "--trajectory", "/nonexistent.csv", "--out", out]),
        "nonexistent",
    );
    clean_error(&sim(&["run", "--rate", "0", "--out", out]), "rate");
    clean_error(&sim(&["run", "--rate", "3000", "--out", out]), "multiple");
    clean_error(
        &sim(&["run", "--uncertainty", "-1.5", "--out", out]),
        "uncertainty",
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `firmware-sim run | head -1`: the reader goes away before the summary
/// is written; the run still ends normally (files written, exit 0), no
/// panic on the broken pipe.
#[test]
fn a_closed_stdout_ends_the_output_not_the_run() {
    use std::process::Stdio;
    let dir = std::env::temp_dir().join(format!("fsim-pipe-{}", std::process::id()));
    let out_dir = dir.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
        .args(["run", "--controller", "ct", "--duration", "0.2", "--out"])
        .arg(&out_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the firmware-sim binary runs");
    // Close the read end at once: every write to stdout fails with EPIPE.
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.status.success(), "{}: {err}", out.status);
    assert!(out_dir.join("summary_ct.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// `--fixed-point` with a model that has no integer path (a PNN) is refused
/// naming that option, before anything runs.
#[test]
fn fixed_point_without_an_integer_path_names_the_option() {
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/tiny_pnn.fkm");
    let dir = std::env::temp_dir().join(format!("fsim-fixed-{}", std::process::id()));
    let out = sim(&[
        "run",
        "--fk",
        model,
        "--fixed-point",
        "--duration",
        "0.1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!dir.join("summary_ct.json").exists());
    clean_error(&out, "--fixed-point");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("MLP and ANFIS") && !err.contains("--precision"),
        "{err}"
    );
}

/// A learned FK in the loop gets one Gauss-Newton step unless told
/// otherwise (the documented recipe, docs/control.md): the summary names the
/// steps; `--fk-refine 0` is the bare model; `--fk-refine` without a model is
/// refused naming the option.
#[test]
fn a_learned_fk_is_refined_by_one_step_by_default() {
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/tiny_mlp2.fkm");
    let dir = std::env::temp_dir().join(format!("fsim-refine-{}", std::process::id()));
    let run = |extra: &[&str]| {
        let mut args = vec!["run", "--fk", model, "--duration", "0.05", "--no-plots"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", dir.to_str().unwrap()]);
        let out = sim(&args);
        assert!(out.status.success(), "{out:?}");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let default = run(&[]);
    assert!(default.contains("+ 1 Gauss-Newton steps"), "{default}");
    let bare = run(&["--fk-refine", "0"]);
    assert!(!bare.contains("Gauss-Newton"), "{bare}");
    let two = run(&["--fk-refine", "2"]);
    assert!(two.contains("+ 2 Gauss-Newton steps"), "{two}");
    for fk in ["closed-form", "least-squares"] {
        let out = sim(&[
            "run",
            "--fk",
            fk,
            "--fk-refine",
            "0",
            "--duration",
            "0.05",
            "--out",
            dir.to_str().unwrap(),
        ]);
        clean_error(&out, "--fk-refine");
    }
    std::fs::remove_dir_all(&dir).ok();
}
