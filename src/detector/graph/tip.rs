//! Tip extension: thinning stops about one fiber radius short of the physical tip, so each end
//! of the centreline is carried along its local tangent to the edge of the fiber's mask, at
//! sub-pixel precision; beyond the paper (issue 6, "Ends": tip extension).

use crate::detector::Mask;

/// Where an end of the centreline was carried to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TipExtension {
    /// The fiber's end on the edge of its mask, `[x, y]` in the mask's pixel coordinates.
    pub tip: [f64; 2],
    /// Unit tangent pointing out of the fiber at this end; `[0, 0]` when the centreline is too
    /// short to have a direction (then `tip` is the end pixel itself).
    pub direction: [f64; 2],
    /// Distance from the centreline's end pixel to `tip`.
    pub extension: f64,
}

/// The mask as a continuous function: bilinear interpolation of 0/1 between pixel centres,
/// background outside. Its 0.5 level runs half a pixel outside the last foreground centres, on
/// the pixel edges, which is where a fiber's boundary is between a foreground and a background
/// pixel.
pub fn bilinear(mask: &Mask, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (xi, yi) = (x0 as isize, y0 as isize);
    let v = |dx: isize, dy: isize| f64::from(u8::from(mask.get_padded(xi + dx, yi + dy)));
    (1.0 - fy) * ((1.0 - fx) * v(0, 0) + fx * v(1, 0)) + fy * ((1.0 - fx) * v(0, 1) + fx * v(1, 1))
}

/// Principal axis of `points`, oriented from their mean towards `points[0]`.
fn outward_axis(points: &[[f64; 2]]) -> Option<[f64; 2]> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points
        .iter()
        .fold([0.0, 0.0], |m, p| [m[0] + p[0] / n, m[1] + p[1] / n]);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p[0] - mean[0], p[1] - mean[1]);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    // Principal axis of the 2x2 scatter matrix.
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let axis = [angle.cos(), angle.sin()];
    let outward = [points[0][0] - mean[0], points[0][1] - mean[1]];
    Some(if axis[0] * outward[0] + axis[1] * outward[1] < 0.0 {
        [-axis[0], -axis[1]]
    } else {
        axis
    })
}

/// The centreline's direction at its first pixel, pointing outwards, and its curvature there
/// (radians per pixel, positive when turning towards +angle as it runs outwards).
///
/// Straight: the principal axis of the pixels within `fit_length` (arc length) of
/// `centreline[0]`. Curved: the pixels within twice that are split in two halves; each half's
/// principal axis is the direction at its middle, their difference over the distance between
/// the middles is the curvature, and the end's direction is the outer half's turned on by the
/// curvature over the quarter stretch left to the end (exact on a circle; a line fit alone
/// gives the direction half the stretch back and points a curled end off the fiber). The
/// curved estimate is used only when the halves differ by more than the pixel staircase alone
/// can make them (1.5 atan(1 / half length)). `None` when there are fewer than two pixels.
pub fn end_direction(centreline: &[[usize; 2]], fit_length: f64) -> Option<([f64; 2], f64)> {
    let mut points: Vec<[f64; 2]> = vec![to_f64(*centreline.first()?)];
    let mut arcs = vec![0.0];
    let mut arc = 0.0;
    let long = 2.0 * fit_length;
    for w in centreline.windows(2) {
        let (a, b) = (to_f64(w[0]), to_f64(w[1]));
        arc += ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        if arc > long && points.len() >= 2 {
            break;
        }
        points.push(b);
        arcs.push(arc);
    }
    let near = arcs.partition_point(|&a| a <= fit_length).max(2);
    let straight = outward_axis(&points[..near.min(points.len())])?;
    let length = *arcs.last().unwrap_or(&0.0);
    let half = arcs.partition_point(|&a| a <= 0.5 * length);
    if points.len() < 8 || half < 4 || points.len() - half < 4 {
        return Some((straight, 0.0));
    }
    // Both halves oriented outwards (towards the end).
    let outer = outward_axis(&points[..half])?;
    let mut inner = outward_axis(&points[half - 1..])?;
    if inner[0] * outer[0] + inner[1] * outer[1] < 0.0 {
        inner = [-inner[0], -inner[1]];
    }
    let turn = (inner[0] * outer[1] - inner[1] * outer[0])
        .atan2(inner[0] * outer[0] + inner[1] * outer[1]);
    let half_length = 0.5 * length;
    if turn.abs() < 1.5 * (1.0 / half_length.max(1.0)).atan() {
        return Some((straight, 0.0));
    }
    let mid_outer = 0.5 * arcs[half - 1];
    let mid_inner = 0.5 * (arcs[half - 1] + length);
    let curvature = turn / (mid_inner - mid_outer).max(1.0);
    let angle = outer[1].atan2(outer[0]) + curvature * mid_outer;
    Some(([angle.cos(), angle.sin()], curvature))
}

/// Unit direction of the centreline at its first pixel, pointing outwards (see
/// [`end_direction`]).
pub fn end_tangent(centreline: &[[usize; 2]], fit_length: f64) -> Option<[f64; 2]> {
    end_direction(centreline, fit_length).map(|(d, _)| d)
}

/// Fiber widths per pixel of the core's half side: the end-face search counts a pixel as the
/// fiber's core when the square of half side `max(1, width / CORE_WIDTHS_PER_PX)` around it lies
/// in the mask. A fibril tail a few pixels wide is then rim, not core, however wide the fiber is,
/// while a thin fiber keeps a core of its own (its 3x3 neighbourhoods).
pub const CORE_WIDTHS_PER_PX: f64 = 8.0;

/// How many pixels beyond the core's rim (as thick as the core's half side) the end-face search
/// may walk: enough for the rim of the body, too few to run out along a fibril tail.
const MAX_THIN_RUN: usize = 1;

/// Pixels beyond half the fiber's width from the end's axis where an end face may still lie (the
/// tangent is a few degrees off, edges are rasterised).
pub const CORRIDOR_SLACK: f64 = 1.5;

/// Marching step along the tangent, pixels; the crossing is then refined by bisection.
const STEP: f64 = 0.25;

/// Carries the end `centreline[0]` of a fiber `width` pixels wide to the middle of its end face
/// ([`end_face_centre`], searched ahead along the tangent fitted over `fit_length` pixels of
/// arc, at most `max_extension` pixels away); at a blunt end, on the body's axis: the face's
/// depth, the middle of the body's chord [`AXIS_CHORD_BEHIND_WIDTHS`] behind it, so that an
/// oblique face does not pull the end aside. Where no end face is found, the end is marched
/// along the tangent (bent by the measured curvature) to where the bilinear mask drops below
/// 0.5. `component` must hold only the fiber's own component, so the tip never runs into a
/// neighbour; `in_view(x, y)` tells the pixels of `component`'s frame that lie in the image (a
/// fiber cut by the image's border goes on beyond it).
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::tip::extend_tip;
/// // A bar 5 px wide from x = 1 to x = 12; its centreline stops at x = 9.
/// let mut bar = Mask::new(15, 7);
/// for y in 1..6 { for x in 1..13 { bar.set(x, y, true); } }
/// let centreline: Vec<[usize; 2]> = (3..10).rev().map(|x| [x, 3]).collect();
/// let end = extend_tip(&bar, &|_, _| true, &centreline, 6.0, 10.0, 5.0);
/// // The bar's end face is at x = 12.5; the tip lands within half a pixel of it, on the axis.
/// assert!((end.tip[0] - 12.5).abs() < 0.5 && (end.tip[1] - 3.0).abs() < 1e-9, "{:?}", end.tip);
/// ```
pub fn extend_tip(
    component: &Mask,
    in_view: &dyn Fn(isize, isize) -> bool,
    centreline: &[[usize; 2]],
    fit_length: f64,
    max_extension: f64,
    width: f64,
) -> TipExtension {
    let Some(&first) = centreline.first() else {
        return TipExtension {
            tip: [0.0, 0.0],
            direction: [0.0, 0.0],
            extension: 0.0,
        };
    };
    let start = to_f64(first);
    let Some((direction, curvature)) = end_direction(centreline, fit_length) else {
        return TipExtension {
            tip: start,
            direction: [0.0, 0.0],
            extension: 0.0,
        };
    };
    // The fiber goes on bending as it did: march along the circle of the measured curvature.
    let angle0 = direction[1].atan2(direction[0]);
    let at = |t: f64| {
        let k = curvature;
        if (k * t).abs() < 1e-9 {
            [start[0] + t * direction[0], start[1] + t * direction[1]]
        } else {
            let a = angle0 + k * t;
            [
                start[0] + (a.sin() - angle0.sin()) / k,
                start[1] - (a.cos() - angle0.cos()) / k,
            ]
        }
    };
    let inside = |t: f64| {
        let p = at(t);
        bilinear(component, p[0], p[1]) >= 0.5
    };
    let (mut inner, mut outer) = (0.0, None);
    let mut t = 0.0;
    while t < max_extension {
        let next = (t + STEP).min(max_extension);
        if !inside(next) {
            outer = Some(next);
            break;
        }
        inner = next;
        t = next;
    }
    if let Some(mut outer) = outer {
        for _ in 0..30 {
            let mid = 0.5 * (inner + outer);
            if inside(mid) {
                inner = mid;
            } else {
                outer = mid;
            }
        }
    }
    let marched = at(inner);
    let within_cap = |p: &[f64; 2]| {
        (p[0] - start[0]).powi(2) + (p[1] - start[1]).powi(2) <= (max_extension + 0.5).powi(2)
    };
    let tip = end_face_centre(
        component,
        in_view,
        first,
        direction,
        max_extension + 1.0,
        width,
    )
    .filter(within_cap)
    .map(|face| on_body_axis(component, in_view, start, direction, face, width))
    .unwrap_or(marched);
    TipExtension {
        tip,
        direction,
        extension: ((tip[0] - start[0]).powi(2) + (tip[1] - start[1]).powi(2)).sqrt(),
    }
}

/// How far behind the end face, in fiber widths, the body's chord gives the fiber's axis: close
/// enough that the fiber has not turned away, far enough to be clear of a face cut at up to
/// about 25 degrees.
pub const AXIS_CHORD_BEHIND_WIDTHS: f64 = 0.25;
/// Share of the fiber's width the chord there spans at a blunt end; a tapered tip is narrower,
/// and its point is where its own mask narrows to, not the middle of a chord.
pub const BLUNT_CHORD_SHARE: f64 = 0.8;
/// Step across the axis when a chord is measured, px.
const CHORD_STEP: f64 = 0.5;

/// `face`, the end-face centre found ahead of `start` along the unit `direction`, moved across
/// the axis to the middle of the body's chord [`AXIS_CHORD_BEHIND_WIDTHS`] behind it, when the
/// end is blunt there ([`BLUNT_CHORD_SHARE`] of `width`). The end-face search averages the
/// face's farthest pixels: an oblique cut face's protruding half, whose middle lies up to a
/// quarter width off the axis, where the axis leaves the face. The chord's middle is on the
/// axis whatever the face's angle and wherever thinning bent the centreline's last pixels. A
/// face at the frame's edge (out of view within 2 px) is a cut by the border and stays.
fn on_body_axis(
    component: &Mask,
    in_view: &dyn Fn(isize, isize) -> bool,
    start: [f64; 2],
    direction: [f64; 2],
    face: [f64; 2],
    width: f64,
) -> [f64; 2] {
    let (fx, fy) = (face[0].round() as isize, face[1].round() as isize);
    if (-2..=2).any(|dy| (-2..=2).any(|dx| !in_view(fx + dx, fy + dy))) {
        return face;
    }
    let ahead = (face[0] - start[0]) * direction[0] + (face[1] - start[1]) * direction[1];
    let behind = (ahead - AXIS_CHORD_BEHIND_WIDTHS * width).max(0.0);
    let centre = [
        start[0] + behind * direction[0],
        start[1] + behind * direction[1],
    ];
    let normal = [-direction[1], direction[0]];
    // How far the mask reaches from the axis on each side of it.
    let reach = |side: f64| {
        let mut u = 0.0;
        while u <= 2.0 * width
            && bilinear(
                component,
                centre[0] + side * (u + CHORD_STEP) * normal[0],
                centre[1] + side * (u + CHORD_STEP) * normal[1],
            ) >= 0.5
        {
            u += CHORD_STEP;
        }
        side * (u + 0.5 * CHORD_STEP)
    };
    let (low, high) = (reach(-1.0), reach(1.0));
    if high - low < BLUNT_CHORD_SHARE * width {
        return face;
    }
    let middle = 0.5 * (low + high);
    [
        start[0] + ahead * direction[0] + middle * normal[0],
        start[1] + ahead * direction[1] + middle * normal[1],
    ]
}

/// How far `value` lies inside the frame's outer edge, which is half a pixel beyond the centre
/// `edge` of the outermost pixels, on the side `outward` (-1 or 1) points to.
fn depth_inside(value: f64, edge: f64, outward: f64) -> f64 {
    (edge - value) * outward + 0.5
}

/// Whether `p` lies within `margin` of the outer edge of an image of `size` `[width, height]`:
/// an end there is where the border cut the fiber. The outer edge is half a pixel beyond the
/// centres of the outermost pixels.
///
/// ```
/// use fiber_ends::detector::graph::tip::near_frame_edge;
/// // 2 px from the left edge (x = -0.5) and from the bottom one (y = 99.5): near.
/// assert!(near_frame_edge([1.5, 50.0], [200, 100], 2.0));
/// assert!(near_frame_edge([80.0, 97.5], [200, 100], 2.0));
/// // 2.5 px from the right edge (x = 199.5): not near.
/// assert!(!near_frame_edge([197.0, 50.0], [200, 100], 2.0));
/// ```
pub fn near_frame_edge(p: [f64; 2], size: [usize; 2], margin: f64) -> bool {
    (0..2).any(|axis| {
        let last = size[axis] as f64 - 1.0;
        depth_inside(p[axis], 0.0, -1.0) <= margin || depth_inside(p[axis], last, 1.0) <= margin
    })
}

/// Where a fiber cut by the image border leaves the frame: the middle of its cut face, the run
/// of the fiber's pixels along the outermost pixel row or column that `tip` lies within `margin`
/// of. Such a fiber has no tip in the image. Its cut face is a width divided by the sine of the
/// crossing angle long, so the face's far corner, which [`end_face_centre`] finds, lies up to a
/// width beside the axis, and the tangent of a thinned end bends towards that corner too; the
/// face's middle is where a straight fiber's axis crosses. `size` is the image's
/// `[width, height]`, `is_fiber` tells the fiber's pixels in image coordinates. `None` when `tip`
/// is not that close to the frame's edge, none of the fiber's pixels on that edge lie within
/// `max_run` of it, or the run is longer than `max_run` (a fiber lying along the border, whose
/// face is no cut).
///
/// ```
/// use fiber_ends::detector::graph::tip::border_cut_centre;
///
/// // A band 7 px wide leaving through the top edge at 45 degrees covers x in 20..=29 there;
/// // the end face search found its corner at x = 29.
/// let band = |x: usize, y: usize| {
///     let across = (x as f64 - y as f64 - 24.5) / std::f64::consts::SQRT_2;
///     across.abs() <= 3.5
/// };
/// let end = border_cut_centre([29.0, 0.0], [100, 100], 2.0, 30.0, band);
/// assert_eq!(end, Some([24.5, 0.0]));
/// // An end in the middle of the image is not moved.
/// assert_eq!(border_cut_centre([50.0, 50.0], [100, 100], 2.0, 30.0, band), None);
/// ```
pub fn border_cut_centre(
    tip: [f64; 2],
    size: [usize; 2],
    margin: f64,
    max_run: f64,
    is_fiber: impl Fn(usize, usize) -> bool,
) -> Option<[f64; 2]> {
    if size[0] == 0 || size[1] == 0 {
        return None;
    }
    let mut best: Option<(f64, [f64; 2])> = None;
    for axis in 0..2 {
        let along = 1 - axis;
        let last = size[axis] - 1;
        for (edge, outward) in [(0, -1.0), (last, 1.0)] {
            let depth = depth_inside(tip[axis], edge as f64, outward);
            if depth > margin || best.is_some_and(|(d, _)| d <= depth) {
                continue;
            }
            let at = |i: usize| {
                let mut p = [0; 2];
                p[axis] = edge;
                p[along] = i;
                is_fiber(p[0], p[1])
            };
            let n = size[along];
            let from = tip[along].round().clamp(0.0, (n - 1) as f64) as usize;
            let limit = max_run.max(0.0) as usize;
            // The fiber's pixel on the edge nearest the tip, then its run both ways.
            let Some(seed) = (0..=limit).find_map(|k| {
                [from.checked_sub(k), Some(from + k).filter(|&i| i < n)]
                    .into_iter()
                    .flatten()
                    .find(|&i| at(i))
            }) else {
                continue;
            };
            let mut lo = seed;
            while lo > 0 && at(lo - 1) {
                lo -= 1;
            }
            let mut hi = seed;
            while hi + 1 < n && at(hi + 1) {
                hi += 1;
            }
            if (hi - lo) as f64 > max_run {
                continue;
            }
            let mut p = [0.0; 2];
            p[axis] = edge as f64;
            p[along] = 0.5 * (lo + hi) as f64;
            best = Some((depth, p));
        }
    }
    best.map(|(_, p)| p)
}

/// The middle of the fiber's end face: the component's edge pixels ahead of `start` (within 60°
/// of `direction` and within half of `width` plus [`CORRIDOR_SLACK`] of the axis through `start`
/// along it, within `reach` along paths inside the component) that are farthest from it,
/// those within half a radius of the farthest, averaged, then moved half a pixel out to the edge
/// itself. A flat end face and a rounded one both average to their middle, so the end does not
/// depend on the last few degrees of the tangent, which thinning bends towards a corner of the
/// tip. Paths stay inside the component, so another part of a curled fiber lying close ahead is
/// not taken for the tip, and they go no further than the rim beyond the fiber's core (squares
/// of half side a width over [`CORE_WIDTHS_PER_PX`] inside the mask), so a fibril tail growing
/// out of the tip is not taken for it either, even one a few pixels wide out of a wide fiber.
/// Pixels out of view (`in_view` false) count as the fiber's, so the core of a fiber cut by the
/// image's border reaches the border. `None` when no edge pixel lies ahead.
pub fn end_face_centre(
    component: &Mask,
    in_view: &dyn Fn(isize, isize) -> bool,
    start: [usize; 2],
    direction: [f64; 2],
    reach: f64,
    width: f64,
) -> Option<[f64; 2]> {
    let r = reach.ceil() as usize + 1;
    let (x0, y0) = (start[0].saturating_sub(r), start[1].saturating_sub(r));
    let (x1, y1) = (
        (start[0] + r).min(component.width.saturating_sub(1)),
        (start[1] + r).min(component.height.saturating_sub(1)),
    );
    let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
    let mut dist = vec![f64::INFINITY; w * h];
    let local = |x: usize, y: usize| (y - y0) * w + (x - x0);
    if !component.get(start[0], start[1]) {
        return None;
    }
    // Dijkstra with 1 / sqrt(2) steps; the window is small (a few hundred pixels).
    let mut heap = std::collections::BinaryHeap::new();
    dist[local(start[0], start[1])] = 0.0;
    heap.push((std::cmp::Reverse(0u64), start));
    // Pixels since the last core pixel on the way: the search spreads freely through the core and
    // only through the rim beyond it, so it reaches the body's edge all round but not the far end
    // of a fibril tail growing out of the tip.
    let half_side = ((width / CORE_WIDTHS_PER_PX).floor() as usize).max(1);
    let core = core_pixels(component, in_view, [x0, y0], [w, h], half_side);
    let is_core = |x: usize, y: usize| core[local(x, y)];
    let max_run = half_side + MAX_THIN_RUN;
    let mut thin_run = vec![0usize; w * h];
    let has_core = core.iter().any(|&c| c);
    while let Some((std::cmp::Reverse(key), p)) = heap.pop() {
        let d = key as f64 / 1e6;
        if d > dist[local(p[0], p[1])] + 1e-9 || d > reach {
            continue;
        }
        let run = thin_run[local(p[0], p[1])];
        if has_core && run >= max_run && p != start {
            continue;
        }
        for dy in -1isize..=1 {
            for dx in -1isize..=1 {
                if dx == 0 && dy == 0 {
                    continue;
                }
                let (nx, ny) = (p[0] as isize + dx, p[1] as isize + dy);
                if nx < x0 as isize || ny < y0 as isize || nx > x1 as isize || ny > y1 as isize {
                    continue;
                }
                let (nx, ny) = (nx as usize, ny as usize);
                if !component.get(nx, ny) {
                    continue;
                }
                let step = if dx != 0 && dy != 0 {
                    std::f64::consts::SQRT_2
                } else {
                    1.0
                };
                let nd = d + step;
                if nd < dist[local(nx, ny)] {
                    dist[local(nx, ny)] = nd;
                    thin_run[local(nx, ny)] = if is_core(nx, ny) { 0 } else { run + 1 };
                    heap.push((std::cmp::Reverse((nd * 1e6) as u64), [nx, ny]));
                }
            }
        }
    }
    let cos_limit = 60f64.to_radians().cos();
    let mut edge: Vec<([f64; 2], f64)> = Vec::new();
    for y in y0..=y1 {
        for x in x0..=x1 {
            let g = dist[local(x, y)];
            if !g.is_finite() || g > reach {
                continue;
            }
            let on_edge = [(1isize, 0isize), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|&(dx, dy)| !component.get_padded(x as isize + dx, y as isize + dy));
            if !on_edge {
                continue;
            }
            let (vx, vy) = (x as f64 - start[0] as f64, y as f64 - start[1] as f64);
            let len = (vx * vx + vy * vy).sqrt();
            if len < 1.0 || (vx * direction[0] + vy * direction[1]) < cos_limit * len {
                continue;
            }
            // The end face lies across the fiber's axis, within its half width of it.
            if (vx * direction[1] - vy * direction[0]).abs() > 0.5 * width + CORRIDOR_SLACK {
                continue;
            }
            edge.push(([x as f64, y as f64], g));
        }
    }
    let farthest = edge.iter().map(|e| e.1).fold(f64::NEG_INFINITY, f64::max);
    if !farthest.is_finite() {
        return None;
    }
    let keep = farthest - 0.25 * width;
    let chosen: Vec<[f64; 2]> = edge.iter().filter(|e| e.1 >= keep).map(|e| e.0).collect();
    let n = chosen.len() as f64;
    let c = chosen
        .iter()
        .fold([0.0, 0.0], |m, p| [m[0] + p[0] / n, m[1] + p[1] / n]);
    Some([c[0] + 0.5 * direction[0], c[1] + 0.5 * direction[1]])
}

/// Whether each pixel of the window at `origin` of `size` is the centre of a square of half
/// side `half_side` lying wholly in `mask` or out of view (where `in_view` is false: the fiber
/// may go on there), by a summed-area table of the window grown by the half side. Outside the
/// mask's frame but in view is background.
fn core_pixels(
    mask: &Mask,
    in_view: &dyn Fn(isize, isize) -> bool,
    origin: [usize; 2],
    size: [usize; 2],
    half_side: usize,
) -> Vec<bool> {
    let k = half_side as isize;
    let (gw, gh) = (size[0] + 2 * half_side, size[1] + 2 * half_side);
    let mut sums = vec![0u32; (gw + 1) * (gh + 1)];
    for gy in 0..gh {
        let mut row = 0u32;
        for gx in 0..gw {
            let x = origin[0] as isize + gx as isize - k;
            let y = origin[1] as isize + gy as isize - k;
            row += u32::from(mask.get_padded(x, y) || !in_view(x, y));
            sums[(gy + 1) * (gw + 1) + gx + 1] = sums[gy * (gw + 1) + gx + 1] + row;
        }
    }
    let side = 2 * half_side + 1;
    let full = (side * side) as u32;
    let mut core = vec![false; size[0] * size[1]];
    for y in 0..size[1] {
        for x in 0..size[0] {
            let at = |gx: usize, gy: usize| sums[gy * (gw + 1) + gx];
            let count = at(x + side, y + side) + at(x, y) - at(x + side, y) - at(x, y + side);
            core[y * size[0] + x] = count == full;
        }
    }
    core
}

fn to_f64(p: [usize; 2]) -> [f64; 2] {
    [p[0] as f64, p[1] as f64]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rasterises a band of half-width `r` around the segment `a`-`b` (pixel centres within `r`).
    fn band(w: usize, h: usize, a: [f64; 2], b: [f64; 2], r: f64) -> Mask {
        let mut m = Mask::new(w, h);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        for y in 0..h {
            for x in 0..w {
                let t = (((x as f64 - a[0]) * dx + (y as f64 - a[1]) * dy) / len2).clamp(0.0, 1.0);
                let (px, py) = (a[0] + t * dx, a[1] + t * dy);
                let d = ((x as f64 - px).powi(2) + (y as f64 - py).powi(2)).sqrt();
                // Flat ends: only the part between the end lines.
                let along = ((x as f64 - a[0]) * dx + (y as f64 - a[1]) * dy) / len2;
                m.set(x, y, d <= r && (0.0..=1.0).contains(&along));
            }
        }
        m
    }

    /// A horizontal centreline on row `y` over the columns `xs`, from its right end (the end
    /// to extend) leftwards.
    fn leftward(xs: std::ops::RangeInclusive<usize>, y: usize) -> Vec<[usize; 2]> {
        xs.rev().map(|x| [x, y]).collect()
    }

    #[test]
    fn an_oblique_cut_face_ends_on_the_axis() {
        // A bar 15 px wide (rows 3..=17, axis y = 10) cut at 18 degrees: the face runs from
        // x = 20 on the top row to x = 24 on the bottom one. The axis leaves it at x = 22.3.
        let mut bar = Mask::new(40, 21);
        for y in 3..18 {
            for x in 2..=(20 + (y - 3) / 3) {
                bar.set(x, y, true);
            }
        }
        let centreline = leftward(4..=14, 10);
        let face = end_face_centre(&bar, &|_, _| true, [14, 10], [1.0, 0.0], 15.0, 15.0).unwrap();
        assert!(
            face[1] > 11.5,
            "the face's farthest half lies off the axis: {face:?}"
        );
        let end = extend_tip(&bar, &|_, _| true, &centreline, 8.0, 14.0, 15.0);
        assert!((end.tip[1] - 10.0).abs() <= 0.75, "{:?}", end.tip);
        assert!((end.tip[0] - 22.3).abs() <= 2.0, "{:?}", end.tip);
        // Where the bar is cut by the frame, the cut face stays as found.
        let cut = extend_tip(&bar, &|x, _| x < 25, &centreline, 8.0, 14.0, 15.0);
        assert!(cut.tip[1] > 11.5, "{:?}", cut.tip);
    }

    #[test]
    fn bilinear_half_level_is_on_pixel_edges() {
        let m = Mask::from_ascii(&["##..", "##.."]);
        assert_eq!(bilinear(&m, 1.5, 0.0), 0.5);
        assert_eq!(bilinear(&m, 1.0, 1.0), 1.0);
        assert_eq!(bilinear(&m, 2.0, 0.0), 0.0);
        assert_eq!(bilinear(&m, -0.5, 0.5), 0.5);
    }

    #[test]
    fn tangent_of_a_diagonal_points_outwards() {
        let line: Vec<[usize; 2]> = (0..10).map(|k| [20 - k, 20 - k]).collect();
        let d = end_tangent(&line, 8.0).unwrap();
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((d[0] - s).abs() < 1e-9 && (d[1] - s).abs() < 1e-9, "{d:?}");
        assert!(end_tangent(&line[..1], 8.0).is_none());
    }

    #[test]
    fn tangent_of_a_circular_end_is_the_circle_tangent() {
        // The last 12 px of a circle of radius 20 ending at angle 0 while running
        // anticlockwise in image terms: tangent there is (0, 1).
        let pts: Vec<[usize; 2]> = (0..=24)
            .map(|k| {
                let t = -(k as f64) / 20.0;
                [
                    (100.0 + 20.0 * t.cos()).round() as usize,
                    (100.0 + 20.0 * t.sin()).round() as usize,
                ]
            })
            .collect();
        let d = end_tangent(&pts, 12.0).unwrap();
        let error = d[1].clamp(-1.0, 1.0).acos().to_degrees();
        assert!(error < 8.0, "{d:?}: {error} degrees off");
    }

    #[test]
    fn diagonal_flat_ended_fiber_reaches_its_true_end() {
        // Fiber from (10, 10) to (40, 34), 7 px wide; the centreline stops a radius short.
        let (a, b) = ([10.0, 10.0], [40.0, 34.0]);
        let m = band(50, 45, a, b, 3.5);
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let u = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        // A staircase centreline ending at the pixel nearest b - 3.5 u.
        let centreline: Vec<[usize; 2]> = (0..=(len - 3.5) as usize)
            .rev()
            .map(|s| {
                let s = s as f64;
                [
                    (a[0] + s * u[0]).round() as usize,
                    (a[1] + s * u[1]).round() as usize,
                ]
            })
            .collect();
        let end = extend_tip(&m, &|_, _| true, &centreline, 10.5, 14.0, 7.0);
        let err = ((end.tip[0] - b[0]).powi(2) + (end.tip[1] - b[1]).powi(2)).sqrt();
        // The flat end face is rasterised to whole pixels: within one pixel of the true end.
        assert!(err < 1.0, "tip {:?}, error {err}", end.tip);
        assert!(end.extension > 2.0);
    }

    #[test]
    fn extension_never_leaves_the_component_and_respects_the_cap() {
        // A hook: the tangent at the end runs along a bend; every sample must stay inside.
        let m = Mask::from_ascii(&[
            "..........",
            ".########.",
            ".########.",
            ".##.......",
            ".##.......",
        ]);
        let centreline = vec![[7, 1], [6, 1], [5, 1], [4, 1], [3, 1]];
        let end = extend_tip(&m, &|_, _| true, &centreline, 4.0, 100.0, 2.0);
        assert!(bilinear(&m, end.tip[0], end.tip[1]) >= 0.5);
        assert!((end.tip[0] - 8.5).abs() < 1e-6);
        let capped = extend_tip(&m, &|_, _| true, &centreline, 4.0, 0.5, 2.0);
        assert!((capped.extension - 0.5).abs() < 1e-12);
        // A single pixel has no direction: the tip stays put.
        let lone = extend_tip(&m, &|_, _| true, &[[2, 2]], 4.0, 5.0, 2.0);
        assert_eq!(lone.tip, [2.0, 2.0]);
        assert_eq!(lone.direction, [0.0, 0.0]);
    }
    #[test]
    fn a_fibril_tail_out_of_the_tip_is_not_the_end() {
        // A bar 7 px wide ending at x = 30.5, and a one-pixel fibril leaving its tip corner at
        // 30 degrees for 10 px: the end is the middle of the bar's end face, not the fibril's tip.
        let mut m = band(50, 30, [5.0, 12.0], [30.0, 12.0], 3.5);
        for k in 0..12 {
            let t = k as f64;
            let (x, y) = (30.0 + t * 0.866, 9.0 - t * 0.5);
            m.set(x.round() as usize, y.round() as usize, true);
        }
        let centreline = leftward(10..=27, 12);
        let end = extend_tip(&m, &|_, _| true, &centreline, 10.5, 14.0, 7.0);
        assert!(
            (end.tip[0] - 30.5).abs() < 1.0 && (end.tip[1] - 12.0).abs() < 1.0,
            "tip {:?}",
            end.tip
        );
    }
    #[test]
    fn a_blob_beside_the_tip_does_not_pull_the_end_off_the_axis() {
        // A bar 7 px wide ending at x = 30.5, and a blob of radius 5 stuck to the side of its tip
        // (noise grown onto a faint fiber): the end stays within the bar's half width (and the
        // corridor's slack) of its axis; searched over the whole cone it lands 9 px off.
        let mut m = band(60, 40, [5.0, 20.0], [30.0, 20.0], 3.5);
        for y in 0..40usize {
            for x in 0..60usize {
                if (x as f64 - 34.0).hypot(y as f64 - 27.0) <= 5.0 {
                    m.set(x, y, true);
                }
            }
        }
        let centreline = leftward(10..=27, 20);
        let end = extend_tip(&m, &|_, _| true, &centreline, 10.5, 14.0, 7.0);
        assert!(
            (end.tip[1] - 20.0).abs() <= 0.5 * 7.0 + CORRIDOR_SLACK,
            "tip {:?}",
            end.tip
        );
    }

    #[test]
    fn a_fibril_a_few_pixels_wide_out_of_a_wide_tip_is_not_the_end() {
        // A bar 24 px wide ending at x = 40.5, and a fibril 3 px wide growing out of its end
        // face near the corner, on along the axis for 25 px: the end is the middle of the bar's
        // end face. A 3x3 core would count the fibril's middle row as core and follow it out.
        let mut m = band(90, 70, [5.0, 30.0], [40.0, 30.0], 12.0);
        for k in 0..25 {
            let (x, y) = (40 + k, 38 + k / 5);
            for (dx, dy) in (0..3).flat_map(|dx| (0..3).map(move |dy| (dx, dy))) {
                m.set(x + dx - 1, y + dy - 1, true);
            }
        }
        let centreline = leftward(10..=30, 30);
        let end = extend_tip(&m, &|_, _| true, &centreline, 20.0, 30.0, 24.0);
        assert!(
            (end.tip[0] - 40.5).abs() < 1.5 && (end.tip[1] - 30.0).abs() < 2.0,
            "tip {:?}",
            end.tip
        );
    }

    #[test]
    fn the_core_of_a_wide_fiber_reaches_the_image_border() {
        // A bar 24 px wide leaves the image through its right edge at 30 degrees (x = 41 is the
        // image's last column and the crop's). Out of view counts as fiber, so the search walks
        // the core to the cut face; with the frame taken as background the last columns are rim,
        // the far part of the cut is out of the rim's reach, and the end stops short.
        let (a, u) = ([2.0, 10.0], [0.866, 0.5]);
        let m = band(42, 60, a, [a[0] + 60.0 * u[0], a[1] + 60.0 * u[1]], 12.0);
        let centreline: Vec<[usize; 2]> = (8..=30)
            .rev()
            .map(|s| {
                let s = s as f64;
                [
                    (a[0] + s * u[0]).round() as usize,
                    (a[1] + s * u[1]).round() as usize,
                ]
            })
            .collect();
        let in_view = |x: isize, _: isize| x <= 41;
        let end = extend_tip(&m, &in_view, &centreline, 20.0, 40.0, 24.0);
        let blind = end_face_centre(&m, &|_, _| true, centreline[0], end.direction, 41.0, 24.0)
            .unwrap_or([0.0, 0.0]);
        // Within the 2 px border margin of the frame's edge (x = 41.5), where the end is then
        // moved to the middle of the cut face; blind to the frame it is not.
        assert!(41.5 - end.tip[0] <= 2.0, "{:?}", end.tip);
        assert!(41.5 - blind[0] > 2.0, "{blind:?}");
    }
}
