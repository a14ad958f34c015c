//! Tight faint masks: each faint object found on the heavily smoothed image is cut back to where
//! a lightly smoothed image still shows a share of its own contrast, so that its mask has the
//! fiber's width and leaves out the fainter fibril tails; beyond the paper (issue 6,
//! "Segmentation that holds up").
//!
//! Finding a faint fiber at all takes heavy smoothing, and growing it from confident seeds into
//! pixels only a few noise deviations from the background. That mask runs out into the blur's
//! skirt: it is about twice the fiber's width, it runs past the tips, and it takes in fibril
//! tails, which the skeleton then follows. Here each object keeps the pixels whose contrast, in
//! an image smoothed only enough to tame the noise, reaches [`EDGE_SHARE`] of the object's body
//! contrast (its [`BODY_PERCENTILE`] pixel). A fibril tail, under a pixel or two wide, shows
//! well under that share once blurred, and falls away; the fiber's edge sits near its half
//! maximum, where a sharp mask would put it. Where the object falls apart into more than one
//! sizeable piece at that level (a glint on a wet fiber, a fiber fading in its middle), the
//! pieces are joined across the gap by the grown pixels near two of them, so the flanks and
//! tips away from the gap stay tight. Where that cannot join them, or the grown mask reaches
//! far from every piece (a second fiber of lower contrast), the object keeps its grown mask, so
//! that no fiber is lost or split.

use crate::detector::components::Components;
use crate::detector::Mask;

/// The share of an object's body contrast at which its tight mask ends. Above one half, so
/// that a fibril tail the blur has spread and dimmed falls out; not much above it, so that the
/// edge of the fiber itself stays near its half maximum.
pub const EDGE_SHARE: f32 = 0.6;
/// Percentile of an object's pixel contrasts taken as its body contrast. The grown mask is about
/// twice as wide as the fiber, so its median lies on the fiber's flank; the upper quartile lies
/// on its core.
pub const BODY_PERCENTILE: f32 = 0.75;
/// Contrast, in noise deviations of the lightly smoothed image, that a pixel of a tight mask
/// always has: noise alone reaches it about once in a thousand pixels.
pub const MIN_SIGMAS: f32 = 3.0;
/// The share of an object's tight pixels a second piece must hold to count as a part of the
/// fiber, not a speck of noise or a stub of fibril left over at the edge level.
pub const PIECE_SHARE: f32 = 0.1;

/// `grown` cut back, object by object, to the pixels whose `contrast` (towards the fibers,
/// unit intensity, one value per pixel) reaches [`EDGE_SHARE`] of the object's body contrast
/// and [`MIN_SIGMAS`] times `sigma`; see the module documentation.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::tight_mask::tighten;
/// // A bar whose blurred flanks (0.2) made the grown mask two pixels wider on each side, with
/// // a faint tail (0.3) out of its right end.
/// let grown = Mask::from_ascii(&[
///     "..............",
///     "##########....",
///     "##########....",
///     "#############.",
///     "##########....",
///     "##########....",
///     "..............",
/// ]);
/// let contrast: Vec<f32> = (0..grown.width * grown.height)
///     .map(|i| match (i % grown.width, i / grown.width) {
///         (0..=9, 2..=4) => 1.0,
///         (0..=9, 1 | 5) => 0.2,
///         (10..=12, 3) => 0.3,
///         _ => 0.0,
///     })
///     .collect();
/// let tight = tighten(&grown, &contrast, 0.01);
/// assert_eq!(
///     tight,
///     Mask::from_ascii(&[
///         "..............",
///         "..............",
///         "##########....",
///         "##########....",
///         "##########....",
///         "..............",
///         "..............",
///     ])
/// );
/// ```
pub fn tighten(grown: &Mask, contrast: &[f32], sigma: f32) -> Mask {
    let objects = Components::label(grown);
    let edge_levels = edge_levels(&objects, contrast, MIN_SIGMAS * sigma);
    let tight = Mask {
        width: grown.width,
        height: grown.height,
        data: objects
            .labels
            .iter()
            .zip(contrast)
            .map(|(&label, &c)| label != 0 && c >= edge_levels[label as usize - 1])
            .collect(),
    };
    let pieces = Components::label(&tight);
    let kept = kept_pieces(&objects, &pieces);
    let mut data: Vec<bool> = objects
        .labels
        .iter()
        .zip(&pieces.labels)
        .map(|(&object, &piece)| match (object, &kept[object as usize]) {
            (0, _) => false,
            (_, Kept::One(only)) => piece == *only,
            (_, Kept::Grown | Kept::Several(_)) => true,
        })
        .collect();
    for (k, kept) in kept.iter().enumerate().skip(1) {
        if let Kept::Several(sizeable) = kept {
            let bbox = &objects.info[k - 1].bbox;
            let Some(joined) = joined_pieces(&objects, &pieces, k as u32, sizeable) else {
                continue;
            };
            for y in 0..bbox.height {
                for x in 0..bbox.width {
                    let i = (bbox.y + y) * grown.width + bbox.x + x;
                    if objects.labels[i] == k as u32 {
                        data[i] = joined[y * bbox.width + x];
                    }
                }
            }
        }
    }
    Mask {
        width: grown.width,
        height: grown.height,
        data,
    }
}

/// Contrast at which each object's tight mask ends: [`EDGE_SHARE`] of its body contrast, and
/// never under `floor`.
fn edge_levels(objects: &Components, contrast: &[f32], floor: f32) -> Vec<f32> {
    let mut per_object: Vec<Vec<f32>> = objects
        .info
        .iter()
        .map(|info| Vec::with_capacity(info.pixel_count))
        .collect();
    for (&label, &c) in objects.labels.iter().zip(contrast) {
        if label != 0 {
            per_object[label as usize - 1].push(c);
        }
    }
    per_object
        .iter_mut()
        .map(|values| {
            if values.is_empty() {
                return f32::INFINITY;
            }
            let rank = ((values.len() - 1) as f32 * BODY_PERCENTILE) as usize;
            let body = *values.select_nth_unstable_by(rank, f32::total_cmp).1;
            (EDGE_SHARE * body).max(floor)
        })
        .collect()
}

/// What an object keeps of its tight mask.
#[derive(Clone, Debug, PartialEq)]
enum Kept {
    /// Its one sizeable piece.
    One(u32),
    /// Several sizeable pieces (these labels), to be joined across their gaps.
    Several(Vec<u32>),
    /// Its grown mask: it has no tight piece.
    Grown,
}

/// For each object label (index 0 unused), what it keeps of its tight mask.
fn kept_pieces(objects: &Components, pieces: &Components) -> Vec<Kept> {
    let mut object_of_piece = vec![0u32; pieces.info.len()];
    for (&object, &piece) in objects.labels.iter().zip(&pieces.labels) {
        if piece != 0 {
            object_of_piece[piece as usize - 1] = object;
        }
    }
    let mut tight_pixels = vec![0usize; objects.info.len() + 1];
    for (info, &object) in pieces.info.iter().zip(&object_of_piece) {
        tight_pixels[object as usize] += info.pixel_count;
    }
    let mut sizeable: Vec<Vec<u32>> = vec![Vec::new(); objects.info.len() + 1];
    for (k, (info, &object)) in pieces.info.iter().zip(&object_of_piece).enumerate() {
        let object = object as usize;
        if info.pixel_count as f32 >= PIECE_SHARE * tight_pixels[object] as f32 {
            sizeable[object].push(k as u32 + 1);
        }
    }
    sizeable
        .into_iter()
        .map(|pieces| match pieces.len() {
            0 => Kept::Grown,
            1 => Kept::One(pieces[0]),
            _ => Kept::Several(pieces),
        })
        .collect()
}

/// How far, in widths of its tight pieces, a grown pixel may lie from two of them to join them:
/// a glint or a fading stretch a few widths long between two parts of one fiber is filled
/// across, while the fiber's flanks and tips further from the gap keep the tight edge.
pub const GAP_REACH_WIDTHS: f64 = 2.0;
/// How far, in widths, a grown pixel may lie from every tight piece before the object keeps its
/// grown mask: such a pixel belongs to a part under the edge level, a second fiber fainter
/// than the first, which the tight mask would lose.
pub const UNREPRESENTED_WIDTHS: f64 = 4.0;

/// The mask, over the bounding box of object `object` (row by row, the box's width), that
/// joins its sizeable tight pieces `sizeable`: their pixels and the grown pixels within
/// [`GAP_REACH_WIDTHS`] of two of them, along paths inside the object. `None` when that leaves
/// them apart (a gap too long to fill without a fat mask), or when some grown pixel lies
/// further than [`UNREPRESENTED_WIDTHS`] from all of them; then the object keeps its grown
/// mask, so that no fiber is lost or split.
fn joined_pieces(
    objects: &Components,
    pieces: &Components,
    object: u32,
    sizeable: &[u32],
) -> Option<Vec<bool>> {
    let bbox = &objects.info.get(object as usize - 1)?.bbox;
    let (w, h) = (bbox.width, bbox.height);
    let global = |x: usize, y: usize| (bbox.y + y) * objects.width + bbox.x + x;
    let in_object: Vec<bool> = (0..w * h)
        .map(|i| objects.labels[global(i % w, i / w)] == object)
        .collect();
    let piece_at: Vec<u32> = (0..w * h)
        .map(|i| {
            let piece = pieces.labels[global(i % w, i / w)];
            if in_object[i] && sizeable.contains(&piece) {
                piece
            } else {
                0
            }
        })
        .collect();
    // Width of the pieces: twice their area over their boundary, exact for a long strip.
    let area = piece_at.iter().filter(|&&p| p != 0).count();
    let boundary = (0..w * h)
        .filter(|&i| {
            let (x, y) = (i % w, i / w);
            piece_at[i] != 0
                && (x == 0
                    || y == 0
                    || x + 1 == w
                    || y + 1 == h
                    || [i - 1, i + 1, i - w, i + w]
                        .iter()
                        .any(|&j| piece_at[j] != piece_at[i]))
        })
        .count();
    let width = 2.0 * area as f64 / boundary.max(1) as f64;
    let reach = (GAP_REACH_WIDTHS * width).ceil() as u32;
    let unrepresented = (UNREPRESENTED_WIDTHS * width).ceil() as u32;
    // Breadth-first from each piece (8-connected, inside the object): the fewest steps from
    // any piece, and how many pieces lie within `reach` steps of each pixel.
    let mut near = vec![0u8; w * h];
    let mut nearest = vec![u32::MAX; w * h];
    let mut seen = vec![false; w * h];
    for &piece in sizeable {
        seen.fill(false);
        let mut frontier: Vec<usize> = (0..w * h).filter(|&i| piece_at[i] == piece).collect();
        for &i in &frontier {
            seen[i] = true;
        }
        let mut d = 0;
        while !frontier.is_empty() && d <= unrepresented {
            for &i in &frontier {
                nearest[i] = nearest[i].min(d);
                if d <= reach {
                    near[i] = near[i].saturating_add(1);
                }
            }
            d += 1;
            let mut next = Vec::new();
            for &i in &frontier {
                let (x, y) = (i % w, i / w);
                for ny in y.saturating_sub(1)..(y + 2).min(h) {
                    for nx in x.saturating_sub(1)..(x + 2).min(w) {
                        let j = ny * w + nx;
                        if in_object[j] && !seen[j] {
                            seen[j] = true;
                            next.push(j);
                        }
                    }
                }
            }
            frontier = next;
        }
    }
    if (0..w * h).any(|i| in_object[i] && nearest[i] > unrepresented) {
        return None;
    }
    let joined = Mask {
        width: w,
        height: h,
        data: (0..w * h)
            .map(|i| piece_at[i] != 0 || (in_object[i] && near[i] >= 2))
            .collect(),
    };
    (Components::label(&joined).info.len() == 1).then_some(joined.data)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A horizontal bar of contrast `core` over rows `rows`, on a grown mask two rows wider on
    /// each side.
    fn bar(
        width: usize,
        rows: std::ops::Range<usize>,
        core: impl Fn(usize) -> f32,
    ) -> (Mask, Vec<f32>) {
        let height = rows.end + 3;
        let mut grown = Mask::new(width, height);
        let mut contrast = vec![0.0; width * height];
        for y in rows.start - 2..rows.end + 2 {
            for x in 0..width {
                grown.set(x, y, true);
                contrast[y * width + x] = if rows.contains(&y) { core(x) } else { 0.1 };
            }
        }
        (grown, contrast)
    }

    #[test]
    fn the_mask_keeps_the_fiber_and_drops_its_blurred_flanks() {
        let (grown, contrast) = bar(30, 3..7, |_| 1.0);
        let tight = tighten(&grown, &contrast, 0.01);
        assert_eq!(tight.count(), 30 * 4);
        assert!((0..30).all(|x| (3..7).all(|y| tight.get(x, y))));
    }

    #[test]
    fn a_short_fade_in_a_fibers_middle_is_bridged_and_the_rest_stays_tight() {
        // Columns 18..22 are at a third of the body: the edge level cuts the fiber in two. The
        // gap is filled, the flanks beside it too, and the flanks far from it stay out.
        let (grown, contrast) = bar(40, 3..7, |x| if (18..22).contains(&x) { 0.3 } else { 1.0 });
        let tight = tighten(&grown, &contrast, 0.01);
        assert!((0..40).all(|x| (3..7).all(|y| tight.get(x, y))));
        assert!(tight.get(20, 1) && tight.get(20, 8));
        assert!(!tight.get(2, 1) && !tight.get(37, 8));
        assert_eq!(Components::label(&tight).info.len(), 1);
    }

    #[test]
    fn a_long_fade_in_a_fibers_middle_keeps_its_grown_mask() {
        // 24 px at a third of the body, six widths: filling it would take the flanks along.
        let (grown, contrast) = bar(120, 3..7, |x| if (48..72).contains(&x) { 0.3 } else { 1.0 });
        assert_eq!(tighten(&grown, &contrast, 0.01), grown);
    }

    #[test]
    fn a_fainter_part_far_from_the_pieces_keeps_the_grown_mask() {
        // Two dark pieces with a short gap, and beyond them a long part at a third of their
        // contrast (a fainter fiber touching them): the tight mask would lose it.
        let (grown, contrast) = bar(120, 3..7, |x| match x {
            0..40 | 44..70 => 1.0,
            _ => 0.3,
        });
        assert_eq!(tighten(&grown, &contrast, 0.01), grown);
    }

    #[test]
    fn a_speck_left_over_at_the_edge_level_does_not_keep_the_grown_mask() {
        let (grown, mut contrast) = bar(30, 3..7, |_| 1.0);
        // One flank pixel as dark as the body, apart from it: a speck of noise.
        contrast[30 + 20] = 1.0;
        let tight = tighten(&grown, &contrast, 0.01);
        assert_eq!(tight.count(), 30 * 4);
    }

    #[test]
    fn the_noise_floor_holds_when_the_body_is_barely_above_it() {
        // Body 0.05 with noise 0.02: the floor (0.06) is over the body, so nothing is left, and
        // the object keeps its grown mask rather than vanishing.
        let (grown, contrast) = bar(30, 3..7, |_| 0.05);
        assert_eq!(tighten(&grown, &contrast, 0.02), grown);
    }

    #[test]
    fn separate_objects_get_their_own_levels() {
        // A dark bar and a faint one: the faint one is cut at its own level, not the dark one's.
        let (mut grown, mut contrast) = bar(30, 3..7, |_| 1.0);
        let (faint, faint_contrast) = bar(30, 3..7, |_| 0.2);
        let width = grown.width;
        let offset = grown.height;
        grown.height += faint.height;
        grown.data.extend(&faint.data);
        contrast.extend(&faint_contrast);
        let tight = tighten(&grown, &contrast, 0.01);
        assert_eq!(tight.count(), 2 * 30 * 4);
        assert!(tight.get(15, offset + 5) && !tight.get(15, offset + 1));
        assert_eq!(width, tight.width);
    }
}
