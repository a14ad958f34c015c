//! Crack bridging: two objects whose skeleton ends face each other across a gap narrower than
//! the fiber are one fiber broken by a crack or a light spot, and are joined; beyond the paper
//! (issue 6, "Segmentation that holds up"; the paper's thresholding splits such fibers in two).
//!
//! A skeleton end lies about one fiber radius inside its tip, so two pieces of one fiber `w`
//! wide separated by a gap `g` have skeleton ends about `w + g` apart, on one line, pointing at
//! each other; across a crack running obliquely along the fiber they point past each other, side
//! by side within a width. Two different fibers that merely end near each other rarely do
//! either. Which way an end points is measured over two lengths of its centreline
//! ([`DIRECTION_STEPS`] and [`FAR_DIRECTION_STEPS`]): the short one follows a curved fiber, the
//! long one sees past a tip that a glint's imprint has bent off the axis, and two ends are
//! judged by either.
//!
//! A gap may also be wider than a crack where the image shows why the mask is broken there: a
//! specular glint on the water over a wet fiber outshines it, or lifts it above the threshold
//! while it still stands out darker than the glint around it. Two facing ends across such a gap
//! are joined up to [`MAX_HIDDEN_GAP_PX`] apart; across plain background, never.

use super::faint_tip::GreyLevels;
use super::glints::GLARE_SIGMAS;
use super::squared_distance_to_segment;
use crate::detector::runs::first_equal;
use crate::detector::Mask;

/// How far apart, beyond one fiber width, two facing ends may be and still be bridged, px.
pub const MAX_GAP_PX: f64 = 6.0;
/// How far apart, beyond one fiber width, two facing ends may be when the gap between them is
/// glare or still shows the fiber, px: a glint on a droplet is up to a few tens of pixels across.
pub const MAX_HIDDEN_GAP_PX: f64 = 30.0;
/// By how many noise deviations the gap's axis must show more fiber contrast than both of its
/// flanks, one width to each side, to be fiber under glare rather than the glare itself.
const RIDGE_SIGMAS: f64 = 3.0;
/// Share of the gap's pixels that must be glare or fiber under glare.
const HIDDEN_SHARE: f64 = 0.8;
/// Largest angle between an end's outward direction and the line to the other end, degrees.
pub const MAX_ANGLE_DEG: f64 = 30.0;
/// Centreline length over which an end's direction is measured, px.
pub const DIRECTION_STEPS: usize = 12;
/// Longer centreline length over which it is measured again, px.
pub const FAR_DIRECTION_STEPS: usize = 20;
/// More ends than this (a noise-ridden mask) are not searched for pairs.
const MAX_ENDS: usize = 4000;

/// A skeleton end of one object: where it is, which way the fiber leaves through it, how wide
/// the fiber is there, and which skeleton end pixels it stands for (its own twice, or the two
/// arms of a forked tip).
#[derive(Clone, Copy, Debug, PartialEq)]
struct End {
    at: [f64; 2],
    outward: [f64; 2],
    /// The outward direction over [`FAR_DIRECTION_STEPS`]: past a tip's last pixels, which a
    /// glint's hollow or the thinning of a round tip bends off the fiber's axis.
    far_outward: [f64; 2],
    width: f64,
    label: u32,
    arms: [usize; 2],
}

/// Joins the pieces of broken fibers in `mask`: for every pair of skeleton ends of different
/// objects (`labels`, 0 = background) that point opposite ways and either face each other or
/// lie side by side, across a gap narrower than [`MAX_GAP_PX`] plus the fiber's width, a bar as
/// wide as the narrower piece is drawn between them. Returns how many bridges were drawn; each
/// end takes part in at most one.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::components::Components;
/// use fiber_ends::detector::thinning::thin;
/// use fiber_ends::detector::graph::bridge::bridge_cracks;
/// // A bar 5 px wide cut by a 2 px crack, and a parallel bar far enough below it.
/// let mut mask = Mask::new(80, 30);
/// for y in 5..10 {
///     for x in (5..38).chain(40..75) { mask.set(x, y, true); }
/// }
/// for y in 20..25 { for x in 5..75 { mask.set(x, y, true); } }
/// let labels = Components::label(&mask).labels;
/// let skeleton = thin(&mask);
/// let bridges = bridge_cracks(&mut mask, &skeleton, &labels, None);
/// assert_eq!(bridges, 1);
/// assert!(mask.get(38, 7) && mask.get(39, 7));
/// assert_eq!(Components::label(&mask).info.len(), 2);
/// ```
pub fn bridge_cracks(
    mask: &mut Mask,
    skeleton: &Mask,
    labels: &[u32],
    grey: Option<&GreyLevels>,
) -> usize {
    let ends = skeleton_ends(mask, skeleton, labels);
    if ends.len() > MAX_ENDS {
        return 0;
    }
    let cos_max = MAX_ANGLE_DEG.to_radians().cos();
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, a) in ends.iter().enumerate() {
        for (j, b) in ends.iter().enumerate().skip(i + 1) {
            if a.label == b.label {
                continue;
            }
            let d = [b.at[0] - a.at[0], b.at[1] - a.at[1]];
            let dist = (d[0] * d[0] + d[1] * d[1]).sqrt();
            let narrower = a.width.min(b.width);
            let crack = dist <= narrower + MAX_GAP_PX;
            if dist < 1e-9 || !crack && (grey.is_none() || dist > narrower + MAX_HIDDEN_GAP_PX) {
                continue;
            }
            let line = [d[0] / dist, d[1] / dist];
            let aligned_by = |ao: [f64; 2], bo: [f64; 2]| {
                let opposed = -(ao[0] * bo[0] + ao[1] * bo[1]);
                if opposed < cos_max {
                    return false;
                }
                let facing_a = ao[0] * line[0] + ao[1] * line[1];
                let facing_b = -(bo[0] * line[0] + bo[1] * line[1]);
                // A crack running obliquely along the fiber leaves the two skeleton ends side
                // by side, or even past each other, each on the axis of its own part of the
                // split fiber, rather than facing: still one fiber when they lie within a width
                // of each other across the axis and overlap by less than a width.
                let axis = {
                    let m = [ao[0] - bo[0], ao[1] - bo[1]];
                    let n = (m[0] * m[0] + m[1] * m[1]).sqrt();
                    [m[0] / n, m[1] / n]
                };
                let along = d[0] * axis[0] + d[1] * axis[1];
                let across = (d[0] * axis[1] - d[1] * axis[0]).abs();
                let side_by_side = across <= narrower && along > -narrower;
                (facing_a >= cos_max && facing_b >= cos_max) || side_by_side
            };
            // A curved fiber's ends face each other over a short baseline, a glint-hollowed
            // tip's over a long one.
            let aligned =
                aligned_by(a.outward, b.outward) || aligned_by(a.far_outward, b.far_outward);
            let hidden = || grey.is_some_and(|g| gap_is_hidden(g, mask, a.at, b.at, narrower));
            if aligned && (crack || hidden()) {
                pairs.push((dist, i, j));
            }
        }
    }
    pairs.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)).then(p.2.cmp(&q.2)));
    let mut used = vec![false; ends.len()];
    let mut bridges = 0;
    for (_, i, j) in pairs {
        let arms = [ends[i].arms, ends[j].arms].concat();
        if arms.iter().any(|&arm| used[arm]) {
            continue;
        }
        for arm in arms {
            used[arm] = true;
        }
        let radius = 0.5 * ends[i].width.min(ends[j].width);
        draw_bar(mask, ends[i].at, ends[j].at, radius);
        bridges += 1;
    }
    bridges
}

/// Whether the gap between `a` and `b` (the samples of the segment between them outside `mask`)
/// is mostly glare, or fiber under glare: pixels more than [`GLARE_SIGMAS`] beyond the
/// background away from the fibers' side, or showing more fiber contrast along the segment
/// than at both of its flanks `flank` px to either side.
fn gap_is_hidden(grey: &GreyLevels, mask: &Mask, a: [f64; 2], b: [f64; 2], flank: f64) -> bool {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len = d[0].hypot(d[1]);
    let normal = [-d[1] / len, d[0] / len];
    let steps = len.ceil().max(1.0) as usize;
    let (mut gap, mut hidden) = (0usize, 0usize);
    for k in 0..=steps {
        let t = k as f64 / steps as f64;
        let p = [a[0] + t * d[0], a[1] + t * d[1]];
        if mask.get_padded(p[0].round() as isize, p[1].round() as isize) {
            continue;
        }
        gap += 1;
        let Some(axis) = grey.contrast(p[0], p[1]) else {
            continue;
        };
        let flank_at = |side: f64| {
            grey.contrast(
                p[0] + side * flank * normal[0],
                p[1] + side * flank * normal[1],
            )
        };
        let glare = axis <= -GLARE_SIGMAS;
        let ridge = match (flank_at(-1.0), flank_at(1.0)) {
            (Some(left), Some(right)) => axis - left.max(right) >= RIDGE_SIGMAS,
            _ => false,
        };
        if glare || ridge {
            hidden += 1;
        }
    }
    gap > 0 && hidden as f64 >= HIDDEN_SHARE * gap as f64
}

/// Every skeleton pixel with exactly one skeleton neighbour, with its outward directions (from
/// the pixels [`DIRECTION_STEPS`] and [`FAR_DIRECTION_STEPS`] along the centreline towards the
/// end, or from where a junction or the skeleton's end stops the walk) and the object's width
/// across the centreline at the first. A forked end, two short arms out of one junction (thinning
/// splits a tip that a glint or a notch hollows), is also one end between the arms' ends,
/// pointing the way of both: each arm alone points off the fiber's axis. Either the arms or
/// the fork take part in a bridge, not both.
fn skeleton_ends(mask: &Mask, skeleton: &Mask, labels: &[u32]) -> Vec<End> {
    let (w, h) = (skeleton.width, skeleton.height);
    let neighbours = |x: usize, y: usize| -> Vec<[usize; 2]> {
        let mut out = Vec::with_capacity(8);
        for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
            for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                if (nx, ny) != (x, y) && skeleton.get(nx, ny) {
                    out.push([nx, ny]);
                }
            }
        }
        out
    };
    // Each end, with the pixel where its inward walk met a junction before it had gone
    // DIRECTION_STEPS.
    let mut ends: Vec<(End, Option<[usize; 2]>)> = Vec::new();
    // The skeleton is a sparse fraction of the frame: skip to its pixels a word at a time.
    let skeleton_pixels = skeleton
        .data
        .chunks_exact(w.max(1))
        .enumerate()
        .flat_map(|(y, row)| {
            let mut from = 0;
            std::iter::from_fn(move || {
                let x = first_equal(row, from, true)?;
                from = x + 1;
                Some((x, y))
            })
        });
    for (x, y) in skeleton_pixels {
        if neighbours(x, y).len() != 1 {
            continue;
        }
        // Walk inward along the chain of pixels with two neighbours.
        let (mut previous, mut current) = ([x, y], [x, y]);
        let mut junction = None;
        let mut near = None;
        for step in 0..FAR_DIRECTION_STEPS {
            let next: Vec<[usize; 2]> = neighbours(current[0], current[1])
                .into_iter()
                .filter(|&p| p != previous && p != current)
                .collect();
            match next.as_slice() {
                [only] => {
                    previous = current;
                    current = *only;
                    if step + 1 == DIRECTION_STEPS {
                        near = Some(current);
                    }
                }
                [] => break,
                _ => {
                    if step < DIRECTION_STEPS {
                        junction = Some(current);
                    }
                    break;
                }
            }
        }
        // The walk went on to FAR_DIRECTION_STEPS; the near direction is taken where it was
        // DIRECTION_STEPS in, or where it stopped before.
        let near = near.unwrap_or(current);
        let direction_from = |inner: [usize; 2]| {
            let d = [x as f64 - inner[0] as f64, y as f64 - inner[1] as f64];
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
            (len >= 3.0).then(|| [d[0] / len, d[1] / len])
        };
        let Some(outward) = direction_from(near) else {
            continue;
        };
        let far_outward = direction_from(current).unwrap_or(outward);
        // Across the centreline, a spur standing off a fiber's side would measure the fiber's
        // length; the narrowest chord through the pixel cannot exceed the object's width there
        // by more than the eighth of a turn between the chords allows.
        let width = CHORDS
            .iter()
            .map(|&direction| width_across(mask, near, direction))
            .fold(width_across(mask, near, outward), f64::min);
        let end = End {
            at: [x as f64, y as f64],
            outward,
            far_outward,
            width,
            label: labels[y * w + x],
            arms: [ends.len(); 2],
        };
        ends.push((end, junction));
    }
    merge_forks(ends)
}

/// The ends, and for every pair of arms out of one junction (their walks stopped within a
/// pixel of each other) with no third arm there, one more: at the middle of the two, pointing
/// the way of their outward directions' sum, as wide as the wider.
fn merge_forks(ends: Vec<(End, Option<[usize; 2]>)>) -> Vec<End> {
    // Ends by the pixel their walk stopped at, so that each finds its mates among a few.
    let mut by_junction: std::collections::HashMap<[usize; 2], Vec<usize>> =
        std::collections::HashMap::new();
    for (i, (_, junction)) in ends.iter().enumerate() {
        if let Some(junction) = junction {
            by_junction.entry(*junction).or_default().push(i);
        }
    }
    let mates = |i: usize| -> Vec<usize> {
        let (end, Some(j)) = ends[i] else {
            return Vec::new();
        };
        let mut mates: Vec<usize> = (j[0].saturating_sub(1)..=j[0] + 1)
            .flat_map(|x| (j[1].saturating_sub(1)..=j[1] + 1).map(move |y| [x, y]))
            .filter_map(|pixel| by_junction.get(&pixel))
            .flatten()
            .copied()
            .filter(|&k| k != i && ends[k].0.label == end.label)
            .collect();
        mates.sort_unstable();
        mates
    };
    let mut forks = Vec::new();
    for i in 0..ends.len() {
        let &[k] = mates(i).as_slice() else {
            continue;
        };
        if k < i || mates(k) != [i] {
            continue;
        }
        let (a, b) = (ends[i].0, ends[k].0);
        // The direction of two arms' outward directions together, if they do not cancel.
        let between = |p: [f64; 2], q: [f64; 2]| {
            let sum = [p[0] + q[0], p[1] + q[1]];
            let len = (sum[0] * sum[0] + sum[1] * sum[1]).sqrt();
            (len >= 1e-9).then(|| [sum[0] / len, sum[1] / len])
        };
        // Arms pointing opposite ways are no forked tip.
        let Some(outward) = between(a.outward, b.outward) else {
            continue;
        };
        forks.push(End {
            at: [0.5 * (a.at[0] + b.at[0]), 0.5 * (a.at[1] + b.at[1])],
            outward,
            far_outward: between(a.far_outward, b.far_outward).unwrap_or(outward),
            width: a.width.max(b.width),
            label: a.label,
            arms: [i, k],
        });
    }
    ends.into_iter().map(|(end, _)| end).chain(forks).collect()
}

/// Directions of the chords through a skeleton end's inner pixel, an eighth of a turn apart.
const CHORDS: [[f64; 2]; 4] = [
    [1.0, 0.0],
    [
        std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
    ],
    [0.0, 1.0],
    [
        -std::f64::consts::FRAC_1_SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
    ],
];

/// Pixels of `mask` on the line through `at` across `direction`, counted outwards both ways.
fn width_across(mask: &Mask, at: [usize; 2], direction: [f64; 2]) -> f64 {
    let normal = [-direction[1], direction[0]];
    let mut width = 1.0;
    for sign in [-1.0, 1.0] {
        for step in 1..200 {
            let x = at[0] as f64 + sign * step as f64 * normal[0];
            let y = at[1] as f64 + sign * step as f64 * normal[1];
            let (xi, yi) = (x.round() as isize, y.round() as isize);
            if !mask.get_padded(xi, yi) {
                break;
            }
            width += 1.0;
        }
    }
    width
}

/// Sets every pixel within `radius` (at least half a pixel) of the segment from `a` to `b`.
pub(super) fn draw_bar(mask: &mut Mask, a: [f64; 2], b: [f64; 2], radius: f64) {
    let r = radius.max(0.75);
    let x0 = (a[0].min(b[0]) - r).floor().max(0.0) as usize;
    let y0 = (a[1].min(b[1]) - r).floor().max(0.0) as usize;
    let x1 = ((a[0].max(b[0]) + r).ceil() as usize).min(mask.width - 1);
    let y1 = ((a[1].max(b[1]) + r).ceil() as usize).min(mask.height - 1);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if squared_distance_to_segment([x as f64, y as f64], a, b) <= r * r {
                mask.set(x, y, true);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::components::Components;
    use crate::detector::graph::faint_tip::BODY_SHARE;
    use crate::detector::test_noise::Lcg;
    use crate::detector::thinning::thin;
    use crate::detector::{GrayImage, Polarity};

    fn bars(rows: &[(std::ops::Range<usize>, std::ops::Range<usize>)]) -> Mask {
        let mut mask = Mask::new(100, 40);
        for (xs, ys) in rows {
            for y in ys.clone() {
                for x in xs.clone() {
                    mask.set(x, y, true);
                }
            }
        }
        mask
    }

    /// Clears the pixels of `mask` over `xs` x `ys` where `gone(x, y)`.
    fn erase(
        mask: &mut Mask,
        xs: std::ops::Range<usize>,
        ys: std::ops::Range<usize>,
        gone: impl Fn(usize, usize) -> bool,
    ) {
        for y in ys {
            for x in xs.clone() {
                if gone(x, y) {
                    mask.set(x, y, false);
                }
            }
        }
    }

    fn bridged(mut mask: Mask) -> (usize, usize) {
        let labels = Components::label(&mask).labels;
        let skeleton = thin(&mask);
        let n = bridge_cracks(&mut mask, &skeleton, &labels, None);
        (n, Components::label(&mask).info.len())
    }

    /// A dark bar 5 px wide along y 10..15 of a 100 x 40 image (background 150, noise +-3),
    /// with x 40..60 of it shaded by `gap`: `(x, y, bar level) -> level`. Returns the image and
    /// the mask of the bar outside the gap.
    fn bar_with_gap(gap: impl Fn(usize, usize, i32) -> i32) -> (GrayImage, Mask) {
        let (w, h) = (100, 40);
        let mut lcg = Lcg::new(7);
        let mut noise = move || lcg.levels(3);
        let mut mask = Mask::new(w, h);
        let pixels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let on_bar = (5..95).contains(&x) && (10..15).contains(&y);
                let level = if on_bar { 60 } else { 150 };
                let level = if (40..60).contains(&x) {
                    gap(x, y, level)
                } else {
                    mask.set(x, y, on_bar);
                    level
                };
                (level + noise()).clamp(0, 255) as u8
            })
            .collect();
        (GrayImage::from_u8(w, h, pixels).unwrap(), mask)
    }

    fn bridged_seeing(image: &GrayImage, mut mask: Mask) -> usize {
        let grey = GreyLevels {
            image,
            background: 150.0 / 255.0,
            sigma: 2.0 / 255.0,
            polarity: Polarity::Dark,
            body_share: BODY_SHARE,
        };
        let labels = Components::label(&mask).labels;
        let skeleton = thin(&mask);
        bridge_cracks(&mut mask, &skeleton, &labels, Some(&grey))
    }

    #[test]
    fn a_glint_that_outshines_a_fiber_is_bridged() {
        let (image, mask) = bar_with_gap(|_, _, _| 255);
        assert_eq!(bridged(mask.clone()), (0, 2), "too wide for a crack");
        assert_eq!(bridged_seeing(&image, mask), 1);
    }

    #[test]
    fn a_fiber_lifted_over_the_threshold_by_a_glint_is_bridged() {
        // The glint adds 80 levels: the bar reads 140, under the background, but no longer
        // dark enough for the mask, and the pixels beside it read 230.
        let (image, mask) = bar_with_gap(|_, _, level| level + 80);
        assert_eq!(bridged_seeing(&image, mask), 1);
    }

    #[test]
    fn a_gap_of_background_is_not_bridged_however_well_the_ends_face() {
        let (image, mask) = bar_with_gap(|_, _, _| 150);
        assert_eq!(bridged_seeing(&image, mask), 0);
        // Nor is a glint beside the gap rather than over it.
        let (image, mask) = bar_with_gap(|_, y, _| if y < 9 { 255 } else { 150 });
        assert_eq!(bridged_seeing(&image, mask), 0);
    }

    #[test]
    fn a_crack_between_forked_tips_is_bridged() {
        // Two pieces of a bar 11 px wide, 4 px apart, each facing tip hollowed by a V notch
        // about 9 px deep and as wide as the bar at its mouth (a glint's imprint): thinning
        // forks both tips, and the arms splay too far apart for any two of them to face.
        let mut mask = bars(&[(5..46, 10..21), (50..95, 10..21)]);
        erase(&mut mask, 38..58, 10..21, |x, y| {
            let depth = if x < 48 { x - 38 } else { 57 - x };
            depth > 0 && (y as f64 - 15.0).abs() < 0.7 * depth as f64
        });
        let ends = crate::detector::endpoints::endpoints(&thin(&mask)).len();
        assert_eq!(ends, 6, "two forked tips and the two outer ends");
        assert_eq!(bridged(mask), (1, 1));
    }

    #[test]
    fn a_crack_between_tips_bent_by_a_glint_is_bridged() {
        // Two pieces of a bar 9 px wide, 6 px apart, whose facing tips a glint's imprint has
        // eaten from the same side over their last 9 px, down to their last 2 rows: the tips'
        // centrelines bend off the axis, so that over the last 12 px the two ends point past
        // each other by over 30 degrees, while over 20 px they still face.
        let mut mask = bars(&[(5..46, 10..19), (52..95, 10..19)]);
        erase(&mut mask, 37..61, 10..19, |x, y| {
            let eaten = if x < 46 { x - 36 } else { 61 - x };
            y - 10 < (eaten * 7).div_ceil(9)
        });
        assert_eq!(bridged(mask), (1, 1));
    }

    #[test]
    fn a_crack_across_a_wide_fiber_is_bridged() {
        assert_eq!(bridged(bars(&[(5..48, 10..22), (51..95, 10..22)])), (1, 1));
    }

    #[test]
    fn a_wide_gap_is_not_a_crack() {
        assert_eq!(bridged(bars(&[(5..40, 10..15), (60..95, 10..15)])), (0, 2));
    }

    #[test]
    fn side_by_side_ends_are_not_bridged() {
        // Two parallel bars ending next to each other: the ends point the same way.
        assert_eq!(bridged(bars(&[(5..50, 10..15), (5..50, 18..23)])), (0, 2));
    }

    #[test]
    fn an_oblique_crack_along_the_fiber_is_bridged() {
        // A bar 6 px wide split by a crack 3 px wide at 45 degrees: the two pieces' skeleton
        // ends bend into the crack's acute corners, and lie side by side, pointing past each
        // other rather than at each other.
        let mut mask = bars(&[(5..95, 10..16)]);
        erase(&mut mask, 5..95, 10..16, |x, y| {
            (x as f64 - (40.0 + (y - 10) as f64)).abs() <= 1.5
        });
        assert_eq!(Components::label(&mask).info.len(), 2);
        assert_eq!(bridged(mask), (1, 1));
    }

    #[test]
    fn spurs_facing_each_other_off_two_fibers_are_not_bridged() {
        // Two long bars 5 px wide, each with a short spur standing off its side towards the
        // other, 14 px apart: across the centreline, each spur's inner end measures its bar's
        // length, which made any gap look like a crack.
        let mask = bars(&[
            (5..95, 2..7),
            (49..52, 7..12),
            (49..52, 25..30),
            (5..95, 30..35),
        ]);
        assert_eq!(bridged(mask), (0, 2));
    }

    #[test]
    fn ends_lapping_by_more_than_a_width_are_not_bridged() {
        // Two bars whose ends overlap side by side for 15 px: two fibers, not a crack.
        assert_eq!(bridged(bars(&[(5..60, 10..15), (45..95, 17..22)])), (0, 2));
    }

    #[test]
    fn offset_ends_are_not_bridged() {
        // Facing pieces, but shifted sideways by more than the fiber is wide.
        assert_eq!(bridged(bars(&[(5..48, 5..10), (51..95, 20..25)])), (0, 2));
    }
}
