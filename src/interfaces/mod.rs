//! Rust mirrors of the ROS 2 messages the node and the bag tools exchange, and
//! the conversion of image messages to the detector's [`GrayImage`](crate::detector::GrayImage).
//!
//! Every struct lists its fields in the order of the `.msg` definition, which
//! is the order of the CDR encoding, so serde with `cdr-encoding` produces the
//! bytes rclpy does (checked by `tests/ros_serialization.rs`).

pub mod cdr;
pub mod endpoints;
pub mod fiber_ends_msgs;
pub mod image_convert;
pub mod standard;

pub use fiber_ends_msgs::{
    Fiber, FiberEndpoints, GetCalibrationRequest, GetCalibrationResponse, GraspPoint,
    PixelToStageRequest, PixelToStageResponse, SetCalibrationRequest, SetCalibrationResponse,
};
pub use standard::{CompressedImage, Duration, Header, Image, Point, PointStamped, Time, Vector3};

/// A ROS 2 interface type name, as `package/kind/Name` (what `ros2 interface show` takes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RosTypeName {
    pub package: &'static str,
    /// `msg` or `srv`.
    pub kind: &'static str,
    pub name: &'static str,
}

impl RosTypeName {
    /// `package/kind/Name`, e.g. `sensor_msgs/msg/Image`.
    pub fn full(&self) -> String {
        format!("{}/{}/{}", self.package, self.kind, self.name)
    }
}

/// Implemented by every mirrored message: its ROS type name.
pub trait RosMessage {
    const TYPE_NAME: RosTypeName;
}

macro_rules! ros_type {
    ($t:ty, $package:literal, $kind:literal, $name:literal) => {
        impl $crate::interfaces::RosMessage for $t {
            const TYPE_NAME: $crate::interfaces::RosTypeName = $crate::interfaces::RosTypeName {
                package: $package,
                kind: $kind,
                name: $name,
            };
        }
        impl ros2_client::Message for $t {}
    };
}
pub(crate) use ros_type;
