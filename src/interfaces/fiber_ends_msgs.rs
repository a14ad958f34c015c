//! Mirrors of the `fiber_ends_msgs` interface package (`msg/` at the crate root).

use serde::{Deserialize, Serialize};

use super::ros_type;
use super::standard::{Duration, Header, Point, Vector3};

/// `fiber_ends_msgs/msg/GraspPoint`: where to grip a fiber near one of its ends.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GraspPoint {
    /// Meters, in the frame of the enclosing message's header.
    pub position: Point,
    /// Pixels (x right, y down, z = 0).
    pub position_px: Point,
    /// Unit vector towards the end, in the frame of `position`.
    pub direction: Vector3,
    /// Unit vector towards the end in the image.
    pub direction_px: Vector3,
    pub graspable: bool,
}
ros_type!(GraspPoint, "fiber_ends_msgs", "msg", "GraspPoint");

/// `fiber_ends_msgs/msg/Fiber`: one fiber's two ends in the output frame and in pixels, and
/// (graph method) border ends, grasp points and measurements; NaN, empty, false or -1 where
/// the method does not provide them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Fiber {
    pub id: u32,
    /// Meters, in the frame of the enclosing message's header.
    pub ends: [Point; 2],
    /// Pixels (x right, y down, z = 0).
    pub ends_px: [Point; 2],
    /// Valid entries of `ends` / `ends_px` (unused ones are NaN).
    pub end_count: u8,
    /// Bitwise OR of the `Fiber::*` flag constants.
    pub flags: u32,
    pub length_px: f64,
    pub length: f64,
    pub width_px: f64,
    pub width: f64,
    pub pixel_count: u32,
    /// Per end: on the image border (where the fiber is cut).
    pub border_ends: [bool; 2],
    /// Two entries (same order as `ends`) or none.
    pub grasp_points: Vec<GraspPoint>,
    pub contour_length_px: f64,
    pub contour_length: f64,
    pub end_to_end_px: f64,
    pub end_to_end: f64,
    pub mean_width_px: f64,
    pub mean_width: f64,
    pub width_profile_px: Vec<f64>,
    pub width_profile: Vec<f64>,
    pub curl_index: f64,
    /// -1 when unknown.
    pub kink_count: i32,
}
ros_type!(Fiber, "fiber_ends_msgs", "msg", "Fiber");

impl Fiber {
    pub const TOUCHES_BORDER: u32 = 1;
    pub const SINGLE_ENDPOINT: u32 = 2;
    pub const ENTANGLED: u32 = 4;
    pub const CROSSING: u32 = 8;
    pub const BORDER_END: u32 = 16;
}

/// `fiber_ends_msgs/msg/FiberEndpoints`: every fiber found in one image.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FiberEndpoints {
    /// Stamp of the source image; frame_id of `ends`.
    pub header: Header,
    pub image_frame_id: String,
    pub image_width: u32,
    pub image_height: u32,
    pub table_position: Point,
    pub calibration_name: String,
    pub threshold: f64,
    pub fibers: Vec<Fiber>,
    pub processing_time: Duration,
    pub frames_received: u64,
    pub frames_dropped: u64,
}
ros_type!(FiberEndpoints, "fiber_ends_msgs", "msg", "FiberEndpoints");

/// Request of `fiber_ends_msgs/srv/PixelToStage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PixelToStageRequest {
    pub pixels: Vec<Point>,
    /// Empty = the node's output frame.
    pub target_frame: String,
}
ros_type!(
    PixelToStageRequest,
    "fiber_ends_msgs",
    "srv",
    "PixelToStage_Request"
);

/// Response of `fiber_ends_msgs/srv/PixelToStage`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PixelToStageResponse {
    pub success: bool,
    pub message: String,
    pub points: Vec<Point>,
    pub frame_id: String,
}
ros_type!(
    PixelToStageResponse,
    "fiber_ends_msgs",
    "srv",
    "PixelToStage_Response"
);

/// Request of `fiber_ends_msgs/srv/SetCalibration`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SetCalibrationRequest {
    pub pixels: Vec<Point>,
    pub table_points: Vec<Point>,
    /// `homography`, `affine` or `similarity`.
    pub model: String,
    pub name: String,
    pub persist: bool,
}
ros_type!(
    SetCalibrationRequest,
    "fiber_ends_msgs",
    "srv",
    "SetCalibration_Request"
);

/// Response of `fiber_ends_msgs/srv/SetCalibration`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SetCalibrationResponse {
    pub success: bool,
    pub message: String,
    pub rms_residual_px: f64,
    pub max_residual_px: f64,
    pub rms_residual_um: f64,
    pub max_residual_um: f64,
    pub outliers: Vec<u32>,
}
ros_type!(
    SetCalibrationResponse,
    "fiber_ends_msgs",
    "srv",
    "SetCalibration_Response"
);

/// Request of `fiber_ends_msgs/srv/GetCalibration`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GetCalibrationRequest {
    /// Empty = the active calibration.
    pub name: String,
}
ros_type!(
    GetCalibrationRequest,
    "fiber_ends_msgs",
    "srv",
    "GetCalibration_Request"
);

/// Response of `fiber_ends_msgs/srv/GetCalibration`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GetCalibrationResponse {
    pub success: bool,
    pub message: String,
    pub name: String,
    pub model: String,
    /// Pixel -> table homography, row-major.
    pub pixel_to_table: [f64; 9],
    pub table_z: f64,
    pub gripper_frames: Vec<String>,
    pub available: Vec<String>,
    pub rms_residual_px: f64,
    pub rms_residual_um: f64,
}
ros_type!(
    GetCalibrationResponse,
    "fiber_ends_msgs",
    "srv",
    "GetCalibration_Response"
);

/// Service type names (`package/srv/Name`), for servers and clients.
pub mod services {
    use crate::interfaces::RosTypeName;

    pub const PIXEL_TO_STAGE: RosTypeName = RosTypeName {
        package: "fiber_ends_msgs",
        kind: "srv",
        name: "PixelToStage",
    };
    pub const SET_CALIBRATION: RosTypeName = RosTypeName {
        package: "fiber_ends_msgs",
        kind: "srv",
        name: "SetCalibration",
    };
    pub const GET_CALIBRATION: RosTypeName = RosTypeName {
        package: "fiber_ends_msgs",
        kind: "srv",
        name: "GetCalibration",
    };
}
