//! The whole graph method on one image: the paper's segmentation and thinning, then the
//! skeleton-graph analysis of every kept component; beyond the paper (issue 6, "Ends" and the
//! sections after it). Selected by `method: graph`.

use super::bridge::bridge_cracks;
use super::edge::{ground_beside, is_edge_ground, is_endless_edge_ground};
use super::faint_tip::{GreyLevels, BODY_SHARE, SMOOTHED_BODY_SHARE};
use super::glints::join_across_glints;
use super::holes::{fill_narrow_holes, widest_hole_px};
use super::segment::segment_graph;
use super::walls::{fill_between, twin_walls};
use super::{analyse_component, crop_where};
use crate::detector::components::Components;
use crate::detector::config::micrometres_in_pixels;
use crate::detector::thinning::thin;
use crate::detector::{Detection, DetectorConfig, Fiber, FiberFlag, GrayImage, Mask, Polarity};

/// Finds the fibers in `image` with the graph method: segmentation and thinning as the paper
/// does them, then per component the pruned skeleton graph, its longest geodesic path (or the
/// fibers of a resolved crossing), tip extension, flags, grasp points and measurements.
///
/// ```
/// use fiber_ends::detector::{DetectorConfig, GrayImage, Method};
/// use fiber_ends::detector::graph::detect::detect_graph;
/// // A dark U-shaped fiber on a bright background.
/// let (w, h) = (60, 50);
/// let mut pixels = vec![220u8; w * h];
/// for y in 5..40 {
///     for x in (10..15).chain(40..45) {
///         pixels[y * w + x] = 40;
///     }
/// }
/// for y in 35..40 {
///     for x in 10..45 {
///         pixels[y * w + x] = 40;
///     }
/// }
/// let image = GrayImage::from_u8(w, h, pixels).unwrap();
/// let config = DetectorConfig { method: Method::Graph, ..DetectorConfig::default() };
/// let d = detect_graph(&image, &config);
/// assert_eq!(d.fibers.len(), 1);
/// // The ends are the tops of the two arms (y = 5, edge at 4.5), whatever PCA would say.
/// for end in &d.fibers[0].endpoints_px {
///     assert!((end[1] - 4.5).abs() < 1.0, "{end:?}");
/// }
/// ```
pub fn detect_graph(image: &GrayImage, config: &DetectorConfig) -> Detection {
    // Each object is judged by its own length and shape below, not relative to the largest.
    let segmentation_config = DetectorConfig {
        min_major_axis_ratio: 0.0,
        ..config.clone()
    };
    let config = &segmentation_config;
    let (segmentation, levels) = if config.graph.hysteresis_weak_fraction > 0.0 {
        let weak = config.graph.hysteresis_weak_fraction;
        (
            super::hysteresis::segment_hysteresis(image, config, weak),
            None,
        )
    } else {
        let graph = segment_graph(image, config);
        let levels = Levels {
            body_share: if graph.smoothed_image.is_some() {
                SMOOTHED_BODY_SHARE
            } else {
                BODY_SHARE
            },
            background: f64::from(graph.background),
            sigma: f64::from(graph.noise_sigma),
            smoothed: graph.smoothed_image,
            glare_free: graph.glare_free_image,
            corrected: graph.corrected_image,
        };
        (graph.segmentation, Some(levels))
    };
    let mut segmentation = segmentation;
    let polarity = segmentation.polarity;
    let grey_in = |pick: fn(&Levels) -> Option<&GrayImage>| {
        levels.as_ref().map(|levels| GreyLevels {
            image: pick(levels).unwrap_or(image),
            background: levels.background,
            sigma: levels.sigma,
            polarity,
            body_share: levels.body_share,
        })
    };
    // Tips are followed in the image the fibers were found in, smoothed when they were faint.
    // Gaps are judged with the glare left in: a glint that hides a fiber is what tells its gap
    // from plain background.
    let grey = grey_in(|l| {
        l.smoothed
            .as_ref()
            .or(l.glare_free.as_ref())
            .or(l.corrected.as_ref())
    });
    // The ground beside a strand is judged with the glare left in too: the glare removal takes
    // a droplet's lens light off with the glints'.
    let gap_grey = grey_in(|l| l.smoothed.as_ref().or(l.corrected.as_ref()));
    let mut skeleton = thin(&segmentation.mask);
    if config.graph.bridge_cracks {
        let mut mask = segmentation.mask.clone();
        let labels = &segmentation.components.labels;
        let widest = widest_hole_px(config.meters_per_pixel);
        // Pieces whose ends face each other across a crack, and pieces that end at either end
        // of one glint.
        let bridged = bridge_cracks(&mut mask, &skeleton, labels, gap_grey.as_ref());
        let glints = gap_grey.as_ref().map_or(0, |grey| {
            join_across_glints(&mut mask, labels, grey, widest)
        });
        if bridged + glints > 0 {
            // A bridged crack can close a hole; the background it closes in stays open as it
            // did before bridging.
            fill_narrow_holes(&mut mask, widest);
            let components = Components::label(&mask).into_filtered(config.min_object_pixels, 0.0);
            let joined = components.mask();
            skeleton = rethin_changed(skeleton, &segmentation.mask, &joined, &components);
            segmentation.mask = joined;
            segmentation.components = components;
        }
    }
    let components = &segmentation.components;
    let params = config.graph.in_pixels(config.meters_per_pixel);
    let min_length_px = config.graph.shortest_fiber_px(config.meters_per_pixel);
    let min_width_px = config.graph.narrowest_fiber_px(config.meters_per_pixel);
    let widest_fiber_px = micrometres_in_pixels(WIDEST_FIBER_UM, config.meters_per_pixel, 0.0);
    let mut fibers = Vec::new();
    for (k, info) in components.info.iter().enumerate() {
        if longest_possible_centreline(info) < min_length_px {
            continue;
        }
        let label = k as u32 + 1;
        let is_label = |x: usize, y: usize| components.labels[y * components.width + x] == label;
        let component = crop_where(&segmentation.mask, &info.bbox, is_label);
        let component_skeleton = crop_where(&skeleton, &info.bbox, is_label);
        let origin = [info.bbox.x, info.bbox.y];
        let mut found = analyse_component(
            &component,
            &component_skeleton,
            origin,
            &segmentation.mask,
            grey.as_ref(),
            &params,
        );
        let median_widths = |found: &[super::GraphFiber]| -> Vec<f64> {
            found
                .iter()
                .map(|f| f.measurements.median_width_px())
                .collect()
        };
        let mut widths = median_widths(&found);
        let walls = twin_walls(&found, &widths, widest_fiber_px);
        if !walls.is_empty() {
            // The walls of a hollow fiber: filled across, the component is analysed again as
            // one solid fiber there.
            let mut solid = component.clone();
            for &(i, j) in &walls {
                fill_between(&mut solid, origin, &found[i], &found[j]);
            }
            let mut objects = segmentation.mask.clone();
            for y in 0..solid.height {
                for x in 0..solid.width {
                    if solid.get(x, y) {
                        objects.set(origin[0] + x, origin[1] + y, true);
                    }
                }
            }
            found = analyse_component(
                &solid,
                &thin(&solid),
                origin,
                &objects,
                grey.as_ref(),
                &params,
            );
            widths = median_widths(&found);
        }
        let joining_line_width_px = config.graph.joining_line_width_px(config.meters_per_pixel);
        let max_turn_cos = config.graph.crossing_max_turn_deg.to_radians().cos();
        // Each strand with its median width, which the line rules below all judge.
        let (sized, dropped): (Vec<_>, Vec<_>) =
            found.into_iter().zip(widths).partition(|(f, width)| {
                is_fiber_sized(f, *width, min_length_px, min_width_px, &params)
                    && !is_edge(
                        f,
                        *width,
                        joining_line_width_px,
                        gap_grey.as_ref(),
                        &segmentation.mask,
                    )
            });
        let (sized, widths): (Vec<_>, Vec<f64>) = sized.into_iter().unzip();
        let (mut dropped, dropped_widths): (Vec<_>, Vec<f64>) = dropped.into_iter().unzip();
        // Which strands cross or touch which, for the line rules and the tangle alike.
        let touching: Vec<Vec<bool>> = (0..sized.len())
            .map(|i| {
                (0..sized.len())
                    .map(|j| j != i && touch(&sized[i], &sized[j]))
                    .collect()
            })
            .collect();
        let lines: Vec<bool> = (0..sized.len())
            .map(|i| {
                let touched: Vec<(&super::GraphFiber, f64)> = (0..sized.len())
                    .filter(|&j| touching[i][j])
                    .map(|j| (&sized[j], widths[j]))
                    .collect();
                let others: Vec<(&super::GraphFiber, f64)> = sized
                    .iter()
                    .zip(widths.iter().copied())
                    .enumerate()
                    .filter_map(|(j, other)| (j != i).then_some(other))
                    .chain(dropped.iter().zip(dropped_widths.iter().copied()))
                    .collect();
                is_line_on_fibers(&sized[i], widths[i], &touched, joining_line_width_px)
                    || is_tipless_line(&sized[i], widths[i], &touched, &others, max_turn_cos)
            })
            .collect();
        let mut kept = Vec::with_capacity(sized.len());
        // Where each kept strand was among `sized`.
        let mut kept_at = Vec::with_capacity(sized.len());
        for (i, (strand, line)) in sized.into_iter().zip(lines).enumerate() {
            if line {
                dropped.push(strand);
            } else {
                kept.push(strand);
                kept_at.push(i);
            }
        }
        // A tangle needs two fibers that touch: a fiber that only lines or fines cross or touch
        // is isolated (two fibers a meniscus line joins are two isolated fibers), and those
        // are in its grippers' way only where they come near.
        let alone: Vec<bool> = kept_at
            .iter()
            .map(|&i| kept.len() + dropped.len() > 1 && !kept_at.iter().any(|&j| touching[i][j]))
            .collect();
        for (i, alone) in alone.into_iter().enumerate() {
            if !alone {
                continue;
            }
            let (before, rest) = kept.split_at_mut(i);
            let Some((graph_fiber, after)) = rest.split_first_mut() else {
                continue;
            };
            let beside: Vec<&super::GraphFiber> =
                before.iter().chain(after.iter()).chain(&dropped).collect();
            graph_fiber.untangle(&beside, params.clearance_radius_px);
        }
        for graph_fiber in kept {
            let mut fiber = Fiber {
                id: fibers.len() as u32,
                pixel_count: info.pixel_count,
                major_axis_length: info.major_axis_length,
                bbox: info.bbox,
                ..Fiber::default()
            };
            if info.touches_border {
                fiber.flags.push(FiberFlag::TouchesBorder);
            }
            graph_fiber.apply_to(&mut fiber);
            fibers.push(fiber);
        }
    }
    Detection {
        width: image.width(),
        height: image.height(),
        threshold: segmentation.threshold,
        fibers_dark: segmentation.polarity == Polarity::Dark,
        fibers,
    }
}

/// The images of a segmentation, and their grey levels, that the graph analysis reads.
struct Levels {
    /// The 3x3 mean the faint fibers were cut back in.
    smoothed: Option<GrayImage>,
    /// The image with the glare taken off, that the fibers were found in.
    glare_free: Option<GrayImage>,
    /// The flat-field corrected image.
    corrected: Option<GrayImage>,
    background: f64,
    sigma: f64,
    body_share: f64,
}

/// The skeleton of `after` from the skeleton of `before`: the objects that bridging changed
/// are thinned again, each in its own bounding box, and the others keep their skeleton.
/// Thinning looks no further than a pixel's 8 neighbours, and distinct objects never touch, so
/// this is the skeleton thinning the whole of `after` gives, at the cost of the joined fibers
/// only.
fn rethin_changed(
    mut skeleton: Mask,
    before: &Mask,
    after: &Mask,
    components: &Components,
) -> Mask {
    let mut changed = vec![false; components.info.len() + 1];
    for ((s, &b), (&a, &label)) in skeleton
        .data
        .iter_mut()
        .zip(&before.data)
        .zip(after.data.iter().zip(&components.labels))
    {
        if a != b {
            changed[label as usize] = true;
        }
        // Pixels of objects filtered out after bridging leave the skeleton with them.
        *s &= a;
    }
    for (k, info) in components.info.iter().enumerate() {
        let label = k as u32 + 1;
        if !changed[label as usize] {
            continue;
        }
        let is_label = |x: usize, y: usize| components.labels[y * components.width + x] == label;
        let thinned = thin(&crop_where(after, &info.bbox, is_label));
        for y in 0..info.bbox.height {
            for x in 0..info.bbox.width {
                let (ix, iy) = (info.bbox.x + x, info.bbox.y + y);
                if is_label(ix, iy) {
                    skeleton.set(ix, iy, thinned.get(x, y));
                }
            }
        }
    }
    skeleton
}

/// An upper bound of the contour length of any fiber found in a component, px: a centreline of
/// skeleton pixels (at most the component's, each step at most sqrt 2 long) and a tip
/// extension at each end that stays inside the bounding box. Components below the minimum
/// length by this bound (specks of noise, fines) are skipped without analysis.
fn longest_possible_centreline(info: &crate::detector::components::ComponentInfo) -> f64 {
    let diagonal = (info.bbox.width as f64).hypot(info.bbox.height as f64);
    std::f64::consts::SQRT_2 * info.pixel_count as f64 + 2.0 * (diagonal + 1.0)
}

/// Whether a found object is long and slender enough to be a fiber rather than a fine, a piece
/// of trash or a dust blob, wide enough not to be a line (a meniscus edge, a scratch) by its
/// median `width`, and open. A fiber is a strand with two ends; a closed ring whose skeleton has no end at all is the rim
/// of a droplet or a bubble (and were it a fiber curled until its tips fused, it would offer no
/// end to grasp). A strand of an entangled component is kept whatever its shape when it is long
/// enough and no line (a tangle is not slender): it must be reported so that nobody grasps it
/// blindly.
fn is_fiber_sized(
    fiber: &super::GraphFiber,
    width: f64,
    min_length_px: f64,
    min_width_px: f64,
    params: &crate::detector::GraphParams,
) -> bool {
    if fiber.closed {
        return false;
    }
    let m = &fiber.measurements;
    let long_and_no_line = m.contour_length_px >= min_length_px && !is_line(width, min_width_px);
    if fiber.flags.contains(&FiberFlag::Entangled) {
        return long_and_no_line;
    }
    long_and_no_line && m.contour_length_px >= params.min_aspect_ratio * m.mean_width_px
}

/// The widest fibers, µm: how far apart the two walls of a hollow fiber may run. Without a
/// known scale no two strands are taken for walls.
pub const WIDEST_FIBER_UM: f64 = 70.0;

/// Share of the width of every fiber it crosses or touches under which a strand that runs from
/// border to border is a line.
pub const ENDLESS_LINE_WIDTH_SHARE: f64 = 0.75;

/// Share of the width of every fiber it crosses or touches under which a strand narrower than
/// a joining line (`joining_line_width_um`) is a line lying on them, not a thin fiber: the
/// image shows the fibers it touches at their width, and would show a fiber, 16 µm at the
/// thinnest, wider than that.
pub const LINE_ON_FIBER_WIDTH_SHARE: f64 = 0.3;

/// Share of a fiber's width up to which a strand with both ends on that fiber is an arc of a
/// rim lying across it: the droplets' rims that close through fibers in the independent
/// generator's wet images are 0.5 to 1.0 of the fiber's width.
pub const ARC_ON_FIBER_WIDTH_SHARE: f64 = 1.0;

/// Share of a fiber's width under which a strand whose end lies on that fiber's body holds
/// there (`is_tipless_line`): a fiber that comes in from the border and rests its tip on one
/// under twice as wide stays a tangle (at 0.7, such a fiber of 0.53 was lost).
pub const HELD_ON_FIBER_WIDTH_SHARE: f64 = 0.5;

/// How many times wider or narrower than a strand another may be and still carry it on across
/// a gap (`is_tipless_line`): the pieces of one line are about as wide.
pub const CARRIED_ON_WIDTH_RATIO: f64 = 2.0;

/// Whether `strand`, `width` px wide (its median width), one of the strands of a resolved
/// crossing, is a line (the edge of a water film or a droplet) rather than a fiber, by the
/// strands it crosses or touches, `touched`, each with its median width. Median widths: a line
/// that runs through a droplet is as wide as the droplet there. Three shapes give a line away:
/// - it runs through them from the image border to the image border, with no end inside the
///   frame, and is narrower than [`ENDLESS_LINE_WIDTH_SHARE`] of every one. A meniscus has no
///   ends: it runs on out of the frame or closes on itself (closed rings are no fibers anyway),
///   and where it crosses a fiber the crossing pairs its arms through the fiber. A fiber cut by
///   the border at both ends would offer no end to grasp either; one that comes in from the
///   border and rests on another keeps its end there, and the two stay a tangle, unless it is
///   under half as wide as the one it rests on ([`is_tipless_line`]);
/// - it is narrower than `joining_line_width_px` and than [`LINE_ON_FIBER_WIDTH_SHARE`] of
///   every one: what the line cutting left of a rim where it crosses a fiber;
/// - both its ends lie on one of them, and it is no wider than [`ARC_ON_FIBER_WIDTH_SHARE`] of
///   that one: a droplet's rim that crosses a fiber twice, closing through it. A fiber would
///   have to bend back to rest both tips on the same fiber, and one wider than that fiber
///   stays a tangle.
fn is_line_on_fibers(
    strand: &super::GraphFiber,
    width: f64,
    touched: &[(&super::GraphFiber, f64)],
    joining_line_width_px: f64,
) -> bool {
    if touched.is_empty() {
        return false;
    }
    let narrower_than_all = |share: f64| touched.iter().all(|&(_, other)| width < share * other);
    let endless = strand.runs_border_to_border()
        && strand.flags.contains(&FiberFlag::Crossing)
        && narrower_than_all(ENDLESS_LINE_WIDTH_SHARE);
    let thin_line = width < joining_line_width_px && narrower_than_all(LINE_ON_FIBER_WIDTH_SHARE);
    let arc = touched.iter().any(|&(other, other_width)| {
        width <= ARC_ON_FIBER_WIDTH_SHARE * other_width
            && strand
                .skeleton_ends_px
                .iter()
                .all(|&end| lies_on(end, width, other))
    });
    endless || thin_line || arc
}

/// Fiber widths of its own, plus two pixels, across which a strand's end may face the end of
/// another strand that carries it on: the gap the line cutting leaves where a line meets another.
pub const LINE_GAP_WIDTHS: f64 = 5.0;

/// How far, in widths of the fiber held on, from either end of that fiber a strand's end must
/// lie on it to be held: a strand that ends at the end of a wider piece is the next piece of the
/// same fiber, whose width changed where the two pieces meet.
pub const HOLD_CLEAR_OF_ENDS_WIDTHS: f64 = 4.0;

/// Fiber widths of centreline over which the direction of a strand's end is fitted, at least
/// [`MIN_END_FIT_PX`].
const END_FIT_WIDTHS: f64 = 3.0;

/// Shortest centreline stretch the direction of a strand's end is fitted over: a line a few
/// pixels wide is too thin to give a direction over three widths.
const MIN_END_FIT_PX: f64 = 10.0;

/// Whether `strand`, `width` px wide (its median width), is a line with no tip of its own that
/// rests on a fiber: at least one end lies on the body of a strand it touches that is over twice
/// as wide ([`HELD_ON_FIBER_WIDTH_SHARE`], [`HOLD_CLEAR_OF_ENDS_WIDTHS`]), and each end is held so,
/// lies on the image border, or faces the end of another of the component's strands, `others`
/// (kept or dropped, each with its median width), as wide within [`CARRIED_ON_WIDTH_RATIO`],
/// within [`LINE_GAP_WIDTHS`] and running on
/// in its direction (turning by less than the angle whose cosine is `max_turn_cos`, as through a
/// junction). A meniscus line
/// or a droplet's rim, cut into pieces where it meets fibers and other lines, leaves such
/// pieces: they run from a fiber to the border, to a fiber, or to the next piece of the line.
/// A fiber ends somewhere in its tip, and one whose only ends rest on wider fibers or leave the
/// frame offers no end to grasp; its strand stays beside the fibers as an obstacle to their
/// grasps.
fn is_tipless_line(
    strand: &super::GraphFiber,
    width: f64,
    touched: &[(&super::GraphFiber, f64)],
    others: &[(&super::GraphFiber, f64)],
    max_turn_cos: f64,
) -> bool {
    let held = |k: usize| {
        touched.iter().any(|&(other, other_width)| {
            width < HELD_ON_FIBER_WIDTH_SHARE * other_width
                && lies_on_body(strand.skeleton_ends_px[k], width, other, other_width)
        })
    };
    let fit_length = (END_FIT_WIDTHS * width).max(MIN_END_FIT_PX);
    let carried_on = |k: usize| {
        let Some(out) = outward_at(strand, k, fit_length) else {
            return false;
        };
        let reach = LINE_GAP_WIDTHS * width + 2.0;
        let end = strand.skeleton_ends_px[k];
        others.iter().any(|&(other, other_width)| {
            let alike = width < CARRIED_ON_WIDTH_RATIO * other_width
                && other_width < CARRIED_ON_WIDTH_RATIO * width;
            alike
                && (0..2).any(|ko| {
                    let next = other.skeleton_ends_px[ko];
                    let gap =
                        (next[0] as f64 - end[0] as f64).hypot(next[1] as f64 - end[1] as f64);
                    gap <= reach
                        && outward_at(other, ko, fit_length).is_some_and(|theirs| {
                            -(out[0] * theirs[0] + out[1] * theirs[1]) >= max_turn_cos
                        })
                })
        })
    };
    (held(0) || held(1)) && (0..2).all(|k| strand.border_ends[k] || held(k) || carried_on(k))
}

/// Whether the centreline pixel `end` of a strand `width` px wide lies on the body of `fiber`,
/// `fiber_width` px wide: as [`lies_on`], on its centreline but the
/// [`HOLD_CLEAR_OF_ENDS_WIDTHS`] widths at either end.
fn lies_on_body(end: [usize; 2], width: f64, fiber: &super::GraphFiber, fiber_width: f64) -> bool {
    let clear = (HOLD_CLEAR_OF_ENDS_WIDTHS * fiber_width) as usize;
    let centreline = &fiber.centreline_px;
    centreline.len() > 2 * clear
        && lies_within_reach(
            end,
            width,
            fiber,
            &centreline[clear..centreline.len() - clear],
        )
}

/// The outward direction of `strand`'s centreline at end `k` (0: its first pixel), fitted over
/// `fit_length` pixels of arc ([`end_tangent`](super::tip::end_tangent)).
fn outward_at(strand: &super::GraphFiber, k: usize, fit_length: f64) -> Option<[f64; 2]> {
    if k == 0 {
        super::tip::end_tangent(&strand.centreline_px, fit_length)
    } else {
        // The fit reads at most twice `fit_length` of arc, and every step is a pixel or more.
        let stretch = (2.0 * fit_length).ceil() as usize + 2;
        let reversed: Vec<[usize; 2]> = strand
            .centreline_px
            .iter()
            .rev()
            .take(stretch)
            .copied()
            .collect();
        super::tip::end_tangent(&reversed, fit_length)
    }
}

/// Whether the centreline pixel `end` of a strand `width` px wide lies on `fiber`: within half
/// their widths and a pixel of its centreline, as [`touch`] has it.
fn lies_on(end: [usize; 2], width: f64, fiber: &super::GraphFiber) -> bool {
    lies_within_reach(end, width, fiber, &fiber.centreline_px)
}

/// Whether `end`, of a strand `width` px wide, comes within half its and `fiber`'s widths and a
/// pixel of one of `stretch`, pixels of `fiber`'s centreline.
fn lies_within_reach(
    end: [usize; 2],
    width: f64,
    fiber: &super::GraphFiber,
    stretch: &[[usize; 2]],
) -> bool {
    let reach = 0.5 * (width + fiber.measurements.mean_width_px) + 1.0;
    stretch
        .iter()
        .any(|p| (p[0] as f64 - end[0] as f64).hypot(p[1] as f64 - end[1] as f64) <= reach)
}

/// Whether the centrelines of two fibers of one component come within half their widths and a
/// pixel of each other: they cross or touch.
fn touch(a: &super::GraphFiber, b: &super::GraphFiber) -> bool {
    let reach = 0.5 * (a.measurements.mean_width_px + b.measurements.mean_width_px) + 1.0;
    let cell = reach.ceil().max(1.0) as usize;
    let mut cells: std::collections::HashMap<(usize, usize), Vec<[usize; 2]>> =
        std::collections::HashMap::new();
    for p in unbroken(&b.centreline_px) {
        cells.entry((p[0] / cell, p[1] / cell)).or_default().push(p);
    }
    unbroken(&a.centreline_px).any(|p| {
        let (cx, cy) = (p[0] / cell, p[1] / cell);
        (cx.saturating_sub(1)..=cx + 1).any(|x| {
            (cy.saturating_sub(1)..=cy + 1).any(|y| {
                cells.get(&(x, y)).is_some_and(|near| {
                    near.iter().any(|q| {
                        (p[0] as f64 - q[0] as f64).hypot(p[1] as f64 - q[1] as f64) <= reach
                    })
                })
            })
        })
    })
}

/// The pixels of `centreline` with its jumps filled in: a centreline steps straight across a
/// junction cluster, and where two fibers cross in one, the crossing lies in the jump.
fn unbroken(centreline: &[[usize; 2]]) -> impl Iterator<Item = [usize; 2]> + '_ {
    let steps = centreline.windows(2).flat_map(|w| {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b[0] as f64 - a[0] as f64, b[1] as f64 - a[1] as f64);
        let n = dx.abs().max(dy.abs()).ceil().max(1.0) as usize;
        (1..=n).map(move |k| {
            let t = k as f64 / n as f64;
            [
                (a[0] as f64 + t * dx).round() as usize,
                (a[1] as f64 + t * dy).round() as usize,
            ]
        })
    });
    centreline.first().copied().into_iter().chain(steps)
}

/// Whether `strand`, `width` px wide (its median width), lies between lighter and darker
/// ground: the rim of a droplet or the edge of a water film ([`edge`](super::edge)), judged in
/// `grey`'s image beside the objects of `mask`. A strand narrower than a joining line
/// (`joining_line_width_px`, 0 without a scale) is judged by [`is_edge_ground`]; one that runs
/// from border to border, at any width, by [`is_endless_edge_ground`].
fn is_edge(
    strand: &super::GraphFiber,
    width: f64,
    joining_line_width_px: f64,
    grey: Option<&GreyLevels>,
    mask: &Mask,
) -> bool {
    let endless = strand.runs_border_to_border();
    let Some(grey) = grey.filter(|_| endless || width < joining_line_width_px) else {
        return false;
    };
    ground_beside(&strand.centreline_px, width, grey, mask).is_some_and(|ground| {
        if endless {
            is_endless_edge_ground(ground, grey)
        } else {
            is_edge_ground(ground, grey)
        }
    })
}

/// Whether a strand whose median `width` is under the narrowest fiber's (`min_width_px`) is a
/// line (meniscus edge, droplet rim, scratch): narrower over most of its length, also where it
/// crosses a fiber or runs through a blob.
fn is_line(width: f64, min_width_px: f64) -> bool {
    width < min_width_px
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detector::fill_holes::fill_holes;
    use crate::detector::Method;

    /// A dark straight fiber 5 px wide and about 80 px long.
    fn straight_fiber() -> GrayImage {
        let (w, h) = (120, 40);
        let mut pixels = vec![220u8; w * h];
        for y in 18..23 {
            for x in 20..100 {
                pixels[y * w + x] = 40;
            }
        }
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    #[test]
    fn rethinning_the_bridged_objects_equals_thinning_the_whole_mask() {
        // Two bars cut by cracks, and a third uncut one with a hole that filling closes.
        let mut mask = Mask::new(90, 40);
        for y in 5..10 {
            for x in (5..38).chain(40..85) {
                mask.set(x, y, true);
            }
        }
        for y in 15..22 {
            for x in (5..50).chain(52..85) {
                mask.set(x, y, true);
            }
        }
        for y in 28..35 {
            for x in 5..85 {
                mask.set(x, y, y != 31 || !(60..64).contains(&x));
            }
        }
        let labels = Components::label(&mask).labels;
        let skeleton = thin(&mask);
        let mut bridged = mask.clone();
        assert_eq!(bridge_cracks(&mut bridged, &skeleton, &labels, None), 2);
        let components = Components::label(&fill_holes(&bridged)).into_filtered(5, 0.0);
        let after = components.mask();
        assert_ne!(after, bridged, "filling closed the hole");
        let rethinned = rethin_changed(skeleton, &mask, &after, &components);
        assert_eq!(rethinned, thin(&after));
    }

    #[test]
    fn a_tapered_tip_fading_out_of_the_mask_ends_at_its_point() {
        // A fiber 14 px wide, 120 levels darker than the background, from x = 20, whose tip
        // narrows in two steps: to 8 px and 66 levels over x 120..=125, then to 4 px and 45
        // levels up to its point at x = 145. The fibers' threshold, some 60 levels down, and
        // the body's walk, at half its contrast, both stop at x = 126; the point keeps over
        // half the contrast of the step before it.
        let (w, h): (usize, usize) = (200, 80);
        let mut noise = crate::detector::test_noise::Lcg::new(5);
        let pixels: Vec<u8> = (0..w * h)
            .map(|i| {
                let (x, off_axis) = (i % w, (i / w).abs_diff(40));
                let dark = match x {
                    20..=119 if off_axis < 7 => 120,
                    120..=125 if off_axis < 4 => 66,
                    126..=145 if off_axis < 2 => 45,
                    _ => 0,
                };
                (200 - dark + noise.levels(3)).clamp(0, 255) as u8
            })
            .collect();
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        let d = detect_graph(&image, &DetectorConfig::default());
        assert_eq!(d.fibers.len(), 1);
        let mut ends = d.fibers[0].endpoints_px.clone();
        ends.sort_by(|a, b| a[0].total_cmp(&b[0]));
        assert!((ends[0][0] - 19.5).abs() < 1.5, "{ends:?}");
        assert!((ends[1][0] - 145.5).abs() < 1.5, "{ends:?}");
        assert!((ends[1][1] - 40.0).abs() < 1.5, "{ends:?}");
    }

    #[test]
    fn a_curved_fiber_a_long_glint_outshines_is_one_fiber() {
        // An arc of a fiber 10 px wide (radius 170 about (160, 230)) from 35 to 145 degrees,
        // 120 levels dark, whose middle 60 px a glint on its axis outshines across its whole
        // width, with a 3 px fringe at each end of it at the background's level. The pieces'
        // ends are too far apart for crack bridging and, on the curve, do not face along the
        // glint's chord.
        let (w, h): (usize, usize) = (320, 220);
        let (cx, cy, radius) = (160.0, 230.0, 170.0);
        let mut noise = crate::detector::test_noise::Lcg::new(7);
        let pixels: Vec<u8> = (0..w * h)
            .map(|i| {
                let (dx, dy) = ((i % w) as f64 - cx, cy - (i / w) as f64);
                let off_axis = (dx.hypot(dy) - radius).abs();
                // Arc length from the top of the arc, px.
                let along = radius * dx.atan2(dy);
                let on_fiber = off_axis < 5.0 && along.abs() < radius * 55f64.to_radians();
                let level = if on_fiber && along.abs() < 30.0 {
                    250
                } else if on_fiber && along.abs() < 33.0 {
                    200
                } else if on_fiber {
                    80
                } else {
                    200
                };
                (level + noise.levels(3)).clamp(0, 255) as u8
            })
            .collect();
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        let d = detect_graph(&image, &DetectorConfig::default());
        assert_eq!(d.fibers.len(), 1, "{:?}", d.fibers);
        // The arc's ends, 55 degrees either side of its top.
        let (s, c) = 55f64.to_radians().sin_cos();
        let tips = [
            [cx - radius * s, cy - radius * c],
            [cx + radius * s, cy - radius * c],
        ];
        let mut ends = d.fibers[0].endpoints_px.clone();
        ends.sort_by(|a, b| a[0].total_cmp(&b[0]));
        for (end, tip) in ends.iter().zip(&tips) {
            assert!(
                (end[0] - tip[0]).hypot(end[1] - tip[1]) < 4.0,
                "{ends:?} {tips:?}"
            );
        }
    }

    #[test]
    fn a_hollow_fiber_open_at_one_tip_is_one_fiber_with_both_ends() {
        // A tube 12 px wide from x = 20 to x = 180: walls 3 px thick (40), a lumen 6 px wide
        // much lighter (170) but darker than the background (220), closed by a cap at the left
        // tip only. Two walls joined at one tip would give a hairpin whose ends are both at
        // the right; filled, the tube's ends are its two tips.
        let (w, h) = (200, 40);
        let mut pixels = vec![220u8; w * h];
        for x in 20..180 {
            for y in 14..26 {
                let wall = !(17..23).contains(&y) || x < 23;
                pixels[y * w + x] = if wall { 40 } else { 170 };
            }
        }
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        let config = DetectorConfig {
            method: Method::Graph,
            ..DetectorConfig::default()
        };
        let d = detect_graph(&image, &config);
        assert_eq!(d.fibers.len(), 1);
        let mut xs: Vec<f64> = d.fibers[0].endpoints_px.iter().map(|e| e[0]).collect();
        xs.sort_by(f64::total_cmp);
        assert!(
            (xs[0] - 19.5).abs() < 2.0 && (xs[1] - 179.5).abs() < 2.0,
            "{xs:?}"
        );
    }

    #[test]
    fn lines_under_the_minimum_width_are_dropped_only_with_a_scale() {
        // The fiber is 5 px wide: 5 µm at 1 µm/px is a line (a meniscus edge), 10 µm at 2 µm/px
        // a fiber.
        let image = straight_fiber();
        let at = |meters_per_pixel| DetectorConfig {
            method: Method::Graph,
            meters_per_pixel,
            graph: crate::detector::GraphParams {
                min_fiber_length_um: 0.0,
                ..Default::default()
            },
            ..DetectorConfig::default()
        };
        assert_eq!(detect_graph(&image, &at(None)).fibers.len(), 1);
        assert_eq!(detect_graph(&image, &at(Some(2e-6))).fibers.len(), 1);
        assert_eq!(detect_graph(&image, &at(Some(1e-6))).fibers.len(), 0);
    }

    #[test]
    fn a_line_with_a_blob_on_it_is_still_a_line() {
        // At 2 µm/px, with the mask's line cutting off: a line `width` px wide and 240 px long
        // with a blob 40 px across stuck on it halfway, which doubles its mean width and leaves
        // its median at the line's.
        let scene = |width: usize| {
            dark_lines_on_light(move |x, y| {
                let line = (100..100 + width).contains(&y) && (30..270).contains(&x);
                let blob = (x as f64 - 150.0).hypot(y as f64 - 100.0) < 20.0;
                line || blob
            })
        };
        let config = at_two_micrometres(crate::detector::GraphParams {
            line_width_um: 0.0,
            joining_line_width_um: 0.0,
            ..Default::default()
        });
        // 2 px is 4 µm, under the 6 µm of the narrowest fiber.
        let d = detect_graph(&scene(2), &config);
        assert!(d.fibers.is_empty(), "{:?}", d.fibers);
        // 5 px, 10 µm, is a thin fiber.
        assert_eq!(detect_graph(&scene(5), &config).fibers.len(), 1);
    }

    /// A 300 x 200 image, level 60 where `dark(x, y)` and 220 elsewhere.
    fn dark_lines_on_light(dark: impl Fn(usize, usize) -> bool) -> GrayImage {
        dark_lines_on_light_sized(300, 200, dark)
    }

    /// A `w` x `h` image, level 60 where `dark(x, y)` and 220 elsewhere.
    fn dark_lines_on_light_sized(
        w: usize,
        h: usize,
        dark: impl Fn(usize, usize) -> bool,
    ) -> GrayImage {
        let pixels = (0..w * h)
            .map(|i| if dark(i % w, i / w) { 60 } else { 220 })
            .collect();
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    /// The graph method with `graph` at 2 µm/px.
    fn at_two_micrometres(graph: crate::detector::GraphParams) -> DetectorConfig {
        DetectorConfig {
            method: Method::Graph,
            meters_per_pixel: Some(2e-6),
            graph,
            ..DetectorConfig::default()
        }
    }

    /// Whether every fiber of `d` is flagged entangled (and there is one).
    fn all_entangled(d: &Detection) -> bool {
        !d.fibers.is_empty()
            && d.fibers
                .iter()
                .all(|f| f.flags.contains(&FiberFlag::Entangled))
    }

    /// Asserts that `d` is two fibers, both flagged entangled.
    #[track_caller]
    fn assert_tangle_of_two(d: &Detection) {
        assert_eq!(d.fibers.len(), 2, "{:?}", d.fibers);
        assert!(all_entangled(d));
    }

    /// Asserts that `d` is one fiber, not flagged entangled, laid over columns `first..last`
    /// ([`spans_columns`]).
    #[track_caller]
    fn assert_one_untangled_fiber(d: &Detection, first: usize, last: usize) {
        assert_eq!(d.fibers.len(), 1, "{:?}", d.fibers);
        let fiber = &d.fibers[0];
        assert!(
            spans_columns(fiber, first, last),
            "{:?}",
            fiber.endpoints_px
        );
        assert!(!fiber.flags.contains(&FiberFlag::Entangled));
    }

    /// Whether `fiber` ends within 2 px of the left and right edges (x = first - 0.5 and
    /// last - 0.5) of a fiber laid over columns `first..last`.
    fn spans_columns(fiber: &Fiber, first: usize, last: usize) -> bool {
        let mut xs: Vec<f64> = fiber.endpoints_px.iter().map(|e| e[0]).collect();
        xs.sort_by(f64::total_cmp);
        let edges = [first as f64 - 0.5, last as f64 - 0.5];
        xs.len() == 2 && (xs[0] - edges[0]).abs() < 2.0 && (xs[1] - edges[1]).abs() < 2.0
    }

    /// Whether `fiber` ends at the left and right edges of the fibers the line scenes below lay
    /// from x = 40 to x = 260.
    fn spans_columns_40_to_260(fiber: &Fiber) -> bool {
        spans_columns(fiber, 40, 260)
    }

    #[test]
    fn meniscus_lines_across_a_fiber_neither_tangle_it_nor_count_as_fibers() {
        // At 2 µm/px: a fiber 12 px wide (24 µm) from x = 40 to x = 260, crossed by a meniscus
        // line 2 px wide (4 µm) from the top edge to the bottom edge and by a droplet's rim as
        // thin, 120 px across. The lines would make one tangle of the fiber, and the
        // background inside the rim would be filled into a blob.
        let image = dark_lines_on_light(|x, y| {
            let fiber = (94..106).contains(&y) && (40..260).contains(&x);
            let line = (60 + y / 4..62 + y / 4).contains(&x);
            let r = (x as f64 - 170.0).hypot(y as f64 - 100.0);
            let rim = (59.0..61.0).contains(&r);
            fiber || line || rim
        });
        use crate::detector::GraphParams;
        let at = |line_width_um, joining_line_width_um| {
            at_two_micrometres(GraphParams {
                line_width_um,
                joining_line_width_um,
                ..Default::default()
            })
        };
        let defaults = GraphParams::default();
        let d = detect_graph(
            &image,
            &at(defaults.line_width_um, defaults.joining_line_width_um),
        );
        assert_eq!(d.fibers.len(), 1, "{:?}", d.fibers);
        let fiber = &d.fibers[0];
        assert!(!fiber.flags.contains(&FiberFlag::Entangled));
        assert!(spans_columns_40_to_260(fiber), "{:?}", fiber.endpoints_px);
        assert!(!fiber.flags.contains(&FiberFlag::TouchesBorder));
        // Without the line rule the lines stay in the fiber's object: the strand rules still
        // take the lines off (the rim as a closed strand, the line as too thin), but the
        // object runs out of the frame along the line.
        let uncut = detect_graph(&image, &at(0.0, 0.0));
        assert_eq!(uncut.fibers.len(), 1, "{:?}", uncut.fibers);
        assert!(spans_columns_40_to_260(&uncut.fibers[0]));
        assert!(uncut.fibers[0].flags.contains(&FiberFlag::TouchesBorder));
    }

    #[test]
    fn a_fiber_that_only_a_fine_crosses_is_isolated_and_graspable_away_from_it() {
        // At 2 µm/px: a fiber 12 px wide (24 µm) from x = 40 to x = 260, crossed by a fine 8 px
        // wide and 96 px (192 µm, under the 200 µm shortest fiber) long at `fine_x`. Grasp
        // points lie 20 px in from the ends, with clearance circles 45 px across.
        let fiber = |x: usize, y: usize| (94..106).contains(&y) && (40..260).contains(&x);
        let scene = |fine_x: usize| {
            dark_lines_on_light(move |x, y| {
                let fine = (fine_x..fine_x + 8).contains(&x) && (52..148).contains(&y);
                fiber(x, y) || fine
            })
        };
        let config = at_two_micrometres(crate::detector::GraphParams {
            clearance_radius_px: 45.0,
            ..Default::default()
        });
        let graspable_left_first = |d: &Detection| {
            let f = &d.fibers[0];
            let left = usize::from(f.endpoints_px[1][0] < f.endpoints_px[0][0]);
            let grasp = f
                .grasp_points
                .as_ref()
                .expect("the graph method sets grasp points");
            [grasp[left].graspable, grasp[1 - left].graspable]
        };
        let isolated = |d: &Detection| {
            d.fibers.len() == 1
                && !d.fibers[0].flags.contains(&FiberFlag::Entangled)
                && !d.fibers[0].flags.contains(&FiberFlag::Crossing)
        };
        // Across the middle: one fiber, not entangled, graspable at both ends.
        let d = detect_graph(&scene(146), &config);
        assert!(isolated(&d), "{:?}", d.fibers);
        assert_eq!(graspable_left_first(&d), [true, true]);
        // Across the fiber within the left grasp point's clearance circle: that one is blocked.
        let d = detect_graph(&scene(96), &config);
        assert!(isolated(&d), "{:?}", d.fibers);
        assert_eq!(graspable_left_first(&d), [false, true]);
        // A fiber long enough across it makes a tangle of two.
        let crossed = dark_lines_on_light(|x, y| {
            let other = (146..154).contains(&x) && (10..190).contains(&y);
            fiber(x, y) || other
        });
        let d = detect_graph(&crossed, &config);
        assert_tangle_of_two(&d);
    }

    #[test]
    fn a_short_fine_across_a_grasp_point_blocks_it() {
        // At 2 µm/px: a fiber 12 px wide from x = 40 to x = 260 along rows 94..106, crossed at
        // `fine_x` by a fine 8 px wide (16 µm, wider than any fibril) and 40 px long, whose arms
        // beyond the fiber are short enough to be pruned as fibril tails: the skeleton is one
        // fiber's. The grasp points lie 20 px in from the ends (x = 60 and 240), with clearance
        // circles 12 px in radius.
        let scene = |fine_x: usize, fine_width: usize, fine_rows: std::ops::Range<usize>| {
            dark_lines_on_light(move |x, y| {
                let fiber = (94..106).contains(&y) && (40..260).contains(&x);
                let fine = (fine_x..fine_x + fine_width).contains(&x) && fine_rows.contains(&y);
                fiber || fine
            })
        };
        let config = at_two_micrometres(Default::default());
        let graspable_left_first = |d: &Detection| {
            assert_eq!(d.fibers.len(), 1, "{:?}", d.fibers);
            let f = &d.fibers[0];
            assert!(spans_columns_40_to_260(f), "{:?}", f.endpoints_px);
            assert!(!f.flags.contains(&FiberFlag::Entangled));
            let left = usize::from(f.endpoints_px[1][0] < f.endpoints_px[0][0]);
            let grasp = f.grasp_points.as_ref().expect("grasp points");
            [grasp[left].graspable, grasp[1 - left].graspable]
        };
        let graspable = |fine_x, fine_width, fine_rows| {
            graspable_left_first(&detect_graph(
                &scene(fine_x, fine_width, fine_rows),
                &config,
            ))
        };
        assert_eq!(graspable(57, 8, 80..120), [false, true]);
        // Across the middle it is in neither circle.
        assert_eq!(graspable(147, 8, 80..120), [true, true]);
        // A fibril 3 px wide off the fiber's side at the grasp point is closed on with it.
        assert_eq!(graspable(59, 3, 84..94), [true, true]);
    }

    #[test]
    fn a_meniscus_line_as_wide_as_a_thin_fiber_does_not_tangle_the_fibers_it_joins() {
        // At 2 µm/px: fibers 8 px wide (16 µm, the thinnest) along rows 26..34 and 166..174,
        // joined at 76 degrees by a line 6 px across (11.6 µm thick) that comes from the top
        // edge, crosses the first and ends on the second: wider than the 7 µm line width, under
        // the 12 µm joining width, and over half as wide as the fibers. (A line from border to
        // border is no fiber by its ends alone, nor is one from the border ending on a fiber
        // over twice its width.)
        let image = dark_lines_on_light(|x, y| {
            let fibers =
                ((26..34).contains(&y) || (166..174).contains(&y)) && (40..260).contains(&x);
            let line = (100 + y / 4..106 + y / 4).contains(&x) && y < 170;
            fibers || line
        });
        let at = |joining_line_width_um| {
            at_two_micrometres(crate::detector::GraphParams {
                joining_line_width_um,
                ..Default::default()
            })
        };
        // Two fibers, not entangled, with both their ends.
        let clean = |d: &Detection| {
            d.fibers.len() == 2
                && d.fibers
                    .iter()
                    .all(|f| !f.flags.contains(&FiberFlag::Entangled) && spans_columns_40_to_260(f))
        };
        let d = detect_graph(&image, &at(12.0));
        assert!(clean(&d), "{:?}", d.fibers);
        // Without the rule the line between them, 272 µm long, is a fiber crossing both.
        assert!(!clean(&detect_graph(&image, &at(0.0))));
    }

    #[test]
    fn a_line_without_free_ends_narrower_than_the_fiber_it_crosses_is_no_fiber() {
        // At 2 µm/px: a fiber 20 px wide (40 µm) from x = 40 to x = 260, crossed at 76 degrees
        // by a line 7 px wide (14 µm, over the 12 µm joining width, so the line rules leave it)
        // running from the top edge down to row `bottom`.
        let scene = |bottom: usize| {
            dark_lines_on_light(move |x, y| {
                let fiber = (90..110).contains(&y) && (40..260).contains(&x);
                let line = (100 + y / 4..107 + y / 4).contains(&x) && y < bottom;
                fiber || line
            })
        };
        let config = at_two_micrometres(Default::default());
        // Border to border it is a meniscus: one fiber, neither entangled nor crossing.
        let d = detect_graph(&scene(200), &config);
        assert_eq!(d.fibers.len(), 1, "{:?}", d.fibers);
        assert!(
            spans_columns_40_to_260(&d.fibers[0]),
            "{:?}",
            d.fibers[0].endpoints_px
        );
        assert!(!d.fibers[0].flags.contains(&FiberFlag::Entangled));
        assert!(!d.fibers[0].flags.contains(&FiberFlag::Crossing));
        // Coming in from the border and ending on the fiber (the stub below it is too short for a
        // strand) it is a thin fiber resting on the fiber: two, entangled.
        let d = detect_graph(&scene(170), &config);
        assert_eq!(d.fibers.len(), 2, "{:?}", d.fibers);
        assert!(d.fibers.iter().any(spans_columns_40_to_260));
        assert!(all_entangled(&d));
    }

    #[test]
    fn two_fibers_that_only_a_short_line_joins_are_two_isolated_fibers() {
        // At 2 µm/px: two fibers 12 px wide (24 µm) along rows 60..72 and 120..132, joined by a
        // piece 7 px wide (14 µm) and 48 px (96 µm) long: wider than the 12 µm joining width, so
        // the mask keeps it and the two are one object, and too short to be reported.
        let image = dark_lines_on_light(|x, y| {
            let fibers =
                ((60..72).contains(&y) || (120..132).contains(&y)) && (40..260).contains(&x);
            let link = (147..154).contains(&x) && (72..120).contains(&y);
            fibers || link
        });
        let d = detect_graph(&image, &at_two_micrometres(Default::default()));
        assert_eq!(d.fibers.len(), 2, "{:?}", d.fibers);
        for fiber in &d.fibers {
            assert!(
                !fiber.flags.contains(&FiberFlag::Entangled),
                "{:?}",
                fiber.flags
            );
            assert!(spans_columns_40_to_260(fiber), "{:?}", fiber.endpoints_px);
        }
    }

    #[test]
    fn a_thin_line_lying_on_a_much_wider_fiber_is_no_fiber() {
        // At 2 µm/px: a fiber `fiber_width` px wide along row 200 from x = 40 to x = 260,
        // crossed at 76 degrees by a line `line_width` px wide and 390 px (780 µm) long whose
        // ends lie in the open, so the mask's line cutting, which keeps pieces with a free end,
        // leaves it, and whose arms are too long to be pruned as fibrils.
        let scene = |fiber_width: usize, line_width: usize| {
            dark_lines_on_light_sized(300, 400, move |x, y| {
                let fiber = (200 - fiber_width / 2..200 + fiber_width / 2).contains(&y)
                    && (40..260).contains(&x);
                let line =
                    (100 + y / 4..100 + line_width + y / 4).contains(&x) && (5..395).contains(&y);
                fiber || line
            })
        };
        let config = at_two_micrometres(Default::default());
        // 10 µm on a fiber of 40 µm: a rim's remnant. One fiber, neither entangled nor crossing.
        let d = detect_graph(&scene(20, 5), &config);
        assert_one_untangled_fiber(&d, 40, 260);
        assert!(!d.fibers[0].flags.contains(&FiberFlag::Crossing));
        // As wide as the thinnest fibers' masks (14 µm) it may be one: a tangle of two.
        let d = detect_graph(&scene(20, 8), &config);
        assert_tangle_of_two(&d);
        // On a fiber of 28 µm, 10 µm is no line by its width alone.
        let d = detect_graph(&scene(14, 5), &config);
        assert_tangle_of_two(&d);
    }

    #[test]
    fn a_line_from_the_border_ending_on_a_much_wider_fiber_is_no_fiber() {
        // At 2 µm/px: a fiber 20 px wide (40 µm) along row 200 from x = 40 to x = 260, and a
        // line `line_width` px wide coming down from row `top` to end on the fiber's middle.
        // 7 px (14 µm) is wider than a joining line, so only its ends give it away.
        let scene = |line_width: usize, top: usize| {
            dark_lines_on_light_sized(300, 400, move |x, y| {
                let fiber = (190..210).contains(&y) && (40..260).contains(&x);
                let line = (150..150 + line_width).contains(&x) && (top..200).contains(&y);
                fiber || line
            })
        };
        let config = at_two_micrometres(Default::default());
        // From the border: no end of its own in the frame. One fiber, no tangle.
        let d = detect_graph(&scene(7, 0), &config);
        assert_one_untangled_fiber(&d, 40, 260);
        // With a tip of its own in the frame it may be a thin fiber resting on the wide one.
        let d = detect_graph(&scene(7, 40), &config);
        assert_tangle_of_two(&d);
        // Over half as wide as the fiber it rests on, it may be a fiber cut by the border.
        let d = detect_graph(&scene(12, 0), &config);
        assert_tangle_of_two(&d);
    }

    #[test]
    fn a_broken_rim_across_a_much_wider_fiber_is_no_fiber() {
        // At 2 µm/px: a fiber 20 px wide along row 200 from x = 10 to x = 290, crossed twice by a
        // droplet's rim 7 px wide (14 µm) and 120 px across, centred 40 px above the fiber's
        // axis, with a gap `gap` px wide at its top. Each piece of the upper arc runs from the
        // fiber to the gap, where the other piece carries it on.
        let scene = |gap: f64| {
            dark_lines_on_light_sized(300, 300, move |x, y| {
                let (x, y) = (x as f64, y as f64);
                let fiber = (y - 200.0).abs() < 10.0 && (10.0..290.0).contains(&x);
                let r = (x - 150.0).hypot(y - 160.0);
                let in_gap = (x - 150.0).abs() < gap / 2.0 && y < 130.0;
                fiber || ((r - 60.0).abs() < 3.5 && !in_gap)
            })
        };
        let config = at_two_micrometres(Default::default());
        assert_one_untangled_fiber(&detect_graph(&scene(16.0), &config), 10, 290);
    }

    #[test]
    fn a_rim_arc_with_both_ends_on_a_fiber_no_narrower_is_no_fiber() {
        // At 2 µm/px: a fiber `fiber_width` px wide along row 150 from x = 30 to x = 270,
        // crossed twice by a droplet's rim `rim_width` px wide and 120 px across, centred 30 px
        // below the fiber's axis. The crossings pair the fiber through and leave the rim's
        // larger arc, ends on the fiber.
        let scene = |fiber_width: f64, rim_width: f64| {
            dark_lines_on_light_sized(300, 300, move |x, y| {
                let (x, y) = (x as f64, y as f64);
                let fiber = (y - 150.0).abs() < fiber_width / 2.0 && (30.0..270.0).contains(&x);
                let r = (x - 150.0).hypot(y - 180.0);
                fiber || (r - 60.0).abs() < rim_width / 2.0
            })
        };
        let config = at_two_micrometres(Default::default());
        // A rim 7 px wide (14 µm, wider than any line the mask's line cutting takes) on a
        // fiber of 20 px, and on one of 10 px: 0.7 of its width, as the rims of wet images.
        assert_one_untangled_fiber(&detect_graph(&scene(20.0, 7.0), &config), 30, 270);
        assert_one_untangled_fiber(&detect_graph(&scene(10.0, 7.0), &config), 30, 270);
        // Wider than the fiber (16 px on 12), the arc may be a fiber bent back onto it: a tangle.
        let d = detect_graph(&scene(12.0, 16.0), &config);
        assert_tangle_of_two(&d);
    }

    #[test]
    fn the_two_walls_of_a_hollow_fiber_are_one_fiber() {
        // At 2 µm/px: walls 8 px thick (16 µm, too thick for the lumen filling to take a lumen
        // as light as the background between them) along rows 90..98 and 108..116, around a
        // lumen 10 px wide, from x = 40 to 260, joined at the middle by a bridge 8 px wide
        // across the lumen; the second wall starts `shift` px to the right.
        let scene = |shift: usize| {
            dark_lines_on_light(move |x, y| {
                let first = (90..98).contains(&y) && (40..260).contains(&x);
                let second = (108..116).contains(&y) && (40 + shift..260 + shift).contains(&x);
                let bridge = (98..108).contains(&y) && (146..154).contains(&x);
                first || second || bridge
            })
        };
        let config = at_two_micrometres(Default::default());
        let d = detect_graph(&scene(0), &config);
        assert_eq!(d.fibers.len(), 1, "{:?}", d.fibers);
        let fiber = &d.fibers[0];
        assert!(spans_columns_40_to_260(fiber), "{:?}", fiber.endpoints_px);
        assert!(
            fiber
                .endpoints_px
                .iter()
                .all(|e| (e[1] - 102.5).abs() < 3.0),
            "{:?}",
            fiber.endpoints_px
        );
        assert!(!fiber.flags.contains(&FiberFlag::Entangled));
        let width = fiber.measurements.as_ref().map(|m| m.mean_width_px);
        assert!(width.is_some_and(|w| (w - 26.0).abs() < 4.0), "{width:?}");
        // Two fibers that touch side by side but end 30 px apart are two fibers.
        let d = detect_graph(&scene(30), &config);
        assert_eq!(d.fibers.len(), 2, "{:?}", d.fibers);
        assert!(all_entangled(&d), "{:?}", d.fibers);
        // Without a scale no width tells walls from fibers.
        let unscaled = DetectorConfig {
            meters_per_pixel: None,
            ..config
        };
        assert_eq!(detect_graph(&scene(0), &unscaled).fibers.len(), 2);
    }

    #[test]
    fn a_broken_rim_around_a_lighter_droplet_is_no_fiber() {
        // At 2 µm/px: a ring 4 px wide (8 µm, thinner than a joining line) of radius 45 around
        // (100, 100), broken over 24 degrees so that it is an open strand, on ground `inside`
        // within it and 220 outside.
        let scene = |inside: u8| {
            let (w, h) = (200, 200);
            let pixels = (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f64 - 100.0, (i / w) as f64 - 100.0);
                    let r = x.hypot(y);
                    let in_gap = y.atan2(x).abs() < 12f64.to_radians();
                    if (r - 45.0).abs() < 2.0 && !in_gap {
                        60
                    } else if r < 45.0 {
                        inside
                    } else {
                        220
                    }
                })
                .collect();
            GrayImage::from_u8(w, h, pixels).unwrap()
        };
        let config = at_two_micrometres(Default::default());
        // A droplet is a lens, lighter than the background within its dark rim.
        let d = detect_graph(&scene(235), &config);
        assert!(d.fibers.is_empty(), "{:?}", d.fibers);
        // The same arc on even ground is a thin fiber curled nearly into a ring.
        let d = detect_graph(&scene(220), &config);
        assert_eq!(d.fibers.len(), 1, "{:?}", d.fibers);
        // Without a scale no strand is judged a line, by its ground or otherwise.
        let unscaled = DetectorConfig {
            meters_per_pixel: None,
            ..config
        };
        assert_eq!(detect_graph(&scene(235), &unscaled).fibers.len(), 1);
    }

    #[test]
    fn a_film_edge_from_border_to_border_is_no_fiber_and_a_fiber_cut_twice_is() {
        // At 2 µm/px: a dark strand 10 px wide (20 µm, wider than a joining line) from the top
        // edge to the bottom edge, on ground `left` beside it and 220 on its right, with noise
        // of +-2 levels (a deviation of about 1.2).
        let scene = |left: i32| {
            let (w, h) = (300, 200);
            let mut noise = crate::detector::test_noise::Lcg::new(11);
            let pixels = (0..w * h)
                .map(|i| {
                    let x = i % w;
                    let level = match x {
                        0..145 => left,
                        145..155 => 60,
                        _ => 220,
                    };
                    (level + noise.levels(2)).clamp(0, 255) as u8
                })
                .collect();
            GrayImage::from_u8(w, h, pixels).unwrap()
        };
        let config = at_two_micrometres(Default::default());
        // A film's edge: its wetter side 4 levels lighter.
        let d = detect_graph(&scene(224), &config);
        assert!(d.fibers.is_empty(), "{:?}", d.fibers);
        // The same strand on even ground is a fiber the border cuts at both ends.
        let d = detect_graph(&scene(220), &config);
        assert_eq!(d.fibers.len(), 1, "{:?}", d.fibers);
        assert_eq!(d.fibers[0].border_ends, Some([true, true]));
    }

    #[test]
    fn a_meniscus_line_through_a_droplet_is_still_a_line() {
        // At 2 µm/px: a fiber 20 px wide (40 µm) from x = 40 to x = 260, crossed at 76 degrees
        // by a line 7 px wide (14 µm) from the top edge to the bottom edge that runs through a
        // dark droplet 90 px across on its way down. Its mean width is the droplet's as much as
        // its own; most of it is as narrow as a line.
        let image = dark_lines_on_light_sized(300, 300, |x, y| {
            let fiber = (90..110).contains(&y) && (40..260).contains(&x);
            let line = (100 + y / 4..107 + y / 4).contains(&x);
            let droplet = (x as f64 - 157.0).hypot(y as f64 - 230.0) < 45.0;
            fiber || line || droplet
        });
        let d = detect_graph(&image, &at_two_micrometres(Default::default()));
        assert_one_untangled_fiber(&d, 40, 260);
    }

    /// A fiber along `lower_rows` (columns 30..270, transmittance `lower`) and another along
    /// `upper_columns` (transmittance `upper`) coming down from row 10 and ending at row `tip`;
    /// where they overlap the light through both is the product.
    fn fiber_ending_on_another(
        lower_rows: std::ops::Range<usize>,
        lower: f64,
        upper_columns: std::ops::Range<usize>,
        upper: f64,
        tip: usize,
    ) -> GrayImage {
        let (w, h) = (300, 200);
        let pixels = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let on_lower = lower_rows.contains(&y) && (30..270).contains(&x);
                let on_upper = upper_columns.contains(&x) && (10..tip).contains(&y);
                let lower = if on_lower { lower } else { 1.0 };
                let upper = if on_upper { upper } else { 1.0 };
                (220.0 * lower * upper) as u8
            })
            .collect();
        GrayImage::from_u8(w, h, pixels).unwrap()
    }

    /// The lower end of the fiber that comes down from the top of `image`, which must be
    /// flagged as one of a crossing.
    fn resting_end(image: &GrayImage) -> [f64; 2] {
        let config = DetectorConfig {
            method: Method::Graph,
            ..DetectorConfig::default()
        };
        let d = detect_graph(image, &config);
        let upper = d
            .fibers
            .iter()
            .find(|f| f.endpoints_px.iter().any(|e| e[1] < 20.0))
            .unwrap_or_else(|| panic!("{:?}", d.fibers));
        assert!(
            upper.flags.contains(&FiberFlag::Crossing),
            "{:?}",
            upper.flags
        );
        *upper
            .endpoints_px
            .iter()
            .max_by(|a, b| a[1].total_cmp(&b[1]))
            .unwrap()
    }

    #[test]
    fn a_fiber_ending_on_another_ends_where_their_overlap_does() {
        // A fiber 24 px wide (rows 130..154, transmittance 0.5) and a narrower one 16 px wide
        // (transmittance 0.6) ending on it. The thin fiber's skeleton runs on to the wide
        // one's centreline (row 142) whatever `tip` is.
        for tip in [134, 150] {
            let resting = resting_end(&fiber_ending_on_another(130..154, 0.5, 142..158, 0.6, tip));
            assert!(
                (resting[1] - (tip as f64 - 0.5)).abs() < 1.5 && (resting[0] - 149.5).abs() < 1.5,
                "tip {tip}: {resting:?}"
            );
        }
    }

    #[test]
    fn a_wide_fiber_ending_on_a_narrower_one_ends_where_it_does() {
        // A fiber 12 px wide (rows 134..146, transmittance 0.6) and a wider one 24 px wide
        // (transmittance 0.5) ending on it, or with its end standing out below it. The wide
        // fiber's skeleton bends into the narrow one's centreline (row 140) wherever its tip
        // is.
        for tip in [141, 155] {
            let resting = resting_end(&fiber_ending_on_another(134..146, 0.6, 138..162, 0.5, tip));
            assert!(
                (resting[1] - (tip as f64 - 0.5)).abs() < 1.5 && (resting[0] - 149.5).abs() < 1.5,
                "tip {tip}: {resting:?}"
            );
        }
    }

    #[test]
    fn bridging_a_cracked_loop_does_not_fill_the_background_it_closes() {
        // At 1 µm/px a fiber 15 px wide curled into a loop 120 px across, its tip fused to its
        // body and its other end running 90 px down, the loop cracked in two places: bridging
        // the cracks closes the loop, and the disk of background inside it, over 100 µm
        // across, is wider than any fiber could hold.
        let (w, h) = (200, 260);
        let mut pixels = vec![220u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f64 - 100.0, y as f64 - 100.0);
                let on_loop = (dx.hypot(dy) - 60.0).abs() <= 7.0;
                let cracked = dy.abs() < 1.0;
                let on_tail = dx.abs() <= 7.0 && (160..250).contains(&y);
                if (on_loop && !cracked) || on_tail {
                    pixels[y * w + x] = 50;
                }
            }
        }
        let image = GrayImage::from_u8(w, h, pixels).unwrap();
        let config = DetectorConfig {
            method: Method::Graph,
            meters_per_pixel: Some(1e-6),
            graph: crate::detector::GraphParams {
                min_fiber_length_um: 0.0,
                ..Default::default()
            },
            ..DetectorConfig::default()
        };
        let d = detect_graph(&image, &config);
        assert_eq!(d.fibers.len(), 1, "the cracks are bridged: {:?}", d.fibers);
        let m = d.fibers[0]
            .measurements
            .as_ref()
            .expect("graph measurements");
        assert!(
            d.fibers[0].pixel_count < 8000,
            "a loop, not a disk: {}",
            d.fibers[0].pixel_count
        );
        assert!(m.mean_width_px < 20.0, "{}", m.mean_width_px);
    }

    #[test]
    fn a_hollow_fiber_with_a_lumen_as_light_as_the_background_is_one_fiber() {
        // At 2 µm/px: a tube from x = 40 to x = 260, 12 px (24 µm) across, its walls 3 px
        // (6 µm) thick round a lumen of background, closed by a solid cap 6 px long at the left
        // and open at the right, so the lumen is no hole. Each wall alone is thinner than a
        // line; the lumen's shade says nothing.
        let image = dark_lines_on_light(|x, y| {
            let tube = (94..106).contains(&y) && (40..260).contains(&x);
            let lumen = (97..103).contains(&y) && (46..260).contains(&x);
            tube && !lumen
        });
        let d = detect_graph(&image, &at_two_micrometres(Default::default()));
        assert_eq!(d.fibers.len(), 1, "{:?}", d.fibers);
        let fiber = &d.fibers[0];
        assert!(spans_columns_40_to_260(fiber), "{:?}", fiber.endpoints_px);
        let width = fiber.measurements.as_ref().expect("graph").mean_width_px;
        assert!(width > 10.0, "{width}");
    }

    #[test]
    fn a_closed_ring_is_not_reported_as_a_fiber() {
        // A droplet's rim, 8 px wide and 100 px across, at 2 µm/px: it has no end, so it is
        // not a fiber; the same ring opened by a gap is one.
        let rim = |gap: f64| {
            move |x: usize, y: usize| {
                let (dx, dy) = (x as f64 - 100.0, y as f64 - 100.0);
                (dx.hypot(dy) - 50.0).abs() <= 4.0 && !(dy.abs() < gap && dx > 0.0)
            }
        };
        let config = at_two_micrometres(Default::default());
        let closed = detect_graph(&dark_lines_on_light(rim(0.0)), &config);
        assert!(closed.fibers.is_empty(), "{:?}", closed.fibers);
        let open = detect_graph(&dark_lines_on_light(rim(15.0)), &config);
        assert_eq!(open.fibers.len(), 1, "{:?}", open.fibers);
    }

    /// A `side` x `side` image of two fibers 10 px wide crossing at its middle, from 20 px in
    /// from one edge to 20 px in from the other, and a rim `2 half_rim` px wide of `radius`
    /// round `centre`.
    fn crossing_under_a_rim(
        side: usize,
        centre: [f64; 2],
        radius: f64,
        half_rim: f64,
    ) -> GrayImage {
        let (band, span) = (side / 2 - 5..side / 2 + 5, 20..side - 20);
        dark_lines_on_light_sized(side, side, |x, y| {
            let rim =
                ((x as f64 - centre[0]).hypot(y as f64 - centre[1]) - radius).abs() <= half_rim;
            let across = band.contains(&y) && span.contains(&x);
            let down = band.contains(&x) && span.contains(&y);
            rim || across || down
        })
    }

    #[test]
    fn a_ring_lying_on_two_crossing_fibers_leaves_the_two_fibers() {
        // At 2 µm/px: two fibers 10 px wide crossing at the middle of a ring 8 px wide and
        // 200 px across, which each crosses twice. The ring's arcs are paired through every
        // crossing, so no walk from an end reaches them; they are a closed strand, not a
        // reason to give up on the crossing.
        let image = crossing_under_a_rim(360, [180.0, 180.0], 100.0, 4.0);
        let d = detect_graph(&image, &at_two_micrometres(Default::default()));
        assert_eq!(d.fibers.len(), 2, "{:?}", d.fibers);
        for fiber in &d.fibers {
            assert_eq!(fiber.endpoints_px.len(), 2, "{fiber:?}");
            let (a, b) = (fiber.endpoints_px[0], fiber.endpoints_px[1]);
            let span = (a[0] - b[0]).abs().max((a[1] - b[1]).abs());
            assert!(span > 315.0, "{:?}", fiber.endpoints_px);
            assert!(
                fiber.flags.contains(&FiberFlag::Crossing),
                "{:?}",
                fiber.flags
            );
        }
    }

    #[test]
    fn fibers_crossing_on_a_small_rim_are_still_a_crossing() {
        // At 4 µm/px: two fibers 10 px wide crossing where a droplet's rim 6 px wide and 50 px
        // across lies on them, off centre. The rim's arcs are short enough to merge the
        // junctions round it into one, so each fiber's centreline steps straight across the
        // rim, and the two meet only inside those steps.
        let image = crossing_under_a_rim(300, [160.0, 155.0], 25.0, 3.0);
        let config = DetectorConfig {
            meters_per_pixel: Some(4e-6),
            ..at_two_micrometres(Default::default())
        };
        let d = detect_graph(&image, &config);
        assert_eq!(d.fibers.len(), 2, "{:?}", d.fibers);
        assert!(
            all_entangled(&d),
            "{:?}",
            d.fibers.iter().map(|f| &f.flags).collect::<Vec<_>>()
        );
    }

    #[test]
    fn fines_under_the_minimum_length_are_dropped_only_with_a_scale() {
        let image = straight_fiber();
        let at = |meters_per_pixel| DetectorConfig {
            method: Method::Graph,
            meters_per_pixel,
            ..DetectorConfig::default()
        };
        // No scale: nothing is dropped. 4 µm/px: 200 µm is 50 px, the fiber stays.
        assert_eq!(detect_graph(&image, &at(None)).fibers.len(), 1);
        assert_eq!(detect_graph(&image, &at(Some(4e-6))).fibers.len(), 1);
        // 1 µm/px: the fiber is about 80 µm long, a fine.
        assert!(detect_graph(&image, &at(Some(1e-6))).fibers.is_empty());
    }

    #[test]
    fn micrometer_grasp_settings_follow_the_scale() {
        let image = straight_fiber();
        let config = DetectorConfig {
            method: Method::Graph,
            meters_per_pixel: Some(2e-6),
            graph: crate::detector::GraphParams {
                grasp_offset_um: 30.0, // 15 px
                min_fiber_length_um: 0.0,
                ..Default::default()
            },
            ..DetectorConfig::default()
        };
        let fiber = &detect_graph(&image, &config).fibers[0];
        let grasp = fiber.grasp_points.unwrap();
        for (end, g) in fiber.endpoints_px.iter().zip(grasp) {
            let d =
                ((end[0] - g.position_px[0]).powi(2) + (end[1] - g.position_px[1]).powi(2)).sqrt();
            assert!((d - 15.0).abs() < 1.5, "{end:?} -> {:?}", g.position_px);
        }
    }
}
