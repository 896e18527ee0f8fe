//! Interoperability over real SocketCAN (feature `vcan_tests`, inside the
//! test VM): python-canopen (PyPI `canopen` 2.4.1 on `python-can` 4.6.1, a
//! CiA 301 stack nobody here wrote) against `host sim` and `host run`, and
//! the bring-up tools (`host scan`, `host sdo read`) against `host sim`.
//!
//! `scripts/vcan-tests.sh` installs the two packages into `target/vcan-py`
//! and puts the interpreter into the VM (docs/vcan-vm.md, "Python in the
//! VM"): `SHOULDER_PYTHON` names it, `SHOULDER_PYTHONPATH` the packages.
//! The truth the results are compared with is the object dictionary
//! (`canopen/src/od.rs`) and the values the foreign node's script was
//! given; the tests share the guest's two CPUs, so they take turns.
#![cfg(feature = "vcan_tests")]

use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde_json::Value;
use shoulder_canopen::od::{self, OdDefault};
use shoulder_canopen::NodeId;
use shoulder_tests::vcan::{workspace_bin, KillOnDrop, Vcan};

/// One test at a time: two emulated CPUs.
static TURN: Mutex<()> = Mutex::new(());

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace")
        .to_path_buf()
}

/// The interpreter and its environment, as scripts/vcan-tests.sh set them.
fn python() -> Command {
    let py = std::env::var("SHOULDER_PYTHON").unwrap_or_else(|_| {
        panic!(
            "SHOULDER_PYTHON is not set: run the VM tier with scripts/vcan-tests.sh, which \
             installs python-canopen and puts Python into the VM (docs/vcan-vm.md)"
        )
    });
    let mut c = Command::new(py);
    c.env(
        "PYTHONPATH",
        std::env::var("SHOULDER_PYTHONPATH").unwrap_or_default(),
    )
    .env("PYTHONDONTWRITEBYTECODE", "1")
    .env("PYTHONUNBUFFERED", "1");
    c
}

/// The plant step of the sim in the VM (see tests/tests/vcan_shoulder.rs:
/// the emulated debug build cannot integrate 0.1 ms steps in real time).
fn params() -> String {
    let p = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("vcan_python.toml");
    std::fs::write(&p, "[plant]\ndt = 1e-3\n").expect("write params");
    p.to_str().expect("utf-8 path").to_string()
}

/// `host sim` on `iface`, once its drives listen.
fn start_sim(iface: &str, params: &str, time_scale: f64) -> KillOnDrop {
    let mut sim = KillOnDrop(
        Command::new(workspace_bin("host"))
            .args(["--params", params, "--iface", iface, "--json", "sim"])
            .args(["--duration", "600", "--time-scale", &time_scale.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start host sim"),
    );
    let mut err = BufReader::new(sim.0.stderr.take().expect("piped stderr"));
    let mut line = String::new();
    err.read_line(&mut line).expect("read sim output");
    assert!(line.contains("waiting for the master"), "sim said {line:?}");
    // Keep draining its stderr so it never blocks.
    std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = err.read_to_string(&mut rest);
    });
    sim
}

/// Stops the sim with SIGTERM (Ctrl-C) and returns its JSON report.
fn stop_sim(mut sim: KillOnDrop) -> Value {
    let pid = sim.0.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .is_ok_and(|s| s.success()));
    let t = Instant::now();
    let status = loop {
        if let Some(s) = sim.0.try_wait().expect("wait for sim") {
            break s;
        }
        assert!(t.elapsed() < Duration::from_secs(20), "sim did not stop");
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut out = String::new();
    sim.0
        .stdout
        .take()
        .expect("stdout")
        .read_to_string(&mut out)
        .expect("sim stdout");
    assert!(status.success(), "sim: {status}: {out}");
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("sim --json {out:?}: {e}"))
}

fn string_default(e: &od::OdEntry) -> &'static str {
    match e.default {
        OdDefault::Str(s) => s,
        _ => panic!("0x{:04X} is no string", e.index),
    }
}

fn default_of(e: &od::OdEntry, n: u8) -> i64 {
    e.default_for(NodeId::new(n).expect("node id"))
        .expect("integer default")
}

/// The last line of `out` as JSON.
fn last_json(out: &[u8], what: &str) -> Value {
    let text = String::from_utf8_lossy(out);
    let line = text.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{what} printed {text:?}: {e}"))
}

#[test]
fn python_with_canopen_runs_in_the_guest() {
    let _t = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let out = python()
        .args([
            "-c",
            "import sys, canopen, can, importlib.metadata as m; \
             print(sys.version.split()[0], m.version('canopen'), m.version('python-can'))",
        ])
        .output()
        .expect("start python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = String::from_utf8_lossy(&out.stdout);
    eprintln!("python, canopen, python-can in the guest: {v}");
    let parts: Vec<&str> = v.split_whitespace().collect();
    assert_eq!(parts[1..], ["2.4.1", "4.6.1"], "{v}");
}

/// (a) python-canopen as the master of `host sim`: NMT, expedited and
/// segmented SDO, the standard SYNC producing TPDOs.
#[test]
fn python_canopen_masters_host_sim() {
    let _t = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let bus = Vcan::new("pm");
    let params = params();
    let sim = start_sim(bus.name(), &params, 1.0);
    let t0 = Instant::now();
    let script = workspace().join("can/vcan_python_master.py");
    let out = python()
        .arg(&script)
        .arg(bus.name())
        .output()
        .expect("start python");
    let secs = t0.elapsed().as_secs_f64();
    let report = stop_sim(sim);
    assert!(
        out.status.success(),
        "python-canopen master failed ({}): {}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let v = last_json(&out.stdout, "vcan_python_master.py");
    eprintln!("python-canopen master ({secs:.1} s): {v}\nsim: {report}");
    for n in 1..=4u8 {
        let d = &v["drives"][n.to_string()];
        assert_eq!(
            d["nmt"],
            serde_json::json!(["OPERATIONAL", "STOPPED", "PRE-OPERATIONAL"]),
            "node {n}"
        );
        assert_eq!(d["device_type"], default_of(&od::DEVICE_TYPE, n));
        assert_eq!(
            d["identity"],
            serde_json::json!([
                default_of(&od::VENDOR_ID, n),
                default_of(&od::PRODUCT_CODE, n),
                default_of(&od::REVISION, n),
                1000 + n as i64
            ])
        );
        assert_eq!(d["device_name"], string_default(&od::DEVICE_NAME));
        assert_eq!(d["hardware_version"], string_default(&od::HARDWARE_VERSION));
        assert_eq!(d["software_version"], string_default(&od::SOFTWARE_VERSION));
    }
    assert_eq!(v["segmented_download_read_back"], 9000);
    // The standard SYNC every 20 ms for 2 s: ~100 SYNCs. Each drive must
    // answer most of them even under emulation (python's timer thread
    // and the sim share two emulated CPUs): at least half.
    let syncs = v["sync_seconds"].as_f64().unwrap() / v["sync_period_s"].as_f64().unwrap();
    for n in 1..=4 {
        let c = v["tpdo_during_sync"][n.to_string()].as_f64().unwrap();
        assert!(
            c >= 0.5 * syncs && c <= syncs + 2.0,
            "node {n}: {c} TPDOs for {syncs:.0} SYNCs"
        );
    }
    // The feedback TPDO (6 bytes) echoes the SYNC's counter in byte 0: 0
    // for the SYNC without counter (docs/can.md, "SYNC").
    for n in 1..=4 {
        for f in v["tpdo_frames"][n.to_string()].as_array().unwrap() {
            let f = f.as_str().unwrap();
            assert!(f.len() == 12 && f.starts_with("00"), "node {n}: TPDO {f}");
        }
    }
    assert_eq!(v["tpdo_before_sync"], 0);
    assert_eq!(v["tpdo_after_sync"], 0);
    assert_eq!(report["decode_errors"], 0);
}

/// (a), the PDO part: `tpdo.read()` through SDO and the TPDOs decoded by
/// the mapping it read. Needs the standard PDO objects 0x1800/0x1A00 and
/// the drives' EDS (`host eds`).
#[test]
fn python_canopen_reads_the_tpdo_mapping_and_decodes_tpdos() {
    let _t = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let bus = Vcan::new("pe");
    let eds = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("shoulder.eds");
    let out = Command::new(workspace_bin("host"))
        .arg("eds")
        .output()
        .expect("host eds");
    assert!(out.status.success(), "host eds failed");
    std::fs::write(&eds, &out.stdout).expect("write the EDS");
    let params = params();
    let sim = start_sim(bus.name(), &params, 1.0);
    let out = python()
        .arg(workspace().join("can/vcan_python_master.py"))
        .arg(bus.name())
        .arg("--eds")
        .arg(&eds)
        .output()
        .expect("start python");
    stop_sim(sim);
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let v = last_json(&out.stdout, "vcan_python_master.py --eds");
    eprintln!("{v}");
    for n in 1..=4u8 {
        let maps = v["tpdo_mapping"][n.to_string()]
            .as_array()
            .expect("mapping");
        assert!(!maps.is_empty(), "node {n}: no enabled TPDO");
        // Synchronous (transmission type 1..240) on the drive's TPDO1 id.
        assert_eq!(maps[0]["cob_id"], 0x180 + n as u64);
        let tt = maps[0]["trans_type"].as_u64().unwrap();
        assert!((1..=240).contains(&tt), "node {n}: transmission type {tt}");
        let decoded = v["tpdo_decoded"][n.to_string()]
            .as_object()
            .expect("decoded");
        assert!(!decoded.is_empty(), "node {n}");
    }
}

/// (b) A foreign node (python-canopen LocalNode 10) and a service tool
/// reading it by SDO while `host run` drives `host sim`: the run must
/// complete (exit 0) and every read must succeed.
///
/// Measured before the master tolerated foreign SDO traffic: all 252 reads
/// of the tool succeeded with the node's values, but `host run` stopped
/// after 5 cycles with "protocol error rate too high (6 errors: malformed,
/// foreign, duplicate, out of order)" and exit 1.
#[test]
fn foreign_node_and_service_tool_during_host_run() {
    let _t = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let bus = Vcan::new("pf");
    let params = params();
    let scale = 0.25;
    let sim = start_sim(bus.name(), &params, scale);
    // The run takes 8.5 s simulated = 34 s wall at 0.25; the tool reads
    // for 30 s of it.
    let mut foreign = KillOnDrop(
        python()
            .arg(workspace().join("can/vcan_python_foreign.py"))
            .args([bus.name(), "10", "30"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the foreign node"),
    );
    let mut fout = BufReader::new(foreign.0.stdout.take().expect("stdout"));
    let mut line = String::new();
    fout.read_line(&mut line).expect("foreign node output");
    assert_eq!(line.trim(), "ready", "the foreign node said {line:?}");
    // The stale-feedback rule at 20 cycles (80 ms simulated): under TCG with
    // python on the other vCPU the default 5 cycles tripped twice in one
    // tier run ("no fresh feedback from drive 2 for 5 cycles"); what this
    // test checks is the tolerance of foreign traffic, not the VM's latency.
    let bus_file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("vcan_python_bus.toml");
    let text = shoulder_params::bus::default_bus_toml_with_stale_cycles(20);
    std::fs::write(&bus_file, text).expect("write bus file");
    let run = Command::new(workspace_bin("host"))
        .args(["--params", &params, "--iface", bus.name(), "--json", "run"])
        .args(["--rate", "250", "--time-scale", &scale.to_string()])
        .arg("--bus")
        .arg(&bus_file)
        .output()
        .expect("start host run");
    // No second SDO client here: the python tool already uses the node's
    // default SDO channel (0x60A/0x58A), and CiA 301 gives a server SDO
    // one client at a time: a `host sdo read 10 1008` during the tool's
    // reads collided with them (tried: the python tool's segmented upload
    // failed). Our tool over vcan is test (c), `host_scan_and_sdo_read_against_host_sim`.
    let status = foreign.0.wait().expect("wait for the foreign node");
    let mut rest = String::new();
    fout.read_to_string(&mut rest).expect("foreign node output");
    let mut ferr = String::new();
    let _ = foreign
        .0
        .stderr
        .take()
        .expect("stderr")
        .read_to_string(&mut ferr);
    stop_sim(sim);
    assert!(status.success(), "foreign node: {status}: {rest}{ferr}");
    let f = last_json(rest.as_bytes(), "vcan_python_foreign.py");
    eprintln!(
        "foreign node and tool: {f}\nhost run: {}",
        String::from_utf8_lossy(&run.stdout)
    );
    assert!(
        run.status.success(),
        "host run with a foreign node and a service tool on the bus failed ({}): {}{}",
        run.status,
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    // No abort at all; a read without an answer within 1 s (the guest
    // descheduled) at most once in 50 reads.
    assert_eq!(f["failed"].as_array().map(Vec::len), Some(0), "{f}");
    let reads = f["reads"].as_u64().unwrap_or(0);
    let timeouts = f["timeouts"].as_array().map_or(usize::MAX, Vec::len) as u64;
    assert!(reads >= 60, "{f}");
    assert!(timeouts * 50 <= reads, "{f}");
    // Every value read is the one the node was given.
    let e = &f["expected"];
    let want = [
        (0x1000, 0, hex_le(e["device_type"].as_u64().unwrap() as u32)),
        (
            0x1008,
            0,
            e["name"]
                .as_str()
                .unwrap()
                .bytes()
                .map(|b| format!("{b:02x}"))
                .collect(),
        ),
        (0x1018, 4, hex_le(e["serial"].as_u64().unwrap() as u32)),
    ];
    let got: Vec<(u64, u64, String)> = f["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            (
                v[0].as_u64().unwrap(),
                v[1].as_u64().unwrap(),
                v[2].as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(
        got,
        want.iter()
            .map(|(i, s, h)| (*i as u64, *s as u64, h.clone()))
            .collect::<Vec<_>>()
    );
    // The master's NMT reached the foreign node too (reset communication,
    // start, stop: all nodes).
    assert!(!f["nmt_commands"].as_array().unwrap().is_empty(), "{f}");
}

fn hex_le(v: u32) -> String {
    v.to_le_bytes().iter().map(|b| format!("{b:02x}")).collect()
}

/// (c) `host scan` and `host sdo read` over real SocketCAN against
/// `host sim`, and the SDO round trips measured there.
#[test]
fn host_scan_and_sdo_read_against_host_sim() {
    let _t = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let bus = Vcan::new("pc");
    let params = params();
    let sim = start_sim(bus.name(), &params, 1.0);
    let host = workspace_bin("host");
    let t0 = Instant::now();
    let scan = Command::new(&host)
        .args(["--iface", bus.name(), "--json", "scan"])
        .output()
        .expect("host scan");
    let scan_s = t0.elapsed().as_secs_f64();
    let read = |args: &[&str]| {
        let out = Command::new(&host)
            .args(["--iface", bus.name(), "--json", "sdo", "read"])
            .args(args)
            .output()
            .expect("host sdo read");
        assert!(
            out.status.success(),
            "host sdo read {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        last_json(&out.stdout, "host sdo read")
    };
    let expedited = read(&["3", "1018:04", "--repeat", "100"]);
    let segmented = read(&["3", "1008", "--repeat", "100"]);
    let abort = Command::new(&host)
        .args(["--iface", bus.name(), "sdo", "read", "3", "1018:09"])
        .output()
        .expect("host sdo read");
    let absent = Command::new(&host)
        .args(["--iface", bus.name(), "sdo", "read", "9", "1000"])
        .args(["--timeout-ms", "200"])
        .output()
        .expect("host sdo read");
    let report = stop_sim(sim);
    assert!(
        scan.status.success(),
        "host scan: {}",
        String::from_utf8_lossy(&scan.stderr)
    );
    let v = last_json(&scan.stdout, "host scan");
    eprintln!(
        "host scan ({scan_s:.2} s): {v}\nexpedited 0x1018:04 x100: {}\nsegmented 0x1008 x100: {}\nsim: {report}",
        expedited["round_trips_ms"], segmented["round_trips_ms"]
    );
    let nodes = v["nodes"].as_array().expect("nodes");
    let ids: Vec<u64> = nodes.iter().map(|n| n["node"].as_u64().unwrap()).collect();
    assert_eq!(ids, [1, 2, 3, 4]);
    for n in nodes {
        let id = n["node"].as_u64().unwrap() as u8;
        assert_eq!(n["device_type"], default_of(&od::DEVICE_TYPE, id));
        assert_eq!(n["vendor"], default_of(&od::VENDOR_ID, id));
        assert_eq!(n["product"], default_of(&od::PRODUCT_CODE, id));
        assert_eq!(n["revision"], default_of(&od::REVISION, id));
        assert_eq!(n["serial"], 1000 + id as i64);
        assert_eq!(n["device_name"], string_default(&od::DEVICE_NAME));
        assert_eq!(n["software_version"], string_default(&od::SOFTWARE_VERSION));
        assert_eq!(n["state"], "pre-operational");
    }
    assert_eq!(expedited["value"], 1003);
    assert_eq!(segmented["value"], string_default(&od::DEVICE_NAME));
    assert_eq!(expedited["round_trips_ms"]["n"], 100);
    // CiA 301 table 22: 0x06090011 sub-index does not exist; 0x05040000
    // SDO protocol timed out. Exit code 1 each.
    let line = String::from_utf8_lossy(&abort.stderr);
    assert_eq!(abort.status.code(), Some(1));
    assert!(
        line.contains("node 3, object 0x1018:09: SDO abort 0x06090011 (sub-index does not exist)"),
        "{line}"
    );
    let line = String::from_utf8_lossy(&absent.stderr);
    assert_eq!(absent.status.code(), Some(1));
    assert!(
        line.contains("node 9") && line.contains("0x05040000"),
        "{line}"
    );
}
