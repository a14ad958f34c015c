//! Morphological hole filling as MATLAB `imfill(bw, 'holes')` does it
//! (paper section 3.1): the holes and cracks inside fibers become foreground.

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
/// // A gap on the diagonal does not let the background through.
/// let diagonal_gap = Mask::from_ascii(&[
///     ".###.",
///     "#...#",
///     "####.",
/// ]);
/// assert_eq!(fill_holes(&diagonal_gap).count(), 13);
/// ```
pub fn fill_holes(mask: &Mask) -> Mask {
    let (width, height) = (mask.width, mask.height);
    if width == 0 || height == 0 {
        return mask.clone();
    }
    let mut outside = vec![false; mask.data.len()];
    let mut stack = Vec::new();
    let visit = |i: usize, outside: &mut Vec<bool>, stack: &mut Vec<usize>| {
        if !mask.data[i] && !outside[i] {
            outside[i] = true;
            stack.push(i);
        }
    };
    for x in 0..width {
        visit(x, &mut outside, &mut stack);
        visit((height - 1) * width + x, &mut outside, &mut stack);
    }
    for y in 0..height {
        visit(y * width, &mut outside, &mut stack);
        visit(y * width + width - 1, &mut outside, &mut stack);
    }
    while let Some(i) = stack.pop() {
        let (x, y) = (i % width, i / width);
        if x > 0 {
            visit(i - 1, &mut outside, &mut stack);
        }
        if x + 1 < width {
            visit(i + 1, &mut outside, &mut stack);
        }
        if y > 0 {
            visit(i - width, &mut outside, &mut stack);
        }
        if y + 1 < height {
            visit(i + width, &mut outside, &mut stack);
        }
    }
    Mask {
        width,
        height,
        data: outside.into_iter().map(|o| !o).collect(),
    }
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
