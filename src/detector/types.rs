//! What the detector reports: fibers with their ends, sizes and flags.

use serde::{Deserialize, Serialize};

/// Axis-aligned box in pixels: `x`, `y` of the top-left pixel, inclusive size.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BoundingBox {
    pub x: usize,
    pub y: usize,
    pub width: usize,
    pub height: usize,
}

/// Conditions a gripper planner must know about before trusting a fiber's ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FiberFlag {
    /// The component touches the image border: an end may be cut off.
    TouchesBorder,
    /// The skeleton has fewer than two endpoints (a loop, or a single pixel);
    /// `endpoints_px` holds what there is.
    SingleEndpoint,
}

/// One detected fiber (one kept connected component).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fiber {
    /// Index in the output, 0-based, in order of the component's first pixel (raster order).
    pub id: u32,
    /// The two chosen ends, `[x, y]` in pixels. Fewer than two when flagged `single_endpoint`.
    pub endpoints_px: Vec<[f64; 2]>,
    /// Every skeleton endpoint of the component (the candidates), `[x, y]`.
    pub candidates_px: Vec<[usize; 2]>,
    /// Foreground pixels in the hole-filled component.
    pub pixel_count: usize,
    /// Ellipse major axis as MATLAB `regionprops` computes it, pixels.
    pub major_axis_length: f64,
    /// Number of skeleton pixels.
    pub skeleton_length: usize,
    pub bbox: BoundingBox,
    pub flags: Vec<FiberFlag>,
    /// Skeleton pixels `[x, y]`, for overlays; not part of the JSON output.
    #[serde(skip)]
    pub skeleton_px: Vec<[usize; 2]>,
}

/// The result of one detection.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    pub width: usize,
    pub height: usize,
    /// Otsu level in [0, 1] as MATLAB `graythresh` returns it.
    pub threshold: f64,
    /// Whether fibers were taken as dark (`true`) or light.
    pub fibers_dark: bool,
    pub fibers: Vec<Fiber>,
}
