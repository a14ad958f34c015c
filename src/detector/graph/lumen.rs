//! Lumen filling: the light channel between the two dark walls of a hollow fiber is part of the
//! fiber; beyond the paper (issue 6, "Segmentation that holds up", before the paper's hole
//! filling of section 3.1).
//!
//! A fiber that has not collapsed is a tube: in transmitted light its walls, seen edge-on, are
//! dark, and its lumen, where the light crosses only the two walls, is much lighter, often
//! lighter than Otsu's level. The threshold then finds two thin walls joined at the tips, or at
//! one tip only, where the paper's hole filling cannot close the lumen, and the centreline runs
//! out along one wall and back along the other. The lumen is mostly still darker than the
//! background (the light crossed two walls), while the background between two separate fibers,
//! or between the arms of a curled one, is not: a short run of pixels between two pieces of the
//! mask, along a row or a column, that is darker than the background all along is filled.
//!
//! A tube can also carry as much light as the background, or more, as a lens does. Its walls
//! are then all the threshold finds, each thinner than any fiber, and the line rules would cut
//! them away. So a run of any shade is filled too where both its sides are that thin, away
//! from anything thicker, and the channel it joins runs a long way along them
//! ([`fill_lumens`]).

use crate::detector::graph::lines::open_with_disk;
use crate::detector::runs::runs_in_row;
use crate::detector::{GrayImage, Mask, Polarity};

/// Noise deviations towards the fibers' side beyond which a pixel is darker than the background.
pub const LUMEN_SIGMAS: f32 = 3.0;
/// Share of a run's pixels that must be that dark: noise lifts a few of them.
pub const LUMEN_SHARE: f32 = 0.9;
/// The least length over mean width of a channel that thin walls alone vouch for in part: a
/// lumen runs along its fiber, many times as long as it is wide, while the background between
/// two fibrils forking from a tip is a short wedge (6.1 times as long as wide, where the two run
/// on side by side, on the project's own set).
pub const MIN_WALLED_ELONGATION: f64 = 6.5;

/// How wide and long a lumen is, and how thin the walls that hold a light one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LumenSize {
    /// The longest run filled, px.
    pub max_gap: usize,
    /// The shortest channel filled (the diagonal of its bounding box), px.
    pub min_length: f64,
    /// Walls at most this thick along the run, px, hold a lumen of any shade; `0` asks every
    /// lumen to be darker than the background.
    pub max_wall: usize,
}

/// Fills in `mask` the runs of background pixels along a row or a column that lie between two
/// mask pixels, are at most `size.max_gap` pixels long, and of which at least [`LUMEN_SHARE`]
/// lie [`LUMEN_SIGMAS`] noise deviations (`sigma`) beyond `background` on the fibers' side
/// (`polarity`) in `image` (unit intensities), where they join into a channel whose bounding
/// box has a diagonal of at least `size.min_length` pixels. A lumen runs along the fiber; the
/// blurred wedge between a fibril and the fiber it leaves is dark too, but only a few pixels
/// long. Runs are found in the mask as it was given, so the order of rows and columns does not
/// matter. Returns the number of pixels filled.
///
/// With `size.max_wall` above 0, runs of any shade are filled too where their two sides, along
/// the run, are mask runs at most `size.max_wall` pixels long, lying no nearer than that to a
/// part of the mask thicker than a wall: walls that thin are a hollow fiber's seen edge-on, and
/// a tube can carry as much light as the background or more (it focuses it), where the lumen
/// test by shade sees plain background. A channel that such runs join must be
/// [`MIN_WALLED_ELONGATION`] times as long as it is wide.
///
/// ```
/// use fiber_ends::detector::{GrayImage, Mask, Polarity};
/// use fiber_ends::detector::graph::lumen::{fill_lumens, LumenSize};
/// // Two walls 2 px wide around a lumen 4 px wide, darker (150) than the background (200).
/// let row = [200, 60, 60, 150, 150, 150, 150, 60, 60, 200u8];
/// let image = GrayImage::from_u8(10, 1, row.to_vec()).unwrap();
/// let mut mask = Mask::from_ascii(&[".##....##."]);
/// let size = LumenSize { max_gap: 8, min_length: 0.0, max_wall: 0 };
/// let filled = fill_lumens(&mut mask, &image, 200.0 / 255.0, 2.0 / 255.0, Polarity::Dark, size);
/// assert_eq!(filled, 4);
/// assert_eq!(mask, Mask::from_ascii(&[".########."]));
///
/// // A tube 30 px long whose lumen is as light as the background: only thin walls hold it.
/// let row = [200, 60, 60, 200, 201, 199, 200, 60, 60, 200u8];
/// let image = GrayImage::from_u8(10, 30, row.repeat(30)).unwrap();
/// let mut mask = Mask::from_ascii(&[".##....##."; 30]);
/// let size = LumenSize { max_gap: 8, min_length: 20.0, max_wall: 2 };
/// let filled = fill_lumens(&mut mask, &image, 200.0 / 255.0, 2.0 / 255.0, Polarity::Dark, size);
/// assert_eq!(filled, 4 * 30);
/// assert_eq!(mask, Mask::from_ascii(&[".########."; 30]));
/// ```
pub fn fill_lumens(
    mask: &mut Mask,
    image: &GrayImage,
    background: f32,
    sigma: f32,
    polarity: Polarity,
    size: LumenSize,
) -> usize {
    let LumenSize {
        max_gap,
        min_length,
        max_wall,
    } = size;
    let (w, h) = (mask.width, mask.height);
    if image.width() != w || image.height() != h || max_gap == 0 {
        return 0;
    }
    let thin = |length: usize| max_wall > 0 && length <= max_wall;
    // How many mask pixels of column `x` run on over `rows`, counted up to one past `max_wall`.
    let column_run = |x: usize, rows: &mut dyn Iterator<Item = usize>| {
        rows.take(max_wall + 1)
            .take_while(|&gy| mask.data[gy * w + x])
            .count()
    };
    let limit = LUMEN_SIGMAS * sigma.max(1e-6);
    // An f32 holds every u8 and u16 sample's unit value exactly as rounded from the f64.
    let is_dark = |i: usize| polarity.towards_fibers(image.unit(i) as f32, background) >= limit;
    let dark_enough = |count: usize, len: usize| count as f32 >= LUMEN_SHARE * len as f32;
    let mut fill = vec![false; w * h];
    let mut marked = Vec::new();
    // Gaps between thin walls, of any shade, as (first wall pixel, other wall pixel, step from
    // one to the other): filled below where neither wall lies near a core.
    let mut between_walls: Vec<(usize, usize, usize)> = Vec::new();
    // The mask's rows as runs: only the gaps between runs and the mask pixels are visited.
    // `last_in_column[x]` is the last row with a mask pixel in column x so far.
    let mut last_in_column: Vec<Option<usize>> = vec![None; w];
    for y in 0..h {
        let row = &mask.data[y * w..(y + 1) * w];
        let mut previous: Option<(usize, usize)> = None;
        for (run_start, run_end) in runs_in_row(row, true) {
            if let Some((previous_start, gap_start)) = previous {
                let len = run_start - gap_start;
                if len <= max_gap {
                    let count = (gap_start..run_start)
                        .filter(|&x| is_dark(y * w + x))
                        .count();
                    let span = y * w + gap_start..y * w + run_start;
                    if dark_enough(count, len) {
                        fill[span.clone()].fill(true);
                        marked.extend(span);
                    } else if thin(gap_start - previous_start) && thin(run_end - run_start) {
                        between_walls.push((span.start - 1, span.end, 1));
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
                        } else if thin(column_run(x, &mut (0..=above).rev()))
                            && thin(column_run(x, &mut (y..h)))
                        {
                            between_walls.push((above * w + x, y * w + x, w));
                        }
                    }
                }
                *last = Some(y);
            }
            previous = Some((run_start, run_end));
        }
    }
    // Which filled pixels only the walls vouch for.
    let mut by_walls = vec![false; if between_walls.is_empty() { 0 } else { w * h }];
    if !between_walls.is_empty() {
        let cores = Cores::of(mask, max_wall);
        for (wall, other_wall, step) in between_walls {
            if !cores.near(wall) && !cores.near(other_wall) {
                for i in (wall + step..other_wall).step_by(step) {
                    if !fill[i] {
                        fill[i] = true;
                        by_walls[i] = true;
                        marked.push(i);
                    }
                }
            }
        }
    }
    let mut filled = 0;
    for channel in channels(&mut fill, &marked, w, h) {
        let walled = !by_walls.is_empty() && channel.pixels.iter().any(|&i| by_walls[i]);
        // Length over mean width, the width being the pixels over the length.
        let elongated =
            channel.extent * channel.extent >= MIN_WALLED_ELONGATION * channel.pixels.len() as f64;
        if channel.extent >= min_length && (!walled || elongated) {
            for &i in &channel.pixels {
                mask.data[i] = true;
            }
            filled += channel.pixels.len();
        }
    }
    filled
}

/// The thick parts of a mask: where the walls of a light lumen are thin along one row or column
/// but lie near a part thicker than a wall, they are a fibril leaving a fiber, or a fiber's
/// tip, and the gap between them is background.
struct Cores {
    cores: Mask,
    /// How near a core a wall may not lie, px: a wall's thickness.
    reach: usize,
}

impl Cores {
    fn of(mask: &Mask, max_wall: usize) -> Cores {
        // A disk wider than the thickest wall fits only in a core: this radius gives a digital
        // disk `max_wall + 1` or `+ 2` pixels across.
        let cores = open_with_disk(mask, 0.5 * max_wall as f64 + 1.0);
        Cores {
            cores,
            reach: max_wall,
        }
    }

    /// Whether a core lies within `reach` of pixel `i` both across and down (a square window).
    fn near(&self, i: usize) -> bool {
        let (w, h) = (self.cores.width, self.cores.height);
        let (x, y) = (i % w, i / w);
        let (x0, x1) = (x.saturating_sub(self.reach), (x + self.reach + 1).min(w));
        (y.saturating_sub(self.reach)..(y + self.reach + 1).min(h))
            .any(|ny| self.cores.data[ny * w + x0..ny * w + x1].contains(&true))
    }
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

    /// [`fill_lumens`] with the test images' noise deviation, 2 grey levels, and no wall rule.
    fn fill(
        mask: &mut Mask,
        image: &GrayImage,
        background: u8,
        polarity: Polarity,
        max_gap: usize,
        min_length: f64,
    ) -> usize {
        let background = f32::from(background) / 255.0;
        let size = LumenSize {
            max_gap,
            min_length,
            max_wall: 0,
        };
        fill_lumens(mask, image, background, 2.0 / 255.0, polarity, size)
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

    /// An image of `mask`'s pixels at 60 on 200, and [`fill_lumens`] on it with
    /// walls up to 3 px and channels from 10 px, gaps up to 12 px.
    fn fill_walled(mask: &mut Mask) -> usize {
        let pixels = mask
            .data
            .iter()
            .map(|&m| if m { 60 } else { 200 })
            .collect();
        let image = GrayImage::from_u8(mask.width, mask.height, pixels).unwrap();
        let size = LumenSize {
            max_gap: 12,
            min_length: 10.0,
            max_wall: 3,
        };
        fill_lumens(
            mask,
            &image,
            200.0 / 255.0,
            2.0 / 255.0,
            Polarity::Dark,
            size,
        )
    }

    #[test]
    fn a_light_lumen_is_filled_but_not_beside_the_solid_cap() {
        // A tube 60 rows long closed by a solid cap of 6 rows: walls 2 px wide, a lumen 5 px
        // wide as light as the background.
        let rows: Vec<&str> = std::iter::repeat_n("..#########..", 6)
            .chain(std::iter::repeat_n("..##.....##..", 60))
            .collect();
        let mut mask = Mask::from_ascii(&rows);
        assert!(fill_walled(&mut mask) > 0);
        // Within a wall's thickness of the cap the lumen stays open; beyond, it is filled.
        assert!(!mask.get(6, 6) && !mask.get(6, 8));
        assert!((10..66).all(|y| (4..9).all(|x| mask.get(x, y))));
    }

    #[test]
    fn the_wedge_between_two_forking_fibrils_is_no_lumen() {
        // Two lines 2 px wide forking from one point: thin walls round a light gap, but where
        // the gap is narrow enough to be a lumen, about 4 times as long as it is wide, not a
        // channel along a fiber.
        let mut mask = Mask::new(40, 16);
        for y in 0..14 {
            for x in [19 - y, 20 - y, 20 + y, 21 + y] {
                mask.set(x, y + 1, true);
            }
        }
        let before = mask.clone();
        assert_eq!(fill_walled(&mut mask), 0);
        assert_eq!(mask, before);
    }

    #[test]
    fn two_fibers_side_by_side_are_no_walls() {
        // Bars 5 px wide, thicker than a wall, 4 px apart with background between them.
        let mut mask = Mask::from_ascii(&[".#####....#####."; 60]);
        let before = mask.clone();
        assert_eq!(fill_walled(&mut mask), 0);
        assert_eq!(mask, before);
        // The same bars 3 px wide are walls.
        let mut mask = Mask::from_ascii(&["...###....###..."; 60]);
        assert_eq!(fill_walled(&mut mask), 4 * 60);
    }
}
