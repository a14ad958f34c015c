//! Calibration: from image pixels to the XY-table frame and the gripper frames, and back.
//!
//! A measured pixel is first undistorted with the optional `plumb_bob` lens model
//! ([`PlumbBob`], the `sensor_msgs/CameraInfo` model), then mapped by a plane homography (or its
//! affine / similarity special cases, [`Model`]) to the table surface, compensated for how far
//! the table has moved since calibration, and finally expressed in the table frame or any
//! named gripper frame. The conventions are spelled out in [`mapping`].
//!
//! Calibrations live in a YAML file holding several named ones (e.g. one per zoom setting);
//! [`CalibrationSet`] loads it with every entry checked by [`validate`](fn@validate), and saves it
//! atomically. A pure library: no ROS, no clocks, no printing.

pub mod distortion;
mod error;
pub mod fit;
pub mod frames;
pub mod mapping;
pub mod plane;
mod rng;
mod set;
pub mod synthetic;
mod validate;

pub use distortion::PlumbBob;
pub use error::{CalibrationError, PointSide};
pub use fit::{fit, Correspondence, FitOptions, FitReport, Handedness, RansacOptions};
pub use frames::{FrameSpec, GripperFrame, Mount, RotationSpec};
pub use mapping::{
    Calibration, CalibrationSpec, CameraSpec, FitRecord, MatrixData, Residual, Setup,
};
pub use plane::Model;
pub use set::{backup_path, CalibrationSet};
pub use validate::{
    validate, ValidationLimits, DEFAULT_MAX_CONDITION_NUMBER, DEFAULT_MAX_METERS_PER_PIXEL,
    DEFAULT_MAX_RESIDUAL_PX, DEFAULT_MIN_METERS_PER_PIXEL, MAX_MAGNIFICATION, MIN_MAGNIFICATION,
    SCALE_MARGIN, SENSOR_PIXEL_PITCH_M,
};
