//! Writing bags the way rosbag2 does (profile `ros2`, `ros2msg` schemas with dependent
//! definitions, `cdr`, `offered_qos_profiles` channel metadata, a `rosbag2` metadata record),
//! deterministically: the same messages give a byte-identical file.
//!
//! The metadata follows Jazzy's rosbag2 (metadata version 8). Humble's rosbag2 writes version
//! 5 and spells infinite QoS durations as 2147483647 s / 4294967295 ns; Humble's reader accepts
//! these files (it reads topics and types from the MCAP channels, not from this record).

use super::{BagError, Compression};
use crate::msg::{self, RosMessage};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Target uncompressed chunk size: a few camera frames per chunk.
const CHUNK_SIZE: u64 = 4 * 1024 * 1024;

struct TopicState {
    channel_id: u16,
    type_name: &'static str,
    count: u64,
    qos: String,
}

/// Writes one MCAP bag.
pub struct BagWriter {
    path: PathBuf,
    inner: mcap::Writer<BufWriter<File>>,
    compression: Compression,
    schemas: BTreeMap<&'static str, u16>,
    topics: BTreeMap<String, TopicState>,
    time_range: Option<(u64, u64)>,
    buf: Vec<u8>,
}

/// The QoS a rosbag2 recorder would store for a topic: reliable, volatile, except
/// `/tf_static` (transient local, as tf2 publishes it).
fn offered_qos(topic: &str) -> String {
    let durability = if topic == "/tf_static" { 1 } else { 2 };
    format!(
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: {durability}\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
    )
}

/// A YAML double-quoted scalar.
fn yaml_quote(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

impl BagWriter {
    /// Creates (or truncates) `path` and writes the MCAP header.
    pub fn create(path: impl AsRef<Path>, compression: Compression) -> Result<Self, BagError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| BagError::WriteIo {
            path: path.clone(),
            source,
        })?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("dovsg ", env!("CARGO_PKG_VERSION")))
            .compression(match compression {
                Compression::None => None,
                Compression::Zstd => Some(mcap::Compression::Zstd),
                Compression::Lz4 => Some(mcap::Compression::Lz4),
            })
            .chunk_size(Some(CHUNK_SIZE))
            // One thread: zstd's output then cannot depend on the machine's core count.
            .compression_threads(0);
        let inner = options
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|source| BagError::Write {
                path: path.clone(),
                source,
            })?;
        Ok(Self {
            path,
            inner,
            compression,
            schemas: BTreeMap::new(),
            topics: BTreeMap::new(),
            time_range: None,
            buf: Vec::new(),
        })
    }

    fn mcap_err(&self, source: mcap::McapError) -> BagError {
        BagError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Writes `msg` on `topic` at `log_time_ns` (publish time = log time). A topic keeps the
    /// type it was first written with.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        msg: &M,
        log_time_ns: u64,
    ) -> Result<(), BagError> {
        let channel_id = self.channel::<M>(topic)?;
        msg::encode_into(msg, &mut self.buf).map_err(|source| BagError::Encode {
            topic: topic.to_string(),
            source,
        })?;
        let state = self
            .topics
            .get_mut(topic)
            .ok_or_else(|| BagError::MissingTopic {
                topic: topic.to_string(),
            })?;
        let sequence = state.count as u32;
        state.count += 1;
        self.time_range = Some(match self.time_range {
            None => (log_time_ns, log_time_ns),
            Some((s, e)) => (s.min(log_time_ns), e.max(log_time_ns)),
        });
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.inner
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| BagError::Write {
                path: self.path.clone(),
                source,
            })
    }

    fn channel<M: RosMessage>(&mut self, topic: &str) -> Result<u16, BagError> {
        if let Some(t) = self.topics.get(topic) {
            if t.type_name != M::TYPE_NAME {
                return Err(BagError::TopicTypeChanged {
                    topic: topic.to_string(),
                    first: t.type_name,
                    now: M::TYPE_NAME,
                });
            }
            return Ok(t.channel_id);
        }
        let schema_id = match self.schemas.get(M::TYPE_NAME) {
            Some(id) => *id,
            None => {
                let text = msg::schema_text::<M>();
                let id = self
                    .inner
                    .add_schema(M::TYPE_NAME, "ros2msg", text.as_bytes())
                    .map_err(|e| self.mcap_err(e))?;
                self.schemas.insert(M::TYPE_NAME, id);
                id
            }
        };
        let qos = offered_qos(topic);
        let mut metadata = BTreeMap::new();
        metadata.insert("offered_qos_profiles".to_string(), qos.clone());
        let channel_id = self
            .inner
            .add_channel(schema_id, topic, "cdr", &metadata)
            .map_err(|e| self.mcap_err(e))?;
        self.topics.insert(
            topic.to_string(),
            TopicState {
                channel_id,
                type_name: M::TYPE_NAME,
                count: 0,
                qos,
            },
        );
        Ok(channel_id)
    }

    /// rosbag2's `serialized_metadata` (the bag's metadata.yaml, version 8).
    fn rosbag2_metadata(&self) -> String {
        let (start, end) = self.time_range.unwrap_or((0, 0));
        let count: u64 = self.topics.values().map(|t| t.count).sum();
        let file = self
            .path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut y = String::new();
        y.push_str("version: 8\nstorage_identifier: mcap\n");
        y.push_str(&format!("duration:\n  nanoseconds: {}\n", end - start));
        y.push_str(&format!(
            "starting_time:\n  nanoseconds_since_epoch: {start}\n"
        ));
        y.push_str(&format!("message_count: {count}\n"));
        if self.topics.is_empty() {
            y.push_str("topics_with_message_count:\n  []\n");
        } else {
            y.push_str("topics_with_message_count:\n");
            for (name, t) in &self.topics {
                y.push_str(&format!(
                    "  - topic_metadata:\n      name: {name}\n      type: {}\n      serialization_format: cdr\n      offered_qos_profiles: {}\n      type_description_hash: \"\"\n    message_count: {}\n",
                    t.type_name,
                    yaml_quote(&t.qos),
                    t.count
                ));
            }
        }
        y.push_str("compression_format: \"\"\ncompression_mode: \"\"\n");
        y.push_str(&format!(
            "relative_file_paths:\n  - {}\n",
            yaml_quote(&file)
        ));
        y.push_str(&format!(
            "files:\n  - path: {}\n    starting_time:\n      nanoseconds_since_epoch: {start}\n    duration:\n      nanoseconds: {}\n    message_count: {count}\n",
            yaml_quote(&file),
            end - start
        ));
        y.push_str("custom_data: ~\nros_distro: jazzy");
        y
    }

    /// The compression this writer uses.
    pub fn compression(&self) -> Compression {
        self.compression
    }

    /// Writes the `rosbag2` metadata record, the summary and the footer, and flushes.
    pub fn finish(mut self) -> Result<(), BagError> {
        let mut metadata = BTreeMap::new();
        metadata.insert("serialized_metadata".to_string(), self.rosbag2_metadata());
        self.inner
            .write_metadata(&mcap::records::Metadata {
                name: "rosbag2".to_string(),
                metadata,
            })
            .map_err(|e| self.mcap_err(e))?;
        self.inner.finish().map_err(|e| self.mcap_err(e))?;
        let path = self.path.clone();
        let mut w = self.inner.into_inner();
        std::io::Write::flush(&mut w).map_err(|source| BagError::WriteIo { path, source })
    }
}
