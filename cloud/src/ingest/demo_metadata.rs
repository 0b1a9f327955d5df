//! The `fmimic` metadata record of a demo (docs/FORMATS.md): task, objects with their shape
//! pieces, mask labels. Found through the summary section's metadata index (a seek, not a read
//! of the whole file); a file without a summary is scanned.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use mcap::records::Record;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use super::error::IngestError;
use super::mcap_stream::{McapEvent, McapStream};
use super::record_check::{self, check_record};

/// Largest metadata record read, bytes.
const MAX_METADATA_BYTES: u64 = 64 * 1024 * 1024;

/// The shape of one piece of an object, in the piece frame (MuJoCo's size conventions).
#[derive(Debug, Clone, PartialEq)]
pub enum PieceShape {
    Box {
        half_extents: Vector3<f64>,
    },
    Sphere {
        radius: f64,
    },
    /// Axis along z.
    Cylinder {
        radius: f64,
        half_height: f64,
    },
    /// Axis along z; `half_length` of the segment between the two sphere centres.
    Capsule {
        radius: f64,
        half_length: f64,
    },
    /// A convex mesh.
    Mesh {
        vertices: Vec<Point3<f64>>,
        faces: Vec<[usize; 3]>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct ObjectPiece {
    pub shape: PieceShape,
    pub object_from_piece: Isometry3<f64>,
    /// False for visual-only pieces (markers).
    pub collides: bool,
}

/// One object of the scene as the recording describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectDescription {
    pub name: String,
    pub mask_id: u16,
    /// `fixed`, `free`, `slide` or `hinge`.
    pub joint: String,
    pub parent: String,
    pub pieces: Vec<ObjectPiece>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct DemoMetadata {
    pub format_version: u32,
    pub task: Option<String>,
    pub task_text: Option<String>,
    pub variant: Option<String>,
    pub fps: Option<f64>,
    pub frames: Option<u64>,
    pub objects: Vec<ObjectDescription>,
    pub mask_labels: BTreeMap<u16, String>,
}

#[derive(Deserialize)]
struct RawObject {
    name: String,
    mask_id: u16,
    #[serde(default)]
    joint: String,
    #[serde(default)]
    parent: String,
    pieces: Vec<RawPiece>,
}

#[derive(Deserialize)]
struct RawPiece {
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    size: Vec<f64>,
    #[serde(default)]
    pos: Option<[f64; 3]>,
    #[serde(default)]
    quat: Option<[f64; 4]>,
    #[serde(default = "yes")]
    collides: bool,
    #[serde(default)]
    vertices: Vec<[f64; 3]>,
    #[serde(default)]
    faces: Vec<[usize; 3]>,
}

fn yes() -> bool {
    true
}

fn piece(raw: RawPiece) -> Result<ObjectPiece, String> {
    let size = |n: usize| -> Result<&[f64], String> {
        if raw.size.len() < n || raw.size[..n].iter().any(|v| !v.is_finite() || *v <= 0.0) {
            return Err(format!(
                "{} piece needs {n} positive sizes, got {:?}",
                raw.kind, raw.size
            ));
        }
        Ok(&raw.size[..n])
    };
    let shape = match raw.kind.as_str() {
        "box" => {
            let s = size(3)?;
            PieceShape::Box {
                half_extents: Vector3::new(s[0], s[1], s[2]),
            }
        }
        "sphere" => PieceShape::Sphere {
            radius: size(1)?[0],
        },
        "cylinder" => {
            let s = size(2)?;
            PieceShape::Cylinder {
                radius: s[0],
                half_height: s[1],
            }
        }
        "capsule" => {
            let s = size(2)?;
            PieceShape::Capsule {
                radius: s[0],
                half_length: s[1],
            }
        }
        "mesh" => {
            let n = raw.vertices.len();
            if n < 4 || raw.vertices.iter().flatten().any(|v| !v.is_finite()) {
                return Err(format!("mesh piece needs ≥ 4 finite vertices, got {n}"));
            }
            if let Some(f) = raw.faces.iter().find(|f| f.iter().any(|&i| i >= n)) {
                return Err(format!("mesh face {f:?} indexes past {n} vertices"));
            }
            if raw.faces.is_empty() {
                return Err("mesh piece has no faces".into());
            }
            PieceShape::Mesh {
                vertices: raw
                    .vertices
                    .iter()
                    .map(|v| Point3::new(v[0], v[1], v[2]))
                    .collect(),
                faces: raw.faces,
            }
        }
        other => return Err(format!("unknown piece type {other:?}")),
    };
    let pos = raw.pos.unwrap_or([0.0; 3]);
    let [w, x, y, z] = raw.quat.unwrap_or([1.0, 0.0, 0.0, 0.0]);
    let q = Quaternion::new(w, x, y, z);
    if !(pos.iter().all(|v| v.is_finite()) && q.norm().is_finite() && q.norm() > 1e-9) {
        return Err("non-finite piece pose".into());
    }
    Ok(ObjectPiece {
        shape,
        object_from_piece: Isometry3::from_parts(
            Translation3::new(pos[0], pos[1], pos[2]),
            UnitQuaternion::from_quaternion(q),
        ),
        collides: raw.collides,
    })
}

impl DemoMetadata {
    /// Parses the entries of the `fmimic` metadata record.
    pub fn from_entries(entries: &BTreeMap<String, String>) -> Result<Self, String> {
        let format_version: u32 = entries
            .get("format_version")
            .ok_or("no format_version")?
            .parse()
            .map_err(|e| format!("format_version: {e}"))?;
        if format_version != 1 {
            return Err(format!(
                "format_version {format_version}, this build reads 1"
            ));
        }
        let number = |k: &str| {
            entries
                .get(k)
                .map(|v| v.parse::<f64>().map_err(|e| format!("{k}: {e}")))
                .transpose()
        };
        let objects: Vec<RawObject> = match entries.get("objects") {
            Some(json) => serde_json::from_str(json).map_err(|e| format!("objects: {e}"))?,
            None => Vec::new(),
        };
        let objects = objects
            .into_iter()
            .map(|o| {
                let pieces = o
                    .pieces
                    .into_iter()
                    .map(piece)
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| format!("object {}: {e}", o.name))?;
                Ok(ObjectDescription {
                    name: o.name,
                    mask_id: o.mask_id,
                    joint: o.joint,
                    parent: o.parent,
                    pieces,
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
        let mask_labels = match entries.get("mask_labels") {
            Some(json) => parse_mask_labels(json)?,
            None => BTreeMap::new(),
        };
        Ok(Self {
            format_version,
            task: entries.get("task").cloned(),
            task_text: entries.get("task_text").cloned(),
            variant: entries.get("variant").cloned(),
            fps: number("fps")?,
            frames: number("frames")?.map(|f| f as u64),
            objects,
            mask_labels,
        })
    }
}

/// `{"labels": {"1": "table", …}}` (or the bare map) → id → name.
pub fn parse_mask_labels(json: &str) -> Result<BTreeMap<u16, String>, String> {
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|e| format!("mask labels: {e}"))?;
    let map = value
        .get("labels")
        .unwrap_or(&value)
        .as_object()
        .ok_or("mask labels: not a map")?;
    map.iter()
        .map(|(k, v)| {
            let id = k
                .parse::<u16>()
                .map_err(|_| format!("mask labels: id {k:?} is not a u16"))?;
            let name = v
                .as_str()
                .ok_or_else(|| format!("mask labels: name of {id} is not a string"))?;
            Ok((id, name.to_owned()))
        })
        .collect()
}

enum SummaryError {
    Io(std::io::Error),
    Corrupt(String),
}

impl From<std::io::Error> for SummaryError {
    fn from(e: std::io::Error) -> Self {
        SummaryError::Io(e)
    }
}

/// Length of the footer record (opcode, length, two offsets, CRC) and of the magic.
const FOOTER_BYTES: u64 = 1 + 8 + 20;
const MAGIC_BYTES: u64 = 8;
/// Opcodes of the footer and of a metadata index record.
const FOOTER: u8 = 0x02;
const METADATA_INDEX: u8 = 0x0D;
/// Longest metadata index record read (offset, length, name), bytes.
const MAX_INDEX_BYTES: u64 = 64 * 1024;

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

/// The (offset, length) of the metadata record `name` from the summary section's metadata
/// indexes: the footer gives the section, its records are walked header by header (seeking
/// past all others), every offset and length checked against the file. `None` without a
/// summary or an index of that name.
fn find_metadata_index(
    file: &mut File,
    size: u64,
    name: &str,
) -> Result<Option<(u64, u64)>, SummaryError> {
    if size < FOOTER_BYTES + MAGIC_BYTES + MAGIC_BYTES {
        return Ok(None);
    }
    let footer_start = size - MAGIC_BYTES - FOOTER_BYTES;
    let mut footer = [0u8; FOOTER_BYTES as usize];
    file.seek(SeekFrom::Start(footer_start))?;
    file.read_exact(&mut footer)?;
    if footer[0] != FOOTER || le_u64(&footer[1..]) != 20 {
        return Ok(None); // not a finished file: the caller scans it
    }
    let (summary_start, summary_offset_start) = (le_u64(&footer[9..]), le_u64(&footer[17..]));
    if summary_start == 0 {
        return Ok(None);
    }
    let end = if summary_offset_start == 0 {
        footer_start
    } else {
        summary_offset_start
    };
    if summary_start < MAGIC_BYTES || summary_start > end || end > footer_start {
        return Err(SummaryError::Corrupt(format!(
            "footer's summary section {summary_start}..{end} is outside the file"
        )));
    }
    let mut pos = summary_start;
    while pos < end {
        if end - pos < 9 {
            return Err(SummaryError::Corrupt(format!("record header at {pos} cut")));
        }
        let mut header = [0u8; 9];
        file.seek(SeekFrom::Start(pos))?;
        file.read_exact(&mut header)?;
        let len = le_u64(&header[1..]);
        let body_end = (pos + 9)
            .checked_add(len)
            .filter(|&e| e <= end)
            .ok_or_else(|| {
                SummaryError::Corrupt(format!(
                    "record at {pos} of {len} bytes runs past the summary"
                ))
            })?;
        if header[0] == METADATA_INDEX && len <= MAX_INDEX_BYTES {
            let mut body = vec![0u8; len as usize];
            file.read_exact(&mut body)?;
            if body.len() >= 20 {
                let n = u32::from_le_bytes([body[16], body[17], body[18], body[19]]) as usize;
                if body.get(20..20 + n) == Some(name.as_bytes()) {
                    return Ok(Some((le_u64(&body), le_u64(&body[8..]))));
                }
            }
        }
        pos = body_end;
    }
    Ok(None)
}

/// The entries of the metadata record called `name`, if the file has one.
pub fn read_metadata(
    path: &Path,
    name: &str,
) -> Result<Option<BTreeMap<String, String>>, IngestError> {
    let io = |source| IngestError::Io {
        path: path.to_owned(),
        source,
    };
    let corrupt = |reason: String| IngestError::Mcap {
        path: path.to_owned(),
        messages: 0,
        reason,
    };
    let mut file = File::open(path).map_err(io)?;
    let size = file.metadata().map_err(io)?.len();
    let Some(index) = find_metadata_index(&mut file, size, name).map_err(|e| match e {
        SummaryError::Io(source) => io(source),
        SummaryError::Corrupt(reason) => corrupt(format!("summary: {reason}")),
    })?
    else {
        // No summary section (or no index of the record): scan the file for it.
        for event in McapStream::open(path)? {
            if let McapEvent::Metadata { name: n, entries } = event?
                && n == name
            {
                return Ok(Some(entries));
            }
        }
        return Ok(None);
    };
    let (offset, length) = index;
    if !(9..=MAX_METADATA_BYTES).contains(&length) || offset.saturating_add(length) > size {
        return Err(corrupt(format!(
            "metadata index of {name:?} points outside the file"
        )));
    }
    file.seek(SeekFrom::Start(offset)).map_err(io)?;
    let mut buf = vec![0u8; length as usize];
    file.read_exact(&mut buf).map_err(io)?;
    if buf[0] != record_check::METADATA || le_u64(&buf[1..9]) != length - 9 {
        return Err(corrupt(format!(
            "metadata index of {name:?} points at another record"
        )));
    }
    check_record(buf[0], &buf[9..]).map_err(|e| corrupt(format!("metadata {name:?}: {e}")))?;
    match mcap::parse_record(buf[0], &buf[9..]) {
        Ok(Record::Metadata(m)) if m.name == name => Ok(Some(m.metadata)),
        Ok(_) => Err(corrupt(format!(
            "metadata index of {name:?} points at another record"
        ))),
        Err(e) => Err(corrupt(format!("metadata {name:?}: {e}"))),
    }
}

/// The parsed `fmimic` metadata record of a demo recording.
pub fn read_demo_metadata(path: &Path) -> Result<DemoMetadata, IngestError> {
    let metadata_error = |reason: String| IngestError::Metadata {
        path: path.to_owned(),
        reason,
    };
    let entries = read_metadata(path, "fmimic")?
        .ok_or_else(|| metadata_error("no fmimic metadata record".into()))?;
    DemoMetadata::from_entries(&entries).map_err(metadata_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(objects: &str) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("format_version".to_owned(), "1".to_owned()),
            ("task".to_owned(), "pick_up_cup".to_owned()),
            ("fps".to_owned(), "30".to_owned()),
            ("objects".to_owned(), objects.to_owned()),
            (
                "mask_labels".to_owned(),
                r#"{"labels": {"0": "background", "1": "cup"}}"#.to_owned(),
            ),
        ])
    }

    #[test]
    fn parses_pieces_and_labels() {
        let m = DemoMetadata::from_entries(&entries(
            r#"[{"name": "cup", "mask_id": 1, "joint": "free", "parent": "",
                 "pieces": [{"type": "cylinder", "size": [0.04, 0.05], "pos": [0, 0, 0.05], "quat": [1, 0, 0, 0]},
                            {"type": "box", "size": [0.01, 0.01, 0.01], "collides": false}]}]"#,
        ))
        .unwrap();
        assert_eq!(m.fps, Some(30.0));
        assert_eq!(m.mask_labels[&1], "cup");
        let cup = &m.objects[0];
        assert_eq!(cup.pieces.len(), 2);
        assert_eq!(
            cup.pieces[0].shape,
            PieceShape::Cylinder {
                radius: 0.04,
                half_height: 0.05
            }
        );
        assert!(!cup.pieces[1].collides);
    }

    #[test]
    fn bad_metadata_is_an_error_naming_what_is_wrong() {
        let cases = [
            (
                r#"[{"name": "x", "mask_id": 1, "pieces": [{"type": "torus", "size": [1]}]}]"#,
                "unknown piece type",
            ),
            (
                r#"[{"name": "x", "mask_id": 1, "pieces": [{"type": "box", "size": [0.1, -1, 0.1]}]}]"#,
                "positive sizes",
            ),
            (
                r#"[{"name": "x", "mask_id": 1, "pieces": [{"type": "mesh", "vertices": [[0,0,0],[1,0,0],[0,1,0],[0,0,1]], "faces": [[0,1,9]]}]}]"#,
                "indexes past",
            ),
            (r#"not json"#, "objects"),
        ];
        for (objects, expected) in cases {
            let e = DemoMetadata::from_entries(&entries(objects)).unwrap_err();
            assert!(e.contains(expected), "{e}");
        }
        let mut wrong = entries("[]");
        wrong.insert("format_version".into(), "7".into());
        assert!(
            DemoMetadata::from_entries(&wrong)
                .unwrap_err()
                .contains("format_version 7")
        );
        assert!(parse_mask_labels(r#"{"labels": {"x": "cup"}}"#).is_err());
    }
}
