//! `fiber-ends detect`: runs the detector on image files and prints the ends, as JSON lines or a table.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::settings::DetectorArgs;
use crate::detector::{detect, Detection, DetectorConfig, Fiber, GrayImage};
use crate::interfaces::image_convert::dynamic_to_gray;

#[derive(clap::Args, Debug)]
pub struct DetectArgs {
    /// Print one JSON object per image per line instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write each image with its skeletons, endpoint candidates and chosen ends drawn on it into DIR.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// Size of a pixel in the object plane, meters: adds micrometer versions of the ends, grasp
    /// points and measurements to the JSON output, and the detector's micrometer settings
    /// (grasp offset, clearance, minimum fiber length) apply.
    #[arg(long, value_name = "M")]
    pub meters_per_pixel: Option<f64>,
    #[command(flatten)]
    pub detector: DetectorArgs,
    /// Images to process: PNG, TIFF, PGM, BMP or JPEG.
    #[arg(required = true, value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
}

/// One line of `detect --json`.
#[derive(Serialize)]
pub struct ImageReport<'a> {
    pub image: String,
    pub width: usize,
    pub height: usize,
    /// Otsu level in [0, 1].
    pub threshold: f64,
    pub fibers_dark: bool,
    /// The scale given with `--meters-per-pixel`; absent without one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub meters_per_pixel: Option<f64>,
    pub fibers: Vec<FiberReport<'a>>,
    /// Detection time only, decoding excluded.
    pub elapsed_ms: f64,
}

/// A fiber in `detect --json`: the detector's fields (pixels) and, with a scale, the same
/// positions and lengths in micrometers.
#[derive(Serialize)]
pub struct FiberReport<'a> {
    #[serde(flatten)]
    pub fiber: &'a Fiber,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub micrometers: Option<FiberMicrometers>,
}

/// Micrometer versions of a fiber's pixel fields (`x_um` = `x_px` × meters per pixel × 10⁶).
#[derive(Serialize, Debug, PartialEq)]
pub struct FiberMicrometers {
    pub endpoints_um: Vec<[f64; 2]>,
    pub major_axis_length_um: f64,
    /// Grasp point positions, same order as `grasp_points` (graph method).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grasp_points_um: Option<[[f64; 2]; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub measurements_um: Option<MeasurementsMicrometers>,
}

/// [`FiberMeasurements`](crate::detector::FiberMeasurements) lengths in micrometers.
#[derive(Serialize, Debug, PartialEq)]
pub struct MeasurementsMicrometers {
    pub contour_length_um: f64,
    pub end_to_end_um: f64,
    pub mean_width_um: f64,
    pub width_profile_um: Vec<f64>,
}

impl<'a> ImageReport<'a> {
    /// The report of `detection`; micrometer fields when `meters_per_pixel` is given.
    pub fn new(
        image: String,
        detection: &'a Detection,
        elapsed_ms: f64,
        meters_per_pixel: Option<f64>,
    ) -> ImageReport<'a> {
        ImageReport {
            image,
            width: detection.width,
            height: detection.height,
            threshold: detection.threshold,
            fibers_dark: detection.fibers_dark,
            meters_per_pixel,
            fibers: detection
                .fibers
                .iter()
                .map(|fiber| FiberReport {
                    fiber,
                    micrometers: meters_per_pixel.map(|scale| FiberMicrometers::of(fiber, scale)),
                })
                .collect(),
            elapsed_ms,
        }
    }
}

impl FiberMicrometers {
    /// `fiber`'s positions and lengths at `meters_per_pixel`.
    pub fn of(fiber: &Fiber, meters_per_pixel: f64) -> FiberMicrometers {
        let um = meters_per_pixel * 1e6;
        let point = |p: [f64; 2]| [p[0] * um, p[1] * um];
        FiberMicrometers {
            endpoints_um: fiber.endpoints_px.iter().map(|&p| point(p)).collect(),
            major_axis_length_um: fiber.major_axis_length * um,
            grasp_points_um: fiber
                .grasp_points
                .map(|g| [point(g[0].position_px), point(g[1].position_px)]),
            measurements_um: fiber
                .measurements
                .as_ref()
                .map(|m| MeasurementsMicrometers {
                    contour_length_um: m.contour_length_px * um,
                    end_to_end_um: m.end_to_end_px * um,
                    mean_width_um: m.mean_width_px * um,
                    width_profile_um: m.width_profile_px.iter().map(|w| w * um).collect(),
                }),
        }
    }
}

/// Reads an image file as the detector's gray input.
pub fn load_gray(path: &Path) -> Result<GrayImage, String> {
    let reader = image::ImageReader::open(path)
        .map_err(|e| e.to_string())?
        .with_guessed_format()
        .map_err(|e| e.to_string())?;
    let decoded = reader.decode().map_err(|e| e.to_string())?;
    Ok(dynamic_to_gray(decoded))
}

/// Runs the detector and measures how long it took, in milliseconds.
pub fn timed_detect(image: &GrayImage, config: &DetectorConfig) -> (Detection, f64) {
    let start = Instant::now();
    let detection = detect(image, config);
    (detection, start.elapsed().as_secs_f64() * 1e3)
}

pub fn run(args: DetectArgs) -> Result<(), String> {
    let mut config = args.detector.resolve()?;
    config.meters_per_pixel = args.meters_per_pixel;
    config
        .validate()
        .map_err(|e| format!("--meters-per-pixel: {e}"))?;
    if let Some(dir) = &args.overlay {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("{}: cannot create overlay directory: {e}", dir.display()))?;
    }
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let mut failures = 0usize;
    for path in &args.images {
        match process(path, &config, &args, &mut out) {
            Ok(()) => {}
            Err(reason) => {
                failures += 1;
                eprintln!("fiber-ends: {}: {reason}", path.display());
            }
        }
    }
    match failures {
        0 => Ok(()),
        n => Err(format!("{n} of {} images failed", args.images.len())),
    }
}

fn process(
    path: &Path,
    config: &DetectorConfig,
    args: &DetectArgs,
    out: &mut impl Write,
) -> Result<(), String> {
    let image = load_gray(path)?;
    let (detection, elapsed_ms) = timed_detect(&image, config);
    if args.json {
        let report = ImageReport::new(
            path.display().to_string(),
            &detection,
            elapsed_ms,
            config.meters_per_pixel,
        );
        let line = serde_json::to_string(&report).map_err(|e| e.to_string())?;
        writeln!(out, "{line}").map_err(|e| e.to_string())?;
    } else {
        write_table(path, &detection, elapsed_ms, out).map_err(|e| e.to_string())?;
    }
    if let Some(dir) = &args.overlay {
        let target = overlay_path(dir, path);
        let clearance = config.graph.in_pixels(config.meters_per_pixel);
        crate::overlay::draw(&detection, &image, clearance.clearance_radius_px)
            .save(&target)
            .map_err(|e| format!("cannot write overlay {}: {e}", target.display()))?;
    }
    Ok(())
}

/// `DIR/<file stem>.overlay.png`.
fn overlay_path(dir: &Path, image: &Path) -> PathBuf {
    let stem = image
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "image".into());
    dir.join(format!("{stem}.overlay.png"))
}

fn write_table(
    path: &Path,
    detection: &Detection,
    elapsed_ms: f64,
    out: &mut impl Write,
) -> std::io::Result<()> {
    writeln!(
        out,
        "{}: {}x{}, {} fibers, threshold {:.4}, {:.1} ms",
        path.display(),
        detection.width,
        detection.height,
        detection.fibers.len(),
        detection.threshold,
        elapsed_ms
    )?;
    if detection.fibers.is_empty() {
        return Ok(());
    }
    writeln!(
        out,
        "  {:>3}  {:>17}  {:>17}  {:>8}  {:>9}  flags",
        "id", "end 1 (x, y)", "end 2 (x, y)", "pixels", "major ax"
    )?;
    for fiber in &detection.fibers {
        let end = |i: usize| {
            fiber
                .endpoints_px
                .get(i)
                .map_or("-".to_string(), |[x, y]| format!("({x:.1}, {y:.1})"))
        };
        let flags: Vec<String> = fiber
            .flags
            .iter()
            .map(|f| {
                serde_json::to_value(f)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default()
            })
            .collect();
        writeln!(
            out,
            "  {:>3}  {:>17}  {:>17}  {:>8}  {:>9.1}  {}",
            fiber.id,
            end(0),
            end(1),
            fiber.pixel_count,
            fiber.major_axis_length,
            flags.join(",")
        )?;
    }
    Ok(())
}
