//! Untyped topics: serialized CDR payloads published and received as bytes, for recording and
//! playing bags of any message type. A payload is the full CDR buffer as rosbag2 stores it:
//! the 4-byte encapsulation header (CDR_LE or CDR_BE) followed by the message.

use crate::node::RosNode;
use crate::{Result, RuntimeError};
use futures::StreamExt;
use ros2_client::{MessageTypeName, QosProfile};
use rustdds::RepresentationIdentifier;
use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter};

/// A serialized message: encapsulation header + CDR body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawMessage {
    pub payload: Vec<u8>,
}

/// A payload that cannot go on the wire as is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RawError {
    #[error("payload of {0} bytes is shorter than the 4-byte CDR encapsulation header")]
    Short(usize),
    #[error("encapsulation {0:02x?} is not little-endian CDR (only CDR_LE payloads can be republished)")]
    Encoding([u8; 2]),
    #[error("received encoding {0:?} is not CDR")]
    NotCdr(RepresentationIdentifier),
}

/// Passes payloads through RustDDS untouched (it adds and strips the encapsulation header).
pub struct RawAdapter;

#[derive(Clone)]
pub struct RawDecoder;

impl DeserializerAdapter<RawMessage> for RawAdapter {
    type Error = RawError;
    type Decoded = RawMessage;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[RepresentationIdentifier::CDR_LE, RepresentationIdentifier::CDR_BE]
    }

    fn transform_decoded(decoded: RawMessage) -> RawMessage {
        decoded
    }
}

impl DefaultDecoder<RawMessage> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl<'de> Decode<'de, RawMessage> for RawDecoder {
    type Error = RawError;

    fn decode_bytes(
        self,
        input: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> std::result::Result<RawMessage, RawError> {
        let header = if encoding == RepresentationIdentifier::CDR_LE {
            [0, 1, 0, 0]
        } else if encoding == RepresentationIdentifier::CDR_BE {
            [0, 0, 0, 0]
        } else {
            return Err(RawError::NotCdr(encoding));
        };
        let mut payload = Vec::with_capacity(4 + input.len());
        payload.extend_from_slice(&header);
        payload.extend_from_slice(input);
        Ok(RawMessage { payload })
    }
}

impl SerializerAdapter<RawMessage> for RawAdapter {
    type Error = RawError;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    fn to_bytes(value: &RawMessage) -> std::result::Result<rustdds::bytes::Bytes, RawError> {
        let p = &value.payload;
        if p.len() < 4 {
            return Err(RawError::Short(p.len()));
        }
        if p[..2] != [0, 1] {
            return Err(RawError::Encoding([p[0], p[1]]));
        }
        Ok(rustdds::bytes::Bytes::copy_from_slice(&p[4..]))
    }
}

/// `pkg/msg/Type` (or `pkg/Type`) → (pkg, Type).
fn split_type(ros_type: &str) -> Result<(String, String)> {
    let parts: Vec<&str> = ros_type.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", name] | [pkg, name] if !pkg.is_empty() && !name.is_empty() => {
            Ok((pkg.to_string(), name.to_string()))
        }
        _ => Err(RuntimeError::Name { name: ros_type.into(), reason: "expected a message type pkg/msg/Type".into() }),
    }
}

/// Publishes serialized payloads of one type on one topic.
pub struct RawPublisher {
    writer: rustdds::no_key::DataWriter<RawMessage, RawAdapter>,
    topic: String,
}

impl RawPublisher {
    pub fn topic(&self) -> &str {
        &self.topic
    }

    pub fn publish(&self, msg: RawMessage) -> Result<()> {
        self.writer.write(msg, None).map_err(|e| RuntimeError::Dds(format!("publish on {}: {e:?}", self.topic)))
    }

    /// Waits (up to `max`) until every matched reliable reader has acknowledged all samples.
    pub fn wait_for_acknowledgments(&self, max: std::time::Duration) -> bool {
        self.writer.wait_for_acknowledgments(max).unwrap_or(false)
    }
}

/// A received payload and its source timestamp (ns since the epoch, when the writer sent one).
#[derive(Debug, Clone)]
pub struct RawSample {
    pub message: RawMessage,
    pub source_time_ns: Option<u64>,
}

/// Receives serialized payloads of one type on one topic.
pub struct RawSubscription {
    reader: rustdds::no_key::SimpleDataReader<RawMessage, RawAdapter>,
    topic: String,
}

fn to_ns(t: rustdds::Timestamp) -> u64 {
    let ticks = t.to_ticks();
    (ticks >> 32) * 1_000_000_000 + (((ticks & 0xffff_ffff) * 1_000_000_000) >> 32)
}

impl RawSubscription {
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The samples as a stream (undecodable samples are logged and skipped).
    pub fn stream(&self) -> impl futures::Stream<Item = RawSample> + '_ {
        self.reader.as_async_stream().filter_map(|r| async move {
            match r {
                Ok(change) => {
                    let source_time_ns = change.source_timestamp().map(to_ns);
                    Some(RawSample { message: change.into_value(), source_time_ns })
                }
                Err(e) => {
                    tracing::warn!("dropped a sample: {e:?}");
                    None
                }
            }
        })
    }
}

impl RosNode {
    fn raw_topic(&self, topic: &str, ros_type: &str, qos: &QosProfile) -> Result<(rustdds::Topic, String)> {
        let (pkg, name) = split_type(ros_type)?;
        self.create_named_topic(topic, MessageTypeName::new(&pkg, &name), qos)
    }

    /// A publisher of serialized `ros_type` (`pkg/msg/Type`) payloads on `topic` (after remaps).
    pub fn raw_publisher(&mut self, topic: &str, ros_type: &str, qos: QosProfile) -> Result<RawPublisher> {
        let (t, resolved) = self.raw_topic(topic, ros_type, &qos)?;
        let dds_qos: rustdds::QosPolicies = (&qos).into();
        let dp = self.domain_participant();
        let publisher = dp.create_publisher(&dds_qos).map_err(|e| RuntimeError::Dds(format!("{e:?}")))?;
        let writer = publisher
            .create_datawriter_no_key::<RawMessage, RawAdapter>(&t, Some(dds_qos))
            .map_err(|e| RuntimeError::Dds(format!("cannot create publisher on {resolved}: {e:?}")))?;
        Ok(RawPublisher { writer, topic: resolved })
    }

    /// A subscription to serialized `ros_type` payloads on `topic` (after remaps).
    pub fn raw_subscription(&mut self, topic: &str, ros_type: &str, qos: QosProfile) -> Result<RawSubscription> {
        let (t, resolved) = self.raw_topic(topic, ros_type, &qos)?;
        let dds_qos: rustdds::QosPolicies = (&qos).into();
        let dp = self.domain_participant();
        let subscriber = dp.create_subscriber(&dds_qos).map_err(|e| RuntimeError::Dds(format!("{e:?}")))?;
        let reader = subscriber
            .create_simple_datareader_no_key::<RawMessage, RawAdapter>(&t, Some(dds_qos))
            .map_err(|e| RuntimeError::Dds(format!("cannot create subscription on {resolved}: {e:?}")))?;
        Ok(RawSubscription { reader, topic: resolved })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payload_framing() {
        let p = RawMessage { payload: vec![0, 1, 0, 0, 9, 8, 7] };
        assert_eq!(&RawAdapter::to_bytes(&p).unwrap()[..], &[9, 8, 7]);
        assert_eq!(RawAdapter::to_bytes(&RawMessage { payload: vec![0, 0, 0, 0, 1] }), Err(RawError::Encoding([0, 0])));
        assert_eq!(RawAdapter::to_bytes(&RawMessage { payload: vec![0, 1] }), Err(RawError::Short(2)));
        let back = RawDecoder.decode_bytes(&[9, 8, 7], RepresentationIdentifier::CDR_LE).unwrap();
        assert_eq!(back, p);
        assert!(split_type("sensor_msgs/msg/Image").is_ok() && split_type("Image").is_err());
    }
}
