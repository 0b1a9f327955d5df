//! The edge's durable local cache (its own SQLite file, WAL): the published skills and the
//! plans it synced from the bank, the last bank event it applied, and the outbox of run
//! reports not yet acknowledged by the cloud. An agent runs from it while the cloud is away.

use std::path::Path;
use std::time::Duration;

use fmimic_shared::model::{Plan, RunReport, Skill, SkillStatus};
use fmimic_shared::protocol::{BankEvent, BankEventKind, decode, encode};
use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};

use super::AgentError;

const SCHEMA: &str = r#"
CREATE TABLE IF NOT EXISTS skills (
    skill_id     TEXT NOT NULL,
    version      INTEGER NOT NULL,
    content_hash TEXT NOT NULL,
    published    INTEGER NOT NULL CHECK (published IN (0, 1)),
    body         BLOB NOT NULL,               -- CBOR Skill, as the bank served it
    PRIMARY KEY (skill_id, version)
) STRICT;
CREATE TABLE IF NOT EXISTS plans (
    plan_id TEXT PRIMARY KEY,
    body    BLOB NOT NULL                     -- CBOR Plan
) STRICT;
CREATE TABLE IF NOT EXISTS sync_state (
    name  TEXT PRIMARY KEY,
    value INTEGER NOT NULL
) STRICT;
CREATE TABLE IF NOT EXISTS outbox (
    run_id          TEXT PRIMARY KEY,
    queued_unix_ms  INTEGER NOT NULL,
    body            BLOB NOT NULL             -- CBOR RunReport
) STRICT;
"#;

/// The cache of one edge agent.
pub struct SkillCache {
    conn: Connection,
    path: String,
}

impl std::fmt::Debug for SkillCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SkillCache")
            .field("path", &self.path)
            .finish()
    }
}

impl SkillCache {
    /// Opens (creating) the cache file.
    pub fn open(path: &Path) -> Result<Self, AgentError> {
        let shown = path.display().to_string();
        let err = |e: rusqlite::Error| AgentError::Cache {
            path: shown.clone(),
            reason: e.to_string(),
        };
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| AgentError::Cache {
                path: parent.display().to_string(),
                reason: e.to_string(),
            })?;
        }
        let conn = Connection::open(path).map_err(err)?;
        Self::configure(conn, shown)
    }

    pub fn open_in_memory() -> Result<Self, AgentError> {
        Self::configure(Connection::open_in_memory()?, ":memory:".into())
    }

    fn configure(conn: Connection, path: String) -> Result<Self, AgentError> {
        let err = |e: rusqlite::Error| AgentError::Cache {
            path: path.clone(),
            reason: e.to_string(),
        };
        conn.busy_timeout(Duration::from_secs(10)).map_err(err)?;
        let _mode: String = conn
            .pragma_update_and_check(None, "journal_mode", "WAL", |r| r.get(0))
            .map_err(err)?;
        // FULL: an outbox row or an applied event survives power loss once the call returns.
        conn.pragma_update(None, "synchronous", "FULL")
            .map_err(err)?;
        conn.execute_batch(SCHEMA).map_err(err)?;
        Ok(Self { conn, path })
    }

    /// The last bank event applied (0: none).
    pub fn last_seq(&self) -> Result<u64, AgentError> {
        let v: Option<i64> = self
            .conn
            .query_row(
                "SELECT value FROM sync_state WHERE name = 'last_seq'",
                [],
                |r| r.get(0),
            )
            .optional()?;
        Ok(v.unwrap_or(0).max(0) as u64)
    }

    /// Applies one bank event, with the skill version it names for a publication, and moves
    /// the cursor to its seq, in one transaction: a crash leaves the event applied or not.
    pub fn apply_event(
        &mut self,
        event: &BankEvent,
        skill: Option<&Skill>,
    ) -> Result<(), AgentError> {
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?;
        match (event.kind, skill) {
            (BankEventKind::Published, Some(s)) => {
                let body = encode(s).map_err(|e| AgentError::CorruptCache {
                    what: format!("skill {}@{}", s.skill_id, s.version),
                    reason: e.to_string(),
                })?;
                tx.execute(
                    "INSERT INTO skills (skill_id, version, content_hash, published, body)
                     VALUES (?1, ?2, ?3, 1, ?4)
                     ON CONFLICT (skill_id, version) DO UPDATE SET published = 1",
                    params![s.skill_id, s.version, s.content_hash.as_str(), body],
                )?;
            }
            (BankEventKind::Published, None) => {
                return Err(AgentError::CorruptCache {
                    what: format!("event {}", event.seq),
                    reason: "a publication without its skill".into(),
                });
            }
            (BankEventKind::Retired, _) => {
                tx.execute(
                    "UPDATE skills SET published = 0 WHERE skill_id = ?1 AND version = ?2",
                    params![event.skill_id, event.version],
                )?;
            }
        }
        tx.execute(
            "INSERT INTO sync_state (name, value) VALUES ('last_seq', ?1)
             ON CONFLICT (name) DO UPDATE SET value = MAX(value, excluded.value)",
            [event.seq as i64],
        )?;
        tx.commit()?;
        Ok(())
    }

    /// Whether the cache holds this skill version's record.
    pub fn has_skill(&self, skill_id: &str, version: u32) -> Result<bool, AgentError> {
        Ok(self.conn.query_row(
            "SELECT EXISTS (SELECT 1 FROM skills WHERE skill_id = ?1 AND version = ?2)",
            params![skill_id, version],
            |r| r.get(0),
        )?)
    }

    /// A cached skill version's record, published or not.
    pub fn skill_record(&self, skill_id: &str, version: u32) -> Result<Option<Skill>, AgentError> {
        let body: Option<Vec<u8>> = self
            .conn
            .query_row(
                "SELECT body FROM skills WHERE skill_id = ?1 AND version = ?2",
                params![skill_id, version],
                |r| r.get(0),
            )
            .optional()?;
        body.map(|b| {
            decode(&b).map_err(|e| AgentError::CorruptCache {
                what: format!("skill {skill_id}@{version}"),
                reason: e.to_string(),
            })
        })
        .transpose()
    }

    /// The newest published version of every cached skill, by skill id.
    pub fn published_skills(&self) -> Result<Vec<Skill>, AgentError> {
        let mut stmt = self.conn.prepare_cached(
            "SELECT s.skill_id, s.version, s.body FROM skills s WHERE s.published = 1
               AND s.version = (SELECT MAX(t.version) FROM skills t
                                WHERE t.skill_id = s.skill_id AND t.published = 1)
             ORDER BY s.skill_id",
        )?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    r.get::<_, u32>(1)?,
                    r.get::<_, Vec<u8>>(2)?,
                ))
            })?
            .collect::<Result<Vec<_>, _>>()?;
        rows.into_iter()
            .map(|(id, v, body)| {
                let mut s: Skill = decode(&body).map_err(|e| AgentError::CorruptCache {
                    what: format!("skill {id}@{v}"),
                    reason: e.to_string(),
                })?;
                s.status = SkillStatus::Published;
                Ok(s)
            })
            .collect()
    }

    pub fn put_plan(&mut self, plan: &Plan) -> Result<(), AgentError> {
        let body = encode(plan).map_err(|e| AgentError::CorruptCache {
            what: format!("plan {}", plan.plan_id),
            reason: e.to_string(),
        })?;
        self.conn.execute(
            "INSERT INTO plans (plan_id, body) VALUES (?1, ?2)
             ON CONFLICT (plan_id) DO UPDATE SET body = excluded.body",
            params![plan.plan_id, body],
        )?;
        Ok(())
    }

    pub fn plans(&self) -> Result<Vec<Plan>, AgentError> {
        self.decoded_rows("SELECT plan_id, body FROM plans ORDER BY plan_id", "plan")
    }

    /// Every row of `sql` (an id and a CBOR body), decoded; `what` names the rows in errors.
    fn decoded_rows<T: fmimic_shared::protocol::Message>(
        &self,
        sql: &str,
        what: &str,
    ) -> Result<Vec<T>, AgentError> {
        let mut stmt = self.conn.prepare_cached(sql)?;
        let rows = stmt
            .query_map([], |r| {
                Ok((r.get::<_, String>(0)?, r.get::<_, Vec<u8>>(1)?))
            })?
            .collect::<Result<Vec<_>, _>>()?;
        rows.into_iter()
            .map(|(id, body)| {
                decode(&body).map_err(|e| AgentError::CorruptCache {
                    what: format!("{what} {id}"),
                    reason: e.to_string(),
                })
            })
            .collect()
    }

    /// Queues a report for the cloud (durable before this returns).
    pub fn outbox_push(&mut self, report: &RunReport, now_unix_ms: u64) -> Result<(), AgentError> {
        let body = encode(report).map_err(|e| AgentError::CorruptCache {
            what: format!("report {}", report.run_id),
            reason: e.to_string(),
        })?;
        self.conn.execute(
            "INSERT INTO outbox (run_id, queued_unix_ms, body) VALUES (?1, ?2, ?3)
             ON CONFLICT (run_id) DO NOTHING",
            params![report.run_id, now_unix_ms as i64, body],
        )?;
        Ok(())
    }

    /// Queued reports, oldest first.
    pub fn outbox(&self) -> Result<Vec<RunReport>, AgentError> {
        self.decoded_rows(
            "SELECT run_id, body FROM outbox ORDER BY queued_unix_ms, run_id",
            "outbox report",
        )
    }

    /// Removes a report the cloud acknowledged.
    pub fn outbox_delete(&mut self, run_id: &str) -> Result<(), AgentError> {
        self.conn
            .execute("DELETE FROM outbox WHERE run_id = ?1", [run_id])?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use std::collections::BTreeMap;

    use fmimic_shared::model::{RunOutcome, SkillContent};
    use fmimic_shared::validate::SCHEMA_VERSION;

    use super::*;

    fn skill(id: &str, version: u32) -> Skill {
        let content: SkillContent = serde_json::from_value(serde_json::json!({
            "task_text": "pick up the cup", "subtask_text": format!("grasp the cup {id}"),
            "phase": "grasp",
            "master": {"name": "cup", "category": "cup", "bbox_size_m": [0.05, 0.05, 0.1],
                       "object_from_bbox": {"translation": [0.0, 0.0, 0.0],
                                            "rotation_xyzw": [0.0, 0.0, 0.0, 1.0]},
                       "mesh": null},
            "slave": {"name": "gripper", "category": "gripper", "bbox_size_m": [0.1, 0.02, 0.05],
                      "object_from_bbox": {"translation": [0.0, 0.0, 0.0],
                                           "rotation_xyzw": [0.0, 0.0, 0.0, 1.0]},
                      "mesh": null},
            "keypoint_frames": [], "demo_waypoints": [],
            "semantic": {"text": "", "groups": []}, "grasp_regions": [], "program": null,
            "high_precision": false, "source_demos": [], "release_after": false,
            "reproduction_error_m": null, "program_error": null
        }))
        .unwrap();
        Skill::new_candidate(id.into(), version, 1, content)
    }

    fn event(seq: u64, kind: BankEventKind, s: &Skill) -> BankEvent {
        BankEvent {
            schema_version: SCHEMA_VERSION,
            seq,
            kind,
            skill_id: s.skill_id.clone(),
            version: s.version,
            content_hash: s.content_hash.clone(),
            unix_ms: 1,
        }
    }

    #[test]
    fn events_move_the_cursor_and_the_published_set() {
        let mut c = SkillCache::open_in_memory().unwrap();
        assert_eq!(c.last_seq().unwrap(), 0);
        let a1 = skill("a", 1);
        let a2 = skill("a", 2);
        c.apply_event(&event(1, BankEventKind::Published, &a1), Some(&a1))
            .unwrap();
        c.apply_event(&event(2, BankEventKind::Published, &a2), Some(&a2))
            .unwrap();
        let published = c.published_skills().unwrap();
        assert_eq!(published.len(), 1);
        assert_eq!(
            (published[0].version, published[0].status),
            (2, SkillStatus::Published)
        );
        // Retiring v2 falls back to v1; the cursor never moves back.
        c.apply_event(&event(3, BankEventKind::Retired, &a2), None)
            .unwrap();
        assert_eq!(c.published_skills().unwrap()[0].version, 1);
        assert_eq!(c.last_seq().unwrap(), 3);
        c.apply_event(&event(2, BankEventKind::Published, &a2), Some(&a2))
            .unwrap();
        assert_eq!(c.last_seq().unwrap(), 3);
        assert!(c.has_skill("a", 2).unwrap());
        assert_eq!(c.skill_record("a", 1).unwrap().unwrap().content, a1.content);
        assert!(
            c.apply_event(&event(4, BankEventKind::Published, &a1), None)
                .is_err()
        );
    }

    #[test]
    fn the_outbox_keeps_reports_until_deleted_and_survives_reopening() {
        let dir = std::env::temp_dir().join(format!("fmimic-cache-{}", std::process::id()));
        let path = dir.join("edge.sqlite");
        let report = RunReport {
            schema_version: SCHEMA_VERSION,
            run_id: "run-1".into(),
            robot: "r1".into(),
            task_text: "pick up the cup".into(),
            started_unix_ms: 5,
            duration_s: 1.0,
            outcome: RunOutcome::Success,
            subtasks: vec![],
            step_timings_s: BTreeMap::new(),
            log: None,
            sim_success: None,
        };
        {
            let mut c = SkillCache::open(&path).unwrap();
            c.outbox_push(&report, 5).unwrap();
            c.outbox_push(&report, 6).unwrap();
        }
        let mut c = SkillCache::open(&path).unwrap();
        assert_eq!(c.outbox().unwrap(), vec![report]);
        c.outbox_delete("run-1").unwrap();
        assert!(c.outbox().unwrap().is_empty());
        std::fs::remove_dir_all(&dir).ok();
    }
}
