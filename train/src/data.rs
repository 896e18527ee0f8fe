//! Training data: poses uniform in the workspace cube, mapped through the
//! inverse kinematics to leg lengths (seed 000 §IV.A), seeded and split.

use crate::error::{Result, TrainError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use shoulder_core::{kinematics, Geometry, Pose};

/// One input/target pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Leg lengths l1..l4 (m), possibly with noise.
    pub lengths: [f64; 4],
    /// True angles (rad).
    pub theta: [f64; 3],
}

/// How to generate a data set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DataConfig {
    /// Total number of samples (all splits).
    pub samples: usize,
    /// Seed of the ChaCha8 generator: same seed, same data.
    pub seed: u64,
    /// Standard deviation of the Gaussian noise added to each length (m); 0
    /// for exact lengths.
    pub noise_std: f64,
    /// Fraction of the samples held out for validation.
    pub val_fraction: f64,
    /// Fraction of the samples held out for testing.
    pub test_fraction: f64,
    /// The angles are drawn from `[-box_scale limit, box_scale limit]^3`,
    /// `box_scale` in `[1, 1.5]`: above 1, the workspace's faces and corners
    /// are interior to the training domain (issue 16: a model trained on the
    /// workspace cube alone extrapolates at its corners).
    pub box_scale: f64,
    /// How the angles are drawn in the box.
    pub sampling: Sampling,
}

/// The distribution of each angle of a training pose in its box `[-b, b]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sampling {
    /// Uniform (the paper's).
    #[default]
    Uniform,
    /// The arcsine (Chebyshev) distribution `b sin(pi u / 2)`, `u` uniform in
    /// `[-1, 1]`: denser towards the faces, densest at the edges and
    /// corners, where a fit is worst (the weight under which least squares
    /// approaches a uniform, minimax-like error).
    Arcsine,
    /// Half and half: the even-numbered samples uniform, the odd ones
    /// arcsine (so every split holds both), the density `(u + a) / 2`: the
    /// interior as dense as half a uniform draw, the faces and corners
    /// denser than a uniform one (for structures, such as the PNN's
    /// composed polynomials, that the arcsine law alone starves inside).
    Mixed,
}

impl Sampling {
    /// `uniform` or `arcsine`.
    pub fn as_str(self) -> &'static str {
        match self {
            Sampling::Uniform => "uniform",
            Sampling::Arcsine => "arcsine",
            Sampling::Mixed => "mixed",
        }
    }
    /// The inverse of [`Sampling::as_str`].
    pub fn parse(s: &str) -> Option<Sampling> {
        match s {
            "uniform" => Some(Sampling::Uniform),
            "arcsine" => Some(Sampling::Arcsine),
            "mixed" => Some(Sampling::Mixed),
            _ => None,
        }
    }
}

impl Default for DataConfig {
    fn default() -> Self {
        DataConfig {
            samples: 3000,
            seed: 1,
            noise_std: 0.0,
            val_fraction: 0.15,
            test_fraction: 0.15,
            box_scale: 1.0,
            sampling: Sampling::Uniform,
        }
    }
}

/// A split data set.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Training samples.
    pub train: Vec<Sample>,
    /// Validation samples (reported; Bayesian regularisation needs no early
    /// stopping).
    pub val: Vec<Sample>,
    /// Test samples (never seen in training).
    pub test: Vec<Sample>,
}

/// The largest data set [`generate`] makes (the recipes use up to about
/// 15,000; 2,000,000 is some 200 MB).
pub const MAX_SAMPLES: usize = 2_000_000;

/// The largest [`DataConfig::box_scale`].
pub const MAX_BOX_SCALE: f64 = 1.5;

/// Generates a data set: angles uniform in `[-b limit, b limit]^3` (`b` the
/// box scale), lengths by
/// the IK, then noise; the first `train` samples train, the next validate,
/// the rest test.
///
/// At most [`MAX_SAMPLES`] samples (about 100 B each in memory).
pub fn generate(g: &Geometry<f64>, cfg: &DataConfig) -> Result<Dataset> {
    let fr_ok = |f: f64| f.is_finite() && (0.0..0.9).contains(&f);
    if !fr_ok(cfg.val_fraction)
        || !fr_ok(cfg.test_fraction)
        || cfg.val_fraction + cfg.test_fraction >= 0.9
    {
        return Err(TrainError::arg(
            "--split",
            "validation and test fractions must be in [0, 0.9) and sum below 0.9",
        ));
    }
    if !(cfg.noise_std.is_finite() && cfg.noise_std >= 0.0 && cfg.noise_std < 0.01) {
        return Err(TrainError::arg(
            "--noise",
            "length noise must be a standard deviation in [0, 0.01) m",
        ));
    }
    if !(cfg.box_scale.is_finite() && (1.0..=MAX_BOX_SCALE).contains(&cfg.box_scale)) {
        return Err(TrainError::arg(
            "--box",
            "the training box must be 1 to 1.5 times the workspace cube",
        ));
    }
    if cfg.samples > MAX_SAMPLES {
        return Err(TrainError::arg(
            "--samples",
            "at most 2000000 samples (the data set is held in memory)",
        ));
    }
    let n_val = (cfg.samples as f64 * cfg.val_fraction).round() as usize;
    let n_test = (cfg.samples as f64 * cfg.test_fraction).round() as usize;
    let n_train = cfg.samples.saturating_sub(n_val + n_test);
    if n_train < 10 {
        return Err(TrainError::arg(
            "--samples",
            "need at least 10 training samples",
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let noise = Normal::new(0.0, cfg.noise_std.max(f64::MIN_POSITIVE))
        .map_err(|e| TrainError::arg("--noise", e.to_string()))?;
    let lim = g.workspace_limit() * cfg.box_scale;
    let mut all = Vec::with_capacity(cfg.samples);
    for n in 0..cfg.samples {
        let arcsine = match cfg.sampling {
            Sampling::Uniform => false,
            Sampling::Arcsine => true,
            Sampling::Mixed => n % 2 == 1,
        };
        let mut draw = || {
            if arcsine {
                lim * (core::f64::consts::FRAC_PI_2 * uniform_closed(&mut rng, -1.0, 1.0)).sin()
            } else {
                uniform_closed(&mut rng, -lim, lim)
            }
        };
        let theta = [draw(), draw(), draw()];
        let mut lengths =
            kinematics::inverse_kinematics(g, &Pose::new(theta[0], theta[1], theta[2])).0;
        if cfg.noise_std > 0.0 {
            for l in &mut lengths {
                *l += noise.sample(&mut rng);
            }
        }
        all.push(Sample { lengths, theta });
    }
    let test = all.split_off(n_train + n_val);
    let val = all.split_off(n_train);
    Ok(Dataset {
        train: all,
        val,
        test,
    })
}

/// A uniform draw from `[low, high]` (`low < high`), defined here from the
/// generator's raw 64-bit output so that a data set depends only on its seed
/// and the ChaCha8 stream, not on how a `rand` release maps bits to floats
/// (rand 0.9 changed its closed-range formula by one ulp; this is the
/// formula of rand 0.8, which the published tables were made with): the top
/// 52 bits give `u` in `[0, 1 - 2^-52]`, scaled by the largest `s` with
/// `low + s (1 - 2^-52) <= high`.
pub fn uniform_closed(rng: &mut impl rand::RngCore, low: f64, high: f64) -> f64 {
    let max_u = 1.0 - f64::EPSILON;
    let mut scale = (high - low) / max_u;
    while scale * max_u + low > high {
        scale = f64::from_bits(scale.to_bits() - 1);
    }
    let one_to_two = f64::from_bits((rng.next_u64() >> 12) | 0x3FF0_0000_0000_0000);
    (one_to_two - 1.0) * scale + low
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_closed_is_uniform_and_inside_the_range() {
        // Independent truth: the moments of U(a, b) and its bounds; the raw
        // words are mapped by hand (the top 52 bits as a fraction).
        let (a, b) = (-0.5235987755982988, 0.5235987755982988);
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let mut raw = ChaCha8Rng::seed_from_u64(42);
        let n = 200_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..n {
            let x = uniform_closed(&mut rng, a, b);
            let u = (rand::RngCore::next_u64(&mut raw) >> 12) as f64 / (1u64 << 52) as f64;
            assert!((x - (a + u * (b - a))).abs() < 1e-15, "{x} vs {u}");
            assert!((a..=b).contains(&x));
            sum += x;
            sq += x * x;
        }
        let mean = sum / n as f64;
        let var = sq / n as f64 - mean * mean;
        // Standard error of the mean: sqrt(var / n) = 6.8e-4.
        assert!(mean.abs() < 4.0 * 6.8e-4, "mean {mean}");
        assert!(
            (var - (b - a) * (b - a) / 12.0).abs() < 2e-3,
            "variance {var}"
        );
        // Both ends are reachable: the largest word maps to `b` exactly.
        let top = f64::from_bits(u64::MAX >> 12 | 0x3FF0_0000_0000_0000) - 1.0;
        let s = (b - a) / (1.0 - f64::EPSILON);
        assert!(top * s + a <= b && top * s + a > b - 1e-15);
    }

    #[test]
    fn seeded_split_and_ik_consistent() {
        let g = Geometry::<f64>::default();
        let cfg = DataConfig {
            samples: 200,
            ..DataConfig::default()
        };
        let a = generate(&g, &cfg).unwrap();
        let b = generate(&g, &cfg).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.train.len() + a.val.len() + a.test.len(), 200);
        assert_eq!(a.val.len(), 30);
        let c = generate(&g, &DataConfig { seed: 2, ..cfg }).unwrap();
        assert_ne!(a.train[0], c.train[0]);
        // exact lengths: the closed-form FK recovers the angles
        for s in &a.test {
            let sol = shoulder_core::fk::closed_form(
                &g,
                &shoulder_core::LegLengths(s.lengths),
                &Default::default(),
            );
            for (x, y) in sol.pose.to_array().iter().zip(&s.theta) {
                assert!((x - y).abs() < 1e-9);
            }
        }
        assert!(generate(
            &g,
            &DataConfig {
                noise_std: -1.0,
                ..cfg
            }
        )
        .is_err());
        assert!(generate(&g, &DataConfig { samples: 5, ..cfg }).is_err());
    }

    /// The box and the arcsine draw against closed forms: every angle in
    /// `[-b lim, b lim]`, the variance of the arcsine law on `[-c, c]` is
    /// `c^2 / 2` (uniform: `c^2 / 3`), and `P(|x| > c sin(pi v / 2)) = 1 -
    /// v` (v = 0.8: 20 % beyond 0.95 c, against 5 % for a uniform draw);
    /// out-of-range scales are refused.
    #[test]
    fn box_and_arcsine_sampling_follow_their_laws() {
        let g = Geometry::<f64>::default();
        let cfg = DataConfig {
            samples: 30_000,
            seed: 8,
            box_scale: 1.2,
            sampling: Sampling::Arcsine,
            ..DataConfig::default()
        };
        let d = generate(&g, &cfg).unwrap();
        let c = 1.2 * g.workspace_limit();
        let (mut n, mut sq, mut outer) = (0.0, 0.0, 0.0);
        for s in d.train.iter().chain(&d.val).chain(&d.test) {
            for t in s.theta {
                assert!(t.abs() <= c, "{t} outside the box {c}");
                n += 1.0;
                sq += t * t;
                if t.abs() > c * (core::f64::consts::FRAC_PI_2 * 0.8).sin() {
                    outer += 1.0;
                }
            }
        }
        // 90,000 draws: the variance within 1 %, the tail fraction (0.2)
        // within 4 standard errors (sqrt(0.16 / 9e4) = 1.3e-3).
        assert!((sq / n / (c * c / 2.0) - 1.0).abs() < 0.01, "{}", sq / n);
        assert!((outer / n - 0.2).abs() < 5.3e-3, "{}", outer / n);
        for b in [0.99, 1.51, f64::NAN] {
            let bad = DataConfig {
                box_scale: b,
                ..cfg
            };
            assert!(generate(&g, &bad).is_err(), "box {b}");
        }
        assert_eq!(Sampling::parse("arcsine"), Some(Sampling::Arcsine));
        assert_eq!(
            Sampling::parse(Sampling::Uniform.as_str()),
            Some(Sampling::Uniform)
        );
        assert_eq!(Sampling::parse("gauss"), None);
    }

    /// The mixed law: variance `(1/3 + 1/2) c^2 / 2 = 5 c^2 / 12` and the
    /// fraction beyond `c sin(0.4 pi)` the mean of the two laws' (uniform
    /// `1 - sin(0.4 pi)` = 0.0489, arcsine 0.2), 90,000 draws, seed 9.
    #[test]
    fn mixed_sampling_is_half_uniform_half_arcsine() {
        let g = Geometry::<f64>::default();
        let cfg = DataConfig {
            samples: 30_000,
            seed: 9,
            sampling: Sampling::Mixed,
            ..DataConfig::default()
        };
        let d = generate(&g, &cfg).unwrap();
        let c = g.workspace_limit();
        let edge = c * (core::f64::consts::FRAC_PI_2 * 0.8).sin();
        let (mut n, mut sq, mut outer) = (0.0, 0.0, 0.0);
        for s in d.train.iter().chain(&d.val).chain(&d.test) {
            for t in s.theta {
                assert!(t.abs() <= c);
                n += 1.0;
                sq += t * t;
                outer += f64::from(u8::from(t.abs() > edge));
            }
        }
        let want_tail = 0.5 * (1.0 - (core::f64::consts::FRAC_PI_2 * 0.8).sin() + 0.2);
        assert!(
            (sq / n / (5.0 * c * c / 12.0) - 1.0).abs() < 0.01,
            "{}",
            sq / n
        );
        // standard error sqrt(0.125 * 0.875 / 9e4) = 1.1e-3
        assert!(
            (outer / n - want_tail).abs() < 4.5e-3,
            "{} vs {want_tail}",
            outer / n
        );
        assert_eq!(
            Sampling::parse(Sampling::Mixed.as_str()),
            Some(Sampling::Mixed)
        );
    }
}
