//! Opening a bag (directory with `metadata.yaml`, or a lone storage file), choosing the image
//! topic, and iterating its messages in timestamp order across split files.

use std::collections::VecDeque;
use std::io::Read;
use std::path::{Path, PathBuf};

use super::error::{BagError, BagErrorKind};
use super::is_image_type;
use super::mcap_storage::{self, ChannelInfo, McapCursor};
use super::metadata::{BagInfo, MetadataFile};
use super::sqlite_storage::{self, SqliteCursor};

/// The storage plugin a bag's files were written with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StorageKind {
    Mcap,
    Sqlite3,
}

impl StorageKind {
    fn from_identifier(id: &str) -> Option<Self> {
        match id {
            "mcap" => Some(StorageKind::Mcap),
            "sqlite3" => Some(StorageKind::Sqlite3),
            _ => None,
        }
    }

    fn identifier(self) -> &'static str {
        match self {
            StorageKind::Mcap => "mcap",
            StorageKind::Sqlite3 => "sqlite3",
        }
    }

    /// The storage a file's first bytes show, if any.
    fn sniff(path: &Path) -> Result<Option<Self>, BagError> {
        let mut head = [0u8; 16];
        let mut file =
            std::fs::File::open(path).map_err(|err| BagError::new(path, BagErrorKind::Io(err)))?;
        let mut read = 0;
        while read < head.len() {
            match file.read(&mut head[read..]) {
                Ok(0) => break,
                Ok(n) => read += n,
                Err(err) => return Err(BagError::new(path, BagErrorKind::Io(err))),
            }
        }
        let head = &head[..read];
        Ok(if head.starts_with(mcap_storage::MAGIC) {
            Some(StorageKind::Mcap)
        } else if head.starts_with(sqlite_storage::MAGIC) {
            Some(StorageKind::Sqlite3)
        } else {
            None
        })
    }
}

/// One topic of a bag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    pub name: String,
    /// ROS 2 type name, e.g. `sensor_msgs/msg/Image`.
    pub message_type: String,
    pub serialization_format: String,
    pub message_count: u64,
}

/// One stored message, still serialized.
#[derive(Clone, Debug)]
pub struct BagMessage {
    pub topic: String,
    pub message_type: String,
    pub serialization_format: String,
    /// The time rosbag2 stored with the message (reception time when recorded), ns since epoch.
    pub log_time_ns: u64,
    /// The serialized message, CDR with its encapsulation header.
    pub data: Vec<u8>,
    /// The storage file it came from.
    pub path: PathBuf,
}

/// An opened bag: its storage files in order and its topics.
#[derive(Debug)]
pub struct Bag {
    path: PathBuf,
    storage: StorageKind,
    files: Vec<PathBuf>,
    topics: Vec<TopicInfo>,
    metadata: Option<BagInfo>,
}

impl Bag {
    /// Opens a rosbag2 directory or a lone `.mcap` / `.db3` file.
    pub fn open(path: &Path) -> Result<Bag, BagError> {
        let kind =
            std::fs::metadata(path).map_err(|err| BagError::new(path, BagErrorKind::Io(err)))?;
        if kind.is_dir() {
            Self::open_directory(path)
        } else {
            Self::open_file(path)
        }
    }

    fn open_directory(dir: &Path) -> Result<Bag, BagError> {
        let metadata_path = dir.join("metadata.yaml");
        if !metadata_path.is_file() {
            return Err(BagError::new(dir, BagErrorKind::MissingMetadata));
        }
        let text = std::fs::read_to_string(&metadata_path)
            .map_err(|err| BagError::new(&metadata_path, BagErrorKind::Io(err)))?;
        let info = MetadataFile::parse(&text)
            .map_err(|reason| BagError::new(&metadata_path, BagErrorKind::BadMetadata(reason)))?
            .rosbag2_bagfile_information;
        let storage = StorageKind::from_identifier(&info.storage_identifier).ok_or_else(|| {
            BagError::new(
                &metadata_path,
                BagErrorKind::UnknownStorage(info.storage_identifier.clone()),
            )
        })?;
        if !matches!(info.compression_mode.as_str(), "" | "NONE" | "none") {
            return Err(BagError::new(
                &metadata_path,
                BagErrorKind::BadMetadata(format!(
                    "compression_mode `{}` ({}) is not supported; \
                     decompress the bag first (`ros2 bag decompress`)",
                    info.compression_mode, info.compression_format
                )),
            ));
        }
        if info.relative_file_paths.is_empty() {
            return Err(BagError::new(
                &metadata_path,
                BagErrorKind::BadMetadata("relative_file_paths lists no storage file".into()),
            ));
        }
        let files = info
            .relative_file_paths
            .iter()
            .map(|relative| dir.join(relative))
            .collect();
        let topics = info
            .topics_with_message_count
            .iter()
            .map(|topic| TopicInfo {
                name: topic.topic_metadata.name.clone(),
                message_type: topic.topic_metadata.message_type.clone(),
                serialization_format: topic.topic_metadata.serialization_format.clone(),
                message_count: topic.message_count,
            })
            .collect();
        Ok(Bag {
            path: dir.to_path_buf(),
            storage,
            files,
            topics,
            metadata: Some(info),
        })
    }

    fn open_file(path: &Path) -> Result<Bag, BagError> {
        let storage = StorageKind::sniff(path)?.ok_or_else(|| {
            BagError::new(
                path,
                BagErrorKind::UnknownStorage(
                    "(none: the file is neither MCAP nor SQLite3)".to_string(),
                ),
            )
        })?;
        let channels = match storage {
            StorageKind::Mcap => McapCursor::topics(path)?.0,
            StorageKind::Sqlite3 => sqlite_storage::topics(path)?,
        };
        let topics = channels
            .into_iter()
            .map(
                |(
                    ChannelInfo {
                        topic,
                        message_type,
                        encoding,
                    },
                    count,
                )| TopicInfo {
                    name: topic,
                    message_type,
                    serialization_format: encoding,
                    message_count: count,
                },
            )
            .collect();
        Ok(Bag {
            path: path.to_path_buf(),
            storage,
            files: vec![path.to_path_buf()],
            topics,
            metadata: None,
        })
    }

    /// The bag as given (directory or file).
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn storage(&self) -> StorageKind {
        self.storage
    }

    /// Storage files in reading order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The parsed `metadata.yaml`, for a bag directory.
    pub fn metadata(&self) -> Option<&BagInfo> {
        self.metadata.as_ref()
    }

    /// The topic to replay: `requested` when given (it must be an image topic), else the only
    /// image topic of the bag.
    pub fn image_topic(&self, requested: Option<&str>) -> Result<&TopicInfo, BagError> {
        let names = || {
            self.topics
                .iter()
                .map(|t| t.name.clone())
                .collect::<Vec<_>>()
        };
        if let Some(name) = requested {
            let topic = self.topics.iter().find(|t| t.name == name).ok_or_else(|| {
                BagError::new(
                    &self.path,
                    BagErrorKind::UnknownTopic {
                        topic: name.to_string(),
                        available: names(),
                    },
                )
            })?;
            if !is_image_type(&topic.message_type) {
                return Err(BagError::new(
                    &self.path,
                    BagErrorKind::NotAnImageTopic {
                        topic: topic.name.clone(),
                        message_type: topic.message_type.clone(),
                    },
                ));
            }
            return Ok(topic);
        }
        let images: Vec<&TopicInfo> = self
            .topics
            .iter()
            .filter(|t| is_image_type(&t.message_type))
            .collect();
        match images.as_slice() {
            [only] => Ok(only),
            [] => Err(BagError::new(
                &self.path,
                BagErrorKind::NoImageTopic { available: names() },
            )),
            several => Err(BagError::new(
                &self.path,
                BagErrorKind::SeveralImageTopics(
                    several
                        .iter()
                        .map(|t| format!("{} ({})", t.name, t.message_type))
                        .collect(),
                ),
            )),
        }
    }

    /// The messages of `topic` in timestamp order, file after file.
    ///
    /// An error in one file (missing, damaged, cut off) is yielded after everything before it
    /// in that file; reading then goes on with the next file. A message of another type than
    /// the topic's is yielded as a recoverable error and skipped.
    pub fn messages(&self, topic: &TopicInfo) -> Messages {
        Messages {
            storage: self.storage,
            declared_by_metadata: self.metadata.is_some(),
            files: self.files.iter().cloned().collect(),
            topic: topic.name.clone(),
            expected_type: topic.message_type.clone(),
            current: None,
            unfinished_files: Vec::new(),
        }
    }
}

enum Cursor {
    Mcap(Box<McapCursor>),
    Sqlite(Box<SqliteCursor>),
}

/// Iterator over one topic's messages; see [`Bag::messages`].
pub struct Messages {
    storage: StorageKind,
    declared_by_metadata: bool,
    files: VecDeque<PathBuf>,
    topic: String,
    expected_type: String,
    current: Option<Cursor>,
    /// MCAP files that had no summary or footer (an unfinished recording) and were recovered
    /// by reading them linearly.
    pub unfinished_files: Vec<PathBuf>,
}

impl Messages {
    fn open_next(&mut self, path: &Path) -> Result<Cursor, BagError> {
        if !path.exists() {
            return Err(BagError::new(
                path,
                BagErrorKind::InconsistentMetadata(
                    "metadata.yaml lists this storage file but it does not exist".into(),
                ),
            ));
        }
        let found = StorageKind::sniff(path)?;
        if self.declared_by_metadata && found != Some(self.storage) {
            let what = match found {
                Some(kind) => format!("the file is {}", kind.identifier()),
                None => "the file is neither MCAP nor SQLite3".to_string(),
            };
            return Err(BagError::new(
                path,
                BagErrorKind::InconsistentMetadata(format!(
                    "storage_identifier is {} but {what}",
                    self.storage.identifier()
                )),
            ));
        }
        Ok(match self.storage {
            StorageKind::Mcap => {
                let cursor = McapCursor::open(path, Some(&self.topic))?;
                if cursor.recovered {
                    self.unfinished_files.push(path.to_path_buf());
                }
                Cursor::Mcap(Box::new(cursor))
            }
            StorageKind::Sqlite3 => {
                Cursor::Sqlite(Box::new(SqliteCursor::open(path, &self.topic)?))
            }
        })
    }

    fn check(&self, message: BagMessage) -> Result<BagMessage, BagError> {
        if message.message_type != self.expected_type || message.serialization_format != "cdr" {
            let found = if message.serialization_format == "cdr" {
                message.message_type.clone()
            } else {
                format!(
                    "{} in `{}` serialization",
                    message.message_type, message.serialization_format
                )
            };
            return Err(BagError::new(
                &message.path,
                BagErrorKind::WrongMessageType {
                    topic: self.topic.clone(),
                    log_time_ns: message.log_time_ns,
                    found,
                    expected: format!("{} in cdr", self.expected_type),
                },
            ));
        }
        Ok(message)
    }
}

impl Iterator for Messages {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let cursor = match &mut self.current {
                Some(cursor) => cursor,
                None => {
                    let path = self.files.pop_front()?;
                    match self.open_next(&path) {
                        Ok(cursor) => self.current.insert(cursor),
                        Err(err) => return Some(Err(err)),
                    }
                }
            };
            let item = match cursor {
                Cursor::Mcap(cursor) => cursor.next(),
                Cursor::Sqlite(cursor) => cursor.next(),
            };
            match item {
                None => self.current = None,
                Some(Ok(message)) => return Some(self.check(message)),
                Some(Err(err)) => {
                    self.current = None;
                    return Some(Err(err));
                }
            }
        }
    }
}
