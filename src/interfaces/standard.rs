//! Mirrors of the standard ROS 2 messages we use: `builtin_interfaces`,
//! `std_msgs/Header`, `geometry_msgs/Point` and `Vector3`, `sensor_msgs/Image` and `CompressedImage`.

use serde::{Deserialize, Serialize};

use super::ros_type;

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch (or of ROS time).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}
ros_type!(Time, "builtin_interfaces", "msg", "Time");

impl Time {
    /// The wall clock now.
    pub fn now() -> Time {
        let since_epoch = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Time {
            sec: i32::try_from(since_epoch.as_secs()).unwrap_or(i32::MAX),
            nanosec: since_epoch.subsec_nanos(),
        }
    }

    /// Nanoseconds since the epoch.
    pub fn as_nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }
}

/// `builtin_interfaces/msg/Duration`.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}
ros_type!(Duration, "builtin_interfaces", "msg", "Duration");

impl From<std::time::Duration> for Duration {
    fn from(d: std::time::Duration) -> Self {
        Duration {
            sec: i32::try_from(d.as_secs()).unwrap_or(i32::MAX),
            nanosec: d.subsec_nanos(),
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}
ros_type!(Header, "std_msgs", "msg", "Header");

/// `geometry_msgs/msg/Point`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}
ros_type!(Point, "geometry_msgs", "msg", "Point");

impl Point {
    pub const NAN: Point = Point {
        x: f64::NAN,
        y: f64::NAN,
        z: f64::NAN,
    };

    pub fn new(x: f64, y: f64, z: f64) -> Point {
        Point { x, y, z }
    }
}

/// `geometry_msgs/msg/Vector3`: a direction or displacement.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}
ros_type!(Vector3, "geometry_msgs", "msg", "Vector3");

impl Vector3 {
    pub const NAN: Vector3 = Vector3 {
        x: f64::NAN,
        y: f64::NAN,
        z: f64::NAN,
    };

    pub fn new(x: f64, y: f64, z: f64) -> Vector3 {
        Vector3 { x, y, z }
    }
}

/// `sensor_msgs/msg/Image`: an uncompressed image, rows of `step` bytes.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Image {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    /// Pixel encoding, e.g. `mono8`, `rgb8` (see `image_convert`).
    pub encoding: String,
    /// Non-zero when multi-byte samples are big-endian.
    pub is_bigendian: u8,
    /// Row length in bytes (may include padding).
    pub step: u32,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}
ros_type!(Image, "sensor_msgs", "msg", "Image");

/// `sensor_msgs/msg/CompressedImage`: an encoded image (png or jpeg).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    /// e.g. `png`, `jpeg`, or image_transport's `mono8; jpeg compressed mono8`.
    pub format: String,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}
ros_type!(CompressedImage, "sensor_msgs", "msg", "CompressedImage");

/// `geometry_msgs/msg/PointStamped`: e.g. the XY table's position with the time it was read.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PointStamped {
    pub header: Header,
    pub point: Point,
}
ros_type!(PointStamped, "geometry_msgs", "msg", "PointStamped");
