//! The two walls of a hollow fiber traced as two strands side by side, found and filled across
//! into one object (beyond the paper, issue 6, "Fibers that must not be grasped blindly").
//!
//! A hollow fiber whose lumen shows as light as the background, between walls too thick for
//! the lumen filling of the segmentation ([`lumen`](super::lumen)) to take them for walls, is
//! two dark strands in the mask. Where they touch, one object holds two strands side by side,
//! each with its ends beside the real ones, and was reported as a tangle. Two fibers lying side
//! by side along their whole length, tip beside tip at both ends, are not what a sample of
//! separate fibers shows; the walls of one fiber are. Walls that touch nowhere are two objects,
//! and stay two fibers.

use super::GraphFiber;
use crate::detector::Mask;

/// Least share of the longer strand's contour length the shorter one must have.
pub const MIN_LENGTH_SHARE: f64 = 0.8;

/// How many times wider than the other either wall may be.
pub const MAX_WIDTH_RATIO: f64 = 2.0;

/// How many times the walls' separation their ends may lie apart: the ends of two walls face
/// each other across the fiber, those of two fibers side by side that end apart do not.
pub const MAX_END_GAP_SEPARATIONS: f64 = 1.5;

/// Centreline points of a strand sampled to judge how far it lies from the other.
const SAMPLES: usize = 64;

/// Pairs `(i, j)`, `i < j`, of `strands` (each with its median width in `widths`) that are the
/// two walls of one hollow fiber: open, about as wide and as long, their median separation
/// and a wall's width no wider than `widest_px` (the widest fiber), their ends pairwise within
/// [`MAX_END_GAP_SEPARATIONS`] of that separation, and every sampled point of either
/// centreline within `widest_px` of the other's. Each strand is in one pair at most.
///
/// ```
/// use fiber_ends::detector::graph::walls::twin_walls;
/// use fiber_ends::detector::graph::GraphFiber;
/// let strand = |y: usize| GraphFiber {
///     ends_px: [[10.0, y as f64], [190.0, y as f64]],
///     skeleton_ends_px: [[10, y], [190, y]],
///     centreline_px: (10..=190).map(|x| [x, y]).collect(),
///     measurements: fiber_ends::detector::FiberMeasurements {
///         contour_length_px: 180.0,
///         ..Default::default()
///     },
///     ..Default::default()
/// };
/// let strands = [strand(50), strand(62), strand(140)];
/// // The first two run 12 px apart from end to end; the third is 78 px from the second.
/// assert_eq!(twin_walls(&strands, &[5.0, 5.0, 5.0], 30.0), vec![(0, 1)]);
/// ```
pub fn twin_walls(strands: &[GraphFiber], widths: &[f64], widest_px: f64) -> Vec<(usize, usize)> {
    let mut taken = vec![false; strands.len()];
    let mut pairs = Vec::new();
    for i in 0..strands.len() {
        for j in i + 1..strands.len() {
            if taken[i] || taken[j] {
                continue;
            }
            if are_walls(&strands[i], &strands[j], widths[i], widths[j], widest_px) {
                taken[i] = true;
                taken[j] = true;
                pairs.push((i, j));
            }
        }
    }
    pairs
}

fn are_walls(a: &GraphFiber, b: &GraphFiber, width_a: f64, width_b: f64, widest_px: f64) -> bool {
    if a.closed || b.closed || a.centreline_px.is_empty() || b.centreline_px.is_empty() {
        return false;
    }
    let alike_widths = width_a <= MAX_WIDTH_RATIO * width_b && width_b <= MAX_WIDTH_RATIO * width_a;
    let (la, lb) = (
        a.measurements.contour_length_px,
        b.measurements.contour_length_px,
    );
    let alike_lengths = la.min(lb) >= MIN_LENGTH_SHARE * la.max(lb);
    if !(alike_widths && alike_lengths) {
        return false;
    }
    // The ends first: they rule out most pairs without a walk along the centrelines.
    let Some(gap) =
        ends_side_by_side(a, b).filter(|&gap| gap <= MAX_END_GAP_SEPARATIONS * widest_px)
    else {
        return false;
    };
    // Distances from a's sampled points to b's centreline, shortest first: their median is
    // the walls' separation, their largest how far a strays from b.
    let from_a = sampled_separations(a, b);
    let Some((&farthest, &apart)) = from_a.last().zip(from_a.get(from_a.len() / 2)) else {
        return false;
    };
    // The fiber's outer width is the walls' separation and a wall's width.
    apart + 0.5 * (width_a + width_b) <= widest_px
        && gap <= MAX_END_GAP_SEPARATIONS * apart
        && farthest <= widest_px
        && sampled_separations(b, a)
            .last()
            .is_some_and(|&farthest| farthest <= widest_px)
}

/// The distance to the nearest pixel of `b`'s centreline from every `len / SAMPLES`-th pixel
/// of `a`'s (every pixel of a short one), shortest first.
fn sampled_separations(a: &GraphFiber, b: &GraphFiber) -> Vec<f64> {
    let step = (a.centreline_px.len() / SAMPLES).max(1);
    let mut distances: Vec<f64> = a
        .centreline_px
        .iter()
        .step_by(step)
        .map(|p| {
            b.centreline_px
                .iter()
                .map(|q| (p[0] as f64 - q[0] as f64).hypot(p[1] as f64 - q[1] as f64))
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    distances.sort_by(f64::total_cmp);
    distances
}

/// The larger of the two distances between paired ends, pairing `a`'s ends with `b`'s the
/// way that makes it smallest.
fn ends_side_by_side(a: &GraphFiber, b: &GraphFiber) -> Option<f64> {
    let d = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let [a0, a1] = a.ends_px;
    let [b0, b1] = b.ends_px;
    let straight = d(a0, b0).max(d(a1, b1));
    let crossed = d(a0, b1).max(d(a1, b0));
    let gap = straight.min(crossed);
    gap.is_finite().then_some(gap)
}

/// Sets in `mask`, whose pixel `(0, 0)` is image pixel `origin`, every pixel inside the
/// polygon that runs from end to end along `a`'s centreline and back along `b`'s: the lumen
/// between two walls and their inner halves. Pixels outside `mask` are left, and nothing is
/// filled when either centreline is empty.
pub fn fill_between(mask: &mut Mask, origin: [usize; 2], a: &GraphFiber, b: &GraphFiber) {
    let (Some(&last), Some(&b_first), Some(&b_last)) = (
        a.centreline_px.last(),
        b.centreline_px.first(),
        b.centreline_px.last(),
    ) else {
        return;
    };
    let d =
        |p: [usize; 2], q: [usize; 2]| (p[0] as f64 - q[0] as f64).hypot(p[1] as f64 - q[1] as f64);
    let local = |p: [f64; 2]| [p[0] - origin[0] as f64, p[1] - origin[1] as f64];
    // From end to end of each: the centrelines stop short of the tips the ends were extended to.
    let end_to_end = |f: &GraphFiber| -> Vec<[f64; 2]> {
        let inner = f
            .centreline_px
            .iter()
            .map(|p| local([p[0] as f64, p[1] as f64]));
        std::iter::once(local(f.ends_px[0]))
            .chain(inner)
            .chain(std::iter::once(local(f.ends_px[1])))
            .collect()
    };
    let mut polygon = end_to_end(a);
    let mut back = end_to_end(b);
    // Back along b from the end beside a's last pixel.
    if d(last, b_first) > d(last, b_last) {
        back.reverse();
    }
    polygon.extend(back);
    fill_polygon(mask, &polygon);
    for p in a.centreline_px.iter().chain(&b.centreline_px) {
        let (x, y) = (p[0].wrapping_sub(origin[0]), p[1].wrapping_sub(origin[1]));
        if x < mask.width && y < mask.height {
            mask.set(x, y, true);
        }
    }
}

/// Sets every pixel of `mask` whose centre lies inside `polygon` (even-odd rule; a centre on a
/// left or upper edge counts as inside).
fn fill_polygon(mask: &mut Mask, polygon: &[[f64; 2]]) {
    if polygon.len() < 3 {
        return;
    }
    let (w, h) = (mask.width, mask.height);
    let top = polygon
        .iter()
        .map(|p| p[1])
        .fold(f64::MAX, f64::min)
        .max(0.0) as usize;
    let bottom = (polygon
        .iter()
        .map(|p| p[1])
        .fold(f64::MIN, f64::max)
        .max(0.0) as usize)
        .min(h.saturating_sub(1));
    let mut crossings = Vec::new();
    for y in top..=bottom {
        let yc = y as f64;
        crossings.clear();
        for (k, p) in polygon.iter().enumerate() {
            let q = polygon[(k + 1) % polygon.len()];
            if (p[1] <= yc) != (q[1] <= yc) {
                crossings.push(p[0] + (yc - p[1]) / (q[1] - p[1]) * (q[0] - p[0]));
            }
        }
        crossings.sort_by(f64::total_cmp);
        for span in crossings.chunks_exact(2) {
            let from = span[0].ceil().max(0.0) as usize;
            let to = span[1].floor();
            if to < 0.0 {
                continue;
            }
            for x in from..=(to as usize).min(w.saturating_sub(1)) {
                mask.set(x, y, true);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fills_the_band_between_two_centrelines() {
        let strand = |y: usize| GraphFiber {
            ends_px: [[9.5, y as f64], [40.5, y as f64]],
            centreline_px: (11..=39).map(|x| [x, y]).collect(),
            ..Default::default()
        };
        let mut mask = Mask::new(60, 40);
        // The second strand runs the same way: it is walked back from its end beside the
        // first's last pixel.
        fill_between(&mut mask, [5, 5], &strand(10), &strand(20));
        for y in 0..40 {
            for x in 0..60 {
                let band = (5..=35).contains(&x) && (5..=15).contains(&y);
                let between = (5..=35).contains(&x) && (6..=14).contains(&y);
                let on_centreline = (6..=34).contains(&x) && (y == 5 || y == 15);
                if between || on_centreline {
                    assert!(mask.get(x, y), "({x}, {y})");
                } else if !band {
                    assert!(!mask.get(x, y), "({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn walls_apart_at_one_end_or_of_unlike_length_are_no_pair() {
        let strand = |y0: usize, y1: usize, x1: usize| GraphFiber {
            ends_px: [[10.0, y0 as f64], [x1 as f64, y1 as f64]],
            centreline_px: (10..=x1)
                .map(|x| [x, y0 + (y1.saturating_sub(y0)) * (x - 10) / (x1 - 10)])
                .collect(),
            measurements: crate::detector::FiberMeasurements {
                contour_length_px: (x1 - 10) as f64,
                ..Default::default()
            },
            ..Default::default()
        };
        let straight = strand(50, 50, 190);
        assert_eq!(
            twin_walls(&[straight.clone(), strand(62, 62, 190)], &[5.0; 2], 30.0).len(),
            1
        );
        // Diverging to 60 px apart at the far end.
        assert!(twin_walls(&[straight.clone(), strand(62, 110, 190)], &[5.0; 2], 30.0).is_empty());
        // Half as long.
        assert!(twin_walls(&[straight.clone(), strand(62, 62, 100)], &[5.0; 2], 30.0).is_empty());
        // Three times as wide.
        assert!(twin_walls(&[straight, strand(62, 62, 190)], &[5.0, 15.0], 30.0).is_empty());
    }
}
