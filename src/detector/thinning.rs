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
    let mut image = BitImage::from_mask(mask);
    let first = SubIteration::new(&FIRST_SUBITERATION, &SECOND_SUBITERATION);
    let second = SubIteration::new(&SECOND_SUBITERATION, &FIRST_SUBITERATION);

    let mut work = WorkList::default();
    for byte in image.stride..image.foreground.len() - image.stride {
        // Both tables need a background 4-neighbour (Guo-Hall G1), so only
        // boundary pixels can start in the work list; they are found 8 at
        // a time.
        let mut bits = image.boundary_bits(byte);
        while bits != 0 {
            let i = byte * 8 + bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let window = image.window(i);
            if first.action[window] != DROP || second.action[window] != DROP {
                image.set_queued(i);
                work.push(i);
            }
        }
    }

    let mut next = WorkList::default();
    let mut deleted = WorkList::default();
    while work.len > 0 {
        let mut changed = false;
        for sub_iteration in [&first, &second] {
            sub_iteration.run(&mut image, &work, &mut next, &mut deleted);
            changed |= deleted.len > 0;
            std::mem::swap(&mut work, &mut next);
        }
        if !changed {
            break;
        }
    }
    image.into_mask()
}

const DROP: u8 = 0;
const DELETE: u8 = 1;
const KEEP: u8 = 2;

/// One sub-iteration's decision for every 3x3 window, indexed by
/// [`BitImage::window`]: delete the pixel, keep it in the work list because
/// the other sub-iteration may delete it, or drop it from the list.
struct SubIteration {
    action: [u8; 512],
}

impl SubIteration {
    fn new(this: &[bool; 256], other: &[bool; 256]) -> Self {
        let mut action = [DROP; 512];
        for (window, slot) in action.iter_mut().enumerate() {
            if window & CENTRE_BIT == 0 {
                continue;
            }
            let code = neighbour_code_of_window(window);
            *slot = if this[code] {
                DELETE
            } else if other[code] {
                KEEP
            } else {
                DROP
            };
        }
        SubIteration { action }
    }

    /// Decides on the image as it is when the sub-iteration starts, then
    /// deletes all at once and queues the neighbours whose neighbourhood
    /// changed. The list updates are unconditional stores with a
    /// conditional length, since the outcomes follow no pattern a branch
    /// predictor could learn.
    fn run(
        &self,
        image: &mut BitImage,
        work: &WorkList,
        next: &mut WorkList,
        deleted: &mut WorkList,
    ) {
        // Each pixel is kept or deleted at most once, and a deletion queues
        // at most its 8 neighbours.
        next.reset(work.len * 8 + 1);
        deleted.reset(work.len + 1);
        for &i in work.items() {
            let action = self.action[image.window(i)];
            deleted.push_if(i, action == DELETE);
            next.push_if(i, action == KEEP);
            image.clear_queued_if(i, action == DROP);
        }
        for &i in deleted.items() {
            image.delete(i);
        }
        for &i in deleted.items() {
            image.queue_neighbours(i, next);
        }
    }
}

/// Bit of the centre pixel in a [`BitImage::window`] index.
const CENTRE_BIT: usize = 1 << 4;

/// The [`NEIGHBOUR_OFFSETS`] code of a window index whose bits are, row by
/// row, NW N NE / W C E / SW S SE (bit 0 to bit 8).
fn neighbour_code_of_window(window: usize) -> usize {
    let b = |k: usize| (window >> k) & 1;
    b(5) | b(2) << 1 | b(1) << 2 | b(0) << 3 | b(3) << 4 | b(6) << 5 | b(7) << 6 | b(8) << 7
}

/// Bit indices of pixels, with a length kept apart from the buffer so that
/// pushes can be unconditional stores.
#[derive(Default)]
struct WorkList {
    items: Vec<usize>,
    len: usize,
}

impl WorkList {
    fn push(&mut self, i: usize) {
        self.items.truncate(self.len);
        self.items.push(i);
        self.len += 1;
    }

    /// Makes room for `capacity` conditional pushes and empties the list.
    fn reset(&mut self, capacity: usize) {
        if self.items.len() < capacity {
            self.items.resize(capacity, 0);
        }
        self.len = 0;
    }

    #[inline(always)]
    fn push_if(&mut self, i: usize, condition: bool) {
        self.items[self.len] = i;
        self.len += usize::from(condition);
    }

    fn items(&self) -> &[usize] {
        &self.items[..self.len]
    }
}

/// The mask packed 8 pixels a byte (bit k of a byte is the k-th pixel from
/// the left), with a background frame so every pixel has eight neighbours
/// in memory: MATLAB's zero padding. The frame is one byte wide on the left
/// so rows pack byte-aligned, at least one bit on the right, one row above
/// and below. A second bit plane marks the pixels in the work list. At an
/// eighth of a byte image, both planes of a camera frame stay in cache.
struct BitImage {
    foreground: Vec<u8>,
    queued: Vec<u8>,
    /// Bytes per padded row.
    stride: usize,
    width: usize,
    height: usize,
}

impl BitImage {
    fn from_mask(mask: &Mask) -> Self {
        let (width, height) = (mask.width, mask.height);
        // Left frame byte, the pixels, and two bytes so that the 16-bit
        // window reads of the last pixel stay in the row.
        let stride = 1 + width.div_ceil(8) + 2;
        let mut foreground = vec![0u8; stride * (height + 2)];
        for (y, row) in mask.data.chunks_exact(width).enumerate() {
            let packed = &mut foreground[(y + 1) * stride + 1..(y + 2) * stride];
            let mut chunks = row.chunks_exact(8);
            for (dst, chunk) in packed.iter_mut().zip(&mut chunks) {
                let bytes = u64::from_le_bytes(std::array::from_fn(|k| u8::from(chunk[k])));
                // Gathers bit 0 of byte k into bit 56 + k; the partial
                // products all land on distinct bits, so nothing carries.
                *dst = (bytes.wrapping_mul(0x0102_0408_1020_4080) >> 56) as u8;
            }
            let tail = chunks.remainder();
            if !tail.is_empty() {
                let byte = tail
                    .iter()
                    .enumerate()
                    .fold(0u8, |acc, (k, &set)| acc | (u8::from(set) << k));
                packed[row.len() / 8] = byte;
            }
        }
        BitImage {
            queued: vec![0u8; foreground.len()],
            foreground,
            stride,
            width,
            height,
        }
    }

    /// The 3x3 window around bit `i` as a 9-bit index (NW N NE / W C E /
    /// SW S SE from bit 0): three 16-bit reads, one per row.
    #[inline(always)]
    fn window(&self, i: usize) -> usize {
        let left = i - 1;
        let (byte, shift) = (left / 8, left % 8);
        let p = &self.foreground;
        let row = |k: usize| (usize::from(u16::from_le_bytes([p[k], p[k + 1]])) >> shift) & 7;
        row(byte - self.stride) | row(byte) << 3 | row(byte + self.stride) << 6
    }

    /// The pixels of byte `byte` (not in the top or bottom frame row) with
    /// a background 4-neighbour.
    fn boundary_bits(&self, byte: usize) -> u8 {
        let p = &self.foreground;
        let centre = p[byte];
        if centre == 0 {
            return 0;
        }
        let west = centre << 1 | p[byte - 1] >> 7;
        let east = centre >> 1 | p[byte + 1] << 7;
        centre & !(p[byte - self.stride] & p[byte + self.stride] & west & east)
    }

    /// Queues the foreground neighbours of bit `i` that are not queued yet,
    /// three bits per row at once.
    #[inline(always)]
    fn queue_neighbours(&mut self, i: usize, next: &mut WorkList) {
        let left = i - 1;
        let (byte, shift) = (left / 8, left % 8);
        for k in [byte - self.stride, byte, byte + self.stride] {
            let (f, q) = (&self.foreground, &mut self.queued);
            let pixels = u16::from_le_bytes([f[k], f[k + 1]]);
            let queued = u16::from_le_bytes([q[k], q[k + 1]]);
            let waiting = (pixels & !queued) >> shift & 7;
            let [low, high] = (queued | waiting << shift).to_le_bytes();
            q[k] = low;
            q[k + 1] = high;
            let first = k * 8 + shift;
            next.push_if(first, waiting & 1 != 0);
            next.push_if(first + 1, waiting & 2 != 0);
            next.push_if(first + 2, waiting & 4 != 0);
        }
    }

    #[inline(always)]
    fn set_queued(&mut self, i: usize) {
        self.queued[i / 8] |= 1 << (i % 8);
    }

    #[inline(always)]
    fn clear_queued_if(&mut self, i: usize, condition: bool) {
        self.queued[i / 8] &= !(u8::from(condition) << (i % 8));
    }

    #[inline(always)]
    fn delete(&mut self, i: usize) {
        self.foreground[i / 8] &= !(1 << (i % 8));
        self.queued[i / 8] &= !(1 << (i % 8));
    }

    /// Unpacks into a mask; only the set bits are visited, skeletons are sparse.
    fn into_mask(self) -> Mask {
        let mut mask = Mask::new(self.width, self.height);
        for y in 0..self.height {
            let row = &self.foreground[(y + 1) * self.stride + 1..(y + 2) * self.stride];
            for (k, &byte) in row.iter().enumerate() {
                let mut bits = byte;
                while bits != 0 {
                    let x = k * 8 + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    mask.data[y * self.width + x] = true;
                }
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
