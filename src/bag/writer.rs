//! Writing bags the way rosbag2 does (profile `ros2`, `ros2msg` schemas with dependent
//! definitions, `cdr`, `offered_qos_profiles` channel metadata, a `rosbag2` metadata record),
//! deterministically: the same messages give a byte-identical file.
//!
//! The metadata follows Jazzy's rosbag2 (metadata version 8). Humble's rosbag2 writes version
//! 5 and spells infinite QoS durations as 2147483647 s / 4294967295 ns; Humble's reader accepts
//! these files (it reads topics and types from the MCAP channels, not from this record).

use super::reader::ChannelInfo;
use super::{BagError, Compression};
use crate::msg::{self, RosMessage};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Target uncompressed chunk size: a few camera frames per chunk.
const CHUNK_SIZE: u64 = 4 * 1024 * 1024;

/// One channel of the bag being written, as the rosbag2 metadata record lists it.
struct ChannelState {
    topic: String,
    /// The schema name (the ROS type), empty for a channel without a schema.
    type_name: String,
    message_encoding: String,
    /// `offered_qos_profiles`, empty when the channel metadata has none.
    qos: String,
    /// `topic_type_hash` (Jazzy recorders store it), empty when unknown.
    type_hash: String,
    count: u64,
}

/// Writes one MCAP bag.
pub struct BagWriter {
    /// The bag's name (in errors and in the metadata record).
    path: PathBuf,
    /// Where the bytes go until `finish` renames them to `path` ([`BagWriter::create_atomic`]).
    partial: Option<PathBuf>,
    inner: mcap::Writer<BufWriter<File>>,
    compression: Compression,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<u16, ChannelState>,
    /// The channel [`BagWriter::write`] uses for a topic: the first one with that name.
    topics: BTreeMap<String, u16>,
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

/// `s` as a YAML scalar: as it is when it is a plain ROS name (topics, types), else quoted.
fn yaml_scalar(s: &str) -> String {
    let plain = s.starts_with(|c: char| c == '/' || c.is_ascii_alphabetic())
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/_~.-".contains(c));
    if plain { s.to_string() } else { yaml_quote(s) }
}

impl BagWriter {
    /// Creates (or truncates) `path` and writes the MCAP header.
    pub fn create(path: impl AsRef<Path>, compression: Compression) -> Result<Self, BagError> {
        Self::open(path.as_ref(), None, compression)
    }

    /// Like [`BagWriter::create`], but writes `PATH.partial` and renames it to `path` in
    /// [`BagWriter::finish`], so `path` only ever holds a whole bag.
    pub fn create_atomic(
        path: impl AsRef<Path>,
        compression: Compression,
    ) -> Result<Self, BagError> {
        let path = path.as_ref();
        let mut partial = path.as_os_str().to_owned();
        partial.push(".partial");
        Self::open(path, Some(PathBuf::from(partial)), compression)
    }

    fn open(
        path: &Path,
        partial: Option<PathBuf>,
        compression: Compression,
    ) -> Result<Self, BagError> {
        let path = path.to_path_buf();
        let file = File::create(partial.as_ref().unwrap_or(&path)).map_err(|source| {
            BagError::WriteIo {
                path: path.clone(),
                source,
            }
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
            partial,
            inner,
            compression,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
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
    /// type it was first written with; its first write adds a channel with rosbag2's QoS,
    /// unless [`BagWriter::add_channel`] or [`BagWriter::copy_channel`] added one.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: &str,
        msg: &M,
        log_time_ns: u64,
    ) -> Result<(), BagError> {
        let channel_id = match self.topics.get(topic) {
            Some(&id) => id,
            None => {
                let metadata =
                    BTreeMap::from([("offered_qos_profiles".to_string(), offered_qos(topic))]);
                self.add_channel::<M>(topic, &metadata)?
            }
        };
        let state = self
            .channels
            .get(&channel_id)
            .ok_or_else(|| BagError::MissingTopic {
                topic: topic.to_string(),
            })?;
        if state.type_name != M::TYPE_NAME || state.message_encoding != "cdr" {
            return Err(BagError::TopicTypeChanged {
                topic: topic.to_string(),
                first: state.type_name.clone(),
                now: M::TYPE_NAME,
            });
        }
        let sequence = state.count as u32;
        // Taken for the call and put back: the buffer is reused across messages.
        let mut buf = std::mem::take(&mut self.buf);
        let written = msg::encode_into(msg, &mut buf)
            .map_err(|source| BagError::Encode {
                topic: topic.to_string(),
                source,
            })
            .and_then(|()| self.write_raw(channel_id, sequence, log_time_ns, log_time_ns, &buf));
        self.buf = buf;
        written
    }

    /// Writes one message as another bag stores it, on a channel of
    /// [`BagWriter::copy_channel`]: its sequence number, times and bytes unchanged.
    pub fn write_raw(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.inner
            .write_to_known_channel(&header, data)
            .map_err(|source| BagError::Write {
                path: self.path.clone(),
                source,
            })?;
        self.counted(channel_id, log_time_ns);
        Ok(())
    }

    /// Counts a message written on `channel_id` for the metadata record.
    fn counted(&mut self, channel_id: u16, log_time_ns: u64) {
        if let Some(state) = self.channels.get_mut(&channel_id) {
            state.count += 1;
        }
        self.time_range = Some(match self.time_range {
            None => (log_time_ns, log_time_ns),
            Some((s, e)) => (s.min(log_time_ns), e.max(log_time_ns)),
        });
    }

    /// Adds a channel of `M` (its `ros2msg` schema, `cdr`) on `topic` with this channel
    /// metadata, for [`BagWriter::write`]; returns its id. A topic gets one such channel.
    pub fn add_channel<M: RosMessage>(
        &mut self,
        topic: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16, BagError> {
        if self.topics.contains_key(topic) {
            return Err(BagError::TopicExists {
                topic: topic.to_string(),
            });
        }
        let schema_id = match self.schemas.get(M::TYPE_NAME) {
            Some(id) => *id,
            None => {
                let text = msg::schema_text::<M>();
                // The same text as a copied schema gets that schema's id.
                let id = self
                    .inner
                    .add_schema(M::TYPE_NAME, "ros2msg", text.as_bytes())
                    .map_err(|e| self.mcap_err(e))?;
                self.schemas.insert(M::TYPE_NAME, id);
                id
            }
        };
        let channel_id = self
            .inner
            .add_channel(schema_id, topic, "cdr", metadata)
            .map_err(|e| self.mcap_err(e))?;
        self.register(channel_id, topic, M::TYPE_NAME, "cdr", metadata);
        Ok(channel_id)
    }

    /// Adds a channel exactly as another bag has it: its id, topic, message encoding,
    /// metadata and schema record (id, name, encoding, bytes), for [`BagWriter::write_raw`].
    pub fn copy_channel(&mut self, channel: &ChannelInfo) -> Result<(), BagError> {
        let schema_id = if channel.schema_id == 0 {
            0
        } else {
            self.inner
                .add_schema_with_id(
                    channel.schema_id,
                    &channel.schema_name,
                    &channel.schema_encoding,
                    &channel.schema_data,
                )
                .map_err(|e| self.mcap_err(e))?
        };
        self.inner
            .add_channel_with_id(
                channel.id,
                schema_id,
                &channel.topic,
                &channel.message_encoding,
                &channel.metadata,
            )
            .map_err(|e| self.mcap_err(e))?;
        self.register(
            channel.id,
            &channel.topic,
            &channel.schema_name,
            &channel.message_encoding,
            &channel.metadata,
        );
        Ok(())
    }

    fn register(
        &mut self,
        channel_id: u16,
        topic: &str,
        type_name: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) {
        let field = |key: &str| metadata.get(key).cloned().unwrap_or_default();
        self.channels.insert(
            channel_id,
            ChannelState {
                topic: topic.to_string(),
                type_name: type_name.to_string(),
                message_encoding: message_encoding.to_string(),
                qos: field("offered_qos_profiles"),
                type_hash: field("topic_type_hash"),
                count: 0,
            },
        );
        self.topics.entry(topic.to_string()).or_insert(channel_id);
    }

    /// rosbag2's `serialized_metadata` (the bag's metadata.yaml, version 8): one entry per
    /// channel, by topic name.
    fn rosbag2_metadata(&self) -> String {
        let (start, end) = self.time_range.unwrap_or((0, 0));
        let count: u64 = self.channels.values().map(|t| t.count).sum();
        let file = self
            .path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut channels: Vec<&ChannelState> = self.channels.values().collect();
        // Stable: channels of one topic stay in id order.
        channels.sort_by(|a, b| a.topic.cmp(&b.topic));
        let mut y = String::new();
        y.push_str("version: 8\nstorage_identifier: mcap\n");
        y.push_str(&format!("duration:\n  nanoseconds: {}\n", end - start));
        y.push_str(&format!(
            "starting_time:\n  nanoseconds_since_epoch: {start}\n"
        ));
        y.push_str(&format!("message_count: {count}\n"));
        if channels.is_empty() {
            y.push_str("topics_with_message_count:\n  []\n");
        } else {
            y.push_str("topics_with_message_count:\n");
            for t in channels {
                y.push_str(&format!(
                    "  - topic_metadata:\n      name: {}\n      type: {}\n      serialization_format: {}\n      offered_qos_profiles: {}\n      type_description_hash: {}\n    message_count: {}\n",
                    yaml_scalar(&t.topic),
                    yaml_scalar(&t.type_name),
                    yaml_scalar(&t.message_encoding),
                    yaml_quote(&t.qos),
                    yaml_quote(&t.type_hash),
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

    /// Removes the file being written (a run that failed leaves no half bag behind).
    pub fn abandon(self) {
        let file = self.partial.clone().unwrap_or_else(|| self.path.clone());
        drop(self);
        // Nothing more can be done about a file that cannot be removed.
        let _ = std::fs::remove_file(file);
    }

    /// Writes the `rosbag2` metadata record, the summary and the footer, flushes, and (for
    /// [`BagWriter::create_atomic`]) renames the file into place.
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
        let io = |source| BagError::WriteIo {
            path: self.path.clone(),
            source,
        };
        let mut w = self.inner.into_inner();
        std::io::Write::flush(&mut w).map_err(io)?;
        drop(w);
        match &self.partial {
            Some(partial) => std::fs::rename(partial, &self.path).map_err(io),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::BagReader;
    use crate::msg::std_msgs::StringMsg;
    use crate::msg::tf2_msgs::TFMessage;

    type TestResult = Result<(), Box<dyn std::error::Error>>;

    /// A message as stored: topic, log time, publish time, sequence, bytes.
    type Stored = (String, u64, u64, u32, Vec<u8>);

    fn stored(r: &BagReader) -> Result<Vec<Stored>, BagError> {
        r.messages(&[])?
            .map(|m| {
                m.map(|m| {
                    let topic = m.channel.topic.clone();
                    (
                        topic,
                        m.log_time,
                        m.publish_time,
                        m.sequence,
                        m.data().to_vec(),
                    )
                })
            })
            .collect()
    }

    /// The `serialized_metadata` of the bag's `rosbag2` metadata record.
    fn rosbag2_record(bytes: &[u8]) -> Result<String, Box<dyn std::error::Error>> {
        let summary = mcap::Summary::read(bytes)?.ok_or("no summary")?;
        let index = summary
            .metadata_indexes
            .iter()
            .find(|i| i.name == "rosbag2")
            .ok_or("no rosbag2 record")?;
        let record = mcap::read::metadata(bytes, index)?;
        Ok(record
            .metadata
            .get("serialized_metadata")
            .ok_or("no serialized_metadata")?
            .clone())
    }

    fn source_bag(path: &Path) -> Result<(), BagError> {
        let mut w = BagWriter::create(path, Compression::Zstd)?;
        for i in 0..5u64 {
            w.write(
                "/chatter",
                &StringMsg {
                    data: format!("m{i}"),
                },
                100 + i,
            )?;
            w.write("/tf", &TFMessage::default(), 100 + i)?;
        }
        w.finish()
    }

    #[test]
    fn a_copy_keeps_channels_schemas_and_messages_and_counts_them_in_the_metadata() -> TestResult {
        let dir = tempfile::tempdir()?;
        let (input, out) = (dir.path().join("in.mcap"), dir.path().join("out.mcap"));
        source_bag(&input)?;
        let a = BagReader::open(&input)?;
        let mut w = BagWriter::create_atomic(&out, Compression::Lz4)?;
        for c in a.channels().filter(|c| c.topic != "/tf") {
            w.copy_channel(c)?;
        }
        let qos = BTreeMap::from([("offered_qos_profiles".to_string(), "- depth: 1".to_string())]);
        w.add_channel::<TFMessage>("/tf_copy", &qos)?;
        for m in a.messages(&["/chatter"])? {
            let m = m?;
            // Sequence and publish time as given, not made up.
            let (seq, publish) = (m.sequence + 10, m.publish_time + 1);
            w.write_raw(m.channel.id, seq, m.log_time, publish, m.data())?;
            w.write("/tf_copy", &TFMessage::default(), m.log_time + 50)?;
        }
        assert!(dir.path().join("out.mcap.partial").exists());
        assert!(!out.exists());
        w.finish()?;
        assert!(!dir.path().join("out.mcap.partial").exists());

        let b = BagReader::open(&out)?;
        let chatter = a.channel("/chatter").ok_or("no /chatter")?;
        assert_eq!(b.channel("/chatter"), Some(chatter));
        assert!(std::str::from_utf8(&chatter.schema_data)?.contains("string data"));
        let tf = b.channel("/tf_copy").ok_or("no /tf_copy")?;
        assert_eq!(
            (tf.schema_name.as_str(), tf.metadata.clone()),
            (TFMessage::TYPE_NAME, qos)
        );
        let want: Vec<Stored> = stored(&a)?
            .into_iter()
            .filter(|m| m.0 == "/chatter")
            .map(|(t, log, publish, seq, data)| (t, log, publish + 1, seq + 10, data))
            .collect();
        let got: Vec<Stored> = stored(&b)?
            .into_iter()
            .filter(|m| m.0 == "/chatter")
            .collect();
        assert_eq!(got, want);
        let tf_seq: Vec<u32> = stored(&b)?
            .into_iter()
            .filter(|m| m.0 == "/tf_copy")
            .map(|m| m.3)
            .collect();
        assert_eq!(tf_seq, [0, 1, 2, 3, 4]);

        let meta = rosbag2_record(&std::fs::read(&out)?)?;
        assert!(meta.contains("message_count: 10\n"), "{meta}");
        assert!(meta.contains("duration:\n  nanoseconds: 54\n"), "{meta}");
        assert!(
            meta.contains("starting_time:\n  nanoseconds_since_epoch: 100\n"),
            "{meta}"
        );
        assert!(
            meta.contains("name: /chatter\n      type: std_msgs/msg/String\n"),
            "{meta}"
        );
        assert!(
            meta.contains("offered_qos_profiles: \"- depth: 1\"\n"),
            "{meta}"
        );
        assert!(meta.contains("    message_count: 5\n  - topic_metadata:\n      name: /tf_copy"));
        assert!(
            meta.contains("relative_file_paths:\n  - \"out.mcap\"\n"),
            "{meta}"
        );
        Ok(())
    }

    #[test]
    fn the_linear_scan_and_a_cut_off_file_give_the_same_schema_bytes() -> TestResult {
        let dir = tempfile::tempdir()?;
        let path = dir.path().join("in.mcap");
        source_bag(&path)?;
        let indexed = BagReader::open(&path)?;
        let linear = BagReader::open_linear(&path)?;
        let by_summary: Vec<_> = indexed.channels().collect();
        assert_eq!(by_summary, linear.channels().collect::<Vec<_>>());
        assert!(
            by_summary
                .iter()
                .all(|c| c.schema_id != 0 && !c.schema_data.is_empty())
        );
        let mut bytes = std::fs::read(&path)?;
        bytes.truncate(bytes.len() * 2 / 3);
        let cut = BagReader::from_bytes("cut.mcap", bytes)?;
        assert!(cut.recovery().is_some());
        assert_eq!(cut.channels().count(), 2);
        for c in cut.channels() {
            assert_eq!(Some(c), indexed.channel(&c.topic));
        }
        Ok(())
    }

    #[test]
    fn an_abandoned_copy_leaves_nothing_and_a_topic_gets_one_typed_channel() -> TestResult {
        let dir = tempfile::tempdir()?;
        let out = dir.path().join("out.mcap");
        let mut w = BagWriter::create_atomic(&out, Compression::None)?;
        w.add_channel::<StringMsg>("/a", &BTreeMap::new())?;
        let again = w.add_channel::<StringMsg>("/a", &BTreeMap::new());
        assert!(matches!(again, Err(BagError::TopicExists { .. })));
        let other = w.write("/a", &TFMessage::default(), 1);
        assert!(matches!(other, Err(BagError::TopicTypeChanged { .. })));
        let unknown = w.write_raw(9, 0, 1, 1, &[]);
        assert!(matches!(unknown, Err(BagError::Write { .. })));
        w.abandon();
        assert_eq!(std::fs::read_dir(dir.path())?.count(), 0);
        Ok(())
    }
}
