//! Bad recordings give errors that name the channel and frame (or the file), never a panic:
//! truncated and corrupt files, missing calibration, unknown encodings, wrong sizes, absurd
//! sizes, NaN poses, empty masks (frames without objects), bags without images; `fmimic inspect` / `ground` exit non-zero.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod ingest_support;

use std::path::Path;
use std::process::Command;

use fmimic_cloud::ingest::{ChannelMap, Frame, FrameReader, IngestError, read_demo_metadata};
use ingest_support::{Edit, H, W, edit_proto, rewrite, set, small_recording, sub, temp};
use prost_reflect::Value;

fn frames(path: &Path) -> Result<Vec<Frame>, IngestError> {
    FrameReader::open(path, ChannelMap::default(), false)?.collect()
}

/// The error of reading `name`, a copy of the small recording edited by `edit`.
fn error_of(name: &str, edit: impl FnMut(&ingest_support::Msg<'_>) -> Edit) -> String {
    let out = temp(name);
    rewrite(&small_recording(&[]), &out, edit);
    let e = frames(&out).expect_err(name).to_string();
    std::fs::remove_file(&out).ok();
    e
}

#[test]
fn the_small_recording_reads_clean() {
    let f = frames(&small_recording(&[])).unwrap();
    assert!(f.len() >= 5, "{} frames", f.len());
    assert!(f.iter().all(|f| f.color.is_some() && f.mask.is_some()));
    assert_eq!(f[0].intrinsics.width, W as usize);
}

#[test]
fn missing_calibration_names_the_calibration_channel_and_frame_0() {
    let e = error_of("nocal.mcap", |m| {
        if m.topic == "/camera/calibration" {
            Edit::Drop
        } else {
            Edit::Keep
        }
    });
    assert!(
        e.contains("channel /camera/calibration, frame 0 (t = 0 ns)")
            && e.contains("no camera calibration"),
        "{e}"
    );
}

#[test]
fn unknown_encodings_name_the_channel() {
    for topic in ["/camera/depth", "/camera/color", "/camera/mask"] {
        let e = error_of("enc.mcap", |m| {
            if m.topic == topic && m.index_in_topic == 2 {
                Edit::Replace(edit_proto(m, |p| {
                    set(p, "encoding", Value::String("yuv422".into()))
                }))
            } else {
                Edit::Keep
            }
        });
        assert!(
            e.contains(&format!("channel {topic}, frame 2"))
                && e.contains("unknown image encoding \"yuv422\""),
            "{topic}: {e}"
        );
    }
    // A known encoding on the wrong channel.
    let e = error_of("enc8.mcap", |m| {
        if m.topic == "/camera/depth" {
            Edit::Replace(edit_proto(m, |p| {
                set(p, "encoding", Value::String("mono8".into()));
                set(p, "width", Value::U32(2 * W));
            }))
        } else {
            Edit::Keep
        }
    });
    assert!(
        e.contains("depth encoding \"mono8\" is neither 16UC1 nor 32FC1"),
        "{e}"
    );
}

#[test]
fn depth_and_mask_of_the_wrong_size_are_refused() {
    let half = |topic: &'static str| {
        move |m: &ingest_support::Msg<'_>| {
            if m.topic == topic && m.index_in_topic == 1 {
                // Half the width, same step: a consistent image of the wrong size.
                Edit::Replace(edit_proto(m, |p| set(p, "width", Value::U32(W / 2))))
            } else {
                Edit::Keep
            }
        }
    };
    let e = error_of("depthsize.mcap", half("/camera/depth"));
    assert!(
        e.contains("channel /camera/depth, frame 1")
            && e.contains(&format!(
                "depth image {}x{H} but calibration {W}x{H}",
                W / 2
            )),
        "{e}"
    );
    let e = error_of("masksize.mcap", half("/camera/mask"));
    assert!(
        e.contains("channel /camera/mask, frame 1") && e.contains("mask 16x24 but depth 32x24"),
        "{e}"
    );
    // Data shorter than step × height.
    let e = error_of("short.mcap", |m| {
        if m.topic == "/camera/depth" {
            Edit::Replace(edit_proto(m, |p| {
                set(p, "data", Value::Bytes(vec![0u8; 10].into()))
            }))
        } else {
            Edit::Keep
        }
    });
    assert!(e.contains("10 data bytes, expected step·height"), "{e}");
}

#[test]
fn absurd_sizes_are_refused_before_allocating() {
    let e = error_of("huge.mcap", |m| {
        if m.topic == "/camera/depth" {
            Edit::Replace(edit_proto(m, |p| {
                set(p, "width", Value::U32(1 << 20));
                set(p, "height", Value::U32(1 << 20));
                set(p, "step", Value::U32(2 << 20));
            }))
        } else {
            Edit::Keep
        }
    });
    assert!(
        e.contains("channel /camera/depth") && e.contains("over the limit"),
        "{e}"
    );
    let e = error_of("hugecal.mcap", |m| {
        if m.topic == "/camera/calibration" {
            Edit::Replace(edit_proto(m, |p| set(p, "width", Value::U32(u32::MAX))))
        } else {
            Edit::Keep
        }
    });
    assert!(
        e.contains("channel /camera/calibration") && e.contains("over the limit"),
        "{e}"
    );
}

#[test]
fn nan_poses_and_bad_stamps_name_their_channel() {
    let e = error_of("nan.mcap", |m| {
        if m.topic == "/gripper/pose" && m.index_in_topic == 3 {
            Edit::Replace(edit_proto(m, |p| {
                set(sub(sub(p, "pose"), "position"), "x", Value::F64(f64::NAN))
            }))
        } else {
            Edit::Keep
        }
    });
    assert!(
        e.contains("channel /gripper/pose, frame 3") && e.contains("non-finite pose"),
        "{e}"
    );
    let e = error_of("stamp.mcap", |m| {
        if m.topic == "/camera/pose" {
            Edit::Replace(edit_proto(m, |p| {
                set(sub(p, "timestamp"), "seconds", Value::I64(i64::MAX))
            }))
        } else {
            Edit::Keep
        }
    });
    assert!(
        e.contains("channel /camera/pose") && e.contains("out of range"),
        "{e}"
    );
}

#[test]
fn bags_without_images_say_which_channel_is_missing() {
    for (name, keep) in [
        ("json.mcap", ["/gripper/width", "/gt/objects"]),
        ("poses.mcap", ["/camera/pose", "/gripper/pose"]),
    ] {
        let e = error_of(name, |m| {
            if keep.contains(&m.topic) {
                Edit::Keep
            } else {
                Edit::Drop
            }
        });
        assert!(
            e.contains("no frames: channel /camera/depth (depth) has no messages")
                && e.contains(keep[0]),
            "{e}"
        );
    }
}

#[test]
fn empty_masks_are_frames_without_objects() {
    let out = temp("emptymask.mcap");
    rewrite(&small_recording(&[]), &out, |m| {
        if m.topic == "/camera/mask" {
            Edit::Replace(edit_proto(m, |p| {
                set(
                    p,
                    "data",
                    Value::Bytes(vec![0u8; (2 * W * H) as usize].into()),
                )
            }))
        } else {
            Edit::Keep
        }
    });
    let f = frames(&out).unwrap();
    assert!(
        f.iter()
            .all(|f| f.mask.as_ref().unwrap().iter().all(|&id| id == 0))
    );
    assert_eq!(f[0].points_of(1).unwrap().unwrap().len(), 0);
    // Grounding sees no object and so no contact: an empty object set and no segments.
    let (demo, _) = fmimic_cloud::grounding::ground(
        &out,
        None,
        &fmimic_cloud::grounding::GroundingParams::default(),
        &fmimic_cloud::reasoner::OfflineReasoner::default(),
    )
    .unwrap();
    assert!(
        demo.objects.is_empty() && demo.segments.is_empty(),
        "{demo:?}"
    );
    std::fs::remove_file(&out).ok();
}

#[test]
fn truncated_corrupt_and_garbage_files_are_file_errors() {
    let good = std::fs::read(small_recording(&[])).unwrap();
    let cut = temp("cut.mcap");
    let step = (good.len() / 97).max(1);
    for at in (0..good.len() - 1).step_by(step) {
        std::fs::write(&cut, &good[..at]).unwrap();
        let e = frames(&cut).expect_err("a truncated file").to_string();
        assert!(
            e.contains("file") || e.contains("channel"),
            "cut at {at}: {e}"
        );
        if let Err(e) = read_demo_metadata(&cut) {
            assert!(e.to_string().contains("file"), "cut at {at}: {e}");
        }
    }
    // A flipped byte a third into the file: in a chunk's compressed data zstd or the CRC
    // refuses it; in a schema record (small recordings are mostly schemas) the descriptor set
    // does not decode, and the error names the channel and schema.
    let mut flipped = good.clone();
    flipped[good.len() / 3] ^= 0x40;
    std::fs::write(&cut, &flipped).unwrap();
    let e = frames(&cut).expect_err("a corrupt chunk").to_string();
    assert!(
        e.contains("file is corrupt") || (e.contains("channel /") && e.contains("schema")),
        "{e}"
    );
    std::fs::write(&cut, b"\x89MCAP0\r\nthen nothing but garbage bytes").unwrap();
    assert!(
        frames(&cut)
            .unwrap_err()
            .to_string()
            .contains("file is corrupt")
    );
    std::fs::remove_file(&cut).ok();
}

#[test]
fn inspect_and_ground_print_the_error_and_exit_non_zero() {
    let bin = env!("CARGO_BIN_EXE_fmimic");
    let good = std::fs::read(small_recording(&[])).unwrap();
    let cut = temp("cli-cut.mcap");
    std::fs::write(&cut, &good[..good.len() / 2]).unwrap();
    let nocal = temp("cli-nocal.mcap");
    rewrite(&small_recording(&[]), &nocal, |m| {
        if m.topic == "/camera/calibration" {
            Edit::Drop
        } else {
            Edit::Keep
        }
    });
    let data = temp("cli-data");
    for (file, expected) in [
        (&cut, "file is corrupt or truncated"),
        (&nocal, "no camera calibration"),
    ] {
        for command in ["inspect", "ground"] {
            let out = Command::new(bin)
                .arg("--data")
                .arg(&data)
                .arg(command)
                .arg(file)
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{command} {}", file.display());
            assert!(
                stderr.starts_with("error: ") && stderr.contains(expected),
                "{command}: {stderr}"
            );
            assert!(!stderr.contains("panicked"), "{stderr}");
        }
    }
    std::fs::remove_file(&cut).ok();
    std::fs::remove_file(&nocal).ok();
    std::fs::remove_dir_all(&data).ok();
}
