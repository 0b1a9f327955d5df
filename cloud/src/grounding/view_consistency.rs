//! Free-space check of a pose hypothesis against the view it came from: the camera saw the
//! observed points, so nothing of the object can lie between the camera and them. A model
//! surface in front of an observed point along its viewing ray means the hypothesis is wrong.
//!
//! Surface distance alone cannot tell some poses apart: an open cup seen from 40° above shows
//! its front wall outside and its back wall inside, and the cup turned over about its middle
//! fits those points as well (its bottom then closes the top). Turned over, the bottom stands in
//! front of the inner back wall the camera saw; this check sees that.
//!
//! The second test is the back-face test: every observed point lies on a surface that faces
//! the camera. Surface distance cannot tell an outer wall from the inner face of the same wall
//! a wall thickness away (point-to-plane ICP fits either): the cup shifted 4 mm, its observed
//! front wall on the model's inner face and its back wall on the outer face, fits within 1.4 mm.
//!
//! Viewing rays are binned by their direction (x/z, y/z) in the camera frame (camera at the
//! origin, looking down +z); per bin the nearest observed depth is compared with the nearest
//! model depth under the hypothesis. Occluders (a hand, another object) only remove observed
//! points, never move them farther, so a partly hidden object is not penalised.
//!
//! The object's own view says nothing about where the object is not: a mug whose handle no
//! view shows fits its body's points with the handle anywhere around it. [`SceneDepth`] keeps
//! the whole depth image, coarsely: a handle turned out sideways would stand in front of the
//! table the camera saw there.

use std::collections::HashMap;

use fmimic_shared::geometry::{DepthImage, PinholeIntrinsics, RegistrationTarget};
use nalgebra::{Isometry3, Point3};

/// Observed depth per viewing-ray bin, built once per view.
#[derive(Debug, Clone)]
pub struct ViewConsistency {
    /// Bin width in x/z and y/z (dimensionless).
    bin: f64,
    /// Nearest observed depth (metres) and observed point count per bin.
    observed: HashMap<(i64, i64), (f64, usize)>,
    observed_points: usize,
    /// A model point this much nearer than the nearest observed point of its bin violates
    /// free space, metres.
    margin_m: f64,
    /// At most `SAMPLE_POINTS` of the observed points, uniformly strided, for per-point tests.
    sample: Vec<Point3<f64>>,
}

/// Observed points kept for the back-face test.
const SAMPLE_POINTS: usize = 600;

impl ViewConsistency {
    /// Bins of `bin_m` metres at the view's median depth; `margin_m` of depth tolerance.
    /// `None` when no observed point lies in front of the camera.
    pub fn new(points_in_camera: &[Point3<f64>], bin_m: f64, margin_m: f64) -> Option<Self> {
        let mut depths: Vec<f64> = points_in_camera
            .iter()
            .map(|p| p.z)
            .filter(|z| z.is_finite() && *z > 1e-6)
            .collect();
        if depths.is_empty() || bin_m.is_nan() || bin_m <= 0.0 {
            return None;
        }
        let mid = depths.len() / 2;
        let (_, median, _) = depths.select_nth_unstable_by(mid, f64::total_cmp);
        let bin = bin_m / *median;
        let mut observed: HashMap<(i64, i64), (f64, usize)> = HashMap::new();
        let mut observed_points = 0;
        for p in points_in_camera {
            let Some(key) = key_of(p, bin) else {
                continue;
            };
            observed_points += 1;
            let entry = observed.entry(key).or_insert((f64::INFINITY, 0));
            entry.0 = entry.0.min(p.z);
            entry.1 += 1;
        }
        let step = points_in_camera.len().div_ceil(SAMPLE_POINTS).max(1);
        Some(Self {
            bin,
            observed,
            observed_points,
            margin_m,
            sample: points_in_camera.iter().step_by(step).copied().collect(),
        })
    }

    /// The observed points kept for per-point tests (at most a few hundred).
    pub fn sample(&self) -> &[Point3<f64>] {
        &self.sample
    }

    /// Fraction of the observed points whose bin the model, posed by `camera_from_object`,
    /// covers nearer to the camera than the observation by more than the margin: 0 for a
    /// consistent hypothesis, toward 1 for one that hides what the camera saw.
    pub fn violation(
        &self,
        points_in_object: &[Point3<f64>],
        camera_from_object: &Isometry3<f64>,
    ) -> f64 {
        if self.observed_points == 0 {
            return 0.0;
        }
        let mut nearest_model: HashMap<(i64, i64), f64> = HashMap::new();
        for p in points_in_object {
            let q = camera_from_object * p;
            let Some(key) = key_of(&q, self.bin) else {
                continue;
            };
            if !self.observed.contains_key(&key) {
                continue;
            }
            let entry = nearest_model.entry(key).or_insert(f64::INFINITY);
            *entry = entry.min(q.z);
        }
        let violated: usize = nearest_model
            .iter()
            .filter_map(|(key, model_z)| {
                let (observed_z, count) = self.observed.get(key)?;
                (*model_z < observed_z - self.margin_m).then_some(*count)
            })
            .sum();
        violated as f64 / self.observed_points as f64
    }
}

/// Fraction of the observed points (camera frame) within `max_distance_m` of the model whose
/// nearest model sample faces away from the camera under `camera_from_object`: 0 when the
/// camera sees outer faces only, toward 1 for a pose that puts the view on inner faces. The
/// model's samples carry outward face normals; a model without normals gives 0.
pub fn back_facing_fraction(
    points_in_camera: &[Point3<f64>],
    model: &RegistrationTarget,
    camera_from_object: &Isometry3<f64>,
    max_distance_m: f64,
) -> f64 {
    let Some(normals) = model.cloud().normals.as_ref() else {
        return 0.0;
    };
    let object_from_camera = camera_from_object.inverse();
    let camera_in_object = object_from_camera * Point3::origin();
    let (mut near, mut away) = (0usize, 0usize);
    for p in points_in_camera {
        let q = object_from_camera * p;
        let nn = model.tree().nearest(&q);
        if nn.distance_sq > max_distance_m * max_distance_m {
            continue;
        }
        let (Some(m), Some(n)) = (model.cloud().points.get(nn.index), normals.get(nn.index)) else {
            continue;
        };
        near += 1;
        if n.dot(&(camera_in_object - m)) < 0.0 {
            away += 1;
        }
    }
    if near == 0 {
        0.0
    } else {
        away as f64 / near as f64
    }
}

/// The nearest observed depth of a whole depth image per block of pixels, each block's value
/// the minimum over it and its 8 neighbours: a model point may stand anywhere behind what the
/// camera saw, never in front of it. Pixels without depth constrain nothing, and nor do the
/// blocks next to them.
#[derive(Debug, Clone)]
pub struct SceneDepth {
    intrinsics: PinholeIntrinsics,
    /// Block side, pixels.
    block: usize,
    columns: usize,
    rows: usize,
    /// Nearest depth per block (metres, row-major); 0 where nothing is known.
    nearest: Vec<f32>,
}

impl SceneDepth {
    /// Blocks of `block` pixels (≥ 1) of a `width × height` depth image, from every
    /// `stride`-th pixel of every `stride`-th row (≥ 1). `None` for a buffer that does not
    /// match the intrinsics.
    pub fn new(
        intrinsics: &PinholeIntrinsics,
        depth: DepthImage<'_>,
        block: usize,
        stride: usize,
    ) -> Option<Self> {
        let (width, height) = (intrinsics.width, intrinsics.height);
        let len = match depth {
            DepthImage::Millimetres(d) => d.len(),
            DepthImage::Metres(d) => d.len(),
        };
        if block == 0 || stride == 0 || width == 0 || height == 0 || len != width * height {
            return None;
        }
        let (columns, rows) = (width.div_ceil(block), height.div_ceil(block));
        // Per block: its nearest valid depth; NaN once a pixel lacks depth (unknown).
        let mut own = vec![f32::INFINITY; columns * rows];
        match depth {
            DepthImage::Millimetres(d) => {
                nearest_per_block(d, width, block, stride, &mut own, |mm| f32::from(mm) * 1e-3)
            }
            DepthImage::Metres(d) => nearest_per_block(d, width, block, stride, &mut own, |m| m),
        }
        // Each block's minimum over itself and its 8 neighbours, one axis at a time; an unknown
        // block (NaN) makes its neighbours unknown too, and unknown or empty constrains
        // nothing (0).
        let nearer = |a: f32, b: f32| {
            if a.is_nan() || b.is_nan() {
                f32::NAN
            } else {
                a.min(b)
            }
        };
        let across: Vec<f32> = (0..rows * columns)
            .map(|i| {
                let c = i % columns;
                let mut z = own[i];
                if c > 0 {
                    z = nearer(z, own[i - 1]);
                }
                if c + 1 < columns {
                    z = nearer(z, own[i + 1]);
                }
                z
            })
            .collect();
        let nearest = (0..rows * columns)
            .map(|i| {
                let r = i / columns;
                let mut z = across[i];
                if r > 0 {
                    z = nearer(z, across[i - columns]);
                }
                if r + 1 < rows {
                    z = nearer(z, across[i + columns]);
                }
                if z.is_finite() { z } else { 0.0 }
            })
            .collect();
        Some(Self {
            intrinsics: *intrinsics,
            block,
            columns,
            rows,
            nearest,
        })
    }

    /// Fraction of `points_in_object`, posed by `camera_from_object`, that stand in front of
    /// the nearest depth observed around their pixel by more than `margin_m`: 0 for a pose the
    /// image allows, toward 1 for one the camera would have seen standing in front of the
    /// scene. Points outside the image or behind the camera count as allowed.
    pub fn violation(
        &self,
        points_in_object: &[Point3<f64>],
        camera_from_object: &Isometry3<f64>,
        margin_m: f64,
    ) -> f64 {
        if points_in_object.is_empty() {
            return 0.0;
        }
        let in_front = points_in_object
            .iter()
            .filter(|p| {
                let q = camera_from_object * **p;
                self.intrinsics.pixel_of(&q).is_some_and(|(u, v)| {
                    let (c, r) = (u / self.block, v / self.block);
                    c < self.columns
                        && r < self.rows
                        && q.z < f64::from(self.nearest[r * self.columns + c]) - margin_m
                })
            })
            .count();
        in_front as f64 / points_in_object.len() as f64
    }
}

/// The nearest depth of every `stride`-th pixel of every `stride`-th row of `depth` (row-major,
/// `width` a row) into its block of `block` pixels in `cells` (row-major, the blocks of a row
/// together); a pixel without depth makes its block NaN.
fn nearest_per_block<T: Copy>(
    depth: &[T],
    width: usize,
    block: usize,
    stride: usize,
    cells: &mut [f32],
    metres: impl Fn(T) -> f32,
) {
    let columns = width.div_ceil(block);
    for (v, row) in depth.chunks_exact(width).enumerate().step_by(stride) {
        let cells = &mut cells[(v / block) * columns..][..columns];
        for (u, &raw) in row.iter().enumerate().step_by(stride) {
            let z = metres(raw);
            let cell = &mut cells[u / block];
            if !(z.is_finite() && z > 0.0) {
                *cell = f32::NAN;
            } else if !cell.is_nan() {
                *cell = cell.min(z);
            }
        }
    }
}

fn key_of(p: &Point3<f64>, bin: f64) -> Option<(i64, i64)> {
    if p.z.is_nan() || p.z <= 1e-6 || !p.x.is_finite() || !p.y.is_finite() {
        return None;
    }
    Some((
        (p.x / p.z / bin).floor() as i64,
        (p.y / p.z / bin).floor() as i64,
    ))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    /// A square plate of points at depth `z`, side 0.1 m, spacing 2 mm.
    fn plate(z: f64) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        for i in 0..50 {
            for j in 0..50 {
                out.push(Point3::new(
                    -0.05 + 0.002 * i as f64,
                    -0.05 + 0.002 * j as f64,
                    z,
                ));
            }
        }
        out
    }

    #[test]
    fn a_model_on_the_observed_surface_is_consistent() {
        let view = ViewConsistency::new(&plate(0.6), 0.01, 0.008).unwrap();
        assert_eq!(
            view.violation(&plate(0.0), &Isometry3::translation(0.0, 0.0, 0.6)),
            0.0
        );
        // Behind the observed surface: hidden, not a contradiction.
        assert_eq!(
            view.violation(&plate(0.0), &Isometry3::translation(0.0, 0.0, 0.65)),
            0.0
        );
    }

    #[test]
    fn a_model_in_front_of_the_observation_violates_free_space() {
        let view = ViewConsistency::new(&plate(0.6), 0.01, 0.008).unwrap();
        // 3 cm nearer: every observed ray passes through the model first.
        let v = view.violation(&plate(0.0), &Isometry3::translation(0.0, 0.0, 0.57));
        assert!(v > 0.95, "{v}");
        // Covering half the view (shifted sideways by half its width): about half.
        let v = view.violation(&plate(0.0), &Isometry3::translation(0.05, 0.0, 0.57));
        assert!((v - 0.5).abs() < 0.1, "{v}");
    }

    #[test]
    fn only_faces_toward_the_camera_can_be_seen() {
        use fmimic_shared::geometry::PointCloud;
        use nalgebra::Vector3;
        // A 4 mm thick slab, both faces sampled with outward normals.
        let front = plate(-0.002);
        let back = plate(0.002);
        let mut normals = vec![-Vector3::z(); front.len()];
        normals.extend(vec![Vector3::z(); back.len()]);
        let mut points = front;
        points.extend(back);
        let mut cloud = PointCloud::new(points);
        cloud.normals = Some(normals);
        let model = RegistrationTarget::new(cloud).unwrap();
        let observed = plate(0.598);
        // The slab at 0.6 m: the camera sees its near face.
        let right = back_facing_fraction(
            &observed,
            &model,
            &Isometry3::translation(0.0, 0.0, 0.6),
            0.001,
        );
        assert_eq!(right, 0.0);
        // Shifted 4 mm toward the camera, the view lies on the far face, seen from inside.
        let shifted = back_facing_fraction(
            &observed,
            &model,
            &Isometry3::translation(0.0, 0.0, 0.596),
            0.001,
        );
        assert_eq!(shifted, 1.0);
    }

    /// A 64×48 camera (f = 50 px) over a floor 1 m away, with a box 0.1 m nearer in the
    /// middle 16×16 pixels and a hole without depth at the top left.
    fn floor_with_a_box() -> (PinholeIntrinsics, Vec<f32>) {
        let intrinsics = PinholeIntrinsics::new(50.0, 50.0, 32.0, 24.0, 64, 48).unwrap();
        let mut depth = vec![1.0f32; 64 * 48];
        for v in 16..32 {
            for u in 24..40 {
                depth[v * 64 + u] = 0.9;
            }
        }
        for v in 0..8 {
            for u in 0..8 {
                depth[v * 64 + u] = f32::NAN;
            }
        }
        (intrinsics, depth)
    }

    #[test]
    fn a_part_in_front_of_the_scene_is_seen_to_be_absent() {
        let (intrinsics, depth) = floor_with_a_box();
        let scene = SceneDepth::new(&intrinsics, DepthImage::Metres(&depth), 2, 1).unwrap();
        // A point on the box's face, and one behind the box: both allowed.
        let at = |x: f64, y: f64, z: f64| Isometry3::translation(x, y, z);
        let origin = [Point3::origin()];
        assert_eq!(scene.violation(&origin, &at(0.0, 0.0, 0.9), 0.008), 0.0);
        assert_eq!(scene.violation(&origin, &at(0.0, 0.0, 0.95), 0.008), 0.0);
        // In front of the floor beside the box (pixel (52, 24)): the camera would have seen it.
        assert_eq!(scene.violation(&origin, &at(0.4, 0.0, 0.9), 0.008), 1.0);
        // Within the margin of the floor: allowed.
        assert_eq!(scene.violation(&origin, &at(0.4, 0.0, 0.995), 0.008), 0.0);
        // Where nothing was measured (the hole, and the block beside it) or outside the
        // image: allowed.
        let hole = at(-0.29, -0.21, 0.5); // pixel (3, 3)
        assert_eq!(
            intrinsics.pixel_of(&(hole * Point3::origin())),
            Some((3, 3))
        );
        assert_eq!(scene.violation(&origin, &hole, 0.008), 0.0);
        assert_eq!(scene.violation(&origin, &at(5.0, 0.0, 0.5), 0.008), 0.0);
        // Half of a pair: the share of the points.
        let pair = [Point3::origin(), Point3::new(0.4, 0.0, 0.0)];
        assert_eq!(scene.violation(&pair, &at(0.0, 0.0, 0.9), 0.008), 0.5);
        // A mismatched buffer has no scene.
        assert!(SceneDepth::new(&intrinsics, DepthImage::Metres(&depth[1..]), 2, 1).is_none());
        assert!(SceneDepth::new(&intrinsics, DepthImage::Millimetres(&[]), 2, 1).is_none());
    }

    #[test]
    fn the_scene_allows_a_point_next_to_a_nearer_edge() {
        // A point just off the box's edge (pixel (41, 24), a block beyond it) sits in front
        // of the floor, but the blocks take their neighbours' nearest depth: a pose a pixel or
        // two off is not ruled out. Two blocks off, it is.
        let (intrinsics, depth) = floor_with_a_box();
        let scene = SceneDepth::new(&intrinsics, DepthImage::Metres(&depth), 2, 1).unwrap();
        let at_pixel = |u: f64| Isometry3::translation((u - 32.0) / 50.0 * 0.95, 0.0, 0.95);
        let origin = [Point3::origin()];
        assert_eq!(scene.violation(&origin, &at_pixel(41.0), 0.008), 0.0);
        assert_eq!(scene.violation(&origin, &at_pixel(45.0), 0.008), 1.0);
        // Millimetre depth reads the same.
        let mm: Vec<u16> = depth
            .iter()
            .map(|z| if z.is_nan() { 0 } else { (z * 1000.0) as u16 })
            .collect();
        let scene = SceneDepth::new(&intrinsics, DepthImage::Millimetres(&mm), 2, 1).unwrap();
        assert_eq!(scene.violation(&origin, &at_pixel(41.0), 0.008), 0.0);
        assert_eq!(scene.violation(&origin, &at_pixel(45.0), 0.008), 1.0);
    }

    #[test]
    fn an_empty_view_has_no_check() {
        assert!(ViewConsistency::new(&[], 0.01, 0.008).is_none());
        assert!(ViewConsistency::new(&[Point3::new(0.0, 0.0, -1.0)], 0.01, 0.008).is_none());
    }
}
