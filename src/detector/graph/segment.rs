//! Segmentation for the graph method: flat-field correction when the lighting is measurably
//! uneven, and for faint fibers a noise-aware threshold with hysteresis in place of Otsu; beyond
//! the paper (issue 6, "Segmentation that holds up", extending sections 3.1 and 3.5).
//!
//! The paper leaves two decisions to the user: whether to run the 50x50 median (wet images) and
//! whether Otsu's level means anything (it does not when the fibers are faint: on a histogram
//! that is nearly all background noise Otsu splits the noise). Both are measured here instead.
//!
//! * Lighting: the background is estimated on a coarse grid (the median of each
//!   [`BLOCK`]x[`BLOCK`] block, then a median over [`GRID_WINDOW`]x[`GRID_WINDOW`] blocks, so
//!   fibers and reflections narrower than a few blocks do not pull it), and when its relative
//!   range exceeds `uneven_lighting_threshold` the image is divided by its bilinear
//!   interpolation, the flat-field formula of [`flat_field`](crate::detector::background::flat_field).
//! * Hollow fibers: before the paper's hole filling, the lumen between a hollow fiber's two dark
//!   walls, lighter than Otsu's level but darker than the background, is filled
//!   ([`lumen`](super::lumen)), so the fiber is one object and not two walls joined at a tip.
//!   When the scale is known, so is a lumen of any shade between walls thinner than
//!   10 µm: alone, such walls would be cut as lines.
//! * Contrast: the background's level and noise are the median and the scaled median absolute
//!   deviation of the image. When Otsu's level lies closer to the background than
//!   `faint_separation_sigmas` noise deviations, or none of the objects Otsu finds spans the
//!   shortest fiber (dark trash among faint fibers pulls Otsu's level far from the
//!   background, and only the trash lies beyond it), the image is smoothed (two 5x5 box passes)
//!   and pixels `faint_seed_sigmas` deviations of the smoothed noise darker than the background
//!   seed the fibers, which grow into connected pixels `faint_grow_sigmas` deviations darker.
//!   Each object found so is then cut back to its fiber's width on an image smoothed only by a
//!   3x3 mean ([`tight_mask`](super::tight_mask)), and faint tips are followed in that image.
//!   Otherwise Otsu's mask is used as the paper does, with two safeguards for bright specular
//!   reflections, which the paper's images did not have: the fibers' side of the background is
//!   decided by the pixels far ([`TAIL_SIGMAS`] deviations) from it, dark unless the light ones
//!   outnumber the dark ones [`LIGHT_MAJORITY`] times, not by the smaller side of Otsu's split,
//!   and when Otsu splits the background from the reflections, its level is
//!   taken again on the fibers' side of the background only.

use std::borrow::Cow;

use crate::detector::components::Components;
use crate::detector::config::micrometres_in_pixels;
use crate::detector::fill_holes::fill_holes_in;
use crate::detector::graph::box_blur::{box_blur, box_blur_in_place};
use crate::detector::graph::glare::{block_centre_weights, remove_glare};
use crate::detector::graph::holes::{fill_narrow_holes, widest_hole_px};
use crate::detector::graph::hysteresis::grow;
use crate::detector::graph::lines::{cut_joining_lines, cut_thin_lines};
use crate::detector::graph::lumen::{fill_lumens, LumenSize};
use crate::detector::graph::tight_mask::tighten;
use crate::detector::segment::{background_corrected, Segmentation};
use crate::detector::threshold::{
    histogram, minority_side, otsu_level_from_histogram, split_at_level, Thresholded, BINS,
};
use crate::detector::{DetectorConfig, GrayImage, Mask, Polarity};

/// The least noise deviation a level is measured against, unit intensity (a quarter of an 8-bit
/// level): a noise-free image measures none.
pub const MIN_NOISE_SIGMA: f32 = 1.0 / 1024.0;
/// Side of the blocks whose medians form the coarse background grid, px.
pub const BLOCK: usize = 16;
/// Side of the median window over the grid, blocks (144 px at [`BLOCK`] 16: wider than any
/// fiber at the cell's zooms, narrower than a droplet's gradient).
pub const GRID_WINDOW: usize = 9;

/// Deviations from the background beyond which a pixel surely belongs to an object, not to noise;
/// their counts on either side decide the fibers' side ([`LIGHT_MAJORITY`]).
pub const TAIL_SIGMAS: f32 = 6.0;

/// How many times more surely-object pixels the light side needs than the dark side for the
/// fibers to be taken as light. Light from a specular glint adds to a bright-field image, and
/// on a wet sample the glints can cover as much of it as the fibers do; nothing comparable
/// darkens a dark-field image, whose light fibers outnumber its dark pixels a thousandfold.
pub const LIGHT_MAJORITY: u64 = 10;

/// The fibers' side from the counts of surely-object pixels on either side of the background;
/// `None` when there are none (a faint image).
fn fibers_side(darker: u64, lighter: u64) -> Option<Polarity> {
    if darker == 0 && lighter == 0 {
        None
    } else if lighter > LIGHT_MAJORITY.saturating_mul(darker) {
        Some(Polarity::Light)
    } else {
        Some(Polarity::Dark)
    }
}

/// The widest lumen of a hollow fiber, µm: the widest fibers are 70 µm across, their walls a few
/// micrometres thick.
const MAX_LUMEN_UM: f64 = 40.0;
/// The widest lumen without a known scale, px.
const MAX_LUMEN_PX: f64 = 16.0;
/// The thickest wall, µm, around a lumen of any shade: thinner than the masks of the thinnest
/// fibers (16 µm thick, their masks a few micrometres narrower), so that two fibers lying side
/// by side are not taken for the walls of one. Without a known scale, only lumens darker than
/// the background are filled.
const MAX_WALL_UM: f64 = 10.0;
/// The shortest stretch of lumen filled, µm: a lumen runs along the fiber, while the blurred
/// wedge between a fibril and the fiber it leaves is dark for a few pixels only (at 40 µm,
/// fibril roots of the project's own set were filled and their tails kept).
const MIN_LUMEN_LENGTH_UM: f64 = 60.0;
/// The shortest stretch of lumen filled without a known scale, px.
const MIN_LUMEN_LENGTH_PX: f64 = 20.0;

/// Surely light pixels (see [`TAIL_SIGMAS`]) an image of dark fibers needs before glare is
/// looked for: a few hot pixels are not worth a closing of the whole frame.
pub const MIN_GLARE_PIXELS: u64 = 16;

/// What [`segment_graph`] decided, with the segmentation.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphSegmentation {
    pub segmentation: Segmentation,
    /// Relative range `(max - min) / max` of the coarse background estimate.
    pub unevenness: f64,
    /// Whether the fibers were found as faint ones (noise-aware hysteresis) instead of by Otsu.
    pub faint: bool,
    /// The flat-field corrected image, when it was corrected (automatically or by
    /// `median_window`).
    pub corrected_image: Option<GrayImage>,
    /// The corrected image (or the input) with the light of specular glints taken off
    /// ([`remove_glare`]), when it had any: the fibers were found in it.
    pub glare_free_image: Option<GrayImage>,
    /// The 3x3 mean of the image the fibers were found in, when they were found as faint ones:
    /// faint tips are followed in it, where single pixels are too noisy to follow.
    pub smoothed_image: Option<GrayImage>,
    /// Background level of the image faint tips are followed in (the smoothed image when there
    /// is one, else the image the fibers were found in), unit intensity.
    pub background: f32,
    /// Noise deviation of that background, unit intensity.
    pub noise_sigma: f32,
}

impl GraphSegmentation {
    /// Whether the image was flat-field corrected (automatically or by `median_window`).
    pub fn corrected(&self) -> bool {
        self.corrected_image.is_some()
    }
}

/// Segments `image` for the graph method; see the module documentation. An explicit
/// `median_window` is honoured as in the paper pipeline and replaces the automatic correction.
///
/// ```
/// use fiber_ends::detector::{DetectorConfig, GrayImage};
/// use fiber_ends::detector::graph::segment::segment_graph;
/// // A faint dark bar (12 levels) on a noisy background of 200: Otsu would split the noise.
/// let (w, h) = (200, 120);
/// let mut state = 12345u32;
/// let mut noise = || {
///     state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
///     ((state >> 16) % 9) as i32 - 4
/// };
/// let pixels: Vec<u8> = (0..w * h)
///     .map(|i| {
///         let (x, y) = (i % w, i / w);
///         let bar = (30..170).contains(&x) && (55..63).contains(&y);
///         (200 - if bar { 12 } else { 0 } + noise()) as u8
///     })
///     .collect();
/// let image = GrayImage::from_u8(w, h, pixels).unwrap();
/// let s = segment_graph(&image, &DetectorConfig::default());
/// assert!(s.faint);
/// assert_eq!(s.segmentation.info().len(), 1);
/// assert!(s.segmentation.mask.get(100, 59));
/// ```
pub fn segment_graph(image: &GrayImage, config: &DetectorConfig) -> GraphSegmentation {
    let params = &config.graph;
    let (corrected_image, unevenness) = if config.median_window > 1 {
        (background_corrected(image, config), 0.0)
    } else if params.auto_background {
        let grid = CoarseBackground::estimate(image);
        let unevenness = grid.unevenness();
        if unevenness > params.uneven_lighting_threshold {
            (Cow::Owned(grid.flatten(image)), unevenness)
        } else {
            (Cow::Borrowed(image), unevenness)
        }
    } else {
        (Cow::Borrowed(image), 0.0)
    };
    let noise = NoiseLevel::of_image(&corrected_image);
    let counts = histogram(&corrected_image);
    let sides = SideCounts::of(&counts, noise);
    let polarity = fibers_polarity(&corrected_image, &counts, sides, config.polarity);
    let glare_removed =
        if params.remove_glare && polarity == Polarity::Dark && sides.lighter >= MIN_GLARE_PIXELS {
            remove_glare(&corrected_image, image, noise.median, noise.sigma)
        } else {
            None
        };
    let (visible_noise, visible_counts) = (noise, counts);
    let (input, noise, counts) = match &glare_removed {
        Some(removed) => (removed, NoiseLevel::of_image(removed), histogram(removed)),
        None => (corrected_image.as_ref(), noise, counts),
    };
    let mut otsu = fiber_side_threshold(input, counts, polarity, noise);
    if glare_removed.is_some() {
        // Taking the glare off also deepens the background between two glints close together,
        // and nothing in the pixels tells it from a fiber under glare: what was found only
        // without the glare is kept where it grows out of an object seen with the glare in.
        let seen = fiber_side_threshold(&corrected_image, visible_counts, polarity, visible_noise);
        otsu.fibers = grow(&seen.fibers, &otsu.fibers);
    }
    let otsu_gap = (f64::from(noise.median) - otsu.level).abs();
    let close_to_background = otsu_gap < params.faint_separation_sigmas * f64::from(noise.sigma);
    // Otsu's level splits the background from whatever is darkest: dark trash in an image of
    // faint fibers pulls it far from the background, and only the trash is found. When nothing
    // Otsu finds spans the shortest fiber, the fibers, if any, are faint.
    let shortest_fiber_px = params.shortest_fiber_px(config.meters_per_pixel);
    let otsu_objects = (!close_to_background).then(|| {
        let mut fibers = otsu.fibers;
        let in_px = |um: f64, px: f64| micrometres_in_pixels(um, config.meters_per_pixel, px);
        fill_lumens(
            &mut fibers,
            input,
            noise.median,
            noise.sigma,
            otsu.polarity,
            LumenSize {
                max_gap: in_px(MAX_LUMEN_UM, MAX_LUMEN_PX).round() as usize,
                min_length: in_px(MIN_LUMEN_LENGTH_UM, MIN_LUMEN_LENGTH_PX),
                max_wall: in_px(MAX_WALL_UM, 0.0).floor() as usize,
            },
        );
        fill_narrow_holes(&mut fibers, widest_hole_px(config.meters_per_pixel));
        cut_thin_lines(&mut fibers, params.line_width_px(config.meters_per_pixel));
        cut_joining_lines(
            &mut fibers,
            params.joining_line_width_px(config.meters_per_pixel),
        );
        let filled = fibers;
        let labelled = Components::label(&filled);
        (filled, labelled)
    });
    let otsu_objects = otsu_objects.filter(|(_, labelled)| {
        labelled
            .info
            .iter()
            .any(|c| c.major_axis_length >= shortest_fiber_px)
    });
    let faint = otsu_objects.is_none();
    let (filled, labelled, polarity, smoothed) = match otsu_objects {
        Some((filled, labelled)) => (filled, labelled, otsu.polarity, None),
        None => {
            let found = faint_fibers(&input.to_unit_f32(), input.width(), input.height(), config);
            let filled = fill_holes_in(found.mask);
            let labelled = Components::label(&filled);
            (
                filled,
                labelled,
                found.polarity,
                Some(found.lightly_smoothed),
            )
        }
    };
    let (background, noise_sigma) = match &smoothed {
        Some(smoothed) => (smoothed.noise.median, smoothed.noise.sigma),
        None => (noise.median, noise.sigma),
    };
    let found = labelled.info.len();
    let components = labelled.into_filtered(config.min_object_pixels, 0.0);
    // Every foreground pixel is labelled, so with nothing dropped the mask is `filled` itself.
    let mask = if components.info.len() == found {
        filled
    } else {
        components.mask()
    };
    GraphSegmentation {
        segmentation: Segmentation {
            mask,
            components,
            threshold: otsu.level,
            polarity,
        },
        unevenness,
        faint,
        background,
        noise_sigma,
        corrected_image: match corrected_image {
            Cow::Owned(image) => Some(image),
            Cow::Borrowed(_) => None,
        },
        glare_free_image: glare_removed,
        smoothed_image: smoothed.map(|s| s.image),
    }
}

/// The background level and noise of an image in unit intensities: the median and 1.4826 times
/// the median absolute deviation (the standard deviation for Gaussian noise), robust to the
/// fibers as long as they cover well under half of the image.
#[derive(Clone, Copy, Debug, PartialEq)]
struct NoiseLevel {
    median: f32,
    sigma: f32,
}

impl NoiseLevel {
    /// How far `value` lies from the background towards the fibers' side, unit intensity.
    fn towards_fibers(&self, value: f32, polarity: Polarity) -> f32 {
        polarity.towards_fibers(value, self.median)
    }

    /// The noise deviation, kept away from zero: noise-free flat images have no faint fibers to
    /// find.
    fn sigma_above_zero(&self) -> f32 {
        self.sigma.max(MIN_NOISE_SIGMA)
    }

    fn of(values: &[f32]) -> NoiseLevel {
        let sample = values.iter().step_by(sample_step(values.len())).copied();
        NoiseLevel::of_sample(sample.collect())
    }

    /// [`NoiseLevel::of`] the image's unit intensities, scaling only the pixels sampled.
    fn of_image(image: &GrayImage) -> NoiseLevel {
        let step = sample_step(image.width() * image.height());
        let sample = match image {
            GrayImage::U8 { pixels, .. } => {
                let mut counts = [0usize; 256];
                for &p in pixels.iter().step_by(step) {
                    counts[usize::from(p)] += 1;
                }
                return NoiseLevel::of_counts(&counts);
            }
            GrayImage::U16 { pixels, .. } => pixels
                .iter()
                .step_by(step)
                .map(|&p| p as f32 / 65535.0)
                .collect(),
        };
        NoiseLevel::of_sample(sample)
    }

    /// [`NoiseLevel::of_sample`] of 8-bit samples given by their counts: the same order
    /// statistics of the same unit values, from 256 distinct values instead of every sample.
    fn of_counts(counts: &[usize; 256]) -> NoiseLevel {
        let unit = |value: usize| value as f32 / 255.0;
        let total: usize = counts.iter().sum();
        if total == 0 {
            return NoiseLevel::of_sample(Vec::new());
        }
        let mid = total / 2;
        let value_at_rank = |sorted: &mut dyn Iterator<Item = (f32, usize)>| {
            let mut below = 0;
            for (value, count) in sorted {
                below += count;
                if below > mid {
                    return value;
                }
            }
            0.0
        };
        let median = value_at_rank(&mut counts.iter().enumerate().map(|(v, &c)| (unit(v), c)));
        let mut deviations: Vec<(f32, usize)> = counts
            .iter()
            .enumerate()
            .filter(|&(_, &c)| c > 0)
            .map(|(v, &c)| ((unit(v) - median).abs(), c))
            .collect();
        deviations.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mad = value_at_rank(&mut deviations.into_iter());
        NoiseLevel {
            median,
            sigma: 1.4826 * mad,
        }
    }

    fn of_sample(mut sample: Vec<f32>) -> NoiseLevel {
        if sample.is_empty() {
            return NoiseLevel {
                median: 0.0,
                sigma: 0.0,
            };
        }
        let mid = sample.len() / 2;
        let median = *sample.select_nth_unstable_by(mid, f32::total_cmp).1;
        for v in &mut sample {
            *v = (*v - median).abs();
        }
        let mad = *sample.select_nth_unstable_by(mid, f32::total_cmp).1;
        NoiseLevel {
            median,
            sigma: 1.4826 * mad,
        }
    }
}

/// Every how many pixels the noise level is sampled: a few hundred thousand samples are plenty
/// for two order statistics and keep it cheap.
fn sample_step(pixels: usize) -> usize {
    (pixels / 200_000).max(1)
}

/// How many pixels lie surely ([`TAIL_SIGMAS`] deviations) darker and lighter than the
/// background.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SideCounts {
    darker: u64,
    lighter: u64,
}

impl SideCounts {
    fn of(counts: &[u64; BINS], noise: NoiseLevel) -> SideCounts {
        let median_bin = SideCounts::median_bin(noise);
        let tail_bins = ((TAIL_SIGMAS * noise.sigma * 255.0).ceil() as usize).max(1);
        SideCounts {
            darker: counts[..median_bin.saturating_sub(tail_bins)].iter().sum(),
            lighter: counts[(median_bin + tail_bins + 1).min(BINS)..]
                .iter()
                .sum(),
        }
    }

    fn median_bin(noise: NoiseLevel) -> usize {
        ((noise.median * 255.0).round() as usize).min(BINS - 1)
    }
}

/// The fibers' side of the background: `setting` unless it is `Auto`, else decided by `sides`
/// ([`fibers_side`]), and by the paper's minority rule when no pixel lies surely on either side.
fn fibers_polarity(
    image: &GrayImage,
    counts: &[u64; BINS],
    sides: SideCounts,
    setting: Polarity,
) -> Polarity {
    match setting {
        Polarity::Auto => fibers_side(sides.darker, sides.lighter)
            .unwrap_or_else(|| minority_side(image, counts, otsu_level_from_histogram(counts))),
        forced => forced,
    }
}

/// Otsu's threshold on the fibers' side of the background (see the module documentation).
fn fiber_side_threshold(
    image: &GrayImage,
    mut counts: [u64; BINS],
    polarity: Polarity,
    noise: NoiseLevel,
) -> Thresholded {
    let median_bin = SideCounts::median_bin(noise);
    let otsu_level = otsu_level_from_histogram(&counts);
    let light = polarity == Polarity::Light;
    let mut level = otsu_level;
    let median = f64::from(noise.median);
    if (light && level <= median) || (!light && level >= median) {
        // Otsu split the background from objects on the other side (reflections in a droplet):
        // fold that side into the background's bin and split again.
        let folded: u64 = if light {
            counts[..median_bin].iter_mut().map(std::mem::take).sum()
        } else {
            counts[median_bin + 1..]
                .iter_mut()
                .map(std::mem::take)
                .sum()
        };
        counts[median_bin] += folded;
        level = otsu_level_from_histogram(&counts);
    }
    Thresholded {
        fibers: split_at_level(image, level, light),
        level,
        polarity,
    }
}

/// What [`faint_fibers`] found.
struct FaintFibers {
    mask: Mask,
    polarity: Polarity,
    lightly_smoothed: Smoothed,
}

/// An image smoothed by a 3x3 mean, with its background level and noise.
struct Smoothed {
    image: GrayImage,
    noise: NoiseLevel,
}

/// Faint fibers by hysteresis on the heavily smoothed image, each cut back to its own width on
/// the lightly smoothed one; their polarity; and the lightly smoothed image.
fn faint_fibers(unit: &[f32], width: usize, height: usize, config: &DetectorConfig) -> FaintFibers {
    let params = &config.graph;
    let mut smoothed = unit.to_vec();
    box_blur_in_place(&mut smoothed, width, height, 2);
    box_blur_in_place(&mut smoothed, width, height, 2);
    let noise = NoiseLevel::of(&smoothed);
    let sigma = noise.sigma_above_zero();
    let seed = params.faint_seed_sigmas as f32 * sigma;
    let weak = params.faint_grow_sigmas as f32 * sigma;
    let polarity = match config.polarity {
        Polarity::Auto => {
            let count = |beyond: &dyn Fn(f32) -> bool| {
                smoothed.iter().filter(|&&v| beyond(v)).count() as u64
            };
            let darker = count(&|v| v < noise.median - seed);
            let lighter = count(&|v| v > noise.median + seed);
            fibers_side(darker, lighter).unwrap_or(Polarity::Dark)
        }
        forced => forced,
    };
    let contrast = |v: f32| noise.towards_fibers(v, polarity);
    let seeds = Mask {
        width,
        height,
        data: smoothed.iter().map(|&v| contrast(v) > seed).collect(),
    };
    let grow_into = Mask {
        width,
        height,
        data: smoothed.iter().map(|&v| contrast(v) > weak).collect(),
    };
    let grown = grow(&seeds, &grow_into);
    let light = box_blur(unit, width, height, 1);
    let light_noise = NoiseLevel::of(&light);
    let light_contrast: Vec<f32> = light
        .iter()
        .map(|&v| light_noise.towards_fibers(v, polarity))
        .collect();
    let mask = tighten(&grown, &light_contrast, light_noise.sigma_above_zero());
    let pixels = light
        .iter()
        // Rounded half up: the values are never negative, and the cast truncates.
        .map(|&v| (v.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16)
        .collect();
    // The blur keeps the input's size, which `GrayImage` accepted.
    let image = GrayImage::U16 {
        width,
        height,
        pixels,
    };
    FaintFibers {
        mask,
        polarity,
        lightly_smoothed: Smoothed {
            image,
            noise: light_noise,
        },
    }
}

/// The background on a coarse grid of block medians, median-filtered over the grid.
struct CoarseBackground {
    columns: usize,
    rows: usize,
    /// Unit intensities, row-major.
    values: Vec<f32>,
}

impl CoarseBackground {
    fn estimate(image: &GrayImage) -> CoarseBackground {
        // Block medians of the raw samples, and their medians over the grid: unit scaling is
        // monotone and one-to-one, so the median sample scaled is the median of the scaled
        // block, without a float copy of the whole frame or float comparisons.
        let (block_medians, full_scale) = match image {
            GrayImage::U8 {
                width,
                height,
                pixels,
            } => (block_medians_u8(pixels, *width, *height), 255.0),
            GrayImage::U16 {
                width,
                height,
                pixels,
            } => (block_medians(pixels, *width, *height), 65535.0),
        };
        let columns = image.width().div_ceil(BLOCK).max(1);
        let rows = image.height().div_ceil(BLOCK).max(1);
        let values = window_medians(&block_medians, columns, rows, GRID_WINDOW / 2)
            .into_iter()
            .map(|median| f32::from(median) / full_scale)
            .collect();
        CoarseBackground {
            columns,
            rows,
            values,
        }
    }

    /// `(max - min) / max` of the grid; 0 for a black image.
    fn unevenness(&self) -> f64 {
        let max = self.values.iter().copied().fold(f32::MIN, f32::max);
        let min = self.values.iter().copied().fold(f32::MAX, f32::min);
        if max <= 0.0 {
            0.0
        } else {
            f64::from((max - min) / max)
        }
    }

    /// The grid interpolated bilinearly at pixel `(x, y)`, block centres at the grid points: the
    /// definition [`flatten`](Self::flatten) is tested against.
    #[cfg(test)]
    fn at(&self, x: usize, y: usize) -> f32 {
        let gx = ((x as f32 + 0.5) / BLOCK as f32 - 0.5).clamp(0.0, (self.columns - 1) as f32);
        let gy = ((y as f32 + 0.5) / BLOCK as f32 - 0.5).clamp(0.0, (self.rows - 1) as f32);
        let (x0, y0) = (gx.floor() as usize, gy.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.columns - 1), (y0 + 1).min(self.rows - 1));
        let (fx, fy) = (gx - x0 as f32, gy - y0 as f32);
        let v = |cx: usize, cy: usize| self.values[cy * self.columns + cx];
        let top = v(x0, y0) * (1.0 - fx) + v(x1, y0) * fx;
        let bottom = v(x0, y1) * (1.0 - fx) + v(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// `image * mean(background) / background`, rounded and clamped to the sample range.
    ///
    /// The bilinear interpolation is separated: every grid row is interpolated along the
    /// columns once, and each image row blends the two interpolated grid rows around it, so a
    /// pixel costs one blend, one division and one multiplication in loops the compiler
    /// vectorizes (the test-only `at` per pixel cost more than the rest of the graph pipeline).
    fn flatten(&self, image: &GrayImage) -> GrayImage {
        let mean = self.values.iter().sum::<f32>() / self.values.len() as f32;
        let (w, h) = (image.width(), image.height());
        let column_cells = block_centre_weights(w, self.columns, BLOCK);
        let row_cells = block_centre_weights(h, self.rows, BLOCK);
        let grid_row_across = |gy: usize| -> Vec<f32> {
            let row = &self.values[gy * self.columns..][..self.columns];
            column_cells
                .iter()
                .map(|&(x0, x1, fx)| row[x0] * (1.0 - fx) + row[x1] * fx)
                .collect()
        };
        let across: Vec<Vec<f32>> = (0..self.rows).map(grid_row_across).collect();
        let mut fill_gains = |y: usize, gains: &mut [f32]| {
            let (y0, y1, fy) = row_cells[y];
            let (top, bottom) = (&across[y0], &across[y1]);
            for ((g, &t), &u) in gains.iter_mut().zip(top).zip(bottom) {
                let background = t * (1.0 - fy) + u * fy;
                *g = mean / background.max(1.0 / 65535.0);
            }
        };
        match image {
            GrayImage::U8 { pixels, .. } => GrayImage::U8 {
                width: w,
                height: h,
                pixels: scale_rows(pixels, w, &mut fill_gains, |p, g| {
                    round_to_u8((f32::from(p) * g).min(255.0))
                }),
            },
            GrayImage::U16 { pixels, .. } => GrayImage::U16 {
                width: w,
                height: h,
                pixels: scale_rows(pixels, w, &mut fill_gains, |p, g| {
                    (f32::from(p) * g + 0.5).min(65535.0) as u16
                }),
            },
        }
    }
}

/// `value` in `0.0..=255.0` rounded to the nearest integer (ties to even). Adding 1.5 * 2^23
/// leaves the rounded integer in the low mantissa bits; unlike an `as` cast, whose saturation
/// the compiler keeps scalar, this vectorizes, and it was most of the flat field's time.
#[inline]
fn round_to_u8(value: f32) -> u8 {
    const ROUND: f32 = 12_582_912.0;
    ((value.max(0.0) + ROUND).to_bits() & 0xFF) as u8
}

/// Each `width`-sample row of `pixels` scaled by the gains `fill_gains` writes for that row.
fn scale_rows<T: Copy>(
    pixels: &[T],
    width: usize,
    fill_gains: &mut impl FnMut(usize, &mut [f32]),
    scale: impl Fn(T, f32) -> T,
) -> Vec<T> {
    let mut gains = vec![0.0f32; width];
    let mut out = pixels.to_vec();
    for (y, row) in out.chunks_exact_mut(width.max(1)).enumerate() {
        fill_gains(y, &mut gains);
        for (p, &g) in row.iter_mut().zip(&gains) {
            *p = scale(*p, g);
        }
    }
    out
}

/// The median (at rank `len / 2`, as a selection gives it) of every `(2 half + 1)`-square
/// window of the `columns` x `rows` grid `values`, windows clipped at the edges.
///
/// Huang's running histogram: along a grid row the window gains one column and loses one, and
/// the median moves from where it was by the few ranks that changed. The histogram is over
/// the ranks of the grid's distinct values, so 16-bit samples cost no more than 8-bit ones.
fn window_medians(values: &[u16], columns: usize, rows: usize, half: usize) -> Vec<u16> {
    let mut distinct = values.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    let ranks: Vec<usize> = values
        .iter()
        .map(|v| distinct.partition_point(|d| d < v))
        .collect();
    let mut counts = vec![0usize; distinct.len()];
    let mut medians = Vec::with_capacity(values.len());
    for gy in 0..rows {
        let window_rows = gy.saturating_sub(half)..(gy + half + 1).min(rows);
        let ranks = &ranks;
        let column = |gx: usize| window_rows.clone().map(move |y| ranks[y * columns + gx]);
        // The running median `median` with `below` window values of smaller rank.
        let (mut median, mut below, mut len) = (0usize, 0usize, 0usize);
        for gx in 0..half.min(columns) {
            for r in column(gx) {
                counts[r] += 1;
                len += 1;
                below += usize::from(r < median);
            }
        }
        for gx in 0..columns {
            if gx + half < columns {
                for r in column(gx + half) {
                    counts[r] += 1;
                    len += 1;
                    below += usize::from(r < median);
                }
            }
            if gx > half {
                for r in column(gx - half - 1) {
                    counts[r] -= 1;
                    len -= 1;
                    below -= usize::from(r < median);
                }
            }
            let mid = len / 2;
            while below > mid {
                median -= 1;
                below -= counts[median];
            }
            while below + counts[median] <= mid {
                below += counts[median];
                median += 1;
            }
            medians.push(distinct[median]);
        }
        for gx in columns.saturating_sub(half + 1)..columns {
            for r in column(gx) {
                counts[r] -= 1;
            }
        }
    }
    medians
}

/// The median sample of every [`BLOCK`]x[`BLOCK`] block (the upper middle of an even count, as
/// a selection at `len / 2` gives it).
fn block_medians<T: Copy + Ord + Into<u16>>(pixels: &[T], width: usize, height: usize) -> Vec<u16> {
    let mut block = Vec::with_capacity(BLOCK * BLOCK);
    for_each_block(pixels, width, height, |rows| {
        block.clear();
        for row in rows {
            block.extend_from_slice(row);
        }
        let mid = block.len() / 2;
        (*block.select_nth_unstable(mid).1).into()
    })
}

/// [`block_medians`] for 8-bit samples by counting, several times faster than selection on
/// blocks of 256 samples.
fn block_medians_u8(pixels: &[u8], width: usize, height: usize) -> Vec<u16> {
    for_each_block(pixels, width, height, |rows| {
        let mut counts = [0u16; 256];
        let mut len = 0;
        for row in rows {
            for &p in row {
                counts[usize::from(p)] += 1;
            }
            len += row.len();
        }
        // The sample of rank len / 2 (0-based), as the selection in `block_medians`.
        let mid = len / 2;
        let mut below = 0;
        for (value, &count) in (0u16..).zip(counts.iter()) {
            below += usize::from(count);
            if below > mid {
                return value;
            }
        }
        0
    })
}

/// `median_of` the row slices of every [`BLOCK`]x[`BLOCK`] block (smaller at the right and
/// bottom edges), row-major over the grid; 0 for the one block of an empty image.
fn for_each_block<T>(
    pixels: &[T],
    width: usize,
    height: usize,
    mut median_of: impl FnMut(&mut dyn Iterator<Item = &[T]>) -> u16,
) -> Vec<u16> {
    let columns = width.div_ceil(BLOCK).max(1);
    let rows = height.div_ceil(BLOCK).max(1);
    let mut medians = vec![0u16; columns * rows];
    if width == 0 || height == 0 {
        return medians;
    }
    for by in 0..rows {
        for bx in 0..columns {
            let (x0, x1) = (bx * BLOCK, ((bx + 1) * BLOCK).min(width));
            let mut block_rows =
                (by * BLOCK..((by + 1) * BLOCK).min(height)).map(|y| &pixels[y * width..][x0..x1]);
            medians[by * columns + bx] = median_of(&mut block_rows);
        }
    }
    medians
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::test_noise::Lcg;
    use crate::detector::threshold::threshold;

    /// A bright background falling off by `depth` from left to right, with a dark bar of
    /// `contrast` (fraction of the local background) across the middle.
    fn ramp_with_bar(depth: f64, contrast: f64) -> GrayImage {
        let (w, h) = (320, 200);
        let pixels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let light = 220.0 * (1.0 - depth * x as f64 / w as f64);
                let bar = (40..280).contains(&x) && (96..104).contains(&y);
                (light * if bar { 1.0 - contrast } else { 1.0 }).round() as u8
            })
            .collect();
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    /// A dark bar of `contrast` levels, rows 56..64, with a fibril one pixel wide and of the
    /// same darkness out of its right end, on a background of 200 with noise of +-4 levels.
    fn faint_bar_with_fibril(contrast: i32) -> GrayImage {
        let (w, h) = (240, 120);
        let mut lcg = Lcg::new(12345);
        let mut noise = || lcg.levels(4);
        let pixels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let bar = (30..170).contains(&x) && (56..64).contains(&y);
                let fibril = (170..200).contains(&x) && y == 60;
                (200 - if bar || fibril { contrast } else { 0 } + noise()) as u8
            })
            .collect();
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    #[test]
    fn a_faint_fibers_mask_has_its_width_and_leaves_out_its_fibril() {
        let image = faint_bar_with_fibril(14);
        let s = segment_graph(&image, &DetectorConfig::default());
        assert!(s.faint);
        let mask = &s.segmentation.mask;
        let across = |x: usize| (0..mask.height).filter(|&y| mask.get(x, y)).count();
        for x in [60, 100, 140] {
            assert!(
                (7..=10).contains(&across(x)),
                "{} px across at x = {x}",
                across(x)
            );
        }
        let last = (0..mask.width).rev().find(|&x| across(x) > 0).unwrap();
        assert!(last < 176, "the mask runs out to x = {last}");
        // Faint tips are followed in the lightly smoothed image, whose noise that is.
        let smoothed = s.smoothed_image.expect("a smoothed image for faint fibers");
        assert_eq!((smoothed.width(), smoothed.height()), (240, 120));
        assert!(s.noise_sigma < 2.0 / 255.0, "{}", s.noise_sigma * 255.0);
    }

    #[test]
    fn dark_trash_does_not_hide_faint_fibers() {
        // A bar 8 px wide and 240 px long, 14 levels darker than the background (about 5 noise
        // deviations), and four dark specks of trash 6 px across. Otsu's level lies between the
        // trash and everything else, far from the background, and finds only the specks.
        let image = noisy_scene(7, |x, y| {
            let bar = (40.0..280.0).contains(&x) && (96.0..104.0).contains(&y);
            let speck = [(60.0, 40.0), (150.0, 160.0), (250.0, 30.0), (300.0, 170.0)]
                .iter()
                .any(|&(cx, cy)| (x - cx).abs() < 3.0 && (y - cy).abs() < 3.0);
            if speck {
                40.0
            } else if bar {
                186.0
            } else {
                200.0
            }
        });
        let s = segment_graph(&image, &DetectorConfig::default());
        assert!(s.faint);
        let longest = s.segmentation.info().iter().map(|c| c.bbox.width).max();
        assert!(longest >= Some(230), "{longest:?}");
    }

    #[test]
    fn even_lighting_is_left_alone() {
        let s = segment_graph(&ramp_with_bar(0.0, 0.5), &DetectorConfig::default());
        assert!(!s.corrected());
        assert!(s.unevenness < 0.01, "{}", s.unevenness);
        assert!(!s.faint);
        assert_eq!(s.segmentation.info().len(), 1);
    }

    #[test]
    fn a_steep_ramp_is_corrected_and_the_bar_found_whole() {
        // With 60 % fall-off the dim right side is darker than the bar on the left.
        let s = segment_graph(&ramp_with_bar(0.6, 0.4), &DetectorConfig::default());
        assert!(s.corrected());
        assert!(s.unevenness > 0.4, "{}", s.unevenness);
        assert_eq!(s.segmentation.info().len(), 1);
        let bar = &s.segmentation.info()[0];
        assert_eq!((bar.bbox.x, bar.bbox.width), (40, 240));
        assert_eq!((bar.bbox.y, bar.bbox.height), (96, 8));
    }

    #[test]
    fn bright_reflections_do_not_make_the_fibers_light() {
        // Two spots of radius 14, 1230 px together against the bar's 1920: Otsu splits the
        // background from the spots, and the smaller side of that split is the spots.
        let image = bar_and_glints(14.0);
        assert_dark_bar_found(&image);
        // Otsu alone takes the spots.
        assert_eq!(threshold(&image, Polarity::Auto).polarity, Polarity::Light);
        // Spots of radius 30 cover three times the bar's pixels: still glints, not fibers.
        assert_dark_bar_found(&bar_and_glints(30.0));
    }

    /// A dark bar (240x8 px, 40 levels) and two saturated specular spots (75 levels) of
    /// `radius` on a noisy background.
    fn bar_and_glints(radius: f64) -> GrayImage {
        noisy_scene(7, |x, y| {
            let spot = |cx: f64, cy: f64| (x - cx).powi(2) + (y - cy).powi(2) <= radius * radius;
            if spot(60.0, 40.0) || spot(250.0, 160.0) {
                255.0
            } else if on_bar(x, y) {
                140.0
            } else {
                180.0
            }
        })
    }

    /// A dark bar (240x8 px, 60 levels) under the glints `(x, y, sigma, levels)` added to it,
    /// on a noisy background.
    fn bar_under_glints(glints: &[(f64, f64, f64, f64)]) -> GrayImage {
        noisy_scene(3, |x, y| {
            let glare: f64 = glints
                .iter()
                .map(|&(gx, gy, sigma, levels)| {
                    let r2 = (x - gx).powi(2) + (y - gy).powi(2);
                    levels * (-0.5 * r2 / (sigma * sigma)).exp()
                })
                .sum();
            let base = if on_bar(x, y) { 90.0 } else { 150.0 };
            base + glare
        })
    }

    /// Whether `(x, y)` lies on the 240x8 px bar of the scenes above.
    fn on_bar(x: f64, y: f64) -> bool {
        (40.0..280.0).contains(&x) && (96.0..104.0).contains(&y)
    }

    /// A 320x200 image of `scene(x, y)` levels plus deterministic noise of +-2 levels drawn
    /// from `seed`.
    fn noisy_scene(seed: u32, scene: impl Fn(f64, f64) -> f64) -> GrayImage {
        let (w, h) = (320, 200);
        let mut lcg = Lcg::new(seed);
        let pixels = (0..w * h)
            .map(|i| {
                let noise = f64::from(lcg.levels(2));
                let value = scene((i % w) as f64, (i / w) as f64) + noise;
                value.clamp(0.0, 255.0) as u8
            })
            .collect();
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    #[test]
    fn a_fiber_under_a_glint_is_found_whole() {
        // The glint lifts the bar's far end above the background.
        let image = bar_under_glints(&[(235.0, 100.0, 25.0, 90.0)]);
        let s = segment_graph(&image, &DetectorConfig::default());
        assert!(s.glare_free_image.is_some());
        assert_dark_bar_found(&image);
        let mut config = DetectorConfig::default();
        config.graph.remove_glare = false;
        let kept_in = segment_graph(&image, &config);
        let longest = kept_in
            .segmentation
            .info()
            .iter()
            .map(|c| c.bbox.width)
            .max();
        assert!(longest < Some(200), "{longest:?}");
    }

    #[test]
    fn the_background_between_two_glints_does_not_become_a_fiber() {
        // 40 px apart, each 12 px wide: the closing spans the dip between them.
        let image = bar_under_glints(&[(110.0, 40.0, 12.0, 90.0), (150.0, 40.0, 12.0, 90.0)]);
        let s = segment_graph(&image, &DetectorConfig::default());
        assert!(s.glare_free_image.is_some());
        assert_dark_bar_found(&image);
    }

    fn assert_dark_bar_found(image: &GrayImage) {
        let s = segment_graph(image, &DetectorConfig::default());
        assert_eq!(s.segmentation.polarity, Polarity::Dark);
        assert_eq!(s.segmentation.info().len(), 1);
        let bar = &s.segmentation.info()[0];
        assert_eq!((bar.bbox.x, bar.bbox.width), (40, 240));
        assert_eq!((bar.bbox.y, bar.bbox.height), (96, 8));
    }

    #[test]
    fn separated_flat_field_equals_the_pixel_by_pixel_one() {
        let image = ramp_with_bar(0.6, 0.4);
        let grid = CoarseBackground::estimate(&image);
        let flat = grid.flatten(&image);
        let mean = grid.values.iter().sum::<f32>() / grid.values.len() as f32;
        let (GrayImage::U8 { pixels, width, .. }, GrayImage::U8 { pixels: out, .. }) =
            (&image, &flat)
        else {
            panic!("8-bit in, 8-bit out");
        };
        for (i, (&p, &q)) in pixels.iter().zip(out).enumerate() {
            let expected = f32::from(p) * mean / grid.at(i % width, i / width);
            assert!(
                (f32::from(q) - expected).abs() <= 0.51,
                "pixel {i}: {q} vs {expected}"
            );
        }
    }

    #[test]
    fn automatic_correction_can_be_turned_off() {
        let mut config = DetectorConfig::default();
        config.graph.auto_background = false;
        let s = segment_graph(&ramp_with_bar(0.6, 0.4), &config);
        assert!(!s.corrected());
        // Uncorrected, the dim side is taken with the bar (or the bar is lost in it).
        let whole_bar = s.segmentation.info().len() == 1 && s.segmentation.mask.count() == 240 * 8;
        assert!(!whole_bar);
    }

    #[test]
    fn running_window_medians_equal_selected_ones() {
        let mut lcg = Lcg::new(5);
        for (columns, rows, half, spread) in [
            (13usize, 9usize, 4usize, 7u32),
            (1, 1, 4, 3),
            (5, 12, 2, 60_000),
            (20, 3, 0, 256),
            (9, 9, 6, 2),
        ] {
            let values: Vec<u16> = (0..columns * rows)
                .map(|_| ((lcg.next_state() >> 8) % spread) as u16)
                .collect();
            let mut expected = Vec::new();
            for gy in 0..rows {
                for gx in 0..columns {
                    let mut window: Vec<u16> = (gy.saturating_sub(half)..(gy + half + 1).min(rows))
                        .flat_map(|y| {
                            let row = &values[y * columns..][..columns];
                            row[gx.saturating_sub(half)..(gx + half + 1).min(columns)].to_vec()
                        })
                        .collect();
                    let mid = window.len() / 2;
                    expected.push(*window.select_nth_unstable(mid).1);
                }
            }
            assert_eq!(
                window_medians(&values, columns, rows, half),
                expected,
                "{columns}x{rows} half {half}"
            );
        }
    }

    #[test]
    fn counted_block_medians_equal_selected_ones() {
        let mut lcg = Lcg::new(99);
        for (w, h) in [(50, 37), (16, 16), (1, 40), (33, 1)] {
            let pixels: Vec<u8> = (0..w * h).map(|_| (lcg.next_state() >> 20) as u8).collect();
            assert_eq!(
                block_medians_u8(&pixels, w, h),
                block_medians(&pixels, w, h),
                "{w}x{h}"
            );
        }
    }

    #[test]
    fn counted_noise_level_equals_the_sampled_one() {
        let mut lcg = Lcg::new(7);
        for spread in [1u32, 5, 40, 256] {
            let pixels: Vec<u8> = (0..10_001)
                .map(|_| (100 + lcg.next_bits() % spread).min(255) as u8)
                .collect();
            let image = GrayImage::from_u8(pixels.len(), 1, pixels.clone()).unwrap();
            let unit: Vec<f32> = pixels.iter().map(|&p| p as f32 / 255.0).collect();
            assert_eq!(
                NoiseLevel::of_image(&image),
                NoiseLevel::of(&unit),
                "{spread}"
            );
        }
    }

    #[test]
    fn noise_level_is_median_and_scaled_mad() {
        let values: Vec<f32> = (0..1001).map(|i| (i % 7) as f32).collect();
        let n = NoiseLevel::of(&values);
        assert_eq!(n.median, 3.0);
        assert!((n.sigma - 1.4826 * 2.0).abs() < 1e-5);
    }
}
