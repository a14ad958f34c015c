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
//! Instead of sweeping the whole image twice per iteration, the image is
//! packed 64 pixels to a word, the deletion conditions are evaluated for a
//! whole word at once (bit-parallel formulas equal to the two tables), and
//! only words holding a pixel that one of the tables could delete are
//! visited; a word re-enters that work list when a pixel in it loses a
//! neighbour. The result is identical to full sweeps because a pixel's fate
//! in a sub-iteration depends on nothing but its 8-neighbourhood at the
//! start of that sub-iteration.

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
    let mut image = WordImage::from_mask(mask);
    let stride = image.stride;
    let mut active: Vec<usize> = (0..image.words.len())
        .filter(|&i| image.words[i] != 0)
        .collect();
    let mut listed = vec![false; image.words.len()];
    for &i in &active {
        listed[i] = true;
    }

    let mut next = Vec::with_capacity(active.len());
    let mut pending: Vec<(usize, u64)> = Vec::new();
    while !active.is_empty() {
        let mut changed = false;
        for second in [false, true] {
            // Decide for whole words on the image as it was when the
            // sub-iteration started…
            next.clear();
            pending.clear();
            for &i in &active {
                let [first_deletions, second_deletions] = deletions(&image.words, i, stride);
                let (this, other) = if second {
                    (second_deletions, first_deletions)
                } else {
                    (first_deletions, second_deletions)
                };
                if this != 0 {
                    pending.push((i, this));
                }
                if this | other != 0 {
                    next.push(i);
                } else {
                    listed[i] = false;
                }
            }
            // …then delete, and list the words whose pixels saw a neighbour go.
            for &(i, gone) in &pending {
                image.words[i] &= !gone;
            }
            for &(i, gone) in &pending {
                let mut touched = [i - stride, i, i + stride, 0, 0, 0, 0, 0, 0];
                let mut count = 3;
                if gone & 1 != 0 {
                    touched[count..count + 3].copy_from_slice(&[
                        i - stride - 1,
                        i - 1,
                        i + stride - 1,
                    ]);
                    count += 3;
                }
                if gone >> 63 != 0 {
                    touched[count..count + 3].copy_from_slice(&[
                        i - stride + 1,
                        i + 1,
                        i + stride + 1,
                    ]);
                    count += 3;
                }
                for &j in &touched[..count] {
                    // Frame words are always empty, so they are never listed.
                    if image.words[j] != 0 && !listed[j] {
                        listed[j] = true;
                        next.push(j);
                    }
                }
            }
            changed |= !pending.is_empty();
            std::mem::swap(&mut active, &mut next);
        }
        if !changed {
            break;
        }
    }
    image.into_mask()
}

/// The pixels of word `i` each sub-iteration would delete: the Guo-Hall
/// conditions evaluated for 64 pixels at once. Equal, pixel by pixel, to
/// [`FIRST_SUBITERATION`] and [`SECOND_SUBITERATION`] (checked for all 256
/// neighbourhoods in the tests).
#[inline(always)]
fn deletions(words: &[u64], i: usize, stride: usize) -> [u64; 2] {
    // Pixel k's east neighbour is bit k + 1, its west neighbour bit k - 1.
    let east = |j: usize| words[j] >> 1 | words[j + 1] << 63;
    let west = |j: usize| words[j] << 1 | words[j - 1] >> 63;
    let (up, down) = (i - stride, i + stride);
    let neighbours = [
        east(i),
        east(up),
        words[up],
        west(up),
        west(i),
        west(down),
        words[down],
        east(down),
    ];
    let [first, second] = deletion_masks(neighbours);
    [words[i] & first, words[i] & second]
}

/// Guo-Hall G1 & G2 & G3 and G1 & G2 & G3' as bit-parallel formulas over
/// the neighbour planes in [`NEIGHBOUR_OFFSETS`] order (p1 .. p8 of the paper).
#[inline(always)]
fn deletion_masks(b: [u64; 8]) -> [u64; 2] {
    // G1: exactly one 4-neighbour run crossing.
    let c = [
        !b[0] & (b[1] | b[2]),
        !b[2] & (b[3] | b[4]),
        !b[4] & (b[5] | b[6]),
        !b[6] & (b[7] | b[0]),
    ];
    let any = c[0] | c[1] | c[2] | c[3];
    let g1 = any & !at_least_two(c);
    // G2: min(N1, N2) is 2 or 3.
    let n1 = [b[1] | b[0], b[3] | b[2], b[5] | b[4], b[7] | b[6]];
    let n2 = [b[1] | b[2], b[3] | b[4], b[5] | b[6], b[7] | b[0]];
    let all = |t: [u64; 4]| t[0] & t[1] & t[2] & t[3];
    let g2 = at_least_two(n1) & at_least_two(n2) & !(all(n1) & all(n2));
    let g3 = !((b[1] | b[2] | !b[7]) & b[0]);
    let g3_prime = !((b[5] | b[6] | !b[3]) & b[4]);
    [g1 & g2 & g3, g1 & g2 & g3_prime]
}

#[inline(always)]
fn at_least_two(t: [u64; 4]) -> u64 {
    (t[0] & t[1]) | ((t[0] | t[1]) & (t[2] | t[3])) | (t[2] & t[3])
}

/// The mask packed 64 pixels a word (bit k is the k-th pixel from the
/// left), with a frame of empty words left and right and an empty row above
/// and below: MATLAB's zero padding. A camera frame is a few hundred
/// kilobytes this way and stays in cache.
struct WordImage {
    words: Vec<u64>,
    /// Words per padded row.
    stride: usize,
    width: usize,
    height: usize,
}

impl WordImage {
    fn from_mask(mask: &Mask) -> Self {
        let (width, height) = (mask.width, mask.height);
        let stride = width.div_ceil(64) + 2;
        let mut words = vec![0u64; stride * (height + 2)];
        for (y, row) in mask.data.chunks_exact(width).enumerate() {
            let packed = &mut words[(y + 1) * stride + 1..(y + 2) * stride - 1];
            for (word, pixels) in packed.iter_mut().zip(row.chunks(64)) {
                let mut value = 0u64;
                for (k, byte_pixels) in pixels.chunks(8).enumerate() {
                    value |= u64::from(pack_byte(byte_pixels)) << (8 * k);
                }
                *word = value;
            }
        }
        WordImage {
            words,
            stride,
            width,
            height,
        }
    }

    /// Unpacks into a mask; only the set bits are visited, skeletons are sparse.
    fn into_mask(self) -> Mask {
        let mut mask = Mask::new(self.width, self.height);
        for y in 0..self.height {
            let row = &self.words[(y + 1) * self.stride + 1..(y + 2) * self.stride - 1];
            for (k, &word) in row.iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    let x = k * 64 + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    mask.data[y * self.width + x] = true;
                }
            }
        }
        mask
    }
}

/// Up to 8 pixels into one byte, the first in bit 0.
#[inline(always)]
fn pack_byte(pixels: &[bool]) -> u8 {
    if let Ok(chunk) = <&[bool; 8]>::try_from(pixels) {
        let bytes = u64::from_le_bytes(chunk.map(u8::from));
        // Gathers bit 0 of byte k into bit 56 + k; the partial products all
        // land on distinct bits, so nothing carries.
        (bytes.wrapping_mul(0x0102_0408_1020_4080) >> 56) as u8
    } else {
        pixels
            .iter()
            .enumerate()
            .fold(0, |acc, (k, &set)| acc | (u8::from(set) << k))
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
    fn word_formulas_equal_the_tables() {
        for code in 0..256 {
            let planes = std::array::from_fn(|k| if code >> k & 1 == 1 { u64::MAX } else { 0 });
            let [first, second] = deletion_masks(planes);
            assert_eq!(first == u64::MAX, FIRST_SUBITERATION[code], "code {code}");
            assert_eq!(second == u64::MAX, SECOND_SUBITERATION[code], "code {code}");
            assert!(first == 0 || first == u64::MAX);
            assert!(second == 0 || second == u64::MAX);
        }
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
        // Widths around the 64-pixel word size. (Waking the neighbouring
        // word after a deletion on a word's first or last bit matters only
        // in rare configurations; the fibers_thick oracle fixture has one.)
        for (k, width) in [63, 64, 65, 127, 128, 129, 150].into_iter().enumerate() {
            let mask = noise_mask(width, 21, 100 + k as u64, 70);
            assert_eq!(thin(&mask), thin_by_full_sweeps(&mask), "width {width}");
        }
    }

    #[test]
    fn thick_shapes_across_word_boundaries() {
        let (w, h) = (200usize, 90usize);
        let mut shapes = Mask::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (x as f64, y as f64);
                let disk =
                    |cx: f64, cy: f64, r: f64| (fx - cx).powi(2) + (fy - cy).powi(2) <= r * r;
                // Bands rising and falling across the word edges at x = 64 and 128.
                let rising = (fy - (80.0 - 0.45 * fx)).abs() < 9.0;
                let falling = (fy - (0.3 * fx + 10.0)).abs() < 6.0 && x > 40;
                if disk(64.0, 30.0, 17.0) || disk(127.5, 60.0, 21.0) || rising || falling {
                    shapes.set(x, y, true);
                }
            }
        }
        assert_eq!(thin(&shapes), thin_by_full_sweeps(&shapes));
    }
}
