//! ROS 2 bags as `ros2 bag record -s mcap` writes them: a reader (indexed, or a linear scan
//! that recovers what a cut-off file still holds), a writer with rosbag2's conventions, a tf
//! buffer, and the frame synchroniser that turns RGB-D + camera_info + tf into posed frames.

pub mod image;
pub mod info;
pub mod reader;
mod records;
pub mod seven_scenes;
pub mod sync;
pub mod tf;
pub mod writer;

pub use info::{BagInfo, Recovery, TopicInfo};
pub use reader::{BagReader, MessageIter, RawMessage};
pub use sync::{FrameDetections, FrameSync, RgbdFrame, SkipCounts, SkipReason, SyncStats};
pub use tf::TfBuffer;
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

impl Compression {
    /// The name MCAP chunk records carry (`""` for none).
    pub fn mcap_name(self) -> &'static str {
        match self {
            Compression::None => "",
            Compression::Zstd => "zstd",
            Compression::Lz4 => "lz4",
        }
    }
}

/// Why a bag could not be read or written, or a message in it not used. Variants about a
/// message name its topic.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {reason}")]
    Dataset { path: PathBuf, reason: String },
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
    #[error("image encoding `{encoding}` is not supported here (expected one of {expected})")]
    ImageEncoding {
        encoding: String,
        expected: &'static str,
    },
    #[error(
        "image {width}x{height} `{encoding}`: step {step} and data length {len} disagree (need step >= {min_step} and data = step x height = {expected})"
    )]
    ImageLayout {
        encoding: String,
        width: u32,
        height: u32,
        step: u32,
        len: usize,
        min_step: u64,
        expected: u64,
    },
    #[error("transform {parent} -> {child} at {stamp_ns} ns is not finite or not a rotation")]
    BadTransform {
        parent: String,
        child: String,
        stamp_ns: u64,
    },
    #[error("no transform {target} <- {source_frame} at {stamp_ns} ns: {reason}")]
    NoTransform {
        target: String,
        source_frame: String,
        stamp_ns: u64,
        reason: &'static str,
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
        first: &'static str,
        now: &'static str,
    },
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
