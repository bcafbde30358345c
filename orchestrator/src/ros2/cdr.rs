//! The CDR bytes of a message exactly as the node's DDS writers send them: RustDDS's
//! `CDRSerializerAdapter` (little-endian, what ros2-client's publishers use) behind the
//! 4-byte encapsulation header. `trajectory.ros2.mcap` stores these bytes, so the bag
//! and the live topics have one encoder.

use ros2_client::dds::rustdds::no_key::SerializerAdapter;
use ros2_client::dds::rustdds::serialization::deserialize_from_cdr_with_rep_id;
use ros2_client::dds::rustdds::{CDRSerializerAdapter, RepresentationIdentifier, SerializedPayload};
use serde::Serialize;

#[derive(Debug, thiserror::Error)]
#[error("CDR encoding: {0}")]
pub struct CdrError(String);

/// The serialized payload of `msg`: encapsulation header (`CDR_LE`, options 0) and body.
pub fn encode<M: Serialize>(msg: &M) -> Result<Vec<u8>, CdrError> {
    let body = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::to_bytes(msg).map_err(|e| CdrError(e.to_string()))?;
    let payload =
        SerializedPayload::new_from_bytes(<CDRSerializerAdapter<M> as SerializerAdapter<M>>::output_encoding(), body);
    Ok(bytes_of(payload))
}

fn bytes_of(payload: SerializedPayload) -> Vec<u8> {
    ros2_client::dds::rustdds::bytes::Bytes::from(payload).to_vec()
}

/// Decode what [`encode`] wrote (the tests' round trip; a subscription's own reader
/// decodes on the wire).
pub fn decode<M: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<M, CdrError> {
    let (head, body) = bytes.split_at_checked(4).ok_or_else(|| CdrError("shorter than its header".into()))?;
    let rep = RepresentationIdentifier::from_bytes(&head[..2]).map_err(|e| CdrError(e.to_string()))?;
    deserialize_from_cdr_with_rep_id::<M>(body, rep).map(|(m, _)| m).map_err(|e| CdrError(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::msg::{Header, Point, Pose, PoseArray, Quaternion, Time};

    #[test]
    fn a_pose_array_round_trips_with_its_header_and_little_endian_layout() {
        let m = PoseArray {
            header: Header { stamp: Time { sec: 3, nanosec: 250 }, frame_id: "world".into() },
            poses: vec![Pose {
                position: Point { x: 1.5, y: -0.0, z: f64::MIN_POSITIVE },
                orientation: Quaternion::IDENTITY,
            }],
        };
        let bytes = encode(&m).unwrap_or_else(|e| panic!("{e}"));
        // Encapsulation CDR_LE, then sec, nanosec, the string (length with its NUL).
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(&bytes[4..12], &[3, 0, 0, 0, 250, 0, 0, 0]);
        assert_eq!(&bytes[12..16], &6u32.to_le_bytes());
        assert_eq!(&bytes[16..22], b"world\0");
        let back: PoseArray = decode(&bytes).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, m);
        assert_eq!(back.poses[0].position.y.to_bits(), (-0.0f64).to_bits());
        assert!(decode::<PoseArray>(&bytes[..3]).is_err());
    }
}
