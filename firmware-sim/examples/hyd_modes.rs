//! The closed loop on the hydraulic plant, linearised (issue 17, task
//! hyd3; docs/control.md "Drive: the modes of the loop with the arm"): the
//! real discrete loop (the f64 `Controller` at 1 kHz and the hydraulic
//! `Plant`, noise-free sensors, 10 plant steps per cycle) differentiated by
//! central finite differences around a held pose over its whole state
//! (angles, rates, per leg p_A, p_B, spool position and velocity, drive
//! integral; the controller's estimate and feed-forward forces: 36
//! states), and the eigenvalues of that one-period map.
//!
//! `cargo run --release -p firmware-sim --example hyd_modes -- [KEY=VALUE ...]`
//! with keys `coulomb`, `viscous`, `izz`, `kp`, `ki`, `flow` (l/min), `ff`
//! overriding the `HydraulicParams` defaults / the arm's `I_zz`.

use nalgebra::{DMatrix, Vector3, Vector4};
use shoulder_core::control::{ControlLaw, ControllerMemory, ControllerParams};
use shoulder_core::dynamics::{Dynamics, DynamicsParams, JointState, PayloadParams};
use shoulder_core::trajectory::DesiredState;
use shoulder_core::{Controller, Geometry};
use shoulder_plant::hydraulic::HydraulicParams;
use shoulder_plant::{ForceSetpoints, Plant, PlantModel, PlantParams, SensorParams};

const N: usize = 36;

#[derive(Clone)]
struct Loop {
    plant: Plant<f64>,
    ctl: Controller<f64>,
    desired: DesiredState<f64>,
}

fn pack(p: &Plant<f64>, c: &Controller<f64>) -> [f64; N] {
    let s = p.state();
    let m = c.memory();
    let est = m.estimate.unwrap_or(s.joint);
    let ff = m.feedforward.unwrap_or_default();
    let mut x = [0.0; N];
    x[0..3].copy_from_slice(s.joint.theta.as_slice());
    x[3..6].copy_from_slice(s.joint.theta_dot.as_slice());
    if let Some(legs) = p.hydraulics() {
        for (i, l) in legs.iter().enumerate() {
            x[6 + 5 * i..11 + 5 * i].copy_from_slice(&[l.pa, l.pb, l.xv, l.xv_dot, l.integral]);
        }
    }
    x[26..29].copy_from_slice(est.theta.as_slice());
    x[29..32].copy_from_slice(est.theta_dot.as_slice());
    x[32..36].copy_from_slice(ff.as_slice());
    x
}

impl Loop {
    fn cycle(&mut self) {
        let r = self.plant.read_sensors();
        let out = self.ctl.update(&r.lengths, &r.forces, &self.desired);
        self.plant.advance(&out.setpoints, 10);
    }

    fn map(&self, x: &[f64; N]) -> [f64; N] {
        let mut l = self.clone();
        let v = |i: usize| Vector3::new(x[i], x[i + 1], x[i + 2]);
        l.plant.set_joint_state(JointState {
            theta: v(0),
            theta_dot: v(3),
        });
        let mut legs = *l.plant.hydraulics().unwrap();
        for (i, leg) in legs.iter_mut().enumerate() {
            let b = 6 + 5 * i;
            leg.pa = x[b];
            leg.pb = x[b + 1];
            leg.xv = x[b + 2];
            leg.xv_dot = x[b + 3];
            leg.integral = x[b + 4];
        }
        l.plant.set_hydraulics(legs);
        l.ctl.set_memory(ControllerMemory {
            estimate: Some(JointState {
                theta: v(26),
                theta_dot: v(29),
            }),
            feedforward: Some(Vector4::new(x[32], x[33], x[34], x[35])),
        });
        l.cycle();
        pack(&l.plant, &l.ctl)
    }
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            eprintln!(
                "usage: hyd_modes [coulomb=N] [viscous=N_s/m] [izz=kg_m2] [kp=X] [ki=X] \
                 [flow=l/min] [ff=X] [lc=X] [home=1]"
            );
            std::process::ExitCode::from(2)
        }
    }
}

fn run() -> Result<(), String> {
    let mut hp = HydraulicParams {
        // The sliding regime: the Coulomb level is constant while a seal
        // slides (its slope is zero), so it is left out of the linear
        // model; the viscous part is the seals' damping.
        coulomb_friction: 0.0,
        static_friction: 0.0,
        ..HydraulicParams::default()
    };
    let mut izz = PayloadParams::light_arm().inertia[2];
    let mut poses = vec![Vector3::zeros(), Vector3::new(0.3, -0.2, 0.3)];
    for a in std::env::args().skip(1) {
        let (k, v) = a
            .split_once('=')
            .ok_or_else(|| format!("`{a}`: expected KEY=VALUE"))?;
        let v: f64 = v
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("`{a}`: the value must be a finite number"))?;
        match k {
            "coulomb" => {
                hp.coulomb_friction = v;
                hp.static_friction = v;
            }
            "viscous" => hp.viscous_friction = v,
            "izz" => izz = v,
            "kp" => hp.force_kp = v,
            "ki" => hp.force_ki = v,
            "flow" => hp.rated_flow = v / 60_000.0,
            "ff" => hp.flow_feedforward = v,
            "lc" => hp.viscous_compensation = v,
            "home" => poses.truncate(1),
            _ => return Err(format!("unknown key `{k}`")),
        }
    }
    let g = Geometry::default();
    let mut payload = PayloadParams::light_arm();
    payload.inertia[2] = izz;
    let dp = DynamicsParams {
        payload,
        ..DynamicsParams::default()
    };
    let dynamics = Dynamics::new(g, &dp).map_err(|e| format!("dynamics: {e}"))?;
    let plant_params = PlantParams {
        sensors: SensorParams::ideal(),
        model: PlantModel::Hydraulic,
        hydraulic: hp,
        ..PlantParams::default()
    };
    for th in poses {
        let mut plant =
            Plant::new(dynamics, plant_params, th).map_err(|e| format!("plant: {e}"))?;
        let params = ControllerParams::<f64> {
            law: ControlLaw::ComputedTorque,
            ..ControllerParams::default()
        };
        let ctl = Controller::new(dynamics, params).map_err(|e| format!("controller: {e}"))?;
        let desired = DesiredState {
            theta: th,
            theta_dot: Vector3::zeros(),
            theta_dd: Vector3::zeros(),
        };
        let hold = shoulder_sim::model::gravity_hold(&dynamics, &th);
        plant.set_forces(&ForceSetpoints(hold));
        let mut l = Loop {
            plant,
            ctl,
            desired,
        };
        for _ in 0..3000 {
            l.cycle();
        }
        let x0 = pack(&l.plant, &l.ctl);
        let x1 = l.map(&x0);
        let res: Vec<f64> = x0.iter().zip(x1.iter()).map(|(a, b)| b - a).collect();
        let _ = res;
        let mut j = DMatrix::<f64>::zeros(N, N);
        let step = |k: usize| match k {
            6..=25 => [50.0, 50.0, 1e-6, 1e-3, 1e-7][(k - 6) % 5],
            32..=35 => 1e-4,
            _ => 1e-7,
        };
        for k in 0..N {
            let h = step(k);
            let (mut xp, mut xm) = (x0, x0);
            xp[k] += h;
            xm[k] -= h;
            let (yp, ym) = (l.map(&xp), l.map(&xm));
            for i in 0..N {
                j[(i, k)] = (yp[i] - ym[i]) / (2.0 * h);
            }
        }
        // Scaled by the perturbation sizes (a similarity transform: the
        // same eigenvalues, a matrix the eigen-solver can handle).
        for i in 0..N {
            for k in 0..N {
                j[(i, k)] *= step(k) / step(i);
            }
        }
        // The dominant mode's shape, by power iteration (scaled per state
        // by its perturbation size, so that components compare).
        let mut w = nalgebra::DVector::<f64>::from_element(N, 1.0);
        for _ in 0..400 {
            w = &j * &w;
            let n = w.norm();
            w /= n;
        }
        let mut comp: Vec<(usize, f64)> = (0..N).map(|i| (i, w[i])).collect();
        comp.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        println!("  dominant mode: {:?}", &comp[..8]);
        let ev = j.clone().complex_eigenvalues();
        let mut e: Vec<_> = ev.iter().copied().collect();
        e.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
        println!(
            "pose {:?} hp coulomb {} viscous {} kp {:e} ki {} flow {:.1} l/min izz {}",
            th.as_slice(),
            hp.coulomb_friction,
            hp.viscous_friction,
            hp.force_kp,
            hp.force_ki,
            hp.rated_flow * 60_000.0,
            izz
        );
        // Largest eigenvalues, as continuous-time rates s = ln(z) / T.
        for z in e.iter().take(8) {
            let s = z.ln() * 1000.0;
            let f = s.im.abs() / (2.0 * std::f64::consts::PI);
            let zeta = -s.re / s.norm();
            // The mode's largest components (which states move).
            println!(
                "  |z| {:.5}  s {:9.2} {:+9.2}i  f {:7.2} Hz  zeta {:+.3}",
                z.norm(),
                s.re,
                s.im,
                f,
                zeta
            );
        }
    }
    Ok(())
}
