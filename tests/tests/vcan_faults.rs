//! Fault reactions over a real SocketCAN (vcan) interface (feature
//! `vcan_tests`; runs in the test VM of `scripts/vcan-tests.sh`, see
//! docs/vcan-vm.md and docs/reliability.md).
//!
//! The master is the library's real-time loop (`run_loop`) over
//! `SocketCanBus`; the drives are the core's four `DriveNode`s on their own
//! socket with fixed sensor readings (stand-in drives: `host sim` does not
//! keep up under TCG yet, its SDO answers come too late for the bring-up;
//! the fault rules under test do not need the plant); an observer socket
//! counts the SYNCs (the cycle numbers) and records every frame. Faults:
//! - the drives go silent mid-run (their thread stops, as a killed process
//!   would): the master detects the stale feedback within its bound and
//!   stops;
//! - an EMCY 0x5000 frame sent by `host send`: detected in the cycle it
//!   arrives (class fault), safe state within 3 cycles;
//! - a burst of 20 frames with an unknown id from `cangen`: the protocol
//!   error budget faults.
//!
//! The guest is emulated (TCG): the loop runs at [`RATE_HZ`], with the
//! bring-up and heartbeat timeouts widened (the rules under test count
//! cycles).
#![cfg(feature = "vcan_tests")]

use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use shoulder_bus::master_loop::{run_loop, CycleController, LoopConfig, LoopReport};
use shoulder_bus::socketcan_bus::SocketCanBus;
use shoulder_bus::{Received, Transport};
use shoulder_canopen::drive::{DriveConfig, DriveNode, DriveSample};
use shoulder_canopen::master::MasterConfig;
use shoulder_canopen::message::Message;
use shoulder_canopen::supervision::SAFE_STOP_CYCLES;
use shoulder_canopen::{CanFrame, NodeId};
use shoulder_tests::vcan::{run, workspace_bin, Vcan};

/// Control rate in the emulated guest.
const RATE_HZ: f64 = 50.0;

/// One test at a time: two real-time loops would starve each other on the
/// guest's two vCPUs.
static SERIAL: Mutex<()> = Mutex::new(());

/// Four drive nodes on their own socket, sensors fixed at the home leg
/// length, until killed.
struct Drives {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Drives {
    fn start(iface: &str) -> Drives {
        let mut ep = SocketCanBus::open(iface).expect("drives socket");
        let stop = Arc::new(AtomicBool::new(false));
        let st = stop.clone();
        let handle = std::thread::spawn(move || {
            let mut nodes: Vec<DriveNode> = (1..=4u8)
                .filter_map(NodeId::new)
                .map(|n| DriveNode::new(DriveConfig::new(n)))
                .collect();
            let epoch = Instant::now();
            let sample = DriveSample {
                position_m: 0.287714,
                force_n: 10.0,
            };
            while !st.load(Ordering::Relaxed) {
                let now = epoch.elapsed().as_micros() as u64;
                for d in nodes.iter_mut() {
                    for f in d.poll::<CanFrame>(now) {
                        let _ = ep.send(&f);
                    }
                }
                if let Ok(Some(Received::Frame(f))) = ep.recv(Duration::from_millis(1)) {
                    let now = epoch.elapsed().as_micros() as u64;
                    for d in nodes.iter_mut() {
                        for g in d.on_frame(&f.frame, now, &sample).frames {
                            let _ = ep.send(&g);
                        }
                    }
                }
            }
        });
        Drives {
            stop,
            handle: Some(handle),
        }
    }

    /// Silences the drives (as a killed process would).
    fn kill(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for Drives {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Holds constant forces (the stand-in drives do not move).
struct Hold(f64);

impl CycleController for Hold {
    fn duration(&self) -> f64 {
        self.0
    }

    fn update(
        &mut self,
        _t: f64,
        _l: &[f64; 4],
        _f: &[f64; 4],
    ) -> Result<[f64; 4], shoulder_bus::master_loop::ControlError> {
        Ok([10.0, -10.0, 10.0, -10.0])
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

/// The master loop in a thread over `iface`, holding for 60 s at
/// [`RATE_HZ`] (a fault ends it earlier).
fn start_master(iface: &str) -> JoinHandle<LoopReport> {
    let iface = iface.to_string();
    std::thread::spawn(move || {
        let mut bus = SocketCanBus::open(&iface).expect("master socket");
        // Bring-up and heartbeat timeouts for the emulated guest (the
        // fault rules under test count cycles and are unchanged).
        let cfg = LoopConfig {
            rate_hz: RATE_HZ,
            bring_up_timeout: 60.0,
            master: MasterConfig {
                boot_timeout_ms: 20_000,
                sdo_timeout_ms: 5_000,
                state_timeout_ms: 10_000,
                drive_timeout_ms: 3_000,
                drive_master_timeout_ms: 2_000,
                ..MasterConfig::default()
            },
            ..LoopConfig::default()
        };
        run_loop(&mut bus, &mut Hold(60.0), &cfg).expect("bring-up")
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
        Message::Nmt(n) if n.command == shoulder_canopen::nmt::NmtCommand::Stop
    )));
}

#[test]
fn silent_drives_mid_run_are_detected_as_stale_feedback() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let bus = Vcan::new("fkill");
    let obs = Observer::start(bus.name());
    let mut drives = Drives::start(bus.name());
    let master = start_master(bus.name());
    obs.wait_syncs(50, Duration::from_secs(60));
    let killed_at = obs.syncs.load(Ordering::Relaxed);
    drives.kill();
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
        let _drives = Drives::start(bus.name());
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
        let _drives = Drives::start(bus.name());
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
