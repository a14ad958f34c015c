//! Glare removal: the light a specular glint on the water adds over a wet sample is estimated as
//! the image's grey closing and taken off again, so that the fibers under the glint's fringe
//! keep their contrast; beyond the paper (issue 6, "Segmentation that holds up").
//!
//! A glint adds light; the fibers under it absorb the same share of the lamp's light as
//! anywhere else, so they lie as far under the local (glint-lifted) level as under the plain
//! background, but the image-wide threshold measures them from the plain background and loses
//! them. A grey closing over a window wider than any fiber fills the fibers in and follows the
//! smooth glint: it is the local level. Where it stands clearly above the background, the
//! excess is glare and is subtracted. Elsewhere the image is left as it was. Saturated pixels
//! say nothing about what lies under them and are left alone, with their neighbours: they stay
//! glare.

use crate::detector::GrayImage;

/// Side of the square window of the closing, px (taken at half resolution): wider than the
/// widest fiber, so that the closing fills fibers in, and narrower than a glint, so that it
/// follows the glint's shape.
pub const WINDOW_PX: usize = 31;
/// Excess of the local level over the background, in noise deviations, from which it counts as
/// glare. The closing of noise alone stands about one deviation above it.
pub const MIN_SIGMAS: f32 = 4.0;

/// `image` with the glare taken off, or `None` when it has none. Fibers are darker than the
/// `background` (unit intensity); `sigma` is the noise deviation of single pixels; `raw` holds
/// the camera's own samples (before any flat-field correction): its saturated pixels, and
/// their neighbours, are kept.
///
/// ```
/// use fiber_ends::detector::GrayImage;
/// use fiber_ends::detector::graph::glare::remove_glare;
/// // A bar 60 levels dark, half of it under a glint that adds 80 levels.
/// let (w, h) = (120, 60);
/// let pixels: Vec<u8> = (0..w * h)
///     .map(|i| {
///         let (x, y) = (i % w, i / w);
///         let bar = if (28..33).contains(&y) { 60 } else { 0 };
///         let glint = if x >= 60 { 80 } else { 0 };
///         150 - bar + glint
///     })
///     .collect();
/// let image = GrayImage::from_u8(w, h, pixels).unwrap();
/// let removed = remove_glare(&image, &image, 150.0 / 255.0, 2.0 / 255.0).unwrap();
/// let GrayImage::U8 { pixels, .. } = removed else { unreachable!() };
/// assert_eq!(pixels[30 * w + 100], 90, "the bar under the glint is as dark as outside it");
/// assert_eq!(pixels[10 * w + 100], 150, "the glint is gone");
/// assert_eq!(pixels[30 * w + 20], 90, "the rest is untouched");
/// ```
pub fn remove_glare(
    image: &GrayImage,
    raw: &GrayImage,
    background: f32,
    sigma: f32,
) -> Option<GrayImage> {
    let (width, height) = (image.width(), image.height());
    if width == 0 || height == 0 {
        return None;
    }
    // Glare is smooth, so its level is taken at half resolution: a quarter of the work, and
    // the 2x2 means keep the closing from riding on the noise's peaks.
    let (half_width, half_height) = (width.div_ceil(2), height.div_ceil(2));
    let mut level = half_means(image);
    closing(&mut level, half_width, half_height, WINDOW_PX / 4);
    let min_glare = MIN_SIGMAS * sigma;
    let xs = block_centre_weights(width, half_width, 2);
    let mut removed = image.clone();
    let mut any = false;
    for (y, &(y0, y1, fy)) in block_centre_weights(height, half_height, 2)
        .iter()
        .enumerate()
    {
        let top = &level[y0 * half_width..][..half_width];
        let bottom = &level[y1 * half_width..][..half_width];
        // Most rows have no glare, and a row's glare lies between its first and last cell
        // over the limit (interpolation never exceeds both of its cells).
        let over = |cell: usize| top[cell].max(bottom[cell]) - background > min_glare;
        let Some(first) = (0..half_width).find(|&cell| over(cell)) else {
            continue;
        };
        let last = (first..half_width)
            .rfind(|&cell| over(cell))
            .unwrap_or(first);
        let (from, to) = ((2 * first).saturating_sub(1), (2 * last + 3).min(width));
        for (x, &(x0, x1, fx)) in xs.iter().enumerate().take(to).skip(from) {
            let upper = top[x0] + (top[x1] - top[x0]) * fx;
            let lower = bottom[x0] + (bottom[x1] - bottom[x0]) * fx;
            let glare = upper + (lower - upper) * fy - background;
            if glare > min_glare && !clipped_or_beside(raw, x, y) {
                let i = y * width + x;
                match &mut removed {
                    GrayImage::U8 { pixels, .. } => {
                        let value = f32::from(pixels[i]) - glare * 255.0;
                        pixels[i] = (value.max(0.0) + 0.5) as u8;
                    }
                    GrayImage::U16 { pixels, .. } => {
                        let value = f32::from(pixels[i]) - glare * 65535.0;
                        pixels[i] = (value.max(0.0) + 0.5) as u16;
                    }
                }
                any = true;
            }
        }
    }
    any.then_some(removed)
}

/// Means of the 2x2 blocks of `image` in unit intensities, row-major; blocks cut by an odd
/// edge average the pixels they have.
fn half_means(image: &GrayImage) -> Vec<f32> {
    match image {
        GrayImage::U8 { pixels, width, .. } => half_means_of(pixels, *width, 1.0 / 255.0),
        GrayImage::U16 { pixels, width, .. } => half_means_of(pixels, *width, 1.0 / 65535.0),
    }
}

fn half_means_of<T: Copy + Into<f32>>(pixels: &[T], width: usize, unit: f32) -> Vec<f32> {
    let half_width = width.div_ceil(2);
    let mut out = Vec::with_capacity(half_width * (pixels.len() / width.max(1)).div_ceil(2));
    for pair in pixels.chunks(2 * width) {
        let (top, bottom) = pair.split_at(width);
        // An odd last row counts twice, as its own pair.
        let bottom = if bottom.is_empty() { top } else { bottom };
        let sum = |x: usize| top[x].into() + bottom[x].into();
        for x in (0..width).step_by(2) {
            let mean = if x + 1 < width {
                (sum(x) + sum(x + 1)) * 0.25
            } else {
                sum(x) * 0.5
            };
            out.push(mean * unit);
        }
    }
    out
}

/// For each of `full` pixels along an axis, the two cells of a grid of `cells` blocks `block`
/// pixels wide around it and the weight of the second: bilinear interpolation between block
/// centres, edges held.
///
/// ```
/// use fiber_ends::detector::graph::glare::block_centre_weights;
/// // Blocks of 4 px: pixel 1 is left of the first centre (1.5), pixel 5 between the first two.
/// let weights = block_centre_weights(8, 2, 4);
/// assert_eq!(weights[1], (0, 1, 0.0));
/// assert_eq!(weights[5], (0, 1, 0.875));
/// ```
pub fn block_centre_weights(full: usize, cells: usize, block: usize) -> Vec<(usize, usize, f32)> {
    let last = cells.saturating_sub(1);
    (0..full)
        .map(|p| {
            let g = ((p as f32 + 0.5) / block as f32 - 0.5).clamp(0.0, last as f32);
            let lo = g.floor() as usize;
            (lo, (lo + 1).min(last), g - lo as f32)
        })
        .collect()
}

/// Whether the pixel at `(x, y)` of `image` or one of its 8 neighbours is saturated: noise takes
/// a pixel next to a clipped one under full scale now and then, so that its level reads no
/// truer than its neighbour's.
fn clipped_or_beside(image: &GrayImage, x: usize, y: usize) -> bool {
    let (width, height) = (image.width(), image.height());
    (y.saturating_sub(1)..(y + 2).min(height)).any(|ny| {
        (x.saturating_sub(1)..(x + 2).min(width)).any(|nx| image.is_saturated(ny * width + nx))
    })
}

/// Grey closing of `values` (row-major, `width` wide) by a square of side `2 radius + 1`, edges
/// replicated: the maximum over each window, then the minimum over each window of that.
pub fn closing(values: &mut [f32], width: usize, height: usize, radius: usize) {
    if width == 0 || height == 0 {
        return;
    }
    let mut scratch = RunningExtreme::new(width, radius);
    for row in values.chunks_exact_mut(width) {
        scratch.apply(row, larger);
    }
    down_columns(values, width, height, radius, larger);
    down_columns(values, width, height, radius, smaller);
    for row in values.chunks_exact_mut(width) {
        scratch.apply(row, smaller);
    }
}

/// [`RunningExtreme`] down every column of `values` at once, a whole row at a time, so that
/// memory is read in order.
fn down_columns(
    values: &mut [f32],
    width: usize,
    height: usize,
    radius: usize,
    pick: impl Fn(f32, f32) -> f32 + Copy,
) {
    let window = 2 * radius + 1;
    let len = height + 2 * radius;
    let mut forward = vec![0.0f32; len * width];
    let mut backward = vec![0.0f32; len * width];
    {
        // Padded row `p` is row `p - radius`, edges replicated.
        let source =
            |p: usize| &values[p.saturating_sub(radius).min(height - 1) * width..][..width];
        for start in (0..len).step_by(window) {
            let end = (start + window).min(len);
            forward[start * width..][..width].copy_from_slice(source(start));
            for p in start + 1..end {
                let (done, rest) = forward.split_at_mut(p * width);
                let previous = &done[(p - 1) * width..];
                for ((out, &f), &v) in rest[..width].iter_mut().zip(previous).zip(source(p)) {
                    *out = pick(f, v);
                }
            }
            backward[(end - 1) * width..][..width].copy_from_slice(source(end - 1));
            for p in (start..end - 1).rev() {
                let (head, after) = backward.split_at_mut((p + 1) * width);
                let next = &after[..width];
                for ((out, &b), &v) in head[p * width..].iter_mut().zip(next).zip(source(p)) {
                    *out = pick(b, v);
                }
            }
        }
    }
    for (y, row) in values.chunks_exact_mut(width).enumerate() {
        let (b, f) = (
            &backward[y * width..][..width],
            &forward[(y + window - 1) * width..][..width],
        );
        for ((out, &b), &f) in row.iter_mut().zip(b).zip(f) {
            *out = pick(b, f);
        }
    }
}

/// The larger of two levels; unlike `f32::max`, no care for NaN (levels are never NaN), which
/// keeps it one instruction.
fn larger(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// The smaller of two levels (see [`larger`]).
fn smaller(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// The van Herk / Gil-Werman running maximum or minimum: three comparisons per sample whatever
/// the window's size. Holds its buffers so that rows of one image reuse them.
struct RunningExtreme {
    radius: usize,
    padded: Vec<f32>,
    forward: Vec<f32>,
    backward: Vec<f32>,
}

impl RunningExtreme {
    fn new(longest: usize, radius: usize) -> RunningExtreme {
        let capacity = longest + 2 * radius;
        RunningExtreme {
            radius,
            padded: Vec::with_capacity(capacity),
            forward: vec![0.0; capacity],
            backward: vec![0.0; capacity],
        }
    }

    /// Replaces each sample of `line` by `pick` over the `2 radius + 1` samples around it.
    fn apply(&mut self, line: &mut [f32], pick: impl Fn(f32, f32) -> f32 + Copy) {
        let (n, r) = (line.len(), self.radius);
        let window = 2 * r + 1;
        let (Some(&first), Some(&last)) = (line.first(), line.last()) else {
            return;
        };
        self.padded.clear();
        self.padded.extend(std::iter::repeat_n(first, r));
        self.padded.extend_from_slice(line);
        self.padded.extend(std::iter::repeat_n(last, r));
        let len = self.padded.len();
        let (padded, forward, backward) = (&self.padded, &mut self.forward, &mut self.backward);
        // Within each block of `window` samples: the extreme from the block's start up to each
        // sample, and from each sample to the block's end.
        for start in (0..len).step_by(window) {
            let end = (start + window).min(len);
            forward[start] = padded[start];
            for i in start + 1..end {
                forward[i] = pick(forward[i - 1], padded[i]);
            }
            backward[end - 1] = padded[end - 1];
            for i in (start..end - 1).rev() {
                backward[i] = pick(backward[i + 1], padded[i]);
            }
        }
        // A window starting at `i` spans the end of one block and the start of the next.
        for (i, out) in line.iter_mut().enumerate().take(n) {
            *out = pick(backward[i], forward[i + window - 1]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::test_noise::Lcg;

    fn direct_closing(values: &[f32], width: usize, height: usize, radius: usize) -> Vec<f32> {
        let extreme = |v: &[f32], pick: fn(f32, f32) -> f32, init: f32| -> Vec<f32> {
            let r = radius as isize;
            (0..width * height)
                .map(|i| {
                    let (x, y) = ((i % width) as isize, (i / width) as isize);
                    let mut e = init;
                    for dy in -r..=r {
                        for dx in -r..=r {
                            let xx = (x + dx).clamp(0, width as isize - 1) as usize;
                            let yy = (y + dy).clamp(0, height as isize - 1) as usize;
                            e = pick(e, v[yy * width + xx]);
                        }
                    }
                    e
                })
                .collect()
        };
        let dilated = extreme(values, f32::max, f32::MIN);
        extreme(&dilated, f32::min, f32::MAX)
    }

    #[test]
    fn closing_equals_the_direct_maximum_then_minimum_over_each_window() {
        let mut noise = Lcg::new(11);
        for (width, height, radius) in [(23, 17, 3), (1, 9, 2), (9, 1, 4), (7, 5, 10), (40, 3, 0)] {
            let values: Vec<f32> = (0..width * height)
                .map(|_| noise.next_bits() as f32 / 65536.0)
                .collect();
            let mut fast = values.clone();
            closing(&mut fast, width, height, radius);
            assert_eq!(
                fast,
                direct_closing(&values, width, height, radius),
                "{width}x{height} r {radius}"
            );
        }
    }

    #[test]
    fn an_image_without_glare_is_left_alone() {
        // A dark bar on a noisy background.
        let (w, h) = (80, 40);
        let mut lcg = Lcg::new(5);
        let pixels: Vec<u8> = (0..w * h)
            .map(|i| {
                let noise = lcg.levels(3);
                let bar = if (18..23).contains(&(i / w)) { 60 } else { 0 };
                (150 - bar + noise) as u8
            })
            .collect();
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        assert_eq!(
            remove_glare(&image, &image, 150.0 / 255.0, 2.0 / 255.0),
            None
        );
    }

    #[test]
    fn sixteen_bit_images_lose_the_same_glare() {
        // A bar under a glint that rises smoothly to its peak, from a step well over the limit
        // (so that rounding cannot decide what counts as glare), in 8 and 16 bits.
        let (w, h) = (90, 41);
        let level = |i: usize| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let bar = if (18.0..23.0).contains(&y) { 60.0 } else { 0.0 };
            let glint = if x >= 45.0 {
                90.0 * (-0.5 * ((x - 80.0) / 25.0).powi(2)).exp()
            } else {
                0.0
            };
            150.0 - bar + glint
        };
        let narrow = GrayImage::from_u8(w, h, (0..w * h).map(|i| level(i) as u8).collect());
        let wide = GrayImage::from_u16(
            w,
            h,
            (0..w * h).map(|i| (level(i) * 257.0) as u16).collect(),
        );
        let (narrow, wide) = (narrow.unwrap(), wide.unwrap());
        let (sigma, background) = (2.0 / 255.0, 150.0 / 255.0);
        let Some(GrayImage::U8 { pixels: a, .. }) =
            remove_glare(&narrow, &narrow, background, sigma)
        else {
            panic!("8-bit glare not removed");
        };
        let Some(GrayImage::U16 { pixels: b, .. }) = remove_glare(&wide, &wide, background, sigma)
        else {
            panic!("16-bit glare not removed");
        };
        for (i, (&a, &b)) in a.iter().zip(&b).enumerate() {
            assert!(
                (f64::from(a) - f64::from(b) / 257.0).abs() <= 1.5,
                "pixel {i}: {a} vs {b}"
            );
        }
        // Under the glint's peak the bar reads as dark as outside it, within the glint's bend.
        assert!(
            (i32::from(a[20 * w + 80]) - 90).abs() <= 6,
            "{}",
            a[20 * w + 80]
        );
    }

    #[test]
    fn saturated_glare_is_kept() {
        let (w, h) = (60, 30);
        let pixels: Vec<u8> = (0..w * h)
            .map(|i| if i % w >= 30 { 255 } else { 150 })
            .collect();
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        // Nothing but saturation: nothing to take off.
        assert_eq!(
            remove_glare(&image, &image, 150.0 / 255.0, 2.0 / 255.0),
            None
        );
    }
}
