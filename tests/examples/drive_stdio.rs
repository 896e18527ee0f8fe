//! One simulated drive (`DriveNode`, node id from the first argument,
//! default 3) on standard input and output, one frame a line in `cansend`
//! form (`603#4008100000000000`, `080#`), time from the wall clock, polled
//! every millisecond. For `can/python_canopen_check.py`, which talks to it
//! with python-canopen through a python-can bus on the pipes; the sensors
//! read a fixed 0.3 m and 12.5 N.

use shoulder_canopen::drive::{DriveConfig, DriveNode, DriveSample};
use shoulder_canopen::{CanFrame, NodeId};
use std::io::{BufRead, Write};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::{Duration, Instant};

fn parse(line: &str) -> Option<CanFrame> {
    let (id, data) = line.trim().split_once('#')?;
    let id = u16::from_str_radix(id, 16).ok()?;
    if data.len() % 2 != 0 || data.len() > 16 {
        return None;
    }
    let bytes: Option<Vec<u8>> = (0..data.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&data[i..i + 2], 16).ok())
        .collect();
    CanFrame::standard(id, &bytes?)
}

fn print(out: &mut impl Write, f: &CanFrame) {
    use embedded_can::Frame;
    let hex: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
    let _ = writeln!(out, "{:03X}#{hex}", f.raw_id());
    let _ = out.flush();
}

fn main() {
    let node = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .and_then(NodeId::new)
        .unwrap_or(NodeId::new(3).expect("3 is a node id"));
    let mut drive = DriveNode::new(DriveConfig::new(node));
    let sample = DriveSample {
        position_m: 0.3,
        force_n: 12.5,
    };
    let (tx, rx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let t0 = Instant::now();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    loop {
        let now = t0.elapsed().as_micros() as u64;
        for f in drive.poll::<CanFrame>(now) {
            print(&mut out, &f);
        }
        match rx.recv_timeout(Duration::from_millis(1)) {
            Ok(line) => {
                let now = t0.elapsed().as_micros() as u64;
                match parse(&line) {
                    Some(f) => {
                        for g in drive.on_frame(&f, now, &sample).frames {
                            print(&mut out, &g);
                        }
                    }
                    None => eprintln!("drive_stdio: not a frame: {line}"),
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
}
