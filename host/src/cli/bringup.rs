//! `host bringup`: the staged bring-up of a new (or rewired) machine
//! (issue 14; docs/bringup.md). Each stage is gated: a stage that fails
//! names its cause and ends the procedure, which always ends safe (every
//! motion stage ends with the master loop's stop: ramp to hold, NMT stop,
//! the drives' Stopped heartbeats awaited; the procedure ends with NMT stop
//! to every node, confirmed by heartbeat).
//!
//! 1. identify: the four drives answer (heartbeat) with the identity of the
//!    configuration (`0x1018`: vendor, product, serial 1000 + node id);
//! 2. configuration: the objects the master relies on read back at their
//!    configured power-on values (`0x1006`, `0x1016:01`, `0x1017`,
//!    `0x2000`, `0x2001:01/02`);
//! 4. sensors at rest (before any motion): the four leg lengths consistent
//!    (FK residual; the legs are redundant), their noise;
//! 3. the force path and small, slow axis motions under tight force and
//!    motion limits: each drive's measured force follows its own setpoint
//!    (sign, the right leg, at all); each leg's length change against the
//!    inverse kinematics of the axis motion (sign, scale);
//! 5. hold: the commanded hold drifts less than a limit;
//! 6. closed loop: the sample trajectory at half speed and half gains, then
//!    as `host run` runs it.
//!
//! With `--iface virtual` the simulated shoulder runs in-process
//! (`--lockstep`: in simulated time), optionally miswired (`--miswire`,
//! [`shoulder_sim::miswire`]).

use super::write_out;
use crate::error::{HostError, Result};
use clap::Args;
use nalgebra::Vector3;
use serde_json::{json, Value};
use shoulder_bus::clock::SimClock;
use shoulder_bus::master_loop::{run_loop_stoppable, ControlError, CycleController, LoopConfig};
use shoulder_bus::sdo_tool;
use shoulder_bus::signals;
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::{Received, Transport, VIRTUAL};
use shoulder_canopen::drive::{SIM_PRODUCT_CODE, SIM_VENDOR_ID};
use shoulder_canopen::message::Message;
use shoulder_canopen::nmt::{Nmt, NmtCommand, NmtState};
use shoulder_canopen::supervision::ControlFault;
use shoulder_canopen::{od, CanFrame, NodeId};
use shoulder_core::control::{ControlLaw, FkMethod};
use shoulder_core::fk::{closed_form, FkOptions};
use shoulder_core::kinematics::{inverse_kinematics, LegLengths, Pose};
use shoulder_core::trajectory::{Trajectory, ViaPoint};
use shoulder_params::Params;
use shoulder_sim::drives::SimDrive;
use shoulder_sim::miswire::Miswiring;
use shoulder_sim::model::{ShoulderModel, Tracking};
use shoulder_sim::virtual_sim::VirtualSim;
use std::io::Write;
use std::time::{Duration, Instant};

/// `bringup` options.
#[derive(Debug, Clone, Args)]
pub struct BringupArgs {
    /// Control rate of the motion stages (Hz).
    #[arg(long, default_value_t = 500.0)]
    pub rate: f64,
    /// With `--iface virtual`: a miswiring fault of the simulated machine
    /// (repeatable): legs-swapped:I,J, force-inverted:I, lvdt-offset:I:M,
    /// lvdt-scale:I:S, nodes-swapped:I,J, stuck:I.
    #[arg(long, value_name = "FAULT")]
    pub miswire: Vec<String>,
    /// With `--iface virtual`: the simulated shoulder in simulated time on
    /// the master's thread (deterministic, fast).
    #[arg(long)]
    pub lockstep: bool,
    /// Force limit of stages 3 and 5 (N): written to the drives (`0x2000`)
    /// and applied by the master.
    #[arg(long, default_value_t = 300.0)]
    pub force_limit: f64,
    /// Amplitude of the stage-3 axis motions (rad).
    #[arg(long, default_value_t = 0.03)]
    pub amplitude: f64,
}

/// The limits of the stages (docs/bringup.md says why each is what it is).
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Stage 4: largest RMS FK residual of the lengths at rest (m).
    pub rest_residual: f64,
    /// Stage 4: largest standard deviation of a leg length at rest (m).
    pub rest_noise: f64,
    /// Stage 3: the uniform (torque-free) preload (N).
    pub preload: f64,
    /// Stage 3: a drive whose force misses its setpoint by more than this
    /// RMS (N) is checked against the other explanations.
    pub force_rms: f64,
    /// Stage 3: largest relative error of a leg's length change against
    /// the inverse kinematics of the axis motion.
    pub scale_tolerance: f64,
    /// Stages 3, 5: largest tracking error (rad; `[supervision]
    /// max_tracking_error` during these stages).
    pub tracking: f64,
    /// Stages 3, 5: largest angle rate (rad/s).
    pub angular_rate: f64,
    /// Stages 3, 5: largest leg speed (m/s).
    pub leg_rate: f64,
    /// Stage 5: largest drift of the hold (rad).
    pub hold_drift: f64,
    /// Stage 6: largest tracking error at half speed and gains (rad).
    pub reduced_error: f64,
    /// Stage 6: largest tracking error at full speed (rad).
    pub full_error: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            rest_residual: 1e-4,
            rest_noise: 2e-5,
            preload: 50.0,
            force_rms: 1.0,
            scale_tolerance: 0.05,
            tracking: 0.02,
            angular_rate: 0.3,
            leg_rate: 0.05,
            hold_drift: 2e-3,
            reduced_error: 0.02,
            full_error: 0.02,
        }
    }
}

/// Why a stage failed.
#[derive(Debug, Clone, PartialEq)]
pub enum Cause {
    /// A node did not answer.
    Missing(u8),
    /// Two nodes answer with each other's identity (node-id switches).
    NodesSwapped(u8, u8),
    /// A node's identity differs from the configuration.
    Identity(u8),
    /// A configuration object differs from the configuration.
    Config(u8),
    /// A leg's LVDT reads off the others at rest.
    LvdtOffset(u8),
    /// The lengths at rest are inconsistent, leg unknown.
    Inconsistent,
    /// A leg's length is noisier than the limit.
    Noise(u8),
    /// A drive applies the opposite of its setpoint.
    ForceInverted(u8),
    /// The setpoints of two drives act on each other's legs.
    LegsSwapped(u8, u8),
    /// A drive's force does not follow its setpoint.
    NotFollowing(u8),
    /// A leg's length changes opposite to the prediction.
    LengthSign(u8),
    /// A leg's length change is off in scale.
    LvdtScale(u8),
    /// The hold drifted.
    Drift,
    /// The tracking error exceeded the stage's limit.
    Tracking,
    /// The stage's run stopped early for another reason.
    Stopped,
}

impl Cause {
    /// Short name (the JSON `cause.kind`).
    pub fn kind(&self) -> &'static str {
        match self {
            Cause::Missing(_) => "missing",
            Cause::NodesSwapped(..) => "nodes-swapped",
            Cause::Identity(_) => "identity",
            Cause::Config(_) => "config",
            Cause::LvdtOffset(_) => "lvdt-offset",
            Cause::Inconsistent => "inconsistent",
            Cause::Noise(_) => "noise",
            Cause::ForceInverted(_) => "force-inverted",
            Cause::LegsSwapped(..) => "legs-swapped",
            Cause::NotFollowing(_) => "stuck",
            Cause::LengthSign(_) => "length-sign",
            Cause::LvdtScale(_) => "lvdt-scale",
            Cause::Drift => "drift",
            Cause::Tracking => "tracking",
            Cause::Stopped => "stopped",
        }
    }

    /// The legs (or nodes) concerned (the JSON `cause.legs`).
    pub fn legs(&self) -> Vec<u8> {
        match *self {
            Cause::Missing(a)
            | Cause::Identity(a)
            | Cause::Config(a)
            | Cause::LvdtOffset(a)
            | Cause::Noise(a)
            | Cause::ForceInverted(a)
            | Cause::NotFollowing(a)
            | Cause::LengthSign(a)
            | Cause::LvdtScale(a) => vec![a],
            Cause::NodesSwapped(a, b) | Cause::LegsSwapped(a, b) => vec![a, b],
            _ => vec![],
        }
    }
}

/// One stage's result.
#[derive(Debug, Clone)]
pub struct Stage {
    /// Stage number (1..=6, in the numbering; 4 runs before 3).
    pub number: u8,
    /// Name.
    pub name: &'static str,
    /// What was measured (human text).
    pub detail: String,
    /// The cause when the stage failed.
    pub cause: Option<Cause>,
    /// The figures (JSON).
    pub figures: Value,
}

/// The drives of the procedure and how they are reached.
struct Machine {
    bus: Box<dyn Transport>,
    clock: Option<SimClock>,
    sim: Option<VirtualSim>,
}

impl Machine {
    fn open(iface: &str, params: &Params, args: &BringupArgs) -> Result<Machine> {
        let miswire = Miswiring::parse(&args.miswire)?;
        if iface != VIRTUAL && (!miswire.is_none() || args.lockstep) {
            return Err(HostError::arg(
                "--miswire",
                "--miswire and --lockstep need --iface virtual (the simulated machine); \
                 for `host sim` give --miswire there",
            ));
        }
        if iface != VIRTUAL {
            return Ok(Machine {
                bus: shoulder_bus::open(iface)?,
                clock: None,
                sim: None,
            });
        }
        let vbus = VirtualBus::new();
        if args.lockstep {
            let lb = shoulder_sim::lockstep::shoulder_configured(
                &vbus,
                params,
                [SimDrive::default(); 4],
                miswire,
            )?;
            let clock = lb.clock();
            return Ok(Machine {
                bus: Box::new(lb),
                clock: Some(clock),
                sim: None,
            });
        }
        let sim = VirtualSim::start_configured(
            &vbus,
            params,
            None,
            1.0,
            [SimDrive::default(); 4],
            miswire,
        )?;
        Ok(Machine {
            bus: Box::new(vbus.endpoint()),
            clock: None,
            sim: Some(sim),
        })
    }

    fn clock(&self) -> Result<SimClock> {
        match &self.clock {
            Some(c) => Ok(c.clone()),
            None => SimClock::start(1.0).map_err(|e| {
                shoulder_bus::master_loop::LoopError::config("--time-scale", e).into()
            }),
        }
    }
}

/// A stage's controller: the existing tracking controller (FK, control
/// law, `[supervision]`) plus a torque-free preload, with a record of
/// every cycle.
struct Probe {
    tracking: Tracking,
    /// Uniform preload direction (null space of `J^T`) and its amplitude
    /// as a function of time.
    null: [f64; 4],
    preload: Box<dyn Fn(f64) -> f64>,
    /// Per cycle: t, lengths, measured forces, commanded forces.
    samples: Vec<Sample>,
}

impl CycleController for Probe {
    fn duration(&self) -> f64 {
        self.tracking.duration()
    }

    fn update(
        &mut self,
        t: f64,
        lengths: &[f64; 4],
        forces: &[f64; 4],
    ) -> std::result::Result<[f64; 4], ControlError> {
        let mut f = self.tracking.update(t, lengths, forces)?;
        let p = (self.preload)(t);
        for (fi, ni) in f.iter_mut().zip(&self.null) {
            *fi += p * ni;
        }
        self.samples.push((t, *lengths, *forces, f));
        Ok(f)
    }

    fn missed_cycle(&mut self) {
        self.tracking.missed_cycle()
    }

    fn hold_forces(&self) -> Option<[f64; 4]> {
        self.tracking.hold_forces()
    }

    fn saturated(&self) -> bool {
        self.tracking.saturated()
    }

    fn fault_kind(&self) -> ControlFault {
        self.tracking.fault_kind()
    }
}

/// One cycle of a stage: t (s), measured lengths (m), measured forces (N),
/// commanded forces (N).
type Sample = (f64, [f64; 4], [f64; 4], [f64; 4]);

/// Stage 4's controller: no feedback at all, the forces that hold the
/// platform against gravity at the rest pose (open loop, so that no
/// miswiring of the force path can move the platform), for `cycles` cycles.
struct RestProbe {
    forces: [f64; 4],
    duration: f64,
    samples: Vec<Sample>,
}

impl CycleController for RestProbe {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn update(
        &mut self,
        t: f64,
        lengths: &[f64; 4],
        forces: &[f64; 4],
    ) -> std::result::Result<[f64; 4], ControlError> {
        self.samples.push((t, *lengths, *forces, self.forces));
        Ok(self.forces)
    }

    fn hold_forces(&self) -> Option<[f64; 4]> {
        Some(self.forces)
    }
}

/// The unit null vector of `J_theta^T` at `pose` (the torque-free force
/// direction of the redundant legs), signed so that its sum is positive.
fn null_vector(model: &ShoulderModel, pose: &Pose<f64>) -> [f64; 4] {
    let j = shoulder_core::kinematics::jacobian_theta(&model.geometry, pose);
    // n_i = (-1)^i det(J without row i): orthogonal to every column.
    let mut n = [0.0; 4];
    for (i, ni) in n.iter_mut().enumerate() {
        let rows: Vec<usize> = (0..4).filter(|r| *r != i).collect();
        let m = nalgebra::Matrix3::from_fn(|r, c| j[(rows[r], c)]);
        *ni = if i % 2 == 0 { 1.0 } else { -1.0 } * m.determinant();
    }
    let norm = n.iter().map(|x| x * x).sum::<f64>().sqrt();
    let sign = if n.iter().sum::<f64>() < 0.0 {
        -1.0
    } else {
        1.0
    };
    n.map(|x| sign * x / norm.max(f64::MIN_POSITIVE))
}

struct Procedure<'a> {
    params: &'a Params,
    model: ShoulderModel,
    args: &'a BringupArgs,
    limits: Limits,
    machine: Machine,
    rest: Vector3<f64>,
}

impl Procedure<'_> {
    fn tight_params(&self) -> Params {
        let mut p = self.params.clone();
        p.supervision.max_tracking_error = self.limits.tracking;
        p.supervision.max_angular_rate = self.limits.angular_rate;
        p.supervision.max_leg_rate = self.limits.leg_rate;
        p
    }

    /// Runs `probe` through the master loop (bring-up, cycles, safe stop)
    /// with force limit `force_limit` (N). The report's early stop, if any.
    fn run(&mut self, probe: &mut dyn CycleController, force_limit: f64) -> Result<Option<String>> {
        let config = LoopConfig::at_rate(self.args.rate).with_force_limit(force_limit);
        let clock = self.machine.clock()?;
        let r = run_loop_stoppable(
            self.machine.bus.as_mut(),
            probe,
            &config,
            clock,
            &signals::STOP,
        )?;
        if r.stopped_by_operator {
            return Err(HostError::Interrupted {
                signal: signals::received().unwrap_or(libc::SIGINT),
                detail: "bring-up stopped by the operator (safe stop)".into(),
            });
        }
        if r.stop_timed_out {
            return Ok(Some("the drives did not all confirm the stop".to_string()));
        }
        Ok(r.stopped_early)
    }

    fn probe(&self, params: &Params, trajectory: Trajectory<f64>, gains: f64) -> Result<Probe> {
        let mut p = params.clone();
        p.control.kp = p.control.kp.map(|k| k * gains * gains);
        p.control.kv = p.control.kv.map(|k| k * gains);
        let model = ShoulderModel::from_params(&p)?;
        let controller = model.controller(
            ControlLaw::ComputedTorque,
            FkMethod::ClosedForm,
            self.args.rate,
        )?;
        let tracking = Tracking::new(controller, trajectory, 0.0, true)
            .supervised(model.supervisor(self.args.rate)?);
        Ok(Probe {
            tracking,
            null: null_vector(&self.model, &Pose::from_vector(&self.rest)),
            preload: Box::new(|_| 0.0),
            samples: Vec::new(),
        })
    }

    fn trajectory(&self, points: &[(f64, Vector3<f64>)]) -> Result<Trajectory<f64>> {
        let pts: Vec<ViaPoint<f64>> = points
            .iter()
            .map(|(t, th)| ViaPoint::new(*t, th[0], th[1], th[2]))
            .collect();
        Trajectory::new(&pts, &self.model.geometry)
            .map_err(|e| HostError::from(shoulder_sim::SimError::Trajectory(e)))
    }

    // -- stage 1 ----------------------------------------------------------
    fn identify(&mut self) -> Result<Stage> {
        // Drives just powered (the simulated machine) are still booting:
        // up to 350 ms for their boot-up messages (on a machine that booted
        // long ago this just waits), then the SDO probe of `host scan`
        // (docs/can.md, "Bring-up tools").
        let all: Vec<NodeId> = (1..=4u8).filter_map(NodeId::new).collect();
        sdo_tool::wait_for_boot(self.machine.bus.as_mut(), &all, Duration::from_millis(350))?;
        let nodes =
            sdo_tool::scan(self.machine.bus.as_mut(), 1..=4, Duration::from_millis(100))?.nodes;
        let serial_of = |n: u8| nodes.iter().find(|s| s.node.get() == n).map(|s| s.identity);
        let mut seen = Vec::new();
        let mut cause = None;
        for n in 1..=4u8 {
            let Some(id) = serial_of(n) else {
                cause.get_or_insert(Cause::Missing(n));
                continue;
            };
            seen.push(json!({"node": n, "vendor": id[0], "product": id[1], "serial": id[3]}));
            if id[0] != Some(SIM_VENDOR_ID) || id[1] != Some(SIM_PRODUCT_CODE) {
                cause.get_or_insert(Cause::Identity(n));
                continue;
            }
            let expected = 1000 + u32::from(n);
            if id[3] != Some(expected) {
                // Whose serial number is it?
                let other = id[3]
                    .and_then(|s| s.checked_sub(1000))
                    .filter(|m| (1..=4).contains(m));
                cause.get_or_insert(match other {
                    Some(m) => Cause::NodesSwapped(n.min(m as u8), n.max(m as u8)),
                    None => Cause::Identity(n),
                });
            }
        }
        let detail = match &cause {
            None => "nodes 1-4 present, identities as configured (vendor 0x0053484C, product \
                     0x00000408, serial 1000 + node id)"
                .to_string(),
            Some(Cause::Missing(n)) => format!("node {n} did not answer (SDO probe of 0x1000)"),
            Some(Cause::NodesSwapped(a, b)) => format!(
                "nodes {a} and {b} swapped: node {a} reports the serial number of drive {b} \
                 and node {b} that of drive {a} (node-id switches)"
            ),
            Some(Cause::Identity(n)) => {
                format!("node {n}: identity (0x1018) differs from the configuration")
            }
            Some(_) => String::new(),
        };
        Ok(Stage {
            number: 1,
            name: "identify",
            detail,
            cause,
            figures: json!({ "nodes": seen }),
        })
    }

    // -- stage 2 ----------------------------------------------------------
    fn configuration(&mut self) -> Result<Stage> {
        let entries = [
            &od::CYCLE_PERIOD,
            &od::CONSUMER_HEARTBEAT,
            &od::HEARTBEAT_PERIOD,
            &od::FORCE_LIMIT,
            &od::FORCE_SCALE,
            &od::POSITION_SCALE,
        ];
        let mut cause = None;
        let mut detail = String::from(
            "0x1006, 0x1016:01, 0x1017, 0x2000, 0x2001:01/02 as configured on nodes 1-4",
        );
        let mut read = Vec::new();
        for n in 1..=4u8 {
            let Some(node) = NodeId::new(n) else { continue };
            for e in entries {
                let a = e.address();
                // An abort or no answer reads as nothing.
                let v = sdo_tool::upload(
                    self.machine.bus.as_mut(),
                    node,
                    a,
                    Duration::from_millis(100),
                )
                .ok()
                .filter(|b| (1..=4).contains(&b.len()))
                .map(|b| {
                    let mut w = [0u8; 4];
                    w[..b.len()].copy_from_slice(&b);
                    u32::from_le_bytes(w)
                });
                let want = e.default_for(node).map(|w| w as u32);
                read.push(json!({"node": n, "index": a.index, "sub": a.sub, "value": v, "expected": want}));
                if cause.is_none() && v != want {
                    cause = Some(Cause::Config(n));
                    detail = format!(
                        "node {n}: object 0x{:04X}:{:02X} reads {} instead of {}",
                        a.index,
                        a.sub,
                        v.map_or("nothing (abort or timeout)".into(), |v| v.to_string()),
                        want.map_or("-".into(), |w| w.to_string())
                    );
                }
            }
        }
        Ok(Stage {
            number: 2,
            name: "configuration",
            detail,
            cause,
            figures: json!({ "objects": read }),
        })
    }

    // -- stage 4 ----------------------------------------------------------
    fn rest(&mut self) -> Result<Stage> {
        let mut probe = RestProbe {
            forces: shoulder_sim::model::gravity_hold(&self.model.dynamics, &self.rest),
            duration: 50.0 / self.args.rate,
            samples: Vec::new(),
        };
        let stopped = self.run(&mut probe, self.args.force_limit)?;
        let s = &probe.samples;
        if s.len() < 10 {
            return Ok(Stage {
                number: 4,
                name: "sensors at rest",
                detail: format!(
                    "too few samples ({}): {}",
                    s.len(),
                    stopped.as_deref().unwrap_or("-")
                ),
                cause: Some(Cause::Stopped),
                figures: json!({}),
            });
        }
        let n = s.len() as f64;
        let mut mean = [0.0; 4];
        for (_, l, _, _) in s {
            for i in 0..4 {
                mean[i] += l[i] / n;
            }
        }
        let mut std = [0.0; 4];
        for (_, l, _, _) in s {
            for i in 0..4 {
                std[i] += (l[i] - mean[i]).powi(2) / n;
            }
        }
        let std = std.map(f64::sqrt);
        let fk = closed_form(
            &self.model.geometry,
            &LegLengths(mean),
            &FkOptions::default(),
        );
        let residual = fk.rms_residual();
        let expected = inverse_kinematics(&self.model.geometry, &Pose::from_vector(&self.rest)).0;
        let dev: Vec<f64> = (0..4).map(|i| mean[i] - expected[i]).collect();
        let figures = json!({"samples": s.len(), "fk_residual_m": residual, "noise_m": std,
                             "deviation_from_rest_m": dev, "lengths_m": mean});
        let mut cause = None;
        let mut detail = format!(
            "FK residual {:.1} um rms (limit {:.0} um), noise {:.2} um max (limit {:.0} um)",
            residual * 1e6,
            self.limits.rest_residual * 1e6,
            std.iter().fold(0.0f64, |m, x| m.max(*x)) * 1e6,
            self.limits.rest_noise * 1e6
        );
        if !(residual <= self.limits.rest_residual) {
            // The leg furthest from the rest pose's lengths, if it stands out.
            let mut order: Vec<usize> = (0..4).collect();
            order.sort_by(|a, b| dev[*b].abs().total_cmp(&dev[*a].abs()));
            let (k, second) = (order[0], order[1]);
            if dev[k].abs() > 2.0 * dev[second].abs() {
                cause = Some(Cause::LvdtOffset(k as u8 + 1));
                detail = format!(
                    "leg {}: LVDT offset: it reads {:+.2} mm from the rest pose's length while the \
                     others agree within {:.2} mm (FK residual {:.1} um rms > {:.0} um)",
                    k + 1,
                    dev[k] * 1e3,
                    dev[second].abs() * 1e3,
                    residual * 1e6,
                    self.limits.rest_residual * 1e6
                );
            } else {
                cause = Some(Cause::Inconsistent);
                detail = format!(
                    "leg lengths inconsistent (FK residual {:.1} um rms > {:.0} um), no single leg \
                     stands out",
                    residual * 1e6,
                    self.limits.rest_residual * 1e6
                );
            }
        } else if let Some(k) = (0..4).find(|i| !(std[*i] <= self.limits.rest_noise)) {
            cause = Some(Cause::Noise(k as u8 + 1));
            detail = format!(
                "leg {}: length noise {:.2} um > {:.0} um",
                k + 1,
                std[k] * 1e6,
                self.limits.rest_noise * 1e6
            );
        } else if let Some(why) = stopped {
            cause = Some(Cause::Stopped);
            detail = format!("stopped early: {why}");
        }
        Ok(Stage {
            number: 4,
            name: "sensors at rest",
            detail,
            cause,
            figures,
        })
    }

    // -- stage 3 ----------------------------------------------------------
    fn motion(&mut self) -> Result<Stage> {
        let tight = self.tight_params();
        // 3a: the force path: a torque-free preload ramped up, held, ramped
        // down, the platform held at rest.
        let hold = self.trajectory(&[(0.0, self.rest), (0.6, self.rest)])?;
        let mut probe = self.probe(&tight, hold, 1.0)?;
        let pl = self.limits.preload;
        // Up in 0.1 s, held, down in the last 0.1 s.
        probe.preload = Box::new(move |t| pl * (t / 0.1).min((0.6 - t) / 0.1).clamp(0.0, 1.0));
        let stopped = self.run(&mut probe, self.args.force_limit)?;
        let (cause, text, figures_force) = force_path(&probe.samples, self.limits.force_rms);
        if let Some(c) = cause {
            let detail = match stopped {
                Some(why) => format!("{text} (the run stopped: {why})"),
                None => text,
            };
            return Ok(Stage {
                number: 3,
                name: "force path and axis motions",
                detail,
                cause: Some(c),
                figures: json!({ "force_path": figures_force }),
            });
        }
        if let Some(why) = stopped {
            return Ok(Stage {
                number: 3,
                name: "force path and axis motions",
                detail: format!("force path: the run stopped early: {why}"),
                cause: Some(Cause::Stopped),
                figures: json!({ "force_path": figures_force }),
            });
        }
        // 3b: one axis at a time: rest -> rest + a e_k -> rest.
        let a = self.args.amplitude;
        let g = self.model.geometry;
        let l0 = inverse_kinematics(&g, &Pose::from_vector(&self.rest)).0;
        let null = null_vector(&self.model, &Pose::from_vector(&self.rest));
        // The measured changes' component along the null vector (zero for
        // consistent lengths) against each leg's predicted change: a scale
        // error on leg k shows as r = n_k (s - 1) dl_k.
        let (mut rp, mut pp) = ([0.0; 4], [0.0; 4]);
        let mut rr = 0.0;
        let mut axes = Vec::new();
        let fail = |detail: String, cause: Cause, axes: &Vec<Value>| Stage {
            number: 3,
            name: "force path and axis motions",
            detail,
            cause: Some(cause),
            figures: json!({"force_path": figures_force, "axes": axes}),
        };
        for k in 0..3 {
            let name = ["x", "y", "z"][k];
            let mut peak = self.rest;
            peak[k] += a;
            let traj = self.trajectory(&[(0.0, self.rest), (1.0, peak), (2.0, self.rest)])?;
            let reference = traj.clone();
            let mut probe = self.probe(&tight, traj, 1.0)?;
            let stopped = self.run(&mut probe, self.args.force_limit)?;
            // Per leg: the least-squares ratio of the measured length change
            // to the predicted one (IK of the desired motion).
            let mut num = [0.0; 4];
            let mut den = [0.0; 4];
            let first = probe.samples.first().map(|s| s.1).unwrap_or(l0);
            for (t, l, _, _) in &probe.samples {
                let d = reference.sample(*t).theta;
                let lp = inverse_kinematics(&g, &Pose::from_vector(&d)).0;
                let r: f64 = (0..4).map(|i| null[i] * (l[i] - first[i])).sum();
                rr += r * r;
                for i in 0..4 {
                    let pred = lp[i] - l0[i];
                    num[i] += (l[i] - first[i]) * pred;
                    den[i] += pred * pred;
                    rp[i] += r * pred;
                    pp[i] += pred * pred;
                }
            }
            let ratio: Vec<f64> = (0..4).map(|i| num[i] / den[i].max(1e-30)).collect();
            let lpk = inverse_kinematics(&g, &Pose::from_vector(&peak)).0;
            let peak_pred: Vec<f64> = (0..4).map(|i| lpk[i] - l0[i]).collect();
            axes.push(json!({"axis": name, "ratio": ratio, "predicted_peak_m": peak_pred}));
            if let Some(why) = stopped {
                return Ok(fail(
                    format!("axis {name}: the run stopped early: {why}"),
                    Cause::Stopped,
                    &axes,
                ));
            }
            // The sign of every leg whose predicted change is clear of the
            // noise.
            if let Some(i) = (0..4).find(|i| peak_pred[*i].abs() >= 2e-4 && ratio[*i] < 0.0) {
                return Ok(fail(
                    format!(
                        "axis {name}: leg {}: its length changed opposite to the inverse \
                         kinematics' prediction (ratio {:.3})",
                        i + 1,
                        ratio[i]
                    ),
                    Cause::LengthSign(i as u8 + 1),
                    &axes,
                ));
            }
        }
        // The leg whose predicted change best explains the inconsistency.
        let fit: Vec<(f64, f64)> = (0..4)
            .map(|i| {
                let beta = rp[i] / pp[i].max(1e-30);
                // Residual sum of squares of r - beta pred_i.
                (beta, rr - beta * rp[i])
            })
            .collect();
        let k = (0..4)
            .min_by(|x, y| fit[*x].1.total_cmp(&fit[*y].1))
            .unwrap_or(0);
        let scale = 1.0 + fit[k].0 / null[k];
        let scales: Vec<f64> = (0..4).map(|i| 1.0 + fit[i].0 / null[i]).collect();
        axes.push(json!({"scale_estimates": scales, "worst_leg": k + 1}));
        if !((scale - 1.0).abs() <= self.limits.scale_tolerance) {
            return Ok(fail(
                format!(
                    "leg {}: LVDT scale error: its length changes read {:.3} x the inverse \
                     kinematics' (tolerance {:.0} %; from the lengths' inconsistency over the \
                     three axis motions)",
                    k + 1,
                    scale,
                    self.limits.scale_tolerance * 100.0
                ),
                Cause::LvdtScale(k as u8 + 1),
                &axes,
            ));
        }
        Ok(Stage {
            number: 3,
            name: "force path and axis motions",
            detail: format!(
                "every drive follows its own setpoint; axes x, y, z ({a} rad): every leg's \
                 length change has the predicted sign, scales within {:.0} % (worst leg {}: {:.3})",
                self.limits.scale_tolerance * 100.0,
                k + 1,
                scale
            ),
            cause: None,
            figures: json!({"force_path": figures_force, "axes": axes}),
        })
    }

    // -- stage 5 ----------------------------------------------------------
    fn hold(&mut self) -> Result<Stage> {
        let hold = self.trajectory(&[(0.0, self.rest), (1.0, self.rest)])?;
        let mut probe = self.probe(&self.tight_params(), hold, 1.0)?;
        let stopped = self.run(&mut probe, self.args.force_limit)?;
        // Drift: how far the estimate moves once the hold has settled
        // (from 0.2 s on; before, the loop takes the platform from where
        // the previous stage's stop left it to the rest pose).
        let log = &probe.tracking.log;
        let settled = log.iter().find(|r| r.0 >= 0.2).map(|r| r.2);
        let drift = match settled {
            Some(s0) => log
                .iter()
                .filter(|r| r.0 >= 0.2)
                .flat_map(|r| (0..3).map(move |k| (r.2[k] - s0[k]).abs()))
                .fold(0.0f64, f64::max),
            None => f64::NAN,
        };
        let initial = probe.tracking.max_error;
        let (cause, detail) = if let Some(why) = stopped {
            (Some(Cause::Stopped), format!("stopped early: {why}"))
        } else if !(drift <= self.limits.hold_drift) {
            (
                Some(Cause::Drift),
                format!(
                    "the hold drifted {:.2} mrad > {:.1} mrad",
                    drift * 1e3,
                    self.limits.hold_drift * 1e3
                ),
            )
        } else {
            (
                None,
                format!(
                    "1 s hold: drift {:.3} mrad after 0.2 s (limit {:.1} mrad); largest error \
                     against the rest pose {:.3} mrad",
                    drift * 1e3,
                    self.limits.hold_drift * 1e3,
                    initial * 1e3
                ),
            )
        };
        Ok(Stage {
            number: 5,
            name: "hold",
            detail,
            cause,
            figures: json!({ "drift_rad": drift, "max_error_rad": initial }),
        })
    }

    // -- stage 6 ----------------------------------------------------------
    fn closed_loop(&mut self) -> Result<Stage> {
        let sample = self.model.sample_trajectory()?;
        let slow: Vec<(f64, Vector3<f64>)> = sample
            .via_points()
            .iter()
            .map(|p| (2.0 * p.time, p.theta))
            .collect();
        let mut figures = Vec::new();
        for (label, traj, gains, limit) in [
            (
                "half speed, half gains",
                self.trajectory(&slow)?,
                0.5,
                self.limits.reduced_error,
            ),
            ("full speed and gains", sample, 1.0, self.limits.full_error),
        ] {
            let mut probe = self.probe(self.params, traj, gains)?;
            let stopped = self.run(&mut probe, self.model.plant.force_limit)?;
            let e = probe.tracking.max_error;
            figures.push(json!({"run": label, "max_error_rad": e}));
            let fail = match stopped {
                Some(why) => Some((Cause::Stopped, format!("{label}: stopped early: {why}"))),
                None if !(e <= limit) => Some((
                    Cause::Tracking,
                    format!(
                        "{label}: tracking error {:.2} mrad > {:.1} mrad",
                        e * 1e3,
                        limit * 1e3
                    ),
                )),
                None => None,
            };
            if let Some((c, detail)) = fail {
                return Ok(Stage {
                    number: 6,
                    name: "closed loop",
                    detail,
                    cause: Some(c),
                    figures: json!({ "runs": figures }),
                });
            }
        }
        Ok(Stage {
            number: 6,
            name: "closed loop",
            detail: format!(
                "sample trajectory at half speed and half gains, then full: max error {} \
                 (limits {:.1} / {:.1} mrad)",
                figures
                    .iter()
                    .map(|f| format!(
                        "{:.3} mrad",
                        f["max_error_rad"].as_f64().unwrap_or(f64::NAN) * 1e3
                    ))
                    .collect::<Vec<_>>()
                    .join(", "),
                self.limits.reduced_error * 1e3,
                self.limits.full_error * 1e3
            ),
            cause: None,
            figures: json!({ "runs": figures }),
        })
    }
}

/// Stage 3a's analysis: for each drive, which command its measured force
/// follows (two cycles later, the drives' force lag): its own (passes),
/// its own inverted, another drive's (legs swapped), or none (it does not
/// follow its setpoint).
fn force_path(samples: &[Sample], force_rms: f64) -> (Option<Cause>, String, Value) {
    const LAG: usize = 2;
    let n = samples.len().saturating_sub(LAG);
    if n < 5 {
        return (None, "too few samples".into(), json!({}));
    }
    // rms[i][c]: RMS of measured force i minus candidate c, where c in
    // 0..4 = command of drive c, 4..8 = minus command of drive c - 4,
    // 8 = the force at the start (constant).
    let mut rms = [[0.0f64; 9]; 4];
    let m0 = samples[0].2;
    for k in 0..n {
        let m = samples[k + LAG].2;
        let c = samples[k].3;
        for i in 0..4 {
            for j in 0..4 {
                rms[i][j] += (m[i] - c[j]).powi(2);
                rms[i][4 + j] += (m[i] + c[j]).powi(2);
            }
            rms[i][8] += (m[i] - m0[i]).powi(2);
        }
    }
    let rms = rms.map(|r| r.map(|x| (x / n as f64).sqrt()));
    let best: Vec<usize> = rms
        .iter()
        .map(|r| (0..9).min_by(|a, b| r[*a].total_cmp(&r[*b])).unwrap_or(0))
        .collect();
    let figures = json!({
        "own_rms_n": (0..4).map(|i| rms[i][i]).collect::<Vec<_>>(),
        "best": best,
        "rms_n": rms,
        "samples": n,
    });
    for i in 0..4 {
        let own = rms[i][i];
        let b = best[i];
        // The own setpoint explains the force (within the floor), or
        // nothing else explains it much better.
        if own <= force_rms || b == i || rms[i][b] > 0.5 * own {
            continue;
        }
        let leg = i as u8 + 1;
        let (cause, text) = if b == 4 + i {
            (
                Cause::ForceInverted(leg),
                format!(
                    "drive {leg}: force sign inverted: its measured force follows minus its \
                     setpoint ({:.1} N rms off; {:.1} N rms off its setpoint)",
                    rms[i][b], own
                ),
            )
        } else if b < 4 && b != i && best[b] == i {
            let (a, c) = (leg.min(b as u8 + 1), leg.max(b as u8 + 1));
            (
                Cause::LegsSwapped(a, c),
                format!(
                    "legs {a} and {c} swapped: the force on leg {leg} follows the setpoint of \
                     drive {} and the other way round ({:.1} N rms off its own setpoint)",
                    b + 1,
                    own
                ),
            )
        } else {
            (
                Cause::NotFollowing(leg),
                format!(
                    "drive {leg} does not follow its setpoint: its measured force is {:.1} N rms \
                     off its setpoint (limit {force_rms:.0} N)",
                    own
                ),
            )
        };
        return (Some(cause), text, figures);
    }
    (None, String::new(), figures)
}

/// NMT stop to every node, then waits (up to 1 s) for the four Stopped
/// heartbeats. `true` when all four confirmed.
fn stop_all(bus: &mut dyn Transport) -> Result<bool> {
    let frame: CanFrame = Nmt {
        command: NmtCommand::Stop,
        target: None,
    }
    .encode()
    .map_err(HostError::Encode)?;
    bus.send(&frame)?;
    let mut stopped = [false; 4];
    let end = Instant::now() + Duration::from_secs(1);
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        if stopped.iter().all(|s| *s) {
            break;
        }
        if let Some(Received::Frame(f)) = bus.recv(left.min(Duration::from_millis(50)))? {
            if let Ok(Message::Heartbeat(h)) = Message::decode(&f.frame) {
                let i = usize::from(h.node.get()).wrapping_sub(1);
                if i < 4 {
                    stopped[i] = h.state == NmtState::Stopped;
                }
            }
        }
    }
    Ok(stopped.iter().all(|s| *s))
}

/// `bringup`.
pub fn run(
    iface: &str,
    params: &Params,
    args: &BringupArgs,
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    if !(args.rate.is_finite() && (100.0..=2000.0).contains(&args.rate)) {
        return Err(HostError::arg("--rate", "must be in [100, 2000] Hz"));
    }
    params
        .check_control_rate(args.rate)
        .map_err(|m| HostError::arg("--rate", m))?;
    if !(args.force_limit.is_finite() && args.force_limit > 0.0 && args.force_limit <= 1200.0) {
        return Err(HostError::arg("--force-limit", "must be in (0, 1200] N"));
    }
    if !(args.amplitude.is_finite() && args.amplitude > 0.0 && args.amplitude <= 0.05) {
        return Err(HostError::arg("--amplitude", "must be in (0, 0.05] rad"));
    }
    let model = ShoulderModel::from_params(params)?;
    let rest = model.sample_trajectory()?.sample(0.0).theta;
    let machine = Machine::open(iface, params, args)?;
    signals::install();
    let mut p = Procedure {
        params,
        model,
        args,
        limits: Limits::default(),
        machine,
        rest,
    };
    let mut stages: Vec<Stage> = Vec::new();
    let mut error = None;
    for step in 0..6 {
        if signals::STOP.requested() {
            error = Some(HostError::Interrupted {
                signal: signals::received().unwrap_or(libc::SIGINT),
                detail: "bring-up stopped by the operator".into(),
            });
            break;
        }
        let result = match step {
            0 => p.identify(),
            1 => p.configuration(),
            2 => p.rest(),
            3 => p.motion(),
            4 => p.hold(),
            _ => p.closed_loop(),
        };
        match result {
            Ok(s) => {
                let failed = s.cause.is_some();
                if !json {
                    let line = format!(
                        "stage {} {:<28} {}  {}\n",
                        s.number,
                        s.name,
                        if failed { "FAIL" } else { "pass" },
                        s.detail
                    );
                    write_out(out, &line)?;
                }
                stages.push(s);
                if failed {
                    break;
                }
            }
            Err(e) => {
                error = Some(e);
                break;
            }
        }
    }
    // Always end safe: NMT stop to every node, confirmed by heartbeat.
    let confirmed = stop_all(p.machine.bus.as_mut()).unwrap_or(false);
    if let Some(sim) = p.machine.sim.take() {
        sim.stop()?;
    }
    let failed = stages.iter().find(|s| s.cause.is_some());
    let passed = failed.is_none() && error.is_none() && stages.len() == 6;
    if json {
        let v = json!({
            "passed": passed,
            "stages": stages.iter().map(|s| json!({
                "stage": s.number, "name": s.name, "passed": s.cause.is_none(),
                "detail": s.detail,
                "cause": s.cause.as_ref().map(|c| json!({"kind": c.kind(), "legs": c.legs()})),
                "figures": s.figures,
            })).collect::<Vec<_>>(),
            "error": error.as_ref().map(|e| e.to_string()),
            "stop_confirmed": confirmed,
        });
        write_out(out, &(v.to_string() + "\n"))?;
    } else {
        write_out(
            out,
            &format!(
                "bring-up {}; NMT stop to nodes 1-4: {}\n",
                if passed { "passed" } else { "FAILED" },
                if confirmed {
                    "confirmed (Stopped heartbeats)"
                } else {
                    "NOT confirmed by every drive"
                }
            ),
        )?;
    }
    if let Some(e) = error {
        return Err(e);
    }
    match failed {
        Some(s) => Err(HostError::Check(format!(
            "bring-up stopped at stage {} ({}): {}",
            s.number, s.name, s.detail
        ))),
        None => Ok(()),
    }
}
