//! Background estimate by a large square median filter and flat-field
//! correction, for unevenly lit (wet) images (paper section 3.5).
//!
//! The median runs in time independent of the window size (Perreault and
//! Hébert, "Median filtering in constant time", 2007): one histogram per
//! image column holds that column's window rows, the kernel histogram slides
//! along a row by adding one column histogram and removing another, and both
//! are split into coarse and fine levels so that only the coarse level is
//! updated for every pixel.
//!
//! # Window geometry
//! A window of side `n` covers, around pixel `(x, y)`, the columns
//! `x - (n - 1) / 2 ..= x + n / 2` and the same rows (integer division). For
//! odd `n` it is centred; for even `n` (the paper's 50) it reaches one pixel
//! further right and down than left and up, which is where MATLAB
//! `medfilt2`/`ordfilt2` put the centre of an even window
//! (`floor((n + 1) / 2)`, 1-based). The median of an even window's `n * n`
//! samples is the mean of the two middle samples, rounded half up, as
//! `medfilt2` computes it.
//!
//! # Borders
//! Pixels outside the image take the value of the nearest edge pixel
//! (replicated edges, like `scipy.ndimage.median_filter(mode='nearest')`).
//! MATLAB `medfilt2` pads with zeros instead, which darkens a background
//! estimate near the border; replication does not.
//!
//! # 16-bit images
//! Histograms have 4096 bins. When the image's values span at most 4096
//! levels (`max - min < 4096`, e.g. 12-bit camera data in 16-bit samples) the
//! median is exact. Otherwise the values are mapped monotonically onto 4096
//! equal-width bins over `[min, max]`; the median of the bin indices is the
//! bin of the true median (order statistics commute with monotone maps), and
//! the output is the middle of that bin, so it differs from the exact median
//! by at most half a bin width: 8 levels of 65535 for full-range data.

use std::ops::{Add, Sub};

use super::GrayImage;

/// Median-filters `image` with a `window x window` square; see the module
/// documentation for the window's centre, borders and 16-bit precision.
///
/// A window of 0 or 1 returns a copy.
///
/// ```
/// use fiber_ends::detector::GrayImage;
/// use fiber_ends::detector::background::median_filter;
/// let img = GrayImage::from_u8(3, 1, vec![10, 200, 30]).unwrap();
/// let GrayImage::U8 { pixels, .. } = median_filter(&img, 3) else { unreachable!() };
/// // Replicated edges: the first window is [10, 10, 200], the last [200, 30, 30].
/// assert_eq!(pixels, vec![10, 30, 30]);
/// ```
pub fn median_filter(image: &GrayImage, window: usize) -> GrayImage {
    if window <= 1 || image.width() == 0 || image.height() == 0 {
        return image.clone();
    }
    match image {
        GrayImage::U8 {
            width,
            height,
            pixels,
        } => {
            let mut out = vec![0u8; pixels.len()];
            sliding_median::<16, 16, u8>(pixels, *width, *height, window, |i, lower, upper| {
                // Both are bin indices, which are the 8-bit values themselves.
                out[i] = ((u32::from(lower) + u32::from(upper)).div_ceil(2)) as u8;
            });
            GrayImage::U8 {
                width: *width,
                height: *height,
                pixels: out,
            }
        }
        GrayImage::U16 {
            width,
            height,
            pixels,
        } => {
            let quantiser = Quantiser16::for_pixels(pixels);
            let bins: Vec<u16> = pixels.iter().map(|&v| quantiser.bin(v)).collect();
            let mut out = vec![0u16; pixels.len()];
            sliding_median::<64, 64, u16>(&bins, *width, *height, window, |i, lower, upper| {
                let sum = u32::from(quantiser.value(lower)) + u32::from(quantiser.value(upper));
                out[i] = sum.div_ceil(2) as u16;
            });
            GrayImage::U16 {
                width: *width,
                height: *height,
                pixels: out,
            }
        }
    }
}

/// Divides `image` by its `background` estimate and scales the quotient by
/// the background's mean, the usual flat-field formula
/// `out = image * mean(background) / background`, rounded half up and clamped to the
/// sample range. Where the background is uniform nothing changes; where the
/// lighting falls off the image is brightened in proportion, so the
/// background becomes flat and one global threshold separates the fibers.
/// A background sample of 0 is taken as 1 to keep the quotient finite.
///
/// Fails when the two images differ in size or sample type.
///
/// ```
/// use fiber_ends::detector::GrayImage;
/// use fiber_ends::detector::background::flat_field;
/// let img = GrayImage::from_u8(2, 1, vec![50, 100]).unwrap();
/// let bg = GrayImage::from_u8(2, 1, vec![100, 200]).unwrap();
/// let GrayImage::U8 { pixels, .. } = flat_field(&img, &bg).unwrap() else { unreachable!() };
/// assert_eq!(pixels, vec![75, 75]); // both are half their background; mean(bg) = 150
/// ```
pub fn flat_field(image: &GrayImage, background: &GrayImage) -> Result<GrayImage, ShapeMismatch> {
    let mismatch = || ShapeMismatch {
        image: describe(image),
        background: describe(background),
    };
    if image.width() != background.width() || image.height() != background.height() {
        return Err(mismatch());
    }
    match (image, background) {
        (
            GrayImage::U8 {
                width,
                height,
                pixels,
            },
            GrayImage::U8 { pixels: bg, .. },
        ) => Ok(GrayImage::U8 {
            width: *width,
            height: *height,
            pixels: divide(pixels, bg, u32::from(u8::MAX))
                .map(|v| v as u8)
                .collect(),
        }),
        (
            GrayImage::U16 {
                width,
                height,
                pixels,
            },
            GrayImage::U16 { pixels: bg, .. },
        ) => Ok(GrayImage::U16 {
            width: *width,
            height: *height,
            pixels: divide(pixels, bg, u32::from(u16::MAX))
                .map(|v| v as u16)
                .collect(),
        }),
        _ => Err(mismatch()),
    }
}

/// The background correction of paper section 3.5 in one call:
/// [`median_filter`] with `window`, then [`flat_field`].
/// A window of 0 or 1 returns a copy (no correction).
pub fn correct_background(image: &GrayImage, window: usize) -> GrayImage {
    if window <= 1 {
        return image.clone();
    }
    let background = median_filter(image, window);
    match flat_field(image, &background) {
        Ok(corrected) => corrected,
        // median_filter keeps size and sample type, so this cannot happen.
        Err(_) => image.clone(),
    }
}

/// [`flat_field`] was given images of different size or sample type.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error(
    "flat-field correction needs matching images: image is {image}, background is {background}"
)]
pub struct ShapeMismatch {
    pub image: String,
    pub background: String,
}

fn describe(image: &GrayImage) -> String {
    let depth = match image {
        GrayImage::U8 { .. } => 8,
        GrayImage::U16 { .. } => 16,
    };
    format!("{}x{} {depth}-bit", image.width(), image.height())
}

fn divide<'a, T: Copy + Into<f64>>(
    pixels: &'a [T],
    background: &'a [T],
    max: u32,
) -> impl Iterator<Item = u32> + 'a {
    let mean = if background.is_empty() {
        0.0
    } else {
        background.iter().map(|&b| b.into()).sum::<f64>() / background.len() as f64
    };
    pixels.iter().zip(background).map(move |(&v, &b)| {
        let b: f64 = b.into();
        // Truncating q + 0.5 rounds half up for q >= 0 (the cast saturates),
        // without the libm call round() becomes on baseline x86-64.
        ((v.into() * mean / b.max(1.0) + 0.5) as u32).min(max)
    })
}

/// Maps 16-bit values monotonically onto at most 4096 bins over the image's
/// own range (identity shift when the range fits).
struct Quantiser16 {
    min: u32,
    /// Number of levels `max - min + 1`.
    range: u32,
}

const BINS_16: u32 = 4096;

impl Quantiser16 {
    fn for_pixels(pixels: &[u16]) -> Self {
        let min = pixels.iter().copied().min().unwrap_or(0);
        let max = pixels.iter().copied().max().unwrap_or(0);
        Quantiser16 {
            min: u32::from(min),
            range: u32::from(max) - u32::from(min) + 1,
        }
    }

    fn bin(&self, value: u16) -> u16 {
        let offset = u32::from(value) - self.min;
        if self.range <= BINS_16 {
            offset as u16
        } else {
            (u64::from(offset) * u64::from(BINS_16) / u64::from(self.range)) as u16
        }
    }

    /// The middle of the values that map to `bin`.
    fn value(&self, bin: u16) -> u16 {
        if self.range <= BINS_16 {
            return (self.min + u32::from(bin)) as u16;
        }
        // Offsets o with floor(o * BINS / range) == bin are
        // ceil(bin * range / BINS) ..= ceil((bin + 1) * range / BINS) - 1.
        let first = (u64::from(bin) * u64::from(self.range)).div_ceil(u64::from(BINS_16));
        let last = ((u64::from(bin) + 1) * u64::from(self.range)).div_ceil(u64::from(BINS_16)) - 1;
        (u64::from(self.min) + (first + last) / 2) as u16
    }
}

/// A histogram count: `u16` while a window's samples fit, else `u32`.
trait Count: Copy + Default + Add<Output = Self> + Sub<Output = Self> + From<u16> + Into<u64> {}
impl Count for u16 {}
impl Count for u32 {}

/// Largest window whose kernel counts (`window^2`, plus one column while
/// sliding) fit in `u16`.
const U16_COUNT_WINDOW: usize = 255;

/// The constant-time sliding median over bin indices `< COARSE * FINE`.
///
/// Calls `emit(index, lower, upper)` for every pixel with the two middle
/// order statistics of its window (the same one twice for odd windows).
fn sliding_median<const COARSE: usize, const FINE: usize, T>(
    bins: &[T],
    width: usize,
    height: usize,
    window: usize,
    emit: impl FnMut(usize, u16, u16),
) where
    T: Copy + Into<usize>,
{
    if window <= U16_COUNT_WINDOW {
        sliding_median_counted::<COARSE, FINE, T, u16>(bins, width, height, window, emit);
    } else {
        sliding_median_counted::<COARSE, FINE, T, u32>(bins, width, height, window, emit);
    }
}

fn sliding_median_counted<const COARSE: usize, const FINE: usize, T, K>(
    bins: &[T],
    width: usize,
    height: usize,
    window: usize,
    mut emit: impl FnMut(usize, u16, u16),
) where
    T: Copy + Into<usize>,
    K: Count,
{
    let before = (window - 1) / 2;
    let after = window / 2;
    let clamp_row = |y: isize| y.clamp(0, height as isize - 1) as usize;
    let clamp_col = |x: isize| x.clamp(0, width as isize - 1) as usize;
    let bin_at = |x: usize, y: usize| -> usize { bins[y * width + x].into() };

    // Column histograms of the `window` rows around the current one (rows
    // replicated at the borders), so each count is at most `window`. The
    // fine level is stored coarse bin by coarse bin, columns side by side,
    // so sliding one fine segment along a row reads memory in order.
    let mut col_coarse = vec![[0u16; COARSE]; width];
    let mut col_fine = vec![[0u16; FINE]; COARSE * width];
    let mut add_sample = |x: usize, bin: usize, col_coarse: &mut [[u16; COARSE]]| {
        col_coarse[x][bin / FINE] += 1;
        col_fine[(bin / FINE) * width + x][bin % FINE] += 1;
    };
    for x in 0..width {
        for dy in -(before as isize)..=(after as isize) {
            add_sample(x, bin_at(x, clamp_row(dy)), &mut col_coarse);
        }
    }

    let samples = window * window;
    let (rank_lower, rank_upper) = if samples % 2 == 1 {
        (samples / 2, samples / 2)
    } else {
        (samples / 2 - 1, samples / 2)
    };

    let mut kernel_fine = [[K::default(); FINE]; COARSE];

    for y in 0..height {
        if y > 0 {
            let leaving = clamp_row(y as isize - 1 - before as isize);
            let entering = clamp_row((y + after) as isize);
            if leaving != entering {
                for x in 0..width {
                    let (out_bin, in_bin) = (bin_at(x, leaving), bin_at(x, entering));
                    col_coarse[x][out_bin / FINE] -= 1;
                    col_fine[(out_bin / FINE) * width + x][out_bin % FINE] -= 1;
                    col_coarse[x][in_bin / FINE] += 1;
                    col_fine[(in_bin / FINE) * width + x][in_bin % FINE] += 1;
                }
            }
        }

        let mut kernel_coarse = [K::default(); COARSE];
        for dx in -(before as isize)..=(after as isize) {
            add_assign(&mut kernel_coarse, &col_coarse[clamp_col(dx)]);
        }
        // Column position each fine segment of the kernel was last brought
        // up to date for; the column histograms changed, so none is valid.
        let mut fine_valid_at = [usize::MAX; COARSE];

        for x in 0..width {
            if x > 0 {
                let leaving = clamp_col(x as isize - 1 - before as isize);
                let entering = clamp_col((x + after) as isize);
                if leaving != entering {
                    slide(
                        &mut kernel_coarse,
                        &col_coarse[leaving],
                        &col_coarse[entering],
                    );
                }
            }
            let mut select = |rank: u64| -> u16 {
                let mut below = 0u64;
                let mut coarse = 0;
                while below + kernel_coarse[coarse].into() <= rank {
                    below += kernel_coarse[coarse].into();
                    coarse += 1;
                }
                let columns = &col_fine[coarse * width..][..width];
                let segment = &mut kernel_fine[coarse];
                let valid_at = &mut fine_valid_at[coarse];
                if *valid_at != x {
                    if *valid_at == usize::MAX || 2 * (x - *valid_at) > window {
                        // Sliding from the last valid position would touch
                        // more columns than summing the window afresh.
                        *segment = [K::default(); FINE];
                        for dx in -(before as isize)..=(after as isize) {
                            add_assign(segment, &columns[clamp_col(x as isize + dx)]);
                        }
                    } else {
                        for step in *valid_at + 1..=x {
                            let leaving = clamp_col(step as isize - 1 - before as isize);
                            let entering = clamp_col((step + after) as isize);
                            if leaving != entering {
                                slide(segment, &columns[leaving], &columns[entering]);
                            }
                        }
                    }
                    *valid_at = x;
                }
                let mut fine = 0;
                while below + segment[fine].into() <= rank {
                    below += segment[fine].into();
                    fine += 1;
                }
                (coarse * FINE + fine) as u16
            };
            let lower = select(rank_lower as u64);
            let upper = if rank_upper == rank_lower {
                lower
            } else {
                select(rank_upper as u64)
            };
            emit(y * width + x, lower, upper);
        }
    }
}

// Index loops over fixed-size arrays: the form the compiler turns into
// whole-register vector adds (zipped iterators stayed scalar here).
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn add_assign<K: Count, const N: usize>(kernel: &mut [K; N], column: &[u16; N]) {
    for i in 0..N {
        kernel[i] = kernel[i] + K::from(column[i]);
    }
}

/// One step of a sliding window: `kernel - leaving + entering`. The kernel
/// holds the leaving column, so the subtraction cannot underflow.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn slide<K: Count, const N: usize>(kernel: &mut [K; N], leaving: &[u16; N], entering: &[u16; N]) {
    for i in 0..N {
        kernel[i] = kernel[i] - K::from(leaving[i]) + K::from(entering[i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct median of the window as the module documentation defines it.
    fn brute_force<T: Copy + Ord + Into<u32>>(
        pixels: &[T],
        width: usize,
        height: usize,
        window: usize,
    ) -> Vec<u32> {
        let before = (window as isize - 1) / 2;
        let after = window as isize / 2;
        let mut out = Vec::with_capacity(pixels.len());
        for y in 0..height as isize {
            for x in 0..width as isize {
                let mut values = Vec::with_capacity(window * window);
                for wy in y - before..=y + after {
                    for wx in x - before..=x + after {
                        let cy = wy.clamp(0, height as isize - 1) as usize;
                        let cx = wx.clamp(0, width as isize - 1) as usize;
                        values.push(pixels[cy * width + cx].into());
                    }
                }
                values.sort_unstable();
                let n = values.len();
                out.push(if n % 2 == 1 {
                    values[n / 2]
                } else {
                    (values[n / 2 - 1] + values[n / 2]).div_ceil(2)
                });
            }
        }
        out
    }

    /// A small deterministic generator so the tests need no extra crate.
    fn noise(len: usize, seed: u64) -> impl Iterator<Item = u64> {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..len).map(move |_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        })
    }

    fn u8_pixels(image: &GrayImage) -> Vec<u32> {
        match image {
            GrayImage::U8 { pixels, .. } => pixels.iter().map(|&p| u32::from(p)).collect(),
            GrayImage::U16 { .. } => panic!("expected an 8-bit image"),
        }
    }

    fn u16_pixels(image: &GrayImage) -> Vec<u32> {
        match image {
            GrayImage::U16 { pixels, .. } => pixels.iter().map(|&p| u32::from(p)).collect(),
            GrayImage::U8 { .. } => panic!("expected a 16-bit image"),
        }
    }

    #[test]
    fn matches_brute_force_for_odd_and_even_windows_on_8_bit() {
        for (width, height, seed) in [(23, 17, 1), (5, 31, 2), (40, 3, 3), (1, 1, 4)] {
            // Values clustered in a few coarse bins, as real images are, plus outliers.
            let pixels: Vec<u8> = noise(width * height, seed)
                .map(|r| {
                    if r % 7 == 0 {
                        (r >> 8) as u8
                    } else {
                        100 + (r >> 20) as u8 % 40
                    }
                })
                .collect();
            let image = GrayImage::from_u8(width, height, pixels.clone()).unwrap();
            for window in [2, 3, 4, 5, 8, 9, 50, 51] {
                let got = u8_pixels(&median_filter(&image, window));
                let want = brute_force(&pixels, width, height, window);
                assert_eq!(got, want, "{width}x{height} window {window}");
            }
        }
    }

    #[test]
    fn windows_too_big_for_16_bit_counts_use_wider_ones() {
        let (width, height) = (6, 4);
        let pixels: Vec<u8> = noise(width * height, 5).map(|r| (r >> 30) as u8).collect();
        let image = GrayImage::from_u8(width, height, pixels.clone()).unwrap();
        for window in [U16_COUNT_WINDOW, U16_COUNT_WINDOW + 1, 300] {
            let got = u8_pixels(&median_filter(&image, window));
            assert_eq!(
                got,
                brute_force(&pixels, width, height, window),
                "window {window}"
            );
        }
    }

    #[test]
    fn is_exact_on_16_bit_with_a_narrow_range() {
        let (width, height) = (19, 13);
        let pixels: Vec<u16> = noise(width * height, 7)
            .map(|r| 30_000 + (r >> 40) as u16 % 4096)
            .collect();
        let image = GrayImage::from_u16(width, height, pixels.clone()).unwrap();
        for window in [3, 4, 7, 20] {
            let got = u16_pixels(&median_filter(&image, window));
            assert_eq!(
                got,
                brute_force(&pixels, width, height, window),
                "window {window}"
            );
        }
    }

    #[test]
    fn stays_within_half_a_bin_on_full_range_16_bit() {
        let (width, height) = (17, 11);
        let pixels: Vec<u16> = noise(width * height, 9).map(|r| (r >> 48) as u16).collect();
        let image = GrayImage::from_u16(width, height, pixels.clone()).unwrap();
        let range =
            u32::from(*pixels.iter().max().unwrap()) - u32::from(*pixels.iter().min().unwrap()) + 1;
        let half_bin = range.div_ceil(BINS_16).div_ceil(2);
        for window in [3, 5, 6] {
            let got = u16_pixels(&median_filter(&image, window));
            let want = brute_force(&pixels, width, height, window);
            for (g, w) in got.iter().zip(&want) {
                assert!(g.abs_diff(*w) <= half_bin, "window {window}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn quantiser_bins_are_monotone_and_values_stay_in_their_bin() {
        let q = Quantiser16::for_pixels(&[3, 65535]);
        let mut previous = 0;
        for v in 3..=65535u16 {
            let bin = q.bin(v);
            assert!(bin >= previous && u32::from(bin) < BINS_16);
            assert_eq!(q.bin(q.value(bin)), bin);
            previous = bin;
        }
    }

    #[test]
    fn window_of_one_is_identity() {
        let image = GrayImage::from_u8(2, 2, vec![1, 2, 3, 4]).unwrap();
        assert_eq!(median_filter(&image, 1), image);
        assert_eq!(median_filter(&image, 0), image);
    }

    #[test]
    fn flat_field_removes_a_lighting_gradient() {
        // A bright background falling off from 200 to 100 with a dark stripe at half brightness.
        let (width, height) = (60, 20);
        let mut pixels = Vec::new();
        for _y in 0..height {
            for x in 0..width {
                let light = 200.0 - 100.0 * x as f64 / (width - 1) as f64;
                let fiber = (28..32).contains(&x);
                pixels.push((if fiber { light * 0.5 } else { light }).round() as u8);
            }
        }
        let image = GrayImage::from_u8(width, height, pixels).unwrap();
        let corrected = u8_pixels(&correct_background(&image, 15));
        let row = &corrected[10 * width..11 * width];
        // Within half a window of the stripe the median is pulled along the
        // gradient by the stripe's dark samples; judge flatness outside it.
        let background: Vec<u32> = row
            .iter()
            .enumerate()
            .filter(|(x, _)| !(20..40).contains(x))
            .map(|(_, &v)| v)
            .collect();
        let (lo, hi) = (
            background.iter().min().unwrap(),
            background.iter().max().unwrap(),
        );
        assert!(hi - lo <= 2, "background still uneven: {lo}..{hi}");
        assert!(
            row[30] * 10 < lo * 6,
            "fiber lost contrast: {} vs {lo}",
            row[30]
        );
    }

    #[test]
    fn flat_field_rejects_mismatched_images() {
        let a = GrayImage::from_u8(2, 2, vec![0; 4]).unwrap();
        let b = GrayImage::from_u8(4, 1, vec![0; 4]).unwrap();
        let c = GrayImage::from_u16(2, 2, vec![0; 4]).unwrap();
        assert!(flat_field(&a, &b).is_err());
        let err = flat_field(&a, &c).unwrap_err();
        assert_eq!(err.background, "2x2 16-bit");
    }
}
