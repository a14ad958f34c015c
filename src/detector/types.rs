//! What the detector reports: fibers with their ends, sizes and flags.

use serde::{Deserialize, Serialize};

/// Axis-aligned box in pixels: `x`, `y` of the top-left pixel, inclusive size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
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
    /// `endpoints_px` holds what there is. The graph method reports no ring without any end
    /// (a droplet's rim), only loops with a tail.
    SingleEndpoint,
    /// The component holds several fibers (crossing, touching or entangled): its ends must not
    /// be grasped blindly. Graph method only.
    Entangled,
    /// This fiber was separated from a crossing by continuity of direction and width; its ends
    /// are its own, but it lies across another fiber. Graph method only.
    Crossing,
    /// At least one of the two ends lies on the image border, so it is where the fiber is cut,
    /// not a fiber end; `border_ends` says which. Graph method only.
    BorderEnd,
}

/// A place to grip a fiber near one of its ends.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GraspPoint {
    /// On the centreline, a configured distance inward from the end, `[x, y]` pixels.
    pub position_px: [f64; 2],
    /// Unit direction of the fiber there, pointing towards the end.
    pub direction: [f64; 2],
    /// Clearance circle free of other objects and inside the image, fiber not entangled, this
    /// end not cut by the border, fiber long enough.
    pub graspable: bool,
}

/// What fiber researchers measure on a fiber, in pixels (converted to micrometers outside the
/// detector when the scale is known).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FiberMeasurements {
    /// Length along the centreline, end to end.
    pub contour_length_px: f64,
    /// Straight distance between the two ends.
    pub end_to_end_px: f64,
    /// Mean of the width profile.
    pub mean_width_px: f64,
    /// Width (twice the distance to the background, less the pixel the centre occupies) at
    /// equal steps along the centreline.
    pub width_profile_px: Vec<f64>,
    /// Contour length / end-to-end distance − 1: 0 for a straight fiber.
    pub curl_index: f64,
    /// Number of sharp local changes of direction along the centreline.
    pub kinks: usize,
}

impl FiberMeasurements {
    /// Median of the width profile, or the mean width when there is no profile: the width of
    /// most of the fiber, which a stretch where it runs through a blob does not move.
    ///
    /// ```
    /// use fiber_ends::detector::FiberMeasurements;
    /// let m = FiberMeasurements {
    ///     mean_width_px: 16.0,
    ///     width_profile_px: vec![4.0, 5.0, 4.0, 60.0, 5.0],
    ///     ..FiberMeasurements::default()
    /// };
    /// assert_eq!(m.median_width_px(), 5.0);
    /// ```
    pub fn median_width_px(&self) -> f64 {
        crate::detector::graph::upper_median(self.width_profile_px.clone())
            .unwrap_or(self.mean_width_px)
    }
}

/// One detected fiber (one kept connected component).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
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
    /// Which of `endpoints_px` lie on the image border (graph method).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub border_ends: Option<[bool; 2]>,
    /// A grasp point near each of `endpoints_px`, same order (graph method).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp_points: Option<[GraspPoint; 2]>,
    /// Length, width, curl and kinks (graph method).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurements: Option<FiberMeasurements>,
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
