//! `fmimic fleet learn DEMO… [--upload]`: a learn job on a running cloud service. The demos go
//! by path (the cloud reads them) or, with `--upload`, in chunks over the bus (`LearnChunk`s of
//! at most 4 MiB on `<p>/learn/<job>/chunk`, each retried until acknowledged); then the job's
//! progress is polled until it is done or failed.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use fmimic_shared::model::ContentHash;
use fmimic_shared::protocol::{
    DemoSource, JobState, Keys, LearnChunk, LearnProgress, LearnRequest, MAX_CHUNK_BYTES, decode,
    encode,
};
use fmimic_shared::validate::SCHEMA_VERSION;
use zenoh::Wait;

/// How a job's demos reach the cloud.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DemoTransport {
    /// By path: the cloud reads the files (shared storage, or the same machine).
    Path,
    /// In chunks of `chunk_bytes` (at most `MAX_CHUNK_BYTES`) over the bus.
    Upload { chunk_bytes: usize },
}

/// One query with `payload` on `key`, retried while nobody answers; an error reply is an error.
fn ask(
    session: &zenoh::Session,
    key: &str,
    payload: Option<Vec<u8>>,
    deadline: Instant,
) -> Result<LearnProgress> {
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            bail!("no cloud answered on {key} in time");
        }
        let mut get = session.get(key).timeout(left.min(Duration::from_secs(30)));
        if let Some(p) = &payload {
            get = get.payload(p.clone());
        }
        let replies = get
            .wait()
            .map_err(|e| anyhow::anyhow!("querying {key}: {e}"))?;
        if let Ok(reply) = replies.recv() {
            return match reply.result() {
                Ok(sample) => Ok(decode::<LearnProgress>(&sample.payload().to_bytes())?),
                Err(e) => bail!(
                    "the cloud refused on {key}: {}",
                    String::from_utf8_lossy(&e.payload().to_bytes())
                ),
            };
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn hash_file(path: &Path) -> Result<(u64, ContentHash)> {
    let mut file =
        std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut hasher = blake3::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut total = 0u64;
    loop {
        let n = file
            .read(&mut buf)
            .with_context(|| format!("reading {}", path.display()))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
        total += n as u64;
    }
    Ok((total, ContentHash::from_blake3(hasher.finalize())))
}

/// A learn job to submit.
#[derive(Debug, Clone, Copy)]
pub struct LearnJob<'a> {
    pub job_id: &'a str,
    pub demos: &'a [PathBuf],
    /// T_t when the user gives it.
    pub task_text: Option<&'a str>,
    pub transport: DemoTransport,
}

/// Submits a learn job and waits for its end; `progress` sees every progress message.
pub fn submit(
    session: &zenoh::Session,
    keys: &Keys,
    job: LearnJob<'_>,
    timeout: Duration,
    progress: &mut dyn FnMut(&LearnProgress),
) -> Result<LearnProgress> {
    let LearnJob {
        job_id,
        demos,
        task_text,
        transport,
    } = job;
    let deadline = Instant::now() + timeout;
    let chunk_bytes = match transport {
        DemoTransport::Upload { chunk_bytes } => {
            if chunk_bytes == 0 || chunk_bytes > MAX_CHUNK_BYTES {
                bail!("chunk size {chunk_bytes}: expected 1..={MAX_CHUNK_BYTES} bytes");
            }
            Some(chunk_bytes)
        }
        DemoTransport::Path => None,
    };
    let mut sources = Vec::with_capacity(demos.len());
    for path in demos {
        sources.push(match chunk_bytes {
            None => DemoSource::Path {
                path: std::fs::canonicalize(path)
                    .with_context(|| format!("{}", path.display()))?
                    .to_string_lossy()
                    .into_owned(),
            },
            Some(chunk) => {
                let (total_bytes, content_hash) = hash_file(path)?;
                DemoSource::Chunked {
                    name: path
                        .file_name()
                        .map_or("demo.mcap".into(), |n| n.to_string_lossy().into_owned()),
                    total_bytes,
                    chunk_count: u32::try_from(total_bytes.div_ceil(chunk as u64))
                        .context("too many chunks")?,
                    content_hash,
                }
            }
        });
    }
    let request = LearnRequest {
        schema_version: SCHEMA_VERSION,
        job_id: job_id.to_owned(),
        task_text: task_text.map(str::to_owned),
        demos: sources,
    };
    let key = keys.learn_job(job_id)?;
    let mut last = ask(session, &key, Some(encode(&request)?), deadline)?;
    progress(&last);
    if let Some(chunk) = chunk_bytes {
        let chunk_key = keys.learn_chunk(job_id)?;
        for (demo_index, path) in demos.iter().enumerate() {
            let mut file =
                std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
            let mut buf = vec![0u8; chunk];
            let mut chunk_index = 0u32;
            loop {
                let mut filled = 0;
                while filled < chunk {
                    let n = file
                        .read(&mut buf[filled..])
                        .with_context(|| format!("reading {}", path.display()))?;
                    if n == 0 {
                        break;
                    }
                    filled += n;
                }
                if filled == 0 {
                    break;
                }
                let message = LearnChunk {
                    schema_version: SCHEMA_VERSION,
                    job_id: job_id.to_owned(),
                    demo_index: u32::try_from(demo_index).context("too many demos")?,
                    chunk_index,
                    data: buf[..filled].to_vec(),
                };
                last = ask(session, &chunk_key, Some(encode(&message)?), deadline)?;
                progress(&last);
                if matches!(last.state, JobState::Failed { .. }) {
                    return Ok(last);
                }
                chunk_index += 1;
            }
        }
    }
    while last.state == JobState::Running {
        std::thread::sleep(Duration::from_millis(100));
        let now = ask(session, &key, None, deadline)?;
        if now != last {
            progress(&now);
        }
        last = now;
    }
    Ok(last)
}
