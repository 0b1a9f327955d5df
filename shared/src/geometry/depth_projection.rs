//! Pinhole camera model: back-projection of depth images into points in the camera frame, and
//! projection of points to pixels.
//!
//! Camera frame as OpenCV: x right, y down, z forward (metres). Pixel `(u, v)` is column `u`,
//! row `v`, with integer coordinates at pixel centres; images are row-major (`v * width + u`).
//! `p_camera = ((u − cx) z / fx, (v − cy) z / fy, z)`.

use nalgebra::{Point2, Point3};
#[cfg(feature = "parallel")]
use rayon::prelude::*;

use super::error::{GeometryError, GeometryResult};

/// Pinhole intrinsics: focal lengths and principal point in pixels, image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeIntrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: usize,
    pub height: usize,
}

impl PinholeIntrinsics {
    /// Checked constructor, see [`PinholeIntrinsics::validate`].
    pub fn new(
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: usize,
        height: usize,
    ) -> GeometryResult<Self> {
        let intrinsics = Self {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        };
        intrinsics.validate()?;
        Ok(intrinsics)
    }

    /// Refuses non-finite or non-positive focal lengths, a non-finite principal point, and a zero
    /// image size.
    pub fn validate(&self) -> GeometryResult<()> {
        for (name, value) in [("fx", self.fx), ("fy", self.fy)] {
            if !value.is_finite() || value <= 0.0 {
                return Err(GeometryError::InvalidParameter {
                    name,
                    value,
                    expected: "finite, > 0 pixels",
                });
            }
        }
        for (name, value) in [("cx", self.cx), ("cy", self.cy)] {
            if !value.is_finite() {
                return Err(GeometryError::InvalidParameter {
                    name,
                    value,
                    expected: "finite pixels",
                });
            }
        }
        if self.width == 0 || self.height == 0 {
            return Err(GeometryError::InvalidImage {
                what: "pinhole intrinsics",
                width: self.width,
                height: self.height,
                len: 0,
            });
        }
        Ok(())
    }

    /// The point in the camera frame seen at pixel `(u, v)` at depth `depth_m` (along z).
    pub fn back_project(&self, u: f64, v: f64, depth_m: f64) -> Point3<f64> {
        Point3::new(
            (u - self.cx) * depth_m / self.fx,
            (v - self.cy) * depth_m / self.fy,
            depth_m,
        )
    }

    /// Sub-pixel image coordinates of a camera-frame point; `None` behind the camera (`z ≤ 0`)
    /// or for a non-finite point. Not clipped to the image.
    pub fn project(&self, point_in_camera: &Point3<f64>) -> Option<Point2<f64>> {
        let p = point_in_camera;
        if !(p.coords.iter().all(|c| c.is_finite()) && p.z > 0.0) {
            return None;
        }
        Some(Point2::new(
            self.fx * p.x / p.z + self.cx,
            self.fy * p.y / p.z + self.cy,
        ))
    }

    /// The pixel `(u, v)` a camera-frame point falls in; `None` outside the image or behind it.
    pub fn pixel_of(&self, point_in_camera: &Point3<f64>) -> Option<(usize, usize)> {
        let uv = self.project(point_in_camera)?;
        let (u, v) = (uv.x.round(), uv.y.round());
        let inside = u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64;
        inside.then_some((u as usize, v as usize))
    }
}

/// A depth image buffer, row-major, `width × height` values. Invalid pixels: 0, and for `f32`
/// also NaN, infinite and negative values.
#[derive(Debug, Clone, Copy)]
pub enum DepthImage<'a> {
    /// Depth in millimetres (`u16`, the usual sensor format).
    Millimetres(&'a [u16]),
    /// Depth in metres (`f32`).
    Metres(&'a [f32]),
}

impl DepthImage<'_> {
    fn len(&self) -> usize {
        match self {
            DepthImage::Millimetres(d) => d.len(),
            DepthImage::Metres(d) => d.len(),
        }
    }

    /// Depth of pixel `index` in metres, `None` when invalid.
    fn depth_m(&self, index: usize) -> Option<f64> {
        let depth_m = match self {
            DepthImage::Millimetres(depth_mm) => f64::from(depth_mm[index]) * 1e-3,
            DepthImage::Metres(depth_m) => f64::from(depth_m[index]),
        };
        (depth_m.is_finite() && depth_m > 0.0).then_some(depth_m)
    }
}

/// Restricts back-projection to the pixels of one instance: `labels[i] == label`.
#[derive(Debug, Clone, Copy)]
pub struct InstanceMask<'a> {
    /// Row-major instance labels, same size as the depth image.
    pub labels: &'a [u16],
    pub label: u16,
}

/// Which pixels [`back_project_depth`] visits.
#[derive(Debug, Clone, Copy)]
pub struct BackProjectionOptions<'a> {
    /// Visit every `stride`-th row and column (≥ 1).
    pub stride: usize,
    pub mask: Option<InstanceMask<'a>>,
}

impl Default for BackProjectionOptions<'_> {
    fn default() -> Self {
        Self {
            stride: 1,
            mask: None,
        }
    }
}

/// Back-projected points and the pixels they came from.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DepthPoints {
    pub points_in_camera: Vec<Point3<f64>>,
    /// Row-major pixel index (`v * width + u`) of each point.
    pub pixel_indices: Vec<usize>,
}

/// Back-projects the valid (and, with a mask, selected) pixels of a depth image into points in
/// the camera frame, in row-major pixel order.
///
/// Refuses invalid intrinsics, a depth or mask buffer whose length is not `width × height`, and
/// `stride = 0`.
pub fn back_project_depth(
    intrinsics: &PinholeIntrinsics,
    depth: DepthImage<'_>,
    options: &BackProjectionOptions<'_>,
) -> GeometryResult<DepthPoints> {
    intrinsics.validate()?;
    let (width, height) = (intrinsics.width, intrinsics.height);
    if depth.len() != width * height {
        return Err(GeometryError::InvalidImage {
            what: "depth image",
            width,
            height,
            len: depth.len(),
        });
    }
    if let Some(mask) = &options.mask
        && mask.labels.len() != width * height
    {
        return Err(GeometryError::InvalidImage {
            what: "instance mask",
            width,
            height,
            len: mask.labels.len(),
        });
    }
    if options.stride == 0 {
        return Err(GeometryError::InvalidParameter {
            name: "stride",
            value: 0.0,
            expected: "≥ 1",
        });
    }
    let stride = options.stride;
    let row = |v: usize| -> Vec<(Point3<f64>, usize)> {
        (0..width)
            .step_by(stride)
            .filter_map(|u| {
                let index = v * width + u;
                if options.mask.is_some_and(|m| m.labels[index] != m.label) {
                    return None;
                }
                let depth_m = depth.depth_m(index)?;
                Some((intrinsics.back_project(u as f64, v as f64, depth_m), index))
            })
            .collect()
    };
    #[cfg(feature = "parallel")]
    let rows: Vec<Vec<(Point3<f64>, usize)>> = (0..height)
        .into_par_iter()
        .step_by(stride)
        .map(row)
        .collect();
    #[cfg(not(feature = "parallel"))]
    let rows: Vec<Vec<(Point3<f64>, usize)>> = (0..height).step_by(stride).map(row).collect();

    let count = rows.iter().map(Vec::len).sum();
    let mut out = DepthPoints {
        points_in_camera: Vec::with_capacity(count),
        pixel_indices: Vec::with_capacity(count),
    };
    for (p, index) in rows.into_iter().flatten() {
        out.points_in_camera.push(p);
        out.pixel_indices.push(index);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    use super::*;

    fn camera() -> PinholeIntrinsics {
        PinholeIntrinsics::new(500.0, 400.0, 2.0, 1.0, 4, 3).expect("intrinsics")
    }

    #[test]
    fn back_projects_known_pixels() {
        let c = camera();
        // 4×3 image; pixel (u=3, v=2) at 2 m: ((3 − 2)·2/500, (2 − 1)·2/400, 2).
        let mut depth_mm = vec![0u16; 12];
        depth_mm[11] = 2000; // (u = 3, v = 2)
        depth_mm[6] = 1000; // (u = 2, v = 1), the principal point, at 1 m
        let out = back_project_depth(
            &c,
            DepthImage::Millimetres(&depth_mm),
            &BackProjectionOptions::default(),
        )
        .expect("points");
        assert_eq!(out.pixel_indices, [6, 11]);
        assert_relative_eq!(
            out.points_in_camera[0],
            Point3::new(0.0, 0.0, 1.0),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            out.points_in_camera[1],
            Point3::new(0.004, 0.005, 2.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn skips_invalid_metre_depths() {
        let c = camera();
        let mut depth_m = vec![1.0f32; 12];
        depth_m[0] = 0.0;
        depth_m[1] = f32::NAN;
        depth_m[2] = -1.0;
        depth_m[3] = f32::INFINITY;
        let out = back_project_depth(
            &c,
            DepthImage::Metres(&depth_m),
            &BackProjectionOptions::default(),
        )
        .expect("points");
        assert_eq!(out.pixel_indices, (4..12).collect::<Vec<_>>());
    }

    #[test]
    fn mask_and_stride_select_pixels() {
        let c = camera();
        let depth_mm = vec![1500u16; 12];
        let labels: Vec<u16> = (0..12).map(|i| if i % 4 >= 2 { 7 } else { 1 }).collect();
        let masked = BackProjectionOptions {
            stride: 1,
            mask: Some(InstanceMask {
                labels: &labels,
                label: 7,
            }),
        };
        let out =
            back_project_depth(&c, DepthImage::Millimetres(&depth_mm), &masked).expect("points");
        assert_eq!(out.pixel_indices, [2, 3, 6, 7, 10, 11]);
        let strided = BackProjectionOptions {
            stride: 2,
            mask: None,
        };
        let out =
            back_project_depth(&c, DepthImage::Millimetres(&depth_mm), &strided).expect("points");
        assert_eq!(out.pixel_indices, [0, 2, 8, 10]);
    }

    #[test]
    fn refuses_bad_images_and_intrinsics() {
        let c = camera();
        let opts = BackProjectionOptions::default();
        let short = vec![1000u16; 11];
        assert!(matches!(
            back_project_depth(&c, DepthImage::Millimetres(&short), &opts),
            Err(GeometryError::InvalidImage { len: 11, .. })
        ));
        let depth = vec![1000u16; 12];
        let labels = vec![0u16; 5];
        let bad_mask = BackProjectionOptions {
            stride: 1,
            mask: Some(InstanceMask {
                labels: &labels,
                label: 0,
            }),
        };
        assert!(matches!(
            back_project_depth(&c, DepthImage::Millimetres(&depth), &bad_mask),
            Err(GeometryError::InvalidImage {
                what: "instance mask",
                ..
            })
        ));
        let no_stride = BackProjectionOptions {
            stride: 0,
            mask: None,
        };
        assert!(matches!(
            back_project_depth(&c, DepthImage::Millimetres(&depth), &no_stride),
            Err(GeometryError::InvalidParameter { .. })
        ));
        assert!(matches!(
            PinholeIntrinsics::new(500.0, 500.0, 0.0, 0.0, 0, 480),
            Err(GeometryError::InvalidImage { .. })
        ));
        assert!(matches!(
            PinholeIntrinsics::new(f64::NAN, 500.0, 0.0, 0.0, 640, 480),
            Err(GeometryError::InvalidParameter { .. })
        ));
        assert!(matches!(
            PinholeIntrinsics::new(500.0, -1.0, 0.0, 0.0, 640, 480),
            Err(GeometryError::InvalidParameter { .. })
        ));
        assert!(matches!(
            PinholeIntrinsics::new(500.0, 500.0, f64::NAN, 0.0, 640, 480),
            Err(GeometryError::InvalidParameter { .. })
        ));
        let zero = PinholeIntrinsics {
            width: 0,
            height: 0,
            ..c
        };
        assert!(matches!(
            back_project_depth(&zero, DepthImage::Metres(&[]), &opts),
            Err(GeometryError::InvalidImage { .. })
        ));
    }

    #[test]
    fn projection_rejects_points_behind_and_outside() {
        let c = camera();
        assert!(c.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(c.project(&Point3::new(f64::NAN, 0.0, 1.0)).is_none());
        assert!(c.pixel_of(&Point3::new(1.0, 0.0, 1.0)).is_none());
        assert_eq!(c.pixel_of(&Point3::new(0.0, 0.0, 1.0)), Some((2, 1)));
    }

    proptest! {
        #[test]
        fn project_inverts_back_project(u in -10.0..650.0f64, v in -10.0..490.0f64, depth_m in 0.05..10.0f64) {
            let c = PinholeIntrinsics::new(615.3, 614.9, 321.7, 238.2, 640, 480).expect("intrinsics");
            let uv = c.project(&c.back_project(u, v, depth_m)).expect("in front");
            prop_assert!((uv.x - u).abs() < 1e-9 && (uv.y - v).abs() < 1e-9);
        }
    }
}
