//! `fmimic ground DEMO --png FILE [--keyframe N]`: the grounded tracks drawn over a keyframe.

use std::path::Path;

use anyhow::{Context, Result};
use fmimic_cloud::grounding::{Background, TrackDrawing, draw_tracks};
use fmimic_shared::model::GroundedDemo;
use fmimic_shared::render::write_png;

/// Draws `grounded` (from the recording `demo`) over keyframe `keyframe` into the PNG `out`;
/// says on stderr what it drew, so stdout stays the command's own output.
pub fn write(
    demo: &Path,
    grounded: &GroundedDemo,
    keyframe: usize,
    out: &Path,
) -> Result<TrackDrawing> {
    let drawing = draw_tracks(demo, grounded, keyframe)?;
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
