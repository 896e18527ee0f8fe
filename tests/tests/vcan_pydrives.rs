//! Issue 13 (b) over real SocketCAN (feature `vcan_tests`, inside the test
//! VM): four python-canopen LocalNodes built from our EDS
//! (`can/python_drives.py`: NMT slave, heartbeat producer, SDO server, PDOs
//! through their own 0x1400/0x1600/0x1800/0x1A00, around a shoulder model
//! of their own in pure Python) are the drives that `host run` brings up
//! and runs through the sample trajectory.
//!
//! `scripts/vcan-tests.sh` installs python-canopen 2.4.1 / python-can 4.6.1
//! and puts Python into the VM (docs/vcan-vm.md, "Python in the VM").
//! Both processes run at the same `--time-scale` ([`TIME_SCALE`]; real
//! time is out of reach under TCG: docs/vcan-vm.md, "python-canopen as the
//! drives", has the measurements), at [`RATE_HZ`].
//!
//! The truth the run is checked against is not the run's own report:
//! - candump (on `any`, so the log is causal) shows the CiA 301 bring-up
//!   (reset communication, four boot-ups, SDO answers from each drive, NMT
//!   start, Operational heartbeats, then SYNC), heartbeats of one byte with
//!   a CiA 301 state and, once the master has written 0x1017, one every
//!   [`HEARTBEAT_MS`] of simulated time (the bus file's, not the EDS's 100 ms);
//!   each drive's TPDO on `0x180+n` after the SYNC
//!   whose counter it echoes and before the next SYNC (the cycle), and
//!   nothing but heartbeats from the drives after NMT stop;
//! - the re-mapping of drive [`REMAPPED`]'s TPDO by the master (bus file
//!   `[drive.tpdo]`): its frames have the new layout, the others' the
//!   power-on one;
//! - the objects the master wrote, as the LocalNodes hold them (0x1017,
//!   0x1016:01, 0x1006, 0x2000: the bus file's values);
//! - the platform's true angles, computed by the Python model at every SYNC
//!   (`--trace`), against the desired angles of `host run --csv`, row by
//!   row: the tracking error of the real plant, not of the master's FK
//!   estimate.
#![cfg(feature = "vcan_tests")]

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use shoulder_tests::candump::LogRecord;
use shoulder_tests::vcan::{workspace_bin, Candump, KillOnDrop, Vcan};

/// The control rate: the lowest rate above the bound the gains allow
/// (240.5 Hz since issue 17's gains, 194.3 Hz before; `host run` refuses less; docs/control.md, "Sampling-rate
/// bound"), for the most wall time per cycle. `SHOULDER_PYDRIVES_RATE`
/// overrides it (for measuring).
const RATE_HZ: f64 = 250.0;
/// Simulated time per wall time, given to `host run` and the Python drives:
/// a 4 ms cycle takes 160 ms of wall time, the run 272 s, and the master's
/// 5 cycles of patience for fresh feedback are 0.8 s of wall time (at
/// 200 Hz before issue 17's gains raised the rate bound: 200 ms, 340 s, 1 s). 0.05
/// passed once and failed once (a stall of more than 0.5 s) under TCG on
/// the loaded build machine, faster scales failed (docs/vcan-vm.md,
/// "python-canopen as the drives"). `SHOULDER_PYDRIVES_TIME_SCALE`
/// overrides it.
const TIME_SCALE: f64 = 0.025;
/// `SCHED_FIFO` priorities in the guest (root there): the drives' receiving
/// thread and `host run`'s loop. `SHOULDER_PYDRIVES_ARGS` and
/// `SHOULDER_PYDRIVES_RUN_ARGS` replace these arguments.
const DRIVES_ARGS: &str = "--rt-priority 20";
const RUN_ARGS: &str = "--rt-priority 30";
/// The drives' heartbeat period the master writes (`--bus`, `[master]
/// drive_heartbeat_ms`): not the EDS's default 100 ms, so the heartbeat
/// check sees whether the LocalNodes took the master's 0x1017.
const HEARTBEAT_MS: u64 = 80;
/// The drive whose feedback TPDO the master re-maps at bring-up (`--bus`,
/// `[drive.tpdo]`): force (16 bits), position (32), counter echo (8), a
/// 7-byte frame with the echo in its last byte, which the LocalNode must
/// then send (python-canopen re-reads its 0x1800/0x1A00).
const REMAPPED: u32 = 3;
const REMAP: &str = "[drive.tpdo]\nmap = [ { index = 0x2006, bits = 16 }, \
                     { index = 0x2004, bits = 32 }, { index = 0x2003, bits = 8 } ]\n";
/// Sample trajectory (8 s) plus the default settle (0.5 s).
const RUN_S: f64 = 8.5;
/// Tracking bounds for the master's FK estimate (the summary) and for the
/// Python model's true angles against the desired ones: those of the
/// `host sim` test in the VM (tests/tests/vcan_shoulder.rs: 0.09 / 0.02
/// rad). The Python plant lacks the legs' masses the controller's model
/// has, a model error of about a quarter of the tilt inertia.
const MAX_ERROR_RAD: f64 = 0.09;
const RMS_ERROR_RAD: f64 = 0.02;
/// At most this fraction of cycles may miss their feedback deadline.
const MISSED_FRACTION: f64 = 1.0 / 3.0;
/// At least this fraction of each drive's TPDOs must be logged within their
/// cycle (after their SYNC, before the next).
const IN_CYCLE_FRACTION: f64 = 0.9;

fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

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

fn quantile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((p * v.len() as f64) as usize).min(v.len() - 1)]
}

/// The rows of a CSV file with a header, as numbers.
fn csv_rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .map(|l| {
            l.split(',')
                .map(|x| {
                    x.parse()
                        .unwrap_or_else(|_| panic!("{}: {l}", path.display()))
                })
                .collect()
        })
        .collect()
}

#[test]
fn python_canopen_drives_run_by_host_run() {
    let rate = env_f64("SHOULDER_PYDRIVES_RATE", RATE_HZ);
    let scale = env_f64("SHOULDER_PYDRIVES_TIME_SCALE", TIME_SCALE);
    let bus = Vcan::new("pd");
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let trace = tmp.join("pydrives_trace.csv");
    let run_csv = tmp.join("pydrives_run.csv");
    let _ = std::fs::remove_file(&trace);
    let dump = Candump::start("any", &[]);

    let mut drives = KillOnDrop(
        python()
            .arg(workspace().join("can/python_drives.py"))
            .arg(bus.name())
            .args(["--time-scale", &scale.to_string()])
            .args(
                std::env::var("SHOULDER_PYDRIVES_ARGS")
                    .unwrap_or_else(|_| DRIVES_ARGS.into())
                    .split_whitespace(),
            )
            .arg("--trace")
            .arg(&trace)
            .current_dir(tmp)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the python drives"),
    );
    let mut dout = BufReader::new(drives.0.stdout.take().expect("stdout"));
    let mut derr = drives.0.stderr.take().expect("stderr");
    let err_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = derr.read_to_string(&mut s);
        s
    });
    let mut line = String::new();
    dout.read_line(&mut line).expect("python drives output");
    assert_eq!(line.trim(), "ready", "the python drives said {line:?}");

    let bus_toml = tmp.join("vcan_pydrives_bus.toml");
    let default_bus = std::fs::read_to_string(workspace().join("can/bus.toml")).expect("bus.toml");
    let line = "drive_heartbeat_ms = 100";
    assert!(default_bus.contains(line), "can/bus.toml has no `{line}`");
    let drive = format!(
        "node = {REMAPPED}\nprofile = \"shoulder\"\nvendor_id = 0x0053484C\nproduct_code = 0x00000408\n"
    );
    assert!(
        default_bus.contains(&drive),
        "can/bus.toml: drive {REMAPPED}"
    );
    let file = default_bus
        .replace(line, &format!("drive_heartbeat_ms = {HEARTBEAT_MS}"))
        .replace(&drive, &format!("{drive}{REMAP}"));
    std::fs::write(&bus_toml, file).expect("write the bus file");
    let t_run = Instant::now();
    let run = Command::new(workspace_bin("host"))
        .args(["--iface", bus.name(), "--json", "run"])
        .arg("--bus")
        .arg(&bus_toml)
        .args([
            "--rate",
            &rate.to_string(),
            "--time-scale",
            &scale.to_string(),
        ])
        .arg("--csv")
        .arg(&run_csv)
        .args(
            std::env::var("SHOULDER_PYDRIVES_RUN_ARGS")
                .unwrap_or_else(|_| RUN_ARGS.into())
                .split_whitespace(),
        )
        .output()
        .expect("start host run");
    let run_s = t_run.elapsed().as_secs_f64();
    // Stopped by SIGTERM, as Ctrl-C would: it prints its report.
    let pid = drives.0.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .is_ok_and(|s| s.success()));
    let t_kill = Instant::now();
    let status = loop {
        if let Some(s) = drives.0.try_wait().expect("wait for the drives") {
            break s;
        }
        assert!(
            t_kill.elapsed() < Duration::from_secs(30),
            "the python drives did not stop on SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut rest = String::new();
    dout.read_to_string(&mut rest)
        .expect("python drives output");
    let perr = err_thread.join().unwrap_or_default();
    let lines = dump.stop();
    std::fs::write(tmp.join("vcan_pydrives.log"), lines.join("\n") + "\n").expect("capture");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        status.success(),
        "python drives: {status}: {rest}{perr}\nhost run: {stdout}"
    );
    let p: Value = serde_json::from_str(rest.lines().last().unwrap_or_default())
        .unwrap_or_else(|e| panic!("python drives printed {rest:?} ({e}); stderr {perr}"));
    eprintln!("python drives report: {p}\nhost run ({run_s:.1} s wall): {stdout}");
    if !perr.is_empty() {
        eprintln!("python drives stderr: {perr}");
    }
    assert!(
        run.status.success(),
        "host run against the python drives failed ({}): {stdout}{}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    let r: Value =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).expect("host run --json");
    // What the checks below read, for `replay_the_last_run` (target/tmp is
    // on the host after the VM).
    let saved = serde_json::json!({"iface": bus.name(), "rate": rate, "scale": scale, "run": r, "drives": p});
    std::fs::write(tmp.join("vcan_pydrives.json"), saved.to_string()).expect("save the reports");
    check_all(&r, &p, &lines, bus.name(), rate, scale, &trace, &run_csv);
}

/// The checks of [`python_canopen_drives_run_by_host_run`] again, on the
/// files its last run left in `target/tmp` (outside the VM too:
/// `cargo test -p shoulder-tests --features vcan_tests --test vcan_pydrives
/// -- --ignored replay`), for working on the checks without a 3-minute run.
#[test]
#[ignore]
fn replay_the_last_run() {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let saved: Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.join("vcan_pydrives.json")).expect("a saved run"),
    )
    .expect("saved JSON");
    let lines: Vec<String> = std::fs::read_to_string(tmp.join("vcan_pydrives.log"))
        .expect("the saved capture")
        .lines()
        .map(str::to_string)
        .collect();
    check_all(
        &saved["run"],
        &saved["drives"],
        &lines,
        saved["iface"].as_str().expect("iface"),
        saved["rate"].as_f64().expect("rate"),
        saved["scale"].as_f64().expect("scale"),
        &tmp.join("pydrives_trace.csv"),
        &tmp.join("pydrives_run.csv"),
    );
}

#[allow(clippy::too_many_arguments)]
fn check_all(
    r: &Value,
    p: &Value,
    lines: &[String],
    iface: &str,
    rate: f64,
    scale: f64,
    trace: &Path,
    run_csv: &Path,
) {
    // The master's summary: the whole trajectory (a cycle skipped after a
    // stall of the master counts as one), safe stop confirmed.
    let cycles = r["cycles"].as_u64().expect("cycles") as f64;
    let skipped = r["skipped_cycles"].as_u64().unwrap_or(0) as f64;
    let expect_cycles = (RUN_S * rate).round();
    assert!(
        (cycles + skipped - expect_cycles).abs() <= 2.0,
        "{cycles} cycles and {skipped} skipped, {expect_cycles} expected"
    );
    assert!(r["stopped_early"].is_null(), "{r}");
    assert_eq!(r["stop_confirmed"], true, "{r}");
    let missed = r["missed_cycles"].as_f64().unwrap_or(f64::NAN);
    assert!(
        missed <= MISSED_FRACTION * cycles,
        "missed {missed} of {cycles}"
    );
    let max_err = r["max_error_rad"].as_f64().unwrap_or(f64::NAN);
    let rms_err = r["rms_error_rad"].as_f64().unwrap_or(f64::NAN);
    assert!(max_err < MAX_ERROR_RAD && rms_err < RMS_ERROR_RAD, "{r}");

    // What the LocalNodes hold, as the master wrote it (can/bus.toml).
    let period_us = (1e6 / rate).round() as u64;
    for n in 1..=4 {
        let d = &p["drives"][n.to_string()];
        assert_eq!(d["heartbeat_ms"], HEARTBEAT_MS, "node {n}: {d}");
        assert_eq!(d["consumer"], 0x007F_0096, "node {n}");
        assert_eq!(d["cycle_period_us"], period_us, "node {n}");
        assert_eq!(d["force_limit_raw"], 12000, "node {n}");
        assert_eq!(d["state"], "STOPPED", "node {n}");
        assert_eq!(d["master_lost"], 0, "node {n}: {d}");
        // The TPDO the LocalNode builds: the master's mapping on node
        // REMAPPED (56 bits), the power-on one (48) elsewhere.
        let bits = d["tpdo_lengths"].as_array().and_then(|v| v.last()).cloned();
        let want = if n == REMAPPED { 56 } else { 48 };
        assert_eq!(bits, Some(want.into()), "node {n}: {d}");
        let remaps = d["remaps"].as_u64().unwrap_or(0);
        assert_eq!(
            remaps > 0,
            n == REMAPPED,
            "node {n}: {remaps} writes to 0x1800/0x1A00"
        );
    }

    check_capture(lines, iface, scale);
    check_true_tracking(trace, run_csv, rate);
}

/// The CiA 301 checks of the capture; prints the SYNC-to-TPDO latency seen.
fn check_capture(lines: &[String], iface: &str, scale: f64) {
    let log: Vec<LogRecord> = Candump::parse(lines)
        .into_iter()
        .filter(|r| r.iface == iface)
        .collect();
    let id = |r: &LogRecord| r.frame.id;
    let data = |r: &LogRecord| r.frame.data.clone();
    let find = |from: usize, what: &str, pred: &dyn Fn(&LogRecord) -> bool| -> usize {
        log.iter()
            .skip(from)
            .position(pred)
            .map(|i| i + from)
            .unwrap_or_else(|| panic!("no {what} in the capture after frame {from}"))
    };
    // Bring-up order.
    let reset = find(0, "NMT reset communication", &|r| {
        id(r) == 0 && data(r) == [0x82, 0]
    });
    let mut after_boot = reset;
    for n in 1..=4u32 {
        let b = find(reset, "boot-up", &|r| id(r) == 0x700 + n && data(r) == [0]);
        let s = find(b, "SDO answer", &|r| id(r) == 0x580 + n);
        after_boot = after_boot.max(s);
    }
    let start = find(after_boot, "NMT start", &|r| {
        id(r) == 0 && data(r) == [1, 0]
    });
    let mut operational = start;
    for n in 1..=4u32 {
        operational = operational.max(find(start, "Operational heartbeat", &|r| {
            id(r) == 0x700 + n && data(r) == [5]
        }));
    }
    let first_sync = find(start, "SYNC", &|r| id(r) == 0x80);
    assert!(
        first_sync > operational,
        "the first SYNC (frame {first_sync}) came before every drive was Operational ({operational})"
    );
    let stop = find(first_sync, "NMT stop", &|r| id(r) == 0 && data(r) == [2, 0]);

    // Heartbeats: one byte, a CiA 301 state; after the master's 0x1017
    // write (before NMT start), every HEARTBEAT_MS of simulated time (the
    // EDS's default is 100 ms): the median interval within 10 %.
    for n in 1..=4u32 {
        let hb: Vec<&LogRecord> = log.iter().filter(|r| id(r) == 0x700 + n).collect();
        for r in &hb {
            let d = data(r);
            assert!(
                d.len() == 1 && [0, 4, 5, 0x7F].contains(&d[0]),
                "node {n}: heartbeat {d:?}"
            );
        }
        let t0 = log[start].time;
        let times: Vec<f64> = hb.iter().filter(|r| r.time > t0).map(|r| r.time).collect();
        let mut gaps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        let median = quantile(&mut gaps, 0.5);
        let want = HEARTBEAT_MS as f64 * 1e-3 / scale;
        eprintln!(
            "node {n}: {} heartbeats after NMT start, median interval {:.1} ms wall ({:.1} ms simulated)",
            times.len(),
            median * 1e3,
            median * scale * 1e3
        );
        assert!(
            (median - want).abs() < 0.1 * want,
            "node {n}: heartbeat every {median} s, {want} s expected"
        );
    }

    // TPDOs within the cycle: after the SYNC they echo, before the next.
    let mut lat_ms = Vec::new();
    for n in 1..=4u32 {
        let mut sync: Option<(u8, f64)> = None;
        let (mut total, mut in_cycle, mut stale) = (0u32, 0u32, 0u32);
        let mut answered = true;
        for r in &log[first_sync..stop] {
            if id(r) == 0x80 {
                sync = r.frame.data.first().map(|&c| (c, r.time));
                answered = false;
            } else if id(r) == 0x180 + n {
                let d = data(r);
                // The power-on frame echoes the counter in byte 0; the
                // re-mapped one in byte 6 (after force and position).
                let (len, echo) = if n == REMAPPED { (7, 6) } else { (6, 0) };
                assert_eq!(d.len(), len, "node {n}: TPDO {d:?}");
                total += 1;
                let (c, t) = sync.expect("a TPDO before any SYNC");
                if d[echo] == c && !answered {
                    in_cycle += 1;
                    answered = true;
                    lat_ms.push((r.time - t) * 1e3);
                } else {
                    stale += 1;
                }
            }
        }
        eprintln!("node {n}: {total} TPDOs, {in_cycle} within their cycle, {stale} after it");
        assert!(total > 0 && in_cycle as f64 >= IN_CYCLE_FRACTION * total as f64);
    }
    let (p50, p99, max) = (
        quantile(&mut lat_ms, 0.5),
        quantile(&mut lat_ms, 0.99),
        quantile(&mut lat_ms, 1.0),
    );
    eprintln!(
        "SYNC to TPDO (candump, wall): p50 {p50:.2} ms, p99 {p99:.2} ms, max {max:.2} ms ({} TPDOs)",
        lat_ms.len()
    );
    // After NMT stop the drives send nothing but heartbeats (CiA 301:
    // Stopped), once the last TPDO of the cycle in flight is out.
    let quiet_from = log[stop..]
        .iter()
        .position(|r| (0x701..=0x704).contains(&id(r)) && data(r) == [4])
        .map(|i| i + stop)
        .expect("a Stopped heartbeat");
    for r in &log[quiet_from..] {
        let i = id(r);
        assert!(
            !(0x181..=0x184).contains(&i)
                && !(0x81..=0x84).contains(&i)
                && !(0x581..=0x584).contains(&i),
            "a drive sent {i:#x} {:?} in Stopped",
            data(r)
        );
    }
}

/// The Python model's true angles at each SYNC against `host run`'s
/// desired angles of the same cycle.
fn check_true_tracking(trace: &Path, run_csv: &Path, rate: f64) {
    let tr = csv_rows(trace); // t, counter, theta_x, theta_y, theta_z
    let run = csv_rows(run_csv); // t, tx_d, ty_d, tz_d, tx, ty, tz, f1..f4
    assert!(!run.is_empty() && !tr.is_empty());
    // The trace has every SYNC the drives saw while Operational, stamped
    // with the kernel's reception time on the drives' clock; the run a row
    // per completed cycle, at its SYNC's time since the start (a missed
    // cycle has no row). Matched by time: the clocks' offset from the
    // first cycles, then each row to the SYNC within a quarter period.
    let period = 1.0 / rate;
    let mut first: Vec<f64> = (0..20.min(run.len()).min(tr.len()))
        .map(|k| tr[k][0] - run[k][0])
        .collect();
    let offset = quantile(&mut first, 0.5);
    let (mut j, mut matched) = (0usize, Vec::new());
    for row in &run {
        let t = row[0] + offset;
        while j + 1 < tr.len() && tr[j + 1][0] <= t {
            j += 1;
        }
        let best = [j, (j + 1).min(tr.len() - 1)]
            .into_iter()
            .min_by(|&a, &b| (tr[a][0] - t).abs().total_cmp(&(tr[b][0] - t).abs()))
            .unwrap_or(j);
        if (tr[best][0] - t).abs() < 0.25 * period {
            matched.push((best, row));
        }
    }
    eprintln!(
        "true tracking: {} trace rows, {} run rows, {} matched (clock offset {offset:.4} s)",
        tr.len(),
        run.len(),
        matched.len()
    );
    assert!(
        matched.len() as f64 >= 0.9 * run.len() as f64,
        "only {} of the run's {} cycles matched a SYNC the drives saw",
        matched.len(),
        run.len()
    );
    let mut max = 0.0f64;
    let mut sum = 0.0;
    for (k, row) in &matched {
        let e = (0..3)
            .map(|a| (tr[*k][2 + a] - row[1 + a]).abs())
            .fold(0.0, f64::max);
        max = max.max(e);
        sum += e * e;
    }
    let n = matched.len();
    let rms = (sum / n as f64).sqrt();
    eprintln!("true tracking (python model vs desired): max {max:.3e} rad, RMS {rms:.3e} rad");
    assert!(max < MAX_ERROR_RAD && rms < RMS_ERROR_RAD);
}
