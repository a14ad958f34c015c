//! The segmentation half of the method: optional background correction,
//! Otsu threshold, hole filling, components and the major-axis filter
//! (paper sections 3.5 and 3.1), in one call.

use super::background::correct_background;
use super::components::{ComponentInfo, Components};
use super::fill_holes::fill_holes_in;
use super::threshold::threshold;
use super::{DetectorConfig, GrayImage, Mask, Polarity};

/// The fibers found by [`segment`], ready for thinning.
#[derive(Clone, Debug, PartialEq)]
pub struct Segmentation {
    /// The kept components, holes filled; `true` on fiber pixels.
    pub mask: Mask,
    /// Label image of the kept components (0 background, `k` for
    /// `components.info[k - 1]`, raster order of first pixel) with their
    /// pixel counts, boxes, major axes and border contact.
    pub components: Components,
    /// Otsu level in `[0, 1]` of the (corrected) image, as `graythresh`.
    pub threshold: f64,
    /// The polarity used: [`Polarity::Dark`] or [`Polarity::Light`], never `Auto`.
    pub polarity: Polarity,
}

impl Segmentation {
    /// Per-component facts, index `k - 1` for label `k`.
    pub fn info(&self) -> &[ComponentInfo] {
        &self.components.info
    }
}

/// The image thresholding works on: background-corrected when `median_window` is over 1
/// (paper section 3.5), else the image itself.
pub fn background_corrected<'a>(
    image: &'a GrayImage,
    config: &DetectorConfig,
) -> std::borrow::Cow<'a, GrayImage> {
    if config.median_window > 1 {
        std::borrow::Cow::Owned(correct_background(image, config.median_window))
    } else {
        std::borrow::Cow::Borrowed(image)
    }
}

/// Segments `image` into fiber components with `config`'s polarity,
/// background window (`median_window`, 0 = off), `min_object_pixels` and
/// `min_major_axis_ratio`:
/// background correction (if on) → Otsu threshold → fill holes →
/// 8-connected components → drop small and short components.
///
/// Cost on a 1600x1200 8-bit frame, one core: about 10 ms without the
/// median, plus about 80 ms for a 51x51 one (`cargo bench --bench segmentation`).
///
/// `image` must hold `width * height` samples, as the `GrayImage`
/// constructors guarantee; `config` is used as given (see
/// [`DetectorConfig::validate`]).
///
/// ```
/// use fiber_ends::detector::{DetectorConfig, GrayImage, Polarity};
/// use fiber_ends::detector::segment::segment;
/// // A dark 20-pixel bar, a dark speck and a bright background.
/// let (w, h) = (30, 9);
/// let mut pixels = vec![220u8; w * h];
/// for x in 5..25 {
///     pixels[4 * w + x] = 30;
/// }
/// pixels[w + 1] = 30;
/// let image = GrayImage::from_u8(w, h, pixels).unwrap();
/// let s = segment(&image, &DetectorConfig::default());
/// assert_eq!(s.polarity, Polarity::Dark);
/// assert_eq!(s.info().len(), 1); // the speck is under 0.3x the bar's axis
/// assert_eq!(s.info()[0].pixel_count, 20);
/// ```
pub fn segment(image: &GrayImage, config: &DetectorConfig) -> Segmentation {
    let input = background_corrected(image, config);
    let input = input.as_ref();
    let thresholded = threshold(input, config.polarity);
    let filled = fill_holes_in(thresholded.fibers);
    let components = Components::label(&filled)
        .into_filtered(config.min_object_pixels, config.min_major_axis_ratio);
    Segmentation {
        mask: components.mask(),
        components,
        threshold: thresholded.level,
        polarity: thresholded.polarity,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bright background with a horizontal lighting ramp, a long dark
    /// fiber with a hole, and a short dark fragment.
    fn scene(ramp: f64) -> GrayImage {
        let (w, h) = (120, 60);
        let mut pixels = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let light = 220.0 * (1.0 - ramp * x as f64 / w as f64);
                let fiber = (10..110).contains(&x) && (28..34).contains(&y);
                let hole = (50..53).contains(&x) && (30..32).contains(&y);
                let fragment = (20..24).contains(&x) && (10..13).contains(&y);
                let value = if (fiber && !hole) || fragment {
                    light * 0.35
                } else {
                    light
                };
                pixels.push(value.round() as u8);
            }
        }
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    #[test]
    fn keeps_the_long_fiber_with_its_hole_filled() {
        let s = segment(&scene(0.0), &DetectorConfig::default());
        assert_eq!(s.polarity, Polarity::Dark);
        assert_eq!(s.info().len(), 1);
        let fiber = &s.info()[0];
        assert_eq!(fiber.pixel_count, 100 * 6);
        assert!(!fiber.touches_border);
        assert_eq!(s.mask.count(), 600);
        assert!(s.mask.get(51, 30));
    }

    #[test]
    fn median_correction_rescues_a_steep_lighting_ramp() {
        let config = DetectorConfig::default();
        // With 70 % fall-off the dim right side is darker than the fiber on the left.
        let uncorrected = segment(&scene(0.7), &config);
        assert_ne!(uncorrected.mask.count(), 600);
        let corrected = segment(
            &scene(0.7),
            &DetectorConfig {
                median_window: 25,
                ..config
            },
        );
        assert_eq!(corrected.info().len(), 1);
        assert_eq!(corrected.mask.count(), 600);
    }

    #[test]
    fn light_fibers_with_forced_and_automatic_polarity() {
        let GrayImage::U8 {
            width,
            height,
            pixels,
        } = scene(0.0)
        else {
            unreachable!()
        };
        let inverted =
            GrayImage::from_u8(width, height, pixels.iter().map(|p| 255 - p).collect()).unwrap();
        let auto = segment(&inverted, &DetectorConfig::default());
        assert_eq!((auto.polarity, auto.mask.count()), (Polarity::Light, 600));
        let forced_dark = segment(
            &inverted,
            &DetectorConfig {
                polarity: Polarity::Dark,
                min_major_axis_ratio: 0.0,
                ..DetectorConfig::default()
            },
        );
        // Taken as dark, the background is the one big object (border-touching).
        assert_eq!(forced_dark.polarity, Polarity::Dark);
        assert!(forced_dark.info()[0].touches_border);
    }
}
