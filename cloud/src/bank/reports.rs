//! Run reports from the fleet (DESIGN.md "Report"): one row per run id, so a report delivered
//! twice counts once, and per-skill fleet statistics over them.

use fmimic_shared::model::{RunOutcome, RunReport};
use fmimic_shared::validate::Validate;
use rusqlite::{OptionalExtension, TransactionBehavior, params};
use serde::{Deserialize, Serialize};

use super::rows::{self, to_i64};
use super::{Bank, BankError};

/// What storing a report did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReportStored {
    New,
    /// A report with this run id was stored already (same or other content: the first wins).
    Duplicate,
}

/// Fleet statistics of one skill version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkillFleetStats {
    pub skill_id: String,
    pub skill_version: u32,
    pub runs: u64,
    pub successes: u64,
    pub robots: u64,
    pub mean_corrections: f64,
}

/// Counts over every stored report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReportTotals {
    pub runs: u64,
    pub successes: u64,
    pub robots: u64,
}

impl Bank {
    /// Stores a run report unless its run id is stored already.
    pub fn insert_report(
        &mut self,
        report: &RunReport,
        now_unix_ms: u64,
    ) -> Result<ReportStored, BankError> {
        report.validate().map_err(|source| BankError::Invalid {
            what: format!("run report {:?}", report.run_id),
            source,
        })?;
        let body = rows::cbor("run report", report)?;
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?;
        let inserted = tx.execute(
            "INSERT INTO fleet_reports (run_id, robot, task_text, started_unix_ms,
                 received_unix_ms, duration_s, success, body)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8) ON CONFLICT (run_id) DO NOTHING",
            params![
                report.run_id,
                report.robot,
                report.task_text,
                to_i64("started_unix_ms", report.started_unix_ms)?,
                to_i64("received_unix_ms", now_unix_ms)?,
                report.duration_s,
                report.outcome == RunOutcome::Success,
                body
            ],
        )?;
        if inserted == 0 {
            return Ok(ReportStored::Duplicate);
        }
        for (i, s) in report.subtasks.iter().enumerate() {
            tx.execute(
                "INSERT INTO fleet_report_skills (run_id, position, skill_id, skill_version,
                     success, corrections) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![
                    report.run_id,
                    i as i64,
                    s.skill_id,
                    s.skill_version,
                    s.outcome == RunOutcome::Success,
                    s.corrections
                ],
            )?;
        }
        tx.commit()?;
        Ok(ReportStored::New)
    }

    /// A stored report by run id.
    pub fn report(&self, run_id: &str) -> Result<Option<RunReport>, BankError> {
        let body: Option<Vec<u8>> = self
            .conn
            .query_row(
                "SELECT body FROM fleet_reports WHERE run_id = ?1",
                [run_id],
                |r| r.get(0),
            )
            .optional()?;
        body.map(|b| rows::from_cbor(&format!("run report {run_id}"), &b))
            .transpose()
    }

    /// Every stored report's run id, oldest start first.
    pub fn report_run_ids(&self) -> Result<Vec<String>, BankError> {
        let mut stmt = self
            .conn
            .prepare_cached("SELECT run_id FROM fleet_reports ORDER BY started_unix_ms, run_id")?;
        let ids = stmt
            .query_map([], |r| r.get(0))?
            .collect::<Result<Vec<String>, _>>()?;
        Ok(ids)
    }

    pub fn report_totals(&self) -> Result<ReportTotals, BankError> {
        let (runs, successes, robots): (i64, Option<i64>, i64) = self.conn.query_row(
            "SELECT COUNT(*), SUM(success), COUNT(DISTINCT robot) FROM fleet_reports",
            [],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
        )?;
        Ok(ReportTotals {
            runs: runs as u64,
            successes: successes.unwrap_or(0) as u64,
            robots: robots as u64,
        })
    }

    /// Per skill version: runs that used it, successes of its subtask, distinct robots, mean
    /// corrections; by skill id then version.
    pub fn skill_fleet_stats(&self) -> Result<Vec<SkillFleetStats>, BankError> {
        let mut stmt = self.conn.prepare_cached(
            "SELECT s.skill_id, s.skill_version, COUNT(*), SUM(s.success),
                    COUNT(DISTINCT r.robot), AVG(s.corrections)
             FROM fleet_report_skills s JOIN fleet_reports r ON r.run_id = s.run_id
             GROUP BY s.skill_id, s.skill_version ORDER BY s.skill_id, s.skill_version",
        )?;
        let stats = stmt
            .query_map([], |r| {
                Ok(SkillFleetStats {
                    skill_id: r.get(0)?,
                    skill_version: r.get(1)?,
                    runs: r.get::<_, i64>(2)? as u64,
                    successes: r.get::<_, Option<i64>>(3)?.unwrap_or(0) as u64,
                    robots: r.get::<_, i64>(4)? as u64,
                    mean_corrections: r.get::<_, Option<f64>>(5)?.unwrap_or(0.0),
                })
            })?
            .collect::<Result<Vec<_>, _>>()?;
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use std::collections::BTreeMap;

    use fmimic_shared::model::{RunOutcome, RunReport, SubtaskReport};
    use fmimic_shared::validate::SCHEMA_VERSION;

    use super::*;

    fn report(run_id: &str, robot: &str, ok: bool) -> RunReport {
        let outcome = if ok {
            RunOutcome::Success
        } else {
            RunOutcome::Failure {
                reason: "dropped the cup".into(),
            }
        };
        RunReport {
            schema_version: SCHEMA_VERSION,
            run_id: run_id.into(),
            robot: robot.into(),
            task_text: "pick up the cup".into(),
            started_unix_ms: 1_000,
            duration_s: 2.5,
            outcome: outcome.clone(),
            subtasks: vec![SubtaskReport {
                subtask_text: "grasp the cup".into(),
                skill_id: "grasp-the-cup".into(),
                skill_version: 1,
                outcome,
                corrections: u32::from(!ok),
            }],
            step_timings_s: BTreeMap::new(),
            log: None,
            sim_success: None,
        }
    }

    #[test]
    fn a_report_delivered_twice_counts_once() {
        let mut bank = Bank::open_in_memory().unwrap();
        let r = report("run-1", "r1", true);
        assert_eq!(bank.insert_report(&r, 5).unwrap(), ReportStored::New);
        assert_eq!(bank.insert_report(&r, 6).unwrap(), ReportStored::Duplicate);
        // Another content under the same run id does not replace the first.
        let other = report("run-1", "r1", false);
        assert_eq!(
            bank.insert_report(&other, 7).unwrap(),
            ReportStored::Duplicate
        );
        assert_eq!(bank.report("run-1").unwrap(), Some(r));
        assert_eq!(bank.report("run-2").unwrap(), None);
        assert_eq!(
            bank.report_totals().unwrap(),
            ReportTotals {
                runs: 1,
                successes: 1,
                robots: 1
            }
        );
    }

    #[test]
    fn fleet_statistics_per_skill_version() {
        let mut bank = Bank::open_in_memory().unwrap();
        bank.insert_report(&report("a", "r1", true), 1).unwrap();
        bank.insert_report(&report("b", "r2", false), 1).unwrap();
        bank.insert_report(&report("c", "r2", true), 1).unwrap();
        let stats = bank.skill_fleet_stats().unwrap();
        assert_eq!(stats.len(), 1);
        let s = &stats[0];
        assert_eq!((s.runs, s.successes, s.robots), (3, 2, 2));
        assert!((s.mean_corrections - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(bank.report_run_ids().unwrap(), ["a", "b", "c"]);
    }

    #[test]
    fn an_invalid_report_is_refused() {
        let mut bank = Bank::open_in_memory().unwrap();
        let mut r = report("run-x", "r1", true);
        r.duration_s = f64::NAN;
        assert!(matches!(
            bank.insert_report(&r, 1),
            Err(BankError::Invalid { .. })
        ));
    }
}
