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

/// Unit direction of the centreline at its first pixel, pointing outwards, from the pixels
/// within `fit_length` (arc length) of `centreline[0]`: in the frame of their principal axis, a
/// least-squares parabola, whose slope at the end point is the tangent there. A straight-line
/// fit would give the direction of the chord, half the fitted stretch back, which on a curled
/// end points the extension off the fiber by half the stretch's turn. The parabola is only
/// trusted where the stretch measurably bends: five pixels or more, a mean squared deviation
/// from the straight axis above 0.1 px² (a straight line rounded to pixels stays under about
/// 0.07; a 10 px stretch of a circle of radius 20 reaches 0.1), and a slope under 45° in the
/// axis frame. Otherwise the principal axis is the tangent: on a straight stretch the
/// parabola's end slope would follow the staircase (a few degrees off on average, against under
/// one for the axis). `None` when there are fewer than two pixels to fit.
pub fn end_tangent(centreline: &[[usize; 2]], fit_length: f64) -> Option<[f64; 2]> {
    let mut points: Vec<[f64; 2]> = vec![to_f64(*centreline.first()?)];
    let mut arc = 0.0;
    for w in centreline.windows(2) {
        let (a, b) = (to_f64(w[0]), to_f64(w[1]));
        arc += ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        if arc > fit_length && points.len() >= 2 {
            break;
        }
        points.push(b);
    }
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points
        .iter()
        .fold([0.0, 0.0], |m, p| [m[0] + p[0] / n, m[1] + p[1] / n]);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in &points {
        let (dx, dy) = (p[0] - mean[0], p[1] - mean[1]);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    // Principal axis of the 2x2 scatter matrix.
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let mut axis = [angle.cos(), angle.sin()];
    let outward = [points[0][0] - mean[0], points[0][1] - mean[1]];
    if axis[0] * outward[0] + axis[1] * outward[1] < 0.0 {
        axis = [-axis[0], -axis[1]];
    }
    let normal = [-axis[1], axis[0]];
    let frame: Vec<(f64, f64)> = points
        .iter()
        .map(|p| {
            let (dx, dy) = (p[0] - mean[0], p[1] - mean[1]);
            (dx * axis[0] + dy * axis[1], dx * normal[0] + dy * normal[1])
        })
        .collect();
    let straight_residual = frame.iter().map(|&(_, v)| v * v).sum::<f64>() / n;
    let slope = if frame.len() >= 5 && straight_residual > 0.1 {
        parabola_fit(&frame).map(|(_, b, c)| b + 2.0 * c * frame[0].0)
    } else {
        None
    };
    match slope {
        Some(m) if m.abs() <= 1.0 => {
            let norm = (1.0 + m * m).sqrt();
            Some([
                (axis[0] + m * normal[0]) / norm,
                (axis[1] + m * normal[1]) / norm,
            ])
        }
        _ => Some(axis),
    }
}

/// Coefficients `(a, b, c)` of the least-squares parabola `v = a + b u + c u^2` through
/// `(u, v)`; `None` when the normal equations are singular.
fn parabola_fit(points: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    // Normal equations in the moments of u.
    let mut s = [0.0f64; 5];
    let mut t = [0.0f64; 3];
    for &(u, v) in points {
        let mut p = 1.0;
        for (k, sk) in s.iter_mut().enumerate() {
            *sk += p;
            if k < 3 {
                t[k] += p * v;
            }
            p *= u;
        }
    }
    let m = [[s[0], s[1], s[2]], [s[1], s[2], s[3]], [s[2], s[3], s[4]]];
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(m);
    if d.abs() < 1e-9 * s[4].max(1.0) {
        return None;
    }
    let with = |col: usize| {
        let mut r = m;
        for row in 0..3 {
            r[row][col] = t[row];
        }
        det(r) / d
    };
    Some((with(0), with(1), with(2)))
}

/// Marching step along the tangent, pixels; the crossing is then refined by bisection.
const STEP: f64 = 0.25;

/// Carries the end `centreline[0]` along its tangent (fitted over `fit_length` pixels of arc) to
/// where the bilinear mask drops below 0.5, at most `max_extension` pixels. `component` must hold
/// only the fiber's own component, so the tip never runs into a neighbour.
///
/// ```
/// use fiber_ends::detector::Mask;
/// use fiber_ends::detector::graph::tip::extend_tip;
/// // A bar 5 px wide from x = 1 to x = 12; its centreline stops at x = 9.
/// let mut bar = Mask::new(15, 7);
/// for y in 1..6 { for x in 1..13 { bar.set(x, y, true); } }
/// let centreline: Vec<[usize; 2]> = (3..10).rev().map(|x| [x, 3]).collect();
/// let end = extend_tip(&bar, &centreline, 6.0, 10.0);
/// assert!((end.tip[0] - 12.5).abs() < 1e-6 && (end.tip[1] - 3.0).abs() < 1e-9);
/// ```
pub fn extend_tip(
    component: &Mask,
    centreline: &[[usize; 2]],
    fit_length: f64,
    max_extension: f64,
) -> TipExtension {
    let Some(&first) = centreline.first() else {
        return TipExtension {
            tip: [0.0, 0.0],
            direction: [0.0, 0.0],
            extension: 0.0,
        };
    };
    let start = to_f64(first);
    let Some(direction) = end_tangent(centreline, fit_length) else {
        return TipExtension {
            tip: start,
            direction: [0.0, 0.0],
            extension: 0.0,
        };
    };
    let at = |t: f64| [start[0] + t * direction[0], start[1] + t * direction[1]];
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
    TipExtension {
        tip: at(inner),
        direction,
        extension: inner,
    }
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
        let pts: Vec<[usize; 2]> = (0..=12)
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
        let end = extend_tip(&m, &centreline, 10.5, 14.0);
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
        let end = extend_tip(&m, &centreline, 4.0, 100.0);
        assert!(bilinear(&m, end.tip[0], end.tip[1]) >= 0.5);
        assert!((end.tip[0] - 8.5).abs() < 1e-6);
        let capped = extend_tip(&m, &centreline, 4.0, 0.5);
        assert!((capped.extension - 0.5).abs() < 1e-12);
        // A single pixel has no direction: the tip stays put.
        let lone = extend_tip(&m, &[[2, 2]], 4.0, 5.0);
        assert_eq!(lone.tip, [2.0, 2.0]);
        assert_eq!(lone.direction, [0.0, 0.0]);
    }
}
