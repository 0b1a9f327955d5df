//! Programs of the trajectory families the learner writes, checked against the same
//! trajectory computed in Rust (tolerance 1e-9), and determinism.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::f64::consts::PI;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::*;
use crate::model::pose::pose_to_array;

pub(super) fn inputs() -> ProgramInputs {
    let object = |name: &str, size: [f64; 3]| ObjectProperties {
        name: name.into(),
        category: name.into(),
        bbox_size_m: size,
        object_from_bbox: Isometry3::new(Vector3::new(0.0, 0.0, size[2] / 2.0), Vector3::zeros()),
        mesh: None,
        perceived_symmetry: None,
    };
    ProgramInputs {
        master: object("plate", [0.24, 0.18, 0.02]),
        slave: object("spoon", [0.15, 0.03, 0.02]),
        master_keypoint: Isometry3::new(Vector3::new(0.0, 0.0, 0.02), Vector3::zeros()),
        slave_keypoint: Isometry3::new(Vector3::new(0.07, 0.0, 0.0), Vector3::new(0.0, 0.3, 0.0)),
        params: BTreeMap::from([("depth".into(), 0.08), ("hinge_y".into(), -0.35)]),
    }
}

pub(super) fn rhai(source: &str) -> SkillProgram {
    SkillProgram {
        language: ProgramLanguage::Rhai,
        source: source.into(),
        family: "test".into(),
    }
}

/// Runs with the default limits, except a wall time far past what the test programs need
/// (a busy machine must not turn another limit into a timeout).
pub(super) fn run(source: &str) -> Result<Vec<Waypoint>, ProgramError> {
    let limits = ProgramLimits {
        wall_time_ms: 120_000,
        ..ProgramLimits::default()
    };
    run_program(&rhai(source), &inputs(), &limits)
}

fn assert_close(got: &[Waypoint], want: &[(f64, Isometry3<f64>)]) {
    assert_eq!(got.len(), want.len());
    for (i, (g, (t, p))) in got.iter().zip(want).enumerate() {
        assert!((g.t_s - t).abs() < 1e-9, "waypoint {i}: t {} vs {t}", g.t_s);
        let a = pose_to_array(&g.master_keypoint_from_slave_keypoint);
        let mut b = pose_to_array(p);
        // q and -q are one rotation.
        if a[3..].iter().zip(&b[3..]).map(|(x, y)| x * y).sum::<f64>() < 0.0 {
            b[3..].iter_mut().for_each(|v| *v = -*v);
        }
        for k in 0..7 {
            assert!(
                (a[k] - b[k]).abs() < 1e-9,
                "waypoint {i}[{k}]: {} vs {}",
                a[k],
                b[k]
            );
        }
    }
}

pub(super) const INSERTION: &str = r#"
// Straight-line insertion along the master keypoint's z axis, from params.depth to 0.
let n = 21;
let out = [];
for i in 0..n {
    let s = i.to_float() / (n - 1).to_float();
    out.push(waypoint(2.0 * s, pose(0.0, 0.0, params.depth * (1.0 - s))));
}
out
"#;

#[test]
fn straight_line_insertion_matches_rust() {
    let got = run(INSERTION).unwrap();
    let want: Vec<_> = (0..21)
        .map(|i| {
            let s = i as f64 / 20.0;
            (2.0 * s, Isometry3::translation(0.0, 0.0, 0.08 * (1.0 - s)))
        })
        .collect();
    assert_close(&got, &want);
}

pub(super) const SPIRAL: &str = r#"
// f_p: the spiral's radius from the master's footprint; f_s: 3 turns, 200 waypoints, 5 s.
let r_max = 0.4 * min(master.size[0], master.size[1]);
let turns = 3.0;
let out = [];
for s in linspace(0.0, 1.0, 200) {
    let theta = 2.0 * PI() * turns * s;
    let r = r_max * s;
    out.push(waypoint(5.0 * s, pose_rpy(r * cos(theta), r * sin(theta), 0.01, PI(), 0.0, theta)));
}
out
"#;

#[test]
fn spiral_parameterised_by_master_size_matches_rust() {
    let got = run(SPIRAL).unwrap();
    let r_max = 0.4 * 0.18_f64.min(0.24);
    let want: Vec<_> = linspace(0.0, 1.0, 200)
        .into_iter()
        .map(|s| {
            let theta = 2.0 * PI * 3.0 * s;
            let r = r_max * s;
            let rotation = UnitQuaternion::from_euler_angles(PI, 0.0, theta);
            let p = Isometry3::from_parts(
                Translation3::new(r * theta.cos(), r * theta.sin(), 0.01),
                rotation,
            );
            (5.0 * s, p)
        })
        .collect();
    assert_close(&got, &want);
    // The radius follows the object: a bigger plate gives a bigger spiral.
    let mut bigger = inputs();
    bigger.master.bbox_size_m = [0.48, 0.36, 0.02];
    let big = run_program(&rhai(SPIRAL), &bigger, &ProgramLimits::default()).unwrap();
    let last = |w: &[Waypoint]| {
        w[199]
            .master_keypoint_from_slave_keypoint
            .translation
            .vector
            .xy()
            .norm()
    };
    assert!((last(&big) - 2.0 * last(&got)).abs() < 1e-9);
}

pub(super) const ROTATION: &str = r#"
// Rotation about the hinge axis (z, through (0, hinge_y, 0) in the master keypoint frame),
// carrying the slave keypoint from its start pose by a quarter turn.
let hinge = pose(0.0, params.hinge_y, 0.0);
let start = master_keypoint.inverse() * slave_keypoint;
let out = [];
let n = 50;
let angles = linspace(0.0, PI() / 2.0, n);
for i in 0..n {
    let turn = pose_axis_angle(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, angles[i]);
    out.push([i * 0.1, hinge * turn * hinge.inverse() * start]);
}
out
"#;

#[test]
fn rotation_about_an_axis_matches_rust() {
    let got = run(ROTATION).unwrap();
    let inp = inputs();
    let hinge = Isometry3::translation(0.0, -0.35, 0.0);
    let start = inp.master_keypoint.inverse() * inp.slave_keypoint;
    let want: Vec<_> = linspace(0.0, PI / 2.0, 50)
        .into_iter()
        .enumerate()
        .map(|(i, a)| {
            let turn = Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a),
            );
            (i as f64 * 0.1, hinge * turn * hinge.inverse() * start)
        })
        .collect();
    assert_close(&got, &want);
}

#[test]
fn pose_helpers_match_nalgebra() {
    // Getters, rot_*, interpolate, transform_point and rpy round trips, each as a waypoint.
    let source = r#"
        let a = pose_rpy(0.1, -0.2, 0.3, 0.4, -0.5, 0.6);
        let b = pose(0.3, 0.2, 0.1) * rot_x(0.7) * rot_y(-0.2) * rot_z(1.1);
        let m = interpolate(a, b, 0.25);
        let p = transform_point(a, [0.01, 0.02, 0.03]);
        let r = a.rpy;
        let back = pose_rpy(a.x, a.y, a.z, r[0], r[1], r[2]);
        [waypoint(0, m), waypoint(1, pose(p[0], p[1], p[2])), waypoint(2, back),
         waypoint(3, a.inverse()), waypoint(4, pose(a.translation[0], a.translation[1], a.translation[2]))]
    "#;
    let got = run(source).unwrap();
    let a = Isometry3::from_parts(
        Translation3::new(0.1, -0.2, 0.3),
        UnitQuaternion::from_euler_angles(0.4, -0.5, 0.6),
    );
    let rot = |axis: Unit<Vector3<f64>>, angle: f64| {
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&axis, angle),
        )
    };
    let b = Isometry3::translation(0.3, 0.2, 0.1)
        * rot(Vector3::x_axis(), 0.7)
        * rot(Vector3::y_axis(), -0.2)
        * rot(Vector3::z_axis(), 1.1);
    let m = Isometry3::from_parts(
        Translation3::from(a.translation.vector.lerp(&b.translation.vector, 0.25)),
        a.rotation.slerp(&b.rotation, 0.25),
    );
    let p = a * nalgebra::Point3::new(0.01, 0.02, 0.03);
    let want = [
        (0.0, m),
        (1.0, Isometry3::translation(p.x, p.y, p.z)),
        (2.0, a),
        (3.0, a.inverse()),
        (4.0, Isometry3::translation(0.1, -0.2, 0.3)),
    ];
    assert_close(&got, &want);
}

#[test]
fn same_inputs_give_bit_identical_output() {
    let runs: Vec<Vec<[u64; 8]>> = (0..3)
        .map(|_| {
            run(SPIRAL)
                .unwrap()
                .iter()
                .map(|w| {
                    let p = pose_to_array(&w.master_keypoint_from_slave_keypoint);
                    let mut bits = [w.t_s.to_bits(); 8];
                    for k in 0..7 {
                        bits[k + 1] = p[k].to_bits();
                    }
                    bits
                })
                .collect()
        })
        .collect();
    assert_eq!(runs[0], runs[1]);
    assert_eq!(runs[0], runs[2]);
}

#[test]
fn check_program_accepts_valid_and_names_syntax_errors() {
    check_program(SPIRAL).unwrap();
    check_program(ROTATION).unwrap();
    match check_program("let x = 1;\nlet y = ;\n") {
        Err(ProgramError::Parse { line: Some(2), .. }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn print_is_silent_and_harmless() {
    let got = run(r#"print("hello"); debug(1); [waypoint(0.0, pose(0.0, 0.0, 0.0))]"#).unwrap();
    assert_eq!(got.len(), 1);
}

#[test]
fn integers_are_accepted_where_numbers_are_expected() {
    let got = run("[waypoint(0, pose(0, 0, 1)), [1, pose_rpy(1, 2, 3, 0, 0, 0)]]").unwrap();
    assert_eq!(got[1].t_s, 1.0);
    assert_eq!(
        got[1]
            .master_keypoint_from_slave_keypoint
            .translation
            .vector,
        Vector3::new(1.0, 2.0, 3.0)
    );
}
