//! Compressed colour: the same demo recorded with raw, PNG and JPEG colour decodes to the same
//! image (PNG exactly, JPEG within a PSNR of 30 dB), and the depth, calibration and poses do
//! not change with the colour format.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod ingest_support;

use fmimic_cloud::ingest::{ChannelMap, Frame, FrameReader};

fn frames(extra: &[&str]) -> Vec<Frame> {
    let path = ingest_support::small_recording(extra);
    FrameReader::open(&path, ChannelMap::default(), false)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap()
}

/// Peak signal-to-noise ratio of `b` against `a`, dB.
fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let mse = a
        .iter()
        .zip(b)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (255.0f64.powi(2) / mse.max(1e-12)).log10()
}

#[test]
fn png_and_jpeg_colour_decode_to_the_raw_image() {
    let raw = frames(&[]);
    let png = frames(&["--color-format", "png"]);
    let jpeg = frames(&["--color-format", "jpeg"]);
    assert_eq!(raw.len(), png.len());
    assert_eq!(raw.len(), jpeg.len());
    let mut worst = f64::INFINITY;
    for ((r, p), j) in raw.iter().zip(&png).zip(&jpeg) {
        let (rc, pc, jc) = (
            r.color.as_ref().unwrap(),
            p.color.as_ref().unwrap(),
            j.color.as_ref().unwrap(),
        );
        assert_eq!(
            (rc.width, rc.height),
            (ingest_support::W, ingest_support::H)
        );
        assert_eq!(rc, pc, "frame {}: PNG is lossless", r.index);
        assert_eq!((jc.width, jc.height), (rc.width, rc.height));
        worst = worst.min(psnr(&rc.rgb, &jc.rgb));
        assert_eq!(r.depth, p.depth);
        assert_eq!(r.depth, j.depth);
        assert_eq!(r.intrinsics, j.intrinsics);
        assert_eq!(r.camera_from_gripper, j.camera_from_gripper);
    }
    // Quality 90 at 32×24: measured about 34 dB.
    assert!(worst > 30.0, "JPEG PSNR {worst:.1} dB");
    eprintln!("JPEG PSNR, worst frame: {worst:.1} dB");
}
