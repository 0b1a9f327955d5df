//! Opening the bank and storing its records: skills (immutable versions), meshes by content
//! hash, plans.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use fmimic_shared::model::{ContentHash, ObjectMesh, Plan, Skill, SkillContent, SkillStatus};
use fmimic_shared::text::TextEmbedder;
use fmimic_shared::validate::{self as v, Validate};
use rusqlite::{Connection, OptionalExtension, Transaction, TransactionBehavior, params};

use super::rows::{self, RawSkill, SKILL_COLUMNS};
use super::{BankError, migrations};

/// The knowledge bank: one SQLite database.
pub struct Bank {
    pub(super) conn: Connection,
    pub(super) embedder: Option<Arc<dyn TextEmbedder>>,
}

impl std::fmt::Debug for Bank {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bank")
            .field("path", &self.conn.path())
            .field(
                "embedder",
                &self.embedder.as_ref().map(|e| e.model().to_owned()),
            )
            .finish()
    }
}

/// Which skills [`Bank::skills`] returns.
#[derive(Debug, Clone, Default)]
pub struct SkillFilter {
    pub status: Option<SkillStatus>,
    pub skill_id: Option<String>,
    /// Case-insensitive substring of T_t.
    pub task_text_contains: Option<String>,
    /// Only the newest version of each skill (among those matching `status`).
    pub latest_only: bool,
}

pub(super) fn now_unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

fn invalid(what: String) -> impl FnOnce(v::ValidationError) -> BankError {
    move |source| BankError::Invalid { what, source }
}

impl Bank {
    /// Opens (creating if needed) the bank file and brings its schema up to date.
    pub fn open(path: &Path) -> Result<Self, BankError> {
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|source| BankError::Io {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        let conn = Connection::open(path)?;
        let mode: String =
            conn.pragma_update_and_check(None, "journal_mode", "WAL", |r| r.get(0))?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(BankError::Corrupt {
                what: path.display().to_string(),
                reason: format!("could not enable WAL (journal_mode is {mode})"),
            });
        }
        Self::configure(conn, true)
    }

    /// A bank that lives in memory only (tests, scratch work).
    pub fn open_in_memory() -> Result<Self, BankError> {
        Self::configure(Connection::open_in_memory()?, true)
    }

    /// `migrate = false` leaves the schema as found (migration tests only).
    pub(super) fn configure(mut conn: Connection, migrate: bool) -> Result<Self, BankError> {
        conn.busy_timeout(Duration::from_secs(10))?;
        // FULL: the WAL is synced at every commit, so a committed insert survives power loss as
        // well as a killed process (NORMAL would only survive the latter). Writes are rare.
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.pragma_update(None, "foreign_keys", true)?;
        if migrate {
            migrations::migrate(&mut conn, now_unix_ms())?;
        }
        Ok(Self {
            conn,
            embedder: None,
        })
    }

    /// Embeds skill texts with `embedder` from now on (retrieval, new versions); without one,
    /// retrieval ranks by BM25.
    pub fn with_embedder(mut self, embedder: Arc<dyn TextEmbedder>) -> Self {
        self.embedder = Some(embedder);
        self
    }

    pub fn embedder(&self) -> Option<&dyn TextEmbedder> {
        self.embedder.as_deref()
    }

    /// The schema version of the open database.
    pub fn schema_version(&self) -> Result<u32, BankError> {
        migrations::current(&self.conn)
    }

    /// Stores `content` as a new candidate version of `skill_id` (1, 2, …; each supersedes the
    /// one before) with the meshes it references. Content identical to the latest version
    /// returns that version unchanged.
    pub fn insert_skill(
        &mut self,
        skill_id: &str,
        content: SkillContent,
        meshes: &[ObjectMesh],
        now_unix_ms: u64,
    ) -> Result<Skill, BankError> {
        v::name("skill_id", skill_id).map_err(invalid(format!("skill {skill_id:?}")))?;
        content
            .validate()
            .map_err(invalid(format!("skill {skill_id} content")))?;
        let mut mesh_rows = Vec::with_capacity(meshes.len());
        for (i, m) in meshes.iter().enumerate() {
            m.validate().map_err(invalid(format!("mesh {i}")))?;
            let body = rows::cbor("mesh", m)?;
            mesh_rows.push((ContentHash::of_bytes(&body), body, m));
        }
        let body = rows::cbor("skill content", &content)?;
        let hash = ContentHash::of_bytes(&body);
        let created = rows::to_i64("created_unix_ms", now_unix_ms)?;

        let latest = latest_version(&self.conn, skill_id)?;
        if let Some((version, stored)) = &latest
            && stored == hash.as_str()
        {
            return self.skill(skill_id, Some(*version));
        }
        // Embed outside the write transaction: it is the slow part.
        let embedded = self.embed_content(&content)?;

        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?;
        // Read again under the write lock: another writer may have inserted meanwhile.
        let latest = latest_version(&tx, skill_id)?;
        if let Some((version, stored)) = &latest
            && stored == hash.as_str()
        {
            let version = *version;
            drop(tx);
            return self.skill(skill_id, Some(version));
        }
        for (h, body, m) in &mesh_rows {
            put_mesh(&tx, h, body, m)?;
        }
        let version = latest.map_or(1, |(v, _)| v + 1);
        let skill = Skill::new_candidate(skill_id.to_owned(), version, now_unix_ms, content);
        if skill.content_hash != hash {
            return Err(BankError::Encode {
                what: format!("skill {skill_id}"),
                reason: "content hash differs between two encodings".into(),
            });
        }
        write_skill(&tx, &skill, &body, created)?;
        if let Some(e) = &embedded {
            super::retrieval::write_embeddings(&tx, skill_id, version, e)?;
        }
        tx.commit()?;
        Ok(skill)
    }

    /// A version of a skill (`None`: the newest).
    pub fn skill(&self, skill_id: &str, version: Option<u32>) -> Result<Skill, BankError> {
        let raw = match version {
            Some(v) => self
                .conn
                .query_row(
                    &format!(
                        "SELECT {SKILL_COLUMNS} FROM skills WHERE skill_id = ?1 AND version = ?2"
                    ),
                    params![skill_id, v],
                    RawSkill::from_row,
                )
                .optional()?,
            None => self
                .conn
                .query_row(
                    &format!(
                        "SELECT {SKILL_COLUMNS} FROM skills WHERE skill_id = ?1 \
                         ORDER BY version DESC LIMIT 1"
                    ),
                    [skill_id],
                    RawSkill::from_row,
                )
                .optional()?,
        };
        raw.ok_or_else(|| BankError::UnknownSkill {
            skill_id: skill_id.to_owned(),
            version,
        })?
        .decode()
    }

    /// Every version of a skill, oldest first (empty when unknown).
    pub fn skill_versions(&self, skill_id: &str) -> Result<Vec<Skill>, BankError> {
        self.skills(&SkillFilter {
            skill_id: Some(skill_id.to_owned()),
            ..SkillFilter::default()
        })
    }

    /// Skills matching `filter`, by skill id then version.
    pub fn skills(&self, filter: &SkillFilter) -> Result<Vec<Skill>, BankError> {
        let mut stmt = self.conn.prepare_cached(&format!(
            "SELECT {SKILL_COLUMNS} FROM skills s
             WHERE (?1 IS NULL OR s.status = ?1)
               AND (?2 IS NULL OR s.skill_id = ?2)
               AND (?3 IS NULL OR instr(lower(s.task_text), lower(?3)) > 0)
               AND (?4 = 0 OR s.version = (SELECT MAX(t.version) FROM skills t
                    WHERE t.skill_id = s.skill_id AND (?1 IS NULL OR t.status = ?1)))
             ORDER BY s.skill_id, s.version"
        ))?;
        let raws = stmt
            .query_map(
                params![
                    filter.status.map(rows::status_str),
                    filter.skill_id,
                    filter.task_text_contains,
                    filter.latest_only
                ],
                RawSkill::from_row,
            )?
            .collect::<Result<Vec<_>, _>>()?;
        raws.into_iter().map(RawSkill::decode).collect()
    }

    /// A stored mesh, checked against its hash.
    pub fn mesh(&self, hash: &ContentHash) -> Result<ObjectMesh, BankError> {
        let body: Vec<u8> = self
            .conn
            .query_row(
                "SELECT body FROM meshes WHERE hash = ?1",
                [hash.as_str()],
                |r| r.get(0),
            )
            .optional()?
            .ok_or_else(|| BankError::UnknownMesh { hash: hash.clone() })?;
        let actual = ContentHash::of_bytes(&body);
        if &actual != hash {
            return Err(BankError::Corrupt {
                what: format!("mesh {hash}"),
                reason: format!("body hashes to {actual}"),
            });
        }
        rows::from_cbor(&format!("mesh {hash}"), &body)
    }

    /// Stores a plan; the same plan again is a no-op, other content under its id is refused.
    pub fn insert_plan(&mut self, plan: &Plan) -> Result<(), BankError> {
        plan.validate()
            .map_err(invalid(format!("plan {:?}", plan.plan_id)))?;
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?;
        put_plan(&tx, plan)?;
        tx.commit()?;
        Ok(())
    }

    pub fn plan(&self, plan_id: &str) -> Result<Plan, BankError> {
        let body: String = self
            .conn
            .query_row(
                "SELECT body FROM plans WHERE plan_id = ?1",
                [plan_id],
                |r| r.get(0),
            )
            .optional()?
            .ok_or_else(|| BankError::UnknownPlan {
                plan_id: plan_id.to_owned(),
            })?;
        decode_plan(plan_id, &body)
    }

    /// Every plan, by id.
    pub fn plans(&self) -> Result<Vec<Plan>, BankError> {
        let mut stmt = self
            .conn
            .prepare_cached("SELECT plan_id, body FROM plans ORDER BY plan_id")?;
        let rows = stmt
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?)))?
            .collect::<Result<Vec<_>, _>>()?;
        rows.iter()
            .map(|(id, body)| decode_plan(id, body))
            .collect()
    }
}

fn decode_plan(plan_id: &str, body: &str) -> Result<Plan, BankError> {
    let corrupt = |reason: String| BankError::Corrupt {
        what: format!("plan {plan_id}"),
        reason,
    };
    let plan: Plan = serde_json::from_str(body).map_err(|e| corrupt(e.to_string()))?;
    plan.validate().map_err(|e| corrupt(e.to_string()))?;
    Ok(plan)
}

/// Inserts a mesh unless its hash is already stored.
pub(super) fn put_mesh(
    tx: &Transaction<'_>,
    hash: &ContentHash,
    body: &[u8],
    mesh: &ObjectMesh,
) -> Result<(), BankError> {
    tx.execute(
        "INSERT INTO meshes (hash, schema_version, vertices, triangles, body)
         VALUES (?1, ?2, ?3, ?4, ?5) ON CONFLICT (hash) DO NOTHING",
        params![
            hash.as_str(),
            mesh.schema_version,
            mesh.vertices.len() as i64,
            mesh.triangles.len() as i64,
            body
        ],
    )?;
    Ok(())
}

/// Inserts a plan; an identical one is a no-op, a different one under the same id a conflict.
pub(super) fn put_plan(tx: &Transaction<'_>, plan: &Plan) -> Result<bool, BankError> {
    let stored: Option<String> = tx
        .query_row(
            "SELECT content_hash FROM plans WHERE plan_id = ?1",
            [&plan.plan_id],
            |r| r.get(0),
        )
        .optional()?;
    match stored {
        Some(h) if h == plan.content_hash.as_str() => Ok(false),
        Some(h) => Err(BankError::PlanConflict {
            plan_id: plan.plan_id.clone(),
            stored: h,
        }),
        None => {
            let body = serde_json::to_string(plan).map_err(|e| BankError::Encode {
                what: format!("plan {}", plan.plan_id),
                reason: e.to_string(),
            })?;
            tx.execute(
                "INSERT INTO plans (plan_id, schema_version, content_hash, task_text, body)
                 VALUES (?1, ?2, ?3, ?4, ?5)",
                params![
                    plan.plan_id,
                    plan.schema_version,
                    plan.content_hash.as_str(),
                    plan.task_text,
                    body
                ],
            )?;
            Ok(true)
        }
    }
}

/// Writes a skill row with its mesh and demo links. Every referenced mesh must be stored
/// already (in this transaction or before).
pub(super) fn write_skill(
    tx: &Transaction<'_>,
    skill: &Skill,
    content_cbor: &[u8],
    created_unix_ms: i64,
) -> Result<(), BankError> {
    let c = &skill.content;
    let mut mesh_hashes: Vec<&ContentHash> = [&c.master.mesh, &c.slave.mesh]
        .into_iter()
        .flatten()
        .collect();
    mesh_hashes.sort();
    mesh_hashes.dedup();
    for h in &mesh_hashes {
        let stored: bool = tx.query_row(
            "SELECT EXISTS (SELECT 1 FROM meshes WHERE hash = ?1)",
            [h.as_str()],
            |r| r.get(0),
        )?;
        if !stored {
            return Err(BankError::MissingMesh {
                skill_id: skill.skill_id.clone(),
                hash: (*h).clone(),
            });
        }
    }
    let validation = skill
        .validation
        .as_ref()
        .map(serde_json::to_string)
        .transpose()
        .map_err(|e| BankError::Encode {
            what: format!("skill {} validation", skill.skill_id),
            reason: e.to_string(),
        })?;
    tx.execute(
        "INSERT INTO skills (skill_id, version, schema_version, content_hash, created_unix_ms,
             supersedes, task_text, subtask_text, phase, master, slave, content, status,
             status_unix_ms, validation)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?5, ?14)",
        params![
            skill.skill_id,
            skill.version,
            skill.schema_version,
            skill.content_hash.as_str(),
            created_unix_ms,
            skill.supersedes,
            c.task_text,
            c.subtask_text,
            rows::phase_str(c.phase),
            c.master.name,
            c.slave.name,
            content_cbor,
            rows::status_str(skill.status),
            validation,
        ],
    )?;
    for h in mesh_hashes {
        tx.execute(
            "INSERT INTO skill_meshes (skill_id, version, mesh_hash) VALUES (?1, ?2, ?3)",
            params![skill.skill_id, skill.version, h.as_str()],
        )?;
    }
    for d in &c.source_demos {
        tx.execute(
            "INSERT INTO skill_demos (skill_id, version, demo_hash) VALUES (?1, ?2, ?3)
             ON CONFLICT DO NOTHING",
            params![skill.skill_id, skill.version, d.as_str()],
        )?;
    }
    Ok(())
}

/// The newest version of a skill and its content hash.
fn latest_version(
    conn: &rusqlite::Connection,
    skill_id: &str,
) -> Result<Option<(u32, String)>, BankError> {
    Ok(conn
        .query_row(
            "SELECT version, content_hash FROM skills WHERE skill_id = ?1 \
             ORDER BY version DESC LIMIT 1",
            [skill_id],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .optional()?)
}
