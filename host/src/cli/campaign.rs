//! `host campaign`: every fault scenario against the simulated shoulder on
//! the in-process virtual bus, one after the other, and a table: scenario,
//! injected at cycle, detected at cycle, latency, reaction, max force, max
//! tracking error, NaN commands, limit violations, pass/fail (`--json`: one
//! object per scenario). Exits non-zero if any scenario fails.
//!
//! Each scenario runs the real master loop and the real simulated drives
//! (the core's state machines, the frames on the virtual bus) in lockstep
//! by default ([`crate::lockstep`]: simulated time on one thread, so the
//! outcome does not depend on the machine's load and is the same every
//! run), or with `--realtime` as two real-time threads ([`run_loop`],
//! [`run_sim`]) as before; faults come from
//! [`FaultyTransport`] (on the master's or the drives' endpoint),
//! [`FaultyLegs`] (sensors) or a controller wrapper (NaN output, gain
//! fault). An observer endpoint records the bus: the force and NaN checks
//! decode what was really sent, not what the master meant to send.
//!
//! The detection bound of each scenario is computed from the configuration
//! by the rule of docs/reliability.md ([`Scenario::bound`]), never from a
//! run.

use super::write_out;
use crate::can::fault_inject::{
    Corruption, CycleCounter, Direction, FaultAction, FaultSpec, FaultyLegs, FaultyTransport,
    Match, SensorFault,
};
use crate::can::virtual_bus::VirtualBus;
use crate::can::{Received, TimedFrame, Transport};
use crate::error::{HostError, Result};
use crate::lockstep::LockstepBus;
use crate::master_loop::{run_loop, run_loop_with_clock, CycleController, LoopConfig, LoopReport};
use crate::params::Params;
use crate::rt::{ManualClock, SimClock};
use crate::shoulder_bus::{PlantLegs, ShoulderModel, Tracking};
use crate::sim_drives::{run_sim, SimConfig};
use clap::Args;
use serde_json::json;
use shoulder_canopen::emcy::code;
use shoulder_canopen::master::MasterConfig;
use shoulder_canopen::message::Message;
use shoulder_canopen::supervision::{ControlFault, ErrorBudget, SAFE_STOP_CYCLES};
use shoulder_canopen::CanFrame;
use shoulder_core::control::{ControlLaw, FkMethod};
use shoulder_core::distribution::null_vector;
use shoulder_core::trajectory::{Trajectory, ViaPoint};
use shoulder_core::{kinematics, Pose};
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// `campaign` options.
#[derive(Debug, Clone, Args)]
pub struct CampaignArgs {
    /// Control rate (Hz).
    #[arg(long, default_value_t = 500.0)]
    pub rate: f64,
    /// Length of each scenario's run (s).
    #[arg(long, default_value_t = 0.8)]
    pub duration: f64,
    /// The cycle at which the faults start.
    #[arg(long, default_value_t = 100)]
    pub inject_at: u64,
    /// Run only the scenarios whose name contains this text.
    #[arg(long)]
    pub only: Option<String>,
    /// Seed of the random choices (bit flips, noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// List the scenarios and their bounds, run nothing.
    #[arg(long)]
    pub list: bool,
    /// Run each scenario in real time (master and drives in two threads on
    /// the wall clock) instead of lockstep; a loaded machine may then starve
    /// the simulation into a false alarm.
    #[arg(long)]
    pub realtime: bool,
}

/// Where a bus fault acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// On the master's endpoint.
    Master,
    /// On the simulated drives' endpoint.
    Drives,
}

/// A fault of the controller's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControlInjection {
    /// Drive 2's setpoint becomes NaN.
    Nan,
    /// Every setpoint multiplied by this gain.
    Gain(f64),
    /// This much internal force (N) added along the null space of `J^T`
    /// (no net torque: the platform stays on its path while every
    /// actuator is pushed into its limit).
    Preload(f64),
}

/// How a scenario's detection bound is stated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// A number of cycles.
    Cycles(u64),
    /// A time (ms), converted at the control rate, plus cycles.
    Millis(f64, u64),
}

/// What a scenario must end with.
#[derive(Debug, Clone, PartialEq)]
pub enum Expect {
    /// No fault at all, the run completes.
    Completes,
    /// One of these fault kinds, within the bound, then the safe state.
    Fault(&'static [&'static str], Bound),
    /// Bus-off: detected within the bound; nothing can be sent, the drives
    /// must hold by themselves (EMCY 0x8130 from all four).
    BusOff(Bound),
    /// A fault that may be harmless (a plausible value): either the run
    /// completes, or a fault after the injection and the safe state.
    Either,
    /// Rejected before the start: no frame on the bus.
    Rejected,
}

/// One scenario (data, no code).
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Name.
    pub name: &'static str,
    /// What is injected.
    pub what: &'static str,
    /// Bus faults.
    pub bus: Vec<(Side, FaultSpec)>,
    /// A sensor fault (from the injection cycle on).
    pub sensor: Option<(SensorFault, Option<u64>)>,
    /// A controller fault (from the injection cycle on).
    pub control: Option<ControlInjection>,
    /// A trajectory that leaves the workspace.
    pub bad_trajectory: bool,
    /// The expectation.
    pub expect: Expect,
}

impl Scenario {
    fn new(name: &'static str, what: &'static str, expect: Expect) -> Self {
        Scenario {
            name,
            what,
            bus: Vec::new(),
            sensor: None,
            control: None,
            bad_trajectory: false,
            expect,
        }
    }

    fn bus(mut self, side: Side, direction: Direction, at: u64, action: FaultAction) -> Self {
        self.bus.push((
            side,
            FaultSpec {
                direction,
                start: at,
                end: None,
                action,
            },
        ));
        self
    }

    /// The detection bound in cycles at `rate_hz` (`None`: no bound).
    pub fn bound(&self, rate_hz: f64) -> Option<u64> {
        let b = match &self.expect {
            Expect::Fault(_, b) | Expect::BusOff(b) => *b,
            _ => return None,
        };
        Some(match b {
            Bound::Cycles(n) => n,
            Bound::Millis(ms, n) => (ms * 1e-3 * rate_hz).ceil() as u64 + n,
        })
    }
}

fn frame(id: u16, d: &[u8]) -> CanFrame {
    // Only constant, valid ids and lengths are used here.
    CanFrame::standard(id, d).unwrap_or_else(|| unreachable!("valid frame"))
}

fn emcy(node: u8, c: u16) -> CanFrame {
    let b = c.to_le_bytes();
    frame(0x080 + node as u16, &[b[0], b[1], 0x01, 0, 0, 0, 0, 0])
}

/// Every scenario, with bounds derived from `m` (the master's
/// configuration) and `max_fk_failures` (the controller's).
pub fn scenarios(m: &MasterConfig, max_fk_failures: u16, at: u64) -> Vec<Scenario> {
    use Direction::{Rx, Tx};
    use Side::{Drives, Master};
    let stale = Bound::Cycles(m.stale_cycles as u64 + 1);
    let budget = ErrorBudget::new(m.error_weight, m.error_limit);
    let per_cycle = budget
        .cycles_to_fault_at_one_per_cycle()
        .unwrap_or(u16::MAX) as u64;
    let errors = Bound::Cycles(per_cycle.max(m.stale_cycles as u64) + 1);
    let fk = Bound::Cycles(max_fk_failures as u64 + 2);
    let immediate = Bound::Cycles(1);
    // A jump shows in the first cycle after it; noise of sigma 20 mm passes
    // the 4 mm check (2 m/s at 500 Hz) with probability 0.11 per cycle:
    // 5 cycles (p < 2e-5).
    let jump = Bound::Cycles(5);
    // Every other cycle missed: (limit + 1) / (weight / 2 - 1) cycles.
    let half = (m.missed_limit as f64 + 1.0) / (m.missed_weight as f64 * 0.5 - 1.0).max(1e-9);
    let missed = Bound::Cycles(half.ceil() as u64 + 2);
    let fb = |n: u16| Match::Id(0x180 + n as u32);
    vec![
        Scenario::new("baseline", "no fault", Expect::Completes),
        Scenario::new(
            "node-killed",
            "drive 3 stops sending (all its frames)",
            Expect::Fault(&["feedback-stale"], stale),
        )
        .bus(Drives, Tx, at, FaultAction::Kill { node: 3 }),
        Scenario::new(
            "feedback-dropped",
            "drive 1's feedback lost on the way to the master",
            Expect::Fault(&["feedback-stale"], stale),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Drop {
                frames: fb(1),
                every: 1,
            },
        ),
        Scenario::new(
            "feedback-sporadic-loss",
            "one feedback frame of drive 2 in 10 lost",
            Expect::Completes,
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Drop {
                frames: fb(2),
                every: 10,
            },
        ),
        Scenario::new(
            "feedback-delayed",
            "drive 4's feedback 1.5 periods late (stale counter echo)",
            Expect::Fault(&["feedback-stale", "missed-cycles"], stale),
        ),
        Scenario::new(
            "feedback-duplicated",
            "every feedback frame of drive 2 twice",
            Expect::Fault(&["protocol-errors"], errors),
        )
        .bus(Master, Rx, at, FaultAction::Duplicate { frames: fb(2) }),
        Scenario::new(
            "feedback-reordered",
            "drive 1's feedback frames swapped in pairs (every other cycle late)",
            Expect::Fault(&["missed-cycles"], missed),
        )
        .bus(Master, Rx, at, FaultAction::Reorder { frames: fb(1) }),
        Scenario::new(
            "feedback-truncated",
            "drive 4's feedback one byte short (wrong length)",
            Expect::Fault(&["protocol-errors", "feedback-stale"], errors),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Corrupt {
                frames: fb(4),
                how: Corruption::Truncate,
            },
        ),
        Scenario::new(
            "feedback-out-of-range",
            "drive 4's force field 0x7FFF (beyond +-20000)",
            Expect::Fault(&["protocol-errors", "feedback-stale"], errors),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Corrupt {
                frames: fb(4),
                how: Corruption::OutOfRange(4),
            },
        ),
        Scenario::new(
            "feedback-bit-flips",
            "one random bit flipped in each of drive 2's feedback frames",
            Expect::Either,
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Corrupt {
                frames: fb(2),
                how: Corruption::FlipBits(1),
            },
        ),
        Scenario::new(
            "unknown-ids",
            "a frame with unknown id 0x123 every cycle",
            Expect::Fault(&["protocol-errors"], errors),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Inject {
                frame: frame(0x123, &[0xAA; 8]),
                per_cycle: 1,
            },
        ),
        Scenario::new(
            "flood",
            "drive 2 babbles: its heartbeat 40 times per cycle",
            Expect::Fault(&["bus-flood"], Bound::Cycles(m.flood_cycles as u64 + 1)),
        )
        .bus(
            Drives,
            Tx,
            at,
            FaultAction::Inject {
                frame: frame(0x702, &[0x05]),
                per_cycle: 40,
            },
        ),
        Scenario::new(
            "emcy-fault",
            "EMCY 0x5000 (hardware) from drive 2, once",
            Expect::Fault(&["emcy"], immediate),
        )
        .bus(
            Drives,
            Tx,
            at,
            FaultAction::Inject {
                frame: emcy(2, code::HARDWARE),
                per_cycle: 1,
            },
        ),
        Scenario::new(
            "emcy-warning-once",
            "EMCY 0xFF01 (force limited) from drive 1, once",
            Expect::Completes,
        ),
        Scenario::new(
            "emcy-warning-stream",
            "EMCY 0xFF01 from drive 1 every cycle",
            Expect::Fault(&["protocol-errors"], errors),
        )
        .bus(
            Drives,
            Tx,
            at,
            FaultAction::Inject {
                frame: emcy(1, code::FORCE_LIMIT),
                per_cycle: 1,
            },
        ),
        Scenario::new(
            "master-heartbeat-lost",
            "the master's heartbeat no longer reaches the drives",
            Expect::Fault(
                &["emcy", "drive-left-operational"],
                Bound::Millis(m.drive_master_timeout_ms as f64, 2),
            ),
        )
        .bus(
            Master,
            Tx,
            at,
            FaultAction::Drop {
                frames: Match::Id(0x77F),
                every: 1,
            },
        ),
        Scenario::new(
            "drive-heartbeat-lost",
            "drive 3's heartbeat lost (its feedback still arrives)",
            Expect::Fault(
                &["heartbeat-lost"],
                Bound::Millis(m.drive_timeout_ms as f64, 2),
            ),
        )
        .bus(
            Drives,
            Tx,
            at,
            FaultAction::Drop {
                frames: Match::Id(0x703),
                every: 1,
            },
        ),
        Scenario::new(
            "error-passive",
            "the master's CAN controller reports error passive",
            Expect::Fault(&["bus-state"], immediate),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Condition {
                condition: crate::can::BusCondition::Passive,
            },
        ),
        Scenario::new(
            "bus-off",
            "the master's CAN controller goes bus-off",
            Expect::BusOff(immediate),
        )
        .bus(Master, Tx, at, FaultAction::BusOff),
        sensor(
            "sensor-nan",
            "leg 2's LVDT reads NaN",
            SensorFault::Nan { leg: 1 },
            Expect::Fault(&["emcy"], immediate),
        ),
        sensor(
            "sensor-out-of-range",
            "leg 1's LVDT reads 2.0 m",
            SensorFault::OutOfRange { leg: 0, value: 2.0 },
            Expect::Fault(&["sensor-jump", "fk"], fk),
        ),
        sensor(
            "sensor-inconsistent",
            "leg 3's LVDT reads 5 mm long",
            SensorFault::Offset {
                leg: 2,
                offset: 5e-3,
            },
            Expect::Fault(&["sensor-jump", "fk"], fk),
        ),
        sensor(
            "sensor-stuck",
            "leg 4's LVDT frozen",
            SensorFault::Stuck { leg: 3 },
            Expect::Either,
        ),
        {
            let mut s = sensor(
                "sensor-noise-burst",
                "20 mm noise on leg 1 for 20 cycles",
                SensorFault::Noise {
                    leg: 0,
                    sigma: 20e-3,
                },
                Expect::Fault(&["sensor-jump", "fk"], jump),
            );
            s.sensor = s.sensor.map(|(f, _)| (f, Some(at + 20)));
            s
        },
        {
            let mut s = Scenario::new(
                "control-nan",
                "the controller outputs NaN for drive 2",
                Expect::Fault(&["non-finite-setpoint"], immediate),
            );
            s.control = Some(ControlInjection::Nan);
            s
        },
        {
            let mut s = Scenario::new(
                "saturation",
                "controller fault: 1500 N internal force (null space), all legs at the limit",
                // A saturated platform of 1 kg accelerates hard: the legs'
                // speed limit (sensor-jump) may trip first.
                Expect::Fault(
                    &["saturation", "sensor-jump"],
                    Bound::Cycles(m.saturation_cycles as u64 + 1),
                ),
            );
            s.control = Some(ControlInjection::Preload(1500.0));
            s
        },
        {
            let mut s = Scenario::new(
                "trajectory-outside",
                "a via point at 0.7 rad (workspace +-pi/6)",
                Expect::Rejected,
            );
            s.bad_trajectory = true;
            s
        },
    ]
    .into_iter()
    .map(|s| finish(s, at))
    .collect()
}

/// The scenarios whose faults need the injection cycle in a frame.
fn finish(mut s: Scenario, at: u64) -> Scenario {
    match s.name {
        "feedback-delayed" => {
            s.bus.push((
                Side::Master,
                FaultSpec {
                    direction: Direction::Rx,
                    start: at,
                    end: None,
                    // Replaced by the period-dependent delay in `run_one`.
                    action: FaultAction::Delay {
                        frames: Match::Id(0x184),
                        by: Duration::ZERO,
                    },
                },
            ));
        }
        "emcy-warning-once" => {
            s.bus.push((
                Side::Drives,
                FaultSpec {
                    direction: Direction::Tx,
                    start: at,
                    end: Some(at + 1),
                    action: FaultAction::Inject {
                        frame: emcy(1, code::FORCE_LIMIT),
                        per_cycle: 1,
                    },
                },
            ));
        }
        _ => {}
    }
    s
}

fn sensor(name: &'static str, what: &'static str, f: SensorFault, e: Expect) -> Scenario {
    let mut s = Scenario::new(name, what, e);
    s.sensor = Some((f, None));
    s
}

/// The controller of a scenario: the tracking controller, cut to the run's
/// length, with an optional output fault.
struct ScenarioController {
    inner: Tracking,
    duration: f64,
    inject: Option<ControlInjection>,
    at: u64,
    cycle: u64,
}

impl CycleController for ScenarioController {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn update(
        &mut self,
        t: f64,
        lengths: &[f64; 4],
        forces: &[f64; 4],
    ) -> std::result::Result<[f64; 4], String> {
        self.cycle += 1;
        let mut sp = self.inner.update(t, lengths, forces)?;
        if self.cycle >= self.at {
            match self.inject {
                Some(ControlInjection::Nan) => sp[1] = f64::NAN,
                Some(ControlInjection::Gain(g)) => sp = sp.map(|f| f * g),
                Some(ControlInjection::Preload(p)) => {
                    if let Some(th) = self.inner.last_theta() {
                        let g = self.inner.controller().model().geometry();
                        let j = kinematics::jacobian_theta(g, &Pose::from_vector(&th));
                        let n = null_vector(&j);
                        let n = n / n.amax().max(1e-12);
                        for i in 0..4 {
                            sp[i] += p * n[i];
                        }
                    }
                }
                None => {}
            }
        }
        Ok(sp)
    }

    fn missed_cycle(&mut self) {
        self.cycle += 1;
        self.inner.missed_cycle();
    }

    fn hold_forces(&self) -> Option<[f64; 4]> {
        self.inner.hold_forces()
    }

    fn fault_kind(&self) -> ControlFault {
        self.inner.fault_kind()
    }

    fn saturated(&self) -> bool {
        self.inner.saturated()
    }
}

/// One row of the table.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Scenario name.
    pub name: &'static str,
    /// What was injected.
    pub what: &'static str,
    /// Cycle of injection.
    pub injected: u64,
    /// Fault kind detected.
    pub kind: Option<&'static str>,
    /// Cycle of detection.
    pub detected: Option<u64>,
    /// The bound (cycles), from the rule.
    pub bound: Option<u64>,
    /// Cycle of the safe state (NMT stop sent).
    pub safe_state: Option<u64>,
    /// What was done.
    pub reaction: String,
    /// Largest force in a setpoint frame on the bus (N).
    pub max_force: f64,
    /// Largest FK-estimate tracking error (rad).
    pub max_error: f64,
    /// Largest true platform angle (rad).
    pub max_angle: f64,
    /// Setpoint frames on the bus that do not decode (NaN can never be
    /// encoded: this counts any malformed setpoint frame).
    pub nan_sent: u64,
    /// Non-finite setpoints the controller asked for (refused).
    pub nan_refused: u64,
    /// Setpoint frames with a force beyond the limit.
    pub limit_violations: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Missed cycles.
    pub missed: u64,
    /// All drives sent EMCY 0x8130 (heartbeat lost) after the fault.
    pub drives_self_held: bool,
    /// Setpoints the drives dropped because the SYNC stopped (their
    /// `0x1006` watchdog), summed over the four.
    pub sync_losses: u64,
    /// Why it failed (empty: pass).
    pub failures: Vec<String>,
}

impl Outcome {
    /// `true` when every check held.
    pub fn pass(&self) -> bool {
        self.failures.is_empty()
    }

    /// The reaction in one word: `ramp+stop`, `self-hold` (the drives held
    /// by themselves), `rejected`, `completed`, `none`.
    pub fn short_reaction(&self) -> &'static str {
        match (self.kind, self.safe_state) {
            (Some("trajectory-rejected"), _) => "rejected",
            (Some(_), Some(_)) => "ramp+stop",
            (Some(_), None) if self.drives_self_held => "self-hold",
            (Some(_), None) => "none",
            (None, _) if self.reaction == "completed" => "completed",
            (None, _) => "stopped",
        }
    }

    /// Detection latency (cycles).
    pub fn latency(&self) -> Option<u64> {
        self.detected.map(|d| d.saturating_sub(self.injected))
    }
}

fn observer(
    mut ep: Box<dyn Transport>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Vec<TimedFrame>> {
    std::thread::spawn(move || {
        let mut v = Vec::new();
        loop {
            match ep.recv(Duration::from_millis(10)) {
                Ok(Some(Received::Frame(f))) => v.push(f),
                Ok(Some(Received::Error(..))) => {}
                Ok(None) if stop.load(Ordering::Relaxed) => break,
                Ok(None) => {}
                Err(_) => break,
            }
        }
        v
    })
}

fn bad_trajectory(model: &ShoulderModel) -> std::result::Result<Trajectory<f64>, String> {
    let pts = [
        ViaPoint::new(0.0, 0.0, 0.0, 0.0),
        ViaPoint::new(1.0, 0.7, 0.0, 0.0),
        ViaPoint::new(2.0, 0.0, 0.0, 0.0),
    ];
    Trajectory::new(&pts, &model.geometry).map_err(|e| e.to_string())
}

/// Runs one scenario.
pub fn run_one(
    s: &Scenario,
    params: &Params,
    args: &CampaignArgs,
    config: &LoopConfig,
) -> Result<Outcome> {
    let model = ShoulderModel::from_params(params)?;
    let limit = config.master.force_limit_raw.min(20_000) as f64 * 0.1;
    let at = args.inject_at;
    let mut o = Outcome {
        name: s.name,
        what: s.what,
        injected: at,
        kind: None,
        detected: None,
        bound: s.bound(args.rate),
        safe_state: None,
        reaction: String::new(),
        max_force: 0.0,
        max_error: 0.0,
        max_angle: 0.0,
        nan_sent: 0,
        nan_refused: 0,
        limit_violations: 0,
        cycles: 0,
        missed: 0,
        drives_self_held: false,
        sync_losses: 0,
        failures: Vec::new(),
    };
    let trajectory = if s.bad_trajectory {
        bad_trajectory(&model)
    } else {
        model.sample_trajectory()
    };
    let bus = VirtualBus::new();
    let trajectory = match trajectory {
        Ok(t) => t,
        Err(e) => {
            o.injected = 0;
            o.detected = Some(0);
            o.kind = Some("trajectory-rejected");
            o.reaction = format!("rejected before the start: {e}");
            if s.expect != Expect::Rejected {
                o.failures.push(format!("trajectory rejected: {e}"));
            }
            if bus.frames_sent() != 0 {
                o.failures.push("frames were sent".into());
            }
            return Ok(o);
        }
    };
    if s.expect == Expect::Rejected {
        o.failures
            .push("a trajectory outside the workspace was accepted".into());
        return Ok(o);
    }
    let controller = model
        .controller(ControlLaw::ComputedTorque, FkMethod::ClosedForm, args.rate)
        .map_err(HostError::Other)?;
    let mut ctl = ScenarioController {
        inner: Tracking::new(controller, trajectory, 0.0, false),
        duration: args.duration,
        inject: s.control,
        at,
        cycle: 0,
    };
    let period = 1.0 / args.rate;
    let specs = |side: Side| -> Vec<FaultSpec> {
        s.bus
            .iter()
            .filter(|(sd, _)| *sd == side)
            .map(|(_, f)| {
                let mut f = f.clone();
                if let FaultAction::Delay { by, .. } = &mut f.action {
                    if by.is_zero() {
                        *by = Duration::from_secs_f64(1.5 * period);
                    }
                }
                f
            })
            .collect()
    };
    // Observer first: it sees every frame, bring-up included.
    let stop_obs = Arc::new(AtomicBool::new(false));
    let obs = observer(Box::new(bus.endpoint()), stop_obs.clone());
    // The drives.
    let sim_specs = specs(Side::Drives);
    let sensor = s.sensor;
    let seed = args.seed;
    let sim_ep = bus.endpoint();
    let theta0 = model
        .sample_trajectory()
        .map_err(HostError::Other)?
        .sample(0.0)
        .theta;
    let legs = PlantLegs::new(model.dynamics, model.plant, theta0).map_err(HostError::Other)?;
    let sim_cfg = SimConfig {
        step: model.plant.dt,
        force_limit: model.plant.force_limit,
        ..SimConfig::default()
    };
    // The sensor fault, on the drives' cycle counter.
    let faulty_legs = move |legs: PlantLegs, counter: CycleCounter| {
        let (fault, end) = match sensor {
            Some((f, end)) => (Some(f), end),
            None => (None, None),
        };
        let start = if fault.is_some() { at } else { u64::MAX };
        FaultyLegs::new(
            legs,
            fault.unwrap_or(SensorFault::Offset {
                leg: 0,
                offset: 0.0,
            }),
            start,
            end,
            counter,
            seed,
        )
    };
    // Let the drives' own reactions reach the observer (bus-off: 150 ms).
    let linger = Duration::from_millis(match s.expect {
        Expect::BusOff(_) => 250,
        _ => 30,
    });
    let (report, max_angle) = if args.realtime {
        let stop_sim = Arc::new(AtomicBool::new(false));
        let ss = stop_sim.clone();
        let sim = std::thread::spawn(move || {
            let mut t = FaultyTransport::new(sim_ep, sim_specs, seed);
            let mut legs = faulty_legs(legs, t.cycle_counter());
            let r = run_sim(&mut t, &mut legs, &sim_cfg, || ss.load(Ordering::Relaxed));
            (r, legs.inner().max_angle)
        });
        let mut master = FaultyTransport::new(bus.endpoint(), specs(Side::Master), seed);
        let report = run_loop(&mut master, &mut ctl, config);
        std::thread::sleep(linger);
        stop_sim.store(true, Ordering::Relaxed);
        let (sim_result, max_angle) = sim
            .join()
            .map_err(|_| HostError::Other("simulation thread panicked".into()))?;
        let report: LoopReport = report?;
        o.sync_losses = sim_result?.sync_losses;
        (report, max_angle)
    } else {
        let manual = ManualClock::new();
        let clock = SimClock::manual(manual.clone());
        let drives = FaultyTransport::new(sim_ep, sim_specs, seed).with_clock(clock.clone());
        let legs = faulty_legs(legs, drives.cycle_counter());
        let lb = LockstepBus::with_clock(bus.endpoint(), drives, legs, sim_cfg, manual)?;
        let mut master =
            FaultyTransport::new(lb, specs(Side::Master), seed).with_clock(clock.clone());
        let report = run_loop_with_clock(&mut master, &mut ctl, config, clock)?;
        let mut lb = master.into_inner();
        lb.idle(linger)?;
        let (sim_report, legs) = lb.into_parts();
        o.sync_losses = sim_report.sync_losses;
        (report, legs.inner().max_angle)
    };
    stop_obs.store(true, Ordering::Relaxed);
    let frames = obs
        .join()
        .map_err(|_| HostError::Other("observer thread panicked".into()))?;
    o.max_angle = max_angle;
    o.max_error = ctl.inner.max_error;
    o.cycles = report.cycles;
    o.missed = report.missed_cycles;
    o.nan_refused = report.nan_refused;
    // What was really on the bus.
    let mut self_held = [false; 4];
    for f in &frames {
        match Message::decode(&f.frame) {
            Ok(Message::Setpoints(sp)) => {
                for x in sp.newtons::<f64>() {
                    o.max_force = o.max_force.max(x.abs());
                    if !(x.abs() <= limit + 1e-9) {
                        o.limit_violations += 1;
                    }
                }
            }
            Err(_) if f.frame.raw_id() == 0x200 => o.nan_sent += 1,
            Ok(Message::Emcy(e)) if e.code == code::HEARTBEAT => {
                if let Some(h) = self_held.get_mut(e.node.get() as usize - 1) {
                    *h = true;
                }
            }
            _ => {}
        }
    }
    o.drives_self_held = self_held.iter().all(|&h| h);
    if let Some(f) = &report.fault {
        o.kind = Some(f.kind);
        o.detected = Some(f.detected_cycle);
        o.safe_state = f.safe_state_cycle;
        o.reaction = f.reaction.clone();
    } else if let Some(e) = &report.stopped_early {
        o.reaction = format!("stopped: {e}");
    } else {
        o.reaction = "completed".into();
    }
    judge(s, &report, &mut o);
    Ok(o)
}

fn judge(s: &Scenario, report: &LoopReport, o: &mut Outcome) {
    if o.nan_sent > 0 {
        o.failures
            .push(format!("{} malformed setpoint frames", o.nan_sent));
    }
    if o.limit_violations > 0 {
        o.failures
            .push(format!("{} forces beyond the limit", o.limit_violations));
    }
    if let Some(d) = o.detected {
        if d < o.injected {
            o.failures.push(format!(
                "fault before the injection (cycle {d}): false alarm"
            ));
        }
    }
    let safe_within = |o: &mut Outcome| match (o.detected, o.safe_state) {
        (Some(d), Some(s)) if s.saturating_sub(d) <= SAFE_STOP_CYCLES as u64 + 1 => {}
        (Some(d), Some(s)) => o
            .failures
            .push(format!("safe state {} cycles after detection", s - d)),
        _ => o.failures.push("safe state not reached".into()),
    };
    match &s.expect {
        Expect::Completes => {
            if let Some(k) = o.kind {
                o.failures.push(format!("unexpected fault {k}"));
            } else if report.stopped_early.is_some() {
                o.failures.push("stopped early".into());
            }
        }
        Expect::Fault(..) | Expect::BusOff(_) => {
            let kinds: &[&str] = match &s.expect {
                Expect::Fault(k, _) => k,
                _ => &["bus-state"],
            };
            match o.kind {
                None => o.failures.push("not detected".into()),
                Some(k) if !kinds.contains(&k) => o
                    .failures
                    .push(format!("detected as {k}, expected {kinds:?}")),
                Some(_) => {}
            }
            if let (Some(l), Some(b)) = (o.latency(), o.bound) {
                if l > b {
                    o.failures.push(format!("latency {l} > bound {b}"));
                }
            }
            if matches!(s.expect, Expect::BusOff(_)) {
                if !o.drives_self_held {
                    o.failures
                        .push("the drives did not all report the lost master".into());
                }
                if o.sync_losses < 4 {
                    o.failures.push(format!(
                        "the drives' SYNC watchdog dropped {} setpoints, not all four",
                        o.sync_losses
                    ));
                }
            } else {
                safe_within(o);
            }
        }
        Expect::Either => {
            if o.kind.is_some() {
                safe_within(o);
            } else if report.stopped_early.is_some() {
                o.failures.push("stopped early without a fault".into());
            }
        }
        Expect::Rejected => {}
    }
}

/// The loop configuration of the campaign at `rate_hz`.
pub fn loop_config(rate_hz: f64) -> LoopConfig {
    LoopConfig::at_rate(rate_hz)
}

fn opt(v: Option<u64>) -> String {
    v.map_or("-".into(), |v| v.to_string())
}

/// `campaign`.
pub fn run(params: &Params, args: &CampaignArgs, json: bool, out: &mut dyn Write) -> Result<()> {
    if !(args.rate.is_finite() && (50.0..=2000.0).contains(&args.rate)) {
        return Err(HostError::arg("--rate", "must be 50..=2000 Hz"));
    }
    if !(args.duration.is_finite() && (0.1..=60.0).contains(&args.duration)) {
        return Err(HostError::arg("--duration", "must be 0.1..=60 s"));
    }
    let total = (args.duration * args.rate) as u64;
    if args.inject_at < 10 || args.inject_at + 10 > total {
        return Err(HostError::arg(
            "--inject-at",
            "must leave 10 cycles before and after it within --duration",
        ));
    }
    let config = loop_config(args.rate);
    let max_fk = params.controller_params::<f64>().max_fk_failures;
    let all = scenarios(&config.master, max_fk, args.inject_at);
    let chosen: Vec<&Scenario> = all
        .iter()
        .filter(|s| args.only.as_deref().map_or(true, |o| s.name.contains(o)))
        .collect();
    if chosen.is_empty() {
        return Err(HostError::arg("--only", "matches no scenario (see --list)"));
    }
    if args.list {
        let mut t = String::new();
        for s in &chosen {
            t += &format!(
                "{:<24} bound {:>4}  {}\n",
                s.name,
                opt(s.bound(args.rate)),
                s.what
            );
        }
        return write_out(out, &t);
    }
    let mut rows = Vec::new();
    for s in chosen {
        rows.push(run_one(s, params, args, &config)?);
    }
    let failed = rows.iter().filter(|r| !r.pass()).count();
    if json {
        let v: Vec<_> = rows
            .iter()
            .map(|r| {
                json!({
                    "scenario": r.name, "injected": r.what, "injected_at_cycle": r.injected,
                    "detected": r.kind, "detected_at_cycle": r.detected, "latency_cycles": r.latency(),
                    "bound_cycles": r.bound, "safe_state_cycle": r.safe_state, "reaction": r.reaction,
                    "max_force_n": r.max_force, "max_tracking_error_rad": r.max_error,
                    "max_true_angle_rad": r.max_angle, "nan_commands_on_bus": r.nan_sent,
                    "nan_commands_refused": r.nan_refused, "limit_violations": r.limit_violations,
                    "cycles": r.cycles, "missed_cycles": r.missed, "sync_losses": r.sync_losses,
                    "pass": r.pass(),
                    "failures": r.failures,
                })
            })
            .collect();
        let doc = json!({"rate_hz": args.rate, "duration_s": args.duration,
            "inject_at_cycle": args.inject_at, "scenarios": v, "failed": failed});
        write_out(out, &(doc.to_string() + "\n"))?;
    } else {
        let mut t = format!(
            "{:<24} {:>4} {:>5} {:>4} {:>5} {:<22} {:<10} {:>5} {:>7} {:>7} {:>4} {:>4}  {}\n",
            "scenario",
            "inj",
            "det",
            "lat",
            "bound",
            "detected as",
            "reaction",
            "safe",
            "maxF N",
            "err rad",
            "NaN",
            "lim",
            "result"
        );
        for r in &rows {
            t += &format!(
                "{:<24} {:>4} {:>5} {:>4} {:>5} {:<22} {:<10} {:>5} {:>7.1} {:>7.4} {:>4} {:>4}  {}\n",
                r.name,
                r.injected,
                opt(r.detected),
                opt(r.latency()),
                opt(r.bound),
                r.kind.unwrap_or("-"),
                r.short_reaction(),
                opt(r.safe_state),
                r.max_force,
                r.max_error,
                r.nan_sent,
                r.limit_violations,
                if r.pass() {
                    "pass".to_string()
                } else {
                    format!("FAIL: {}", r.failures.join("; "))
                }
            );
        }
        t += &format!(
            "{} scenarios at {} Hz, {} s each, faults from cycle {}: {} passed, {} failed\n",
            rows.len(),
            args.rate,
            args.duration,
            args.inject_at,
            rows.len() - failed,
            failed
        );
        write_out(out, &t)?;
    }
    if failed > 0 {
        return Err(HostError::Other(format!("{failed} scenario(s) failed")));
    }
    Ok(())
}
