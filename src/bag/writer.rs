//! A rosbag2 bag (MCAP storage) written message by message for replay results.
//!
//! What survives an interruption: every message is written as its own chunk and flushed to the
//! file before `write` returns, and `metadata.yaml` is rewritten (atomically, by rename) after
//! every message. A killed run therefore leaves a bag directory whose metadata lists the file and
//! the messages written so far, and an MCAP file that lacks only its summary and footer. Our own
//! reader ([`super::Bag`]) reads such a file linearly and recovers every message; tools that
//! need the footer (rosbags, `ros2 bag play`) read it after `mcap recover`. A run that ends
//! normally, or with an error, finishes the file with its summary and footer.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use serde::Serialize;

use super::error::{BagError, BagErrorKind};
use super::metadata::{
    BagInfo, Duration, FileInfo, MetadataFile, Time, TopicMetadata, TopicWithCount,
};

/// A `rmw` time span as rosbag2 writes it in QoS profiles.
#[derive(Serialize)]
struct QosTime {
    sec: u64,
    nsec: u64,
}

/// rosbag2's "infinite" duration (`RMW_DURATION_INFINITE`).
const INFINITE: QosTime = QosTime {
    sec: 9_223_372_036,
    nsec: 854_775_807,
};

/// The QoS the node offers on its results topic, so `ros2 bag play` republishes them alike.
#[derive(Serialize)]
struct QosProfile {
    history: &'static str,
    depth: u32,
    reliability: &'static str,
    durability: &'static str,
    deadline: QosTime,
    lifespan: QosTime,
    liveliness: &'static str,
    liveliness_lease_duration: QosTime,
    avoid_ros_namespace_conventions: bool,
}

fn results_qos() -> Vec<QosProfile> {
    vec![QosProfile {
        history: "keep_last",
        depth: 1,
        reliability: "reliable",
        durability: "transient_local",
        deadline: INFINITE,
        lifespan: INFINITE,
        liveliness: "automatic",
        liveliness_lease_duration: INFINITE,
        avoid_ros_namespace_conventions: false,
    }]
}

fn io_error(path: &Path, err: std::io::Error) -> BagError {
    BagError::new(path, BagErrorKind::Io(err))
}

fn mcap_error(path: &Path, err: mcap::McapError) -> BagError {
    BagError::new(path, BagErrorKind::Mcap(err.to_string()))
}

/// Writes one topic into a new rosbag2 directory; see the module docs for what a kill leaves.
pub struct ResultBagWriter {
    dir: PathBuf,
    file_name: String,
    file_path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channel_id: u16,
    topic: String,
    message_type: String,
    message_count: u64,
    first_ns: Option<u64>,
    last_ns: u64,
}

impl ResultBagWriter {
    /// Creates `dir` (which must not exist or be empty) with one MCAP file carrying `topic` of
    /// `message_type`, whose `ros2msg` definition is `schema_text`.
    pub fn create(
        dir: &Path,
        topic: &str,
        message_type: &str,
        schema_text: &str,
    ) -> Result<Self, BagError> {
        if dir.exists() {
            let mut entries = fs::read_dir(dir).map_err(|err| io_error(dir, err))?;
            if entries.next().is_some() {
                return Err(io_error(
                    dir,
                    std::io::Error::new(
                        std::io::ErrorKind::AlreadyExists,
                        "the output bag directory exists and is not empty; not overwriting",
                    ),
                ));
            }
        }
        fs::create_dir_all(dir).map_err(|err| io_error(dir, err))?;
        let stem = dir
            .file_name()
            .map(|name| name.to_string_lossy().into_owned())
            .unwrap_or_else(|| "results".to_string());
        let file_name = format!("{stem}_0.mcap");
        let file_path = dir.join(&file_name);
        let file = File::create(&file_path).map_err(|err| io_error(&file_path, err))?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(None);
        let mut writer = options
            .create(BufWriter::new(file))
            .map_err(|err| mcap_error(&file_path, err))?;
        let schema_id = writer
            .add_schema(message_type, "ros2msg", schema_text.as_bytes())
            .map_err(|err| mcap_error(&file_path, err))?;
        let qos = serde_norway::to_string(&results_qos()).unwrap_or_default();
        let channel_metadata = BTreeMap::from([("offered_qos_profiles".to_string(), qos)]);
        let channel_id = writer
            .add_channel(schema_id, topic, "cdr", &channel_metadata)
            .map_err(|err| mcap_error(&file_path, err))?;
        writer.flush().map_err(|err| mcap_error(&file_path, err))?;
        let mut bag = ResultBagWriter {
            dir: dir.to_path_buf(),
            file_name,
            file_path,
            writer: Some(writer),
            channel_id,
            topic: topic.to_string(),
            message_type: message_type.to_string(),
            message_count: 0,
            first_ns: None,
            last_ns: 0,
        };
        bag.write_metadata()?;
        Ok(bag)
    }

    /// The bag directory.
    pub fn path(&self) -> &Path {
        &self.dir
    }

    pub fn message_count(&self) -> u64 {
        self.message_count
    }

    /// Appends one serialized (CDR) message stamped `log_time_ns` and makes it durable.
    pub fn write(&mut self, log_time_ns: u64, data: &[u8]) -> Result<(), BagError> {
        let Some(writer) = self.writer.as_mut() else {
            return Err(BagError::new(
                &self.file_path,
                BagErrorKind::Mcap("the bag is already finished".into()),
            ));
        };
        let header = MessageHeader {
            channel_id: self.channel_id,
            sequence: u32::try_from(self.message_count).unwrap_or(u32::MAX),
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        writer
            .write_to_known_channel(&header, data)
            .and_then(|()| writer.flush())
            .map_err(|err| mcap_error(&self.file_path, err))?;
        self.message_count += 1;
        self.first_ns = Some(self.first_ns.map_or(log_time_ns, |t| t.min(log_time_ns)));
        self.last_ns = self.last_ns.max(log_time_ns);
        self.write_metadata()
    }

    /// Writes the MCAP summary and footer and the final `metadata.yaml`.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        self.close()?;
        Ok(self.dir.clone())
    }

    fn close(&mut self) -> Result<(), BagError> {
        if let Some(mut writer) = self.writer.take() {
            writer
                .finish()
                .map_err(|err| mcap_error(&self.file_path, err))?;
            let mut inner = writer.into_inner();
            std::io::Write::flush(&mut inner).map_err(|err| io_error(&self.file_path, err))?;
        }
        self.write_metadata()
    }

    fn metadata(&self) -> MetadataFile {
        let start = self.first_ns.unwrap_or(0);
        let duration = self.last_ns.saturating_sub(start);
        let qos = serde_norway::to_value(results_qos()).unwrap_or_default();
        MetadataFile {
            rosbag2_bagfile_information: BagInfo {
                version: 9,
                storage_identifier: "mcap".into(),
                duration: Duration {
                    nanoseconds: duration,
                },
                starting_time: Time {
                    nanoseconds_since_epoch: start,
                },
                message_count: self.message_count,
                topics_with_message_count: vec![TopicWithCount {
                    topic_metadata: TopicMetadata {
                        name: self.topic.clone(),
                        message_type: self.message_type.clone(),
                        serialization_format: "cdr".into(),
                        offered_qos_profiles: qos,
                        // Empty: readers then skip the RIHS01 check instead of failing it.
                        type_description_hash: Some(String::new()),
                    },
                    message_count: self.message_count,
                }],
                compression_format: String::new(),
                compression_mode: String::new(),
                relative_file_paths: vec![self.file_name.clone()],
                files: vec![FileInfo {
                    path: self.file_name.clone(),
                    starting_time: Time {
                        nanoseconds_since_epoch: start,
                    },
                    duration: Duration {
                        nanoseconds: duration,
                    },
                    message_count: self.message_count,
                }],
                // rosbag2 (version 6+) requires the key, even when empty.
                custom_data: Some(serde_norway::Value::Mapping(Default::default())),
                ros_distro: Some("kilted".into()),
            },
        }
    }

    fn write_metadata(&mut self) -> Result<(), BagError> {
        let path = self.dir.join("metadata.yaml");
        let text = self
            .metadata()
            .to_yaml()
            .map_err(|reason| BagError::new(&path, BagErrorKind::BadMetadata(reason)))?;
        // Written beside and renamed over, so a kill never leaves a half-written metadata.yaml.
        let partial = self.dir.join(".metadata.yaml.partial");
        fs::write(&partial, text).map_err(|err| io_error(&partial, err))?;
        fs::rename(&partial, &path).map_err(|err| io_error(&path, err))
    }
}

impl Drop for ResultBagWriter {
    /// An early return (an error elsewhere) still leaves a complete bag.
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = self.close();
        }
    }
}
