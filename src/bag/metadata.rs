//! rosbag2's `metadata.yaml`: what a bag directory holds (storage, files, topics, counts).

use serde::{Deserialize, Serialize};

/// The file as rosbag2 writes it: everything under one top-level key.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MetadataFile {
    pub rosbag2_bagfile_information: BagInfo,
}

/// `rosbag2_bagfile_information`. Fields of later versions than the reader needs are optional,
/// so bags from Foxy (version 4) to Kilted (version 9) all read.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BagInfo {
    pub version: u32,
    pub storage_identifier: String,
    #[serde(default)]
    pub duration: Duration,
    #[serde(default)]
    pub starting_time: Time,
    #[serde(default)]
    pub message_count: u64,
    #[serde(default)]
    pub topics_with_message_count: Vec<TopicWithCount>,
    #[serde(default)]
    pub compression_format: String,
    #[serde(default)]
    pub compression_mode: String,
    pub relative_file_paths: Vec<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub files: Vec<FileInfo>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub custom_data: Option<serde_norway::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ros_distro: Option<String>,
}

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct Duration {
    pub nanoseconds: u64,
}

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct Time {
    pub nanoseconds_since_epoch: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TopicWithCount {
    pub topic_metadata: TopicMetadata,
    #[serde(default)]
    pub message_count: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub message_type: String,
    #[serde(default)]
    pub serialization_format: String,
    /// A YAML string up to version 8, a list of profiles from version 9: kept as it is.
    #[serde(default)]
    pub offered_qos_profiles: serde_norway::Value,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub type_description_hash: Option<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FileInfo {
    pub path: String,
    #[serde(default)]
    pub starting_time: Time,
    #[serde(default)]
    pub duration: Duration,
    #[serde(default)]
    pub message_count: u64,
}

impl MetadataFile {
    /// Parses `metadata.yaml` text; the error says which field is wrong.
    pub fn parse(text: &str) -> Result<Self, String> {
        serde_norway::from_str(text).map_err(|err| err.to_string())
    }

    /// The YAML text rosbag2 tools read.
    pub fn to_yaml(&self) -> Result<String, String> {
        serde_norway::to_string(self).map_err(|err| err.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KILTED: &str = r#"
rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 400000000
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  message_count: 5
  topics_with_message_count:
    - topic_metadata:
        name: /camera/image_raw
        type: sensor_msgs/msg/Image
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 10
        type_description_hash: RIHS01_abc
      message_count: 5
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - cam_0.mcap
  files:
    - path: cam_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1700000000000000000
      duration:
        nanoseconds: 400000000
      message_count: 5
  custom_data: ~
  ros_distro: kilted
"#;

    #[test]
    fn reads_version_9_metadata() {
        let info = MetadataFile::parse(KILTED)
            .unwrap()
            .rosbag2_bagfile_information;
        assert_eq!(info.storage_identifier, "mcap");
        assert_eq!(info.relative_file_paths, ["cam_0.mcap"]);
        assert_eq!(
            info.topics_with_message_count[0]
                .topic_metadata
                .message_type,
            "sensor_msgs/msg/Image"
        );
        assert_eq!(info.files[0].message_count, 5);
    }

    #[test]
    fn missing_file_list_is_an_error_naming_the_field() {
        let text = KILTED.replace("relative_file_paths", "relative_paths");
        let err = MetadataFile::parse(&text).unwrap_err();
        assert!(err.contains("relative_file_paths"), "{err}");
    }
}
