//! `host bringup` against `host sim` as two processes over a real SocketCAN
//! (vcan) interface (feature `vcan_tests`; run inside the test VM of
//! `scripts/vcan-tests.sh`, docs/vcan-vm.md). Issue 14: a correct machine
//! passes every stage; a miswired one (two node ids swapped, `host sim
//! --miswire nodes-swapped:1,2`) stops at stage 1 naming the two nodes; and
//! both end with NMT stop, which the test confirms in a `candump -L`
//! capture of the interface: after the procedure's last NMT stop (command
//! 0x02, CiA 301 §7.2.8.3.1.1) every drive 1-4 sends a heartbeat with state
//! Stopped (0x04, CiA 301 §7.2.8.3.2.2), and no SYNC or setpoint follows.
//!
//! The guest is emulated (TCG, two vCPUs), so both processes run at
//! `--time-scale` [`TIME_SCALE`] and 250 Hz with a 1 ms plant step, as
//! `vcan_shoulder.rs` explains. Also: `host sim` stopped by SIGINT and by
//! SIGHUP (SIGTERM: every run below) ends with its report, exit 0.
#![cfg(feature = "vcan_tests")]

use std::io::{BufRead, BufReader, Read};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use shoulder_canopen::message::Message;
use shoulder_canopen::nmt::{NmtCommand, NmtState};
use shoulder_tests::candump::LogRecord;
use shoulder_tests::vcan::{
    signal_and_wait, to_socketcan, workspace_bin, Candump, KillOnDrop, Vcan,
};

/// An eighth of real time (`vcan_shoulder.rs` runs `host run` at a
/// quarter): at 0.25 the first cycles of a stage after the loop's bring-up
/// missed their feedback deadline one after the other (16 of the first 23
/// at stage 4, the feedback 10-20 ms after its SYNC in a 16 ms period) and
/// the master's missed-cycle budget stopped the stage. The procedure's 35 s
/// of simulated time take about 5 minutes here.
const TIME_SCALE: &str = "0.125";
const RATE_HZ: &str = "250";
const PLANT_DT: &str = "1e-3";

/// One `host sim` (optionally miswired) and one `host bringup` on a fresh
/// vcan interface: bringup's output and the capture.
fn bringup_against_sim(tag: &str, miswire: &[&str], time_scale: &str) -> (Output, Vec<LogRecord>) {
    let bus = Vcan::new(tag);
    let host = workspace_bin("host");
    let params = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("vcan_bringup.toml");
    std::fs::write(&params, format!("[plant]\ndt = {PLANT_DT}\n")).expect("write params");
    let params = params.to_str().expect("utf-8 path");
    // The bus file: the built-in one, with the stale-feedback rule at 10
    // cycles (40 ms, 160 ms of wall time at S = 0.25) instead of 5: the
    // guest's processes are descheduled for longer than 80 ms at times (a
    // first run stopped at stage 4 on "no fresh feedback from drive 4 for 5
    // cycles").
    let bus_file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("vcan_bringup_bus.toml");
    let text = shoulder_params::bus::default_bus_toml_with_stale_cycles(10);
    std::fs::write(&bus_file, text).expect("write bus file");
    let bus_file = bus_file.to_str().expect("utf-8 path");
    // candump on `any`: the kernel hands a frame to such sockets before the
    // interface's own, so the log's order is causal (the NMT stop before
    // the heartbeats it causes; docs/vcan-vm.md). Only this interface's
    // frames are kept.
    let dump = Candump::start("any", &[]);
    let mut sim = KillOnDrop(
        Command::new(&host)
            .args(["--params", params, "--iface", bus.name(), "--json", "sim"])
            .args([
                "--duration",
                "900",
                "--time-scale",
                time_scale,
                "--bus",
                bus_file,
            ])
            .args(miswire)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start host sim"),
    );
    let mut sim_err = BufReader::new(sim.0.stderr.take().expect("piped stderr"));
    let mut line = String::new();
    sim_err.read_line(&mut line).expect("read sim output");
    assert!(
        line.contains("waiting for the master"),
        "sim said: {line:?}"
    );
    let t = Instant::now();
    let out = Command::new(&host)
        .args([
            "--params",
            params,
            "--iface",
            bus.name(),
            "--json",
            "bringup",
        ])
        .args([
            "--rate",
            RATE_HZ,
            "--time-scale",
            time_scale,
            "--bus",
            bus_file,
        ])
        .output()
        .expect("start host bringup");
    eprintln!(
        "{tag}: bringup took {:.1} s (exit {:?})",
        t.elapsed().as_secs_f64(),
        out.status.code()
    );
    // Ctrl-C (SIGTERM) for the sim, which reports and exits 0.
    let status = signal_and_wait(&mut sim.0, "TERM", Duration::from_secs(20));
    let mut rest = String::new();
    let _ = sim_err.read_to_string(&mut rest);
    assert!(status.success(), "sim: {status}: {rest}");
    let lines = dump.stop();
    let capture =
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("vcan_bringup_{tag}.log"));
    std::fs::write(&capture, lines.join("\n") + "\n").expect("write the capture");
    let records = Candump::parse(&lines)
        .into_iter()
        .filter(|r| r.iface == bus.name())
        .collect();
    (out, records)
}

/// The capture ends safe: the last NMT stop for every node (broadcast),
/// then a Stopped heartbeat from each drive 1-4, and no SYNC or setpoint
/// (RPDO 0x200) after it. Decoded by the core's codec from the raw frames.
fn assert_ends_stopped(tag: &str, records: &[LogRecord]) {
    let log: Vec<Message> = records
        .iter()
        .map(|r| {
            Message::decode(&to_socketcan(&r.frame))
                .unwrap_or_else(|e| panic!("{tag}: frame {:?}: {e:?}", r.frame))
        })
        .collect();
    let stop = log
        .iter()
        .rposition(
            |m| matches!(m, Message::Nmt(n) if n.command == NmtCommand::Stop && n.target.is_none()),
        )
        .unwrap_or_else(|| panic!("{tag}: no NMT stop in {} frames", log.len()));
    for node in 1..=4u8 {
        assert!(
            log[stop..].iter().any(|m| matches!(m, Message::Heartbeat(h)
                if h.node.get() == node && h.state == NmtState::Stopped)),
            "{tag}: no Stopped heartbeat of drive {node} after the last NMT stop"
        );
        assert!(
            !log[stop..].iter().any(|m| matches!(m, Message::Heartbeat(h)
                if h.node.get() == node && h.state == NmtState::Operational)),
            "{tag}: drive {node} Operational after the last NMT stop"
        );
    }
    let after: Vec<u32> = records[stop..]
        .iter()
        .map(|r| r.frame.id)
        .filter(|&id| id == 0x080 || id == 0x200)
        .collect();
    assert!(
        after.is_empty(),
        "{tag}: SYNC/setpoints after the stop: {after:x?}"
    );
}

/// `host sim` on its own, stopped by `sig` once its drives listen: it
/// ends within 20 s with exit 0 and its whole JSON report.
fn sim_stops_on(sig: &str) {
    let bus = Vcan::new("sg");
    let host = workspace_bin("host");
    let mut sim = KillOnDrop(
        Command::new(&host)
            .args([
                "--iface",
                bus.name(),
                "--json",
                "sim",
                "--time-scale",
                TIME_SCALE,
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start host sim"),
    );
    let mut err = BufReader::new(sim.0.stderr.take().expect("piped stderr"));
    let mut line = String::new();
    err.read_line(&mut line).expect("read sim output");
    assert!(
        line.contains("waiting for the master"),
        "sim said: {line:?}"
    );
    std::thread::sleep(Duration::from_millis(500));
    let status = signal_and_wait(&mut sim.0, sig, Duration::from_secs(20));
    let mut out = String::new();
    sim.0
        .stdout
        .take()
        .expect("piped stdout")
        .read_to_string(&mut out)
        .expect("sim stdout");
    let mut rest = String::new();
    let _ = err.read_to_string(&mut rest);
    assert!(status.success(), "SIG{sig}: {status}: {rest}");
    assert!(!rest.contains("panicked"), "{rest}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).expect("sim --json report");
    assert!(v["seconds"].as_f64().is_some_and(|s| s > 0.0), "{v}");
    assert!(v["steps"].as_u64().is_some_and(|n| n > 0), "{v}");
}

#[test]
fn bringup_over_vcan_passes_a_correct_machine_and_stops_a_miswired_one() {
    // One test, so that nothing else runs beside the bring-up on the two
    // emulated CPUs.
    sim_stops_on("INT");
    sim_stops_on("HUP");
    // Two node ids swapped: stage 1 names them, nothing moved.
    let (out, records) = bringup_against_sim("bs", &["--miswire", "nodes-swapped:1,2"], TIME_SCALE);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stdout}{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).expect("bringup --json");
    let stages = v["stages"].as_array().expect("stages");
    assert_eq!(stages.len(), 1, "{v}");
    assert_eq!(stages[0]["stage"], 1, "{v}");
    assert_eq!(stages[0]["cause"]["kind"], "nodes-swapped", "{v}");
    assert_eq!(stages[0]["cause"]["legs"], serde_json::json!([1, 2]), "{v}");
    assert!(
        stderr.contains("stage 1") && stderr.contains("nodes 1 and 2 swapped"),
        "{stderr}"
    );
    assert_eq!(v["stop_confirmed"], true, "{v}");
    // No SYNC at all: the procedure stopped before any motion stage.
    assert!(
        records.iter().all(|r| r.frame.id != 0x080),
        "a SYNC was sent"
    );
    assert_ends_stopped("nodes-swapped", &records);

    // The correct machine: every stage passes. A run stopped by late
    // feedback (the master's missed-cycle or stale-feedback rule: the
    // emulated guest descheduled, seen once at 57 missed cycles in stage 3
    // with the CI machine's other core busy) is a timing margin of the
    // emulation, not a miswiring: it is retried once (at the same scale: a
    // run takes about 260 s, two at half the scale would not fit the VM's
    // 600 s).
    let (mut out, mut records) = bringup_against_sim("bc", &[], TIME_SCALE);
    let late = |o: &Output| {
        let e = String::from_utf8_lossy(&o.stderr);
        !o.status.success()
            && (e.contains("without complete feedback") || e.contains("no fresh feedback"))
    };
    if late(&out) {
        eprintln!(
            "bc: stopped on late feedback, retried: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
        (out, records) = bringup_against_sim("bc2", &[], TIME_SCALE);
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let v: serde_json::Value =
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}{stderr}"));
    assert!(out.status.success(), "{v}\n{stderr}");
    assert_eq!(v["passed"], true, "{v}");
    let numbers: Vec<u64> = v["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .map(|s| s["stage"].as_u64().expect("number"))
        .collect();
    assert_eq!(numbers, vec![1, 2, 4, 3, 5, 6], "{v}");
    assert_eq!(v["stop_confirmed"], true, "{v}");
    for s in v["stages"].as_array().unwrap() {
        eprintln!("stage {}: {}", s["stage"], s["detail"]);
    }
    assert!(
        records.iter().any(|r| r.frame.id == 0x080),
        "the motion stages sent no SYNC"
    );
    assert_ends_stopped("correct", &records);
}
