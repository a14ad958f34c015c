//! `fiber-ends calibrate`: fits a calibration to a CSV of pixel ↔ table points, prints its
//! residuals and merges it, by name, into a calibration file written atomically.
//!
//! The new calibration takes its setup (table frame, table height, reference table position,
//! image size, gripper frames, lens) from the entry of the same name when the file has one,
//! else from the file's active calibration without its lens, else the defaults; `--camera-info`
//! sets the lens from a ROS `camera_calibration` YAML, and `--table-position`, `--table-height`
//! and `--table-frame` override the rest. The file is rewritten by the program:
//! comments in it are not kept (the previous version is kept as `<file>.bak`).

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use crate::calibration::{
    self, fit, CalibrationError, CalibrationSet, CameraSpec, Correspondence, FitOptions, FitReport,
    Handedness, Model, PointSide, RansacOptions, Setup, ValidationLimits,
};

/// Units of the table columns of the CSV.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TableUnits {
    M,
    Mm,
    Um,
}

impl TableUnits {
    fn meters(self) -> f64 {
        match self {
            TableUnits::M => 1.0,
            TableUnits::Mm => 1e-3,
            TableUnits::Um => 1e-6,
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// CSV with one correspondence per line: `px,py,tx,ty` (measured pixel, known table
    /// position at the reference table position). A header line and `#` comments are allowed.
    pub points: PathBuf,
    /// Plane model to fit (homography needs ≥ 4 points, affine ≥ 3, similarity ≥ 2).
    #[arg(long, value_enum)]
    pub model: Model,
    /// Fit robustly and report the outliers.
    #[arg(long)]
    pub ransac: bool,
    /// RANSAC inlier threshold on the image-side residual, pixels.
    #[arg(long, value_name = "PX", requires = "ransac", default_value_t = RansacOptions::default().threshold_px)]
    pub threshold: f64,
    /// RANSAC seed (the same seed and points give the same result).
    #[arg(long, requires = "ransac", default_value_t = RansacOptions::default().seed)]
    pub seed: u64,
    /// Name of the calibration in the file (e.g. the zoom setting).
    #[arg(long, default_value = "default")]
    pub name: String,
    /// Calibration file to create or merge into.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Whether a similarity may mirror the image.
    #[arg(long, value_enum, default_value_t = Handedness::Auto)]
    pub handedness: Handedness,
    /// Units of the table columns.
    #[arg(long, value_enum, default_value_t = TableUnits::M)]
    pub table_units: TableUnits,
    /// Residual limit in pixels, stored in the file's limits (default: the file's, else 2 px).
    #[arg(long, value_name = "PX")]
    pub max_residual_px: Option<f64>,
    /// Make this calibration the active one (a new file's first calibration always is).
    #[arg(long)]
    pub activate: bool,
    /// Camera intrinsics and plumb_bob distortion, as the ROS camera_calibration tool writes them.
    #[arg(long, value_name = "YAML")]
    pub camera_info: Option<PathBuf>,
    /// The XY table's position reading (meters) while the points were measured; stored as the
    /// calibration's reference table position (default: inherited, else 0,0,0).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_triple, allow_hyphen_values = true)]
    pub table_position: Option<[f64; 3]>,
    /// z of the table surface in the table frame, meters (default: inherited, else 0).
    #[arg(long, value_name = "Z", allow_hyphen_values = true)]
    pub table_height: Option<f64>,
    /// Name of the table frame (default: inherited, else xy_table).
    #[arg(long, value_name = "NAME")]
    pub table_frame: Option<String>,
}

fn parse_triple(text: &str) -> Result<[f64; 3], String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{v}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match values.as_slice() {
        [x, y, z] if values.iter().all(|v| v.is_finite()) => Ok([*x, *y, *z]),
        [_, _, _] => Err("values must be finite".into()),
        _ => Err(format!(
            "expected X,Y,Z (three numbers), got {} values",
            values.len()
        )),
    }
}

/// Why the command failed; nothing is written in any of these cases.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("{path} line {line}: {reason}")]
    Csv {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{path} holds no points")]
    NoPoints { path: PathBuf },
    #[error("{path} lines {first} and {second}: duplicate {side} positions")]
    Duplicate {
        path: PathBuf,
        first: usize,
        second: usize,
        side: PointSide,
    },
    #[error("{path}: {source}")]
    CameraInfo {
        path: PathBuf,
        #[source]
        source: CalibrationError,
    },
    #[error(
        "{path} exists but does not load, so it is left alone (fix or move it first): {source}"
    )]
    ExistingFile {
        path: PathBuf,
        #[source]
        source: CalibrationError,
    },
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    #[error("cannot print the report: {0}")]
    Output(#[source] io::Error),
}

/// A correspondence and the CSV line it came from (1-based).
pub type NumberedPoint = (usize, Correspondence);

/// Parses `px,py,tx,ty` lines; the table columns are multiplied by `table_scale` to meters.
/// Empty lines and lines starting with `#` are skipped; the first other line is a header when
/// none of its fields is a number.
pub fn parse_points_csv(
    text: &str,
    table_scale: f64,
) -> Result<Vec<NumberedPoint>, (usize, String)> {
    let mut points = Vec::new();
    let mut first = true;
    for (index, raw) in text.lines().enumerate() {
        let line = index + 1;
        let content = raw.trim();
        if content.is_empty() || content.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = content.split(',').map(str::trim).collect();
        let is_header = first && fields.iter().all(|f| f.parse::<f64>().is_err());
        first = false;
        if is_header {
            continue;
        }
        if fields.len() != 4 {
            return Err((
                line,
                format!(
                    "expected 4 comma-separated values px,py,tx,ty, found {}",
                    fields.len()
                ),
            ));
        }
        let mut values = [0.0; 4];
        for (k, field) in fields.iter().enumerate() {
            let value: f64 = field
                .parse()
                .map_err(|_| (line, format!("value {} `{field}` is not a number", k + 1)))?;
            if !value.is_finite() {
                return Err((
                    line,
                    format!("value {} `{field}` is not a finite number", k + 1),
                ));
            }
            values[k] = value;
        }
        points.push((
            line,
            (
                [values[0], values[1]],
                [values[2] * table_scale, values[3] * table_scale],
            ),
        ));
    }
    Ok(points)
}

/// Reads a ROS camera_calibration / camera_info_manager YAML file.
pub fn read_camera_info(path: &Path) -> Result<CameraSpec, CalibrateError> {
    let text = std::fs::read_to_string(path).map_err(|source| CalibrateError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let camera_error = |source| CalibrateError::CameraInfo {
        path: path.to_path_buf(),
        source,
    };
    let camera: CameraSpec = serde_norway::from_str(&text).map_err(|e| {
        camera_error(CalibrationError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    })?;
    camera.lens().map_err(camera_error)?;
    Ok(camera)
}

/// Runs the command, printing the report to stdout.
pub fn run(args: CalibrateArgs) -> Result<(), CalibrateError> {
    let stdout = io::stdout();
    run_to(args, &mut stdout.lock())
}

/// Runs the command, printing the report to `out`.
pub fn run_to(args: CalibrateArgs, out: &mut dyn Write) -> Result<(), CalibrateError> {
    let text = std::fs::read_to_string(&args.points).map_err(|source| CalibrateError::Read {
        path: args.points.clone(),
        source,
    })?;
    let numbered =
        parse_points_csv(&text, args.table_units.meters()).map_err(|(line, reason)| {
            CalibrateError::Csv {
                path: args.points.clone(),
                line,
                reason,
            }
        })?;
    if numbered.is_empty() {
        return Err(CalibrateError::NoPoints {
            path: args.points.clone(),
        });
    }
    let lines: Vec<usize> = numbered.iter().map(|(line, _)| *line).collect();
    let points: Vec<Correspondence> = numbered.iter().map(|(_, c)| *c).collect();

    let existing = if args.out.exists() {
        Some(
            CalibrationSet::load(&args.out).map_err(|source| CalibrateError::ExistingFile {
                path: args.out.clone(),
                source,
            })?,
        )
    } else {
        None
    };
    let mut set = match &existing {
        Some(set) => set.clone(),
        None => CalibrationSet::new(ValidationLimits::default())?,
    };
    if let Some(limit) = args.max_residual_px {
        set.set_limits(ValidationLimits {
            max_residual_px: Some(limit),
            ..set.limits().clone()
        })?;
    }

    let mut setup = match (set.get(Some(&args.name)), set.get(None)) {
        (Ok(same_name), _) => same_name.spec().setup(),
        (Err(_), Ok(active)) => Setup {
            camera: None,
            ..active.spec().setup()
        },
        (Err(_), Err(_)) => Setup::default(),
    };
    if let Some(position) = args.table_position {
        setup.reference_table_position = position;
    }
    if let Some(height) = args.table_height {
        setup.table_height = height;
    }
    if let Some(frame) = &args.table_frame {
        setup.table_frame = frame.clone();
    }
    if let Some(path) = &args.camera_info {
        let camera = read_camera_info(path)?;
        if let (Some(w), Some(h)) = (camera.image_width, camera.image_height) {
            setup.image_size = [w, h];
        }
        setup.camera = Some(camera);
    }

    let options = FitOptions {
        setup,
        limits: set.limits().clone(),
        ransac: args.ransac.then(|| RansacOptions {
            threshold_px: args.threshold,
            seed: args.seed,
            ..RansacOptions::default()
        }),
        handedness: args.handedness,
    };
    let report = fit(&points, args.model, &options).map_err(|e| match e {
        CalibrationError::DuplicatePoint {
            first,
            second,
            side,
        } => CalibrateError::Duplicate {
            path: args.points.clone(),
            first: lines[first],
            second: lines[second],
            side,
        },
        other => CalibrateError::Calibration(other),
    })?;

    print_report(out, &args, &report, &lines).map_err(CalibrateError::Output)?;

    let previously_active = set.active_name().map(str::to_string);
    set.insert(&args.name, &report.calibration)?;
    match previously_active {
        Some(active) if !args.activate => set.set_active(&active)?,
        _ => set.set_active(&args.name)?,
    }
    set.save_atomic(&args.out)?;
    let backup = calibration::backup_path(&args.out);
    writeln!(
        out,
        "wrote `{}` to {} (active: {}){}",
        args.name,
        args.out.display(),
        set.active_name().unwrap_or("none"),
        if existing.is_some() {
            format!("; previous version kept as {}", backup.display())
        } else {
            String::new()
        }
    )
    .map_err(CalibrateError::Output)?;
    Ok(())
}

fn print_report(
    out: &mut dyn Write,
    args: &CalibrateArgs,
    report: &FitReport,
    lines: &[usize],
) -> io::Result<()> {
    let cal = &report.calibration;
    writeln!(
        out,
        "fitted {} `{}` to {} of {} points from {}",
        args.model,
        args.name,
        report.inliers(),
        report.residuals.len(),
        args.points.display()
    )?;
    writeln!(
        out,
        "  image side (px):  rms {:.4}  max {:.4}",
        report.rms_px, report.max_px
    )?;
    writeln!(
        out,
        "  table side (um):  rms {:.4}  max {:.4}",
        report.rms_um, report.max_um
    )?;
    let [w, h] = cal.spec().image_size;
    if let Ok([large, small]) = cal.meters_per_pixel_at([f64::from(w) / 2.0, f64::from(h) / 2.0]) {
        writeln!(
            out,
            "  scale at the image centre: {:.4} / {:.4} um/px; image mirrored: {}",
            large * 1e6,
            small * 1e6,
            if report.mirrored { "yes" } else { "no" }
        )?;
    }
    if args.ransac {
        if report.outliers.is_empty() {
            writeln!(out, "  outliers (threshold {} px): none", args.threshold)?;
        } else {
            writeln!(
                out,
                "  outliers (threshold {} px): {}",
                args.threshold,
                report.outliers.len()
            )?;
            for &i in &report.outliers {
                writeln!(
                    out,
                    "    line {}: residual {:.2} px ({:.1} um)",
                    lines[i],
                    report.residuals[i].image_px,
                    report.residuals[i].table_m * 1e6
                )?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_with_header_comments_and_units() {
        let text = "# measured 2026-12-01\npx, py, tx, ty\n\n10,20,1.5,2.5\n 30 , 40 , -1 , 0 \n";
        let points = parse_points_csv(text, 1e-3).unwrap();
        assert_eq!(points.len(), 2);
        assert_eq!(points[0], (4, ([10.0, 20.0], [1.5e-3, 2.5e-3])));
        assert_eq!(points[1], (5, ([30.0, 40.0], [-1e-3, 0.0])));
        assert!(parse_points_csv("", 1.0).unwrap().is_empty());
    }

    #[test]
    fn table_positions_parse() {
        assert_eq!(parse_triple("0.01, -0.02,0").unwrap(), [0.01, -0.02, 0.0]);
        assert!(parse_triple("1,2").is_err());
        assert!(parse_triple("1,2,x").is_err());
        assert!(parse_triple("1,2,inf").is_err());
    }

    #[test]
    fn csv_errors_name_the_line() {
        for (text, line, expected) in [
            ("px,py,tx,ty\n1,2,3\n", 2, "found 3"),
            ("1,2,3,4\n1,2,x,4\n", 2, "value 3 `x` is not a number"),
            ("1,2,3,4\n\n1,2,3,nan\n", 3, "not a finite number"),
            ("1,2,3,4\n1,2,3,4,5\n", 2, "found 5"),
            ("px,py,tx,ty\npx,py,tx,ty\n", 2, "not a number"),
        ] {
            let (got_line, reason) = parse_points_csv(text, 1.0).unwrap_err();
            assert_eq!(got_line, line, "{text:?}");
            assert!(reason.contains(expected), "{text:?}: {reason}");
        }
    }
}
