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
//!
//! A tapered tip is thinner and carries less fiber wall than the body, so its point can show
//! under half the body's contrast before it ends as abruptly as a blunt end does.
//! [`GreyLevels::follow_tail`] carries the end on from where the body's walk stopped while the
//! contrast keeps half of what it was a few pixels behind ([`TAIL_WINDOW_PX`]) and stays over
//! [`TAIL_MIN_SIGMAS`]: a taper fades gradually and is followed to its point, while an end face
//! drops by more than half within those pixels, and the fainter fibril beyond it is not.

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
/// Length of the axis, px, over which [`GreyLevels::follow_tail`] averages the contrast: long
/// enough that a tail a few deviations dark stands well out of the noise, and the window just
/// behind it gives the tail's own level.
pub const TAIL_WINDOW_PX: f64 = 4.0;
/// Contrast, in noise deviations, under which a tail no longer shows: two deviations of a mean
/// over [`TAIL_WINDOW_PX`] are about four of that mean's own noise.
pub const TAIL_MIN_SIGMAS: f64 = 2.0;
/// Share of the tail's own contrast, just behind, under which the axis has left the tail: the
/// half-maximum edge of its point.
pub const TAIL_SHARE: f64 = 0.5;
/// Width, px, under which a fiber's tail is not followed: a thin fiber's tapered point is as thin
/// as a fibril (1-3 px, widened by blur), so a walk on past its body would follow fibrils as
/// readily as the point, and the point of a thin fiber lies within a width of the body anyway.
pub const TAIL_MIN_FIBER_WIDTH_PX: f64 = 6.0;
/// How far past the tip, px, the fiber's own mask may still reach for its tail to be followed:
/// the mask's edge is ragged by about a pixel, and the body's walk can stop half a pixel short
/// of it.
const TAIL_START_SLACK_PX: f64 = 0.5;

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
        self.walk(tip, direction, max_px, is_other_object, |s| {
            self.mean_along(tip, direction, s, WINDOW_PX)
                .is_some_and(|c| c >= min_contrast)
        })
        .unwrap_or(tip)
    }

    /// The fiber-side contrast averaged over `window` px of the line `from + s * direction`,
    /// centred on `s = centre`, in noise deviations; `None` where the window leaves the image.
    fn mean_along(
        &self,
        from: [f64; 2],
        direction: [f64; 2],
        centre: f64,
        window: f64,
    ) -> Option<f64> {
        let steps = (window / STEP_PX).round() as usize;
        let mut sum = 0.0;
        for k in 0..=steps {
            let s = centre - 0.5 * window + k as f64 * STEP_PX;
            sum += self.contrast(from[0] + s * direction[0], from[1] + s * direction[1])?;
        }
        Some(sum / (steps + 1) as f64)
    }

    /// `from` carried along the unit `direction` in steps while `shows_fiber(s)` holds for the
    /// distance `s` walked, at most `max_px`, stopping at another object; `None` when the first
    /// step already fails.
    fn walk(
        &self,
        from: [f64; 2],
        direction: [f64; 2],
        max_px: f64,
        is_other_object: impl Fn(isize, isize) -> bool,
        shows_fiber: impl Fn(f64) -> bool,
    ) -> Option<[f64; 2]> {
        let at = |s: f64| [from[0] + s * direction[0], from[1] + s * direction[1]];
        let mut reached = 0.0;
        let mut s = STEP_PX;
        while s <= max_px {
            let p = at(s);
            if is_other_object(p[0].round() as isize, p[1].round() as isize) || !shows_fiber(s) {
                break;
            }
            reached = s;
            s += STEP_PX;
        }
        // The axis shows the fiber up to `reached`; its end is half a step further, on average.
        (reached > 0.0).then(|| at((reached + 0.5 * STEP_PX).min(max_px)))
    }

    /// `tip` (image pixels, where [`continue_tip`](Self::continue_tip) stopped) carried on along
    /// the unit `direction` over a tail fainter than the body: while the contrast averaged over
    /// [`TAIL_WINDOW_PX`] stays at least [`TAIL_MIN_SIGMAS`] and [`TAIL_SHARE`] of the same
    /// average a window further back, at most `max_px`. The tail is what lies beyond the fiber's
    /// own mask (`is_own`): a tip more than half a pixel inside it stays where it is (the mask
    /// goes on past the body's walk as a strand thinner and fainter than the body, a fibril),
    /// and the walk stops where it meets another object.
    ///
    /// ```
    /// use fiber_ends::detector::{GrayImage, Polarity};
    /// use fiber_ends::detector::graph::faint_tip::GreyLevels;
    /// // A bar 100 levels dark (50 noise deviations) that fades to 60 over x 30..=35, then to
    /// // 40 over x 36..=44: under half the body's contrast, but not under half of the 60.
    /// let (w, h) = (60, 11);
    /// let pixels: Vec<u8> = (0..w * h)
    ///     .map(|i| match (i % w, i / w) {
    ///         (5..=29, 5) => 100,
    ///         (30..=35, 5) => 140,
    ///         (36..=44, 5) => 160,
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
    /// let nothing = |_, _| false;
    /// let body_end = grey.continue_tip([29.5, 5.0], [1.0, 0.0], 50.0, 30.0, nothing);
    /// assert!((body_end[0] - 35.5).abs() < 1.0, "{body_end:?}");
    /// let tip = grey.follow_tail(body_end, [1.0, 0.0], 30.0, nothing, nothing);
    /// assert!((tip[0] - 44.5).abs() < 1.0, "{tip:?}");
    /// ```
    pub fn follow_tail(
        &self,
        tip: [f64; 2],
        direction: [f64; 2],
        max_px: f64,
        is_other_object: impl Fn(isize, isize) -> bool,
        is_own: impl Fn(isize, isize) -> bool,
    ) -> [f64; 2] {
        let along = |s: f64| [tip[0] + s * direction[0], tip[1] + s * direction[1]];
        // Where the walk leaves the fiber's mask: at most half a pixel on, the mask's ragged
        // edge; further on, the body's walk stopped inside a strand of the mask, thinner than
        // the body and fainter than half of it, which is a fibril out of the end, not its point.
        let mut in_mask = 0.0;
        while {
            let p = along(in_mask);
            is_own(p[0].round() as isize, p[1].round() as isize)
        } {
            in_mask += STEP_PX;
            if in_mask > TAIL_START_SLACK_PX {
                return tip;
            }
        }
        let start = along(in_mask);
        // No tail: the end stays where the body's walk put it.
        self.walk(start, direction, max_px - in_mask, is_other_object, |s| {
            let here = self.mean_along(start, direction, s, TAIL_WINDOW_PX);
            let behind = self.mean_along(start, direction, s - TAIL_WINDOW_PX, TAIL_WINDOW_PX);
            matches!((here, behind), (Some(here), Some(behind))
                if here >= TAIL_MIN_SIGMAS && here >= TAIL_SHARE * behind)
        })
        .unwrap_or(tip)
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

    /// The bar of [`bar_image`] with a point of its own on row 7: `(first x, last x, level)`.
    fn bar_with_point(parts: &[(usize, usize, u8)], noise: &mut impl FnMut() -> i32) -> GrayImage {
        let (w, h) = (60, 15);
        let pixels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let point = parts
                    .iter()
                    .find(|&&(from, to, _)| y == 7 && (from..=to).contains(&x));
                let base: i32 = match (x, y, point) {
                    (5..=29, 6..=8, _) => 80,
                    (_, _, Some(&(_, _, level))) => i32::from(level),
                    _ => 200,
                };
                (base + noise()).clamp(0, 255) as u8
            })
            .collect();
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    #[test]
    fn a_point_fading_under_half_the_body_contrast_is_followed_to_its_end() {
        // The bar's 120 levels fade to 70 over x 30..=35, which the body's walk follows, then
        // to 45, under half the body's contrast but over half of the 70 behind it.
        for seed in [17, 18, 19] {
            let image = bar_with_point(&[(30, 35, 130), (36, 44, 155)], &mut noise(seed));
            let grey = levels(&image);
            let body_end = grey.continue_tip([29.5, 7.0], [1.0, 0.0], BODY, 30.0, NOTHING_ELSE);
            assert!(
                (35.0..37.0).contains(&body_end[0]),
                "seed {seed}: {body_end:?}"
            );
            let tip = grey.follow_tail(body_end, [1.0, 0.0], 30.0, NOTHING_ELSE, NOTHING_ELSE);
            assert!((tip[0] - 44.5).abs() < 1.0, "seed {seed}: {tip:?}");
            assert!((tip[1] - 7.0).abs() < 1e-9);
        }
    }

    #[test]
    fn a_drop_to_under_half_ends_the_point() {
        // From the body's 120 levels straight down to 45: an end face with something fainter
        // beyond it, a fibril, say.
        let image = bar_with_point(&[(30, 44, 155)], &mut || 0);
        let tip =
            levels(&image).follow_tail([29.5, 7.0], [1.0, 0.0], 30.0, NOTHING_ELSE, NOTHING_ELSE);
        assert!(tip[0] < 31.0, "{tip:?}");
        // 45 levels, then 15: five deviations, but a third of the 45 behind.
        let image = bar_with_point(&[(30, 40, 155), (41, 50, 185)], &mut || 0);
        let tip =
            levels(&image).follow_tail([36.0, 7.0], [1.0, 0.0], 30.0, NOTHING_ELSE, NOTHING_ELSE);
        assert!((40.0..=42.0).contains(&tip[0]), "{tip:?}");
    }

    #[test]
    fn noise_alone_carries_no_point() {
        for seed in [3, 4, 5, 6, 7] {
            let image = bar_image(200, &mut noise(seed));
            let tip = levels(&image).follow_tail(
                [29.5, 7.0],
                [1.0, 0.0],
                30.0,
                NOTHING_ELSE,
                NOTHING_ELSE,
            );
            assert!((tip[0] - 29.5).abs() <= 1.0, "seed {seed}: {tip:?}");
        }
    }

    #[test]
    fn a_point_is_followed_from_the_masks_edge_to_another_object_or_the_limit() {
        let image = bar_with_point(&[(30, 50, 155)], &mut || 0);
        let grey = levels(&image);
        let free = grey.follow_tail([36.0, 7.0], [1.0, 0.0], 30.0, NOTHING_ELSE, NOTHING_ELSE);
        assert!((free[0] - 50.5).abs() < 1.0, "{free:?}");
        // From inside a strand of the mask (x 30..=40) the walk does not start; from its last
        // pixel, half a pixel short of its edge, it does.
        let strand = |x: isize, y: isize| y == 7 && (30..=40).contains(&x);
        let inside = grey.follow_tail([36.0, 7.0], [1.0, 0.0], 30.0, NOTHING_ELSE, strand);
        assert_eq!(inside, [36.0, 7.0]);
        let at_edge = grey.follow_tail([40.0, 7.0], [1.0, 0.0], 30.0, NOTHING_ELSE, strand);
        assert!((at_edge[0] - 50.5).abs() < 1.0, "{at_edge:?}");
        let at_42 = |x: isize, y: isize| (x, y) == (42, 7);
        let other = grey.follow_tail([36.0, 7.0], [1.0, 0.0], 30.0, at_42, NOTHING_ELSE);
        assert!((41.0..42.0).contains(&other[0]), "{other:?}");
        let capped = grey.follow_tail([36.0, 7.0], [1.0, 0.0], 4.0, NOTHING_ELSE, NOTHING_ELSE);
        assert!(capped[0] <= 40.0 + 1e-9, "{capped:?}");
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
