//! Video parsing on a sim recording's true geometry, for evaluation: the interaction markers of
//! the paper ("Video parsing": `d = dist(P)`, `t_b = {t | d^{t-1} > ε ∧ d^t < ε}`, `t_e = {t |
//! d^{t-1} < ε ∧ d^t > ε}`) with `d` the distance between the true shapes of two entities at
//! their true poses, in place of the distance between their observed clouds. Everything after
//! `dist()` is the pipeline's own [`VideoParser`] (ε, the γ filter, grasp markers from the
//! opening, approach markers, tool sweeps) and the joint rule, so that a score against these
//! intervals measures perception, not a difference of convention.
//!
//! The shapes: each object's pieces from the recording's metadata (every piece, collision or
//! not, as the masks show them; a mesh piece as its convex hull, as MuJoCo collides it), and
//! the gripper (or the hand, which the sim renders as the gripper) as its palm, its two fingers
//! at the true opening and, where the description gives it, its flange. The poses and openings
//! come from the `/gt/objects` and `/gt/gripper` channels. `dist()` is exact for these convex
//! pieces (parry's GJK); between two entities it is the least over their pieces' pairs.
//!
//! As in video parsing, an entity the camera does not see in a frame (fewer than `min_points`
//! pixels of it in the sim's unperturbed mask, at the back-projection stride; the beads inside
//! a cup) gives `d = +∞` there: the reference is a perfect perception of what the video shows,
//! not of what it hides. An entity it sees counts whole, its hidden side included (as a pose
//! tracker against the object's model gives it). Recordings without the pixel counts count
//! every entity as seen.

use std::collections::BTreeMap;
use std::path::Path;

use fmimic_shared::geometry::to_parry;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d::math::{Pose, Vec3};
use parry3d::query;
use parry3d::shape::SharedShape;

use super::ground::GroundingError;
use super::object_model::ObjectModel;
use super::video_parsing::{
    ContactInterval, FrameMeasurement, VideoParser, VideoParsingParams, fixed_objects,
    without_joint_contacts,
};
use crate::ingest::{
    IngestError, McapEvent, McapStream, ObjectDescription, PieceShape, read_demo_metadata,
    read_metadata,
};

/// Why a recording's true geometry cannot be used (an older recording, another sim): the
/// evaluation then falls back to the physical contacts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Missing(pub String);

/// A convex piece: its pose in the entity frame (parry's shape frame), the shape, and a sphere
/// about `centre` (entity frame) that holds it.
#[derive(Clone)]
struct Piece {
    entity_from_shape: Isometry3<f64>,
    shape: SharedShape,
    centre: Point3<f64>,
    radius_m: f64,
}

/// Corners or vertices of a piece in its own frame: its bounding box and sphere.
fn piece_points(shape: &PieceShape) -> Vec<Point3<f64>> {
    let corners = |h: Vector3<f64>| -> Vec<Point3<f64>> {
        (0..8)
            .map(|i| {
                let s = |k: u32| if i & (1 << k) == 0 { -1.0 } else { 1.0 };
                Point3::new(s(0) * h.x, s(1) * h.y, s(2) * h.z)
            })
            .collect()
    };
    match shape {
        PieceShape::Box { half_extents } => corners(*half_extents),
        PieceShape::Sphere { radius } => corners(Vector3::repeat(*radius)),
        PieceShape::Cylinder {
            radius,
            half_height,
        } => corners(Vector3::new(*radius, *radius, *half_height)),
        PieceShape::Capsule {
            radius,
            half_length,
        } => corners(Vector3::new(*radius, *radius, half_length + radius)),
        PieceShape::Mesh { vertices, .. } => vertices.clone(),
    }
}

pub(crate) fn vec3(p: &Point3<f64>) -> Vec3 {
    Vec3::new(p.x as f32, p.y as f32, p.z as f32)
}

/// The parry shape of a piece (MuJoCo's axes: a cylinder's and a capsule's along z) and the
/// pose of parry's shape frame in the piece frame.
pub(crate) fn parry_shape(shape: &PieceShape) -> Option<(SharedShape, Isometry3<f64>)> {
    let identity = Isometry3::identity();
    Some(match shape {
        PieceShape::Box { half_extents: h } => (
            SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32),
            identity,
        ),
        PieceShape::Sphere { radius } => (SharedShape::ball(*radius as f32), identity),
        // parry's cylinder stands along y: turned by +90° about x, y goes to z.
        PieceShape::Cylinder {
            radius,
            half_height,
        } => (
            SharedShape::cylinder(*half_height as f32, *radius as f32),
            Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2),
        ),
        PieceShape::Capsule {
            radius,
            half_length,
        } => (
            SharedShape::capsule_z(*half_length as f32, *radius as f32),
            identity,
        ),
        PieceShape::Mesh { vertices, .. } => (
            SharedShape::convex_hull(&vertices.iter().map(vec3).collect::<Vec<_>>())?,
            identity,
        ),
    })
}

fn piece(shape: &PieceShape, entity_from_piece: &Isometry3<f64>) -> Option<Piece> {
    let (parry, piece_from_shape) = parry_shape(shape)?;
    let points: Vec<Point3<f64>> = piece_points(shape)
        .iter()
        .map(|p| entity_from_piece * p)
        .collect();
    let (centre, radius_m) = bounding_sphere(&points)?;
    Some(Piece {
        entity_from_shape: entity_from_piece * piece_from_shape,
        shape: parry,
        centre,
        radius_m,
    })
}

/// A sphere about the points' bounding-box centre that holds them.
fn bounding_sphere(points: &[Point3<f64>]) -> Option<(Point3<f64>, f64)> {
    let first = points.first()?;
    let (lo, hi) = points.iter().fold((*first, *first), |(lo, hi), p| {
        (
            lo.coords.inf(&p.coords).into(),
            hi.coords.sup(&p.coords).into(),
        )
    });
    let centre = nalgebra::center(&lo, &hi);
    let radius = points
        .iter()
        .map(|p| (p - centre).norm())
        .fold(0.0, f64::max);
    Some((centre, radius))
}

/// The parallel-jaw gripper of the recording's `gripper` metadata entry, in its TCP frame
/// (z: palm → fingertips, y: closing axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperShape {
    pub finger_length_m: f64,
    pub finger_thickness_m: f64,
    pub finger_depth_m: f64,
    pub fingertip_offset_m: f64,
    pub palm_half_extents_m: [f64; 3],
    pub palm_bottom_z_m: f64,
    /// Radius, half height and centre z of the flange cylinder, when described.
    pub flange: Option<[f64; 3]>,
}

impl GripperShape {
    /// Parses the `gripper` metadata entry; `Err` says what is missing.
    pub fn from_json(text: &str) -> Result<Self, String> {
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
        if v.get("type").and_then(|t| t.as_str()) != Some("parallel_jaw") {
            return Err(format!(
                "gripper type {:?}, not parallel_jaw",
                v.get("type")
            ));
        }
        let length = |k: &str| {
            v.get(k)
                .and_then(serde_json::Value::as_f64)
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("no {k}"))
        };
        let positive = |k: &str| length(k).and_then(|x| (x > 0.0).then_some(x).ok_or(k.into()));
        let palm: Vec<f64> = v
            .get("palm_half_extents_m")
            .and_then(|a| a.as_array())
            .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
            .unwrap_or_default();
        let [px, py, pz] = palm[..] else {
            return Err("palm_half_extents_m needs 3 numbers".into());
        };
        if !(px > 0.0 && py > 0.0 && pz > 0.0) {
            return Err("palm half extents must be positive".into());
        }
        let flange = match (
            positive("flange_radius_m"),
            positive("flange_half_height_m"),
            length("flange_centre_z_m"),
        ) {
            (Ok(r), Ok(h), Ok(z)) => Some([r, h, z]),
            _ => None,
        };
        Ok(Self {
            finger_length_m: positive("finger_length_m")?,
            finger_thickness_m: positive("finger_thickness_m")?,
            finger_depth_m: positive("finger_depth_m")?,
            fingertip_offset_m: length("fingertip_offset_m")?,
            palm_half_extents_m: [px, py, pz],
            palm_bottom_z_m: length("palm_bottom_z_m")?,
            flange,
        })
    }

    /// Its pieces in the TCP frame, each finger `finger_m` (left, +y; right, −y) off the
    /// closing axis (the sim's finger joints: half the opening each when they close evenly).
    fn pieces(&self, finger_m: [f64; 2]) -> Vec<Piece> {
        let boxed = |centre: Vector3<f64>, half: Vector3<f64>| {
            piece(
                &PieceShape::Box { half_extents: half },
                &Isometry3::translation(centre.x, centre.y, centre.z),
            )
        };
        let finger_half = Vector3::new(
            self.finger_depth_m / 2.0,
            self.finger_thickness_m / 2.0,
            self.finger_length_m / 2.0,
        );
        let finger_z = self.fingertip_offset_m - self.finger_length_m / 2.0;
        let [px, py, pz] = self.palm_half_extents_m;
        let mut out: Vec<Option<Piece>> = vec![
            boxed(
                Vector3::new(0.0, 0.0, self.palm_bottom_z_m - pz),
                Vector3::new(px, py, pz),
            ),
            boxed(
                Vector3::new(0.0, finger_m[0] + self.finger_thickness_m / 2.0, finger_z),
                finger_half,
            ),
            boxed(
                Vector3::new(
                    0.0,
                    -(finger_m[1] + self.finger_thickness_m / 2.0),
                    finger_z,
                ),
                finger_half,
            ),
        ];
        if let Some([radius, half_height, z]) = self.flange {
            out.push(piece(
                &PieceShape::Cylinder {
                    radius,
                    half_height,
                },
                &Isometry3::translation(0.0, 0.0, z),
            ));
        }
        out.into_iter().flatten().collect()
    }
}

/// An entity's true shape in its own frame.
struct TrueShape {
    pieces: Vec<Piece>,
    /// Points of its surface mesh (its bounding box in any frame).
    vertices: Vec<Point3<f64>>,
    /// Centroid of its surface.
    centroid: Point3<f64>,
}

/// An object's shape from all its pieces (the masks show the visual ones too).
fn object_shape(object: &ObjectDescription) -> Result<TrueShape, String> {
    if object.pieces.is_empty() {
        return Err(format!("object {} has no pieces", object.name));
    }
    let pieces = object
        .pieces
        .iter()
        .map(|p| {
            piece(&p.shape, &p.object_from_piece)
                .ok_or_else(|| format!("a mesh piece of {} has no convex hull", object.name))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut every_piece = object.clone();
    for p in &mut every_piece.pieces {
        p.collides = true;
    }
    let model = ObjectModel::from_description(&every_piece).map_err(|e| e.to_string())?;
    let centroid = model
        .points_in_object
        .centroid()
        .ok_or_else(|| format!("object {} has no surface", object.name))?;
    Ok(TrueShape {
        pieces,
        vertices: model.mesh.vertices,
        centroid,
    })
}

/// An entity placed in one frame: its pieces' poses (any common frame) and sphere centres.
struct Placed<'a> {
    pieces: Vec<(Pose, &'a SharedShape, Point3<f64>, f64)>,
    centre: Point3<f64>,
    radius_m: f64,
}

fn place<'a>(pieces: &'a [Piece], frame_from_entity: &Isometry3<f64>) -> Placed<'a> {
    let placed: Vec<(Pose, &SharedShape, Point3<f64>, f64)> = pieces
        .iter()
        .map(|p| {
            (
                to_parry(&(frame_from_entity * p.entity_from_shape)),
                &p.shape,
                frame_from_entity * p.centre,
                p.radius_m,
            )
        })
        .collect();
    let centres: Vec<Point3<f64>> = placed.iter().map(|p| p.2).collect();
    let (centre, _) = bounding_sphere(&centres).unwrap_or((Point3::origin(), 0.0));
    let radius_m = placed
        .iter()
        .map(|p| (p.2 - centre).norm() + p.3)
        .fold(0.0, f64::max);
    Placed {
        pieces: placed,
        centre,
        radius_m,
    }
}

/// `dist()` of two placed entities: the least distance over their pieces' pairs, exact where
/// it is below `cutoff_m`; beyond, a lower bound above `cutoff_m` (the gap of their spheres).
fn true_distance(a: &Placed, b: &Placed, cutoff_m: f64) -> f64 {
    let gap = (a.centre - b.centre).norm() - a.radius_m - b.radius_m;
    if gap > cutoff_m {
        return gap;
    }
    let mut best = f64::INFINITY;
    for (pa, sa, ca, ra) in &a.pieces {
        for (pb, sb, cb, rb) in &b.pieces {
            if (ca - cb).norm() - ra - rb >= best {
                continue;
            }
            // Convex pairs are always supported; one that is not counts as apart.
            let d = query::distance(pa, &***sa, pb, &***sb)
                .map_or(f64::INFINITY, |d| f64::from(d.distance));
            best = best.min(d);
            if best <= 0.0 {
                return 0.0;
            }
        }
    }
    best
}

/// One entity's ground truth in one frame.
#[derive(Debug, Clone, Copy)]
struct TruePose {
    world_from_entity: Isometry3<f64>,
    camera_from_entity: Isometry3<f64>,
    /// Pixels of the entity in the unperturbed mask (`None`: not recorded).
    visible_px: Option<u64>,
}

/// One frame of the ground truth.
#[derive(Debug, Clone, Default)]
struct TrueFrame {
    log_time_ns: u64,
    objects: BTreeMap<String, TruePose>,
    /// The TCP's pose and the two finger offsets (m).
    gripper: Option<(TruePose, [f64; 2])>,
}

fn json_pose(v: Option<&serde_json::Value>) -> Option<Isometry3<f64>> {
    let v = v?;
    let number = |a: &serde_json::Value, i: usize| a.get(i).and_then(serde_json::Value::as_f64);
    let (p, q) = (v.get("position")?, v.get("orientation")?);
    let t = Translation3::new(number(p, 0)?, number(p, 1)?, number(p, 2)?);
    let q = Quaternion::new(number(q, 0)?, number(q, 1)?, number(q, 2)?, number(q, 3)?);
    (q.norm() > 1e-9 && q.norm().is_finite() && t.vector.iter().all(|x| x.is_finite()))
        .then(|| Isometry3::from_parts(t, UnitQuaternion::from_quaternion(q)))
}

/// The `/gt/objects` and `/gt/gripper` messages, by frame index.
fn read_truth(path: &Path) -> Result<BTreeMap<u64, TrueFrame>, GroundingError> {
    let mut frames: BTreeMap<u64, TrueFrame> = BTreeMap::new();
    for event in McapStream::open(path)? {
        let McapEvent::Message {
            channel,
            data,
            log_time_ns,
        } = event?
        else {
            continue;
        };
        let topic = channel.topic.as_str();
        if topic != "/gt/objects" && topic != "/gt/gripper" {
            continue;
        }
        let bad = |reason: String| IngestError::Message {
            path: path.to_owned(),
            topic: topic.to_owned(),
            index: 0,
            log_time_ns,
            reason,
        };
        let v: serde_json::Value = serde_json::from_slice(&data).map_err(|e| bad(e.to_string()))?;
        let index = v
            .get("frame_index")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| bad("no frame_index".into()))?;
        let frame = frames.entry(index).or_default();
        frame.log_time_ns = log_time_ns;
        if topic == "/gt/objects" {
            for o in v
                .get("objects")
                .and_then(|o| o.as_array())
                .into_iter()
                .flatten()
            {
                let name = o.get("name").and_then(|n| n.as_str());
                let world = json_pose(o.get("world_from_object"));
                let camera = json_pose(o.get("camera_from_object"));
                let (Some(name), Some(world), Some(camera)) = (name, world, camera) else {
                    return Err(bad("an object without name or poses".into()).into());
                };
                let pose = TruePose {
                    world_from_entity: world,
                    camera_from_entity: camera,
                    visible_px: o.get("visible_px").and_then(serde_json::Value::as_u64),
                };
                frame.objects.insert(name.to_owned(), pose);
            }
        } else {
            let world = json_pose(v.get("world_from_tcp"));
            let camera = json_pose(v.get("camera_from_tcp"));
            let width = v.get("width_m").and_then(serde_json::Value::as_f64);
            let fingers = v
                .get("finger_opening_m")
                .and_then(|a| a.as_array())
                .and_then(|a| Some([a.first()?.as_f64()?, a.get(1)?.as_f64()?]));
            let (Some(world), Some(camera), Some(width)) = (world, camera, width) else {
                return Err(bad("no world_from_tcp, camera_from_tcp or width_m".into()).into());
            };
            let fingers = fingers.unwrap_or([width / 2.0; 2]);
            if fingers.iter().any(|f| !f.is_finite()) {
                return Err(bad(format!("finger opening {fingers:?}")).into());
            }
            let pose = TruePose {
                world_from_entity: world,
                camera_from_entity: camera,
                visible_px: v.get("visible_px").and_then(serde_json::Value::as_u64),
            };
            frame.gripper = Some((pose, fingers));
        }
    }
    Ok(frames)
}

/// The kept contact intervals of video parsing on the recording's true geometry, with the
/// pipeline's `params` and joint rule; `Ok(Err(_))` says why the recording cannot give them.
pub fn true_intervals(
    path: &Path,
    params: &VideoParsingParams,
) -> Result<Result<Vec<ContactInterval>, Missing>, GroundingError> {
    let metadata = read_demo_metadata(path)?;
    let entries = read_metadata(path, "fmimic")?.unwrap_or_default();
    let Some(gripper) = entries.get("gripper") else {
        return Ok(Err(Missing("no gripper description".into())));
    };
    let gripper = GripperShape::from_json(gripper).map_err(|reason| GroundingError::Metadata {
        path: path.to_owned(),
        reason: format!("gripper description: {reason}"),
    })?;
    let mut parser = VideoParser::new(&metadata.mask_labels, params.clone())?
        .with_fixed(fixed_objects(&metadata));
    let names: Vec<String> = parser.entity_names().map(str::to_owned).collect();
    // The objects' pieces; the hand (entity 0) is posed per frame.
    let mut shapes: Vec<TrueShape> = Vec::with_capacity(names.len());
    for name in &names[1..] {
        let Some(object) = metadata.objects.iter().find(|o| &o.name == name) else {
            return Ok(Err(Missing(format!("no shape of {name}"))));
        };
        shapes.push(
            object_shape(object).map_err(|reason| GroundingError::Metadata {
                path: path.to_owned(),
                reason,
            })?,
        );
    }
    let truth = read_truth(path)?;
    if truth.is_empty() || truth.values().all(|f| f.gripper.is_none()) {
        return Ok(Err(Missing("no /gt/objects or /gt/gripper poses".into())));
    }
    // Exact distances where a threshold may read them: ε, and ε_a (approach markers) of the
    // largest object, whose extent (a box diagonal) is at most 2√3 times its sphere's radius.
    let largest = shapes
        .iter()
        .map(|s| place(&s.pieces, &Isometry3::identity()).radius_m)
        .fold(0.0, f64::max);
    let cutoff_m = params
        .epsilon_m
        .max(params.approach_extents.unwrap_or(0.0) * 2.0 * 3f64.sqrt() * largest)
        + 0.01;
    let pairs: Vec<(usize, usize)> = parser.pairs().collect();
    let width_px = entries
        .get("width")
        .and_then(|w| w.parse::<usize>().ok())
        .unwrap_or(params.sampling_width_px);
    let stride_sq = (params.pixel_stride(width_px) as u64).pow(2);
    for (&index, frame) in &truth {
        let mut extents_m = vec![0.0; names.len()];
        let mut centroids = vec![None; names.len()];
        let (mut hand_position, mut opening_m) = (None, None);
        // Distances in the camera frame (as the clouds are), centroids in the world's.
        let mut hand = None;
        if let Some((pose, fingers)) = &frame.gripper {
            // The hand's extent and centroid are not read by video parsing.
            let pieces = gripper.pieces(*fingers);
            let vertices = pieces.iter().map(|p| p.centre).collect();
            let shape = TrueShape {
                pieces,
                vertices,
                centroid: Point3::origin(),
            };
            hand = Some((shape, *pose));
            hand_position = Some(Point3::from(pose.world_from_entity.translation.vector));
            opening_m = Some(fingers[0] + fingers[1]);
        }
        let mut placed: Vec<Option<Placed>> = Vec::with_capacity(names.len());
        for (k, name) in names.iter().enumerate() {
            let posed = if k == 0 {
                hand.as_ref().map(|(s, p)| (s, *p))
            } else {
                frame.objects.get(name).map(|p| (&shapes[k - 1], *p))
            };
            // As video parsing: too few pixels of an entity (at the back-projection stride)
            // and it is not seen in this frame.
            let seen = |p: &TruePose| {
                p.visible_px
                    .is_none_or(|px| px / stride_sq >= params.min_points as u64)
            };
            match posed.filter(|(_, p)| seen(p)) {
                Some((shape, pose)) => {
                    extents_m[k] = extent(&shape.vertices, &pose.camera_from_entity);
                    centroids[k] = Some(pose.world_from_entity * shape.centroid);
                    placed.push(Some(place(&shape.pieces, &pose.camera_from_entity)));
                }
                None => placed.push(None),
            }
        }
        let distances_m = pairs
            .iter()
            .map(|&(a, b)| match (&placed[a], &placed[b]) {
                (Some(a), Some(b)) => true_distance(a, b, cutoff_m),
                _ => f64::INFINITY,
            })
            .collect();
        parser.push_measurement(FrameMeasurement {
            index,
            log_time_ns: frame.log_time_ns,
            distances_m,
            extents_m,
            centroids,
            hand_position,
            opening_m,
        })?;
    }
    Ok(Ok(without_joint_contacts(
        parser.finish()?,
        &metadata.objects,
    )))
}

/// The diagonal of the camera-frame bounding box of the points (as of a cloud's).
fn extent(points: &[Point3<f64>], camera_from_entity: &Isometry3<f64>) -> f64 {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in points {
        let q = camera_from_entity * p;
        lo = lo.inf(&q.coords);
        hi = hi.sup(&q.coords);
    }
    if lo.x.is_finite() {
        (hi - lo).norm()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// The sim's gripper description (`fmimic_sim.robot.geometry_description`).
    const SIM_GRIPPER: &str = r#"{"type": "parallel_jaw", "max_width_m": 0.08,
        "finger_length_m": 0.05, "finger_thickness_m": 0.012, "finger_depth_m": 0.02,
        "fingertip_offset_m": 0.015, "palm_half_extents_m": [0.03, 0.055, 0.015],
        "palm_bottom_z_m": -0.035, "flange_radius_m": 0.035, "flange_half_height_m": 0.02,
        "flange_centre_z_m": -0.085, "frame": "tcp"}"#;

    fn one(shape: PieceShape, at: Isometry3<f64>) -> Vec<Piece> {
        vec![piece(&shape, &Isometry3::identity()).unwrap()]
            .into_iter()
            .map(|mut p| {
                p.entity_from_shape = at * p.entity_from_shape;
                p.centre = at * p.centre;
                p
            })
            .collect()
    }

    fn d(a: &[Piece], b: &[Piece]) -> f64 {
        let id = Isometry3::identity();
        true_distance(&place(a, &id), &place(b, &id), 1.0)
    }

    #[test]
    fn distances_of_primitives_are_exact() {
        let cube = |x: f64| {
            one(
                PieceShape::Box {
                    half_extents: Vector3::repeat(0.02),
                },
                Isometry3::translation(x, 0.0, 0.0),
            )
        };
        // Faces 6 cm apart, touching, overlapping.
        assert_relative_eq!(d(&cube(0.0), &cube(0.1)), 0.06, epsilon = 1e-6);
        assert_relative_eq!(d(&cube(0.0), &cube(0.04)), 0.0, epsilon = 1e-6);
        assert_eq!(d(&cube(0.0), &cube(0.01)), 0.0);
        // A MuJoCo cylinder stands along z: a ball 10 cm above its centre is 10 − 3 − 1 cm off
        // its top; 10 cm to its side, 10 − 5 − 1 cm off its wall.
        let can = one(
            PieceShape::Cylinder {
                radius: 0.05,
                half_height: 0.03,
            },
            Isometry3::identity(),
        );
        let ball = |x: f64, z: f64| {
            one(
                PieceShape::Sphere { radius: 0.01 },
                Isometry3::translation(x, 0.0, z),
            )
        };
        assert_relative_eq!(d(&can, &ball(0.0, 0.1)), 0.06, epsilon = 1e-6);
        assert_relative_eq!(d(&can, &ball(0.1, 0.0)), 0.04, epsilon = 1e-6);
        // A capsule along z: 2 cm half length, 1 cm radius.
        let pill = one(
            PieceShape::Capsule {
                radius: 0.01,
                half_length: 0.02,
            },
            Isometry3::identity(),
        );
        assert_relative_eq!(d(&pill, &ball(0.0, 0.1)), 0.06, epsilon = 1e-6);
        // A mesh: its convex hull (a tetrahedron with a face on z = 0).
        let tetra = one(
            PieceShape::Mesh {
                vertices: vec![
                    Point3::new(0.0, 0.0, 0.0),
                    Point3::new(0.05, 0.0, 0.0),
                    Point3::new(0.0, 0.05, 0.0),
                    Point3::new(0.0, 0.0, 0.05),
                ],
                faces: vec![[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]],
            },
            Isometry3::identity(),
        );
        assert_relative_eq!(d(&tetra, &ball(0.01, -0.05)), 0.04, epsilon = 1e-6);
    }

    #[test]
    fn far_pairs_give_a_lower_bound_past_the_cutoff() {
        let ball = |x: f64| {
            one(
                PieceShape::Sphere { radius: 0.01 },
                Isometry3::translation(x, 0.0, 0.0),
            )
        };
        let id = Isometry3::identity();
        let (near, far) = (ball(0.0), ball(1.0));
        let (a, b) = (place(&near, &id), place(&far, &id));
        let bound = true_distance(&a, &b, 0.1);
        assert!((0.1..=0.98 + 1e-9).contains(&bound), "{bound}");
        assert_relative_eq!(true_distance(&a, &b, 2.0), 0.98, epsilon = 1e-6);
    }

    #[test]
    fn the_sim_gripper_closes_its_fingers_on_a_block() {
        let g = GripperShape::from_json(SIM_GRIPPER).unwrap();
        assert_eq!(g.flange, Some([0.035, 0.02, -0.085]));
        // A 4 cm block at the grasp centre: fingers 3 cm off the axis clear it by 1 cm each,
        // fingers 2 cm off touch it.
        let block = one(
            PieceShape::Box {
                half_extents: Vector3::repeat(0.02),
            },
            Isometry3::identity(),
        );
        assert_relative_eq!(d(&g.pieces([0.03, 0.03]), &block), 0.01, epsilon = 1e-6);
        assert_relative_eq!(d(&g.pieces([0.02, 0.02]), &block), 0.0, epsilon = 1e-6);
        // Uneven fingers: the nearer one counts.
        assert_relative_eq!(d(&g.pieces([0.03, 0.025]), &block), 0.005, epsilon = 1e-6);
        // The palm's face is 3.5 cm behind the TCP: a block 5 cm behind it is 1.5 − 2 … the
        // block's face 3 cm behind the TCP is 5 mm off the palm.
        let behind = one(
            PieceShape::Box {
                half_extents: Vector3::new(0.005, 0.005, 0.005),
            },
            Isometry3::translation(0.0, 0.0, -0.025),
        );
        assert_relative_eq!(d(&g.pieces([0.04, 0.04]), &behind), 0.005, epsilon = 1e-6);
        // Without a flange in the description, three pieces.
        let old = SIM_GRIPPER.replace("flange_radius_m", "unknown");
        let g = GripperShape::from_json(&old).unwrap();
        assert_eq!((g.flange, g.pieces([0.0, 0.0]).len()), (None, 3));
    }

    #[test]
    fn bad_gripper_descriptions_are_errors() {
        let cases: [(String, &str); 4] = [
            ("{".into(), "EOF"),
            (r#"{"type": "suction"}"#.into(), "parallel_jaw"),
            (
                SIM_GRIPPER.replace("\"finger_length_m\": 0.05", "\"finger_length_m\": -1"),
                "finger_length_m",
            ),
            (
                SIM_GRIPPER.replace("[0.03, 0.055, 0.015]", "[0.03]"),
                "palm_half_extents_m",
            ),
        ];
        for (bad, says) in &cases {
            let e = GripperShape::from_json(bad).unwrap_err();
            assert!(e.contains(*says), "{bad}: {e}");
        }
    }

    #[test]
    fn extent_is_the_camera_frame_box_diagonal() {
        let square = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.0),
            Point3::new(0.0, 0.1, 0.0),
            Point3::new(0.1, 0.1, 0.0),
        ];
        assert_relative_eq!(
            extent(&square, &Isometry3::identity()),
            0.1 * 2f64.sqrt(),
            epsilon = 1e-12
        );
        // Turned 45° about z: a 0.1·√2 by 0.1·√2 box.
        let turned = Isometry3::rotation(Vector3::z() * std::f64::consts::FRAC_PI_4);
        assert_relative_eq!(extent(&square, &turned), 0.2, epsilon = 1e-12);
        assert_eq!(extent(&[], &turned), 0.0);
    }
}
