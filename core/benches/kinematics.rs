//! Criterion benchmarks of the kinematics: IK, Jacobian, closed-form and
//! least-squares FK, in f32 and f64. `cargo bench -p shoulder-core`.

use criterion::{criterion_group, criterion_main, Criterion};
use shoulder_core::fk::{self, FkOptions};
use shoulder_core::{kinematics, Geometry, LegLengths, Pose, Real};
use std::hint::black_box;

fn poses<T: Real>() -> Vec<Pose<T>> {
    // A fixed spread of poses over the workspace (no RNG dependency).
    (0..64)
        .map(|i| {
            let f = |k: f64| T::c(0.5 * ((i as f64) * k).sin());
            Pose::new(f(0.37), f(0.61), f(0.83))
        })
        .collect()
}

fn bench_scalar<T: Real>(c: &mut Criterion, name: &str) {
    let g = Geometry::<T>::default();
    let ps = poses::<T>();
    let ls: Vec<LegLengths<T>> = ps
        .iter()
        .map(|p| kinematics::inverse_kinematics(&g, p))
        .collect();
    let opts = FkOptions::<T>::default();
    let fast = FkOptions::<T> {
        check_singularity: false,
        ..opts
    };
    let mut i = 0usize;
    let mut next = || {
        i = (i + 1) & 63;
        i
    };
    c.bench_function(&format!("{name}/ik"), |b| {
        b.iter(|| kinematics::inverse_kinematics(&g, black_box(&ps[next()])))
    });
    c.bench_function(&format!("{name}/jacobian_theta"), |b| {
        b.iter(|| kinematics::jacobian_theta(&g, black_box(&ps[next()])))
    });
    c.bench_function(&format!("{name}/fk_closed_form"), |b| {
        b.iter(|| fk::closed_form(&g, black_box(&ls[next()]), &fast))
    });
    c.bench_function(&format!("{name}/fk_closed_form_with_condition"), |b| {
        b.iter(|| fk::closed_form(&g, black_box(&ls[next()]), &opts))
    });
    c.bench_function(&format!("{name}/fk_least_squares_from_previous"), |b| {
        b.iter(|| {
            let k = next();
            // Seeded by a nearby pose, as in a control loop.
            let seed = Pose::new(
                ps[k].theta_x + T::c(1e-3),
                ps[k].theta_y - T::c(1e-3),
                ps[k].theta_z,
            );
            fk::least_squares(&g, black_box(&ls[k]), Some(&seed), &fast)
        })
    });
}

fn benches(c: &mut Criterion) {
    bench_scalar::<f64>(c, "f64");
    bench_scalar::<f32>(c, "f32");
}

criterion_group! {
    name = kinematics_benches;
    config = Criterion::default().sample_size(50).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(kinematics_benches);
