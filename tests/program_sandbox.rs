//! The isolated skill-program sandbox: `fmimic program-sandbox` processes under OS limits.
//! Hostile programs end in error values (asserted by variant, never by timing); a good
//! program gives the same bits as the in-process run. Also the `fmimic program run` CLI.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::Path;

use fmimic_shared::model::{ObjectProperties, ProgramLanguage, SkillProgram, Waypoint};
use fmimic_shared::program::{
    ProgramError, ProgramInputs, ProgramLimits, run_program, run_program_isolated,
};
use nalgebra::{Isometry3, Vector3};

fn exe() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_fmimic"))
}

fn inputs() -> ProgramInputs {
    let object = |name: &str, size: [f64; 3]| ObjectProperties {
        name: name.into(),
        category: name.into(),
        bbox_size_m: size,
        object_from_bbox: Isometry3::identity(),
        mesh: None,
        perceived_symmetry: None,
    };
    ProgramInputs {
        master: object("plate", [0.24, 0.18, 0.02]),
        slave: object("spoon", [0.15, 0.03, 0.02]),
        master_keypoint: Isometry3::new(Vector3::new(0.0, 0.0, 0.02), Vector3::zeros()),
        slave_keypoint: Isometry3::new(Vector3::new(0.07, 0.0, 0.0), Vector3::new(0.0, 0.3, 0.0)),
        params: BTreeMap::from([("depth".into(), 0.08)]),
    }
}

fn rhai(source: &str) -> SkillProgram {
    SkillProgram {
        language: ProgramLanguage::Rhai,
        source: source.into(),
        family: "test".into(),
    }
}

fn isolated(source: &str, limits: &ProgramLimits) -> Result<Vec<Waypoint>, ProgramError> {
    run_program_isolated(exe(), &rhai(source), &inputs(), limits)
}

const SPIRAL: &str = r#"
let r_max = 0.4 * min(master.size[0], master.size[1]);
let out = [];
for s in linspace(0.0, 1.0, 200) {
    let theta = 6.0 * PI() * s;
    out.push(waypoint(5.0 * s, pose_rpy(r_max * s * cos(theta), r_max * s * sin(theta), 0.01, PI(), 0.0, theta)));
}
out
"#;

#[test]
fn isolated_run_gives_the_same_bits_as_in_process() {
    let limits = ProgramLimits::default();
    let here = run_program(&rhai(SPIRAL), &inputs(), &limits).unwrap();
    let there = isolated(SPIRAL, &limits).unwrap();
    assert_eq!(here.len(), 200);
    assert_eq!(here, there);
}

#[test]
fn hostile_programs_end_in_errors_in_the_sandbox_process() {
    let limits = ProgramLimits::default();
    type Expected = fn(&ProgramError) -> bool;
    let cases: Vec<(&str, Expected)> = vec![
        ("loop {}", |e| {
            matches!(e, ProgramError::TooManyOperations { .. })
        }),
        ("fn f(n) { f(n + 1) } f(0)", |e| {
            matches!(e, ProgramError::TooDeep { .. })
        }),
        (r#"let s = "x"; loop { s += s; }"#, |e| {
            matches!(e, ProgramError::TooLarge { .. })
        }),
        ("[waypoint(0.0, pose(1e9, 0, 0))]", |e| {
            matches!(e, ProgramError::Output { index: 0, .. })
        }),
        ("[]", |e| matches!(e, ProgramError::EmptyOutput)),
        ("let x = ;", |e| matches!(e, ProgramError::Parse { .. })),
        (r#"eval("1")"#, |e| matches!(e, ProgramError::Parse { .. })),
    ];
    for (source, expected) in cases {
        let e = isolated(source, &limits).unwrap_err();
        assert!(expected(&e), "{source}: {e:?}");
    }
    let parens = format!("{}1{}", "(".repeat(100_000), ")".repeat(100_000));
    assert!(matches!(
        isolated(&parens, &limits),
        Err(ProgramError::TooDeep { .. })
    ));
}

#[test]
fn a_program_past_the_wall_time_is_stopped() {
    let limits = ProgramLimits {
        max_operations: u64::MAX / 2,
        wall_time_ms: 200,
        ..ProgramLimits::default()
    };
    assert!(matches!(
        isolated("loop {}", &limits),
        Err(ProgramError::Timeout { limit_ms: 200 })
    ));
}

#[test]
fn a_real_stack_overflow_kills_only_the_sandbox() {
    // A worker stack far too small for the engine's nesting limits: the child overflows its
    // stack and dies; the parent (this test) gets an error value.
    let limits = ProgramLimits {
        stack_bytes: fmimic_shared::program::MIN_STACK_BYTES,
        max_call_levels: 1000,
        ..ProgramLimits::default()
    };
    let result = isolated(
        "fn f(n) { if n == 0 { 0 } else { 1 + f(n - 1) } } f(900)",
        &limits,
    );
    assert!(
        matches!(result, Err(ProgramError::StackOverflow)),
        "{result:?}"
    );
}

#[test]
fn memory_past_the_address_space_limit_is_an_error() {
    // Each variable holds its own copy of a 100 000-element array (within every engine size
    // limit); 600 of them need about 1 GB, past a 512 MiB address-space limit.
    let mut source = String::from("let a0 = []; a0.pad(100000, 0);\n");
    for i in 1..600 {
        source.push_str(&format!("let a{i} = a0; a{i}[0] = {i};\n"));
    }
    source.push_str("a599");
    let limits = ProgramLimits {
        max_variables: 1000,
        max_operations: 100_000_000,
        wall_time_ms: 20_000,
        memory_bytes: 512 * 1024 * 1024,
        ..ProgramLimits::default()
    };
    let result = isolated(&source, &limits);
    assert!(
        matches!(result, Err(ProgramError::TooLarge { ref what }) if what.contains("memory")),
        "{result:?}"
    );
}

#[test]
fn a_missing_sandbox_executable_is_an_error() {
    let result = run_program_isolated(
        Path::new("/nonexistent/fmimic"),
        &rhai(SPIRAL),
        &inputs(),
        &ProgramLimits::default(),
    );
    assert!(
        matches!(result, Err(ProgramError::Sandbox { .. })),
        "{result:?}"
    );
}

#[test]
fn cli_prints_the_waypoints_of_a_program() {
    let dir = std::env::temp_dir().join(format!("fmimic-program-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let program = dir.join("spiral.rhai");
    let inputs_path = dir.join("inputs.json");
    std::fs::write(&program, SPIRAL).unwrap();
    std::fs::write(&inputs_path, serde_json::to_string(&inputs()).unwrap()).unwrap();
    let want = run_program(&rhai(SPIRAL), &inputs(), &ProgramLimits::default()).unwrap();
    for extra in [&[][..], &["--isolated"][..]] {
        let out = std::process::Command::new(exe())
            .args(["program", "run"])
            .arg(&program)
            .arg("--inputs")
            .arg(&inputs_path)
            .arg("--json")
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let got: Vec<Waypoint> = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            assert!((g.t_s - w.t_s).abs() < 1e-12);
            let d = g.master_keypoint_from_slave_keypoint.inverse()
                * w.master_keypoint_from_slave_keypoint;
            assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-9);
        }
    }
    // A failing program exits non-zero with the error on stderr.
    std::fs::write(&program, "loop {}").unwrap();
    let out = std::process::Command::new(exe())
        .args(["program", "run"])
        .arg(&program)
        .arg("--inputs")
        .arg(&inputs_path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("operations"));
    std::fs::remove_dir_all(&dir).unwrap();
}
