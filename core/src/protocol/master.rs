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
//!    (`0x1016:01`) and the force limit (`0x2000`). One request at a time,
//!    each with [`MasterConfig::sdo_timeout_ms`].
//! 3. *Starting*: NMT start to all; wait for every drive's Operational
//!    heartbeat.
//! 4. *Operational*: cyclic exchange. A drive's heartbeat missing for
//!    [`MasterConfig::drive_timeout_ms`], a drive leaving Operational, or an
//!    EMCY with a non-zero code is a [`MasterFault`].
//!
//! Shutdown ([`Master::shutdown`]): NMT stop to all (the drives hold), wait
//! for their Stopped heartbeats, [`Phase::Stopped`].

use super::cob_id::{CobId, DRIVES, MASTER_NODE_ID};
use super::drive::{Identity, Outbox};
use super::emcy::Emcy;
use super::heartbeat::{Heartbeat, HeartbeatConsumer, HeartbeatProducer};
use super::nmt::{Nmt, NmtCommand, NmtState};
use super::pdo::{self, Feedback, RawSetpoints};
use super::sdo::{object, ObjectAddress, SdoData, SdoRequest, SdoResponse};
use super::sync::{Sync, SyncCounter};
use super::{standard_id, DecodeError, EncodeError, NodeId};
use crate::Real;

/// Master configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MasterConfig {
    /// The master's node id (its heartbeat id is `0x700 + id`).
    pub node: NodeId,
    /// The drives, index `i` is actuator `i + 1`.
    pub drives: [NodeId; DRIVES],
    /// The master's heartbeat period (ms).
    pub heartbeat_ms: u16,
    /// Heartbeat period written to the drives (ms).
    pub drive_heartbeat_ms: u16,
    /// Master-heartbeat consumer time written to the drives (ms).
    pub drive_master_timeout_ms: u16,
    /// A drive whose heartbeat is missing this long is lost (ms).
    pub drive_timeout_ms: u16,
    /// Force limit written to the drives and applied to the setpoints
    /// (0.1 N per bit).
    pub force_limit_raw: u16,
    /// How long to wait for the boot-up messages (ms).
    pub boot_timeout_ms: u32,
    /// How long to wait for one SDO response (ms).
    pub sdo_timeout_ms: u16,
    /// How long to wait for the Operational (or Stopped) heartbeats (ms).
    pub state_timeout_ms: u16,
}

impl Default for MasterConfig {
    fn default() -> Self {
        let n = |i| NodeId::new(i).unwrap_or(MASTER_NODE_ID);
        MasterConfig {
            node: MASTER_NODE_ID,
            drives: [n(1), n(2), n(3), n(4)],
            heartbeat_ms: 50,
            drive_heartbeat_ms: 100,
            drive_master_timeout_ms: 150,
            drive_timeout_ms: 300,
            force_limit_raw: 12_000,
            boot_timeout_ms: 2000,
            sdo_timeout_ms: 100,
            state_timeout_ms: 500,
        }
    }
}

/// Why the master gave up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MasterFault {
    /// These drives (bit `i` = drive index `i`) sent no boot-up in time.
    BootTimeout {
        /// Bit mask of the missing drives.
        missing: u8,
    },
    /// A drive aborted an SDO transfer.
    SdoAbort {
        /// The drive.
        node: NodeId,
        /// The object.
        address: ObjectAddress,
        /// The abort code.
        code: u32,
    },
    /// A drive did not answer an SDO request in time.
    SdoTimeout {
        /// The drive.
        node: NodeId,
        /// The object.
        address: ObjectAddress,
    },
    /// A drive uses other PDO scales than this master.
    ScaleMismatch {
        /// The drive.
        node: NodeId,
        /// The scale object.
        address: ObjectAddress,
        /// The value the drive reported.
        value: u32,
    },
    /// These drives did not reach the requested state in time.
    StateTimeout {
        /// Bit mask of the late drives.
        missing: u8,
    },
    /// A drive's heartbeat stopped.
    HeartbeatLost {
        /// The drive.
        node: NodeId,
    },
    /// A drive reported another state than Operational while operational.
    DriveLeftOperational {
        /// The drive.
        node: NodeId,
        /// Its state.
        state: NmtState,
    },
    /// A drive sent an emergency.
    Emcy {
        /// The drive.
        node: NodeId,
        /// The error code.
        code: u16,
    },
}

/// The master's phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Not started.
    Idle,
    /// Waiting for the boot-up messages.
    Booting,
    /// SDO configuration of the drives.
    Configuring,
    /// Waiting for the drives to be Operational.
    Starting,
    /// Cyclic exchange.
    Operational,
    /// Waiting for the drives to be Stopped.
    Stopping,
    /// All drives stopped (or the wait timed out: see [`Master::stop_timed_out`]).
    Stopped,
    /// Gave up; [`Master::shutdown`] stops the drives.
    Fault(MasterFault),
}

/// What one received frame meant to the master.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MasterEvent {
    /// Nothing of note.
    None,
    /// A feedback TPDO of the current cycle.
    Feedback(NodeId),
    /// A frame arrived that belongs to an earlier cycle (counter mismatch).
    LateFeedback(NodeId),
    /// The phase changed.
    Phase(Phase),
    /// An emergency (outside the operational phase it is only reported).
    Emcy(Emcy),
    /// A frame for the master did not decode.
    Error(DecodeError),
}

/// The configuration steps of one drive, in order.
const STEPS: [Step; 8] = [
    Step::Read(object::VENDOR_ID),
    Step::Read(object::PRODUCT_CODE),
    Step::Read(object::SERIAL),
    Step::Read(object::FORCE_SCALE),
    Step::Read(object::POSITION_SCALE),
    Step::WriteHeartbeat,
    Step::WriteConsumer,
    Step::WriteForceLimit,
];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    Read(ObjectAddress),
    WriteHeartbeat,
    WriteConsumer,
    WriteForceLimit,
}

/// Counters of the cyclic exchange.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MasterStats {
    /// SYNCs sent.
    pub syncs: u64,
    /// Cycles in which all feedback arrived before the next SYNC.
    pub complete_cycles: u64,
    /// Feedback frames with the counter of an earlier SYNC.
    pub late_feedback: u64,
    /// Feedback missing when the next SYNC was sent (frames).
    pub missing_feedback: u64,
    /// Frames for the master that did not decode.
    pub malformed: u64,
}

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
}

const ALL: u8 = (1 << DRIVES) - 1;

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

    /// `true` when the drives did not all report Stopped after
    /// [`Master::shutdown`].
    pub fn stop_timed_out(&self) -> bool {
        self.stop_timed_out
    }

    /// The force limit in N.
    pub fn force_limit<T: Real>(&self) -> T {
        pdo::force_from_raw(self.config.force_limit_raw.min(pdo::FORCE_RAW_MAX as u16) as i16)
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
        let _ = self.pending.push(Nmt {
            command: NmtCommand::ResetCommunication,
            target: None,
        });
        self.present = 0;
        self.step = (0, 0);
        self.sdo_sent_us = None;
        self.current = None;
        self.feedback = [None; DRIVES];
        self.stop_timed_out = false;
        for c in &mut self.consumers {
            c.reset();
        }
        self.producer = HeartbeatProducer::new(self.config.heartbeat_ms, now_us);
        self.set_phase(Phase::Booting, now_us);
    }

    /// Stops the drives (NMT stop to all; they hold). Allowed in any phase.
    pub fn shutdown(&mut self, now_us: u64) {
        let _ = self.pending.push(Nmt {
            command: NmtCommand::Stop,
            target: None,
        });
        self.present = 0;
        self.current = None;
        self.set_phase(Phase::Stopping, now_us);
    }

    fn sdo_request(&self) -> Option<(NodeId, SdoRequest)> {
        let (d, s) = self.step;
        let node = *self.config.drives.get(d)?;
        let req = match STEPS.get(s)? {
            Step::Read(a) => SdoRequest::Upload(*a),
            Step::WriteHeartbeat => SdoRequest::Download(
                object::HEARTBEAT_PERIOD,
                SdoData::u16(self.config.drive_heartbeat_ms),
            ),
            Step::WriteConsumer => SdoRequest::Download(
                object::CONSUMER_HEARTBEAT,
                SdoData::u32(
                    ((self.config.node.get() as u32) << 16)
                        | self.config.drive_master_timeout_ms as u32,
                ),
            ),
            Step::WriteForceLimit => SdoRequest::Download(
                object::FORCE_LIMIT,
                SdoData::u16(self.config.force_limit_raw.min(pdo::FORCE_RAW_MAX as u16)),
            ),
        };
        Some((node, req))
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
        let elapsed = self.elapsed_ms(now_us);
        match self.phase {
            Phase::Booting if elapsed > self.config.boot_timeout_ms as u64 => {
                let fault = MasterFault::BootTimeout {
                    missing: ALL & !self.present,
                };
                self.set_phase(Phase::Fault(fault), now_us);
                changed = Some(self.phase);
            }
            Phase::Configuring => match self.sdo_sent_us {
                None => {
                    if let Some((node, req)) = self.sdo_request() {
                        if let Ok(f) = req.encode(node) {
                            let _ = out.push(f);
                        }
                        self.sdo_sent_us = Some(now_us);
                    }
                }
                Some(t) if now_us.saturating_sub(t) > self.config.sdo_timeout_ms as u64 * 1000 => {
                    if let Some((node, req)) = self.sdo_request() {
                        let address = match req {
                            SdoRequest::Upload(a)
                            | SdoRequest::Download(a, _)
                            | SdoRequest::Abort(a, _) => a,
                        };
                        self.set_phase(
                            Phase::Fault(MasterFault::SdoTimeout { node, address }),
                            now_us,
                        );
                        changed = Some(self.phase);
                    }
                }
                Some(_) => {}
            },
            Phase::Starting | Phase::Stopping if elapsed > self.config.state_timeout_ms as u64 => {
                let missing = ALL & !self.present;
                if self.phase == Phase::Starting {
                    self.set_phase(Phase::Fault(MasterFault::StateTimeout { missing }), now_us);
                } else {
                    self.stop_timed_out = true;
                    self.set_phase(Phase::Stopped, now_us);
                }
                changed = Some(self.phase);
            }
            Phase::Operational => {
                for i in 0..DRIVES {
                    if self.consumers[i].check(now_us) {
                        let node = self.config.drives[i];
                        self.set_phase(Phase::Fault(MasterFault::HeartbeatLost { node }), now_us);
                        changed = Some(self.phase);
                        break;
                    }
                }
            }
            _ => {}
        }
        (out, changed)
    }

    /// Handles one received frame.
    pub fn on_frame<F: embedded_can::Frame>(&mut self, frame: &F, now_us: u64) -> MasterEvent {
        let Ok(id) = standard_id(frame) else {
            return MasterEvent::None;
        };
        let Ok(cob) = CobId::classify(id) else {
            return MasterEvent::None;
        };
        let r = match cob {
            CobId::Heartbeat(n) => match self.index_of(n) {
                Some(i) => Heartbeat::decode(n, frame).map(|hb| self.on_heartbeat(i, hb, now_us)),
                None => Ok(MasterEvent::None),
            },
            CobId::Feedback(n) => match self.index_of(n) {
                Some(i) => Feedback::decode(n, frame).map(|fb| self.on_feedback(i, fb)),
                None => Ok(MasterEvent::None),
            },
            CobId::SdoResponse(n) => match self.index_of(n) {
                Some(i) => SdoResponse::decode(frame).map(|r| self.on_sdo(i, r, now_us)),
                None => Ok(MasterEvent::None),
            },
            CobId::Emcy(n) => match self.index_of(n) {
                Some(_) => Emcy::decode(n, frame).map(|e| self.on_emcy(e, now_us)),
                None => Ok(MasterEvent::None),
            },
            _ => Ok(MasterEvent::None),
        };
        r.unwrap_or_else(|e| {
            self.stats.malformed += 1;
            MasterEvent::Error(e)
        })
    }

    fn on_heartbeat(&mut self, i: usize, hb: Heartbeat, now_us: u64) -> MasterEvent {
        self.consumers[i].on_heartbeat(&hb, now_us);
        let bit = 1u8 << i;
        match (self.phase, hb.state) {
            (Phase::Booting, NmtState::BootUp) => {
                self.present |= bit;
                if self.present == ALL {
                    self.step = (0, 0);
                    self.sdo_sent_us = None;
                    return self.set_phase(Phase::Configuring, now_us);
                }
            }
            (Phase::Starting, NmtState::Operational) | (Phase::Stopping, NmtState::Stopped) => {
                self.present |= bit;
                if self.present == ALL {
                    let next = if self.phase == Phase::Starting {
                        Phase::Operational
                    } else {
                        Phase::Stopped
                    };
                    return self.set_phase(next, now_us);
                }
            }
            (Phase::Operational, s) if s != NmtState::Operational => {
                let fault = MasterFault::DriveLeftOperational {
                    node: hb.node,
                    state: s,
                };
                return self.set_phase(Phase::Fault(fault), now_us);
            }
            _ => {}
        }
        MasterEvent::None
    }

    fn on_sdo(&mut self, i: usize, resp: SdoResponse, now_us: u64) -> MasterEvent {
        if self.phase != Phase::Configuring || self.step.0 != i || self.sdo_sent_us.is_none() {
            return MasterEvent::None;
        }
        let Some((node, req)) = self.sdo_request() else {
            return MasterEvent::None;
        };
        let expected = match req {
            SdoRequest::Upload(a) | SdoRequest::Download(a, _) | SdoRequest::Abort(a, _) => a,
        };
        if resp.address() != expected {
            return MasterEvent::None;
        }
        match resp {
            SdoResponse::Abort(address, code) => {
                let f = MasterFault::SdoAbort {
                    node,
                    address,
                    code,
                };
                return self.set_phase(Phase::Fault(f), now_us);
            }
            SdoResponse::Upload(address, data) => {
                let v = data.as_u32();
                let id = &mut self.identities[i];
                let want = |w: u32| {
                    (v != w).then_some(MasterFault::ScaleMismatch {
                        node,
                        address,
                        value: v,
                    })
                };
                let bad = match address {
                    a if a == object::VENDOR_ID => {
                        id.vendor = v;
                        None
                    }
                    a if a == object::PRODUCT_CODE => {
                        id.product = v;
                        None
                    }
                    a if a == object::SERIAL => {
                        id.serial = v;
                        None
                    }
                    a if a == object::FORCE_SCALE => want((pdo::FORCE_FACTOR_N * 1000.0) as u32),
                    a if a == object::POSITION_SCALE => want((pdo::POSITION_FACTOR_M * 1e9) as u32),
                    _ => None,
                };
                if let Some(f) = bad {
                    return self.set_phase(Phase::Fault(f), now_us);
                }
            }
            SdoResponse::Download(_) => {}
        }
        self.sdo_sent_us = None;
        let (d, s) = self.step;
        self.step = if s + 1 < STEPS.len() {
            (d, s + 1)
        } else {
            (d + 1, 0)
        };
        if self.step.0 >= DRIVES {
            let _ = self.pending.push(Nmt {
                command: NmtCommand::Start,
                target: None,
            });
            self.present = 0;
            return self.set_phase(Phase::Starting, now_us);
        }
        MasterEvent::None
    }

    fn on_emcy(&mut self, e: Emcy, now_us: u64) -> MasterEvent {
        if self.phase == Phase::Operational && e.code != 0 {
            self.set_phase(
                Phase::Fault(MasterFault::Emcy {
                    node: e.node,
                    code: e.code,
                }),
                now_us,
            );
        }
        MasterEvent::Emcy(e)
    }

    fn on_feedback(&mut self, i: usize, fb: Feedback) -> MasterEvent {
        if self.phase != Phase::Operational {
            return MasterEvent::None;
        }
        if Some(fb.counter) != self.current {
            self.stats.late_feedback += 1;
            return MasterEvent::LateFeedback(fb.node);
        }
        let was_complete = self.cycle_complete();
        self.feedback[i] = Some(fb);
        if !was_complete && self.cycle_complete() {
            self.stats.complete_cycles += 1;
        }
        MasterEvent::Feedback(fb.node)
    }

    /// Starts a control cycle: the SYNC frame to send now. Only in
    /// [`Phase::Operational`] (`None` otherwise). Feedback of the previous
    /// cycle that did not arrive is counted in [`MasterStats::missing_feedback`].
    pub fn sync<F: embedded_can::Frame>(&mut self) -> Option<F> {
        if self.phase != Phase::Operational {
            return None;
        }
        if self.current.is_some() {
            self.stats.missing_feedback +=
                self.feedback.iter().filter(|f| f.is_none()).count() as u64;
        }
        let s: Sync = self.counter.next_sync();
        self.current = Some(s.counter);
        self.feedback = [None; DRIVES];
        self.stats.syncs += 1;
        s.encode().ok()
    }

    /// The counter of the current cycle's SYNC.
    pub fn current_counter(&self) -> Option<u8> {
        self.current
    }

    /// The feedback received for the current cycle.
    pub fn feedback(&self) -> &[Option<Feedback>; DRIVES] {
        &self.feedback
    }

    /// `true` when all four feedback frames of the current SYNC arrived.
    pub fn cycle_complete(&self) -> bool {
        self.feedback.iter().all(Option::is_some)
    }

    /// The setpoint frame for `forces` (N), saturated at the force limit;
    /// also returns whether a force was saturated. NaN or infinity is an
    /// error (the caller must stop). Refused outside [`Phase::Operational`].
    pub fn setpoints<F: embedded_can::Frame, T: Real>(
        &self,
        forces: &[T; DRIVES],
    ) -> Result<(F, bool), EncodeError> {
        if self.phase != Phase::Operational {
            return Err(EncodeError::FrameRejected);
        }
        let (sp, saturated) = RawSetpoints::saturating(forces, self.force_limit::<T>())?;
        Ok((sp.encode()?, saturated))
    }
}
