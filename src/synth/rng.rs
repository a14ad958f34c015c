//! The generator's random source: ChaCha8 with distributions written here.
//!
//! ChaCha8 is portable and tested against reference vectors, so a seed gives
//! the same stream on every platform and every `rand_chacha` release. The
//! distributions (uniform, normal) are implemented here rather than taken from
//! `rand`, so a change in `rand`'s sampling code cannot change the images.

use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seeded random numbers for one image.
pub struct SynthRng {
    inner: ChaCha8Rng,
    spare_normal: Option<f64>,
}

/// SplitMix64 finaliser: spreads nearby inputs (seed, index) over all 64 bits.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl SynthRng {
    pub fn new(seed: u64) -> Self {
        SynthRng {
            inner: ChaCha8Rng::seed_from_u64(seed),
            spare_normal: None,
        }
    }

    /// Uniform in [0, 1), 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.inner.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// `true` with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// Uniform integer in `lo..=hi`.
    pub fn int(&mut self, lo: usize, hi: usize) -> usize {
        let span = hi.saturating_sub(lo) + 1;
        lo + ((self.unit() * span as f64) as usize).min(span - 1)
    }

    /// `+1.0` or `-1.0` with equal probability.
    pub fn sign(&mut self) -> f64 {
        if self.chance(0.5) {
            1.0
        } else {
            -1.0
        }
    }

    /// Uniform angle in [0, 2π).
    pub fn angle(&mut self) -> f64 {
        self.uniform(0.0, std::f64::consts::TAU)
    }

    /// Standard normal (Box-Muller; the second value of each pair is kept).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        let u1 = 1.0 - self.unit(); // (0, 1]: ln stays finite
        let u2 = self.unit();
        let radius = (-2.0 * u1.ln()).sqrt();
        let (sin, cos) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare_normal = Some(radius * sin);
        radius * cos
    }

    /// Poisson-distributed count (Knuth's method; fine for the small means used here).
    pub fn poisson(&mut self, mean: f64) -> usize {
        let limit = (-mean.max(0.0)).exp();
        let mut product = self.unit();
        let mut count = 0;
        while product > limit && count < 1000 {
            product *= self.unit();
            count += 1;
        }
        count
    }

    /// A smooth random series of `len` samples (one per pixel of arc length):
    /// zero-mean, standard deviation about `sigma`, correlated over `corr_len` samples.
    pub fn smooth_series(&mut self, len: usize, corr_len: f64, sigma: f64) -> Vec<f64> {
        let spacing = corr_len.max(1.0);
        let knots = (len as f64 / spacing).ceil() as usize + 2;
        let values: Vec<f64> = (0..knots).map(|_| self.normal() * sigma).collect();
        (0..len)
            .map(|i| {
                let t = i as f64 / spacing;
                let k = t.floor() as usize;
                let f = t - k as f64;
                let smooth = f * f * (3.0 - 2.0 * f);
                values[k] * (1.0 - smooth) + values[k + 1] * smooth
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_different_seed_different_stream() {
        let a: Vec<f64> = {
            let mut r = SynthRng::new(7);
            (0..32).map(|_| r.unit()).collect()
        };
        let b: Vec<f64> = {
            let mut r = SynthRng::new(7);
            (0..32).map(|_| r.unit()).collect()
        };
        let c: Vec<f64> = {
            let mut r = SynthRng::new(8);
            (0..32).map(|_| r.unit()).collect()
        };
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn normal_has_unit_variance() {
        let mut r = SynthRng::new(1);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
    }

    #[test]
    fn int_covers_both_bounds_and_nothing_else() {
        let mut r = SynthRng::new(3);
        let mut seen = [false; 4];
        for _ in 0..200 {
            let v = r.int(2, 5);
            assert!((2..=5).contains(&v));
            seen[v - 2] = true;
        }
        assert!(seen.iter().all(|&s| s));
    }
}
