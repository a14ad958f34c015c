//! CDR encoding of messages as they travel over DDS and are stored in rosbag2
//! files: a 4-byte encapsulation header, then the little-endian CDR body.

use byteorder::{BigEndian, LittleEndian};
use serde::{de::DeserializeOwned, Serialize};

/// Encapsulation header of little-endian plain CDR (what rclpy writes).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why bytes could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    #[error("CDR data shorter than its 4-byte encapsulation header ({0} bytes)")]
    TooShort(usize),
    #[error("unsupported CDR encapsulation {0:#04x}{1:02x} (only plain CDR is supported)")]
    UnsupportedEncapsulation(u8, u8),
    #[error("CDR: {0}")]
    Encoding(#[from] cdr_encoding::Error),
}

/// Serializes `value` as rclpy's `serialize_message` does: header + little-endian CDR.
pub fn to_cdr_bytes<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(value)?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&CDR_LE_HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// Deserializes encapsulated CDR (either byte order, as the header says).
pub fn from_cdr_bytes<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CdrError> {
    if bytes.len() < 4 {
        return Err(CdrError::TooShort(bytes.len()));
    }
    let body = &bytes[4..];
    match (bytes[0], bytes[1]) {
        (0x00, 0x01) => Ok(cdr_encoding::from_bytes::<T, LittleEndian>(body)?.0),
        (0x00, 0x00) => Ok(cdr_encoding::from_bytes::<T, BigEndian>(body)?.0),
        (a, b) => Err(CdrError::UnsupportedEncapsulation(a, b)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interfaces::{Header, Time};

    #[test]
    fn header_round_trips_and_starts_with_encapsulation() {
        let h = Header {
            stamp: Time { sec: 7, nanosec: 9 },
            frame_id: "cam".into(),
        };
        let bytes = to_cdr_bytes(&h).unwrap();
        assert_eq!(&bytes[..4], &CDR_LE_HEADER);
        // sec, nanosec, string length 4 ("cam\0"), then the characters.
        assert_eq!(&bytes[4..16], &[7, 0, 0, 0, 9, 0, 0, 0, 4, 0, 0, 0]);
        assert_eq!(from_cdr_bytes::<Header>(&bytes).unwrap(), h);
    }

    #[test]
    fn short_or_foreign_data_is_an_error() {
        assert!(matches!(
            from_cdr_bytes::<Header>(&[0, 1]),
            Err(CdrError::TooShort(2))
        ));
        assert!(matches!(
            from_cdr_bytes::<Header>(&[0, 7, 0, 0, 1]),
            Err(CdrError::UnsupportedEncapsulation(0, 7))
        ));
        assert!(from_cdr_bytes::<Header>(&[0, 1, 0, 0, 1]).is_err());
    }
}
