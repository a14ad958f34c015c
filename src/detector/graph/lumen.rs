//! Lumen filling: the light channel between the two dark walls of a hollow fiber is part of the
//! fiber; beyond the paper (issue 6, "Segmentation that holds up", before the paper's hole
//! filling of section 3.1).
//!
//! A fiber that has not collapsed is a tube: in transmitted light its walls, seen edge-on, are
//! dark, and its lumen, where the light crosses only the two walls, is much lighter, often
//! lighter than Otsu's level. The threshold then finds two thin walls joined at the tips, or at
//! one tip only, where the paper's hole filling cannot close the lumen, and the centreline runs
//! out along one wall and back along the other. The lumen is still darker than the background
//! (the light crossed two walls), while the background between two separate fibers, or between
//! the arms of a curled one, is not: a short run of pixels between two pieces of the mask, along
//! a row or a column, that is darker than the background all along is filled.

use crate::detector::runs::runs_in_row;
use crate::detector::{GrayImage, Mask, Polarity};

/// Noise deviations towards the fibers' side beyond which a pixel is darker than the background.
pub const LUMEN_SIGMAS: f32 = 3.0;
/// Share of a run's pixels that must be that dark: noise lifts a few of them.
pub const LUMEN_SHARE: f32 = 0.9;

/// Fills in `mask` the runs of background pixels along a row or a column that lie between two
/// mask pixels, are at most `max_gap` pixels long, and of which at least [`LUMEN_SHARE`] lie
/// [`LUMEN_SIGMAS`] noise deviations (`sigma`) beyond `background` on the fibers' side
/// (`polarity`) in `image` (unit intensities), where they join into a channel whose bounding
/// box has a diagonal of at least `min_length` pixels. A lumen runs along the fiber; the blurred
/// wedge between a fibril and the fiber it leaves is dark too, but only a few pixels long.
/// Runs are found in the mask as it was given, so the order of rows and columns does not
/// matter. Returns the number of pixels filled.
///
/// ```
/// use fiber_ends::detector::{GrayImage, Mask, Polarity};
/// use fiber_ends::detector::graph::lumen::fill_lumens;
/// // Two walls 2 px wide around a lumen 4 px wide, darker (150) than the background (200).
/// let row = [200, 60, 60, 150, 150, 150, 150, 60, 60, 200u8];
/// let image = GrayImage::from_u8(10, 1, row.to_vec()).unwrap();
/// let mut mask = Mask::from_ascii(&[".##....##."]);
/// let filled = fill_lumens(&mut mask, &image, 200.0 / 255.0, 2.0 / 255.0, Polarity::Dark, 8, 0.0);
/// assert_eq!(filled, 4);
/// assert_eq!(mask, Mask::from_ascii(&[".########."]));
/// ```
pub fn fill_lumens(
    mask: &mut Mask,
    image: &GrayImage,
    background: f32,
    sigma: f32,
    polarity: Polarity,
    max_gap: usize,
    min_length: f64,
) -> usize {
    let (w, h) = (mask.width, mask.height);
    if image.width() != w || image.height() != h || max_gap == 0 {
        return 0;
    }
    let limit = LUMEN_SIGMAS * sigma.max(1e-6);
    // An f32 holds every u8 and u16 sample's unit value exactly as rounded from the f64.
    let is_dark = |i: usize| polarity.towards_fibers(image.unit(i) as f32, background) >= limit;
    let dark_enough = |count: usize, len: usize| count as f32 >= LUMEN_SHARE * len as f32;
    let mut fill = vec![false; w * h];
    let mut marked = Vec::new();
    // The mask's rows as runs: only the gaps between runs and the mask pixels are visited.
    // `last_in_column[x]` is the last row with a mask pixel in column x so far.
    let mut last_in_column: Vec<Option<usize>> = vec![None; w];
    for y in 0..h {
        let row = &mask.data[y * w..(y + 1) * w];
        let mut previous_end: Option<usize> = None;
        for (run_start, run_end) in runs_in_row(row, true) {
            if let Some(gap_start) = previous_end {
                let len = run_start - gap_start;
                if len <= max_gap {
                    let count = (gap_start..run_start)
                        .filter(|&x| is_dark(y * w + x))
                        .count();
                    if dark_enough(count, len) {
                        let span = y * w + gap_start..y * w + run_start;
                        fill[span.clone()].fill(true);
                        marked.extend(span);
                    }
                }
            }
            for (x, last) in last_in_column
                .iter_mut()
                .enumerate()
                .take(run_end)
                .skip(run_start)
            {
                if let Some(above) = *last {
                    let len = y - above - 1;
                    if (1..=max_gap).contains(&len) {
                        let count = (above + 1..y).filter(|&gy| is_dark(gy * w + x)).count();
                        if dark_enough(count, len) {
                            for gy in above + 1..y {
                                fill[gy * w + x] = true;
                                marked.push(gy * w + x);
                            }
                        }
                    }
                }
                *last = Some(y);
            }
            previous_end = Some(run_end);
        }
    }
    let mut filled = 0;
    for channel in channels(&mut fill, &marked, w, h) {
        if channel.extent >= min_length {
            for &i in &channel.pixels {
                mask.data[i] = true;
            }
            filled += channel.pixels.len();
        }
    }
    filled
}

/// A connected region of filled runs: its pixels and the diagonal of its bounding box.
struct Channel {
    pixels: Vec<usize>,
    extent: f64,
}

/// The 8-connected regions of `fill` (cleared as they are taken), by flood fill from each of
/// its pixels, listed in `marked`: the fill is sparse, so this costs what it holds, not the
/// frame.
fn channels(fill: &mut [bool], marked: &[usize], w: usize, h: usize) -> Vec<Channel> {
    let mut out = Vec::new();
    for &start in marked {
        if !fill[start] {
            continue;
        }
        fill[start] = false;
        let mut stack = vec![start];
        let mut pixels = Vec::new();
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % w, i / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            pixels.push(i);
            for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    let j = ny * w + nx;
                    if fill[j] {
                        fill[j] = false;
                        stack.push(j);
                    }
                }
            }
        }
        let extent = ((x1 - x0 + 1) as f64).hypot((y1 - y0 + 1) as f64);
        out.push(Channel { pixels, extent });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`fill_lumens`] with the test images' noise deviation, 2 grey levels.
    fn fill(
        mask: &mut Mask,
        image: &GrayImage,
        background: u8,
        polarity: Polarity,
        max_gap: usize,
        min_length: f64,
    ) -> usize {
        let background = f32::from(background) / 255.0;
        fill_lumens(
            mask,
            image,
            background,
            2.0 / 255.0,
            polarity,
            max_gap,
            min_length,
        )
    }

    #[test]
    fn a_gap_as_light_as_the_background_is_left_open() {
        // Two separate bars with background between them, and a gap too long.
        let row = [
            200, 60, 60, 199, 201, 200, 60, 60, 150, 150, 150, 150, 150, 60u8,
        ];
        let image = GrayImage::from_u8(row.len(), 1, row.to_vec()).unwrap();
        let mut mask = Mask::from_ascii(&[".##...##.....#"]);
        let before = mask.clone();
        let n = fill(&mut mask, &image, 200, Polarity::Dark, 4, 0.0);
        assert_eq!(n, 0);
        assert_eq!(mask, before);
    }

    #[test]
    fn columns_are_filled_as_rows_are() {
        // A horizontal hollow fiber: walls on rows 1 and 4, a darker lumen on rows 2 and 3.
        let (w, h) = (6, 6);
        let mut pixels = vec![200u8; w * h];
        for x in 0..w {
            pixels[w + x] = 60;
            pixels[4 * w + x] = 60;
            pixels[2 * w + x] = 150;
            pixels[3 * w + x] = 150;
        }
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        let mut mask =
            Mask::from_ascii(&["......", "######", "......", "......", "######", "......"]);
        let n = fill(&mut mask, &image, 200, Polarity::Dark, 8, 0.0);
        assert_eq!(n, 12);
        assert!((1..5).all(|y| (0..w).all(|x| mask.get(x, y))));
        assert!((0..w).all(|x| !mask.get(x, 0) && !mask.get(x, 5)));
    }

    #[test]
    fn a_short_dark_stretch_is_no_lumen() {
        // Two walls 40 px long around a darker lumen, and beside them a dark wedge 4 px long
        // (blur between a fibril and its fiber): with a 20 px minimum only the lumen is filled.
        let (w, h) = (60, 12);
        let mut pixels = vec![200u8; w * h];
        let mut mask = Mask::new(w, h);
        for x in 5..45 {
            for y in [2, 6] {
                pixels[y * w + x] = 60;
                mask.set(x, y, true);
            }
            for y in 3..6 {
                pixels[y * w + x] = 150;
            }
        }
        for x in 50..54 {
            for y in [8, 10] {
                pixels[y * w + x] = 60;
                mask.set(x, y, true);
            }
            pixels[9 * w + x] = 150;
        }
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        let mut short_allowed = mask.clone();
        assert_eq!(
            fill(&mut short_allowed, &image, 200, Polarity::Dark, 8, 0.0),
            124
        );
        let n = fill(&mut mask, &image, 200, Polarity::Dark, 8, 20.0);
        assert_eq!(n, 120);
        assert!(mask.get(20, 4) && !mask.get(51, 9));
    }

    #[test]
    fn light_fibers_have_their_lumen_on_the_light_side() {
        let row = [50, 200, 120, 120, 200, 50u8];
        let image = GrayImage::from_u8(6, 1, row.to_vec()).unwrap();
        let mut mask = Mask::from_ascii(&[".#..#."]);
        let n = fill(&mut mask, &image, 50, Polarity::Light, 8, 0.0);
        assert_eq!(n, 2);
    }
}
