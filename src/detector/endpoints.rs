//! Skeleton endpoints with MATLAB `bwmorph(skel, 'endpoints')` semantics, grouped per fiber (paper section 3.2).
//!
//! A skeleton pixel is an endpoint when the background pixels among its
//! eight neighbours form exactly one 4-connected group (pixels outside the
//! image count as background). Since the centre is foreground, two
//! neighbours are 4-adjacent only when they follow each other around the
//! ring, so the rule counts the background runs around the pixel.
//!
//! What this means for small shapes, as MATLAB's table (R2016a and later)
//! does it:
//! - an isolated pixel is an endpoint (its eight background neighbours form
//!   one ring);
//! - both pixels of a 2-pixel blob (straight or diagonal) are endpoints, and
//!   all four pixels of a 2x2 square are;
//! - a pixel whose only foreground neighbours are two that touch each other
//!   is an endpoint: both outer pixels of a 3-pixel L are, so one tip can
//!   yield two endpoints next to each other;
//! - every pixel on the outline of a solid blob whose background around it
//!   is in one piece counts, so the rule only means "end" on thin skeletons;
//! - a pixel with no background neighbour is not an endpoint.
//!
//! MATLAB R2012b to R2015b shipped a table with one wrong entry (bug report
//! 1292331) that also marked a background pixel with a certain neighbourhood
//! as an endpoint; the corrected table, used here, only ever marks
//! foreground pixels.

use super::thinning::NEIGHBOUR_OFFSETS;
use super::Mask;

/// Number of 4-connected background groups among the eight neighbours of a
/// foreground pixel with neighbourhood `code` (bit layout of
/// [`NEIGHBOUR_OFFSETS`], a cycle around the pixel).
const fn background_groups(code: usize) -> u32 {
    if code == 0 {
        return 1;
    }
    let mut groups = 0;
    let mut i = 0;
    while i < 8 {
        let here = (code >> i) & 1;
        let previous = (code >> ((i + 7) % 8)) & 1;
        if here == 0 && previous == 1 {
            groups += 1;
        }
        i += 1;
    }
    groups
}

const fn endpoint_table() -> [bool; 256] {
    let mut table = [false; 256];
    let mut code = 0;
    while code < 256 {
        table[code] = background_groups(code) == 1;
        code += 1;
    }
    table
}

/// Whether a foreground pixel with 8-neighbourhood `code` (bit layout of
/// [`NEIGHBOUR_OFFSETS`]) is an endpoint.
pub const ENDPOINT_TABLE: [bool; 256] = endpoint_table();

/// The 8-neighbourhood code of pixel (`x`, `y`), zero padded.
#[inline]
fn neighbour_code(mask: &Mask, x: usize, y: usize) -> usize {
    let (w, h) = (mask.width, mask.height);
    if x > 0 && y > 0 && x + 1 < w && y + 1 < h {
        let d = &mask.data;
        let i = y * w + x;
        usize::from(d[i + 1])
            | usize::from(d[i + 1 - w]) << 1
            | usize::from(d[i - w]) << 2
            | usize::from(d[i - 1 - w]) << 3
            | usize::from(d[i - 1]) << 4
            | usize::from(d[i - 1 + w]) << 5
            | usize::from(d[i + w]) << 6
            | usize::from(d[i + 1 + w]) << 7
    } else {
        let mut code = 0;
        for (b, (dx, dy)) in NEIGHBOUR_OFFSETS.iter().enumerate() {
            if mask.get_padded(x as isize + dx, y as isize + dy) {
                code |= 1 << b;
            }
        }
        code
    }
}

/// Whether (`x`, `y`) is a skeleton endpoint; `false` for background pixels.
/// Panics if the pixel lies outside the mask.
pub fn is_endpoint(skeleton: &Mask, x: usize, y: usize) -> bool {
    skeleton.get(x, y) && ENDPOINT_TABLE[neighbour_code(skeleton, x, y)]
}

/// All endpoints of `skeleton`, `[x, y]`, in raster order (row by row).
///
/// ```
/// use fiber_ends::detector::{endpoints::endpoints, Mask};
/// let skeleton = Mask::from_ascii(&[
///     "#...#",
///     ".#.#.",
///     "..#..",
///     "..#..",
/// ]);
/// assert_eq!(endpoints(&skeleton), vec![[0, 0], [4, 0], [2, 3]]);
/// ```
pub fn endpoints(skeleton: &Mask) -> Vec<[usize; 2]> {
    let mut found = Vec::new();
    for_each_set_pixel(skeleton, |x, y| {
        if ENDPOINT_TABLE[neighbour_code(skeleton, x, y)] {
            found.push([x, y]);
        }
    });
    found
}

/// Calls `visit(x, y)` for every foreground pixel in raster order. Skeletons
/// are sparse, so runs of 64 pixels are tested at once (a branch-free OR the
/// compiler vectorises) and skipped when empty.
fn for_each_set_pixel(mask: &Mask, mut visit: impl FnMut(usize, usize)) {
    const RUN: usize = 64;
    for (y, row) in mask.data.chunks_exact(mask.width.max(1)).enumerate() {
        for (run_index, run) in row.chunks(RUN).enumerate() {
            if !run.iter().fold(false, |any, &set| any | set) {
                continue;
            }
            for (k, &set) in run.iter().enumerate() {
                if set {
                    visit(run_index * RUN + k, y);
                }
            }
        }
    }
}

/// The skeleton of one labelled component: what the end selection needs.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ComponentSkeleton {
    /// Skeleton pixels `[x, y]` inside the component, raster order.
    pub pixels: Vec<[usize; 2]>,
    /// The endpoints among them (the end candidates), raster order.
    pub endpoints: Vec<[usize; 2]>,
}

/// Splits a thinned image into the skeletons of the labelled components:
/// entry `k` holds the skeleton pixels and endpoints lying in component
/// `k + 1` of `labels` (row-major, one label per pixel, `0` = no kept
/// component; skeleton pixels there are ignored).
///
/// Endpoints are judged on the whole skeleton image; that equals judging
/// each component alone because different 8-connected components never
/// touch each other's 8-neighbourhoods.
///
/// Panics if `labels` does not have one entry per pixel or holds a label
/// above `label_count` — both are programming errors of the caller.
///
/// ```
/// use fiber_ends::detector::{endpoints::skeletons_by_label, Mask};
/// let skeleton = Mask::from_ascii(&["###.#"]);
/// let labels = [1, 1, 1, 0, 2];
/// let parts = skeletons_by_label(&skeleton, &labels, 2);
/// assert_eq!(parts[0].endpoints, vec![[0, 0], [2, 0]]);
/// assert_eq!(parts[1].pixels, vec![[4, 0]]);
/// assert_eq!(parts[1].endpoints, vec![[4, 0]]); // an isolated pixel is an endpoint
/// ```
pub fn skeletons_by_label(
    skeleton: &Mask,
    labels: &[u32],
    label_count: usize,
) -> Vec<ComponentSkeleton> {
    assert_eq!(
        labels.len(),
        skeleton.data.len(),
        "one label per skeleton pixel"
    );
    let mut parts = vec![ComponentSkeleton::default(); label_count];
    for_each_set_pixel(skeleton, |x, y| {
        let label = labels[y * skeleton.width + x];
        if label == 0 {
            return;
        }
        let part = &mut parts[label as usize - 1];
        part.pixels.push([x, y]);
        if ENDPOINT_TABLE[neighbour_code(skeleton, x, y)] {
            part.endpoints.push([x, y]);
        }
    });
    parts
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition spelled out: flood-fill the background among the
    /// eight neighbours with 4-connectivity and count the groups.
    fn groups_by_flood_fill(code: usize) -> u32 {
        // 3x3 grid, centre foreground; `true` = background.
        let mut background = [[false; 3]; 3];
        for (b, (dx, dy)) in NEIGHBOUR_OFFSETS.iter().enumerate() {
            background[(dy + 1) as usize][(dx + 1) as usize] = (code >> b) & 1 == 0;
        }
        let mut seen = [[false; 3]; 3];
        let mut groups = 0;
        for sy in 0..3 {
            for sx in 0..3 {
                if !background[sy][sx] || seen[sy][sx] {
                    continue;
                }
                groups += 1;
                let mut stack = vec![(sx, sy)];
                seen[sy][sx] = true;
                while let Some((x, y)) = stack.pop() {
                    let steps = [(1i32, 0i32), (-1, 0), (0, 1), (0, -1)];
                    for (dx, dy) in steps {
                        let (nx, ny) = (x as i32 + dx, y as i32 + dy);
                        if (0..3).contains(&nx) && (0..3).contains(&ny) {
                            let (nx, ny) = (nx as usize, ny as usize);
                            if background[ny][nx] && !seen[ny][nx] {
                                seen[ny][nx] = true;
                                stack.push((nx, ny));
                            }
                        }
                    }
                }
            }
        }
        groups
    }

    #[test]
    fn table_is_one_background_group_by_flood_fill() {
        for (code, &is_end) in ENDPOINT_TABLE.iter().enumerate() {
            assert_eq!(is_end, groups_by_flood_fill(code) == 1, "code {code:08b}");
        }
        // MATLAB's table marks 57 of the 256 foreground neighbourhoods.
        assert_eq!(ENDPOINT_TABLE.iter().filter(|&&e| e).count(), 57);
    }

    #[test]
    fn small_shapes() {
        assert_eq!(endpoints(&Mask::from_ascii(&["#"])), vec![[0, 0]]);
        assert_eq!(endpoints(&Mask::from_ascii(&["##"])), vec![[0, 0], [1, 0]]);
        assert_eq!(
            endpoints(&Mask::from_ascii(&["#.", ".#"])),
            vec![[0, 0], [1, 1]]
        );
        assert_eq!(
            endpoints(&Mask::from_ascii(&["##", "##"])),
            vec![[0, 0], [1, 0], [0, 1], [1, 1]]
        );
        // A 3x3 square (never a thinning result): every border pixel has
        // its background in one piece, the centre has none.
        assert_eq!(
            endpoints(&Mask::from_ascii(&["###", "###", "###"])),
            vec![
                [0, 0],
                [1, 0],
                [2, 0],
                [0, 1],
                [2, 1],
                [0, 2],
                [1, 2],
                [2, 2]
            ]
        );
        assert!(endpoints(&Mask::new(0, 0)).is_empty());
        assert!(endpoints(&Mask::new(4, 3)).is_empty());
    }

    #[test]
    fn lines_loops_and_branches() {
        let line = Mask::from_ascii(&[".....", ".###.", "....."]);
        assert_eq!(endpoints(&line), vec![[1, 1], [3, 1]]);
        let staircase = Mask::from_ascii(&["##..", ".##.", "..##"]);
        assert_eq!(endpoints(&staircase), vec![[0, 0], [3, 2]]);
        let ring = Mask::from_ascii(&[".#.", "#.#", ".#."]);
        assert!(endpoints(&ring).is_empty());
        let tee = Mask::from_ascii(&["#####", "..#..", "..#.."]);
        assert_eq!(endpoints(&tee), vec![[0, 0], [4, 0], [2, 2]]);
        // A diagonal step at the tip: the inner pixel of the step has its
        // background in two pieces, so only the outer one is an endpoint.
        let thick_tip = Mask::from_ascii(&["....#", "####."]);
        assert_eq!(endpoints(&thick_tip), vec![[4, 0], [0, 1]]);
    }

    #[test]
    fn image_border_counts_as_background() {
        let edge_line = Mask::from_ascii(&["###"]);
        assert_eq!(endpoints(&edge_line), vec![[0, 0], [2, 0]]);
        assert!(is_endpoint(&edge_line, 2, 0) && !is_endpoint(&edge_line, 1, 0));
    }

    #[test]
    fn grouping_follows_labels() {
        let skeleton = Mask::from_ascii(&["#...#", "#...#", "#...."]);
        #[rustfmt::skip]
        let labels = [
            2, 0, 0, 0, 1,
            2, 0, 0, 0, 1,
            2, 0, 0, 0, 0,
        ];
        let parts = skeletons_by_label(&skeleton, &labels, 3);
        assert_eq!(parts[0].pixels, vec![[4, 0], [4, 1]]);
        assert_eq!(parts[0].endpoints, vec![[4, 0], [4, 1]]);
        assert_eq!(parts[1].pixels, vec![[0, 0], [0, 1], [0, 2]]);
        assert_eq!(parts[1].endpoints, vec![[0, 0], [0, 2]]);
        assert_eq!(parts[2], ComponentSkeleton::default());
    }

    #[test]
    fn unlabelled_skeleton_pixels_are_ignored() {
        let skeleton = Mask::from_ascii(&["##"]);
        let parts = skeletons_by_label(&skeleton, &[0, 1], 1);
        assert_eq!(parts[0].pixels, vec![[1, 0]]);
        // Still judged on the whole skeleton: (1, 0) has a neighbour.
        assert_eq!(parts[0].endpoints, vec![[1, 0]]);
    }
}
