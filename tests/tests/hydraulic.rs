//! The hydraulic leg (servo valve, cylinder, oil, friction, drive) against
//! independent truths: the static force `p_A A_1 - p_B A_2` and the flow
//! balance at equilibrium, the oil's mass balance (integrated valve flow
//! against volume change plus compression), no NaN and no negative pressure
//! for any input, and the hydraulic plant holding the platform.

use rand::Rng;
use shoulder_core::dynamics::{Dynamics, DynamicsParams};
use shoulder_core::Geometry;
use shoulder_plant::hydraulic::{HydraulicParams, LegHydraulics};
use shoulder_plant::{ForceSetpoints, Plant, PlantModel, PlantParams, SensorParams};
use shoulder_tests::rng;
use std::f64::consts::PI;

/// Areas from the diameters, written out here (not the module's).
fn areas(p: &HydraulicParams) -> (f64, f64) {
    let a1 = PI * p.bore * p.bore / 4.0;
    (a1, PI * (p.bore * p.bore - p.rod * p.rod) / 4.0)
}

/// The valve's flows into A and B (m^3/s), from the data-sheet rating:
/// each land passes `Q_N / sqrt(dp_N / 2) * opening * dp / sqrt(|dp| +
/// p_lam)`, openings with the underlap.
fn flows(p: &HydraulicParams, xv: f64, pa: f64, pb: f64) -> (f64, f64) {
    let k = p.rated_flow / (p.rated_drop / 2.0).sqrt();
    let land = |open: f64, dp: f64| k * open.max(0.0) * dp / (dp.abs() + p.laminar_pressure).sqrt();
    let (ps, pt, u) = (p.supply_pressure, p.tank_pressure, p.underlap);
    (
        land(u + xv, ps - pa) - land(u - xv, pa - pt),
        land(u - xv, ps - pb) - land(u + xv, pb - pt),
    )
}

const H: f64 = 25e-6;

#[test]
fn held_piston_settles_at_the_commanded_force_with_balanced_flows() {
    let p = HydraulicParams::default();
    let (a1, a2) = areas(&p);
    let every = (1.0 / (p.drive_rate * H)).round() as u32;
    for f_cmd in [-1200.0, -600.0, -50.0, 0.0, 80.0, 500.0, 1200.0] {
        let mut leg = LegHydraulics::new(&p, 0.0);
        let x = 0.5 * p.stroke;
        for _ in 0..(3.0 / H) as usize {
            leg.step(&p, f_cmd, x, 0.0, H, every);
        }
        // The static force of the pressures, from the areas.
        let f = leg.pa * a1 - leg.pb * a2;
        assert!((f - f_cmd).abs() < 0.5, "{f_cmd} N: pressures give {f} N");
        // Held piston at rest: the valve's flow into each chamber is the
        // leakage out of it (the pressures no longer move).
        let leak = p.internal_leakage * (leg.pa - leg.pb);
        let (qa, qb) = flows(&p, leg.xv, leg.pa, leg.pb);
        let scale = p.rated_flow * 1e-4;
        assert!(
            (qa - leak - p.external_leakage * leg.pa).abs() < scale,
            "{f_cmd}: qa {qa} leak {leak} pa {} pb {} xv {}",
            leg.pa,
            leg.pb,
            leg.xv
        );
        assert!(
            (qb + leak - p.external_leakage * leg.pb).abs() < scale,
            "{f_cmd}: qb {qb}"
        );
        assert!(leg.pa >= 0.0 && leg.pb >= 0.0);
        // The force the leg applies at rest has no friction.
        assert!((leg.leg_force(&p, 0.0) - f).abs() < 1e-9);
    }
}

#[test]
fn oil_mass_balance_holds_while_the_piston_moves() {
    // Continuity per chamber, d(V)/dt + V/beta dp/dt = Q_valve -/+ leakage,
    // integrated by the trapezoid rule over the run with flows computed
    // here from the recorded states; compared with the volume change plus
    // compression of the oil. Random force commands (seed 176), piston in
    // a 2 Hz, 10 mm sine (0.13 m/s peak, within the valve's flow, so that
    // no chamber cavitates: the clamp at 0 Pa is where oil mass is not
    // conserved, as gas comes out of solution).
    let p = HydraulicParams {
        internal_leakage: 2e-12,
        external_leakage: 5e-13,
        ..HydraulicParams::default()
    };
    let (a1, a2) = areas(&p);
    let every = 4;
    let mut r = rng(176);
    let mut leg = LegHydraulics::new(&p, 0.0);
    let w = 2.0 * PI * 2.0;
    let pos = |t: f64| 0.125 + 0.01 * (w * t).sin();
    let vel = |t: f64| 0.01 * w * (w * t).cos();
    let net = |xv: f64, pa: f64, pb: f64, v: f64| {
        let (qa, qb) = flows(&p, xv, pa, pb);
        let li = p.internal_leakage * (pa - pb);
        (
            qa - li - p.external_leakage * pa - a1 * v,
            qb + li - p.external_leakage * pb + a2 * v,
        )
    };
    let (mut lhs_a, mut lhs_b, mut rhs_a, mut rhs_b, mut through) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut f_cmd = 0.0;
    let mut min_p = f64::MAX;
    let n = (0.5 / H) as usize;
    for k in 0..n {
        if k % 400 == 0 {
            f_cmd = r.random_range(-600.0..600.0);
        }
        let t = k as f64 * H;
        let (x0, v0) = (pos(t), vel(t));
        let before = leg;
        leg.step(&p, f_cmd, x0, v0, H, every);
        // Trapezoid of the net flow (the spool moved within the step; the
        // flow uses the spool position the step used, the new one).
        let (na0, nb0) = net(leg.xv, before.pa, before.pb, v0);
        let (na1, nb1) = net(leg.xv, leg.pa, leg.pb, v0);
        rhs_a += na1 * H;
        rhs_b += nb1 * H;
        through += (na0.abs() + nb0.abs()) * H;
        // Compression of the oil at the step's volumes.
        let va = p.dead_volume + a1 * x0;
        let vb = p.dead_volume + a2 * (p.stroke - x0);
        lhs_a += va / p.bulk_modulus * (leg.pa - before.pa);
        lhs_b += vb / p.bulk_modulus * (leg.pb - before.pb);
        min_p = min_p.min(leg.pa).min(leg.pb);
    }
    assert!(
        min_p > 1e4,
        "a chamber cavitated ({min_p} Pa): the test needs none"
    );
    // The piston's displacement is in `net` (A1 v): what remains is
    // compression only.
    assert!(through > 2e-6, "too little flow to test: {through}");
    assert!(
        (lhs_a - rhs_a).abs() < 2e-3 * through,
        "A: compression {lhs_a:e} vs net flow {rhs_a:e} (throughput {through:e})"
    );
    assert!(
        (lhs_b - rhs_b).abs() < 2e-3 * through,
        "B: compression {lhs_b:e} vs net flow {rhs_b:e}"
    );
}

#[test]
fn no_nan_and_no_negative_pressure_for_any_input() {
    let mut r = rng(177);
    let wild = [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e12, -1e12, 0.0];
    for case in 0..400 {
        let p = HydraulicParams {
            dead_volume: [1e-9, 4e-6, 1e-3][case % 3],
            bulk_modulus: [1e8, 6.9e8, 2e10][case % 3],
            underlap: [0.0, 0.005, 0.2][(case / 3) % 3],
            ..HydraulicParams::default()
        };
        let mut leg = LegHydraulics::new(&p, r.random_range(-5e3..5e3));
        for k in 0..200 {
            let f = if k % 17 == 0 {
                wild[k % wild.len()]
            } else {
                r.random_range(-1e4..1e4)
            };
            let x = if k % 23 == 0 {
                wild[(k / 23) % wild.len()]
            } else {
                r.random_range(-0.1..0.4)
            };
            let v = if k % 29 == 0 {
                wild[(k / 29) % wild.len()]
            } else {
                r.random_range(-5.0..5.0)
            };
            leg.step(&p, f, x, v, H, 4);
            let force = leg.leg_force(&p, v);
            assert!(leg.pa.is_finite() && leg.pb.is_finite() && force.is_finite());
            assert!(leg.pa >= 0.0 && leg.pb >= 0.0, "case {case}: {leg:?}");
            assert!(leg.xv.abs() <= 1.0 && leg.u.abs() <= 1.0);
        }
    }
    // Cavitation: the piston pulled out fast with the valve closed empties
    // chamber A's pressure to 0, not below (no flow feed-forward: the
    // 38 l/min valve would otherwise follow the piston).
    let p = HydraulicParams {
        force_kp: 1e-12,
        force_ki: 0.0,
        flow_feedforward: 0.0,
        ..HydraulicParams::default()
    };
    let mut leg = LegHydraulics::new(&p, 0.0);
    for _ in 0..4000 {
        leg.step(&p, 0.0, 0.125, 0.5, H, 4);
    }
    assert_eq!(leg.pa, 0.0);
    assert!(leg.pb > p.supply_pressure, "B compressed: {}", leg.pb);
}

#[test]
fn friction_has_breakaway_coulomb_and_viscous_parts() {
    let p = HydraulicParams::default();
    assert_eq!(p.friction(0.0), 0.0);
    // Well beyond the Stribeck velocity: Coulomb + viscous.
    let v = 0.2;
    let want = p.coulomb_friction + p.viscous_friction * v;
    assert!((p.friction(v) - want).abs() < 1e-6 * want);
    assert!((p.friction(-v) + want).abs() < 1e-6 * want);
    // Near the smoothing velocity the break-away level shows.
    let v = 5.0 * p.friction_smoothing;
    assert!(p.friction(v) > p.coulomb_friction + 0.5 * (p.static_friction - p.coulomb_friction));
}

#[test]
fn hydraulic_plant_holds_the_platform_against_gravity() {
    // Off home the weight needs leg forces: the minimum-norm F with
    // J_theta^T F = G (statics, solved here), commanded to the hydraulic
    // plant, must keep the platform still and be what the legs apply.
    let arm = DynamicsParams {
        payload: shoulder_core::dynamics::PayloadParams::light_arm(),
        ..DynamicsParams::default()
    };
    let d = Dynamics::new(Geometry::default(), &arm).unwrap();
    let th0 = nalgebra::Vector3::new(0.2, -0.15, 0.1);
    let t = d.terms(&shoulder_core::JointState::at_rest(th0));
    let jt = t.j_theta.transpose();
    let inv: nalgebra::Matrix3<f64> = (jt * t.j_theta).try_inverse().unwrap();
    let f: nalgebra::Vector4<f64> = t.j_theta * (inv * t.g);
    let hold = ForceSetpoints([f[0], f[1], f[2], f[3]]);
    assert!(f.norm() > 10.0, "gravity must need force here: {f:?}");
    // Open loop (no position control) for 0.2 s. With half the flow
    // feed-forward the drive keeps some velocity stiffness and the platform
    // stays within 2 mrad, the legs within 5 N of the statics; with the
    // full feed-forward (the default) little stiffness is left, the light
    // z axis slides a few mrad (6.3e-3 rad measured) and the seals'
    // friction of that motion is in the leg forces (within 10 N).
    for (ff, drift, df) in [(0.5, 2e-3, 5.0), (1.0, 1e-2, 10.0)] {
        let mut params = PlantParams {
            model: PlantModel::Hydraulic,
            sensors: SensorParams::ideal(),
            ..PlantParams::default()
        };
        params.hydraulic.flow_feedforward = ff;
        let mut plant = Plant::new(d, params, th0).unwrap();
        plant.set_forces(&hold);
        plant.advance(&hold, 2000);
        let th = plant.state().joint.theta;
        assert!(
            (th - th0).norm() < drift,
            "ff {ff}: platform drifted to {th:?}"
        );
        let applied = plant.state().forces;
        for i in 0..4 {
            assert!(
                (applied[i] - f[i]).abs() < df,
                "ff {ff}: leg {i}: {applied:?} vs {f:?}"
            );
        }
        assert!(!plant.flags().diverged);
        let legs = plant.hydraulics().unwrap();
        assert!(legs.iter().all(|l| l.pa > 0.0 && l.pb > 0.0));
    }
}

#[test]
fn hydraulic_parameters_are_checked() {
    let ok = PlantParams {
        model: PlantModel::Hydraulic,
        ..PlantParams::default()
    };
    assert!(ok.validate().is_ok());
    let bad = |h: HydraulicParams| PlantParams { hydraulic: h, ..ok }.validate().is_err();
    let d = HydraulicParams::default();
    assert!(
        bad(HydraulicParams { bore: 0.010, ..d }),
        "1200 N does not fit a 10 mm bore"
    );
    assert!(bad(HydraulicParams { rod: 0.05, ..d }));
    assert!(bad(HydraulicParams {
        drive_rate: 7000.0,
        ..d
    }));
    assert!(bad(HydraulicParams {
        bulk_modulus: f64::NAN,
        ..d
    }));
    assert!(bad(HydraulicParams { substeps: 0, ..d }));
    assert!(bad(HydraulicParams {
        static_friction: 1.0,
        ..d
    }));
}

#[test]
fn flow_feedforward_opening_leaves_the_hydraulic_force_unchanged() {
    // Independent truth: the chamber equations written out here. At the
    // feed-forward opening, the valve's flows (this file's data-sheet law,
    // no underlap, no leakage) against the piston's displacement flows
    // give dF_h/dt = A1 beta/V_A (Q_A - A1 v) - A2 beta/V_B (Q_B + A2 v) = 0,
    // for random pressures, positions and velocities (seed 178) within
    // the valve's reach.
    let p = HydraulicParams {
        underlap: 0.0,
        internal_leakage: 0.0,
        ..HydraulicParams::default()
    };
    let (a1, a2) = areas(&p);
    let mut r = rng(178);
    let mut checked = 0;
    for _ in 0..500 {
        let pa = r.random_range(0.3e6..3.7e6);
        let pb = r.random_range(0.3e6..3.7e6);
        let x = r.random_range(0.01..0.24);
        let v = r.random_range(-0.15..0.15);
        let mut leg = LegHydraulics::new(&p, 0.0);
        leg.pa = pa;
        leg.pb = pb;
        let xv = leg.flow_feedforward_opening(&p, x, v);
        if xv.abs() >= 1.0 {
            continue; // beyond the valve: clipped, not exact
        }
        assert_eq!(xv.signum(), v.signum(), "opens the way the piston moves");
        let (qa, qb) = flows(&p, xv, pa, pb);
        let va = p.dead_volume + a1 * x;
        let vb = p.dead_volume + a2 * (p.stroke - x);
        let rate =
            a1 * p.bulk_modulus / va * (qa - a1 * v) - a2 * p.bulk_modulus / vb * (qb + a2 * v);
        // Against the rate the motion alone would cause.
        let scale = p.bulk_modulus * v.abs() * (a1 * a1 / va + a2 * a2 / vb);
        assert!(rate.abs() <= 1e-9 * scale, "rate {rate} of {scale}");
        checked += 1;
    }
    assert!(checked > 400, "{checked}");
    // At rest no feed-forward.
    let leg = LegHydraulics::new(&p, 0.0);
    assert_eq!(leg.flow_feedforward_opening(&p, 0.1, 0.0), 0.0);
}

#[test]
fn friction_feedforward_is_in_the_loop_force() {
    // The loop regulates F_h - c (F_c + (F_s - F_c) exp(-(v/v_s)^2))
    // tanh(v / v_c), written out here.
    let p = HydraulicParams {
        friction_compensation: 0.6,
        compensation_smoothing: 0.01,
        ..HydraulicParams::default()
    };
    let leg = LegHydraulics::new(&p, 300.0);
    let (a1, a2) = areas(&p);
    let fh = leg.pa * a1 - leg.pb * a2;
    for v in [-0.1, -0.01, -1e-3, 0.0, 2e-3, 0.05] {
        let level = 15.0 + 10.0 * (-(v / 0.01f64).powi(2)).exp();
        let want = fh - 0.6 * level * (v / 0.01f64).tanh();
        let got = leg.loop_force(&p, v);
        assert!((got - want).abs() < 1e-9 * fh.abs(), "{v}: {got} vs {want}");
    }
}

#[test]
fn flow_feedforward_accounts_for_the_underlap() {
    // Independent truth: this file's valve law with the underlap (both
    // lands of a chamber open within |x_v| < x_u). The opening at rest x_0
    // (the valve's flows leave dF_h/dt = 0 at v = 0) is found by bisection;
    // the feed-forward added to it must leave dF_h/dt = 0 at the piston's
    // velocity, for random pressures, positions and velocities from 10 um/s
    // (inside the underlap, where the flow gain is the sum of both lands')
    // to 0.15 m/s (seed 179). An inverse without the underlap feeds about
    // twice the flow forward at low speed: the negative damping that made
    // the linearised loop unstable (docs/control.md, "Drive: the modes of
    // the loop").
    let p = HydraulicParams {
        internal_leakage: 0.0,
        ..HydraulicParams::default()
    };
    assert!(p.underlap > 0.0);
    let (a1, a2) = areas(&p);
    let mut r = rng(179);
    let (mut checked, mut inside) = (0, 0);
    for _ in 0..500 {
        let pa = r.random_range(0.5e6..3.5e6);
        let pb = r.random_range(0.5e6..3.5e6);
        let x = r.random_range(0.01..0.24);
        let v =
            10f64.powf(r.random_range(-5.0..-0.82)) * if r.random_bool(0.5) { 1.0 } else { -1.0 };
        let va = p.dead_volume + a1 * x;
        let vb = p.dead_volume + a2 * (p.stroke - x);
        let rate = |xv: f64, v: f64| {
            let (qa, qb) = flows(&p, xv, pa, pb);
            a1 * p.bulk_modulus / va * (qa - a1 * v) - a2 * p.bulk_modulus / vb * (qb + a2 * v)
        };
        let (mut lo, mut hi) = (-p.underlap, p.underlap);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if rate(mid, 0.0) > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let x0 = 0.5 * (lo + hi);
        let mut leg = LegHydraulics::new(&p, 0.0);
        leg.pa = pa;
        leg.pb = pb;
        let ff = leg.flow_feedforward_opening(&p, x, v);
        if (x0 + ff).abs() >= 1.0 {
            continue;
        }
        assert_eq!(ff.signum(), v.signum(), "opens the way the piston moves");
        let scale = p.bulk_modulus * v.abs() * (a1 * a1 / va + a2 * a2 / vb);
        let e = rate(x0 + ff, v);
        assert!(e.abs() <= 1e-6 * scale, "v {v}: rate {e} of {scale}");
        if (x0 + ff).abs() < p.underlap {
            inside += 1;
        }
        checked += 1;
    }
    assert!(checked > 400 && inside > 50, "{checked} {inside}");
}
