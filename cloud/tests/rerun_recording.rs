//! `write_rerun_recording` on a small demo made here (no simulator): a gripper picks a block up,
//! carries it and puts it down, ray-cast to depth, colour and mask at 160×120 and written as an
//! MCAP of ROS 2 CDR messages on the sim's topics. The demo is grounded, its recording written
//! and decoded back with rerun's own decoder: every frame's colour and depth image, the camera,
//! each track's poses (equal to the grounded ones), the block's model, the paths and the
//! segments are there. Built only with the `rerun` feature.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use fmimic_cloud::grounding::{
    GroundingParams, ObjectModel, RerunParams, RerunRecordingError, ground, write_rerun_recording,
};
use fmimic_cloud::ingest::{ChannelMap, read_demo_metadata};
use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_shared::model::{GroundedDemo, Phase};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use re_sdk::TimelineName;
use re_sdk::external::re_log_encoding::DecoderApp;
use re_sdk::log::{Chunk, LogMsg};
use re_sdk_types::archetypes::{Image, Mesh3D, Pinhole, TextLog, Transform3D};
use re_sdk_types::components::{PinholeProjection, Position3D, Text, Translation3D};

const W: usize = 160;
const H: usize = 120;
const FX: f64 = 180.0;
const FPS: f64 = 10.0;
const BLOCK_HALF_M: f64 = 0.03;
/// Mask ids: 0 background, then the objects in metadata order, the gripper last.
const TABLE: u16 = 1;
const BLOCK: u16 = 2;
const GRIPPER: u16 = 3;

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("fmimic-rerun-{}-{name}", std::process::id()))
}

/// A ROS 2 CDR payload (little-endian), aligned from the end of the encapsulation header.
struct Cdr(Vec<u8>);

impl Cdr {
    fn new() -> Self {
        Cdr(vec![0, 1, 0, 0])
    }
    fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend(v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.0.extend(v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend(s.as_bytes());
        self.0.push(0);
    }
    fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.0.extend(b);
    }
    fn header(&mut self, stamp_ns: u64, frame_id: &str) {
        self.u32((stamp_ns / 1_000_000_000) as u32);
        self.u32((stamp_ns % 1_000_000_000) as u32);
        self.string(frame_id);
    }
}

fn image_msg(stamp_ns: u64, encoding: &str, bytes_per_px: usize, data: &[u8]) -> Vec<u8> {
    let mut c = Cdr::new();
    c.header(stamp_ns, "camera");
    c.u32(H as u32);
    c.u32(W as u32);
    c.string(encoding);
    c.0.push(0); // little-endian
    c.u32((W * bytes_per_px) as u32);
    c.bytes(data);
    c.0
}

fn calibration_msg(stamp_ns: u64) -> Vec<u8> {
    let mut c = Cdr::new();
    c.header(stamp_ns, "camera");
    c.u32(H as u32);
    c.u32(W as u32);
    c.string("plumb_bob");
    c.u32(5);
    for _ in 0..5 {
        c.f64(0.0);
    }
    let (cx, cy) = ((W as f64 - 1.0) / 2.0, (H as f64 - 1.0) / 2.0);
    for v in [FX, 0.0, cx, 0.0, FX, cy, 0.0, 0.0, 1.0] {
        c.f64(v);
    }
    c.0
}

fn pose_msg(stamp_ns: u64, frame_id: &str, pose: &Isometry3<f64>) -> Vec<u8> {
    let mut c = Cdr::new();
    c.header(stamp_ns, frame_id);
    let t = pose.translation.vector;
    let q = pose.rotation.coords; // i, j, k, w
    for v in [t.x, t.y, t.z, q.x, q.y, q.z, q.w] {
        c.f64(v);
    }
    c.0
}

/// The camera: 0.6 m from the table's centre, looking down at it from the front.
fn world_from_camera() -> Isometry3<f64> {
    let eye = Point3::new(0.05, -0.42, 0.38);
    let target = Point3::new(0.05, 0.0, 0.04);
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// The grasp centre (TCP: z down along the fingers, y along the closing axis, world x) and the
/// finger opening at frame `f`; the block's centre while it is held.
fn gripper_at(f: usize) -> (Point3<f64>, f64) {
    let lerp = |a: [f64; 3], b: [f64; 3], s: f64| {
        let s = s.clamp(0.0, 1.0);
        Point3::new(
            a[0] + (b[0] - a[0]) * s,
            a[1] + (b[1] - a[1]) * s,
            a[2] + (b[2] - a[2]) * s,
        )
    };
    let (top, grasp, lifted, put) = (
        [0.0, 0.0, 0.20],
        [0.0, 0.0, BLOCK_HALF_M],
        [0.05, 0.0, 0.13],
        [0.10, 0.0, BLOCK_HALF_M],
    );
    let (open, closed) = (0.09, 2.0 * BLOCK_HALF_M);
    let s = |a: usize, b: usize| (f as f64 - a as f64) / (b - a) as f64;
    match f {
        0..=9 => (lerp(top, grasp, s(0, 9)), open),
        10..=13 => (lerp(grasp, grasp, 0.0), open + (closed - open) * s(10, 13)),
        14..=24 => (lerp(grasp, lifted, s(13, 24)), closed),
        25..=34 => (lerp(lifted, put, s(24, 34)), closed),
        35..=38 => (lerp(put, put, 0.0), closed + (open - closed) * s(34, 38)),
        _ => (lerp(put, [0.10, 0.0, 0.20], s(38, 48)), open),
    }
}
const FRAMES: usize = 49;

fn block_at(f: usize) -> Point3<f64> {
    match f {
        0..=13 => Point3::new(0.0, 0.0, BLOCK_HALF_M),
        14..=34 => gripper_at(f).0,
        _ => Point3::new(0.10, 0.0, BLOCK_HALF_M),
    }
}

/// The scene at frame `f` as axis-aligned boxes (lo, hi, mask id) in the world.
fn scene(f: usize) -> Vec<([f64; 3], [f64; 3], u16)> {
    let b = block_at(f);
    let (tcp, width) = gripper_at(f);
    let half = BLOCK_HALF_M;
    let mut boxes = vec![
        ([-0.5, -0.5, -0.04], [0.5, 0.5, 0.0], TABLE),
        (
            [b.x - half, b.y - half, b.z - half],
            [b.x + half, b.y + half, b.z + half],
            BLOCK,
        ),
    ];
    // Two fingers (12 × 24 × 50 mm, pads `width` apart) and the palm above them.
    for side in [-1.0, 1.0] {
        let x = tcp.x + side * (width / 2.0 + 0.006);
        boxes.push((
            [x - 0.006, tcp.y - 0.012, tcp.z - 0.025],
            [x + 0.006, tcp.y + 0.012, tcp.z + 0.025],
            GRIPPER,
        ));
    }
    let palm_x = width / 2.0 + 0.012;
    boxes.push((
        [tcp.x - palm_x, tcp.y - 0.015, tcp.z + 0.025],
        [tcp.x + palm_x, tcp.y + 0.015, tcp.z + 0.045],
        GRIPPER,
    ));
    boxes
}

/// Ray-cast depth (mm), mask and colour of frame `f`.
fn render(f: usize, world_from_camera: &Isometry3<f64>) -> (Vec<u8>, Vec<u8>, Vec<u8>) {
    let boxes = scene(f);
    let (cx, cy) = ((W as f64 - 1.0) / 2.0, (H as f64 - 1.0) / 2.0);
    let eye = world_from_camera.translation.vector;
    let (mut depth, mut mask, mut rgb) = (Vec::new(), Vec::new(), Vec::new());
    for v in 0..H {
        for u in 0..W {
            // Along the ray p = eye + t·d, the camera z of p is t.
            let d = world_from_camera.rotation
                * Vector3::new((u as f64 - cx) / FX, (v as f64 - cy) / FX, 1.0);
            let mut hit: Option<(f64, u16)> = None;
            for (lo, hi, id) in &boxes {
                let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                for k in 0..3 {
                    let (a, b) = ((lo[k] - eye[k]) / d[k], (hi[k] - eye[k]) / d[k]);
                    t0 = t0.max(a.min(b));
                    t1 = t1.min(a.max(b));
                }
                if t0 <= t1 && hit.is_none_or(|(t, _)| t0 < t) {
                    hit = Some((t0, *id));
                }
            }
            let (mm, id) = hit.map_or((0, 0), |(t, id)| ((t * 1000.0).round() as u16, id));
            depth.extend(mm.to_le_bytes());
            mask.extend(id.to_le_bytes());
            rgb.extend(match id {
                TABLE => [150, 120, 90],
                BLOCK => [200, 40, 40],
                GRIPPER => [60, 60, 70],
                _ => [0, 0, 0],
            });
        }
    }
    (depth, mask, rgb)
}

/// Writes the demo as an MCAP on the sim's topics (CDR messages, a JSON gripper width).
fn write_demo(path: &Path) {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(&mut out).unwrap();
    let none = BTreeMap::new();
    // A CDR channel of a ROS 2 type, or a JSON one without a schema.
    let mut channel = |topic: &str, ros_type: Option<&str>| match ros_type {
        Some(name) => {
            let schema = w.add_schema(name, "ros2msg", b"").unwrap();
            w.add_channel(schema, topic, "cdr", &none).unwrap()
        }
        None => w.add_channel(0, topic, "json", &none).unwrap(),
    };
    let depth = channel("/camera/depth", Some("sensor_msgs/msg/Image"));
    let color = channel("/camera/color", Some("sensor_msgs/msg/Image"));
    let mask = channel("/camera/mask", Some("sensor_msgs/msg/Image"));
    let calibration = channel("/camera/calibration", Some("sensor_msgs/msg/CameraInfo"));
    let camera_pose = channel("/camera/pose", Some("geometry_msgs/msg/PoseStamped"));
    let gripper_pose = channel("/gripper/pose", Some("geometry_msgs/msg/PoseStamped"));
    let gripper_width = channel("/gripper/width", None);
    // TCP axes in the world: x = world y, y = world x (closing), z = −world z (approach).
    let world_from_tcp_rotation =
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 1.0, 0.0, //
            1.0, 0.0, 0.0, //
            0.0, 0.0, -1.0,
        )));
    let world_from_camera = world_from_camera();
    let mut sequence = 0u32;
    for f in 0..FRAMES {
        let t_ns = (f as f64 / FPS * 1e9).round() as u64;
        let (d, m, c) = render(f, &world_from_camera);
        let (tcp, width) = gripper_at(f);
        let camera_from_tcp = world_from_camera.inverse()
            * Isometry3::from_parts(Translation3::from(tcp.coords), world_from_tcp_rotation);
        let width_json = serde_json::json!({"timestamp_ns": t_ns, "width_m": width}).to_string();
        let mut messages = vec![
            (calibration, calibration_msg(t_ns)),
            (depth, image_msg(t_ns, "16UC1", 2, &d)),
            (color, image_msg(t_ns, "rgb8", 3, &c)),
            (mask, image_msg(t_ns, "16UC1", 2, &m)),
            (gripper_pose, pose_msg(t_ns, "camera", &camera_from_tcp)),
            (gripper_width, width_json.into_bytes()),
        ];
        if f == 0 {
            messages.push((camera_pose, pose_msg(t_ns, "world", &world_from_camera)));
        }
        for (channel_id, data) in messages {
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence,
                log_time: t_ns,
                publish_time: t_ns,
            };
            sequence += 1;
            w.write_to_known_channel(&header, &data).unwrap();
        }
    }
    let objects = serde_json::json!([
        {"name": "table", "mask_id": TABLE, "joint": "fixed", "parent": "",
         "pieces": [{"type": "box", "size": [0.5, 0.5, 0.02], "pos": [0.0, 0.0, -0.02]}]},
        {"name": "block", "mask_id": BLOCK, "joint": "free", "parent": "",
         "pieces": [{"type": "box", "size": [BLOCK_HALF_M, BLOCK_HALF_M, BLOCK_HALF_M]}]},
    ]);
    let labels = serde_json::json!({"labels": {
        "0": "background", "1": "table", "2": "block", "3": "gripper"}});
    let entries: BTreeMap<String, String> = [
        ("format_version", "1".to_owned()),
        ("task", "pick_block".to_owned()),
        ("task_text", "put the block to the right".to_owned()),
        ("fps", FPS.to_string()),
        ("frames", FRAMES.to_string()),
        ("demonstrator", "robot".to_owned()),
        ("mask_labels", labels.to_string()),
        ("objects", objects.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect();
    w.write_metadata(&mcap::records::Metadata {
        name: "fmimic".into(),
        metadata: entries,
    })
    .unwrap();
    w.finish().unwrap();
}

/// The chunks of an .rrd file, decoded by rerun's decoder.
fn chunks(rrd: &Path) -> Vec<Chunk> {
    let file = std::io::BufReader::new(std::fs::File::open(rrd).unwrap());
    let mut chunks = Vec::new();
    for msg in DecoderApp::decode_lazy(file) {
        if let LogMsg::ArrowMsg(_, arrow) = msg.unwrap() {
            chunks.push(Chunk::from_arrow_msg(&arrow).unwrap());
        }
    }
    chunks
}

/// Frame index → values of `component` logged on `entity` (temporal rows only).
fn on_frames<C: re_sdk_types::Component + Clone>(
    chunks: &[Chunk],
    entity: &str,
    component: re_sdk_types::ComponentDescriptor,
) -> BTreeMap<i64, Vec<C>> {
    let frame = TimelineName::from("frame");
    let mut out = BTreeMap::new();
    for c in chunks
        .iter()
        .filter(|c| c.entity_path().to_string() == entity)
    {
        if c.is_static() {
            continue;
        }
        let times = c.iter_component_indices(frame, component.component);
        let values = c.iter_component::<C>(component.component);
        for ((t, _), v) in times.zip(values) {
            out.insert(t.as_i64(), v.to_vec());
        }
    }
    out
}

/// Values of `component` logged static on `entity`.
fn static_values<C: re_sdk_types::Component + Clone>(
    chunks: &[Chunk],
    entity: &str,
    component: re_sdk_types::ComponentDescriptor,
) -> Vec<C> {
    chunks
        .iter()
        .filter(|c| c.entity_path().to_string() == entity && c.is_static())
        .flat_map(|c| {
            c.iter_component::<C>(component.component)
                .collect::<Vec<_>>()
        })
        .flat_map(|v| v.to_vec())
        .collect()
}

fn assert_poses_logged(chunks: &[Chunk], demo: &GroundedDemo, track: &str, entity: &str) {
    let logged: BTreeMap<i64, Vec<Translation3D>> =
        on_frames(chunks, entity, Transform3D::descriptor_translation());
    let track = demo.track(track).unwrap();
    assert!(!track.frames.is_empty(), "{entity}: empty track");
    assert_eq!(
        logged.keys().copied().collect::<Vec<_>>(),
        track
            .frames
            .iter()
            .map(|&f| i64::from(f))
            .collect::<Vec<_>>(),
        "{entity}: a transform on every tracked frame"
    );
    for (f, pose) in track.frames.iter().zip(&track.poses_in_camera) {
        let t = &logged[&i64::from(*f)][0];
        let expected = pose.pose.translation.vector;
        for k in 0..3 {
            assert!(
                (f64::from(t.0.0[k]) - expected[k]).abs() < 1e-6,
                "{entity} frame {f}: {:?} vs {expected}",
                t.0.0
            );
        }
    }
}

#[test]
fn a_grounded_demo_reads_back_from_its_rerun_recording() {
    let mcap = temp("pick-block.mcap");
    write_demo(&mcap);
    let (demo, _) = ground(
        &mcap,
        None,
        &GroundingParams::default(),
        &OfflineReasoner::default(),
    )
    .unwrap();
    let grasp = demo
        .segments
        .iter()
        .find(|s| s.phase == Phase::Grasp)
        .unwrap_or_else(|| panic!("no grasp segment: {:?}", demo.segments));
    assert_eq!(
        (grasp.master.as_str(), grasp.slave.as_str()),
        ("block", "gripper")
    );

    let out = temp("pick-block.rrd");
    let summary = write_rerun_recording(
        &mcap,
        &demo,
        &ChannelMap::default(),
        &RerunParams::default(),
        &out,
    )
    .unwrap();
    assert_eq!(summary.frames, FRAMES as u64);
    assert_eq!(summary.color_images, FRAMES as u64);
    assert_eq!(summary.segments, demo.segments.len());
    let chunks = chunks(&out);

    let entities: BTreeSet<String> = chunks.iter().map(|c| c.entity_path().to_string()).collect();
    for e in [
        "/world",
        "/task",
        "/world/camera",
        "/world/camera/image",
        "/world/camera/image/rgb",
        "/world/camera/image/depth",
        "/world/camera/gripper",
        "/world/camera/objects/block",
        "/world/camera/objects/block/model",
        "/world/paths/gripper",
        "/world/paths/block",
        "/world/segments/0",
        "/world/segments/0/contacts",
        "/segments",
        "/plots/gripper_width_m",
    ] {
        assert!(entities.contains(e), "no {e} among {entities:?}");
    }
    // Only the demo's timelines.
    for c in chunks.iter().filter(|c| !c.is_static()) {
        let names: BTreeSet<String> = c.timelines().keys().map(|t| t.to_string()).collect();
        assert_eq!(
            names,
            BTreeSet::from(["frame".to_owned(), "time".to_owned()]),
            "{}",
            c.entity_path()
        );
    }

    // Every frame's colour image, the size of the camera's.
    let images: BTreeMap<i64, Vec<re_sdk_types::components::ImageBuffer>> = on_frames(
        &chunks,
        "/world/camera/image/rgb",
        Image::descriptor_buffer(),
    );
    assert_eq!(
        images.keys().copied().collect::<Vec<_>>(),
        (0..FRAMES as i64).collect::<Vec<_>>()
    );
    assert!(images.values().all(|b| b[0].0.0.len() == 3 * W * H));
    // The pinhole, principal point moved to rerun's pixel-corner origin.
    let k: BTreeMap<i64, Vec<PinholeProjection>> = on_frames(
        &chunks,
        "/world/camera/image",
        Pinhole::descriptor_image_from_camera(),
    );
    let m = k[&0][0].0.0;
    assert_eq!([m[0], m[4], m[6], m[7]], [FX as f32, FX as f32, 80.0, 60.0]);
    // The camera: logged once (a static camera), where the recording puts it.
    let camera: BTreeMap<i64, Vec<Translation3D>> = on_frames(
        &chunks,
        "/world/camera",
        Transform3D::descriptor_translation(),
    );
    assert_eq!(camera.keys().copied().collect::<Vec<_>>(), [0]);
    let eye = world_from_camera().translation.vector;
    for k in 0..3 {
        assert!((f64::from(camera[&0][0].0.0[k]) - eye[k]).abs() < 1e-6);
    }

    // The tracks: the grounded poses, frame by frame.
    assert_poses_logged(&chunks, &demo, "gripper", "/world/camera/gripper");
    assert_poses_logged(&chunks, &demo, "block", "/world/camera/objects/block");
    // The block's model: the mesh the tracker registers.
    let metadata = read_demo_metadata(&mcap).unwrap();
    let block = metadata.objects.iter().find(|o| o.name == "block").unwrap();
    let model = ObjectModel::from_description(block).unwrap();
    let vertices: BTreeMap<i64, Vec<Position3D>> = on_frames(
        &chunks,
        "/world/camera/objects/block/model",
        Mesh3D::descriptor_vertex_positions(),
    );
    let first = i64::from(demo.track("block").unwrap().frames[0]);
    assert_eq!(vertices.keys().copied().collect::<Vec<_>>(), [first]);
    assert_eq!(vertices[&first].len(), model.mesh.vertices.len());
    // The block's path in the world: carried 10 cm along x.
    let path: Vec<re_sdk_types::components::LineStrip3D> = static_values(
        &chunks,
        "/world/paths/block",
        re_sdk_types::archetypes::LineStrips3D::descriptor_strips(),
    );
    let strip = &path[0].0;
    let (start, end) = (strip.first().unwrap().0, strip.last().unwrap().0);
    assert!(
        (f64::from(end[0] - start[0]) - 0.10).abs() < 0.02,
        "{start:?} → {end:?}"
    );

    // Each segment in the text log at t_b and t_e.
    let texts: BTreeMap<i64, Vec<Text>> =
        on_frames(&chunks, "/segments", TextLog::descriptor_text());
    for s in &demo.segments {
        let begin = &texts[&i64::from(s.begin_frame)][0];
        assert!(
            begin.as_str().contains(&s.text) && begin.as_str().contains(&s.master),
            "{}",
            begin.as_str()
        );
        assert!(texts.contains_key(&i64::from(s.end_frame)));
    }
    assert!(
        texts[&i64::from(grasp.begin_frame)][0]
            .as_str()
            .contains("grasp")
    );

    // A file that cannot be written is an error naming it.
    let bad = temp("no-such-dir").join("x.rrd");
    let err = write_rerun_recording(
        &mcap,
        &demo,
        &ChannelMap::default(),
        &RerunParams::default(),
        &bad,
    )
    .unwrap_err();
    assert!(matches!(err, RerunRecordingError::Create { .. }), "{err}");
    assert!(
        err.to_string().contains(&bad.display().to_string()),
        "{err}"
    );

    std::fs::remove_file(&mcap).ok();
    std::fs::remove_file(&out).ok();
}
