//! Skill programs: f_p and f_s of a manipulation constraint Φ_g (paper, "Skill Learner":
//! the VLM writes a program that estimates parameters from object properties P_o and generates
//! the waypoints χ of the slave keypoint in the master keypoint frame).
//!
//! A program is Rhai source run in a sandbox: a raw engine (no I/O, no time, no randomness,
//! no `eval`, no modules), limits on operations, nesting, sizes and wall time, on a worker
//! thread with a bounded stack ([`run_program`]); or, for untrusted programs, in a separate
//! process with OS limits as well ([`run_program_isolated`]). The same inputs give
//! bit-identical waypoints. The script API is documented in docs/FORMATS.md ("Skill programs").

mod api;
mod error;
mod free_parameters;
mod isolated;
mod limits;
mod output;
mod worker;

use std::collections::BTreeMap;

use nalgebra::Isometry3;
use rhai::{Dynamic, Map, Scope};
use serde::{Deserialize, Serialize};

pub use api::{Pose, ScriptWaypoint, interpolate, linspace};
pub use error::ProgramError;
pub use free_parameters::{FreeParameter, free_parameters};
pub use isolated::{
    SANDBOX_SUBCOMMAND, SandboxRequest, read_request, run_program_isolated, write_response,
};
pub use limits::{MIN_STACK_BYTES, ProgramLimits};
pub use output::{MAX_TRANSLATION_M, UNIT_TOLERANCE};

use crate::model::{ObjectProperties, ProgramLanguage, SkillProgram, Waypoint, pose};
use crate::validate::{self as v, Validate};

/// What a program runs on: the demo's (or the scene's) master and slave objects and their
/// keypoint frames ℱ, plus named parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProgramInputs {
    pub master: ObjectProperties,
    pub slave: ObjectProperties,
    /// object_from_keypoint of the master keypoint frame.
    #[serde(with = "pose")]
    pub master_keypoint: Isometry3<f64>,
    /// object_from_keypoint of the slave keypoint frame.
    #[serde(with = "pose")]
    pub slave_keypoint: Isometry3<f64>,
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
}

/// Most named parameters of one run.
pub const MAX_PARAMS: usize = 1024;

impl ProgramInputs {
    /// Refuses non-finite poses, bad object properties and bad parameters.
    pub fn check(&self) -> Result<(), ProgramError> {
        let invalid = |e: v::ValidationError| ProgramError::InvalidInput {
            field: "inputs".into(),
            reason: e.to_string(),
        };
        self.master
            .validate()
            .map_err(|e| invalid(v::prefix("master", e)))?;
        self.slave
            .validate()
            .map_err(|e| invalid(v::prefix("slave", e)))?;
        v::pose("master_keypoint", &self.master_keypoint).map_err(invalid)?;
        v::pose("slave_keypoint", &self.slave_keypoint).map_err(invalid)?;
        v::items("params", self.params.len(), MAX_PARAMS).map_err(invalid)?;
        for (name, value) in &self.params {
            v::name(&format!("params[{name:?}]"), name).map_err(invalid)?;
            v::finite(&format!("params.{name}"), *value).map_err(invalid)?;
        }
        Ok(())
    }
}

/// Runs a skill program on `inputs` and returns its waypoints (the slave keypoint in the
/// master keypoint frame), checked. Every failure is a [`ProgramError`], never a panic.
pub fn run_program(
    program: &SkillProgram,
    inputs: &ProgramInputs,
    limits: &ProgramLimits,
) -> Result<Vec<Waypoint>, ProgramError> {
    precheck(program, limits)?;
    inputs.check()?;
    let source = program.source.clone();
    let inputs = inputs.clone();
    let job_limits = limits.clone();
    worker::run_on_worker(limits, move |deadline| {
        let engine = api::engine(&job_limits, deadline);
        let mut scope = scope(&inputs);
        let ast = engine
            .compile_with_scope(&scope, &source)
            .map_err(|e| error::from_parse(&e, &job_limits))?;
        let value = engine
            .eval_ast_with_scope::<Dynamic>(&mut scope, &ast)
            .map_err(|e| error::from_eval(&e, &job_limits))?;
        output::waypoints(value, job_limits.max_waypoints)
    })
}

/// Compiles a Rhai program without running it (syntax, nesting, names of the inputs), under
/// the default limits.
pub fn check_program(source: &str) -> Result<(), ProgramError> {
    let limits = ProgramLimits::default();
    check_source_size(source, &limits)?;
    let source = source.to_owned();
    let job_limits = limits.clone();
    worker::run_on_worker(&limits, move |deadline| {
        let engine = api::engine(&job_limits, deadline);
        engine
            .compile_with_scope(&scope(&placeholder_inputs()), &source)
            .map(|_| ())
            .map_err(|e| error::from_parse(&e, &job_limits))
    })
}

fn precheck(program: &SkillProgram, limits: &ProgramLimits) -> Result<(), ProgramError> {
    limits.check()?;
    if program.language != ProgramLanguage::Rhai {
        return Err(ProgramError::UnsupportedLanguage {
            language: format!("{:?}", program.language).to_lowercase(),
        });
    }
    check_source_size(&program.source, limits)
}

fn check_source_size(source: &str, limits: &ProgramLimits) -> Result<(), ProgramError> {
    if source.len() > limits.max_source_bytes {
        return Err(ProgramError::TooLarge {
            what: format!(
                "source of {} bytes (at most {})",
                source.len(),
                limits.max_source_bytes
            ),
        });
    }
    Ok(())
}

/// The script's constants: `master`, `slave`, `master_keypoint`, `slave_keypoint`, `params`.
fn scope(inputs: &ProgramInputs) -> Scope<'static> {
    let mut scope = Scope::new();
    scope.push_constant("master", object(&inputs.master));
    scope.push_constant("slave", object(&inputs.slave));
    scope.push_constant("master_keypoint", Pose(inputs.master_keypoint));
    scope.push_constant("slave_keypoint", Pose(inputs.slave_keypoint));
    let params: Map = inputs
        .params
        .iter()
        .map(|(k, v)| (k.as_str().into(), Dynamic::from_float(*v)))
        .collect();
    scope.push_constant("params", params);
    scope
}

/// `#{ name, category, size: [sx, sy, sz], bbox: Pose }` of an object.
fn object(p: &ObjectProperties) -> Map {
    let mut m = Map::new();
    m.insert("name".into(), p.name.clone().into());
    m.insert("category".into(), p.category.clone().into());
    let size: rhai::Array = p
        .bbox_size_m
        .iter()
        .map(|&s| Dynamic::from_float(s))
        .collect();
    m.insert("size".into(), size.into());
    m.insert("bbox".into(), Dynamic::from(Pose(p.object_from_bbox)));
    m
}

fn placeholder_inputs() -> ProgramInputs {
    let object = |name: &str| ObjectProperties {
        name: name.into(),
        category: name.into(),
        bbox_size_m: [0.1, 0.1, 0.1],
        object_from_bbox: Isometry3::identity(),
        mesh: None,
        perceived_symmetry: None,
    };
    ProgramInputs {
        master: object("master"),
        slave: object("slave"),
        master_keypoint: Isometry3::identity(),
        slave_keypoint: Isometry3::identity(),
        params: BTreeMap::new(),
    }
}

#[cfg(test)]
mod tests_hostile;
#[cfg(test)]
mod tests_positive;
