//! Publishes the bank's event log on `<p>/bank/events`. The log is the source: the loop reads
//! events after the last one it published, so a version published by another process on the
//! same bank file (`fmimic fleet publish`), or by a learn job, goes out the same way.
//! Edges that were away ask `<p>/bank/events/since/<seq>` instead.

use std::sync::Arc;
use std::thread::JoinHandle;

use fmimic_shared::protocol::encode;
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use super::error::zenoh_err;
use super::{ServiceError, Shared, spawn_loop};

pub(crate) fn spawn(shared: &Arc<Shared>) -> Result<JoinHandle<()>, ServiceError> {
    let key = shared.keys.bank_events();
    let publisher = shared
        .session
        .declare_publisher(key.clone())
        // Reliable is Zenoh's default; block rather than drop under congestion.
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(zenoh_err(format!("declaring the publisher {key}")))?;
    // Events before the start were published by an earlier run or are fetched by since-queries.
    let mut cursor = shared.bank().last_event_seq()?;
    let poll = shared.options.event_poll;
    spawn_loop(shared, "events", move |shared| {
        let events = shared.bank().events_since(cursor, 1000);
        match events {
            Ok(events) if !events.is_empty() => {
                for e in events {
                    match encode(&e) {
                        Ok(bytes) => {
                            if let Err(err) = publisher.put(bytes).wait() {
                                log::warn!("publishing event {}: {err}", e.seq);
                            }
                        }
                        Err(err) => log::error!("event {} not encodable: {err}", e.seq),
                    }
                    log::info!("event {}: {:?} {}@{}", e.seq, e.kind, e.skill_id, e.version);
                    cursor = e.seq;
                }
            }
            Ok(_) => std::thread::sleep(poll),
            Err(e) => {
                log::error!("reading the event log: {e}");
                std::thread::sleep(poll.max(std::time::Duration::from_millis(500)));
            }
        }
        true
    })
}
