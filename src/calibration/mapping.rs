//! One calibration: pixel → (undistort) → plane map → table frame → gripper frames, and back.
//!
//! # Frames and the table position
//!
//! The camera is fixed to the station; the XY table moves the sample under it. The calibration
//! was measured with the table at `reference_table_position` (the table controller's reading,
//! meters, along the table frame's own axes). Three frames are involved:
//!
//! * the **station frame**: fixed to the camera, and equal to the table frame when the table
//!   stands at the reference position. The plane map sends a pixel to station coordinates
//!   `(X, Y)` of the table surface.
//! * the **table frame** (`table_frame`, e.g. `xy_table`): fixed to the moving table top, so a
//!   fiber lying on the table keeps its table coordinates when the table moves. The table
//!   surface is the plane `z = table_height`.
//! * **gripper frames**: rigid transforms from the table frame (see [`FrameSpec`]), each either
//!   fixed to the station or carried by the table ([`Mount`]).
//!
//! With the table at `current`, its displacement is `d = current − reference` (all three
//! axes), the surface point a pixel shows is, in station coordinates,
//! `q_station = (X, Y, table_height + d_z)`, and in table coordinates
//!
//! ```text
//! q_table = q_station − d = (X − d_x, Y − d_y, table_height)
//! ```
//!
//! A gripper frame with pose `P` (table from gripper) gives `P⁻¹ · q_station` when mounted on
//! the station and `P⁻¹ · q_table` when mounted on the table. `table_position = None` means the
//! table is at the reference position (`d = 0`). The camera's view of a raised or lowered
//! table (perspective change with `d_z`) is not modelled: the lens is treated as looking
//! straight down, which is what the zoom microscope's narrow field gives.
//!
//! The inverse ([`Calibration::frame_to_pixel`]) undoes each step and projects the point
//! vertically onto the table surface (its `z` does not change the pixel), then re-applies the
//! lens distortion.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::distortion::PlumbBob;
use super::error::{ensure_finite, CalibrationError};
use super::frames::{FrameSpec, GripperFrame, Mount};
use super::plane::{self, Model};

/// The frame name used when a file does not give one.
pub const DEFAULT_TABLE_FRAME: &str = "xy_table";
/// The sensor of the reference camera (Sony XCD-U100).
pub const DEFAULT_IMAGE_SIZE: [u32; 2] = [1600, 1200];

fn default_table_frame() -> String {
    DEFAULT_TABLE_FRAME.to_string()
}

fn default_image_size() -> [u32; 2] {
    DEFAULT_IMAGE_SIZE
}

/// Deserializes a map whose keys must be unique: YAML parsers keep the last of two equal
/// keys, which would silently drop a calibration or a gripper frame.
pub(crate) fn unique_keys<'de, D, V>(deserializer: D) -> Result<BTreeMap<String, V>, D::Error>
where
    D: serde::Deserializer<'de>,
    V: Deserialize<'de>,
{
    struct UniqueKeys<V>(std::marker::PhantomData<V>);

    impl<'de, V: Deserialize<'de>> serde::de::Visitor<'de> for UniqueKeys<V> {
        type Value = BTreeMap<String, V>;

        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("a map with unique keys")
        }

        fn visit_map<A: serde::de::MapAccess<'de>>(
            self,
            mut map: A,
        ) -> Result<Self::Value, A::Error> {
            let mut out = BTreeMap::new();
            while let Some(key) = map.next_key::<String>()? {
                if out.contains_key(&key) {
                    return Err(serde::de::Error::custom(format!("duplicate entry `{key}`")));
                }
                let value = map.next_value()?;
                out.insert(key, value);
            }
            Ok(out)
        }
    }

    deserializer.deserialize_map(UniqueKeys(std::marker::PhantomData))
}

/// A matrix as `camera_info_manager` writes it in YAML: `rows`, `cols`, row-major `data`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MatrixData {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

/// The camera intrinsics in the YAML format of the ROS `camera_calibration` tool
/// (`camera_info_manager`), so its output can be pasted as it is.
///
/// Only `distortion_model: plumb_bob` with 5 coefficients and zero skew is accepted. The
/// rectification matrix, when given, must be the identity (a monocular camera); the projection
/// matrix is ignored because pixels are undistorted into the coordinates of `camera_matrix`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_width: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_height: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_name: Option<String>,
    pub camera_matrix: MatrixData,
    pub distortion_model: String,
    pub distortion_coefficients: MatrixData,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rectification_matrix: Option<MatrixData>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub projection_matrix: Option<MatrixData>,
}

impl CameraSpec {
    /// The lens model these intrinsics describe.
    pub fn lens(&self) -> Result<PlumbBob, CalibrationError> {
        let refuse = |reason: String| Err(CalibrationError::Distortion { reason });
        if self.distortion_model != "plumb_bob" {
            return refuse(format!(
                "distortion_model `{}` is not supported (only plumb_bob)",
                self.distortion_model
            ));
        }
        let k = &self.camera_matrix;
        if (k.rows, k.cols, k.data.len()) != (3, 3, 9) {
            return refuse(format!(
                "camera_matrix must be 3x3 with 9 values, got {}x{} with {}",
                k.rows,
                k.cols,
                k.data.len()
            ));
        }
        ensure_finite("camera_matrix", &k.data)?;
        let d = &self.distortion_coefficients;
        if d.data.len() != 5 || d.rows * d.cols != 5 {
            return refuse(format!(
                "plumb_bob needs 5 distortion coefficients (1x5), got {}x{} with {}",
                d.rows,
                d.cols,
                d.data.len()
            ));
        }
        let m = &k.data;
        if m[1] != 0.0 || m[3] != 0.0 || m[6] != 0.0 || m[7] != 0.0 || m[8] != 1.0 {
            return refuse(format!(
                "camera_matrix must be [fx, 0, cx, 0, fy, cy, 0, 0, 1] (no skew), got {m:?}"
            ));
        }
        if let Some(r) = &self.rectification_matrix {
            let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
            let is_identity = r.data.len() == 9
                && r.data
                    .iter()
                    .zip(identity)
                    .all(|(a, b)| (a - b).abs() <= 1e-9);
            if !is_identity {
                return refuse(
                    "rectification_matrix must be the identity (stereo rectification is not supported)"
                        .into(),
                );
            }
        }
        let mut coefficients = [0.0; 5];
        coefficients.copy_from_slice(&d.data);
        PlumbBob::new(m[0], m[4], m[2], m[5], coefficients)
    }

    /// Intrinsics for `lens` in this format (for tests and tools that build files).
    pub fn from_lens(lens: &PlumbBob, image_size: [u32; 2]) -> CameraSpec {
        CameraSpec {
            image_width: Some(image_size[0]),
            image_height: Some(image_size[1]),
            camera_name: None,
            camera_matrix: MatrixData {
                rows: 3,
                cols: 3,
                data: vec![lens.fx, 0.0, lens.cx, 0.0, lens.fy, lens.cy, 0.0, 0.0, 1.0],
            },
            distortion_model: "plumb_bob".into(),
            distortion_coefficients: MatrixData {
                rows: 1,
                cols: 5,
                data: lens.coefficients.to_vec(),
            },
            rectification_matrix: None,
            projection_matrix: None,
        }
    }
}

/// What a fit measured, kept in the file so a calibration stays explainable: the
/// correspondences it was fitted to and the residuals (recomputed and checked at load).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitRecord {
    /// `[px, py, tx, ty]`: pixel position (as measured, distorted) and table position (m) at
    /// the reference table position.
    pub points: Vec<[f64; 4]>,
    /// 0-based indices into `points` that a robust fit rejected.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outliers: Vec<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ransac_threshold_px: Option<f64>,
    /// Over the inliers: image-side residuals in pixels (see [`Residual`]).
    pub rms_px: f64,
    pub max_px: f64,
    /// Over the inliers: table-side residuals in micrometres.
    pub rms_um: f64,
    pub max_um: f64,
}

/// Everything about a calibration except the fitted map: the input a fit starts from.
#[derive(Clone, Debug, PartialEq)]
pub struct Setup {
    pub table_frame: String,
    pub table_height: f64,
    pub reference_table_position: [f64; 3],
    pub image_size: [u32; 2],
    pub camera: Option<CameraSpec>,
    pub frames: BTreeMap<String, FrameSpec>,
    pub description: Option<String>,
}

impl Default for Setup {
    fn default() -> Self {
        Setup {
            table_frame: default_table_frame(),
            table_height: 0.0,
            reference_table_position: [0.0; 3],
            image_size: DEFAULT_IMAGE_SIZE,
            camera: None,
            frames: BTreeMap::new(),
            description: None,
        }
    }
}

impl Setup {
    /// The lens model, when the setup has intrinsics.
    pub fn lens(&self) -> Result<Option<PlumbBob>, CalibrationError> {
        self.camera.as_ref().map(CameraSpec::lens).transpose()
    }

    /// A calibration spec with this setup and the given map.
    pub fn with_mapping(
        &self,
        model: Model,
        pixel_to_table: [[f64; 3]; 3],
        fit: Option<FitRecord>,
    ) -> CalibrationSpec {
        CalibrationSpec {
            description: self.description.clone(),
            table_frame: self.table_frame.clone(),
            table_height: self.table_height,
            reference_table_position: self.reference_table_position,
            image_size: self.image_size,
            camera: self.camera.clone(),
            model,
            pixel_to_table,
            frames: self.frames.clone(),
            fit,
        }
    }
}

/// One calibration as written in the file (see `launch-config/calibration.example.yaml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Default `xy_table`.
    #[serde(default = "default_table_frame")]
    pub table_frame: String,
    /// z of the table surface in the table frame, meters. Default 0.
    #[serde(default)]
    pub table_height: f64,
    /// The table controller's reading (x, y, z meters) while the points were measured.
    #[serde(default)]
    pub reference_table_position: [f64; 3],
    /// `[width, height]` of the images, pixels. Default `[1600, 1200]`.
    #[serde(default = "default_image_size")]
    pub image_size: [u32; 2],
    /// Lens intrinsics and distortion; none means pixels are used as they are.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraSpec>,
    pub model: Model,
    /// Row-major 3x3 matrix from undistorted pixel `(u, v, 1)` to table `(X, Y, W)` in meters
    /// (divided by `W`), at the reference table position.
    pub pixel_to_table: [[f64; 3]; 3],
    /// Gripper frames by name.
    #[serde(
        default,
        deserialize_with = "unique_keys",
        skip_serializing_if = "BTreeMap::is_empty"
    )]
    pub frames: BTreeMap<String, FrameSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<FitRecord>,
}

impl CalibrationSpec {
    /// The setup part of this spec (everything but the map and its fit).
    pub fn setup(&self) -> Setup {
        Setup {
            table_frame: self.table_frame.clone(),
            table_height: self.table_height,
            reference_table_position: self.reference_table_position,
            image_size: self.image_size,
            camera: self.camera.clone(),
            frames: self.frames.clone(),
            description: self.description.clone(),
        }
    }
}

/// How well one correspondence fits, measured both ways.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Residual {
    /// Image side: distance in pixels between the measured pixel and where the calibration
    /// draws the known table point (table → pixel, lens distortion included).
    pub image_px: f64,
    /// Table side: distance in meters between the known table point and where the calibration
    /// puts the measured pixel (pixel → table).
    pub table_m: f64,
}

/// A validated calibration, ready to map. Built only by [`validate`](fn@super::validate), so every
/// instance has passed every check.
#[derive(Clone, Debug)]
pub struct Calibration {
    pub(super) spec: CalibrationSpec,
    /// Scaled so the divisor `w` is positive over the whole image.
    pub(super) pixel_to_table: Matrix3<f64>,
    pub(super) table_to_pixel: Matrix3<f64>,
    pub(super) lens: Option<PlumbBob>,
    pub(super) frames: Vec<GripperFrame>,
}

impl Calibration {
    /// The spec this calibration was validated from.
    pub fn spec(&self) -> &CalibrationSpec {
        &self.spec
    }

    /// The table frame's name (e.g. `xy_table`).
    pub fn table_frame(&self) -> &str {
        &self.spec.table_frame
    }

    /// Every frame `pixel_to_frame` accepts: the table frame first, then the grippers by name.
    pub fn frames(&self) -> Vec<String> {
        std::iter::once(self.spec.table_frame.clone())
            .chain(self.frames.iter().map(|f| f.name.clone()))
            .collect()
    }

    pub fn model(&self) -> Model {
        self.spec.model
    }

    /// The gripper frames (validated).
    pub fn gripper_frames(&self) -> &[GripperFrame] {
        &self.frames
    }

    pub fn lens(&self) -> Option<&PlumbBob> {
        self.lens.as_ref()
    }

    /// The undistorted pixel → station (X, Y) matrix, scaled so `w > 0` over the image.
    pub fn pixel_to_table_matrix(&self) -> &Matrix3<f64> {
        &self.pixel_to_table
    }

    /// The ideal pixel position of a measured one (identity without a lens model).
    pub fn undistort(&self, px: [f64; 2]) -> Result<[f64; 2], CalibrationError> {
        match &self.lens {
            Some(lens) => lens.undistort(px),
            None => Ok(px),
        }
    }

    /// Where the lens shows an ideal pixel position (identity without a lens model).
    pub fn distort(&self, px: [f64; 2]) -> [f64; 2] {
        match &self.lens {
            Some(lens) => lens.distort(px),
            None => px,
        }
    }

    /// Station-frame (X, Y) of the table surface point a measured pixel shows.
    pub(crate) fn pixel_to_station_xy(&self, px: [f64; 2]) -> Result<[f64; 2], CalibrationError> {
        ensure_finite("pixel", &px)?;
        let ideal = self.undistort(px)?;
        if plane::divisor(&self.pixel_to_table, ideal) <= 0.0 {
            return Err(CalibrationError::PointAtInfinity);
        }
        plane::apply(&self.pixel_to_table, ideal).ok_or(CalibrationError::PointAtInfinity)
    }

    /// The measured pixel at which the station-frame (X, Y) appears.
    pub(crate) fn station_xy_to_pixel(&self, xy: [f64; 2]) -> Result<[f64; 2], CalibrationError> {
        let ideal =
            plane::apply(&self.table_to_pixel, xy).ok_or(CalibrationError::PointAtInfinity)?;
        if plane::divisor(&self.pixel_to_table, ideal) <= 0.0 {
            return Err(CalibrationError::PointAtInfinity);
        }
        let seen = self.distort(ideal);
        ensure_finite("pixel", &seen)?;
        Ok(seen)
    }

    /// `current − reference`, the table's displacement since calibration.
    fn displacement(
        &self,
        table_position: Option<[f64; 3]>,
    ) -> Result<Vector3<f64>, CalibrationError> {
        match table_position {
            None => Ok(Vector3::zeros()),
            Some(current) => {
                ensure_finite("table position", &current)?;
                Ok(Vector3::from(current) - Vector3::from(self.spec.reference_table_position))
            }
        }
    }

    fn gripper(&self, frame: &str) -> Result<Option<&GripperFrame>, CalibrationError> {
        if frame == self.spec.table_frame {
            return Ok(None);
        }
        match self.frames.iter().find(|f| f.name == frame) {
            Some(f) => Ok(Some(f)),
            None => Err(CalibrationError::UnknownFrame {
                frame: frame.to_string(),
                known: self.frames(),
            }),
        }
    }

    /// The point a measured pixel shows, in `frame` (the table frame or a gripper frame), with
    /// the table at `table_position` (`None`: at the reference position). See the module docs
    /// for the exact convention.
    ///
    /// ```
    /// use fiber_ends::calibration::CalibrationSet;
    /// // 5 µm per pixel, image y down while table y is up, image centre at the table origin.
    /// let set = CalibrationSet::from_yaml_str(r#"
    /// active: zoom_1x
    /// calibrations:
    ///   zoom_1x:
    ///     model: similarity
    ///     pixel_to_table: [[5.0e-6, 0, -0.004], [0, -5.0e-6, 0.003], [0, 0, 1]]
    ///     frames:
    ///       gripper_1: { translation: [0.01, 0, 0] }
    /// "#).unwrap();
    /// let cal = set.get(None).unwrap();
    /// let p = cal.pixel_to_frame([1000.0, 600.0], "xy_table", None).unwrap();
    /// assert!((p[0] - 0.001).abs() < 1e-12 && p[1].abs() < 1e-12 && p[2] == 0.0);
    /// // The table moved 2 mm in +x since calibration: the sample point is 2 mm further back.
    /// let moved = cal.pixel_to_frame([1000.0, 600.0], "xy_table", Some([0.002, 0.0, 0.0])).unwrap();
    /// assert!((moved[0] - (-0.001)).abs() < 1e-12);
    /// let g = cal.pixel_to_frame([1000.0, 600.0], "gripper_1", None).unwrap();
    /// assert!((g[0] - (-0.009)).abs() < 1e-12);
    /// assert!(cal.pixel_to_frame([0.0, 0.0], "gripper_9", None).is_err());
    /// ```
    pub fn pixel_to_frame(
        &self,
        px: [f64; 2],
        frame: &str,
        table_position: Option<[f64; 3]>,
    ) -> Result<[f64; 3], CalibrationError> {
        let gripper = self.gripper(frame)?;
        let d = self.displacement(table_position)?;
        let [x, y] = self.pixel_to_station_xy(px)?;
        let station = Point3::new(x, y, self.spec.table_height + d.z);
        // Written out rather than `station - d` so the surface height stays exact.
        let table = Point3::new(x - d.x, y - d.y, self.spec.table_height);
        let out = match gripper {
            None => table,
            Some(g) => {
                let parent = match g.mounted_on {
                    Mount::Station => station,
                    Mount::Table => table,
                };
                g.pose.inverse_transform_point(&parent)
            }
        };
        Ok([out.x, out.y, out.z])
    }

    /// The measured pixel at which a point given in `frame` appears, with the table at
    /// `table_position` (`None`: at the reference position): the inverse of
    /// [`pixel_to_frame`](Self::pixel_to_frame). The point is projected vertically onto the
    /// table surface, so its height does not move the pixel. Lens distortion is re-applied.
    pub fn frame_to_pixel(
        &self,
        point: [f64; 3],
        frame: &str,
        table_position: Option<[f64; 3]>,
    ) -> Result<[f64; 2], CalibrationError> {
        let gripper = self.gripper(frame)?;
        ensure_finite("point", &point)?;
        let d = self.displacement(table_position)?;
        let p = Point3::from(point);
        let station = match gripper {
            None => p + d,
            Some(g) => match g.mounted_on {
                Mount::Station => g.pose * p,
                Mount::Table => g.pose * p + d,
            },
        };
        self.station_xy_to_pixel([station.x, station.y])
    }

    /// Table-frame point at the reference table position (the fit's own coordinates).
    pub fn pixel_to_table(&self, px: [f64; 2]) -> Result<[f64; 2], CalibrationError> {
        self.pixel_to_station_xy(px)
    }

    /// Both residuals of one correspondence (table point at the reference table position).
    pub fn residual(&self, px: [f64; 2], table: [f64; 2]) -> Result<Residual, CalibrationError> {
        let mapped = self.pixel_to_station_xy(px)?;
        let drawn = self.station_xy_to_pixel(table)?;
        Ok(Residual {
            image_px: (drawn[0] - px[0]).hypot(drawn[1] - px[1]),
            table_m: (mapped[0] - table[0]).hypot(mapped[1] - table[1]),
        })
    }

    /// Local scale in m/px at a measured pixel: the singular values of the pixel → table
    /// Jacobian (lens included), largest first.
    pub fn meters_per_pixel_at(&self, px: [f64; 2]) -> Result<[f64; 2], CalibrationError> {
        // Central differences over ±0.5 px: exact for the plane map to ~1e-9 relative and
        // smooth enough for any accepted lens.
        let h = 0.5;
        let mut j = nalgebra::Matrix2::zeros();
        for axis in 0..2 {
            let mut plus = px;
            let mut minus = px;
            plus[axis] += h;
            minus[axis] -= h;
            let a = self.pixel_to_station_xy(plus)?;
            let b = self.pixel_to_station_xy(minus)?;
            j[(0, axis)] = (a[0] - b[0]) / (2.0 * h);
            j[(1, axis)] = (a[1] - b[1]) / (2.0 * h);
        }
        let s = j.singular_values();
        Ok([s[0].max(s[1]), s[0].min(s[1])])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::frames::RotationSpec;
    use crate::calibration::synthetic::{example_lens, example_pixel_to_table};
    use crate::calibration::{validate, ValidationLimits};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    const REFERENCE: [f64; 3] = [0.012, -0.004, 0.0015];

    fn calibration(with_lens: bool) -> Calibration {
        let m = example_pixel_to_table();
        let mut setup = Setup {
            table_height: 0.0007,
            reference_table_position: REFERENCE,
            ..Setup::default()
        };
        if with_lens {
            setup.camera = Some(CameraSpec::from_lens(&example_lens(), [1600, 1200]));
        }
        setup.frames.insert(
            "gripper_1".into(),
            FrameSpec {
                mounted_on: Mount::Station,
                translation: [0.02, -0.01, 0.005],
                rotation: RotationSpec {
                    quaternion: None,
                    rpy: Some([0.05, -0.1, 2.5]),
                },
            },
        );
        setup.frames.insert(
            "gripper_2".into(),
            FrameSpec {
                mounted_on: Mount::Table,
                translation: [-0.015, 0.003, 0.001],
                rotation: RotationSpec {
                    quaternion: Some([0.0, 0.0, 0.6, 0.8]),
                    rpy: None,
                },
            },
        );
        let spec = setup.with_mapping(Model::Homography, plane::to_rows(&m), None);
        validate(&spec, &ValidationLimits::default()).unwrap()
    }

    fn pixels() -> Vec<[f64; 2]> {
        vec![
            [0.0, 0.0],
            [1599.0, 0.0],
            [800.0, 600.0],
            [1234.5, 987.25],
            [3.0, 1199.0],
        ]
    }

    #[test]
    fn table_position_shifts_table_coordinates_by_exactly_the_displacement() {
        let cal = calibration(true);
        for displacement in [
            [0.0, 0.0, 0.0],
            [0.001, 0.0, 0.0],
            [-0.0125, 0.0375, 0.0],
            [0.003, -0.002, 0.0005],
        ] {
            let current = [
                REFERENCE[0] + displacement[0],
                REFERENCE[1] + displacement[1],
                REFERENCE[2] + displacement[2],
            ];
            for px in pixels() {
                let at_reference = cal.pixel_to_frame(px, "xy_table", None).unwrap();
                let moved = cal.pixel_to_frame(px, "xy_table", Some(current)).unwrap();
                // The same pixel now shows a point that lies `displacement` further back on the table.
                let expected_dx = REFERENCE[0] - current[0];
                let expected_dy = REFERENCE[1] - current[1];
                assert!((moved[0] - at_reference[0] - expected_dx).abs() < 1e-15);
                assert!((moved[1] - at_reference[1] - expected_dy).abs() < 1e-15);
                // The pixel always shows the table surface.
                assert_eq!(moved[2], 0.0007);
                assert_eq!(at_reference[2], 0.0007);
            }
        }
    }

    #[test]
    fn a_point_on_the_table_keeps_its_table_coordinates_when_the_table_moves() {
        let cal = calibration(true);
        let fiber_end = cal
            .pixel_to_frame([700.0, 500.0], "xy_table", None)
            .unwrap();
        let current = [REFERENCE[0] + 0.0008, REFERENCE[1] - 0.0005, REFERENCE[2]];
        // Where the camera now sees it, and what that pixel maps to with the new position.
        let seen = cal
            .frame_to_pixel(fiber_end, "xy_table", Some(current))
            .unwrap();
        let again = cal.pixel_to_frame(seen, "xy_table", Some(current)).unwrap();
        for axis in 0..3 {
            assert!(
                (again[axis] - fiber_end[axis]).abs() < 1e-12,
                "{again:?} vs {fiber_end:?}"
            );
        }
        // It moved by the displacement in the station (camera) view.
        let station_before = cal.pixel_to_table([700.0, 500.0]).unwrap();
        let station_after = cal.pixel_to_table(seen).unwrap();
        assert!((station_after[0] - station_before[0] - 0.0008).abs() < 1e-12);
        assert!((station_after[1] - station_before[1] + 0.0005).abs() < 1e-12);
        // A moving table far from the image still maps, but a NaN position does not.
        assert!(cal
            .pixel_to_frame([1.0, 1.0], "xy_table", Some([f64::NAN, 0.0, 0.0]))
            .is_err());
    }

    #[test]
    fn gripper_coordinates_match_nalgebra_isometries() {
        let cal = calibration(false);
        let station_pose = Isometry3::from_parts(
            Translation3::new(0.02, -0.01, 0.005),
            UnitQuaternion::from_euler_angles(0.05, -0.1, 2.5),
        );
        let table_pose = Isometry3::from_parts(
            Translation3::new(-0.015, 0.003, 0.001),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.8, 0.0, 0.0, 0.6)),
        );
        let current = [
            REFERENCE[0] + 0.004,
            REFERENCE[1] + 0.001,
            REFERENCE[2] - 0.0002,
        ];
        let d = Vector3::new(0.004, 0.001, -0.0002);
        for px in pixels() {
            let xy = plane::apply(&example_pixel_to_table(), px).unwrap();
            let station = Point3::new(xy[0], xy[1], 0.0007 + d.z);
            let table = station - d;
            let g1 = cal.pixel_to_frame(px, "gripper_1", Some(current)).unwrap();
            let g2 = cal.pixel_to_frame(px, "gripper_2", Some(current)).unwrap();
            let e1 = station_pose.inverse() * station;
            let e2 = table_pose.inverse() * table;
            for axis in 0..3 {
                assert!(
                    (g1[axis] - e1[axis]).abs() < 1e-14,
                    "gripper_1 {g1:?} {e1:?}"
                );
                assert!(
                    (g2[axis] - e2[axis]).abs() < 1e-14,
                    "gripper_2 {g2:?} {e2:?}"
                );
            }
            // Back from each gripper frame to the same pixel.
            for (frame, p) in [("gripper_1", g1), ("gripper_2", g2)] {
                let back = cal.frame_to_pixel(p, frame, Some(current)).unwrap();
                assert!(
                    (back[0] - px[0]).abs() < 1e-6 && (back[1] - px[1]).abs() < 1e-6,
                    "{frame}"
                );
            }
        }
    }

    #[test]
    fn pixel_to_frame_to_pixel_round_trips_with_and_without_lens() {
        for with_lens in [false, true] {
            let cal = calibration(with_lens);
            for frame in cal.frames() {
                for position in [None, Some([0.03, 0.01, 0.002])] {
                    for px in pixels() {
                        let p = cal.pixel_to_frame(px, &frame, position).unwrap();
                        let back = cal.frame_to_pixel(p, &frame, position).unwrap();
                        let error = (back[0] - px[0]).hypot(back[1] - px[1]);
                        assert!(error < 1e-6, "{frame} lens={with_lens} {px:?}: {error}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_lens_is_applied_before_the_plane_map() {
        let cal = calibration(true);
        let lens = example_lens();
        let px = [100.0, 1100.0];
        let ideal = lens.undistort(px).unwrap();
        let expected = plane::apply(&example_pixel_to_table(), ideal).unwrap();
        let got = cal.pixel_to_table(px).unwrap();
        assert!((got[0] - expected[0]).abs() < 1e-15 && (got[1] - expected[1]).abs() < 1e-15);
        let naive = plane::apply(&example_pixel_to_table(), px).unwrap();
        assert!(
            (naive[0] - got[0]).hypot(naive[1] - got[1]) > 1e-6,
            "the lens matters here"
        );
    }

    #[test]
    fn unknown_frames_and_bad_points_are_refused() {
        let cal = calibration(false);
        assert_eq!(cal.frames(), vec!["xy_table", "gripper_1", "gripper_2"]);
        assert_eq!(cal.table_frame(), "xy_table");
        let err = cal
            .pixel_to_frame([1.0, 2.0], "gripper_3", None)
            .unwrap_err();
        assert_eq!(
            err.to_string(),
            "unknown frame `gripper_3`; known frames: xy_table, gripper_1, gripper_2"
        );
        assert!(cal.frame_to_pixel([0.0; 3], "camera", None).is_err());
        assert!(cal
            .pixel_to_frame([f64::NAN, 2.0], "xy_table", None)
            .is_err());
        assert!(cal
            .pixel_to_frame([f64::INFINITY, 2.0], "xy_table", None)
            .is_err());
        assert!(cal
            .frame_to_pixel([0.0, f64::NAN, 0.0], "xy_table", None)
            .is_err());
    }
}
