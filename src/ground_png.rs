//! `fmimic ground DEMO --png FILE [--keyframe N]`: the grounded tracks drawn over a keyframe.

use std::path::Path;

use anyhow::{Context, Result};
use fmimic_cloud::grounding::{Background, TrackDrawing, draw_tracks_with_channels};
use fmimic_cloud::ingest::ChannelMap;
use fmimic_shared::model::GroundedDemo;
use fmimic_shared::render::write_png;

/// Draws `grounded` (from the sim recording `demo`) over keyframe `keyframe` into the PNG `out`.
pub fn write(
    demo: &Path,
    grounded: &GroundedDemo,
    keyframe: usize,
    out: &Path,
) -> Result<TrackDrawing> {
    write_with_channels(demo, grounded, keyframe, &ChannelMap::default(), out)
}

/// Draws `grounded` (from the recording `demo`, whose topics `channels` names) over keyframe `keyframe` into the PNG `out`;
/// says on stderr what it drew, so stdout stays the command's own output.
pub fn write_with_channels(
    demo: &Path,
    grounded: &GroundedDemo,
    keyframe: usize,
    channels: &ChannelMap,
    out: &Path,
) -> Result<TrackDrawing> {
    let drawing = draw_tracks_with_channels(demo, grounded, keyframe, channels)?;
    write_png(&drawing.canvas, out).with_context(|| format!("writing {}", out.display()))?;
    let over = match &drawing.background {
        Background::Color => "colour".to_owned(),
        Background::Depth { reason } => format!("shaded depth ({reason})"),
    };
    eprintln!(
        "drew keyframe {keyframe} (frame {}, {over}) to {}",
        drawing.frame,
        out.display()
    );
    Ok(drawing)
}
