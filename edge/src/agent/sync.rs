//! Keeping the cache in step with the bank: live `BankEvent`s from `<p>/bank/events`, and a
//! catch-up from `<p>/bank/events/since/<last seq>` whenever there is a gap, the cloud (re)appears
//! or a period passes. Events are applied in seq order, each with its skill record fetched from
//! `<p>/bank/skills/<skill>/<version>` and checked against the event's content hash.

use std::time::Duration;

use fmimic_shared::model::{Plan, Skill};
use fmimic_shared::protocol::{BankEvent, BankEventKind, Keys, Message, decode};
use zenoh::Wait;
use zenoh::query::ConsolidationMode;

use super::{AgentError, SkillCache, error::zenoh_err};

/// Bounds of one round trip to the cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyncTimeouts {
    pub query: Duration,
}

impl Default for SyncTimeouts {
    fn default() -> Self {
        Self {
            query: Duration::from_secs(2),
        }
    }
}

/// Every valid reply of a query on `key` (bad ones logged and skipped).
pub(crate) fn query_all<M: Message>(
    session: &zenoh::Session,
    key: &str,
    payload: Option<Vec<u8>>,
    timeout: Duration,
) -> Result<Vec<M>, AgentError> {
    // No consolidation: the event log's replies share one key, and Zenoh's default would keep
    // only the last of them.
    let mut get = session
        .get(key)
        .consolidation(ConsolidationMode::None)
        .timeout(timeout);
    if let Some(p) = payload {
        get = get.payload(p);
    }
    let replies = get.wait().map_err(zenoh_err(format!("querying {key}")))?;
    let mut out = Vec::new();
    let mut refused = None;
    while let Ok(reply) = replies.recv() {
        match reply.result() {
            Ok(sample) => match decode::<M>(&sample.payload().to_bytes()) {
                Ok(m) => out.push(m),
                Err(e) => log::warn!("refused a reply on {key}: {e}"),
            },
            Err(e) => {
                refused = Some(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned());
            }
        }
    }
    match refused {
        Some(reason) if out.is_empty() => Err(AgentError::CloudRefused {
            what: key.to_owned(),
            reason,
        }),
        _ => Ok(out),
    }
}

/// Fetches one skill version and checks it against the event that named it.
fn fetch_skill(
    session: &zenoh::Session,
    keys: &Keys,
    event: &BankEvent,
    timeout: Duration,
) -> Result<Skill, AgentError> {
    let key = keys.bank_skill(&event.skill_id, event.version)?;
    let skills: Vec<Skill> = query_all(session, &key, None, timeout)?;
    let skill = skills
        .into_iter()
        .find(|s| s.skill_id == event.skill_id && s.version == event.version)
        .ok_or_else(|| AgentError::CloudTimeout {
            what: key.clone(),
            timeout_ms: timeout.as_millis() as u64,
        })?;
    if skill.content_hash != event.content_hash {
        return Err(AgentError::HashMismatch {
            skill_id: skill.skill_id,
            version: skill.version,
            expected: event.content_hash.to_string(),
            got: skill.content_hash.to_string(),
        });
    }
    Ok(skill)
}

/// Applies `event` if it is the next one; returns whether the cursor moved.
pub(crate) fn apply(
    session: &zenoh::Session,
    keys: &Keys,
    cache: &std::sync::Mutex<SkillCache>,
    event: &BankEvent,
    timeout: Duration,
) -> Result<bool, AgentError> {
    let last = lock(cache).last_seq()?;
    if event.seq <= last {
        return Ok(false);
    }
    let skill = match event.kind {
        BankEventKind::Published => {
            let cached = lock(cache).skill_record(&event.skill_id, event.version)?;
            Some(match cached {
                Some(s) => s,
                None => fetch_skill(session, keys, event, timeout)?,
            })
        }
        BankEventKind::Retired => None,
    };
    lock(cache).apply_event(event, skill.as_ref())?;
    Ok(true)
}

/// Applies every event after the cache's cursor; returns how many were applied.
pub(crate) fn catch_up(
    session: &zenoh::Session,
    keys: &Keys,
    cache: &std::sync::Mutex<SkillCache>,
    timeouts: &SyncTimeouts,
) -> Result<usize, AgentError> {
    let mut applied = 0;
    loop {
        let last = lock(cache).last_seq()?;
        let key = keys.bank_events_since(last);
        let mut events: Vec<BankEvent> = query_all(session, &key, None, timeouts.query)?;
        events.sort_by_key(|e| e.seq);
        events.dedup_by_key(|e| e.seq);
        if events.is_empty() {
            break;
        }
        let mut moved = false;
        for e in &events {
            if apply(session, keys, cache, e, timeouts.query)? {
                applied += 1;
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
    Ok(applied)
}

/// Refreshes the cached plans from `<p>/bank/plans/*`.
pub(crate) fn sync_plans(
    session: &zenoh::Session,
    keys: &Keys,
    cache: &std::sync::Mutex<SkillCache>,
    timeouts: &SyncTimeouts,
) -> Result<usize, AgentError> {
    let plans: Vec<Plan> = query_all(session, &keys.bank_plans_all(), None, timeouts.query)?;
    let mut c = lock(cache);
    for p in &plans {
        c.put_plan(p)?;
    }
    Ok(plans.len())
}

pub(crate) fn lock(cache: &std::sync::Mutex<SkillCache>) -> std::sync::MutexGuard<'_, SkillCache> {
    cache.lock().unwrap_or_else(|p| p.into_inner())
}
