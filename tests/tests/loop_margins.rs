//! The gains' stability margins (docs/control.md, "Gains and margins"),
//! checked against an independent linearisation: the real discrete loop
//! (the f64 `Controller` and the force-source `Plant`, noise-free sensors,
//! 10 plant steps per 1 kHz cycle) differentiated by central finite
//! differences around a held pose, over its whole state (angles, rates,
//! drive forces, the controller's memory: 19 states), and the spectral
//! radius of that Jacobian computed by nalgebra's eigenvalues. The per-angle
//! model of `shoulder_params::margins` / `shoulder_core::sampling` knows
//! nothing of the dynamics, the kinematics or the force distribution.

use nalgebra::{DMatrix, Vector3};
use shoulder_core::control::{ControlLaw, ControllerMemory, ControllerParams};
use shoulder_core::dynamics::{Dynamics, DynamicsParams, JointState, PayloadParams};
use shoulder_core::sampling::SampledLoop;
use shoulder_core::trajectory::DesiredState;
use shoulder_core::{Controller, Geometry};
use shoulder_params::margins::margins;
use shoulder_plant::Plant;
use shoulder_plant::{ForceSetpoints, PlantParams, SensorParams};

const N: usize = 20;

/// The loop's state: plant (theta 3, theta_dot 3, forces 4) and the
/// controller's memory (estimate theta 3, filtered rate 3, feed-forward
/// forces 4; zero for PD, which has none).
fn pack(p: &Plant<f64>, c: &Controller<f64>) -> [f64; N] {
    let s = p.state();
    let m = c.memory();
    let est = m.estimate.unwrap();
    let ff = m.feedforward.unwrap_or_default();
    let mut x = [0.0; N];
    x[0..3].copy_from_slice(s.joint.theta.as_slice());
    x[3..6].copy_from_slice(s.joint.theta_dot.as_slice());
    x[6..10].copy_from_slice(&s.forces);
    x[10..13].copy_from_slice(est.theta.as_slice());
    x[13..16].copy_from_slice(est.theta_dot.as_slice());
    x[16..20].copy_from_slice(ff.as_slice());
    x
}

#[derive(Clone)]
struct Loop {
    plant: Plant<f64>,
    ctl: Controller<f64>,
    desired: DesiredState<f64>,
    has_ff: bool,
}

impl Loop {
    fn new(law: ControlLaw, gain: f64, payload: PayloadParams, theta0: Vector3<f64>) -> Self {
        let g = Geometry::default();
        let dp = DynamicsParams {
            payload,
            ..DynamicsParams::default()
        };
        let dynamics = Dynamics::new(g, &dp).unwrap();
        let plant_params = PlantParams {
            sensors: SensorParams::ideal(),
            ..PlantParams::default()
        };
        let mut plant = Plant::new(dynamics, plant_params, theta0).unwrap();
        let d = ControllerParams::<f64>::default();
        let params = ControllerParams {
            law,
            kp: d.kp * gain,
            kv: d.kv * gain,
            ..d
        };
        let ctl = Controller::new(dynamics, params).unwrap();
        let desired = DesiredState {
            theta: theta0,
            theta_dot: Vector3::zeros(),
            theta_dd: Vector3::zeros(),
        };
        // Settle at the pose: the drives hold gravity, the controller has
        // its memory (PD holds with a small steady error).
        let hold = shoulder_sim::model::gravity_hold(&dynamics, &theta0);
        plant.set_forces(&ForceSetpoints(hold));
        let mut l = Loop {
            plant,
            ctl,
            desired,
            has_ff: law == ControlLaw::ComputedTorque,
        };
        for _ in 0..2000 {
            l.cycle();
        }
        l
    }

    fn cycle(&mut self) {
        let r = self.plant.read_sensors();
        let out = self.ctl.update(&r.lengths, &r.forces, &self.desired);
        self.plant.advance(&out.setpoints, 10);
    }

    /// One period of the loop from state `x` (the sensors read the plant
    /// state at the start of the cycle, as in `firmware_sim::run`).
    fn map(&self, x: &[f64; N]) -> [f64; N] {
        let mut l = self.clone();
        let v = |i: usize| Vector3::new(x[i], x[i + 1], x[i + 2]);
        l.plant.set_joint_state(JointState {
            theta: v(0),
            theta_dot: v(3),
        });
        l.plant
            .set_forces(&ForceSetpoints([x[6], x[7], x[8], x[9]]));
        l.ctl.set_memory(ControllerMemory {
            estimate: Some(JointState {
                theta: v(10),
                theta_dot: v(13),
            }),
            feedforward: self
                .has_ff
                .then(|| nalgebra::Vector4::new(x[16], x[17], x[18], x[19])),
        });
        l.cycle();
        pack(&l.plant, &l.ctl)
    }

    /// Spectral radius of the one-period map's Jacobian, by central
    /// differences.
    fn spectral_radius(&self) -> f64 {
        let x0 = pack(&self.plant, &self.ctl);
        let mut j = DMatrix::<f64>::zeros(N, N);
        for k in 0..N {
            let h = if (6..10).contains(&k) || k >= 16 {
                1e-4
            } else {
                1e-7
            };
            let (mut xp, mut xm) = (x0, x0);
            xp[k] += h;
            xm[k] -= h;
            let (yp, ym) = (self.map(&xp), self.map(&xm));
            for i in 0..N {
                j[(i, k)] = (yp[i] - ym[i]) / (2.0 * h);
            }
        }
        j.complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max)
    }
}

/// The per-angle model of the loop as `firmware_sim::run` closes it (the
/// command applied at the sample: delay 0) with the gains times `gain`.
fn model(gain: f64, delay: u8) -> SampledLoop {
    let c = ControllerParams::<f64>::default();
    SampledLoop {
        kp: c.kp.x * gain,
        kv: c.kv.x * gain,
        velocity_filter: c.velocity_filter,
        drive_lag: PlantParams::default().force_lag,
        delay,
    }
}

/// The poses: home and the most tilted corners of the workspace cube.
fn poses() -> [Vector3<f64>; 3] {
    [
        Vector3::zeros(),
        Vector3::new(0.4, 0.4, 0.0),
        Vector3::new(-0.4, 0.4, 0.4),
    ]
}

#[test]
fn computed_torque_margins_agree_with_the_linearised_loop() {
    let t = 1e-3;
    let m = margins(&model(1.0, 0), t).unwrap();
    let m1 = margins(&model(1.0, 1), t).unwrap();
    println!("margins, delay 0: {m:?}");
    println!("margins, delay 1: {m1:?}");
    // The design rule (docs/control.md): with a period of bus delay at
    // least 35 degrees and a gain margin of 3; the delay margin exceeds a
    // period.
    assert!(m1.gain_margin >= 3.0, "{m1:?}");
    assert!(m1.phase_margin_deg >= 35.0, "{m1:?}");
    assert!(m.delay_margin > t && m1.delay_margin > t, "{m:?}");
    // One period of delay costs w_c T of phase (the crossover is the same).
    let dpm = m.phase_margin_deg - m1.phase_margin_deg;
    assert!((dpm - (m.crossover * t).to_degrees()).abs() < 1e-6, "{dpm}");
    // The per-angle model's own state-space: stable with one more period of
    // delay (the delay margin exceeds a period), at the edge at the gain
    // margin.
    assert!(model(1.0, 1).stable(t));
    let gm = m.gain_margin;
    assert!(model(0.97 * gm, 0).stable(t) && !model(1.03 * gm, 0).stable(t));
    // The real loop, linearised by finite differences, at home and tilted
    // poses, bare and with the light arm: the per-angle model's spectral
    // radius to 1 %, and the edge at the gain margin.
    let rho_model = model(1.0, 0).spectral_radius(t);
    for payload in [PayloadParams::NONE, PayloadParams::light_arm()] {
        for th in poses() {
            let rho = Loop::new(ControlLaw::ComputedTorque, 1.0, payload, th).spectral_radius();
            println!(
                "CT {th:?} arm {}: rho {rho:.5} (model {rho_model:.5})",
                payload.mass
            );
            assert!((rho - rho_model).abs() < 0.01, "{rho} vs {rho_model}");
            let lo = Loop::new(ControlLaw::ComputedTorque, 0.9 * gm, payload, th);
            let hi = Loop::new(ControlLaw::ComputedTorque, 1.1 * gm, payload, th);
            let (rl, rh) = (lo.spectral_radius(), hi.spectral_radius());
            println!("  at 0.9 / 1.1 x the gain margin: {rl:.5} / {rh:.5}");
            assert!(rl < 1.0 && rh > 1.0, "{rl} {rh}");
        }
    }
}

/// The PD finding: "the same gains" frozen at home are stable at home and
/// unstable at tilted poses, where the light spin direction of `M` mixes
/// into the axes whose torque gain was sized for the heavy ones (loop gain
/// beyond the gain margin).
#[test]
fn frozen_gain_pd_is_unstable_at_tilted_poses() {
    let home = Loop::new(ControlLaw::Pd, 1.0, PayloadParams::NONE, Vector3::zeros());
    let r0 = home.spectral_radius();
    let rt = Loop::new(ControlLaw::Pd, 1.0, PayloadParams::NONE, poses()[2]).spectral_radius();
    println!("PD: home {r0:.5}, tilted {rt:.5}");
    assert!(r0 < 1.0, "{r0}");
    assert!(rt > 1.0, "{rt}");
}
