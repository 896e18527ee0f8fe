//! The simulated hydraulic shoulder on a CAN bus: four [`DriveNode`]s
//! (state machine, heartbeat, TPDO on SYNC, setpoints from the RPDO) around
//! a plant model ([`Legs`]), in real time, over any [`Transport`].
//!
//! A drive that holds ([`DriveCommand::Hold`]) closes a stiff local
//! position loop on its leg at the length it had when the hold began, as a
//! hydraulic axis with blocked valve ports does.

use crate::can::{Received, Transport};
use crate::error::Result;
use shoulder_core::protocol::drive::{DriveCommand, DriveConfig, DriveNode, DriveSample};
use shoulder_core::protocol::{CanFrame, NodeId};
use std::time::{Duration, Instant};

/// The mechanics the drives act on.
pub trait Legs {
    /// Integrates up to time `t` (s) with the actuator force commands held
    /// (N, already within the force limit).
    fn advance_to(&mut self, t: f64, commands: &[f64; 4]);
    /// The sensors now: leg lengths (m) and actuator forces (N).
    fn sensors(&mut self) -> ([f64; 4], [f64; 4]);
    /// The forces that hold the mechanism still where it is now (gravity
    /// compensation), if the model knows them; a holding drive then adds its
    /// hold law to these instead of to the force it had when the hold began.
    fn hold_forces(&self) -> Option<[f64; 4]> {
        None
    }
    /// `false` once the model has diverged or left its valid range.
    fn healthy(&self) -> bool {
        true
    }
}

/// The hold law of a drive: `F = F0 - k (l - l0) - c l_dot`, with `F0` and
/// `l0` the force and length when the hold began.
///
/// The plant's drives follow force commands through a first-order lag
/// (3 ms by default), so the hold is a force loop behind that lag: its gains
/// must stay well below the lag's bandwidth (a stiff 2e5 N/m hold behind a
/// 3 ms lag oscillates). The defaults (1000 N/m, 20 N s/m) keep the legs
/// where they were, at the latched force, without exciting the platform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldLaw {
    /// Stiffness (N/m).
    pub stiffness: f64,
    /// Damping (N s/m).
    pub damping: f64,
}

impl Default for HoldLaw {
    fn default() -> Self {
        HoldLaw {
            stiffness: 1.0e3,
            damping: 20.0,
        }
    }
}

/// Simulation options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Plant step in real time (s): the plant is brought up to the wall
    /// clock at least this often.
    pub tick: f64,
    /// Stop after this long (s); `None`: until the bus closes.
    pub duration: Option<f64>,
    /// Hold law.
    pub hold: HoldLaw,
    /// Force limit of the plant's drives (N).
    pub force_limit: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            tick: 2e-4,
            duration: None,
            hold: HoldLaw::default(),
            force_limit: 1200.0,
        }
    }
}

/// What the simulation did.
#[derive(Debug, Clone, Default)]
pub struct SimReport {
    /// Simulated (= real) time (s).
    pub seconds: f64,
    /// Frames received.
    pub frames_in: u64,
    /// Frames sent.
    pub frames_out: u64,
    /// Frames for a drive that did not decode.
    pub decode_errors: u64,
    /// Drive-cycles spent holding while operational.
    pub hold_ticks: u64,
    /// Final leg lengths.
    pub lengths: [f64; 4],
}

struct Drive {
    node: DriveNode,
    hold_at: Option<(f64, f64)>,
}

/// Runs four drives (nodes 1..=4) around `legs` until `config.duration`
/// passes or `stop()` says so.
pub fn run_sim(
    bus: &mut dyn Transport,
    legs: &mut dyn Legs,
    config: &SimConfig,
    mut stop: impl FnMut() -> bool,
) -> Result<SimReport> {
    let mut drives: Vec<Drive> = (1..=4u8)
        .filter_map(NodeId::new)
        .map(|n| Drive {
            node: DriveNode::new(DriveConfig::new(n)),
            hold_at: None,
        })
        .collect();
    let mut report = SimReport::default();
    let epoch = Instant::now();
    let tick = Duration::from_secs_f64(config.tick.clamp(1e-5, 1e-2));
    let (mut lengths, _) = legs.sensors();
    let mut prev_lengths = lengths;
    let mut rates = [0.0f64; 4];
    let mut last_t = 0.0;
    let mut commands = [0.0f64; 4];
    loop {
        let t = epoch.elapsed().as_secs_f64();
        if config.duration.is_some_and(|d| t >= d) || stop() || !legs.healthy() {
            break;
        }
        let now_us = (t * 1e6) as u64;
        // Plant up to now, then the drives' commands for the next tick.
        legs.advance_to(t, &commands);
        let (l, forces) = legs.sensors();
        lengths = l;
        let dt = t - last_t;
        if dt > 0.0 {
            for i in 0..4 {
                let raw = (lengths[i] - prev_lengths[i]) / dt;
                rates[i] = 0.7 * rates[i] + 0.3 * raw;
            }
        }
        prev_lengths = lengths;
        last_t = t;
        let hold = legs.hold_forces();
        for (i, d) in drives.iter_mut().enumerate() {
            for f in d.node.poll::<CanFrame>(now_us) {
                bus.send(&f)?;
                report.frames_out += 1;
            }
            commands[i] = match d.node.command::<f64>() {
                DriveCommand::Force(f) => {
                    d.hold_at = None;
                    f
                }
                DriveCommand::Hold => {
                    let (l0, mut f0) = *d.hold_at.get_or_insert((lengths[i], forces[i]));
                    if let Some(h) = hold {
                        f0 = h[i];
                    }
                    report.hold_ticks += 1;
                    (f0 - config.hold.stiffness * (lengths[i] - l0)
                        - config.hold.damping * rates[i])
                        .clamp(-config.force_limit, config.force_limit)
                }
            };
        }
        // Frames until the next tick.
        let next = epoch + Duration::from_secs_f64(t) + tick;
        loop {
            let now = Instant::now();
            if now >= next {
                break;
            }
            match bus.recv(next - now)? {
                Some(Received::Frame(f)) => {
                    report.frames_in += 1;
                    let now_us = epoch.elapsed().as_micros() as u64;
                    for (i, d) in drives.iter_mut().enumerate() {
                        let sample = DriveSample {
                            position_m: lengths[i],
                            force_n: forces[i],
                        };
                        let r = d.node.on_frame(&f.frame, now_us, &sample);
                        if r.error.is_some() {
                            report.decode_errors += 1;
                        }
                        for g in &r.frames {
                            bus.send(g)?;
                            report.frames_out += 1;
                        }
                        // A new setpoint applies at once.
                        if let DriveCommand::Force(x) = d.node.command::<f64>() {
                            commands[i] = x;
                            d.hold_at = None;
                        }
                    }
                }
                Some(Received::Error(_, c)) => log::warn!("sim: {c}"),
                None => {}
            }
        }
    }
    report.seconds = epoch.elapsed().as_secs_f64();
    report.lengths = lengths;
    Ok(report)
}
