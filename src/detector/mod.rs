//! The fiber-end detector: a grayscale image in, fibers with their two ends out.
//!
//! One module per stage of Hirvonen, Saketi & Kallio, "Automatic image-based
//! detection of paper fiber ends". No I/O, no clocks, no ROS: every function
//! here is deterministic in its inputs.

pub mod background;
pub mod components;
pub mod config;
pub mod fill_holes;
pub mod image;
pub mod mask;
pub mod pipeline;
mod runs;
pub mod segment;
pub mod threshold;
pub mod types;

pub use config::{DetectorConfig, Method, Polarity};
pub use image::GrayImage;
pub use mask::Mask;
pub use types::{BoundingBox, Detection, Fiber, FiberFlag};
pub use pipeline::detect;
