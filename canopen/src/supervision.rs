//! Fault supervision helpers and the safe state (issue 7).
//!
//! The detection rules live where the facts are: the bus faults in
//! [`crate::master::Master`] (stale, duplicated, out-of-order
//! feedback, malformed frames, EMCY, bus state, flooding, saturation,
//! non-finite setpoints), the controller faults in
//! [`shoulder_core::control::Controller`] (FK status, non-finite values). This module
//! holds what they share:
//!
//! * [`classify_emcy`]: which EMCY codes stop the machine;
//! * [`ErrorBudget`]: a leaky bucket that turns a *rate* of small errors
//!   (malformed frames, duplicates, warnings) into a fault with a bounded
//!   detection latency;
//! * [`SafeStop`]: the reaction, the same for every fault: the setpoints are
//!   ramped in [`SAFE_STOP_RAMP_CYCLES`] cycles from the last ones sent to the
//!   gravity-hold forces, then NMT stop puts every drive into its hold state.
//!   The safe state is therefore reached at most
//!   [`SAFE_STOP_CYCLES`] cycles after the cycle of detection.
//!
//! Everything is `no_std`, allocation-free and integer or generic-float only.

use crate::emcy::code;
use shoulder_core::fk::FkStatus;
use shoulder_core::supervision::MotionFault;
use shoulder_core::Real;

/// How the master treats an EMCY code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmcyClass {
    /// `0x0000`: error reset, nothing to do.
    Reset,
    /// The drive coped by itself (a saturated setpoint `0xFF01`, one ignored
    /// malformed setpoint frame `0x8210`, a CAN overrun `0x8110`): counted in
    /// the master's [`ErrorBudget`]; a sustained rate of them is a fault.
    Warning,
    /// Anything else (heartbeat lost at the drive `0x8130`, recovered from
    /// bus-off `0x8140`, hardware/sensor `0x5000`, generic `0x1000`, and every
    /// code this master does not know): the safe state at once.
    Fault,
}

/// The class of an EMCY error code (fail safe: an unknown code is a fault).
pub fn classify_emcy(error_code: u16) -> EmcyClass {
    match error_code {
        code::NO_ERROR => EmcyClass::Reset,
        code::FORCE_LIMIT | code::PDO_LENGTH | code::CAN_OVERRUN => EmcyClass::Warning,
        _ => EmcyClass::Fault,
    }
}

/// A leaky bucket over control cycles: every error adds `weight`, every
/// cycle drains 1, the budget is exhausted when the level exceeds `limit`.
///
/// With weight `w` and limit `L`: a burst of `floor(L / w) + 1` errors faults
/// at once; a sustained rate above one error per `w` cycles faults; one
/// error per cycle faults after at most `ceil((L + 1) / (w - 1))` cycles
/// (see [`ErrorBudget::cycles_to_fault_at_one_per_cycle`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorBudget {
    level: u16,
    weight: u16,
    limit: u16,
    total: u32,
}

impl ErrorBudget {
    /// An empty bucket.
    pub const fn new(weight: u16, limit: u16) -> Self {
        ErrorBudget {
            level: 0,
            weight,
            limit,
            total: 0,
        }
    }

    /// Records one error; `true` when the budget is now exhausted.
    pub fn record(&mut self) -> bool {
        self.level = self.level.saturating_add(self.weight);
        self.total = self.total.saturating_add(1);
        self.exhausted()
    }

    /// One control cycle passed.
    pub fn leak(&mut self) {
        self.level = self.level.saturating_sub(1);
    }

    /// `true` when the level exceeds the limit.
    pub fn exhausted(&self) -> bool {
        self.level > self.limit
    }

    /// Errors recorded since the start.
    pub fn total(&self) -> u32 {
        self.total
    }

    /// Empties the bucket.
    pub fn reset(&mut self) {
        self.level = 0;
        self.total = 0;
    }

    /// The detection latency bound (cycles) for one error per cycle:
    /// `ceil((limit + 1) / (weight - 1))` (`None` if `weight <= 1`: such a
    /// rate never faults).
    pub fn cycles_to_fault_at_one_per_cycle(&self) -> Option<u16> {
        let net = self.weight.checked_sub(1).filter(|&n| n > 0)?;
        Some((self.limit + 1).div_ceil(net))
    }
}

/// Why the controller side asks for the safe state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlFault {
    /// The FK could not be trusted for more than
    /// [`shoulder_core::ControllerParams::max_fk_failures`] consecutive cycles; the
    /// status of the last solve.
    Fk(FkStatus),
    /// A non-finite value (sensor, FK, desired state, control output).
    NonFinite,
    /// A measured force is not finite or beyond 105 % of the limit.
    ForceSensor,
    /// A leg length jumped faster than any leg can move
    /// ([`LegRateCheck`]), or is not finite.
    SensorJump {
        /// Leg index 0..=3.
        leg: u8,
    },
    /// The motion supervision tripped
    /// ([`shoulder_core::supervision::MotionSupervisor`]): which limit,
    /// where, the value and the limit.
    Motion(MotionFault),
    /// The controller reported a fault for another reason.
    Other,
}

/// Plausibility of the LVDT readings between two cycles: a leg cannot move
/// faster than `max_rate` (m/s), so a change of more than
/// `max_rate * dt + 2 * resolution` between two readings `dt` apart is a
/// sensor fault (noise burst, loose connector, bit error that decoded),
/// detected in the cycle of the jump.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegRateCheck<T> {
    /// Largest physical leg speed (m/s).
    pub max_rate: T,
    /// Sensor resolution (m), allowed on top.
    pub resolution: T,
    last: Option<[T; 4]>,
}

impl<T: Real> LegRateCheck<T> {
    /// A check with `max_rate` (m/s) and `resolution` (m).
    pub fn new(max_rate: T, resolution: T) -> Self {
        LegRateCheck {
            max_rate,
            resolution,
            last: None,
        }
    }

    /// Checks `lengths` taken `dt` (s) after the previous reading; the
    /// first reading (and the one after [`LegRateCheck::reset`]) only
    /// checks finiteness.
    pub fn check(&mut self, lengths: &[T; 4], dt: T) -> Result<(), ControlFault> {
        for (i, l) in lengths.iter().enumerate() {
            if !l.finite() {
                self.last = None;
                return Err(ControlFault::SensorJump { leg: i as u8 });
            }
        }
        let allowed = self.max_rate * dt + self.resolution * T::c(2.0);
        if let Some(prev) = self.last {
            for i in 0..4 {
                if !((lengths[i] - prev[i]).abs() <= allowed) {
                    self.last = None;
                    return Err(ControlFault::SensorJump { leg: i as u8 });
                }
            }
        }
        self.last = Some(*lengths);
        Ok(())
    }

    /// Forgets the previous reading.
    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// Cycles of setpoint ramp in the safe stop.
pub const SAFE_STOP_RAMP_CYCLES: u8 = 2;

/// Cycles from the cycle of detection to the NMT stop (the safe state): the
/// detection cycle sends the first ramp step, NMT stop goes out
/// `SAFE_STOP_CYCLES` cycles later.
pub const SAFE_STOP_CYCLES: u8 = SAFE_STOP_RAMP_CYCLES;

/// What the safe stop does in one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SafeAction<T> {
    /// Send these setpoints (N), finite; they still pass the master's
    /// saturating encoder.
    Setpoints([T; 4]),
    /// Send NMT stop to all drives (they hold).
    Stop,
    /// Nothing more to do.
    Done,
}

/// The safe stop: ramps from the last setpoints sent to the hold forces in
/// [`SAFE_STOP_RAMP_CYCLES`] cycles, then stops the drives.
///
/// A non-finite start is replaced by the target, a non-finite target by the
/// start; when neither is finite the ramp is skipped and the drives are
/// stopped at once (their own hold then takes over).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeStop<T> {
    from: [T; 4],
    to: [T; 4],
    step: u8,
}

fn all_finite<T: Real>(v: &[T; 4]) -> bool {
    v.iter().all(|x| x.finite())
}

impl<T: Real> SafeStop<T> {
    /// A safe stop from `last` (the last setpoints sent) to `hold` (e.g. the
    /// gravity-hold forces at the last trusted pose).
    pub fn new(last: [T; 4], hold: [T; 4]) -> Self {
        let (from, to, step) = match (all_finite(&last), all_finite(&hold)) {
            (true, true) => (last, hold, 0),
            (true, false) => (last, last, 0),
            (false, true) => (hold, hold, 0),
            (false, false) => ([T::zero(); 4], [T::zero(); 4], SAFE_STOP_RAMP_CYCLES),
        };
        SafeStop { from, to, step }
    }

    /// The action of the next cycle.
    pub fn next_action(&mut self) -> SafeAction<T> {
        let n = SAFE_STOP_RAMP_CYCLES;
        let s = self.step;
        self.step = self.step.saturating_add(1);
        if s < n {
            let a = T::c((s + 1) as f64 / n as f64);
            let mut f = [T::zero(); 4];
            for i in 0..4 {
                f[i] = self.from[i] + (self.to[i] - self.from[i]) * a;
            }
            SafeAction::Setpoints(f)
        } else if s == n {
            SafeAction::Stop
        } else {
            SafeAction::Done
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_core_supervisors_reaction_is_this_safe_stop() {
        // The motion supervisor derives its trip thresholds from this many
        // cycles: detection, then the ramp to NMT stop.
        assert_eq!(
            shoulder_core::supervision::REACTION_CYCLES,
            SAFE_STOP_CYCLES + 1
        );
    }

    #[test]
    fn emcy_classes() {
        assert_eq!(classify_emcy(0), EmcyClass::Reset);
        assert_eq!(classify_emcy(0xFF01), EmcyClass::Warning);
        assert_eq!(classify_emcy(0x8210), EmcyClass::Warning);
        assert_eq!(classify_emcy(0x8130), EmcyClass::Fault);
        assert_eq!(classify_emcy(0x5000), EmcyClass::Fault);
        assert_eq!(classify_emcy(0x1234), EmcyClass::Fault);
    }

    #[test]
    fn budget_faults_on_burst_and_on_rate_not_on_sparse_errors() {
        // Burst: limit 50, weight 10 -> the 6th error at once.
        let mut b = ErrorBudget::new(10, 50);
        let burst = (1..=10).find(|_| b.record()).unwrap();
        assert_eq!(burst, 6);
        // One error every 11 cycles never faults (drains faster than fills).
        let mut b = ErrorBudget::new(10, 50);
        for c in 0..10_000 {
            if c % 11 == 0 {
                assert!(!b.record(), "cycle {c}");
            }
            b.leak();
        }
        // One error per cycle: simulated count equals the stated bound.
        let mut b = ErrorBudget::new(10, 50);
        let bound = b.cycles_to_fault_at_one_per_cycle().unwrap();
        let mut cycles = 0;
        loop {
            cycles += 1;
            if b.record() {
                break;
            }
            b.leak();
        }
        assert!(cycles <= bound, "{cycles} > {bound}");
        assert_eq!(bound, 6);
    }

    #[test]
    fn leg_rate_check_passes_physical_motion_and_flags_jumps() {
        let mut c = LegRateCheck::new(0.5, 1e-6);
        let dt = 2e-3;
        // 0.4 m/s on every leg: fine, also over a missed cycle (2 dt).
        let mut l = [0.28, 0.29, 0.30, 0.31];
        assert!(c.check(&l, dt).is_ok());
        for _ in 0..10 {
            l = l.map(|x| x + 0.4 * dt);
            assert!(c.check(&l, dt).is_ok());
        }
        l = l.map(|x| x + 0.4 * 2.0 * dt);
        assert!(c.check(&l, 2.0 * dt).is_ok());
        // 0.6 m/s on leg 3 is not.
        l[2] += 0.6 * dt;
        assert_eq!(c.check(&l, dt), Err(ControlFault::SensorJump { leg: 2 }));
        // NaN never passes, even as the first reading.
        c.reset();
        assert_eq!(
            c.check(&[0.3, f64::NAN, 0.3, 0.3], dt),
            Err(ControlFault::SensorJump { leg: 1 })
        );
    }

    #[test]
    fn safe_stop_ramps_to_hold_then_stops() {
        let mut s = SafeStop::new([100.0, -200.0, 0.0, 50.0], [10.0, 10.0, 20.0, 20.0]);
        assert_eq!(
            s.next_action(),
            SafeAction::Setpoints([55.0, -95.0, 10.0, 35.0])
        );
        assert_eq!(
            s.next_action(),
            SafeAction::Setpoints([10.0, 10.0, 20.0, 20.0])
        );
        assert_eq!(s.next_action(), SafeAction::Stop);
        assert_eq!(s.next_action(), SafeAction::Done);
    }

    #[test]
    fn safe_stop_never_hands_out_nan() {
        let nan = f64::NAN;
        for (last, hold) in [
            ([nan, 0.0, 0.0, 0.0], [1.0; 4]),
            ([1.0; 4], [0.0, f64::INFINITY, 0.0, 0.0]),
            ([nan; 4], [nan; 4]),
        ] {
            let mut s = SafeStop::new(last, hold);
            let mut stops = 0;
            for _ in 0..5 {
                match s.next_action() {
                    SafeAction::Setpoints(f) => assert!(f.iter().all(|x| x.is_finite())),
                    SafeAction::Stop => stops += 1,
                    SafeAction::Done => {}
                }
            }
            assert_eq!(stops, 1);
        }
        // Both bad: stop at once.
        let mut s = SafeStop::<f64>::new([nan; 4], [nan; 4]);
        assert_eq!(s.next_action(), SafeAction::Stop);
    }
}
