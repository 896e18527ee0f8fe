//! The cyclic feedback: each drive's TPDO of the SYNC, status and force checked.

use super::*;
use crate::{cob_id::TPDO1_BASE, pdo::PdoScales, sync::MAX_OVERFLOW};

/// No fast path for this drive (not an 11-bit identifier).
pub(super) const NO_FAST: u16 = 0xFFFF;

/// Per drive, its TPDO1 COB-ID if [`Master::fast_feedback`] may take it (no
/// [`DriveSetup::tpdo`], default scales, no setpoint RPDO's id), else [`NO_FAST`].
pub(super) fn fast_ids(config: &MasterConfig) -> [u16; DRIVES] {
    let plan = config.setpoint_plan();
    let mut ids = [NO_FAST; DRIVES];
    for (i, id) in ids.iter_mut().enumerate() {
        let setup = &config.setup[i];
        let cob = TPDO1_BASE + u16::from(config.drives[i].get());
        let first = config.drives.iter().position(|&n| n == config.drives[i]) == Some(i);
        if setup.tpdo.is_none() && setup.scales == PdoScales::DEFAULT && first && !plan.has_id(cob)
        {
            *id = cob;
        }
    }
    ids
}

impl Master {
    /// A drive's in-range 6-byte power-on TPDO1, decoded in place for
    /// [`Master::on_feedback`]; `None` (nothing done): the general path, which
    /// decodes it alike (test `fast_feedback_is_the_general_path`).
    #[inline(always)]
    pub(super) fn fast_feedback<F: embedded_can::Frame>(
        &mut self,
        frame: &F,
        now_us: u64,
    ) -> Option<MasterEvent> {
        let id = standard_id(frame).ok()?;
        let i = self.fast_ids.iter().position(|&f| f == id)?;
        if frame.is_remote_frame() {
            return None;
        }
        let d: [u8; 6] = frame.data().try_into().ok()?;
        let force_raw = i16::from_le_bytes([d[4], d[5]]);
        if d[0] > MAX_OVERFLOW || force_raw.unsigned_abs() > pdo::FORCE_RAW_MAX as u16 {
            return None;
        }
        let word = u32::from_le_bytes([d[1], d[2], d[3], 0]);
        let fb = Feedback {
            node: self.config.drives[i],
            counter: d[0],
            position_raw: word & pdo::POSITION_RAW_MAX,
            status: (word >> 20) as u8,
            force_raw,
        };
        Some(self.on_feedback(i, fb, now_us))
    }

    pub(super) fn on_feedback(&mut self, i: usize, fb: Feedback, now_us: u64) -> MasterEvent {
        if self.phase != Phase::Operational {
            return MasterEvent::None;
        }
        if Some(fb.counter) != self.current {
            if self.is_recent(fb.counter) {
                // Answered one of the last SYNCs but missed its deadline (a
                // stalled node or master): a timing matter, covered by the
                // stale and missed-cycle rules.
                self.stats.late_feedback += 1;
            } else {
                self.stats.out_of_order += 1;
                self.protocol_error(now_us);
            }
            return MasterEvent::LateFeedback(fb.node);
        }
        if let Some(prev) = self.feedback[i] {
            if prev == fb {
                self.stats.duplicate_feedback += 1;
                self.protocol_error(now_us);
                return MasterEvent::None;
            }
            self.raise(MasterFault::FeedbackConflict { node: fb.node }, now_us);
            return MasterEvent::Phase(self.phase);
        }
        let was_complete = self.cycle_complete();
        self.feedback[i] = Some(fb);
        if !was_complete && self.cycle_complete() {
            self.stats.complete_cycles += 1;
        }
        if let Some(fault) = self.check_status(i, &fb, now_us) {
            return self.raise(fault, now_us);
        }
        MasterEvent::Feedback(fb.node)
    }

    /// The status and force of drive `i`'s fresh feedback against what the
    /// master commands (docs/reliability.md, "Trust nothing").
    pub(super) fn check_status(
        &mut self,
        i: usize,
        fb: &Feedback,
        now_us: u64,
    ) -> Option<MasterFault> {
        let c = self.config;
        let node = fb.node;
        let fault = MasterFault::DriveStatus {
            node,
            status: fb.status,
        };
        if fb.status & status::LIMITED != 0 {
            self.stats.limited += 1;
        }
        if fb.status & status::FAULT == 0 {
            self.fault_clear_seen[i] = true;
        } else {
            // An error the drive kept from before this run, or one it
            // raised with an EMCY warning of this or the last cycle (a
            // malformed setpoint it ignored): reported. Any other rise of
            // FAULT while Operational: a fault at once.
            let warned = self.warned_cycle[i].is_some_and(|w| w + 1 >= self.stats.syncs);
            if self.fault_clear_seen[i] && !warned {
                return Some(fault);
            }
            self.stats.fault_reports += 1;
        }
        let sp = self.in_effect?;
        if fb.status & status::HOLD != 0 {
            self.stats.hold_reports += 1;
            self.hold_run[i] = self.hold_run[i].saturating_add(1);
            if c.status_hold_cycles > 0 && self.hold_run[i] >= c.status_hold_cycles {
                return Some(fault);
            }
        } else {
            self.hold_run[i] = 0;
        }
        if fb.status & status::ENABLED != 0 && c.force_error_raw > 0 {
            let commanded_raw = sp.raw()[i];
            let err = (i32::from(fb.force_raw) - i32::from(commanded_raw)).unsigned_abs();
            let err = err.min(u32::from(u16::MAX)) as u16;
            self.stats.max_force_error_raw = self.stats.max_force_error_raw.max(err);
            if err > c.force_error_raw {
                let since = *self.force_since[i].get_or_insert(now_us);
                if now_us.saturating_sub(since) >= u64::from(c.force_error_ms) * 1000 {
                    return Some(MasterFault::ForceTracking {
                        node,
                        commanded_raw,
                        measured_raw: fb.force_raw,
                    });
                }
            } else {
                self.force_since[i] = None;
            }
        }
        None
    }

    /// `true` when `counter` belongs to one of the [`LATE_WINDOW`] SYNCs
    /// before the current one (counters run 1..=240 and wrap to 1).
    pub(super) fn is_recent(&self, counter: u8) -> bool {
        let (Some(cur), true) = (self.current, (1..=240).contains(&counter)) else {
            return false;
        };
        let d = (cur as i32 - counter as i32).rem_euclid(240) as u64;
        (1..=LATE_WINDOW).contains(&d) && d < self.stats.syncs.max(1)
    }

    /// The feedback received for the current cycle.
    pub fn feedback(&self) -> &[Option<Feedback>; DRIVES] {
        &self.feedback
    }

    /// `true` when all four feedback frames of the current SYNC arrived.
    pub fn cycle_complete(&self) -> bool {
        self.feedback.iter().all(Option::is_some)
    }
}

#[cfg(test)]
mod hooks {
    impl super::Master {
        /// This master with the fast path off: every frame takes the
        /// general path (the reference of the fast path's test).
        pub(crate) fn without_fast_path(mut self) -> Self {
            self.fast_ids = [super::NO_FAST; super::DRIVES];
            self
        }
    }
}
