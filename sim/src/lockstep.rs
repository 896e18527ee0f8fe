//! Lockstep runs: the master loop and the simulated shoulder in simulated
//! time on one thread, so that the outcome does not depend on the machine's
//! load and is the same run after run.
//!
//! The master runs [`run_loop_with_clock`](shoulder_bus::master_loop::run_loop_with_clock)
//! on a [`LockstepBus`]: its endpoint of an in-process [`VirtualBus`], which
//! also owns the simulated drives (`DriveBank`: the core's drive state
//! machines) on a second endpoint of the same bus and the plant ([`Legs`]).
//! Every frame goes through the bus as in a real-time run. Time moves only
//! when the master waits: a receive with a timeout delivers everything on
//! the bus to the drives, lets them answer, and returns the first frame
//! for the master at the current time; only when there is none does it
//! advance the shared [`ManualClock`] (to the next plant step, or the end
//! of the timeout) and integrate the plant, the drives' commands evaluated
//! at every step. So one cycle is: the master sends SYNC at its due time →
//! the drives sample the plant (the sensors of the last step) and answer
//! with their feedback → the master receives the four, runs the controller
//! and sends the setpoints, all at that instant → it waits for the next
//! cycle, during which the drives apply the setpoints to the plant for
//! `period / step` plant steps. Computing takes no simulated time, so no
//! cycle is ever missed for want of CPU; a missed cycle, a late frame or a
//! fault can only come from the protocol or an injected fault.
//!
//! Any other [`Transport`] wrapper (the fault injector) may sit between the
//! master and the [`LockstepBus`], or between the drives and their
//! endpoint, as long as it reads time from the same clock
//! ([`crate::fault_inject::FaultyTransport::with_clock`]).

use crate::drives::{DriveBank, Legs, SimConfig, SimReport};
use crate::error::{Result, SimError};
use crate::model::{PlantLegs, ShoulderModel};
use shoulder_bus::clock::{ManualClock, SimClock};
use shoulder_bus::virtual_bus::{VirtualBus, VirtualEndpoint};
use shoulder_bus::{BusError, Filter, Received, Transport};
use shoulder_canopen::CanFrame;
use shoulder_params::Params;
use std::time::Duration;

/// The master's side of a lockstep run: its bus endpoint, and the simulated
/// drives and plant that run while the master waits. See the module docs.
pub struct LockstepBus<D: Transport, L: Legs + Send> {
    master: VirtualEndpoint,
    drives_bus: D,
    legs: L,
    bank: DriveBank,
    config: SimConfig,
    clock: ManualClock,
    step_ns: u64,
    report: SimReport,
    failure: Option<String>,
}

/// The plant step in whole nanoseconds, if it is one.
fn step_ns(step: f64) -> Result<u64> {
    let ns = (step * 1e9).round();
    if ns >= 1.0 && (step * 1e9 - ns).abs() < 1e-3 {
        Ok(ns as u64)
    } else {
        Err(SimError::StepNotWholeNs { step })
    }
}

impl<D: Transport, L: Legs + Send> LockstepBus<D, L> {
    /// The master on `master`, the drives on `drives_bus` (another
    /// endpoint of the same bus, possibly wrapped) around `legs`, at
    /// simulated time 0. `config.duration`, `time_scale` and the real-time
    /// budgets (`max_batch`, `batch_time`, `idle_wait`, `max_lag`) have no
    /// meaning here.
    pub fn new(master: VirtualEndpoint, drives_bus: D, legs: L, config: SimConfig) -> Result<Self> {
        Self::with_clock(master, drives_bus, legs, config, ManualClock::new())
    }

    /// [`LockstepBus::new`] on `clock` (still at 0), for wrappers made
    /// before the bus that must read the same time.
    pub fn with_clock(
        master: VirtualEndpoint,
        drives_bus: D,
        mut legs: L,
        config: SimConfig,
        clock: ManualClock,
    ) -> Result<Self> {
        config.validate().map_err(SimError::Config)?;
        let step_ns = step_ns(config.step)?;
        if clock.now_ns() != 0 {
            return Err(SimError::ClockNotAtZero);
        }
        let bank = DriveBank::new(&mut legs, &config);
        Ok(LockstepBus {
            master,
            drives_bus,
            legs,
            bank,
            config,
            clock,
            step_ns,
            report: SimReport::default(),
            failure: None,
        })
    }

    /// The clock of this run, for the master loop
    /// ([`shoulder_bus::master_loop::run_loop_with_clock`]) and any wrapper.
    pub fn clock(&self) -> SimClock {
        SimClock::manual(self.clock.clone())
    }

    /// The drives' transport (e.g. a fault injector's counters).
    pub fn drives_bus(&self) -> &D {
        &self.drives_bus
    }

    /// Everything on the bus for the drives is delivered at the current
    /// time, then the drives' own work (heartbeats, timeouts).
    fn service(&mut self) -> Result<()> {
        let now_us = self.clock.now_ns() / 1000;
        while let Some(r) = self.drives_bus.recv(Duration::ZERO)? {
            match r {
                Received::Frame(f) => {
                    self.bank
                        .deliver(&mut self.drives_bus, &f.frame, now_us, &mut self.report)?
                }
                Received::Error(_, c) => log::warn!("sim: {c}"),
            }
        }
        self.bank
            .poll(&mut self.drives_bus, now_us, &mut self.report)
    }

    /// Advances the clock to `to_ns` (at most to the next plant step) and
    /// integrates the plant over the steps that became due.
    fn advance(&mut self, to_ns: u64) -> std::result::Result<(), String> {
        let next_step = (self.report.steps + 1) * self.step_ns;
        self.clock.advance_to_ns(to_ns.min(next_step));
        while (self.report.steps + 1) * self.step_ns <= self.clock.now_ns() {
            self.bank
                .step(&mut self.legs, &self.config, &mut self.report);
            self.bank.read(&mut self.legs);
            if !self.legs.healthy() {
                return Err(format!(
                    "the plant diverged at t = {:.4} s; stopped",
                    self.report.steps as f64 * self.config.step
                ));
            }
        }
        Ok(())
    }

    /// Lets the drives and the plant run alone for `span` (simulated; the
    /// master sends nothing meanwhile, what reaches it is discarded): the
    /// drives' own reactions after the master stopped.
    pub fn idle(&mut self, span: Duration) -> Result<()> {
        let end = self.clock.now_ns().saturating_add(span.as_nanos() as u64);
        while self.clock.now_ns() < end {
            let left = Duration::from_nanos(end - self.clock.now_ns());
            self.recv(left)?;
        }
        Ok(())
    }

    /// Simulated time now (s).
    pub fn now_s(&self) -> f64 {
        self.clock.now_ns() as f64 * 1e-9
    }

    /// The simulation's report (wall time in `seconds`; nothing slips in
    /// lockstep) and the plant.
    pub fn into_parts(mut self) -> (SimReport, L) {
        self.report.lengths = self.bank.lengths();
        self.report.sync_losses = self.bank.sync_losses();
        (self.report, self.legs)
    }

    fn failed(&mut self, e: String) -> BusError {
        self.failure = Some(e.clone());
        BusError::Simulation(e)
    }
}

impl<D: Transport, L: Legs + Send> Transport for LockstepBus<D, L> {
    fn send(&mut self, frame: &CanFrame) -> std::result::Result<(), BusError> {
        if let Some(e) = &self.failure {
            return Err(BusError::Simulation(e.clone()));
        }
        self.master.send(frame)
    }

    /// The first frame for the master at the current simulated time, else
    /// the clock advances (drives and plant running) until one comes or
    /// `timeout` (simulated) has passed.
    fn recv(&mut self, timeout: Duration) -> std::result::Result<Option<Received>, BusError> {
        if let Some(e) = &self.failure {
            return Err(BusError::Simulation(e.clone()));
        }
        let end = self
            .clock
            .now_ns()
            .saturating_add(timeout.as_nanos().min(u64::MAX as u128) as u64);
        loop {
            if let Err(e) = self.service() {
                return Err(self.failed(e.to_string()));
            }
            if let Some(r) = self.master.recv(Duration::ZERO)? {
                return Ok(Some(r));
            }
            if self.clock.now_ns() >= end {
                return Ok(None);
            }
            if let Err(e) = self.advance(end) {
                return Err(self.failed(e));
            }
        }
    }

    fn set_filters(&mut self, filters: &[Filter]) -> std::result::Result<(), BusError> {
        self.master.set_filters(filters)
    }

    fn set_receive_own(&mut self, on: bool) -> std::result::Result<(), BusError> {
        self.master.set_receive_own(on)
    }

    fn name(&self) -> &str {
        self.master.name()
    }
}

/// The simulated shoulder of `params` (the plant at the sample
/// trajectory's start, its drives holding it; `[plant]` step and force
/// limit) on a new endpoint of `bus`, with the master on another: what
/// `host --iface virtual run --lockstep` and `firmware-sim can --lockstep`
/// drive. The same plant as [`crate::virtual_sim::VirtualSim`].
pub fn shoulder(
    bus: &VirtualBus,
    params: &Params,
) -> Result<LockstepBus<VirtualEndpoint, PlantLegs>> {
    shoulder_configured(
        bus,
        params,
        [crate::drives::SimDrive::default(); 4],
        crate::miswire::Miswiring::none(),
    )
}

/// [`shoulder`] with these kinds of drive
/// ([`crate::virtual_sim::sim_drives`]).
pub fn shoulder_with(
    bus: &VirtualBus,
    params: &Params,
    drives: [crate::drives::SimDrive; 4],
) -> Result<LockstepBus<VirtualEndpoint, PlantLegs>> {
    shoulder_configured(bus, params, drives, crate::miswire::Miswiring::none())
}

/// [`shoulder`] with these kinds of drive, miswired as `miswire` says.
pub fn shoulder_configured(
    bus: &VirtualBus,
    params: &Params,
    drives: [crate::drives::SimDrive; 4],
    miswire: crate::miswire::Miswiring,
) -> Result<LockstepBus<VirtualEndpoint, PlantLegs>> {
    let model = ShoulderModel::from_params(params)?;
    let mut config = crate::virtual_sim::sim_config(&model);
    config.drives = drives;
    config.miswire = miswire;
    let start = model.sample_trajectory()?.sample(0.0).theta;
    let legs = PlantLegs::new(model.dynamics, model.plant, start)?;
    let drives = bus.endpoint();
    let master = bus.endpoint();
    let lb = LockstepBus::new(master, drives, legs, config)?;
    // A capture on this bus is stamped in simulated time (deterministic).
    bus.stamp_with(lb.clock());
    Ok(lb)
}

/// `--lockstep` is for the in-process bus at the real-time scale only.
pub fn check_lockstep(iface: &str, time_scale: f64) -> Result<()> {
    if iface != shoulder_bus::VIRTUAL {
        return Err(SimError::Argument {
            arg: "--lockstep",
            message: format!(
                "needs --iface virtual: lockstep runs the simulated drives in simulated time \
                 inside this process, which a real CAN interface ({iface}) cannot"
            ),
        });
    }
    if time_scale != 1.0 {
        return Err(SimError::Argument {
            arg: "--lockstep",
            message:
                "cannot be combined with --time-scale (lockstep time is simulated, not scaled \
                      wall time)"
                    .into(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use shoulder_canopen::master::{Master, MasterConfig, Phase};

    /// A plant that stays where it is.
    struct Still;
    impl Legs for Still {
        fn advance_to(&mut self, _t: f64, _c: &[f64; 4]) {}
        fn sensors(&mut self) -> ([f64; 4], [f64; 4]) {
            ([0.25; 4], [10.0; 4])
        }
    }

    #[test]
    fn time_moves_only_while_the_master_waits_and_in_plant_steps() {
        let bus = VirtualBus::new();
        let mut lb =
            LockstepBus::new(bus.endpoint(), bus.endpoint(), Still, SimConfig::default()).unwrap();
        let clock = lb.clock();
        assert_eq!(clock.now_us(), 0);
        // The drives' boot-up messages come at once, at time 0; then
        // nothing: the timeout passes in simulated time.
        let mut boot = 0;
        while let Some(r) = lb.recv(Duration::from_micros(250)).unwrap() {
            assert!(matches!(r, Received::Frame(f) if f.frame.raw_id() & 0x780 == 0x700));
            assert_eq!(clock.now_us(), 0);
            boot += 1;
        }
        assert_eq!(boot, 4);
        assert_eq!(clock.now_us(), 250);
        let (report, _) = lb.into_parts();
        // 0.1 ms plant steps: two of them are due at 0.25 ms.
        assert_eq!(report.steps, 2);
    }

    #[test]
    fn a_request_is_answered_at_the_same_instant() {
        let bus = VirtualBus::new();
        let mut lb =
            LockstepBus::new(bus.endpoint(), bus.endpoint(), Still, SimConfig::default()).unwrap();
        let clock = lb.clock();
        let mut m = Master::new(MasterConfig::default());
        m.begin(clock.now_us());
        // Bring-up through the real master state machine: every answer
        // comes at once, time only passes in the master's waits.
        let mut waits = 0;
        while m.phase() != Phase::Operational {
            let (out, _) = m.poll::<CanFrame>(clock.now_us());
            for f in &out {
                lb.send(f).unwrap();
            }
            match lb.recv(Duration::from_micros(500)).unwrap() {
                Some(Received::Frame(f)) => {
                    m.on_frame(&f.frame, clock.now_us());
                }
                Some(Received::Error(..)) => panic!("error frame"),
                None => waits += 1,
            }
            assert!(m.fault().is_none(), "{:?}", m.phase());
            assert!(waits < 1000, "no bring-up");
        }
        // Each empty wait advanced exactly 0.5 ms, nothing else did.
        assert_eq!(clock.now_us(), waits * 500);
    }
}
