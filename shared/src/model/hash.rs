//! Content hashes: BLAKE3 over the canonical CBOR encoding of a value.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::validate::{Validate, ValidationError};

/// `blake3:<64 hex digits>` of a value's CBOR encoding (or of raw bytes: meshes, demo files).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ContentHash(String);

impl ContentHash {
    const PREFIX: &'static str = "blake3:";

    /// The hash of a finished streaming BLAKE3 hasher (large files).
    pub fn from_blake3(hash: blake3::Hash) -> Self {
        Self(format!("{}{}", Self::PREFIX, hash.to_hex()))
    }

    pub fn of_bytes(bytes: &[u8]) -> Self {
        Self(format!("{}{}", Self::PREFIX, blake3::hash(bytes).to_hex()))
    }

    /// Hash of the CBOR encoding of `value` (maps keep field order, so it is deterministic).
    pub fn of<T: Serialize>(value: &T) -> Self {
        let mut buf = Vec::new();
        // Writing into a Vec cannot fail for plain data records.
        if let Err(e) = ciborium::into_writer(value, &mut buf) {
            return Self(format!("{}unhashable:{e}", Self::PREFIX));
        }
        Self::of_bytes(&buf)
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The first 12 hex digits, for display and for names.
    pub fn short(&self) -> &str {
        let hex = self.0.strip_prefix(Self::PREFIX).unwrap_or(&self.0);
        &hex[..hex.len().min(12)]
    }
}

impl fmt::Display for ContentHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl Validate for ContentHash {
    fn validate(&self) -> Result<(), ValidationError> {
        let ok = self
            .0
            .strip_prefix(Self::PREFIX)
            .is_some_and(|hex| hex.len() == 64 && hex.bytes().all(|b| b.is_ascii_hexdigit()));
        if ok {
            Ok(())
        } else {
            Err(ValidationError::Invalid {
                field: "content_hash".into(),
                reason: "expected blake3:<64 hex digits>".into(),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_answer_and_validation() {
        // BLAKE3 of the empty input (reference test vector).
        let h = ContentHash::of_bytes(b"");
        assert_eq!(
            h.as_str(),
            "blake3:af1349b9f5f9a1a6a0404dea36dcc9499bcb25c9adc112b7cc9a93cae41f3262"
        );
        assert_eq!(h.short(), "af1349b9f5f9");
        assert!(h.validate().is_ok());
        assert!(ContentHash("blake3:xyz".into()).validate().is_err());
    }

    #[test]
    fn same_value_same_hash() {
        assert_eq!(ContentHash::of(&("a", 1.5)), ContentHash::of(&("a", 1.5)));
        assert_ne!(ContentHash::of(&("a", 1.5)), ContentHash::of(&("a", 1.25)));
    }
}
