//! `host sim` and `host run` as two processes over a real SocketCAN (vcan)
//! interface, recorded by can-utils' `candump -L` (feature `vcan_tests`).
//!
//! Runs inside the test VM of `scripts/vcan-tests.sh` (docs/vcan-vm.md).
//! The guest is emulated (TCG, two vCPUs on a shared machine), so the
//! controller runs at [`RATE_HZ`] instead of the 1 kHz of the design: a
//! 1 kHz loop is not realistic there. The run is the sample trajectory once
//! (8 s) plus 0.5 s settle, the shortest `host run` offers.
//!
//! Both processes run at `--time-scale` [`TIME_SCALE`] (0.25: simulated
//! time is a quarter of wall time; same physics, protocol times and
//! controller dt, a 4x slower wall clock). In real time the guest's
//! processes stall for milliseconds, 70-90 % of the cycles missed and the
//! loop went unstable; 0.5 still failed (129 of the first 185 cycles
//! missed, plant diverged). Measured at 0.25 (host load 6-7, debug build),
//! 3 runs, 3 passed: 102 and 190 of 2125 cycles missed, tracking max
//! 6.9e-3 / 1.5e-2 rad, RMS 1.35e-3 / 1.54e-3 rad (figures of two runs; the
//! first was not printed), no slip, 35 s run (docs/vcan-vm.md).
//!
//! Checked against truth independent of the run's own report:
//! - the bring-up order of CiA 301 as candump saw it: NMT reset
//!   communication, the four boot-ups, an SDO answer from each drive, NMT
//!   start (all nodes), an Operational heartbeat from each of the drives
//!   1..4, then the first SYNC;
//! - every logged frame is a message of `can/shoulder.dbc` with its length
//!   and every signal in its range, decoded by the tests' own DBC decoder
//!   (`shoulder_tests::dbc`, over the `can-dbc` parse, not the core's
//!   codec); by the DBC's values the SYNC counters run 1, 2, .., 240, 1, ..
//!   without a gap (no frame lost by the kernel, vcan or candump); no
//!   feedback is logged before the SYNC it echoes, and no more are logged
//!   after the next SYNC than the master counted late (candump listens on
//!   `any`, which makes the log's order causal: docs/vcan-vm.md);
//!   the frames also decode through the core's decoder, which the bring-up
//!   checks below use;
//! - the log's SYNC count is the cycle count the rate and the trajectory's
//!   length give, and the setpoint frames are the cycles not missed;
//! - the summary's tracking error is within the bounds of the virtual-bus
//!   run (`host/tests/can_shoulder.rs`), relaxed for TCG (see
//!   [`MAX_ERROR_RAD`]);
//! - the sim, stopped with SIGTERM as Ctrl-C would, reports that its plant
//!   kept real time (at most [`MAX_SLIP_S`] dropped) and no decode error.
#![cfg(feature = "vcan_tests")]

use std::io::{BufRead, BufReader, Read};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use shoulder_canopen::message::Message;
use shoulder_canopen::nmt::{NmtCommand, NmtState};
use shoulder_tests::candump::LogRecord;
use shoulder_tests::dbc;
use shoulder_tests::vcan::{
    signal_and_wait, to_socketcan, workspace_bin, Candump, KillOnDrop, Vcan,
};

/// Control rate inside the emulated VM (the design's 1 kHz is not
/// realistic under TCG; the virtual-bus test uses 500 Hz in debug).
const RATE_HZ: f64 = 250.0;
/// Simulated time per wall time (`--time-scale`, given to both processes):
/// in real time the guest's processes stall for milliseconds and 70-90 % of
/// the cycles miss (docs/vcan-vm.md); at this scale a 4 ms control period
/// takes 16 ms of wall time. `SHOULDER_VCAN_TIME_SCALE` overrides it (for
/// measuring; the VM passes `SHOULDER_*` through).
const TIME_SCALE: f64 = 0.25;

fn time_scale() -> f64 {
    std::env::var("SHOULDER_VCAN_TIME_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(TIME_SCALE)
}
/// The sim's plant may drop at most this much time (s) in the run because
/// it could not keep up with the wall clock under emulation.
const MAX_SLIP_S: f64 = 0.5;
/// The plant's integration step in the VM (`[plant] dt`; default 1e-4 s).
/// Measured in the VM (debug build, sim alone, holding, 3 s, host load
/// ~8): at 1e-4 s the plant integrates 4 500 steps/s of the 10 000 real
/// time needs and slips 1.6 s; at 5e-4 s it keeps up alone, but not beside
/// `host run` and candump on the two emulated CPUs (it slipped seconds,
/// and a plant that runs slower than the controller's clock destabilises
/// the loop). 1 ms: 4 steps per 4 ms control cycle; RK4 with the 3 ms
/// force lag is stable there (h / lag = 0.33).
const PLANT_DT: &str = "1e-3";
/// Sample trajectory (8 s) plus the default settle time (0.5 s).
const RUN_S: f64 = 8.5;
/// Tracking bounds. The virtual-bus run (host/tests/can_shoulder.rs) asserts
/// max 0.06 rad and RMS 0.01 rad; under TCG the threads of two processes
/// are descheduled far more often, so the bounds here are 1.5x / 2x those.
/// Still a sure failure without working control: the trajectory spans
/// +-0.4 rad.
const MAX_ERROR_RAD: f64 = 0.09;
const RMS_ERROR_RAD: f64 = 0.02;
/// At most this fraction of cycles may miss their feedback deadline (the
/// virtual-bus test allows 1/4; relaxed to 1/3 for TCG).
const MISSED_FRACTION: f64 = 1.0 / 3.0;

fn position(log: &[(LogRecord, Message)], from: usize, pred: impl Fn(&Message) -> bool) -> usize {
    log.iter()
        .skip(from)
        .position(|(_, m)| pred(m))
        .map(|i| i + from)
        .unwrap_or_else(|| panic!("no such frame in the log after index {from}"))
}

#[test]
fn sim_and_run_as_two_processes_over_vcan() {
    let t_test = Instant::now();
    let scale = time_scale();
    let ts = scale.to_string();
    let bus = Vcan::new("sh");
    let host = workspace_bin("host");
    let params = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("vcan_shoulder.toml");
    std::fs::write(&params, format!("[plant]\ndt = {PLANT_DT}\n")).expect("write params");
    let params = params.to_str().expect("utf-8 path");
    // candump on `any` (bound to no interface): the kernel hands a frame to
    // such sockets before those of its interface, so the log's order is
    // causal (see the check of the echoes below and docs/vcan-vm.md). The
    // interface is still checked per frame; vcan0 is silent in this binary.
    let dump = Candump::start("any", &[]);

    // The simulated shoulder, as a user starts it in the first terminal;
    // --duration is only a backstop: it is stopped with SIGTERM.
    let mut sim = KillOnDrop(
        Command::new(&host)
            .args(["--params", params, "--iface", bus.name(), "--json", "sim"])
            .args(["--duration", "300", "--time-scale", &ts])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start host sim"),
    );
    // It says on stderr once its drives listen on the bus.
    let mut sim_err = BufReader::new(sim.0.stderr.take().expect("piped stderr"));
    let mut line = String::new();
    sim_err.read_line(&mut line).expect("read sim output");
    assert!(
        line.contains("waiting for the master"),
        "sim said: {line:?}"
    );

    // The controller, as in the second terminal.
    let t_run = Instant::now();
    let rate = RATE_HZ.to_string();
    // The stale-feedback rule at 10 cycles (40 ms simulated, 160 ms of wall
    // time) instead of 5, as vcan_bringup.rs has it: at host load 12 a run
    // stopped at cycle 6 on "no fresh feedback from drive 2 for 5 cycles"
    // (the guest descheduled); this test is about the two processes over
    // SocketCAN, the rule itself is tested in lockstep.
    let bus_file = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("vcan_shoulder_bus.toml");
    let text = shoulder_params::bus::default_bus_toml_with_stale_cycles(10);
    std::fs::write(&bus_file, text).expect("write bus file");
    let out = Command::new(&host)
        .args(["--params", params, "--iface", bus.name(), "--json", "run"])
        .args(["--rate", &rate, "--time-scale", &ts])
        .arg("--bus")
        .arg(&bus_file)
        .output()
        .expect("start host run");
    let run_s = t_run.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The sim has no end of its own: Ctrl-C (SIGTERM here) makes it report.
    let sim_status = signal_and_wait(&mut sim.0, "TERM", Duration::from_secs(20));
    let mut sim_out = String::new();
    sim.0
        .stdout
        .take()
        .expect("piped stdout")
        .read_to_string(&mut sim_out)
        .expect("sim stdout");
    let mut rest = String::new();
    let _ = sim_err.read_to_string(&mut rest);
    let lines = dump.stop();
    // The capture, for a look afterwards (target/tmp is on the host).
    let capture = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("vcan_shoulder.log");
    std::fs::write(&capture, lines.join("\n") + "\n").expect("write the capture");
    assert!(
        out.status.success(),
        "host run failed ({}): {stdout}{}\nfirst of {} frames logged:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr),
        lines.len(),
        lines[..lines.len().min(40)].join("\n")
    );
    assert!(
        sim_status.success(),
        "sim: {sim_status}: {sim_out}{rest}\nrun: {stdout}"
    );
    let sv: serde_json::Value = serde_json::from_str(sim_out.trim()).expect("sim --json");
    let records = Candump::parse(&lines);

    let v: serde_json::Value = serde_json::from_str(stdout.trim()).expect("run --json");
    let num = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
    let cycles = num("cycles") as u64;
    let missed = num("missed_cycles") as u64;
    // A stall of the VM (TCG on a loaded host) makes the master skip cycle
    // slots, counted, instead of replaying them (issue 14): every slot is a
    // SYNC or a skip (one run logged 2101 SYNCs of 2125 slots).
    let skipped = num("skipped_cycles") as u64;
    let max_err = num("max_error_rad");
    let rms = num("rms_error_rad");

    // Every frame known to the DBC (independent decoder) and to the core.
    let dbc_file = dbc::load();
    let mut log = Vec::with_capacity(records.len());
    let mut by_dbc = Vec::with_capacity(records.len());
    for r in records {
        assert_eq!(r.iface, bus.name());
        assert!(!r.frame.remote && !r.frame.error, "frame {:?}", r.frame);
        let d = dbc::decode(&dbc_file, r.frame.id, r.frame.extended, &r.frame.data)
            .unwrap_or_else(|e| panic!("frame at {} against the DBC: {e}", r.time));
        by_dbc.push(d);
        let m = Message::decode(&to_socketcan(&r.frame))
            .unwrap_or_else(|e| panic!("frame {:?} does not decode: {e:?}", r.frame));
        log.push((r, m));
    }
    // By the DBC's values: SYNC counters continuous, feedback echoes.
    let mut last_sync: Option<f64> = None;
    let (mut dbc_syncs, mut stale_echoes, mut early_echoes) = (0u64, 0u64, 0u64);
    for d in &by_dbc {
        if d.name == "SYNC" {
            let c = d.get("SYNC_Counter").expect("SYNC_Counter");
            if let Some(p) = last_sync {
                let want = if p >= 240.0 { 1.0 } else { p + 1.0 };
                assert_eq!(c, want, "SYNC counter {c} after {p} (DBC)");
            }
            last_sync = Some(c);
            dbc_syncs += 1;
        } else if let Some(n) = d.name.strip_prefix("Feedback_") {
            let c = d.get(&format!("Counter{n}")).expect("feedback counter");
            if Some(c) != last_sync {
                stale_echoes += 1;
                // The echo of a SYNC the log has not shown yet.
                let ahead = last_sync.map(|p| if p >= 240.0 { 1.0 } else { p + 1.0 });
                if Some(c) == ahead {
                    early_echoes += 1;
                }
            }
        }
    }

    // The bring-up, in order.
    let reset = position(
        &log,
        0,
        |m| matches!(m, Message::Nmt(n) if n.command == NmtCommand::ResetCommunication && n.target.is_none()),
    );
    let start = position(
        &log,
        reset,
        |m| matches!(m, Message::Nmt(n) if n.command == NmtCommand::Start && n.target.is_none()),
    );
    let first_sync = position(&log, 0, |m| matches!(m, Message::Sync(_)));
    for node in 1..=4u8 {
        let is = |m: &Message, s: NmtState| matches!(m, Message::Heartbeat(h) if h.node.get() == node && h.state == s);
        let boot = position(&log, reset, |m| is(m, NmtState::BootUp));
        let sdo = position(
            &log,
            boot,
            |m| matches!(m, Message::SdoResponse(n, _) if n.get() == node),
        );
        let op = position(&log, start, |m| is(m, NmtState::Operational));
        assert!(
            boot < sdo && sdo < start && start < op && op < first_sync,
            "drive {node}: reset {reset} boot-up {boot} SDO {sdo} start {start} \
             operational {op} first SYNC {first_sync}"
        );
    }

    // SYNC counters continuous; SYNC timing and counts.
    let syncs: Vec<(f64, u8)> = log
        .iter()
        .filter_map(|(r, m)| match m {
            Message::Sync(s) => Some((r.time, s.counter)),
            _ => None,
        })
        .collect();
    for w in syncs.windows(2) {
        let want = if w[0].1 == 240 { 1 } else { w[0].1 + 1 };
        assert_eq!(w[1].1, want, "SYNC counter gap: {} then {}", w[0].1, w[1].1);
    }
    let expect_cycles = (RUN_S * RATE_HZ).ceil() as u64;
    assert_eq!(
        syncs.len() as u64 + skipped,
        expect_cycles,
        "SYNCs in the log ({skipped} slots skipped)"
    );
    assert_eq!(dbc_syncs + skipped, expect_cycles, "SYNCs by the DBC");
    assert!(
        skipped * 10 <= expect_cycles,
        "{skipped} of {expect_cycles} cycle slots skipped"
    );
    // The log's order is causal: candump's socket gets every frame before
    // the sim's and the master's (it listens on `any`), so no feedback can
    // be logged before the SYNC it answers, and a feedback logged after the
    // next SYNC reached the master after that SYNC too: late by the
    // master's own count. (With candump on the interface itself, its
    // socket came last; on two vCPUs the sim then answered a SYNC before
    // candump had it: 52-88 such frames per run, 24-49 of them for cycles
    // the master completed in time. docs/vcan-vm.md.)
    let late = num("late_feedback") as u64;
    eprintln!(
        "{stale_echoes} feedback frames logged after the next SYNC ({early_echoes} before \
         their own); master: {missed} missed cycles, {late} late feedback"
    );
    assert_eq!(
        early_echoes, 0,
        "feedback logged before the SYNC it answers"
    );
    assert!(
        stale_echoes <= late,
        "{stale_echoes} feedback frames logged after the next SYNC, {late} late for the master"
    );
    assert_eq!(cycles + skipped, expect_cycles, "cycles in the summary");
    let span = syncs.last().expect("syncs").0 - syncs[0].0;
    // candump's times are wall time: the schedule is stretched by 1 / S.
    let want_span = (expect_cycles - 1) as f64 / RATE_HZ / scale;
    // SYNCs are due on an absolute schedule: late ones catch up, so the
    // span is the schedule's within the lateness of the last one.
    assert!(
        span > want_span * 0.98 && span < want_span + 2.0,
        "SYNC span {span:.3} s vs {want_span:.3} s"
    );
    // The drives' SYNC watchdog (0x1006): a setpoint is dropped after
    // max(4 periods, 10 ms) of simulated time without a SYNC (16 ms at
    // 250 Hz, 64 ms of wall time at S = 0.25). Reported: how close the
    // log's largest SYNC gap came, and the sim's count of drops.
    let max_gap_ms = syncs
        .windows(2)
        .map(|w| (w[1].0 - w[0].0) * scale * 1e3)
        .fold(0.0, f64::max);
    eprintln!(
        "largest SYNC gap {max_gap_ms:.1} ms simulated ({:.1} ms wall); sim: {} SYNC losses",
        max_gap_ms / scale,
        sv["sync_losses"]
    );
    let count = |pred: &dyn Fn(&Message) -> bool| log.iter().filter(|(_, m)| pred(m)).count();
    let setpoints = count(&|m| matches!(m, Message::Setpoints(_)));
    assert_eq!(setpoints as u64, cycles - missed, "setpoint frames");
    let feedback: Vec<usize> = (1..=4u8)
        .map(|n| count(&|m| matches!(m, Message::Feedback(f) if f.node.get() == n)))
        .collect();
    for (i, &f) in feedback.iter().enumerate() {
        // One per SYNC while Operational (the drives answer every SYNC).
        assert_eq!(f as u64, cycles, "feedback frames of drive {}", i + 1);
    }
    let emcy = count(&|m| matches!(m, Message::Emcy(_)));

    eprintln!(
        "vcan shoulder at {RATE_HZ} Hz, time scale {scale}: run {run_s:.1} s (test {:.1} s); {} frames logged: \
         {} SYNC, {setpoints} setpoints, feedback {feedback:?}, {emcy} EMCY; cycles {cycles} \
         missed {missed} late SYNCs {}; tracking max {max_err:.3e} rad RMS {rms:.3e} rad; \
         latency {}; bring-up {} s; max force {} N; {stale_echoes} stale echoes; sim {sv}",
        t_test.elapsed().as_secs_f64(),
        log.len(),
        syncs.len(),
        v["late_syncs"],
        v["latency_us"],
        v["bring_up_s"],
        v["max_force_n"],
    );

    assert_eq!(v["stopped_early"], serde_json::Value::Null, "{v}");
    assert_eq!(v["stop_confirmed"], serde_json::Value::Bool(true), "{v}");
    assert_eq!(num("malformed"), 0.0);
    assert_eq!(emcy, 0, "EMCY frames during the run");
    let snum = |k: &str| sv[k].as_f64().unwrap_or_else(|| panic!("{k} in {sv}"));
    assert_eq!(snum("decode_errors"), 0.0, "sim decode errors: {sv}");
    assert!(snum("slipped_s") <= MAX_SLIP_S, "sim plant slipped: {sv}");
    assert!(
        (missed as f64) <= MISSED_FRACTION * cycles as f64,
        "missed {missed} of {cycles}"
    );
    assert!(max_err < MAX_ERROR_RAD, "max error {max_err} rad");
    assert!(rms < RMS_ERROR_RAD, "RMS error {rms} rad");
    assert!(num("max_force_n") <= 1200.0);
    // The safe stop is on the bus: NMT stop, then Stopped heartbeats.
    let stop = position(
        &log,
        first_sync,
        |m| matches!(m, Message::Nmt(n) if n.command == NmtCommand::Stop && n.target.is_none()),
    );
    for node in 1..=4u8 {
        position(
            &log,
            stop,
            |m| matches!(m, Message::Heartbeat(h) if h.node.get() == node && h.state == NmtState::Stopped),
        );
    }
}
