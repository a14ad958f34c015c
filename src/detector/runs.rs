//! Run-length connectivity shared by hole filling and component labelling
//! (paper section 3.1): maximal horizontal runs of equal pixels, joined
//! across rows with a union-find. Working on runs instead of pixels keeps
//! both stages at a few milliseconds on a camera frame.

use super::Mask;

/// A maximal horizontal run of equal pixels: row `y`, columns `start..end`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Run {
    pub y: usize,
    pub start: usize,
    pub end: usize,
}

/// Which neighbours connect two pixels of adjacent rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Connectivity {
    /// Only the pixel straight above or below.
    Four,
    /// Diagonal neighbours too.
    Eight,
}

/// The runs of `value` in `mask`, in raster order, each tagged with the
/// smallest run index of its connected set (so a set's tag is its first run
/// in raster order, which contains the set's first pixel).
pub(crate) fn connected_runs(
    mask: &Mask,
    value: bool,
    connectivity: Connectivity,
) -> (Vec<Run>, Vec<usize>) {
    let mut runs = Vec::new();
    // Index of each row's first run; row_first[height] = runs.len().
    let mut row_first = Vec::with_capacity(mask.height + 1);
    for y in 0..mask.height {
        row_first.push(runs.len());
        let row = &mask.data[y * mask.width..(y + 1) * mask.width];
        runs.extend(runs_in_row(row, value).map(|(start, end)| Run { y, start, end }));
    }
    row_first.push(runs.len());

    let mut parent: Vec<usize> = (0..runs.len()).collect();
    // Runs `a` above and `b` below touch when their column ranges overlap,
    // widened by one column for diagonal contact.
    let reach = usize::from(connectivity == Connectivity::Eight);
    for y in 1..mask.height {
        let (mut i, above_end) = (row_first[y - 1], row_first[y]);
        let (mut j, below_end) = (row_first[y], row_first[y + 1]);
        while i < above_end && j < below_end {
            let (a, b) = (runs[i], runs[j]);
            if a.start < b.end + reach && b.start < a.end + reach {
                union(&mut parent, i, j);
            }
            // The run ending first cannot touch anything further right.
            if a.end < b.end {
                i += 1;
            } else {
                j += 1;
            }
        }
    }
    let roots = (0..runs.len()).map(|i| find(&mut parent, i)).collect();
    (runs, roots)
}

/// Sets to `value`, in `mask`, the pixels of every run whose set `pick` selects (by the root
/// run [`connected_runs`] tags it with). Returns how many pixels that was.
pub(crate) fn set_runs(
    mask: &mut Mask,
    runs: &[Run],
    roots: &[usize],
    pick: &[bool],
    value: bool,
) -> usize {
    let mut count = 0;
    for (run, &root) in runs.iter().zip(roots) {
        if pick[root] {
            let row = run.y * mask.width;
            mask.data[row + run.start..row + run.end].fill(value);
            count += run.end - run.start;
        }
    }
    count
}

/// The maximal runs of `value` in `row`, left to right, as `(start, end)` column ranges.
pub(crate) fn runs_in_row(row: &[bool], value: bool) -> impl Iterator<Item = (usize, usize)> + '_ {
    let mut from = 0;
    std::iter::from_fn(move || {
        let start = first_equal(row, from, value)?;
        let end = first_equal(row, start, !value).unwrap_or(row.len());
        from = end;
        Some((start, end))
    })
}

/// The first index `>= from` where `row` holds `value`. Runs are long, so eight pixels are
/// tested at once as one word (a `bool` is the byte 0 or 1).
#[inline]
pub(crate) fn first_equal(row: &[bool], from: usize, value: bool) -> Option<usize> {
    const LOW_BITS: u64 = 0x0101_0101_0101_0101;
    let rest = row.get(from..)?;
    let mut words = rest.chunks_exact(8);
    for (i, chunk) in words.by_ref().enumerate() {
        let bytes: [bool; 8] = std::array::from_fn(|k| chunk[k]);
        let word = u64::from_le_bytes(bytes.map(u8::from));
        // The low bit of each byte is set where the pixel holds `value`.
        let matches = if value { word } else { !word } & LOW_BITS;
        if matches != 0 {
            return Some(from + 8 * i + matches.trailing_zeros() as usize / 8);
        }
    }
    let tail = words.remainder();
    let tail_start = from + (rest.len() - tail.len());
    tail.iter()
        .position(|&v| v == value)
        .map(|k| tail_start + k)
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Joins two sets under the smaller root, so every root is its set's first run.
fn union(parent: &mut [usize], a: usize, b: usize) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra < rb {
        parent[rb] = ra;
    } else if rb < ra {
        parent[ra] = rb;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn word_search_finds_what_a_pixel_walk_finds() {
        let mut state = 0x5DEE_CE66_D1CE_4E5Bu64;
        for _ in 0..500 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let len = (state % 40) as usize;
            let row: Vec<bool> = (0..len).map(|k| (state >> (k % 64)) & 3 == 0).collect();
            for from in 0..=len {
                for value in [false, true] {
                    let walk = row[from..]
                        .iter()
                        .position(|&v| v == value)
                        .map(|k| from + k);
                    assert_eq!(
                        first_equal(&row, from, value),
                        walk,
                        "{row:?} {from} {value}"
                    );
                }
            }
        }
    }

    #[test]
    fn diagonal_contact_joins_only_with_eight_connectivity() {
        let mask = Mask::from_ascii(&["#..", ".#.", "...", "..#"]);
        let (runs, roots) = connected_runs(&mask, true, Connectivity::Eight);
        assert_eq!(runs.len(), 3);
        assert_eq!(roots, vec![0, 0, 2]);
        let (_, roots) = connected_runs(&mask, true, Connectivity::Four);
        assert_eq!(roots, vec![0, 1, 2]);
    }

    #[test]
    fn a_u_shape_merges_two_roots_into_the_first() {
        let mask = Mask::from_ascii(&["#.#", "#.#", "###"]);
        let (runs, roots) = connected_runs(&mask, true, Connectivity::Four);
        assert_eq!(runs.len(), 5);
        assert_eq!(
            runs[4],
            Run {
                y: 2,
                start: 0,
                end: 3
            }
        );
        assert!(roots.iter().all(|&r| r == 0));
        let (background, roots) = connected_runs(&mask, false, Connectivity::Four);
        assert_eq!((background.len(), roots), (2, vec![0, 0]));
    }
}
