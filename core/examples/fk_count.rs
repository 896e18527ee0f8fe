//! Runs one kinematics routine N times, for instruction counting with
//! `valgrind --tool=callgrind` (see `scripts/count-instructions.sh`).
//!
//! `cargo run --release -p shoulder-core --example fk_count -- ROUTINE N`
//! with ROUTINE one of `ik`, `jacobian_theta`, `closed_form`,
//! `closed_form_cond`, `least_squares`, each with suffix `_f32` for f32.

use shoulder_core::fk::{self, FkOptions};
use shoulder_core::{kinematics, Geometry, Pose, Real};
use std::hint::black_box;

fn run<T: Real>(routine: &str, n: u64) -> Option<T> {
    let g = Geometry::<T>::default();
    let pose = Pose::new(T::c(0.1), T::c(-0.2), T::c(0.3));
    let l = kinematics::inverse_kinematics(&g, &pose);
    let opts = FkOptions::<T>::default();
    let fast = FkOptions::<T> {
        check_singularity: false,
        ..opts
    };
    let seed = Pose::new(T::c(0.101), T::c(-0.201), T::c(0.3));
    let mut acc = T::zero();
    for _ in 0..n {
        let x = match routine {
            "ik" => kinematics::inverse_kinematics(&g, black_box(&pose)).0[0],
            "jacobian_theta" => kinematics::jacobian_theta(&g, black_box(&pose))[(0, 0)],
            "closed_form" => fk::closed_form(&g, black_box(&l), &fast).pose.theta_x,
            "closed_form_cond" => fk::closed_form(&g, black_box(&l), &opts).pose.theta_x,
            "least_squares" => {
                fk::least_squares(&g, black_box(&l), Some(&seed), &fast)
                    .pose
                    .theta_x
            }
            _ => return None,
        };
        acc += x;
    }
    Some(acc)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: fk_count ROUTINE[_f32] N";
    let (Some(routine), Some(n)) = (args.get(1), args.get(2).and_then(|s| s.parse::<u64>().ok()))
    else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    let ok = if let Some(base) = routine.strip_suffix("_f32") {
        run::<f32>(base, n).map(|x| black_box(x) as f64)
    } else {
        run::<f64>(routine, n)
    };
    match ok {
        Some(x) => println!("{routine} x{n}: {}", black_box(x).is_finite()),
        None => {
            eprintln!("unknown routine `{routine}`; {usage}");
            std::process::exit(2);
        }
    }
}
