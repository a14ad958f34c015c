//! The skeleton-graph end detector: ends by the longest geodesic path of the spur-pruned
//! skeleton graph, tip extension, entanglement, grasp points and fiber measurements; beyond the
//! paper (issue 6). [`analyse_component`] runs it on one connected component.

pub mod box_blur;
pub mod bridge;
pub mod detect;
pub mod distance;
pub mod edge;
pub mod entangle;
pub mod faint_tip;
pub mod geodesic;
pub mod glare;
pub mod glints;
pub mod holes;
pub mod hysteresis;
pub mod lines;
pub mod lumen;
pub mod measure;
pub mod overlap_tip;
pub mod prune;
pub mod segment;
pub mod skeleton_graph;
pub mod tight_mask;
pub mod tip;
pub mod walls;

use crate::detector::pca::PrincipalAxes;
use crate::detector::{
    BoundingBox, Fiber, FiberFlag, FiberMeasurements, GraphParams, GraspPoint, Mask,
};
use distance::DistanceMap;
use faint_tip::GreyLevels;
use geodesic::GeodesicPath;
use skeleton_graph::SkeletonGraph;

/// One fiber found by the graph method in a component (a component holding a resolved crossing
/// gives several).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GraphFiber {
    /// The two ends, `[x, y]` image pixels, extended to the mask edge.
    pub ends_px: [[f64; 2]; 2],
    /// The centreline's end pixels before extension, image pixels.
    pub skeleton_ends_px: [[usize; 2]; 2],
    /// Centreline pixels from `ends_px[0]` to `ends_px[1]`, image pixels.
    pub centreline_px: Vec<[usize; 2]>,
    /// `Entangled`, `Crossing`, `SingleEndpoint`, `TouchesBorder`, `BorderEnd`, as they apply.
    pub flags: Vec<FiberFlag>,
    /// Which of `ends_px` lie on the image border (the fiber is cut there).
    pub border_ends: [bool; 2],
    /// Grasp point near each of `ends_px`, same order.
    pub grasp_points: [GraspPoint; 2],
    /// Whether each grasp point's clearance circle is free and in the image and the fiber long
    /// enough: its graspability before the rules for entangled fibers and border ends.
    pub grasp_clear: [bool; 2],
    pub measurements: FiberMeasurements,
    /// Skeleton end points of the component before pruning (image pixels), the candidates.
    pub candidates_px: Vec<[usize; 2]>,
    /// The centreline is a closed ring: the pruned skeleton has no end point, and both
    /// `ends_px` are the same pixel of it.
    pub closed: bool,
}

impl GraphFiber {
    /// Whether both ends lie on the image border: the strand has no end in the frame.
    pub fn runs_border_to_border(&self) -> bool {
        self.border_ends == [true, true]
    }

    /// Takes this fiber out of the tangle its component made: the component's other strands,
    /// `beside`, are no fibers (lines, fines), so it is an isolated fiber. Its grasp points are
    /// judged as an isolated fiber's, with `beside` as objects the clearance circle of
    /// `clearance_radius` px must keep clear of: the circle leaves out the fiber's own
    /// component, which they are part of.
    pub fn untangle(&mut self, beside: &[&GraphFiber], clearance_radius: f64) {
        self.flags
            .retain(|f| !matches!(f, FiberFlag::Entangled | FiberFlag::Crossing));
        self.judge_grasps(|g| {
            beside.iter().any(|other| {
                let reach = clearance_radius + 0.5 * other.measurements.mean_width_px;
                other.centreline_px.iter().any(|p| {
                    let (dx, dy) = (
                        p[0] as f64 - g.position_px[0],
                        p[1] as f64 - g.position_px[1],
                    );
                    dx.hypot(dy) <= reach
                })
            })
        });
    }

    /// Sets each grasp point's graspability: a clear circle (`grasp_clear`), nothing else in it
    /// (`blocked` says otherwise), the fiber not entangled and that end not cut by the border.
    fn judge_grasps(&mut self, blocked: impl Fn(&GraspPoint) -> bool) {
        let entangled = self.flags.contains(&FiberFlag::Entangled);
        for ((g, &clear), &at_border) in self
            .grasp_points
            .iter_mut()
            .zip(&self.grasp_clear)
            .zip(&self.border_ends)
        {
            g.graspable = clear && !entangled && !at_border && !blocked(g);
        }
    }

    /// Writes this result into a fiber the paper pipeline described (pixel count, major axis,
    /// box stay): ends, candidates, centreline, flags (merged), border ends, grasp points and
    /// measurements.
    pub fn apply_to(&self, fiber: &mut Fiber) {
        fiber.endpoints_px = self.ends_px.to_vec();
        fiber.candidates_px = self.candidates_px.clone();
        fiber.skeleton_px = self.centreline_px.clone();
        fiber.skeleton_length = self.centreline_px.len();
        fiber.flags.retain(|f| *f != FiberFlag::SingleEndpoint);
        fiber.flags.extend(self.flags.iter().copied());
        fiber.flags.sort();
        fiber.flags.dedup();
        fiber.border_ends = Some(self.border_ends);
        fiber.grasp_points = Some(self.grasp_points);
        fiber.measurements = Some(self.measurements.clone());
    }
}

/// Copies the part of `mask` inside `bbox` for which `keep(x, y)` holds (image coordinates);
/// with a label image, `keep` selects one component.
///
/// ```
/// use fiber_ends::detector::{BoundingBox, Mask};
/// use fiber_ends::detector::graph::crop_where;
/// let m = Mask::from_ascii(&["#..#", ".##.", "#..#"]);
/// let bbox = BoundingBox { x: 1, y: 0, width: 3, height: 2 };
/// let c = crop_where(&m, &bbox, |x, _| x < 3);
/// assert_eq!(c, Mask::from_ascii(&["...", "##."]));
/// ```
pub fn crop_where(mask: &Mask, bbox: &BoundingBox, keep: impl Fn(usize, usize) -> bool) -> Mask {
    let mut out = Mask::new(bbox.width, bbox.height);
    let columns = bbox.x.min(mask.width)..(bbox.x + bbox.width).min(mask.width);
    let rows = bbox.y.min(mask.height)..(bbox.y + bbox.height).min(mask.height);
    for (y, iy) in rows.enumerate() {
        let source = &mask.data[iy * mask.width..][columns.clone()];
        let target = &mut out.data[y * bbox.width..][..source.len()];
        for ((t, &s), ix) in target.iter_mut().zip(source).zip(columns.clone()) {
            *t = s && keep(ix, iy);
        }
    }
    out
}

/// `mask` with a one-pixel frame of background, so every distance and edge in the crop is the
/// component's own and not an artefact of where the crop was cut.
fn padded(mask: &Mask) -> Mask {
    let mut out = Mask::new(mask.width + 2, mask.height + 2);
    for (y, row) in mask.data.chunks_exact(mask.width.max(1)).enumerate() {
        out.data[(y + 1) * out.width + 1..][..mask.width].copy_from_slice(row);
    }
    out
}

/// What lies around a component: every object of the image (for clearances, the border and
/// where a faint tip meets another object) and, when known, the grey levels faint tips are
/// followed in.
#[derive(Clone, Copy)]
struct Surroundings<'a> {
    all_objects: &'a Mask,
    grey: Option<&'a GreyLevels<'a>>,
    /// The other fibers of a resolved crossing, which this one's junction ends rest on.
    others: &'a [&'a Trace],
}

/// A centreline to report: pixels of the padded crop, whether each end stops at a junction
/// (on another fiber) and so is not extended, and the fiber's width (the median mask width
/// along it), px.
struct Trace {
    pixels: Vec<[usize; 2]>,
    ends_at_junction: [bool; 2],
    closed: bool,
    width: f64,
}

impl Trace {
    fn new(
        pixels: Vec<[usize; 2]>,
        ends_at_junction: [bool; 2],
        closed: bool,
        distance: &DistanceMap,
    ) -> Trace {
        let widths = pixels
            .iter()
            .map(|p| distance.width_at(p[0], p[1]))
            .collect();
        Trace {
            width: upper_median(widths).unwrap_or(1.0),
            pixels,
            ends_at_junction,
            closed,
        }
    }
}

/// Runs the graph method on one connected component.
///
/// `component` is the hole-filled component, cropped to its bounding box (or any box holding
/// it); `skeleton` is the thinned image cropped to the same box (pixels outside the component
/// are ignored); the crop's pixel `(0, 0)` is image pixel `origin`. `all_objects` is the whole
/// image's object mask (every kept component), used for the grasp clearance and the image
/// border. Returns one fiber, or one per fiber of a resolved crossing; none for an empty
/// skeleton.
///
/// ```
/// use fiber_ends::detector::{GraphParams, Mask};
/// use fiber_ends::detector::graph::analyse_component;
/// // A U-shaped fiber 3 px wide, and its one-pixel centreline.
/// let fiber = Mask::from_ascii(&[
///     "###.....###",
///     "###.....###",
///     "###.....###",
///     "###.....###",
///     "###########",
///     "###########",
///     "###########",
/// ]);
/// let skeleton = Mask::from_ascii(&[
///     "...........",
///     ".#.......#.",
///     ".#.......#.",
///     ".#.......#.",
///     ".#.......#.",
///     "..#######..",
///     "...........",
/// ]);
/// let mut image = Mask::new(20, 20);
/// for y in 0..7 { for x in 0..11 { image.set(x + 4, y + 5, fiber.get(x, y)); } }
/// let params = GraphParams::default();
/// let fibers = analyse_component(&fiber, &skeleton, [4, 5], &image, None, &params);
/// assert_eq!(fibers.len(), 1);
/// // Both ends are the arm tips, extended to the top edge (y = 5 - 0.5), not the PCA extremes.
/// let [a, b] = fibers[0].ends_px;
/// assert!((a[1] - 4.5).abs() < 0.6 && (b[1] - 4.5).abs() < 0.6, "{a:?} {b:?}");
/// assert!((a[0] - 5.0).abs() < 0.6 && (b[0] - 13.0).abs() < 0.6, "{a:?} {b:?}");
/// ```
pub fn analyse_component(
    component: &Mask,
    skeleton: &Mask,
    origin: [usize; 2],
    all_objects: &Mask,
    grey: Option<&GreyLevels>,
    params: &GraphParams,
) -> Vec<GraphFiber> {
    let comp = padded(component);
    let mut skel = padded(skeleton);
    for (s, &c) in skel.data.iter_mut().zip(&comp.data) {
        *s &= c;
    }
    let offset = [origin[0] as f64 - 1.0, origin[1] as f64 - 1.0];
    let to_image = |p: [usize; 2]| [p[0] + origin[0] - 1, p[1] + origin[1] - 1];

    let candidates_px: Vec<[usize; 2]> = {
        let raw = SkeletonGraph::build(&skel);
        raw.nodes
            .iter()
            .filter(|n| n.kind == skeleton_graph::NodeKind::End)
            .map(|n| to_image(n.pixels[0]))
            .collect()
    };
    let distance = distance::euclidean_distance(&comp);
    let pruned = prune::prune(&skel, &distance, params);
    let graph = &pruned.graph;
    if graph.nodes.is_empty() {
        return Vec::new();
    }
    let verdict = entangle::assess(graph, &distance, component.count(), params);
    let traces: Vec<Trace> = match &verdict.strands {
        Some(strands) => strands
            .iter()
            .map(|st| {
                let path = geodesic::from_branches(
                    graph,
                    st.start_node,
                    st.end_node,
                    st.walk.clone(),
                    false,
                );
                Trace::new(path.pixels, st.ends_at_junction, st.closed, &distance)
            })
            .collect(),
        None => match geodesic::longest_geodesic(graph) {
            Some(GeodesicPath { pixels, closed, .. }) => {
                vec![Trace::new(pixels, [false, false], closed, &distance)]
            }
            None => return Vec::new(),
        },
    };

    let touches_border = component_touches_border(component, origin, all_objects);
    let own = |x: usize, y: usize| {
        x >= origin[0]
            && y >= origin[1]
            && x - origin[0] < component.width
            && y - origin[1] < component.height
            && component.get(x - origin[0], y - origin[1])
    };
    let single_endpoint = graph.end_count() < 2;
    traces
        .iter()
        .enumerate()
        .map(|(index, trace)| {
            let others: Vec<&Trace> = traces
                .iter()
                .enumerate()
                .filter(|&(i, _)| i != index)
                .map(|(_, other)| other)
                .collect();
            let surroundings = Surroundings {
                all_objects,
                grey,
                others: &others,
            };
            let fiber = describe(trace, &comp, &distance, offset, surroundings, &own, params);
            let mut flags = Vec::new();
            if verdict.entangled() {
                flags.push(FiberFlag::Entangled);
            }
            if verdict.strands.is_some() {
                flags.push(FiberFlag::Crossing);
            }
            if single_endpoint && verdict.strands.is_none() {
                flags.push(FiberFlag::SingleEndpoint);
            }
            if touches_border {
                flags.push(FiberFlag::TouchesBorder);
            }
            let mut fiber = fiber;
            if fiber.border_ends.contains(&true) {
                flags.push(FiberFlag::BorderEnd);
            }
            flags.sort();
            fiber.flags = flags;
            fiber.judge_grasps(|_| false);
            fiber.candidates_px = candidates_px.clone();
            fiber.skeleton_ends_px = [
                to_image(trace.pixels[0]),
                to_image(*trace.pixels.last().unwrap_or(&trace.pixels[0])),
            ];
            fiber
        })
        .collect()
}

fn component_touches_border(component: &Mask, origin: [usize; 2], image: &Mask) -> bool {
    (0..component.height).any(|y| {
        (0..component.width).any(|x| {
            component.get(x, y)
                && (origin[0] + x == 0
                    || origin[1] + y == 0
                    || origin[0] + x + 1 == image.width
                    || origin[1] + y + 1 == image.height)
        })
    })
}

/// Indices of the first and last centreline pixel kept once `trim` of arc length is taken off
/// each free end (not a closed ring, not an end on a junction). A centreline too short to lose
/// that much and keep a few pixels is kept whole.
fn trimmed_range(
    pixels: &[[usize; 2]],
    trim: f64,
    closed: bool,
    ends_at_junction: [bool; 2],
) -> (usize, usize) {
    let last = pixels.len().saturating_sub(1);
    if closed || trim <= 0.0 {
        return (0, last);
    }
    let total = skeleton_graph::path_length(pixels);
    if total < 2.0 * trim + 4.0 {
        return (0, last);
    }
    let cut = |order: &mut dyn Iterator<Item = usize>| {
        let mut arc = 0.0;
        let mut previous: Option<usize> = None;
        for i in order {
            if let Some(p) = previous {
                arc += skeleton_graph::path_length(&[pixels[p], pixels[i]]);
            }
            if arc >= trim {
                return i;
            }
            previous = Some(i);
        }
        0
    };
    let lo = if ends_at_junction[0] {
        0
    } else {
        cut(&mut (0..=last))
    };
    let hi = if ends_at_junction[1] {
        last
    } else {
        cut(&mut (0..=last).rev())
    };
    if lo < hi {
        (lo, hi)
    } else {
        (0, last)
    }
}

/// Consecutive centreline pixels at least the body width that mark the fiber's body.
const BODY_RUN: usize = 3;
/// Median width, in fiber widths, under which a thin run at a free end of the centreline is a
/// fibril tail; a tapered tip's thin part is wider (its width falls off like a power of the
/// distance to the tip, about 0.4 widths in the middle of the part under 0.6).
const FIBRIL_MEDIAN_WIDTHS: f64 = 0.3;
/// Median width, in fiber widths, under which a thin end run that turns off the fiber's axis
/// (by more than [`FIBRIL_TURN_DEG`]) is a fibril tail: a tapered tip continues the axis, while
/// a fibril pulled out of a tip leaves it at an angle, and blur makes it look wider than it is.
const BENT_FIBRIL_MEDIAN_WIDTHS: f64 = 0.5;
/// Median width, in pixels, above which an end run is no fibril tail whatever the fiber's width:
/// fibrils are a few micrometres thick and show as strands 1-3 px wide in the mask (blur widens
/// them a little), while the narrow part of a wide fiber's long tapered tip is wider than that.
const MAX_FIBRIL_PX: f64 = 5.0;
/// Turn, in degrees, between a thin end run and the fiber's body before it, past which the run
/// has left the fiber's axis.
const FIBRIL_TURN_DEG: f64 = 30.0;

/// How thin an end run must be, in pixels, to be taken for a fibril tail.
#[derive(Clone, Copy, Debug)]
struct FibrilWidths {
    /// Width the body has ([`BODY_RUN`] pixels in a row at least this wide).
    body: f64,
    /// A run of this median width or less is a fibril.
    fibril: f64,
    /// A run of this median width or less is a fibril when it turns off the axis.
    bent_fibril: f64,
    /// Length of body, from the run inward, that gives the fiber's axis.
    axis_px: f64,
}

impl FibrilWidths {
    /// The rule for a fiber `width` pixels wide.
    fn of_fiber(width: f64, params: &GraphParams) -> FibrilWidths {
        FibrilWidths {
            body: params.fibril_width_ratio * width,
            fibril: (FIBRIL_MEDIAN_WIDTHS * width).min(MAX_FIBRIL_PX),
            bent_fibril: (BENT_FIBRIL_MEDIAN_WIDTHS * width).min(MAX_FIBRIL_PX),
            axis_px: width,
        }
    }
}

/// Indices of the first and last centreline pixel once a fibril tail the centreline runs out
/// along is taken off each free end: the pixels before the first [`BODY_RUN`] pixels in a row
/// at least `rule.body` wide, when their median width is at most `rule.fibril`, or at most
/// `rule.bent_fibril` and the run turns off the axis; otherwise its outer pixels, when at least
/// [`BODY_RUN`] and a fiber width (`rule.axis_px`) of them are at most `rule.fibril` wide.
/// Pruning removes tails that branch off a
/// fiber; a tail growing out of the corner of a blunt tip continues the corner's prong with no
/// junction between them and carries the centreline out along it instead. Taken back to the
/// body, the end is then carried to the real tip by tip extension.
fn fibril_free_range(
    pixels: &[[usize; 2]],
    widths: &[f64],
    rule: FibrilWidths,
    closed: bool,
    ends_at_junction: [bool; 2],
) -> (usize, usize) {
    let last = widths.len().saturating_sub(1);
    if closed {
        return (0, last);
    }
    let turns_off_axis = |end: usize, body: usize, inner: usize| {
        let towards = |from: usize, to: usize| {
            [
                pixels[to][0] as f64 - pixels[from][0] as f64,
                pixels[to][1] as f64 - pixels[from][1] as f64,
            ]
        };
        let (run, axis) = (towards(body, end), towards(inner, body));
        let lengths = run[0].hypot(run[1]) * axis[0].hypot(axis[1]);
        lengths > 0.0
            && run[0] * axis[0] + run[1] * axis[1] < FIBRIL_TURN_DEG.to_radians().cos() * lengths
    };
    let axis_steps = rule.axis_px.ceil().max(1.0) as usize;
    let tail_length = |order: &[usize]| -> Option<usize> {
        let mut run = 0;
        let mut thin = Vec::new();
        for (k, &i) in order.iter().enumerate() {
            run = if widths[i] >= rule.body { run + 1 } else { 0 };
            if run == BODY_RUN {
                let tail = k + 1 - BODY_RUN;
                thin.truncate(tail);
                if tail < BODY_RUN {
                    return Some(0);
                }
                // A tapered tip with a fibril out of its point: the run as a whole is as wide
                // as a taper, but its outer pixels are as thin as a fibril, for longer than a
                // taper's point stays that thin (under a width).
                let outer = thin.iter().take_while(|&&w| w <= rule.fibril).count();
                thin.sort_by(f64::total_cmp);
                let median = thin[thin.len() / 2];
                let inner = order[(tail + axis_steps).min(order.len() - 1)];
                let fibril = median <= rule.fibril
                    || (median <= rule.bent_fibril && turns_off_axis(order[0], order[tail], inner));
                return Some(if fibril {
                    tail
                } else if outer >= BODY_RUN && outer as f64 >= rule.axis_px {
                    outer
                } else {
                    0
                });
            }
            thin.push(widths[i]);
        }
        None
    };
    let forward: Vec<usize> = (0..=last).collect();
    let backward: Vec<usize> = (0..=last).rev().collect();
    let lo = if ends_at_junction[0] {
        Some(0)
    } else {
        tail_length(&forward)
    };
    let back = if ends_at_junction[1] {
        Some(0)
    } else {
        tail_length(&backward)
    };
    match (lo, back) {
        (Some(lo), Some(back)) if lo + back + BODY_RUN < last => (lo, last - back),
        _ => (0, last),
    }
}

/// What the walk of a strand's end at a junction needs: the grey levels, the padded crop's
/// component and its distance map, the crop's offset in the image, and the crossing's other
/// fibers.
struct JunctionScene<'a> {
    grey: &'a GreyLevels<'a>,
    comp: &'a Mask,
    distance: &'a DistanceMap,
    offset: [f64; 2],
    others: &'a [&'a Trace],
}

/// Where a strand ending at a junction rests on the other fiber ([`overlap_tip`]), in the
/// crop's coordinates; `inward` runs from the junction inwards, `widths` are the mask widths
/// along it, `fit` is the arc length the tangent is fitted over.
fn resting_tip(
    scene: &JunctionScene,
    inward: &[[usize; 2]],
    widths: &[f64],
    strand_width: f64,
    fit: f64,
) -> Option<[f64; 2]> {
    let offset = scene.offset;
    let shift = |p: [usize; 2]| [p[0] as f64 + offset[0], p[1] as f64 + offset[1]];
    let in_image: Vec<[f64; 2]> = inward.iter().map(|&p| shift(p)).collect();
    let Some(leaves) = overlap_tip::leaves_band(widths, strand_width) else {
        return wide_resting_tip(scene, inward, strand_width, fit);
    };
    // The skeleton bends towards the junction while it crosses the other fiber's edge; the
    // strand's axis is taken a width further in.
    let leaves = (leaves + strand_width.ceil() as usize).min(inward.len().saturating_sub(1));
    let tangent = tip::end_tangent(&inward[leaves..], fit)?;
    let ([jx, jy], [ix, iy], start) = (inward[0], in_image[0], in_image[leaves]);
    let max_px = (ix - start[0]).hypot(iy - start[1]) + 2.0 * scene.distance.width_at(jx, jy);
    let end = overlap_tip::JunctionEnd {
        inward: &in_image,
        mask_widths: widths,
        strand_width,
        tangent,
    };
    let in_mask = |x: f64, y: f64| tip::bilinear(scene.comp, x - offset[0], y - offset[1]) >= 0.5;
    let found = overlap_tip::overlap_tip(scene.grey, &end, leaves, &in_mask, max_px)?;
    Some([found[0] - offset[0], found[1] - offset[1]])
}

/// Where a strand ending at a junction, and as wide as anything there, rests on the narrower
/// fiber its skeleton bent into ([`overlap_tip::wide_strand_tip`]), in the crop's coordinates;
/// `inward` runs from the junction inwards.
fn wide_resting_tip(
    scene: &JunctionScene,
    inward: &[[usize; 2]],
    strand_width: f64,
    fit: f64,
) -> Option<[f64; 2]> {
    let (grey, offset) = (scene.grey, scene.offset);
    let shift = |p: [f64; 2]| [p[0] + offset[0], p[1] + offset[1]];
    let as_f64 = |p: [usize; 2]| [p[0] as f64, p[1] as f64];
    let apart = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    // The skeleton bends into the other fiber's centreline over about a strand width; the
    // strand's axis is taken beyond the bend.
    let axis_from = (strand_width.ceil() as usize).min(inward.len().checked_sub(1)?);
    let tangent = tip::end_tangent(&inward[axis_from..], fit)?;
    let (junction, start) = (as_f64(inward[0]), as_f64(inward[axis_from]));
    let reach = apart(start, junction) + 2.0 * strand_width;
    // The other fibers' centrelines bend towards the junction inside the strand's corridor too;
    // their bands are the lines fitted to their pixels beside it.
    let mut beside: Vec<[usize; 2]> = Vec::new();
    let mut bands: Vec<(PrincipalAxes, f64)> = Vec::new();
    for other in scene.others {
        let near: Vec<[usize; 2]> = other
            .pixels
            .iter()
            .copied()
            .filter(|&p| {
                apart(as_f64(p), junction) <= 2.0 * strand_width
                    && overlap_tip::clear_of_strand(as_f64(p), start, tangent, strand_width)
            })
            .collect();
        if near.len() >= 3 {
            if let Some(line) = PrincipalAxes::of_pixels(&near) {
                bands.push((line, 0.5 * other.width));
            }
            beside.extend(near);
        }
    }
    let intensity = |p: [usize; 2]| {
        let [x, y] = shift(as_f64(p));
        grey.intensity(x, y)
    };
    let levels: Vec<f64> = beside.iter().filter_map(|&p| intensity(p)).collect();
    if levels.len() < 3 {
        return None;
    }
    let level = upper_median(levels)?;
    let body_end = (axis_from + (2.0 * strand_width).ceil() as usize).min(inward.len());
    let transmittance = upper_median(
        inward[axis_from..body_end]
            .iter()
            .filter_map(|&p| intensity(p))
            .map(|v| v / grey.background.max(1e-6))
            .collect(),
    )?;
    let in_band = |x: f64, y: f64| {
        let crop = [x - offset[0], y - offset[1]];
        bands
            .iter()
            .any(|(line, half_width)| line.project(crop)[1].abs() <= *half_width)
    };
    let host = overlap_tip::Host {
        contains: &in_band,
        level,
    };
    let in_mask = |x: f64, y: f64| tip::bilinear(scene.comp, x - offset[0], y - offset[1]) >= 0.5;
    let found = overlap_tip::wide_strand_tip(
        grey,
        shift(start),
        tangent,
        transmittance,
        &host,
        &in_mask,
        reach,
    )?;
    Some([found[0] - offset[0], found[1] - offset[1]])
}

/// The middle of `values` once sorted (the upper of the two middle ones for an even count):
/// a level that a few outlying samples do not move; `None` for no values.
pub(crate) fn upper_median(mut values: Vec<f64>) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied()
}

/// The longest cut face, in fiber widths, a border end is moved to the middle of: a fiber
/// crossing the border at under 15 degrees, whose face runs along the border for more than about
/// four widths, lies along the border rather than leaving through it.
const MAX_CUT_FACE_WIDTHS: f64 = 4.0;

/// Squared distance from `p` to the segment from `a` to `b`.
pub(crate) fn squared_distance_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let length2 = d[0] * d[0] + d[1] * d[1];
    let t = if length2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [a[0] + t * d[0] - p[0], a[1] + t * d[1] - p[1]];
    q[0] * q[0] + q[1] * q[1]
}

/// How far beyond its half width about the centreline a fiber's own mask still counts as the
/// fiber in a clearance circle, px: the mask's edge is ragged by a pixel or so, and the distance
/// map's width is measured to pixel centres.
pub const OWN_BAND_MARGIN_PX: f64 = 2.0;

/// Ends, measurements and grasp points of one centreline (flags are the caller's).
fn describe(
    trace: &Trace,
    comp: &Mask,
    distance: &DistanceMap,
    offset: [f64; 2],
    surroundings: Surroundings,
    own: &impl Fn(usize, usize) -> bool,
    params: &GraphParams,
) -> GraphFiber {
    let Surroundings {
        all_objects,
        grey,
        others,
    } = surroundings;
    let all_widths: Vec<f64> = trace
        .pixels
        .iter()
        .map(|p| distance.width_at(p[0], p[1]))
        .collect();
    let width = trace.width;
    // The last half width or so of a thinned end bends towards a corner of the tip: leave it out
    // of the tangent and extend from where the centreline is still on the fiber's axis.
    let trim = params.tip_trim_widths * width;
    let fibril_rule = FibrilWidths::of_fiber(width, params);
    let (body_lo, body_hi) = fibril_free_range(
        &trace.pixels,
        &all_widths,
        fibril_rule,
        trace.closed,
        trace.ends_at_junction,
    );
    let (lo, hi) = trimmed_range(
        &trace.pixels[body_lo..=body_hi],
        trim,
        trace.closed,
        trace.ends_at_junction,
    );
    let (lo, hi) = (body_lo + lo, body_lo + hi);
    let pixels = &trace.pixels[lo..=hi];
    let widths = &all_widths[lo..=hi];
    let fit = (params.tangent_fit_widths * width).max(3.0);
    let reach = params.max_tip_extension_widths * width + 2.0 + trim;
    let as_f64 = |p: [usize; 2]| [p[0] as f64, p[1] as f64];
    let frame = [all_objects.width, all_objects.height];
    // From the component's crop to image coordinates.
    let shift = |p: [f64; 2]| [p[0] + offset[0], p[1] + offset[1]];
    let in_view = |x: isize, y: isize| {
        let [ix, iy] = shift([x as f64, y as f64]);
        ix >= 0.0 && iy >= 0.0 && ix < frame[0] as f64 && iy < frame[1] as f64
    };
    let extend = |from_start: bool| -> [f64; 2] {
        let k = if from_start { 0 } else { 1 };
        let end = if from_start {
            pixels[0]
        } else {
            *pixels.last().unwrap_or(&pixels[0])
        };
        if trace.closed {
            return as_f64(end);
        }
        let inward: Vec<[usize; 2]> = if from_start {
            pixels.to_vec()
        } else {
            pixels.iter().rev().copied().collect()
        };
        if trace.ends_at_junction[k] {
            return grey
                .and_then(|grey| {
                    let inward_widths: Vec<f64> = if from_start {
                        widths.to_vec()
                    } else {
                        widths.iter().rev().copied().collect()
                    };
                    let scene = JunctionScene {
                        grey,
                        comp,
                        distance,
                        offset,
                        others,
                    };
                    resting_tip(&scene, &inward, &inward_widths, width, fit)
                })
                .unwrap_or(as_f64(end));
        }
        let at_mask_edge = tip::extend_tip(comp, &in_view, &inward, fit, reach, width);
        let at_edge = shift(at_mask_edge.tip);
        let found = match grey {
            Some(grey) if at_mask_edge.direction != [0.0, 0.0] => {
                let faint_reach = params.max_tip_extension_widths * width;
                let body = inward.iter().take(fit.ceil() as usize);
                let body_contrast = grey.median_contrast(body.map(|&p| shift(as_f64(p))));
                let is_own = |x: isize, y: isize| x >= 0 && y >= 0 && own(x as usize, y as usize);
                let is_other_object =
                    |x: isize, y: isize| all_objects.get_padded(x, y) && !is_own(x, y);
                let body_end = grey.continue_tip(
                    at_edge,
                    at_mask_edge.direction,
                    body_contrast,
                    faint_reach,
                    is_other_object,
                );
                if width >= faint_tip::TAIL_MIN_FIBER_WIDTH_PX {
                    let walked = (body_end[0] - at_edge[0]).hypot(body_end[1] - at_edge[1]);
                    grey.follow_tail(
                        body_end,
                        at_mask_edge.direction,
                        faint_reach - walked,
                        is_other_object,
                        is_own,
                    )
                } else {
                    body_end
                }
            }
            _ => at_edge,
        };
        let margin = params.border_margin_px;
        let end = tip::border_cut_centre(found, frame, margin, MAX_CUT_FACE_WIDTHS * width, own)
            .unwrap_or(found);
        [end[0] - offset[0], end[1] - offset[1]]
    };
    let (tip0, tip1) = (extend(true), extend(false));

    // Polyline in image coordinates: tip, centreline pixels, tip.
    let mut polyline: Vec<[f64; 2]> = Vec::with_capacity(pixels.len() + 2);
    let mut width_at: Vec<(usize, f64)> = Vec::with_capacity(pixels.len());
    let first = as_f64(pixels[0]);
    if tip0 != first {
        polyline.push(shift(tip0));
    }
    for (p, &w) in pixels.iter().zip(widths) {
        width_at.push((polyline.len(), w));
        polyline.push(shift(as_f64(*p)));
    }
    let last = as_f64(*pixels.last().unwrap_or(&pixels[0]));
    if tip1 != last {
        polyline.push(shift(tip1));
    }
    let ends_px = [shift(tip0), shift(tip1)];

    let at_border = |p: [f64; 2]| tip::near_frame_edge(p, frame, params.border_margin_px);
    let border_ends = if trace.closed {
        [false, false]
    } else {
        [at_border(ends_px[0]), at_border(ends_px[1])]
    };

    let measurements = measure::measure(
        &polyline,
        &width_at,
        params.kink_window_px,
        params.kink_angle_deg,
        params.width_profile_step_px,
    );
    let rules = measure::GraspRules {
        offset: params.grasp_offset_px,
        clearance_radius: params.clearance_radius_px,
        min_length: params.min_graspable_length_px,
    };
    let reversed: Vec<[f64; 2]> = polyline.iter().rev().copied().collect();
    // The fiber's own pixels near each end are its band about the centreline there, and its
    // fibrils, which the jaws close on with it; the rest of its component in a clearance circle
    // (a fine that pruning took off the skeleton, a loop of the fiber itself), anything wider
    // than a fibril, is in the jaws' way like any other object.
    let mut band_widths = vec![width; polyline.len()];
    for &(k, w) in &width_at {
        band_widths[k] = w;
    }
    let near_end = params.grasp_offset_px + params.clearance_radius_px + 2.0 * width;
    // Segments of the centreline from an end up to `near_end` along it, each with the squared
    // reach of the band about it.
    let band_near = |from_start: bool| -> Vec<([f64; 2], [f64; 2], f64)> {
        let order: Vec<usize> = if from_start {
            (0..polyline.len()).collect()
        } else {
            (0..polyline.len()).rev().collect()
        };
        let mut arc = 0.0;
        let mut band = Vec::new();
        for pair in order.windows(2) {
            let (a, b) = (polyline[pair[0]], polyline[pair[1]]);
            let reach = 0.5 * band_widths[pair[0]].max(band_widths[pair[1]]) + OWN_BAND_MARGIN_PX;
            band.push((a, b, reach * reach));
            arc += (b[0] - a[0]).hypot(b[1] - a[1]);
            if arc > near_end {
                break;
            }
        }
        if band.is_empty() {
            let reach = 0.5 * width + OWN_BAND_MARGIN_PX;
            band.push((polyline[0], polyline[0], reach * reach));
        }
        band
    };
    let widest_fibril = fibril_rule.bent_fibril;
    let in_band = |band: &[([f64; 2], [f64; 2], f64)], x: usize, y: usize| {
        let p = [x as f64, y as f64];
        let fibril = || {
            let (cx, cy) = (p[0] - offset[0], p[1] - offset[1]);
            cx >= 0.0 && cy >= 0.0 && distance.width_at(cx as usize, cy as usize) <= widest_fibril
        };
        own(x, y)
            && (band
                .iter()
                .any(|&(a, b, reach2)| squared_distance_to_segment(p, a, b) <= reach2)
                || fibril())
    };
    let (start_band, end_band) = (band_near(true), band_near(false));
    let grasp_points = [
        measure::grasp_point(
            &polyline,
            all_objects,
            |x, y| in_band(&start_band, x, y),
            rules,
            !trace.closed,
        ),
        measure::grasp_point(
            &reversed,
            all_objects,
            |x, y| in_band(&end_band, x, y),
            rules,
            !trace.closed,
        ),
    ];
    let to_image = |p: [usize; 2]| {
        [
            (p[0] as f64 + offset[0]) as usize,
            (p[1] as f64 + offset[1]) as usize,
        ]
    };
    GraphFiber {
        ends_px,
        skeleton_ends_px: [[0, 0], [0, 0]],
        centreline_px: pixels.iter().map(|&p| to_image(p)).collect(),
        flags: Vec::new(),
        border_ends,
        grasp_clear: grasp_points.each_ref().map(|g| g.graspable),
        grasp_points,
        measurements,
        candidates_px: Vec::new(),
        closed: trace.closed,
    }
}

#[cfg(test)]
mod tests;
