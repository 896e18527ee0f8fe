//! Running one scenario: the real master loop and the real simulated drives,
//! with the scenario's faults, observed from a third endpoint.

use super::judge::judge;
use super::{
    CampaignSettings, ControlInjection, Expect, Outcome, Scenario, Side, TrajectoryChoice,
};
use crate::drives::{run_sim, SimConfig};
use crate::error::{Result, SimError};
use crate::fault_inject::{
    CycleCounter, FaultAction, FaultSpec, FaultyLegs, FaultyTransport, SensorFault,
};
use crate::lockstep::LockstepBus;
use crate::model::{PlantLegs, ShoulderModel, Tracking};
use shoulder_bus::clock::{ManualClock, SimClock};
use shoulder_bus::master_loop::{
    run_loop, run_loop_with_clock, ControlError, CycleController, LoopConfig, LoopReport,
};
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::{Received, TimedFrame, Transport};
use shoulder_canopen::cob_id;
use shoulder_canopen::emcy::code;
use shoulder_canopen::message::Message;
use shoulder_canopen::supervision::ControlFault;
use shoulder_core::control::{ControlLaw, FkMethod};
use shoulder_core::distribution::null_vector;
use shoulder_core::trajectory::{Trajectory, ViaPoint};
use shoulder_core::{kinematics, Pose};
use shoulder_params::Params;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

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
    ) -> std::result::Result<[f64; 4], ControlError> {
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

fn bad_trajectory(model: &ShoulderModel) -> Result<Trajectory<f64>> {
    let pts = [
        ViaPoint::new(0.0, 0.0, 0.0, 0.0),
        ViaPoint::new(1.0, 0.7, 0.0, 0.0),
        ViaPoint::new(2.0, 0.0, 0.0, 0.0),
    ];
    Trajectory::new(&pts, &model.geometry).map_err(SimError::TrajectoryRejected)
}

/// Inside the workspace but far too fast to follow: 0.4 rad on every axis
/// in 40 ms and back (the reproduction of issue 14).
fn too_fast_trajectory(model: &ShoulderModel) -> Result<Trajectory<f64>> {
    let pts = [
        ViaPoint::new(0.0, 0.0, 0.0, 0.0),
        ViaPoint::new(0.04, 0.4, -0.4, 0.4),
        ViaPoint::new(0.08, -0.4, 0.4, -0.4),
        ViaPoint::new(0.12, 0.0, 0.0, 0.0),
    ];
    Trajectory::new(&pts, &model.geometry).map_err(SimError::TrajectoryRejected)
}

/// Runs one scenario.
pub fn run_one(
    s: &Scenario,
    params: &Params,
    args: &CampaignSettings,
    config: &LoopConfig,
) -> Result<Outcome> {
    // A scenario may change the parameter file (e.g. gains 0).
    let changed;
    let params = match s.params {
        Some(change) => {
            let mut p = params.clone();
            change(&mut p);
            changed = p;
            &changed
        }
        None => params,
    };
    let model = ShoulderModel::from_params(params)?;
    let limit = config.master.force_limit::<f64>();
    // A changed parameter file or trajectory acts from the first cycle.
    let from_start = s.params.is_some() || s.trajectory == TrajectoryChoice::TooFast;
    let at = if from_start { 0 } else { args.inject_at };
    let duration = s
        .duration
        .unwrap_or(args.duration)
        .max(s.min_duration.unwrap_or(0.0));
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
        stop_limit: params.geometry.workspace_limit + params.supervision.stop_margin,
        nan_sent: 0,
        nan_refused: 0,
        limit_violations: 0,
        cycles: 0,
        missed: 0,
        drives_self_held: false,
        sync_losses: 0,
        failures: Vec::new(),
    };
    let trajectory = match s.trajectory {
        TrajectoryChoice::Outside => bad_trajectory(&model),
        TrajectoryChoice::TooFast => too_fast_trajectory(&model),
        TrajectoryChoice::Sample => model.sample_trajectory(),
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
    let controller =
        model.controller(ControlLaw::ComputedTorque, FkMethod::ClosedForm, args.rate)?;
    let mut ctl = ScenarioController {
        inner: Tracking::new(controller, trajectory, 0.0, false)
            .supervised(model.supervisor(args.rate)?),
        duration,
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
    let theta0 = model.sample_trajectory()?.sample(0.0).theta;
    let legs = PlantLegs::new(model.dynamics, model.plant, theta0)?;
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
        let (sim_result, max_angle) = sim.join().map_err(|_| SimError::ThreadPanicked)?;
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
    let frames = obs.join().map_err(|_| SimError::ObserverPanicked)?;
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
            Err(_) if f.frame.raw_id() == u32::from(cob_id::RPDO_SETPOINTS) => o.nan_sent += 1,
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

/// The loop configuration of the campaign at `rate_hz`.
pub fn loop_config(rate_hz: f64) -> LoopConfig {
    LoopConfig::at_rate(rate_hz)
}
