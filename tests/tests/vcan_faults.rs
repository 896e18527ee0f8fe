//! Fault reactions over a real SocketCAN (vcan) interface (feature
//! `vcan_tests`; runs in the test VM of `scripts/vcan-tests.sh`, see
//! docs/vcan-vm.md and docs/reliability.md).
//!
//! The drives are `host sim` in its own process; the master is the
//! library's real-time loop (`run_loop`) in this process over
//! `SocketCanBus`; an observer socket counts the SYNCs (the cycle numbers)
//! and records every frame. Faults come from outside the master's process,
//! as on a machine:
//! - `host sim` killed (SIGKILL) mid-run: the master detects the silent
//!   drives (stale feedback) within its bound and stops;
//! - an EMCY 0x5000 frame sent by `host send`: detected in the cycle it
//!   arrives (class fault), safe state within 3 cycles;
//! - a burst of 20 frames with an unknown id from `cangen`: the protocol
//!   error budget faults.
//!
//! The guest is emulated (TCG): the loop runs at [`RATE_HZ`].
#![cfg(feature = "vcan_tests")]

use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use shoulder_core::control::{ControlLaw, FkMethod};
use shoulder_core::protocol::master::MasterConfig;
use shoulder_core::protocol::message::Message;
use shoulder_core::safety::SAFE_STOP_CYCLES;
use shoulder_host::can::socketcan_bus::SocketCanBus;
use shoulder_host::can::{Received, Transport};
use shoulder_host::master_loop::{run_loop, LoopConfig, LoopReport};
use shoulder_host::shoulder_bus::{ShoulderModel, Tracking};
use shoulder_host::Params;
use shoulder_tests::vcan::{run, workspace_bin, Vcan};

/// Control rate in the emulated guest.
const RATE_HZ: f64 = 100.0;
/// Plant period of the sim in the guest (µs), as in `vcan_shoulder.rs`.
const SIM_TICK_US: &str = "500";

/// One test at a time: two real-time loops would starve each other on the
/// guest's two vCPUs.
static SERIAL: Mutex<()> = Mutex::new(());

struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Counts SYNCs and records (SYNCs so far, message) for every frame.
struct Observer {
    syncs: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Vec<(u64, Message)>>,
}

impl Observer {
    fn start(iface: &str) -> Observer {
        let mut ep = SocketCanBus::open(iface).expect("observer socket");
        let syncs = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (syncs.clone(), stop.clone());
        let handle = std::thread::spawn(move || {
            let mut log = Vec::new();
            while !st.load(Ordering::Relaxed) {
                if let Ok(Some(Received::Frame(f))) = ep.recv(Duration::from_millis(20)) {
                    if let Ok(m) = Message::decode(&f.frame) {
                        if matches!(m, Message::Sync(_)) {
                            s.fetch_add(1, Ordering::Relaxed);
                        }
                        log.push((s.load(Ordering::Relaxed), m));
                    }
                }
            }
            log
        });
        Observer {
            syncs,
            stop,
            handle,
        }
    }

    fn wait_syncs(&self, n: u64, timeout: Duration) {
        let t = Instant::now();
        while self.syncs.load(Ordering::Relaxed) < n {
            assert!(t.elapsed() < timeout, "no {n} SYNCs within {timeout:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn finish(self) -> Vec<(u64, Message)> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().expect("observer")
    }
}

fn start_sim(iface: &str) -> KillOnDrop {
    let host = workspace_bin("host");
    KillOnDrop(
        Command::new(host)
            .args(["--iface", iface, "sim", "--tick-us", SIM_TICK_US])
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start host sim"),
    )
}

/// The master loop in a thread over `iface`, tracking the sample
/// trajectory at [`RATE_HZ`].
fn start_master(iface: &str) -> JoinHandle<LoopReport> {
    let iface = iface.to_string();
    std::thread::spawn(move || {
        let params = Params::default();
        let model = ShoulderModel::from_params(&params).expect("model");
        let controller = model
            .controller(ControlLaw::ComputedTorque, FkMethod::ClosedForm, RATE_HZ)
            .expect("controller");
        let traj = model.sample_trajectory().expect("trajectory");
        let mut tracking = Tracking::new(controller, traj, 0.5, false);
        let mut bus = SocketCanBus::open(&iface).expect("master socket");
        let cfg = LoopConfig {
            rate_hz: RATE_HZ,
            bring_up_timeout: 30.0,
            ..LoopConfig::default()
        };
        run_loop(&mut bus, &mut tracking, &cfg).expect("bring-up")
    })
}

fn check_safe_state(r: &LoopReport, log: &[(u64, Message)]) {
    let f = r.fault.as_ref().expect("a fault");
    let safe = f.safe_state_cycle.expect("NMT stop sent");
    assert!(
        safe - f.detected_cycle <= SAFE_STOP_CYCLES as u64 + 1,
        "safe state {} cycles after detection",
        safe - f.detected_cycle
    );
    // What was on the bus: every setpoint within the limit; an NMT stop.
    for (_, m) in log {
        if let Message::Setpoints(sp) = m {
            assert!(sp.newtons::<f64>().iter().all(|x| x.abs() <= 1200.0));
        }
    }
    assert!(log.iter().any(|(_, m)| matches!(
        m,
        Message::Nmt(n) if n.command == shoulder_core::protocol::nmt::NmtCommand::Stop
    )));
}

#[test]
fn host_sim_killed_mid_run_is_detected_as_silent_drives() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let bus = Vcan::new("fkill");
    let obs = Observer::start(bus.name());
    let mut sim = start_sim(bus.name());
    let master = start_master(bus.name());
    obs.wait_syncs(50, Duration::from_secs(60));
    let killed_at = obs.syncs.load(Ordering::Relaxed);
    sim.0.kill().expect("kill host sim");
    let r = master.join().expect("master thread");
    let log = obs.finish();
    let f = r.fault.as_ref().expect("the silent drives are a fault");
    assert!(
        matches!(f.kind, "feedback-stale" | "missed-cycles"),
        "{f:?}"
    );
    let stale = MasterConfig::default().stale_cycles as u64;
    // Killed between SYNC `killed_at` and the next: the next cycles'
    // feedback is missing; one more cycle for the frames already queued.
    assert!(
        f.detected_cycle >= killed_at,
        "false alarm: {f:?} < {killed_at}"
    );
    assert!(
        f.detected_cycle - killed_at <= stale + 2,
        "detected at {} (killed at {killed_at})",
        f.detected_cycle
    );
    check_safe_state(&r, &log);
    // Nobody is left to confirm the stop.
    assert!(r.stop_timed_out);
    eprintln!(
        "killed at cycle {killed_at}, detected at {} ({}), safe state at {:?}",
        f.detected_cycle, f.kind, f.safe_state_cycle
    );
}

#[test]
fn emcy_and_unknown_frames_from_other_processes_stop_the_run() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let host = workspace_bin("host");
    // EMCY 0x5000 (hardware) from drive 2: a fault at once.
    {
        let bus = Vcan::new("femcy");
        let obs = Observer::start(bus.name());
        let _sim = start_sim(bus.name());
        let master = start_master(bus.name());
        obs.wait_syncs(30, Duration::from_secs(60));
        run(Command::new(&host).args(["--iface", bus.name(), "send", "082#0050010000000000"]));
        let r = master.join().expect("master thread");
        let log = obs.finish();
        let f = r.fault.as_ref().expect("EMCY is a fault");
        assert_eq!(f.kind, "emcy", "{f:?}");
        let seen = log
            .iter()
            .find(|(_, m)| matches!(m, Message::Emcy(e) if e.code == 0x5000))
            .map(|(c, _)| *c)
            .expect("the EMCY on the bus");
        assert!(
            f.detected_cycle >= seen && f.detected_cycle <= seen + 1,
            "{f:?} vs {seen}"
        );
        check_safe_state(&r, &log);
        assert!(!r.stop_timed_out, "the drives confirm the stop");
    }
    // 20 frames with the unknown id 0x123, 1 ms apart: the error budget.
    {
        let bus = Vcan::new("fgen");
        let obs = Observer::start(bus.name());
        let _sim = start_sim(bus.name());
        let master = start_master(bus.name());
        obs.wait_syncs(30, Duration::from_secs(60));
        run(Command::new("cangen").args([
            bus.name(),
            "-I",
            "123",
            "-L",
            "8",
            "-g",
            "1",
            "-n",
            "20",
        ]));
        let r = master.join().expect("master thread");
        let log = obs.finish();
        let f = r.fault.as_ref().expect("an error burst is a fault");
        assert_eq!(f.kind, "protocol-errors", "{f:?}");
        check_safe_state(&r, &log);
    }
}
