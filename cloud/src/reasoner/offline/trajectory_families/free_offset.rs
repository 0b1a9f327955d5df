//! A free placement offset for manipulations with several demos (paper eq. for Φ_g =
//! G_l(Φ_s, I, P_o)): where on the master the demonstrator put the slave (a fruit anywhere on
//! the plate, a block anywhere on the base) is no property of the objects, so it is no
//! function f_p can find. Like a grasp region spans the grasp frames of the demos, the offset
//! spans the demos' end points across the master keypoint frame's x, y (perpendicular to the
//! approach z_s): each demo is shifted by its own offset from the mean end point, the family is
//! fitted to the shifted demos, and the program applies `params.offset_x`, `params.offset_y`
//! (metres in the master keypoint frame, default 0: the mean spot). The learner checks the
//! program on every demo with that demo's own offset.

use fmimic_shared::model::Waypoint;
use nalgebra::{Translation3, Vector3};

use super::num;

/// The program parameters of the offset.
pub const OFFSET_PARAMS: [&str; 2] = ["offset_x", "offset_y"];

/// The x, y of a path's end point in the master keypoint frame.
pub fn lateral_end(waypoints: &[Waypoint]) -> [f64; 2] {
    waypoints.last().map_or([0.0; 2], |w| {
        let t = w.master_keypoint_from_slave_keypoint.translation.vector;
        [t.x, t.y]
    })
}

/// Every demo's offset from the mean lateral end point.
pub fn offsets(demos: &[Vec<Waypoint>]) -> Vec<[f64; 2]> {
    let ends: Vec<[f64; 2]> = demos.iter().map(|d| lateral_end(d)).collect();
    let n = ends.len().max(1) as f64;
    let mean = [0, 1].map(|k| ends.iter().map(|e| e[k]).sum::<f64>() / n);
    ends.iter()
        .map(|e| [e[0] - mean[0], e[1] - mean[1]])
        .collect()
}

/// `waypoints` moved by `-offset` (onto the mean spot).
pub fn shifted(waypoints: &[Waypoint], offset: [f64; 2]) -> Vec<Waypoint> {
    let back = Translation3::from(Vector3::new(-offset[0], -offset[1], 0.0));
    waypoints
        .iter()
        .map(|w| Waypoint {
            t_s: w.t_s,
            master_keypoint_from_slave_keypoint: back * w.master_keypoint_from_slave_keypoint,
        })
        .collect()
}

/// The family's program with the offset applied to every waypoint it makes; the demos' range
/// of offsets is written into it as the region the offset may take.
pub fn wrap(source: &str, offsets: &[[f64; 2]]) -> String {
    let range = |k: usize| {
        let lo = offsets.iter().map(|o| o[k]).fold(0.0f64, f64::min);
        let hi = offsets.iter().map(|o| o[k]).fold(0.0f64, f64::max);
        format!("[{}, {}]", num(lo), num(hi))
    };
    format!(
        "// free offset of the placement across the master keypoint frame (demos' range below)\n\
         let offset_range_x = {rx};\n\
         let offset_range_y = {ry};\n\
         let placed = {{\n{source}}};\n\
         let given = params;\n\
         let ox = if given.contains(\"{px}\") {{ given.{px} }} else {{ 0.0 }};\n\
         let oy = if given.contains(\"{py}\") {{ given.{py} }} else {{ 0.0 }};\n\
         let moved = [];\n\
         for w in placed {{\n\
         \x20   moved.push(waypoint(w.t_s, pose(ox, oy, 0.0) * w.pose));\n\
         }}\n\
         moved\n",
        rx = range(0),
        ry = range(1),
        px = OFFSET_PARAMS[0],
        py = OFFSET_PARAMS[1],
    )
}

/// The widest spread of the offsets (m), for Φ_s.
pub fn spread_m(offsets: &[[f64; 2]]) -> [f64; 2] {
    [0, 1].map(|k| {
        let lo = offsets.iter().map(|o| o[k]).fold(f64::INFINITY, f64::min);
        let hi = offsets
            .iter()
            .map(|o| o[k])
            .fold(f64::NEG_INFINITY, f64::max);
        (hi - lo).max(0.0)
    })
}
