//! Streaming MCAP reading with bounded memory: records are read as they come (chunks are
//! decompressed one at a time), every length read from the file is bounded, and nothing beyond
//! the current record is held.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::error::IngestError;
use super::limits::{IngestLimits, MAX_MESSAGES};
use super::record_check::{CHANNEL, MESSAGE, METADATA, SCHEMA, check_record};

/// A schema declared in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct SchemaInfo {
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A channel declared in the file, with its schema (none for schemaless channels).
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    pub channel_id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub schema: Option<Arc<SchemaInfo>>,
    pub metadata: BTreeMap<String, String>,
}

/// What the stream yields, in file order.
#[derive(Debug, Clone)]
pub enum McapEvent {
    Channel(Arc<ChannelInfo>),
    Metadata {
        name: String,
        entries: BTreeMap<String, String>,
    },
    Message {
        channel: Arc<ChannelInfo>,
        log_time_ns: u64,
        data: Vec<u8>,
    },
}

/// Reads an MCAP file record by record.
pub struct McapStream<R: Read> {
    path: PathBuf,
    source: R,
    reader: LinearReader,
    schemas: BTreeMap<u16, Arc<SchemaInfo>>,
    channels: BTreeMap<u16, Arc<ChannelInfo>>,
    messages: u64,
    failed: bool,
    /// Topics whose messages are counted but neither copied nor returned.
    skipped_topics: BTreeSet<String>,
    /// Bytes of the source not read yet, when known: read requests are clamped to it, so a
    /// record length past the end of the file allocates nothing.
    unread: Option<u64>,
}

impl<R: Read> std::fmt::Debug for McapStream<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapStream")
            .field("path", &self.path)
            .field("messages", &self.messages)
            .finish()
    }
}

impl McapStream<File> {
    pub fn open(path: &Path) -> Result<Self, IngestError> {
        Self::open_with_limits(path, IngestLimits::default())
    }

    /// [`McapStream::open`] under other bounds.
    pub fn open_with_limits(path: &Path, limits: IngestLimits) -> Result<Self, IngestError> {
        let file = File::open(path).map_err(|source| IngestError::Io {
            path: path.to_owned(),
            source,
        })?;
        let size = file.metadata().map_err(|source| IngestError::Io {
            path: path.to_owned(),
            source,
        })?;
        let mut stream = Self::with_limits(path.to_owned(), file, limits);
        stream.unread = Some(size.len());
        Ok(stream)
    }
}

impl<R: Read> McapStream<R> {
    /// A stream over any byte source; `path` names it in errors.
    pub fn new(path: PathBuf, source: R) -> Self {
        Self::with_limits(path, source, IngestLimits::default())
    }

    /// A stream whose records may be at most `limits.max_record_bytes` long.
    pub fn with_limits(path: PathBuf, source: R, limits: IngestLimits) -> Self {
        let options =
            LinearReaderOptions::default().with_record_length_limit(limits.max_record_bytes);
        Self {
            path,
            source,
            reader: LinearReader::new_with_options(options),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            messages: 0,
            failed: false,
            skipped_topics: BTreeSet::new(),
            unread: None,
        }
    }

    /// Messages on `topic` are skipped from now on: still counted against the message limit,
    /// but not copied out of their chunk nor returned (a reader that does not use a recording's
    /// colour saves copying a third of a typical RGB-D recording's bytes).
    pub fn skip_topic(&mut self, topic: &str) {
        self.skipped_topics.insert(topic.to_owned());
    }

    /// The channels declared so far.
    pub fn channels(&self) -> impl Iterator<Item = &Arc<ChannelInfo>> {
        self.channels.values()
    }

    fn corrupt(&mut self, reason: impl Into<String>) -> IngestError {
        self.failed = true;
        IngestError::Mcap {
            path: self.path.clone(),
            messages: self.messages,
            reason: reason.into(),
        }
    }

    /// One more message read, within the limit.
    fn count_message(&mut self) -> Result<(), IngestError> {
        self.messages += 1;
        if self.messages > MAX_MESSAGES {
            self.failed = true;
            return Err(IngestError::TooManyMessages {
                path: self.path.clone(),
                limit: MAX_MESSAGES,
            });
        }
        Ok(())
    }

    /// The next event, `None` at the clean end of the file. After an error, `None`.
    pub fn next_event(&mut self) -> Option<Result<McapEvent, IngestError>> {
        if self.failed {
            return None;
        }
        loop {
            let event = match self.reader.next_event()? {
                Ok(e) => e,
                Err(e) => return Some(Err(self.corrupt(e.to_string()))),
            };
            let record = match event {
                LinearReadEvent::ReadRequest(need) => {
                    let need = match self.unread {
                        Some(left) => need.min(usize::try_from(left).unwrap_or(usize::MAX).max(1)),
                        None => need,
                    };
                    let buf = self.reader.insert(need);
                    match self.source.read(buf) {
                        Ok(n) => {
                            if let Some(left) = &mut self.unread {
                                *left = left.saturating_sub(n as u64);
                            }
                            self.reader.notify_read(n)
                        }
                        Err(source) => {
                            self.failed = true;
                            return Some(Err(IngestError::Io {
                                path: self.path.clone(),
                                source,
                            }));
                        }
                    }
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => {
                    // Only the records ingest uses are parsed, and their lengths checked first.
                    if !matches!(opcode, SCHEMA | CHANNEL | MESSAGE | METADATA) {
                        continue;
                    }
                    if let Err(reason) = check_record(opcode, data) {
                        return Some(Err(
                            self.corrupt(format!("record opcode {opcode:#04x}: {reason}"))
                        ));
                    }
                    // A message's channel id is its record's first two bytes (the length
                    // checked above): a skipped topic's message goes no further.
                    if opcode == MESSAGE
                        && !self.skipped_topics.is_empty()
                        && self
                            .channels
                            .get(&u16::from_le_bytes([data[0], data[1]]))
                            .is_some_and(|c| self.skipped_topics.contains(&c.topic))
                    {
                        if let Err(e) = self.count_message() {
                            return Some(Err(e));
                        }
                        continue;
                    }
                    match mcap::parse_record(opcode, data) {
                        Ok(r) => r.into_owned(),
                        Err(e) => {
                            return Some(Err(
                                self.corrupt(format!("record opcode {opcode:#04x}: {e}"))
                            ));
                        }
                    }
                }
            };
            match record {
                Record::Schema { header, data } => {
                    let info = SchemaInfo {
                        name: header.name,
                        encoding: header.encoding,
                        data: data.into_owned(),
                    };
                    self.schemas.insert(header.id, Arc::new(info));
                }
                Record::Channel(c) => {
                    let schema = match c.schema_id {
                        0 => None,
                        id => match self.schemas.get(&id) {
                            Some(s) => Some(s.clone()),
                            None => {
                                let reason = format!(
                                    "channel {} ({}) names undeclared schema {id}",
                                    c.id, c.topic
                                );
                                return Some(Err(self.corrupt(reason)));
                            }
                        },
                    };
                    let info = Arc::new(ChannelInfo {
                        channel_id: c.id,
                        topic: c.topic,
                        message_encoding: c.message_encoding,
                        schema,
                        metadata: c.metadata,
                    });
                    // The summary section repeats every channel: report each once.
                    match self.channels.get(&c.id) {
                        Some(known) if **known == *info => continue,
                        Some(_) => {
                            let reason =
                                format!("channel {} redeclared differently", info.channel_id);
                            return Some(Err(self.corrupt(reason)));
                        }
                        None => {
                            self.channels.insert(info.channel_id, info.clone());
                            return Some(Ok(McapEvent::Channel(info)));
                        }
                    }
                }
                Record::Message { header, data } => {
                    let Some(channel) = self.channels.get(&header.channel_id).cloned() else {
                        let reason = format!("message on undeclared channel {}", header.channel_id);
                        return Some(Err(self.corrupt(reason)));
                    };
                    if let Err(e) = self.count_message() {
                        return Some(Err(e));
                    }
                    return Some(Ok(McapEvent::Message {
                        channel,
                        log_time_ns: header.log_time,
                        data: data.into_owned(),
                    }));
                }
                Record::Metadata(m) => {
                    return Some(Ok(McapEvent::Metadata {
                        name: m.name,
                        entries: m.metadata,
                    }));
                }
                _ => {}
            }
        }
    }
}

impl<R: Read> Iterator for McapStream<R> {
    type Item = Result<McapEvent, IngestError>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_event()
    }
}

/// What a recording holds: channels with schema and message counts, metadata records.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct McapSummary {
    pub channels: Vec<ChannelSummary>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub messages: u64,
    pub first_log_time_ns: Option<u64>,
    pub last_log_time_ns: Option<u64>,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChannelSummary {
    pub topic: String,
    pub message_encoding: String,
    pub schema_name: Option<String>,
    pub schema_encoding: Option<String>,
    pub messages: u64,
}

/// Reads a whole file once and summarises it (streaming: memory stays bounded).
pub fn summarize(path: &Path) -> Result<McapSummary, IngestError> {
    let mut summary = McapSummary::default();
    let mut index: BTreeMap<u16, usize> = BTreeMap::new();
    for event in McapStream::open(path)? {
        match event? {
            McapEvent::Channel(c) => {
                index.insert(c.channel_id, summary.channels.len());
                summary.channels.push(ChannelSummary {
                    topic: c.topic.clone(),
                    message_encoding: c.message_encoding.clone(),
                    schema_name: c.schema.as_ref().map(|s| s.name.clone()),
                    schema_encoding: c.schema.as_ref().map(|s| s.encoding.clone()),
                    messages: 0,
                });
            }
            McapEvent::Metadata { name, entries } => {
                summary.metadata.insert(name, entries);
            }
            McapEvent::Message {
                channel,
                log_time_ns,
                ..
            } => {
                summary.messages += 1;
                if let Some(&i) = index.get(&channel.channel_id) {
                    summary.channels[i].messages += 1;
                }
                summary.first_log_time_ns = Some(
                    summary
                        .first_log_time_ns
                        .map_or(log_time_ns, |t| t.min(log_time_ns)),
                );
                summary.last_log_time_ns = Some(
                    summary
                        .last_log_time_ns
                        .map_or(log_time_ns, |t| t.max(log_time_ns)),
                );
            }
        }
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use super::*;

    fn sample_file() -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        let mut w = mcap::Writer::new(&mut out).unwrap();
        let schema = w.add_schema("test.Thing", "jsonschema", b"{}").unwrap();
        let ch = w
            .add_channel(schema, "/things", "json", &BTreeMap::new())
            .unwrap();
        for i in 0..10u64 {
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: i * 100,
                publish_time: i * 100,
            };
            w.write_to_known_channel(&header, format!("{{\"i\":{i}}}").as_bytes())
                .unwrap();
        }
        w.write_metadata(&mcap::records::Metadata {
            name: "fmimic".into(),
            metadata: BTreeMap::from([("task".to_owned(), "pick_up_cup".to_owned())]),
        })
        .unwrap();
        w.finish().unwrap();
        drop(w);
        out.into_inner()
    }

    fn summarize_bytes(bytes: Vec<u8>) -> Result<McapSummary, IngestError> {
        let dir = std::env::temp_dir().join(format!(
            "fmimic-mcap-{}-{}",
            std::process::id(),
            bytes.len()
        ));
        std::fs::write(&dir, &bytes).unwrap();
        let s = summarize(&dir);
        std::fs::remove_file(&dir).ok();
        s
    }

    #[test]
    fn reads_channels_messages_and_metadata() {
        let s = summarize_bytes(sample_file()).unwrap();
        assert_eq!(s.messages, 10);
        assert_eq!(s.channels.len(), 1);
        assert_eq!(s.channels[0].topic, "/things");
        assert_eq!(s.channels[0].schema_name.as_deref(), Some("test.Thing"));
        assert_eq!(s.first_log_time_ns, Some(0));
        assert_eq!(s.last_log_time_ns, Some(900));
        assert_eq!(s.metadata["fmimic"]["task"], "pick_up_cup");
    }

    #[test]
    fn a_skipped_topic_is_counted_but_not_returned() {
        let mut out = Cursor::new(Vec::new());
        let mut w = mcap::Writer::new(&mut out).unwrap();
        let schema = w.add_schema("test.Thing", "jsonschema", b"{}").unwrap();
        let kept = w
            .add_channel(schema, "/kept", "json", &BTreeMap::new())
            .unwrap();
        let skipped = w
            .add_channel(schema, "/big", "json", &BTreeMap::new())
            .unwrap();
        for i in 0..6u64 {
            let channel_id = if i % 2 == 0 { kept } else { skipped };
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: i as u32,
                log_time: i,
                publish_time: i,
            };
            w.write_to_known_channel(&header, format!("{{\"i\":{i}}}").as_bytes())
                .unwrap();
        }
        w.finish().unwrap();
        drop(w);
        let mut stream = McapStream::new(PathBuf::from("two.mcap"), Cursor::new(out.into_inner()));
        stream.skip_topic("/big");
        let mut returned = Vec::new();
        while let Some(event) = stream.next_event() {
            if let McapEvent::Message { channel, data, .. } = event.unwrap() {
                returned.push((channel.topic.clone(), String::from_utf8(data).unwrap()));
            }
        }
        let expected: Vec<(String, String)> = [0, 2, 4]
            .map(|i| ("/kept".to_owned(), format!("{{\"i\":{i}}}")))
            .into();
        assert_eq!(returned, expected);
        // Both channels are still declared, and every message counted.
        assert_eq!(stream.channels().count(), 2);
        assert_eq!(stream.messages, 6);
    }

    #[test]
    fn truncated_and_garbage_files_give_errors_not_panics() {
        let good = sample_file();
        for cut in [0, 4, 8, 20, good.len() / 2, good.len() - 3] {
            let e = summarize_bytes(good[..cut].to_vec()).unwrap_err();
            assert!(matches!(e, IngestError::Mcap { .. }), "cut {cut}: {e}");
        }
        let mut flipped = good.clone();
        for b in flipped.iter_mut().skip(40).step_by(7) {
            *b ^= 0x5a;
        }
        assert!(summarize_bytes(flipped).is_err());
        assert!(summarize_bytes(b"this is not an mcap file at all".to_vec()).is_err());
        assert!(matches!(
            summarize(Path::new("/nonexistent/x.mcap")),
            Err(IngestError::Io { .. })
        ));
    }

    #[test]
    fn a_record_claiming_a_huge_length_is_refused_without_allocating_it() {
        let mut bytes = b"\x89MCAP0\r\n".to_vec();
        bytes.push(0x01); // header record
        bytes.extend_from_slice(&(u64::MAX / 2).to_le_bytes());
        bytes.extend_from_slice(&[0u8; 32]);
        let e = summarize_bytes(bytes).unwrap_err();
        assert!(matches!(e, IngestError::Mcap { .. }), "{e}");
    }
}
