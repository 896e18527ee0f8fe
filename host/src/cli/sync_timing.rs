//! `host [--iface IFACE] sync-timing [--seconds N] [--bus FILE] [--json]`:
//! the SYNC timing of the controller node on a bus, from the receive
//! timestamps of the socket (docs/hil.md): the SYNC period (mean, standard
//! deviation, min, max, jitter) and the SYNC-to-setpoint latency, the time
//! from each SYNC to the last setpoint RPDO frame before the next SYNC.
//!
//! With `--iface virtual` the command starts a stand-in node on the
//! in-process bus (SYNC every [`STAND_IN_PERIOD`], its setpoint frame
//! [`STAND_IN_LATENCY`] later), so that the command runs, and is tested,
//! without hardware.
//!
//! JSON (`--json`): `{"iface", "seconds", "syncs", "frames",
//! "period_us": {"n", "mean", "sd", "min", "max", "jitter", "peak_to_peak"},
//! "latency_us": {"n", "mean", "p50", "p99", "min", "max"},
//! "cycles_without_setpoint", "setpoint_ids"}`; a statistic without data is
//! `null`.

use super::write_out;
use crate::error::{HostError, Result};
use clap::Args;
use serde_json::json;
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::{Received, Transport, VIRTUAL};
use shoulder_canopen::cob_id::{RPDO_SETPOINTS, SYNC};
use shoulder_canopen::CanFrame;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// `sync-timing` options.
#[derive(Debug, Clone, Args)]
pub struct SyncTimingArgs {
    /// How long to listen (s), 0.01..=86400.
    #[arg(long, default_value_t = 10.0, value_name = "N")]
    pub seconds: f64,
    /// The bus configuration whose setpoint RPDO COB-IDs end a cycle
    /// (docs/can.md); default: the built-in `can/bus.toml` (the `0x200`
    /// broadcast).
    #[arg(long, value_name = "FILE")]
    pub bus: Option<PathBuf>,
}

/// The stand-in node's SYNC period on `--iface virtual`.
pub const STAND_IN_PERIOD: Duration = Duration::from_millis(1);
/// The stand-in node's SYNC-to-setpoint time on `--iface virtual`.
pub const STAND_IN_LATENCY: Duration = Duration::from_micros(300);

impl SyncTimingArgs {
    /// Every option in range (before the interface is opened).
    pub fn check(&self) -> Result<Duration> {
        if self.seconds.is_finite() && (0.01..=86_400.0).contains(&self.seconds) {
            Ok(Duration::from_secs_f64(self.seconds))
        } else {
            Err(HostError::arg(
                "--seconds",
                "must be a number of seconds in 0.01..=86400",
            ))
        }
    }
}

/// Mean, standard deviation (population), min, max of `v` (µs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Samples.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Standard deviation (divided by `n`).
    pub sd: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

impl Spread {
    /// The spread of `v`; `None` when empty.
    pub fn of(v: &[f64]) -> Option<Spread> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
        Some(Spread {
            n: v.len(),
            mean,
            sd: var.sqrt(),
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// The SYNC timing of a sequence of timestamped frames.
#[derive(Debug, Clone, PartialEq)]
pub struct SyncTiming {
    /// Frames seen.
    pub frames: u64,
    /// SYNC frames seen.
    pub syncs: u64,
    /// SYNC-to-SYNC gaps (µs).
    pub period: Option<Spread>,
    /// Largest deviation of a gap from the mean gap (µs).
    pub jitter: Option<f64>,
    /// SYNC to the cycle's last setpoint frame (µs), per cycle that had one.
    pub latency: Option<Spread>,
    /// Median and 99th percentile (nearest rank) of the latencies (µs).
    pub latency_p50_p99: Option<(f64, f64)>,
    /// Cycles (a SYNC and the next) without a setpoint frame.
    pub cycles_without_setpoint: u64,
}

/// The `q`-quantile of sorted `v` by nearest rank.
fn nearest_rank(v: &[f64], q: f64) -> f64 {
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[k - 1]
}

impl SyncTiming {
    /// From frames with their receive times, in order; `setpoint_ids` are
    /// the setpoint RPDO identifiers. The last SYNC's cycle counts only for
    /// the latency (it may be cut off by the end of the capture).
    pub fn of(frames: &[(Duration, CanFrame)], setpoint_ids: &[u16]) -> SyncTiming {
        use embedded_can::{Frame, Id};
        let mut gaps = Vec::new();
        let mut lat = Vec::new();
        let mut without = 0u64;
        let mut syncs = 0u64;
        // The current cycle: its SYNC time, the time of its last setpoint.
        let mut cycle: Option<(Duration, Option<Duration>)> = None;
        let close = |c: Option<(Duration, Option<Duration>)>, lat: &mut Vec<f64>| match c {
            Some((s, Some(t))) => {
                lat.push(t.saturating_sub(s).as_secs_f64() * 1e6);
                true
            }
            _ => false,
        };
        for (t, f) in frames {
            let Id::Standard(id) = f.id() else { continue };
            let id = id.as_raw();
            if id == SYNC && !f.is_remote_frame() {
                syncs += 1;
                if let Some((s, _)) = cycle {
                    gaps.push(t.saturating_sub(s).as_secs_f64() * 1e6);
                    if !close(cycle, &mut lat) {
                        without += 1;
                    }
                }
                cycle = Some((*t, None));
            } else if setpoint_ids.contains(&id) && !f.is_remote_frame() {
                if let Some((_, last)) = &mut cycle {
                    *last = Some(*t);
                }
            }
        }
        close(cycle, &mut lat);
        let period = Spread::of(&gaps);
        let jitter = period.map(|p| (p.max - p.mean).max(p.mean - p.min));
        let latency = Spread::of(&lat);
        lat.sort_by(f64::total_cmp);
        let latency_p50_p99 =
            (!lat.is_empty()).then(|| (nearest_rank(&lat, 0.5), nearest_rank(&lat, 0.99)));
        SyncTiming {
            frames: frames.len() as u64,
            syncs,
            period,
            jitter,
            latency,
            latency_p50_p99,
            cycles_without_setpoint: without,
        }
    }
}

/// The setpoint RPDO COB-IDs of the bus file (or the built-in default).
fn setpoint_ids(path: Option<&std::path::Path>) -> Result<Vec<u16>> {
    let file = shoulder_params::bus::BusConfig::load_or_default(path)?;
    let mut config = shoulder_canopen::master::MasterConfig::default();
    file.apply(&mut config);
    let mut ids: Vec<u16> = config
        .setup
        .iter()
        .map(|s| match &s.rpdo {
            Some(r) => r.receive_pdo().id(),
            None => RPDO_SETPOINTS,
        })
        .collect();
    ids.sort_unstable();
    ids.dedup();
    Ok(ids)
}

/// The stand-in node of `--iface virtual`: SYNC (counter 1..=240) every
/// [`STAND_IN_PERIOD`] on absolute deadlines, a zero setpoint frame on
/// each of `ids` [`STAND_IN_LATENCY`] after it, until `stop`.
fn stand_in(mut ep: Box<dyn Transport>, ids: Vec<u16>, stop: Arc<AtomicBool>) -> Result<()> {
    use embedded_can::{Frame, StandardId};
    let frame = |id: u16, data: &[u8]| {
        StandardId::new(id)
            .and_then(|s| CanFrame::new(s, data))
            .ok_or_else(|| HostError::Check(format!("no frame with id {id:#x}")))
    };
    let t0 = Instant::now();
    let mut k = 0u32;
    while !stop.load(Ordering::Relaxed) {
        let due = t0 + STAND_IN_PERIOD * k;
        sleep_until(due);
        ep.send(&frame(SYNC, &[(k % 240 + 1) as u8])?)?;
        sleep_until(due + STAND_IN_LATENCY);
        for &id in &ids {
            ep.send(&frame(id, &[0; 8])?)?;
        }
        k += 1;
    }
    Ok(())
}

fn sleep_until(t: Instant) {
    let now = Instant::now();
    if t > now {
        std::thread::sleep(t - now);
    }
}

/// Listens for `limit` and collects every frame with its receive time.
fn collect(bus: &mut dyn Transport, limit: Duration) -> Result<Vec<(Duration, CanFrame)>> {
    let start = Instant::now();
    let mut frames = Vec::new();
    while start.elapsed() < limit {
        if let Some(Received::Frame(f)) = bus.recv(Duration::from_millis(20))? {
            frames.push((f.time, f.frame));
        }
    }
    Ok(frames)
}

/// `host sync-timing`.
pub fn run(iface: &str, args: &SyncTimingArgs, json: bool, out: &mut dyn Write) -> Result<()> {
    let limit = args.check()?;
    let ids = setpoint_ids(args.bus.as_deref())?;
    let frames = if iface == VIRTUAL {
        let bus = VirtualBus::new();
        let mut ep = bus.endpoint();
        let stop = Arc::new(AtomicBool::new(false));
        let node = {
            let (ep, ids, stop) = (Box::new(bus.endpoint()), ids.clone(), stop.clone());
            std::thread::spawn(move || stand_in(ep, ids, stop))
        };
        let frames = collect(&mut ep, limit);
        stop.store(true, Ordering::Relaxed);
        node.join()
            .map_err(|_| HostError::ThreadPanicked("sync-timing stand-in node"))??;
        frames?
    } else {
        collect(shoulder_bus::open(iface)?.as_mut(), limit)?
    };
    let s = SyncTiming::of(&frames, &ids);
    if s.period.is_none() {
        return Err(HostError::Check(format!(
            "{} SYNC frame(s) (0x080) in {} s on {iface}: at least 2 are needed \
             (is the controller node running and Operational?)",
            s.syncs, args.seconds
        )));
    }
    report(&s, iface, args.seconds, &ids, json, out)
}

fn report(
    s: &SyncTiming,
    iface: &str,
    seconds: f64,
    ids: &[u16],
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    let ids_hex: Vec<String> = ids.iter().map(|i| format!("{i:03X}")).collect();
    if json {
        let period = s.period.map(|p| {
            json!({"n": p.n, "mean": p.mean, "sd": p.sd, "min": p.min, "max": p.max,
                   "jitter": s.jitter, "peak_to_peak": p.max - p.min})
        });
        let latency = s.latency.map(|l| {
            json!({"n": l.n, "mean": l.mean, "p50": s.latency_p50_p99.map(|q| q.0),
                   "p99": s.latency_p50_p99.map(|q| q.1), "min": l.min, "max": l.max})
        });
        let v = json!({"iface": iface, "seconds": seconds, "syncs": s.syncs, "frames": s.frames,
            "period_us": period, "latency_us": latency,
            "cycles_without_setpoint": s.cycles_without_setpoint, "setpoint_ids": ids_hex});
        return write_out(out, &(v.to_string() + "\n"));
    }
    let mut text = format!(
        "{} frames, {} SYNC in {seconds} s on {iface} (setpoint RPDO {})\n",
        s.frames,
        s.syncs,
        ids_hex.join(", ")
    );
    if let (Some(p), Some(j)) = (s.period, s.jitter) {
        text += &format!(
            "SYNC period: mean {:.1} us, sd {:.1}, min {:.1}, max {:.1}, jitter {:.1} us \
             ({} gaps)\n",
            p.mean, p.sd, p.min, p.max, j, p.n
        );
    }
    match (s.latency, s.latency_p50_p99) {
        (Some(l), Some((p50, p99))) => {
            text += &format!(
                "SYNC-to-setpoint: p50 {p50:.1} us, p99 {p99:.1}, mean {:.1}, min {:.1}, \
                 max {:.1} us ({} cycles)\n",
                l.mean, l.min, l.max, l.n
            )
        }
        _ => text += "SYNC-to-setpoint: no setpoint frame seen\n",
    }
    text += &format!(
        "cycles without a setpoint frame: {}\n",
        s.cycles_without_setpoint
    );
    write_out(out, &text)
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::{Frame, StandardId};

    fn f(id: u16) -> CanFrame {
        CanFrame::new(StandardId::new(id).unwrap(), &[0]).unwrap()
    }

    fn us(t: u64) -> Duration {
        Duration::from_micros(t)
    }

    /// Gaps alternating 900 / 1100 µs: mean 1000, sd 100 exactly (closed
    /// form), jitter 100; latencies 200 + 10 k µs for cycle k (the last of
    /// two setpoint frames counts); one cycle without a setpoint; other
    /// frames (feedback, an extended id) ignored.
    #[test]
    fn statistics_of_a_known_schedule() {
        let mut frames = Vec::new();
        let mut t = 5_000_000u64;
        let n = 101;
        for k in 0..n {
            frames.push((us(t), f(SYNC)));
            frames.push((us(t + 50), f(0x181)));
            if k != 7 {
                frames.push((us(t + 100), f(0x200)));
                frames.push((us(t + 200 + 10 * k), f(0x201)));
            }
            let ext = embedded_can::ExtendedId::new(0x80).unwrap();
            frames.push((us(t + 300), CanFrame::new(ext, &[]).unwrap()));
            t += if k % 2 == 0 { 900 } else { 1100 };
        }
        let s = SyncTiming::of(&frames, &[0x200, 0x201]);
        assert_eq!(s.syncs, n);
        let p = s.period.unwrap();
        assert_eq!(p.n, 100);
        assert!((p.mean - 1000.0).abs() < 1e-6, "{p:?}");
        assert!((p.sd - 100.0).abs() < 1e-6, "{p:?}");
        assert!((p.min - 900.0).abs() < 1e-6 && (p.max - 1100.0).abs() < 1e-6);
        assert!((s.jitter.unwrap() - 100.0).abs() < 1e-6);
        assert_eq!(s.cycles_without_setpoint, 1);
        let l = s.latency.unwrap();
        assert_eq!(l.n, 100);
        // k = 0..=100 without 7: mean of 200 + 10 k.
        let want: f64 = (0..n)
            .filter(|&k| k != 7)
            .map(|k| 200.0 + 10.0 * k as f64)
            .sum::<f64>()
            / 100.0;
        assert!((l.mean - want).abs() < 1e-6, "{} {want}", l.mean);
        assert!((l.min - 200.0).abs() < 1e-6 && (l.max - 1200.0).abs() < 1e-6);
        // Sorted latencies: 200, 210, ..., 260, 280, ...: the 50th is
        // 200 + 10 * 50 (k = 50, one below skipped).
        let (p50, p99) = s.latency_p50_p99.unwrap();
        assert!((p50 - 700.0).abs() < 1e-6, "{p50}");
        assert!((p99 - 1190.0).abs() < 1e-6, "{p99}");
        // With only 0x200 a setpoint id, the latency is 100 µs throughout.
        let s = SyncTiming::of(&frames, &[0x200]);
        let l = s.latency.unwrap();
        assert!((l.min - 100.0).abs() < 1e-6 && (l.max - 100.0).abs() < 1e-6);
    }

    #[test]
    fn no_frames_no_statistics() {
        let s = SyncTiming::of(&[], &[0x200]);
        assert_eq!((s.syncs, s.period, s.latency), (0, None, None));
        let s = SyncTiming::of(&[(us(1), f(SYNC))], &[0x200]);
        assert_eq!((s.syncs, s.period, s.cycles_without_setpoint), (1, None, 0));
    }

    #[test]
    fn bad_seconds_are_refused() {
        for v in [0.0, -1.0, 1e-300, 1e300, f64::NAN, f64::INFINITY] {
            let a = SyncTimingArgs {
                seconds: v,
                bus: None,
            };
            let e = a.check().unwrap_err().to_string();
            assert!(e.contains("--seconds"), "{v}: {e}");
        }
    }
}
