//! Demos sent to a learn job in chunks: a `LearnRequest` naming `DemoSource::Chunked` demos opens
//! an upload; each `LearnChunk` (on `<p>/learn/<job>/chunk`) is appended to its demo's staging
//! file in order — a chunk sent again (a retry) is acknowledged and not appended, one out of
//! order is refused — and hashed as it arrives. When every chunk of every demo is in, each file
//! is checked against its size and BLAKE3 hash, and the job runs on the staged files. A demo
//! that fails the check fails the job with an error naming the demo.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use fmimic_shared::model::ContentHash;
use fmimic_shared::protocol::{DemoSource, LearnChunk, LearnRequest};

/// One demo being received.
struct PartialDemo {
    name: String,
    path: PathBuf,
    file: Option<File>,
    total_bytes: u64,
    chunk_count: u32,
    expected: ContentHash,
    received_chunks: u32,
    received_bytes: u64,
    hasher: blake3::Hasher,
}

/// An open upload: the request, and its demos as they arrive.
pub(crate) struct Upload {
    pub request: LearnRequest,
    demos: Vec<PartialDemo>,
}

/// What a chunk did.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum ChunkOutcome {
    /// Appended (or a retry of one already in); the fraction of all bytes now received.
    Received { fraction: f64 },
    /// The last chunk: every demo is in and checked; the staged files in request order.
    Complete { paths: Vec<PathBuf> },
    /// A demo failed its size or hash check (the job fails with this).
    Corrupt { reason: String },
}

/// A demo name safe as a file name in the staging directory.
fn file_name(index: usize, name: &str) -> String {
    let clean: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{index:02}-{clean}")
}

impl Upload {
    /// Opens the staging files of a request's chunked demos under `dir/<job>`; the request's
    /// path demos are taken as they are.
    pub fn open(request: LearnRequest, dir: &Path) -> Result<Self, String> {
        let job_dir = dir.join(&request.job_id);
        std::fs::create_dir_all(&job_dir)
            .map_err(|e| format!("creating the upload directory {}: {e}", job_dir.display()))?;
        let mut demos = Vec::new();
        for (i, d) in request.demos.iter().enumerate() {
            if let DemoSource::Chunked {
                name,
                total_bytes,
                chunk_count,
                content_hash,
            } = d
            {
                let path = job_dir.join(file_name(i, name));
                let file =
                    File::create(&path).map_err(|e| format!("creating {}: {e}", path.display()))?;
                demos.push(PartialDemo {
                    name: name.clone(),
                    path,
                    file: Some(file),
                    total_bytes: *total_bytes,
                    chunk_count: *chunk_count,
                    expected: content_hash.clone(),
                    received_chunks: 0,
                    received_bytes: 0,
                    hasher: blake3::Hasher::new(),
                });
            }
        }
        Ok(Self { request, demos })
    }

    fn fraction(&self) -> f64 {
        let total: u64 = self.demos.iter().map(|d| d.total_bytes).sum();
        let got: u64 = self.demos.iter().map(|d| d.received_bytes).sum();
        got as f64 / total.max(1) as f64
    }

    /// Takes one chunk. `Err` refuses the chunk (the upload stays open for a correct one).
    pub fn take(&mut self, chunk: &LearnChunk) -> Result<ChunkOutcome, String> {
        let chunked = self.demos.len();
        let demo = self
            .demos
            .get_mut(chunk.demo_index as usize)
            .ok_or_else(|| {
                format!(
                    "chunk for demo {} of a job with {chunked} chunked demo(s)",
                    chunk.demo_index
                )
            })?;
        if chunk.chunk_index < demo.received_chunks {
            // A retry of a chunk already appended.
            return Ok(ChunkOutcome::Received {
                fraction: self.fraction(),
            });
        }
        if chunk.chunk_index > demo.received_chunks {
            return Err(format!(
                "demo {} ({}): chunk {} out of order, expected chunk {}",
                chunk.demo_index, demo.name, chunk.chunk_index, demo.received_chunks
            ));
        }
        if chunk.chunk_index >= demo.chunk_count {
            return Err(format!(
                "demo {} ({}): chunk {} beyond its {} chunks",
                chunk.demo_index, demo.name, chunk.chunk_index, demo.chunk_count
            ));
        }
        let after = demo.received_bytes + chunk.data.len() as u64;
        if after > demo.total_bytes {
            return Err(format!(
                "demo {} ({}): chunk {} brings it to {after} bytes, over the announced {}",
                chunk.demo_index, demo.name, chunk.chunk_index, demo.total_bytes
            ));
        }
        let file = demo
            .file
            .as_mut()
            .ok_or_else(|| format!("demo {} ({}) is complete", chunk.demo_index, demo.name))?;
        file.write_all(&chunk.data)
            .map_err(|e| format!("writing {}: {e}", demo.path.display()))?;
        demo.hasher.update(&chunk.data);
        demo.received_chunks += 1;
        demo.received_bytes = after;
        if demo.received_chunks == demo.chunk_count {
            if let Some(mut f) = demo.file.take() {
                f.flush()
                    .and_then(|()| f.sync_all())
                    .map_err(|e| format!("writing {}: {e}", demo.path.display()))?;
            }
            if demo.received_bytes != demo.total_bytes {
                return Ok(ChunkOutcome::Corrupt {
                    reason: format!(
                        "demo {} ({}): {} bytes in {} chunks, {} announced",
                        chunk.demo_index,
                        demo.name,
                        demo.received_bytes,
                        demo.chunk_count,
                        demo.total_bytes
                    ),
                });
            }
            let got = ContentHash::from_blake3(demo.hasher.finalize());
            if got != demo.expected {
                return Ok(ChunkOutcome::Corrupt {
                    reason: format!(
                        "demo {} ({}): content hash {got} differs from the announced {}",
                        chunk.demo_index, demo.name, demo.expected
                    ),
                });
            }
        }
        if self.demos.iter().all(|d| d.file.is_none()) {
            return Ok(ChunkOutcome::Complete {
                paths: self.paths(),
            });
        }
        Ok(ChunkOutcome::Received {
            fraction: self.fraction(),
        })
    }

    /// The demos in request order: the given paths, and the staged files of chunked ones.
    fn paths(&self) -> Vec<PathBuf> {
        let mut staged = self.demos.iter();
        self.request
            .demos
            .iter()
            .filter_map(|d| match d {
                DemoSource::Path { path } => Some(PathBuf::from(path)),
                DemoSource::Chunked { .. } => staged.next().map(|s| s.path.clone()),
            })
            .collect()
    }
}

/// Open uploads by job id.
pub(crate) type Uploads = std::sync::Arc<std::sync::Mutex<BTreeMap<String, Upload>>>;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use fmimic_shared::validate::SCHEMA_VERSION;

    fn request(data: &[u8], chunk: usize) -> LearnRequest {
        LearnRequest {
            schema_version: SCHEMA_VERSION,
            job_id: "j1".into(),
            task_text: None,
            demos: vec![DemoSource::Chunked {
                name: "demo.mcap".into(),
                total_bytes: data.len() as u64,
                chunk_count: data.len().div_ceil(chunk) as u32,
                content_hash: ContentHash::of_bytes(data),
            }],
        }
    }

    fn chunk(i: u32, data: &[u8]) -> LearnChunk {
        LearnChunk {
            schema_version: SCHEMA_VERSION,
            job_id: "j1".into(),
            demo_index: 0,
            chunk_index: i,
            data: data.to_vec(),
        }
    }

    fn dir(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("fmimic-upload-{name}-{}", std::process::id()))
    }

    #[test]
    fn chunks_in_order_with_a_retry_make_the_file() {
        let data: Vec<u8> = (0..2500u32).map(|i| (i * 7 % 251) as u8).collect();
        let d = dir("ok");
        let mut up = Upload::open(request(&data, 1000), &d).unwrap();
        let parts: Vec<&[u8]> = data.chunks(1000).collect();
        assert!(matches!(
            up.take(&chunk(0, parts[0])).unwrap(),
            ChunkOutcome::Received { .. }
        ));
        // A retry of chunk 0 is acknowledged, not appended; chunk 2 before 1 is refused.
        assert!(matches!(
            up.take(&chunk(0, parts[0])).unwrap(),
            ChunkOutcome::Received { .. }
        ));
        assert!(
            up.take(&chunk(2, parts[2]))
                .unwrap_err()
                .contains("out of order")
        );
        up.take(&chunk(1, parts[1])).unwrap();
        let ChunkOutcome::Complete { paths } = up.take(&chunk(2, parts[2])).unwrap() else {
            panic!("the last chunk completes the upload");
        };
        assert_eq!(std::fs::read(&paths[0]).unwrap(), data);
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_changed_byte_or_too_many_bytes_is_caught() {
        let data = vec![5u8; 1500];
        let d = dir("bad");
        let mut up = Upload::open(request(&data, 1000), &d).unwrap();
        up.take(&chunk(0, &data[..1000])).unwrap();
        let mut last = data[1000..].to_vec();
        last[3] ^= 1;
        match up.take(&chunk(1, &last)).unwrap() {
            ChunkOutcome::Corrupt { reason } => {
                assert!(reason.contains("content hash"), "{reason}")
            }
            other => panic!("{other:?}"),
        }
        let mut up = Upload::open(request(&data, 1000), &d).unwrap();
        up.take(&chunk(0, &data[..1000])).unwrap();
        assert!(
            up.take(&chunk(1, &[0u8; 600]))
                .unwrap_err()
                .contains("over the announced")
        );
        std::fs::remove_dir_all(&d).ok();
    }
}
