//! Gripper frames: named rigid 3D transforms relative to the table frame.
//!
//! A frame is given the way ROS tf gives a transform from a parent (the table frame) to a child
//! (the gripper): `translation` is the gripper origin in table coordinates and `rotation` turns
//! table axes into gripper axes. A point with table coordinates `p` therefore has gripper
//! coordinates `pose⁻¹ · p`; this is what `ros2 run tf2_ros static_transform_publisher
//! --frame-id xy_table --child-frame-id gripper_1 ...` would publish.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use super::error::{ensure_finite, CalibrationError};

/// What a gripper frame is attached to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mount {
    /// Fixed to the station, like the camera (microgrippers on their own positioners): the pose
    /// is relative to the table frame *at the reference table position*, and the gripper
    /// coordinates of what a pixel shows do not depend on where the table is.
    #[default]
    Station,
    /// Carried by the table: the pose is relative to the moving table frame.
    Table,
}

/// A rotation, as exactly one of a quaternion or roll-pitch-yaw angles.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotationSpec {
    /// `[x, y, z, w]`, the field order of `geometry_msgs/Quaternion`. Must have unit norm
    /// (within 1e-6; it is then renormalised).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion: Option<[f64; 4]>,
    /// `[roll, pitch, yaw]` in radians about the fixed x, y, z axes, applied in that order
    /// (the ROS / `tf2::Quaternion::setRPY` convention).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy: Option<[f64; 3]>,
}

/// One gripper frame as written in the calibration file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameSpec {
    /// Default `station`.
    #[serde(default)]
    pub mounted_on: Mount,
    /// The gripper origin in table coordinates, meters.
    pub translation: [f64; 3],
    /// Default: no rotation.
    #[serde(default)]
    pub rotation: RotationSpec,
}

/// A validated gripper frame.
#[derive(Clone, Debug, PartialEq)]
pub struct GripperFrame {
    pub name: String,
    pub mounted_on: Mount,
    /// The gripper's pose in the table frame (table from gripper).
    pub pose: Isometry3<f64>,
}

/// Frame names as tf accepts them: non-empty, no whitespace, no leading slash.
pub(crate) fn check_frame_name(name: &str) -> Result<(), CalibrationError> {
    let reason = if name.is_empty() {
        Some("the name is empty")
    } else if name.chars().any(char::is_whitespace) {
        Some("the name contains whitespace")
    } else if name.starts_with('/') {
        Some("the name starts with '/' (tf2 frame ids do not)")
    } else {
        None
    };
    match reason {
        Some(reason) => Err(CalibrationError::InvalidFrame {
            frame: name.to_string(),
            reason: reason.to_string(),
        }),
        None => Ok(()),
    }
}

impl FrameSpec {
    /// The frame with the given name, or why it is refused.
    pub fn build(&self, name: &str) -> Result<GripperFrame, CalibrationError> {
        let refuse = |reason: String| CalibrationError::InvalidFrame {
            frame: name.to_string(),
            reason,
        };
        check_frame_name(name)?;
        ensure_finite("translation", &self.translation).map_err(|e| refuse(e.to_string()))?;
        let rotation = match (&self.rotation.quaternion, &self.rotation.rpy) {
            (Some(_), Some(_)) => {
                return Err(refuse("give either `quaternion` or `rpy`, not both".into()))
            }
            (None, None) => UnitQuaternion::identity(),
            (Some(q), None) => {
                ensure_finite("quaternion", q).map_err(|e| refuse(e.to_string()))?;
                let quaternion = Quaternion::new(q[3], q[0], q[1], q[2]);
                let norm = quaternion.norm();
                if (norm - 1.0).abs() > 1e-6 {
                    return Err(refuse(format!("quaternion norm is {norm}, not 1")));
                }
                UnitQuaternion::from_quaternion(quaternion)
            }
            (None, Some(rpy)) => {
                ensure_finite("rpy", rpy).map_err(|e| refuse(e.to_string()))?;
                UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2])
            }
        };
        let [x, y, z] = self.translation;
        Ok(GripperFrame {
            name: name.to_string(),
            mounted_on: self.mounted_on,
            pose: Isometry3::from_parts(Translation3::new(x, y, z), rotation),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Rotation3, Vector3};

    #[test]
    fn rpy_follows_the_ros_fixed_axis_convention() {
        // ROS setRPY(r, p, y) = Rz(y) * Ry(p) * Rx(r).
        let (r, p, y) = (0.1, -0.2, 0.3);
        let spec = FrameSpec {
            mounted_on: Mount::Station,
            translation: [0.0; 3],
            rotation: RotationSpec {
                quaternion: None,
                rpy: Some([r, p, y]),
            },
        };
        let frame = spec.build("gripper_1").unwrap();
        let expected = Rotation3::from_axis_angle(&Vector3::z_axis(), y)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), p)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), r);
        let v = Point3::new(0.3, -1.0, 2.0);
        assert!((frame.pose * v - expected * v).norm() < 1e-12);
    }

    #[test]
    fn quaternion_is_x_y_z_w() {
        // 90 degrees about z: x axis -> y axis.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let spec = FrameSpec {
            mounted_on: Mount::Table,
            translation: [1.0, 2.0, 3.0],
            rotation: RotationSpec {
                quaternion: Some([0.0, 0.0, h, h]),
                rpy: None,
            },
        };
        let frame = spec.build("g").unwrap();
        let mapped = frame.pose * Point3::new(1.0, 0.0, 0.0);
        assert!((mapped - Point3::new(1.0, 3.0, 3.0)).norm() < 1e-12);
    }

    #[test]
    fn bad_frames_are_refused() {
        let good = FrameSpec {
            mounted_on: Mount::Station,
            translation: [0.0; 3],
            rotation: RotationSpec::default(),
        };
        assert!(good.build("gripper_1").is_ok());
        for name in ["", "grip per", "/gripper"] {
            assert!(good.build(name).is_err(), "{name:?}");
        }
        let mut nan = good.clone();
        nan.translation[1] = f64::NAN;
        assert!(nan.build("g").is_err());
        let mut unnormalised = good.clone();
        unnormalised.rotation.quaternion = Some([0.0, 0.0, 0.0, 2.0]);
        assert!(unnormalised.build("g").is_err());
        let mut both = good.clone();
        both.rotation.quaternion = Some([0.0, 0.0, 0.0, 1.0]);
        both.rotation.rpy = Some([0.0; 3]);
        assert!(both.build("g").is_err());
    }
}
