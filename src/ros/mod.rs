//! The ROS 2 node (`fiber-ends node`): camera images in, fiber ends out.
//!
//! [`args`] and [`params`] are pure (command line, parameters, params files);
//! [`frames`] hands frames from the DDS receiver to the detection worker
//! (newest wins); [`node`] wires them to ros2-client.

pub mod args;
pub mod calibrated;
pub mod calibration_services;
pub mod frames;
pub mod logging;
pub mod node;
pub mod params;

pub use node::run;
