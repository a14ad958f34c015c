//! Rasterisation: fibers and debris to optical density, then light, optics and sensor.
//!
//! Transmitted-light model: every object absorbs a fraction of the light
//! (Beer-Lambert, so overlapping fibers multiply their transmission); the
//! background is an uneven illumination field; the optics blur the image and
//! the sensor adds signal-dependent noise before quantisation.

use super::shape::FiberShape;

/// A rectangle of pixels holding one object's absorbance and its visible mask.
#[derive(Clone, Debug)]
pub struct Patch {
    pub x0: usize,
    pub y0: usize,
    pub width: usize,
    pub height: usize,
    /// Fraction of light absorbed, per pixel.
    pub alpha: Vec<f32>,
    /// Pixels at least half covered by the body or a fibril tail.
    pub mask: Vec<bool>,
}

impl Patch {
    fn empty() -> Patch {
        Patch {
            x0: 0,
            y0: 0,
            width: 0,
            height: 0,
            alpha: Vec::new(),
            mask: Vec::new(),
        }
    }

    fn covering(
        points: impl Iterator<Item = ([f64; 2], f64)>,
        margin: f64,
        frame: (usize, usize),
    ) -> Patch {
        let (mut x_lo, mut y_lo, mut x_hi, mut y_hi) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for (p, r) in points {
            x_lo = x_lo.min(p[0] - r);
            y_lo = y_lo.min(p[1] - r);
            x_hi = x_hi.max(p[0] + r);
            y_hi = y_hi.max(p[1] + r);
        }
        let (w, h) = (frame.0 as f64, frame.1 as f64);
        let x0 = (x_lo - margin).floor().max(0.0);
        let y0 = (y_lo - margin).floor().max(0.0);
        let x1 = (x_hi + margin).ceil().min(w - 1.0);
        let y1 = (y_hi + margin).ceil().min(h - 1.0);
        if !(x0 <= x1 && y0 <= y1) {
            return Patch::empty();
        }
        let (x0, y0) = (x0 as usize, y0 as usize);
        let width = x1 as usize - x0 + 1;
        let height = y1 as usize - y0 + 1;
        Patch {
            x0,
            y0,
            width,
            height,
            alpha: vec![0.0; width * height],
            mask: vec![false; width * height],
        }
    }

    /// Mask value at image coordinates, `false` outside the patch.
    pub fn mask_at(&self, x: isize, y: isize) -> bool {
        let (lx, ly) = (x - self.x0 as isize, y - self.y0 as isize);
        lx >= 0
            && ly >= 0
            && (lx as usize) < self.width
            && (ly as usize) < self.height
            && self.mask[ly as usize * self.width + lx as usize]
    }
}

/// Complementary error function (Abramowitz & Stegun 7.1.26, |error| < 1.5e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let r = poly * (-z * z).exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

/// Fraction of a pixel covered by a blurred edge at signed distance `sdf` (px, negative inside).
fn edge_coverage(sdf: f64, sigma: f64) -> f64 {
    0.5 * erfc(sdf / (std::f64::consts::SQRT_2 * sigma))
}

/// Nearest-segment search result per pixel of a patch.
struct DistanceField {
    sdf: Vec<f32>,
    /// Arc position of the nearest centreline point.
    s: Vec<f32>,
    /// Signed offset from the centreline (positive on the left).
    v: Vec<f32>,
    /// Nominal radius there.
    r: Vec<f32>,
    /// Which polyline won (for tails).
    owner: Vec<u16>,
}

impl DistanceField {
    fn new(len: usize) -> Self {
        DistanceField {
            sdf: vec![f32::INFINITY; len],
            s: vec![0.0; len],
            v: vec![0.0; len],
            r: vec![0.0; len],
            owner: vec![0; len],
        }
    }

    /// Folds in a polyline with a radius per side per point.
    #[allow(clippy::too_many_arguments)]
    fn add_polyline(
        &mut self,
        patch: &Patch,
        points: &[[f64; 2]],
        left: &[f64],
        right: &[f64],
        nominal: &[f64],
        reach: f64,
        owner: u16,
    ) {
        if patch.width == 0 || points.len() < 2 {
            return;
        }
        let (px0, py0) = (patch.x0 as f64, patch.y0 as f64);
        let (pw, ph) = (patch.width as isize, patch.height as isize);
        for i in 0..points.len() - 1 {
            let a = points[i];
            let b = points[i + 1];
            let r_max = left[i].max(left[i + 1]).max(right[i]).max(right[i + 1]);
            let extent = r_max + reach;
            let xa = ((a[0].min(b[0]) - extent - px0).floor() as isize).max(0);
            let xb = ((a[0].max(b[0]) + extent - px0).ceil() as isize).min(pw - 1);
            let ya = ((a[1].min(b[1]) - extent - py0).floor() as isize).max(0);
            let yb = ((a[1].max(b[1]) + extent - py0).ceil() as isize).min(ph - 1);
            if xa > xb || ya > yb {
                continue;
            }
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = (dx * dx + dy * dy).max(1e-12);
            for ly in ya..=yb {
                let y = py0 + ly as f64;
                for lx in xa..=xb {
                    let x = px0 + lx as f64;
                    let (qx, qy) = (x - a[0], y - a[1]);
                    let t = ((qx * dx + qy * dy) / len2).clamp(0.0, 1.0);
                    let (ox, oy) = (qx - t * dx, qy - t * dy);
                    let dist = (ox * ox + oy * oy).sqrt();
                    // Left of travel direction in y-down coordinates: cross < 0.
                    let cross = dx * oy - dy * ox;
                    let on_left = cross <= 0.0;
                    let r_side = if on_left {
                        left[i] + t * (left[i + 1] - left[i])
                    } else {
                        right[i] + t * (right[i + 1] - right[i])
                    };
                    let sdf = dist - r_side;
                    let k = ly as usize * patch.width + lx as usize;
                    if (sdf as f32) < self.sdf[k] {
                        self.sdf[k] = sdf as f32;
                        self.s[k] = (i as f64 + t) as f32;
                        self.v[k] = if on_left { dist as f32 } else { -dist as f32 };
                        self.r[k] = (nominal[i] + t * (nominal[i + 1] - nominal[i])) as f32;
                        self.owner[k] = owner;
                    }
                }
            }
        }
    }
}

fn lerp_at(values: &[f64], s: f64) -> f64 {
    let i = (s.floor() as usize).min(values.len() - 1);
    let j = (i + 1).min(values.len() - 1);
    let f = s - i as f64;
    values[i] * (1.0 - f) + values[j] * f
}

/// Renders one fiber (or fine) with edge blur `defocus` (px) into a patch.
pub fn render_fiber(shape: &FiberShape, defocus: f64, frame: (usize, usize)) -> Patch {
    let sigma = (defocus * defocus + 0.09).sqrt();
    let reach = 3.0 * sigma + 1.0;
    let mut patch = Patch::covering(shape.hull_points(), reach + 1.0, frame);
    if patch.width == 0 {
        return patch;
    }
    let mut body = DistanceField::new(patch.alpha.len());
    body.add_polyline(
        &patch,
        &shape.points,
        &shape.radius_left,
        &shape.radius_right,
        &shape.radius,
        reach,
        0,
    );
    let mut tails = DistanceField::new(patch.alpha.len());
    for (k, tail) in shape.tails.iter().enumerate() {
        tails.add_polyline(
            &patch,
            &tail.points,
            &tail.radius,
            &tail.radius,
            &tail.radius,
            reach,
            k as u16,
        );
    }
    for k in 0..patch.alpha.len() {
        let mut alpha = 0.0f64;
        let mut covered = false;
        let sdf = body.sdf[k] as f64;
        if sdf < reach {
            let s = body.s[k] as f64;
            let v = body.v[k] as f64;
            let r = (body.r[k] as f64).max(0.5);
            let u = (v.abs() / r).min(1.0);
            let lumen = 1.0 - shape.lumen_depth * (-(u / shape.lumen_width).powi(2)).exp();
            let wall = lerp_at(&shape.absorbance, s) * lumen * holes_factor(shape, s, v);
            alpha = edge_coverage(sdf, sigma) * wall;
            covered = sdf <= 0.0;
        }
        let tail_sdf = tails.sdf[k] as f64;
        if tail_sdf < reach {
            let s = tails.s[k] as f64;
            let owner = tails.owner[k] as usize;
            let a_tail = lerp_at(
                &shape.absorbance,
                s.min(shape.absorbance.len() as f64 - 1.0),
            ) * shape.tails[owner].relative_absorbance;
            alpha = alpha.max(edge_coverage(tail_sdf, sigma) * a_tail);
            covered |= tail_sdf <= 0.0;
        }
        patch.alpha[k] = alpha as f32;
        patch.mask[k] = covered;
    }
    patch
}

/// Light let through by pits and cracks at (arc position, offset).
fn holes_factor(shape: &FiberShape, s: f64, v: f64) -> f64 {
    let mut factor = 1.0f64;
    for pit in &shape.pits {
        let (ds, dv) = (s - pit.s, v - pit.v);
        if ds.abs() > pit.radius + 1.0 {
            continue;
        }
        let d = (ds * ds + dv * dv).sqrt();
        let inside = (pit.radius + 0.5 - d).clamp(0.0, 1.0);
        factor *= 1.0 - pit.depth * inside;
    }
    for crack in &shape.cracks {
        let (ds, dv) = (s - crack.s, v - crack.v);
        if ds.abs() > crack.half_length + 2.0 {
            continue;
        }
        let (sin, cos) = crack.angle.sin_cos();
        let along = ds * cos + dv * sin;
        let across = -ds * sin + dv * cos;
        let beyond = (along.abs() - crack.half_length).max(0.0);
        let d = (beyond * beyond + across * across).sqrt();
        let inside = (crack.half_width + 0.5 - d).clamp(0.0, 1.0);
        factor *= 1.0 - crack.depth * inside;
    }
    factor
}

/// An irregular dark particle: a star-shaped outline.
pub fn render_blob(
    center: [f64; 2],
    radius: f64,
    harmonics: &[(f64, f64)],
    absorbance: f64,
    edge_sigma: f64,
    frame: (usize, usize),
) -> Patch {
    let bound = radius * (1.0 + harmonics.iter().map(|h| h.0.abs()).sum::<f64>());
    let reach = 3.0 * edge_sigma + 1.0;
    let mut patch = Patch::covering(std::iter::once((center, bound)), reach, frame);
    for ly in 0..patch.height {
        for lx in 0..patch.width {
            let x = (patch.x0 + lx) as f64 - center[0];
            let y = (patch.y0 + ly) as f64 - center[1];
            let phi = y.atan2(x);
            let mut r = radius;
            for (k, &(amp, phase)) in harmonics.iter().enumerate() {
                r += radius * amp * ((k as f64 + 2.0) * phi + phase).cos();
            }
            let sdf = (x * x + y * y).sqrt() - r.max(0.3);
            let k = ly * patch.width + lx;
            patch.alpha[k] = (edge_coverage(sdf, edge_sigma) * absorbance) as f32;
            patch.mask[k] = sdf <= 0.0;
        }
    }
    patch
}

/// Adds a patch's optical density, -ln(1 - alpha), to a full-frame buffer.
pub fn add_density(od: &mut [f32], frame_width: usize, patch: &Patch) {
    for ly in 0..patch.height {
        let row = (patch.y0 + ly) * frame_width + patch.x0;
        for lx in 0..patch.width {
            let a = patch.alpha[ly * patch.width + lx];
            if a > 0.0 {
                od[row + lx] += -(1.0 - a.min(0.98)).ln();
            }
        }
    }
}

/// Separable Gaussian blur with replicated borders.
pub fn gaussian_blur(data: &mut [f32], width: usize, height: usize, sigma: f64) {
    if sigma <= 0.05 || width == 0 || height == 0 {
        return;
    }
    let radius = (3.0 * sigma).ceil() as usize;
    let mut kernel: Vec<f32> = (0..=2 * radius)
        .map(|i| {
            let x = i as f64 - radius as f64;
            (-(x * x) / (2.0 * sigma * sigma)).exp() as f32
        })
        .collect();
    let sum: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= sum);
    let mut line = vec![0.0f32; width.max(height) + 2 * radius];
    let mut blur_line =
        |values: &mut dyn FnMut(usize) -> f32, n: usize, out: &mut dyn FnMut(usize, f32)| {
            for (i, slot) in line.iter_mut().take(n + 2 * radius).enumerate() {
                *slot = values(i.saturating_sub(radius).min(n - 1));
            }
            for i in 0..n {
                let acc: f32 = kernel
                    .iter()
                    .zip(&line[i..i + 2 * radius + 1])
                    .map(|(k, v)| k * v)
                    .sum();
                out(i, acc);
            }
        };
    let mut tmp = vec![0.0f32; width];
    for y in 0..height {
        let row = &data[y * width..(y + 1) * width];
        blur_line(&mut |x| row[x], width, &mut |x, v| tmp[x] = v);
        data[y * width..(y + 1) * width].copy_from_slice(&tmp);
    }
    let mut col = vec![0.0f32; height];
    for x in 0..width {
        let src: Vec<f32> = (0..height).map(|y| data[y * width + x]).collect();
        blur_line(&mut |y| src[y], height, &mut |y, v| col[y] = v);
        for y in 0..height {
            data[y * width + x] = col[y];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erfc_matches_known_values() {
        assert!((erfc(0.0) - 1.0).abs() < 1e-6);
        assert!((erfc(1.0) - 0.157_299_207).abs() < 1e-6);
        assert!((erfc(-1.0) - 1.842_700_793).abs() < 1e-6);
    }

    #[test]
    fn blur_keeps_a_flat_image_flat_and_spreads_a_point() {
        let mut flat = vec![7.0f32; 20 * 10];
        gaussian_blur(&mut flat, 20, 10, 1.5);
        assert!(flat.iter().all(|&v| (v - 7.0).abs() < 1e-4));
        let mut point = vec![0.0f32; 21 * 21];
        point[10 * 21 + 10] = 1.0;
        gaussian_blur(&mut point, 21, 21, 1.0);
        let total: f32 = point.iter().sum();
        assert!((total - 1.0).abs() < 1e-4);
        assert!(point[10 * 21 + 10] < 0.2 && point[10 * 21 + 11] > 0.05);
    }
}
