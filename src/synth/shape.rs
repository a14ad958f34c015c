//! One fiber's geometry in its own frame: centreline, width profile, rough
//! edges, fibril tails, pits and cracks.
//!
//! The centreline is sampled every pixel of arc length and runs all the way to
//! the physical tips: the body radius falls to zero at both ends (a rounded cut
//! end or a tapered tip), so the first and last centreline points are the ends
//! a gripper must find. Fibril tails stick out of the body and are not part of
//! the centreline.

use std::f64::consts::PI;

use super::rng::SynthRng;
use super::scenario::CurlMix;

/// A thin strand of fibrils attached to a fiber.
#[derive(Clone, Debug)]
pub struct Tail {
    pub points: Vec<[f64; 2]>,
    pub radius: Vec<f64>,
    /// Absorbance relative to the parent fiber's.
    pub relative_absorbance: f64,
}

/// A light spot (pit) in the fiber wall, in (arc position, signed offset) pixels.
#[derive(Clone, Copy, Debug)]
pub struct Pit {
    pub s: f64,
    pub v: f64,
    pub radius: f64,
    pub depth: f64,
}

/// A thin light line in the fiber wall, in (arc position, signed offset) pixels.
#[derive(Clone, Copy, Debug)]
pub struct Crack {
    pub s: f64,
    pub v: f64,
    /// Direction in the (s, v) plane, radians; 0 is along the fiber.
    pub angle: f64,
    pub half_length: f64,
    pub half_width: f64,
    pub depth: f64,
}

/// A fiber (or a fine) ready to be placed and rendered.
#[derive(Clone, Debug)]
pub struct FiberShape {
    /// Centreline, one sample per pixel of arc length.
    pub points: Vec<[f64; 2]>,
    /// Body radius without edge roughness, per centreline sample.
    pub radius: Vec<f64>,
    /// Radius to the left edge (positive offset side), with roughness.
    pub radius_left: Vec<f64>,
    /// Radius to the right edge, with roughness.
    pub radius_right: Vec<f64>,
    /// Wall absorbance per centreline sample (fraction of light absorbed).
    pub absorbance: Vec<f64>,
    /// How much lighter the lumen (centre line) is, 0..1.
    pub lumen_depth: f64,
    /// Width of the lumen relative to the radius.
    pub lumen_width: f64,
    pub tails: Vec<Tail>,
    pub pits: Vec<Pit>,
    pub cracks: Vec<Crack>,
}

/// What kind of particle to build.
#[derive(Clone, Copy, Debug)]
pub struct ShapeSpec {
    pub length_px: f64,
    pub width_px: f64,
    pub absorbance: f64,
    pub curl: Curl,
    /// Scales the number and length of fibril tails (1 = typical chemical pulp fiber).
    pub fibrillation: f64,
}

/// The curvature model of one centreline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Curl {
    Straight,
    Gentle,
    Bent,
    U,
    Hook,
    S,
    NearLoop,
}

impl Curl {
    pub(crate) fn draw(mix: CurlMix, rng: &mut SynthRng) -> Curl {
        match mix {
            CurlMix::Straight => Curl::Straight,
            CurlMix::Gentle => {
                if rng.chance(0.2) {
                    Curl::Bent
                } else {
                    Curl::Gentle
                }
            }
            CurlMix::Curled => match rng.int(0, 3) {
                0 => Curl::U,
                1 => Curl::Hook,
                2 => Curl::S,
                _ => Curl::NearLoop,
            },
        }
    }
}

/// Gaussian bumps of curvature: (centre as fraction of length, spread as
/// fraction of length, total turning angle in radians).
fn curvature_bumps(curl: Curl, rng: &mut SynthRng) -> Vec<(f64, f64, f64)> {
    let deg = PI / 180.0;
    let sign = rng.sign();
    match curl {
        Curl::Straight | Curl::Gentle => Vec::new(),
        Curl::Bent => vec![(
            rng.uniform(0.25, 0.75),
            rng.uniform(0.08, 0.25),
            sign * rng.uniform(50.0, 110.0) * deg,
        )],
        Curl::U => vec![(
            rng.uniform(0.35, 0.65),
            rng.uniform(0.07, 0.18),
            sign * rng.uniform(150.0, 200.0) * deg,
        )],
        Curl::Hook => {
            let at = if rng.chance(0.5) {
                rng.uniform(0.72, 0.88)
            } else {
                rng.uniform(0.12, 0.28)
            };
            vec![(
                at,
                rng.uniform(0.03, 0.07),
                sign * rng.uniform(110.0, 200.0) * deg,
            )]
        }
        Curl::S => vec![
            (
                rng.uniform(0.22, 0.38),
                rng.uniform(0.05, 0.12),
                sign * rng.uniform(90.0, 160.0) * deg,
            ),
            (
                rng.uniform(0.62, 0.78),
                rng.uniform(0.05, 0.12),
                -sign * rng.uniform(90.0, 160.0) * deg,
            ),
        ],
        Curl::NearLoop => vec![(
            rng.uniform(0.42, 0.58),
            rng.uniform(0.14, 0.22),
            sign * rng.uniform(260.0, 320.0) * deg,
        )],
    }
}

/// Random curvature (rad/px): a smooth series plus the shape's bumps and a few kinks.
fn curvature(curl: Curl, n: usize, rng: &mut SynthRng) -> Vec<f64> {
    let (corr, sigma) = match curl {
        Curl::Straight => (rng.uniform(120.0, 250.0), rng.uniform(0.0005, 0.0014)),
        Curl::Gentle => (rng.uniform(100.0, 220.0), rng.uniform(0.0012, 0.0030)),
        _ => (rng.uniform(80.0, 200.0), rng.uniform(0.0010, 0.0025)),
    };
    let mut kappa = rng.smooth_series(n, corr, sigma);
    let len = n as f64;
    for (centre, spread, turn) in curvature_bumps(curl, rng) {
        add_bump(&mut kappa, centre * len, (spread * len).max(2.0), turn);
    }
    // Kinks: short sharp changes of direction (dislocations, fold marks).
    for _ in 0..rng.poisson(len / 900.0) {
        let at = rng.uniform(0.15, 0.85) * len;
        let turn = rng.sign() * rng.uniform(10.0, 35.0) * PI / 180.0;
        add_bump(&mut kappa, at, rng.uniform(1.5, 4.0), turn);
    }
    kappa
}

fn add_bump(kappa: &mut [f64], centre: f64, spread: f64, turn: f64) {
    let norm = turn / (spread * (2.0 * PI).sqrt());
    for (i, k) in kappa.iter_mut().enumerate() {
        let z = (i as f64 - centre) / spread;
        if z.abs() < 5.0 {
            *k += norm * (-0.5 * z * z).exp();
        }
    }
}

/// Integrates curvature into a polyline starting at the origin, heading along +x.
pub fn integrate(kappa: &[f64]) -> Vec<[f64; 2]> {
    let mut points = Vec::with_capacity(kappa.len());
    let (mut x, mut y, mut heading) = (0.0f64, 0.0f64, 0.0f64);
    for (i, &k) in kappa.iter().enumerate() {
        if i > 0 {
            // Midpoint rule: the chord of a step with half the turn applied.
            heading += 0.5 * k;
            x += heading.cos();
            y += heading.sin();
            heading += 0.5 * k;
        }
        points.push([x, y]);
    }
    points
}

/// Whether two parts of the centreline far apart along the fiber come closer
/// than `clearance` (the fiber would touch itself).
fn touches_itself(points: &[[f64; 2]], min_arc: usize, clearance: f64) -> bool {
    let step = 3;
    let c2 = clearance * clearance;
    for i in (0..points.len()).step_by(step) {
        for j in ((i + min_arc)..points.len()).step_by(step) {
            let dx = points[i][0] - points[j][0];
            let dy = points[i][1] - points[j][1];
            if dx * dx + dy * dy < c2 {
                return true;
            }
        }
    }
    false
}

/// Radius factor near a tip, `s` pixels from it.
#[derive(Clone, Copy, Debug)]
enum Tip {
    /// A cut or broken end: a rounded cap one radius long.
    Blunt,
    /// A natural tapered tip over `length` pixels.
    Tapered { length: f64 },
}

impl Tip {
    fn factor(self, s: f64, radius: f64) -> f64 {
        match self {
            Tip::Blunt => {
                let cap = radius.max(1.0);
                if s >= cap {
                    1.0
                } else {
                    let q = 1.0 - s / cap;
                    (1.0 - q * q).max(0.0).sqrt()
                }
            }
            Tip::Tapered { length } => {
                if s >= length {
                    1.0
                } else {
                    (s / length).max(0.0).powf(0.6)
                }
            }
        }
    }
}

/// Builds a fiber's shape. Retries the centreline a few times to avoid a fiber
/// touching itself; the last try is straightened if the curl cannot fit.
pub fn build(spec: &ShapeSpec, rng: &mut SynthRng) -> FiberShape {
    let n = (spec.length_px.round() as usize).max(4);
    let width = spec.width_px;
    let mut points = Vec::new();
    for attempt in 0..8 {
        let curl = if attempt == 7 {
            Curl::Gentle
        } else {
            spec.curl
        };
        let kappa = curvature(curl, n, rng);
        points = integrate(&kappa);
        let min_arc = (3.0 * width).max(20.0) as usize + 10;
        if !touches_itself(&points, min_arc, width + 8.0) {
            break;
        }
    }
    let mean_radius = 0.5 * width;

    // Width: slow variation, twists of collapsed ribbons, tips.
    let corr = rng.uniform(60.0, 160.0);
    let slow = rng.smooth_series(n, corr, 0.10);
    let mut twist = vec![1.0; n];
    for _ in 0..rng.poisson(n as f64 / 350.0) {
        let at = rng.uniform(0.1, 0.9) * n as f64;
        let narrow = rng.uniform(0.45, 0.75);
        let half = rng.uniform(0.6, 1.2) * width;
        for (i, t) in twist.iter_mut().enumerate() {
            let z = (i as f64 - at) / half;
            *t *= 1.0 - (1.0 - narrow) * (-z * z).exp();
        }
    }
    let mut tip = || {
        if rng.chance(0.5) {
            Tip::Blunt
        } else {
            Tip::Tapered {
                length: rng.uniform(1.5, 4.0) * width,
            }
        }
    };
    let (tip_start, tip_end) = (tip(), tip());
    let last = (n - 1) as f64;
    let radius: Vec<f64> = (0..n)
        .map(|i| {
            let s = i as f64;
            let r = mean_radius * (1.0 + slow[i]).max(0.6) * twist[i];
            r * tip_start.factor(s, r) * tip_end.factor(last - s, r)
        })
        .collect();

    // Rough edges: independent small-scale wobble on each side, faded at the tips.
    let roughness = rng.uniform(0.15, 0.6);
    let side = |rng: &mut SynthRng| -> Vec<f64> {
        let corr = rng.uniform(3.0, 9.0);
        let wobble = rng.smooth_series(n, corr, roughness);
        radius
            .iter()
            .zip(&wobble)
            .map(|(&r, &w)| (r + w * (r / mean_radius).min(1.0)).max(0.0))
            .collect()
    };
    let radius_left = side(rng);
    let radius_right = side(rng);

    let corr = rng.uniform(40.0, 90.0);
    let shade = rng.smooth_series(n, corr, 0.07);
    let absorbance = shade
        .iter()
        .map(|d| (spec.absorbance * (1.0 + d)).clamp(0.01, 0.95))
        .collect();

    let mut shape = FiberShape {
        points,
        radius,
        radius_left,
        radius_right,
        absorbance,
        lumen_depth: rng.uniform(0.08, 0.35),
        lumen_width: rng.uniform(0.2, 0.4),
        tails: Vec::new(),
        pits: Vec::new(),
        cracks: Vec::new(),
    };
    add_tails(&mut shape, spec, rng);
    add_pits_and_cracks(&mut shape, rng);
    shape
}

fn unit_tangent(points: &[[f64; 2]], i: usize) -> [f64; 2] {
    let a = points[i.saturating_sub(2)];
    let b = points[(i + 2).min(points.len() - 1)];
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = (dx * dx + dy * dy).sqrt().max(1e-9);
    [dx / len, dy / len]
}

/// Left normal for a tangent in image coordinates (the side `radius_left` describes).
pub fn left_normal(t: [f64; 2]) -> [f64; 2] {
    [t[1], -t[0]]
}

fn rotate(v: [f64; 2], angle: f64) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

fn tail_from(
    base: [f64; 2],
    direction: [f64; 2],
    length: f64,
    base_radius: f64,
    relative_absorbance: f64,
    rng: &mut SynthRng,
) -> Tail {
    let n = (length.round() as usize).max(3);
    let bend = rng.normal() * 0.02;
    let mut heading = direction[1].atan2(direction[0]);
    let (mut x, mut y) = (base[0], base[1]);
    let mut points = Vec::with_capacity(n);
    let mut radius = Vec::with_capacity(n);
    for i in 0..n {
        if i > 0 {
            heading += bend + rng.normal() * 0.03;
            x += heading.cos();
            y += heading.sin();
        }
        points.push([x, y]);
        let f = i as f64 / (n - 1) as f64;
        radius.push(base_radius * (1.0 - f).powf(0.5) + 0.15);
    }
    Tail {
        points,
        radius,
        relative_absorbance,
    }
}

/// Fibril bundles: some out of the tips (they give the skeleton spurs next to
/// the true end, paper Figure 4) and some along the sides.
fn add_tails(shape: &mut FiberShape, spec: &ShapeSpec, rng: &mut SynthRng) {
    let n = shape.points.len();
    let width = spec.width_px;
    let fib = spec.fibrillation;
    for end in 0..2 {
        if !rng.chance((0.5 * fib).min(0.95)) {
            continue;
        }
        for _ in 0..rng.int(1, 2) {
            let from_tip = rng.uniform(0.2, 1.5) * width;
            let from_tip = from_tip.min(n as f64 / 4.0);
            let i = if end == 0 {
                from_tip as usize
            } else {
                n - 1 - from_tip as usize
            };
            let t = unit_tangent(&shape.points, i);
            let outward = if end == 0 { [-t[0], -t[1]] } else { t };
            let side = rng.sign();
            let nrm = left_normal(t);
            let r = if side > 0.0 {
                shape.radius_left[i]
            } else {
                shape.radius_right[i]
            };
            let p = shape.points[i];
            let base = [
                p[0] + nrm[0] * side * r * 0.6,
                p[1] + nrm[1] * side * r * 0.6,
            ];
            // Turn the outward tangent towards the tail's side.
            let towards_side = if end == 0 { -side } else { side };
            let angle = towards_side * rng.uniform(20.0, 75.0) * PI / 180.0;
            let dir = rotate(outward, -angle);
            let length = (rng.uniform(0.6, 2.5) * width * fib.sqrt()).clamp(6.0, 50.0);
            let tail = tail_from(
                base,
                dir,
                length + r * 0.6,
                rng.uniform(0.6, 1.5),
                rng.uniform(0.5, 0.9),
                rng,
            );
            shape.tails.push(tail);
        }
    }
    for _ in 0..rng.poisson(n as f64 / 300.0 * fib) {
        let i = rng.int(n / 10, n - 1 - n / 10);
        let t = unit_tangent(&shape.points, i);
        let side = rng.sign();
        let nrm = left_normal(t);
        let r = if side > 0.0 {
            shape.radius_left[i]
        } else {
            shape.radius_right[i]
        };
        if r < 1.0 {
            continue;
        }
        let p = shape.points[i];
        let base = [
            p[0] + nrm[0] * side * r * 0.6,
            p[1] + nrm[1] * side * r * 0.6,
        ];
        let along = if rng.chance(0.5) { t } else { [-t[0], -t[1]] };
        // Angle between the tail and the fiber axis, measured towards the tail's side.
        let angle = rng.uniform(25.0, 80.0) * PI / 180.0;
        let out = [nrm[0] * side, nrm[1] * side];
        let dir = [
            along[0] * angle.cos() + out[0] * angle.sin(),
            along[1] * angle.cos() + out[1] * angle.sin(),
        ];
        let length = (rng.uniform(0.3, 1.5) * width * fib.sqrt()).clamp(4.0, 30.0);
        let tail = tail_from(
            base,
            dir,
            length + r * 0.4,
            rng.uniform(0.5, 1.2),
            rng.uniform(0.4, 0.8),
            rng,
        );
        shape.tails.push(tail);
    }
}

/// Pits (light spots) and cracks (light lines) inside the body; most stay
/// inside the outline, so filling holes closes them, as in the paper's images.
fn add_pits_and_cracks(shape: &mut FiberShape, rng: &mut SynthRng) {
    let n = shape.points.len();
    let len = n as f64;
    let pitting = rng.uniform(0.0, 1.5);
    for _ in 0..rng.poisson(len / 150.0 * pitting) {
        let i = rng.int(n / 10, n - 1 - n / 10);
        let r = shape.radius[i];
        let radius = rng.uniform(0.7, 2.2).min(0.4 * r);
        if radius < 0.5 {
            continue;
        }
        let room = (0.8 * r - radius).max(0.0);
        shape.pits.push(Pit {
            s: i as f64,
            v: rng.uniform(-room, room),
            radius,
            depth: rng.uniform(0.5, 0.9),
        });
    }
    let cracking = rng.uniform(0.0, 1.5);
    for _ in 0..rng.poisson(len / 400.0 * cracking) {
        let i = rng.int(n / 10, n - 1 - n / 10);
        let r = shape.radius[i];
        if r < 2.0 {
            continue;
        }
        let angle = if rng.chance(0.3) {
            rng.uniform(-0.35, 0.35)
        } else {
            rng.sign() * rng.uniform(50.0, 90.0) * PI / 180.0
        };
        let across = angle.sin().abs();
        let v = rng.uniform(-0.3, 0.3) * r;
        let mut half_length = rng.uniform(0.3, 0.8) * 2.0 * r;
        let notch = rng.chance(0.2);
        if !notch && across > 0.05 {
            half_length = half_length.min((0.85 * r - v.abs()) / across);
        }
        shape.cracks.push(Crack {
            s: i as f64,
            v,
            angle,
            half_length: half_length.max(1.0),
            half_width: rng.uniform(0.4, 0.8),
            depth: rng.uniform(0.6, 0.95),
        });
    }
}

impl FiberShape {
    /// Applies a rotation by `angle` followed by a translation, to every point.
    pub fn transformed(&self, angle: f64, shift: [f64; 2]) -> FiberShape {
        let (s, c) = angle.sin_cos();
        let map = |p: &[f64; 2]| {
            [
                c * p[0] - s * p[1] + shift[0],
                s * p[0] + c * p[1] + shift[1],
            ]
        };
        let mut out = self.clone();
        out.points = self.points.iter().map(map).collect();
        for (tail, orig) in out.tails.iter_mut().zip(&self.tails) {
            tail.points = orig.points.iter().map(map).collect();
        }
        out
    }

    /// Unit tangent at centreline sample `i`.
    pub fn tangent(&self, i: usize) -> [f64; 2] {
        unit_tangent(&self.points, i)
    }

    /// Every point of the body and tails with the radius around it, for
    /// overlap and frame checks.
    pub fn hull_points(&self) -> impl Iterator<Item = ([f64; 2], f64)> + '_ {
        let body = self
            .points
            .iter()
            .enumerate()
            .map(|(i, &p)| (p, self.radius_left[i].max(self.radius_right[i])));
        let tails = self
            .tails
            .iter()
            .flat_map(|t| t.points.iter().copied().zip(t.radius.iter().copied()));
        body.chain(tails)
    }
}

/// A straight bar of constant radius along +x from the origin, without tails,
/// pits or roughness: known geometry for tests.
#[cfg(test)]
pub fn straight_for_tests(length: f64, radius: f64) -> FiberShape {
    let n = length as usize + 1;
    FiberShape {
        points: (0..n).map(|i| [i as f64, 0.0]).collect(),
        radius: vec![radius; n],
        radius_left: vec![radius; n],
        radius_right: vec![radius; n],
        absorbance: vec![0.5; n],
        lumen_depth: 0.0,
        lumen_width: 0.3,
        tails: Vec::new(),
        pits: Vec::new(),
        cracks: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(curl: Curl) -> ShapeSpec {
        ShapeSpec {
            length_px: 500.0,
            width_px: 12.0,
            absorbance: 0.5,
            curl,
            fibrillation: 1.0,
        }
    }

    fn total_turning(points: &[[f64; 2]]) -> f64 {
        let a = unit_tangent(points, 0);
        let b = unit_tangent(points, points.len() - 1);
        let mut sum = 0.0;
        for i in 1..points.len() {
            let t0 = unit_tangent(points, i - 1);
            let t1 = unit_tangent(points, i);
            sum += (t0[0] * t1[1] - t0[1] * t1[0]).atan2(t0[0] * t1[0] + t0[1] * t1[1]);
        }
        let _ = (a, b);
        sum.abs()
    }

    #[test]
    fn centreline_has_one_sample_per_pixel_of_arc() {
        let mut rng = SynthRng::new(5);
        let shape = build(&spec(Curl::U), &mut rng);
        assert_eq!(shape.points.len(), 500);
        for w in shape.points.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            assert!((d - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn radius_vanishes_at_the_tips_so_the_centreline_ends_are_the_fiber_ends() {
        let mut rng = SynthRng::new(9);
        for _ in 0..20 {
            let shape = build(&spec(Curl::Gentle), &mut rng);
            assert!(shape.radius[0] < 0.01);
            assert!(shape.radius[shape.radius.len() - 1] < 0.01);
            let mid = shape.radius[250];
            assert!(mid > 2.0 && mid < 12.0, "mid radius {mid}");
        }
    }

    #[test]
    fn straight_fibers_turn_little_and_curled_ones_a_lot() {
        let mut rng = SynthRng::new(11);
        let straight: Vec<f64> = (0..20)
            .map(|_| total_turning(&build(&spec(Curl::Straight), &mut rng).points))
            .collect();
        let u: Vec<f64> = (0..20)
            .map(|_| total_turning(&build(&spec(Curl::U), &mut rng).points))
            .collect();
        let median = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        assert!(median(&straight) < 0.8, "straight {straight:?}");
        assert!(median(&u) > 2.3, "U {u:?}");
    }

    #[test]
    fn curled_fibers_do_not_touch_themselves() {
        let mut rng = SynthRng::new(13);
        for curl in [Curl::U, Curl::Hook, Curl::S, Curl::NearLoop] {
            for _ in 0..10 {
                let shape = build(&spec(curl), &mut rng);
                assert!(!touches_itself(&shape.points, 46, 12.0 + 7.0), "{curl:?}");
            }
        }
    }
}
