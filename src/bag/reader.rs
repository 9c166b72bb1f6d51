//! Reading bags: open a memory-mapped MCAP file through its summary (or, when the summary is
//! missing or the tail cut off, by a linear scan that keeps every intact message), then
//! stream messages of chosen topics in log-time order, decoded to `msg` structs.

use super::info::{BagInfo, Recovery, TopicInfo};
use super::records::{
    self, ChunkHead, Decompressor, MsgRef, Next, OP_CHANNEL, OP_CHUNK, OP_DATA_END, OP_FOOTER,
    OP_HEADER, OP_MESSAGE, OP_SCHEMA,
};
use super::{BagError, ChunkFault};
use crate::msg::{self, RosMessage};
use memmap2::Mmap;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A channel (one topic of one type) of the bag.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    /// `cdr` for ROS 2 bags.
    pub message_encoding: String,
    /// Schema name, e.g. `sensor_msgs/msg/Image` (empty when the channel has no schema).
    pub schema_name: String,
    /// `ros2msg` for ROS 2 bags.
    pub schema_encoding: String,
    /// The schema record's id: 0 when the channel has none, or when a cut-off file lost it.
    pub schema_id: u16,
    /// The schema record's bytes (for `ros2msg`, the message definition text).
    pub schema_data: Arc<[u8]>,
    /// Channel metadata (rosbag2: `offered_qos_profiles`, `topic_type_hash`).
    pub metadata: BTreeMap<String, String>,
}

impl ChannelInfo {
    /// Checks that this channel carries CDR-encoded `M`.
    pub fn check_type<M: RosMessage>(&self) -> Result<(), BagError> {
        if self.schema_name != M::TYPE_NAME {
            return Err(BagError::TypeMismatch {
                topic: self.topic.clone(),
                expected: M::TYPE_NAME,
                found: self.schema_name.clone(),
            });
        }
        if self.message_encoding != "cdr"
            || !matches!(self.schema_encoding.as_str(), "ros2msg" | "ros2idl")
        {
            return Err(BagError::Encoding {
                topic: self.topic.clone(),
                message_encoding: self.message_encoding.clone(),
                schema_encoding: self.schema_encoding.clone(),
            });
        }
        Ok(())
    }
}

/// Where the messages of one index entry are.
#[derive(Debug)]
enum Source {
    /// A chunk record starting at this byte of the file.
    Chunk { offset: usize },
    /// Message records outside chunks, payload ranges into the file.
    Loose(Arc<Vec<MsgRef>>),
    /// Records decompressed from a cut-off chunk during recovery.
    Salvaged(Arc<Vec<u8>>),
}

#[derive(Debug)]
struct Entry {
    start_time: u64,
    source: Source,
}

/// The bytes of a bag: a read-only map of the file, or a buffer already in memory.
#[derive(Debug)]
enum Storage {
    Map(Mmap),
    Bytes(Vec<u8>),
}

impl std::ops::Deref for Storage {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            Storage::Map(m) => m,
            Storage::Bytes(b) => b,
        }
    }
}

/// An open bag.
#[derive(Debug)]
pub struct BagReader {
    path: PathBuf,
    map: Arc<Storage>,
    profile: String,
    library: String,
    channels: BTreeMap<u16, ChannelInfo>,
    counts: BTreeMap<u16, u64>,
    start_ns: u64,
    end_ns: u64,
    chunk_compression: BTreeMap<String, u64>,
    entries: Vec<Entry>,
    recovery: Option<Recovery>,
}

#[allow(unsafe_code)]
fn map_file(path: &Path) -> Result<Mmap, BagError> {
    let open = |source| BagError::Open {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(open)?;
    // SAFETY: the map is read-only and private to this reader. Another process truncating or
    // rewriting the file while it is mapped could change bytes under us (or SIGBUS); that is
    // the accepted trade of memory-mapped reading (rosbag2 and the mcap tools do the same).
    // Every read goes through bounds-checked slices, so changed bytes give parse errors only.
    unsafe { Mmap::map(&file) }.map_err(open)
}

impl BagReader {
    /// Opens a bag: through its summary when it has a usable one, else by a linear scan.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::open_with(path.as_ref(), false)
    }

    /// Opens a bag by a linear scan even when its summary is intact (to check a summary
    /// against the data, or to recover a file whose summary is wrong).
    pub fn open_linear(path: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::open_with(path.as_ref(), true)
    }

    /// Reads a bag held in memory (`name` is used in messages only).
    pub fn from_bytes(name: impl Into<PathBuf>, data: Vec<u8>) -> Result<Self, BagError> {
        Self::open_storage(&name.into(), Storage::Bytes(data), false)
    }

    fn open_with(path: &Path, linear: bool) -> Result<Self, BagError> {
        Self::open_storage(path, Storage::Map(map_file(path)?), linear)
    }

    fn open_storage(path: &Path, map: Storage, linear: bool) -> Result<Self, BagError> {
        if map.is_empty() {
            return Err(BagError::Empty {
                path: path.to_path_buf(),
            });
        }
        if map.len() < mcap::MAGIC.len() || !map.starts_with(mcap::MAGIC) {
            return Err(BagError::BadMagic {
                path: path.to_path_buf(),
            });
        }
        let mut reader = Self {
            path: path.to_path_buf(),
            map: Arc::new(map),
            profile: String::new(),
            library: String::new(),
            channels: BTreeMap::new(),
            counts: BTreeMap::new(),
            start_ns: 0,
            end_ns: 0,
            chunk_compression: BTreeMap::new(),
            entries: Vec::new(),
            recovery: None,
        };
        let indexed = if linear {
            Err("a linear scan was asked for")
        } else {
            reader.load_summary()
        };
        if let Err(why) = indexed {
            reader.scan(why)?;
        }
        reader.entries.sort_by_key(|e| e.start_time);
        Ok(reader)
    }

    /// The file this reader has open.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The channels, by id.
    pub fn channels(&self) -> impl Iterator<Item = &ChannelInfo> {
        self.channels.values()
    }

    /// The first channel with this topic name, if any.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.values().find(|c| c.topic == topic)
    }

    /// What the linear scan recovered, when the bag was not read through its summary.
    pub fn recovery(&self) -> Option<&Recovery> {
        self.recovery.as_ref()
    }

    /// What `ros2 bag info` shows: topics, types, counts, time range, compression.
    pub fn info(&self) -> BagInfo {
        let mut topics: Vec<TopicInfo> = self
            .channels
            .values()
            .map(|c| TopicInfo {
                topic: c.topic.clone(),
                type_name: c.schema_name.clone(),
                serialization_format: c.message_encoding.clone(),
                count: self.counts.get(&c.id).copied().unwrap_or(0),
            })
            .collect();
        topics.sort_by(|a, b| (&a.topic, &a.type_name).cmp(&(&b.topic, &b.type_name)));
        let message_count = topics
            .iter()
            .map(|t| t.count)
            .fold(0u64, u64::saturating_add);
        BagInfo {
            path: self.path.display().to_string(),
            size_bytes: self.map.len() as u64,
            profile: self.profile.clone(),
            library: self.library.clone(),
            message_count,
            start_ns: self.start_ns,
            end_ns: self.end_ns,
            chunks_by_compression: self
                .chunk_compression
                .iter()
                .map(|(k, v)| {
                    (
                        if k.is_empty() {
                            "none".to_string()
                        } else {
                            k.clone()
                        },
                        *v,
                    )
                })
                .collect(),
            topics,
            recovery: self.recovery.clone(),
        }
    }

    /// Streams the messages of `topics` (all topics when empty) in log-time order (file order
    /// among equal times). A topic not in the bag is an error.
    pub fn messages(&self, topics: &[&str]) -> Result<MessageIter<'_>, BagError> {
        let mut wanted = vec![false; usize::from(u16::MAX) + 1];
        if topics.is_empty() {
            for id in self.channels.keys() {
                wanted[usize::from(*id)] = true;
            }
        }
        for topic in topics {
            let mut found = false;
            for c in self.channels.values().filter(|c| c.topic == *topic) {
                wanted[usize::from(c.id)] = true;
                found = true;
            }
            if !found {
                return Err(BagError::MissingTopic {
                    topic: topic.to_string(),
                });
            }
        }
        Ok(MessageIter {
            reader: self,
            wanted,
            next_entry: 0,
            active: Vec::new(),
            decompressor: Decompressor::new(),
            spare: Vec::new(),
            prefetch: Prefetch::start(self),
            load_order: 0,
        })
    }

    /// Streams one topic decoded as `M`, after checking its schema name and encodings.
    pub fn read<M: RosMessage>(
        &self,
        topic: &str,
    ) -> Result<impl Iterator<Item = Result<(u64, M), BagError>> + '_, BagError> {
        for c in self.channels.values().filter(|c| c.topic == topic) {
            c.check_type::<M>()?;
        }
        Ok(self
            .messages(&[topic])?
            .map(|m| m.and_then(|m| Ok((m.log_time, m.decode::<M>()?)))))
    }

    fn load_summary(&mut self) -> Result<(), &'static str> {
        check_summary_section(&self.map)?;
        let summary = match mcap::Summary::read(&self.map) {
            Ok(Some(s)) => s,
            Ok(None) => return Err("the file has no summary section"),
            Err(_) => return Err("the footer or summary is unreadable (file cut off?)"),
        };
        let Some(stats) = summary.stats.as_ref() else {
            return Err("the summary has no statistics record");
        };
        if summary.chunk_indexes.is_empty() && stats.message_count > 0 {
            return Err("the summary has no chunk index (messages outside chunks)");
        }
        let file_len = self.map.len() as u64;
        for ci in &summary.chunk_indexes {
            let in_file = ci
                .chunk_start_offset
                .checked_add(ci.chunk_length)
                .is_some_and(|end| end <= file_len);
            if !in_file {
                return Err("a chunk index points outside the file");
            }
        }
        if let Ok(header) = mcap_header(&self.map) {
            self.profile = header.0;
            self.library = header.1;
        }
        // One copy of each schema's bytes, shared by its channels.
        let mut schema_data: BTreeMap<u16, Arc<[u8]>> = BTreeMap::new();
        for (id, c) in &summary.channels {
            let (schema_name, schema_encoding, schema_id, data) = match &c.schema {
                Some(s) => (
                    s.name.clone(),
                    s.encoding.clone(),
                    s.id,
                    schema_data
                        .entry(s.id)
                        .or_insert_with(|| Arc::from(&*s.data))
                        .clone(),
                ),
                None => (String::new(), String::new(), 0, Arc::from(&[][..])),
            };
            self.channels.insert(
                *id,
                ChannelInfo {
                    id: *id,
                    topic: c.topic.clone(),
                    message_encoding: c.message_encoding.clone(),
                    schema_name,
                    schema_encoding,
                    schema_id,
                    schema_data: data,
                    metadata: c.metadata.clone(),
                },
            );
        }
        self.counts = stats.channel_message_counts.clone();
        if stats.message_count > 0 {
            self.start_ns = stats.message_start_time;
            self.end_ns = stats.message_end_time;
        }
        for ci in &summary.chunk_indexes {
            *self
                .chunk_compression
                .entry(ci.compression.clone())
                .or_default() += 1;
            self.entries.push(Entry {
                start_time: ci.message_start_time,
                // Checked against the file length above.
                source: Source::Chunk {
                    offset: ci.chunk_start_offset as usize,
                },
            });
        }
        Ok(())
    }

    /// Reads the file record by record from the start, keeping every intact message and
    /// what a cut-off chunk still gives, and stops at the first record that cannot be framed.
    fn scan(&mut self, why: &'static str) -> Result<(), BagError> {
        let mut scan = Scan::default();
        let mut decompressor = Decompressor::new();
        let mut buf = Vec::new();
        let mut pos = mcap::MAGIC.len();
        let mut intact_records = 0usize;
        // After the data-end record only the summary follows; its schema and channel records
        // still name channels that never got a message.
        let mut data_end: Option<usize> = None;
        let (stopped_at, stop_reason, clean) = loop {
            if let Some(end) = data_end {
                match records::next_record(&self.map, pos) {
                    Next::Record(rec) if rec.opcode != OP_FOOTER => {
                        if matches!(rec.opcode, OP_SCHEMA | OP_CHANNEL) {
                            scan.definition(rec.opcode, rec.body);
                        }
                        pos = rec.offset + 9 + rec.body.len();
                        continue;
                    }
                    _ => break (end as u64, "reached the data-end record", true),
                }
            }
            match records::next_record(&self.map, pos) {
                Next::End => break (pos as u64, "the file ends without a data-end record", false),
                Next::Truncated { opcode, body } => {
                    if opcode == Some(OP_CHUNK)
                        && let Some(head) = records::parse_chunk(body)
                    {
                        let data = records::salvage(&head);
                        let before = scan.total();
                        scan.walk_chunk(&data);
                        if scan.total() > before {
                            scan.salvaged_messages += scan.total() - before;
                            let start = scan.last_chunk_start.take().unwrap_or(head.start_time);
                            self.entries.push(Entry {
                                start_time: start,
                                source: Source::Salvaged(Arc::new(data)),
                            });
                        }
                    }
                    break (pos as u64, "a record runs past the end of the file", false);
                }
                Next::Record(rec) => {
                    intact_records += 1;
                    match rec.opcode {
                        OP_HEADER => {
                            if let Ok(mcap::records::Record::Header(h)) =
                                mcap::parse_record(rec.opcode, rec.body)
                            {
                                self.profile = h.profile;
                                self.library = h.library;
                            }
                        }
                        OP_SCHEMA | OP_CHANNEL => scan.definition(rec.opcode, rec.body),
                        OP_MESSAGE => {
                            if let Some(m) = records::parse_message(&rec) {
                                scan.count(&m);
                                scan.loose.push(m);
                            }
                        }
                        OP_CHUNK => match records::parse_chunk(rec.body) {
                            Some(head) => {
                                *self
                                    .chunk_compression
                                    .entry(head.compression.to_string())
                                    .or_default() += 1;
                                match decompressor.decompress(&head, &mut buf) {
                                    Ok(()) => {
                                        let before = scan.total();
                                        scan.walk_chunk(&buf);
                                        if scan.total() > before {
                                            let start = scan
                                                .last_chunk_start
                                                .take()
                                                .unwrap_or(head.start_time);
                                            self.entries.push(Entry {
                                                start_time: start,
                                                source: Source::Chunk { offset: rec.offset },
                                            });
                                        }
                                    }
                                    Err(fault) => scan.bad_chunks.push((rec.offset as u64, fault)),
                                }
                            }
                            None => scan.bad_chunks.push((rec.offset as u64, ChunkFault::Parse)),
                        },
                        OP_DATA_END => data_end = Some(pos),
                        OP_FOOTER => break (pos as u64, "reached the footer", true),
                        _ => {}
                    }
                    pos = rec.offset + 9 + rec.body.len();
                }
            }
        };
        if intact_records == 0 {
            return Err(BagError::NothingReadable {
                path: self.path.clone(),
                offset: stopped_at,
            });
        }
        if !scan.loose.is_empty() {
            let mut loose = std::mem::take(&mut scan.loose);
            loose.sort_by_key(|m| m.log_time);
            self.entries.push(Entry {
                start_time: loose[0].log_time,
                source: Source::Loose(Arc::new(loose)),
            });
        }
        self.channels = scan.resolve_channels();
        self.counts = scan
            .counts
            .iter()
            .filter(|(id, _)| self.channels.contains_key(id))
            .map(|(id, n)| (*id, *n))
            .collect();
        if let Some((s, e)) = scan.time_range {
            self.start_ns = s;
            self.end_ns = e;
        }
        self.recovery = Some(Recovery {
            reason: why.to_string(),
            messages_recovered: self.counts.values().fold(0, |a, b| a.saturating_add(*b)),
            salvaged_from_cut_chunk: scan.salvaged_messages,
            stopped_at_byte: stopped_at,
            stop_reason: stop_reason.to_string(),
            reached_data_end: clean,
            bad_chunks: scan
                .bad_chunks
                .iter()
                .map(|(o, f)| format!("byte {o}: {f}"))
                .collect(),
        });
        Ok(())
    }
}

/// Walks the summary section with the bounds-checked framing before the `mcap` crate reads
/// it: every record must lie whole between the footer's `summary_start` and the footer, and
/// none may be a chunk (the MCAP spec's summary is not chunked). mcap 0.26's summary reader
/// descends into a chunk it finds there and underflows on a record longer than the chunk
/// (found by the `bag_reader` fuzz target, `tests/fuzz/regressions/`); such a file is read by
/// the recovery scan instead.
fn check_summary_section(map: &[u8]) -> Result<(), &'static str> {
    const FOOTER_RECORD: usize = 1 + 8 + 20;
    let Some(footer_at) = map.len().checked_sub(mcap::MAGIC.len() + FOOTER_RECORD) else {
        return Err("the file is too short to hold a footer");
    };
    let footer = &map[footer_at..footer_at + FOOTER_RECORD];
    if footer[0] != OP_FOOTER {
        return Err("the footer or summary is unreadable (file cut off?)");
    }
    let summary_start = u64::from_le_bytes(footer[9..17].try_into().unwrap_or_default());
    if summary_start == 0 {
        return Ok(()); // no summary section: mcap reports `None`
    }
    let Some(mut pos) = usize::try_from(summary_start)
        .ok()
        .filter(|&p| p >= mcap::MAGIC.len() && p <= footer_at)
    else {
        return Err("the footer's summary offset points outside the file");
    };
    let section = &map[..footer_at];
    while pos < footer_at {
        match records::next_record(section, pos) {
            Next::Record(rec) if rec.opcode == OP_CHUNK => {
                return Err("the summary section holds a chunk");
            }
            Next::Record(rec) => pos = rec.offset + 9 + rec.body.len(),
            Next::End | Next::Truncated { .. } => {
                return Err("a summary record runs past the footer");
            }
        }
    }
    Ok(())
}

/// (profile, library) from the Header record that follows the magic.
fn mcap_header(map: &[u8]) -> Result<(String, String), ()> {
    match records::next_record(map, mcap::MAGIC.len()) {
        Next::Record(rec) if rec.opcode == OP_HEADER => {
            match mcap::parse_record(rec.opcode, rec.body) {
                Ok(mcap::records::Record::Header(h)) => Ok((h.profile, h.library)),
                _ => Err(()),
            }
        }
        _ => Err(()),
    }
}

/// State of a linear scan.
#[derive(Default)]
struct Scan {
    /// Schema records by id: name, encoding, bytes.
    schemas: BTreeMap<u16, (String, String, Arc<[u8]>)>,
    channels: BTreeMap<u16, mcap::records::Channel>,
    counts: BTreeMap<u16, u64>,
    time_range: Option<(u64, u64)>,
    loose: Vec<MsgRef>,
    bad_chunks: Vec<(u64, ChunkFault)>,
    salvaged_messages: u64,
    /// Earliest log time of the chunk just walked.
    last_chunk_start: Option<u64>,
}

impl Scan {
    fn total(&self) -> u64 {
        self.counts.values().fold(0, |a, b| a.saturating_add(*b))
    }

    fn count(&mut self, m: &MsgRef) {
        *self.counts.entry(m.channel_id).or_default() += 1;
        self.time_range = Some(match self.time_range {
            None => (m.log_time, m.log_time),
            Some((s, e)) => (s.min(m.log_time), e.max(m.log_time)),
        });
    }

    fn definition(&mut self, opcode: u8, body: &[u8]) {
        match mcap::parse_record(opcode, body) {
            Ok(mcap::records::Record::Schema { header, data }) => {
                self.schemas
                    .entry(header.id)
                    .or_insert_with(|| (header.name, header.encoding, Arc::from(&*data)));
            }
            Ok(mcap::records::Record::Channel(c)) => {
                self.channels.entry(c.id).or_insert(c);
            }
            _ => {}
        }
    }

    /// Registers the definitions and counts the messages of a decompressed chunk, up to the
    /// first record that cannot be framed or parsed.
    fn walk_chunk(&mut self, data: &[u8]) {
        let mut pos = 0;
        let mut first: Option<u64> = None;
        while let Next::Record(rec) = records::next_record(data, pos) {
            match rec.opcode {
                OP_SCHEMA | OP_CHANNEL => self.definition(rec.opcode, rec.body),
                OP_MESSAGE => match records::parse_message(&rec) {
                    Some(m) => {
                        self.count(&m);
                        first = Some(first.map_or(m.log_time, |f| f.min(m.log_time)));
                    }
                    None => break,
                },
                _ => {}
            }
            pos = rec.offset + 9 + rec.body.len();
        }
        self.last_chunk_start = first;
    }

    fn resolve_channels(&self) -> BTreeMap<u16, ChannelInfo> {
        self.channels
            .iter()
            .map(|(id, c)| {
                let (schema_name, schema_encoding, schema_id, schema_data) =
                    match self.schemas.get(&c.schema_id) {
                        Some((name, encoding, data)) => {
                            (name.clone(), encoding.clone(), c.schema_id, data.clone())
                        }
                        None => (String::new(), String::new(), 0, Arc::from(&[][..])),
                    };
                (
                    *id,
                    ChannelInfo {
                        id: *id,
                        topic: c.topic.clone(),
                        message_encoding: c.message_encoding.clone(),
                        schema_name,
                        schema_encoding,
                        schema_id,
                        schema_data,
                        metadata: c.metadata.clone(),
                    },
                )
            })
            .collect()
    }
}

/// The bytes a loaded index entry's messages point into.
enum Data<'a> {
    Mapped(&'a [u8]),
    Owned(Arc<Vec<u8>>),
}

struct Loaded<'a> {
    data: Data<'a>,
    msgs: Vec<MsgRef>,
    pos: usize,
    order: usize,
}

impl Loaded<'_> {
    fn peek(&self) -> Option<&MsgRef> {
        self.msgs.get(self.pos)
    }
}

/// A message's payload, borrowed from the file or shared with its decompressed chunk.
#[derive(Clone, Debug)]
pub enum Payload<'a> {
    Mapped(&'a [u8]),
    Shared {
        chunk: Arc<Vec<u8>>,
        start: usize,
        end: usize,
    },
}

/// One message as stored: channel, times and CDR payload.
#[derive(Clone, Debug)]
pub struct RawMessage<'a> {
    pub channel: &'a ChannelInfo,
    pub log_time: u64,
    pub publish_time: u64,
    pub sequence: u32,
    pub payload: Payload<'a>,
}

impl RawMessage<'_> {
    /// The CDR bytes (with their encapsulation header).
    pub fn data(&self) -> &[u8] {
        match &self.payload {
            Payload::Mapped(d) => d,
            Payload::Shared { chunk, start, end } => chunk.get(*start..*end).unwrap_or(&[]),
        }
    }

    /// Decodes as `M` after checking the channel's schema name and encodings.
    pub fn decode<M: RosMessage>(&self) -> Result<M, BagError> {
        self.channel.check_type::<M>()?;
        msg::decode::<M>(self.data()).map_err(|source| BagError::Decode {
            topic: self.channel.topic.clone(),
            log_time_ns: self.log_time,
            source,
        })
    }
}

/// Decompresses the compressed chunks of a bag on worker threads, a couple of chunks ahead of
/// the reader: zstd is the cost of reading, and chunks are independent. Worker `w` takes the
/// chunks `w, w + n, w + 2n, ...` and the reader takes results round-robin, so chunks still
/// arrive in entry order with no reordering buffer.
struct Prefetch {
    chunks: Vec<std::sync::mpsc::Receiver<Result<Vec<u8>, ChunkFault>>>,
    spares: Vec<std::sync::mpsc::SyncSender<Vec<u8>>>,
    turn: usize,
}

/// Most decompression workers (beyond four, reading is bound by memory, not zstd).
const MAX_DECOMPRESS_WORKERS: usize = 4;

/// The compressed chunk record at `offset`, as the reader sees it (None: not one).
fn compressed_chunk(map: &[u8], offset: usize) -> Option<ChunkHead<'_>> {
    match records::next_record(map, offset) {
        Next::Record(rec) if rec.opcode == OP_CHUNK => {
            records::parse_chunk(rec.body).filter(|h| !h.compression.is_empty())
        }
        _ => None,
    }
}

impl Prefetch {
    /// Workers (one per core, at most [`MAX_DECOMPRESS_WORKERS`]) for readers with several
    /// compressed chunks on a machine with two or more cores; `None` otherwise (the reader
    /// then decompresses inline).
    fn start(reader: &BagReader) -> Option<Self> {
        let offsets: Vec<usize> = reader
            .entries
            .iter()
            .filter_map(|e| match e.source {
                Source::Chunk { offset } => Some(offset),
                _ => None,
            })
            .filter(|o| compressed_chunk(&reader.map, *o).is_some())
            .collect();
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        if offsets.len() < 2 || cores < 2 {
            return None;
        }
        let workers = cores.min(MAX_DECOMPRESS_WORKERS).min(offsets.len());
        let mut chunks = Vec::with_capacity(workers);
        let mut spares = Vec::with_capacity(workers);
        for w in 0..workers {
            let (tx, rx) = std::sync::mpsc::sync_channel(2);
            let (spare_tx, spare_rx) = std::sync::mpsc::sync_channel::<Vec<u8>>(2);
            let mine: Vec<usize> = offsets.iter().copied().skip(w).step_by(workers).collect();
            let map = reader.map.clone();
            std::thread::Builder::new()
                .name(format!("bag-decompress-{w}"))
                .spawn(move || {
                    let mut dec = Decompressor::new();
                    for offset in mine {
                        let mut buf = spare_rx.try_recv().unwrap_or_default();
                        let result = match compressed_chunk(&map, offset) {
                            Some(head) => dec.decompress(&head, &mut buf).map(|()| buf),
                            None => Err(ChunkFault::Parse),
                        };
                        // The reader went away: stop.
                        if tx.send(result).is_err() {
                            return;
                        }
                    }
                })
                .ok()?;
            chunks.push(rx);
            spares.push(spare_tx);
        }
        Some(Self {
            chunks,
            spares,
            turn: 0,
        })
    }

    /// The next compressed chunk, decompressed; hands back a used buffer for reuse.
    fn next(&mut self, spare: Vec<u8>) -> Result<Vec<u8>, ChunkFault> {
        let w = self.turn % self.chunks.len();
        self.turn += 1;
        if spare.capacity() > 0 {
            let _ = self.spares[w].try_send(spare);
        }
        self.chunks[w].recv().unwrap_or(Err(ChunkFault::Decompress))
    }
}

/// Messages in log-time order: chunks are loaded lazily, merged by time with every chunk
/// that starts before the next message (chunks may overlap in time).
pub struct MessageIter<'a> {
    reader: &'a BagReader,
    wanted: Vec<bool>,
    next_entry: usize,
    active: Vec<Loaded<'a>>,
    decompressor: Decompressor,
    spare: Vec<u8>,
    prefetch: Option<Prefetch>,
    load_order: usize,
}

impl<'a> MessageIter<'a> {
    fn load(&mut self, entry: &'a Entry) -> Result<Option<Loaded<'a>>, BagError> {
        let map: &'a [u8] = &self.reader.map;
        let (data, mut msgs) = match &entry.source {
            Source::Loose(refs) => (
                Data::Mapped(map),
                refs.iter()
                    .filter(|m| self.wanted[usize::from(m.channel_id)])
                    .copied()
                    .collect(),
            ),
            Source::Salvaged(buf) => {
                let msgs = self.index(buf);
                (Data::Owned(buf.clone()), msgs)
            }
            Source::Chunk { offset } => {
                let offset = *offset;
                let fault = |reason| BagError::Chunk {
                    offset: offset as u64,
                    reason,
                };
                let head: ChunkHead<'a> = match records::next_record(map, offset) {
                    Next::Record(rec) if rec.opcode == OP_CHUNK => {
                        records::parse_chunk(rec.body).ok_or(fault(ChunkFault::Parse))?
                    }
                    Next::Record(_) => return Err(fault(ChunkFault::Parse)),
                    _ => return Err(fault(ChunkFault::Truncated)),
                };
                if head.compression.is_empty() {
                    if !head.complete() {
                        return Err(fault(ChunkFault::Truncated));
                    }
                    records::check_crc(head.uncompressed_crc, head.data).map_err(fault)?;
                    let msgs = self.index(head.data);
                    (Data::Mapped(head.data), msgs)
                } else {
                    let spare = std::mem::take(&mut self.spare);
                    let buf = match &mut self.prefetch {
                        Some(p) => p.next(spare),
                        None => {
                            let mut buf = spare;
                            self.decompressor.decompress(&head, &mut buf).map(|()| buf)
                        }
                    };
                    let buf = buf.map_err(fault)?;
                    let msgs = self.index(&buf);
                    (Data::Owned(Arc::new(buf)), msgs)
                }
            }
        };
        if msgs.is_empty() {
            return Ok(None);
        }
        msgs.sort_by_key(|m| m.log_time);
        self.load_order += 1;
        Ok(Some(Loaded {
            data,
            msgs,
            pos: 0,
            order: self.load_order,
        }))
    }

    /// The wanted messages of a decompressed chunk, in record order.
    fn index(&self, data: &[u8]) -> Vec<MsgRef> {
        let mut out = Vec::new();
        let mut pos = 0;
        while let Next::Record(rec) = records::next_record(data, pos) {
            if rec.opcode == OP_MESSAGE {
                match records::parse_message(&rec) {
                    Some(m) if self.wanted[usize::from(m.channel_id)] => out.push(m),
                    Some(_) => {}
                    None => break,
                }
            }
            pos = rec.offset + 9 + rec.body.len();
        }
        out
    }
}

impl<'a> Iterator for MessageIter<'a> {
    type Item = Result<RawMessage<'a>, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        // Drop exhausted chunks, keeping one buffer for the next decompression.
        let mut i = 0;
        while i < self.active.len() {
            if self.active[i].peek().is_none() {
                let done = self.active.swap_remove(i);
                if let Data::Owned(arc) = done.data
                    && let Ok(buf) = Arc::try_unwrap(arc)
                {
                    self.spare = buf;
                }
            } else {
                i += 1;
            }
        }
        let entries = &self.reader.entries;
        loop {
            let head_min = self
                .active
                .iter()
                .filter_map(|l| l.peek().map(|m| m.log_time))
                .min();
            let Some(entry) = entries.get(self.next_entry) else {
                break;
            };
            if head_min.is_some_and(|t| entry.start_time > t) {
                break;
            }
            self.next_entry += 1;
            match self.load(entry) {
                Ok(Some(l)) => self.active.push(l),
                Ok(None) => {}
                Err(e) => return Some(Err(e)),
            }
        }
        let best = self
            .active
            .iter()
            .enumerate()
            .filter_map(|(i, l)| l.peek().map(|m| (m.log_time, l.order, i)))
            .min()?;
        let l = &mut self.active[best.2];
        let m = l.msgs[l.pos];
        l.pos += 1;
        let payload = match &l.data {
            Data::Mapped(d) => Payload::Mapped(d.get(m.start..m.end).unwrap_or(&[])),
            Data::Owned(arc) => Payload::Shared {
                chunk: arc.clone(),
                start: m.start,
                end: m.end,
            },
        };
        let channel = match self.reader.channels.get(&m.channel_id) {
            Some(c) => c,
            // Messages of undeclared channels are not counted; skip them here too.
            None => return self.next(),
        };
        Some(Ok(RawMessage {
            channel,
            log_time: m.log_time,
            publish_time: m.publish_time,
            sequence: m.sequence,
            payload,
        }))
    }
}
