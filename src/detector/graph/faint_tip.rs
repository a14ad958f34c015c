//! Faint tips: a tapered tip fades under the threshold before it ends, so the mask, and the tip
//! extension to its edge, stop short of it; each free end is carried on along its direction
//! while the grey levels still show the fiber. Beyond the paper (issue 6, "Ends": tip
//! extension, "the reported end is the fiber's real end").
//!
//! The fiber's contrast along its axis is read from the image the mask was thresholded from
//! (flat-field corrected when it was), as the distance from the background level in noise
//! deviations, averaged over [`WINDOW_PX`] of the axis so that one noisy pixel neither stops
//! nor carries the walk (faint fibers are followed in a lightly smoothed image). The walk stops
//! where that contrast falls under a share of the fiber body's own contrast
//! ([`GreyLevels::body_share`]; never under [`MIN_SIGMAS`]), at another object, at the
//! image border, or after `max_px`. A blunt end's contrast falls through half within a pixel of
//! the mask's edge, so only ends that fade out slowly move.

use crate::detector::{GrayImage, Polarity};

/// Contrast, in noise deviations of the background, under which the axis no longer shows a
/// fiber. Three deviations of a mean over [`WINDOW_PX`]: noise alone passes about once in a
/// thousand samples.
pub const MIN_SIGMAS: f64 = 3.0;
/// Length of the axis over which the contrast is averaged, px.
pub const WINDOW_PX: f64 = 1.5;
/// Share of the fiber body's own contrast at which the axis leaves the fiber: the half-maximum
/// edge of a blurred object, taken against this fiber's contrast rather than the image-wide
/// threshold, which a faint fiber among dark ones barely passes.
pub const BODY_SHARE: f64 = 0.5;
/// [`BODY_SHARE`] in an image smoothed by a 3x3 mean. The half-maximum point of a blunt end
/// does not move under a symmetric blur, but a tapered tip narrows to nothing, and the blur
/// spreads its last pixels out to under half the body's contrast a few pixels before it ends.
pub const SMOOTHED_BODY_SHARE: f64 = 0.4;
/// Step of the walk along the axis, px.
const STEP_PX: f64 = 0.25;

/// What the walk needs to know about the image: its grey levels, and the background's level,
/// noise and the fibers' side of it.
#[derive(Clone, Copy, Debug)]
pub struct GreyLevels<'a> {
    /// The image the fibers were segmented from.
    pub image: &'a GrayImage,
    /// Background level, unit intensity.
    pub background: f64,
    /// Noise deviation of the background, unit intensity.
    pub sigma: f64,
    /// Whether fibers are darker than the background.
    pub polarity: Polarity,
    /// Share of the body's contrast at which the axis leaves the fiber: [`BODY_SHARE`], or
    /// [`SMOOTHED_BODY_SHARE`] when `image` was smoothed.
    pub body_share: f64,
}

impl GreyLevels<'_> {
    /// Unit intensity of the image interpolated bilinearly at `(x, y)` (pixel centres at
    /// integers), or `None` outside the image.
    pub(crate) fn intensity(&self, x: f64, y: f64) -> Option<f64> {
        let (w, h) = (self.image.width(), self.image.height());
        if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let v = |x: usize, y: usize| self.image.unit(y * w + x);
        let top = v(x0, y0) * (1.0 - fx) + v(x1, y0) * fx;
        let bottom = v(x0, y1) * (1.0 - fx) + v(x1, y1) * fx;
        Some(top * (1.0 - fy) + bottom * fy)
    }

    /// The fiber-side contrast at `(x, y)`, in noise deviations, or `None` outside the image.
    pub fn contrast(&self, x: f64, y: f64) -> Option<f64> {
        let v = self.intensity(x, y)?;
        Some(self.polarity.towards_fibers(v, self.background) / self.sigma.max(1e-6))
    }

    /// The median fiber-side contrast at `points` (image pixels), in noise deviations; 0 when
    /// none lies in the image.
    pub fn median_contrast(&self, points: impl IntoIterator<Item = [f64; 2]>) -> f64 {
        let contrasts = points
            .into_iter()
            .filter_map(|p| self.contrast(p[0], p[1]))
            .collect();
        super::upper_median(contrasts).unwrap_or(0.0)
    }

    /// `tip` (image pixels, on the edge of the fiber's mask) carried on along the unit
    /// `direction` while the axis still shows the fiber, at most `max_px`.
    ///
    /// ```
    /// use fiber_ends::detector::{GrayImage, Polarity};
    /// use fiber_ends::detector::graph::faint_tip::GreyLevels;
    /// // A bar 100 levels dark (50 noise deviations) whose last 6 px (x 30..36), 60 levels dark,
    /// // fell outside the mask.
    /// let (w, h) = (50, 11);
    /// let pixels: Vec<u8> = (0..w * h)
    ///     .map(|i| match (i % w, i / w) {
    ///         (5..=29, 5) => 100,
    ///         (30..=35, 5) => 140,
    ///         _ => 200,
    ///     })
    ///     .collect();
    /// let image = GrayImage::from_u8(w, h, pixels).unwrap();
    /// let grey = GreyLevels {
    ///     image: &image,
    ///     background: 200.0 / 255.0,
    ///     sigma: 2.0 / 255.0,
    ///     polarity: Polarity::Dark,
    ///     body_share: fiber_ends::detector::graph::faint_tip::BODY_SHARE,
    /// };
    /// let no_other_object = |_, _| false;
    /// let tip = grey.continue_tip([29.5, 5.0], [1.0, 0.0], 50.0, 20.0, no_other_object);
    /// assert!((tip[0] - 35.5).abs() < 1.0, "{tip:?}");
    /// ```
    pub fn continue_tip(
        &self,
        tip: [f64; 2],
        direction: [f64; 2],
        body_contrast: f64,
        max_px: f64,
        is_other_object: impl Fn(isize, isize) -> bool,
    ) -> [f64; 2] {
        let min_contrast = MIN_SIGMAS.max(self.body_share * body_contrast);
        let at = |s: f64| [tip[0] + s * direction[0], tip[1] + s * direction[1]];
        let half_window = 0.5 * WINDOW_PX;
        let window_steps = (WINDOW_PX / STEP_PX).round() as usize;
        let mean_contrast = |s: f64| -> Option<f64> {
            let mut sum = 0.0;
            for k in 0..=window_steps {
                let p = at(s - half_window + k as f64 * STEP_PX);
                sum += self.contrast(p[0], p[1])?;
            }
            Some(sum / (window_steps + 1) as f64)
        };
        let mut reached = 0.0;
        let mut s = STEP_PX;
        while s <= max_px {
            let p = at(s);
            if is_other_object(p[0].round() as isize, p[1].round() as isize) {
                break;
            }
            match mean_contrast(s) {
                Some(c) if c >= min_contrast => reached = s,
                _ => break,
            }
            s += STEP_PX;
        }
        // The axis shows the fiber up to `reached`; its end is half a step further, on average.
        if reached > 0.0 {
            at((reached + 0.5 * STEP_PX).min(max_px))
        } else {
            tip
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::test_noise::Lcg;

    fn bar_image(faint_level: u8, noise: &mut impl FnMut() -> i32) -> GrayImage {
        let (w, h) = (60, 15);
        let pixels = (0..w * h)
            .map(|i| {
                let base: i32 = match (i % w, i / w) {
                    (5..=29, 6..=8) => 80,
                    (30..=39, 7) => i32::from(faint_level),
                    _ => 200,
                };
                (base + noise()).clamp(0, 255) as u8
            })
            .collect();
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    fn levels(image: &GrayImage) -> GreyLevels<'_> {
        GreyLevels {
            image,
            background: 200.0 / 255.0,
            sigma: 3.0 / 255.0,
            polarity: Polarity::Dark,
            body_share: BODY_SHARE,
        }
    }

    /// Noise of +-3 levels, deterministic.
    fn noise(seed: u32) -> impl FnMut() -> i32 {
        let mut lcg = Lcg::new(seed);
        move || lcg.levels(3)
    }

    const BODY: f64 = 120.0 / 3.0;
    const NOTHING_ELSE: fn(isize, isize) -> bool = |_, _| false;

    #[test]
    fn a_tip_too_faint_for_the_mask_is_followed_to_its_end_through_noise() {
        let image = bar_image(185, &mut noise(17));
        let tip = levels(&image).continue_tip([29.5, 7.0], [1.0, 0.0], 3.0, 30.0, NOTHING_ELSE);
        assert!((tip[0] - 39.5).abs() < 1.0, "{tip:?}");
        assert!((tip[1] - 7.0).abs() < 1e-9);
    }

    #[test]
    fn noise_alone_does_not_carry_an_end() {
        // No faint part: the background follows the mask's edge.
        let image = bar_image(200, &mut noise(3));
        let tip = levels(&image).continue_tip([29.5, 7.0], [1.0, 0.0], BODY, 30.0, NOTHING_ELSE);
        assert!((tip[0] - 29.5).abs() <= 1.0, "{tip:?}");
    }

    #[test]
    fn a_faint_part_is_followed_only_while_it_keeps_a_share_of_the_body_contrast() {
        // 15 levels is 5 deviations but an eighth of the body's 120; 70 levels is over half.
        let image = bar_image(185, &mut || 0);
        let tip = levels(&image).continue_tip([29.5, 7.0], [1.0, 0.0], BODY, 30.0, NOTHING_ELSE);
        // It stops within the first faint pixel, where the interpolation still sees the body.
        assert!((29.5..30.75).contains(&tip[0]), "{tip:?}");
        let image = bar_image(130, &mut || 0);
        let tip = levels(&image).continue_tip([29.5, 7.0], [1.0, 0.0], BODY, 30.0, NOTHING_ELSE);
        assert!((tip[0] - 39.5).abs() < 1.0, "{tip:?}");
    }

    #[test]
    fn the_walk_stops_at_another_object_the_border_and_the_limit() {
        let image = bar_image(130, &mut || 0);
        let grey = levels(&image);
        let other = |x: isize, y: isize| (x, y) == (34, 7);
        let tip = grey.continue_tip([29.5, 7.0], [1.0, 0.0], BODY, 30.0, other);
        assert!(tip[0] < 34.0, "{tip:?}");
        let tip = grey.continue_tip([29.5, 7.0], [1.0, 0.0], BODY, 3.0, NOTHING_ELSE);
        assert!(tip[0] <= 32.5 + 1e-9, "{tip:?}");
        // Outward across the top border: nothing to read there.
        let up = grey.continue_tip([10.0, 0.2], [0.0, -1.0], BODY, 30.0, NOTHING_ELSE);
        assert_eq!(up, [10.0, 0.2]);
    }
}
