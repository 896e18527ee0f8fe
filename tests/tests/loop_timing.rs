//! Timing rules of the master loop (docs/reliability.md, "Timing"), each
//! against an independent truth:
//!
//! * the sampling-rate bound of `shoulder_core::sampling` separates stable
//!   from unstable in a direct simulation of the sampled loop (the lagged
//!   double integrator integrated by fine RK4 steps, not the closed-form
//!   map the bound is computed from), and in the real closed loop (the
//!   nonlinear shoulder in lockstep, no delay);
//! * after an injected stall of the master (lockstep: the drives and the
//!   plant run on, the master does not) no SYNCs go out back to back: the
//!   SYNC gaps measured from the capture are never below half a period,
//!   and the missed slots are counted as skipped;
//! * the safe-stop ramp after a stall still takes its full duration;
//! * at a rate whose period is longer than the master heartbeat's, the
//!   heartbeat keeps its own period (gaps measured from the capture);
//! * a panicking controller is answered with the safe stop.

use shoulder_bus::clock::SimClock;
use shoulder_bus::master_loop::{
    run_loop_stoppable, run_loop_with_clock, ControlError, CycleController, LoopConfig, LoopReport,
    StopRequest,
};
use shoulder_bus::virtual_bus::{VirtualBus, VirtualEndpoint};
use shoulder_bus::{BusError, Filter, Received, Transport};
use shoulder_canopen::CanFrame;
use shoulder_core::control::{ControlLaw, FkMethod};
use shoulder_core::sampling::SampledLoop;
use shoulder_params::Params;
use shoulder_sim::lockstep::LockstepBus;
use shoulder_sim::model::{PlantLegs, ShoulderModel, Tracking};
use std::time::Duration;

/// The sampled loop simulated directly: the continuous plant `e'' = -a`,
/// `a' = (u - a) / tau` integrated with RK4 in 200 substeps per period, the
/// controller sampling every period (filtered backward difference, command
/// applied `delay` periods later). Returns the largest |e| over the last
/// tenth of `periods` periods, from e = 1e-3.
fn simulate(l: &SampledLoop, t: f64, periods: usize) -> f64 {
    let (mut e, mut de, mut a) = (1e-3f64, 0.0f64, 0.0f64);
    let (mut e_prev, mut v) = (e, 0.0f64);
    let mut u_prev = 0.0;
    let alpha = if l.velocity_filter > 0.0 {
        (-t / l.velocity_filter).exp()
    } else {
        0.0
    };
    let sub = 200;
    let h = t / sub as f64;
    let mut tail_max: f64 = 0.0;
    for k in 0..periods {
        v = alpha * v + (1.0 - alpha) * (e - e_prev) / t;
        e_prev = e;
        let u_now = l.kp * e + l.kv * v;
        let u = if l.delay == 0 { u_now } else { u_prev };
        u_prev = u_now;
        let f = |_e: f64, _de: f64, a: f64| -> (f64, f64, f64) {
            let da = if l.drive_lag > 0.0 {
                (u - a) / l.drive_lag
            } else {
                0.0
            };
            (_de, -a, da)
        };
        for _ in 0..sub {
            if l.drive_lag == 0.0 {
                a = u;
            }
            let k1 = f(e, de, a);
            let k2 = f(e + h / 2.0 * k1.0, de + h / 2.0 * k1.1, a + h / 2.0 * k1.2);
            let k3 = f(e + h / 2.0 * k2.0, de + h / 2.0 * k2.1, a + h / 2.0 * k2.2);
            let k4 = f(e + h * k3.0, de + h * k3.1, a + h * k3.2);
            e += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            de += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
            a += h / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2);
        }
        if !e.is_finite() {
            return f64::INFINITY;
        }
        if k >= periods - periods / 10 {
            tail_max = tail_max.max(e.abs());
        }
    }
    tail_max
}

#[test]
fn the_rate_bound_separates_stable_from_unstable_in_a_direct_simulation() {
    let p = Params::default();
    for (kp, kv) in [
        (p.control.kp[0], p.control.kv[0]),
        (400.0, 40.0),
        (10000.0, 150.0),
    ] {
        for delay in [0u8, 1] {
            let l = SampledLoop {
                kp,
                kv,
                velocity_filter: p.control.velocity_filter,
                drive_lag: p.plant.force_lag,
                delay,
            };
            let f = l.min_stable_rate().unwrap();
            // 5 % above the bound: the error decays; 5 % below: it grows.
            let above = simulate(&l, 1.0 / (1.05 * f), 3000);
            let below = simulate(&l, 1.0 / (0.95 * f), 3000);
            println!("kp {kp} kv {kv} delay {delay}: bound {f:.2} Hz, |e| tail above {above:.3e}, below {below:.3e}");
            assert!(
                above < 1e-4,
                "kp {kp} kv {kv} delay {delay}: {f} Hz, above {above}"
            );
            assert!(
                below > 1e-2,
                "kp {kp} kv {kv} delay {delay}: {f} Hz, below {below}"
            );
        }
    }
}

#[test]
fn the_bound_follows_the_parameter_file_gains() {
    let mut p = Params::default();
    let f = p.min_control_rate().unwrap();
    assert!(p.check_control_rate(f * 1.01).is_ok());
    let e = p.check_control_rate(f * 0.99).unwrap_err();
    assert!(e.contains(&format!("{f:.1} Hz")), "{e}");
    p.control.kp = [p.control.kp[0] * 4.0; 3];
    p.control.kv = [p.control.kv[0] * 2.0; 3];
    let g = p.min_control_rate().unwrap();
    assert!(g > 1.5 * f, "{g} vs {f}");
}

fn lockstep(params: &Params) -> (VirtualBus, LockstepBus<VirtualEndpoint, PlantLegs>) {
    let bus = VirtualBus::new();
    let lb = shoulder_sim::lockstep::shoulder(&bus, params).unwrap();
    (bus, lb)
}

fn tracking(params: &Params, rate: f64, settle: f64) -> Tracking {
    let model = ShoulderModel::from_params(params).unwrap();
    let c = model
        .controller(ControlLaw::ComputedTorque, FkMethod::ClosedForm, rate)
        .unwrap();
    Tracking::new(c, model.sample_trajectory().unwrap(), settle, false)
}

fn config(params: &Params, rate: f64) -> LoopConfig {
    let model = ShoulderModel::from_params(params).unwrap();
    LoopConfig::at_rate(rate).with_force_limit(model.plant.force_limit)
}

#[test]
fn the_undelayed_bound_separates_tracking_from_divergence_in_the_real_loop() {
    // The lockstep loop applies the setpoint at the SYNC's instant (no
    // delay): its edge is the delay-0 bound of the same gains.
    let p = Params::default();
    let l = SampledLoop {
        kp: p.control.kp[0],
        kv: p.control.kv[0],
        velocity_filter: p.control.velocity_filter,
        drive_lag: p.plant.force_lag,
        delay: 0,
    };
    let f0 = l.min_stable_rate().unwrap();
    let run = |rate: f64| {
        let (_bus, mut lb) = lockstep(&p);
        let clock = lb.clock();
        let mut t = tracking(&p, rate, 0.5);
        let r = run_loop_with_clock(&mut lb, &mut t, &config(&p, rate), clock).unwrap();
        (r.stopped_early, t.max_error)
    };
    let (stop_hi, err_hi) = run(1.05 * f0);
    let (stop_lo, err_lo) = run(0.95 * f0);
    println!("delay-0 bound {f0:.1} Hz: above {err_hi:.2e} rad ({stop_hi:?}), below {err_lo:.2e} rad ({stop_lo:?})");
    assert!(stop_hi.is_none() && err_hi < 0.01, "{stop_hi:?} {err_hi}");
    assert!(stop_lo.is_some() || err_lo > 0.1, "{stop_lo:?} {err_lo}");
}

/// The master's endpoint of a lockstep run that stalls the master: after
/// the `at`-th SYNC the drives and the plant run on for `span` while the
/// master does nothing (a descheduled controller).
struct Stalling {
    lb: LockstepBus<VirtualEndpoint, PlantLegs>,
    syncs: u64,
    at: Vec<(u64, Duration)>,
}

impl Transport for Stalling {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        use embedded_can::Frame;
        let r = self.lb.send(frame);
        if frame.id() == embedded_can::Id::Standard(embedded_can::StandardId::new(0x080).unwrap()) {
            self.syncs += 1;
            if let Some(&(_, span)) = self.at.iter().find(|(n, _)| *n == self.syncs) {
                self.lb
                    .idle(span)
                    .map_err(|e| BusError::Simulation(e.to_string()))?;
            }
        }
        r
    }
    fn recv(&mut self, timeout: Duration) -> Result<Option<Received>, BusError> {
        self.lb.recv(timeout)
    }
    fn set_filters(&mut self, filters: &[Filter]) -> Result<(), BusError> {
        self.lb.set_filters(filters)
    }
    fn set_receive_own(&mut self, on: bool) -> Result<(), BusError> {
        self.lb.set_receive_own(on)
    }
    fn name(&self) -> &str {
        "stalling"
    }
}

/// Every frame seen by `obs` (stamped in simulated time), as (s, id, data).
fn capture(obs: &mut VirtualEndpoint) -> Vec<(f64, u16, Vec<u8>)> {
    use embedded_can::Frame;
    let mut v = Vec::new();
    while let Ok(Some(r)) = obs.recv(Duration::ZERO) {
        if let Received::Frame(f) = r {
            let id = match f.frame.id() {
                embedded_can::Id::Standard(s) => s.as_raw(),
                embedded_can::Id::Extended(_) => continue,
            };
            v.push((f.time.as_secs_f64(), id, f.frame.data().to_vec()));
        }
    }
    v
}

fn gaps(cap: &[(f64, u16, Vec<u8>)], id: u16) -> Vec<f64> {
    let t: Vec<f64> = cap.iter().filter(|f| f.1 == id).map(|f| f.0).collect();
    t.windows(2).map(|w| w[1] - w[0]).collect()
}

fn stalled_run(
    rate: f64,
    stalls: Vec<(u64, Duration)>,
    controller: &mut dyn CycleController,
) -> (LoopReport, Vec<(f64, u16, Vec<u8>)>) {
    let p = Params::default();
    let (bus, lb) = lockstep(&p);
    let mut obs = bus.endpoint();
    let clock = lb.clock();
    let mut st = Stalling {
        lb,
        syncs: 0,
        at: stalls,
    };
    let stop = StopRequest::new();
    let r = run_loop_stoppable(&mut st, controller, &config(&p, rate), clock, &stop).unwrap();
    (r, capture(&mut obs))
}

#[test]
fn after_a_stall_missed_slots_are_skipped_not_replayed() {
    let p = Params::default();
    let rate = 500.0;
    let period = 1.0 / rate;
    let mut t = tracking(&p, rate, 0.0);
    struct Short(Tracking);
    impl CycleController for Short {
        fn duration(&self) -> f64 {
            1.5
        }
        fn update(&mut self, t: f64, l: &[f64; 4], f: &[f64; 4]) -> Result<[f64; 4], ControlError> {
            self.0.update(t, l, f)
        }
        fn missed_cycle(&mut self) {
            self.0.missed_cycle()
        }
        fn hold_forces(&self) -> Option<[f64; 4]> {
            self.0.hold_forces()
        }
    }
    let _ = &mut t;
    let mut c = Short(t);
    // Stalls of 40, 60 and 7.3 ms (several slots, and a fraction).
    let stalls = vec![
        (100, Duration::from_millis(40)),
        (300, Duration::from_millis(60)),
        (500, Duration::from_micros(7300)),
    ];
    let (r, cap) = stalled_run(rate, stalls, &mut c);
    let g = gaps(&cap, 0x080);
    let min = g.iter().cloned().fold(f64::INFINITY, f64::min);
    let back_to_back = g.iter().filter(|&&x| x < period / 2.0 - 1e-9).count();
    println!(
        "SYNC gaps: min {:.3} ms, back to back {back_to_back}; skipped {} in {} stalls; cycles {}; stopped {:?}",
        min * 1e3,
        r.skipped_cycles,
        r.stalls,
        r.cycles,
        r.stopped_early
    );
    assert_eq!(back_to_back, 0, "{g:?}");
    assert!(min >= period / 2.0 - 1e-9);
    assert_eq!(r.stalls, 3);
    // 40 ms = 20 slots, 60 ms = 30, 7.3 ms = 3 (the slot in progress is sent late).
    assert!(
        (r.skipped_cycles as i64 - (19 + 29 + 3)).abs() <= 3,
        "{}",
        r.skipped_cycles
    );
    assert_eq!(r.cycles + r.skipped_cycles, (1.5 * rate) as u64);
}

/// Panics in its update at cycle `panic_at`; otherwise commands zero.
struct Panicky {
    n: u64,
    panic_at: u64,
    stall_after: bool,
}

impl CycleController for Panicky {
    fn duration(&self) -> f64 {
        1.0
    }
    fn update(&mut self, _t: f64, _l: &[f64; 4], _f: &[f64; 4]) -> Result<[f64; 4], ControlError> {
        self.n += 1;
        if self.n == self.panic_at {
            panic!("injected controller panic");
        }
        Ok([10.0; 4])
    }
    fn hold_forces(&self) -> Option<[f64; 4]> {
        Some([0.0; 4])
    }
}

#[test]
fn a_panicking_controller_gets_the_safe_stop() {
    let mut c = Panicky {
        n: 0,
        panic_at: 50,
        stall_after: false,
    };
    let (r, cap) = stalled_run(500.0, vec![], &mut c);
    let f = r.fault.expect("a fault record");
    assert!(f.text.contains("panicked"), "{}", f.text);
    assert_eq!(f.ramp_frames, 2);
    assert!(f.safe_state_cycle.is_some());
    assert!(!r.stop_timed_out);
    assert!(cap.iter().any(|x| x.1 == 0 && x.2 == [0x02, 0x00]));
    assert!(!c.stall_after);
}

#[test]
fn the_safe_stop_ramp_keeps_its_duration_after_a_stall() {
    // The controller panics in the cycle right after a 50 ms stall, so the
    // ramp starts with its slots in the past: its three actions (two
    // setpoint frames, NMT stop) must still be a period apart.
    let rate = 500.0;
    let period = 1.0 / rate;
    let mut c = Panicky {
        n: 0,
        panic_at: 101,
        stall_after: false,
    };
    let (r, cap) = stalled_run(rate, vec![(101, Duration::from_millis(50))], &mut c);
    let f = r.fault.expect("a fault record");
    assert_eq!(f.ramp_frames, 2, "{f:?}");
    let t_fault = cap.iter().filter(|x| x.1 == 0x080).nth(100).unwrap().0;
    // The ramp's setpoint frames (RPDO 0x200 + master... the setpoint id)
    // and the NMT stop after the last SYNC.
    let nmt = cap
        .iter()
        .find(|x| x.1 == 0 && x.2 == [0x02, 0x00])
        .unwrap()
        .0;
    let sp: Vec<f64> = cap
        .iter()
        .filter(|x| {
            x.0 >= t_fault
                && x.1 != 0x080
                && x.1 != 0
                && !(0x180..0x200).contains(&x.1)
                && !(0x700..0x780).contains(&x.1)
        })
        .map(|x| x.0)
        .filter(|&t| t <= nmt)
        .collect();
    println!("ramp frames at {:?}, NMT stop at {nmt}", sp);
    let ramp: Vec<f64> = sp.iter().rev().take(2).rev().cloned().collect();
    assert_eq!(ramp.len(), 2);
    assert!(ramp[1] - ramp[0] >= period - 1e-9, "{ramp:?}");
    assert!(nmt - ramp[1] >= period - 1e-9, "{ramp:?} {nmt}");
}

#[test]
fn the_master_heartbeat_keeps_its_period_at_a_low_rate() {
    // 5 Hz: a cycle of 200 ms, the heartbeat 50 ms (the drives' consumer
    // time 150 ms). Stand-in controller (no tracking at that rate).
    struct Zero;
    impl CycleController for Zero {
        fn duration(&self) -> f64 {
            2.0
        }
        fn update(&mut self, _: f64, _: &[f64; 4], _: &[f64; 4]) -> Result<[f64; 4], ControlError> {
            Ok([0.0; 4])
        }
    }
    let p = Params::default();
    let hb_ms = config(&p, 5.0).master.heartbeat_ms as f64;
    let (r, cap) = stalled_run(5.0, vec![], &mut Zero);
    // The master's heartbeat id: 0x700 + its node id (the one id of
    // 0x700.. that is not a drive's 1-4).
    let hb = gaps(&cap, 0x700 + config(&p, 5.0).master.node.get() as u16);
    let max = hb.iter().cloned().fold(0.0, f64::max);
    println!(
        "master heartbeat gaps at 5 Hz: max {:.1} ms ({} gaps); stopped {:?}",
        max * 1e3,
        hb.len(),
        r.stopped_early
    );
    assert!(hb.len() > 30);
    assert!(max <= hb_ms * 1e-3 * 1.2, "{max}");
    assert!(r.stopped_early.is_none(), "{:?}", r.stopped_early);
    let _ = SimClock::real_time;
}
