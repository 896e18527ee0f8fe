//! From a data configuration to a trained [`Model`]: normalisation, training,
//! bookkeeping.

use super::anfis_train::{self, AnfisConfig};
use super::data::{self, DataConfig, Dataset, Sample};
use super::metrics::ErrorStats;
use super::mlp_train::{self, MlpConfig, Problem};
use super::model::{Model, ScalingData, TrainingInfo};
use super::pnn_train::{self, PnnConfig};
use super::rbf_train::{self, RbfConfig};
use super::Progress;
use crate::error::{Result, TrainError};
use shoulder_core::Geometry;
use shoulder_params::GeometrySection;
use std::time::Instant;

/// Fraction of the half range an input may lie outside the training box
/// before it is flagged out of domain.
pub const DOMAIN_MARGIN: f64 = 0.05;

/// The scalings of a training set: inputs from the lengths' min/max, outputs
/// from the workspace limit.
pub fn scalings(train: &[Sample], workspace_limit: f64) -> Result<(ScalingData, ScalingData)> {
    let mut lo = [f64::INFINITY; 4];
    let mut hi = [f64::NEG_INFINITY; 4];
    for s in train {
        for i in 0..4 {
            lo[i] = lo[i].min(s.lengths[i]);
            hi[i] = hi[i].max(s.lengths[i]);
        }
    }
    let mut input = ScalingData {
        center: vec![0.0; 4],
        half_range: vec![0.0; 4],
    };
    for i in 0..4 {
        input.center[i] = 0.5 * (lo[i] + hi[i]);
        input.half_range[i] = 0.5 * (hi[i] - lo[i]);
        if !(input.half_range[i] > 0.0 && input.half_range[i].is_finite()) {
            return Err(TrainError::Training(
                "training lengths have no spread; need more samples".into(),
            ));
        }
    }
    let output = ScalingData {
        center: vec![0.0; 3],
        half_range: vec![workspace_limit; 3],
    };
    Ok((input, output))
}

/// Normalised inputs and targets.
pub fn problem(samples: &[Sample], input: &ScalingData, output: &ScalingData) -> Problem {
    let mut p = Problem {
        x: Vec::with_capacity(samples.len()),
        y: Vec::with_capacity(samples.len()),
    };
    for s in samples {
        let x = input.normalize(&s.lengths);
        let y = output.normalize(&s.theta);
        p.x.push([x[0], x[1], x[2], x[3]]);
        p.y.push([y[0], y[1], y[2]]);
    }
    p
}

/// Which learner, with its settings.
#[derive(Debug, Clone, PartialEq)]
pub enum Learner {
    /// MLP by LM + Bayesian regularisation.
    Mlp(MlpConfig),
    /// RBF by OLS; with several spreads, the one with the lowest validation
    /// MSE is kept (Table II's spread sweep).
    Rbf {
        /// Settings (its `spread` is overridden by `spreads`).
        config: RbfConfig,
        /// Spreads to try (normalised units).
        spreads: Vec<f64>,
    },
    /// PNN (GMDH) per angle.
    Pnn(PnnConfig),
    /// ANFIS per angle, Jang's hybrid rule.
    Anfis(AnfisConfig),
}

/// The data configuration that regenerates a model's data set (and so its
/// test set).
pub fn data_config_of(model: &Model) -> DataConfig {
    let t = &model.training;
    DataConfig {
        samples: t.samples.iter().sum(),
        seed: t.seed,
        noise_std: t.noise_std,
        val_fraction: t.split[0],
        test_fraction: t.split[1],
        box_scale: t.box_scale.unwrap_or(1.0),
        sampling: t
            .sampling
            .as_deref()
            .and_then(data::Sampling::parse)
            .unwrap_or_default(),
    }
}

/// A trained model with its data set and test statistics.
#[derive(Debug, Clone)]
pub struct Fitted {
    /// The model.
    pub model: Model,
    /// The data it was trained and tested on.
    pub data: Dataset,
    /// Statistics on the test set.
    pub test: ErrorStats,
}

fn pairs(s: &[Sample]) -> impl Iterator<Item = ([f64; 4], [f64; 3])> + '_ {
    s.iter().map(|s| (s.lengths, s.theta))
}

/// Generates the data and trains a model. `progress` receives MSEs in rad^2
/// for the MLP and the unexplained energy fraction for the RBF.
pub fn fit(
    geometry: &GeometrySection,
    data_cfg: &DataConfig,
    learner: &Learner,
    progress: &mut dyn FnMut(Progress),
) -> Result<Fitted> {
    let g = Geometry::<f64>::new(&geometry.to_core()).map_err(|e| {
        shoulder_params::ParamsError::Value {
            path: "<params>".into(),
            message: format!("[geometry] {e}"),
        }
    })?;
    let data = data::generate(&g, data_cfg)?;
    let limit = geometry.workspace_limit;
    let (input, output) = scalings(&data.train, limit)?;
    let train = problem(&data.train, &input, &output);
    let val = problem(&data.val, &input, &output);
    let h2 = limit * limit;
    let start = Instant::now();
    let mut model = Model {
        input,
        output,
        domain_margin: DOMAIN_MARGIN,
        output_limit: limit * (1.0 + DOMAIN_MARGIN),
        network: super::model::Network::Rbf {
            spread: 1.0,
            centres: vec![],
            weights: vec![],
            linear: vec![],
            bias: vec![],
        },
        geometry: *geometry,
        training: TrainingInfo {
            seed: data_cfg.seed,
            samples: [data.train.len(), data.val.len(), data.test.len()],
            noise_std: data_cfg.noise_std,
            split: [data_cfg.val_fraction, data_cfg.test_fraction],
            box_scale: (data_cfg.box_scale != 1.0).then_some(data_cfg.box_scale),
            sampling: (data_cfg.sampling != data::Sampling::Uniform)
                .then(|| data_cfg.sampling.as_str().to_string()),
            ..TrainingInfo::default()
        },
    };
    match learner {
        Learner::Mlp(cfg) => {
            let (net, rep) = mlp_train::train(cfg, &train, &val, &mut |p| {
                progress(Progress {
                    train_mse: p.train_mse * h2,
                    val_mse: p.val_mse * h2,
                    ..p
                })
            })?;
            model.network = net;
            model.training.steps = rep.epochs;
            model.training.gamma = Some(rep.gamma);
            model.training.alpha = Some(rep.alpha);
            model.training.beta = Some(rep.beta);
            model.training.notes = format!(
                "LM + Bayesian regularisation, {} epochs (stop: {}), hidden {:?}, {}, seed {}",
                rep.epochs,
                rep.stop,
                cfg.hidden,
                cfg.activation.to_core().as_str(),
                cfg.seed
            );
        }
        Learner::Rbf { config, spreads } => {
            if spreads.is_empty() {
                return Err(TrainError::arg("--spread", "give at least one spread"));
            }
            let mut best: Option<(f64, super::model::Network, f64)> = None;
            for &spread in spreads {
                let cfg = RbfConfig { spread, ..*config };
                let net = rbf_train::train(&cfg, &train, progress)?;
                model.network = net.clone();
                let v = ErrorStats::of_model(&model, pairs(&data.val)).all.mse;
                log::info!("rbf spread {spread}: validation mse {v:.3e}");
                if best.as_ref().is_none_or(|b| v < b.0) {
                    best = Some((v, net, spread));
                }
            }
            if let Some((_, net, spread)) = best {
                model.network = net;
                let c = model.parameter_count();
                model.training.steps = match &model.network {
                    super::model::Network::Rbf { centres, .. } => centres.len(),
                    _ => 0,
                };
                model.training.notes = format!(
                    "OLS forward selection (Chen et al. 1991), spread {spread} of {spreads:?}, {} centres, {c} parameters",
                    model.training.steps
                );
            }
        }
        Learner::Pnn(cfg) => {
            let mut nets = Vec::new();
            let mut grown = Vec::new();
            let features = pnn_train::features(cfg.inputs, geometry, &model.input, &train);
            // The three angles' networks are independent: one thread each.
            let trained: Vec<Option<pnn_train::TrainedPnn>> = std::thread::scope(|s| {
                let handles: Vec<_> = (0..3)
                    .map(|k| {
                        let (train, val, features) = (&train, &val, &features);
                        s.spawn(move || pnn_train::train_one(train, val, k, cfg, features))
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().ok()).collect()
            });
            for (k, net) in trained.into_iter().enumerate() {
                let net = net.ok_or_else(|| {
                    TrainError::Training(format!("PNN of angle {k}: the training thread failed"))
                })?;
                if net.nodes.is_empty() {
                    return Err(TrainError::Training(format!(
                        "PNN of angle {k}: no partial description could be fitted"
                    )));
                }
                progress(Progress {
                    step: k + 1,
                    total: 3,
                    train_mse: net.train_mse * h2,
                    val_mse: net.val_mse * h2,
                });
                grown.push(net.layers_grown);
                nets.push(
                    net.nodes
                        .iter()
                        .map(super::model::PnnNodeData::from_core)
                        .collect(),
                );
            }
            model.network = super::model::Network::Pnn {
                schedule: cfg.schedule.as_str().to_string(),
                nets,
                features: features
                    .iter()
                    .map(super::model::PnnFeatureData::from_core)
                    .collect(),
            };
            model.training.steps = grown.iter().copied().max().unwrap_or(0);
            model.training.notes = format!(
                "GMDH PNN ({}), numl {}, rempd {}, inputs {}, layers grown {grown:?}, network inputs visible to every layer",
                cfg.schedule.as_str(),
                cfg.layers,
                cfg.keep,
                cfg.inputs.as_str()
            );
            if cfg.ridge != super::pnn_train::PNN_RIDGE_WHISPER {
                model.training.notes += &format!(", ridge {:e}", cfg.ridge);
            }
        }
        Learner::Anfis(cfg) => {
            let nets = anfis_train::train(&train, &val, cfg).ok_or_else(|| {
                TrainError::Training("ANFIS: the least-squares step failed".into())
            })?;
            for (k, n) in nets.iter().enumerate() {
                for (e, r) in n.curve.iter().enumerate() {
                    log::info!(
                        "anfis angle {k} epoch {e}: train mse {:.3e} val mse {:.3e} step {:.4}",
                        r.train_mse * h2,
                        r.val_mse * h2,
                        r.step
                    );
                }
                let last = n.curve.last().copied();
                progress(Progress {
                    step: k + 1,
                    total: 3,
                    train_mse: last.map_or(f64::NAN, |r| r.train_mse * h2),
                    val_mse: last.map_or(f64::NAN, |r| r.val_mse * h2),
                });
            }
            model.network = super::model::Network::Anfis {
                nets: nets
                    .iter()
                    .map(|n| super::model::AnfisData::from_core(&n.net))
                    .collect(),
            };
            model.training.steps = cfg.epochs;
            model.training.notes = format!(
                "ANFIS hybrid (LSE + GD, Jang step rule), {} epochs, best epochs {:?}",
                cfg.epochs,
                nets.iter().map(|n| n.best_epoch).collect::<Vec<_>>()
            );
        }
    }
    model.training.train_time_s = start.elapsed().as_secs_f64();
    model.training.train_mse = ErrorStats::of_model(&model, pairs(&data.train)).all.mse;
    model.training.val_mse = if data.val.is_empty() {
        f64::NAN
    } else {
        ErrorStats::of_model(&model, pairs(&data.val)).all.mse
    };
    model.validate()?;
    let test = ErrorStats::of_model(&model, pairs(&data.test));
    Ok(Fitted { model, data, test })
}
