//! Numeric arrays as packed little-endian bytes on the wire, plain lists in JSON.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A flat `f64` array: in binary formats one byte string of little-endian `f64`s
/// (`numpy.frombuffer(b, "<f8")` in Python), in JSON a list of numbers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PackedF64(pub Vec<f64>);

/// Little-endian bytes of the values.
pub fn f64s_to_bytes(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// The values of little-endian bytes; refuses a length that is not a multiple of 8.
pub fn bytes_to_f64s(bytes: &[u8]) -> Result<Vec<f64>, String> {
    if !bytes.len().is_multiple_of(8) {
        return Err(format!(
            "packed f64 array of {} bytes is not a multiple of 8",
            bytes.len()
        ));
    }
    Ok(bytes
        .chunks_exact(8)
        .map(|c| {
            let mut b = [0u8; 8];
            b.copy_from_slice(c);
            f64::from_le_bytes(b)
        })
        .collect())
}

impl Serialize for PackedF64 {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            self.0.serialize(s)
        } else {
            s.serialize_bytes(&f64s_to_bytes(&self.0))
        }
    }
}

impl<'de> Deserialize<'de> for PackedF64 {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        if d.is_human_readable() {
            Ok(Self(Vec::<f64>::deserialize(d)?))
        } else {
            let bytes = super::pose::serde_bytes_buf(d)?;
            bytes_to_f64s(&bytes).map(Self).map_err(D::Error::custom)
        }
    }
}

/// `#[serde(with = "packed::points")]` for `Vec<[f64; 3]>`: packed as 3·n values.
pub mod points {
    use super::*;

    pub fn serialize<S: Serializer>(points: &[[f64; 3]], s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            points.serialize(s)
        } else {
            PackedF64(points.iter().flatten().copied().collect()).serialize(s)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 3]>, D::Error> {
        if d.is_human_readable() {
            Vec::<[f64; 3]>::deserialize(d)
        } else {
            let flat = PackedF64::deserialize(d)?.0;
            if !flat.len().is_multiple_of(3) {
                return Err(D::Error::custom(format!(
                    "a point array has 3·n values, found {}",
                    flat.len()
                )));
            }
            Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_round_trips_in_both_forms() {
        let a = PackedF64(vec![1.5, -0.25, f64::MAX]);
        let json = serde_json::to_string(&a).unwrap();
        assert_eq!(
            json,
            format!("[1.5,-0.25,{}]", serde_json::to_string(&f64::MAX).unwrap())
        );
        let mut cbor = Vec::new();
        ciborium::into_writer(&a, &mut cbor).unwrap();
        assert_eq!(cbor.len(), 1 + 1 + 24); // byte-string header (major 2, 1-byte length) + 24 bytes
        let back: PackedF64 = ciborium::from_reader(cbor.as_slice()).unwrap();
        assert_eq!(back, a);
    }

    #[test]
    fn odd_length_is_refused() {
        assert!(bytes_to_f64s(&[0u8; 12]).is_err());
    }
}

/// `#[serde(with = "packed::bytes")]` for `Vec<u8>`: a CBOR byte string (not an int array).
pub mod bytes {
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(data: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(data)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        crate::model::pose::serde_bytes_buf(d)
    }
}
