//! ROS 2 bags as `ros2 bag record -s mcap` writes them: a reader (indexed, or a linear scan
//! that recovers what a cut-off file still holds), a writer with rosbag2's conventions, and
//! the bag as a frame source that pushes its messages into `input`'s frame assembler.

pub mod frames;
pub mod info;
pub mod reader;
mod records;
pub mod writer;

pub use frames::{BagFrames, FrameTopics, decode_input};
pub use info::{BagInfo, Recovery, TopicInfo};
pub use reader::{BagReader, ChannelInfo, MessageIter, RawMessage};
pub use writer::BagWriter;

use crate::msg::MsgError;
use std::path::PathBuf;

/// How the chunks of a written bag are compressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    None,
    Zstd,
    Lz4,
}

/// Why a bag could not be read or written, or a message in it not used. Variants about a
/// message name its topic.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("cannot open {path}: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is empty")]
    Empty { path: PathBuf },
    #[error("{path} is not an MCAP file (bad magic)")]
    BadMagic { path: PathBuf },
    #[error("{path}: not a single intact record after the header (stopped at byte {offset})")]
    NothingReadable { path: PathBuf, offset: u64 },
    #[error("chunk at byte {offset}: {reason}")]
    Chunk { offset: u64, reason: ChunkFault },
    #[error("topic {topic} is not in the bag")]
    MissingTopic { topic: String },
    #[error("topic {topic} has type {found}, expected {expected}")]
    TypeMismatch {
        topic: String,
        expected: &'static str,
        found: String,
    },
    #[error(
        "topic {topic}: message encoding `{message_encoding}` / schema encoding `{schema_encoding}`, expected `cdr` / `ros2msg`"
    )]
    Encoding {
        topic: String,
        message_encoding: String,
        schema_encoding: String,
    },
    #[error("topic {topic}, message at {log_time_ns} ns: {source}")]
    Decode {
        topic: String,
        log_time_ns: u64,
        source: MsgError,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("cannot write {path}: {source}")]
    WriteIo {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode a message for topic {topic}: {source}")]
    Encode { topic: String, source: MsgError },
    #[error("topic {topic} was first written with type {first}, now with {now}")]
    TopicTypeChanged {
        topic: String,
        first: String,
        now: &'static str,
    },
    #[error("topic {topic} already has a channel in the bag being written")]
    TopicExists { topic: String },
}

/// What is wrong with one chunk.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ChunkFault {
    #[error("the record runs past the end of the file")]
    Truncated,
    #[error("cannot parse the chunk record")]
    Parse,
    #[error("compression `{0}` is not supported")]
    Compression(String),
    #[error("declared size {0} bytes is too large")]
    TooLarge(u64),
    #[error("decompression failed")]
    Decompress,
    #[error("decompressed {actual} bytes, the header says {declared}")]
    SizeMismatch { declared: u64, actual: u64 },
    #[error("CRC mismatch (stored {stored:08x}, computed {computed:08x})")]
    Crc { stored: u32, computed: u32 },
    #[error("a record inside the chunk is malformed at chunk byte {0}")]
    Record(u64),
}
