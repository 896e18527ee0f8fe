//! Runs `N` plant steps (10 kHz) of the force-source or the hydraulic
//! plant, platform with the light arm holding still under its gravity
//! forces, for instruction counts per step (`scripts/count-plant-step.sh`,
//! docs/performance.md). Usage: `plant_step_count force|hydraulic N [SUBSTEPS]`.

use nalgebra::Vector3;
use shoulder_core::dynamics::{Dynamics, DynamicsParams, JointState, PayloadParams};
use shoulder_core::Geometry;
use shoulder_plant::{ForceSetpoints, Plant, PlantModel, PlantParams};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let model = match args.get(1).map(String::as_str) {
        Some("force") => PlantModel::ForceSource,
        Some("hydraulic") => PlantModel::Hydraulic,
        _ => {
            eprintln!("usage: plant_step_count force|hydraulic N");
            std::process::exit(2);
        }
    };
    let Some(n) = args.get(2).and_then(|s| s.parse::<u32>().ok()) else {
        eprintln!("error: N must be a whole number");
        std::process::exit(2);
    };
    let p = DynamicsParams {
        payload: PayloadParams::light_arm(),
        ..DynamicsParams::default()
    };
    let Ok(d) = Dynamics::new(Geometry::<f64>::default(), &p) else {
        std::process::exit(1);
    };
    let th0 = Vector3::new(0.1, -0.1, 0.05);
    let t = d.terms(&JointState::at_rest(th0));
    let jt = t.j_theta.transpose();
    let inv = (jt * t.j_theta).try_inverse().unwrap_or_default();
    let f = t.j_theta * (inv * t.g);
    let hold = ForceSetpoints([f[0], f[1], f[2], f[3]]);
    let mut params = PlantParams {
        model,
        ..PlantParams::default()
    };
    if let Some(k) = args.get(3).and_then(|s| s.parse::<u32>().ok()) {
        params.hydraulic.substeps = k;
    }
    let Ok(mut plant) = Plant::new(d, params, th0) else {
        std::process::exit(1);
    };
    plant.set_forces(&hold);
    let r = plant.advance(&hold, n);
    println!("{}", r.forces[0] > -1e9);
}
