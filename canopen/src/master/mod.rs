//! The master (NMT master, SYNC producer, SDO client): bring-up of the
//! drives, cyclic exchange, shutdown.
//!
//! Sans-I/O like [`super::drive::DriveNode`]: call [`Master::poll`] at least
//! every millisecond and [`Master::on_frame`] for every received frame, and
//! send what they return. The application drives the cycle: in
//! [`Phase::Operational`] it calls [`Master::sync`] at the control rate, waits
//! for [`Master::cycle_complete`] (all four feedback TPDOs of this SYNC), and
//! answers with [`Master::setpoints`].
//!
//! Bring-up ([`Master::begin`]):
//! 1. *Booting*: NMT reset communication to all; wait for the boot-up
//!    message of every drive ([`MasterConfig::boot_timeout_ms`]).
//! 2. *Configuring*: per drive, expedited SDO: read the identity (vendor,
//!    product, serial), read and check the PDO scales (`0x2001`), write the
//!    heartbeat period (`0x1017`), the master-heartbeat consumer time
//!    (`0x1016:01`), the force limit (`0x2000`) and the communication cycle
//!    period (`0x1006`), the init SDOs, and for a drive with a
//!    [`DriveSetup::tpdo`] the CiA 301 re-mapping of its TPDO1, read back
//!    ([`MasterFault::PdoMismatch`]). One request at a time,
//!    each with [`MasterConfig::sdo_timeout_ms`].
//! 3. *Starting*: NMT start to all; wait for every drive's Operational
//!    heartbeat.
//! 4. *Operational*: cyclic exchange, supervised (docs/reliability.md has
//!    the full table). Each of these is a [`MasterFault`]:
//!    - a drive's heartbeat missing for [`MasterConfig::drive_timeout_ms`],
//!      a drive leaving Operational;
//!    - a drive's feedback missing or stale (no feedback with the current
//!      SYNC counter) for [`MasterConfig::stale_cycles`] consecutive cycles
//!      (checked when the next SYNC is produced);
//!    - two different feedback frames of one drive for the same SYNC;
//!    - a rate of missed cycles (feedback incomplete when the next SYNC is
//!      due) that exhausts the budget of [`MasterConfig::missed_weight`] /
//!      [`MasterConfig::missed_limit`];
//!    - a rate of protocol errors (malformed frames, unknown or foreign
//!      identifiers, identical duplicates, counter echoes that are neither
//!      current nor among the [`LATE_WINDOW`] before, EMCY warnings) that exhausts the [`ErrorBudget`] of
//!      [`MasterConfig::error_weight`] / [`MasterConfig::error_limit`];
//!    - an EMCY of class [`EmcyClass::Fault`] ([`classify_emcy`]);
//!    - more than [`MasterConfig::flood_frames`] frames received in each of
//!      [`MasterConfig::flood_cycles`] consecutive cycles;
//!    - the CAN controller error passive or bus-off ([`Master::on_bus_state`]);
//!    - a non-finite setpoint, setpoints saturated at the force limit for
//!      [`MasterConfig::saturation_cycles`] consecutive cycles;
//!    - a fault reported by the application ([`Master::report_fault`]).
//!
//!    The reaction is the application's: [`crate::supervision::SafeStop`] through
//!    [`Master::safe_setpoints`], then [`Master::shutdown`].
//!
//! Every setpoint frame is made by one function,
//! [`Master::encode_setpoints`]: finite, within the force limit, or refused.
//!
//! Shutdown ([`Master::shutdown`]): NMT stop to all (the drives hold), wait
//! for their Stopped heartbeats, [`Phase::Stopped`].

use super::cob_id::{CobId, DRIVES, MASTER_NODE_ID};
use super::drive::{Identity, Outbox, SIM_PRODUCT_CODE, SIM_VENDOR_ID};
use super::emcy::Emcy;
use super::heartbeat::{Heartbeat, HeartbeatConsumer, HeartbeatProducer};
use super::nmt::{Nmt, NmtCommand, NmtState};
use super::od::object;
use super::od::{self, OdEntry};
use super::pdo::{self, status, Feedback, RawSetpoints};
use super::pdo_map;
use super::sdo::{ObjectAddress, SdoData, SdoRequest, SdoResponse};
use super::sync::{Sync, SyncCounter};
use super::{standard_id, DecodeError, EncodeError, NodeId};
use crate::supervision::{classify_emcy, ControlFault, EmcyClass, ErrorBudget};
use shoulder_core::Real;

mod bringup;
mod enable;
mod feedback;
mod readback;
mod receive;
mod remap;
mod setpoints;
mod traffic;
mod types;
use bringup::Step;
use remap::{pdo_request, PdoStep, Which};
pub use setpoints::SetpointFrames;
pub use types::{
    BusState, DriveProfile, DriveSetup, InitSdo, InitSdos, MasterConfig, MasterEvent, MasterFault,
    MasterStats, PdoSetup, PdoSetupError, Phase, SetpointConflict, FORCE_ERROR_MS, FORCE_ERROR_RAW,
    MAX_INIT_SDOS,
};

/// The master state machine.
#[derive(Debug, Clone)]
pub struct Master {
    config: MasterConfig,
    phase: Phase,
    phase_since_us: u64,
    producer: HeartbeatProducer,
    consumers: [HeartbeatConsumer; DRIVES],
    pending: Outbox<Nmt>,
    present: u8,
    step: (usize, usize),
    sdo_sent_us: Option<u64>,
    identities: [Identity; DRIVES],
    counter: SyncCounter,
    current: Option<u8>,
    feedback: [Option<Feedback>; DRIVES],
    stats: MasterStats,
    stop_timed_out: bool,
    stale: [u8; DRIVES],
    budget: ErrorBudget,
    missed: ErrorBudget,
    cycle_frames: u16,
    flooded: u8,
    saturated_run: u16,
    upstream_saturated: bool,
    fault_cycle: Option<u64>,
    /// The last setpoints sent, and whether they went out since the last SYNC.
    last_setpoints: Option<RawSetpoints>,
    sent_since_sync: bool,
    /// The setpoints in effect at the current SYNC, if setpoints went out in
    /// the cycle before it.
    in_effect: Option<RawSetpoints>,
    hold_run: [u8; DRIVES],
    /// Since when (µs) the drive's force error is beyond the threshold.
    force_since: [Option<u64>; DRIVES],
    /// The drive's feedback showed FAULT clear in this run.
    fault_clear_seen: [bool; DRIVES],
    /// The cycle of the drive's last EMCY warning.
    warned_cycle: [Option<u64>; DRIVES],
    /// Next (drive, object) pair of the read-back, and the one outstanding.
    readback_next: usize,
    readback_due: bool,
    readback_out: Option<(usize, &'static OdEntry, u64)>,
    /// The setpoint frames' layout from the drives' RPDOs ([`DriveSetup::rpdo`] or power-on).
    plan: setpoints::SetpointPlan,
    /// Per drive, its feedback COB-ID for the fast path ([`feedback::fast_ids`]).
    fast_ids: [u16; DRIVES],
    /// The status word `0x6041` each drive reported first at bring-up.
    first_status: [u16; DRIVES],
    /// Since when the enabling waits for ACTIVE, and when to read again.
    await_since_us: Option<u64>,
    retry_at_us: Option<u64>,
}

/// The objects read back during the run, in order (the shoulder-only
/// `0x2000` and status word `0x6041` last).
const READBACK: [&OdEntry; 5] = [
    &od::CYCLE_PERIOD,
    &od::CONSUMER_HEARTBEAT,
    &od::HEARTBEAT_PERIOD,
    &od::FORCE_LIMIT,
    &od::STATUS_WORD,
];

const ALL: u8 = (1 << DRIVES) - 1;

/// Feedback answering one of this many SYNCs before the current one is late
/// (timing); any other counter is out of order (a protocol error).
pub const LATE_WINDOW: u64 = 8;

impl Master {
    /// An idle master.
    pub fn new(config: MasterConfig) -> Self {
        let consumers = config
            .drives
            .map(|n| HeartbeatConsumer::new(n, config.drive_timeout_ms));
        Master {
            config,
            phase: Phase::Idle,
            phase_since_us: 0,
            producer: HeartbeatProducer::new(config.heartbeat_ms, 0),
            consumers,
            pending: Outbox::new(),
            present: 0,
            step: (0, 0),
            sdo_sent_us: None,
            identities: [Identity::default(); DRIVES],
            counter: SyncCounter::default(),
            current: None,
            feedback: [None; DRIVES],
            stats: MasterStats::default(),
            stop_timed_out: false,
            stale: [0; DRIVES],
            budget: ErrorBudget::new(config.error_weight, config.error_limit),
            missed: ErrorBudget::new(config.missed_weight, config.missed_limit),
            cycle_frames: 0,
            flooded: 0,
            saturated_run: 0,
            upstream_saturated: false,
            fault_cycle: None,
            last_setpoints: None,
            sent_since_sync: false,
            in_effect: None,
            hold_run: [0; DRIVES],
            force_since: [None; DRIVES],
            fault_clear_seen: [false; DRIVES],
            warned_cycle: [None; DRIVES],
            readback_next: 0,
            readback_due: false,
            readback_out: None,
            plan: config.setpoint_plan(),
            fast_ids: feedback::fast_ids(&config),
            first_status: [0; DRIVES],
            await_since_us: None,
            retry_at_us: None,
        }
    }

    /// The cycle (number of SYNCs sent, so the first cycle is 1) in which
    /// the last fault was detected.
    pub fn fault_cycle(&self) -> Option<u64> {
        self.fault_cycle
    }

    /// The fault, if the master is in [`Phase::Fault`].
    pub fn fault(&self) -> Option<MasterFault> {
        match self.phase {
            Phase::Fault(f) => Some(f),
            _ => None,
        }
    }

    /// Enters [`Phase::Fault`] (the first fault wins; later ones are not
    /// recorded). Returns the phase event.
    fn raise(&mut self, fault: MasterFault, now_us: u64) -> MasterEvent {
        if matches!(self.phase, Phase::Fault(_)) {
            return MasterEvent::None;
        }
        self.fault_cycle = Some(self.stats.syncs);
        self.set_phase(Phase::Fault(fault), now_us)
    }

    /// A fault found by the application (the controller) while
    /// Operational: the master enters [`Phase::Fault`]. Ignored in other
    /// phases.
    pub fn report_fault(&mut self, fault: ControlFault, now_us: u64) {
        if self.phase == Phase::Operational {
            self.raise(MasterFault::Control(fault), now_us);
        }
    }

    /// The transport's report of the CAN controller state. Error passive
    /// and bus-off while Operational are faults; warning is only counted.
    pub fn on_bus_state(&mut self, state: BusState, now_us: u64) {
        match state {
            BusState::Warning => {}
            BusState::Passive | BusState::BusOff if self.phase == Phase::Operational => {
                self.raise(MasterFault::Bus { state }, now_us);
            }
            _ => {}
        }
    }

    fn protocol_error(&mut self, now_us: u64) {
        if self.budget.record() && self.phase == Phase::Operational {
            let count = self.budget.total();
            self.raise(MasterFault::ProtocolErrors { count }, now_us);
        }
    }

    /// The configuration.
    pub fn config(&self) -> &MasterConfig {
        &self.config
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The identities read during configuration.
    pub fn identities(&self) -> &[Identity; DRIVES] {
        &self.identities
    }

    /// Counters of the cyclic exchange.
    pub fn stats(&self) -> MasterStats {
        self.stats
    }

    /// When the master's next heartbeat is due (µs, the clock of
    /// [`Master::poll`]); `None` before [`Master::begin`] or with the
    /// heartbeat disabled. A loop whose cycle is longer than the heartbeat
    /// period polls at this time too, so that the heartbeat keeps its own
    /// period.
    pub fn next_heartbeat_us(&self) -> Option<u64> {
        if self.phase == Phase::Idle {
            return None;
        }
        self.producer.next_due_us()
    }

    /// `true` when the drives did not all report Stopped after
    /// [`Master::shutdown`].
    pub fn stop_timed_out(&self) -> bool {
        self.stop_timed_out
    }

    /// The force limit in N.
    pub fn force_limit<T: Real>(&self) -> T {
        self.config.force_limit()
    }

    fn index_of(&self, node: NodeId) -> Option<usize> {
        self.config.drives.iter().position(|&n| n == node)
    }

    fn set_phase(&mut self, phase: Phase, now_us: u64) -> MasterEvent {
        self.phase = phase;
        self.phase_since_us = now_us;
        if phase == Phase::Starting {
            // The drives start watching the master with its first heartbeat
            // after their consumer was configured: send one now.
            self.producer = HeartbeatProducer::new(self.config.heartbeat_ms, now_us);
        }
        MasterEvent::Phase(phase)
    }

    fn elapsed_ms(&self, now_us: u64) -> u64 {
        now_us.saturating_sub(self.phase_since_us) / 1000
    }

    /// Starts the bring-up (from any phase: a restart resets the drives).
    pub fn begin(&mut self, now_us: u64) {
        self.pending.clear();
        self.nmt_all(NmtCommand::ResetCommunication);
        self.present = 0;
        self.step = (0, 0);
        self.sdo_sent_us = None;
        self.current = None;
        self.feedback = [None; DRIVES];
        self.stop_timed_out = false;
        self.stale = [0; DRIVES];
        self.budget.reset();
        self.missed.reset();
        self.cycle_frames = 0;
        self.flooded = 0;
        self.saturated_run = 0;
        self.fault_cycle = None;
        self.last_setpoints = None;
        self.sent_since_sync = false;
        self.in_effect = None;
        self.hold_run = [0; DRIVES];
        self.force_since = [None; DRIVES];
        self.fault_clear_seen = [false; DRIVES];
        self.warned_cycle = [None; DRIVES];
        self.readback_next = 0;
        self.readback_due = false;
        self.readback_out = None;
        self.first_status = [0; DRIVES];
        self.await_since_us = None;
        self.retry_at_us = None;
        for c in &mut self.consumers {
            c.reset();
        }
        self.producer = HeartbeatProducer::new(self.config.heartbeat_ms, now_us);
        self.set_phase(Phase::Booting, now_us);
    }

    /// Stops the drives (NMT stop to all; they hold). Allowed in any phase.
    pub fn shutdown(&mut self, now_us: u64) {
        self.nmt_all(NmtCommand::Stop);
        self.present = 0;
        self.current = None;
        self.set_phase(Phase::Stopping, now_us);
    }

    /// Sends what is due: NMT commands, SDO requests, the master heartbeat;
    /// checks the timeouts. Returns the frames and a phase change, if any.
    pub fn poll<F: embedded_can::Frame>(&mut self, now_us: u64) -> (Outbox<F>, Option<Phase>) {
        let mut out = Outbox::new();
        let mut changed = None;
        for nmt in self.pending.iter() {
            if let Ok(f) = nmt.encode() {
                let _ = out.push(f);
            }
        }
        self.pending.clear();
        if self.phase != Phase::Idle && self.producer.due(now_us) {
            let hb = Heartbeat {
                node: self.config.node,
                state: NmtState::Operational,
            };
            if let Ok(f) = hb.encode() {
                let _ = out.push(f);
            }
        }
        let late = |ms: u64| self.elapsed_ms(now_us) > ms; // (a u64 division: when needed)
        match self.phase {
            Phase::Booting if late(self.config.boot_timeout_ms as u64) => {
                let fault = MasterFault::BootTimeout {
                    missing: ALL & !self.present,
                };
                self.bring_up_fault(fault, now_us);
                changed = Some(self.phase);
            }
            Phase::Configuring => match self.sdo_sent_us {
                None if self.retry_at_us.is_some_and(|t| now_us < t) => {}
                None => {
                    self.retry_at_us = None;
                    if let Some(ev) = self.skip_steps(now_us) {
                        if let MasterEvent::Phase(p) = ev {
                            changed = Some(p);
                        }
                    } else if let Some((node, req)) = self.sdo_request() {
                        if let Ok(f) = req.encode(node) {
                            let _ = out.push(f);
                        }
                        self.sdo_sent_us = Some(now_us);
                    }
                }
                Some(t) if now_us.saturating_sub(t) > self.config.sdo_timeout_ms as u64 * 1000 => {
                    if let Some((node, req)) = self.sdo_request() {
                        let address = req.address().unwrap_or(ObjectAddress::new(0, 0));
                        self.bring_up_fault(MasterFault::SdoTimeout { node, address }, now_us);
                        changed = Some(self.phase);
                    }
                }
                Some(_) => {}
            },
            Phase::Starting | Phase::Stopping if late(self.config.state_timeout_ms as u64) => {
                let missing = ALL & !self.present;
                if self.phase == Phase::Starting {
                    self.bring_up_fault(MasterFault::StateTimeout { missing }, now_us);
                } else {
                    self.stop_timed_out = true;
                    self.set_phase(Phase::Stopped, now_us);
                }
                changed = Some(self.phase);
            }
            Phase::Operational => {
                if core::mem::take(&mut self.readback_due) {
                    if let Some((d, e)) = self.readback_pair() {
                        let req = SdoRequest::Upload(e.address());
                        if let Ok(f) = req.encode(self.config.drives[d]) {
                            let _ = out.push(f);
                            self.readback_out = Some((d, e, now_us));
                        }
                    }
                }
                for i in 0..DRIVES {
                    if self.consumers[i].check(now_us) {
                        let node = self.config.drives[i];
                        self.raise(MasterFault::HeartbeatLost { node }, now_us);
                        changed = Some(self.phase);
                        break;
                    }
                }
            }
            _ => {}
        }
        (out, changed)
    }

    /// Starts a control cycle: the SYNC frame to send now. Only in
    /// [`Phase::Operational`] (`None` otherwise, also when closing the
    /// previous cycle found a fault). Closing the previous cycle: feedback
    /// that did not arrive is counted in [`MasterStats::missing_feedback`]
    /// and by the stale rule, the cycle's frames by the flood rule, and the
    /// error budget drains by one.
    pub fn sync<F: embedded_can::Frame>(&mut self, now_us: u64) -> Option<F> {
        if self.phase != Phase::Operational {
            return None;
        }
        if self.current.is_some() {
            self.stats.missing_feedback +=
                self.feedback.iter().filter(|f| f.is_none()).count() as u64;
            self.close_cycle(now_us);
            if self.phase != Phase::Operational {
                return None;
            }
        }
        self.in_effect = if self.sent_since_sync {
            self.last_setpoints
        } else {
            None
        };
        self.sent_since_sync = false;
        if let Some((_, _, t)) = self.readback_out {
            if now_us.saturating_sub(t) > u64::from(self.config.sdo_timeout_ms) * 1000 {
                self.readback_out = None;
                self.stats.readback_timeouts += 1;
                self.protocol_error(now_us);
            }
        }
        let every = self.config.readback_every;
        if self.readback_out.is_none() && types::multiple_of(self.stats.syncs + 1, every) {
            self.readback_due = true;
        }
        let s: Sync = self.counter.next_sync();
        self.current = Some(s.counter);
        self.feedback = [None; DRIVES];
        self.stats.syncs += 1;
        s.encode().ok()
    }

    fn close_cycle(&mut self, now_us: u64) {
        self.budget.leak();
        self.missed.leak();
        if !self.cycle_complete() && self.missed.record() {
            let count = self.missed.total();
            self.raise(MasterFault::MissedCycles { count }, now_us);
        }
        self.stats.max_frames_per_cycle = self.stats.max_frames_per_cycle.max(self.cycle_frames);
        if self.cycle_frames > self.config.flood_frames {
            self.flooded = self.flooded.saturating_add(1);
            if self.flooded >= self.config.flood_cycles.max(1) {
                let frames = self.cycle_frames;
                self.raise(MasterFault::BusFlood { frames }, now_us);
            }
        } else {
            self.flooded = 0;
        }
        self.cycle_frames = 0;
        for i in 0..DRIVES {
            if self.feedback[i].is_some() {
                self.stale[i] = 0;
                continue;
            }
            self.stale[i] = self.stale[i].saturating_add(1);
            self.stats.max_stale_run = self.stats.max_stale_run.max(self.stale[i]);
            if self.stale[i] >= self.config.stale_cycles.max(1) {
                let fault = MasterFault::FeedbackStale {
                    node: self.config.drives[i],
                    cycles: self.stale[i],
                };
                self.raise(fault, now_us);
            }
        }
        if self.phase != Phase::Operational && self.fault_cycle == Some(self.stats.syncs) {
            // Found when the next cycle is due: that cycle is the one of
            // detection (its SYNC is not sent).
            self.fault_cycle = Some(self.stats.syncs + 1);
        }
    }

    /// The counter of the current cycle's SYNC.
    pub fn current_counter(&self) -> Option<u8> {
        self.current
    }

    /// The one place where setpoint frames are made: `forces` (N) each
    /// saturated at the configured force limit (itself at most the protocol
    /// range), rounded to 0.1 N towards zero at the limit, so every decoded
    /// force of the frames satisfies `|F| <= limit`; one frame per distinct
    /// RPDO COB-ID of the drives, each drive's force where its mapping puts
    /// it ([`DriveSetup::rpdo`]; the power-on layout: the one broadcast
    /// `0x200`). NaN or infinity is an error: nothing is encoded. Also
    /// returns whether a force was saturated. Any phase (the phase checks
    /// are the callers').
    pub fn encode_setpoints<F: embedded_can::Frame, T: Real>(
        &self,
        forces: &[T; DRIVES],
    ) -> Result<(SetpointFrames<F>, bool), EncodeError> {
        let (sp, saturated) = RawSetpoints::saturating(forces, self.force_limit::<T>())?;
        let (frames, clamped) = self.setpoint_frames(&sp)?;
        Ok((frames, saturated || clamped))
    }

    /// The control word (`0x6040`) the master puts in an RPDO that maps
    /// it: `D|H|M`, ACTIVE (CiA 408 device state machine,
    /// [`crate::profile408`]).
    pub fn control_word(&self) -> u16 {
        crate::profile408::POWER_ON_CONTROL
    }

    /// The cyclic setpoint frames for `forces` (N), through
    /// [`Master::encode_setpoints`]; also returns whether a force was
    /// saturated. Refused outside [`Phase::Operational`]. A non-finite
    /// force is a [`MasterFault::NonFiniteSetpoint`] and saturation in
    /// [`MasterConfig::saturation_cycles`] consecutive cycles a
    /// [`MasterFault::Saturation`] (the frame of that cycle is still made:
    /// it is within the limit).
    pub fn setpoints<F: embedded_can::Frame, T: Real>(
        &mut self,
        forces: &[T; DRIVES],
        now_us: u64,
    ) -> Result<(SetpointFrames<F>, bool), EncodeError> {
        if self.phase != Phase::Operational {
            return Err(EncodeError::FrameRejected);
        }
        let upstream = core::mem::take(&mut self.upstream_saturated);
        // As `encode_setpoints`, keeping the raw setpoints (one saturation).
        let sat = RawSetpoints::saturating(forces, self.force_limit::<T>());
        match sat.and_then(|(sp, s)| Ok((self.setpoint_frames(&sp)?, s, sp))) {
            Ok(((f, clamped), s, sp)) => {
                let saturated = s || clamped;
                (self.last_setpoints, self.sent_since_sync) = (Some(sp), true);
                if saturated || upstream {
                    self.saturated_run = self.saturated_run.saturating_add(1);
                    let n = self.config.saturation_cycles;
                    if n > 0 && self.saturated_run >= n {
                        let cycles = self.saturated_run;
                        self.raise(MasterFault::Saturation { cycles }, now_us);
                    }
                } else {
                    self.saturated_run = 0;
                }
                Ok((f, saturated))
            }
            Err(e) => {
                let drive = forces.iter().position(|f| !f.finite()).unwrap_or(0) as u8;
                self.raise(MasterFault::NonFiniteSetpoint { drive }, now_us);
                Err(e)
            }
        }
    }

    /// The application clipped this cycle's forces at the limit itself
    /// (e.g. the force distribution found the torque infeasible): the next
    /// [`Master::setpoints`] counts as saturated for the sustained
    /// saturation rule.
    pub fn note_upstream_saturation(&mut self) {
        self.upstream_saturated = true;
    }

    /// The setpoint frames of the safe stop ([`crate::supervision::SafeStop`]),
    /// through [`Master::encode_setpoints`]: only in [`Phase::Fault`] or
    /// [`Phase::Operational`] (the drives apply setpoints only while
    /// Operational).
    pub fn safe_setpoints<F: embedded_can::Frame, T: Real>(
        &self,
        forces: &[T; DRIVES],
    ) -> Result<SetpointFrames<F>, EncodeError> {
        if !matches!(self.phase, Phase::Operational | Phase::Fault(_)) {
            return Err(EncodeError::FrameRejected);
        }
        Ok(self.encode_setpoints(forces)?.0)
    }
}

#[cfg(test)]
mod tests;
