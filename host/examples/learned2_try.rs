use shoulder_core::learned::pnn::eval_nodes;
use shoulder_core::learned::Network;
use shoulder_core::{kinematics, Geometry};
use shoulder_host::learned::{anfis_train, data, fit, pnn_train, trajectory};
use std::time::Instant;

fn main() {
    let which = std::env::args().nth(1).unwrap_or_default();
    let g = Geometry::<f64>::default();
    let traj = trajectory::builtin();
    if which == "anfis" {
        let n: usize = std::env::args()
            .nth(2)
            .and_then(|s| s.parse().ok())
            .unwrap_or(1500);
        let epochs: usize = std::env::args()
            .nth(3)
            .and_then(|s| s.parse().ok())
            .unwrap_or(40);
        let cfg = data::DataConfig {
            samples: n * 10 / 7,
            seed: 1,
            noise_std: 0.0,
            val_fraction: 0.15,
            test_fraction: 0.15,
        };
        let d = data::generate(&g, &cfg).unwrap();
        let (i, o) = fit::scalings(&d.train, g.workspace_limit()).unwrap();
        let tr = fit::problem(&d.train, &i, &o);
        let va = fit::problem(&d.val, &i, &o);
        let t0 = Instant::now();
        let nets =
            anfis_train::train(&tr, &va, &anfis_train::AnfisConfig { epochs, step: 0.01 }).unwrap();
        println!(
            "anfis train {} samples {:.2}s",
            tr.x.len(),
            t0.elapsed().as_secs_f64()
        );
        for (k, n) in nets.iter().enumerate() {
            println!(
                "angle {k}: best epoch {} curve {:?}",
                n.best_epoch,
                n.curve
                    .iter()
                    .map(|c| (c.train_mse.sqrt() * 0.5236, c.val_mse.sqrt() * 0.5236))
                    .collect::<Vec<_>>()
                    .iter()
                    .step_by(5)
                    .collect::<Vec<_>>()
            );
            let maxc = n
                .net
                .linear
                .iter()
                .flatten()
                .chain(n.net.constant.iter())
                .fold(0.0f64, |m, v| m.max(v.abs()));
            println!("  max |consequent| {maxc:.3e}");
        }
        let fk = shoulder_core::learned::anfis::AnfisFk {
            angles: [nets[0].net, nets[1].net, nets[2].net],
        };
        let mut emax = [0.0f64; 3];
        for p in &traj {
            let l = kinematics::inverse_kinematics(
                &g,
                &shoulder_core::Pose::new(p.theta[0], p.theta[1], p.theta[2]),
            );
            let x = i.normalize(&l.0);
            let y = fk.evaluate(&[x[0], x[1], x[2], x[3]]);
            for k in 0..3 {
                emax[k] = emax[k].max((y[k] * 0.5235987755982988 - p.theta[k]).abs());
            }
        }
        println!("trajectory Emax {emax:?}");
    } else {
        let n: usize = std::env::args()
            .nth(2)
            .and_then(|s| s.parse().ok())
            .unwrap_or(15000);
        let layers: usize = std::env::args()
            .nth(3)
            .and_then(|s| s.parse().ok())
            .unwrap_or(10);
        let keep: usize = std::env::args()
            .nth(4)
            .and_then(|s| s.parse().ok())
            .unwrap_or(14);
        let cfg = data::DataConfig {
            samples: n,
            seed: 1,
            noise_std: 0.0,
            val_fraction: 0.2,
            test_fraction: 0.1,
        };
        let d = data::generate(&g, &cfg).unwrap();
        let (i, o) = fit::scalings(&d.train, g.workspace_limit()).unwrap();
        let tr = fit::problem(&d.train, &i, &o);
        let va = fit::problem(&d.val, &i, &o);
        for sched in [
            pnn_train::PdSchedule::Bilinear,
            pnn_train::PdSchedule::Biquadratic,
            pnn_train::PdSchedule::Bicubic,
            pnn_train::PdSchedule::BiquadraticToBicubic,
        ] {
            let t0 = Instant::now();
            let nets: Vec<_> = (0..3)
                .map(|k| {
                    pnn_train::train_one(
                        &tr,
                        &va,
                        k,
                        &pnn_train::PnnConfig {
                            schedule: sched,
                            layers,
                            keep,
                        },
                    )
                })
                .collect();
            let dt = t0.elapsed().as_secs_f64();
            let mut emax = [0.0f64; 3];
            for p in &traj {
                let l = kinematics::inverse_kinematics(
                    &g,
                    &shoulder_core::Pose::new(p.theta[0], p.theta[1], p.theta[2]),
                );
                let x = i.normalize(&l.0);
                for k in 0..3 {
                    let mut s = vec![0.0; nets[k].nodes.len()];
                    let y = eval_nodes(&nets[k].nodes, &[x[0], x[1], x[2], x[3]], &mut s);
                    emax[k] = emax[k].max((y * 0.5235987755982988 - p.theta[k]).abs());
                }
            }
            println!(
                "{:>24} {dt:.2}s layers {:?} nodes {:?} train mse(rad2) {:?} traj Emax {emax:?}",
                sched.as_str(),
                nets.iter().map(|n| n.layers_grown).collect::<Vec<_>>(),
                nets.iter().map(|n| n.nodes.len()).collect::<Vec<_>>(),
                nets.iter()
                    .map(|n| format!("{:.1e}", n.train_mse * 0.274))
                    .collect::<Vec<_>>()
            );
        }
    }
}
