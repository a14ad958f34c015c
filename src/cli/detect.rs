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
    pub fibers: &'a [Fiber],
    /// Detection time only, decoding excluded.
    pub elapsed_ms: f64,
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
    let config = args.detector.resolve()?;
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
        let report = ImageReport {
            image: path.display().to_string(),
            width: detection.width,
            height: detection.height,
            threshold: detection.threshold,
            fibers_dark: detection.fibers_dark,
            fibers: &detection.fibers,
            elapsed_ms,
        };
        let line = serde_json::to_string(&report).map_err(|e| e.to_string())?;
        writeln!(out, "{line}").map_err(|e| e.to_string())?;
    } else {
        write_table(path, &detection, elapsed_ms, out).map_err(|e| e.to_string())?;
    }
    if let Some(dir) = &args.overlay {
        let target = overlay_path(dir, path);
        crate::overlay::draw(&detection, &image)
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
