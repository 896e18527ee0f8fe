//! Error statistics per angle (seed 000 Table V): Emax, SSE, MSE, MAE.

use super::model::Model;
use serde::Serialize;
use shoulder_core::learned::LearnedStatus;

/// Statistics of the errors of one angle (rad, rad^2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct AngleStats {
    /// Largest absolute error (rad).
    pub emax: f64,
    /// Sum of squared errors (rad^2).
    pub sse: f64,
    /// Mean squared error (rad^2).
    pub mse: f64,
    /// Mean absolute error (rad).
    pub mae: f64,
}

/// Statistics over a set of samples.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct ErrorStats {
    /// Number of samples.
    pub samples: usize,
    /// theta_x, theta_y, theta_z.
    pub per_angle: [AngleStats; 3],
    /// The three angles pooled (MSE and MAE over all 3n errors, SSE summed,
    /// Emax the worst), comparable to Tables I and II.
    pub all: AngleStats,
    /// Samples the model flagged out of its training domain.
    pub out_of_domain: usize,
}

impl ErrorStats {
    /// Statistics of `model` on `(lengths, true angles)` pairs.
    pub fn of_model(model: &Model, data: impl IntoIterator<Item = ([f64; 4], [f64; 3])>) -> Self {
        let mut s = ErrorStats::default();
        for (l, theta) in data {
            let (est, status) = model.predict(&l);
            if status != LearnedStatus::Ok {
                s.out_of_domain += 1;
            }
            s.samples += 1;
            for k in 0..3 {
                let e = (est[k] - theta[k]).abs();
                let a = &mut s.per_angle[k];
                a.emax = a.emax.max(e);
                a.sse += e * e;
                a.mae += e;
            }
        }
        let n = s.samples.max(1) as f64;
        let mut all = AngleStats::default();
        for a in &mut s.per_angle {
            all.emax = all.emax.max(a.emax);
            all.sse += a.sse;
            all.mae += a.mae;
            a.mse = a.sse / n;
            a.mae /= n;
        }
        all.mse = all.sse / (3.0 * n);
        all.mae /= 3.0 * n;
        s.all = all;
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{LayerData, Network, ScalingData};

    #[test]
    fn statistics_of_a_constant_model() {
        // A network that always outputs (0.1, -0.2, 0) rad.
        let zero = |r: usize, c: usize| vec![vec![0.0; c]; r];
        let model = Model {
            input: ScalingData {
                center: vec![0.0; 4],
                half_range: vec![1.0; 4],
            },
            output: ScalingData {
                center: vec![0.0; 3],
                half_range: vec![1.0; 3],
            },
            domain_margin: 0.0,
            output_limit: 1.0,
            network: Network::Mlp {
                activation: crate::model::ActivationKind::Tanh,
                layers: vec![
                    LayerData {
                        weights: zero(1, 4),
                        bias: vec![0.0],
                    },
                    LayerData {
                        weights: zero(3, 1),
                        bias: vec![0.1, -0.2, 0.0],
                    },
                ],
            },
            geometry: Default::default(),
            training: Default::default(),
        };
        let data = vec![
            ([0.0; 4], [0.0, 0.0, 0.0]),
            ([0.5; 4], [0.3, -0.2, 0.1]),
            ([2.0; 4], [0.1, 0.0, -0.1]),
        ];
        let s = ErrorStats::of_model(&model, data);
        assert_eq!(s.samples, 3);
        assert_eq!(s.out_of_domain, 1);
        let x = s.per_angle[0];
        assert!((x.emax - 0.2).abs() < 1e-15);
        assert!((x.sse - (0.01 + 0.04)).abs() < 1e-15);
        assert!((x.mse - 0.05 / 3.0).abs() < 1e-15);
        assert!((x.mae - 0.3 / 3.0).abs() < 1e-15);
        assert!((s.all.sse - (0.05 + 0.08 + 0.02)).abs() < 1e-15);
    }
}
