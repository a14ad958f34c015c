//! Node log lines to stderr and to `/rosout`, in the rcl console format.

use ros2_client::ros2::LogLevel;
use ros2_client::{NodeLoggingHandle, RosoutRaw};

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    Debug,
    Info,
    Warn,
    Error,
}

impl Level {
    pub fn parse(s: &str) -> Level {
        match s {
            "debug" => Level::Debug,
            "warn" => Level::Warn,
            "error" | "fatal" => Level::Error,
            _ => Level::Info,
        }
    }

    fn label(self) -> &'static str {
        match self {
            Level::Debug => "DEBUG",
            Level::Info => "INFO",
            Level::Warn => "WARN",
            Level::Error => "ERROR",
        }
    }

    fn rosout(self) -> LogLevel {
        match self {
            Level::Debug => LogLevel::Debug,
            Level::Info => LogLevel::Info,
            Level::Warn => LogLevel::Warn,
            Level::Error => LogLevel::Error,
        }
    }
}

/// A cloneable logger for every thread of the node.
pub struct Logger {
    name: String,
    min: Level,
    rosout: Option<NodeLoggingHandle>,
}

impl Logger {
    pub fn stderr_only(name: &str, min: Level) -> Logger {
        Logger {
            name: name.to_string(),
            min,
            rosout: None,
        }
    }

    pub fn with_rosout(name: &str, min: Level, handle: NodeLoggingHandle) -> Logger {
        Logger {
            name: name.to_string(),
            min,
            rosout: Some(handle),
        }
    }

    pub fn log(&self, level: Level, msg: &str) {
        if level < self.min {
            return;
        }
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        eprintln!(
            "[{}] [{}.{:09}] [{}]: {msg}",
            level.label(),
            now.as_secs(),
            now.subsec_nanos(),
            self.name
        );
        if let Some(handle) = &self.rosout {
            handle.rosout_raw(
                ros2_client::builtin_interfaces::Time::now(),
                level.rosout(),
                &self.name,
                msg,
                file!(),
                "",
                line!(),
            );
        }
    }

    pub fn info(&self, msg: &str) {
        self.log(Level::Info, msg)
    }
    pub fn warn(&self, msg: &str) {
        self.log(Level::Warn, msg)
    }
    pub fn error(&self, msg: &str) {
        self.log(Level::Error, msg)
    }
    pub fn debug(&self, msg: &str) {
        self.log(Level::Debug, msg)
    }
}
