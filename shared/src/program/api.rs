//! What a skill program sees: the engine (Rhai, raw, with only the packages it needs) and the
//! functions registered on it — the `Pose` type and its helpers, `waypoint`, `linspace`.
//!
//! Rotation conventions (nalgebra's): `pose_rpy(x, y, z, roll, pitch, yaw)` has the rotation
//! `R = Rz(yaw) · Ry(pitch) · Rx(roll)` (`UnitQuaternion::from_euler_angles`), and `p.rpy`
//! gives back `[roll, pitch, yaw]` of it. `a * b` composes as `a_from_c = a_from_b * b_from_c`.

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rhai::packages::{
    ArithmeticPackage, BasicArrayPackage, BasicIteratorPackage, BasicMapPackage, BasicMathPackage,
    BasicStringPackage, LogicPackage, Package,
};
use rhai::{Array, Dynamic, Engine, EvalAltResult, INT};

use super::ProgramLimits;

/// A rigid transform in a program (`Isometry3<f64>`; translation in metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose(pub Isometry3<f64>);

/// One output waypoint made by `waypoint(t_s, pose)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptWaypoint {
    pub t_s: f64,
    pub pose: Pose,
}

type FnResult<T> = Result<T, Box<EvalAltResult>>;

fn fail<T>(message: String) -> FnResult<T> {
    Err(message.into())
}

/// A number argument: floats as they are, integers converted (so `pose(0, 0, 1)` works).
pub(crate) fn number(value: &Dynamic) -> Option<f64> {
    value
        .as_float()
        .ok()
        .or_else(|| value.as_int().ok().map(|i| i as f64))
}

/// A finite number argument `name` of function `func`, or a runtime error saying which.
fn arg(func: &str, name: &str, value: &Dynamic) -> FnResult<f64> {
    match number(value) {
        Some(v) if v.is_finite() => Ok(v),
        Some(v) => fail(format!("{func}(): argument {name} is {v}, must be finite")),
        None => fail(format!(
            "{func}(): argument {name} must be a number, found {}",
            value.type_name()
        )),
    }
}

/// Three finite numbers `[x, y, z]`.
fn vec3(func: &str, value: &Dynamic) -> FnResult<Vector3<f64>> {
    let Some(items) = value.read_lock::<Array>() else {
        return fail(format!(
            "{func}(): expected an array [x, y, z], found {}",
            value.type_name()
        ));
    };
    if items.len() != 3 {
        return fail(format!(
            "{func}(): expected an array of 3 numbers, found {} items",
            items.len()
        ));
    }
    Ok(Vector3::new(
        arg(func, "[0]", &items[0])?,
        arg(func, "[1]", &items[1])?,
        arg(func, "[2]", &items[2])?,
    ))
}

fn floats(values: &[f64]) -> Array {
    values.iter().map(|&v| Dynamic::from_float(v)).collect()
}

fn translated(x: f64, y: f64, z: f64, rotation: UnitQuaternion<f64>) -> Pose {
    Pose(Isometry3::from_parts(Translation3::new(x, y, z), rotation))
}

/// `linspace(a, b, n)`: n evenly spaced values from a to b, both included; element i is
/// `a + (b - a) * i / (n - 1)`, the last one exactly b; `[a]` when n = 1.
pub fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    if n == 1 {
        return vec![a];
    }
    let last = (n - 1) as f64;
    (0..n)
        .map(|i| {
            if i + 1 == n {
                b
            } else {
                a + (b - a) * (i as f64) / last
            }
        })
        .collect()
}

/// `interpolate(a, b, s)`: translation lerped, rotation slerped (shortest way), s in [0, 1].
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let t = a.translation.vector.lerp(&b.translation.vector, s);
    let r = a
        .rotation
        .try_slerp(&b.rotation, s, f64::EPSILON)
        .unwrap_or(a.rotation);
    Isometry3::from_parts(Translation3::from(t), r)
}

/// The engine a program runs on: raw (no I/O, no time, no randomness, no `eval`, no modules),
/// the limits applied, and a progress hook that stops it at `deadline`.
pub(crate) fn engine(limits: &ProgramLimits, deadline: Instant) -> Engine {
    let mut engine = Engine::new_raw();
    for module in [
        ArithmeticPackage::new().as_shared_module(),
        LogicPackage::new().as_shared_module(),
        BasicMathPackage::new().as_shared_module(),
        BasicStringPackage::new().as_shared_module(),
        BasicIteratorPackage::new().as_shared_module(),
        BasicArrayPackage::new().as_shared_module(),
        BasicMapPackage::new().as_shared_module(),
    ] {
        engine.register_global_module(module);
    }
    limits.apply(&mut engine);
    engine.disable_symbol("eval");
    engine.set_strict_variables(true);
    engine.set_fail_on_invalid_map_property(true);
    // Checking the clock every 1024 operations keeps the hook cheap; the caller also stops
    // waiting at the deadline, whatever the engine does.
    engine.on_progress(move |operations| {
        if operations % 1024 == 0 && Instant::now() >= deadline {
            Some(Dynamic::UNIT)
        } else {
            None
        }
    });
    register_pose(&mut engine);
    register_helpers(&mut engine, limits.max_array_len);
    engine
}

fn register_pose(engine: &mut Engine) {
    engine.register_type_with_name::<Pose>("Pose");
    engine.register_fn(
        "pose",
        |x: Dynamic, y: Dynamic, z: Dynamic| -> FnResult<Pose> {
            let f = "pose";
            Ok(translated(
                arg(f, "x", &x)?,
                arg(f, "y", &y)?,
                arg(f, "z", &z)?,
                UnitQuaternion::identity(),
            ))
        },
    );
    engine.register_fn(
        "pose_rpy",
        |x: Dynamic, y: Dynamic, z: Dynamic, roll: Dynamic, pitch: Dynamic, yaw: Dynamic| {
            let f = "pose_rpy";
            let rotation = UnitQuaternion::from_euler_angles(
                arg(f, "roll", &roll)?,
                arg(f, "pitch", &pitch)?,
                arg(f, "yaw", &yaw)?,
            );
            FnResult::Ok(translated(
                arg(f, "x", &x)?,
                arg(f, "y", &y)?,
                arg(f, "z", &z)?,
                rotation,
            ))
        },
    );
    engine.register_fn(
        "pose_axis_angle",
        |x: Dynamic,
         y: Dynamic,
         z: Dynamic,
         ax: Dynamic,
         ay: Dynamic,
         az: Dynamic,
         angle: Dynamic| {
            let f = "pose_axis_angle";
            let axis = Vector3::new(arg(f, "ax", &ax)?, arg(f, "ay", &ay)?, arg(f, "az", &az)?);
            let Some(axis) = Unit::try_new(axis, 1e-12) else {
                return fail("pose_axis_angle(): the axis (ax, ay, az) has zero length".into());
            };
            let rotation = UnitQuaternion::from_axis_angle(&axis, arg(f, "angle", &angle)?);
            FnResult::Ok(translated(
                arg(f, "x", &x)?,
                arg(f, "y", &y)?,
                arg(f, "z", &z)?,
                rotation,
            ))
        },
    );
    for (name, axis) in [
        ("rot_x", Vector3::x_axis()),
        ("rot_y", Vector3::y_axis()),
        ("rot_z", Vector3::z_axis()),
    ] {
        engine.register_fn(name, move |angle: Dynamic| -> FnResult<Pose> {
            let rotation = UnitQuaternion::from_axis_angle(&axis, arg(name, "angle", &angle)?);
            Ok(translated(0.0, 0.0, 0.0, rotation))
        });
    }
    engine.register_fn("*", |a: Pose, b: Pose| Pose(a.0 * b.0));
    engine.register_fn("inverse", |a: &mut Pose| Pose(a.0.inverse()));
    engine.register_get("x", |a: &mut Pose| a.0.translation.x);
    engine.register_get("y", |a: &mut Pose| a.0.translation.y);
    engine.register_get("z", |a: &mut Pose| a.0.translation.z);
    engine.register_get("translation", |a: &mut Pose| {
        let t = a.0.translation.vector;
        floats(&[t.x, t.y, t.z])
    });
    engine.register_get("rpy", |a: &mut Pose| {
        let (roll, pitch, yaw) = a.0.rotation.euler_angles();
        floats(&[roll, pitch, yaw])
    });
    engine.register_get("quaternion", |a: &mut Pose| {
        let q = a.0.rotation.quaternion();
        floats(&[q.i, q.j, q.k, q.w])
    });
    engine.register_get("angle", |a: &mut Pose| a.0.rotation.angle());
    engine.register_fn(
        "interpolate",
        |a: Pose, b: Pose, s: Dynamic| -> FnResult<Pose> {
            Ok(Pose(interpolate(&a.0, &b.0, arg("interpolate", "s", &s)?)))
        },
    );
    engine.register_fn(
        "transform_point",
        |a: Pose, point: Dynamic| -> FnResult<Array> {
            let p = vec3("transform_point", &point)?;
            let q = a.0 * Point3::from(p);
            Ok(floats(&[q.x, q.y, q.z]))
        },
    );
    engine.register_fn("to_string", |a: &mut Pose| pose_text(&a.0));
    engine.register_fn("to_debug", |a: &mut Pose| pose_text(&a.0));
}

fn pose_text(p: &Isometry3<f64>) -> String {
    let t = p.translation.vector;
    let (r, pi, y) = p.rotation.euler_angles();
    format!("pose_rpy({}, {}, {}, {}, {}, {})", t.x, t.y, t.z, r, pi, y)
}

fn register_helpers(engine: &mut Engine, max_array_len: usize) {
    engine.register_type_with_name::<ScriptWaypoint>("Waypoint");
    engine.register_fn(
        "waypoint",
        |t_s: Dynamic, pose: Pose| -> FnResult<ScriptWaypoint> {
            Ok(ScriptWaypoint {
                t_s: arg("waypoint", "t_s", &t_s)?,
                pose,
            })
        },
    );
    engine.register_get("t_s", |w: &mut ScriptWaypoint| w.t_s);
    engine.register_get("pose", |w: &mut ScriptWaypoint| w.pose);
    engine.register_fn("to_string", |w: &mut ScriptWaypoint| {
        format!("waypoint({}, {})", w.t_s, pose_text(&w.pose.0))
    });
    engine.register_fn(
        "linspace",
        move |a: Dynamic, b: Dynamic, n: INT| -> FnResult<Array> {
            let f = "linspace";
            let (a, b) = (arg(f, "a", &a)?, arg(f, "b", &b)?);
            match usize::try_from(n) {
                Ok(n) if (1..=max_array_len).contains(&n) => Ok(floats(&linspace(a, b, n))),
                _ => fail(format!(
                    "linspace(): n is {n}, must be between 1 and {max_array_len}"
                )),
            }
        },
    );
}
