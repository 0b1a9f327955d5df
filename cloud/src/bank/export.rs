//! Bundles: a self-contained, versioned export of a bank as JSON lines. Line 1 is a header,
//! then one record per line (meshes, skills with every version, plans), then an end record
//! holding the record count, so a truncated file is detected. Import checks every record
//! (validation, content hash) before it writes anything, then writes all of it in one
//! transaction: a bad bundle changes nothing, and importing the same bundle again adds nothing.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::Path;

use fmimic_shared::model::{ContentHash, ObjectMesh, Plan, Skill};
use fmimic_shared::validate::{self as v, Validate};
use rusqlite::{OptionalExtension, TransactionBehavior, params};
use serde::{Deserialize, Serialize};

use super::lifecycle::append_event;
use super::rows::{self, to_i64};
use super::store::{put_mesh, put_plan, write_skill};
use super::{Bank, BankError, SkillFilter};

/// The `format` field of a bundle header.
pub const BUNDLE_FORMAT: &str = "fmimic-bank-bundle";
/// The bundle layout this build writes and reads.
pub const BUNDLE_VERSION: u32 = 1;
/// Longest line accepted (a mesh of the maximum size fits).
const MAX_LINE_BYTES: u64 = 512 * 1024 * 1024;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    format: String,
    bundle_version: u32,
    schema_version: u32,
    exported_unix_ms: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MeshRecord {
    hash: ContentHash,
    mesh: ObjectMesh,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct End {
    records: u64,
}

/// One line of a bundle: `{"mesh": {…}}`, `{"skill": {…}}`, ….
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
enum Record {
    Header(Header),
    Mesh(MeshRecord),
    Skill(Box<Skill>),
    Plan(Plan),
    End(End),
}

/// What an import added; records already in the bank are counted as `already_present`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ImportSummary {
    pub meshes_added: usize,
    pub skills_added: usize,
    pub plans_added: usize,
    pub already_present: usize,
    pub embedded: usize,
}

/// What an export wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ExportSummary {
    pub meshes: usize,
    pub skills: usize,
    pub plans: usize,
}

fn encode_line<W: Write>(w: &mut W, r: &Record) -> Result<(), BankError> {
    serde_json::to_writer(&mut *w, r).map_err(|e| BankError::Encode {
        what: "bundle record".into(),
        reason: e.to_string(),
    })?;
    w.write_all(b"\n").map_err(|e| BankError::Encode {
        what: "bundle record".into(),
        reason: e.to_string(),
    })
}

impl Bank {
    /// Writes every mesh, skill version and plan to `path` (atomically: a temporary file
    /// renamed into place).
    pub fn export(&self, path: &Path, now_unix_ms: u64) -> Result<ExportSummary, BankError> {
        let io = |source| BankError::Io {
            path: path.to_path_buf(),
            source,
        };
        let tmp = path.with_extension("partial");
        let file = std::fs::File::create(&tmp).map_err(io)?;
        let mut w = BufWriter::new(file);
        let summary = self.export_to(&mut w, now_unix_ms)?;
        let file = w.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)?;
        Ok(summary)
    }

    /// Writes the bundle to any writer.
    pub fn export_to<W: Write>(
        &self,
        w: &mut W,
        now_unix_ms: u64,
    ) -> Result<ExportSummary, BankError> {
        encode_line(
            w,
            &Record::Header(Header {
                format: BUNDLE_FORMAT.into(),
                bundle_version: BUNDLE_VERSION,
                schema_version: v::SCHEMA_VERSION,
                exported_unix_ms: now_unix_ms,
            }),
        )?;
        let mut summary = ExportSummary::default();
        let hashes: Vec<String> = {
            let mut stmt = self.conn.prepare("SELECT hash FROM meshes ORDER BY hash")?;
            stmt.query_map([], |r| r.get(0))?
                .collect::<Result<_, _>>()?
        };
        for h in hashes {
            let hash = rows::hash_from_str(&format!("mesh {h}"), h)?;
            let mesh = self.mesh(&hash)?;
            encode_line(w, &Record::Mesh(MeshRecord { hash, mesh }))?;
            summary.meshes += 1;
        }
        for skill in self.skills(&SkillFilter::default())? {
            encode_line(w, &Record::Skill(Box::new(skill)))?;
            summary.skills += 1;
        }
        for plan in self.plans()? {
            encode_line(w, &Record::Plan(plan))?;
            summary.plans += 1;
        }
        let records = (summary.meshes + summary.skills + summary.plans) as u64;
        encode_line(w, &Record::End(End { records }))?;
        Ok(summary)
    }

    /// Imports a bundle file; see the module documentation for the guarantees.
    pub fn import(&mut self, path: &Path, now_unix_ms: u64) -> Result<ImportSummary, BankError> {
        let file = std::fs::File::open(path).map_err(|source| BankError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        self.import_from(BufReader::new(file), path, now_unix_ms)
    }

    /// Imports a bundle from a reader; `path` names it in errors.
    pub fn import_from<R: BufRead>(
        &mut self,
        mut reader: R,
        path: &Path,
        now_unix_ms: u64,
    ) -> Result<ImportSummary, BankError> {
        let bad = |line: usize, reason: String| BankError::Bundle {
            path: path.to_path_buf(),
            line,
            reason,
        };
        // Phase 1: read, decode and check every record; nothing is written yet.
        let mut records: Vec<(usize, Record)> = Vec::new();
        let mut ended = false;
        let mut buf = Vec::new();
        for line in 1.. {
            buf.clear();
            let n = (&mut reader)
                .take(MAX_LINE_BYTES + 1)
                .read_until(b'\n', &mut buf)
                .map_err(|e| bad(line, format!("reading: {e}")))?;
            if n == 0 {
                break;
            }
            if n as u64 > MAX_LINE_BYTES {
                return Err(bad(
                    line,
                    format!("line longer than {MAX_LINE_BYTES} bytes"),
                ));
            }
            if buf.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            if ended {
                return Err(bad(line, "data after the end record".into()));
            }
            let record: Record = serde_json::from_slice(&buf)
                .map_err(|e| bad(line, format!("not a record: {e}")))?;
            match (&record, records.is_empty()) {
                (Record::Header(h), true) => {
                    if h.format != BUNDLE_FORMAT {
                        return Err(bad(
                            line,
                            format!("format {:?} is not {BUNDLE_FORMAT:?}", h.format),
                        ));
                    }
                    if h.bundle_version != BUNDLE_VERSION {
                        return Err(bad(
                            line,
                            format!(
                                "bundle version {}, this build reads {BUNDLE_VERSION}",
                                h.bundle_version
                            ),
                        ));
                    }
                    v::version("bundle", h.schema_version).map_err(|e| bad(line, e.to_string()))?;
                }
                (_, true) => {
                    return Err(bad(line, "the first line must be the bundle header".into()));
                }
                (Record::Header(_), false) => return Err(bad(line, "a second header".into())),
                (Record::Mesh(m), false) => {
                    m.mesh
                        .validate()
                        .map_err(|e| bad(line, format!("mesh: {e}")))?;
                    let actual = ContentHash::of_bytes(&rows::cbor("mesh", &m.mesh)?);
                    if actual != m.hash {
                        return Err(bad(
                            line,
                            format!("mesh hash {} does not match its content ({actual})", m.hash),
                        ));
                    }
                }
                (Record::Skill(s), false) => {
                    s.validate().map_err(|e| {
                        bad(line, format!("skill {}@{}: {e}", s.skill_id, s.version))
                    })?;
                    if s.supersedes != s.version.checked_sub(1).filter(|&p| p > 0) {
                        return Err(bad(
                            line,
                            format!(
                                "skill {}@{} supersedes {:?}",
                                s.skill_id, s.version, s.supersedes
                            ),
                        ));
                    }
                }
                (Record::Plan(p), false) => {
                    p.validate()
                        .map_err(|e| bad(line, format!("plan {}: {e}", p.plan_id)))?;
                }
                (Record::End(e), false) => {
                    let data = (records.len() - 1) as u64;
                    if e.records != data {
                        return Err(bad(
                            line,
                            format!(
                                "end record counts {} records, the bundle has {data}",
                                e.records
                            ),
                        ));
                    }
                    ended = true;
                }
            }
            records.push((line, record));
        }
        if records.is_empty() {
            return Err(bad(1, "empty file".into()));
        }
        if !ended {
            return Err(bad(
                records.last().map_or(1, |(l, _)| *l),
                "no end record: the bundle is truncated".into(),
            ));
        }

        // Phase 2: write everything in one transaction.
        let mut summary = ImportSummary::default();
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?;
        let mut skills: Vec<(usize, Box<Skill>)> = Vec::new();
        let mut plans: Vec<(usize, Plan)> = Vec::new();
        for (line, record) in records {
            match record {
                Record::Mesh(m) => {
                    let body = rows::cbor("mesh", &m.mesh)?;
                    put_mesh(&tx, &m.hash, &body, &m.mesh)?;
                    if tx.changes() > 0 {
                        summary.meshes_added += 1;
                    } else {
                        summary.already_present += 1;
                    }
                }
                Record::Skill(s) => skills.push((line, s)),
                Record::Plan(p) => plans.push((line, p)),
                Record::Header(_) | Record::End(_) => {}
            }
        }
        skills.sort_by(|a, b| (&a.1.skill_id, a.1.version).cmp(&(&b.1.skill_id, b.1.version)));
        let mut latest: HashMap<String, u32> = HashMap::new();
        for (line, s) in skills {
            let stored: Option<String> = tx
                .query_row(
                    "SELECT content_hash FROM skills WHERE skill_id = ?1 AND version = ?2",
                    params![s.skill_id, s.version],
                    |r| r.get(0),
                )
                .optional()?;
            match stored {
                Some(h) if h == s.content_hash.as_str() => {
                    summary.already_present += 1;
                    continue;
                }
                Some(h) => {
                    return Err(bad(
                        line,
                        BankError::VersionConflict {
                            skill_id: s.skill_id.clone(),
                            version: s.version,
                            stored: h,
                            given: s.content_hash.clone(),
                        }
                        .to_string(),
                    ));
                }
                None => {}
            }
            let newest = match latest.get(&s.skill_id) {
                Some(v) => *v,
                None => tx.query_row(
                    "SELECT COALESCE(MAX(version), 0) FROM skills WHERE skill_id = ?1",
                    [&s.skill_id],
                    |r| r.get(0),
                )?,
            };
            if s.version != newest + 1 {
                return Err(bad(
                    line,
                    format!(
                        "skill {} version {} does not follow version {newest} (versions are \
                         contiguous)",
                        s.skill_id, s.version
                    ),
                ));
            }
            let body = rows::cbor("skill content", &s.content)?;
            write_skill(
                &tx,
                &s,
                &body,
                to_i64("created_unix_ms", s.created_unix_ms)?,
            )
            .map_err(|e| bad(line, e.to_string()))?;
            append_event(
                &tx,
                s.status,
                &s.skill_id,
                s.version,
                &s.content_hash,
                to_i64("now_unix_ms", now_unix_ms)?,
            )?;
            latest.insert(s.skill_id.clone(), s.version);
            summary.skills_added += 1;
        }
        for (line, p) in plans {
            if put_plan(&tx, &p).map_err(|e| bad(line, e.to_string()))? {
                summary.plans_added += 1;
            } else {
                summary.already_present += 1;
            }
        }
        tx.commit()?;
        summary.embedded = self.index_embeddings()?;
        Ok(summary)
    }
}
