//! The 8-bit constant-time median of [`super::median_filter`] on x86-64 (paper section 3.5):
//! the same coarse and fine sliding histograms, arranged so that most pixels need no search.
//!
//! Three changes against the generic filter, all exact:
//!
//! - Column histograms are cumulative. Coarse lane `c` of a column holds its samples below
//!   coarse bin `c`; fine lane `f` of segment `c` holds its samples in coarse bin `c` with fine
//!   bin at most `f`. Sums of cumulative columns are cumulative kernels, so the kernel's running
//!   sums never have to be computed: the bin holding a rank is the number of lanes not above
//!   it. A cumulative count is still at most `window`, so bytes hold it.
//! - The kernel keeps the fine segment of the last median's coarse bin, slid along with the
//!   coarse level at every pixel, and the number of samples below that segment. A median that
//!   stays in the segment (all but about 0.3 % of pixels with a 51-wide window on the wet
//!   synthetic frames) is found by one comparison, without the coarse search. Otherwise the
//!   coarse search picks the segment, and the one left behind is cached with the column it is
//!   valid for, as in Perreault and Hébert's lazy fine update.
//! - The column histograms carry `window - 1` extra columns, copies of the edge columns, so the
//!   window slides without clamping.
//!
//! Histogram bytes are widened into two registers of eight 16-bit lanes by masking and
//! shifting (even bins and odd bins) rather than by unpacking shuffles: counting lanes does
//! not care about their order.

use std::arch::x86_64::{
    __m128i, _mm_add_epi16, _mm_add_epi8, _mm_and_si128, _mm_cmpeq_epi16, _mm_loadu_si128,
    _mm_movemask_epi8, _mm_set1_epi16, _mm_setzero_si128, _mm_srli_epi16, _mm_storeu_si128,
    _mm_sub_epi16, _mm_sub_epi8, _mm_subs_epu16,
};

/// Coarse bins, and fine bins per coarse bin.
const BINS: usize = 16;

/// `STEPS[k]` counts one sample in every lane from `k` on: what one sample of bin `k - 1` adds
/// to an exclusive cumulative histogram, or of bin `k` to an inclusive one.
const STEPS: [[u8; BINS]; BINS + 1] = {
    let mut steps = [[0u8; BINS]; BINS + 1];
    let mut k = 0;
    while k < BINS {
        let mut lane = k;
        while lane < BINS {
            steps[k][lane] = 1;
            lane += 1;
        }
        k += 1;
    }
    steps
};

/// Median-filters 8-bit `pixels` into `out` as [`super::median_filter`] defines it, for
/// windows from 2 to [`super::U16_COUNT_WINDOW`] (byte column counts, 16-bit kernel counts).
pub(super) fn median_filter_u8(
    pixels: &[u8],
    width: usize,
    height: usize,
    window: usize,
    out: &mut [u8],
) {
    debug_assert!((2..=super::U16_COUNT_WINDOW).contains(&window));
    if window % 2 == 1 {
        filter::<false>(pixels, width, height, window, out);
    } else {
        filter::<true>(pixels, width, height, window, out);
    }
}

/// Column histograms of one image row's window, with `before` copies of the first column in
/// front and `after` copies of the last behind: window `x` covers columns `x..x + window`.
struct Columns {
    /// `[column][c]`: samples below coarse bin `c`.
    coarse: Vec<[u8; BINS]>,
    /// `[c * len + column][f]`: samples in coarse bin `c` with fine bin at most `f`; one
    /// segment's columns side by side, so sliding it reads memory in order.
    fine: Vec<[u8; BINS]>,
    /// Columns including the copies.
    len: usize,
    before: usize,
    width: usize,
}

impl Columns {
    fn new(width: usize, window: usize) -> Self {
        let len = width + window - 1;
        Columns {
            coarse: vec![[0; BINS]; len],
            fine: vec![[0; BINS]; BINS * len],
            len,
            before: (window - 1) / 2,
            width,
        }
    }

    /// Replaces the counted samples of one image row, `leaving`, by those of another,
    /// `entering`.
    fn replace_row(&mut self, leaving: &[u8], entering: &[u8]) {
        let len = self.len;
        let coarse = &mut self.coarse[self.before..][..self.width];
        // Indexed by `c * len + x` for image column `x`.
        let fine = &mut self.fine[self.before..];
        for (x, ((coarse, &leaving), &entering)) in
            coarse.iter_mut().zip(leaving).zip(entering).enumerate()
        {
            let (lc, lf) = (usize::from(leaving >> 4), usize::from(leaving & 15));
            let (ec, ef) = (usize::from(entering >> 4), usize::from(entering & 15));
            *coarse = bytes_add(bytes_sub(*coarse, &STEPS[lc + 1]), &STEPS[ec + 1]);
            let leaving_fine = &mut fine[lc * len + x];
            *leaving_fine = bytes_sub(*leaving_fine, &STEPS[lf]);
            let entering_fine = &mut fine[ec * len + x];
            *entering_fine = bytes_add(*entering_fine, &STEPS[ef]);
        }
    }

    /// Counts a sample in image column `x`.
    fn add(&mut self, x: usize, value: u8) {
        let column = self.before + x;
        let (c, f) = (usize::from(value >> 4), usize::from(value & 15));
        self.coarse[column] = bytes_add(self.coarse[column], &STEPS[c + 1]);
        let fine = &mut self.fine[c * self.len + column];
        *fine = bytes_add(*fine, &STEPS[f]);
    }

    /// Copies the edge columns into the border columns.
    fn replicate_edges(&mut self) {
        let (before, width, len) = (self.before, self.width, self.len);
        let planes = std::iter::once(&mut self.coarse[..]).chain(self.fine.chunks_exact_mut(len));
        for plane in planes {
            let first = plane[before];
            plane[..before].fill(first);
            let last = plane[before + width - 1];
            plane[before + width..].fill(last);
        }
    }

    fn segment(&self, coarse: usize) -> &[[u8; BINS]] {
        &self.fine[coarse * self.len..][..self.len]
    }
}

fn filter<const TWO_RANKS: bool>(
    pixels: &[u8],
    width: usize,
    height: usize,
    window: usize,
    out: &mut [u8],
) {
    let before = (window - 1) / 2;
    let after = window / 2;
    let clamp_row = |y: isize| y.clamp(0, height as isize - 1) as usize;
    let row = |y: usize| &pixels[y * width..][..width];

    let mut columns = Columns::new(width, window);
    for dy in -(before as isize)..=(after as isize) {
        for (x, &value) in row(clamp_row(dy)).iter().enumerate() {
            columns.add(x, value);
        }
    }
    columns.replicate_edges();

    let samples = window * window;
    let rank_lower = if TWO_RANKS {
        samples / 2 - 1
    } else {
        samples / 2
    };
    let rank_upper = samples / 2;

    for (y, out_row) in out.chunks_exact_mut(width).enumerate() {
        if y > 0 {
            let leaving = clamp_row(y as isize - 1 - before as isize);
            let entering = clamp_row((y + after) as isize);
            if leaving != entering {
                columns.replace_row(row(leaving), row(entering));
                columns.replicate_edges();
            }
        }

        let coarse_columns = &columns.coarse[..columns.len];
        let mut coarse = Counts::sum(&coarse_columns[..window]);
        let mut cache = [Counts::zero(); BINS];
        let mut cached_at = [None; BINS];
        // The segment in use: its coarse bin, its columns, its counts, and the kernel's
        // samples below it.
        let mut current = 0;
        let mut segment_columns = columns.segment(0);
        let mut segment = Counts::sum(&segment_columns[..window]);
        let mut below = 0usize;
        for (x, out_pixel) in out_row.iter_mut().enumerate() {
            if x > 0 {
                let (leaving, entering) = (&coarse_columns[x - 1], &coarse_columns[x - 1 + window]);
                coarse = coarse.slide(leaving, entering);
                below = below + usize::from(entering[current]) - usize::from(leaving[current]);
                segment = segment.slide(&segment_columns[x - 1], &segment_columns[x - 1 + window]);
            }
            // With `below` above the rank the wrapped differences give nonsense, which the
            // check discards.
            let mut lower = segment.lanes_not_above(rank_lower.wrapping_sub(below));
            let mut upper = if TWO_RANKS {
                segment.lanes_not_above(rank_upper.wrapping_sub(below))
            } else {
                lower
            };
            // Both ranks lie in the segment unless more than the lower rank's samples lie below
            // it, or the upper rank lies beyond its last bin.
            if below > rank_lower || upper == BINS {
                // Lane `c` of the coarse level counts the samples below bin `c`: the lanes not
                // above the rank are those of bins 0 ..= the rank's bin.
                let found = coarse.lanes_not_above(rank_lower) - 1;
                if found != current {
                    cache[current] = segment;
                    cached_at[current] = Some(x);
                    let columns = columns.segment(found);
                    segment =
                        catch_up(&mut cache[found], &mut cached_at[found], columns, x, window);
                    (current, segment_columns) = (found, columns);
                    below = usize::from(coarse.lane(found));
                }
                lower = segment.lanes_not_above(rank_lower - below);
                upper = if TWO_RANKS {
                    segment.lanes_not_above(rank_upper - below)
                } else {
                    lower
                };
            }
            let lower = current * BINS + lower;
            let upper = if upper < BINS {
                current * BINS + upper
            } else {
                // Only for even windows: the two middle samples lie in different segments.
                let found = coarse.lanes_not_above(rank_upper) - 1;
                let columns = columns.segment(found);
                let other = catch_up(&mut cache[found], &mut cached_at[found], columns, x, window);
                let below = usize::from(coarse.lane(found));
                found * BINS + other.lanes_not_above(rank_upper - below)
            };
            *out_pixel = (lower + upper).div_ceil(2) as u8;
        }
    }
}

/// A cached fine segment brought up to date for the window starting at column `x`, by
/// sliding it from where it was valid or, when that would touch more columns, summing the
/// window afresh.
#[inline(never)]
fn catch_up(
    cache: &mut Counts,
    cached_at: &mut Option<usize>,
    columns: &[[u8; BINS]],
    x: usize,
    window: usize,
) -> Counts {
    match *cached_at {
        Some(at) if 2 * (x - at) <= window => {
            for step in at + 1..=x {
                *cache = cache.slide(&columns[step - 1], &columns[step - 1 + window]);
            }
        }
        _ => *cache = Counts::sum(&columns[x..x + window]),
    }
    *cached_at = Some(x);
    *cache
}

#[inline(always)]
fn load(bytes: &[u8; BINS]) -> __m128i {
    // SAFETY: SSE2 is part of every x86-64 CPU; the unaligned load reads exactly the 16 bytes
    // of the array.
    unsafe { _mm_loadu_si128(bytes.as_ptr().cast()) }
}

#[inline(always)]
fn to_bytes(vector: __m128i) -> [u8; BINS] {
    let mut bytes = [0; BINS];
    // SAFETY: SSE2 is part of every x86-64 CPU; the unaligned store writes exactly the 16
    // bytes of the array.
    unsafe { _mm_storeu_si128(bytes.as_mut_ptr().cast(), vector) };
    bytes
}

/// Lane-wise `a + b` of byte counts.
#[inline(always)]
fn bytes_add(a: [u8; BINS], b: &[u8; BINS]) -> [u8; BINS] {
    // SAFETY: SSE2 is part of every x86-64 CPU.
    to_bytes(unsafe { _mm_add_epi8(load(&a), load(b)) })
}

/// Lane-wise `a - b` of byte counts.
#[inline(always)]
fn bytes_sub(a: [u8; BINS], b: &[u8; BINS]) -> [u8; BINS] {
    // SAFETY: SSE2 is part of every x86-64 CPU.
    to_bytes(unsafe { _mm_sub_epi8(load(&a), load(b)) })
}

/// Sixteen kernel counts in 16-bit lanes: the even bins in one register, the odd in the
/// other. Arithmetic wraps, which is exact because every true count fits (at most 255^2).
#[derive(Clone, Copy)]
struct Counts {
    even: __m128i,
    odd: __m128i,
}

impl Counts {
    #[inline(always)]
    fn zero() -> Self {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe {
            Counts {
                even: _mm_setzero_si128(),
                odd: _mm_setzero_si128(),
            }
        }
    }

    /// The sum of byte-count `columns`.
    #[inline(always)]
    fn sum(columns: &[[u8; BINS]]) -> Self {
        // Sliding in from nothing adds each column.
        let nothing = [0; BINS];
        columns
            .iter()
            .fold(Counts::zero(), |sum, column| sum.slide(&nothing, column))
    }

    /// `self - leaving + entering` for byte-count columns.
    #[inline(always)]
    fn slide(self, leaving: &[u8; BINS], entering: &[u8; BINS]) -> Self {
        let (leaving, entering) = (load(leaving), load(entering));
        // SAFETY: SSE2 is part of every x86-64 CPU.
        unsafe {
            let even_bytes = _mm_set1_epi16(0xFF);
            let even = |bytes| _mm_and_si128(bytes, even_bytes);
            let odd = |bytes| _mm_srli_epi16::<8>(bytes);
            Counts {
                even: _mm_add_epi16(self.even, _mm_sub_epi16(even(entering), even(leaving))),
                odd: _mm_add_epi16(self.odd, _mm_sub_epi16(odd(entering), odd(leaving))),
            }
        }
    }

    /// How many lanes hold at most `rank`: in a cumulative histogram whose lanes only grow,
    /// the bin where a sample of that rank lies.
    #[inline(always)]
    fn lanes_not_above(self, rank: usize) -> usize {
        // SAFETY: SSE2 is part of every x86-64 CPU.
        let (even, odd) = unsafe {
            let rank = _mm_set1_epi16(rank as u16 as i16);
            let zero = _mm_setzero_si128();
            // A lane is at most `rank` exactly where the saturating `lane - rank` is zero.
            let not_above = |x| _mm_movemask_epi8(_mm_cmpeq_epi16(_mm_subs_epu16(x, rank), zero));
            (not_above(self.even) as u32, not_above(self.odd) as u32)
        };
        // The lanes not above come first, two mask bits each; `+ 1` turns their run of ones
        // into the position of a single one.
        (((even + 1).trailing_zeros() + (odd + 1).trailing_zeros()) / 2) as usize
    }

    fn lane(self, bin: usize) -> u16 {
        let mut lanes = [0u16; 2 * 8];
        // SAFETY: SSE2 is part of every x86-64 CPU; each unaligned store writes 16 bytes, the
        // two together exactly the 32 bytes of `lanes`.
        unsafe {
            _mm_storeu_si128(lanes.as_mut_ptr().cast(), self.even);
            _mm_storeu_si128(lanes.as_mut_ptr().add(8).cast(), self.odd);
        }
        lanes[bin % 2 * 8 + bin / 2]
    }
}
