//! The skill lifecycle (candidate → validated → published → retired, or candidate → retired)
//! and the append-only event log the fleet syncs from: an edge that reconnects asks for every
//! event after the last `seq` it saw.

use fmimic_shared::model::{ContentHash, Skill, SkillStatus, ValidationSummary};
use fmimic_shared::protocol::{BankEvent, BankEventKind};
use fmimic_shared::validate::{self as v};
use rusqlite::{OptionalExtension, Transaction, TransactionBehavior, params};

use super::rows::{self, to_i64};
use super::{Bank, BankError};

/// Whether a skill version may move from `from` to `to`.
pub fn transition_allowed(from: SkillStatus, to: SkillStatus) -> bool {
    use SkillStatus::*;
    matches!(
        (from, to),
        (Candidate, Validated)
            | (Validated, Published)
            | (Published, Retired)
            | (Candidate, Retired)
    )
}

fn event_kind_str(k: BankEventKind) -> &'static str {
    match k {
        BankEventKind::Published => "published",
        BankEventKind::Retired => "retired",
    }
}

/// Appends the event a status change causes (published, retired), in the caller's transaction.
pub(super) fn append_event(
    tx: &Transaction<'_>,
    status: SkillStatus,
    skill_id: &str,
    version: u32,
    content_hash: &ContentHash,
    unix_ms: i64,
) -> Result<Option<u64>, BankError> {
    let kind = match status {
        SkillStatus::Published => BankEventKind::Published,
        SkillStatus::Retired => BankEventKind::Retired,
        SkillStatus::Candidate | SkillStatus::Validated => return Ok(None),
    };
    tx.execute(
        "INSERT INTO events (kind, skill_id, version, content_hash, unix_ms)
         VALUES (?1, ?2, ?3, ?4, ?5)",
        params![
            event_kind_str(kind),
            skill_id,
            version,
            content_hash.as_str(),
            unix_ms
        ],
    )?;
    Ok(Some(tx.last_insert_rowid() as u64))
}

impl Bank {
    /// Moves a skill version to `status`. Becoming validated needs the validation job's
    /// summary (kept with the version); other moves take none. Publishing and retiring append
    /// an event in the same transaction.
    pub fn set_status(
        &mut self,
        skill_id: &str,
        version: u32,
        status: SkillStatus,
        validation: Option<ValidationSummary>,
        now_unix_ms: u64,
    ) -> Result<Skill, BankError> {
        let now = to_i64("now_unix_ms", now_unix_ms)?;
        let becomes_validated = status == SkillStatus::Validated;
        if becomes_validated != validation.is_some() {
            return Err(BankError::ValidationSummary {
                skill_id: skill_id.to_owned(),
                version,
                required: becomes_validated,
            });
        }
        let validation_json = match &validation {
            Some(s) => {
                if s.successes > s.episodes {
                    return Err(BankError::Invalid {
                        what: format!("validation of {skill_id}@{version}"),
                        source: v::ValidationError::Invalid {
                            field: "successes".into(),
                            reason: format!("{} successes in {} episodes", s.successes, s.episodes),
                        },
                    });
                }
                v::text("backend", &s.backend, v::MAX_NAME_BYTES).map_err(|source| {
                    BankError::Invalid {
                        what: format!("validation of {skill_id}@{version}"),
                        source,
                    }
                })?;
                Some(serde_json::to_string(s).map_err(|e| BankError::Encode {
                    what: "validation".into(),
                    reason: e.to_string(),
                })?)
            }
            None => None,
        };
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?;
        let row: Option<(String, String)> = tx
            .query_row(
                "SELECT status, content_hash FROM skills WHERE skill_id = ?1 AND version = ?2",
                params![skill_id, version],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()?;
        let (from, stored_hash) = row.ok_or_else(|| BankError::UnknownSkill {
            skill_id: skill_id.to_owned(),
            version: Some(version),
        })?;
        let from = rows::parse_status(&from).ok_or_else(|| BankError::Corrupt {
            what: format!("skill {skill_id}@{version}"),
            reason: format!("unknown status {from:?}"),
        })?;
        if !transition_allowed(from, status) {
            return Err(BankError::Transition {
                skill_id: skill_id.to_owned(),
                version,
                from,
                to: status,
            });
        }
        if becomes_validated {
            tx.execute(
                "UPDATE skills SET status = ?3, status_unix_ms = ?4, validation = ?5
                 WHERE skill_id = ?1 AND version = ?2",
                params![
                    skill_id,
                    version,
                    rows::status_str(status),
                    now,
                    validation_json
                ],
            )?;
        } else {
            tx.execute(
                "UPDATE skills SET status = ?3, status_unix_ms = ?4
                 WHERE skill_id = ?1 AND version = ?2",
                params![skill_id, version, rows::status_str(status), now],
            )?;
        }
        let content_hash =
            rows::hash_from_str(&format!("skill {skill_id}@{version}"), stored_hash)?;
        append_event(&tx, status, skill_id, version, &content_hash, now)?;
        tx.commit()?;
        self.skill(skill_id, Some(version))
    }

    /// Events with `seq > after_seq`, oldest first, at most `limit`.
    pub fn events_since(&self, after_seq: u64, limit: usize) -> Result<Vec<BankEvent>, BankError> {
        let mut stmt = self.conn.prepare_cached(
            "SELECT seq, kind, skill_id, version, content_hash, unix_ms FROM events
             WHERE seq > ?1 ORDER BY seq LIMIT ?2",
        )?;
        let rows = stmt
            .query_map(
                params![
                    to_i64("after_seq", after_seq)?,
                    limit.min(i64::MAX as usize) as i64
                ],
                |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, String>(2)?,
                        r.get::<_, u32>(3)?,
                        r.get::<_, String>(4)?,
                        r.get::<_, i64>(5)?,
                    ))
                },
            )?
            .collect::<Result<Vec<_>, _>>()?;
        rows.into_iter()
            .map(|(seq, kind, skill_id, version, hash, unix_ms)| {
                let corrupt = |reason: String| BankError::Corrupt {
                    what: format!("event {seq}"),
                    reason,
                };
                let kind = match kind.as_str() {
                    "published" => BankEventKind::Published,
                    "retired" => BankEventKind::Retired,
                    other => return Err(corrupt(format!("unknown kind {other:?}"))),
                };
                Ok(BankEvent {
                    schema_version: v::SCHEMA_VERSION,
                    seq: seq as u64,
                    kind,
                    skill_id,
                    version,
                    content_hash: rows::hash_from_str(&format!("event {seq}"), hash)?,
                    unix_ms: unix_ms as u64,
                })
            })
            .collect()
    }

    /// The newest event's sequence number (0: none yet).
    pub fn last_event_seq(&self) -> Result<u64, BankError> {
        let seq: Option<i64> = self
            .conn
            .query_row("SELECT MAX(seq) FROM events", [], |r| r.get(0))?;
        Ok(seq.unwrap_or(0) as u64)
    }
}
