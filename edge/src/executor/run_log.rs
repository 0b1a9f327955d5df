//! The MCAP log of a run: every command sent, every observation received, the candidates and
//! their feasibility, the retrieval and correction decisions — JSON messages on four channels.
//! Log times are the sequence of events (ns), not wall time, so that a replayed run writes the
//! same bytes and the same content hash.

use std::collections::BTreeMap;
use std::io::Cursor;

use serde::Serialize;

use fmimic_shared::model::ContentHash;

use super::ExecutorError;

/// The channels of a run log.
pub const TOPICS: [&str; 4] = [
    "/run/commands",
    "/run/observations",
    "/run/candidates",
    "/run/events",
];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    Commands = 0,
    Observations = 1,
    Candidates = 2,
    Events = 3,
}

#[derive(Debug, Default, Clone)]
pub struct RunLog {
    messages: Vec<(Topic, Vec<u8>)>,
    metadata: BTreeMap<String, String>,
}

impl RunLog {
    pub fn new(metadata: BTreeMap<String, String>) -> Self {
        Self {
            messages: Vec::new(),
            metadata,
        }
    }

    /// Adds a message (any serializable value, as JSON).
    pub fn put<T: Serialize>(&mut self, topic: Topic, value: &T) {
        // JSON of plain data records does not fail; a value that cannot be written is logged as
        // the reason instead of being lost silently.
        let bytes = serde_json::to_vec(value).unwrap_or_else(|e| {
            serde_json::to_vec(&serde_json::json!({ "unloggable": e.to_string() }))
                .unwrap_or_default()
        });
        self.messages.push((topic, bytes));
    }

    pub fn len(&self) -> usize {
        self.messages.len()
    }

    pub fn is_empty(&self) -> bool {
        self.messages.is_empty()
    }

    /// The MCAP file's bytes and their content hash.
    pub fn finish(&self) -> Result<(Vec<u8>, ContentHash), ExecutorError> {
        let err = |e: mcap::McapError| ExecutorError::Log {
            reason: e.to_string(),
        };
        let mut out = Cursor::new(Vec::new());
        {
            let mut w = mcap::Writer::new(&mut out).map_err(err)?;
            let mut channels = Vec::new();
            for topic in TOPICS {
                channels.push(
                    w.add_channel(0, topic, "json", &BTreeMap::new())
                        .map_err(err)?,
                );
            }
            for (i, (topic, data)) in self.messages.iter().enumerate() {
                let header = mcap::records::MessageHeader {
                    channel_id: channels[*topic as usize],
                    sequence: i as u32,
                    log_time: i as u64,
                    publish_time: i as u64,
                };
                w.write_to_known_channel(&header, data).map_err(err)?;
            }
            w.write_metadata(&mcap::records::Metadata {
                name: "fmimic.run".into(),
                metadata: self.metadata.clone(),
            })
            .map_err(err)?;
            w.finish().map_err(err)?;
        }
        let bytes = out.into_inner();
        let hash = ContentHash::of_bytes(&bytes);
        Ok((bytes, hash))
    }
}
