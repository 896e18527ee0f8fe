//! Received frames: classified by COB-ID, dispatched to their handlers.

use super::*;

impl Master {
    /// Handles one received frame.
    ///
    /// While Operational every frame counts towards the flood detector, and
    /// a frame that does not decode or that no drive of this layout sends
    /// (an extended or unknown id, another node, SYNC/NMT/setpoints/SDO
    /// requests of another master) is a protocol error.
    pub fn on_frame<F: embedded_can::Frame>(&mut self, frame: &F, now_us: u64) -> MasterEvent {
        if self.phase == Phase::Operational {
            self.cycle_frames = self.cycle_frames.saturating_add(1);
            if let Some(ev) = self.fast_feedback(frame, now_us) {
                return ev;
            }
        }
        let cob = match standard_id(frame) {
            Ok(id) if id != crate::cob_id::RPDO_SETPOINTS && self.is_setpoint_id(id) => {
                // A re-mapped setpoint RPDO of a drive ([`DriveSetup::rpdo`]).
                self.stats.foreign += 1;
                self.conflict(id, now_us);
                return MasterEvent::None;
            }
            Ok(id) => match CobId::classify(id) {
                Ok(c) => c,
                Err(e) => {
                    if self.other_traffic(id) {
                        self.stats.other_nodes += 1;
                        return MasterEvent::None;
                    }
                    self.stats.malformed += 1;
                    self.protocol_error(now_us);
                    return MasterEvent::Error(e);
                }
            },
            Err(e) => {
                self.stats.malformed += 1;
                self.protocol_error(now_us);
                return MasterEvent::Error(e);
            }
        };
        // The master's own frames are not received (no loopback): every
        // frame here comes from somebody else.
        let conflict = |m: &mut Self| {
            m.stats.foreign += 1;
            m.conflict(cob.raw(), now_us);
            MasterEvent::None
        };
        let (i, n) = match cob {
            CobId::Sync | CobId::Setpoints => return conflict(self),
            CobId::Nmt => {
                return match Nmt::decode(frame) {
                    Ok(c) if c.target.is_none_or(|t| self.index_of(t).is_some()) => conflict(self),
                    Ok(_) => {
                        self.stats.other_nodes += 1;
                        MasterEvent::None
                    }
                    Err(e) => {
                        self.stats.malformed += 1;
                        self.protocol_error(now_us);
                        MasterEvent::Error(e)
                    }
                };
            }
            CobId::Heartbeat(n) if n == self.config.node => return conflict(self),
            CobId::SdoRequest(n) => {
                return match self.index_of(n) {
                    Some(_) => self.on_tool_sdo(n, frame, now_us),
                    None => {
                        self.stats.other_nodes += 1;
                        MasterEvent::None
                    }
                };
            }
            CobId::Heartbeat(n) | CobId::Feedback(n) | CobId::SdoResponse(n) | CobId::Emcy(n) => {
                match self.index_of(n) {
                    Some(i) => (i, n),
                    None => {
                        // Another node's heartbeat, TPDO1, SDO answer or
                        // EMCY: a normal bus.
                        self.stats.other_nodes += 1;
                        return MasterEvent::None;
                    }
                }
            }
        };
        let r = match cob {
            CobId::Heartbeat(_) => {
                Heartbeat::decode(n, frame).map(|hb| self.on_heartbeat(i, hb, now_us))
            }
            CobId::Feedback(_) => match &self.config.setup[i].tpdo {
                Some(t) => t.decode_feedback(n, frame),
                None => Feedback::decode(n, frame),
            }
            .map(|fb| fb.to_canonical(self.config.setup[i].scales))
            .map(|fb| self.on_feedback(i, fb, now_us)),
            CobId::SdoResponse(_) => SdoResponse::decode(frame).map(|r| self.on_sdo(i, r, now_us)),
            CobId::Emcy(_) => Emcy::decode(n, frame).map(|e| self.on_emcy(e, now_us)),
            _ => Ok(MasterEvent::None),
        };
        r.unwrap_or_else(|e| {
            self.stats.malformed += 1;
            if e.is_malformed() {
                self.protocol_error(now_us);
            }
            MasterEvent::Error(e)
        })
    }

    pub(super) fn on_emcy(&mut self, e: Emcy, now_us: u64) -> MasterEvent {
        if self.bringing_up() && classify_emcy(e.code) != EmcyClass::Reset {
            let f = MasterFault::BringUpEmcy {
                node: e.node,
                code: e.code,
            };
            self.bring_up_fault(f, now_us);
            return MasterEvent::Emcy(e);
        }
        if self.phase == Phase::Operational {
            match classify_emcy(e.code) {
                EmcyClass::Reset => {}
                EmcyClass::Warning => {
                    self.stats.emcy_warnings += 1;
                    if let Some(i) = self.index_of(e.node) {
                        self.warned_cycle[i] = Some(self.stats.syncs);
                    }
                    self.protocol_error(now_us);
                }
                EmcyClass::Fault => {
                    self.raise(
                        MasterFault::Emcy {
                            node: e.node,
                            code: e.code,
                        },
                        now_us,
                    );
                }
            }
        }
        MasterEvent::Emcy(e)
    }
}
