//! Background estimate by a large square median filter and flat-field
//! correction, for unevenly lit (wet) images (paper section 3.5).
//!
//! The median runs in time independent of the window size (Perreault and
//! Hébert, "Median filtering in constant time", 2007): one histogram per
//! image column holds that column's window rows, the kernel histogram slides
//! along a row by adding one column histogram and removing another, and both
//! are split into coarse and fine levels so that only the coarse level is
//! updated for every pixel. On x86-64, 8-bit images with windows up to 255 take a variant
//! with cumulative histograms that finds most medians without a search (`median_u8`); both
//! give the same result.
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

#[cfg(target_arch = "x86_64")]
mod median_u8;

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
            median_filter_u8(pixels, *width, *height, window, &mut out);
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

/// The 8-bit median into `out`: the specialised filter where it is built, else the generic one.
fn median_filter_u8(pixels: &[u8], width: usize, height: usize, window: usize, out: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if window <= U16_COUNT_WINDOW {
        median_u8::median_filter_u8(pixels, width, height, window, out);
        return;
    }
    generic_median_filter_u8(pixels, width, height, window, out);
}

fn generic_median_filter_u8(
    pixels: &[u8],
    width: usize,
    height: usize,
    window: usize,
    out: &mut [u8],
) {
    sliding_median::<16, 16, u8>(pixels, width, height, window, |i, lower, upper| {
        // Both are bin indices, which are the 8-bit values themselves.
        out[i] = ((u32::from(lower) + u32::from(upper)).div_ceil(2)) as u8;
    });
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
            pixels: divide_u8(pixels, bg),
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

/// [`divide`] for 8-bit images by table: the quotient depends on nothing but the pixel, its
/// background sample and the mean, so the 65536 possible results are computed once with the
/// same floating-point formula and each pixel is a lookup.
fn divide_u8(pixels: &[u8], background: &[u8]) -> Vec<u8> {
    let mean = mean_u8(background);
    let mut table = vec![0u8; 256 * 256];
    for (b, row) in table.chunks_exact_mut(256).enumerate() {
        let b = (b as f64).max(1.0);
        for (v, out) in row.iter_mut().enumerate() {
            *out = ((v as f64 * mean / b + 0.5) as u32).min(u32::from(u8::MAX)) as u8;
        }
    }
    pixels
        .iter()
        .zip(background)
        .map(|(&v, &b)| table[usize::from(b) << 8 | usize::from(v)])
        .collect()
}

/// The mean [`divide`] computes, summed in integers: every partial sum of 8-bit samples is an
/// integer far below 2^53, so the `f64` sum there is exact and equals this one.
fn mean_u8(background: &[u8]) -> f64 {
    if background.is_empty() {
        return 0.0;
    }
    let sum: u64 = background
        .chunks(1 << 16)
        .map(|chunk| chunk.iter().map(|&b| u32::from(b)).sum::<u32>() as u64)
        .sum();
    sum as f64 / background.len() as f64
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

/// A kernel histogram count: `u16` while a window's samples fit, else `u32`.
trait Count: Copy + Default + Add<Output = Self> + Sub<Output = Self> + Into<u64> {}
impl Count for u16 {}
impl Count for u32 {}

/// A column histogram count (at most `window`): `u8` or `u16`. Narrow
/// counts halve the column histograms, which every pixel updates.
trait ColumnCount: Copy + Default + Add<Output = Self> + Sub<Output = Self> + From<u8> {}
impl ColumnCount for u8 {}
impl ColumnCount for u16 {}

/// Largest window whose column counts fit in `u8` and kernel counts
/// (`window^2`, plus one column while sliding) in `u16`.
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
        sliding_median_counted::<COARSE, FINE, T, u8, u16>(bins, width, height, window, emit);
    } else {
        sliding_median_counted::<COARSE, FINE, T, u16, u32>(bins, width, height, window, emit);
    }
}

fn sliding_median_counted<const COARSE: usize, const FINE: usize, T, C, K>(
    bins: &[T],
    width: usize,
    height: usize,
    window: usize,
    mut emit: impl FnMut(usize, u16, u16),
) where
    T: Copy + Into<usize>,
    C: ColumnCount,
    K: Count + From<C>,
{
    let one = C::from(1u8);
    let before = (window - 1) / 2;
    let after = window / 2;
    let clamp_row = |y: isize| y.clamp(0, height as isize - 1) as usize;
    let clamp_col = |x: isize| x.clamp(0, width as isize - 1) as usize;
    let bin_at = |x: usize, y: usize| -> usize { bins[y * width + x].into() };

    // Column histograms of the `window` rows around the current one (rows
    // replicated at the borders), so each count is at most `window`. The
    // fine level is stored coarse bin by coarse bin, columns side by side,
    // so sliding one fine segment along a row reads memory in order.
    let mut col_coarse = vec![[C::default(); COARSE]; width];
    let mut col_fine = vec![[C::default(); FINE]; COARSE * width];
    for x in 0..width {
        for dy in -(before as isize)..=(after as isize) {
            let bin = bin_at(x, clamp_row(dy));
            let coarse = &mut col_coarse[x][bin / FINE];
            *coarse = *coarse + one;
            let fine = &mut col_fine[(bin / FINE) * width + x][bin % FINE];
            *fine = *fine + one;
        }
    }

    let samples = window * window;
    let (rank_lower, rank_upper) = if samples % 2 == 1 {
        (samples / 2, samples / 2)
    } else {
        (samples / 2 - 1, samples / 2)
    };

    for y in 0..height {
        if y > 0 {
            let leaving = clamp_row(y as isize - 1 - before as isize);
            let entering = clamp_row((y + after) as isize);
            if leaving != entering {
                for x in 0..width {
                    let (out_bin, in_bin) = (bin_at(x, leaving), bin_at(x, entering));
                    let c = &mut col_coarse[x][out_bin / FINE];
                    *c = *c - one;
                    let f = &mut col_fine[(out_bin / FINE) * width + x][out_bin % FINE];
                    *f = *f - one;
                    let c = &mut col_coarse[x][in_bin / FINE];
                    *c = *c + one;
                    let f = &mut col_fine[(in_bin / FINE) * width + x][in_bin % FINE];
                    *f = *f + one;
                }
            }
        }

        let mut kernel = Kernel::<COARSE, FINE, K>::new();
        for dx in -(before as isize)..=(after as isize) {
            add_assign(&mut kernel.coarse, &col_coarse[clamp_col(dx)]);
        }

        for x in 0..width {
            if x > 0 {
                let leaving = clamp_col(x as isize - 1 - before as isize);
                let entering = clamp_col((x + after) as isize);
                if leaving != entering {
                    slide(
                        &mut kernel.coarse,
                        &col_coarse[leaving],
                        &col_coarse[entering],
                    );
                }
            }
            let geometry = Geometry {
                width,
                before,
                after,
            };
            let lower = kernel.select(rank_lower as u64, &col_fine, geometry, x);
            let upper = if rank_upper == rank_lower {
                lower
            } else {
                kernel.select(rank_upper as u64, &col_fine, geometry, x)
            };
            emit(y * width + x, lower, upper);
        }
    }
}

/// Where a window lies relative to its centre column, and the image width.
#[derive(Clone, Copy)]
struct Geometry {
    width: usize,
    before: usize,
    after: usize,
}

impl Geometry {
    #[inline(always)]
    fn clamp_col(&self, x: isize) -> usize {
        x.clamp(0, self.width as isize - 1) as usize
    }
}

/// The kernel histogram of one window position: the coarse level always up
/// to date, each fine segment only when a median search needed it.
struct Kernel<const COARSE: usize, const FINE: usize, K> {
    coarse: [K; COARSE],
    fine: [[K; FINE]; COARSE],
    /// Column each fine segment was last brought up to date for.
    fine_valid_at: [usize; COARSE],
    /// The last bin found; searches start from the end of the histogram
    /// nearer to it, since neighbouring medians are close.
    last_bin: usize,
}

impl<const COARSE: usize, const FINE: usize, K: Count> Kernel<COARSE, FINE, K> {
    /// An empty kernel whose fine segments are all stale (the column
    /// histograms change from row to row).
    fn new() -> Self {
        Kernel {
            coarse: [K::default(); COARSE],
            fine: [[K::default(); FINE]; COARSE],
            fine_valid_at: [usize::MAX; COARSE],
            last_bin: 0,
        }
    }

    /// The bin holding the sample of rank `rank` (0-based) in the window
    /// centred on column `x`.
    #[inline(always)]
    fn select<C: ColumnCount>(
        &mut self,
        rank: u64,
        col_fine: &[[C; FINE]],
        geometry: Geometry,
        x: usize,
    ) -> u16
    where
        K: From<C>,
    {
        let total = ((geometry.before + geometry.after + 1) as u64).pow(2);
        let last_coarse = self.last_bin / FINE;
        let (coarse, below) = find_bin(&self.coarse, rank, total, last_coarse >= COARSE / 2);
        let columns = &col_fine[coarse * geometry.width..][..geometry.width];
        let segment = &mut self.fine[coarse];
        let valid_at = &mut self.fine_valid_at[coarse];
        if *valid_at != x {
            let window = geometry.before + geometry.after + 1;
            if *valid_at == usize::MAX || 2 * (x - *valid_at) > window {
                // Sliding from the last valid position would touch more
                // columns than summing the window afresh.
                *segment = [K::default(); FINE];
                for dx in -(geometry.before as isize)..=(geometry.after as isize) {
                    add_assign(segment, &columns[geometry.clamp_col(x as isize + dx)]);
                }
            } else {
                for step in *valid_at + 1..=x {
                    let leaving = geometry.clamp_col(step as isize - 1 - geometry.before as isize);
                    let entering = geometry.clamp_col((step + geometry.after) as isize);
                    if leaving != entering {
                        slide(segment, &columns[leaving], &columns[entering]);
                    }
                }
            }
            *valid_at = x;
        }
        // A median that moved up into this segment is near its bottom, one
        // that moved down near its top.
        let from_top = match last_coarse.cmp(&coarse) {
            std::cmp::Ordering::Less => false,
            std::cmp::Ordering::Greater => true,
            std::cmp::Ordering::Equal => self.last_bin % FINE >= FINE / 2,
        };
        let (fine, _) = find_bin(segment, rank - below, self.coarse[coarse].into(), from_top);
        self.last_bin = coarse * FINE + fine;
        self.last_bin as u16
    }
}

/// The bin of `counts` (holding `total` samples) that holds the sample of
/// rank `rank`, and the number of samples in the bins before it; walks down
/// from the last bin when `from_top`, up from the first otherwise.
#[inline(always)]
fn find_bin<K: Count, const N: usize>(
    counts: &[K; N],
    rank: u64,
    total: u64,
    from_top: bool,
) -> (usize, u64) {
    if from_top {
        // Samples of rank > `rank` number total - 1 - rank; skip bins holding only those.
        let above_rank = total - 1 - rank;
        let mut above = 0u64;
        let mut bin = N - 1;
        while above + counts[bin].into() <= above_rank {
            above += counts[bin].into();
            bin -= 1;
        }
        (bin, total - above - counts[bin].into())
    } else {
        let mut below = 0u64;
        let mut bin = 0;
        while below + counts[bin].into() <= rank {
            below += counts[bin].into();
            bin += 1;
        }
        (bin, below)
    }
}

// Index loops over fixed-size arrays: the form the compiler turns into
// whole-register vector adds (zipped iterators stayed scalar here).
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn add_assign<C: ColumnCount, K: Count + From<C>, const N: usize>(
    kernel: &mut [K; N],
    column: &[C; N],
) {
    for i in 0..N {
        kernel[i] = kernel[i] + K::from(column[i]);
    }
}

/// One step of a sliding window: `kernel - leaving + entering`. The kernel
/// holds the leaving column, so the subtraction cannot underflow.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn slide<C: ColumnCount, K: Count + From<C>, const N: usize>(
    kernel: &mut [K; N],
    leaving: &[C; N],
    entering: &[C; N],
) {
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

    #[test]
    fn table_division_equals_the_floating_point_formula() {
        let mut state = 0x1234_5678_9ABC_DEF1u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..20 {
            let n = 1 + (next() % 5000) as usize;
            let pixels: Vec<u8> = (0..n).map(|_| next() as u8).collect();
            let spread = 1 + (next() % 256) as u32;
            let background: Vec<u8> = (0..n).map(|_| (next() as u32 % spread) as u8).collect();
            let by_formula: Vec<u8> = divide(&pixels, &background, 255).map(|v| v as u8).collect();
            assert_eq!(divide_u8(&pixels, &background), by_formula);
        }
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
        let cases = [
            (23, 17, 1, 100),
            (5, 31, 2, 20),
            (40, 3, 3, 200),
            (1, 1, 4, 100),
            (30, 20, 5, 210),
        ];
        for (width, height, seed, base) in cases {
            // Values clustered in a few coarse bins, as real images are, plus
            // outliers; dark and bright clusters start the search from either end.
            let pixels: Vec<u8> = noise(width * height, seed)
                .map(|r| {
                    if r % 7 == 0 {
                        (r >> 8) as u8
                    } else {
                        base + (r >> 20) as u8 % 40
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
    fn medians_that_jump_between_coarse_bins_match_brute_force() {
        // Full-range noise, and stripes of dark and bright columns, move the median across
        // coarse bins from pixel to pixel, in both directions, and split the two middle samples
        // of even windows between bins: the paths the common case skips.
        let (width, height) = (37, 23);
        let noise_pixels: Vec<u8> = noise(width * height, 11).map(|r| (r >> 24) as u8).collect();
        let stripes: Vec<u8> = (0..width * height)
            .map(|i| if (i % width) % 7 < 3 { 20 } else { 230 })
            .zip(noise(width * height, 12))
            .map(|(v, r)| v + (r >> 60) as u8)
            .collect();
        for pixels in [noise_pixels, stripes] {
            let image = GrayImage::from_u8(width, height, pixels.clone()).unwrap();
            for window in [2, 3, 4, 5, 6, 7, 10, 15, 16, 40, 75] {
                let got = u8_pixels(&median_filter(&image, window));
                let want = brute_force(&pixels, width, height, window);
                assert_eq!(got, want, "window {window}");
            }
        }
    }

    #[test]
    fn generic_8_bit_filter_matches_brute_force() {
        // The filter other targets use for 8-bit images.
        let (width, height) = (29, 19);
        let pixels: Vec<u8> = noise(width * height, 13)
            .map(|r| {
                if r % 5 == 0 {
                    (r >> 24) as u8
                } else {
                    90 + (r >> 40) as u8 % 50
                }
            })
            .collect();
        for window in [2, 3, 4, 9, 16, 51] {
            let mut got = vec![0u8; pixels.len()];
            generic_median_filter_u8(&pixels, width, height, window, &mut got);
            let got: Vec<u32> = got.into_iter().map(u32::from).collect();
            assert_eq!(
                got,
                brute_force(&pixels, width, height, window),
                "window {window}"
            );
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
