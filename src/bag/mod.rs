//! rosbag2 recordings: reading camera images out of them and writing detection results into them.
//!
//! [`Bag`] opens a rosbag2 directory (`metadata.yaml` plus its storage files, MCAP or SQLite3,
//! split bags in order) or a lone `.mcap`/`.db3` file and yields the raw messages of one topic in
//! timestamp order. [`ResultBagWriter`] writes a rosbag2
//! MCAP bag message by message, so an interrupted run keeps what it wrote.

mod error;
mod mcap_storage;
pub mod metadata;
mod reader;
pub mod schema;
mod sqlite_storage;
mod writer;

pub use error::{BagError, BagErrorKind};
pub use reader::{Bag, BagMessage, Messages, StorageKind, TopicInfo};
pub use writer::ResultBagWriter;

/// ROS 2 type name of raw camera images.
pub const IMAGE_TYPE: &str = "sensor_msgs/msg/Image";
/// ROS 2 type name of compressed (png, jpeg) camera images.
pub const COMPRESSED_IMAGE_TYPE: &str = "sensor_msgs/msg/CompressedImage";

/// Whether messages of this ROS 2 type carry a camera image the detector can take.
pub fn is_image_type(message_type: &str) -> bool {
    message_type == IMAGE_TYPE || message_type == COMPRESSED_IMAGE_TYPE
}
