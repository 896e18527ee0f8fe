//! The mechanics of `can/python_drives.py` (the python-canopen drives of
//! the VM test `vcan_pydrives.rs`) checked outside the VM: its
//! `--self-test` prints one JSON object of figures, each against truth
//! that does not come from the model itself (docs/design.md §1.7's leg
//! length at home, differences of positions and of the potential energy,
//! the lag's exact value at one time constant, statics by virtual work,
//! a payload's torque, inertia and energy).
//! Needs only `python3` (no python-canopen); skipped without it.

use std::process::Command;

use shoulder_tests::python::workspace;

#[test]
fn python_drives_model_self_test() {
    let out = match Command::new("python3")
        .arg(workspace().join("can/python_drives.py"))
        .arg("--self-test")
        .current_dir(std::env::temp_dir())
        .output()
    {
        Ok(out) => out,
        Err(e) => {
            println!("skipped: no python3 ({e})");
            return;
        }
    };
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(text.trim())
        .unwrap_or_else(|e| panic!("python_drives.py --self-test printed {text:?}: {e}"));
    let f = |k: &str| {
        v[k].as_f64()
            .unwrap_or_else(|| panic!("no figure {k} in {v}"))
    };
    // docs/design.md §1.7: 0.287714 m at home, all four legs.
    for l in v["home_lengths"].as_array().expect("home_lengths") {
        assert!((l.as_f64().unwrap() - 0.287714).abs() < 1e-6, "{l}");
    }
    // l_dot = s . (w x P) against a difference of lengths (m/s).
    assert!(f("rate_vs_difference") < 1e-6);
    // The legs' inertia against their kinetic energy from differences of
    // the point masses' positions; gravity's torque against -dU/dtheta.
    assert!(f("legs_inertia_vs_energy_rel") < 1e-5);
    assert!(f("gravity_torque_vs_potential_nm") < 1e-6);
    // A payload off the axis (3.5 kg, centre of mass shifted sideways):
    // its gravity torque against -dU/dtheta, its parallel-axis inertia
    // against six point masses with the same second moments, energy kept.
    assert!(f("payload_gravity_torque_vs_potential_nm") < 1e-5);
    assert!(f("payload_inertia_vs_points_rel") < 1e-12);
    assert!(f("payload_energy_drift_rel") < 1e-3);
    // Free motion conserves energy; statics by virtual work hold still.
    assert!(f("energy_drift_rel") < 1e-3);
    assert!(f("static_drift_rad") < 1e-6);
    // The 3 ms lag: 1 - 1/e of a 100 N step after one time constant.
    assert!((f("lag_at_tau") - 100.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-6);
    // The hold law catches a push and brings the platform back.
    assert!(f("hold_peak_rad") > 1e-4 && f("hold_peak_rad") < 0.02);
    assert!(f("hold_after_push_rad") < 1e-6);
    // The CiA 408-style device states: the cases of docs/can.md.
    assert_eq!(v["device_state_cases_failed"], 0);
    assert_eq!(v["ok"], true, "{v}");
}
