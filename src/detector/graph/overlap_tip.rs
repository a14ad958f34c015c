//! Ends that rest on another fiber: a strand of a resolved crossing that stops at a junction
//! ends where its overlap with the other fiber stops, found in the grey levels; beyond the paper
//! (issue 6, "Ends" and "Fibers that must not be grasped blindly": the ends of the individual
//! fibers of a crossing).
//!
//! The skeleton of a strand that ends on another fiber runs on into the other fiber's centreline,
//! so its last pixel says only that the tip lies somewhere in the other fiber. In a bright-field
//! image the two fibers' absorbances add where they overlap (Beer-Lambert: the light through both
//! is the product of their transmittances), so the overlap is darker than the other fiber beside
//! it by the strand's own transmittance, whichever fiber lies on top. The walk goes from where
//! the strand leaves the other fiber's band along its tangent and stops where its axis inside the
//! other fiber is no longer closer to the overlap's level than to the other fiber's level beside
//! it. Dark-field images (light fibers) scatter rather than absorb and have no such rule; their
//! junction ends stay where the skeleton puts them.

use super::faint_tip::GreyLevels;
use super::upper_median;
use crate::detector::Polarity;

/// Mask width, in strand widths, under which a centreline pixel is on the strand alone and not
/// inside the other fiber's band.
pub const OWN_BAND_WIDTHS: f64 = 1.5;
/// Beyond the strand's half width, px, where the samples beside its axis are taken: clear of
/// the strand's blurred edge.
const SIDE_CLEARANCE_PX: f64 = 1.5;
/// Step of the walk, px.
const STEP_PX: f64 = 0.5;
/// Length of axis, px, that must fail the overlap test in a row before the walk stops, so that
/// one noisy sample does not end it.
const FAIL_RUN_PX: f64 = 1.5;
/// Contrast of the strand over the background, in noise deviations, under which its overlap
/// cannot be told from the other fiber's noise.
const MIN_STRAND_SIGMAS: f64 = 4.0;

/// Whether a strand of `transmittance` darkens what it lies on by too little, against the
/// background's noise, for its overlap to be told from the other fiber's noise.
fn too_faint_to_tell(grey: &GreyLevels, transmittance: f64) -> bool {
    (1.0 - transmittance) * grey.background < MIN_STRAND_SIGMAS * grey.sigma
}

/// A strand's end at a junction, as the walk needs it.
pub struct JunctionEnd<'a> {
    /// The strand's centreline from the junction inwards, image pixels.
    pub inward: &'a [[f64; 2]],
    /// The mask's width at each pixel of `inward`, px.
    pub mask_widths: &'a [f64],
    /// The strand's own width, px.
    pub strand_width: f64,
    /// The strand's unit tangent where the walk starts, pointing towards the junction.
    pub tangent: [f64; 2],
}

/// Index of the first pixel of `inward` on the strand alone (mask no wider than
/// [`OWN_BAND_WIDTHS`] strand widths), when the junction end lies in a wider band; `None` when
/// the strand is as wide as anything at the junction.
pub fn leaves_band(mask_widths: &[f64], strand_width: f64) -> Option<usize> {
    let first = mask_widths
        .iter()
        .position(|&w| w <= OWN_BAND_WIDTHS * strand_width)?;
    (first > 0).then_some(first)
}

/// The tip of a strand ending on another fiber: walked from where the strand leaves the other
/// fiber's band (`inward[leaves]`, at or beyond [`leaves_band`]) along `end.tangent`, first across
/// the other fiber's edge (while the strand's cross-section is not yet wholly inside `in_mask`),
/// then on while the axis is darker than the sides by at least half the strand's own contrast,
/// at most `max_px`. `None` when the image is dark-field, the strand's contrast is too low to
/// tell its overlap, or the walk never reaches the other fiber.
///
/// ```
/// use fiber_ends::detector::{GrayImage, Polarity};
/// use fiber_ends::detector::graph::faint_tip::{GreyLevels, BODY_SHARE};
/// use fiber_ends::detector::graph::overlap_tip::{leaves_band, overlap_tip, JunctionEnd};
/// // A host fiber (rows 20..=39, transmittance 0.6) and a strand 5 px wide (columns 28..=32,
/// // transmittance 0.8) coming down from the top and ending at row 30, inside the host.
/// let (w, h) = (60, 60);
/// let pixels: Vec<u8> = (0..w * h)
///     .map(|i| {
///         let (x, y) = (i % w, i / w);
///         let host = if (20..40).contains(&y) { 0.6 } else { 1.0 };
///         let strand = if (28..33).contains(&x) && y <= 30 { 0.8 } else { 1.0 };
///         (200.0 * host * strand) as u8
///     })
///     .collect();
/// let image = GrayImage::from_u8(w, h, pixels).unwrap();
/// let grey = GreyLevels {
///     image: &image,
///     background: 200.0 / 255.0,
///     sigma: 2.0 / 255.0,
///     polarity: Polarity::Dark,
///     body_share: BODY_SHARE,
/// };
/// // The strand's centreline from the host's middle (its junction) upwards.
/// let inward: Vec<[f64; 2]> = (5..=30).rev().map(|y| [30.0, y as f64]).collect();
/// let mask_widths: Vec<f64> = inward.iter().map(|p| if p[1] >= 20.0 { 20.0 } else { 5.0 }).collect();
/// let leaves = leaves_band(&mask_widths, 5.0).unwrap();
/// let end = JunctionEnd { inward: &inward, mask_widths: &mask_widths, strand_width: 5.0, tangent: [0.0, 1.0] };
/// let in_mask = |x: f64, y: f64| (19.5..39.5).contains(&y) || ((27.5..32.5).contains(&x) && y < 20.0);
/// let tip = overlap_tip(&grey, &end, leaves, &in_mask, 30.0).unwrap();
/// assert!((tip[1] - 30.5).abs() <= 1.0 && (tip[0] - 30.0).abs() < 1e-9, "{tip:?}");
/// ```
pub fn overlap_tip(
    grey: &GreyLevels,
    end: &JunctionEnd,
    leaves: usize,
    in_mask: &impl Fn(f64, f64) -> bool,
    max_px: f64,
) -> Option<[f64; 2]> {
    if grey.polarity != Polarity::Dark {
        return None;
    }
    let t = end.tangent;
    let normal = [-t[1], t[0]];
    let side = 0.5 * end.strand_width + SIDE_CLEARANCE_PX;
    let beside = |p: [f64; 2], sign: f64| {
        [
            p[0] + sign * side * normal[0],
            p[1] + sign * side * normal[1],
        ]
    };
    // Axis over the mean of the two sides: the strand's transmittance where the sides are
    // background or the other fiber without the strand.
    let ratio = |p: [f64; 2]| -> Option<f64> {
        let centre = grey.intensity(p[0], p[1])?;
        let (a, b) = (beside(p, 1.0), beside(p, -1.0));
        let sides = 0.5 * (grey.intensity(a[0], a[1])? + grey.intensity(b[0], b[1])?);
        (sides > 0.0).then(|| centre / sides)
    };
    let body_end = (leaves + (2.0 * end.strand_width).ceil() as usize).min(end.inward.len());
    let transmittance = upper_median(
        end.inward[leaves..body_end]
            .iter()
            .zip(&end.mask_widths[leaves..body_end])
            .filter(|(_, &w)| w <= OWN_BAND_WIDTHS * end.strand_width)
            .filter_map(|(&p, _)| ratio(p))
            .collect(),
    )?;
    if too_faint_to_tell(grey, transmittance) {
        return None;
    }
    let overlap_level = 0.5 * (1.0 + transmittance);

    let cross_section_inside = |p: [f64; 2]| {
        let (a, b) = (beside(p, 1.0), beside(p, -1.0));
        in_mask(p[0], p[1]) && in_mask(a[0], a[1]) && in_mask(b[0], b[1])
    };

    let mut entered = false;
    let found = walk_axis(end.inward[leaves], t, max_px, |p| {
        if !in_mask(p[0], p[1]) {
            return Axis::End;
        }
        let inside = cross_section_inside(p);
        if !entered && !inside {
            // Outside the other fiber or crossing its edge: one side may be background, the
            // other the other fiber, and the ratio means nothing; the strand is in the mask,
            // so it goes on.
            return Axis::Strand;
        }
        if entered && !inside {
            // The far edge of the other fiber: the overlap ran across it.
            return Axis::End;
        }
        entered = true;
        match ratio(p) {
            Some(r) if r <= overlap_level => Axis::Strand,
            _ => Axis::Other,
        }
    });
    if !entered {
        return None;
    }
    found
}

/// What a walk along a strand's axis finds at one point.
enum Axis {
    /// The strand goes on here.
    Strand,
    /// The strand does not show here; one noisy sample may say so too.
    Other,
    /// The walk cannot go on: out of the mask, or across the other fiber.
    End,
}

/// Walks from `start` along the unit `tangent` in steps of [`STEP_PX`], at most `max_px`, as far
/// as `judge` finds the strand: to an [`Axis::End`], or [`FAIL_RUN_PX`] of [`Axis::Other`] in a
/// row. The axis shows the strand up to the last [`Axis::Strand`]; its end is half a step
/// further, on average. `None` when no point showed the strand.
fn walk_axis(
    start: [f64; 2],
    tangent: [f64; 2],
    max_px: f64,
    mut judge: impl FnMut([f64; 2]) -> Axis,
) -> Option<[f64; 2]> {
    let at = |s: f64| [start[0] + s * tangent[0], start[1] + s * tangent[1]];
    let fail_steps = (FAIL_RUN_PX / STEP_PX).ceil() as usize;
    let (mut last_pass, mut fails, mut s) = (None, 0, 0.0);
    while s <= max_px {
        match judge(at(s)) {
            Axis::Strand => {
                last_pass = Some(s);
                fails = 0;
            }
            Axis::Other => {
                fails += 1;
                if fails >= fail_steps {
                    break;
                }
            }
            Axis::End => break,
        }
        s += STEP_PX;
    }
    last_pass.map(|s| at((s + 0.5 * STEP_PX).min(max_px)))
}

/// The fiber a wide strand ends on, as [`wide_strand_tip`] needs it.
pub struct Host<'a> {
    /// Whether a point (image pixels) lies in the other fiber's band.
    pub contains: &'a dyn Fn(f64, f64) -> bool,
    /// The other fiber's unit intensity beside the overlap.
    pub level: f64,
}

/// Whether `point` lies clear of a strand `strand_width` wide whose axis runs through
/// `axis_point` along the unit `tangent`: beyond its half width and its blurred edge.
pub fn clear_of_strand(
    point: [f64; 2],
    axis_point: [f64; 2],
    tangent: [f64; 2],
    strand_width: f64,
) -> bool {
    let (dx, dy) = (point[0] - axis_point[0], point[1] - axis_point[1]);
    (dx * tangent[1] - dy * tangent[0]).abs() > 0.5 * strand_width + SIDE_CLEARANCE_PX
}

/// The tip of a strand at least as wide as the fiber it ends on, whose skeleton bends into that
/// fiber's centreline before its own tip: walked from `start`, on the strand's axis clear of the
/// bend, along `tangent`, at most `max_px`. Outside `host`'s band the strand goes on as far as
/// the mask does (its cap may stand out beyond the other fiber, or the other fiber may only
/// touch its side); inside the band it goes on while the axis is darker than the other fiber by
/// at least half the strand's own `transmittance` (the overlap rule of [`overlap_tip`]). `None`
/// when the image is dark-field or the strand's contrast is too low to tell its overlap.
///
/// ```
/// use fiber_ends::detector::{GrayImage, Polarity};
/// use fiber_ends::detector::graph::faint_tip::{GreyLevels, BODY_SHARE};
/// use fiber_ends::detector::graph::overlap_tip::{wide_strand_tip, Host};
/// // A host 6 px wide (rows 30..=35, transmittance 0.6) under a strand 12 px wide (columns
/// // 24..=35, transmittance 0.7) coming down from the top and ending at row 33.
/// let (w, h) = (60, 60);
/// let pixels: Vec<u8> = (0..w * h)
///     .map(|i| {
///         let (x, y) = (i % w, i / w);
///         let host = if (30..36).contains(&y) { 0.6 } else { 1.0 };
///         let strand = if (24..36).contains(&x) && y <= 33 { 0.7 } else { 1.0 };
///         (200.0 * host * strand) as u8
///     })
///     .collect();
/// let image = GrayImage::from_u8(w, h, pixels).unwrap();
/// let grey = GreyLevels {
///     image: &image,
///     background: 200.0 / 255.0,
///     sigma: 2.0 / 255.0,
///     polarity: Polarity::Dark,
///     body_share: BODY_SHARE,
/// };
/// let in_host = |_x: f64, y: f64| (29.5..35.5).contains(&y);
/// let host = Host { contains: &in_host, level: 120.0 / 255.0 };
/// let in_mask = |x: f64, y: f64| in_host(x, y) || ((23.5..35.5).contains(&x) && y < 30.0);
/// let tip = wide_strand_tip(&grey, [29.5, 10.0], [0.0, 1.0], 0.7, &host, &in_mask, 40.0).unwrap();
/// assert!((tip[1] - 33.5).abs() <= 1.0, "{tip:?}");
/// ```
pub fn wide_strand_tip(
    grey: &GreyLevels,
    start: [f64; 2],
    tangent: [f64; 2],
    transmittance: f64,
    host: &Host,
    in_mask: &impl Fn(f64, f64) -> bool,
    max_px: f64,
) -> Option<[f64; 2]> {
    if grey.polarity != Polarity::Dark || too_faint_to_tell(grey, transmittance) {
        return None;
    }
    let overlap_level = host.level * 0.5 * (1.0 + transmittance);
    walk_axis(start, tangent, max_px, |p| {
        if !in_mask(p[0], p[1]) {
            Axis::End
        } else if !(host.contains)(p[0], p[1])
            || grey
                .intensity(p[0], p[1])
                .is_some_and(|v| v <= overlap_level)
        {
            Axis::Strand
        } else {
            Axis::Other
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::graph::faint_tip::BODY_SHARE;
    use crate::detector::GrayImage;

    /// A host fiber along `host_rows` (transmittance 0.6) and a strand along `strand_columns`
    /// with transmittance `strand`, from the top down to row `tip`.
    fn crossing(
        host_rows: std::ops::Range<usize>,
        strand_columns: std::ops::Range<usize>,
        strand: f64,
        tip: usize,
    ) -> GrayImage {
        let (w, h) = (60, 60);
        let pixels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let host = if host_rows.contains(&y) { 0.6 } else { 1.0 };
                let on_strand = strand_columns.contains(&x) && y < tip;
                (200.0 * host * if on_strand { strand } else { 1.0 }) as u8
            })
            .collect();
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    /// A host fiber along rows 20..40 and a strand 5 px wide along columns 28..33.
    fn scene(strand: f64, tip: usize) -> GrayImage {
        crossing(20..40, 28..33, strand, tip)
    }

    fn walk(image: &GrayImage, polarity: Polarity) -> Option<[f64; 2]> {
        let grey = GreyLevels {
            image,
            background: 200.0 / 255.0,
            sigma: 2.0 / 255.0,
            polarity,
            body_share: BODY_SHARE,
        };
        // The skeleton runs from the host's middle (its junction) upwards.
        let inward: Vec<[f64; 2]> = (5..=30).rev().map(|y| [30.0, f64::from(y)]).collect();
        let mask_widths: Vec<f64> = inward
            .iter()
            .map(|p| if p[1] >= 20.0 { 20.0 } else { 5.0 })
            .collect();
        let leaves = leaves_band(&mask_widths, 5.0)?;
        let end = JunctionEnd {
            inward: &inward,
            mask_widths: &mask_widths,
            strand_width: 5.0,
            tangent: [0.0, 1.0],
        };
        let in_mask = |x: f64, y: f64| {
            (19.5..39.5).contains(&y) || ((27.5..32.5).contains(&x) && (0.0..20.0).contains(&y))
        };
        overlap_tip(&grey, &end, leaves, &in_mask, 30.0)
    }

    #[test]
    fn the_walk_stops_where_the_overlap_does() {
        for tip in [22, 27, 36] {
            let found = walk(&scene(0.8, tip), Polarity::Dark).unwrap();
            // The last row of the strand is `tip - 1`; its edge is half a pixel further.
            assert!(
                (found[1] - (tip as f64 - 0.5)).abs() <= 1.0,
                "tip {tip}: {found:?}"
            );
        }
    }

    #[test]
    fn a_strand_resting_at_the_edge_ends_at_the_edge() {
        let found = walk(&scene(0.8, 20), Polarity::Dark).unwrap();
        assert!(found[1] < 21.5, "{found:?}");
    }

    #[test]
    fn an_overlap_running_across_stops_at_the_far_edge() {
        let found = walk(&scene(0.8, 60), Polarity::Dark).unwrap();
        assert!((found[1] - 39.5).abs() <= 1.5, "{found:?}");
    }

    #[test]
    fn no_walk_without_absorbance_to_follow() {
        // Dark-field fibers scatter light: overlaps are not products of transmittances.
        assert_eq!(walk(&scene(0.8, 27), Polarity::Light), None);
        // A strand within the noise of the background cannot be told on the host either.
        assert_eq!(walk(&scene(0.97, 27), Polarity::Dark), None);
    }

    /// A host 6 px wide (rows 30..36, transmittance 0.6) under a strand 12 px wide (columns
    /// 24..36, transmittance 0.7) from the top down to row `tip`, walked from row 10.
    fn wide_walk(tip: usize, polarity: Polarity) -> Option<[f64; 2]> {
        let image = crossing(30..36, 24..36, 0.7, tip);
        let grey = GreyLevels {
            image: &image,
            background: 200.0 / 255.0,
            sigma: 2.0 / 255.0,
            polarity,
            body_share: BODY_SHARE,
        };
        let in_host = |_x: f64, y: f64| (29.5..35.5).contains(&y);
        let host = Host {
            contains: &in_host,
            level: 120.0 / 255.0,
        };
        let end = tip as f64 - 0.5;
        let in_mask = |x: f64, y: f64| in_host(x, y) || ((23.5..35.5).contains(&x) && y < end);
        wide_strand_tip(&grey, [29.5, 10.0], [0.0, 1.0], 0.7, &host, &in_mask, 40.0)
    }

    #[test]
    fn a_wide_strand_ends_in_the_overlap_or_beyond_the_host() {
        for tip in [31, 34, 42] {
            let found = wide_walk(tip, Polarity::Dark).unwrap();
            assert!(
                (found[1] - (tip as f64 - 0.5)).abs() <= 1.0,
                "tip {tip}: {found:?}"
            );
        }
        assert_eq!(wide_walk(34, Polarity::Light), None);
    }
}
