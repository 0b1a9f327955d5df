//! Throughput of skill programs: a 200-waypoint spiral run in-process (`run_program`) and in
//! the isolated sandbox process (`run_program_isolated`), in programs per second.
//!
//! ```text
//! cargo run -p fmimic-shared --example program_throughput -- [RUNS] [FMIMIC_EXE]
//! ```
//! With `FMIMIC_EXE` (the `fmimic` binary) the isolated path is measured too, on RUNS / 10 runs.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use std::f64::consts::PI;

use fmimic_shared::model::{ObjectProperties, ProgramLanguage, SkillProgram, Waypoint};
use fmimic_shared::program::{
    ProgramInputs, ProgramLimits, linspace, run_program, run_program_isolated,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

const SPIRAL: &str = r#"
let r_max = 0.4 * min(master.size[0], master.size[1]);
let out = [];
for s in linspace(0.0, 1.0, 200) {
    let theta = 6.0 * PI() * s;
    out.push(waypoint(5.0 * s, pose_rpy(r_max * s * cos(theta), r_max * s * sin(theta), 0.01, PI(), 0.0, theta)));
}
out
"#;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let runs: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(500);
    let exe: Option<PathBuf> = args.next().map(PathBuf::from);

    let object = |name: &str, size: [f64; 3]| ObjectProperties {
        name: name.into(),
        category: name.into(),
        bbox_size_m: size,
        object_from_bbox: Isometry3::identity(),
        mesh: None,
        perceived_symmetry: None,
    };
    let inputs = ProgramInputs {
        master: object("plate", [0.24, 0.18, 0.02]),
        slave: object("spoon", [0.15, 0.03, 0.02]),
        master_keypoint: Isometry3::identity(),
        slave_keypoint: Isometry3::new(Vector3::new(0.07, 0.0, 0.0), Vector3::zeros()),
        params: BTreeMap::new(),
    };
    let program = SkillProgram {
        language: ProgramLanguage::Rhai,
        source: SPIRAL.into(),
        family: "spiral".into(),
    };
    let limits = ProgramLimits::default();

    let measure = |label: &str, n: usize, f: &dyn Fn() -> usize| {
        let mut times_ms = Vec::with_capacity(n);
        let start = Instant::now();
        for _ in 0..n {
            let t = Instant::now();
            let count = f();
            assert_eq!(count, 200, "the spiral has 200 waypoints");
            times_ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let total_s = start.elapsed().as_secs_f64();
        times_ms.sort_by(f64::total_cmp);
        println!(
            "{label:<11} {n:>5} runs  {:>8.1} programs/s  median {:>7.3} ms  p90 {:>7.3} ms",
            n as f64 / total_s,
            times_ms[n / 2],
            times_ms[n * 9 / 10]
        );
    };

    // Reference: the same spiral written in Rust.
    measure("native Rust", runs, &|| {
        let r_max = 0.4 * inputs.master.bbox_size_m[0].min(inputs.master.bbox_size_m[1]);
        let waypoints: Vec<Waypoint> = linspace(0.0, 1.0, 200)
            .into_iter()
            .map(|s| {
                let theta = 6.0 * PI * s;
                let r = r_max * s;
                Waypoint {
                    t_s: 5.0 * s,
                    master_keypoint_from_slave_keypoint: Isometry3::from_parts(
                        Translation3::new(r * theta.cos(), r * theta.sin(), 0.01),
                        UnitQuaternion::from_euler_angles(PI, 0.0, theta),
                    ),
                }
            })
            .collect();
        std::hint::black_box(waypoints).len()
    });
    measure("in-process", runs, &|| {
        run_program(&program, &inputs, &limits).map_or(0, |w| w.len())
    });
    if let Some(exe) = &exe {
        measure("isolated", (runs / 10).max(1), &|| {
            run_program_isolated(exe, &program, &inputs, &limits).map_or(0, |w| w.len())
        });
    }
    Ok(())
}
