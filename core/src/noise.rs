//! A small, seeded, `no_std` random generator for sensor noise:
//! xoshiro128++ seeded through SplitMix64, Gaussian samples by Box-Muller.
//!
//! Not cryptographic; chosen because it is tiny, fast on a 32-bit MCU and
//! gives the same stream on every platform for a given seed.
//!
//! [`lcg_uniform`] is the reproducible uniform stream of the unit tests of
//! every crate (inputs spread over a range, not noise).

/// xoshiro128++ generator (Blackman and Vigna).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NoiseRng {
    s: [u32; 4],
    /// A second Box-Muller sample kept for the next call.
    spare: Option<u64>,
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl NoiseRng {
    /// A generator whose stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        let mut st = seed;
        let a = splitmix64(&mut st);
        let b = splitmix64(&mut st);
        let mut s = [a as u32, (a >> 32) as u32, b as u32, (b >> 32) as u32];
        if s == [0; 4] {
            s[0] = 1;
        }
        NoiseRng { s, spare: None }
    }

    /// The next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(7).wrapping_add(s[0]);
        let t = s[1] << 9;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(11);
        result
    }

    /// Uniform in the open interval (0, 1), 53 bits.
    pub fn uniform(&mut self) -> f64 {
        let hi = (self.next_u32() >> 5) as u64; // 27 bits
        let lo = (self.next_u32() >> 6) as u64; // 26 bits
        ((hi << 26 | lo) as f64 + 0.5) / 9_007_199_254_740_992.0
    }

    /// A standard normal sample (mean 0, standard deviation 1).
    pub fn gaussian(&mut self) -> f64 {
        if let Some(bits) = self.spare.take() {
            return f64::from_bits(bits);
        }
        let u1 = self.uniform();
        let u2 = self.uniform();
        let r = libm::sqrt(-2.0 * libm::log(u1));
        let (s, c) = libm::sincos(2.0 * core::f64::consts::PI * u2);
        self.spare = Some((r * s).to_bits());
        r * c
    }
}

/// Reproducible uniform numbers in [-1, 1): a 64-bit LCG (Knuth's MMIX
/// constants), the top 53 bits scaled. The same stream for a given seed on
/// every platform; the unit tests of the core and of the trainers draw
/// their inputs from it (their figures depend on the stream: do not change
/// it).
pub fn lcg_uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_moments() {
        let mut rng = NoiseRng::new(7);
        let n = 100_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = rng.gaussian();
            s1 += x;
            s2 += x * x;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.02, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
    }

    #[test]
    fn same_seed_same_stream() {
        let mut a = NoiseRng::new(42);
        let mut b = NoiseRng::new(42);
        let mut c = NoiseRng::new(43);
        let xa: [u32; 4] = core::array::from_fn(|_| a.next_u32());
        let xb: [u32; 4] = core::array::from_fn(|_| b.next_u32());
        let xc: [u32; 4] = core::array::from_fn(|_| c.next_u32());
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
    }
}
