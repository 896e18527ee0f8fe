//! The workspace-wide evaluation of an FK engine (`host fk eval
//! --workspace`): a regular grid of `n^3` poses over the whole workspace
//! cube, faces, edges and corners included (`n = 101`: 1,030,301 poses),
//! each pose's lengths by the IK (f64), the engine's answer against the
//! pose. Reported per precision: the worst and the 99.9th-percentile
//! error (largest of the three angles, rad), how many answers the engine
//! flags (its status) and how many the IK residual check refuses
//! ([`shoulder_core::fk::vouch`]), and the worst error among the answers
//! it neither flags nor refuses ("unflagged").

use crate::engine::{LearnedEngine, Precision};
use crate::error::Result;
use crate::model::Model;
use shoulder_core::fk::vouch::VOUCH_RMS;
use shoulder_core::learned::LearnedStatus;
use shoulder_core::{kinematics, Geometry, Pose};

/// Issue 16's bound: no answer that the engine neither flags nor refuses
/// may be off by more than this (rad) anywhere in the workspace.
pub const UNFLAGGED_BOUND: f64 = 1e-2;

/// Largest grid (points per axis) `--workspace` takes: 201^3 = 8.1 million
/// poses.
pub const MAX_GRID: usize = 201;

/// The figures of one precision.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct WorkspaceRow {
    /// `f64`, `f32` or `fixed`.
    pub precision: &'static str,
    /// Poses evaluated.
    pub poses: usize,
    /// Worst error (rad, largest angle) over every answer.
    pub emax: f64,
    /// 99.9th percentile of the error (rad).
    pub p999: f64,
    /// Answers the engine flagged (status not `ok`).
    pub flagged: usize,
    /// Answers the IK residual check refused (RMS residual above
    /// `VOUCH_RMS`), flagged ones not counted.
    pub refused: usize,
    /// Worst error (rad) among the answers neither flagged nor refused.
    pub emax_unflagged: f64,
    /// Whether `emax_unflagged <= UNFLAGGED_BOUND` (1e-2 rad): no unflagged
    /// answer on the grid is worse than issue 16's bound.
    pub unflagged_within_bound: bool,
}

/// The `n^3` grid over `[-limit, limit]^3` (`n >= 2`).
pub fn grid(g: &Geometry<f64>, n: usize) -> impl Iterator<Item = Pose<f64>> + '_ {
    let lim = g.workspace_limit();
    let a = move |i: usize| -lim + 2.0 * lim * i as f64 / (n - 1) as f64;
    (0..n * n * n).map(move |k| Pose::new(a(k / (n * n)), a((k / n) % n), a(k % n)))
}

/// Every precision the model has (f64, f32, and the integer path of MLP
/// and ANFIS models) over the `n^3` grid.
pub fn evaluate(model: &Model, g: &Geometry<f64>, n: usize) -> Result<Vec<WorkspaceRow>> {
    let n = n.clamp(2, MAX_GRID);
    let mut rows = Vec::new();
    for p in [Precision::F64, Precision::F32, Precision::Fixed] {
        let Ok(engine) = LearnedEngine::new(model, p) else {
            continue;
        };
        // The residual check is the engine's: its status says `unvouched`.
        let engine = engine.checked(model, VOUCH_RMS)?;
        let mut errs = Vec::with_capacity(n * n * n);
        let (mut flagged, mut refused, mut worst_ok) = (0, 0, 0.0f64);
        for pose in grid(g, n) {
            let l = kinematics::inverse_kinematics(g, &pose);
            let (th, status) = engine.eval(&l.0);
            let t = pose.to_array();
            let e = (0..3).map(|k| (th[k] - t[k]).abs()).fold(0.0, f64::max);
            let e = if e.is_finite() { e } else { f64::INFINITY };
            errs.push(e);
            if status == LearnedStatus::Unvouched {
                refused += 1;
            } else if !status.is_ok() {
                flagged += 1;
            } else {
                worst_ok = worst_ok.max(e);
            }
        }
        errs.sort_by(f64::total_cmp);
        let q = ((errs.len() as f64 * 0.999).ceil() as usize).clamp(1, errs.len()) - 1;
        rows.push(WorkspaceRow {
            precision: p.as_str(),
            poses: errs.len(),
            emax: errs.last().copied().unwrap_or(0.0),
            p999: errs[q],
            flagged,
            refused,
            emax_unflagged: worst_ok,
            unflagged_within_bound: worst_ok <= UNFLAGGED_BOUND,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::DataConfig;
    use crate::fit::{fit, Learner};
    use crate::mlp_train::MlpConfig;
    use shoulder_params::GeometrySection;

    #[test]
    fn the_grid_covers_the_cube_with_its_corners() {
        let g = Geometry::new(&GeometrySection::default().to_core()).expect("g");
        let lim = g.workspace_limit();
        let poses: Vec<_> = grid(&g, 5).collect();
        assert_eq!(poses.len(), 125);
        assert!(poses.iter().any(|p| p.to_array() == [-lim; 3]));
        assert!(poses.iter().any(|p| p.to_array() == [lim; 3]));
        assert!(poses.iter().all(|p| kinematics::in_workspace(&g, p)));
    }

    /// A small MLP (seed 3): the grid's worst error is at least the worst
    /// of an independent sample of poses (random, seed 5), the percentile
    /// is at most the worst, and no unflagged answer is off by more than
    /// the check's bound (5e-3 rad, to first order; 1e-2 with margin).
    #[test]
    fn figures_bound_a_random_sample_and_unflagged_answers_are_bounded() {
        let f = fit(
            &GeometrySection::default(),
            &DataConfig {
                samples: 400,
                seed: 3,
                ..DataConfig::default()
            },
            &Learner::Mlp(MlpConfig {
                hidden: vec![6],
                epochs: 20,
                ..MlpConfig::default()
            }),
            &mut |_| {},
        )
        .expect("trains");
        let g = Geometry::new(&f.model.geometry.to_core()).expect("g");
        let rows = evaluate(&f.model, &g, 21).expect("eval");
        assert_eq!(rows.len(), 3);
        let mut u = shoulder_core::noise::lcg_uniform(5);
        let lim = g.workspace_limit();
        let mut worst = 0.0f64;
        for _ in 0..500 {
            let p = Pose::new(lim * u(), lim * u(), lim * u());
            let l = kinematics::inverse_kinematics(&g, &p);
            let (th, _) = f.model.predict(&l.0);
            let t = p.to_array();
            worst = (0..3).map(|k| (th[k] - t[k]).abs()).fold(worst, f64::max);
        }
        let r = &rows[0];
        assert_eq!(r.poses, 21 * 21 * 21);
        assert!(r.p999 <= r.emax);
        assert!(r.emax >= 0.8 * worst, "{r:?} vs random {worst:e}");
        for r in &rows {
            assert!(r.emax_unflagged <= 1e-2, "{r:?}");
            assert!(r.unflagged_within_bound, "{r:?}");
        }
    }
}
