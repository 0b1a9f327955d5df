//! `fmimic inspect`: what a recording holds (channels, schemas, message counts, metadata), the
//! role each topic plays under the channel map, and a pass over its frames so a recording that
//! cannot be ingested fails here with the error grounding would give.

use std::path::Path;

use anyhow::Result;
use fmimic_cloud::ingest::{ChannelMap, FrameReader, McapSummary, summarize};

/// What the frame pass found.
#[derive(Debug, serde::Serialize)]
struct FrameCheck {
    frames: u64,
    with_color: u64,
    with_mask: u64,
    late_messages: u64,
}

fn check_frames(file: &Path, map: &ChannelMap) -> Result<FrameCheck> {
    let mut reader = FrameReader::open(file, map.clone(), false)?;
    let mut check = FrameCheck {
        frames: 0,
        with_color: 0,
        with_mask: 0,
        late_messages: 0,
    };
    for frame in reader.by_ref() {
        let frame = frame?;
        check.frames += 1;
        check.with_color += u64::from(frame.color.is_some());
        check.with_mask += u64::from(frame.mask.is_some());
    }
    check.late_messages = reader.late_messages();
    Ok(check)
}

fn role_of<'a>(map: &'a ChannelMap, topic: &str) -> &'a str {
    map.roles()
        .into_iter()
        .find(|(_, t)| *t == topic)
        .map_or("-", |(role, _)| role)
}

/// Prints the summary of `file`; an error (corrupt file, a frame that does not ingest) is
/// returned for the caller to print and exit non-zero.
pub fn run(file: &Path, channels: Option<&Path>, json: bool) -> Result<()> {
    let map = match channels {
        Some(spec) => ChannelMap::load(spec)?,
        None => ChannelMap::default(),
    };
    let summary: McapSummary = summarize(file)?;
    let check = check_frames(file, &map)?;
    if json {
        let mut value = serde_json::to_value(&summary)?;
        value["frame_check"] = serde_json::to_value(&check)?;
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    let span_s = match (summary.first_log_time_ns, summary.last_log_time_ns) {
        (Some(a), Some(b)) => b.saturating_sub(a) as f64 * 1e-9,
        _ => 0.0,
    };
    println!(
        "{}: {} messages over {span_s:.2} s",
        file.display(),
        summary.messages
    );
    println!(
        "{:<24} {:>8}  {:<10} {:<14} schema",
        "topic", "messages", "encoding", "role"
    );
    for c in &summary.channels {
        let schema = match (&c.schema_name, &c.schema_encoding) {
            (Some(n), Some(e)) => format!("{n} ({e})"),
            _ => "-".to_owned(),
        };
        println!(
            "{:<24} {:>8}  {:<10} {:<14} {schema}",
            c.topic,
            c.messages,
            c.message_encoding,
            role_of(&map, &c.topic)
        );
    }
    for name in summary.metadata.keys() {
        println!("metadata: {name}");
    }
    println!(
        "frames: {} ({} with colour, {} with a mask; {} late messages dropped)",
        check.frames, check.with_color, check.with_mask, check.late_messages
    );
    Ok(())
}
