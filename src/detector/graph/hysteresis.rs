//! Hysteresis segmentation for faint fibers: Otsu's pixels are the confident seeds, and pixels
//! of the smoothed image a fraction of the way from the background level towards Otsu's level
//! join them when connected; beyond the paper (issue 6, "Segmentation that holds up").
//!
//! A faint fiber's edges and its tapering tips fall below Otsu's level, so the plain threshold
//! breaks it up and shortens it; noise alone rarely makes a weak pixel connected to a seed.

use crate::detector::components::Components;
use crate::detector::fill_holes::fill_holes_in;
use crate::detector::segment::background_corrected;
use crate::detector::segment::Segmentation;
use crate::detector::threshold::threshold;
use crate::detector::{DetectorConfig, GrayImage, Mask, Polarity};

/// Fiber darkness in `[0, 1]` (1 = darkest for dark fibers, brightest for light ones), smoothed
/// by a 3 x 3 box so that single noisy pixels do not bridge to seeds.
fn smoothed_darkness(image: &GrayImage, polarity: Polarity) -> Vec<f32> {
    let (w, h) = (image.width(), image.height());
    let unit = image.to_unit_f32();
    let dark = polarity != Polarity::Light;
    let v: Vec<f32> = unit
        .into_iter()
        .map(|u| if dark { 1.0 - u } else { u })
        .collect();
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let (mut s, mut n) = (0.0f32, 0u32);
            for yy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    s += v[yy * w + xx];
                    n += 1;
                }
            }
            out[y * w + x] = s / n as f32;
        }
    }
    out
}

/// Keeps the weak pixels 8-connected to a seed, and the seeds.
pub fn grow(seeds: &Mask, weak: &Mask) -> Mask {
    let (w, h) = (seeds.width, seeds.height);
    let mut out = seeds.clone();
    let mut stack: Vec<usize> = (0..w * h).filter(|&i| seeds.data[i]).collect();
    while let Some(i) = stack.pop() {
        let (x, y) = (i % w, i / w);
        for yy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
            for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                let j = yy * w + xx;
                if weak.data[j] && !out.data[j] {
                    out.data[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    out
}

/// Segments like [`crate::detector::segment::segment`], with the threshold step replaced by
/// hysteresis: seeds are Otsu's fiber pixels, weak pixels those whose smoothed darkness is
/// above `background + weak_fraction * (otsu - background)`, the background level being the
/// median darkness outside the seeds.
///
/// ```
/// use fiber_ends::detector::{DetectorConfig, GrayImage};
/// use fiber_ends::detector::graph::hysteresis::segment_hysteresis;
/// // A bar whose left half is dark and right half faint (150 on 200).
/// let (w, h) = (40, 9);
/// let mut pixels = vec![200u8; w * h];
/// for x in 5..35 {
///     for y in 3..6 {
///         pixels[y * w + x] = if x < 20 { 40 } else { 150 };
///     }
/// }
/// let image = GrayImage::from_u8(w, h, pixels).unwrap();
/// let s = segment_hysteresis(&image, &DetectorConfig::default(), 0.5);
/// assert_eq!(s.info().len(), 1);
/// assert!(s.mask.get(10, 4));
/// ```
pub fn segment_hysteresis(
    image: &GrayImage,
    config: &DetectorConfig,
    weak_fraction: f64,
) -> Segmentation {
    let input = background_corrected(image, config);
    let input = input.as_ref();
    let strong = threshold(input, config.polarity);
    let darkness = smoothed_darkness(input, strong.polarity);
    let otsu = if strong.polarity == Polarity::Light {
        strong.level
    } else {
        1.0 - strong.level
    } as f32;
    let mut background: Vec<f32> = darkness
        .iter()
        .zip(&strong.fibers.data)
        .filter(|(_, &s)| !s)
        .map(|(&d, _)| d)
        .collect();
    let weak_level = if background.is_empty() {
        otsu
    } else {
        let mid = background.len() / 2;
        let (_, &mut median, _) = background.select_nth_unstable_by(mid, f32::total_cmp);
        median + weak_fraction as f32 * (otsu - median)
    };
    let weak = Mask {
        width: input.width(),
        height: input.height(),
        data: darkness.iter().map(|&d| d > weak_level).collect(),
    };
    let grown = grow(&strong.fibers, &weak);
    let filled = fill_holes_in(grown);
    let components = Components::label(&filled)
        .into_filtered(config.min_object_pixels, config.min_major_axis_ratio);
    Segmentation {
        mask: components.mask(),
        components,
        threshold: strong.level,
        polarity: strong.polarity,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grow_keeps_only_weak_pixels_connected_to_seeds() {
        let seeds = Mask::from_ascii(&["#.....", "......", "......"]);
        let weak = Mask::from_ascii(&[".##...", "...#..", "....##"]);
        let expected = Mask::from_ascii(&["###...", "...#..", "....##"]);
        assert_eq!(grow(&seeds, &weak), expected);
        let lonely = Mask::from_ascii(&["......", "....##", "......"]);
        assert_eq!(grow(&seeds, &lonely), seeds);
    }
}
