//! Real SocketCAN tests over vcan (feature `vcan_tests`).
//!
//! They need a kernel with CAN: run them with `scripts/vcan-tests.sh`, which
//! boots one QEMU VM per test binary (docs/vcan-vm.md). Each test but the
//! candump one makes its own vcan interface, so they can run in parallel.
#![cfg(feature = "vcan_tests")]

use std::io::ErrorKind;
use std::process::Command;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use rand::Rng;
use shoulder_core::{kinematics, Geometry, Pose};
use shoulder_tests::candump::{LogFrame, LogRecord};
use shoulder_tests::rng;
use shoulder_tests::vcan::{
    from_socketcan, require_iface, run, to_socketcan, workspace_bin, Candump, Vcan,
};
use socketcan::{CanFilter, CanSocket, Socket, SocketOptions};

/// Generous bound for anything that should be immediate: the guest is
/// emulated (TCG) on a shared machine.
const SLOW: Duration = Duration::from_secs(10);

/// Linux CAN id flags (`linux/can.h`), for filter masks.
const CAN_EFF_FLAG: u32 = 0x8000_0000;
const CAN_RTR_FLAG: u32 = 0x4000_0000;

fn open(iface: &str) -> CanSocket {
    CanSocket::open(iface).unwrap_or_else(|e| panic!("open {iface}: {e}"))
}

fn send(sock: &CanSocket, f: &LogFrame) {
    sock.write_frame(&to_socketcan(f))
        .unwrap_or_else(|e| panic!("send {f}: {e}"));
}

fn recv(sock: &CanSocket) -> LogFrame {
    let f = sock
        .read_frame_timeout(SLOW)
        .unwrap_or_else(|e| panic!("no frame within {SLOW:?}: {e}"));
    from_socketcan(&f)
}

fn assert_silent(sock: &CanSocket, what: &str) {
    match sock.read_frame_timeout(Duration::from_millis(100)) {
        Err(e) if e.kind() == ErrorKind::TimedOut => {}
        Ok(f) => panic!("{what}: unexpected frame {}", from_socketcan(&f)),
        Err(e) => panic!("{what}: {e}"),
    }
}

/// Random classic frames: standard and extended ids, 0..8 bytes, some remote.
/// Ids stay below `max_std` (standard) so callers can keep ids for markers.
fn random_frames(seed: u64, n: usize, max_std: u32) -> Vec<LogFrame> {
    let mut r = rng(seed);
    (0..n)
        .map(|_| {
            let extended = r.random_bool(0.3);
            let id = if extended {
                r.random_range(0..=0x1FFF_FFFF)
            } else {
                r.random_range(0..max_std)
            };
            if r.random_bool(0.1) {
                LogFrame::remote(id, extended, r.random_range(0..=8)).unwrap()
            } else {
                let len = r.random_range(0..=8);
                let data: Vec<u8> = (0..len).map(|_| r.random()).collect();
                LogFrame::data(id, extended, &data).unwrap()
            }
        })
        .collect()
}

#[test]
fn vcan0_is_up_in_the_vm() {
    require_iface("vcan0");
    let read = |f: &str| {
        std::fs::read_to_string(format!("/sys/class/net/vcan0/{f}"))
            .unwrap()
            .trim()
            .to_string()
    };
    assert_eq!(read("type"), "280", "ARPHRD_CAN");
    let flags = u32::from_str_radix(read("flags").trim_start_matches("0x"), 16).unwrap();
    assert_eq!(flags & 1, 1, "IFF_UP not set: {flags:#x}");
}

#[test]
fn frames_cross_between_sockets_in_order() {
    let bus = Vcan::new("x");
    let tx = open(bus.name());
    let rx = open(bus.name());
    let frames = random_frames(1, 400, 0x800);
    // In batches: a socket's receive queue holds a few hundred frames.
    for batch in frames.chunks(50) {
        for f in batch {
            send(&tx, f);
        }
        for f in batch {
            assert_eq!(&recv(&rx), f);
        }
    }
    assert_silent(&rx, "receiver after the last frame");
    // A raw socket does not receive its own frames unless asked to.
    assert_silent(&tx, "sender");
    tx.set_recv_own_msgs(true).unwrap();
    send(&tx, &frames[0]);
    assert_eq!(recv(&tx), frames[0]);
    assert_eq!(recv(&rx), frames[0]);
}

#[test]
fn filters_pass_exactly_the_matching_ids() {
    let bus = Vcan::new("f");
    let tx = open(bus.name());
    // Standard data frames 0x180..=0x187 (TPDO1 range) and 0x700..=0x77F
    // (heartbeats); EFF and RTR in the mask keep extended and remote out.
    let pdo_hb = open(bus.name());
    let flags = CAN_EFF_FLAG | CAN_RTR_FLAG;
    pdo_hb
        .set_filters(&[
            CanFilter::new(0x180, 0x7F8 | flags),
            CanFilter::new(0x700, 0x780 | flags),
        ])
        .unwrap();
    // Everything but the standard frame 0x080 (SYNC).
    let no_sync = open(bus.name());
    no_sync
        .set_filters(&[CanFilter::new_inverted(0x080, 0x7FF | CAN_EFF_FLAG)])
        .unwrap();
    let none = open(bus.name());
    none.set_filter_drop_all().unwrap();

    let mut sent: Vec<LogFrame> = (0..0x800)
        .map(|id| LogFrame::data(id, false, &[id as u8]).unwrap())
        .collect();
    for id in [0x080, 0x181, 0x701] {
        sent.push(LogFrame::data(id, true, &[1]).unwrap());
        sent.push(LogFrame::remote(id, false, 1).unwrap());
    }
    let want_pdo_hb: Vec<&LogFrame> = sent
        .iter()
        .filter(|f| {
            !f.extended
                && !f.remote
                && ((0x180..=0x187).contains(&f.id) || (0x700..=0x77F).contains(&f.id))
        })
        .collect();
    let want_no_sync: Vec<&LogFrame> = sent
        .iter()
        .filter(|f| f.extended || f.id != 0x080)
        .collect();
    let (mut got_pdo_hb, mut got_no_sync) = (Vec::new(), Vec::new());
    for batch in sent.chunks(64) {
        for f in batch {
            send(&tx, f);
        }
        // The inverted filter passes nearly every frame: drain it per batch.
        let passing = batch.iter().filter(|f| f.extended || f.id != 0x080).count();
        for _ in 0..passing {
            got_no_sync.push(recv(&no_sync));
        }
        while let Ok(f) = pdo_hb.read_frame_timeout(Duration::from_millis(1)) {
            got_pdo_hb.push(from_socketcan(&f));
        }
    }
    while let Ok(f) = pdo_hb.read_frame_timeout(Duration::from_millis(100)) {
        got_pdo_hb.push(from_socketcan(&f));
    }
    assert_eq!(got_pdo_hb.iter().collect::<Vec<_>>(), want_pdo_hb);
    assert_eq!(want_pdo_hb.len(), 8 + 128);
    assert_eq!(got_no_sync.iter().collect::<Vec<_>>(), want_no_sync);
    assert_silent(&no_sync, "inverted filter");
    assert_silent(&none, "drop-all filter");
}

#[test]
fn read_timeouts_expire_and_blocking_reads_wake_up() {
    let bus = Vcan::new("t");
    let rx = open(bus.name());
    let t0 = Instant::now();
    let err = rx
        .read_frame_timeout(Duration::from_millis(300))
        .unwrap_err();
    let waited = t0.elapsed();
    assert_eq!(err.kind(), ErrorKind::TimedOut);
    assert!(
        waited >= Duration::from_millis(299),
        "returned after {waited:?}"
    );
    assert!(waited < SLOW, "returned after {waited:?}");

    // SO_RCVTIMEO on a plain blocking read.
    rx.set_read_timeout(Duration::from_millis(200)).unwrap();
    let t0 = Instant::now();
    let err = rx.read_frame().unwrap_err();
    let waited = t0.elapsed();
    assert!(
        matches!(err.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut),
        "{err}"
    );
    assert!(
        waited >= Duration::from_millis(199),
        "returned after {waited:?}"
    );

    // A blocking read wakes up for a frame sent later by another thread.
    rx.set_read_timeout(None).unwrap();
    let name = bus.name().to_string();
    let sender = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(200));
        send(
            &open(&name),
            &LogFrame::data(0x123, false, &[0xAB]).unwrap(),
        );
    });
    let t0 = Instant::now();
    let f = from_socketcan(&rx.read_frame().unwrap());
    assert!(t0.elapsed() >= Duration::from_millis(150));
    assert_eq!(f, LogFrame::data(0x123, false, &[0xAB]).unwrap());
    sender.join().unwrap();
}

#[test]
fn cansend_frames_arrive_through_socketcan() {
    let bus = Vcan::new("s");
    let rx = open(bus.name());
    for text in [
        "123#DEADBEEF",
        "5AA#",
        "7FF#0102030405060708",
        "1F334455#1122334455667788",
        "00000001#00",
        "123#R",
        "080#11.22",
    ] {
        run(Command::new("cansend").args([bus.name(), text]));
        let want = LogFrame::parse(text).unwrap();
        assert_eq!(recv(&rx), want, "cansend {text}");
    }
    assert_silent(&rx, "after cansend");
}

#[test]
fn candump_logs_every_frame_in_order() {
    require_iface("vcan0");
    let tx = open("vcan0");
    let mut dump = Candump::start("vcan0", &[]);
    let wall_start = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();

    // candump is ready once it logs a probe frame.
    let probe = LogFrame::data(0x7FF, false, &[0xFF]).unwrap();
    let probe_text = format!(" vcan0 {probe}");
    let is_probe = |l: &String| l.ends_with(&probe_text);
    let t0 = Instant::now();
    loop {
        send(&tx, &probe);
        if dump.wait_until(Duration::from_millis(100), |ls| ls.iter().any(is_probe)) {
            break;
        }
        assert!(t0.elapsed() < SLOW, "candump logged no probe frame");
    }

    let frames = random_frames(6, 600, 0x7F0);
    // Flow control: wait until candump has logged each batch, since a slow
    // reader (emulated CPU, pipe) could otherwise overflow its socket queue.
    let mut count = 0;
    for batch in frames.chunks(50) {
        for f in batch {
            send(&tx, f);
        }
        count += batch.len();
        let logged = |ls: &[String]| ls.iter().filter(|l| !is_probe(l)).count() >= count;
        assert!(
            dump.wait_until(SLOW, logged),
            "candump logged fewer than {count} frames"
        );
    }
    let lines = dump.stop();
    let wall_end = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();

    let records: Vec<LogRecord> = Candump::parse(&lines);
    let first = records
        .iter()
        .position(|r| r.frame != probe)
        .expect("frames after the probes");
    let logged: Vec<&LogFrame> = records[first..].iter().map(|r| &r.frame).collect();
    assert_eq!(logged.len(), frames.len(), "frames lost or duplicated");
    for (i, (got, want)) in logged.iter().zip(&frames).enumerate() {
        assert_eq!(*got, want, "frame {i} differs");
    }
    assert!(records.iter().all(|r| r.iface == "vcan0"));
    for w in records.windows(2) {
        assert!(w[1].time >= w[0].time, "time went back: {w:?}");
    }
    let (lo, hi) = (wall_start.as_secs_f64() - 1.0, wall_end.as_secs_f64() + 1.0);
    for r in &records {
        assert!(
            r.time >= lo && r.time <= hi,
            "timestamp {} outside the run",
            r.time
        );
    }
}

#[test]
fn host_binary_runs_in_the_guest() {
    // The pattern for multi-process tests: start workspace binaries (built
    // like the test binary, same target and profile) from the 9p share.
    let host = workspace_bin("host");
    let out = run(Command::new(&host).args(["--json", "kin", "ik", "--theta", "0.1,-0.05,0.2"]));
    let v: serde_json::Value = serde_json::from_str(&out).expect("host --json prints JSON");
    let lengths: Vec<f64> = v["lengths"]
        .as_array()
        .expect("lengths array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect();
    let g = Geometry::<f64>::default();
    let want = kinematics::inverse_kinematics(&g, &Pose::new(0.1, -0.05, 0.2));
    assert_eq!(lengths.len(), 4);
    for (got, want) in lengths.iter().zip(want.0) {
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
}
