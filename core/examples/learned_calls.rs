//! Runs `N` learned-FK calls of one exported model, for instruction counts:
//!
//! ```text
//! cargo build --release -p shoulder-core --example learned_calls
//! valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.out \
//!     target/release/examples/learned_calls mlp2 100000
//! ```
//! Instructions per call = (total for N calls - total for 0 calls) / N.

use shoulder_core::trajectory::samples::{fk_eval_sample, FK_EVAL_POINTS};
use shoulder_core::{kinematics, Geometry, LegLengths};

#[rustfmt::skip]
#[path = "../benches/models/mlp2_12_15.rs"]
mod mlp2;
#[rustfmt::skip]
#[path = "../benches/models/mlp1_34.rs"]
mod mlp1;
#[rustfmt::skip]
#[path = "../benches/models/rbf.rs"]
mod rbf;
#[rustfmt::skip]
#[path = "../benches/models/rbf150.rs"]
mod rbf150;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map(String::as_str).unwrap_or("mlp2");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let g = Geometry::<f32>::default();
    let ls: Vec<LegLengths<f32>> = (0..FK_EVAL_POINTS)
        .map(|k| kinematics::inverse_kinematics(&g, &fk_eval_sample::<f32>(k).1))
        .collect();
    let mut acc = 0.0f32;
    for i in 0..n {
        let l = std::hint::black_box(&ls[i % ls.len()]);
        let e = match which {
            "mlp1" => mlp1::MODEL.infer(l),
            "rbf" => rbf::MODEL.infer(l),
            "rbf150" => rbf150::MODEL.infer(l),
            _ => mlp2::MODEL.infer(l),
        };
        acc += e.pose.theta_x;
    }
    println!("{which}: {n} calls, checksum {acc}");
}
