//! `fmimic skill show SKILL[@V] [--png FILE] [--json]`: a skill version from the bank, and its
//! interaction view I_V (paper: "Skill Learner") drawn for people: the master object (its mesh
//! from the bank, else its bounding box) placed at the origin, the slave where the first demo's
//! first waypoint puts it, every keypoint frame ℱ as axes with its index note T_n, and each
//! demo's waypoints χ as a path of the slave keypoint, seen by a virtual camera from the front
//! and above that frames them all.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use fmimic_cloud::bank::Bank;
use fmimic_shared::geometry::PinholeIntrinsics;
use fmimic_shared::model::{GoalRelation, ObjectProperties, Skill, SkillContent, SubtaskGoal};
use fmimic_shared::render::{
    InteractionView, ViewKeypointFrame, ViewObject, ViewPath, palette, render_interaction,
    write_png,
};

const WIDTH: usize = 640;
const HEIGHT: usize = 480;
const FOCAL_PX: f64 = 560.0;
/// Surface samples drawn per object.
const SAMPLES: usize = 4000;

/// `fmimic skill show` arguments.
#[derive(Debug, clap::Args)]
pub struct ShowArgs {
    /// `ID` (the newest version) or `ID@VERSION`.
    pub skill: String,
    /// Draw the interaction view I_V to this PNG.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Print the skill version as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Where the objects stand in the drawing's world frame.
#[derive(Debug, Clone)]
pub struct ViewLayout {
    pub world_from_master: Isometry3<f64>,
    pub world_from_slave: Option<Isometry3<f64>>,
    pub world_from_camera: Isometry3<f64>,
    pub keypoint_frames: usize,
    pub waypoint_paths: usize,
}

fn parse(text: &str) -> Result<(String, Option<u32>)> {
    match text.split_once('@') {
        Some((id, v)) => Ok((
            id.to_owned(),
            Some(
                v.parse()
                    .with_context(|| format!("{text:?}: the version after @ is not a number"))?,
            ),
        )),
        None => Ok((text.to_owned(), None)),
    }
}

/// Points on an object's surface in its own frame: the mesh's triangles sampled by area
/// (deterministic), else the bounding box's faces.
fn object_points(bank: &Bank, object: &ObjectProperties) -> Result<Vec<Point3<f64>>> {
    if let Some(hash) = &object.mesh {
        let mesh = bank.mesh(hash)?;
        let v = |i: u32| -> Option<Point3<f64>> {
            mesh.vertices
                .get(i as usize)
                .map(|p| Point3::new(p[0], p[1], p[2]))
        };
        let triangles: Vec<[Point3<f64>; 3]> = mesh
            .triangles
            .iter()
            .filter_map(|t| Some([v(t[0])?, v(t[1])?, v(t[2])?]))
            .collect();
        let areas: Vec<f64> = triangles
            .iter()
            .map(|[a, b, c]| (b - a).cross(&(c - a)).norm() / 2.0)
            .collect();
        let total: f64 = areas.iter().sum();
        if total > 0.0 && total.is_finite() {
            let mut points = Vec::with_capacity(SAMPLES + triangles.len());
            for ([a, b, c], area) in triangles.iter().zip(&areas) {
                let n = ((area / total) * SAMPLES as f64).ceil() as usize;
                let k = (n as f64).sqrt().ceil() as usize;
                for i in 0..k {
                    for j in 0..k - i {
                        let (u, w) = ((i as f64 + 0.33) / k as f64, (j as f64 + 0.33) / k as f64);
                        points.push(a + (b - a) * u + (c - a) * w);
                    }
                }
            }
            return Ok(points);
        }
    }
    // The bounding box's six faces on a grid.
    let h = Vector3::from(object.bbox_size_m) / 2.0;
    let mut points = Vec::new();
    let n = 24;
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            for i in 0..=n {
                for j in 0..=n {
                    let (u, w) = (
                        2.0 * i as f64 / n as f64 - 1.0,
                        2.0 * j as f64 / n as f64 - 1.0,
                    );
                    let mut p = Vector3::zeros();
                    p[axis] = sign * h[axis];
                    p[(axis + 1) % 3] = u * h[(axis + 1) % 3];
                    p[(axis + 2) % 3] = w * h[(axis + 2) % 3];
                    points.push(object.object_from_bbox * Point3::from(p));
                }
            }
        }
    }
    Ok(points)
}

/// A camera at `eye` looking at `target`, world up +z: camera z forward, x right, y down.
fn look_at(eye: Point3<f64>, target: Point3<f64>) -> Result<Isometry3<f64>> {
    let forward = (target - eye)
        .try_normalize(1e-9)
        .context("the camera's eye is at its target")?;
    let right = forward
        .cross(&Vector3::z())
        .try_normalize(1e-9)
        .context("the camera looks straight down")?;
    let down = forward.cross(&right);
    let rotation = nalgebra::Rotation3::from_basis_unchecked(&[right, down, forward]);
    Ok(Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// Builds I_V for a skill version.
pub fn interaction_view(bank: &Bank, skill: &Skill) -> Result<(InteractionView, ViewLayout)> {
    let c = &skill.content;
    let world_from_master = Isometry3::identity();
    let master_kp = c
        .keypoint_frames
        .iter()
        .find(|k| k.object == c.master.name)
        .map(|k| k.object_from_keypoint);
    let slave_kp = c
        .keypoint_frames
        .iter()
        .find(|k| k.object == c.slave.name && c.slave.name != c.master.name)
        .map(|k| k.object_from_keypoint);
    let first_waypoint = c
        .demo_waypoints
        .first()
        .and_then(|d| d.first())
        .map(|w| w.master_keypoint_from_slave_keypoint);
    let world_from_slave = match (master_kp, slave_kp, first_waypoint) {
        (Some(m), Some(s), Some(w)) if c.slave.name != c.master.name => {
            Some(world_from_master * m * w * s.inverse())
        }
        _ => None,
    };
    let mut world_points: Vec<(String, Vec<Point3<f64>>)> = vec![(
        c.master.name.clone(),
        object_points(bank, &c.master)?
            .into_iter()
            .map(|p| world_from_master * p)
            .collect(),
    )];
    if let Some(pose) = world_from_slave {
        world_points.push((
            c.slave.name.clone(),
            object_points(bank, &c.slave)?
                .into_iter()
                .map(|p| pose * p)
                .collect(),
        ));
    }
    let mut frames_world = Vec::new();
    for k in &c.keypoint_frames {
        let object_pose = if k.object == c.master.name {
            Some(world_from_master)
        } else {
            world_from_slave
        };
        if let Some(pose) = object_pose {
            frames_world.push((pose * k.object_from_keypoint, format!("T{}", k.index)));
        }
    }
    let mut paths_world = Vec::new();
    if let Some(m) = master_kp {
        for (i, demo) in c.demo_waypoints.iter().enumerate() {
            let points: Vec<Point3<f64>> = demo
                .iter()
                .map(|w| {
                    world_from_master * m * w.master_keypoint_from_slave_keypoint * Point3::origin()
                })
                .collect();
            if points.len() >= 2 {
                paths_world.push((points, format!("chi demo {}", i + 1)));
            }
        }
    }
    // Frame everything: look at the centre of the points from the front (−y) and above.
    let all: Vec<Point3<f64>> = world_points
        .iter()
        .flat_map(|(_, p)| p.iter().copied())
        .chain(paths_world.iter().flat_map(|(p, _)| p.iter().copied()))
        .chain(
            frames_world
                .iter()
                .map(|(f, _)| Point3::from(f.translation.vector)),
        )
        .filter(|p| p.coords.iter().all(|v| v.is_finite()))
        .collect();
    if all.is_empty() {
        bail!(
            "skill {}@{}: nothing to draw",
            skill.skill_id,
            skill.version
        );
    }
    let centre =
        Point3::from(all.iter().map(|p| p.coords).sum::<Vector3<f64>>() / all.len() as f64);
    let radius = all
        .iter()
        .map(|p| (p - centre).norm())
        .fold(0.0_f64, f64::max)
        .max(0.05);
    let distance = radius * 2.0 * FOCAL_PX / HEIGHT as f64 + radius;
    let eye = centre + Vector3::new(0.0, -0.8, 0.6).normalize() * distance;
    let world_from_camera = look_at(eye, centre)?;
    let camera_from_world = world_from_camera.inverse();
    let intrinsics = PinholeIntrinsics::new(
        FOCAL_PX,
        FOCAL_PX,
        (WIDTH as f64 - 1.0) / 2.0,
        (HEIGHT as f64 - 1.0) / 2.0,
        WIDTH,
        HEIGHT,
    )
    .map_err(|e| anyhow::anyhow!("camera: {e}"))?;
    let view = InteractionView {
        intrinsics,
        background: None,
        objects: world_points
            .into_iter()
            .enumerate()
            .map(|(i, (name, points))| ViewObject {
                name,
                points_in_camera: points.into_iter().map(|p| camera_from_world * p).collect(),
                color: palette(i),
            })
            .collect(),
        keypoint_frames: frames_world
            .iter()
            .map(|(f, label)| ViewKeypointFrame {
                camera_from_keypoint: camera_from_world * f,
                label: label.clone(),
                axis_length_m: (radius * 0.25).clamp(0.02, 0.08),
            })
            .collect(),
        waypoint_paths: paths_world
            .into_iter()
            .enumerate()
            .map(|(i, (points, label))| ViewPath {
                points_in_camera: points.into_iter().map(|p| camera_from_world * p).collect(),
                label,
                color: palette(i + 2),
            })
            .collect(),
    };
    let layout = ViewLayout {
        world_from_master,
        world_from_slave,
        world_from_camera,
        keypoint_frames: view.keypoint_frames.len(),
        waypoint_paths: view.waypoint_paths.len(),
    };
    Ok((view, layout))
}

/// Draws I_V of a skill version to `png`.
pub fn write_view(bank: &Bank, skill: &Skill, png: &Path) -> Result<ViewLayout> {
    let (view, layout) = interaction_view(bank, skill)?;
    let canvas = render_interaction(&view)?;
    write_png(&canvas, png).with_context(|| format!("writing {}", png.display()))?;
    Ok(layout)
}

/// A skill's goal in words (`fmimic_shared::model::goal`).
pub fn goal_line(goal: Option<&SubtaskGoal>, c: &SkillContent) -> String {
    let Some(g) = goal else {
        return "none (learned before goals were)".into();
    };
    let p = g.position_m.map(|x| x * 1e3);
    let s = g.spread_m.map(|x| x * 1e3);
    let (what, axes) = if g.about_axis {
        ("(r, -, z)", "about its axis")
    } else {
        ("(x, y, z)", "in its frame")
    };
    let held = if g.holding { "held" } else { "let go" };
    let at = format!(
        "{what} = ({:.1}, {:.1}, {:.1}) ± ({:.1}, {:.1}, {:.1}) mm",
        p[0], p[1], p[2], s[0], s[1], s[2]
    );
    let angle = format!(
        "{:.1} ± {:.1}°, {held} ({} demos)",
        g.angle_rad.to_degrees(),
        g.angle_spread_rad.to_degrees(),
        g.demos
    );
    match g.relation {
        GoalRelation::Holding => format!("the fingers hold the {}", c.master.name),
        GoalRelation::SlaveInMaster => format!(
            "the {} at {at} from the {} {axes}, tilted {angle}",
            c.slave.name, c.master.name
        ),
        GoalRelation::HeldDisplacement => format!(
            "the {} moved by {at} {axes} at its grasp, turned {angle}",
            c.master.name
        ),
    }
}

pub fn cli(data_dir: &Path, args: ShowArgs) -> Result<()> {
    let bank = crate::bank_cli::open_bank(data_dir, None)?;
    let (id, version) = parse(&args.skill)?;
    let skill = bank.skill(&id, version)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&skill)?);
    } else {
        let c = &skill.content;
        println!(
            "{}@{} {:?} — {} ({:?}; master {}, slave {})",
            skill.skill_id,
            skill.version,
            skill.status,
            c.subtask_text,
            c.phase,
            c.master.name,
            c.slave.name
        );
        println!(
            "  {} keypoint frame(s), {} grasp region(s), {} demo path(s), program {}",
            c.keypoint_frames.len(),
            c.grasp_regions.len(),
            c.demo_waypoints.len(),
            c.program
                .as_ref()
                .map_or("none".to_owned(), |p| p.family.clone())
        );
        println!("  goal: {}", goal_line(c.goal.as_ref(), c));
    }
    if let Some(png) = &args.png {
        let layout = write_view(&bank, &skill, png)?;
        eprintln!(
            "wrote {} ({} keypoint frames, {} waypoint paths)",
            png.display(),
            layout.keypoint_frames,
            layout.waypoint_paths
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use fmimic_cloud::bank::synthetic;

    #[test]
    fn the_view_frames_every_object_frame_and_path_inside_the_image() {
        let mut bank = Bank::open_in_memory().unwrap();
        for i in 0..8 {
            let s = synthetic::generate(7, i);
            let skill = bank
                .insert_skill(&s.skill_id, s.content, &s.meshes, 1)
                .unwrap();
            let (view, layout) = interaction_view(&bank, &skill).unwrap();
            assert!(!view.objects.is_empty());
            // Every frame on the master is drawn (the slave's when it could be placed).
            let on_master = skill
                .content
                .keypoint_frames
                .iter()
                .filter(|f| f.object == skill.content.master.name)
                .count();
            assert!(on_master >= 1);
            assert!(
                (on_master..=skill.content.keypoint_frames.len()).contains(&layout.keypoint_frames)
            );
            let k = &view.intrinsics;
            let inside = |p: &Point3<f64>| {
                p.z > 0.0 && {
                    let (u, v) = (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy);
                    (0.0..k.width as f64).contains(&u) && (0.0..k.height as f64).contains(&v)
                }
            };
            for o in &view.objects {
                let n = o.points_in_camera.iter().filter(|p| inside(p)).count();
                assert_eq!(
                    n,
                    o.points_in_camera.len(),
                    "{}: {} outside",
                    o.name,
                    o.points_in_camera.len() - n
                );
            }
            for f in &view.keypoint_frames {
                assert!(
                    inside(&Point3::from(f.camera_from_keypoint.translation.vector)),
                    "{}",
                    f.label
                );
            }
            for p in &view.waypoint_paths {
                assert!(p.points_in_camera.iter().all(inside), "{}", p.label);
            }
            // The drawing differs from a blank canvas where the master object is.
            let canvas = render_interaction(&view).unwrap();
            assert_eq!((canvas.width(), canvas.height()), (WIDTH, HEIGHT));
            let master = &view.objects[0].points_in_camera;
            let c = master.iter().map(|p| p.coords).sum::<Vector3<f64>>() / master.len() as f64;
            let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
            let drawn = (-3..=3)
                .flat_map(|dx| (-3..=3).map(move |dy| (dx, dy)))
                .filter_map(|(dx, dy)| canvas.pixel(u as i64 + dx, v as i64 + dy))
                .any(|px| px != [225, 225, 225]);
            assert!(drawn, "nothing drawn at the master's centre");
        }
    }
}
