//! CDR as rosbag2 stores it: a 4-byte encapsulation header (representation id, options) then
//! the message in plain CDR, little or big endian as the header says.

use byteorder::{BigEndian, LittleEndian};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// Encapsulation header of little-endian plain CDR, the representation ROS 2 writes.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why serialized bytes are not a message of the expected type.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum CdrError {
    #[error("message of {0} bytes is shorter than the 4-byte CDR encapsulation header")]
    NoHeader(usize),
    #[error("unsupported CDR representation 0x{0:04x} (only plain CDR, 0x0000 and 0x0001, is used by ROS 2)")]
    Representation(u16),
    #[error("CDR payload does not decode: {0}")]
    Payload(String),
    #[error("cannot serialize: {0}")]
    Serialize(String),
}

/// Decodes a message with its encapsulation header, honouring the byte order it announces.
pub fn decode<T: DeserializeOwned>(data: &[u8]) -> Result<T, CdrError> {
    let (header, payload) = data
        .split_first_chunk::<4>()
        .ok_or(CdrError::NoHeader(data.len()))?;
    let representation = u16::from_be_bytes([header[0], header[1]]);
    let decoded = match representation {
        0x0000 => cdr_encoding::from_bytes::<T, BigEndian>(payload),
        0x0001 => cdr_encoding::from_bytes::<T, LittleEndian>(payload),
        other => return Err(CdrError::Representation(other)),
    };
    decoded
        .map(|(value, _consumed)| value)
        .map_err(|err| CdrError::Payload(err.to_string()))
}

/// Encodes a message as little-endian CDR with its encapsulation header.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let payload = cdr_encoding::to_vec::<T, LittleEndian>(value)
        .map_err(|err| CdrError::Serialize(err.to_string()))?;
    let mut data = Vec::with_capacity(payload.len() + 4);
    data.extend_from_slice(&CDR_LE_HEADER);
    data.extend_from_slice(&payload);
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Stamped {
        sec: i32,
        nanosec: u32,
        frame_id: String,
    }

    #[test]
    fn little_and_big_endian_decode_to_the_same_value() {
        // builtin_interfaces/Time + string, laid out by hand as rclpy serializes it.
        let little = [
            0, 1, 0, 0, 7, 0, 0, 0, 9, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0,
        ];
        let big = [
            0, 0, 0, 0, 0, 0, 0, 7, 0, 0, 0, 9, 0, 0, 0, 3, b'a', b'b', 0,
        ];
        let expected = Stamped {
            sec: 7,
            nanosec: 9,
            frame_id: "ab".into(),
        };
        assert_eq!(decode::<Stamped>(&little).unwrap(), expected);
        assert_eq!(decode::<Stamped>(&big).unwrap(), expected);
        assert_eq!(encode(&expected).unwrap(), little);
    }

    #[test]
    fn short_or_foreign_payloads_are_errors() {
        assert_eq!(decode::<Stamped>(&[0, 1]), Err(CdrError::NoHeader(2)));
        assert_eq!(
            decode::<Stamped>(&[0, 7, 0, 0, 1, 2, 3, 4]),
            Err(CdrError::Representation(7))
        );
        assert!(matches!(
            decode::<Stamped>(&[0, 1, 0, 0, 7, 0]),
            Err(CdrError::Payload(_))
        ));
    }
}
