//! A demo recorded by the sim (`fmimic_sim record`) reads back with the Rust `mcap` crate, and
//! its channels carry the schemas and encodings of docs/FORMATS.md: every protobuf message
//! decodes as its Foxglove type with the descriptor the file carries, every JSON message parses.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use fmimic_cloud::ingest::foxglove::{
    CameraCalibration, CompressedImage, PoseInFrame, ProtobufDecoder, RawImage,
};
use fmimic_cloud::ingest::{McapEvent, McapStream, summarize};

const W: u32 = 64;
const H: u32 = 48;

fn record(out: &Path, extra: &[&str]) {
    let request = fmimic::sim::RecordRequest {
        task: "pick_up_cup",
        variant: "seen",
        seed: 2,
        width: W,
        height: H,
        fps: 5.0,
        extra,
    };
    assert!(
        fmimic::sim::record(&request, out).unwrap(),
        "demonstrator failed"
    );
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("fmimic-rec-{}-{name}", std::process::id()))
}

/// Decodes every message; returns message counts per topic and checks each payload.
fn check_payloads(path: &Path, expect_color: &str) -> BTreeMap<String, u64> {
    let mut decoders: BTreeMap<u16, Option<ProtobufDecoder>> = BTreeMap::new();
    let mut counts = BTreeMap::new();
    for event in McapStream::open(path).unwrap() {
        let McapEvent::Message {
            channel,
            data,
            log_time_ns,
        } = event.unwrap()
        else {
            continue;
        };
        *counts.entry(channel.topic.clone()).or_insert(0) += 1;
        let decoder = decoders.entry(channel.channel_id).or_insert_with(|| {
            channel
                .schema
                .as_ref()
                .filter(|s| s.encoding == "protobuf")
                .map(|s| ProtobufDecoder::new(s).unwrap())
        });
        let schema = channel
            .schema
            .as_ref()
            .map(|s| s.name.as_str())
            .unwrap_or("");
        match decoder {
            Some(d) => {
                let f = d.decode(&data).unwrap();
                match schema {
                    "foxglove.RawImage" => {
                        let img = RawImage::from_fields(&f).unwrap();
                        assert_eq!(
                            (img.width, img.height, img.frame_id.as_str()),
                            (W, H, "camera")
                        );
                        assert_eq!(img.timestamp_ns, log_time_ns);
                        let want = match channel.topic.as_str() {
                            "/camera/color" => "rgb8",
                            _ => "16UC1",
                        };
                        assert_eq!(img.encoding, want, "{}", channel.topic);
                    }
                    "foxglove.CompressedImage" => {
                        let img = CompressedImage::from_fields(&f).unwrap();
                        assert_eq!(img.format, expect_color);
                        assert!(img.data.starts_with(b"\x89PNG"));
                    }
                    "foxglove.CameraCalibration" => {
                        let c = CameraCalibration::from_fields(&f).unwrap();
                        assert_eq!((c.width, c.height), (W, H));
                        // cx = (width − 1)/2 for the simulated camera (docs/FORMATS.md).
                        assert!((c.k[2] - (f64::from(W) - 1.0) / 2.0).abs() < 1e-9);
                    }
                    "foxglove.PoseInFrame" => {
                        let p = PoseInFrame::from_fields(&f).unwrap();
                        let parent = if channel.topic == "/camera/pose" {
                            "world"
                        } else {
                            "camera"
                        };
                        assert_eq!(p.frame_id, parent);
                    }
                    other => panic!("unexpected protobuf schema {other} on {}", channel.topic),
                }
            }
            None => {
                assert_eq!(channel.message_encoding, "json", "{}", channel.topic);
                let _: serde_json::Value = serde_json::from_slice(&data).unwrap();
            }
        }
    }
    counts
}

#[test]
fn robot_demo_reads_back_with_documented_schemas() {
    let path = temp("robot.mcap");
    record(&path, &[]);
    let summary = summarize(&path).unwrap();
    let schema_of = |topic: &str| {
        let c = summary
            .channels
            .iter()
            .find(|c| c.topic == topic)
            .unwrap_or_else(|| panic!("no channel {topic}"));
        (
            c.message_encoding.as_str(),
            c.schema_name.as_deref().unwrap_or(""),
        )
    };
    for (topic, encoding, schema) in [
        ("/camera/color", "protobuf", "foxglove.RawImage"),
        ("/camera/depth", "protobuf", "foxglove.RawImage"),
        ("/camera/mask", "protobuf", "foxglove.RawImage"),
        (
            "/camera/calibration",
            "protobuf",
            "foxglove.CameraCalibration",
        ),
        ("/camera/pose", "protobuf", "foxglove.PoseInFrame"),
        ("/camera/mask_labels", "json", "fmimic.MaskLabels"),
        ("/gripper/pose", "protobuf", "foxglove.PoseInFrame"),
        ("/gripper/width", "json", "fmimic.GripperWidth"),
        ("/gt/objects", "json", "fmimic.GtObjects"),
        ("/gt/gripper", "json", "fmimic.GtGripper"),
        ("/gt/contacts", "json", "fmimic.GtContact"),
    ] {
        assert_eq!(schema_of(topic), (encoding, schema), "{topic}");
    }
    let meta = &summary.metadata["fmimic"];
    assert_eq!(meta["format_version"], "1");
    assert_eq!(meta["task"], "pick_up_cup");
    let frames: u64 = meta["frames"].parse().unwrap();
    let objects: serde_json::Value = serde_json::from_str(&meta["objects"]).unwrap();
    assert!(
        objects
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o["name"] == "cup")
    );

    let counts = check_payloads(&path, "png");
    for topic in [
        "/camera/color",
        "/camera/depth",
        "/camera/mask",
        "/camera/calibration",
        "/gripper/pose",
        "/gt/objects",
    ] {
        assert_eq!(counts[topic], frames, "{topic}");
    }
    assert_eq!(
        counts["/camera/pose"], 1,
        "a static camera writes its pose once"
    );
    std::fs::remove_file(&path).ok();
}

#[test]
fn hand_demo_with_moving_camera_and_png_color() {
    let path = temp("hand.mcap");
    record(
        &path,
        &["--hand", "--moving-camera", "--color-format", "png"],
    );
    let summary = summarize(&path).unwrap();
    let topics: Vec<_> = summary.channels.iter().map(|c| c.topic.as_str()).collect();
    assert!(topics.contains(&"/hand/keypoints"));
    assert!(
        !topics.contains(&"/gripper/pose"),
        "hand demos carry no gripper channel"
    );
    let frames: u64 = summary.metadata["fmimic"]["frames"].parse().unwrap();
    let counts = check_payloads(&path, "png");
    assert_eq!(
        counts["/camera/pose"], frames,
        "a moving camera writes its pose every frame"
    );
    assert_eq!(counts["/hand/keypoints"], frames);
    std::fs::remove_file(&path).ok();
}

#[test]
fn frame_reader_assembles_every_per_frame_channel() {
    use fmimic_cloud::ingest::{ChannelMap, FrameReader};
    for (name, extra) in [
        ("robot-frames.mcap", &[][..]),
        ("hand-frames.mcap", &["--hand", "--moving-camera"][..]),
    ] {
        let path = temp(name);
        record(&path, extra);
        let hand = !extra.is_empty();
        let frames: Vec<_> = FrameReader::open(&path, ChannelMap::default(), true)
            .unwrap()
            .map(Result::unwrap)
            .collect();
        let expected: u64 = summarize(&path).unwrap().metadata["fmimic"]["frames"]
            .parse()
            .unwrap();
        assert_eq!(frames.len() as u64, expected, "{name}");
        for (i, f) in frames.iter().enumerate() {
            assert_eq!(f.index, i as u64);
            assert_eq!(
                (f.intrinsics.width, f.intrinsics.height),
                (W as usize, H as usize)
            );
            assert!(f.mask.is_some() && f.world_from_camera.is_some());
            assert!(f.gt_camera_from_object.contains_key("cup"));
            let gt = f.gt_camera_from_gripper.unwrap();
            if hand {
                // Thumb tip (4) and index tip (8) straddle the grasp centre (docs/FORMATS.md).
                let k = f.hand_keypoints_in_camera.as_ref().unwrap();
                let mid = nalgebra::center(&k[4], &k[8]);
                assert!((mid.coords - gt.translation.vector).norm() < 1e-6);
                // The paper's thumb/index construction gives back the gripper frame. The synthetic
                // thumb curls out of the fingers' plane as a real one does (sim/fmimic_sim/hand.py),
                // which tilts the fitted plane: measured ≈ 10°; a wrong axis or sign would be ≥ 90°.
                let g = fmimic_cloud::grounding::gripper_pose_from_hand(k).unwrap();
                let angle = g.rotation.angle_to(&gt.rotation).to_degrees();
                assert!((g.translation.vector - gt.translation.vector).norm() < 1e-6);
                assert!(angle < 15.0, "hand-derived gripper frame off by {angle}°");
                assert!(f.camera_from_gripper.is_none());
            } else {
                let g = f.camera_from_gripper.unwrap();
                assert!((g.translation.vector - gt.translation.vector).norm() < 1e-9);
                assert!(f.gripper_width_m.is_some());
            }
        }
        std::fs::remove_file(&path).ok();
    }
}
