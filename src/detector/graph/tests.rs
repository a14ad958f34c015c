//! End-to-end checks of [`analyse_component`] on fibers drawn from known centrelines.

use super::*;
use std::f64::consts::PI;

/// A fiber drawn from its centreline: the band of pixel centres within `radius` of the
/// polyline, with flat ends, and a one-pixel 8-connected skeleton along the centreline that
/// stops `radius` short of each end, as thinning does.
struct Drawn {
    mask: Mask,
    skeleton: Mask,
}

fn densify(polyline: &[[f64; 2]], step: f64) -> Vec<[f64; 2]> {
    let mut out = vec![polyline[0]];
    for w in polyline.windows(2) {
        let len = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
        let n = (len / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            let t = k as f64 / n as f64;
            out.push([
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            ]);
        }
    }
    out
}

fn draw(width: usize, height: usize, polylines: &[(&[[f64; 2]], f64)]) -> Drawn {
    let mut mask = Mask::new(width, height);
    let mut skeleton = Mask::new(width, height);
    for &(polyline, radius) in polylines {
        let dense = densify(polyline, 0.05);
        let last = dense.len() - 1;
        for y in 0..height {
            for x in 0..width {
                let (mut best, mut at) = (f64::INFINITY, 0);
                for (i, p) in dense.iter().enumerate() {
                    let d = (p[0] - x as f64).powi(2) + (p[1] - y as f64).powi(2);
                    if d < best {
                        best = d;
                        at = i;
                    }
                }
                if best.sqrt() <= radius && at != 0 && at != last {
                    mask.set(x, y, true);
                }
            }
        }
        // Skeleton: rounded samples from `radius` in to `radius` from the far end, with
        // staircase corners removed so it is one pixel thin.
        let mut arc = 0.0;
        let total: f64 = dense
            .windows(2)
            .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
            .sum();
        let mut pixels: Vec<[usize; 2]> = Vec::new();
        for (i, p) in dense.iter().enumerate() {
            if i > 0 {
                let q = dense[i - 1];
                arc += ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            }
            if arc < radius || arc > total - radius {
                continue;
            }
            let px = [p[0].round() as usize, p[1].round() as usize];
            if pixels.last() != Some(&px) {
                // Drop a corner pixel when the new one is diagonal to the one before it.
                if pixels.len() >= 2 {
                    let a = pixels[pixels.len() - 2];
                    if (a[0] as isize - px[0] as isize).abs() <= 1
                        && (a[1] as isize - px[1] as isize).abs() <= 1
                    {
                        pixels.pop();
                    }
                }
                pixels.push(px);
            }
        }
        for p in pixels {
            skeleton.set(p[0], p[1], true);
        }
    }
    Drawn { mask, skeleton }
}

fn analyse(d: &Drawn) -> Vec<GraphFiber> {
    analyse_component(
        &d.mask,
        &d.skeleton,
        [0, 0],
        &d.mask,
        None,
        &GraphParams::default(),
    )
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Both true ends are found, in either order, within `tolerance`.
/// Which of `f`'s ends is its one border end (asserting there is exactly one).
fn only_border_end(f: &GraphFiber) -> usize {
    assert!(f.border_ends[0] != f.border_ends[1], "{:?}", f.border_ends);
    if f.border_ends[0] {
        0
    } else {
        1
    }
}

fn assert_ends(f: &GraphFiber, truth: [[f64; 2]; 2], tolerance: f64) {
    let [a, b] = f.ends_px;
    let direct = dist(a, truth[0]).max(dist(b, truth[1]));
    let swapped = dist(a, truth[1]).max(dist(b, truth[0]));
    assert!(
        direct.min(swapped) <= tolerance,
        "ends {a:?} {b:?}, truth {truth:?}, error {}",
        direct.min(swapped)
    );
}

fn arc(c: [f64; 2], r: f64, from: f64, to: f64) -> Vec<[f64; 2]> {
    let n = ((to - from).abs() * r / 2.0).ceil() as usize;
    (0..=n)
        .map(|k| {
            let t = from + (to - from) * k as f64 / n as f64;
            [c[0] + r * t.cos(), c[1] + r * t.sin()]
        })
        .collect()
}

#[test]
fn u_shape_ends_are_the_arm_tips() {
    // Arms 40 px long joined by a half circle of radius 25, fiber 9 px wide.
    let mut line = vec![[30.0, 10.0]];
    line.extend(arc([55.0, 50.0], 25.0, PI, 0.0));
    line.push([80.0, 10.0]);
    let d = draw(110, 90, &[(&line, 4.5)]);
    let fibers = analyse(&d);
    assert_eq!(fibers.len(), 1);
    let f = &fibers[0];
    assert_ends(f, [[30.0, 10.0], [80.0, 10.0]], 1.0);
    assert!(f.flags.is_empty(), "{:?}", f.flags);
    let m = &f.measurements;
    let contour = 2.0 * 40.0 + PI * 25.0;
    assert!(
        (m.contour_length_px - contour).abs() < 0.02 * contour,
        "{m:?}"
    );
    assert!((m.end_to_end_px - 50.0).abs() < 1.0);
    assert!((m.mean_width_px - 9.0).abs() < 1.0, "{}", m.mean_width_px);
    assert_eq!(m.kinks, 0);
    assert!(f.grasp_points.iter().all(|g| g.graspable));
}

#[test]
fn hook_and_s_shape_ends() {
    // A hook: a straight shank and a three-quarter turn.
    let mut hook = vec![[20.0, 100.0], [20.0, 40.0]];
    hook.extend(arc([40.0, 40.0], 20.0, PI, 2.5 * PI).into_iter().skip(1));
    let end = *hook.last().unwrap();
    let d = draw(80, 120, &[(&hook, 3.5)]);
    let fibers = analyse(&d);
    assert_eq!(fibers.len(), 1);
    // The curled end's tangent is estimated over a bending stretch: within 2 px, well under
    // half the 7 px width the issue allows.
    assert_ends(&fibers[0], [[20.0, 100.0], end], 2.0);
    assert!(!fibers[0].flags.contains(&FiberFlag::Entangled));

    // An S: two half circles of radius 20.
    let mut s = arc([40.0, 30.0], 20.0, 0.0, -PI);
    s.extend(
        arc([40.0, 70.0], 20.0, 1.5 * PI, 0.5 * PI)
            .into_iter()
            .skip(1),
    );
    let s: Vec<[f64; 2]> = s.into_iter().map(|p| [p[0], p[1]]).collect();
    let truth = [s[0], *s.last().unwrap()];
    let d = draw(80, 110, &[(&s, 3.5)]);
    let fibers = analyse(&d);
    assert_eq!(fibers.len(), 1);
    assert_ends(&fibers[0], truth, 2.0);
    assert!(fibers[0].measurements.curl_index > 0.5);
}

#[test]
fn spurs_of_various_lengths_do_not_move_the_ends() {
    // A straight fiber 9 px wide with skeleton spurs of 3, 6 and 12 px to the side.
    let line = [[10.0, 30.0], [110.0, 30.0]];
    let mut d = draw(120, 60, &[(&line, 4.5)]);
    for (x, len) in [(30usize, 3usize), (60, 6), (90, 12)] {
        for k in 1..=len {
            d.skeleton.set(x, 30 + k, true);
            for dx in 0..3 {
                d.mask.set(x - 1 + dx, 30 + k, true);
            }
        }
    }
    let fibers = analyse(&d);
    assert_eq!(fibers.len(), 1);
    assert_ends(&fibers[0], [[10.0, 30.0], [110.0, 30.0]], 1.0);
    assert!(
        !fibers[0].flags.contains(&FiberFlag::Entangled),
        "{:?}",
        fibers[0].flags
    );
    // The candidates are all the raw end points: two ends and three spur tips.
    assert_eq!(fibers[0].candidates_px.len(), 5);
}

#[test]
fn ring_is_closed_and_flagged() {
    let ring = arc([50.0, 50.0], 30.0, 0.0, 2.0 * PI);
    let mut d = draw(100, 100, &[(&ring, 3.5)]);
    // A closed ring: the drawing leaves a gap at the seam; close it.
    for y in 0..100 {
        for x in 0..100 {
            let r = ((x as f64 - 50.0).powi(2) + (y as f64 - 50.0).powi(2)).sqrt();
            if (r - 30.0).abs() <= 3.5 {
                d.mask.set(x, y, true);
            }
        }
    }
    d.skeleton = Mask::new(100, 100);
    let mut last: Option<[usize; 2]> = None;
    for k in 0..=1000 {
        let t = 2.0 * PI * k as f64 / 1000.0;
        let p = [
            (50.0 + 30.0 * t.cos()).round() as usize,
            (50.0 + 30.0 * t.sin()).round() as usize,
        ];
        if last != Some(p) {
            d.skeleton.set(p[0], p[1], true);
            last = Some(p);
        }
    }
    // Thin the rounded circle: remove pixels whose removal keeps a path (staircase corners).
    let raw = d.skeleton.clone();
    for y in 1..99 {
        for x in 1..99 {
            if raw.get(x, y) {
                let n =
                    |dx: isize, dy: isize| d.skeleton.get_padded(x as isize + dx, y as isize + dy);
                let corner = (n(1, 0) && n(0, 1) && !n(-1, 0) && !n(0, -1) && !n(1, 1))
                    || (n(-1, 0) && n(0, 1) && !n(1, 0) && !n(0, -1) && !n(-1, 1))
                    || (n(1, 0) && n(0, -1) && !n(-1, 0) && !n(0, 1) && !n(1, -1))
                    || (n(-1, 0) && n(0, -1) && !n(1, 0) && !n(0, 1) && !n(-1, -1));
                if corner {
                    d.skeleton.set(x, y, false);
                }
            }
        }
    }
    let fibers = analyse(&d);
    assert_eq!(fibers.len(), 1);
    assert!(
        fibers[0].flags.contains(&FiberFlag::SingleEndpoint),
        "{:?}",
        fibers[0].flags
    );
    assert!(!fibers[0].flags.contains(&FiberFlag::Entangled));
    assert!(fibers[0].closed);
    let contour = fibers[0].measurements.contour_length_px;
    assert!(
        (contour - 2.0 * PI * 30.0).abs() < 0.03 * 2.0 * PI * 30.0,
        "{contour}"
    );
    assert!(fibers[0].grasp_points.iter().all(|g| !g.graspable));
}

#[test]
fn crossing_x_gives_two_fibers_with_their_own_ends() {
    let a = [[10.0, 15.0], [110.0, 85.0]];
    let b = [[15.0, 90.0], [105.0, 10.0]];
    let d = draw(120, 100, &[(&a, 3.5), (&b, 3.5)]);
    let fibers = analyse(&d);
    assert_eq!(
        fibers.len(),
        2,
        "{:?}",
        fibers.iter().map(|f| f.ends_px).collect::<Vec<_>>()
    );
    for f in &fibers {
        assert!(f.flags.contains(&FiberFlag::Entangled) && f.flags.contains(&FiberFlag::Crossing));
        assert!(f.grasp_points.iter().all(|g| !g.graspable));
    }
    let (fa, fb) = if dist(fibers[0].ends_px[0], a[0]).min(dist(fibers[0].ends_px[1], a[0])) < 5.0 {
        (&fibers[0], &fibers[1])
    } else {
        (&fibers[1], &fibers[0])
    };
    assert_ends(fa, [a[0], a[1]], 1.0);
    assert_ends(fb, [b[0], b[1]], 1.0);
}

#[test]
fn t_touch_is_entangled() {
    let bar = [[10.0, 20.0], [110.0, 20.0]];
    let stem = [[60.0, 20.0], [60.0, 90.0]];
    let mut d = draw(120, 100, &[(&bar, 3.5), (&stem, 3.5)]);
    // The stem's skeleton reaches the bar's centreline, as thinning joins them.
    for y in 20..24 {
        d.skeleton.set(60, y, true);
    }
    let fibers = analyse(&d);
    assert!(fibers
        .iter()
        .all(|f| f.flags.contains(&FiberFlag::Entangled)));
    assert_eq!(fibers.len(), 2);
    assert!(fibers.iter().any(|f| {
        dist(f.ends_px[0], bar[0]).min(dist(f.ends_px[1], bar[0])) < 1.0
            && dist(f.ends_px[0], bar[1]).min(dist(f.ends_px[1], bar[1])) < 1.0
    }));
}

#[test]
fn fiber_cut_by_the_border_marks_that_end() {
    // Runs off the left edge: its left end is where the image cuts it.
    let line = [[-20.0, 30.0], [70.0, 40.0]];
    let d = draw(100, 60, &[(&line, 3.5)]);
    let fibers = analyse(&d);
    assert_eq!(fibers.len(), 1);
    let f = &fibers[0];
    assert!(f.flags.contains(&FiberFlag::TouchesBorder) && f.flags.contains(&FiberFlag::BorderEnd));
    let left = only_border_end(f);
    assert!(
        f.ends_px[left][0] < f.ends_px[1 - left][0],
        "{:?}",
        f.ends_px
    );
    assert!((f.ends_px[left][0] + 0.5).abs() < 1.0, "{:?}", f.ends_px);
    assert!(!f.grasp_points[left].graspable);
    assert!(f.grasp_points[1 - left].graspable);
    assert!(
        dist(f.ends_px[1 - left], [70.0, 40.0]) < 1.0,
        "{:?}",
        f.ends_px
    );
}

#[test]
fn an_oblique_cut_ends_where_the_axis_leaves_the_frame() {
    // 9 px wide, leaving through the top edge at 35 degrees to it: the cut face there is 16 px
    // long, and its corners lie 6.4 px either side of where the axis crosses y = 0.
    let angle = 35f64.to_radians();
    let crossing = [40.0, 0.0];
    let inside = [crossing[0] + 80.0 * angle.cos(), 80.0 * angle.sin()];
    let outside = [crossing[0] - 20.0 * angle.cos(), -20.0 * angle.sin()];
    let d = draw(140, 70, &[(&[outside, inside], 4.5)]);
    let fibers = analyse(&d);
    assert_eq!(fibers.len(), 1);
    let f = &fibers[0];
    let top = only_border_end(f);
    assert!(dist(f.ends_px[top], crossing) < 1.0, "{:?}", f.ends_px);
}

#[test]
fn a_neighbour_near_one_end_blocks_only_that_grasp_point() {
    let line = [[10.0, 30.0], [110.0, 30.0]];
    let d = draw(130, 60, &[(&line, 3.5)]);
    let mut objects = d.mask.clone();
    // A speck of another object 10 px from the grasp point 20 px in from the left end.
    objects.set(30, 40, true);
    let fibers = analyse_component(
        &d.mask,
        &d.skeleton,
        [0, 0],
        &objects,
        None,
        &GraphParams::default(),
    );
    let f = &fibers[0];
    let left = if f.ends_px[0][0] < f.ends_px[1][0] {
        0
    } else {
        1
    };
    assert!(!f.grasp_points[left].graspable);
    assert!(f.grasp_points[1 - left].graspable);
    let g = f.grasp_points[left].position_px;
    assert!(
        (g[0] - 30.0).abs() < 1.0 && (g[1] - 30.0).abs() < 0.5,
        "{g:?}"
    );
}

#[test]
fn crops_give_the_same_fibers_as_the_full_image() {
    let line = [[30.0, 40.0], [80.0, 60.0]];
    let d = draw(120, 100, &[(&line, 3.5)]);
    let full = analyse(&d);
    let bbox = BoundingBox {
        x: 20,
        y: 30,
        width: 70,
        height: 40,
    };
    let crop = crop_where(&d.mask, &bbox, |_, _| true);
    let skel = crop_where(&d.skeleton, &bbox, |_, _| true);
    let cropped = analyse_component(
        &crop,
        &skel,
        [20, 30],
        &d.mask,
        None,
        &GraphParams::default(),
    );
    assert_eq!(full.len(), cropped.len());
    for (a, b) in full.iter().zip(&cropped) {
        // Coordinates are shifted by the crop origin and back: equal up to rounding.
        for k in 0..2 {
            assert!(dist(a.ends_px[k], b.ends_px[k]) < 1e-9);
            assert!(dist(a.grasp_points[k].position_px, b.grasp_points[k].position_px) < 1e-9);
        }
        assert_eq!(a.centreline_px, b.centreline_px);
        assert_eq!(a.flags, b.flags);
        assert_eq!(a.candidates_px, b.candidates_px);
        assert!((a.measurements.contour_length_px - b.measurements.contour_length_px).abs() < 1e-9);
    }
}

/// The same shapes through the real thinning stage instead of a drawn centreline: its forks at
/// blunt tips and its junction geometry are what the graph method meets in practice.
mod with_thinning {
    use super::*;
    use crate::detector::thinning::thin;

    fn analyse_thinned(d: &Drawn) -> Vec<GraphFiber> {
        let skeleton = thin(&d.mask);
        analyse_component(
            &d.mask,
            &skeleton,
            [0, 0],
            &d.mask,
            None,
            &GraphParams::default(),
        )
    }

    #[test]
    fn u_hook_and_s_ends_within_a_pixel_or_two() {
        let mut u = vec![[30.0, 10.0]];
        u.extend(arc([55.0, 50.0], 25.0, PI, 0.0));
        u.push([80.0, 10.0]);
        let mut hook = vec![[20.0, 100.0], [20.0, 40.0]];
        hook.extend(arc([40.0, 40.0], 20.0, PI, 2.5 * PI).into_iter().skip(1));
        let mut s = arc([40.0, 30.0], 20.0, 0.0, -PI);
        s.extend(
            arc([40.0, 70.0], 20.0, 1.5 * PI, 0.5 * PI)
                .into_iter()
                .skip(1),
        );
        for (name, line, radius, tolerance) in [
            ("U", u, 4.5, 1.5),
            ("hook", hook, 3.5, 2.0),
            ("S", s, 3.5, 2.0),
        ] {
            let d = draw(110, 120, &[(&line, radius)]);
            let fibers = analyse_thinned(&d);
            assert_eq!(fibers.len(), 1, "{name}");
            assert!(fibers[0].flags.is_empty(), "{name}: {:?}", fibers[0].flags);
            let truth = [line[0], *line.last().unwrap()];
            assert_ends(&fibers[0], truth, tolerance);
        }
    }

    #[test]
    fn crossing_and_t_touch_are_entangled() {
        let a = [[10.0, 15.0], [110.0, 85.0]];
        let b = [[15.0, 90.0], [105.0, 10.0]];
        let d = draw(120, 100, &[(&a, 3.5), (&b, 3.5)]);
        let fibers = analyse_thinned(&d);
        assert_eq!(fibers.len(), 2);
        assert!(fibers
            .iter()
            .all(|f| f.flags.contains(&FiberFlag::Crossing)));

        let bar = [[10.0, 20.0], [110.0, 20.0]];
        let stem = [[60.0, 20.0], [60.0, 90.0]];
        let d = draw(120, 100, &[(&bar, 3.5), (&stem, 3.5)]);
        let fibers = analyse_thinned(&d);
        assert!(!fibers.is_empty());
        assert!(fibers
            .iter()
            .all(|f| f.flags.contains(&FiberFlag::Entangled)));
    }

    #[test]
    fn a_fiber_lying_across_another_ends_where_it_sticks_out() {
        // A fiber 7 px wide rests across one 13 px wide and sticks out 12 px beyond its far
        // edge: shorter than the spur rule allows at the crossing, and thinner than a fibril of
        // the wide one, yet it is the thin fiber's end, not a tail.
        let wide = [[10.0, 40.0], [150.0, 40.0]];
        let thin = [[50.0, 130.0], [70.0, 21.0]];
        let d = draw(160, 140, &[(&wide, 6.5), (&thin, 3.5)]);
        let fibers = analyse_thinned(&d);
        assert_eq!(fibers.len(), 2);
        let resting = fibers
            .iter()
            .find(|f| dist(f.ends_px[0], thin[0]).min(dist(f.ends_px[1], thin[0])) < 3.0)
            .expect("the thin fiber");
        assert_ends(resting, [thin[0], thin[1]], 2.0);
    }

    #[test]
    fn border_end_is_marked() {
        let line = [[-20.0, 30.0], [70.0, 40.0]];
        let d = draw(100, 60, &[(&line, 3.5)]);
        let fibers = analyse_thinned(&d);
        assert_eq!(fibers.len(), 1);
        let f = &fibers[0];
        let left = only_border_end(f);
        assert!(
            f.ends_px[left][0] < f.ends_px[1 - left][0],
            "{:?}",
            f.ends_px
        );
        assert!(
            dist(f.ends_px[1 - left], [70.0, 40.0]) < 1.5,
            "{:?}",
            f.ends_px
        );
    }
}

/// The fibril rule for a fiber 9 px wide.
const NINE_PX_FIBER: super::FibrilWidths = super::FibrilWidths {
    body: 5.4,
    fibril: 2.7,
    bent_fibril: 4.5,
    axis_px: 9.0,
};

/// A horizontal centreline of `n` pixels.
fn straight_centreline(n: usize) -> Vec<[usize; 2]> {
    (0..n).map(|x| [x + 10, 20]).collect()
}

#[test]
fn a_fibril_run_at_a_free_end_is_cut_and_a_tapered_tip_is_kept() {
    // Widths along a centreline 9 px wide: a fibril 1 px wide at the start, a taper at the end.
    let mut widths = vec![1.0; 6];
    widths.extend([9.0; 20]);
    widths.extend([5.0, 4.0, 3.0, 2.0]);
    let last = widths.len() - 1;
    let line = straight_centreline(widths.len());
    let range = |closed, at_junction| {
        super::fibril_free_range(&line, &widths, NINE_PX_FIBER, closed, at_junction)
    };
    assert_eq!(range(false, [false, false]), (6, last));
    // An end on a junction, and a closed ring, are left whole.
    assert_eq!(range(false, [true, false]), (0, last));
    assert_eq!(range(true, [false, false]), (0, last));
    // Nothing as wide as the body: kept whole.
    assert_eq!(
        super::fibril_free_range(
            &line[..10],
            &[1.0; 10],
            NINE_PX_FIBER,
            false,
            [false, false]
        ),
        (0, 9)
    );
}

#[test]
fn the_long_taper_of_a_wide_fiber_is_no_fibril() {
    // A fiber 34 px wide whose tip tapers from 20 to 6 px over 40 px: its thin part's median
    // (13 px) is under half the width, and the part turns 35 degrees off the body's axis (a
    // hooked tip), but it is far wider than any fibril, so the tip is kept.
    let rule = super::FibrilWidths::of_fiber(34.0, &GraphParams::default());
    assert_eq!(rule.fibril, 5.0);
    let mut widths: Vec<f64> = (0..40).map(|k| 6.0 + 14.0 * k as f64 / 40.0).collect();
    widths.extend([34.0; 60]);
    let last = widths.len() - 1;
    let mut hooked = straight_centreline(widths.len());
    let turn = 35f64.to_radians();
    for (k, p) in hooked.iter_mut().take(40).enumerate() {
        let back = (40 - k) as f64;
        *p = [
            (50.0 - back * turn.cos()).round() as usize,
            (20.0 + back * turn.sin()).round() as usize,
        ];
    }
    let range = super::fibril_free_range(&hooked, &widths, rule, false, [false, false]);
    assert_eq!(range, (0, last));
    // The same run 3 px wide is a fibril out of the tip and goes.
    let thin: Vec<f64> = widths
        .iter()
        .map(|&w| if w < 34.0 { 3.0 } else { w })
        .collect();
    let range = super::fibril_free_range(&hooked, &thin, rule, false, [false, false]);
    assert_eq!(range, (40, last));
    // A thin fiber keeps its width-relative rule.
    let nine = super::FibrilWidths::of_fiber(9.0, &GraphParams::default());
    assert!((nine.fibril - 2.7).abs() < 1e-12 && (nine.bent_fibril - 4.5).abs() < 1e-12);
}

#[test]
fn a_fibril_out_of_the_point_of_a_taper_is_cut_and_the_taper_kept() {
    // A taper 4 px wide over 14 px (a taper, not a fibril, by the whole run's median), ending
    // in a fibril 1 px wide over the 10 px before it.
    let mut widths = vec![1.0; 10];
    widths.extend([4.0; 14]);
    widths.extend([9.0; 30]);
    let last = widths.len() - 1;
    let line = straight_centreline(widths.len());
    assert_eq!(
        super::fibril_free_range(&line, &widths, NINE_PX_FIBER, false, [false, false]),
        (10, last)
    );
    // A point thin for less than a width is the taper's own, and stays.
    let mut point = vec![1.0; 5];
    point.extend([4.0; 19]);
    point.extend([9.0; 30]);
    assert_eq!(
        super::fibril_free_range(&line, &point, NINE_PX_FIBER, false, [false, false]),
        (0, last)
    );
}

#[test]
fn a_wider_thin_run_is_a_fibril_only_where_it_turns_off_the_axis() {
    // Eight pixels 4 px wide (0.44 fiber widths) at the start, then the body.
    let mut widths = vec![4.0; 8];
    widths.extend([9.0; 30]);
    let last = widths.len() - 1;
    let in_line = straight_centreline(widths.len());
    assert_eq!(
        super::fibril_free_range(&in_line, &widths, NINE_PX_FIBER, false, [false, false]),
        (0, last)
    );
    // The same run leaving the body's axis at 45 degrees: a fibril out of the tip.
    let mut turned = in_line.clone();
    for (k, p) in turned.iter_mut().take(8).enumerate() {
        let back = 8 - k;
        *p = [18 - back, 20 + back];
    }
    assert_eq!(
        super::fibril_free_range(&turned, &widths, NINE_PX_FIBER, false, [false, false]),
        (8, last)
    );
}
