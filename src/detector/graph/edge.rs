//! Edge lines: a thin strand with lighter ground on one side than on the other is the rim of a
//! droplet or the edge of a water film, not a fiber; beyond the paper (issue 6, "Segmentation
//! that holds up", the wet images of section 3.5).
//!
//! A fiber lies on the background: in transmitted light the ground beside it is the same on
//! both sides. A droplet is a lens: its rim is a thin dark line, and the ground inside it is
//! lighter than the background, while outside it is the background. The rim is as dark as a
//! thin fiber and, broken by a glint, has free ends like one, so its shape does not tell it from
//! a fiber; the ground beside it does. A fiber that runs along a droplet's rim, or lies half in
//! it, is seen like that too, so only strands as thin as a line (narrower than
//! `joining_line_width_um`) are judged. The walls of a hollow fiber have a darker ground on one
//! side (the lumen), not a lighter one, and are kept. A strand that runs from border to border
//! offers no end to grasp, and the edge of a water film crosses the whole frame like that: it
//! is judged at any width, by the step between its two grounds alone.

use super::faint_tip::GreyLevels;
use super::upper_median;
use crate::detector::Mask;

/// Noise deviations by which the ground on the lighter side of an edge lies beyond the
/// background, away from the fibers' side.
pub const EDGE_GROUND_SIGMAS: f64 = 1.0;
/// Noise deviations by which the ground on the two sides of an edge differs.
pub const EDGE_STEP_SIGMAS: f64 = 1.5;
/// Noise deviations by which the ground on the two sides of a strand that runs from border to
/// border differs when it is an edge ([`is_endless_edge_ground`]).
pub const ENDLESS_EDGE_STEP_SIGMAS: f64 = 1.0;
/// Gap between a strand's side and the ground sampled beside it, px: the blur of its edge.
pub const GROUND_GAP_PX: f64 = 4.0;
/// Samples of ground needed on each side for a judgement.
pub const MIN_GROUND_SAMPLES: usize = 12;

/// Medians of the ground on the left and right of a `centreline` (image pixels, in order)
/// `width` px wide, in `grey`'s image, or `None` with fewer than [`MIN_GROUND_SAMPLES`] on a
/// side. Every second centreline pixel is sampled across the centreline's local direction (the
/// chord over a width either side, at least 3 px), at three distances from
/// [`GROUND_GAP_PX`] beyond the strand's side; a sample on a pixel of `mask`, another object,
/// is no ground.
pub fn ground_beside(
    centreline: &[[usize; 2]],
    width: f64,
    grey: &GreyLevels,
    mask: &Mask,
) -> Option<(f64, f64)> {
    let reach = (width.ceil() as usize).max(3);
    let (mut left, mut right) = (Vec::new(), Vec::new());
    if centreline.len() <= 2 * reach {
        return None;
    }
    for k in (reach..centreline.len() - reach).step_by(2) {
        let (a, b) = (centreline[k - reach], centreline[k + reach]);
        let (dx, dy) = (b[0] as f64 - a[0] as f64, b[1] as f64 - a[1] as f64);
        let chord = dx.hypot(dy);
        if chord < reach as f64 {
            continue;
        }
        let normal = [-dy / chord, dx / chord];
        let p = [centreline[k][0] as f64, centreline[k][1] as f64];
        for (side, samples) in [(1.0, &mut left), (-1.0, &mut right)] {
            let ground: Vec<f64> = (0..3)
                .filter_map(|step| {
                    let t = side * (0.5 * width + GROUND_GAP_PX + step as f64);
                    let (x, y) = (p[0] + t * normal[0], p[1] + t * normal[1]);
                    if mask.get_padded(x.round() as isize, y.round() as isize) {
                        return None;
                    }
                    // Outside the image there is no intensity, and so no ground.
                    grey.intensity(x, y)
                })
                .collect();
            if ground.len() == 3 {
                samples.push(ground.iter().sum::<f64>() / 3.0);
            }
        }
    }
    if left.len() < MIN_GROUND_SAMPLES || right.len() < MIN_GROUND_SAMPLES {
        return None;
    }
    Some((upper_median(left)?, upper_median(right)?))
}

/// Whether the ground beside a strand, `(left, right)` from [`ground_beside`], makes it an
/// edge: one side lies [`EDGE_GROUND_SIGMAS`] noise deviations beyond `grey`'s background,
/// away from the fibers' side, and [`EDGE_STEP_SIGMAS`] beyond the other side.
///
/// ```
/// use fiber_ends::detector::{GrayImage, Polarity};
/// use fiber_ends::detector::graph::edge::is_edge_ground;
/// use fiber_ends::detector::graph::faint_tip::GreyLevels;
/// let image = GrayImage::from_u8(1, 1, vec![0]).unwrap();
/// let grey = GreyLevels {
///     image: &image,
///     background: 0.8,
///     sigma: 0.02,
///     polarity: Polarity::Dark,
///     body_share: 0.5,
/// };
/// // A droplet's lens light on one side, the background on the other.
/// assert!(is_edge_ground((0.86, 0.8), &grey));
/// // A hollow fiber's wall: its lumen is darker, not lighter.
/// assert!(!is_edge_ground((0.8, 0.74), &grey));
/// // Both sides lighter alike: a fiber lying inside a droplet.
/// assert!(!is_edge_ground((0.86, 0.85), &grey));
/// ```
pub fn is_edge_ground((left, right): (f64, f64), grey: &GreyLevels) -> bool {
    // Positive away from the fibers' side: lighter for dark fibers.
    let away = |level: f64| -grey.polarity.towards_fibers(level, grey.background);
    let (lighter, other) = if away(left) >= away(right) {
        (away(left), away(right))
    } else {
        (away(right), away(left))
    };
    let sigma = ground_sigma(grey);
    lighter >= EDGE_GROUND_SIGMAS * sigma && lighter - other >= EDGE_STEP_SIGMAS * sigma
}

/// Whether the ground beside a strand with no end in the frame (it runs from border to border),
/// `(left, right)` from [`ground_beside`], makes it an edge: the two sides differ by
/// [`ENDLESS_EDGE_STEP_SIGMAS`] noise deviations. A fiber lies on the same ground on both
/// sides; the edge of a water film parts a wetter ground from a drier one. Which side the
/// flat-field correction leaves lighter than the background depends on how far the film
/// reaches, so the step alone is judged, and at any width: Otsu's mask makes a dark film edge as
/// wide as a fiber's. Such a strand offers no end to grasp, so a fiber lying along an edge that
/// is lost to this rule costs no grasp.
///
/// ```
/// use fiber_ends::detector::{GrayImage, Polarity};
/// use fiber_ends::detector::graph::edge::is_endless_edge_ground;
/// use fiber_ends::detector::graph::faint_tip::GreyLevels;
/// let image = GrayImage::from_u8(1, 1, vec![0]).unwrap();
/// let grey = GreyLevels {
///     image: &image,
///     background: 0.8,
///     sigma: 0.02,
///     polarity: Polarity::Dark,
///     body_share: 0.5,
/// };
/// // The film's side a little lighter, the other a little darker than the background.
/// assert!(is_endless_edge_ground((0.815, 0.79), &grey));
/// // A fiber: the same ground on both sides, give or take the noise of the medians.
/// assert!(!is_endless_edge_ground((0.795, 0.805), &grey));
/// ```
pub fn is_endless_edge_ground((left, right): (f64, f64), grey: &GreyLevels) -> bool {
    let sigma = ground_sigma(grey);
    (left - right).abs() >= ENDLESS_EDGE_STEP_SIGMAS * sigma
}

/// The noise deviation grounds are judged against: `grey`'s, and never under one grey level of
/// an 8-bit image, so that a noise-free image does not make every faint step an edge.
fn ground_sigma(grey: &GreyLevels) -> f64 {
    grey.sigma.max(1.0 / 255.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::{GrayImage, Polarity};

    /// A dark horizontal strand 3 px wide along y = 20 from x = 10 to 90, on ground `above`
    /// over it and `below` under it (levels of 255).
    fn strand_between(above: u8, below: u8) -> (GrayImage, Vec<[usize; 2]>, Mask) {
        let (w, h) = (100, 41);
        let mut mask = Mask::new(w, h);
        let pixels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if (19..=21).contains(&y) && (10..90).contains(&x) {
                    mask.set(x, y, true);
                    40
                } else if y < 20 {
                    above
                } else {
                    below
                }
            })
            .collect();
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        let centreline = (10..90).map(|x| [x, 20]).collect();
        (image, centreline, mask)
    }

    fn levels(image: &GrayImage) -> GreyLevels<'_> {
        GreyLevels {
            image,
            background: 200.0 / 255.0,
            sigma: 4.0 / 255.0,
            polarity: Polarity::Dark,
            body_share: 0.5,
        }
    }

    #[test]
    fn a_rim_between_a_lighter_droplet_and_the_background_is_an_edge() {
        let (image, centreline, mask) = strand_between(212, 200);
        let grey = levels(&image);
        let (left, right) = ground_beside(&centreline, 3.0, &grey, &mask).unwrap();
        // The normal of a strand running towards +x points to +y: left is below.
        assert!((left - 200.0 / 255.0).abs() < 1e-9, "{left}");
        assert!((right - 212.0 / 255.0).abs() < 1e-9, "{right}");
        assert!(is_edge_ground((left, right), &grey));
    }

    /// Whether the strand of [`strand_between`] `above` and `below` is judged an edge.
    fn judged_edge(above: u8, below: u8) -> bool {
        let (image, centreline, mask) = strand_between(above, below);
        let grey = levels(&image);
        let ground = ground_beside(&centreline, 3.0, &grey, &mask).unwrap();
        is_edge_ground(ground, &grey)
    }

    #[test]
    fn a_fiber_on_even_ground_is_no_edge() {
        assert!(!judged_edge(200, 200));
    }

    #[test]
    fn a_hollow_fibers_wall_beside_its_darker_lumen_is_no_edge() {
        assert!(!judged_edge(180, 200));
    }

    #[test]
    fn a_step_of_one_noise_deviation_is_no_edge() {
        assert!(!judged_edge(204, 200));
    }

    #[test]
    fn ground_on_other_objects_is_left_out() {
        let (image, centreline, mut mask) = strand_between(212, 200);
        // Another object covers the ground above the strand.
        for y in 0..19 {
            for x in 0..100 {
                mask.set(x, y, true);
            }
        }
        let grey = levels(&image);
        assert_eq!(ground_beside(&centreline, 3.0, &grey, &mask), None);
    }
}
