//! `fmimic ground --png`: a sim demo's tracks drawn over its keyframe; the PNG decodes at the
//! camera's size and each object track starts, in its colour, where the ground truth puts the
//! object.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fmimic_cloud::grounding::{Background, GroundingParams, TrackDrawingError, ground};
use fmimic_cloud::ingest::{ChannelMap, FrameReader};
use fmimic_cloud::reasoner::OfflineReasoner;
use fmimic_shared::render::{decode_png, project};
use nalgebra::Point3;

fn record(task: &str, extra: &'static [&'static str]) -> std::path::PathBuf {
    let tag = extra.join("").replace('-', "");
    let path = std::env::temp_dir().join(format!(
        "fmimic-track-png-{}-{task}{tag}.mcap",
        std::process::id()
    ));
    let request = fmimic::sim::RecordRequest {
        task,
        variant: "seen",
        seed: 5,
        width: 320,
        height: 240,
        fps: 10.0,
        extra,
    };
    assert!(
        fmimic::sim::record(&request, &path).unwrap(),
        "{task}: demonstrator failed"
    );
    path
}

#[test]
fn tracks_start_where_the_ground_truth_objects_are() {
    // Raw rgb8 and PNG-compressed colour are drawn over; JPEG is not decoded: shaded depth.
    let cases: [(&'static [&'static str], bool); 3] = [
        (&[], true),
        (&["--color-format", "png"], true),
        (&["--color-format", "jpeg"], false),
    ];
    for (extra, colour) in cases {
        let path = record("put_fruit_on_plate", extra);
        let (demo, _) = ground(
            &path,
            None,
            &GroundingParams::default(),
            &OfflineReasoner::default(),
        )
        .unwrap();
        let out = path.with_extension("png");
        let drawing = fmimic::ground_png::write(&path, &demo, 0, &out).unwrap();
        assert_eq!(
            drawing.background == Background::Color,
            colour,
            "{extra:?}: {:?}",
            drawing.background
        );
        let canvas = decode_png(&std::fs::read(&out).unwrap()).unwrap();
        assert_eq!((canvas.width(), canvas.height()), (320, 240));
        assert_eq!(canvas, drawing.canvas);

        let gt: Vec<_> = FrameReader::open(&path, ChannelMap::default(), true)
            .unwrap()
            .map(|f| f.unwrap())
            .collect();
        // Each object's first track starts with a disc in its colour.
        let mut checked: Vec<&str> = Vec::new();
        for s in &demo.segments {
            for (name, track) in [
                (&s.master, &s.master_in_camera),
                (&s.slave, &s.slave_in_camera),
            ] {
                let Some(start) = track.first() else { continue };
                if checked.contains(&name.as_str()) {
                    continue;
                }
                let color = drawing.colors.iter().find(|(n, _)| n == name).unwrap().1;
                let frame = gt
                    .iter()
                    .find(|f| (f.log_time_ns as f64 * 1e-9 - start.t_s).abs() < 1e-6)
                    .unwrap();
                let k = frame.intrinsics;
                let truth = Point3::from(
                    frame.gt_camera_from_object[name.as_str()]
                        .translation
                        .vector,
                );
                let uv = project(&truth, k.fx, k.fy, k.cx, k.cy).unwrap();
                // Tracking is within a few millimetres (≈ 2 px here); the start disc has a 4 px
                // radius: the object's colour must be within 3 px of the true origin.
                let found = (-3..=3i64).any(|dy| {
                    (-3..=3i64).any(|dx| {
                        canvas.pixel(uv.x.round() as i64 + dx, uv.y.round() as i64 + dy)
                            == Some(color)
                    })
                });
                assert!(
                    found,
                    "{name}: no {color:?} pixel within 3 px of ({:.1}, {:.1})",
                    uv.x, uv.y
                );
                checked.push(name.as_str());
            }
        }
        assert_eq!(checked, ["fruit", "plate"]);

        // A keyframe past the last is an error value.
        let err = fmimic_cloud::grounding::draw_tracks(&path, &demo, 99).unwrap_err();
        assert!(
            matches!(err, TrackDrawingError::NoSuchKeyframe { requested: 99, .. }),
            "{err}"
        );
        let _ = std::fs::remove_file(&out);
        let _ = std::fs::remove_file(&path);
    }
}
