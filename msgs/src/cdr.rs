//! CDR (XCDR1, plain) encoding with the 4-byte encapsulation header, as ROS 2 RMWs and
//! rosbag2 store it: `00 01 00 00` (little endian) then the body, aligned from the body start.

use byteorder::{BigEndian, LittleEndian};
use serde::{Serialize, de::DeserializeOwned};

/// Why a payload could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum CdrError {
    #[error("CDR payload is {0} bytes, shorter than the 4-byte encapsulation header")]
    TooShort(usize),
    #[error("unsupported CDR encapsulation {0:#06x} (only plain CDR_BE 0x0000 / CDR_LE 0x0001)")]
    Encapsulation(u16),
    #[error("malformed CDR body for {type_name}: {source}")]
    Body { type_name: &'static str, source: cdr_encoding::Error },
    #[error("{extra} unexpected bytes after a complete {type_name} (more than alignment padding: wrong type?)")]
    TrailingBytes { type_name: &'static str, extra: usize },
    #[error("cannot encode {type_name}: {source}")]
    Encode { type_name: &'static str, source: cdr_encoding::Error },
}

const CDR_BE: u16 = 0x0000;
const CDR_LE: u16 = 0x0001;

/// Encodes `msg` as little-endian CDR with the encapsulation header.
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, CdrError> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut out, msg)
        .map_err(|source| CdrError::Encode { type_name: std::any::type_name::<T>(), source })?;
    Ok(out)
}

/// Decodes a CDR payload (header + body), big or little endian. The options bytes of the
/// header are ignored and up to 3 bytes of trailing alignment padding are accepted.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CdrError> {
    let type_name = std::any::type_name::<T>();
    if bytes.len() < 4 {
        return Err(CdrError::TooShort(bytes.len()));
    }
    let rep = u16::from_be_bytes([bytes[0], bytes[1]]);
    let body = &bytes[4..];
    let (value, used) = match rep {
        CDR_LE => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        CDR_BE => cdr_encoding::from_bytes::<T, BigEndian>(body),
        other => return Err(CdrError::Encapsulation(other)),
    }
    .map_err(|source| CdrError::Body { type_name, source })?;
    let extra = body.len() - used.min(body.len());
    if extra > 3 {
        return Err(CdrError::TrailingBytes { type_name, extra });
    }
    Ok(value)
}
