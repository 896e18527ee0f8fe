//! The controller node in lockstep with its simulated shoulder, in one
//! single-threaded, allocation-free image: the CANopen [`Master`] and the
//! core's `f32` [`Controller`] (the node), and four [`DriveNode`]s around
//! the `f64` [`Plant`] (the shoulder), joined by an in-image bus (a frame
//! queue). Time is simulated: a 100 µs plant step at a time, a SYNC every
//! millisecond, as `shoulder_sim::lockstep` does on the host, reduced to
//! what an MCU can hold.
//!
//! One cycle: the master's [`Master::poll`] (heartbeat, timeouts), its
//! SYNC → the drives answer with the feedback they sample from the plant's
//! last sensor reading → the master decodes it → the controller computes
//! the forces from the lengths and forces in `f32` → the master encodes the
//! setpoint RPDO → the drives apply it for the ten plant steps of the
//! cycle. The parts the node would run on an MCU ([`Part::Master`],
//! [`Part::Controller`], [`Part::Trajectory`]) are metered by a
//! [`Meter`] (on the emulated Cortex-M4F: counted instructions).
//!
//! Simplifications against the host's lockstep (`shoulder_sim::drives`):
//! a holding drive keeps the force it applied last (no local position
//! loop; in this run the drives hold only during the bring-up, at the
//! gravity-hold forces the plant starts with); a drive's frames reach
//! only the master, the master's reach every drive.

use embedded_can::Frame as _;
use heapless::Deque;
use nalgebra::Vector3;
use shoulder_canopen::drive::{DriveCommand, DriveConfig, DriveNode, DriveSample};
use shoulder_canopen::master::{Master, MasterConfig, Phase};
use shoulder_canopen::{CanFrame, NodeId};
use shoulder_core::control::FkMethod;
use shoulder_core::distribution::{self, DistributionOptions};
use shoulder_core::dynamics::{DynamicsParams, JointState};
use shoulder_core::geometry::GeometryParams;
use shoulder_core::trajectory::samples;
use shoulder_core::{
    Controller, ControllerParams, Dynamics, ForceSetpoints, Geometry, LegLengths, SensorReadings,
    Trajectory,
};
use shoulder_plant::{Plant, PlantParams};

/// Control period (µs): 1 kHz.
pub const PERIOD_US: u64 = 1000;
/// Plant step (µs), the plant's default `dt` (docs/design.md §2).
pub const STEP_US: u64 = 100;
/// Longest bring-up (µs of simulated time) before the run gives up.
pub const BRING_UP_LIMIT_US: u64 = 3_000_000;

/// The metered parts of a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The CANopen master: poll, SYNC, the four feedback frames, the
    /// setpoint frame.
    Master = 0,
    /// `Controller::update`: FK, model, control law, force distribution.
    Controller = 1,
    /// The desired state from the trajectory.
    Trajectory = 2,
    /// Of [`Part::Master`]: poll and SYNC.
    MasterSync = 3,
    /// Of [`Part::Master`]: the four feedback frames decoded, the lengths
    /// and forces converted.
    MasterFeedback = 4,
    /// Of [`Part::Master`]: the setpoint frame.
    MasterSetpoints = 5,
}

/// Number of [`Part`]s.
pub const PARTS: usize = 6;

/// Measures a part of a cycle (instructions on the target, nothing on
/// the host).
pub trait Meter {
    /// A reading of a free-running counter.
    fn read(&mut self) -> u32;
    /// What the difference of two readings with nothing between them
    /// reads (subtracted from every measurement).
    fn overhead(&self) -> u32 {
        0
    }
    /// Called before a metered part of the node (outside the count): the
    /// target paints the stack below here.
    fn stack_enter(&mut self) {}
    /// Called after it (outside the count): the target finds how deep the
    /// part went.
    fn stack_leave(&mut self) {}
}

/// The count since reading `a`, less the meter's overhead (not inlined,
/// so that every measurement costs the same as the calibration's).
#[inline(never)]
pub fn since(meter: &mut dyn Meter, a: u32) -> u32 {
    meter.read().wrapping_sub(a).wrapping_sub(meter.overhead())
}

/// A meter that counts nothing (the host twin).
pub struct NoMeter;

impl Meter for NoMeter {
    fn read(&mut self) -> u32 {
        0
    }
}

/// Sum, worst and count of one part's measurements.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    /// Sum of the measurements.
    pub sum: u64,
    /// Largest measurement.
    pub max: u32,
    /// Number of measurements.
    pub count: u32,
}

impl Tally {
    /// Adds one measurement.
    pub fn add(&mut self, x: u32) {
        self.sum += u64::from(x);
        self.max = self.max.max(x);
        self.count += 1;
    }

    /// Mean (rounded down); 0 without measurements.
    pub fn mean(&self) -> u64 {
        self.sum.checked_div(u64::from(self.count)).unwrap_or(0)
    }
}

/// What one cycle produced, as bits (compared bit for bit with the host).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record {
    /// Cycle number (0 = the first SYNC).
    pub cycle: u32,
    /// The setpoint RPDO's raw forces (0.1 N).
    pub setpoints_raw: [i16; 4],
    /// The controller's estimate of the angles, `f32` bits.
    pub estimate_bits: [u32; 3],
    /// The plant's true angles after the cycle, `f64` bits.
    pub plant_bits: [u64; 3],
    /// The controller's status flags (bit 0 FK fallback, 1 limited, 2
    /// saturated, 3 force sensor fault, 4 fault).
    pub status: u8,
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeError {
    /// The parameters were rejected (a default changed?).
    Setup(&'static str),
    /// The master did not reach Operational in [`BRING_UP_LIMIT_US`].
    BringUpTimeout,
    /// The master left Operational or raised a fault, at this cycle.
    Fault(u32),
    /// The drives' feedback was incomplete at this cycle.
    Incomplete(u32),
    /// The in-image bus overflowed (more than its capacity queued).
    BusOverflow,
}

/// Which way a frame travels on the in-image bus.
#[derive(Clone, Copy)]
enum Dir {
    ToMaster,
    ToDrives,
}

/// The node and its simulated shoulder.
pub struct Node {
    master: Master,
    drives: [DriveNode; 4],
    commands: [f64; 4],
    plant: Plant<f64>,
    sensors: SensorReadings<f64>,
    controller: Controller<f32>,
    trajectory: Trajectory<f32>,
    bus: Deque<(Dir, CanFrame), 32>,
    now_us: u64,
    cycle: u32,
    start_us: u64,
    tallies: [Tally; PARTS],
}

impl Node {
    /// The default shoulder (every parameter at its default, the sample
    /// tracking trajectory) with the controller's FK `fk`.
    pub fn new(fk: FkMethod) -> Result<Self, NodeError> {
        let gp = GeometryParams::default();
        let g64 = Geometry::<f64>::new(&gp).map_err(|_| NodeError::Setup("geometry"))?;
        let g32 = Geometry::<f32>::new(&gp).map_err(|_| NodeError::Setup("geometry"))?;
        let dp = DynamicsParams::default();
        let d64 = Dynamics::new(g64, &dp).map_err(|_| NodeError::Setup("dynamics"))?;
        let d32 = Dynamics::new(g32, &dp).map_err(|_| NodeError::Setup("dynamics"))?;
        let trajectory =
            samples::tracking::<f32>(&g32).map_err(|_| NodeError::Setup("trajectory"))?;
        let t64 = samples::tracking::<f64>(&g64).map_err(|_| NodeError::Setup("trajectory"))?;
        let theta0: Vector3<f64> = t64.sample(t64.start_time()).theta;
        let pp = PlantParams::default();
        let mut plant = Plant::new(d64, pp, theta0).map_err(|_| NodeError::Setup("plant"))?;
        // The drives start holding the gravity load, as `firmware-sim`'s
        // plant does (minimum 2-norm forces).
        let terms = d64.terms(&JointState::at_rest(theta0));
        let hold = distribution::distribute(
            &terms.j_theta,
            &terms.g,
            &DistributionOptions {
                limit: pp.force_limit,
                ..DistributionOptions::default()
            },
        );
        plant.set_forces(&hold.forces);
        let commands = hold.forces.0;
        let sensors = plant.read_sensors();
        let params = ControllerParams::<f32> {
            fk,
            ..ControllerParams::default()
        };
        let controller = Controller::new(d32, params).map_err(|_| NodeError::Setup("control"))?;
        let node = |i: u8| NodeId::new(i).ok_or(NodeError::Setup("node id"));
        let drives = [
            DriveNode::new(DriveConfig::new(node(1)?)),
            DriveNode::new(DriveConfig::new(node(2)?)),
            DriveNode::new(DriveConfig::new(node(3)?)),
            DriveNode::new(DriveConfig::new(node(4)?)),
        ];
        let master = Master::new(MasterConfig {
            cycle_period_us: PERIOD_US as u32,
            ..MasterConfig::default()
        });
        Ok(Node {
            master,
            drives,
            commands,
            plant,
            sensors,
            controller,
            trajectory,
            bus: Deque::new(),
            now_us: 0,
            cycle: 0,
            start_us: 0,
            tallies: [Tally::default(); PARTS],
        })
    }

    /// The measurements so far, indexed by [`Part`].
    pub fn tallies(&self) -> &[Tally; PARTS] {
        &self.tallies
    }

    /// Simulated time (µs).
    pub fn now_us(&self) -> u64 {
        self.now_us
    }

    fn queue(&mut self, dir: Dir, frame: CanFrame) -> Result<(), NodeError> {
        self.bus
            .push_back((dir, frame))
            .map_err(|_| NodeError::BusOverflow)
    }

    /// Delivers everything queued (and what the answers queue) at the
    /// current time. The master's part is metered when `meter` is given.
    fn route(&mut self, mut meter: Option<&mut dyn Meter>) -> Result<(), NodeError> {
        while let Some((dir, frame)) = self.bus.pop_front() {
            match dir {
                Dir::ToMaster => {
                    let now = self.now_us;
                    let m = &mut self.master;
                    match meter.as_deref_mut() {
                        Some(meter) => {
                            meter.stack_enter();
                            let a = meter.read();
                            m.on_frame(&frame, now);
                            let n = since(meter, a);
                            meter.stack_leave();
                            self.tallies[Part::Master as usize].sum += u64::from(n);
                        }
                        None => {
                            m.on_frame(&frame, now);
                        }
                    }
                }
                Dir::ToDrives => {
                    for i in 0..4 {
                        let sample = DriveSample {
                            position_m: self.sensors.lengths.0[i],
                            force_n: self.sensors.forces[i],
                        };
                        let r = self.drives[i].on_frame(&frame, self.now_us, &sample);
                        for f in r.frames {
                            self.queue(Dir::ToMaster, f)?;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// One plant step with the drives' commands, then the drives' own work.
    fn step(&mut self) -> Result<(), NodeError> {
        for (c, d) in self.commands.iter_mut().zip(&self.drives) {
            if let DriveCommand::Force(f) = d.command::<f64>() {
                *c = f;
            }
        }
        self.sensors = self.plant.advance(&ForceSetpoints(self.commands), 1);
        self.now_us += STEP_US;
        for i in 0..4 {
            let out = self.drives[i].poll::<CanFrame>(self.now_us);
            for f in out {
                self.queue(Dir::ToMaster, f)?;
            }
        }
        self.route(None)
    }

    /// Boots the drives and brings them up (NMT, SDO configuration,
    /// Operational) in simulated time.
    pub fn bring_up(&mut self) -> Result<(), NodeError> {
        self.master.begin(self.now_us);
        while self.now_us < BRING_UP_LIMIT_US {
            let (out, _) = self.master.poll::<CanFrame>(self.now_us);
            for f in out {
                self.queue(Dir::ToDrives, f)?;
            }
            self.route(None)?;
            match self.master.phase() {
                Phase::Operational => {
                    // The first SYNC on the next whole period.
                    self.start_us = self.now_us.div_ceil(PERIOD_US) * PERIOD_US;
                    while self.now_us < self.start_us {
                        self.step()?;
                    }
                    return Ok(());
                }
                Phase::Fault(_) => return Err(NodeError::Fault(0)),
                _ => {}
            }
            self.step()?;
        }
        Err(NodeError::BringUpTimeout)
    }

    /// One control cycle at the current time (a whole period after the
    /// last), then the plant over the period.
    pub fn cycle(&mut self, meter: &mut dyn Meter) -> Result<Record, NodeError> {
        let k = self.cycle;
        let now = self.now_us;
        // The master: poll and SYNC.
        meter.stack_enter();
        let a = meter.read();
        let (out, _) = self.master.poll::<CanFrame>(now);
        let sync = self.master.sync::<CanFrame>(now);
        let sync_n = since(meter, a);
        meter.stack_leave();
        for f in out {
            self.queue(Dir::ToDrives, f)?;
        }
        let sync = sync.ok_or(NodeError::Fault(k))?;
        self.queue(Dir::ToDrives, sync)?;
        // The feedback (the master's decoding is metered in `route`).
        let before = self.tallies[Part::Master as usize].sum;
        self.route(Some(meter))?;
        let decoding = self.tallies[Part::Master as usize].sum - before;
        self.tallies[Part::Master as usize].sum = before;
        let mut feedback_n = decoding as u32;
        meter.stack_enter();
        let a = meter.read();
        let complete = self.master.cycle_complete();
        let mut lengths = [0.0f32; 4];
        let mut forces = [0.0f32; 4];
        for (i, fb) in self.master.feedback().iter().enumerate() {
            if let Some(fb) = fb {
                lengths[i] = fb.position::<f32>();
                forces[i] = fb.force::<f32>();
            }
        }
        feedback_n = feedback_n.wrapping_add(since(meter, a));
        meter.stack_leave();
        if !complete {
            return Err(NodeError::Incomplete(k));
        }
        // The desired state at the SYNC.
        meter.stack_enter();
        let a = meter.read();
        let t = (now - self.start_us) as f32 * 1e-6;
        let desired = self.trajectory.sample(self.trajectory.start_time() + t);
        let n = since(meter, a);
        meter.stack_leave();
        self.tallies[Part::Trajectory as usize].add(n);
        // The controller.
        meter.stack_enter();
        let a = meter.read();
        let out = self
            .controller
            .update(&LegLengths(lengths), &forces, &desired);
        let n = since(meter, a);
        meter.stack_leave();
        self.tallies[Part::Controller as usize].add(n);
        let s = out.status;
        let status = (s.fk_fallback as u8)
            | (s.limited as u8) << 1
            | (s.saturated as u8) << 2
            | (s.force_sensor_fault as u8) << 3
            | (s.fault as u8) << 4;
        // The setpoint frame.
        meter.stack_enter();
        let a = meter.read();
        if s.saturated {
            self.master.note_upstream_saturation();
        }
        let sp = self
            .master
            .setpoints::<CanFrame, f32>(&out.setpoints.0, now);
        let setpoints_n = since(meter, a);
        meter.stack_leave();
        self.tallies[Part::MasterSync as usize].add(sync_n);
        self.tallies[Part::MasterFeedback as usize].add(feedback_n);
        self.tallies[Part::MasterSetpoints as usize].add(setpoints_n);
        let master_n = sync_n.wrapping_add(feedback_n).wrapping_add(setpoints_n);
        self.tallies[Part::Master as usize].add(master_n);
        let (frames, _) = sp.map_err(|_| NodeError::Fault(k))?;
        // The record keeps the raw fields of the first setpoint frame (with
        // the power-on mappings the one 0x200 broadcast of all four forces).
        let mut raw = [0i16; 4];
        if let Some(first) = frames.first() {
            for (r, c) in raw.iter_mut().zip(first.data().chunks_exact(2)) {
                *r = i16::from_le_bytes([c[0], c[1]]);
            }
        }
        for frame in frames {
            self.queue(Dir::ToDrives, frame)?;
        }
        self.route(None)?;
        if self.master.fault().is_some() {
            return Err(NodeError::Fault(k));
        }
        // The plant over the period.
        for _ in 0..PERIOD_US / STEP_US {
            self.step()?;
        }
        self.cycle += 1;
        let th = self.plant.state().joint.theta;
        Ok(Record {
            cycle: k,
            setpoints_raw: raw,
            estimate_bits: [
                out.estimate.theta[0].to_bits(),
                out.estimate.theta[1].to_bits(),
                out.estimate.theta[2].to_bits(),
            ],
            plant_bits: [th[0].to_bits(), th[1].to_bits(), th[2].to_bits()],
            status,
        })
    }
}
