//! The one gate every calibration passes, whether loaded from a file or just fitted.
//!
//! [`validate`] turns a [`CalibrationSpec`] into a usable [`Calibration`] or refuses it with
//! the first reason found. [`CalibrationSet::load`](super::CalibrationSet::load) calls it for
//! every entry of a file and [`fit`](fn@super::fit) calls it on its result, so a calibration that
//! would be refused at start-up can never be produced by a fit either.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use super::error::{ensure_finite, CalibrationError};
use super::frames::check_frame_name;
use super::mapping::{Calibration, CalibrationSpec};
use super::plane::{self, Model};

/// Pixel pitch of the reference camera's sensor (Sony XCD-U100, ICX274 CCD, 1600x1200):
/// 4.4 µm square pixels.
pub const SENSOR_PIXEL_PITCH_M: f64 = 4.4e-6;
/// Total magnification range of the reference optics (Navitar 12x motorized zoom).
pub const MIN_MAGNIFICATION: f64 = 0.23;
pub const MAX_MAGNIFICATION: f64 = 3.5;
/// How far beyond the zoom range's nominal scales the default bounds reach.
pub const SCALE_MARGIN: f64 = 2.0;
/// `4.4 µm / 3.5 / 2` ≈ 0.629 µm/px: half the finest nominal scale (1.257 µm/px at 3.5x).
pub const DEFAULT_MIN_METERS_PER_PIXEL: f64 =
    SENSOR_PIXEL_PITCH_M / MAX_MAGNIFICATION / SCALE_MARGIN;
/// `4.4 µm / 0.23 x 2` ≈ 38.3 µm/px: twice the coarsest nominal scale (19.13 µm/px at 0.23x).
pub const DEFAULT_MAX_METERS_PER_PIXEL: f64 =
    SENSOR_PIXEL_PITCH_M / MIN_MAGNIFICATION * SCALE_MARGIN;
/// Default bound on the condition number of the map in normalised coordinates. A similarity
/// has 1; an affine map with a 1:k aspect ratio about k; a camera tilted by θ adds roughly
/// 1/cos θ. 10 leaves wide room for real optics and refuses maps that collapse a direction.
pub const DEFAULT_MAX_CONDITION_NUMBER: f64 = 10.0;
/// Default limit on the largest inlier image-side residual.
pub const DEFAULT_MAX_RESIDUAL_PX: f64 = 2.0;
/// Images larger than this on a side are refused as absurd.
pub const MAX_IMAGE_SIDE: u32 = 100_000;

/// Bounds a calibration must stay within. A file may carry its own under `limits:`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValidationLimits {
    /// Smallest local scale accepted anywhere in the image, m/px.
    pub min_meters_per_pixel: f64,
    /// Largest local scale accepted anywhere in the image, m/px.
    pub max_meters_per_pixel: f64,
    /// Largest condition number of the map in normalised coordinates.
    pub max_condition_number: f64,
    /// Largest inlier image-side residual of the fit, pixels; `null` turns the check off.
    pub max_residual_px: Option<f64>,
}

impl Default for ValidationLimits {
    fn default() -> Self {
        ValidationLimits {
            min_meters_per_pixel: DEFAULT_MIN_METERS_PER_PIXEL,
            max_meters_per_pixel: DEFAULT_MAX_METERS_PER_PIXEL,
            max_condition_number: DEFAULT_MAX_CONDITION_NUMBER,
            max_residual_px: Some(DEFAULT_MAX_RESIDUAL_PX),
        }
    }
}

impl ValidationLimits {
    /// The limits themselves must make sense.
    pub fn check(&self) -> Result<(), CalibrationError> {
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(CalibrationError::invalid(
                    format!("limits.{field}"),
                    format!("must be a positive number, got {v}"),
                ))
            }
        };
        positive("min_meters_per_pixel", self.min_meters_per_pixel)?;
        positive("max_meters_per_pixel", self.max_meters_per_pixel)?;
        positive("max_condition_number", self.max_condition_number)?;
        if let Some(limit) = self.max_residual_px {
            positive("max_residual_px", limit)?;
        }
        if self.min_meters_per_pixel >= self.max_meters_per_pixel {
            return Err(CalibrationError::invalid(
                "limits",
                format!(
                    "min_meters_per_pixel {} must be below max_meters_per_pixel {}",
                    self.min_meters_per_pixel, self.max_meters_per_pixel
                ),
            ));
        }
        if self.max_condition_number < 1.0 {
            return Err(CalibrationError::invalid(
                "limits.max_condition_number",
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

/// Checks `spec` against `limits` and builds the calibration, or says why not.
///
/// In order: the limits; every number finite; image size; frame names (valid, the table
/// frame not reused by a gripper) and gripper transforms; the lens (plumb_bob form, matching
/// image size, invertible over the image); the matrix (of its model's form, invertible, the
/// plane's horizon outside the image); the condition number of the map in Hartley-normalised
/// coordinates (the image corners and their table images each moved to centroid 0 and mean
/// distance √2); the local scale (both singular values of the pixel → table Jacobian at the
/// corners, edge midpoints and centre) within the m/px bounds; and, when the spec records its
/// fit, the residuals recomputed from the recorded points within the residual limit and
/// agreeing with the recorded figures.
///
/// ```
/// use fiber_ends::calibration::{validate, CalibrationError, Model, Setup, ValidationLimits};
/// let good = Setup::default().with_mapping(
///     Model::Affine,
///     [[5e-6, 0.0, 0.0], [0.0, 5e-6, 0.0], [0.0, 0.0, 1.0]],
///     None,
/// );
/// assert!(validate(&good, &ValidationLimits::default()).is_ok());
/// // 1 mm per pixel is far outside what the zoom range can give.
/// let coarse = Setup::default().with_mapping(
///     Model::Affine,
///     [[1e-3, 0.0, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 1.0]],
///     None,
/// );
/// assert!(matches!(
///     validate(&coarse, &ValidationLimits::default()),
///     Err(CalibrationError::ScaleOutOfBounds { .. })
/// ));
/// ```
pub fn validate(
    spec: &CalibrationSpec,
    limits: &ValidationLimits,
) -> Result<Calibration, CalibrationError> {
    limits.check()?;
    ensure_finite("table_height", &[spec.table_height])?;
    ensure_finite("reference_table_position", &spec.reference_table_position)?;
    let flat: Vec<f64> = spec.pixel_to_table.iter().flatten().copied().collect();
    ensure_finite("pixel_to_table", &flat)?;

    let [width, height] = spec.image_size;
    if width == 0 || height == 0 || width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(CalibrationError::invalid(
            "image_size",
            format!("must be between 1 and {MAX_IMAGE_SIDE} on each side, got {width}x{height}"),
        ));
    }

    check_frame_name(&spec.table_frame)?;
    let mut frames = Vec::with_capacity(spec.frames.len());
    for (name, frame) in &spec.frames {
        if *name == spec.table_frame {
            return Err(CalibrationError::InvalidFrame {
                frame: name.clone(),
                reason: "a gripper frame cannot have the table frame's name".into(),
            });
        }
        frames.push(frame.build(name)?);
    }

    let lens = match &spec.camera {
        None => None,
        Some(camera) => {
            for (field, value, expected) in [
                ("camera.image_width", camera.image_width, width),
                ("camera.image_height", camera.image_height, height),
            ] {
                if let Some(value) = value {
                    if value != expected {
                        return Err(CalibrationError::invalid(
                            field,
                            format!("{value} does not match image_size ({width}x{height})"),
                        ));
                    }
                }
            }
            let lens = camera.lens()?;
            lens.check_invertible(width, height)?;
            Some(lens)
        }
    };

    let mut matrix = plane::from_rows(&spec.pixel_to_table);
    plane::check_form(spec.model, &matrix)?;

    // The corners of the image, as ideal (undistorted) pixels.
    let (w, h) = (f64::from(width), f64::from(height));
    let mut corners = Vec::with_capacity(4);
    for corner in [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]] {
        corners.push(match &lens {
            Some(lens) => lens.undistort(corner)?,
            None => corner,
        });
    }
    // The divisor is linear in the pixel, so one sign at all corners of the (convex) image
    // means the horizon does not cross it. Make that sign positive.
    let divisors: Vec<f64> = corners
        .iter()
        .map(|&c| plane::divisor(&matrix, c))
        .collect();
    if divisors.iter().all(|&d| d < 0.0) {
        matrix = -matrix;
    } else if !divisors.iter().all(|&d| d > 0.0) {
        return Err(CalibrationError::HorizonInImage);
    }
    let Some(inverse) = matrix.try_inverse() else {
        return Err(CalibrationError::NearSingular {
            condition: f64::INFINITY,
            limit: limits.max_condition_number,
        });
    };

    let condition = normalised_condition_number(&matrix, &corners);
    if condition.is_nan() || condition > limits.max_condition_number {
        return Err(CalibrationError::NearSingular {
            condition,
            limit: limits.max_condition_number,
        });
    }

    let calibration = Calibration {
        spec: spec.clone(),
        pixel_to_table: matrix,
        table_to_pixel: inverse,
        lens,
        frames,
    };

    for gx in [0.0, 0.5, 1.0] {
        for gy in [0.0, 0.5, 1.0] {
            let at = [gx * w, gy * h];
            let [largest, smallest] = calibration.meters_per_pixel_at(at)?;
            for scale in [largest, smallest] {
                if !(limits.min_meters_per_pixel..=limits.max_meters_per_pixel).contains(&scale) {
                    return Err(CalibrationError::ScaleOutOfBounds {
                        meters_per_pixel: scale,
                        at,
                        min: limits.min_meters_per_pixel,
                        max: limits.max_meters_per_pixel,
                    });
                }
            }
        }
    }

    if let Some(record) = &spec.fit {
        check_fit_record(&calibration, record, limits)?;
    }
    Ok(calibration)
}

/// σ_max / σ_min of the map with both sides Hartley-normalised (unit-free, 1 for a similarity).
fn normalised_condition_number(matrix: &Matrix3<f64>, image_corners: &[[f64; 2]]) -> f64 {
    let mapped: Option<Vec<[f64; 2]>> = image_corners
        .iter()
        .map(|&c| plane::apply(matrix, c))
        .collect();
    let (Some(mapped), Some(t_pixel)) = (mapped, plane::normalising_transform(image_corners))
    else {
        return f64::INFINITY;
    };
    let (Some(t_table), Some(t_pixel_inverse)) =
        (plane::normalising_transform(&mapped), t_pixel.try_inverse())
    else {
        return f64::INFINITY;
    };
    let normalised = t_table * matrix * t_pixel_inverse;
    let singular = normalised.singular_values();
    let (max, min) = (singular.max(), singular.min());
    if min > 0.0 {
        max / min
    } else {
        f64::INFINITY
    }
}

/// Image-side and table-side RMS and maximum over `inliers`.
pub(crate) fn summarise(
    residuals: &[super::Residual],
    inliers: impl Iterator<Item = usize>,
) -> [f64; 4] {
    let (mut sum_px, mut max_px, mut sum_m, mut max_m, mut n) =
        (0.0, 0.0_f64, 0.0, 0.0_f64, 0usize);
    for i in inliers {
        let r = residuals[i];
        sum_px += r.image_px * r.image_px;
        sum_m += r.table_m * r.table_m;
        max_px = max_px.max(r.image_px);
        max_m = max_m.max(r.table_m);
        n += 1;
    }
    let n = n.max(1) as f64;
    [
        (sum_px / n).sqrt(),
        max_px,
        (sum_m / n).sqrt() * 1e6,
        max_m * 1e6,
    ]
}

fn check_fit_record(
    calibration: &Calibration,
    record: &super::FitRecord,
    limits: &ValidationLimits,
) -> Result<(), CalibrationError> {
    let numbers = [record.rms_px, record.max_px, record.rms_um, record.max_um];
    ensure_finite("fit residuals", &numbers)?;
    if let Some(threshold) = record.ransac_threshold_px {
        ensure_finite("fit.ransac_threshold_px", &[threshold])?;
    }
    let model: Model = calibration.model();
    if record.points.len() > super::fit::MAX_POINTS {
        return Err(CalibrationError::invalid(
            "fit.points",
            format!(
                "at most {} are accepted, got {}",
                super::fit::MAX_POINTS,
                record.points.len()
            ),
        ));
    }
    for (i, p) in record.points.iter().enumerate() {
        ensure_finite(&format!("fit.points[{i}]"), p)?;
    }
    let mut is_outlier = vec![false; record.points.len()];
    for &i in &record.outliers {
        match is_outlier.get_mut(i) {
            Some(flag) if !*flag => *flag = true,
            _ => {
                return Err(CalibrationError::invalid(
                    "fit.outliers",
                    format!("index {i} is out of range or repeated"),
                ))
            }
        }
    }
    let inliers = is_outlier.iter().filter(|o| !**o).count();
    if inliers < model.min_points() {
        return Err(CalibrationError::TooFewPoints {
            model,
            needed: model.min_points(),
            got: inliers,
        });
    }
    let residuals = record
        .points
        .iter()
        .map(|p| calibration.residual([p[0], p[1]], [p[2], p[3]]))
        .collect::<Result<Vec<_>, _>>()?;
    let recomputed = summarise(&residuals, (0..residuals.len()).filter(|&i| !is_outlier[i]));
    if let Some(limit_px) = limits.max_residual_px {
        if recomputed[1] > limit_px {
            return Err(CalibrationError::ResidualTooLarge {
                max_px: recomputed[1],
                limit_px,
            });
        }
    }
    for (name, stored, actual) in [
        ("rms_px", record.rms_px, recomputed[0]),
        ("max_px", record.max_px, recomputed[1]),
        ("rms_um", record.rms_um, recomputed[2]),
        ("max_um", record.max_um, recomputed[3]),
    ] {
        // The file is written with full precision; allow for decimal rounding by hand edits.
        if (stored - actual).abs() > 1e-6 * actual.abs().max(1.0) {
            return Err(CalibrationError::invalid(
                format!("fit.{name}"),
                format!("records {stored} but the recorded points give {actual}"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::synthetic::{example_pixel_to_table, grid_correspondences};
    use crate::calibration::{fit, CalibrationSet, FitOptions};

    fn file(calibration_body: &str) -> String {
        format!("calibrations:\n  a:\n{calibration_body}")
    }

    const AFFINE: &str =
        "    model: affine\n    pixel_to_table: [[5.0e-6, 0, 0], [0, 5.0e-6, 0], [0, 0, 1]]\n";

    fn refused(text: &str) -> CalibrationError {
        match CalibrationSet::from_yaml_str(text) {
            Ok(_) => panic!("accepted:\n{text}"),
            Err(e) => e,
        }
    }

    type Expectation = fn(&CalibrationError) -> bool;

    #[test]
    fn every_check_applies_at_load() {
        let cases: Vec<(String, Expectation)> = vec![
            (
                file("    model: homography\n    pixel_to_table: [[5.0e-6, 0, 0], [0, 5.0e-6, 0], [0.001, 0, -0.8]]\n"),
                |e| matches!(e, CalibrationError::HorizonInImage),
            ),
            (
                file("    model: affine\n    pixel_to_table: [[5.0e-6, 0, 0], [0, 2.0e-7, 0], [0, 0, 1]]\n"),
                |e| matches!(e, CalibrationError::NearSingular { .. }),
            ),
            (
                file("    model: affine\n    pixel_to_table: [[5.0e-6, 0, 0], [1.0e-5, 2.0e-6, 0], [0, 0, 0]]\n"),
                |e| matches!(e, CalibrationError::WrongModelForm { .. }),
            ),
            (
                file("    model: affine\n    pixel_to_table: [[0, 0, 0], [0, 0, 0], [0, 0, 1]]\n"),
                |e| matches!(e, CalibrationError::WrongModelForm { .. }),
            ),
            (
                file("    model: similarity\n    pixel_to_table: [[5.0e-6, 1.0e-6, 0], [0, 5.0e-6, 0], [0, 0, 1]]\n"),
                |e| matches!(e, CalibrationError::WrongModelForm { .. }),
            ),
            (
                file("    model: affine\n    pixel_to_table: [[1.0e-4, 0, 0], [0, 1.0e-4, 0], [0, 0, 1]]\n"),
                |e| matches!(e, CalibrationError::ScaleOutOfBounds { .. }),
            ),
            (
                file(&format!("{AFFINE}    image_size: [0, 1200]\n")),
                |e| matches!(e, CalibrationError::InvalidValue { .. }),
            ),
            (
                file(&format!(
                    "{AFFINE}    frames:\n      g: {{ translation: [0, 0, 0] }}\n      g: {{ translation: [1, 0, 0] }}\n"
                )),
                |e| matches!(e, CalibrationError::Parse { message, .. } if message.contains("duplicate entry `g`")),
            ),
            (
                file(&format!("{AFFINE}    table_height: .inf\n")),
                |e| matches!(e, CalibrationError::NonFinite { .. }),
            ),
            (
                file(&format!("{AFFINE}    frames:\n      xy_table: {{ translation: [0, 0, 0] }}\n")),
                |e| matches!(e, CalibrationError::InvalidFrame { .. }),
            ),
            (
                file(&format!(
                    "{AFFINE}    frames:\n      g: {{ translation: [0, 0, 0], rotation: {{ quaternion: [0, 0, 0, 0.5] }} }}\n"
                )),
                |e| matches!(e, CalibrationError::InvalidFrame { .. }),
            ),
            (
                file(&format!(
                    "{AFFINE}    camera:\n      camera_matrix: {{ rows: 3, cols: 3, data: [1000, 0, 800, 0, 1000, 600, 0, 0, 1] }}\n      \
                     distortion_model: plumb_bob\n      distortion_coefficients: {{ rows: 1, cols: 5, data: [-1.0, 0, 0, 0, 0] }}\n"
                )),
                |e| matches!(e, CalibrationError::Distortion { .. }),
            ),
            (
                file(&format!(
                    "{AFFINE}    camera:\n      camera_matrix: {{ rows: 3, cols: 3, data: [1000, 0, 800, 0, 1000, 600, 0, 0, 1] }}\n      \
                     distortion_model: rational_polynomial\n      distortion_coefficients: {{ rows: 1, cols: 5, data: [0, 0, 0, 0, 0] }}\n"
                )),
                |e| matches!(e, CalibrationError::Distortion { .. }),
            ),
            (
                file(&format!(
                    "{AFFINE}    camera:\n      image_width: 640\n      camera_matrix: {{ rows: 3, cols: 3, data: [1000, 0, 800, 0, 1000, 600, 0, 0, 1] }}\n      \
                     distortion_model: plumb_bob\n      distortion_coefficients: {{ rows: 1, cols: 5, data: [0, 0, 0, 0, 0] }}\n"
                )),
                |e| matches!(e, CalibrationError::InvalidValue { .. }),
            ),
        ];
        for (text, expected) in cases {
            let err = refused(&text);
            assert!(expected(err.root()), "{text}\n=> {err}");
        }
    }

    #[test]
    fn a_recorded_fit_is_recomputed_at_load() {
        let points = grid_correspondences(
            &example_pixel_to_table(),
            None,
            [1600, 1200],
            [5, 4],
            0.3,
            8,
        );
        let report = fit(&points, Model::Homography, &FitOptions::default()).unwrap();
        let mut set = CalibrationSet::new(ValidationLimits::default()).unwrap();
        set.insert("a", &report.calibration).unwrap();
        let text = set.to_yaml_string().unwrap();
        assert!(CalibrationSet::from_yaml_str(&text).is_ok());

        // Claiming better residuals than the points give is caught.
        let mut spec = report.calibration.spec().clone();
        spec.fit.as_mut().unwrap().max_px /= 2.0;
        assert!(matches!(
            validate(&spec, &ValidationLimits::default()),
            Err(CalibrationError::InvalidValue { .. })
        ));

        // A recorded point moved by 5 px pushes the residuals over the limit.
        let mut spec = report.calibration.spec().clone();
        spec.fit.as_mut().unwrap().points[3][0] += 5.0;
        assert!(matches!(
            validate(&spec, &ValidationLimits::default()),
            Err(CalibrationError::ResidualTooLarge { .. })
        ));

        // Stricter limits at load refuse what a looser fit accepted.
        let strict = ValidationLimits {
            max_residual_px: Some(report.max_px / 2.0),
            ..ValidationLimits::default()
        };
        assert!(matches!(
            validate(report.calibration.spec(), &strict),
            Err(CalibrationError::ResidualTooLarge { .. })
        ));

        let mut spec = report.calibration.spec().clone();
        spec.fit.as_mut().unwrap().outliers = vec![1, 1];
        assert!(validate(&spec, &ValidationLimits::default()).is_err());
    }

    #[test]
    fn default_scale_bounds_follow_from_the_camera() {
        assert!((DEFAULT_MIN_METERS_PER_PIXEL - 0.6286e-6).abs() < 1e-10);
        assert!((DEFAULT_MAX_METERS_PER_PIXEL - 38.26e-6).abs() < 1e-8);
        assert!(ValidationLimits::default().check().is_ok());
    }
}
