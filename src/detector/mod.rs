//! The fiber-end detector: a grayscale image in, fibers with their two ends out.
//!
//! One module per stage of Hirvonen, Saketi & Kallio, "Automatic image-based
//! detection of paper fiber ends". No I/O, no clocks, no ROS: every function
//! here is deterministic in its inputs.

pub mod background;
pub mod components;
pub mod config;
pub mod endpoints;
pub mod fill_holes;
pub mod graph;
pub mod image;
pub mod mask;
pub mod pca;
pub mod pipeline;
mod runs;
pub mod segment;
#[cfg(test)]
pub(crate) mod test_noise;
pub mod thinning;
pub mod threshold;
pub mod types;

pub use config::{DetectorConfig, GraphParams, Method, Polarity};
pub use image::GrayImage;
pub use mask::Mask;
pub use pipeline::detect;
pub use types::{BoundingBox, Detection, Fiber, FiberFlag, FiberMeasurements, GraspPoint};
