//! The one wire codec: CBOR (RFC 8949) maps with field names, enums externally tagged with
//! snake_case names, numeric arrays as packed little-endian byte strings. Python reads it with
//! `cbor2`. Decoding bounds the input size and validates the message before returning it.

use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

use crate::validate::{Validate, ValidationError};

/// Largest message accepted on any key; bigger payloads are chunked (learn jobs) or passed by
/// reference.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

/// Why a message was refused.
#[derive(Debug, Error)]
pub enum ProtocolError {
    #[error("{message}: {len} bytes, at most {max} accepted")]
    TooLarge {
        message: &'static str,
        len: usize,
        max: usize,
    },
    #[error("{message}: undecodable CBOR ({reason})")]
    Decode {
        message: &'static str,
        reason: String,
    },
    #[error("{message}: {source}")]
    Invalid {
        message: &'static str,
        #[source]
        source: ValidationError,
    },
    #[error("{message}: could not encode ({reason})")]
    Encode {
        message: &'static str,
        reason: String,
    },
}

/// A message type of the protocol: decodable, validatable, with a name for errors and logs.
pub trait Message: Serialize + DeserializeOwned + Validate {
    const NAME: &'static str;
}

/// Encodes a message (after validating it: nothing invalid goes on the wire).
pub fn encode<M: Message>(message: &M) -> Result<Vec<u8>, ProtocolError> {
    message
        .validate()
        .map_err(|source| ProtocolError::Invalid {
            message: M::NAME,
            source,
        })?;
    let mut buf = Vec::new();
    ciborium::into_writer(message, &mut buf).map_err(|e| ProtocolError::Encode {
        message: M::NAME,
        reason: e.to_string(),
    })?;
    if buf.len() > MAX_MESSAGE_BYTES {
        return Err(ProtocolError::TooLarge {
            message: M::NAME,
            len: buf.len(),
            max: MAX_MESSAGE_BYTES,
        });
    }
    Ok(buf)
}

/// Decodes and validates a message; refuses oversized input, bad CBOR, unknown fields or enum
/// values, a wrong schema version, non-finite numbers and out-of-range sizes.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, ProtocolError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(ProtocolError::TooLarge {
            message: M::NAME,
            len: bytes.len(),
            max: MAX_MESSAGE_BYTES,
        });
    }
    // Recursion is bounded by ciborium (256 levels); lengths by the input itself.
    let message: M = ciborium::from_reader(bytes).map_err(|e| ProtocolError::Decode {
        message: M::NAME,
        reason: e.to_string(),
    })?;
    message
        .validate()
        .map_err(|source| ProtocolError::Invalid {
            message: M::NAME,
            source,
        })?;
    Ok(message)
}
