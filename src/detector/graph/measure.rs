//! Per-fiber measurements along the centreline (contour length, end-to-end distance, width
//! profile, curl index, kinks) and grasp points near each end with their graspability; beyond
//! the paper (issue 6, "Measurements fiber researchers use" and "Grasp points and graspability").

use crate::detector::{FiberMeasurements, GraspPoint, Mask};

/// Half-width, in points, of the moving average that takes the pixel staircase out of the
/// centreline before lengths and directions are measured: a chain of axial and diagonal steps
/// overstates the length of a line at 22.5° by 8 %, the smoothed one by well under 1 %.
const SMOOTHING_HALF_WINDOW: usize = 3;

/// Euclidean length of a polyline.
pub fn polyline_length(points: &[[f64; 2]]) -> f64 {
    points.windows(2).map(|w| distance(w[0], w[1])).sum()
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
}

/// Moving average over `2 h + 1` points, the window shrinking symmetrically near the ends so the
/// two end points stay where they are.
pub fn smooth(points: &[[f64; 2]], h: usize) -> Vec<[f64; 2]> {
    let n = points.len();
    (0..n)
        .map(|i| {
            let k = h.min(i).min(n - 1 - i);
            let window = &points[i - k..=i + k];
            let m = window.len() as f64;
            window
                .iter()
                .fold([0.0, 0.0], |s, p| [s[0] + p[0] / m, s[1] + p[1] / m])
        })
        .collect()
}

/// Cumulative arc length at each point.
fn arc_positions(points: &[[f64; 2]]) -> Vec<f64> {
    let mut arc = Vec::with_capacity(points.len());
    let mut s = 0.0;
    for (i, &p) in points.iter().enumerate() {
        if i > 0 {
            s += distance(points[i - 1], p);
        }
        arc.push(s);
    }
    arc
}

/// The point at arc length `s` (clamped to the polyline), linearly interpolated.
pub fn point_at(points: &[[f64; 2]], arc: &[f64], s: f64) -> [f64; 2] {
    let Some(&last) = points.last() else {
        return [0.0, 0.0];
    };
    let s = s.clamp(0.0, arc.last().copied().unwrap_or(0.0));
    let i = arc.partition_point(|&a| a <= s);
    if i == 0 {
        return points[0];
    }
    if i >= points.len() {
        return last;
    }
    let (a, b) = (points[i - 1], points[i]);
    let span = arc[i] - arc[i - 1];
    let t = if span > 0.0 {
        (s - arc[i - 1]) / span
    } else {
        0.0
    };
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

fn unit(a: [f64; 2], b: [f64; 2]) -> Option<[f64; 2]> {
    let d = distance(a, b);
    (d > 1e-12).then(|| [(b[0] - a[0]) / d, (b[1] - a[1]) / d])
}

/// Sharp local changes of direction: at each arc position, the chord from `window` before to the
/// point and the chord from the point to `window` after turn by more than `angle_deg`. A run of
/// consecutive positions above the threshold is one kink. Positions are one pixel apart.
pub fn count_kinks(points: &[[f64; 2]], window: f64, angle_deg: f64) -> usize {
    let arc = arc_positions(points);
    let total = arc.last().copied().unwrap_or(0.0);
    if total < 2.0 * window {
        return 0;
    }
    let cos_limit = angle_deg.to_radians().cos();
    let mut kinks = 0;
    let mut inside = false;
    let mut s = window;
    while s <= total - window {
        let (before, here, after) = (
            point_at(points, &arc, s - window),
            point_at(points, &arc, s),
            point_at(points, &arc, s + window),
        );
        let sharp = match (unit(before, here), unit(here, after)) {
            (Some(u), Some(v)) => u[0] * v[0] + u[1] * v[1] < cos_limit,
            _ => false,
        };
        if sharp && !inside {
            kinks += 1;
        }
        inside = sharp;
        s += 1.0;
    }
    kinks
}

/// The measurements of a fiber whose centreline runs through `points` (end to end, the two ends
/// included), with the fiber width known at some of them: `widths[k] = (index into points,
/// width)`, in order.
pub fn measure(
    points: &[[f64; 2]],
    widths: &[(usize, f64)],
    kink_window: f64,
    kink_angle_deg: f64,
    profile_step: f64,
) -> FiberMeasurements {
    let smoothed = smooth(points, SMOOTHING_HALF_WINDOW);
    let contour_length_px = polyline_length(&smoothed);
    let end_to_end_px = match (points.first(), points.last()) {
        (Some(&a), Some(&b)) => distance(a, b),
        _ => 0.0,
    };
    let arc = arc_positions(&smoothed);
    let mut width_profile_px = Vec::new();
    if !widths.is_empty() {
        // The width at the measured point nearest each step of the profile.
        let mut k = 0;
        let mut s = 0.0;
        while s <= contour_length_px + 1e-9 {
            while k + 1 < widths.len()
                && (arc[widths[k + 1].0] - s).abs() <= (arc[widths[k].0] - s).abs()
            {
                k += 1;
            }
            width_profile_px.push(widths[k].1);
            s += profile_step;
        }
    }
    let mean_width_px = if widths.is_empty() {
        0.0
    } else {
        widths.iter().map(|w| w.1).sum::<f64>() / widths.len() as f64
    };
    let curl_index = if end_to_end_px > 0.0 {
        contour_length_px / end_to_end_px - 1.0
    } else {
        0.0
    };
    FiberMeasurements {
        contour_length_px,
        end_to_end_px,
        mean_width_px,
        width_profile_px,
        curl_index,
        kinks: count_kinks(&smoothed, kink_window, kink_angle_deg),
    }
}

/// What the graspability of a grasp point depends on besides its surroundings.
#[derive(Clone, Copy, Debug)]
pub struct GraspRules {
    pub offset: f64,
    pub clearance_radius: f64,
    pub min_length: f64,
}

/// The grasp point `rules.offset` inward from the start of `points` (reverse `points` for the
/// other end), the fiber direction there pointing towards the end, and whether it can be grasped:
/// no pixel of `obstacles` within `rules.clearance_radius` (pixels of `obstacles` for which
/// `is_own` holds are the fiber itself), the circle inside the image, the fiber at least
/// `rules.min_length` long, and `allowed` (not entangled, this end not cut by the border).
pub fn grasp_point(
    points: &[[f64; 2]],
    obstacles: &Mask,
    is_own: impl Fn(usize, usize) -> bool,
    rules: GraspRules,
    allowed: bool,
) -> GraspPoint {
    let smoothed = smooth(points, SMOOTHING_HALF_WINDOW);
    let arc = arc_positions(&smoothed);
    let length = arc.last().copied().unwrap_or(0.0);
    let s = rules.offset.min(length);
    let position = point_at(&smoothed, &arc, s);
    // Direction from a little further in towards a little further out, at least a pixel apart.
    let reach = (0.25 * rules.offset).max(2.0);
    let outer = point_at(&smoothed, &arc, (s - reach).max(0.0));
    let inner = point_at(&smoothed, &arc, (s + reach).min(length));
    let direction = unit(inner, outer).unwrap_or([0.0, 0.0]);
    let graspable = allowed
        && length >= rules.min_length
        && clearance_free(position, rules.clearance_radius, obstacles, &is_own);
    GraspPoint {
        position_px: position,
        direction,
        graspable,
    }
}

/// Whether the disc of `radius` around `centre` lies inside the image and holds no obstacle
/// pixel other than the fiber's own.
pub fn clearance_free(
    centre: [f64; 2],
    radius: f64,
    obstacles: &Mask,
    is_own: impl Fn(usize, usize) -> bool,
) -> bool {
    let (w, h) = (obstacles.width as f64, obstacles.height as f64);
    if centre[0] - radius < -0.5
        || centre[1] - radius < -0.5
        || centre[0] + radius > w - 0.5
        || centre[1] + radius > h - 0.5
    {
        return false;
    }
    let (x0, x1) = ((centre[0] - radius).ceil(), (centre[0] + radius).floor());
    let (y0, y1) = ((centre[1] - radius).ceil(), (centre[1] + radius).floor());
    let r2 = radius * radius;
    let mut y = y0;
    while y <= y1 {
        let mut x = x0;
        while x <= x1 {
            let (dx, dy) = (x - centre[0], y - centre[1]);
            if dx * dx + dy * dy <= r2 {
                let (xi, yi) = (x as usize, y as usize);
                if obstacles.get(xi, yi) && !is_own(xi, yi) {
                    return false;
                }
            }
            x += 1.0;
        }
        y += 1.0;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn arc_points(radius: f64, from: f64, to: f64) -> Vec<[f64; 2]> {
        // Pixel centres of a rasterised circular arc, one per step of about a pixel.
        let n = ((to - from).abs() * radius).ceil() as usize;
        let mut pts: Vec<[f64; 2]> = Vec::new();
        for k in 0..=n {
            let t = from + (to - from) * k as f64 / n as f64;
            let p = [
                (50.0 + radius * t.cos()).round(),
                (50.0 + radius * t.sin()).round(),
            ];
            if pts.last() != Some(&p) {
                pts.push(p);
            }
        }
        pts
    }

    #[test]
    fn straight_staircase_measures_its_true_length() {
        // A line at atan(1/2) ≈ 26.6°, rasterised: 40 px across, 20 down.
        let pts: Vec<[f64; 2]> = (0..=40)
            .map(|x| [x as f64, (x as f64 / 2.0).round()])
            .collect();
        let m = measure(&pts, &[], 6.0, 45.0, 5.0);
        let truth = (40f64.powi(2) + 20f64.powi(2)).sqrt();
        assert!(
            (m.contour_length_px - truth).abs() / truth < 0.01,
            "{}",
            m.contour_length_px
        );
        assert!((m.end_to_end_px - truth).abs() < 1e-9);
        assert!(m.curl_index.abs() < 0.01);
        assert_eq!(m.kinks, 0);
    }

    #[test]
    fn semicircle_has_curl_pi_over_2_minus_1() {
        let pts = arc_points(30.0, 0.0, PI);
        let m = measure(&pts, &[], 6.0, 45.0, 5.0);
        let expected = PI / 2.0 - 1.0;
        assert!((m.curl_index - expected).abs() < 0.02, "{}", m.curl_index);
        assert_eq!(m.kinks, 0);
    }

    #[test]
    fn a_right_angle_and_a_hairpin_are_kinks() {
        let mut pts: Vec<[f64; 2]> = (0..30).map(|x| [x as f64, 0.0]).collect();
        pts.extend((0..30).map(|y| [30.0, y as f64]));
        assert_eq!(measure(&pts, &[], 6.0, 45.0, 5.0).kinks, 1);
        pts.extend((0..30).map(|x| [30.0 - x as f64, 30.0]));
        assert_eq!(measure(&pts, &[], 6.0, 45.0, 5.0).kinks, 2);
        assert_eq!(measure(&pts, &[], 6.0, 100.0, 5.0).kinks, 0);
    }

    #[test]
    fn width_profile_follows_the_measured_widths() {
        let pts: Vec<[f64; 2]> = (0..=20).map(|x| [x as f64, 0.0]).collect();
        let widths: Vec<(usize, f64)> = (1..20)
            .map(|i| (i, if i < 10 { 4.0 } else { 8.0 }))
            .collect();
        let m = measure(&pts, &widths, 6.0, 45.0, 5.0);
        assert_eq!(m.width_profile_px, vec![4.0, 4.0, 8.0, 8.0, 8.0]);
        assert!((m.mean_width_px - (9.0 * 4.0 + 10.0 * 8.0) / 19.0).abs() < 1e-12);
    }

    #[test]
    fn grasp_point_lies_inward_and_needs_clearance() {
        let pts: Vec<[f64; 2]> = (10..=90).map(|x| [x as f64, 50.0]).collect();
        let mut obstacles = Mask::new(100, 100);
        for x in 10..=90 {
            obstacles.set(x, 50, true);
        }
        let own = |_x: usize, y: usize| y == 50;
        let rules = GraspRules {
            offset: 20.0,
            clearance_radius: 8.0,
            min_length: 60.0,
        };
        let g = grasp_point(&pts, &obstacles, own, rules, true);
        assert!((g.position_px[0] - 30.0).abs() < 1e-9 && (g.position_px[1] - 50.0).abs() < 1e-9);
        assert!((g.direction[0] + 1.0).abs() < 1e-9, "{:?}", g.direction);
        assert!(g.graspable);
        // Another object 7 px away blocks the jaws; 9 px away does not.
        obstacles.set(30, 57, true);
        assert!(!grasp_point(&pts, &obstacles, own, rules, true).graspable);
        obstacles.set(30, 57, false);
        obstacles.set(30, 59, true);
        assert!(grasp_point(&pts, &obstacles, own, rules, true).graspable);
        // Not allowed (entangled / border end), or too short.
        assert!(!grasp_point(&pts, &obstacles, own, rules, false).graspable);
        let short = GraspRules {
            min_length: 100.0,
            ..rules
        };
        assert!(!grasp_point(&pts, &obstacles, own, short, true).graspable);
        // A circle through the image border is not clear.
        assert!(!clearance_free([5.0, 50.0], 8.0, &obstacles, own));
    }
}
