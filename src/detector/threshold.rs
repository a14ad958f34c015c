//! Otsu's global threshold with MATLAB `graythresh` semantics, applied as
//! `im2bw`, and the choice of which side of it the fibers are on (paper
//! section 3.1).

use super::{GrayImage, Mask, Polarity};

/// Number of histogram bins `graythresh` uses.
pub const BINS: usize = 256;

/// The 256-bin histogram MATLAB `imhist(I, 256)` makes after `graythresh`'s
/// `im2uint8`: 8-bit values are their own bin; a 16-bit value `v` goes to
/// bin `round(v / 257)`, the nearest of the bin centres `0, 257, ..., 65535`.
pub fn histogram(image: &GrayImage) -> [u64; BINS] {
    let mut counts = [0u64; BINS];
    match image {
        GrayImage::U8 { pixels, .. } => {
            // Four interleaved tables, so runs of equal samples do not wait on one counter.
            let mut partial = [[0u32; BINS]; 4];
            for chunk in pixels.chunks(1 << 24) {
                let mut quads = chunk.chunks_exact(4);
                for q in &mut quads {
                    partial[0][usize::from(q[0])] += 1;
                    partial[1][usize::from(q[1])] += 1;
                    partial[2][usize::from(q[2])] += 1;
                    partial[3][usize::from(q[3])] += 1;
                }
                for &p in quads.remainder() {
                    partial[0][usize::from(p)] += 1;
                }
                for table in partial.iter_mut() {
                    for (c, t) in counts.iter_mut().zip(table.iter_mut()) {
                        *c += u64::from(*t);
                        *t = 0;
                    }
                }
            }
        }
        GrayImage::U16 { pixels, .. } => {
            for &p in pixels {
                // v / 257 is never exactly half-way (257 is odd), so this is round().
                counts[(usize::from(p) + 128) / 257] += 1;
            }
        }
    }
    counts
}

/// Otsu's level in `[0, 1]` exactly as MATLAB `graythresh` computes it from a
/// 256-bin histogram: the between-class variance
/// `(mu_t * omega - mu)^2 / (omega * (1 - omega))` is evaluated for every bin
/// with cumulative sums in bin order; where several bins share the maximum
/// (an empty stretch of the histogram between two modes gives a plateau) the
/// mean of their 1-based indices `idx` is taken, and the level is
/// `(idx - 1) / 255`. A histogram without a finite maximum (a single value)
/// gives 0.
///
/// ```
/// use fiber_ends::detector::threshold::otsu_level_from_histogram;
/// let mut counts = [0u64; 256];
/// counts[10] = 50;
/// counts[200] = 50;
/// // Every bin from 10 to 199 splits the two modes equally well: MATLAB
/// // averages them, (10 + 199) / 2 = 104.5.
/// assert_eq!(otsu_level_from_histogram(&counts), 104.5 / 255.0);
/// ```
pub fn otsu_level_from_histogram(counts: &[u64; BINS]) -> f64 {
    let total: u64 = counts.iter().sum();
    if total == 0 {
        return 0.0;
    }
    let total = total as f64;
    let mut omega = [0.0f64; BINS];
    let mut mu = [0.0f64; BINS];
    let (mut omega_sum, mut mu_sum) = (0.0f64, 0.0f64);
    for (i, &c) in counts.iter().enumerate() {
        let p = c as f64 / total;
        omega_sum += p;
        mu_sum += p * (i + 1) as f64;
        omega[i] = omega_sum;
        mu[i] = mu_sum;
    }
    let mu_total = mu_sum;
    let variance: Vec<f64> = omega
        .iter()
        .zip(&mu)
        .map(|(&w, &m)| (mu_total * w - m).powi(2) / (w * (1.0 - w)))
        .collect();
    // MATLAB's max() skips NaN; an infinite maximum makes graythresh return 0.
    let max = variance
        .iter()
        .copied()
        .filter(|v| !v.is_nan())
        .fold(f64::NAN, f64::max);
    if !max.is_finite() {
        return 0.0;
    }
    let (sum, count) = variance
        .iter()
        .enumerate()
        .filter(|(_, &v)| v == max)
        .fold((0.0f64, 0usize), |(s, n), (i, _)| {
            (s + (i + 1) as f64, n + 1)
        });
    let idx = sum / count as f64;
    (idx - 1.0) / (BINS - 1) as f64
}

/// MATLAB `graythresh(image)`: [`otsu_level_from_histogram`] of [`histogram`].
pub fn otsu_level(image: &GrayImage) -> f64 {
    otsu_level_from_histogram(&histogram(image))
}

/// MATLAB `im2bw(image, level)`: `true` where the sample is greater than
/// `level` times the largest sample value (255 or 65535), compared in `f64`.
pub fn above_level(image: &GrayImage, level: f64) -> Mask {
    split_at_level(image, level, true)
}

/// The smallest sample value `v <= max` with `v as f64 > cut`, or `max + 1`.
/// The comparison is monotone in `v`, so one integer compare per pixel then
/// gives exactly `im2bw`'s floating-point result.
fn first_above(cut: f64, max: u32) -> u32 {
    let (mut lo, mut hi) = (0u32, max + 1);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if f64::from(mid) > cut {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo
}

/// `im2bw` when `light` is true, its complement otherwise.
pub fn split_at_level(image: &GrayImage, level: f64, light: bool) -> Mask {
    let (width, height) = (image.width(), image.height());
    let data = match image {
        GrayImage::U8 { pixels, .. } => {
            let first = first_above(f64::from(u8::MAX) * level, u32::from(u8::MAX));
            pixels
                .iter()
                .map(|&p| (u32::from(p) >= first) == light)
                .collect()
        }
        GrayImage::U16 { pixels, .. } => {
            let first = first_above(f64::from(u16::MAX) * level, u32::from(u16::MAX));
            pixels
                .iter()
                .map(|&p| (u32::from(p) >= first) == light)
                .collect()
        }
    };
    Mask {
        width,
        height,
        data,
    }
}

/// Number of samples `im2bw` sets at `level`; `counts` is the image's [`histogram`].
fn count_above(image: &GrayImage, counts: &[u64; BINS], level: f64) -> usize {
    match image {
        GrayImage::U8 { .. } => {
            // 8-bit samples are their own bins: count them there, without a pass over the image.
            let first = first_above(f64::from(u8::MAX) * level, u32::from(u8::MAX)) as usize;
            counts[first.min(BINS)..].iter().sum::<u64>() as usize
        }
        GrayImage::U16 { pixels, .. } => {
            let first = first_above(f64::from(u16::MAX) * level, u32::from(u16::MAX));
            pixels.iter().filter(|&&p| u32::from(p) >= first).count()
        }
    }
}

/// The fiber mask of a thresholded image.
#[derive(Clone, Debug, PartialEq)]
pub struct Thresholded {
    /// `true` on fiber pixels.
    pub fibers: Mask,
    /// Otsu level in `[0, 1]` (see [`otsu_level`]).
    pub level: f64,
    /// The polarity used: [`Polarity::Dark`] or [`Polarity::Light`], never `Auto`.
    pub polarity: Polarity,
}

/// Thresholds `image` at its Otsu level and keeps the fiber side:
/// `Light` keeps samples above the level (`im2bw`), `Dark` keeps the rest
/// (samples at or below it), and `Auto` keeps whichever of the two is
/// smaller, since fibers cover less of the image than the background does.
/// An exact tie counts as `Dark`, the paper's transmitted-light case.
///
/// ```
/// use fiber_ends::detector::{GrayImage, Polarity};
/// use fiber_ends::detector::threshold::threshold;
/// // One dark pixel on a bright background.
/// let img = GrayImage::from_u8(3, 1, vec![200, 20, 210]).unwrap();
/// let t = threshold(&img, Polarity::Auto);
/// assert_eq!(t.polarity, Polarity::Dark);
/// assert_eq!(t.fibers.data, vec![false, true, false]);
/// ```
pub fn threshold(image: &GrayImage, polarity: Polarity) -> Thresholded {
    let counts = histogram(image);
    let level = otsu_level_from_histogram(&counts);
    let polarity = match polarity {
        Polarity::Auto => minority_side(image, &counts, level),
        forced => forced,
    };
    Thresholded {
        fibers: split_at_level(image, level, polarity == Polarity::Light),
        level,
        polarity,
    }
}

/// The paper's polarity rule: the side of `level` with fewer samples is the fibers' (an exact
/// tie counts as `Dark`); `counts` is the image's [`histogram`].
pub fn minority_side(image: &GrayImage, counts: &[u64; BINS], level: f64) -> Polarity {
    let light_pixels = count_above(image, counts, level);
    let dark_pixels = image.width() * image.height() - light_pixels;
    if light_pixels < dark_pixels {
        Polarity::Light
    } else {
        Polarity::Dark
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Otsu by its definition: the threshold bin maximising the between-class
    /// variance w0 * w1 * (m0 - m1)^2, found by trying every split.
    fn brute_force_best_splits(counts: &[u64; BINS]) -> Vec<usize> {
        let total: u64 = counts.iter().sum();
        let mut scores = Vec::new();
        for t in 0..BINS {
            let (n0, s0) = (0..=t).fold((0u64, 0u64), |(n, s), i| {
                (n + counts[i], s + counts[i] * i as u64)
            });
            let n1 = total - n0;
            let s1: u64 = (t + 1..BINS).map(|i| counts[i] * i as u64).sum();
            if n0 == 0 || n1 == 0 {
                continue;
            }
            let (m0, m1) = (s0 as f64 / n0 as f64, s1 as f64 / n1 as f64);
            scores.push((t, n0 as f64 * n1 as f64 * (m0 - m1).powi(2)));
        }
        let best = scores.iter().map(|s| s.1).fold(f64::MIN, f64::max);
        scores
            .into_iter()
            .filter(|s| (s.1 - best).abs() <= best * 1e-12)
            .map(|s| s.0)
            .collect()
    }

    #[test]
    fn level_is_the_best_split_or_the_mean_of_tied_splits() {
        let mut state = 12345u64;
        for case in 0..200 {
            let mut counts = [0u64; BINS];
            // Two or three lumps of varying spread, sometimes with gaps.
            for lump in 0..(2 + case % 2) {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let centre = (state >> 33) as usize % 256;
                let spread = 1 + (state >> 20) as usize % 12;
                let lump_bins = centre.saturating_sub(spread)..(centre + spread).min(255);
                for (i, count) in counts
                    .iter_mut()
                    .enumerate()
                    .take(lump_bins.end)
                    .skip(lump_bins.start)
                {
                    *count += 1 + ((state >> (i % 30)) % 50) + lump as u64;
                }
            }
            let splits = brute_force_best_splits(&counts);
            if splits.is_empty() {
                continue;
            }
            let level = otsu_level_from_histogram(&counts);
            let mean = splits.iter().sum::<usize>() as f64 / splits.len() as f64;
            assert!(
                (level * 255.0 - mean).abs() < 1e-9,
                "case {case}: {level} vs {splits:?}"
            );
        }
    }

    #[test]
    fn single_value_and_empty_images_give_zero() {
        let mut counts = [0u64; BINS];
        assert_eq!(otsu_level_from_histogram(&counts), 0.0);
        counts[77] = 10;
        assert_eq!(otsu_level_from_histogram(&counts), 0.0);
    }

    #[test]
    fn sixteen_bit_histogram_rounds_to_the_nearest_bin_centre() {
        let img = GrayImage::from_u16(5, 1, vec![0, 128, 129, 65535, 257 * 3 + 128]).unwrap();
        let h = histogram(&img);
        assert_eq!((h[0], h[1], h[3], h[255]), (2, 1, 1, 1));
    }

    #[test]
    fn above_level_compares_like_im2bw() {
        let img = GrayImage::from_u8(3, 1, vec![100, 101, 102]).unwrap();
        assert_eq!(
            above_level(&img, 101.0 / 255.0).data,
            vec![false, false, true]
        );
        let img16 = GrayImage::from_u16(2, 1, vec![257 * 101, 257 * 101 + 1]).unwrap();
        assert_eq!(above_level(&img16, 101.0 / 255.0).data, vec![false, true]);
    }

    #[test]
    fn first_above_agrees_with_the_float_comparison() {
        for cut in [
            -1.0,
            0.0,
            0.5,
            101.0,
            101.00000000000001,
            254.99,
            255.0,
            300.0,
        ] {
            let first = first_above(cut, 255);
            assert!((0..first).all(|v| f64::from(v) <= cut), "{cut}");
            assert!((first..=255).all(|v| f64::from(v) > cut), "{cut}");
        }
    }

    #[test]
    fn polarity_picks_the_minority_or_obeys_the_setting() {
        let dark_fiber = GrayImage::from_u8(4, 1, vec![10, 200, 200, 200]).unwrap();
        let light_fiber = GrayImage::from_u8(4, 1, vec![10, 10, 10, 200]).unwrap();
        let auto = threshold(&dark_fiber, Polarity::Auto);
        assert_eq!(
            (auto.polarity, auto.fibers.data),
            (Polarity::Dark, vec![true, false, false, false])
        );
        let auto = threshold(&light_fiber, Polarity::Auto);
        assert_eq!(
            (auto.polarity, auto.fibers.data),
            (Polarity::Light, vec![false, false, false, true])
        );
        let forced = threshold(&light_fiber, Polarity::Dark);
        assert_eq!(
            (forced.polarity, forced.fibers.data),
            (Polarity::Dark, vec![true, true, true, false])
        );
        let tie = GrayImage::from_u8(2, 1, vec![10, 200]).unwrap();
        assert_eq!(threshold(&tie, Polarity::Auto).polarity, Polarity::Dark);
    }
}
