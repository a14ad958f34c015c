//! MCAP storage files: indexed reading in log-time order when the file has a summary, and a
//! recovering linear scan when it has none (a recording that was killed before its footer).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use memmap2::Mmap;

use super::error::{BagError, BagErrorKind};
use super::reader::BagMessage;

/// Largest record (and decompressed chunk) accepted: a damaged length field must not make us
/// allocate without bound. A 1600x1200 mono8 frame is 1.9 MB; rosbag2 chunks are about 1 MB.
const RECORD_LENGTH_LIMIT: usize = 1 << 30;

/// The first bytes of every MCAP file.
pub(crate) const MAGIC: &[u8] = b"\x89MCAP0\r\n";

#[derive(Clone, Debug)]
pub(crate) struct ChannelInfo {
    pub topic: String,
    pub message_type: String,
    pub encoding: String,
}

/// Maps a storage file. The map is read-only; a bag being rewritten while it is replayed is not
/// supported (as with every mmap-based MCAP reader).
pub(crate) fn map_file(path: &Path) -> Result<Mmap, BagError> {
    let file = File::open(path).map_err(|err| BagError::new(path, BagErrorKind::Io(err)))?;
    let len = file
        .metadata()
        .map_err(|err| BagError::new(path, BagErrorKind::Io(err)))?
        .len();
    if len == 0 {
        return Err(BagError::new(
            path,
            BagErrorKind::Mcap("the file is empty".into()),
        ));
    }
    // SAFETY: the map is only read; the bag files are not modified while replaying.
    unsafe { Mmap::map(&file) }.map_err(|err| BagError::new(path, BagErrorKind::Io(err)))
}

enum Mode {
    Indexed(IndexedReader),
    Linear {
        reader: LinearReader,
        fed: usize,
        schemas: HashMap<u16, String>,
    },
}

/// Yields the messages of one topic (or, with `None`, counts every channel's messages).
pub(crate) struct McapCursor {
    map: Mmap,
    mode: Mode,
    sink: Sink,
    finished: bool,
    /// Set when the file was read without its summary (unfinished or damaged recording).
    pub recovered: bool,
}

impl McapCursor {
    pub fn open(path: &Path, topic: Option<&str>) -> Result<Self, BagError> {
        let map = map_file(path)?;
        if !map.starts_with(MAGIC) {
            return Err(BagError::new(
                path,
                BagErrorKind::Mcap("not an MCAP file (no MCAP magic at its start)".into()),
            ));
        }
        // A summary is only trusted when the file is complete (footer and end magic); a file
        // without one is read linearly, which recovers everything up to where it ends.
        let summary = match mcap::read::footer(&map) {
            Ok(_) => mcap::Summary::read(&map).ok().flatten(),
            Err(_) => None,
        };
        let mut channels = HashMap::new();
        let (mode, recovered) = match summary {
            Some(summary) if !summary.chunk_indexes.is_empty() => {
                for (id, channel) in &summary.channels {
                    channels.insert(
                        *id,
                        ChannelInfo {
                            topic: channel.topic.clone(),
                            message_type: channel
                                .schema
                                .as_ref()
                                .map(|schema| schema.name.clone())
                                .unwrap_or_default(),
                            encoding: channel.message_encoding.clone(),
                        },
                    );
                }
                // Without a topic filter (topic listing) nothing needs to be decompressed.
                let wanted = topic.unwrap_or("");
                let options = IndexedReaderOptions::new()
                    .include_topics([wanted.to_string()])
                    .with_record_length_limit(RECORD_LENGTH_LIMIT);
                let reader = IndexedReader::new_with_options(&summary, options)
                    .map_err(|err| BagError::new(path, BagErrorKind::Mcap(err.to_string())))?;
                let counts = summary
                    .stats
                    .as_ref()
                    .map(|stats| stats.channel_message_counts.clone())
                    .unwrap_or_default();
                return Ok(McapCursor {
                    map,
                    mode: Mode::Indexed(reader),
                    sink: Sink {
                        path: path.to_path_buf(),
                        topic: topic.map(str::to_string),
                        channels,
                        counts,
                        messages_read: 0,
                    },
                    finished: topic.is_none(),
                    recovered: false,
                });
            }
            Some(_) => (linear_mode(false), false),
            None => (linear_mode(true), true),
        };
        Ok(McapCursor {
            map,
            mode,
            sink: Sink {
                path: path.to_path_buf(),
                topic: topic.map(str::to_string),
                channels,
                counts: BTreeMap::new(),
                messages_read: 0,
            },
            finished: false,
            recovered,
        })
    }

    /// Topics with types and message counts. Reads the whole file when it has no summary.
    pub fn topics(path: &Path) -> Result<(Vec<(ChannelInfo, u64)>, bool), BagError> {
        let mut cursor = McapCursor::open(path, None)?;
        for item in cursor.by_ref() {
            item?;
        }
        let mut by_topic: BTreeMap<String, (ChannelInfo, u64)> = BTreeMap::new();
        for (id, info) in &cursor.sink.channels {
            let count = cursor.sink.counts.get(id).copied().unwrap_or(0);
            by_topic
                .entry(info.topic.clone())
                .and_modify(|(_, total)| *total += count)
                .or_insert((info.clone(), count));
        }
        Ok((by_topic.into_values().collect(), cursor.recovered))
    }

    fn fail(&mut self, kind: BagErrorKind) -> Option<Result<BagMessage, BagError>> {
        self.finished = true;
        Some(Err(BagError::new(&self.sink.path, kind)))
    }

    fn next_indexed(&mut self) -> Option<Result<BagMessage, BagError>> {
        loop {
            let Mode::Indexed(reader) = &mut self.mode else {
                return None;
            };
            match reader.next_event() {
                None => {
                    self.finished = true;
                    return None;
                }
                Some(Err(err)) => return self.fail(BagErrorKind::Mcap(err.to_string())),
                Some(Ok(IndexedReadEvent::ReadChunkRequest { offset, length })) => {
                    let start = usize::try_from(offset).unwrap_or(usize::MAX);
                    let Some(chunk) = start
                        .checked_add(length)
                        .and_then(|end| self.map.get(start..end))
                    else {
                        let size = self.map.len() as u64;
                        return self.fail(BagErrorKind::Mcap(format!(
                            "the index points at a chunk beyond the end of the file \
                             (offset {offset}, file size {size})"
                        )));
                    };
                    if let Err(err) = reader.insert_chunk_record_data(offset, chunk) {
                        return self
                            .fail(BagErrorKind::Mcap(format!("chunk at byte {offset}: {err}")));
                    }
                }
                Some(Ok(IndexedReadEvent::Message { header, data })) => {
                    if let Some(message) = self.sink.take(header.channel_id, header.log_time, data)
                    {
                        return Some(Ok(message));
                    }
                }
            }
        }
    }

    fn next_linear(&mut self) -> Option<Result<BagMessage, BagError>> {
        loop {
            let Mode::Linear {
                reader,
                fed,
                schemas,
            } = &mut self.mode
            else {
                return None;
            };
            match reader.next_event() {
                None => {
                    self.finished = true;
                    return None;
                }
                Some(Err(McapError::UnexpectedEof)) => {
                    let kind = BagErrorKind::TruncatedMcap {
                        offset: self.map.len() as u64,
                        messages_read: self.sink.messages_read,
                    };
                    return self.fail(kind);
                }
                Some(Err(err)) => {
                    let reason = format!("after byte {fed}: {err}", fed = *fed);
                    return self.fail(BagErrorKind::Mcap(reason));
                }
                Some(Ok(LinearReadEvent::ReadRequest(wanted))) => {
                    let available = &self.map[*fed..];
                    let n = wanted.min(available.len());
                    reader.insert(n).copy_from_slice(&available[..n]);
                    reader.notify_read(n);
                    *fed += n;
                }
                Some(Ok(LinearReadEvent::Record { opcode, data })) => {
                    let record = match mcap::parse_record(opcode, data) {
                        Ok(record) => record,
                        Err(err) => {
                            let reason = format!("record before byte {fed}: {err}", fed = *fed);
                            return self.fail(BagErrorKind::Mcap(reason));
                        }
                    };
                    match record {
                        Record::Schema { header, .. } => {
                            schemas.insert(header.id, header.name);
                        }
                        Record::Channel(channel) => {
                            let message_type =
                                schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                            self.sink.channels.insert(
                                channel.id,
                                ChannelInfo {
                                    topic: channel.topic,
                                    message_type,
                                    encoding: channel.message_encoding,
                                },
                            );
                        }
                        Record::Message { header, data } => {
                            if let Some(message) =
                                self.sink.take(header.channel_id, header.log_time, &data)
                            {
                                return Some(Ok(message));
                            }
                        }
                        _ => {}
                    }
                }
            }
        }
    }
}

/// Turns the records of the wanted topic into messages and counts every channel's.
struct Sink {
    path: PathBuf,
    topic: Option<String>,
    channels: HashMap<u16, ChannelInfo>,
    counts: BTreeMap<u16, u64>,
    messages_read: u64,
}

impl Sink {
    fn take(&mut self, channel_id: u16, log_time: u64, data: &[u8]) -> Option<BagMessage> {
        *self.counts.entry(channel_id).or_insert(0) += 1;
        let info = self.channels.get(&channel_id)?;
        if Some(info.topic.as_str()) != self.topic.as_deref() {
            return None;
        }
        self.messages_read += 1;
        Some(BagMessage {
            topic: info.topic.clone(),
            message_type: info.message_type.clone(),
            serialization_format: info.encoding.clone(),
            log_time_ns: log_time,
            data: data.to_vec(),
            path: self.path.clone(),
        })
    }
}

fn linear_mode(unfinished: bool) -> Mode {
    // An unfinished file has no end magic; a finished one without summary does.
    let options = LinearReaderOptions::default()
        .with_skip_end_magic(unfinished)
        .with_record_length_limit(RECORD_LENGTH_LIMIT);
    Mode::Linear {
        reader: LinearReader::new_with_options(options),
        fed: 0,
        schemas: HashMap::new(),
    }
}

impl Iterator for McapCursor {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.finished {
            return None;
        }
        match self.mode {
            Mode::Indexed(_) => self.next_indexed(),
            Mode::Linear { .. } => self.next_linear(),
        }
    }
}
