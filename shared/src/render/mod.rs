//! A small 2-D canvas for the pictures fmimic shows: tracks over a keyframe, and the
//! interaction rendering I_V (paper: keypoint frames with index notes T_n and waypoint paths,
//! "Skill Learner") that goes to a VLM or a person.
//!
//! Pixel `(x, y)` has its centre at the image coordinates `(x, y)`, the convention of
//! [`PinholeIntrinsics::project`](crate::geometry::PinholeIntrinsics::project) (a recording's
//! `cx = (width − 1) / 2`), so a projected point draws where the camera saw it.

mod canvas;
mod color;
mod draw_3d;
mod draw_circle;
mod draw_line;
mod draw_text;
mod error;
mod interaction_view;
mod png_codec;
mod projection;

pub use canvas::{Canvas, MAX_SIDE};
pub use color::{AXIS_X, AXIS_Y, AXIS_Z, BLACK, Rgb, WHITE, palette};
pub use draw_text::{GLYPH_SIDE, LabelStyle, text_size};
pub use error::RenderError;
pub use interaction_view::{
    InteractionView, ViewKeypointFrame, ViewObject, ViewPath, render_interaction,
};
pub use png_codec::{decode_png, encode_png, write_png};
pub use projection::{NEAR_M, clip_to_near, project, project_polyline};
