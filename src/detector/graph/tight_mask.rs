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
//! sizeable piece at that level (a fiber fading in its middle, or two fibers of different
//! contrast), it keeps its grown mask, so that no fiber is lost or split.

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
    let data = objects
        .labels
        .iter()
        .zip(&pieces.labels)
        .map(|(&object, &piece)| match (object, kept[object as usize]) {
            (0, _) => false,
            (_, Some(only)) => piece == only,
            (_, None) => true,
        })
        .collect();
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

/// For each object label (index 0 unused), the one piece of its tight mask it keeps, or `None`
/// when it keeps its grown mask (it has no tight piece, or several sizeable ones).
fn kept_pieces(objects: &Components, pieces: &Components) -> Vec<Option<u32>> {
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
    let mut largest: Vec<Option<(usize, u32)>> = vec![None; objects.info.len() + 1];
    let mut sizeable = vec![0usize; objects.info.len() + 1];
    for (k, (info, &object)) in pieces.info.iter().zip(&object_of_piece).enumerate() {
        let object = object as usize;
        if info.pixel_count as f32 >= PIECE_SHARE * tight_pixels[object] as f32 {
            sizeable[object] += 1;
        }
        if largest[object].is_none_or(|(size, _)| info.pixel_count > size) {
            largest[object] = Some((info.pixel_count, k as u32 + 1));
        }
    }
    largest
        .iter()
        .zip(&sizeable)
        .map(|(largest, &count)| match largest {
            Some((_, piece)) if count == 1 => Some(*piece),
            _ => None,
        })
        .collect()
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
    fn a_fiber_fading_in_its_middle_keeps_its_grown_mask() {
        // Columns 12..18 are at a third of the body: the edge level would cut the fiber in two.
        let (grown, contrast) = bar(30, 3..7, |x| if (12..18).contains(&x) { 0.3 } else { 1.0 });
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
