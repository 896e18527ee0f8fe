//! The fault campaign (issue 7): every scenario against the simulated
//! shoulder over the virtual bus. Each row must pass: the expected fault
//! detected within the bound of its rule (docs/reliability.md, restated
//! here as numbers), the safe state within 3 cycles of detection, zero
//! malformed/NaN setpoint frames and zero forces beyond the limit on the
//! bus, no false alarm before the injection. The campaign runs in lockstep
//! (simulated time, `shoulder_sim::lockstep`): a false alarm is a real
//! failure, not the machine's load, so there is no retry.

use shoulder_params::Params;
use shoulder_sim::campaign::{loop_config, run_one, scenarios, CampaignSettings};

/// The detection bounds at 500 Hz as docs/reliability.md states them
/// (from the default configuration; not measured).
const DOC_BOUNDS_500HZ: &[(&str, Option<u64>)] = &[
    ("baseline", None),
    ("node-killed", Some(6)),
    ("feedback-dropped", Some(6)),
    ("feedback-sporadic-loss", None),
    ("feedback-delayed", Some(6)),
    ("feedback-duplicated", Some(7)),
    ("feedback-reordered", Some(43)),
    ("feedback-truncated", Some(7)),
    ("feedback-out-of-range", Some(7)),
    ("feedback-bit-flips", None),
    ("unknown-ids", Some(7)),
    ("flood", Some(3)),
    ("emcy-fault", Some(1)),
    ("emcy-warning-once", None),
    ("emcy-warning-stream", Some(7)),
    ("master-heartbeat-lost", Some(77)),
    ("drive-heartbeat-lost", Some(152)),
    ("error-passive", Some(1)),
    ("bus-off", Some(1)),
    ("normal-bus", None),
    ("tool-sdo-write", Some(1)),
    ("drive-reports-fault", Some(1)),
    // 25 ms at 500 Hz, + 2.
    ("drive-ignores-setpoints", Some(15)),
    // 16 objects x 20 cycles + 2.
    ("watchdog-zeroed-unseen", Some(402)),
    ("sensor-nan", Some(1)),
    ("sensor-out-of-range", Some(7)),
    ("sensor-inconsistent", Some(7)),
    ("sensor-stuck", None),
    ("sensor-noise-burst", Some(5)),
    ("control-nan", Some(1)),
    ("saturation", Some(21)),
    ("trajectory-outside", None),
    ("gains-zero", None),
    ("trajectory-too-fast", Some(2)),
    // 8.7 ms + 1 cycle (with the default light arm; 4 ms + 1 bare).
    ("second-sender", Some(6)),
];

fn args() -> CampaignSettings {
    CampaignSettings {
        rate: 500.0,
        duration: 0.6,
        inject_at: 80,
        seed: 1,
        realtime: false,
    }
}

#[test]
fn the_bounds_are_the_documented_ones() {
    let params = Params::default();
    let cfg = loop_config(500.0);
    let max_fk = params.controller_params::<f64>().max_fk_failures;
    let all = scenarios(&cfg.master, max_fk, 80);
    let names: Vec<_> = all.iter().map(|s| s.name).collect();
    let documented: Vec<_> = DOC_BOUNDS_500HZ.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, documented);
    for (s, (_, b)) in all.iter().zip(DOC_BOUNDS_500HZ) {
        assert_eq!(s.bound(500.0), *b, "{}", s.name);
    }
}

#[test]
fn every_scenario_is_detected_in_time_and_nothing_unsafe_reaches_the_bus() {
    let params = Params::default();
    let a = args();
    let cfg = loop_config(a.rate);
    let max_fk = params.controller_params::<f64>().max_fk_failures;
    let mut failed = Vec::new();
    for s in scenarios(&cfg.master, max_fk, a.inject_at) {
        let row = run_one(&s, &params, &a, &cfg).unwrap();
        if s.name == "baseline" {
            // Lockstep: no cycle is missed for want of CPU.
            assert_eq!(row.missed, 0, "baseline missed cycles");
            assert_eq!(row.cycles, (a.duration * a.rate).round() as u64);
        }
        eprintln!(
            "{:<24} detected {:?} as {:?} (bound {:?}), safe {:?}, max force {:.1} N, \
             NaN {} limit {}",
            row.name,
            row.latency(),
            row.kind,
            row.bound,
            row.safe_state,
            row.max_force,
            row.nan_sent,
            row.limit_violations
        );
        // These hold for every row, pass or not.
        assert_eq!(row.nan_sent, 0, "{}", s.name);
        assert_eq!(row.limit_violations, 0, "{}", s.name);
        assert!(row.max_force <= 1200.0 + 1e-9, "{}", s.name);
        // The platform never leaves the workspace by more than the margin
        // (pi/6 + 0.05 rad at the defaults).
        assert!(
            (row.stop_limit - (std::f64::consts::FRAC_PI_6 + 0.05)).abs() < 1e-12,
            "{}",
            s.name
        );
        assert!(
            row.max_angle <= row.stop_limit,
            "{}: {}",
            s.name,
            row.max_angle
        );
        if !row.pass() {
            failed.push(format!("{}: {}", row.name, row.failures.join("; ")));
        }
    }
    assert!(failed.is_empty(), "{failed:#?}");
}

#[test]
fn the_second_senders_bound_follows_from_the_default_machine() {
    // The scenario's derivation (sim/src/campaign/scenarios.rs,
    // "second-sender") redone from the model of the default parameter file
    // (the light arm included): the +-40 N pattern's angular acceleration
    // at home from rest, M^-1 J_theta^T F (gravity is zero there), then the
    // time at which omega(t) = a (t - tau (1 - e^(-t/tau))) reaches each
    // rate's allowance, by bisection.
    use nalgebra::{Vector3, Vector4};
    use shoulder_core::dynamics::JointState;
    use shoulder_core::kinematics::jacobian_theta;
    use shoulder_core::Pose;
    let params = Params::default();
    let d = params.dynamics::<f64>().unwrap();
    let rest = JointState::at_rest(Vector3::zeros());
    let f = Vector4::new(40.0, -40.0, 40.0, -40.0);
    let j = jacobian_theta(d.geometry(), &Pose::from_vector(&Vector3::zeros()));
    let acc = d.forward_dynamics(&rest, &(j.transpose() * f));
    // The pattern spins the platform about z1 only.
    assert!(acc[0].abs() < 1e-6 * acc[2].abs() && acc[1].abs() < 1e-6 * acc[2].abs());
    let a = acc[2].abs();
    let tau = params.plant.force_lag;
    let s = shoulder_core::supervision::SupervisionParams::<f64>::default();
    let crossing = |rate_hz: f64| {
        let allowance = s.max_angular_rate + 2.0 * s.angle_resolution * rate_hz;
        let omega = |t: f64| a * (t - tau * (1.0 - (-t / tau).exp()));
        let (mut lo, mut hi) = (0.0, 0.1);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if omega(mid) < allowance {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        hi * 1e3
    };
    let (t500, t1000) = (crossing(500.0), crossing(1000.0));
    eprintln!(
        "second sender: a = {a:.1} rad/s^2, crossing {t500:.2} ms (500 Hz), {t1000:.2} ms (1 kHz)"
    );
    // The bound is the later crossing, to the 0.1 ms it is written with.
    let bound = shoulder_sim::campaign::SECOND_SENDER_MS;
    assert!(
        t1000 > t500 && bound >= t1000 && bound - t1000 < 0.1,
        "{t1000} ms vs {bound}"
    );
}
