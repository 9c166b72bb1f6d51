//! What `dovsg bag info` prints: the content of a bag as `ros2 bag info` lists it, plus what a
//! recovery scan found when the bag had to be read without its summary.

use serde::Serialize;
use std::fmt;

/// One topic (channel) of a bag.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct TopicInfo {
    pub topic: String,
    /// ROS type, e.g. `sensor_msgs/msg/Image`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Message encoding (`cdr`).
    pub serialization_format: String,
    pub count: u64,
}

/// What a linear scan recovered from a bag read without (a usable) summary.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Recovery {
    /// Why the summary was not used.
    pub reason: String,
    /// Messages the scan found intact (all of them when `reached_data_end`).
    pub messages_recovered: u64,
    /// Of those, how many came out of a cut-off chunk.
    pub salvaged_from_cut_chunk: u64,
    /// Byte offset where the scan stopped.
    pub stopped_at_byte: u64,
    pub stop_reason: String,
    /// True when the data section ended properly (only the summary was missing).
    pub reached_data_end: bool,
    /// Chunks whose framing was intact but whose content was not (skipped).
    pub bad_chunks: Vec<String>,
}

/// The content of a bag.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct BagInfo {
    pub path: String,
    pub size_bytes: u64,
    pub profile: String,
    pub library: String,
    pub message_count: u64,
    /// Log time of the first and last message, ns since the epoch (0 when empty).
    pub start_ns: u64,
    pub end_ns: u64,
    /// Number of chunks per compression (`none`, `zstd`, `lz4`).
    pub chunks_by_compression: Vec<(String, u64)>,
    /// Sorted by topic name.
    pub topics: Vec<TopicInfo>,
    pub recovery: Option<Recovery>,
}

impl BagInfo {
    /// Duration between the first and last message, ns.
    pub fn duration_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.start_ns)
    }

    /// Messages on `topic` (0 when the bag does not have it).
    pub fn topic_count(&self, topic: &str) -> u64 {
        self.topics
            .iter()
            .find(|t| t.topic == topic)
            .map(|t| t.count)
            .unwrap_or(0)
    }
}

fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

fn size(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["B", "KiB", "MiB", "GiB"];
    let mut v = bytes as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}

impl fmt::Display for BagInfo {
    /// The layout of `ros2 bag info` (times as seconds since the epoch).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "Files:             {}", self.path)?;
        writeln!(f, "Bag size:          {}", size(self.size_bytes))?;
        writeln!(f, "Storage id:        mcap")?;
        writeln!(f, "Profile:           {}", self.profile)?;
        writeln!(f, "Duration:          {}s", seconds(self.duration_ns()))?;
        writeln!(f, "Start:             {}", seconds(self.start_ns))?;
        writeln!(f, "End:               {}", seconds(self.end_ns))?;
        writeln!(f, "Messages:          {}", self.message_count)?;
        let chunks: Vec<String> = self
            .chunks_by_compression
            .iter()
            .map(|(c, n)| format!("{c} ({n} chunks)"))
            .collect();
        writeln!(
            f,
            "Compression:       {}",
            if chunks.is_empty() {
                "no chunks".to_string()
            } else {
                chunks.join(", ")
            }
        )?;
        let mut first = true;
        for t in &self.topics {
            let label = if first {
                "Topic information: "
            } else {
                "                   "
            };
            first = false;
            writeln!(
                f,
                "{label}Topic: {} | Type: {} | Count: {} | Serialization Format: {}",
                t.topic, t.type_name, t.count, t.serialization_format
            )?;
        }
        if first {
            writeln!(f, "Topic information: ")?;
        }
        if let Some(r) = &self.recovery {
            writeln!(f, "Recovery:          {}", r.reason)?;
            writeln!(
                f,
                "                   recovered {} messages ({} from a cut-off chunk); stopped at byte {}: {}",
                r.messages_recovered, r.salvaged_from_cut_chunk, r.stopped_at_byte, r.stop_reason
            )?;
            for b in &r.bad_chunks {
                writeln!(f, "                   skipped chunk at {b}")?;
            }
        }
        Ok(())
    }
}
