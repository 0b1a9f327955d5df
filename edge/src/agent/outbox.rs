//! Delivering the outbox: each queued report is sent by a query on
//! `<p>/fleet/<robot>/reports/<run>` with the report as payload, and deleted only when the
//! cloud's `ReportAck` for that run id comes back. A crash between the two sends the report
//! again on the next round; the cloud stores one row per run id, so nothing is counted twice.

use std::sync::Mutex;
use std::time::Duration;

use fmimic_shared::protocol::{Keys, ReportAck, encode};

use super::sync::{lock, query_all};
use super::{AgentError, SkillCache};

/// Sends every queued report; returns how many were acknowledged. Stops at the first one the
/// cloud does not answer (it is away: the rest waits for the next round).
pub(crate) fn deliver(
    session: &zenoh::Session,
    keys: &Keys,
    cache: &Mutex<SkillCache>,
    timeout: Duration,
) -> Result<usize, AgentError> {
    let queued = lock(cache).outbox()?;
    let mut delivered = 0;
    for report in queued {
        let key = keys.fleet_report(&report.robot, &report.run_id)?;
        let payload = encode(&report).map_err(|e| AgentError::CorruptCache {
            what: format!("report {}", report.run_id),
            reason: e.to_string(),
        })?;
        let acks: Vec<ReportAck> = query_all(session, &key, Some(payload), timeout)?;
        if acks.iter().any(|a| a.run_id == report.run_id) {
            lock(cache).outbox_delete(&report.run_id)?;
            delivered += 1;
        } else {
            return Err(AgentError::CloudTimeout {
                what: format!("the acknowledgement of report {}", report.run_id),
                timeout_ms: timeout.as_millis() as u64,
            });
        }
    }
    Ok(delivered)
}
