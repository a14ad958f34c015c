//! SQLite3 storage files (`.db3`, rosbag2's default up to Humble): the `topics` and `messages`
//! tables, read in timestamp order.

use std::collections::VecDeque;
use std::io::Read;
use std::path::{Path, PathBuf};

use rusqlite::{Connection, OpenFlags};

use super::error::{BagError, BagErrorKind};
use super::mcap_storage::ChannelInfo;
use super::reader::BagMessage;

/// The first 16 bytes of every SQLite3 database.
pub(crate) const MAGIC: &[u8] = b"SQLite format 3\0";

fn sqlite_error(path: &Path, err: rusqlite::Error) -> BagError {
    BagError::new(path, BagErrorKind::Sqlite(err.to_string()))
}

fn open(path: &Path) -> Result<Connection, BagError> {
    let mut head = [0u8; 16];
    let mut file =
        std::fs::File::open(path).map_err(|err| BagError::new(path, BagErrorKind::Io(err)))?;
    if file.read_exact(&mut head).is_err() || head != MAGIC {
        return Err(BagError::new(
            path,
            BagErrorKind::Sqlite("not an SQLite3 database (no SQLite magic at its start)".into()),
        ));
    }
    Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(|err| sqlite_error(path, err))
}

/// Every topic of the file with its type and message count.
pub(crate) fn topics(path: &Path) -> Result<Vec<(ChannelInfo, u64)>, BagError> {
    let conn = open(path)?;
    let mut statement = conn
        .prepare(
            "SELECT t.name, t.type, t.serialization_format, COUNT(m.id) \
             FROM topics t LEFT JOIN messages m ON m.topic_id = t.id \
             GROUP BY t.id ORDER BY t.name",
        )
        .map_err(|err| sqlite_error(path, err))?;
    let rows = statement
        .query_map([], |row| {
            Ok((
                ChannelInfo {
                    topic: row.get(0)?,
                    message_type: row.get(1)?,
                    encoding: row.get(2)?,
                },
                row.get::<_, i64>(3)?.max(0) as u64,
            ))
        })
        .map_err(|err| sqlite_error(path, err))?;
    rows.collect::<Result<Vec<_>, _>>()
        .map_err(|err| sqlite_error(path, err))
}

struct Row {
    id: i64,
    timestamp: i64,
    /// Index into `SqliteCursor::types`.
    type_index: usize,
}

/// Yields the messages of one topic in timestamp order.
pub(crate) struct SqliteCursor {
    path: PathBuf,
    conn: Connection,
    topic: String,
    types: Vec<(String, String)>,
    rows: VecDeque<Row>,
    finished: bool,
}

impl SqliteCursor {
    pub fn open(path: &Path, topic: &str) -> Result<Self, BagError> {
        let conn = open(path)?;
        let mut types: Vec<(String, String)> = Vec::new();
        let mut rows = VecDeque::new();
        {
            // Only ids and timestamps are read up front; each payload is fetched when it is due.
            let mut statement = conn
                .prepare(
                    "SELECT m.id, m.timestamp, t.type, t.serialization_format \
                     FROM messages m JOIN topics t ON m.topic_id = t.id \
                     WHERE t.name = ?1 ORDER BY m.timestamp, m.id",
                )
                .map_err(|err| sqlite_error(path, err))?;
            let mut query = statement
                .query([topic])
                .map_err(|err| sqlite_error(path, err))?;
            while let Some(row) = query.next().map_err(|err| sqlite_error(path, err))? {
                let read = |row: &rusqlite::Row| -> rusqlite::Result<_> {
                    Ok((
                        row.get::<_, i64>(0)?,
                        row.get::<_, i64>(1)?,
                        row.get::<_, String>(2)?,
                        row.get::<_, String>(3)?,
                    ))
                };
                let (id, timestamp, message_type, format) =
                    read(row).map_err(|err| sqlite_error(path, err))?;
                let key = (message_type, format);
                let type_index = match types.iter().position(|known| *known == key) {
                    Some(index) => index,
                    None => {
                        types.push(key);
                        types.len() - 1
                    }
                };
                rows.push_back(Row {
                    id,
                    timestamp,
                    type_index,
                });
            }
        }
        Ok(SqliteCursor {
            path: path.to_path_buf(),
            conn,
            topic: topic.to_string(),
            types,
            rows,
            finished: false,
        })
    }

    fn fetch(&self, id: i64) -> rusqlite::Result<Vec<u8>> {
        self.conn
            .prepare_cached("SELECT data FROM messages WHERE id = ?1")?
            .query_row([id], |row| row.get(0))
    }
}

impl Iterator for SqliteCursor {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.finished {
            return None;
        }
        let row = self.rows.pop_front()?;
        match self.fetch(row.id) {
            Ok(data) => {
                let (message_type, format) = &self.types[row.type_index];
                Some(Ok(BagMessage {
                    topic: self.topic.clone(),
                    message_type: message_type.clone(),
                    serialization_format: format.clone(),
                    log_time_ns: row.timestamp.max(0) as u64,
                    data,
                    path: self.path.clone(),
                }))
            }
            Err(err) => {
                self.finished = true;
                Some(Err(sqlite_error(&self.path, err)))
            }
        }
    }
}
