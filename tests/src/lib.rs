//! Shared helpers of the integration tests: seeded pose sampling and noise;
//! the dynamics' energy-based truth (`lagrange`).

pub mod candump;
pub mod dbc;
pub mod lagrange;
pub mod python;
#[cfg(feature = "vcan_tests")]
pub mod vcan;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shoulder_core::{Geometry, Pose};

/// A seeded random generator, so every test run sees the same poses.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A pose uniform in the workspace cube of `g`, scaled by `fraction` (1.0 for
/// the whole cube).
pub fn random_pose(rng: &mut impl Rng, g: &Geometry<f64>, fraction: f64) -> Pose<f64> {
    let lim = g.workspace_limit() * fraction;
    Pose::new(
        rng.random_range(-lim..=lim),
        rng.random_range(-lim..=lim),
        rng.random_range(-lim..=lim),
    )
}
