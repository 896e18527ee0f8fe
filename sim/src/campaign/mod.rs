//! The fault campaign: every fault scenario against the simulated shoulder
//! on the in-process virtual bus, one after the other, each judged into an
//! [`Outcome`] (injected at cycle, detected at cycle, latency, reaction, max
//! force, max tracking error, NaN commands, limit violations, pass/fail).
//! `host campaign` prints the table.
//!
//! Each scenario runs the real master loop and the real simulated drives
//! (the core's state machines, the frames on the virtual bus) in lockstep
//! by default ([`crate::lockstep`]: simulated time on one thread, so the
//! outcome does not depend on the machine's load and is the same every
//! run), or with `--realtime` as two real-time threads ([`shoulder_bus::master_loop::run_loop`],
//! [`crate::drives::run_sim`]) as before; faults come from
//! [`crate::fault_inject::FaultyTransport`] (on the master's or the drives' endpoint),
//! [`crate::fault_inject::FaultyLegs`] (sensors) or a controller wrapper (NaN output, gain
//! fault). An observer endpoint records the bus: the force and NaN checks
//! decode what was really sent, not what the master meant to send.
//!
//! The detection bound of each scenario is computed from the configuration
//! by the rule of docs/reliability.md ([`Scenario::bound`]), never from a
//! run.

mod judge;
mod run;
mod scenarios;

pub use run::{loop_config, run_one};
pub use scenarios::{scenarios, SECOND_SENDER_MS};

use crate::fault_inject::{Direction, FaultAction, FaultSpec, SensorFault};

/// How a campaign runs its scenarios.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CampaignSettings {
    /// Control rate (Hz).
    pub rate: f64,
    /// Length of each scenario's run (s).
    pub duration: f64,
    /// The cycle at which the faults start.
    pub inject_at: u64,
    /// Seed of the random choices (bit flips, noise).
    pub seed: u64,
    /// Real time (two threads on the wall clock) instead of lockstep.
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
    /// One of these fault kinds (no latency bound: e.g. a slowly diverging
    /// open loop), then the safe state.
    FaultUnbounded(&'static [&'static str]),
}

/// Which trajectory a scenario tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrajectoryChoice {
    /// The sample trajectory.
    Sample,
    /// A via point at 0.7 rad: rejected before the start.
    Outside,
    /// Inside the workspace, far too fast to follow (0.4 rad in 40 ms).
    TooFast,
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
    /// The trajectory.
    pub trajectory: TrajectoryChoice,
    /// A change to the parameter file (e.g. gains 0).
    pub params: Option<fn(&mut shoulder_params::Params)>,
    /// The run's length (s) instead of the campaign's.
    pub duration: Option<f64>,
    /// The least run length (s) this scenario needs (a read-back round),
    /// if longer than the campaign's `--duration`.
    pub min_duration: Option<f64>,
    /// The expectation.
    pub expect: Expect,
}

impl Scenario {
    pub(crate) fn new(name: &'static str, what: &'static str, expect: Expect) -> Self {
        Scenario {
            name,
            what,
            bus: Vec::new(),
            sensor: None,
            control: None,
            trajectory: TrajectoryChoice::Sample,
            params: None,
            duration: None,
            min_duration: None,
            expect,
        }
    }

    pub(crate) fn bus(
        mut self,
        side: Side,
        direction: Direction,
        at: u64,
        action: FaultAction,
    ) -> Self {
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
    /// Largest true platform angle (rad), the stop included.
    pub max_angle: f64,
    /// The platform must stay within this (rad): the workspace limit plus
    /// `[supervision] stop_margin`.
    pub stop_limit: f64,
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
