//! Morphological thinning with the result of MATLAB `bwmorph(bw, 'thin', Inf)` (paper section 3.2).
//!
//! The algorithm is Guo & Hall's two-sub-iteration parallel thinning ("Parallel
//! thinning with two-subiteration algorithms", Comm. ACM 32(3), 1989), in the
//! form MATLAB implements it: each sub-iteration looks up every pixel's
//! 8-neighbourhood in a deletion table and removes all matches at once; the
//! first sub-iteration uses conditions G1, G2, G3, the second G1, G2, G3';
//! pixels outside the image are background (zero padding), so pixels on the
//! image border are thinned like any other; the two sub-iterations repeat
//! until a full iteration deletes nothing. scikit-image's
//! `skimage.morphology.thin` uses the same two tables in the same order.
//!
//! Instead of sweeping the whole image twice per iteration, only pixels whose
//! neighbourhood lets one of the two tables delete them are visited; a pixel
//! re-enters that work list when one of its neighbours is deleted. The
//! result is identical to full sweeps because a pixel's fate in a
//! sub-iteration depends on nothing but its 8-neighbourhood at the start of
//! that sub-iteration.

use super::Mask;

/// Neighbour bit layout of the 8-neighbourhood code used by both tables (the
/// one scikit-image uses): bit 0 east, then counter-clockwise, bit 1
/// north-east, bit 2 north, bit 3 north-west, bit 4 west, bit 5 south-west,
/// bit 6 south, bit 7 south-east ("north" is the row above, y - 1).
pub const NEIGHBOUR_OFFSETS: [(isize, isize); 8] = [
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

const fn bit(code: usize, i: usize) -> bool {
    (code >> (i % 8)) & 1 == 1
}

/// Guo-Hall G1: the 8-neighbourhood has exactly one 4-connected run of
/// foreground touching a background 4-neighbour (the crossing number is 1),
/// so deleting the pixel keeps the object connected.
const fn g1(code: usize) -> bool {
    let mut crossings = 0;
    let mut i = 0;
    while i < 8 {
        if !bit(code, i) && (bit(code, i + 1) || bit(code, i + 2)) {
            crossings += 1;
        }
        i += 2;
    }
    crossings == 1
}

/// Guo-Hall G2: the pixel has 2 or 3 neighbours in the sense of the paper's
/// N(p) = min(N1, N2), so neither line ends nor isolated pixels are removed.
const fn g2(code: usize) -> bool {
    let (mut n1, mut n2) = (0, 0);
    let mut k = 1;
    while k < 8 {
        if bit(code, k) || bit(code, k - 1) {
            n1 += 1;
        }
        if bit(code, k) || bit(code, k + 1) {
            n2 += 1;
        }
        k += 2;
    }
    let n = if n1 < n2 { n1 } else { n2 };
    n == 2 || n == 3
}

/// Guo-Hall G3 (first sub-iteration): `(p2 | p3 | !p8) & p1` is false,
/// i.e. the pixel is not on a north-east boundary.
const fn g3(code: usize) -> bool {
    !((bit(code, 1) || bit(code, 2) || !bit(code, 7)) && bit(code, 0))
}

/// Guo-Hall G3' (second sub-iteration), G3 rotated by 180 degrees.
const fn g3_prime(code: usize) -> bool {
    !((bit(code, 5) || bit(code, 6) || !bit(code, 3)) && bit(code, 4))
}

const fn deletion_table(second: bool) -> [bool; 256] {
    let mut table = [false; 256];
    let mut code = 0;
    while code < 256 {
        let g3_ok = if second { g3_prime(code) } else { g3(code) };
        table[code] = g1(code) && g2(code) && g3_ok;
        code += 1;
    }
    table
}

/// Deletion table of the first sub-iteration (G1 & G2 & G3), indexed by the
/// neighbourhood code of [`NEIGHBOUR_OFFSETS`].
pub const FIRST_SUBITERATION: [bool; 256] = deletion_table(false);
/// Deletion table of the second sub-iteration (G1 & G2 & G3').
pub const SECOND_SUBITERATION: [bool; 256] = deletion_table(true);

/// Thins every object of `mask` to a skeleton one pixel wide, exactly as
/// MATLAB `bwmorph(mask, 'thin', Inf)` and scikit-image
/// `morphology.thin(mask)` do. Thinning keeps 8-connectivity, so every
/// 8-connected object keeps one connected skeleton. Objects without holes
/// can shrink to a single pixel: a 2x2 square becomes its bottom-left pixel
/// (despite scikit-image's docstring saying 2x2 squares are preserved).
///
/// ```
/// use fiber_ends::detector::{thinning::thin, Mask};
/// let bar = Mask::from_ascii(&[
///     ".......",
///     ".#####.",
///     ".#####.",
///     ".#####.",
///     ".......",
/// ]);
/// let skeleton = thin(&bar);
/// assert_eq!(
///     skeleton,
///     Mask::from_ascii(&[
///         ".......",
///         ".......",
///         "..###..",
///         ".......",
///         ".......",
///     ])
/// );
/// ```
pub fn thin(mask: &Mask) -> Mask {
    let (width, height) = (mask.width, mask.height);
    if width == 0 || height == 0 {
        return mask.clone();
    }
    let mut padded = PaddedImage::from_mask(mask);
    let stride = padded.stride;
    // `queued[i]`: pixel i is in the work list; keeps the list free of duplicates.
    let mut queued = vec![false; padded.pixels.len()];
    let mut work: Vec<usize> = Vec::new();
    for y in 0..height {
        let row = (y + 1) * stride + 1;
        for i in row..row + width {
            if padded.is_set(i) {
                let code = padded.code(i);
                if FIRST_SUBITERATION[code] || SECOND_SUBITERATION[code] {
                    work.push(i);
                }
            }
        }
    }
    for &i in &work {
        queued[i] = true;
    }

    let mut next = Vec::with_capacity(work.len());
    let mut deleted = Vec::new();
    let tables = [
        (&FIRST_SUBITERATION, &SECOND_SUBITERATION),
        (&SECOND_SUBITERATION, &FIRST_SUBITERATION),
    ];
    while !work.is_empty() {
        let mut changed = false;
        for (table, other) in tables {
            // Decide on the image as it was when the sub-iteration started…
            next.clear();
            deleted.clear();
            for &i in &work {
                let code = padded.code(i);
                if table[code] {
                    deleted.push(i);
                } else if other[code] {
                    next.push(i);
                } else {
                    queued[i] = false;
                }
            }
            // …then delete all at once, and requeue the neighbours whose
            // neighbourhood just changed.
            for &i in &deleted {
                padded.pixels[i] = 0;
                queued[i] = false;
            }
            for &i in &deleted {
                for offset in padded.offsets {
                    let j = i.wrapping_add_signed(offset);
                    if padded.is_set(j) && !queued[j] {
                        queued[j] = true;
                        next.push(j);
                    }
                }
            }
            changed |= !deleted.is_empty();
            std::mem::swap(&mut work, &mut next);
        }
        if !changed {
            break;
        }
    }
    padded.into_mask(width, height)
}

/// A `u8` copy of a mask with a one-pixel background frame, so every pixel
/// of the mask has eight neighbours in memory (the zero padding of MATLAB's
/// `bwlookup`).
pub(crate) struct PaddedImage {
    pub(crate) pixels: Vec<u8>,
    pub(crate) stride: usize,
    /// Index offsets of the neighbours in [`NEIGHBOUR_OFFSETS`] order.
    pub(crate) offsets: [isize; 8],
}

impl PaddedImage {
    pub(crate) fn from_mask(mask: &Mask) -> Self {
        let stride = mask.width + 2;
        let mut pixels = vec![0u8; stride * (mask.height + 2)];
        for (y, row) in mask.data.chunks_exact(mask.width.max(1)).enumerate() {
            let start = (y + 1) * stride + 1;
            for (dst, &src) in pixels[start..start + mask.width].iter_mut().zip(row) {
                *dst = u8::from(src);
            }
        }
        let s = stride as isize;
        let offsets = NEIGHBOUR_OFFSETS.map(|(dx, dy)| dy * s + dx);
        PaddedImage {
            pixels,
            stride,
            offsets,
        }
    }

    #[inline(always)]
    pub(crate) fn is_set(&self, i: usize) -> bool {
        self.pixels[i] != 0
    }

    /// The 8-neighbourhood code of padded index `i` (bit layout of
    /// [`NEIGHBOUR_OFFSETS`]); `i` must not lie on the frame.
    #[inline(always)]
    pub(crate) fn code(&self, i: usize) -> usize {
        let p = &self.pixels;
        let s = self.stride;
        usize::from(p[i + 1])
            | usize::from(p[i + 1 - s]) << 1
            | usize::from(p[i - s]) << 2
            | usize::from(p[i - 1 - s]) << 3
            | usize::from(p[i - 1]) << 4
            | usize::from(p[i - 1 + s]) << 5
            | usize::from(p[i + s]) << 6
            | usize::from(p[i + 1 + s]) << 7
    }

    fn into_mask(self, width: usize, height: usize) -> Mask {
        let mut mask = Mask::new(width, height);
        for (y, row) in mask.data.chunks_exact_mut(width).enumerate() {
            let start = (y + 1) * self.stride + 1;
            for (dst, &src) in row.iter_mut().zip(&self.pixels[start..start + width]) {
                *dst = src != 0;
            }
        }
        mask
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Straightforward full-sweep implementation, the literal reading of
    /// MATLAB's loop, to check the work-list version against.
    fn thin_by_full_sweeps(mask: &Mask) -> Mask {
        let mut current = mask.clone();
        loop {
            let before = current.count();
            for table in [&FIRST_SUBITERATION, &SECOND_SUBITERATION] {
                let snapshot = current.clone();
                for y in 0..mask.height {
                    for x in 0..mask.width {
                        if !snapshot.get(x, y) {
                            continue;
                        }
                        let mut code = 0;
                        for (b, (dx, dy)) in NEIGHBOUR_OFFSETS.iter().enumerate() {
                            if snapshot.get_padded(x as isize + dx, y as isize + dy) {
                                code |= 1 << b;
                            }
                        }
                        if table[code] {
                            current.set(x, y, false);
                        }
                    }
                }
            }
            if current.count() == before {
                return current;
            }
        }
    }

    /// A tiny deterministic generator (xorshift) so the tests need no crate.
    fn noise_mask(width: usize, height: usize, seed: u64, density_percent: u64) -> Mask {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut mask = Mask::new(width, height);
        for v in mask.data.iter_mut() {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            *v = state % 100 < density_percent;
        }
        mask
    }

    #[test]
    fn isolated_pixels_line_ends_and_interiors_are_never_deleted() {
        for code in [0, 1, 2, 4, 8, 255] {
            assert!(!FIRST_SUBITERATION[code] && !SECOND_SUBITERATION[code]);
        }
    }

    #[test]
    fn tables_match_scikit_image() {
        // The true entries of skimage.morphology._skeletonize.G123_LUT and
        // G123P_LUT, which reproduce MATLAB's lutthin1 and lutthin2.
        const G123: [usize; 37] = [
            14, 20, 22, 28, 30, 52, 54, 56, 60, 62, 80, 84, 86, 88, 92, 94, 112, 116, 118, 120,
            124, 126, 193, 208, 209, 212, 216, 217, 220, 224, 225, 240, 241, 244, 248, 249, 252,
        ];
        const G123P: [usize; 37] = [
            5, 7, 13, 14, 15, 28, 29, 30, 31, 65, 67, 69, 71, 77, 79, 97, 99, 101, 103, 131, 133,
            135, 141, 143, 157, 159, 193, 195, 197, 199, 205, 207, 224, 225, 227, 229, 231,
        ];
        let true_entries =
            |table: &[bool; 256]| -> Vec<usize> { (0..256).filter(|&code| table[code]).collect() };
        assert_eq!(true_entries(&FIRST_SUBITERATION), G123);
        assert_eq!(true_entries(&SECOND_SUBITERATION), G123P);
    }

    #[test]
    fn empty_and_degenerate_masks() {
        assert_eq!(thin(&Mask::new(0, 0)), Mask::new(0, 0));
        assert_eq!(thin(&Mask::new(5, 0)), Mask::new(5, 0));
        assert_eq!(thin(&Mask::new(3, 3)), Mask::new(3, 3));
        let single = Mask::from_ascii(&["#"]);
        assert_eq!(thin(&single), single);
    }

    #[test]
    fn solid_squares_shrink_to_one_pixel() {
        // Verified against skimage.morphology.thin.
        let square = Mask::from_ascii(&["##", "##"]);
        assert_eq!(thin(&square), Mask::from_ascii(&["..", "#."]));
        let mut full = Mask::new(9, 9);
        full.data.fill(true);
        let mut centre = Mask::new(9, 9);
        centre.set(4, 4, true);
        assert_eq!(thin(&full), centre);
    }

    #[test]
    fn one_pixel_lines_are_left_alone() {
        let lines = Mask::from_ascii(&[
            "#.....#", ".#...#.", "..#.#..", "...#...", ".......", "######.",
        ]);
        assert_eq!(thin(&lines), lines);
    }

    #[test]
    fn border_pixels_are_thinned_too() {
        // A bar filling the image edge to edge: zero padding means the image
        // border is an object border, so the bar thins to its middle row.
        // Verified against skimage.morphology.thin.
        let mut bar = Mask::new(8, 3);
        bar.data.fill(true);
        assert_eq!(
            thin(&bar),
            Mask::from_ascii(&["........", ".######.", "........"])
        );
    }

    #[test]
    fn thinning_is_idempotent() {
        let mask = noise_mask(40, 30, 7, 60);
        let once = thin(&mask);
        assert_eq!(thin(&once), once);
    }

    #[test]
    fn work_list_equals_full_sweeps() {
        for seed in 0..40 {
            let density = 30 + (seed * 7) % 60;
            let mask = noise_mask(23 + seed as usize % 5, 17, seed, density);
            assert_eq!(thin(&mask), thin_by_full_sweeps(&mask), "seed {seed}");
        }
    }
}
