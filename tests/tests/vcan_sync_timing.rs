//! `host sync-timing` on a real SocketCAN (vcan) interface (feature
//! `vcan_tests`; runs inside the test VM of `scripts/vcan-tests.sh`).
//!
//! The truth is a schedule written here: a candump -L log with a SYNC every
//! [`PERIOD_US`] and a setpoint frame [`LATENCY_US`] after each, sent with
//! its original timing by `host replay` while `host sync-timing` listens on
//! the same interface. From the kernel's receive timestamps the command
//! must find the schedule: the mean period within 10 % (replay keeps the
//! log's absolute times, so a late send spreads the gaps, not the mean),
//! the median latency within [`LATENCY_US`] - 100 µs and a period, and
//! nearly every cycle with its setpoint. Loose bounds: the guest is
//! emulated (TCG) on a shared machine.
#![cfg(feature = "vcan_tests")]

use shoulder_tests::vcan::{workspace_bin, Vcan};
use std::process::{Command, Stdio};
use std::time::Duration;

/// The schedule's SYNC period (µs); 2 ms, not 1, for the emulated guest.
const PERIOD_US: u64 = 2000;
/// The schedule's SYNC-to-setpoint time (µs).
const LATENCY_US: u64 = 500;
/// Cycles in the log (3 s).
const CYCLES: u64 = 1500;

#[test]
fn sync_timing_finds_a_replayed_schedule() {
    let bus = Vcan::new("st");
    let host = workspace_bin("host");
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
    let log = dir.join("vcan_sync_timing.log");
    let mut text = String::new();
    for k in 0..CYCLES {
        let t = k * PERIOD_US;
        let s = t + LATENCY_US;
        let c = k % 240 + 1;
        text += &format!(
            "({}.{:06}) {} 080#{c:02X}\n",
            t / 1_000_000,
            t % 1_000_000,
            bus.name()
        );
        text += &format!(
            "({}.{:06}) {} 200#0000000000000000\n",
            s / 1_000_000,
            s % 1_000_000,
            bus.name()
        );
    }
    std::fs::write(&log, text).expect("write the log");
    let listen = Command::new(&host)
        .args([
            "--iface",
            bus.name(),
            "--json",
            "sync-timing",
            "--seconds",
            "6",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start host sync-timing");
    std::thread::sleep(Duration::from_millis(500));
    let replay = Command::new(&host)
        .args(["--iface", bus.name(), "replay"])
        .arg(&log)
        .output()
        .expect("host replay");
    assert!(
        replay.status.success(),
        "replay: {}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let out = listen.wait_with_output().expect("sync-timing output");
    assert!(
        out.status.success(),
        "sync-timing: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("--json");
    let syncs = v["syncs"].as_u64().expect("syncs");
    assert_eq!(syncs, CYCLES, "{v}");
    let mean = v["period_us"]["mean"].as_f64().expect("mean");
    let p = PERIOD_US as f64;
    assert!((0.9 * p..=1.1 * p).contains(&mean), "{v}");
    let p50 = v["latency_us"]["p50"].as_f64().expect("p50");
    assert!((LATENCY_US as f64 - 100.0..p).contains(&p50), "{v}");
    let without = v["cycles_without_setpoint"].as_u64().expect("without");
    assert!(without * 20 <= syncs, "{v}");
}
