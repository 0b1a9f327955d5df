//! One prompt per call: a system text saying what the paper's step asks (section names and
//! symbols as in the paper) and a user text carrying the step's inputs as JSON values, with the
//! images the paper shows the VLM (I_V, keyframes) attached as PNGs. Changing any text here
//! changes the answers a model gives: bump [`PROMPT_VERSION`] so that cached answers are not
//! replayed for a different prompt.

use fmimic_shared::reasoner::{
    ComparisonRequest, CorrectionRequest, GraspGroupingRequest, ManipulationConstraintRequest,
    PlanningRequest, SemanticFilterRequest, SubtaskRecognitionRequest, TaskRecognitionRequest,
};
use serde::Serialize;
use serde_json::{Value, json};

/// Part of every cache key.
pub const PROMPT_VERSION: u32 = 1;

const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

/// The call a prompt is for: `name` as in errors and logs, `id` for schemas and cache files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CallSpec {
    pub name: &'static str,
    pub id: &'static str,
}

pub const TASK_RECOGNITION: CallSpec = CallSpec {
    name: "task recognition",
    id: "recognize_task",
};
pub const SUBTASK_RECOGNITION: CallSpec = CallSpec {
    name: "subtask recognition",
    id: "recognize_subtasks",
};
pub const GRASP_GROUPING: CallSpec = CallSpec {
    name: "grasp grouping",
    id: "group_grasps",
};
pub const MANIPULATION_CONSTRAINT: CallSpec = CallSpec {
    name: "manipulation constraint",
    id: "manipulation_constraint",
};
pub const PLANNING: CallSpec = CallSpec {
    name: "planning",
    id: "plan",
};
pub const SEMANTIC_FILTER: CallSpec = CallSpec {
    name: "semantic filter",
    id: "filter_semantic",
};
pub const ITERATIVE_COMPARISON: CallSpec = CallSpec {
    name: "iterative comparison",
    id: "compare",
};
pub const FAILURE_CORRECTION: CallSpec = CallSpec {
    name: "failure correction",
    id: "correct",
};

/// A PNG that goes with the prompt, and the request field it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Image<'a> {
    pub field: &'static str,
    pub png: &'a [u8],
}

#[derive(Debug, Clone, PartialEq)]
pub struct Prompt<'a> {
    pub call: CallSpec,
    pub system: String,
    pub user: String,
    /// The request as JSON, images left out (they travel as `images`).
    pub request: Value,
    pub images: Vec<Image<'a>>,
}

/// A request the backend cannot send.
#[derive(Debug, Clone, PartialEq)]
pub struct BadRequest {
    pub what: &'static str,
}

impl Prompt<'_> {
    /// The request with each image replaced by its BLAKE3 hash and size: what the cache key
    /// is computed from.
    pub fn keyed_request(&self) -> Value {
        let mut v = self.request.clone();
        if let Value::Object(map) = &mut v {
            for image in &self.images {
                map.insert(
                    image.field.to_owned(),
                    json!({
                        "png_blake3": blake3::hash(image.png).to_hex().to_string(),
                        "bytes": image.png.len(),
                    }),
                );
            }
        }
        v
    }
}

const PREAMBLE: &str = "You are the reasoning module of FMimic, a system that learns \
fine-grained robot manipulation skills from a few RGB-D videos of a person and runs them on \
robots. Inputs come as JSON values. Poses are {translation: [x, y, z] in metres, \
rotation_xyzw: unit quaternion}; lengths are in metres, times in seconds. Object names are \
identifiers: copy them exactly, never invent new ones. Answer with exactly one JSON object \
that follows the required schema, no other text.";

/// What a skill program may use: the script API the offline reasoner's programs use
/// (`reasoner/offline/trajectory_families`).
const PROGRAM_CONTRACT: &str = "Skill programs are Rhai scripts (program.language \"rhai\"). \
A script sees master and slave, each with size: the bounding-box edge lengths [x, y, z] in \
metres. It builds poses with pose(x, y, z) and pose_axis_angle(x, y, z, ax, ay, az, angle_rad), \
composes them with *, and its last expression is the array of waypoint(t_s, pose): the slave \
keypoint in the master keypoint frame at time t_s. The part that computes parameters from \
master and slave is f_p, the loop that generates the waypoints is f_s. Example (a line): \
let p0 = [0.0, 0.0, -0.05]; let p1 = [0.0, 0.0, (0.5 * master.size[2])]; let n = 20; \
let out = []; for i in 0..n { let s = i.to_float() / (n - 1).to_float(); \
out.push(waypoint(2.0 * s, pose(p0[0] + (p1[0] - p0[0]) * s, p0[1] + (p1[1] - p0[1]) * s, \
p0[2] + (p1[2] - p0[2]) * s))); } out";

fn system(step: &str) -> String {
    format!("{PREAMBLE}\n\n{step}")
}

fn user(intro: &str, request: &Value) -> String {
    let inputs = serde_json::to_string_pretty(request).unwrap_or_else(|_| request.to_string());
    format!("{intro}\n\nInputs:\n{inputs}")
}

fn to_json<T: Serialize>(request: &T) -> Result<Value, BadRequest> {
    serde_json::to_value(request).map_err(|_| BadRequest {
        what: "request not representable as JSON",
    })
}

fn image<'a>(field: &'static str, png: Option<&'a Vec<u8>>) -> Result<Vec<Image<'a>>, BadRequest> {
    match png {
        None => Ok(Vec::new()),
        Some(png) if png.starts_with(PNG_SIGNATURE) => Ok(vec![Image { field, png }]),
        Some(_) => Err(BadRequest {
            what: "image is not a PNG (bad signature)",
        }),
    }
}

/// Paper "Task recognition": T_t, T_o = VLM(T_d, 𝒦).
pub fn task_recognition(request: &TaskRecognitionRequest) -> Result<Prompt<'static>, BadRequest> {
    let values = to_json(request)?;
    Ok(Prompt {
        call: TASK_RECOGNITION,
        system: system(
            "Step: task recognition. Keyframes were taken from a demonstration video every \
3 s and objects were detected on them (label, axis-aligned 3-D bounds min/max; in a z-up world \
frame when world_frame is true, else in the camera frame). Transcribe the demonstration into a \
task instruction task_text (for example \"make a pie\") and list the task-related objects with \
their spatial relations to the other task objects (kind: in, on or near; other: the other \
object's name), as in \"pie: (in plate)\". Use the detection labels as object names. When \
task_hint is given it is the instruction: keep its meaning.",
        ),
        user: user("Recognise the task of this demonstration.", &values),
        request: values,
        images: Vec::new(),
    })
}

/// Paper "Subtask recognition": T_τi, phase, O_m, O_s of every segment τ_i.
pub fn subtask_recognition(request: &SubtaskRecognitionRequest) -> Result<Prompt<'_>, BadRequest> {
    let images = image("keyframe_png", request.keyframe_png.as_ref())?;
    let values = to_json(&SubtaskRecognitionRequest {
        keyframe_png: None,
        ..request.clone()
    })?;
    Ok(Prompt {
        call: SUBTASK_RECOGNITION,
        system: system(
            "Step: subtask recognition. The demonstration was parsed into contact intervals \
between two entities (a, b, from begin_frame to end_frame at fps frames per second; \
hand_path_m is how far the demonstrator's hand moved). For every contact that is an \
interaction of the demonstrator give: contact (its 0-based index in contacts), a short \
subtask text, the phase and the master and slave objects, both among the contact's two \
entities. Grasp phase: the demonstrator reaches for and grasps the master object; the slave \
is the demonstrator itself (the value of hand). Manipulation phase: the held object is the \
slave and acts on the master object. Example: \"grasp the brush\" (grasp, master brush, \
slave hand), then \"put brush on pie\" (manipulation, master pie, slave brush). Leave out \
contacts that are no interaction of the demonstrator. A keyframe of the video is attached \
when available.",
        ),
        user: user("Label the segments of this demonstration.", &values),
        request: values,
        images,
    })
}

/// Paper "Learning with hierarchical constraint representations" (I): Φ_s and the grouping of
/// the grasp keypoint frames ℱ, a multiple-choice question over the index notes T_n.
pub fn grasp_grouping(request: &GraspGroupingRequest) -> Result<Prompt<'_>, BadRequest> {
    let images = image("image_png", request.image_png.as_ref())?;
    let values = to_json(&GraspGroupingRequest {
        image_png: None,
        ..request.clone()
    })?;
    Ok(Prompt {
        call: GRASP_GROUPING,
        system: system(
            "Step: grasping constraints. The grasp poses of the demonstrations are keypoint \
frames in the object's frame (object_from_keypoint), each with its index note T_n (index); \
when an image is attached they are drawn on the object, labelled with their index. Using your \
knowledge of how such objects are grasped, categorise the grasps into groups by the part of \
the object they hold (part: handle, rim, top, side, ...): every index in exactly one group, \
no empty group. Then state the semantic constraint: semantic.text is one sentence (for example \
\"grasp the mug by its handle\") and semantic.groups lists the parts it refers to. The object's \
properties (category, bounding-box size and pose) are given.",
        ),
        user: user("Group these grasps.", &values),
        request: values,
        images,
    })
}

/// Paper "Learning with hierarchical constraint representations" (II): Φ_s from I_V and the
/// subtask text; Φ_g as a skill program (f_p, f_s) from ℱ, χ and P_o.
pub fn manipulation_constraint(
    request: &ManipulationConstraintRequest,
) -> Result<Prompt<'_>, BadRequest> {
    let images = image("image_png", request.image_png.as_ref())?;
    let values = to_json(&ManipulationConstraintRequest {
        image_png: None,
        ..request.clone()
    })?;
    Ok(Prompt {
        call: MANIPULATION_CONSTRAINT,
        system: system(
            "Step: manipulation constraints. For the subtask, you get the master and slave \
objects' properties P_o (bounding-box sizes in metres, box pose in the object frame), their \
keypoint frames (master_keypoint, slave_keypoint, in their objects' frames), and for every \
demonstration the waypoints chi: the slave keypoint's pose in the master keypoint frame over \
time (compressed). demo_objects holds each demonstration's master and slave properties. When \
an image is attached it shows the waypoint paths drawn on the master object. (1) State the \
semantic constraint (semantic.text: one sentence; semantic.groups: the parts it names). \
(2) Write the geometric constraint as a skill program (program.source) in two parts: \
f_p derives the trajectory parameters from the object properties, f_s uses them to generate \
the sequence of slave waypoints in the master keypoint frame, so that the motion carries over \
to objects of other sizes and placements; name its trajectory family (program.family, for \
example line, spiral, rotation_about_axis). \
(3) high_precision is true when the motion needs contact refinement before its constrained \
part (an insertion with about 1 mm clearance). When feedback is given, your previous program \
was rejected for that reason: correct it.",
        ) + "\n\n"
            + PROGRAM_CONTRACT,
        user: user("Derive the constraints of this manipulation.", &values),
        request: values,
        images,
    })
}

/// Paper "High-level planning": T_τi and T_o, with the bank's plan as in-context example.
pub fn planning(request: &PlanningRequest) -> Result<Prompt<'static>, BadRequest> {
    let values = to_json(request)?;
    Ok(Prompt {
        call: PLANNING,
        system: system(
            "Step: high-level planning. You are a physically grounded task planner. Given an \
instruction and the objects the robot perceives (scene: labels with bounds in a z-up world \
frame), and, when present, the plan of the most similar task from the knowledge bank (example) \
as an in-context example, give the ordered actionable steps (subtasks: short imperative \
sentences in the example's style, each one grasp or one manipulation) and the task-related \
objects with their relations (kind in, on or near). Object names must be labels from the \
scene.",
        ),
        user: user("Plan this task.", &values),
        request: values,
        images: Vec::new(),
    })
}

/// Paper "Skill knowledge retrieval" (II): keep the N_Φ candidates whose Φ_s fit.
pub fn semantic_filter(request: &SemanticFilterRequest) -> Result<Prompt<'static>, BadRequest> {
    let values = to_json(request)?;
    Ok(Prompt {
        call: SEMANTIC_FILTER,
        system: system(
            "Step: semantic constraint filtering. Skills retrieved by text similarity are \
listed as candidates, each with the subtask it was learned for and its semantic constraint. \
Analyse which semantic constraints the queried subtask (subtask_text) requires and keep at \
most keep candidates whose constraints fit it, most relevant first, as 0-based indices into \
candidates, each at most once. Keep none when none fits.",
        ),
        user: user("Filter these candidates.", &values),
        request: values,
        images: Vec::new(),
    })
}

/// Paper "Iterative comparison": I^i against Î, giving Φ_s^{i+1}, Φ_g^{i+1}.
pub fn comparison(request: &ComparisonRequest) -> Result<Prompt<'_>, BadRequest> {
    let images = image("image_png", request.image_png.as_ref())?;
    let values = to_json(&ComparisonRequest {
        image_png: None,
        ..request.clone()
    })?;
    Ok(Prompt {
        call: ITERATIVE_COMPARISON,
        system: system(
            "Step: iterative comparison. A retrieved skill (reference_master, \
reference_slave, reference_semantic and its demonstrated waypoints reference_waypoints) is \
being adapted to the perceived objects (master, slave): the current semantic constraint and \
skill program give the waypoints in waypoints (drawn on the objects when an image is \
attached). Compare the adapted interaction with the reference: does it achieve the \
reference's intent on the new objects (coverage, contact, orientation, clearance)? If it \
does, answer converged true with the semantic constraint and program unchanged. Otherwise \
revise them (for example move a spiral's centre and shrink its radius so that it avoids a \
handle), answer converged false, and say in note what you changed and why.",
        ) + "\n\n"
            + PROGRAM_CONTRACT,
        user: user("Compare and revise this adaptation.", &values),
        request: values,
        images,
    })
}

/// Paper "Fine-grained action correction": object and end-effector poses → a corrective action.
pub fn correction(request: &CorrectionRequest) -> Result<Prompt<'static>, BadRequest> {
    let values = to_json(request)?;
    Ok(Prompt {
        call: FAILURE_CORRECTION,
        system: system(
            "Step: fine-grained action correction. Monitoring of the object poses found that \
a step failed: the master object should be at expected_object_in_world but is observed at \
observed_object_in_world; the gripper is at gripper_in_world and holding says whether it \
holds something. attempt is the number of this correction (at most 2). Choose one action: \
regrasp (open, back off, grasp again from the observed pose), reapproach (back off along the \
approach and run the motion again), offset (run the motion again shifted by offset_m, a \
world-frame vector in metres no longer than 0.5), or abort; and give the reason.",
        ),
        user: user("Correct this failed step.", &values),
        request: values,
        images: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use fmimic_shared::model::ObjectProperties;
    use fmimic_shared::reasoner::ContactSummary;
    use nalgebra::Isometry3;

    use super::*;

    fn png(tag: u8) -> Vec<u8> {
        let mut v = PNG_SIGNATURE.to_vec();
        v.extend([tag; 16]);
        v
    }

    fn grouping_request(image: Option<Vec<u8>>) -> GraspGroupingRequest {
        GraspGroupingRequest {
            subtask_text: "grasp the mug".into(),
            object: ObjectProperties {
                name: "mug".into(),
                category: "mug".into(),
                bbox_size_m: [0.1, 0.08, 0.1],
                object_from_bbox: Isometry3::identity(),
                mesh: None,
                perceived_symmetry: None,
            },
            grasps: Vec::new(),
            image_png: image,
        }
    }

    #[test]
    fn images_leave_the_text_and_enter_the_key_by_hash() {
        let r = grouping_request(Some(png(1)));
        let p = grasp_grouping(&r).unwrap();
        assert_eq!(p.images.len(), 1);
        assert!(p.request.get("image_png").is_none());
        assert!(!p.user.contains("image_png"));
        assert!(p.user.contains("\"bbox_size_m\""));
        let keyed = p.keyed_request();
        assert_eq!(keyed["image_png"]["bytes"], 24);
        let other = grouping_request(Some(png(2)));
        assert_ne!(keyed, grasp_grouping(&other).unwrap().keyed_request());
        let none = grouping_request(None);
        assert!(grasp_grouping(&none).unwrap().images.is_empty());
    }

    #[test]
    fn program_writing_prompts_state_the_script_api() {
        let r = ComparisonRequest {
            subtask_text: "brush the pan".into(),
            iteration: 1,
            reference_master: grouping_request(None).object,
            reference_slave: grouping_request(None).object,
            reference_semantic: Default::default(),
            reference_waypoints: Vec::new(),
            master: grouping_request(None).object,
            slave: grouping_request(None).object,
            semantic: Default::default(),
            program: fmimic_shared::model::SkillProgram {
                language: fmimic_shared::model::ProgramLanguage::Rhai,
                source: String::new(),
                family: "line".into(),
            },
            waypoints: Vec::new(),
            image_png: None,
        };
        let p = comparison(&r).unwrap();
        assert!(p.system.starts_with(PREAMBLE));
        assert!(p.system.contains("Step: iterative comparison"));
        assert!(p.system.ends_with(PROGRAM_CONTRACT));
        assert!(PROGRAM_CONTRACT.contains("waypoint(t_s, pose)"));
    }

    #[test]
    fn a_non_png_image_is_refused() {
        let r = grouping_request(Some(b"GIF89a....".to_vec()));
        assert!(grasp_grouping(&r).is_err());
    }

    #[test]
    fn subtask_prompt_carries_contacts_as_values() {
        let r = SubtaskRecognitionRequest {
            task_text: "pick up the cup".into(),
            hand: "hand".into(),
            fps: 10.0,
            contacts: vec![ContactSummary {
                a: "hand".into(),
                b: "cup".into(),
                begin_frame: 12,
                end_frame: 40,
                hand_path_m: 0.2,
            }],
            keyframe_png: Some(png(3)),
        };
        let p = subtask_recognition(&r).unwrap();
        assert_eq!(p.call, SUBTASK_RECOGNITION);
        assert_eq!(p.request["contacts"][0]["begin_frame"], 12);
        assert!(p.system.contains("Grasp phase"));
        assert_eq!(p.images[0].field, "keyframe_png");
    }
}
