//! Synthetic microscope images of paper fibers with known ends, and a scorer.
//!
//! There are no labelled microscope images, so the project renders its own:
//! transmitted-light (or, for `inverted`, dark-field) images of fibers with
//! curved centrelines, varying width, rough edges, fibril tails, a faint lumen,
//! pits and cracks, trash and fines, out-of-focus dust, blur, uneven
//! illumination and sensor noise. Each image comes with its [`ImageTruth`].
//!
//! Scale: [`SynthParams::default`] uses 3 µm per pixel, so fibers 16-70 µm
//! thick are 5-23 px wide and a 1600x1200 frame is 4.8 x 3.6 mm. Fiber lengths
//! follow a log-normal distribution around 1.4 mm, limited to 0.6-2.7 mm and to
//! what fits the frame (200-900 px at the default size).
//!
//! Every image is a pure function of (scenario, seed, index, parameters):
//!
//! ```
//! use fiber_ends::synth::{generate, Scenario, SynthParams};
//! let params = SynthParams { width: 320, height: 240, ..SynthParams::default() };
//! let a = generate(Scenario::DryStraight, 7, 0, &params).unwrap();
//! let b = generate(Scenario::DryStraight, 7, 0, &params).unwrap();
//! assert_eq!(a.image, b.image);
//! assert!(!a.truth.fibers.is_empty());
//! ```

pub mod dataset;
mod render;
mod rng;
mod scenario;
pub mod score;
mod shape;
pub mod truth;

use std::f64::consts::PI;

pub use scenario::{Scenario, UnknownScenario};
pub use truth::{DebrisKind, DebrisTruth, FiberTruth, ImageTruth};

use crate::detector::GrayImage;
use render::Patch;
use rng::{mix64, SynthRng};
use scenario::{Look, Placement};
use shape::{Curl, FiberShape, ShapeSpec};

/// Image size, scale and sample depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SynthParams {
    pub width: usize,
    pub height: usize,
    /// Micrometres per pixel (default 3.0).
    pub um_per_px: f64,
    /// 8 or 16.
    pub bit_depth: u8,
}

impl Default for SynthParams {
    fn default() -> Self {
        SynthParams {
            width: 1600,
            height: 1200,
            um_per_px: 3.0,
            bit_depth: 8,
        }
    }
}

/// Parameters the generator refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SynthError {
    #[error("image size {width}x{height} is outside 64..=16384 per side")]
    Size { width: usize, height: usize },
    #[error("scale {0} µm/px is outside 0.5..=50")]
    Scale(f64),
    #[error("bit depth {0} is not 8 or 16")]
    BitDepth(u8),
}

impl SynthParams {
    pub fn validate(&self) -> Result<(), SynthError> {
        let side = 64..=16384;
        if !side.contains(&self.width) || !side.contains(&self.height) {
            return Err(SynthError::Size {
                width: self.width,
                height: self.height,
            });
        }
        if !(0.5..=50.0).contains(&self.um_per_px) {
            return Err(SynthError::Scale(self.um_per_px));
        }
        if self.bit_depth != 8 && self.bit_depth != 16 {
            return Err(SynthError::BitDepth(self.bit_depth));
        }
        Ok(())
    }
}

/// A grayscale synthetic image and its ground truth.
#[derive(Clone, Debug)]
pub struct SynthImage {
    pub image: GrayImage,
    pub truth: ImageTruth,
}

/// An 8-bit RGB rendering (interleaved R, G, B) of the same kind of scene.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<u8>,
}

/// File stem for an image: `dry_curved_0003`.
pub fn file_stem(scenario: Scenario, index: u32) -> String {
    format!("{}_{:04}", scenario.name(), index)
}

/// The seed of one image's random stream; each image can be made on its own.
fn image_seed(seed: u64, scenario: Scenario, index: u32) -> u64 {
    mix64(seed ^ mix64((scenario.code() << 32) | index as u64))
}

/// Renders image `index` of `scenario` for `seed`.
pub fn generate(
    scenario: Scenario,
    seed: u64,
    index: u32,
    params: &SynthParams,
) -> Result<SynthImage, SynthError> {
    params.validate()?;
    let mut scene = Scene::build(scenario, seed, index, params);
    let channel = [Channel {
        level: 1.0,
        density: 1.0,
    }];
    let mut planes = scene.expose(&channel);
    let plane = planes.pop().unwrap_or_default();
    let image = if params.bit_depth == 16 {
        let pixels = plane
            .iter()
            .map(|&v| (v as f64 * 257.0).round().clamp(0.0, 65535.0) as u16)
            .collect();
        GrayImage::U16 {
            width: params.width,
            height: params.height,
            pixels,
        }
    } else {
        let pixels = plane
            .iter()
            .map(|&v| (v as f64).round().clamp(0.0, 255.0) as u8)
            .collect();
        GrayImage::U8 {
            width: params.width,
            height: params.height,
            pixels,
        }
    };
    Ok(SynthImage {
        image,
        truth: scene.truth,
    })
}

/// Like [`generate`], but an RGB image as a colour camera would give it: a
/// warm white background and fibers absorbing blue more than red (lignin).
/// `params.bit_depth` is ignored (always 8-bit).
pub fn generate_rgb(
    scenario: Scenario,
    seed: u64,
    index: u32,
    params: &SynthParams,
) -> Result<(RgbImage, ImageTruth), SynthError> {
    let params = SynthParams {
        bit_depth: 8,
        ..*params
    };
    params.validate()?;
    let mut scene = Scene::build(scenario, seed, index, &params);
    let channels = [
        Channel {
            level: 1.0,
            density: 0.85,
        },
        Channel {
            level: 0.96,
            density: 1.0,
        },
        Channel {
            level: 0.86,
            density: 1.25,
        },
    ];
    let planes = scene.expose(&channels);
    let n = params.width * params.height;
    let mut pixels = Vec::with_capacity(3 * n);
    for i in 0..n {
        for plane in &planes {
            pixels.push((plane[i] as f64).round().clamp(0.0, 255.0) as u8);
        }
    }
    let mut truth = scene.truth;
    truth.bit_depth = 8;
    Ok((
        RgbImage {
            width: params.width,
            height: params.height,
            pixels,
        },
        truth,
    ))
}

/// One colour channel: background gain and optical-density gain.
struct Channel {
    level: f64,
    density: f64,
}

/// The illumination field over the frame, relative to its brightest possible value.
struct Illumination {
    width: f64,
    height: f64,
    vignetting: f64,
    centre: [f64; 2],
    gradient: f64,
    gradient_angle: f64,
    droplet: Option<Droplet>,
}

/// A droplet acting as a weak lens: illumination falls (or rises) smoothly
/// from its centre; normalised so the frame spans exactly `depth`.
struct Droplet {
    centre: [f64; 2],
    radius: f64,
    gamma: f64,
    depth: f64,
    dark_centre: bool,
    f_min: f64,
    f_max: f64,
}

impl Droplet {
    fn new(
        centre: [f64; 2],
        radius: f64,
        gamma: f64,
        depth: f64,
        dark_centre: bool,
        w: f64,
        h: f64,
    ) -> Self {
        let nearest_x = centre[0].clamp(0.0, w - 1.0);
        let nearest_y = centre[1].clamp(0.0, h - 1.0);
        let d_min = ((centre[0] - nearest_x).powi(2) + (centre[1] - nearest_y).powi(2)).sqrt();
        let d_max = [
            [0.0, 0.0],
            [w - 1.0, 0.0],
            [0.0, h - 1.0],
            [w - 1.0, h - 1.0],
        ]
        .iter()
        .map(|c: &[f64; 2]| ((centre[0] - c[0]).powi(2) + (centre[1] - c[1]).powi(2)).sqrt())
        .fold(0.0, f64::max);
        let f = |d: f64| (d / radius).powf(gamma);
        Droplet {
            centre,
            radius,
            gamma,
            depth,
            dark_centre,
            f_min: f(d_min),
            f_max: f(d_max).max(f(d_min) + 1e-9),
        }
    }

    fn factor(&self, x: f64, y: f64) -> f64 {
        let d = ((x - self.centre[0]).powi(2) + (y - self.centre[1]).powi(2)).sqrt();
        let mut n = ((d / self.radius).powf(self.gamma) - self.f_min) / (self.f_max - self.f_min);
        n = n.clamp(0.0, 1.0);
        if self.dark_centre {
            n = 1.0 - n;
        }
        1.0 - self.depth * n
    }
}

impl Illumination {
    fn at(&self, x: f64, y: f64) -> f64 {
        let half_diag2 = 0.25 * (self.width * self.width + self.height * self.height);
        let r2 = ((x - self.centre[0]).powi(2) + (y - self.centre[1]).powi(2)) / half_diag2;
        let vignette = 1.0 - self.vignetting * r2.min(1.5);
        let (s, c) = self.gradient_angle.sin_cos();
        let gx = 2.0 * x / self.width - 1.0;
        let gy = 2.0 * y / self.height - 1.0;
        let ramp = 1.0 - self.gradient * 0.5 * (1.0 + c * gx + s * gy).clamp(0.0, 2.0);
        let droplet = self.droplet.as_ref().map_or(1.0, |d| d.factor(x, y));
        vignette * ramp * droplet
    }
}

/// A bright specular reflection: an oriented Gaussian spot (relative to the background).
struct Reflection {
    centre: [f64; 2],
    sigma: [f64; 2],
    angle: f64,
    amplitude: f64,
}

/// Everything about one image except the final exposure.
struct Scene {
    width: usize,
    height: usize,
    look: Look,
    rng: SynthRng,
    od: Vec<f32>,
    illumination: Illumination,
    reflections: Vec<Reflection>,
    background: f64,
    scatter: f64,
    read_noise: f64,
    shot_gain: f64,
    blur: f64,
    truth: ImageTruth,
}

/// Marks where fibers already lie, in cells of `CELL` px, to keep fibers apart.
struct Occupancy {
    cols: usize,
    rows: usize,
    cells: Vec<bool>,
}

const CELL: f64 = 4.0;
const CLEARANCE: f64 = 6.0;

impl Occupancy {
    fn new(width: usize, height: usize) -> Self {
        let cols = (width as f64 / CELL).ceil() as usize + 1;
        let rows = (height as f64 / CELL).ceil() as usize + 1;
        Occupancy {
            cols,
            rows,
            cells: vec![false; cols * rows],
        }
    }

    fn cells_near(&self, p: [f64; 2], r: f64) -> impl Iterator<Item = usize> + '_ {
        let reach = r + CLEARANCE;
        let c0 = ((p[0] - reach) / CELL).floor().max(0.0) as usize;
        let c1 = (((p[0] + reach) / CELL).ceil().max(0.0) as usize).min(self.cols - 1);
        let r0 = ((p[1] - reach) / CELL).floor().max(0.0) as usize;
        let r1 = (((p[1] + reach) / CELL).ceil().max(0.0) as usize).min(self.rows - 1);
        (r0..=r1).flat_map(move |row| (c0..=c1).map(move |col| row * self.cols + col))
    }

    fn collides(&self, shape: &FiberShape) -> bool {
        shape
            .hull_points()
            .step_by(2)
            .any(|(p, r)| self.cells_near(p, r).any(|k| self.cells[k]))
    }

    fn mark(&mut self, shape: &FiberShape) {
        let cells: Vec<usize> = shape
            .hull_points()
            .flat_map(|(p, r)| self.cells_near(p, r).collect::<Vec<_>>())
            .collect();
        for k in cells {
            self.cells[k] = true;
        }
    }
}

/// Axis-aligned bounds of a shape's body and tails.
fn bounds(shape: &FiberShape) -> [f64; 4] {
    shape
        .hull_points()
        .fold([f64::MAX, f64::MAX, f64::MIN, f64::MIN], |b, (p, r)| {
            [
                b[0].min(p[0] - r),
                b[1].min(p[1] - r),
                b[2].max(p[0] + r),
                b[3].max(p[1] + r),
            ]
        })
}

fn inside_frame(p: [f64; 2], width: usize, height: usize) -> bool {
    p[0] >= 0.0 && p[1] >= 0.0 && p[0] <= (width - 1) as f64 && p[1] <= (height - 1) as f64
}

/// Index ranges of the centreline samples that lie inside the frame.
fn inside_runs(points: &[[f64; 2]], width: usize, height: usize) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut start = None;
    for (i, &p) in points.iter().enumerate() {
        match (inside_frame(p, width, height), start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                runs.push((s, i - 1));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push((s, points.len() - 1));
    }
    runs
}

/// Where the segment from `inside` to `outside` leaves the frame of pixel centres.
fn exit_point(inside: [f64; 2], outside: [f64; 2], width: usize, height: usize) -> [f64; 2] {
    let hi = [(width - 1) as f64, (height - 1) as f64];
    let mut t = 1.0f64;
    for axis in 0..2 {
        let d = outside[axis] - inside[axis];
        if outside[axis] < 0.0 && d != 0.0 {
            t = t.min((0.0 - inside[axis]) / d);
        }
        if outside[axis] > hi[axis] && d != 0.0 {
            t = t.min((hi[axis] - inside[axis]) / d);
        }
    }
    let t = t.clamp(0.0, 1.0);
    [
        (inside[0] + t * (outside[0] - inside[0])).clamp(0.0, hi[0]),
        (inside[1] + t * (outside[1] - inside[1])).clamp(0.0, hi[1]),
    ]
}

/// A placed fiber with its rendering.
struct PlacedFiber {
    shape: FiberShape,
    patch: Patch,
}

impl Scene {
    fn build(scenario: Scenario, seed: u64, index: u32, params: &SynthParams) -> Scene {
        let (width, height) = (params.width, params.height);
        let (w, h) = (width as f64, height as f64);
        let look = scenario.look();
        let mut rng = SynthRng::new(image_seed(seed, scenario, index));
        let r = &mut rng;

        let droplet = look.droplet_depth.map(|(lo, hi)| {
            let centre = [r.uniform(-0.2, 1.2) * w, r.uniform(-0.2, 1.2) * h];
            let radius = r.uniform(0.6, 1.3) * 0.5 * (w * w + h * h).sqrt();
            Droplet::new(
                centre,
                radius,
                r.uniform(1.4, 2.6),
                r.uniform(lo, hi),
                r.chance(0.3),
                w,
                h,
            )
        });
        let illumination = Illumination {
            width: w,
            height: h,
            vignetting: r.uniform(look.vignetting.0, look.vignetting.1),
            centre: [r.uniform(0.4, 0.6) * w, r.uniform(0.4, 0.6) * h],
            gradient: r.uniform(look.gradient.0, look.gradient.1),
            gradient_angle: r.angle(),
            droplet,
        };
        let background = r.uniform(look.background.0, look.background.1);
        let scatter = if look.inverted {
            r.uniform(230.0, 300.0)
        } else {
            0.0
        };
        let read_noise = r.uniform(look.read_noise.0, look.read_noise.1);
        let shot_gain = r.uniform(look.shot_gain.0, look.shot_gain.1);
        let blur = r.uniform(look.blur.0, look.blur.1);

        let mut scene = Scene {
            width,
            height,
            look,
            rng,
            od: vec![0.0; width * height],
            illumination,
            reflections: Vec::new(),
            background,
            scatter,
            read_noise,
            shot_gain,
            blur,
            truth: ImageTruth {
                scenario: scenario.name().to_string(),
                seed,
                index,
                width,
                height,
                bit_depth: params.bit_depth,
                um_per_px: params.um_per_px,
                fibers_dark: !look.inverted,
                illumination_depth: 0.0,
                fibers: Vec::new(),
                debris: Vec::new(),
            },
        };
        let fibers = scene.place_fibers(params.um_per_px);
        scene.record_fibers(&fibers);
        for fiber in &fibers {
            render::add_density(&mut scene.od, width, &fiber.patch);
        }
        scene.add_debris(params.um_per_px);
        if look.reflections {
            scene.add_reflections();
        }
        scene
    }

    fn fiber_spec(&mut self, um: f64, max_len: f64) -> ShapeSpec {
        let look = self.look;
        let r = &mut self.rng;
        let length_um = (1400.0f64.ln() + 0.45 * r.normal())
            .exp()
            .clamp(600.0, 2700.0);
        let min_len = (600.0 / um).min(0.4 * max_len);
        let length_px = (length_um / um).clamp(min_len, max_len);
        let width_um = 16.0 + 54.0 * r.unit().powf(1.6);
        ShapeSpec {
            length_px,
            width_px: width_um / um,
            absorbance: r.uniform(look.absorbance.0, look.absorbance.1),
            curl: Curl::draw(look.curl, r),
            fibrillation: r.uniform(0.3, 1.6),
        }
    }

    fn place_fibers(&mut self, um: f64) -> Vec<PlacedFiber> {
        let (w, h) = (self.width as f64, self.height as f64);
        let count = self.rng.int(self.look.fibers.0, self.look.fibers.1);
        let max_len = match self.look.placement {
            Placement::Border => (1.1 * w.max(h)).min(2700.0 / um),
            _ => (0.75 * w.max(h)).min(2700.0 / um),
        };
        let cut_count = match self.look.placement {
            Placement::Border => {
                ((count as f64 * self.rng.uniform(0.4, 0.8)).round() as usize).max(1)
            }
            _ => 0,
        };
        let mut occupancy = Occupancy::new(self.width, self.height);
        let mut placed: Vec<PlacedFiber> = Vec::new();
        for k in 0..count {
            let mut spec = self.fiber_spec(um, max_len);
            let mut result = None;
            for _shrink in 0..4 {
                let shape = shape::build(&spec, &mut self.rng);
                let attempt = match self.look.placement {
                    Placement::Border if k < cut_count => self.place_cut(&shape, &occupancy),
                    Placement::Crossing
                        if !placed.is_empty() && (k == 1 || self.rng.chance(0.8)) =>
                    {
                        self.place_touching(&shape, &placed)
                    }
                    _ => self.place_apart(&shape, &occupancy),
                };
                if attempt.is_some() {
                    result = attempt;
                    break;
                }
                spec.length_px = (spec.length_px * 0.8).max(40.0);
            }
            if let Some(shape) = result {
                occupancy.mark(&shape);
                let defocus = self.rng.uniform(self.look.defocus.0, self.look.defocus.1);
                let patch = render::render_fiber(&shape, defocus, (self.width, self.height));
                placed.push(PlacedFiber { shape, patch });
            }
        }
        placed
    }

    /// Fully inside the frame (with a margin) and clear of the fibers already placed.
    fn place_apart(&mut self, shape: &FiberShape, occupancy: &Occupancy) -> Option<FiberShape> {
        let (w, h) = (self.width as f64, self.height as f64);
        let margin = 4.0;
        for _ in 0..60 {
            let rotated = shape.transformed(self.rng.angle(), [0.0, 0.0]);
            let b = bounds(&rotated);
            let (x_lo, x_hi) = (margin - b[0], w - 1.0 - margin - b[2]);
            let (y_lo, y_hi) = (margin - b[1], h - 1.0 - margin - b[3]);
            if x_lo > x_hi || y_lo > y_hi {
                continue;
            }
            let shift = [self.rng.uniform(x_lo, x_hi), self.rng.uniform(y_lo, y_hi)];
            let candidate = rotated.transformed(0.0, shift);
            if !occupancy.collides(&candidate) {
                return Some(candidate);
            }
        }
        None
    }

    /// Cut by the border: one end outside the frame, one visible piece of it
    /// long enough to be a fiber, clear of the other fibers.
    fn place_cut(&mut self, shape: &FiberShape, occupancy: &Occupancy) -> Option<FiberShape> {
        let (w, h) = (self.width, self.height);
        let n = shape.points.len();
        let min_visible = (0.25 * n as f64).max(60.0) as usize;
        for _ in 0..120 {
            let angle = self.rng.angle();
            let anchor_index = self.rng.int(n * 3 / 10, n * 7 / 10);
            let rotated = shape.transformed(angle, [0.0, 0.0]);
            let anchor = rotated.points[anchor_index];
            let target = [
                self.rng.uniform(0.0, w as f64 - 1.0),
                self.rng.uniform(0.0, h as f64 - 1.0),
            ];
            let candidate =
                rotated.transformed(0.0, [target[0] - anchor[0], target[1] - anchor[1]]);
            let runs = inside_runs(&candidate.points, w, h);
            let cut = candidate
                .points
                .first()
                .is_some_and(|&p| !inside_frame(p, w, h))
                || candidate
                    .points
                    .last()
                    .is_some_and(|&p| !inside_frame(p, w, h));
            let one_piece = runs.len() == 1 && runs[0].1 - runs[0].0 + 1 >= min_visible;
            if cut && one_piece && !occupancy.collides(&candidate) {
                return Some(candidate);
            }
        }
        None
    }

    /// Crossing or touching one of the fibers already placed, inside the frame.
    fn place_touching(&mut self, shape: &FiberShape, placed: &[PlacedFiber]) -> Option<FiberShape> {
        let (w, h) = (self.width as f64, self.height as f64);
        let margin = 4.0;
        let deg = PI / 180.0;
        for _ in 0..80 {
            let other = &placed[self.rng.int(0, placed.len() - 1)].shape;
            let m = other.points.len();
            let j = self.rng.int(m * 15 / 100, m * 85 / 100);
            let pj = other.points[j];
            let tj = other.tangent(j);
            let nj = shape::left_normal(tj);
            let n = shape.points.len();
            let heading = |t: [f64; 2]| t[1].atan2(t[0]);
            let (k, target, direction) = match self.rng.int(0, 99) {
                0..=54 => {
                    // Crossing at an angle of 25-90 degrees.
                    let k = self.rng.int(n * 15 / 100, n * 85 / 100);
                    let beta = self.rng.sign() * self.rng.uniform(25.0, 90.0) * deg;
                    (k, pj, heading(tj) + beta)
                }
                55..=74 => {
                    // Side by side, edges just overlapping.
                    let k = self.rng.int(n * 15 / 100, n * 85 / 100);
                    let side = self.rng.sign();
                    let gap = other.radius[j] + shape.radius[k] - 0.5;
                    let target = [pj[0] + nj[0] * side * gap, pj[1] + nj[1] * side * gap];
                    let beta = self.rng.sign() * self.rng.uniform(0.0, 15.0) * deg;
                    (k, target, heading(tj) + beta)
                }
                _ => {
                    // A tip resting against the other fiber's side.
                    let side = self.rng.sign();
                    let r = if side > 0.0 {
                        other.radius_left[j]
                    } else {
                        other.radius_right[j]
                    };
                    let target = [
                        pj[0] + nj[0] * side * (r - 0.5),
                        pj[1] + nj[1] * side * (r - 0.5),
                    ];
                    let out = heading([nj[0] * side, nj[1] * side]);
                    let beta = self.rng.uniform(-50.0, 50.0) * deg;
                    (0, target, out + beta)
                }
            };
            let rotation = direction - heading(shape.tangent(k));
            let rotated = shape.transformed(rotation, [0.0, 0.0]);
            let p = rotated.points[k];
            let candidate = rotated.transformed(0.0, [target[0] - p[0], target[1] - p[1]]);
            let b = bounds(&candidate);
            if b[0] >= margin
                && b[1] >= margin
                && b[2] <= w - 1.0 - margin
                && b[3] <= h - 1.0 - margin
            {
                return Some(candidate);
            }
        }
        None
    }

    fn record_fibers(&mut self, fibers: &[PlacedFiber]) {
        let (w, h) = (self.width, self.height);
        for (id, fiber) in fibers.iter().enumerate() {
            let pts = &fiber.shape.points;
            let runs = inside_runs(pts, w, h);
            // Placement guarantees one visible run; take the longest to be safe.
            let Some(&(a, b)) = runs.iter().max_by_key(|r| r.1 - r.0) else {
                continue;
            };
            let mut line: Vec<[f64; 2]> = Vec::with_capacity(b - a + 3);
            let start_cut = a > 0;
            let end_cut = b < pts.len() - 1;
            if start_cut {
                line.push(exit_point(pts[a], pts[a - 1], w, h));
            }
            line.extend_from_slice(&pts[a..=b]);
            if end_cut {
                line.push(exit_point(pts[b], pts[b + 1], w, h));
            }
            let length: f64 = line
                .windows(2)
                .map(|s| ((s[1][0] - s[0][0]).powi(2) + (s[1][1] - s[0][1]).powi(2)).sqrt())
                .sum();
            let radii = &fiber.shape.radius[a..=b];
            let width = 2.0 * radii.iter().sum::<f64>() / radii.len() as f64;
            let round = |p: &[f64; 2]| {
                [
                    (p[0] * 100.0).round() / 100.0,
                    (p[1] * 100.0).round() / 100.0,
                ]
            };
            let mut centreline: Vec<[f64; 2]> = line.iter().step_by(5).map(round).collect();
            if !(line.len() - 1).is_multiple_of(5) {
                centreline.push(round(&line[line.len() - 1]));
            }
            let patch = &fiber.patch;
            let (wi, hi) = (w as isize, h as isize);
            let touches_border = (0..wi).any(|x| patch.mask_at(x, 0) || patch.mask_at(x, hi - 1))
                || (0..hi).any(|y| patch.mask_at(0, y) || patch.mask_at(wi - 1, y));
            let crosses_other = fibers
                .iter()
                .enumerate()
                .filter(|&(other, f)| other != id && patches_touch(patch, &f.patch))
                .map(|(other, _)| other as u32)
                .collect();
            self.truth.fibers.push(FiberTruth {
                id: id as u32,
                ends_px: [line[0], line[line.len() - 1]],
                end_at_border: [start_cut, end_cut],
                width_px: width,
                length_px: length,
                touches_border,
                crosses_other,
                centreline_px: centreline,
            });
        }
    }

    fn add_debris(&mut self, um: f64) {
        let frame = (self.width, self.height);
        let (w, h) = (self.width as f64, self.height as f64);
        let look = self.look;
        let trash = self.rng.int(look.trash.0, look.trash.1);
        for _ in 0..trash {
            let r = &mut self.rng;
            let centre = [r.uniform(0.0, w - 1.0), r.uniform(0.0, h - 1.0)];
            let radius = r.uniform(5.0, 25.0) / um;
            let harmonics: Vec<(f64, f64)> =
                (0..3).map(|_| (r.uniform(0.0, 0.25), r.angle())).collect();
            let absorbance =
                (r.uniform(1.0, 1.5) * r.uniform(look.absorbance.0, look.absorbance.1)).min(0.95);
            let sigma = r.uniform(0.4, 1.0);
            let patch = render::render_blob(centre, radius, &harmonics, absorbance, sigma, frame);
            render::add_density(&mut self.od, self.width, &patch);
            self.truth.debris.push(DebrisTruth {
                kind: DebrisKind::Trash,
                center_px: centre,
                size_px: 2.0 * radius,
            });
        }
        let fines = self.rng.int(look.fines.0, look.fines.1);
        for _ in 0..fines {
            let r = &mut self.rng;
            let spec = ShapeSpec {
                length_px: r.uniform(40.0, 190.0) / um,
                width_px: r.uniform(8.0, 35.0) / um,
                absorbance: r.uniform(0.4, 0.8) * r.uniform(look.absorbance.0, look.absorbance.1),
                curl: Curl::Gentle,
                fibrillation: r.uniform(1.0, 2.5),
            };
            let shape = shape::build(&spec, r);
            let centre = [r.uniform(0.0, w - 1.0), r.uniform(0.0, h - 1.0)];
            let rotated = shape.transformed(r.angle(), [0.0, 0.0]);
            let mid = rotated.points[rotated.points.len() / 2];
            let moved = rotated.transformed(0.0, [centre[0] - mid[0], centre[1] - mid[1]]);
            let defocus = r.uniform(look.defocus.0, look.defocus.1);
            let patch = render::render_fiber(&moved, defocus, frame);
            render::add_density(&mut self.od, self.width, &patch);
            self.truth.debris.push(DebrisTruth {
                kind: DebrisKind::Fine,
                center_px: centre,
                size_px: spec.length_px,
            });
        }
        let dust = self.rng.int(look.dust.0, look.dust.1);
        for _ in 0..dust {
            let r = &mut self.rng;
            let centre = [r.uniform(0.0, w - 1.0), r.uniform(0.0, h - 1.0)];
            let radius = r.uniform(6.0, 30.0);
            let patch = render::render_blob(
                centre,
                radius,
                &[(r.uniform(0.0, 0.1), r.angle())],
                r.uniform(0.03, 0.10),
                r.uniform(3.0, 8.0),
                frame,
            );
            render::add_density(&mut self.od, self.width, &patch);
            self.truth.debris.push(DebrisTruth {
                kind: DebrisKind::Dust,
                center_px: centre,
                size_px: 2.0 * radius,
            });
        }
    }

    /// Specular reflections from the droplet surface: round or elongated
    /// glints, and arcs of glints along the droplet's edge.
    fn add_reflections(&mut self) {
        let (w, h) = (self.width as f64, self.height as f64);
        let r = &mut self.rng;
        for _ in 0..r.int(2, 5) {
            let s = r.uniform(2.0, 20.0);
            self.reflections.push(Reflection {
                centre: [r.uniform(0.0, w), r.uniform(0.0, h)],
                sigma: [s, s * r.uniform(0.3, 1.0)],
                angle: r.angle(),
                amplitude: r.uniform(0.3, 1.0),
            });
        }
        if let Some(droplet) = &self.illumination.droplet {
            for _ in 0..r.int(0, 2) {
                let radius = droplet.radius * r.uniform(0.5, 0.95);
                let start = r.angle();
                let span = r.uniform(10.0, 40.0) * PI / 180.0;
                let width = r.uniform(1.5, 4.0);
                let amplitude = r.uniform(0.3, 0.8);
                let steps = ((radius * span) / (1.5 * width)).ceil().max(1.0) as usize;
                for i in 0..=steps {
                    let a = start + span * i as f64 / steps as f64;
                    let centre = [
                        droplet.centre[0] + radius * a.cos(),
                        droplet.centre[1] + radius * a.sin(),
                    ];
                    self.reflections.push(Reflection {
                        centre,
                        sigma: [2.0 * width, width],
                        angle: a + PI / 2.0,
                        amplitude: amplitude * 0.6,
                    });
                }
            }
        }
    }

    /// Light, optics and sensor: one plane of 8-bit-scaled intensities per channel.
    fn expose(&mut self, channels: &[Channel]) -> Vec<Vec<f32>> {
        let (width, height) = (self.width, self.height);
        let mut glare = vec![0.0f32; width * height];
        for spot in &self.reflections {
            let reach = 4.0 * spot.sigma[0].max(spot.sigma[1]);
            let x0 = (spot.centre[0] - reach).floor().max(0.0) as usize;
            let y0 = (spot.centre[1] - reach).floor().max(0.0) as usize;
            let x1 = ((spot.centre[0] + reach).ceil().max(0.0) as usize).min(width - 1);
            let y1 = ((spot.centre[1] + reach).ceil().max(0.0) as usize).min(height - 1);
            let (s, c) = spot.angle.sin_cos();
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let dx = x as f64 - spot.centre[0];
                    let dy = y as f64 - spot.centre[1];
                    let u = (c * dx + s * dy) / spot.sigma[0];
                    let v = (-s * dx + c * dy) / spot.sigma[1];
                    glare[y * width + x] +=
                        (spot.amplitude * (-0.5 * (u * u + v * v)).exp()) as f32;
                }
            }
        }
        let mut light = vec![0.0f32; width * height];
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for y in 0..height {
            for x in 0..width {
                let l = self.illumination.at(x as f64, y as f64);
                lo = lo.min(l);
                hi = hi.max(l);
                light[y * width + x] = l as f32;
            }
        }
        self.truth.illumination_depth = if hi > 0.0 { (hi - lo) / hi } else { 0.0 };

        let mut planes: Vec<Vec<f32>> = channels
            .iter()
            .map(|ch| {
                let mut plane = vec![0.0f32; width * height];
                for (i, v) in plane.iter_mut().enumerate() {
                    let l = light[i] as f64;
                    let t = (-(self.od[i] as f64) * ch.density).exp();
                    let value = if self.look.inverted {
                        ch.level * l * (self.background + self.scatter * (1.0 - t))
                    } else {
                        ch.level * self.background * (l * t + glare[i] as f64)
                    };
                    *v = value as f32;
                }
                render::gaussian_blur(&mut plane, width, height, self.blur);
                plane
            })
            .collect();

        // Noise after the optics: shared by the channels, as luminance noise
        // dominates a demosaiced colour image; each channel adds a little of its own.
        let shared_weight = if planes.len() > 1 { 0.9f64 } else { 1.0 };
        let own_weight = (1.0 - shared_weight * shared_weight).sqrt();
        let n = width * height;
        for i in 0..n {
            let shared = self.rng.normal();
            for plane in planes.iter_mut() {
                let signal = (plane[i] as f64).max(0.0);
                let own = if own_weight > 0.0 {
                    self.rng.normal()
                } else {
                    0.0
                };
                let sigma = (self.read_noise.powi(2) + self.shot_gain * signal).sqrt();
                plane[i] = (signal + sigma * (shared_weight * shared + own_weight * own)) as f32;
            }
        }
        planes
    }
}

/// Whether two rendered objects share or 8-neighbour a visible pixel.
fn patches_touch(a: &Patch, b: &Patch) -> bool {
    let x_lo = a.x0.max(b.x0.saturating_sub(1));
    let y_lo = a.y0.max(b.y0.saturating_sub(1));
    let x_hi = (a.x0 + a.width).min(b.x0 + b.width + 1);
    let y_hi = (a.y0 + a.height).min(b.y0 + b.height + 1);
    for y in y_lo..y_hi {
        for x in x_lo..x_hi {
            if !a.mask_at(x as isize, y as isize) {
                continue;
            }
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if b.mask_at(x as isize + dx, y as isize + dy) {
                        return true;
                    }
                }
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> SynthParams {
        SynthParams {
            width: 480,
            height: 360,
            ..SynthParams::default()
        }
    }

    #[test]
    fn same_seed_gives_identical_images_and_truth() {
        for scenario in Scenario::ALL {
            let a = generate(scenario, 42, 3, &small()).unwrap();
            let b = generate(scenario, 42, 3, &small()).unwrap();
            assert_eq!(a.image, b.image, "{scenario}");
            assert_eq!(a.truth, b.truth, "{scenario}");
        }
    }

    #[test]
    fn seed_index_and_scenario_all_change_the_image() {
        let base = generate(Scenario::Wet, 1, 0, &small()).unwrap().image;
        assert_ne!(base, generate(Scenario::Wet, 2, 0, &small()).unwrap().image);
        assert_ne!(base, generate(Scenario::Wet, 1, 1, &small()).unwrap().image);
        assert_ne!(
            base,
            generate(Scenario::DryStraight, 1, 0, &small())
                .unwrap()
                .image
        );
    }

    #[test]
    fn sixteen_bit_images_use_the_finer_scale() {
        let params = SynthParams {
            bit_depth: 16,
            ..small()
        };
        let made = generate(Scenario::LowContrast, 1, 0, &params).unwrap();
        let GrayImage::U16 { pixels, .. } = &made.image else {
            panic!("expected a 16-bit image");
        };
        assert!(pixels.iter().any(|&p| p % 257 != 0));
        assert!(pixels.iter().all(|&p| p < 65535));
    }

    #[test]
    fn rgb_rendering_has_the_same_truth_and_a_warm_tint() {
        let (rgb, truth) = generate_rgb(Scenario::DryStraight, 4, 0, &small()).unwrap();
        let gray = generate(Scenario::DryStraight, 4, 0, &small()).unwrap();
        assert_eq!(truth, gray.truth);
        assert_eq!(rgb.pixels.len(), 3 * 480 * 360);
        let mean = |c: usize| {
            rgb.pixels
                .iter()
                .skip(c)
                .step_by(3)
                .map(|&v| v as f64)
                .sum::<f64>()
        };
        assert!(mean(0) > mean(1) && mean(1) > mean(2));
    }

    #[test]
    fn bad_parameters_are_refused() {
        let bad = [
            SynthParams {
                width: 10,
                ..small()
            },
            SynthParams {
                height: 100_000,
                ..small()
            },
            SynthParams {
                um_per_px: 0.0,
                ..small()
            },
            SynthParams {
                um_per_px: f64::NAN,
                ..small()
            },
            SynthParams {
                bit_depth: 12,
                ..small()
            },
        ];
        for params in bad {
            assert!(
                generate(Scenario::Wet, 1, 0, &params).is_err(),
                "{params:?}"
            );
        }
    }

    fn on_frame_edge(p: [f64; 2], w: usize, h: usize) -> bool {
        let eps = 1e-9;
        p[0].abs() < eps
            || p[1].abs() < eps
            || (p[0] - (w - 1) as f64).abs() < eps
            || (p[1] - (h - 1) as f64).abs() < eps
    }

    fn segments_intersect(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
        let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
            (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
        };
        let (o1, o2) = (orient(a, b, c), orient(a, b, d));
        let (o3, o4) = (orient(c, d, a), orient(c, d, b));
        o1 * o2 < 0.0 && o3 * o4 < 0.0
    }

    fn centrelines_intersect(a: &FiberTruth, b: &FiberTruth) -> bool {
        a.centreline_px.windows(2).any(|s| {
            b.centreline_px
                .windows(2)
                .any(|t| segments_intersect(s[0], s[1], t[0], t[1]))
        })
    }

    fn centreline_distance(a: &FiberTruth, b: &FiberTruth) -> f64 {
        a.centreline_px
            .iter()
            .flat_map(|p| {
                b.centreline_px
                    .iter()
                    .map(move |q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
            })
            .fold(f64::MAX, f64::min)
    }

    #[test]
    fn ground_truth_is_consistent_with_the_geometry() {
        let params = small();
        let (w, h) = (params.width, params.height);
        for scenario in Scenario::ALL {
            let mut border_ends = 0;
            let mut crossing_pairs = 0;
            for index in 0..4 {
                // The scene alone (no exposure): the truth does not depend on light or noise.
                let truth = Scene::build(scenario, 11, index, &params).truth;
                assert!(
                    (2..=6).contains(&truth.fibers.len()),
                    "{scenario}: {} fibers",
                    truth.fibers.len()
                );
                for f in &truth.fibers {
                    assert!(
                        f.width_px > 3.0 && f.width_px < 25.0,
                        "{scenario} width {}",
                        f.width_px
                    );
                    assert!(f.length_px >= 40.0, "{scenario} length {}", f.length_px);
                    let (first, last) = (
                        f.centreline_px[0],
                        f.centreline_px[f.centreline_px.len() - 1],
                    );
                    let near = |p: [f64; 2], q: [f64; 2]| {
                        (p[0] - q[0]).abs() < 0.006 && (p[1] - q[1]).abs() < 0.006
                    };
                    assert!(near(first, f.ends_px[0]) && near(last, f.ends_px[1]));
                    for (end, &at_border) in f.ends_px.iter().zip(&f.end_at_border) {
                        assert!(inside_frame(*end, w, h), "{scenario}: end {end:?} outside");
                        assert_eq!(on_frame_edge(*end, w, h), at_border, "{scenario}: {end:?}");
                        if at_border {
                            border_ends += 1;
                            assert!(f.touches_border);
                        }
                    }
                    if scenario != Scenario::Border {
                        assert!(
                            !f.touches_border,
                            "{scenario}: fiber {} touches the border",
                            f.id
                        );
                    }
                    for &other in &f.crosses_other {
                        let g = &truth.fibers[other as usize];
                        assert!(
                            g.crosses_other.contains(&f.id),
                            "crossing must be symmetric"
                        );
                        let reach = 0.5 * (f.width_px + g.width_px) + 55.0;
                        assert!(centreline_distance(f, g) <= reach);
                        crossing_pairs += 1;
                    }
                    for g in &truth.fibers {
                        if g.id != f.id && centrelines_intersect(f, g) {
                            assert!(
                                f.crosses_other.contains(&g.id),
                                "{scenario}: {} x {}",
                                f.id,
                                g.id
                            );
                        }
                    }
                }
            }
            match scenario {
                Scenario::Border => assert!(border_ends >= 4, "only {border_ends} border ends"),
                Scenario::Crossing => {
                    assert!(crossing_pairs >= 6, "only {crossing_pairs} crossings")
                }
                _ => {
                    assert_eq!(border_ends, 0, "{scenario}");
                    assert_eq!(crossing_pairs, 0, "{scenario}: fibers should lie apart");
                }
            }
        }
    }

    #[test]
    fn crossing_and_touching_are_read_from_the_rendered_pixels() {
        let frame = (200, 200);
        let bar = shape::straight_for_tests(120.0, 4.0);
        let horizontal = bar.transformed(0.0, [40.0, 100.0]);
        let render = |s: &FiberShape| render::render_fiber(s, 0.5, frame);
        let a = render(&horizontal);
        // Crossing at right angles through the middle.
        let vertical = bar.transformed(PI / 2.0, [100.0, 40.0]);
        assert!(patches_touch(&a, &render(&vertical)));
        // Parallel, edges 0.5 px apart: 8-adjacent pixels, so touching.
        let beside = bar.transformed(0.0, [40.0, 108.5]);
        assert!(patches_touch(&a, &render(&beside)));
        // Parallel with a 4 px gap: apart.
        let apart = bar.transformed(0.0, [40.0, 112.0]);
        assert!(!patches_touch(&a, &render(&apart)));
        // Far away.
        let far = bar.transformed(0.0, [40.0, 20.0]);
        assert!(!patches_touch(&a, &render(&far)));
    }

    #[test]
    fn a_cut_fiber_ends_where_its_centreline_leaves_the_frame() {
        let inside = [10.0, 50.0];
        let outside = [-10.0, 60.0];
        assert_eq!(exit_point(inside, outside, 100, 100), [0.0, 55.0]);
        let runs = inside_runs(
            &[
                [-1.0, 5.0],
                [0.0, 5.0],
                [1.0, 5.0],
                [200.0, 5.0],
                [3.0, 5.0],
            ],
            100,
            100,
        );
        assert_eq!(runs, vec![(1, 2), (4, 4)]);
    }
}
