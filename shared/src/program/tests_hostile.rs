//! The hostile-program suite: every program below must end in an error value — not a panic,
//! not a hang — within its limit. Each test asserts the error variant, never the timing.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rhai::Dynamic;

use super::api::Pose;
use super::tests_positive::{inputs, rhai, run};
use super::*;

/// Default limits with a wall time far past what these programs need, so that a busy machine
/// cannot turn the limit under test into a timeout.
fn slow() -> ProgramLimits {
    ProgramLimits {
        wall_time_ms: 120_000,
        ..ProgramLimits::default()
    }
}

fn run_with(source: &str, limits: &ProgramLimits) -> Result<Vec<Waypoint>, ProgramError> {
    run_program(&rhai(source), &inputs(), limits)
}

macro_rules! assert_err {
    ($result:expr, $pattern:pat) => {
        match $result {
            Err(e @ $pattern) => e,
            other => panic!(
                "{}: expected {}, got {other:?}",
                stringify!($result),
                stringify!($pattern)
            ),
        }
    };
}

#[test]
fn infinite_loops_run_out_of_operations() {
    for source in [
        "loop {}",
        "while true { }",
        "let i = 0; loop { i += 1; }",
        "let n = 0; for i in 0..1000000000 { n += i; } n",
        "fn f(n) { n + 1 } let x = 0; loop { x = f(x); }",
    ] {
        match run(source) {
            Err(ProgramError::TooManyOperations { limit: 2_000_000 }) => {}
            other => panic!("{source}: {other:?}"),
        }
    }
    // An empty loop over a range is removed by the optimizer: it ends at once, with nothing.
    assert_err!(
        run("for i in 0..1000000000 { }"),
        ProgramError::NotWaypoints { .. }
    );
}

#[test]
fn a_loop_past_the_wall_time_times_out() {
    let limits = ProgramLimits {
        max_operations: u64::MAX / 2,
        wall_time_ms: 100,
        ..ProgramLimits::default()
    };
    assert_err!(
        run_with("loop {}", &limits),
        ProgramError::Timeout { limit_ms: 100 }
    );
}

#[test]
fn recursion_is_stopped_at_the_call_depth() {
    let e = assert_err!(
        run("fn f(n) { f(n + 1) } f(0)"),
        ProgramError::TooDeep { limit: 32, .. }
    );
    assert!(e.to_string().contains("function calls"), "{e}");
    assert_err!(
        run("fn a(n) { b(n + 1) } fn b(n) { a(n + 1) } a(0)"),
        ProgramError::TooDeep { limit: 32, .. }
    );
    // Recursion through function pointers counts the same.
    assert_err!(
        run("fn f(g) { call(g, g) } f(Fn(\"f\"))"),
        ProgramError::TooDeep { .. } | ProgramError::Runtime { .. }
    );
}

#[test]
fn huge_allocations_hit_the_size_limits() {
    // Every growing step re-measures the whole value, so growth by single elements is
    // quadratic in the limit: a smaller array limit keeps that case quick.
    let small_arrays = ProgramLimits {
        max_array_len: 10_000,
        ..slow()
    };
    let e = assert_err!(
        run_with("let a = []; loop { a.push(1); }", &small_arrays),
        ProgramError::TooLarge { .. }
    );
    assert!(e.to_string().contains("10000"), "{e}");
    for source in [
        r#"let s = "x"; loop { s += s; }"#,
        "let a = [1]; loop { a += a; }",
        "let a = []; a.pad(1000000000, 0); a",
        "let a = [[1, 2, 3]]; loop { a.push(a[0]); a[0] = a; }",
        // The map limit is checked when the map is next used (here by `len`).
        "let m = #{}; for i in 0..20000 { m[i.to_string()] = i; } m.len()",
        r#"let s = "ab"; let a = []; loop { a.push(s); s += s; }"#,
    ] {
        match run_with(source, &slow()) {
            Err(e @ ProgramError::TooLarge { .. }) => {
                assert!(e.to_string().contains("limit"), "{source}: {e}")
            }
            other => panic!("{source}: {other:?}"),
        }
    }
    assert_err!(
        run("linspace(0.0, 1.0, 1000000000)"),
        ProgramError::Runtime { .. }
    );
    assert_err!(run("linspace(0.0, 1.0, -1)"), ProgramError::Runtime { .. });
}

#[test]
fn too_many_variables_is_refused() {
    let source: String = (0..300).map(|i| format!("let v{i} = {i};\n")).collect();
    assert_err!(run(&source), ProgramError::TooLarge { .. });
}

#[test]
fn non_finite_and_absurd_outputs_are_refused() {
    // NaN and infinity given to a pose helper stop the program at that call.
    assert_err!(
        run("[waypoint(0.0, pose(0.0 / 0.0, 0.0, 0.0))]"),
        ProgramError::Runtime { line: Some(1), .. }
    );
    assert_err!(
        run("[waypoint(0.0, rot_z(1.0 / 0.0))]"),
        ProgramError::Runtime { .. }
    );
    assert_err!(
        run("[waypoint(0.0, pose_axis_angle(0, 0, 0, 0, 0, 0, 1.0))]"),
        ProgramError::Runtime { .. }
    );
    // Non-finite values that arise by arithmetic are caught at the output.
    assert_err!(
        run("[[0.0 / 0.0, pose(0.0, 0.0, 0.0)]]"),
        ProgramError::Output { index: 0, .. }
    );
    assert_err!(
        run("let p = pose(1e308, 0.0, 0.0); [waypoint(0.0, p * p)]"),
        ProgramError::Output { index: 0, .. }
    );
    assert_err!(
        run("[waypoint(0.0, pose(0, 0, 0)), waypoint(1.0, pose(1e9, 0.0, 0.0))]"),
        ProgramError::Output { index: 1, .. }
    );
}

#[test]
fn garbage_output_types_are_refused() {
    assert_err!(run("42"), ProgramError::NotWaypoints { .. });
    assert_err!(run(r#""hello""#), ProgramError::NotWaypoints { .. });
    assert_err!(run("pose(0, 0, 0)"), ProgramError::NotWaypoints { .. });
    assert_err!(run("#{ t: 1 }"), ProgramError::NotWaypoints { .. });
    assert_err!(run("[1, 2]"), ProgramError::Output { index: 0, .. });
    assert_err!(
        run("[[0.0, [1, 0, 0, 0]]]"),
        ProgramError::Output { index: 0, .. }
    );
    assert_err!(
        run("[[pose(0, 0, 0), 0.0]]"),
        ProgramError::Output { index: 0, .. }
    );
    assert_err!(
        run("[[0.0, pose(0, 0, 0), 1]]"),
        ProgramError::Output { index: 0, .. }
    );
    assert_err!(
        run(r#"[waypoint(0.0, pose(0, 0, 0)), "x"]"#),
        ProgramError::Output { index: 1, .. }
    );
    assert_err!(run("[]"), ProgramError::EmptyOutput);
    assert_err!(run("let x = 1;"), ProgramError::NotWaypoints { .. });
}

#[test]
fn non_unit_rotation_is_refused() {
    // The script API only makes unit rotations; a non-unit one can only come from outside.
    let stretched = UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0));
    let pose = Pose(Isometry3::from_parts(Translation3::identity(), stretched));
    let value: Dynamic = vec![Dynamic::from(vec![
        Dynamic::from_float(0.0),
        Dynamic::from(pose),
    ])]
    .into();
    assert_err!(
        output::waypoints(value, 10),
        ProgramError::Output { index: 0, .. }
    );
}

#[test]
fn decreasing_times_and_too_many_waypoints_are_refused() {
    assert_err!(
        run("[waypoint(1.0, pose(0, 0, 0)), waypoint(0.5, pose(0, 0, 0))]"),
        ProgramError::Output { index: 1, .. }
    );
    let limits = ProgramLimits {
        max_waypoints: 10,
        ..ProgramLimits::default()
    };
    assert_err!(
        run_with(
            "let o = []; for i in 0..11 { o.push(waypoint(i, pose(0, 0, 0))); } o",
            &limits
        ),
        ProgramError::TooManyWaypoints {
            count: 11,
            limit: 10
        }
    );
}

#[test]
fn chained_operators_do_not_overflow_the_parser() {
    let n = 100_000;
    let sums = format!("[[{}, pose(0, 0, 0)]]", vec!["1"; n].join(" + "));
    let parens = format!("{}1{}", "(".repeat(n), ")".repeat(n));
    let arrays = format!("{}1{}", "[".repeat(n), "]".repeat(n));
    let maps = format!("{}1{}", "#{a: ".repeat(n), "}".repeat(n));
    let blocks = format!("{}1{}", "{".repeat(n), "}".repeat(n));
    let unary = format!("{}1", "-".repeat(n));
    let nots = format!("{}true", "!".repeat(n));
    let calls = format!("{}0{}", "abs(".repeat(n), ")".repeat(n));
    let ifs = format!("{}1{}", "if true { ".repeat(n), " }".repeat(n));
    let members = format!("master{}", ".size".repeat(n));
    let indexes = format!("master.size{}", "[0]".repeat(n));
    let lambdas = format!("{}1", "|| ".repeat(n));
    for (what, source) in [
        ("sums", &sums),
        ("parens", &parens),
        ("arrays", &arrays),
        ("maps", &maps),
        ("blocks", &blocks),
        ("unary", &unary),
        ("nots", &nots),
        ("calls", &calls),
        ("ifs", &ifs),
        ("members", &members),
        ("indexes", &indexes),
        ("lambdas", &lambdas),
    ] {
        match run(source) {
            Err(
                ProgramError::TooDeep { .. }
                | ProgramError::Parse { .. }
                | ProgramError::TooLarge { .. },
            ) => {}
            Err(ProgramError::Runtime { .. } | ProgramError::NotWaypoints { .. })
                if what == "sums" => {}
            other => panic!("{what}: {other:?}"),
        }
    }
}

#[test]
fn huge_source_is_refused_before_parsing() {
    let source = format!("let x = 1;{}", " ".repeat(1024 * 1024));
    assert_err!(run(&source), ProgramError::TooLarge { .. });
    assert_err!(check_program(&source), ProgramError::TooLarge { .. });
}

#[test]
fn syntax_errors_name_the_line() {
    assert_err!(
        run("let x = 1;\nlet y = ;"),
        ProgramError::Parse { line: Some(2), .. }
    );
    assert_err!(
        run("[waypoint(0.0, pose(0, 0, 0)"),
        ProgramError::Parse { .. }
    );
    assert_err!(run(r#"let s = "unterminated"#), ProgramError::Parse { .. });
    assert_err!(run("fn (x) { x }"), ProgramError::Parse { .. });
}

#[test]
fn undefined_names_are_errors() {
    let e = assert_err!(run("launch_missiles(1)"), ProgramError::Runtime { .. });
    assert!(e.to_string().contains("launch_missiles"), "{e}");
    // Variables are checked at compile time.
    assert_err!(
        run("[waypoint(0.0, pose(x, 0, 0))]"),
        ProgramError::Parse { .. }
    );
    // So are properties of the object maps.
    assert_err!(
        run("[waypoint(0.0, pose(master.weight, 0, 0))]"),
        ProgramError::Runtime { .. }
    );
    assert_err!(run("sqrt(true)"), ProgramError::Runtime { .. });
}

#[test]
fn eval_import_and_outside_world_are_unavailable() {
    assert_err!(run(r#"eval("1 + 1")"#), ProgramError::Parse { .. });
    assert_err!(run(r#"import "os" as os;"#), ProgramError::Parse { .. });
    for source in [
        "sleep(1)",
        "timestamp()",
        "parse_json(\"{}\")",
        "exit()",
        "rand()",
    ] {
        assert_err!(run(source), ProgramError::Runtime { .. });
    }
    // The inputs are constants.
    assert_err!(
        run("master = 1;"),
        ProgramError::Parse { .. } | ProgramError::Runtime { .. }
    );
}

#[test]
fn throw_is_a_runtime_error_with_its_message() {
    let e = assert_err!(
        run(r#"throw "the plate is too small""#),
        ProgramError::Runtime { line: Some(1), .. }
    );
    assert!(e.to_string().contains("the plate is too small"), "{e}");
    let e = assert_err!(run("let a = [1]; a[5]"), ProgramError::Runtime { .. });
    assert!(e.to_string().contains('5'), "{e}");
}

#[test]
fn bad_inputs_and_limits_are_refused() {
    let mut bad = inputs();
    bad.master_keypoint.translation.x = f64::NAN;
    let limits = ProgramLimits::default();
    assert_err!(
        run_program(&rhai("[]"), &bad, &limits),
        ProgramError::InvalidInput { .. }
    );
    let mut bad = inputs();
    bad.params.insert("a b".into(), 1.0);
    assert_err!(
        run_program(&rhai("[]"), &bad, &limits),
        ProgramError::InvalidInput { .. }
    );
    let mut bad = inputs();
    bad.params.insert("r".into(), f64::INFINITY);
    assert_err!(
        run_program(&rhai("[]"), &bad, &limits),
        ProgramError::InvalidInput { .. }
    );
    let zero_ops = ProgramLimits {
        max_operations: 0,
        ..ProgramLimits::default()
    };
    assert_err!(run_with("[]", &zero_ops), ProgramError::InvalidInput { .. });
    let starlark = SkillProgram {
        language: ProgramLanguage::Starlark,
        ..rhai("[]")
    };
    assert_err!(
        run_program(&starlark, &inputs(), &limits),
        ProgramError::UnsupportedLanguage { .. }
    );
}

#[test]
fn errors_round_trip_through_cbor() {
    let e = run("launch_missiles(1)").unwrap_err();
    let mut bytes = Vec::new();
    ciborium::into_writer(&e, &mut bytes).unwrap();
    let back: ProgramError = ciborium::from_reader(bytes.as_slice()).unwrap();
    assert_eq!(back, e);
}

#[test]
fn deepest_nesting_the_limits_allow_fits_the_default_stack() {
    // 31 nested calls, each evaluating the deepest expression the parser accepts in a
    // function, under the deepest top-level expression it accepts: everything the default
    // limits let through must run on the default worker stack (an overflow would abort this
    // test process).
    let nested = |k: usize, core: &str| format!("{}{core}{}", "(1 + ".repeat(k), ")".repeat(k));
    let source = |inner: usize, outer: usize| {
        format!(
            "fn f(n) {{ if n == 0 {{ 0 }} else {{ {} - {inner} + f(n - 1) - n }} }}\n\
             let v = {} - {outer};\n[waypoint(0.0, pose(v, 0, 0))]",
            nested(inner, "n"),
            nested(outer, "f(30)")
        )
    };
    let deepest = |make: &dyn Fn(usize) -> String| {
        (1..=64)
            .rev()
            .find(|&k| check_program(&make(k)).is_ok())
            .unwrap()
    };
    let inner = deepest(&|k| source(k, 1));
    let outer = deepest(&|k| source(inner, k));
    assert!(inner >= 10 && outer >= 20, "inner {inner}, outer {outer}");
    let got = run(&source(inner, outer)).unwrap();
    assert_eq!(
        got[0].master_keypoint_from_slave_keypoint.translation.x,
        0.0
    );
}
