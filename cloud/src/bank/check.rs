//! A full consistency check of a bank file: SQLite's own integrity check, foreign keys, and
//! every record decoded and checked against its content hash.

use fmimic_shared::model::ContentHash;
use fmimic_shared::validate::Validate;
use serde::Serialize;

use super::rows::RawSkill;
use super::{Bank, BankError};

/// What [`Bank::check`] found.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CheckReport {
    /// `PRAGMA integrity_check` output: `["ok"]` when healthy.
    pub integrity: Vec<String>,
    pub foreign_key_violations: usize,
    pub skills: usize,
    pub meshes: usize,
    pub plans: usize,
    pub events: u64,
    /// Records that failed to decode, validate or hash-check, or lost a linked record.
    pub problems: Vec<String>,
}

impl CheckReport {
    pub fn is_ok(&self) -> bool {
        self.integrity == ["ok"] && self.foreign_key_violations == 0 && self.problems.is_empty()
    }
}

impl Bank {
    /// Checks the whole database; problems are reported, not returned as errors.
    pub fn check(&self) -> Result<CheckReport, BankError> {
        let mut report = CheckReport::default();
        {
            let mut stmt = self.conn.prepare("PRAGMA integrity_check")?;
            report.integrity = stmt
                .query_map([], |r| r.get::<_, String>(0))?
                .collect::<Result<_, _>>()?;
        }
        {
            let mut stmt = self.conn.prepare("PRAGMA foreign_key_check")?;
            report.foreign_key_violations = stmt.query_map([], |_| Ok(()))?.count();
        }
        let raws: Vec<RawSkill> = {
            let mut stmt = self.conn.prepare(&format!(
                "SELECT {} FROM skills ORDER BY skill_id, version",
                super::rows::SKILL_COLUMNS
            ))?;
            stmt.query_map([], RawSkill::from_row)?
                .collect::<Result<_, _>>()?
        };
        report.skills = raws.len();
        let mut previous: Option<(String, u32)> = None;
        for raw in raws {
            let name = format!("skill {}@{}", raw.skill_id, raw.version);
            let skill = match raw.decode() {
                Ok(s) => s,
                Err(e) => {
                    report.problems.push(e.to_string());
                    continue;
                }
            };
            if let Err(e) = skill.validate() {
                report.problems.push(format!("{name}: {e}"));
            }
            let expected_prev = match &previous {
                Some((id, v)) if *id == skill.skill_id => Some(*v),
                _ => None,
            };
            if skill.version != expected_prev.map_or(1, |v| v + 1)
                || skill.supersedes != expected_prev
            {
                report.problems.push(format!(
                    "{name}: version chain broken (supersedes {:?}, previous {:?})",
                    skill.supersedes, expected_prev
                ));
            }
            previous = Some((skill.skill_id.clone(), skill.version));
            for h in [&skill.content.master.mesh, &skill.content.slave.mesh]
                .into_iter()
                .flatten()
            {
                let linked: bool = self.conn.query_row(
                    "SELECT EXISTS (SELECT 1 FROM skill_meshes sm JOIN meshes m
                       ON m.hash = sm.mesh_hash
                     WHERE sm.skill_id = ?1 AND sm.version = ?2 AND sm.mesh_hash = ?3)",
                    rusqlite::params![skill.skill_id, skill.version, h.as_str()],
                    |r| r.get(0),
                )?;
                if !linked {
                    report
                        .problems
                        .push(format!("{name}: mesh {h} is not stored or not linked"));
                }
            }
        }
        let hashes: Vec<String> = {
            let mut stmt = self.conn.prepare("SELECT hash FROM meshes ORDER BY hash")?;
            stmt.query_map([], |r| r.get(0))?
                .collect::<Result<_, _>>()?
        };
        report.meshes = hashes.len();
        for h in hashes {
            let checked = super::rows::hash_from_str(&format!("mesh {h}"), h)
                .and_then(|hash: ContentHash| self.mesh(&hash).map(|m| (hash, m)));
            match checked {
                Ok((hash, mesh)) => {
                    if let Err(e) = mesh.validate() {
                        report.problems.push(format!("mesh {hash}: {e}"));
                    }
                }
                Err(e) => report.problems.push(e.to_string()),
            }
        }
        {
            // Both texts of a version are embedded together, or not at all.
            let mut stmt = self.conn.prepare(
                "SELECT skill_id, version, model, COUNT(*) FROM skill_embeddings
                 GROUP BY skill_id, version, model HAVING COUNT(*) != 2",
            )?;
            let partial: Vec<(String, u32, String, i64)> = stmt
                .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))?
                .collect::<Result<_, _>>()?;
            for (id, v, model, n) in partial {
                report
                    .problems
                    .push(format!("skill {id}@{v}: {n} of 2 embeddings with {model}"));
            }
        }
        match self.plans() {
            Ok(plans) => report.plans = plans.len(),
            Err(e) => report.problems.push(e.to_string()),
        }
        report.events = self
            .conn
            .query_row("SELECT COUNT(*) FROM events", [], |r| r.get::<_, i64>(0))?
            as u64;
        Ok(report)
    }
}
