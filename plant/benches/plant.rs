//! One plant step (force source, RK4 at 10 kHz, f64).
//! `cargo bench -p shoulder-plant --bench plant`.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use shoulder_core::dynamics::{Dynamics, DynamicsParams};
use shoulder_core::Geometry;
use shoulder_plant::{ForceSetpoints, Plant, PlantParams};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let d = Dynamics::<f64>::new(Geometry::default(), &DynamicsParams::default())
        .expect("default dynamics");
    let mut plant = Plant::new(d, PlantParams::default(), Vector3::new(0.2, -0.1, 0.15))
        .expect("default plant");
    let f = ForceSetpoints([1.0, -2.0, 3.0, 0.5]);
    c.bench_function("plant_step_rk4_f64", |b| {
        b.iter(|| black_box(plant.step(black_box(&f))))
    });
}

criterion_group!(plant, benches);
criterion_main!(plant);
