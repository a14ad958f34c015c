//! Hole filling limited to the holes a fiber can have: the paper's `imfill` (section 3.1) for
//! holes no wider than a fiber; beyond the paper (issue 6, "Segmentation that holds up").
//!
//! Inside a fiber a hole is a lumen, a glint or a crack, never wider than the fiber. A wider
//! hole is background that fibers or lines close in: a curled fiber touching itself, two
//! crossing fibers and the edge of a water film. `imfill` makes one blob of it, whose skeleton
//! runs through the background; here it stays background.

use super::distance::squared_euclidean_distance;
use crate::detector::components::Moments;
use crate::detector::config::micrometres_in_pixels;
use crate::detector::fill_holes::hole_runs;
use crate::detector::runs::set_runs;
use crate::detector::Mask;

/// The widest fibers are 70 µm thick (paper section 1): a hole inside one is narrower.
pub const WIDEST_FIBER_UM: f64 = 70.0;

/// The widest hole a fiber can hold, in pixels at `meters_per_pixel`: [`WIDEST_FIBER_UM`], or
/// without a scale no limit, which fills every hole as the paper's `imfill` does.
///
/// ```
/// use fiber_ends::detector::graph::holes::widest_hole_px;
/// assert_eq!(widest_hole_px(Some(2e-6)), 35.0);
/// assert_eq!(widest_hole_px(None), f64::INFINITY);
/// ```
pub fn widest_hole_px(meters_per_pixel: Option<f64>) -> f64 {
    micrometres_in_pixels(WIDEST_FIBER_UM, meters_per_pixel, f64::INFINITY)
}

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
    let (runs, roots, is_hole) = hole_runs(mask);
    let mut extents: Vec<Option<Moments>> = vec![None; runs.len()];
    for (run, &root) in runs.iter().zip(&roots) {
        if is_hole[root] {
            extents[root]
                .get_or_insert_with(|| Moments::starting_at(run.start, run.y))
                .add_run(run.y, run.start, run.end);
        }
    }
    // A hole no wider than the limit in one direction of its box is narrow enough; the others
    // are measured, each in its own box, by the distance transform.
    let mut narrow = vec![false; runs.len()];
    for (root, extent) in extents.iter().enumerate() {
        let Some(extent) = extent else {
            continue;
        };
        let b = extent.info(width, mask.height).bbox;
        narrow[root] = (b.width.min(b.height) as f64) <= max_width || {
            let mut hole = Mask::new(b.width + 2, b.height + 2);
            for (run, _) in runs.iter().zip(&roots).filter(|(_, &r)| r == root) {
                let row = (run.y - b.y + 1) * (b.width + 2);
                hole.data[row + run.start - b.x + 1..row + run.end - b.x + 1].fill(true);
            }
            let deepest = squared_euclidean_distance(&hole)
                .into_iter()
                .fold(0.0f64, f64::max);
            2.0 * deepest.sqrt() - 1.0 <= max_width
        };
    }
    set_runs(mask, &runs, &roots, &narrow, true)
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
