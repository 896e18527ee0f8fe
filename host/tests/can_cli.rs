//! The CAN commands: as functions over the in-process virtual bus (the
//! binary runs the same functions over SocketCAN), and the binary's errors
//! on this machine, whose kernel has no CAN.

use shoulder_bus::candump::{format_frame, parse_log};
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::{Received, Transport};
use shoulder_canopen::CanFrame;
use shoulder_host::cli::can::{self, DumpArgs, MonitorArgs, ReplayArgs, SendArgs};
use shoulder_sim::drives::{run_sim, Legs, SimConfig};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

struct Still;

impl Legs for Still {
    fn advance_to(&mut self, _t: f64, _c: &[f64; 4]) {}
    fn sensors(&mut self) -> ([f64; 4], [f64; 4]) {
        ([0.2877; 4], [1.5; 4])
    }
}

/// Four simulated drives on `bus` until the returned flag is set.
fn drives(bus: &VirtualBus) -> (Arc<AtomicBool>, std::thread::JoinHandle<()>) {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let mut ep = bus.endpoint();
    let h = std::thread::spawn(move || {
        run_sim(&mut ep, &mut Still, &SimConfig::default(), || {
            s.load(Ordering::Relaxed)
        })
        .unwrap();
    });
    (stop, h)
}

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("shoulder-can-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn send_then_dump_records_candump_lines() {
    let bus = VirtualBus::new();
    let mut tx = bus.endpoint();
    let mut rx = bus.endpoint();
    for f in ["080#01", "183#11E263542DFB", "123#R", "1F334455#DEADBEEF"] {
        can::send(&mut tx, &SendArgs { frame: f.into() }).unwrap();
    }
    let mut out = Vec::new();
    let args = DumpArgs {
        output: None,
        duration: Some(1.0),
        count: Some(4),
    };
    can::dump(&mut rx, &args, &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    let log = parse_log(&text).unwrap();
    let frames: Vec<String> = log.iter().map(|e| format_frame(&e.frame.frame)).collect();
    assert_eq!(
        frames,
        ["080#01", "183#11E263542DFB", "123#R", "1F334455#DEADBEEF"]
    );
    assert!(log.iter().all(|e| e.iface == "virtual"));
    assert!(can::send(
        &mut tx,
        &SendArgs {
            frame: "123#XYZ".into()
        }
    )
    .is_err());
}

#[test]
fn replay_keeps_the_original_timing() {
    let path = temp("replay.log");
    std::fs::write(
        &path,
        "(100.000000) vcan0 080#01\n(100.050000) vcan0 080#02\n(100.150000) vcan0 080#03\n",
    )
    .unwrap();
    let bus = VirtualBus::new();
    let mut tx = bus.endpoint();
    let mut rx = bus.endpoint();
    let mut out = Vec::new();
    can::replay(
        &mut tx,
        &ReplayArgs {
            file: path.clone(),
            speed: 1.0,
        },
        &mut out,
    )
    .unwrap();
    let mut times = Vec::new();
    while let Some(Received::Frame(f)) = rx.recv(Duration::from_millis(10)).unwrap() {
        times.push(f.time);
    }
    assert_eq!(times.len(), 3);
    let d1 = (times[1] - times[0]).as_secs_f64();
    let d2 = (times[2] - times[1]).as_secs_f64();
    assert!((d1 - 0.05).abs() < 0.02, "{d1}");
    assert!((d2 - 0.10).abs() < 0.02, "{d2}");
    assert!(String::from_utf8(out)
        .unwrap()
        .starts_with("replayed 3 frames"));

    std::fs::write(&path, "(1.0) vcan0 080#01\n(1.1) vcan0 080#0\n").unwrap();
    let e = can::replay(
        &mut tx,
        &ReplayArgs {
            file: path,
            speed: 0.0,
        },
        &mut Vec::new(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("line 2"), "{e}");
}

#[test]
fn scan_finds_four_drives_with_their_identity() {
    let bus = VirtualBus::new();
    let (stop, h) = drives(&bus);
    let mut ep = bus.endpoint();
    // The drives boot when their thread first polls.
    std::thread::sleep(Duration::from_millis(100));
    let r = shoulder_bus::sdo_tool::scan(&mut ep, 1..=127, Duration::from_millis(350)).unwrap();
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    let nodes = r.nodes;
    assert_eq!(nodes.len(), 4, "{nodes:?}");
    for (i, n) in nodes.iter().enumerate() {
        assert_eq!(n.node.get() as usize, i + 1);
        assert_eq!(n.state.map(|s| s.name()), Some("pre-operational"));
        assert_eq!(n.identity[0], Some(shoulder_canopen::drive::SIM_VENDOR_ID));
        assert_eq!(n.identity[3], Some(1001 + i as u32));
    }
}

#[test]
fn monitor_decodes_live_traffic_and_counts_rates() {
    let bus = VirtualBus::new();
    let (stop, h) = drives(&bus);
    let mut ep = bus.endpoint();
    // Make the drives operational and feed them SYNCs from a third endpoint.
    let mut master = bus.endpoint();
    let feeder = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(50));
        master
            .send(&CanFrame::standard(0, &[1, 0]).unwrap())
            .unwrap();
        for k in 0..1100u32 {
            let c = (k % 240 + 1) as u8;
            master
                .send(&CanFrame::standard(0x80, &[c]).unwrap())
                .unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
    });
    let mut out = Vec::new();
    let args = MonitorArgs {
        duration: Some(1.2),
        stats_only: false,
        bitrate: 1e6,
        bus: None,
    };
    can::monitor(&mut ep, &args, &mut out).unwrap();
    feeder.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("NMT start all nodes"), "{text}");
    assert!(text.contains("heartbeat node 3 operational"));
    assert!(text.contains("TPDO node 2 counter"));
    assert!(text.contains("position 0.287700 m force +1.5 N status hold"));
    let summary = text
        .lines()
        .find(|l| l.starts_with("-- "))
        .expect("a summary line");
    assert!(summary.contains("node4"), "{summary}");
    assert!(summary.contains("load"), "{summary}");
}

#[test]
fn the_binary_fails_clearly_without_can_and_decodes_logs_offline() {
    let exe = env!("CARGO_BIN_EXE_host");
    let out = Command::new(exe)
        .args(["--iface", "shoulder-none0", "send", "123#00"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("error: cannot open CAN interface shoulder-none0"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1);
    let out = Command::new(exe).args(["send", "12#00"]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad identifier"));

    let path = temp("decode.log");
    std::fs::write(
        &path,
        "(1.000) vcan0 080#01\n(1.0001) vcan0 181#010000000000\n(1.001) vcan0 080#02\n",
    )
    .unwrap();
    let out = Command::new(exe)
        .args(["decode", "--strict"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("TPDO node 1 counter 1"), "{text}");
    std::fs::write(
        &path,
        "(1.000) vcan0 080#01\n(1.001) vcan0 080#03\n(1.002) vcan0 7FF#00\n",
    )
    .unwrap();
    let out = Command::new(exe)
        .args(["--json", "decode", "--strict"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (v["sync_gaps"].as_u64(), v["malformed"].as_u64()),
        (Some(1), Some(1))
    );
}

#[test]
fn busload_with_the_status_word_in_the_feedback() {
    let run = |fb: u8| {
        let args = can::BusloadArgs {
            rate: 1000.0,
            bitrate: 1e6,
            heartbeat_ms: 100,
            feedback_bytes: fb,
        };
        let mut out = Vec::new();
        can::busload(&args, true, &mut out)
            .map(|()| serde_json::from_slice::<serde_json::Value>(&out).unwrap())
    };
    // Davis et al. 2007: 34 + 8s + 13 + floor((34 + 8s - 1) / 4) bits; 135
    // for 8 bytes, 115 for 6, 65 for 1. Per 1 ms: SYNC + setpoints + 4
    // feedback frames; heartbeats 4 x 65 bits / 100 ms + 65 bits / 50 ms.
    let hb = (4.0 * 65.0 / 0.1 + 65.0 / 0.05) / 1e6;
    for (fb, bits) in [(6u8, 115.0), (8, 135.0)] {
        let v = run(fb).unwrap();
        let cyclic = (65.0 + 135.0 + 4.0 * bits) / 1000.0;
        assert!(
            (v["cyclic"].as_f64().unwrap() - cyclic).abs() < 1e-12,
            "{v}"
        );
        assert!((v["total"].as_f64().unwrap() - (cyclic + hb)).abs() < 1e-12);
        assert_eq!(v["bits"]["feedback"].as_f64(), Some(bits));
    }
    assert!(run(0).is_err() && run(9).is_err());
}

/// `host --iface virtual --json sync-timing`: the stand-in node sends SYNC
/// every 1 ms on absolute deadlines and its setpoint 300 µs after each; the
/// command, from the receive timestamps, must find that schedule: the mean
/// period within 10 % of 1 ms (the deadlines do not drift; a late thread
/// only spreads the gaps), the median latency near 300 µs (each of the two
/// sends can wake late) and below a period, nearly every cycle with its
/// setpoint. Loose bounds: this machine is shared and loaded.
#[test]
fn sync_timing_measures_the_stand_in_nodes_schedule() {
    let exe = env!("CARGO_BIN_EXE_host");
    let out = Command::new(exe)
        .args([
            "--iface",
            "virtual",
            "--json",
            "sync-timing",
            "--seconds",
            "1.5",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let syncs = v["syncs"].as_u64().unwrap();
    assert!((500..=1600).contains(&syncs), "{v}");
    let mean = v["period_us"]["mean"].as_f64().unwrap();
    assert!((900.0..=1100.0).contains(&mean), "{v}");
    let p = &v["period_us"];
    assert!(p["min"].as_f64().unwrap() <= mean && mean <= p["max"].as_f64().unwrap());
    let p50 = v["latency_us"]["p50"].as_f64().unwrap();
    assert!((200.0..1000.0).contains(&p50), "{v}");
    let without = v["cycles_without_setpoint"].as_u64().unwrap();
    assert!(without * 20 <= syncs, "{v}");
    assert_eq!(v["setpoint_ids"], serde_json::json!(["200"]));
    // Too short, and a run with no SYNC on the bus: clear errors.
    let out = Command::new(exe)
        .args(["--iface", "virtual", "sync-timing", "--seconds", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--seconds"));
}
