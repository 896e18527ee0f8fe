//! `host bringup` is abortable (issue 14): SIGINT in the middle of the
//! motion stages (real time, `--iface virtual`) ends the procedure through
//! the loop's safe stop and the final NMT stop to every node, confirmed by
//! the drives' Stopped heartbeats; the JSON report still comes out whole
//! and the exit code is 128 + SIGINT.
//!
//! The test is about the operator stop, not about real-time margins: it runs
//! at half speed (`--time-scale 0.5`) with a stale-feedback rule of 25 cycles
//! from a bus file, because at full speed on a loaded 2-core machine the
//! procedure sometimes stopped on its own before the signal ("no fresh
//! feedback from drive 1 for 5 cycles", a master-heartbeat EMCY), which is
//! the supervision working, not the case under test. For the same reason
//! an attempt that stopped on its own before the signal (exit 1, no
//! operator stop in the report: seen once in a CI run at load 10, "too many
//! cycles without complete feedback (34 missed)") is retried at 0.25 and
//! then 0.125 of real time; the assertions hold for the last attempt.

use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn sigint_during_the_motion_stages_ends_safe_with_the_report() {
    let text = shoulder_params::bus::default_bus_toml_with_stale_cycles(25);
    let bus = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("bringup_signal_bus.toml");
    std::fs::write(&bus, text).expect("write bus file");
    // An attempt in which the procedure stopped on its own before the
    // signal (late feedback on a loaded machine: the supervision working)
    // says nothing about the operator stop: it is retried, slower, at most
    // three times; every attempt's outcome is kept for the message.
    let mut attempts = Vec::new();
    let (out, stderr, v, ctx) = loop {
        let scale = ["0.5", "0.25", "0.125"][attempts.len()];
        let (out, stderr, v, ctx) = run_and_interrupt(&bus, scale);
        let stopped_by_itself = out.status.code() == Some(1)
            && !v["error"].as_str().is_some_and(|e| e.contains("operator"));
        attempts.push(format!("time scale {scale}: {ctx}"));
        if !stopped_by_itself || attempts.len() == 3 {
            break (out, stderr, v, attempts.join("\n---\n"));
        }
    };
    assert_eq!(out.status.code(), Some(128 + libc::SIGINT), "{ctx}");
    assert!(!stderr.contains("panicked"), "{ctx}");
    assert_eq!(v["passed"], false, "{ctx}");
    assert!(
        v["error"].as_str().is_some_and(|e| e.contains("operator")),
        "{ctx}"
    );
    assert_eq!(v["stop_confirmed"], true, "{ctx}");
    // The stages before the signal passed and are reported.
    let stages = v["stages"].as_array().expect("stages");
    assert!(stages.len() >= 3, "{ctx}");
    assert!(stages.iter().all(|s| s["passed"] == true), "{ctx}");
}

/// Runs `host bringup` at `scale`, sends SIGINT during the motion stages
/// and returns the output, stderr, the JSON report and a description.
fn run_and_interrupt(
    bus: &std::path::Path,
    scale: &str,
) -> (std::process::Output, String, serde_json::Value, String) {
    let child = Command::new(env!("CARGO_BIN_EXE_host"))
        .args([
            "--iface",
            "virtual",
            "--json",
            "bringup",
            "--time-scale",
            scale,
            "--bus",
        ])
        .arg(bus)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Stages 1, 2 and 4 take about 1 s of simulated time; stage 3's axis
    // motions 6 s more: the signal comes 2.5 s of simulated time in.
    let wait_ms = (2500.0 / scale.parse::<f64>().unwrap()) as u64;
    std::thread::sleep(Duration::from_millis(wait_ms));
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    let ctx = format!("code {:?}\nstderr {stderr}\njson {v}", out.status.code());
    (out, stderr, v, ctx)
}
