//! The fiber-end detector: a grayscale image in, fibers with their two ends out.
//!
//! One module per stage of Hirvonen, Saketi & Kallio, "Automatic image-based
//! detection of paper fiber ends". No I/O, no clocks, no ROS: every function
//! here is deterministic in its inputs.

pub mod config;
pub mod graph;
pub mod image;
pub mod mask;
pub mod pipeline;
pub mod types;

pub use config::{DetectorConfig, GraphParams, Method, Polarity};
pub use image::GrayImage;
pub use mask::Mask;
pub use types::{BoundingBox, Detection, Fiber, FiberFlag, FiberMeasurements, GraspPoint};
pub use pipeline::detect;
