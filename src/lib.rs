//! fiber-ends: finds both ends of every paper fiber in a grayscale image.
//!
//! The [`detector`] is a pure library (an image in, fibers out). Everything
//! else — the command line, overlays, ROS 2, rosbag replay and calibration —
//! is an adapter around it.

pub mod bag;
pub mod calibration;
pub mod cli;
pub mod detector;
pub mod interfaces;
pub mod overlay;
pub mod ros;
pub mod synth;
