//! Versioned schema migrations: each step runs once, in its own transaction, recorded in
//! `schema_migrations` (and mirrored in `PRAGMA user_version` for tools).
//!
//! Never edit a released step: add a new one.

use rusqlite::{Connection, OptionalExtension, TransactionBehavior};

use super::BankError;

/// One up-step of the schema.
#[derive(Debug)]
pub struct Migration {
    pub version: u32,
    pub name: &'static str,
    pub sql: &'static str,
}

/// v1: skills (immutable versions, mutable status), meshes by content hash, plans, the event
/// log. Triggers keep content, meshes, plans and events immutable even against hand-written SQL.
const V1: &str = r#"
CREATE TABLE meshes (
    hash           TEXT PRIMARY KEY,          -- blake3:<hex> of body
    schema_version INTEGER NOT NULL,
    vertices       INTEGER NOT NULL,
    triangles      INTEGER NOT NULL,
    body           BLOB NOT NULL              -- CBOR ObjectMesh
) STRICT;

CREATE TABLE skills (
    skill_id        TEXT NOT NULL,
    version         INTEGER NOT NULL CHECK (version >= 1),
    schema_version  INTEGER NOT NULL,
    content_hash    TEXT NOT NULL,            -- blake3:<hex> of content
    created_unix_ms INTEGER NOT NULL,
    supersedes      INTEGER,
    task_text       TEXT NOT NULL,            -- copies of content fields, for queries
    subtask_text    TEXT NOT NULL,
    phase           TEXT NOT NULL,
    master          TEXT NOT NULL,
    slave           TEXT NOT NULL,
    content         BLOB NOT NULL,            -- CBOR SkillContent
    status          TEXT NOT NULL
        CHECK (status IN ('candidate', 'validated', 'published', 'retired')),
    status_unix_ms  INTEGER NOT NULL,
    validation      TEXT,                     -- JSON ValidationSummary
    PRIMARY KEY (skill_id, version),
    FOREIGN KEY (skill_id, supersedes) REFERENCES skills (skill_id, version)
) STRICT;
CREATE INDEX skills_by_status ON skills (status, skill_id, version);

CREATE TABLE skill_meshes (
    skill_id  TEXT NOT NULL,
    version   INTEGER NOT NULL,
    mesh_hash TEXT NOT NULL REFERENCES meshes (hash),
    PRIMARY KEY (skill_id, version, mesh_hash),
    FOREIGN KEY (skill_id, version) REFERENCES skills (skill_id, version)
) STRICT;

CREATE TABLE skill_demos (
    skill_id  TEXT NOT NULL,
    version   INTEGER NOT NULL,
    demo_hash TEXT NOT NULL,
    PRIMARY KEY (skill_id, version, demo_hash),
    FOREIGN KEY (skill_id, version) REFERENCES skills (skill_id, version)
) STRICT;
CREATE INDEX skill_demos_by_demo ON skill_demos (demo_hash);

CREATE TABLE plans (
    plan_id        TEXT PRIMARY KEY,
    schema_version INTEGER NOT NULL,
    content_hash   TEXT NOT NULL,
    task_text      TEXT NOT NULL,
    body           TEXT NOT NULL              -- JSON Plan
) STRICT;

CREATE TABLE events (
    seq          INTEGER PRIMARY KEY AUTOINCREMENT,
    kind         TEXT NOT NULL CHECK (kind IN ('published', 'retired')),
    skill_id     TEXT NOT NULL,
    version      INTEGER NOT NULL,
    content_hash TEXT NOT NULL,
    unix_ms      INTEGER NOT NULL,
    FOREIGN KEY (skill_id, version) REFERENCES skills (skill_id, version)
);

CREATE TRIGGER skills_content_immutable BEFORE UPDATE ON skills
WHEN NEW.skill_id IS NOT OLD.skill_id OR NEW.version IS NOT OLD.version
  OR NEW.schema_version IS NOT OLD.schema_version OR NEW.content_hash IS NOT OLD.content_hash
  OR NEW.created_unix_ms IS NOT OLD.created_unix_ms OR NEW.supersedes IS NOT OLD.supersedes
  OR NEW.task_text IS NOT OLD.task_text OR NEW.subtask_text IS NOT OLD.subtask_text
  OR NEW.phase IS NOT OLD.phase OR NEW.master IS NOT OLD.master OR NEW.slave IS NOT OLD.slave
  OR NEW.content IS NOT OLD.content
BEGIN SELECT RAISE(ABORT, 'skill versions are immutable: only status and validation change'); END;
CREATE TRIGGER skills_no_delete BEFORE DELETE ON skills
BEGIN SELECT RAISE(ABORT, 'skill versions are never deleted: retire them'); END;
CREATE TRIGGER meshes_immutable BEFORE UPDATE ON meshes
BEGIN SELECT RAISE(ABORT, 'meshes are immutable'); END;
CREATE TRIGGER plans_immutable BEFORE UPDATE ON plans
BEGIN SELECT RAISE(ABORT, 'plans are immutable'); END;
CREATE TRIGGER events_no_update BEFORE UPDATE ON events
BEGIN SELECT RAISE(ABORT, 'the event log is append-only'); END;
CREATE TRIGGER events_no_delete BEFORE DELETE ON events
BEGIN SELECT RAISE(ABORT, 'the event log is append-only'); END;
"#;

/// v2: text embeddings of each skill version for retrieval, per model and text field.
const V2: &str = r#"
CREATE TABLE skill_embeddings (
    skill_id TEXT NOT NULL,
    version  INTEGER NOT NULL,
    model    TEXT NOT NULL,                   -- e.g. all-MiniLM-L6-v2
    field    TEXT NOT NULL CHECK (field IN ('subtask', 'task')),
    dim      INTEGER NOT NULL,
    vector   BLOB NOT NULL,                   -- dim little-endian f32, L2-normalized
    PRIMARY KEY (skill_id, version, model, field),
    FOREIGN KEY (skill_id, version) REFERENCES skills (skill_id, version)
) STRICT;
"#;

/// v3: run reports collected from the fleet, one row per run (a report delivered twice is
/// stored once), and the skills each run used, for per-skill fleet statistics.
const V3: &str = r#"
CREATE TABLE fleet_reports (
    run_id           TEXT PRIMARY KEY,
    robot            TEXT NOT NULL,
    task_text        TEXT NOT NULL,
    started_unix_ms  INTEGER NOT NULL,
    received_unix_ms INTEGER NOT NULL,
    duration_s       REAL NOT NULL,
    success          INTEGER NOT NULL CHECK (success IN (0, 1)),
    body             BLOB NOT NULL             -- CBOR RunReport
) STRICT;
CREATE INDEX fleet_reports_by_robot ON fleet_reports (robot, started_unix_ms);

CREATE TABLE fleet_report_skills (
    run_id        TEXT NOT NULL REFERENCES fleet_reports (run_id),
    position      INTEGER NOT NULL,
    skill_id      TEXT NOT NULL,
    skill_version INTEGER NOT NULL,
    success       INTEGER NOT NULL CHECK (success IN (0, 1)),
    corrections   INTEGER NOT NULL,
    PRIMARY KEY (run_id, position)
) STRICT;
CREATE INDEX fleet_report_skills_by_skill ON fleet_report_skills (skill_id, skill_version);

CREATE TRIGGER fleet_reports_immutable BEFORE UPDATE ON fleet_reports
BEGIN SELECT RAISE(ABORT, 'run reports are immutable'); END;
"#;

pub const MIGRATIONS: &[Migration] = &[
    Migration {
        version: 1,
        name: "skills, meshes, plans, events",
        sql: V1,
    },
    Migration {
        version: 2,
        name: "text embeddings",
        sql: V2,
    },
    Migration {
        version: 3,
        name: "fleet run reports",
        sql: V3,
    },
];

/// The schema version this build writes.
pub fn latest() -> u32 {
    MIGRATIONS.last().map_or(0, |m| m.version)
}

/// The schema version of a database (0: empty).
pub fn current(conn: &Connection) -> Result<u32, BankError> {
    let has_table: bool = conn.query_row(
        "SELECT EXISTS (SELECT 1 FROM sqlite_master WHERE type = 'table' \
         AND name = 'schema_migrations')",
        [],
        |r| r.get(0),
    )?;
    if !has_table {
        return Ok(0);
    }
    let v: Option<u32> = conn
        .query_row("SELECT MAX(version) FROM schema_migrations", [], |r| {
            r.get(0)
        })
        .optional()?
        .flatten();
    Ok(v.unwrap_or(0))
}

/// Brings the database to the latest schema; returns the versions applied.
pub fn migrate(conn: &mut Connection, now_unix_ms: u64) -> Result<Vec<u32>, BankError> {
    migrate_to(conn, latest(), now_unix_ms)
}

/// Brings the database up to `target` (older targets are for tests of the migration path).
pub fn migrate_to(
    conn: &mut Connection,
    target: u32,
    now_unix_ms: u64,
) -> Result<Vec<u32>, BankError> {
    let mut applied = Vec::new();
    for m in MIGRATIONS.iter().filter(|m| m.version <= target) {
        // Immediate: two processes opening the same new bank do not both run a step.
        let tx = conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
        tx.execute_batch(
            "CREATE TABLE IF NOT EXISTS schema_migrations (
                 version         INTEGER PRIMARY KEY,
                 name            TEXT NOT NULL,
                 applied_unix_ms INTEGER NOT NULL
             ) STRICT;",
        )?;
        let found = current(&tx)?;
        if found > latest() {
            return Err(BankError::NewerSchema {
                found,
                supported: latest(),
            });
        }
        if found >= m.version {
            continue;
        }
        tx.execute_batch(m.sql)?;
        tx.execute(
            "INSERT INTO schema_migrations (version, name, applied_unix_ms) VALUES (?1, ?2, ?3)",
            rusqlite::params![m.version, m.name, now_unix_ms as i64],
        )?;
        tx.pragma_update(None, "user_version", m.version)?;
        tx.commit()?;
        applied.push(m.version);
    }
    let found = current(conn)?;
    if found > latest() {
        return Err(BankError::NewerSchema {
            found,
            supported: latest(),
        });
    }
    Ok(applied)
}
