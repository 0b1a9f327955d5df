//! A ROS 2 style bag (CDR `sensor_msgs` / `geometry_msgs`, RealSense topic names, receive-time
//! log times, colour stamped 3 ms after depth) made from a sim recording by
//! `infra/tools/to_ros2_bag.py` ingests through the `realsense` channel map to the same frames:
//! depth, calibration, poses and colour equal the original's.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod ingest_support;

use std::path::Path;

use fmimic_cloud::ingest::{ChannelMap, Frame, FrameReader};

fn frames(path: &Path, map: ChannelMap) -> Vec<Frame> {
    FrameReader::open(path, map, false)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap()
}

fn to_ros2(src: &Path, dst: &Path, flags: &[&str]) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("infra/tools/to_ros2_bag.py");
    let out = std::process::Command::new(fmimic::env::python())
        .arg(script)
        .arg(src)
        .arg(dst)
        .args(flags)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The realsense preset plus the two pose topics the converter writes.
fn map() -> ChannelMap {
    ChannelMap::from_toml(
        "preset = \"realsense\"\ncamera_pose = \"/camera_pose\"\ngripper_pose = \"/gripper_pose\"\n",
    )
    .unwrap()
}

#[test]
fn a_ros2_bag_ingests_to_the_same_frames() {
    let src = ingest_support::small_recording(&[]);
    let original = frames(&src, ChannelMap::default());
    for (name, flags, color_map) in [
        ("ros2-le.mcap", &[][..], None),
        ("ros2-be.mcap", &["--big-endian"][..], None),
        (
            "ros2-png.mcap",
            &["--compressed-color"][..],
            Some("/camera/camera/color/image_raw/compressed"),
        ),
    ] {
        let bag = ingest_support::temp(name);
        to_ros2(&src, &bag, flags);
        let mut m = map();
        if let Some(topic) = color_map {
            m.color = topic.into();
        }
        let ros = frames(&bag, m);
        assert_eq!(ros.len(), original.len(), "{name}");
        for (o, r) in original.iter().zip(&ros) {
            assert_eq!(
                r.log_time_ns, o.log_time_ns,
                "{name}: the depth's header stamp"
            );
            assert_eq!(r.depth, o.depth, "{name} frame {}", o.index);
            assert_eq!(r.intrinsics, o.intrinsics, "{name}");
            assert_eq!(
                r.color, o.color,
                "{name} frame {}: colour 3 ms off pairs",
                o.index
            );
            assert_eq!(r.camera_from_gripper, o.camera_from_gripper, "{name}");
            assert_eq!(r.world_from_camera, o.world_from_camera, "{name}");
            assert!(r.mask.is_none(), "a driver's bag has no masks");
        }
        // Without the map, the bag is "no frames" and says which depth topic it looked for.
        let e = FrameReader::open(&bag, ChannelMap::default(), false)
            .unwrap()
            .next()
            .unwrap()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no frames: channel /camera/depth") && e.contains("/camera/camera/"),
            "{e}"
        );
        std::fs::remove_file(&bag).ok();
    }
}
