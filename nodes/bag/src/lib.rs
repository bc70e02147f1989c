//! sononav-bag: rosbag2-compatible MCAP bags.
//!
//! Writes files `ros2 bag` (rosbag2_storage_mcap) reads: profile `ros2`, message encoding
//! `cdr`, schema encoding `ros2msg` with rosbag2's concatenated definitions, the `rosbag2`
//! metadata record, `offered_qos_profiles` channel metadata, log/publish times in ns,
//! chunked and zstd-compressed. Reads such files (whoever wrote them) message by message,
//! delivering every intact message before any damage and reporting the damage.
//! Inputs/outputs: CDR payloads (with their 4-byte encapsulation header), topic names, ROS
//! type names (`pkg/msg/Type`), times in nanoseconds since the epoch.

use sononav_msgs::RosMessage;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("cannot open {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not a readable MCAP file: {reason}")]
    Format { path: String, reason: String },
    #[error("not a readable MCAP stream: {0}")]
    Stream(String),
    #[error("writing the bag: {0}")]
    Write(String),
    #[error("topic {0} was not added to the bag")]
    UnknownTopic(String),
    #[error("encoding a {type_name}: {reason}")]
    Encode { type_name: String, reason: String },
}

/// rosbag2's default offered QoS for a reliable, volatile, keep-last publisher (YAML).
pub fn qos_yaml(reliable: bool, depth: usize) -> String {
    format!(
        "- history: 1\n  depth: {depth}\n  reliability: {}\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false\n",
        if reliable { 1 } else { 2 }
    )
}

/// rosbag2's offered QoS of a latched (reliable, transient local, keep last 1) publisher.
pub fn qos_yaml_latched() -> String {
    qos_yaml(true, 1).replace("durability: 2", "durability: 1")
}

#[derive(Debug, Clone, Default)]
struct TopicStats {
    type_name: String,
    qos: String,
    count: u64,
}

/// Writes a rosbag2 MCAP file.
pub struct BagWriter<W: Write + Seek> {
    inner: mcap::Writer<W>,
    channels: BTreeMap<String, u16>,
    stats: BTreeMap<String, TopicStats>,
    sequence: u32,
    start_ns: Option<u64>,
    end_ns: u64,
    file_name: String,
}

impl BagWriter<BufWriter<std::fs::File>> {
    /// Creates `path` (chunked, zstd).
    pub fn create(path: &Path) -> Result<Self, BagError> {
        let f =
            std::fs::File::create(path).map_err(|source| BagError::Io { path: path.display().to_string(), source })?;
        let name = path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        Self::new(BufWriter::new(f), &name)
    }
}

impl<W: Write + Seek> BagWriter<W> {
    pub fn new(w: W, file_name: &str) -> Result<Self, BagError> {
        let inner = mcap::WriteOptions::new()
            .profile("ros2")
            .library("sononav")
            .compression(Some(mcap::Compression::Zstd))
            .create(w)
            .map_err(|e| BagError::Write(e.to_string()))?;
        Ok(BagWriter {
            inner,
            channels: BTreeMap::new(),
            stats: BTreeMap::new(),
            sequence: 0,
            start_ns: None,
            end_ns: 0,
            file_name: file_name.to_string(),
        })
    }

    /// Declares a topic with its ROS type name (`pkg/msg/Type`), rosbag2 schema text and
    /// offered QoS (YAML, as [`qos_yaml`] makes).
    pub fn add_topic(&mut self, topic: &str, type_name: &str, schema: &str, qos: &str) -> Result<(), BagError> {
        if self.channels.contains_key(topic) {
            return Ok(());
        }
        let schema_id = self
            .inner
            .add_schema(type_name, "ros2msg", schema.as_bytes())
            .map_err(|e| BagError::Write(e.to_string()))?;
        let meta = BTreeMap::from([("offered_qos_profiles".to_string(), qos.to_string())]);
        let id = self.inner.add_channel(schema_id, topic, "cdr", &meta).map_err(|e| BagError::Write(e.to_string()))?;
        self.channels.insert(topic.to_string(), id);
        self.stats.insert(topic.to_string(), TopicStats { type_name: type_name.into(), qos: qos.into(), count: 0 });
        Ok(())
    }

    /// Declares a topic of a known message type.
    pub fn add_topic_for<T: RosMessage>(&mut self, topic: &str, qos: &str) -> Result<(), BagError> {
        self.add_topic(topic, &T::type_name(), &T::schema_text(), qos)
    }

    /// Writes one CDR payload (with its encapsulation header).
    pub fn write_raw(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        publish_time_ns: u64,
        cdr: &[u8],
    ) -> Result<(), BagError> {
        let &channel_id = self.channels.get(topic).ok_or_else(|| BagError::UnknownTopic(topic.into()))?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.inner.write_to_known_channel(&header, cdr).map_err(|e| BagError::Write(e.to_string()))?;
        self.start_ns = Some(self.start_ns.map_or(log_time_ns, |s| s.min(log_time_ns)));
        self.end_ns = self.end_ns.max(log_time_ns);
        if let Some(s) = self.stats.get_mut(topic) {
            s.count += 1;
        }
        Ok(())
    }

    /// Encodes and writes a message (the topic must have been added).
    pub fn write<T: RosMessage>(&mut self, topic: &str, log_time_ns: u64, msg: &T) -> Result<(), BagError> {
        let cdr = sononav_msgs::encode(msg)
            .map_err(|e| BagError::Encode { type_name: T::type_name(), reason: e.to_string() })?;
        self.write_raw(topic, log_time_ns, log_time_ns, &cdr)
    }

    /// Writes the rosbag2 metadata record and the summary; the file is then complete.
    pub fn finish(mut self) -> Result<(), BagError> {
        let start = self.start_ns.unwrap_or(0);
        let duration = self.end_ns.saturating_sub(start);
        let total: u64 = self.stats.values().map(|s| s.count).sum();
        let mut topics = String::new();
        for (name, s) in &self.stats {
            let qos_indented: String = s.qos.lines().map(|l| format!("\n        {l}")).collect();
            topics.push_str(&format!(
                "  - topic_metadata:\n      name: {name}\n      type: {}\n      serialization_format: cdr\n      offered_qos_profiles: |{qos_indented}\n      type_description_hash: \"\"\n    message_count: {}\n",
                s.type_name, s.count
            ));
        }
        let yaml = format!(
            "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  duration:\n    nanoseconds: {duration}\n  starting_time:\n    nanoseconds_since_epoch: {start}\n  message_count: {total}\n  topics_with_message_count:\n{topics}  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    - {}\n  files:\n    - path: {}\n      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n        nanoseconds: {duration}\n      message_count: {total}\n  custom_data: ~\n  ros_distro: jazzy\n",
            self.file_name, self.file_name
        );
        let meta = mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: BTreeMap::from([("serialized_metadata".to_string(), yaml)]),
        };
        self.inner.write_metadata(&meta).map_err(|e| BagError::Write(e.to_string()))?;
        self.inner.finish().map_err(|e| BagError::Write(e.to_string()))?;
        Ok(())
    }
}

/// One message as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    pub topic: String,
    pub type_name: String,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    /// CDR payload with its encapsulation header.
    pub data: Vec<u8>,
}

impl BagMessage {
    /// Decodes the payload as `T`.
    pub fn decode<T: RosMessage>(&self) -> Result<T, sononav_msgs::CdrError> {
        sononav_msgs::decode(&self.data)
    }
}

/// Every intact message of a bag, in file order, and the damage that stopped reading, if any.
#[derive(Debug)]
pub struct ReadResult {
    pub messages: Vec<BagMessage>,
    pub damage: Option<String>,
    /// Schema texts by type name, as stored.
    pub schemas: BTreeMap<String, String>,
}

/// Reads `path` (a `.mcap` file, or a rosbag2 folder holding one).
pub fn read(path: &Path) -> Result<ReadResult, BagError> {
    let file = resolve_mcap(path)?;
    let p = file.display().to_string();
    let bytes = std::fs::read(&file).map_err(|source| BagError::Io { path: p.clone(), source })?;
    read_bytes(&bytes).map_err(|e| match e {
        BagError::Stream(reason) => BagError::Format { path: p, reason },
        e => e,
    })
}

/// A rosbag2 folder → the first `.mcap` inside; a file → itself.
pub fn resolve_mcap(path: &Path) -> Result<std::path::PathBuf, BagError> {
    if path.is_dir() {
        let mut found: Vec<_> = std::fs::read_dir(path)
            .map_err(|source| BagError::Io { path: path.display().to_string(), source })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        found.sort();
        return found.into_iter().next().ok_or_else(|| BagError::Format {
            path: path.display().to_string(),
            reason: "folder holds no .mcap file".into(),
        });
    }
    Ok(path.to_path_buf())
}

/// Reads a bag held in memory.
pub fn read_bytes(bytes: &[u8]) -> Result<ReadResult, BagError> {
    // Chunk CRCs are checked so that a damaged chunk is reported, never passed on as data.
    let stream = mcap::MessageStream::new_with_options(bytes, mcap::read::Options::ValidateChunkCrcs.into())
        .map_err(|e| BagError::Stream(e.to_string()))?;
    let mut messages = Vec::new();
    let mut schemas = BTreeMap::new();
    let mut damage = None;
    for m in stream {
        match m {
            Ok(m) => {
                let (type_name, schema) = match &m.channel.schema {
                    Some(s) => (s.name.clone(), Some(String::from_utf8_lossy(&s.data).to_string())),
                    None => (String::new(), None),
                };
                if let Some(text) = schema {
                    schemas.entry(type_name.clone()).or_insert(text);
                }
                messages.push(BagMessage {
                    topic: m.channel.topic.clone(),
                    type_name,
                    log_time_ns: m.log_time,
                    publish_time_ns: m.publish_time,
                    data: match m.data {
                        Cow::Borrowed(b) => b.to_vec(),
                        Cow::Owned(v) => v,
                    },
                });
            }
            Err(e) => {
                damage = Some(format!("after {} intact messages: {e}", messages.len()));
                break;
            }
        }
    }
    Ok(ReadResult { messages, damage, schemas })
}

/// Per-topic summary, like `ros2 bag info`.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    pub topic: String,
    pub type_name: String,
    pub count: u64,
    pub first_ns: u64,
    pub last_ns: u64,
}

impl TopicInfo {
    /// Mean message rate [Hz] over the topic's span (0 with fewer than 2 messages).
    pub fn frequency_hz(&self) -> f64 {
        if self.count < 2 || self.last_ns <= self.first_ns {
            return 0.0;
        }
        (self.count - 1) as f64 / ((self.last_ns - self.first_ns) as f64 * 1e-9)
    }
}

/// Topics, counts, times of a read bag.
pub fn summarize(r: &ReadResult) -> Vec<TopicInfo> {
    let mut by: BTreeMap<String, TopicInfo> = BTreeMap::new();
    for m in &r.messages {
        let e = by.entry(m.topic.clone()).or_insert(TopicInfo {
            topic: m.topic.clone(),
            type_name: m.type_name.clone(),
            count: 0,
            first_ns: u64::MAX,
            last_ns: 0,
        });
        e.count += 1;
        e.first_ns = e.first_ns.min(m.log_time_ns);
        e.last_ns = e.last_ns.max(m.log_time_ns);
    }
    by.into_values().collect()
}
