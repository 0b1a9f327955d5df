//! Colours: rgb8 triples, the axis colours of a frame (x red, y green, z blue) and a palette
//! of distinct colours for objects and paths.

/// An rgb8 colour.
pub type Rgb = [u8; 3];

pub const BLACK: Rgb = [0, 0, 0];
pub const WHITE: Rgb = [255, 255, 255];
pub const AXIS_X: Rgb = [230, 25, 25];
pub const AXIS_Y: Rgb = [25, 200, 40];
pub const AXIS_Z: Rgb = [30, 80, 240];

/// Colours that stay apart from each other and from the axis colours (Tableau-like, without
/// pure red, green or blue).
const PALETTE: [Rgb; 8] = [
    [255, 150, 20],  // orange
    [0, 210, 230],   // cyan
    [230, 60, 230],  // magenta
    [250, 230, 40],  // yellow
    [150, 100, 255], // violet
    [140, 230, 120], // light green
    [255, 130, 160], // pink
    [180, 120, 60],  // brown
];

/// The `i`-th palette colour (cycles after 8).
pub fn palette(i: usize) -> Rgb {
    PALETTE[i % PALETTE.len()]
}
