//! Morphological hole filling as MATLAB `imfill(bw, 'holes')` does it
//! (paper section 3.1): the holes and cracks inside fibers become foreground.

use super::runs::{connected_runs, set_runs, Connectivity, Run};
use super::Mask;

/// Returns `mask` with every hole filled: a background pixel that cannot be
/// reached from the image border through 4-connected background pixels
/// becomes foreground. (Background 4-connectivity is the complement of the
/// 8-connected foreground `imfill` assumes for 2-D images.)
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::fill_holes::fill_holes;
/// let ring = Mask::from_ascii(&[
///     "#####",
///     "#...#",
///     "#####",
/// ]);
/// assert_eq!(fill_holes(&ring).count(), 15);
/// // The outside touches the inside only diagonally (at the corners), which
/// // does not connect background: the three inner pixels are a hole too.
/// let diagonal_gap = Mask::from_ascii(&[
///     ".###.",
///     "#...#",
///     "####.",
/// ]);
/// assert_eq!(fill_holes(&diagonal_gap).count(), 9 + 3);
/// ```
pub fn fill_holes(mask: &Mask) -> Mask {
    fill_holes_in(mask.clone())
}

/// [`fill_holes`], filling `mask` itself instead of a copy.
pub fn fill_holes_in(mut mask: Mask) -> Mask {
    let (runs, roots, is_hole) = hole_runs(&mask);
    set_runs(&mut mask, &runs, &roots, &is_hole, true);
    mask
}

/// The background runs of `mask` in raster order, each with the root run of its 4-connected
/// set, and for each root whether its set is a hole: background that cannot reach the image
/// border.
pub(crate) fn hole_runs(mask: &Mask) -> (Vec<Run>, Vec<usize>, Vec<bool>) {
    let (width, height) = (mask.width, mask.height);
    let (runs, roots) = connected_runs(mask, false, Connectivity::Four);
    let mut is_hole = vec![true; runs.len()];
    for (run, &root) in runs.iter().zip(&roots) {
        if run.y == 0 || run.y + 1 == height || run.start == 0 || run.end == width {
            is_hole[root] = false;
        }
    }
    (runs, roots, is_hole)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fills_nested_holes_and_keeps_open_bays() {
        let mask = Mask::from_ascii(&[
            ".........",
            ".#######.",
            ".#.....#.",
            ".#.###.#.",
            ".#.#.#.#.",
            ".#.###.#.",
            ".#######.",
            "....#....",
            "...#.#...",
            "...#.....",
        ]);
        let filled = fill_holes(&mask);
        let want = Mask::from_ascii(&[
            ".........",
            ".#######.",
            ".#######.",
            ".#######.",
            ".#######.",
            ".#######.",
            ".#######.",
            "....#....",
            "...#.#...",
            "...#.....",
        ]);
        assert_eq!(filled, want);
    }

    #[test]
    fn background_on_the_border_is_never_a_hole() {
        let mask = Mask::from_ascii(&["#.#", "#.#", "###"]);
        assert_eq!(fill_holes(&mask), mask);
        let empty = Mask::new(4, 3);
        assert_eq!(fill_holes(&empty), empty);
    }

    #[test]
    fn single_pixel_images() {
        assert_eq!(fill_holes(&Mask::from_ascii(&["."])).count(), 0);
        assert_eq!(fill_holes(&Mask::from_ascii(&["#"])).count(), 1);
    }
}
