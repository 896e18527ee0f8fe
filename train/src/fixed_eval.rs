//! `host fk eval --fixed-point`: the integer-only path of a model beside its
//! f32 path, both against the true angles of the trajectory, on lengths
//! rounded to the LVDT's micrometre.

use crate::error::{Result, TrainError};
use crate::model::{Model, Network};
use crate::trajectory::TrajectoryPoint;
use shoulder_core::learned::fixed::{FixedLearnedFk, FixedNetwork};
use shoulder_core::learned::fixed_anfis;
use shoulder_core::learned::fixed_mlp_n::FixedMlpN;
use shoulder_core::learned::{LearnedFk, Network as CoreNetwork};
use shoulder_core::{kinematics, Geometry, LegLengths, Pose};

/// Per-angle worst errors (rad) of the f32 and the integer path, and the
/// integer path's fraction bits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedReport {
    /// Worst |f32 - truth| per angle.
    pub emax_f32: [f64; 3],
    /// Worst |fixed - truth| per angle.
    pub emax_fixed: [f64; 3],
    /// Fraction bits chosen by the quantiser.
    pub frac: u32,
}

fn measure<N: CoreNetwork<f32, 4, 3>, F: FixedNetwork>(
    g: &Geometry<f64>,
    traj: &[TrajectoryPoint],
    f32_model: &LearnedFk<f32, N>,
    fixed: &FixedLearnedFk<F>,
) -> FixedReport {
    let mut r = FixedReport {
        emax_f32: [0.0; 3],
        emax_fixed: [0.0; 3],
        frac: fixed.network.frac(),
    };
    for p in traj {
        let l = kinematics::inverse_kinematics(g, &Pose::new(p.theta[0], p.theta[1], p.theta[2])).0;
        let um = l.map(|v| (v * 1e6).round() as i32);
        let a = f32_model.infer(&LegLengths(um.map(|v| (v as f64 * 1e-6) as f32)));
        let b = fixed.infer(&um);
        for k in 0..3 {
            r.emax_f32[k] = r.emax_f32[k].max((a.pose.to_array()[k] as f64 - p.theta[k]).abs());
            r.emax_fixed[k] =
                r.emax_fixed[k].max((b.theta_urad[k] as f64 * 1e-6 - p.theta[k]).abs());
        }
    }
    r
}

/// Widest hidden layer the command line's integer MLP takes.
pub const FIXED_MLP_CAP: usize = 64;

/// The integer path of an MLP model (any shape up to [`FIXED_MLP_CAP`]
/// units per hidden layer), range-proved; boxed (the capacity's arrays
/// are 17 kB).
pub fn fixed_mlp(model: &Model) -> Result<Box<FixedLearnedFk<FixedMlpN<FIXED_MLP_CAP>>>> {
    let Network::Mlp { activation, layers } = &model.network else {
        return Err(TrainError::Training(format!(
            "`{}` is not an MLP",
            model.describe()
        )));
    };
    let sizes = model.hidden_sizes();
    if sizes.iter().any(|&h| h > FIXED_MLP_CAP) {
        return Err(TrainError::Training(format!(
            "integer path: hidden layers of at most {FIXED_MLP_CAP} units (the model has {sizes:?})"
        )));
    }
    let hidden = [sizes[0], sizes.get(1).copied().unwrap_or(0)];
    let fail = |e| TrainError::Training(format!("integer path: the model does not fit: {e:?}"));
    let net = FixedMlpN::quantize(
        activation.to_core(),
        hidden,
        1.0 + model.domain_margin,
        |l, j, i| match i {
            Some(i) => layers[l].weights[j][i],
            None => layers[l].bias[j],
        },
    )
    .map_err(fail)?;
    let scalings = model.core_scalings::<f64>();
    let fixed =
        shoulder_core::learned::fixed::quantize::with_scalings(&scalings, net).map_err(fail)?;
    Ok(Box::new(fixed))
}

/// The integer path of `model` on `traj` (ANFIS and MLP models).
pub fn fixed_point_report(
    model: &Model,
    g: &Geometry<f64>,
    traj: &[TrajectoryPoint],
) -> Result<FixedReport> {
    match &model.network {
        Network::Anfis { .. } => {
            let f32_model = model.to_core_anfis::<f32>()?;
            let f64_model = model.to_core_anfis::<f64>()?;
            let fixed = fixed_anfis::quantize::anfis(&f64_model).map_err(|e| {
                TrainError::Training(format!("integer path: the model does not fit: {e:?}"))
            })?;
            Ok(measure(g, traj, &f32_model, &fixed))
        }
        Network::Mlp { .. } => {
            let fixed = fixed_mlp(model)?;
            let f32_model = model.to_core_mlp_any::<f32>()?;
            Ok(measure(g, traj, &f32_model, &*fixed))
        }
        _ => Err(TrainError::arg(
            "--fixed-point",
            format!(
                "the integer path exists for MLP and ANFIS models, not `{}`",
                model.describe()
            ),
        )),
    }
}
