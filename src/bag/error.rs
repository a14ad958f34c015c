//! What can go wrong reading a bag, always naming the file it went wrong in.

use std::fmt;
use std::path::{Path, PathBuf};

/// A problem with one file of a bag.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct BagError {
    /// The file (or bag directory) the problem is in.
    pub path: PathBuf,
    pub kind: BagErrorKind,
}

impl BagError {
    pub(crate) fn new(path: &Path, kind: BagErrorKind) -> Self {
        BagError {
            path: path.to_path_buf(),
            kind,
        }
    }

    /// Whether reading can go on past this error (the bad message is skipped).
    pub fn is_recoverable(&self) -> bool {
        matches!(self.kind, BagErrorKind::WrongMessageType { .. })
    }
}

/// The kinds of problems, each with the details needed to understand it.
#[derive(Debug)]
pub enum BagErrorKind {
    Io(std::io::Error),
    /// A directory without `metadata.yaml`.
    MissingMetadata,
    /// `metadata.yaml` that does not parse or lacks required fields.
    BadMetadata(String),
    /// `metadata.yaml` that disagrees with the storage files.
    InconsistentMetadata(String),
    UnknownStorage(String),
    /// The MCAP file ends inside a record: the file was cut off.
    TruncatedMcap {
        offset: u64,
        messages_read: u64,
    },
    /// Any other MCAP structure problem.
    Mcap(String),
    Sqlite(String),
    /// The requested topic is not in the bag.
    UnknownTopic {
        topic: String,
        available: Vec<String>,
    },
    /// The topic exists but is not an image topic.
    NotAnImageTopic {
        topic: String,
        message_type: String,
    },
    NoImageTopic {
        available: Vec<String>,
    },
    /// Several image topics and none chosen.
    SeveralImageTopics(Vec<String>),
    /// One message on the topic has another type than the topic's image type.
    WrongMessageType {
        topic: String,
        log_time_ns: u64,
        found: String,
        expected: String,
    },
}

impl fmt::Display for BagErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BagErrorKind::Io(err) => write!(f, "{err}"),
            BagErrorKind::MissingMetadata => write!(
                f,
                "no metadata.yaml in this bag directory (a lone .mcap file can be given directly)"
            ),
            BagErrorKind::BadMetadata(reason) => write!(f, "bad metadata.yaml: {reason}"),
            BagErrorKind::InconsistentMetadata(reason) => {
                write!(f, "metadata.yaml does not match the storage: {reason}")
            }
            BagErrorKind::UnknownStorage(id) => write!(
                f,
                "unknown storage_identifier `{id}` (supported: mcap, sqlite3)"
            ),
            BagErrorKind::TruncatedMcap {
                offset,
                messages_read,
            } => write!(
                f,
                "truncated MCAP: the file ends inside a record at byte {offset}; \
                 {messages_read} messages before it were read"
            ),
            BagErrorKind::Mcap(reason) => write!(f, "bad MCAP: {reason}"),
            BagErrorKind::Sqlite(reason) => write!(f, "bad SQLite3 bag: {reason}"),
            BagErrorKind::UnknownTopic { topic, available } => write!(
                f,
                "no topic `{topic}` in the bag (topics: {})",
                list(available)
            ),
            BagErrorKind::NotAnImageTopic {
                topic,
                message_type,
            } => write!(
                f,
                "topic `{topic}` has type {message_type}, expected {} or {}",
                super::IMAGE_TYPE,
                super::COMPRESSED_IMAGE_TYPE
            ),
            BagErrorKind::NoImageTopic { available } => {
                write!(f, "no image topic in the bag (topics: {})", list(available))
            }
            BagErrorKind::SeveralImageTopics(topics) => write!(
                f,
                "several image topics, choose one with --topic: {}",
                topics.join(", ")
            ),
            BagErrorKind::WrongMessageType {
                topic,
                log_time_ns,
                found,
                expected,
            } => write!(
                f,
                "message at {log_time_ns} ns on `{topic}` has type {found}, expected {expected}"
            ),
        }
    }
}

fn list(items: &[String]) -> String {
    if items.is_empty() {
        "none".to_string()
    } else {
        items.join(", ")
    }
}
