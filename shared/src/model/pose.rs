//! Serde forms of poses: readable in JSON, packed little-endian bytes on the wire.
//!
//! A pose is `nalgebra::Isometry3<f64>`. In human-readable formats (JSON) it is
//! `{"translation": [x, y, z], "rotation_xyzw": [qx, qy, qz, qw]}`; in binary formats (CBOR on
//! the wire) it is 56 bytes: the seven `f64` values `[x, y, z, qx, qy, qz, qw]`, little-endian.
//! Python reads it as `numpy.frombuffer(b, "<f8")`.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::packed::{bytes_to_f64s, f64s_to_bytes};

/// Number of `f64` values of one packed pose.
pub const POSE_LEN: usize = 7;

/// `[x, y, z, qx, qy, qz, qw]` of a pose.
pub fn pose_to_array(pose: &Isometry3<f64>) -> [f64; POSE_LEN] {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

/// The pose of `[x, y, z, qx, qy, qz, qw]`. A quaternion off unit length by more than 1e-9 is
/// renormalised (one within is kept bit-exact, so encoding round-trips); a zero or non-finite
/// quaternion gives a NaN pose, which every `validate` refuses.
pub fn pose_from_array(a: &[f64; POSE_LEN]) -> Isometry3<f64> {
    let q = Quaternion::new(a[6], a[3], a[4], a[5]);
    let norm = q.norm();
    let rotation = if norm.is_finite() && (norm - 1.0).abs() <= 1e-9 {
        UnitQuaternion::new_unchecked(q)
    } else if norm.is_finite() && norm > 1e-12 {
        UnitQuaternion::new_unchecked(q / norm)
    } else {
        UnitQuaternion::new_unchecked(Quaternion::new(f64::NAN, f64::NAN, f64::NAN, f64::NAN))
    };
    Isometry3::from_parts(Translation3::new(a[0], a[1], a[2]), rotation)
}

/// True when every entry of the pose is finite.
pub fn pose_is_finite(pose: &Isometry3<f64>) -> bool {
    pose_to_array(pose).iter().all(|v| v.is_finite())
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ReadablePose {
    translation: [f64; 3],
    rotation_xyzw: [f64; 4],
}

/// `#[serde(with = "pose")]` for an `Isometry3<f64>` field.
pub fn serialize<S: Serializer>(pose: &Isometry3<f64>, s: S) -> Result<S::Ok, S::Error> {
    let a = pose_to_array(pose);
    if s.is_human_readable() {
        ReadablePose {
            translation: [a[0], a[1], a[2]],
            rotation_xyzw: [a[3], a[4], a[5], a[6]],
        }
        .serialize(s)
    } else {
        s.serialize_bytes(&f64s_to_bytes(&a))
    }
}

/// See [`serialize`].
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Isometry3<f64>, D::Error> {
    if d.is_human_readable() {
        let r = ReadablePose::deserialize(d)?;
        let t = r.translation;
        let q = r.rotation_xyzw;
        Ok(pose_from_array(&[t[0], t[1], t[2], q[0], q[1], q[2], q[3]]))
    } else {
        let bytes = serde_bytes_buf(d)?;
        let values = bytes_to_f64s(&bytes).map_err(D::Error::custom)?;
        let a: [f64; POSE_LEN] = values.try_into().map_err(|v: Vec<f64>| {
            D::Error::custom(format!("a pose has 7 values, found {}", v.len()))
        })?;
        Ok(pose_from_array(&a))
    }
}

/// Reads a byte string (borrowed or owned) from a binary deserializer.
pub(crate) fn serde_bytes_buf<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
    struct BytesVisitor;
    impl<'de> serde::de::Visitor<'de> for BytesVisitor {
        type Value = Vec<u8>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a byte string")
        }
        fn visit_bytes<E: serde::de::Error>(self, v: &[u8]) -> Result<Vec<u8>, E> {
            Ok(v.to_vec())
        }
        fn visit_byte_buf<E: serde::de::Error>(self, v: Vec<u8>) -> Result<Vec<u8>, E> {
            Ok(v)
        }
    }
    d.deserialize_byte_buf(BytesVisitor)
}

/// `#[serde(with = "pose::vec")]` for a `Vec<Isometry3<f64>>`: one packed array of 7·n values.
pub mod vec {
    use super::*;
    use crate::model::packed::PackedF64;

    pub fn serialize<S: Serializer>(poses: &[Isometry3<f64>], s: S) -> Result<S::Ok, S::Error> {
        let flat: Vec<f64> = poses.iter().flat_map(pose_to_array).collect();
        if s.is_human_readable() {
            let rows: Vec<[f64; POSE_LEN]> = poses.iter().map(pose_to_array).collect();
            rows.serialize(s)
        } else {
            PackedF64(flat).serialize(s)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Isometry3<f64>>, D::Error> {
        if d.is_human_readable() {
            let rows = Vec::<[f64; POSE_LEN]>::deserialize(d)?;
            Ok(rows.iter().map(pose_from_array).collect())
        } else {
            let flat = PackedF64::deserialize(d)?.0;
            if !flat.len().is_multiple_of(POSE_LEN) {
                return Err(D::Error::custom(format!(
                    "a pose array has 7·n values, found {}",
                    flat.len()
                )));
            }
            Ok(flat
                .chunks_exact(POSE_LEN)
                .map(|c| {
                    let mut a = [0.0; POSE_LEN];
                    a.copy_from_slice(c);
                    pose_from_array(&a)
                })
                .collect())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Holder {
        #[serde(with = "super")]
        pose: Isometry3<f64>,
        #[serde(with = "super::vec")]
        track: Vec<Isometry3<f64>>,
    }

    fn sample() -> Holder {
        let pose = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.3, 0.2, -0.1));
        Holder {
            pose,
            track: vec![pose, Isometry3::identity()],
        }
    }

    #[test]
    fn json_is_readable_and_round_trips() {
        let h = sample();
        let json = serde_json::to_string(&h).unwrap();
        assert!(json.contains("rotation_xyzw"));
        let back: Holder = serde_json::from_str(&json).unwrap();
        assert!((back.pose.translation.vector - h.pose.translation.vector).norm() < 1e-12);
        assert!(back.pose.rotation.angle_to(&h.pose.rotation) < 1e-12);
    }

    #[test]
    fn cbor_is_packed_bytes_and_round_trips() {
        let h = sample();
        let mut buf = Vec::new();
        ciborium::into_writer(&h, &mut buf).unwrap();
        let value: ciborium::Value = ciborium::from_reader(buf.as_slice()).unwrap();
        let map = value.as_map().unwrap();
        assert_eq!(map[0].1.as_bytes().map(Vec::len), Some(56));
        assert_eq!(map[1].1.as_bytes().map(Vec::len), Some(112));
        let back: Holder = ciborium::from_reader(buf.as_slice()).unwrap();
        assert_eq!(pose_to_array(&back.pose), pose_to_array(&h.pose));
    }

    #[test]
    fn zero_quaternion_gives_non_finite_pose() {
        let p = pose_from_array(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(!pose_is_finite(&p));
    }
}

/// `#[serde(with = "pose::option")]` for an `Option<Isometry3<f64>>`.
pub mod option {
    use super::*;

    #[derive(Serialize, Deserialize)]
    #[serde(transparent)]
    struct Wrapped(#[serde(with = "super")] Isometry3<f64>);

    pub fn serialize<S: Serializer>(
        pose: &Option<Isometry3<f64>>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        pose.map(Wrapped).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Option<Isometry3<f64>>, D::Error> {
        Ok(Option::<Wrapped>::deserialize(d)?.map(|w| w.0))
    }
}
