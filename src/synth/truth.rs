//! Ground truth written beside every synthetic image (one JSON object per image).

use serde::{Deserialize, Serialize};

/// Everything known about one synthetic image.
///
/// Coordinates are pixels with pixel centres at integer coordinates, x to the
/// right, y down (the detector's convention).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageTruth {
    /// Scenario name, e.g. `dry_curved`.
    pub scenario: String,
    /// The `--seed` the image was generated with.
    pub seed: u64,
    /// Index of the image within its scenario (0-based).
    pub index: u32,
    pub width: usize,
    pub height: usize,
    /// 8 or 16.
    pub bit_depth: u8,
    /// Pixel scale in micrometres per pixel.
    pub um_per_px: f64,
    /// Whether fibers are darker than the background (`false` for `inverted`).
    pub fibers_dark: bool,
    /// Depth of the illumination gradient, (max - min) / max over the frame.
    pub illumination_depth: f64,
    /// The fibers (debris and fines are not fibers and are listed apart).
    pub fibers: Vec<FiberTruth>,
    /// Trash, fines and out-of-focus dust: things a detector should not report.
    pub debris: Vec<DebrisTruth>,
}

/// One fiber, as far as it is visible in the frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FiberTruth {
    pub id: u32,
    /// The two ends of the visible centreline, `[x, y]`. The centreline runs to
    /// the physical tip of the fiber body (fibril tails sticking out of a tip
    /// are not part of it). For a fiber cut by the border, the end is where the
    /// centreline leaves the frame.
    pub ends_px: [[f64; 2]; 2],
    /// `true` for an end that is only where the image border cuts the fiber.
    pub end_at_border: [bool; 2],
    /// Mean body width along the visible centreline, pixels.
    pub width_px: f64,
    /// Length of the visible centreline, pixels.
    pub length_px: f64,
    /// Some pixel of the fiber (body or fibril) lies on the outermost row or column.
    pub touches_border: bool,
    /// Ids of the fibers this one crosses or touches (their pixels are 8-adjacent or shared).
    pub crosses_other: Vec<u32>,
    /// Visible centreline sampled every 5 px (rounded to 0.01 px), from
    /// `ends_px[0]` to `ends_px[1]`, both included.
    pub centreline_px: Vec<[f64; 2]>,
}

/// A particle that is not a fiber.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DebrisTruth {
    pub kind: DebrisKind,
    pub center_px: [f64; 2],
    /// Largest extent, pixels.
    pub size_px: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DebrisKind {
    /// Dark, irregular dirt particles.
    Trash,
    /// Short fiber fragments (under 0.2 mm, not fibers by ISO 16065-2).
    Fine,
    /// Faint, blurred dust out of the focal plane.
    Dust,
}

impl ImageTruth {
    /// Every true end with the matching tolerance the scorer uses for it:
    /// `max(10 px, width of its fiber)`.
    pub fn ends_with_tolerance(&self) -> Vec<([f64; 2], f64)> {
        self.fibers
            .iter()
            .flat_map(|f| {
                let tol = f.width_px.max(10.0);
                f.ends_px.iter().map(move |&e| (e, tol))
            })
            .collect()
    }
}
