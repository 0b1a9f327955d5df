//! Shared by the ingest tests: a small real recording from the sim, and a rewriter that copies
//! a recording message by message with edits (drop a topic, change a protobuf field, …).

#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use prost::Message as _;
use prost_reflect::{DescriptorPool, DynamicMessage, Value};

pub const W: u32 = 32;
pub const H: u32 = 24;

pub fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("fmimic-ingest-{}-{name}", std::process::id()))
}

/// A robot demo of `pick_up_cup` at 32×24, 2 frames/s, with the recorder flags `extra`; recorded
/// once per test binary and flag set.
pub fn small_recording(extra: &[&str]) -> PathBuf {
    static CACHE: OnceLock<Mutex<BTreeMap<String, PathBuf>>> = OnceLock::new();
    let key = extra.join(" ");
    let cache = CACHE.get_or_init(|| Mutex::new(BTreeMap::new()));
    let mut cache = cache.lock().unwrap();
    if let Some(p) = cache.get(&key) {
        return p.clone();
    }
    let path = temp(&format!("small-{}.mcap", cache.len()));
    let request = fmimic::sim::RecordRequest {
        task: "pick_up_cup",
        variant: "seen",
        seed: 2,
        width: W,
        height: H,
        fps: 2.0,
        extra,
    };
    assert!(
        fmimic::sim::record(&request, &path).unwrap(),
        "demonstrator failed"
    );
    cache.insert(key, path.clone());
    path
}

/// What a rewrite does with one message.
pub enum Edit {
    Keep,
    Drop,
    Replace(Vec<u8>),
}

/// One message as the rewriter shows it.
pub struct Msg<'a> {
    pub topic: &'a str,
    pub schema_name: &'a str,
    pub schema_data: &'a [u8],
    pub index_in_topic: u64,
    pub data: &'a [u8],
}

/// Copies `src` to `dst` (metadata record included), passing every message through `edit`.
pub fn rewrite(src: &Path, dst: &Path, mut edit: impl FnMut(&Msg<'_>) -> Edit) {
    let bytes = std::fs::read(src).unwrap();
    let metadata = fmimic_cloud::ingest::read_metadata(src, "fmimic").unwrap();
    let mut out = std::io::BufWriter::new(std::fs::File::create(dst).unwrap());
    let mut w = mcap::Writer::new(&mut out).unwrap();
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let c: &Arc<mcap::Channel> = &m.channel;
        let (schema_name, schema_data) = c
            .schema
            .as_ref()
            .map(|s| (s.name.as_str(), &s.data[..]))
            .unwrap_or(("", &[][..]));
        let n = counts.entry(c.topic.clone()).or_default();
        let msg = Msg {
            topic: &c.topic,
            schema_name,
            schema_data,
            index_in_topic: *n,
            data: &m.data,
        };
        *n += 1;
        let data = match edit(&msg) {
            Edit::Keep => m.data.to_vec(),
            Edit::Drop => continue,
            Edit::Replace(d) => d,
        };
        let id = match channels.get(&c.id) {
            Some(&id) => id,
            None => {
                let schema_id = match &c.schema {
                    Some(s) => w.add_schema(&s.name, &s.encoding, &s.data).unwrap(),
                    None => 0,
                };
                let id = w
                    .add_channel(schema_id, &c.topic, &c.message_encoding, &c.metadata)
                    .unwrap();
                channels.insert(c.id, id);
                id
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    }
    if let Some(entries) = metadata {
        w.write_metadata(&mcap::records::Metadata {
            name: "fmimic".into(),
            metadata: entries,
        })
        .unwrap();
    }
    w.finish().unwrap();
}

/// Decodes a protobuf message with the schema the file carries, lets `f` change it, encodes it.
pub fn edit_proto(msg: &Msg<'_>, f: impl FnOnce(&mut DynamicMessage)) -> Vec<u8> {
    let pool = DescriptorPool::decode(msg.schema_data).unwrap();
    let desc = pool.get_message_by_name(msg.schema_name).unwrap();
    let mut m = DynamicMessage::decode(desc, msg.data).unwrap();
    f(&mut m);
    m.encode_to_vec()
}

pub fn set(m: &mut DynamicMessage, field: &str, v: Value) {
    m.set_field_by_name(field, v);
}

/// The nested message of `field`.
pub fn sub<'a>(m: &'a mut DynamicMessage, field: &str) -> &'a mut DynamicMessage {
    m.get_field_by_name_mut(field)
        .unwrap()
        .as_message_mut()
        .unwrap()
}
