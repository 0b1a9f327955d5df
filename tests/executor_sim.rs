//! The edge executor on the real simulator (bridge on stdio, no Zenoh): a skill learned from one
//! recorded demo runs on fresh seeds and the task's own success predicate holds; a grasp that
//! misses triggers a correction; a NaN perceived pose is an error value; the bridge's
//! per-episode perception bias is the size asked for.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;

use fmimic::run_local::{LocalRun, Perception, load_skills, run_on, stdio_sim_robot};
use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_edge::executor::{ExecutorError, ExecutorParams, InMemorySkills, RunInputs, run_task};
use fmimic_edge::robot::{Motion, ObjectBox, Observation, Robot, RobotError, Variant};
use nalgebra::{Isometry3, Vector3};

/// Perception without noise or bias: the sim's poses as they are.
const EXACT: Perception = Perception {
    noise_mm: 0.0,
    noise_deg: 0.0,
    bias_mm: 0.0,
    bias_deg: 0.0,
};

fn learned(task: &str) -> InMemorySkills {
    // Tests run in parallel and two may learn the same task: one folder each.
    static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("fmimic-exec-{}-{task}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let demo = dir.join("demo.mcap");
    let request = fmimic::sim::RecordRequest {
        task,
        variant: "seen",
        seed: 0,
        width: 320,
        height: 240,
        fps: 10.0,
        extra: &[],
    };
    assert!(
        fmimic::sim::record(&request, &demo).unwrap(),
        "{task}: demonstrator failed"
    );
    let (task_learned, _) =
        fmimic::learn::learn_demos(&[demo], None, &OfflineReasoner::default()).unwrap();
    let file = fmimic::learn::LearnedTaskFile {
        plan: task_learned.plan.clone(),
        skills: task_learned
            .skills
            .iter()
            .map(|s| (s.skill_id.clone(), s.content.clone()))
            .collect(),
    };
    let path = dir.join("skills.json");
    std::fs::write(&path, serde_json::to_string(&file).unwrap()).unwrap();
    let source = load_skills(&[path]).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    source
}

fn run_seeds(task: &str, instruction: &str, seeds: std::ops::Range<u64>) -> Vec<bool> {
    let source = learned(task);
    let mut robot = stdio_sim_robot("exec-test", Perception::default()).unwrap();
    seeds
        .map(|seed| {
            let run = LocalRun {
                skills: vec![],
                task: task.into(),
                variant: Variant::Seen,
                seed,
                instruction: instruction.into(),
                perception: Perception::default(),
                log: None,
            };
            let r = run_on(&mut robot, &source, &run, None).unwrap();
            eprintln!(
                "{task} seed {seed}: {} ({:?}) timings {:?}",
                r.success, r.report.outcome, r.report.step_timings_s
            );
            assert!(r.report.log.is_some());
            for step in ["plan", "retrieve", "adapt", "feasibility", "execute"] {
                assert!(r.report.step_timings_s.contains_key(step), "{step} missing");
            }
            r.success
        })
        .collect()
}

// Seeds 1000–1002 were never demonstrated; with perception noise (σ 5 mm / 2°), at least two
// of three must succeed by the task's own predicate.
#[test]
fn pick_up_cup_runs_on_new_seeds() {
    let ok = run_seeds("pick_up_cup", "pick up the cup", 1000..1003);
    assert!(ok.iter().filter(|s| **s).count() >= 2, "{ok:?}");
}

#[test]
fn press_button_runs_on_new_seeds() {
    let ok = run_seeds("press_button", "press the button", 1000..1003);
    assert!(ok.iter().filter(|s| **s).count() >= 2, "{ok:?}");
}

#[test]
fn take_lid_off_saucepan_runs_on_new_seeds() {
    let ok = run_seeds(
        "take_lid_off_saucepan",
        "take the lid off the saucepan",
        1000..1003,
    );
    assert!(ok.iter().filter(|s| **s).count() >= 2, "{ok:?}");
}

// A hinged door (origin on its hinge axis) from one demo: the grasp frame is taken when the
// handle starts to move, so the approach comes down onto the handle and the pull follows the
// whole arc. Seeds 1000–1002 with perception noise: at least two of three open it past 45°.
#[test]
fn open_door_runs_on_new_seeds() {
    let ok = run_seeds("open_door", "open the door", 1000..1003);
    assert!(ok.iter().filter(|s| **s).count() >= 2, "{ok:?}");
}

/// A robot whose first grasp slips: the fingers close on nothing once, the sim runs the rest.
struct FirstGraspMisses<R> {
    inner: R,
    closes: u32,
}

impl<R: Robot> Robot for FirstGraspMisses<R> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn reset(&mut self, t: &str, v: Variant, s: u64) -> Result<Observation, RobotError> {
        self.inner.reset(t, v, s)
    }
    fn observe(&mut self) -> Result<Observation, RobotError> {
        self.inner.observe()
    }
    fn move_to(&mut self, p: &Isometry3<f64>, v: f64, w: f64) -> Result<Motion, RobotError> {
        self.inner.move_to(p, v, w)
    }
    fn move_until_contact(
        &mut self,
        d: &Vector3<f64>,
        m: f64,
        s: f64,
        f: f64,
    ) -> Result<Motion, RobotError> {
        self.inner.move_until_contact(d, m, s, f)
    }
    fn set_gripper(&mut self, width_m: f64, max_force_n: f64) -> Result<Motion, RobotError> {
        let mut m = self.inner.set_gripper(width_m, max_force_n)?;
        if width_m < 0.01 {
            self.closes += 1;
            if self.closes == 1 {
                // The object is not between the fingers: they close fully.
                m.observation.gripper.width_m = 0.0;
            }
        }
        Ok(m)
    }
    fn query_success(&mut self) -> Result<bool, RobotError> {
        self.inner.query_success()
    }
    fn object_boxes(&mut self) -> Result<Vec<ObjectBox>, RobotError> {
        self.inner.object_boxes()
    }
}

#[test]
fn a_missed_grasp_is_corrected_by_grasping_again() {
    let source = learned("pick_up_cup");
    let mut robot = FirstGraspMisses {
        inner: stdio_sim_robot("exec-miss", EXACT).unwrap(),
        closes: 0,
    };
    let run = LocalRun {
        skills: vec![],
        task: "pick_up_cup".into(),
        variant: Variant::Seen,
        seed: 1001,
        instruction: "pick up the cup".into(),
        perception: EXACT,
        log: None,
    };
    let r = run_on(&mut robot, &source, &run, None).unwrap();
    eprintln!("{:#?}", r.report);
    assert_eq!(robot.closes, 2, "one grasp, one re-grasp");
    assert_eq!(r.report.subtasks[0].corrections, 1);
    assert!(r.report.step_timings_s.contains_key("correct"));
    assert!(r.success, "the re-grasp picks the cup up");
}

/// A perception that reports NaN for an object.
struct NanPerception<R>(R);

impl<R: Robot> Robot for NanPerception<R> {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn reset(&mut self, t: &str, v: Variant, s: u64) -> Result<Observation, RobotError> {
        self.0.reset(t, v, s)
    }
    fn observe(&mut self) -> Result<Observation, RobotError> {
        let mut o = self.0.observe()?;
        o.objects[0].world_from_object.translation.vector.x = f64::NAN;
        Ok(o)
    }
    fn move_to(&mut self, p: &Isometry3<f64>, v: f64, w: f64) -> Result<Motion, RobotError> {
        self.0.move_to(p, v, w)
    }
    fn move_until_contact(
        &mut self,
        d: &Vector3<f64>,
        m: f64,
        s: f64,
        f: f64,
    ) -> Result<Motion, RobotError> {
        self.0.move_until_contact(d, m, s, f)
    }
    fn set_gripper(&mut self, w: f64, f: f64) -> Result<Motion, RobotError> {
        self.0.set_gripper(w, f)
    }
    fn query_success(&mut self) -> Result<bool, RobotError> {
        self.0.query_success()
    }
}

#[test]
fn a_nan_perceived_pose_is_a_clear_error() {
    let source = learned("press_button");
    let mut robot = NanPerception(stdio_sim_robot("exec-nan", EXACT).unwrap());
    robot.reset("press_button", Variant::Seen, 5).unwrap();
    let reasoner = OfflineReasoner::default();
    let inputs = RunInputs {
        instruction: "press the button",
        source: &source,
        reasoner: &reasoner,
        embedder: None,
        perceived_properties: &BTreeMap::new(),
        run_id: "nan-test",
    };
    match run_task(&mut robot, inputs, &ExecutorParams::default()) {
        Err(ExecutorError::BadPerceivedPose { name, .. }) => assert!(!name.is_empty()),
        other => panic!("expected BadPerceivedPose, got {other:?}"),
    }
}

#[test]
fn the_bridge_biases_every_object_by_the_size_asked_for() {
    let biased = Perception {
        bias_mm: 20.0,
        bias_deg: 6.0,
        ..EXACT
    };
    let mut exact = stdio_sim_robot("exec-exact", EXACT).unwrap();
    let mut robot = stdio_sim_robot("exec-bias", biased).unwrap();
    let truth = exact.reset("stack_block", Variant::Seen, 3).unwrap();
    let first = robot.reset("stack_block", Variant::Seen, 3).unwrap();
    let again = robot.observe().unwrap();
    assert!(truth.objects.len() >= 2, "{:?}", truth.objects);
    for seen in [&first, &again] {
        assert_eq!(seen.objects.len(), truth.objects.len());
        for (t, o) in truth.objects.iter().zip(&seen.objects) {
            assert_eq!(t.name, o.name);
            let (t, o) = (&t.world_from_object, &o.world_from_object);
            let offset = (o.translation.vector - t.translation.vector).norm();
            assert!((offset - 0.020).abs() < 1e-9, "{offset} m");
            let angle = o.rotation.angle_to(&t.rotation);
            assert!((angle - 6f64.to_radians()).abs() < 1e-6, "{angle} rad");
        }
    }
    // Drawn once for the episode: without noise every reply carries the same error.
    assert_eq!(first.objects, again.objects);
    let bad = Perception {
        bias_mm: -1.0,
        ..EXACT
    };
    let e = stdio_sim_robot("exec-bad", bad).unwrap_err().to_string();
    assert!(e.starts_with("--bias-mm -1"), "{e}");
}
