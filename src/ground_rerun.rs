//! `fmimic ground DEMO --rerun FILE.rrd`: a rerun recording of the grounding (the frames, the
//! camera, the tracks with their models and paths, the segments), in builds with the `rerun`
//! feature.

use std::path::Path;

use anyhow::Result;
use fmimic_cloud::ingest::ChannelMap;
use fmimic_shared::model::GroundedDemo;

/// An error at once in a build without the `rerun` feature, before any grounding is done.
pub fn check_available() -> Result<()> {
    if cfg!(feature = "rerun") {
        Ok(())
    } else {
        anyhow::bail!("--rerun: built without the rerun feature; rebuild with --features rerun")
    }
}

/// Writes the rerun recording of `grounded` (from the recording `demo`, whose topics `channels`
/// names) to `out`; says on stderr what it wrote, so stdout stays the command's own output.
#[cfg(feature = "rerun")]
pub fn write(
    demo: &Path,
    grounded: &GroundedDemo,
    channels: &ChannelMap,
    out: &Path,
) -> Result<()> {
    use fmimic_cloud::grounding::{RerunParams, write_rerun_recording};
    let summary = write_rerun_recording(demo, grounded, channels, &RerunParams::default(), out)?;
    eprintln!(
        "wrote a rerun recording of {} frames ({} colour, {} depth images), {} tracks, {} segments to {}",
        summary.frames,
        summary.color_images,
        summary.depth_images,
        summary.tracks.len(),
        summary.segments,
        out.display()
    );
    Ok(())
}

/// Without the `rerun` feature: the error of [`check_available`].
#[cfg(not(feature = "rerun"))]
pub fn write(
    _demo: &Path,
    _grounded: &GroundedDemo,
    _channels: &ChannelMap,
    _out: &Path,
) -> Result<()> {
    check_available()
}
