//! Every way a calibration can be refused, each with the reason a user needs to fix it.

use std::path::PathBuf;

use super::Model;

/// Which side of the correspondences a geometric refusal is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PointSide {
    /// The measured image positions (pixels).
    Pixel,
    /// The known table positions (meters).
    Table,
}

impl std::fmt::Display for PointSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PointSide::Pixel => "pixel",
            PointSide::Table => "table",
        })
    }
}

/// Why a calibration was refused, or a mapping could not be computed.
///
/// Correspondence indices are 0-based positions in the slice given to
/// [`fit`](fn@super::fit::fit); the command line turns them into CSV line numbers.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error("cannot read calibration file {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write calibration file {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("calibration file {path} does not parse: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("calibration `{name}` refused: {source}")]
    InCalibration {
        name: String,
        #[source]
        source: Box<CalibrationError>,
    },
    #[error("a {model} fit needs at least {needed} distinct points, got {got}")]
    TooFewPoints {
        model: Model,
        needed: usize,
        got: usize,
    },
    #[error("points {first} and {second} are duplicates on the {side} side")]
    DuplicatePoint {
        first: usize,
        second: usize,
        side: PointSide,
    },
    #[error(
        "the {side} points are (nearly) collinear: {detail}; spread them over the whole field of view"
    )]
    CollinearPoints { side: PointSide, detail: String },
    #[error("the points do not determine a unique {model}: {reason}")]
    DegeneratePoints { model: Model, reason: String },
    #[error("{what} is not a finite number")]
    NonFinite { what: String },
    #[error(
        "the mapping is singular or nearly so: condition number {condition:.3e} in normalised \
         coordinates exceeds the limit {limit}"
    )]
    NearSingular { condition: f64, limit: f64 },
    #[error(
        "the plane's horizon crosses the image (the mapping sends part of the image to infinity)"
    )]
    HorizonInImage,
    #[error(
        "scale {meters_per_pixel:.4e} m/px at pixel ({}, {}) is outside the allowed \
         [{min:.4e}, {max:.4e}] m/px",
        at[0],
        at[1]
    )]
    ScaleOutOfBounds {
        meters_per_pixel: f64,
        at: [f64; 2],
        min: f64,
        max: f64,
    },
    #[error("maximum residual {max_px:.4} px exceeds the limit {limit_px} px")]
    ResidualTooLarge { max_px: f64, limit_px: f64 },
    #[error("the {model} matrix is not of that model's form: {reason}")]
    WrongModelForm { model: Model, reason: String },
    #[error("lens distortion refused: {reason}")]
    Distortion { reason: String },
    #[error(
        "undistorting pixel ({}, {}) did not converge (is it far outside the image?)",
        px[0],
        px[1]
    )]
    UndistortionDiverged { px: [f64; 2] },
    #[error("point maps to infinity (it lies on the plane's horizon)")]
    PointAtInfinity,
    #[error("unknown frame `{frame}`; known frames: {}", known.join(", "))]
    UnknownFrame { frame: String, known: Vec<String> },
    #[error("frame `{frame}` refused: {reason}")]
    InvalidFrame { frame: String, reason: String },
    #[error("unknown calibration `{name}`; the file has: {}", known.join(", "))]
    UnknownCalibration { name: String, known: Vec<String> },
    #[error("no calibration selected: the file holds {} and names no `active` one", describe_names(.known))]
    NoActiveCalibration { known: Vec<String> },
    #[error("invalid `{field}`: {reason}")]
    InvalidValue { field: String, reason: String },
    #[error(
        "cannot tell whether the image is mirrored from collinear or two points; \
         set the handedness explicitly (proper or mirrored)"
    )]
    AmbiguousHandedness,
    #[error("robust fit failed: {reason}")]
    RansacFailed { reason: String },
}

fn describe_names(names: &[String]) -> String {
    if names.is_empty() {
        "no calibrations".to_string()
    } else {
        format!("calibrations {}", names.join(", "))
    }
}

impl CalibrationError {
    pub(crate) fn non_finite(what: impl Into<String>) -> Self {
        CalibrationError::NonFinite { what: what.into() }
    }

    pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        CalibrationError::InvalidValue {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The refusal itself, without the "calibration `name` refused" wrapper.
    pub fn root(&self) -> &CalibrationError {
        match self {
            CalibrationError::InCalibration { source, .. } => source.root(),
            other => other,
        }
    }
}

/// Checks that every value is finite, naming the first that is not.
pub(crate) fn ensure_finite(what: &str, values: &[f64]) -> Result<(), CalibrationError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(_) if values.len() == 1 => Err(CalibrationError::non_finite(what)),
        Some(i) => Err(CalibrationError::non_finite(format!("{what}[{i}]"))),
    }
}
