//! Zenoh key expressions of fmimic (DESIGN.md "Zenoh"), all under a configurable prefix.
//!
//! | key | who | what |
//! |---|---|---|
//! | `<p>/bank/skills/<skill>/<version>` | cloud puts; queryable | skill records |
//! | `<p>/bank/plans/<plan>` | cloud | plan records |
//! | `<p>/bank/query` | cloud queryable | retrieval requests → ranked skills |
//! | `<p>/bank/events` | cloud publishes | published / retired skill versions |
//! | `<p>/learn/<job>` | cloud queryable | learn jobs and their progress |
//! | `<p>/sim/<worker>/<op>` | sim workers | scene reset / batched rollout queryables |
//! | `<p>/fleet/<robot>` | edge liveliness token | fleet membership |
//! | `<p>/fleet/<robot>/reports/<run>` | edge puts | run outcomes |
//! | `<p>/robot/<robot>/<op>` | robot bridge | commands, state, force, perceived poses |
//! | `<p>/bank/events/since/<seq>` | cloud queryable | the event log after `seq` (resync) |
//! | `<p>/cloud/<name>` | cloud liveliness token | a cloud service is up |
//! | `<p>/cloud/<name>/status` | cloud queryable | fleet members and report counts (JSON) |
//! | `<p>/edge/<robot>/run` | edge queryable | `RunRequest` → `RunReply` |

use crate::validate::{self, ValidationError};

/// The default key prefix.
pub const DEFAULT_PREFIX: &str = "fmimic";

/// Operations a robot bridge serves under `<p>/robot/<robot>/<op>`.
pub mod robot_op {
    /// Queryable taking a `RobotRequest`, replying a `RobotReply`.
    pub const COMMAND: &str = "command";
    /// Publication of `RobotState` at the bridge's rate.
    pub const STATE: &str = "state";
}

/// Operations a sim worker serves under `<p>/sim/<worker>/<op>`.
pub mod sim_op {
    pub const RESET: &str = "reset";
    pub const ROLLOUT: &str = "rollout";
}

/// Builds the keys of one deployment. Every variable segment is checked to be a plain name,
/// so a robot called `*` or `a/b` cannot address keys that are not its own.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Default for Keys {
    fn default() -> Self {
        Self {
            prefix: DEFAULT_PREFIX.to_owned(),
        }
    }
}

impl Keys {
    /// A prefix of one or more `/`-separated names.
    pub fn new(prefix: &str) -> Result<Self, ValidationError> {
        for segment in prefix.split('/') {
            validate::name("key prefix", segment)?;
        }
        Ok(Self {
            prefix: prefix.to_owned(),
        })
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    fn key(&self, parts: &[(&str, &str)]) -> Result<String, ValidationError> {
        let mut key = self.prefix.clone();
        for (what, part) in parts {
            if !what.is_empty() {
                validate::name(what, part)?;
            }
            key.push('/');
            key.push_str(part);
        }
        Ok(key)
    }

    pub fn bank_skill(&self, skill_id: &str, version: u32) -> Result<String, ValidationError> {
        self.key(&[
            ("", "bank"),
            ("", "skills"),
            ("skill_id", skill_id),
            ("", &version.to_string()),
        ])
    }

    /// All versions of every skill: `<p>/bank/skills/**`.
    pub fn bank_skills_all(&self) -> String {
        format!("{}/bank/skills/**", self.prefix)
    }

    pub fn bank_plan(&self, plan_id: &str) -> Result<String, ValidationError> {
        self.key(&[("", "bank"), ("", "plans"), ("plan_id", plan_id)])
    }

    pub fn bank_plans_all(&self) -> String {
        format!("{}/bank/plans/*", self.prefix)
    }

    pub fn bank_query(&self) -> String {
        format!("{}/bank/query", self.prefix)
    }

    pub fn bank_events(&self) -> String {
        format!("{}/bank/events", self.prefix)
    }

    pub fn learn_job(&self, job_id: &str) -> Result<String, ValidationError> {
        self.key(&[("", "learn"), ("job_id", job_id)])
    }

    pub fn sim(&self, worker: &str, op: &str) -> Result<String, ValidationError> {
        self.key(&[("", "sim"), ("worker", worker), ("op", op)])
    }

    /// The liveliness token of a robot's edge agent.
    pub fn fleet_robot(&self, robot: &str) -> Result<String, ValidationError> {
        self.key(&[("", "fleet"), ("robot", robot)])
    }

    /// Every fleet member's token: `<p>/fleet/*`.
    pub fn fleet_all(&self) -> String {
        format!("{}/fleet/*", self.prefix)
    }

    pub fn fleet_report(&self, robot: &str, run_id: &str) -> Result<String, ValidationError> {
        self.key(&[
            ("", "fleet"),
            ("robot", robot),
            ("", "reports"),
            ("run_id", run_id),
        ])
    }

    /// Every report of every robot: `<p>/fleet/*/reports/*`.
    pub fn fleet_reports_all(&self) -> String {
        format!("{}/fleet/*/reports/*", self.prefix)
    }

    pub fn robot(&self, robot: &str, op: &str) -> Result<String, ValidationError> {
        self.key(&[("", "robot"), ("robot", robot), ("op", op)])
    }

    /// The event log after `seq`: `<p>/bank/events/since/<seq>`.
    pub fn bank_events_since(&self, after_seq: u64) -> String {
        format!("{}/bank/events/since/{after_seq}", self.prefix)
    }

    pub fn bank_events_since_all(&self) -> String {
        format!("{}/bank/events/since/*", self.prefix)
    }

    /// Parses `<p>/bank/events/since/<seq>` back into `seq`.
    pub fn parse_bank_events_since(&self, key: &str) -> Option<u64> {
        key.strip_prefix(&self.prefix)?
            .strip_prefix("/bank/events/since/")?
            .parse()
            .ok()
    }

    /// Parses `<p>/bank/plans/<plan>` back into the plan id.
    pub fn parse_bank_plan(&self, key: &str) -> Option<String> {
        let plan_id = key
            .strip_prefix(&self.prefix)?
            .strip_prefix("/bank/plans/")?;
        validate::name("plan_id", plan_id).ok()?;
        Some(plan_id.to_owned())
    }

    /// Parses `<p>/learn/<job>` back into the job id.
    pub fn parse_learn_job(&self, key: &str) -> Option<String> {
        let job_id = key.strip_prefix(&self.prefix)?.strip_prefix("/learn/")?;
        validate::name("job_id", job_id).ok()?;
        Some(job_id.to_owned())
    }

    pub fn learn_all(&self) -> String {
        format!("{}/learn/*", self.prefix)
    }

    /// The liveliness token of a cloud service.
    pub fn cloud(&self, name: &str) -> Result<String, ValidationError> {
        self.key(&[("", "cloud"), ("cloud", name)])
    }

    /// Every cloud service's token: `<p>/cloud/*`.
    pub fn cloud_all(&self) -> String {
        format!("{}/cloud/*", self.prefix)
    }

    /// A cloud service's status queryable.
    pub fn cloud_status(&self, name: &str) -> Result<String, ValidationError> {
        self.key(&[("", "cloud"), ("cloud", name), ("", "status")])
    }

    /// The run queryable of a robot's edge agent.
    pub fn edge_run(&self, robot: &str) -> Result<String, ValidationError> {
        self.key(&[("", "edge"), ("robot", robot), ("", "run")])
    }

    /// Parses `<p>/bank/skills/<skill>/<version>` back into its parts.
    pub fn parse_bank_skill(&self, key: &str) -> Option<(String, u32)> {
        let rest = key
            .strip_prefix(&self.prefix)?
            .strip_prefix("/bank/skills/")?;
        let (skill_id, version) = rest.split_once('/')?;
        validate::name("skill_id", skill_id).ok()?;
        Some((
            skill_id.to_owned(),
            version.parse().ok().filter(|&v| v > 0)?,
        ))
    }

    /// Parses `<p>/fleet/<robot>/reports/<run>` back into `(robot, run_id)`.
    pub fn parse_fleet_report(&self, key: &str) -> Option<(String, String)> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix("/fleet/")?;
        let (robot, rest) = rest.split_once('/')?;
        let run_id = rest.strip_prefix("reports/")?;
        validate::name("robot", robot).ok()?;
        validate::name("run_id", run_id).ok()?;
        Some((robot.to_owned(), run_id.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_match_the_design_table() {
        let k = Keys::default();
        assert_eq!(
            k.bank_skill("pour_cup", 3).unwrap(),
            "fmimic/bank/skills/pour_cup/3"
        );
        assert_eq!(k.bank_plan("p1").unwrap(), "fmimic/bank/plans/p1");
        assert_eq!(k.bank_query(), "fmimic/bank/query");
        assert_eq!(k.bank_events(), "fmimic/bank/events");
        assert_eq!(k.learn_job("job-7").unwrap(), "fmimic/learn/job-7");
        assert_eq!(
            k.sim("w0", sim_op::ROLLOUT).unwrap(),
            "fmimic/sim/w0/rollout"
        );
        assert_eq!(k.fleet_robot("r1").unwrap(), "fmimic/fleet/r1");
        assert_eq!(
            k.fleet_report("r1", "run-9").unwrap(),
            "fmimic/fleet/r1/reports/run-9"
        );
        assert_eq!(
            k.robot("r1", robot_op::COMMAND).unwrap(),
            "fmimic/robot/r1/command"
        );
    }

    #[test]
    fn wildcards_and_separators_are_refused_in_names() {
        let k = Keys::default();
        assert!(k.robot("*", robot_op::STATE).is_err());
        assert!(k.fleet_report("r1", "a/b").is_err());
        assert!(k.bank_skill("**", 1).is_err());
        assert!(Keys::new("site/a").is_ok());
        assert!(Keys::new("site//a").is_err());
    }

    #[test]
    fn parse_inverts_build() {
        let k = Keys::new("lab/x").unwrap();
        let key = k.bank_skill("open_drawer", 12).unwrap();
        assert_eq!(k.parse_bank_skill(&key), Some(("open_drawer".into(), 12)));
        let key = k.fleet_report("r3", "run-1").unwrap();
        assert_eq!(
            k.parse_fleet_report(&key),
            Some(("r3".into(), "run-1".into()))
        );
        assert_eq!(k.parse_bank_skill("lab/x/bank/skills/a/0"), None);
        assert_eq!(k.parse_bank_skill("other/bank/skills/a/1"), None);
    }
}
