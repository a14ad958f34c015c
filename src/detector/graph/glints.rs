//! Glint joining: a specular glint on a wet fiber's axis outshines the fiber under it and cuts
//! its mask in two; where two objects end at one glint, one on either side, the glint is filled
//! in as fiber and they are one; beyond the paper (issue 6, "Segmentation that holds up"; the
//! paper's threshold leaves such a fiber in pieces, each with a false end at the glint).
//!
//! A wet fiber is a water-soaked cylinder, and its highlight is a line of light along its axis,
//! tens of pixels long, that can outshine the lamp across the fiber's whole width: longer than
//! crack bridging reaches, and often on a curve, along which the pieces' ends do not face each
//! other across the glint's chord. What the image shows instead is the two pieces ending at the
//! same patch of glare, one at each end of it, each as wide as the glint and going on in its
//! direction. A glint on the water by a fiber's side, or inside a droplet's rim, has the fiber
//! or the rim running along it; a fiber crossing a line of glare runs across it; a droplet's
//! lens light is wider than any fiber.

use super::bridge::draw_bar;
use super::faint_tip::GreyLevels;
use super::segment::MIN_NOISE_SIGMA;
use crate::detector::components::Components;
use crate::detector::pca::PrincipalAxes;
use crate::detector::{GrayImage, Mask};

/// Contrast against the fibers' side, in noise deviations, beyond which a pixel is glare (crack
/// bridging judges a gap by it too).
pub const GLARE_SIGMAS: f64 = 6.0;
/// How far from a glint an object may stop and still touch it, in steps to one of the eight
/// neighbours: the glint's blurred fringe, neither glare nor fiber, keeps the mask a few pixels
/// off the glare.
pub const REACH_PX: usize = 8;
/// Each piece must touch the glint out to this share of its half length from its centre, one
/// before and one after it.
const END_SHARE: f64 = 0.5;
/// Share of the glint's width across which a piece must touch it.
pub const MIN_COVER: f64 = 0.5;
/// Largest angle between a glint's axis and the direction of a piece ending at it, degrees: a
/// glint on a curved fiber bends with it.
pub const MAX_TURN_DEG: f64 = 35.0;
/// A piece's direction is measured within three of its widths of where it touches the glint,
/// and at least this far, px: enough of it to be longer than wide.
const MIN_DIRECTION_RADIUS_PX: f64 = 12.0;
/// Patches of glare smaller than this are noise, px.
const MIN_GLINT_PIXELS: usize = 4;
/// More patches than this (a frame of noise and spots, not of glints on fibers) are not searched.
const MAX_PATCHES: usize = 4000;

/// Joins, in `mask`, the pieces of fibers that a glint cut. A patch of glare (pixels of `grey`
/// more than [`GLARE_SIGMAS`] noise deviations beyond the background, away from the fibers'
/// side), no wider than `widest_px`, joins two objects (`labels`, 0 = background) that touch it
/// within [`REACH_PX`], one after the other along its axis, out to either end of it, each across
/// at least [`MIN_COVER`] of its width and within [`MAX_TURN_DEG`] of its direction: it is
/// filled in, and the gap to each such piece bridged by a bar as wide as the piece. Returns how
/// many glints were filled.
///
/// ```
/// use fiber_ends::detector::components::Components;
/// use fiber_ends::detector::graph::faint_tip::GreyLevels;
/// use fiber_ends::detector::graph::glints::join_across_glints;
/// use fiber_ends::detector::{GrayImage, Mask, Polarity};
/// // A dark bar 8 px wide whose middle a glint outshines, and a glint beside it.
/// let (w, h) = (160, 40);
/// let level = |x: usize, y: usize| {
///     let glint = (50..90).contains(&x) && ((17..23).contains(&y) || (31..37).contains(&y));
///     let bar = (16..24).contains(&y) && (10..150).contains(&x);
///     if glint { 250 } else if bar { 60 } else { 150 }
/// };
/// let pixels = (0..w * h).map(|i| level(i % w, i / w)).collect();
/// let image = GrayImage::from_u8(w, h, pixels).unwrap();
/// // The fringe of the glint, a pixel each side, is neither glare nor fiber.
/// let mut mask = Mask::new(w, h);
/// for (i, p) in mask.data.iter_mut().enumerate() {
///     *p = level(i % w, i / w) == 60 && !(48..92).contains(&(i % w));
/// }
/// let labels = Components::label(&mask).labels;
/// let grey = GreyLevels {
///     image: &image,
///     background: 150.0 / 255.0,
///     sigma: 2.0 / 255.0,
///     polarity: Polarity::Dark,
///     body_share: 0.5,
/// };
/// assert_eq!(join_across_glints(&mut mask, &labels, &grey, f64::INFINITY), 1);
/// assert_eq!(Components::label(&mask).info.len(), 1, "one fiber");
/// assert!(!mask.get(70, 34), "the glint beside it is not fiber");
/// ```
pub fn join_across_glints(
    mask: &mut Mask,
    labels: &[u32],
    grey: &GreyLevels,
    widest_px: f64,
) -> usize {
    let (width, height) = (mask.width, mask.height);
    if grey.image.width() != width
        || grey.image.height() != height
        || labels.len() != width * height
    {
        return 0;
    }
    let Some(glare) = glare_outside(mask, grey) else {
        return 0;
    };
    let patches = Components::label(&glare);
    if patches.info.len() > MAX_PATCHES {
        return 0;
    }
    let mut filled = 0;
    for (k, info) in patches.info.iter().enumerate() {
        if info.pixel_count < MIN_GLINT_PIXELS {
            continue;
        }
        let label = k as u32 + 1;
        let b = info.bbox;
        let own: Vec<[usize; 2]> = (b.y..b.y + b.height)
            .flat_map(|y| (b.x..b.x + b.width).map(move |x| [x, y]))
            .filter(|&[x, y]| patches.labels[y * width + x] == label)
            .collect();
        let Some(shape) = Ellipse::of(&own) else {
            continue;
        };
        if 2.0 * shape.half_width > widest_px {
            continue;
        }
        let mut contacts: Vec<Contact> = Vec::new();
        let (x0, y0) = (b.x.saturating_sub(REACH_PX), b.y.saturating_sub(REACH_PX));
        let (x1, y1) = (
            (b.x + b.width + REACH_PX).min(width),
            (b.y + b.height + REACH_PX).min(height),
        );
        let near = Reach::around(&own, [x0, y0], [x1, y1], REACH_PX);
        for y in y0..y1 {
            for x in x0..x1 {
                let object = labels[y * width + x];
                if object == 0 || !mask.data[y * width + x] {
                    continue;
                }
                let Some(to) = near.nearest(x, y) else {
                    continue;
                };
                let distance = (x as f64 - to[0] as f64).hypot(y as f64 - to[1] as f64);
                let (along, across) = shape.coordinates([x as f64, y as f64]);
                let i = match contacts.iter().position(|c| c.object == object) {
                    Some(i) => i,
                    None => {
                        contacts.push(Contact::new(object));
                        contacts.len() - 1
                    }
                };
                contacts[i].add(along, across, distance, [x, y], to);
            }
        }
        // The object's own direction beyond the glint, from its pixels near where it touches.
        let follows_axis = |c: &Contact| {
            let radius = (3.0 * c.width().max(2.0 * shape.half_width)).max(MIN_DIRECTION_RADIUS_PX);
            let r = radius.ceil() as usize;
            let [cx, cy] = c.nearest.0;
            let mut near: Vec<[usize; 2]> = Vec::new();
            for y in cy.saturating_sub(r)..(cy + r + 1).min(height) {
                for x in cx.saturating_sub(r)..(cx + r + 1).min(width) {
                    let inside = (x as f64 - cx as f64).hypot(y as f64 - cy as f64) <= radius;
                    if inside && labels[y * width + x] == c.object && mask.data[y * width + x] {
                        near.push([x, y]);
                    }
                }
            }
            let Some(piece) = PrincipalAxes::of_pixels(&near) else {
                return false;
            };
            let [a, g] = [piece.axes[0], shape.axis()];
            (a[0] * g[0] + a[1] * g[1]).abs() >= MAX_TURN_DEG.to_radians().cos()
        };
        // Two objects that touch the glint one after the other along its axis, together
        // from one end of it to the other, each across much of its width and on in its
        // direction, are the two pieces of the fiber under it.
        let end = END_SHARE * shape.half_length;
        let pieces: Vec<&Contact> = contacts
            .iter()
            .filter(|c| {
                // On the glint's axis, not beside it, and across much of its width.
                let straddles = c.across.0 < 0.0 && c.across.1 > 0.0;
                let covers = c.width() >= MIN_COVER * 2.0 * shape.half_width;
                straddles && covers && (c.along.0 <= -end || c.along.1 >= end) && follows_axis(c)
            })
            .collect();
        let joins = pieces.iter().any(|a| {
            a.along.0 <= -end
                && pieces
                    .iter()
                    .any(|z| z.object != a.object && z.along.1 >= end && a.along.1 < z.along.0)
        });
        if !joins {
            continue;
        }
        for &[x, y] in &own {
            mask.set(x, y, true);
        }
        for c in pieces {
            let (from, to) = c.nearest;
            draw_bar(
                mask,
                [from[0] as f64, from[1] as f64],
                [to[0] as f64, to[1] as f64],
                0.5 * c.width(),
            );
        }
        filled += 1;
    }
    filled
}

/// The pixels of `grey`'s image outside `mask` that are glare, or `None` when none is.
fn glare_outside(mask: &Mask, grey: &GreyLevels) -> Option<Mask> {
    // A noise-free image measures no deviation; its background is still not glare.
    let limit = GLARE_SIGMAS * grey.sigma.max(f64::from(MIN_NOISE_SIGMA));
    let is_glare = |unit: f64| -grey.polarity.towards_fibers(unit, grey.background) >= limit;
    let mut glare = Mask::new(mask.width, mask.height);
    let mut any = false;
    let outside = glare.data.iter_mut().zip(&mask.data);
    match grey.image {
        GrayImage::U8 { pixels, .. } => {
            // Glare lies on one side of the background: the samples from the first glare level
            // to the last, compared without a lookup so that the pass runs on whole vectors.
            let mut levels = (0..=255u8).filter(|&v| is_glare(f64::from(v) / 255.0));
            let first = levels.next()?;
            let last = levels.next_back().unwrap_or(first);
            for ((g, &fiber), &p) in outside.zip(pixels) {
                *g = !fiber & (p >= first) & (p <= last);
                any |= *g;
            }
        }
        GrayImage::U16 { .. } => {
            for (i, (g, &fiber)) in outside.enumerate() {
                *g = !fiber && is_glare(grey.image.unit(i));
                any |= *g;
            }
        }
    }
    any.then_some(glare)
}

/// The pixels of a window within a few steps of a patch, each with the patch's pixel it was
/// reached from: a breadth-first growth out of the patch, eight neighbours a step.
struct Reach {
    origin: [usize; 2],
    width: usize,
    /// For each pixel of the window, the patch pixel it was reached from (as `[x, y]`).
    from: Vec<Option<[usize; 2]>>,
}

impl Reach {
    /// The growth of `patch` within the window from `origin` to `end` (exclusive) by up to
    /// `steps` steps.
    fn around(patch: &[[usize; 2]], origin: [usize; 2], end: [usize; 2], steps: usize) -> Reach {
        let (width, height) = (end[0] - origin[0], end[1] - origin[1]);
        let mut from = vec![None; width * height];
        let mut frontier: Vec<[usize; 2]> = Vec::new();
        for &[x, y] in patch {
            let (Some(u), Some(v)) = (x.checked_sub(origin[0]), y.checked_sub(origin[1])) else {
                continue;
            };
            if u < width && v < height {
                from[v * width + u] = Some([x, y]);
                frontier.push([u, v]);
            }
        }
        for _ in 0..steps {
            let mut next = Vec::new();
            for [u, v] in frontier {
                let source = from[v * width + u];
                for nv in v.saturating_sub(1)..(v + 2).min(height) {
                    for nu in u.saturating_sub(1)..(u + 2).min(width) {
                        if from[nv * width + nu].is_none() {
                            from[nv * width + nu] = source;
                            next.push([nu, nv]);
                        }
                    }
                }
            }
            frontier = next;
        }
        Reach {
            origin,
            width,
            from,
        }
    }

    /// The patch pixel that `(x, y)` was reached from, if it was.
    fn nearest(&self, x: usize, y: usize) -> Option<[usize; 2]> {
        let (u, v) = (
            x.checked_sub(self.origin[0])?,
            y.checked_sub(self.origin[1])?,
        );
        if u >= self.width {
            return None;
        }
        self.from.get(v * self.width + u).copied().flatten()
    }
}

/// Where one object touches a glint.
struct Contact {
    object: u32,
    /// Range of its touching pixels along the glint's axis, from the glint's centre, px.
    along: (f64, f64),
    /// Range across it, px.
    across: (f64, f64),
    /// Its touching pixel nearest to the glint, and the glint's pixel nearest to that.
    nearest: ([usize; 2], [usize; 2]),
    distance: f64,
}

impl Contact {
    fn new(object: u32) -> Contact {
        Contact {
            object,
            along: (f64::INFINITY, f64::NEG_INFINITY),
            across: (f64::INFINITY, f64::NEG_INFINITY),
            nearest: ([0, 0], [0, 0]),
            distance: f64::INFINITY,
        }
    }

    /// How far across the glint it touches it, px.
    fn width(&self) -> f64 {
        self.across.1 - self.across.0 + 1.0
    }

    fn add(&mut self, along: f64, across: f64, distance: f64, at: [usize; 2], to: [usize; 2]) {
        self.along = (self.along.0.min(along), self.along.1.max(along));
        self.across = (self.across.0.min(across), self.across.1.max(across));
        if distance < self.distance {
            self.distance = distance;
            self.nearest = (at, to);
        }
    }
}

/// A patch's principal axes, and its extent along and across the first, px.
struct Ellipse {
    axes: PrincipalAxes,
    half_length: f64,
    half_width: f64,
}

impl Ellipse {
    /// The shape of `pixels`; `None` when there are none.
    fn of(pixels: &[[usize; 2]]) -> Option<Ellipse> {
        let axes = PrincipalAxes::of_pixels(pixels)?;
        let mut shape = Ellipse {
            axes,
            half_length: 0.0,
            half_width: 0.0,
        };
        let (mut lo, mut hi, mut across) = (0.0f64, 0.0f64, 0.0f64);
        for p in pixels {
            let (along, side) = shape.coordinates([p[0] as f64, p[1] as f64]);
            lo = lo.min(along);
            hi = hi.max(along);
            across = across.max(side.abs());
        }
        shape.half_length = 0.5 * (hi - lo) + 0.5;
        shape.half_width = across + 0.5;
        Some(shape)
    }

    /// The direction of its long axis.
    fn axis(&self) -> [f64; 2] {
        self.axes.axes[0]
    }

    /// `p` along the long axis and across it, from the centroid.
    fn coordinates(&self, p: [f64; 2]) -> (f64, f64) {
        let [along, across] = self.axes.project(p);
        (along, across)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::Polarity;

    /// Joins across the glints of a 160 x 40 scene, glare (250) where `glare(x, y)`, dark (60)
    /// where `dark(x, y)` and background (150) elsewhere, whose mask is `fiber(x, y)`: how many
    /// glints were filled, and how many objects the mask holds after.
    fn joined(
        glare: impl Fn(usize, usize) -> bool,
        dark: impl Fn(usize, usize) -> bool,
        fiber: impl Fn(usize, usize) -> bool,
        widest_px: f64,
    ) -> (usize, usize) {
        let (w, h) = (160, 40);
        let level = |x, y| match (glare(x, y), dark(x, y)) {
            (true, _) => 250,
            (false, true) => 60,
            _ => 150,
        };
        let pixels = (0..w * h).map(|i| level(i % w, i / w)).collect();
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        let mut mask = Mask::new(w, h);
        for (i, p) in mask.data.iter_mut().enumerate() {
            *p = fiber(i % w, i / w);
        }
        let labels = Components::label(&mask).labels;
        let grey = GreyLevels {
            image: &image,
            background: 150.0 / 255.0,
            sigma: 2.0 / 255.0,
            polarity: Polarity::Dark,
            body_share: 0.5,
        };
        let filled = join_across_glints(&mut mask, &labels, &grey, widest_px);
        (filled, Components::label(&mask).info.len())
    }

    /// A bar 8 px wide along y = 20 over `xs`.
    fn on_bar(xs: std::ops::Range<usize>) -> impl Fn(usize, usize) -> bool {
        move |x, y| (16..24).contains(&y) && xs.contains(&x)
    }

    /// A glint 6 px wide on the bar's axis over x 50..90.
    fn glint_on_bar(x: usize, y: usize) -> bool {
        (50..90).contains(&x) && (17..23).contains(&y)
    }

    /// The bar's mask on either side of the glint, its fringe (2 px each side) left out.
    fn bar_pieces(x: usize, y: usize) -> bool {
        on_bar(10..48)(x, y) || on_bar(92..150)(x, y)
    }

    #[test]
    fn the_pieces_of_a_fiber_a_glint_cut_are_joined() {
        let joins = joined(glint_on_bar, on_bar(10..150), bar_pieces, f64::INFINITY);
        assert_eq!(joins, (1, 1));
    }

    #[test]
    fn a_glint_wider_than_any_fiber_is_not_filled() {
        assert_eq!(
            joined(glint_on_bar, on_bar(10..150), bar_pieces, 5.0),
            (0, 2)
        );
    }

    #[test]
    fn a_glint_along_a_line_joins_nothing() {
        // A rim line 3 px wide runs along the glint's side, past both of its ends.
        let rim = |_, y: usize| (12..15).contains(&y);
        assert_eq!(joined(glint_on_bar, rim, rim, f64::INFINITY), (0, 1));
    }

    #[test]
    fn a_fiber_beside_a_glint_is_not_joined_to_a_blob_at_its_end() {
        // A glint 2 px off a bar's side, the bar ending a little short of the glint's right
        // end, and a blob of trash just beyond that end.
        let glint = |x: usize, y: usize| (50..90).contains(&x) && (26..30).contains(&y);
        let objects = |x: usize, y: usize| {
            on_bar(10..88)(x, y) || (92..100).contains(&x) && (24..32).contains(&y)
        };
        assert_eq!(joined(glint, objects, objects, f64::INFINITY), (0, 2));
    }

    #[test]
    fn a_fiber_across_a_glints_end_is_not_joined_to_one_beyond_it() {
        // A line of glare from x = 50 to 130 that a fiber crosses at its left end, running
        // top to bottom, and a bar going on from its right end.
        let glint = |x: usize, y: usize| (50..130).contains(&x) && (18..22).contains(&y);
        let objects = |x: usize, y| (40..48).contains(&x) || on_bar(136..160)(x, y);
        assert_eq!(joined(glint, objects, objects, f64::INFINITY), (0, 2));
    }

    #[test]
    fn a_noise_free_background_is_not_glare() {
        let image = GrayImage::from_u8(4, 1, vec![150, 150, 151, 153]).unwrap();
        let grey = GreyLevels {
            image: &image,
            background: 150.0 / 255.0,
            sigma: 0.0,
            polarity: Polarity::Dark,
            body_share: 0.5,
        };
        let glare = glare_outside(&Mask::new(4, 1), &grey).expect("the lightest pixel is glare");
        assert_eq!(glare.data, [false, false, false, true]);
    }

    #[test]
    fn an_image_without_glare_is_left_alone() {
        let no_glare = |_, _| false;
        assert_eq!(
            joined(no_glare, on_bar(10..150), bar_pieces, f64::INFINITY),
            (0, 2)
        );
    }
}
