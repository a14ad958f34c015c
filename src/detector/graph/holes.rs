//! Hole filling limited to the holes a fiber can have: the paper's `imfill` (section 3.1) for
//! holes no wider than a fiber; beyond the paper (issue 6, "Segmentation that holds up").
//!
//! Inside a fiber a hole is a lumen, a glint or a crack, never wider than the fiber. A wider
//! hole is background that fibers or lines close in: a curled fiber touching itself, two
//! crossing fibers and the edge of a water film. `imfill` makes one blob of it, whose skeleton
//! runs through the background; here it stays background.

use super::distance::squared_euclidean_distance;
use crate::detector::runs::{connected_runs, Connectivity};
use crate::detector::Mask;

/// The widest fibers are 70 µm thick (paper section 1): a hole inside one is narrower.
pub const WIDEST_FIBER_UM: f64 = 70.0;

/// Fills, in `mask`, every hole (background that cannot be reached from the image border
/// through 4-connected background, as in [`fill_holes`](crate::detector::fill_holes::fill_holes))
/// that is at most `max_width` pixels across, its width being that of the widest run of pixels
/// it holds in any direction, as the distance transform measures it (`2 d - 1`). Returns the
/// number of pixels filled.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::holes::fill_narrow_holes;
/// let mut mask = Mask::from_ascii(&[
///     "##############",
///     "#..#.........#",
///     "#..#.........#",
///     "#..#.........#",
///     "#..#.........#",
///     "##############",
/// ]);
/// assert_eq!(fill_narrow_holes(&mut mask, 2.0), 8); // the left hole, 2 px across, not the right
/// assert!(mask.get(1, 1) && !mask.get(6, 2));
/// ```
pub fn fill_narrow_holes(mask: &mut Mask, max_width: f64) -> usize {
    let width = mask.width;
    let (runs, roots) = connected_runs(mask, false, Connectivity::Four);
    let mut reaches_border = vec![false; runs.len()];
    // Bounding box of each hole, by its root run: x0, y0, x1, y1 (exclusive ends).
    let mut bounds = vec![[usize::MAX, usize::MAX, 0, 0]; runs.len()];
    for (run, &root) in runs.iter().zip(&roots) {
        if run.y == 0 || run.y + 1 == mask.height || run.start == 0 || run.end == width {
            reaches_border[root] = true;
        }
        let b = &mut bounds[root];
        *b = [
            b[0].min(run.start),
            b[1].min(run.y),
            b[2].max(run.end),
            b[3].max(run.y + 1),
        ];
    }
    // A hole no wider than the limit in one direction of its box is narrow enough; the others
    // are measured, each in its own box, by the distance transform.
    let mut narrow = vec![false; runs.len()];
    for (root, b) in bounds.iter().enumerate() {
        if roots[root] != root || reaches_border[root] {
            continue;
        }
        let (w, h) = (b[2] - b[0], b[3] - b[1]);
        narrow[root] = (w.min(h) as f64) <= max_width || {
            let mut hole = Mask::new(w + 2, h + 2);
            for (run, _) in runs.iter().zip(&roots).filter(|(_, &r)| r == root) {
                let row = (run.y - b[1] + 1) * (w + 2);
                hole.data[row + run.start - b[0] + 1..row + run.end - b[0] + 1].fill(true);
            }
            let deepest = squared_euclidean_distance(&hole)
                .into_iter()
                .fold(0.0f64, f64::max);
            2.0 * deepest.sqrt() - 1.0 <= max_width
        };
    }
    let mut filled = 0;
    for (run, &root) in runs.iter().zip(&roots) {
        if narrow[root] {
            mask.data[run.y * width + run.start..run.y * width + run.end].fill(true);
            filled += run.end - run.start;
        }
    }
    filled
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::graph::lines::tests::{ascii_mask, oracle_cases};

    #[test]
    fn fills_the_holes_scipy_finds_narrow_enough() {
        let cases = oracle_cases("holes");
        assert!(cases.len() >= 9);
        let mut some_filled = false;
        for (case, mut mask) in cases {
            let max_width = case["max_width"].as_f64().expect("max_width");
            let before = mask.count();
            let filled = fill_narrow_holes(&mut mask, max_width);
            assert_eq!(mask.count(), before + filled);
            some_filled |= filled > 0;
            assert_eq!(
                mask,
                ascii_mask(&case["filled"]),
                "{} at {max_width} px",
                case["name"]
            );
        }
        assert!(some_filled);
    }

    #[test]
    fn leaves_the_background_a_curled_fiber_closes_in() {
        // A ring 4 px wide around a disk of background 30 px across, with a tube's lumen 3 px
        // wide in its wall: the lumen is filled, the disk is not.
        let (w, h) = (60, 60);
        let mut mask = Mask::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let r = ((x as f64 - 30.0).powi(2) + (y as f64 - 30.0).powi(2)).sqrt();
                mask.set(
                    x,
                    y,
                    (15.0..22.0).contains(&r) && !(17.5..19.5).contains(&r),
                );
            }
        }
        let lumen_and_wall = mask.count();
        let filled = fill_narrow_holes(&mut mask, 10.0);
        assert!(filled > 0 && mask.get(48, 30), "lumen at r = 18 filled");
        assert!(
            !mask.get(30, 30),
            "the enclosed background stays background"
        );
        assert!(mask.count() - lumen_and_wall == filled);
    }
}
