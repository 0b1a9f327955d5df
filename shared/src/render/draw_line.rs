//! Anti-aliased strokes: lines and polylines of a given thickness with round joins and caps.
//!
//! A pixel's coverage is `clamp(r + ½ − d, 0, 1)`, `d` the distance of its centre to the
//! stroke's centre line and `r` half the thickness: a box-filter approximation of the area
//! the stroke covers. A polyline takes the largest coverage over its segments, so a joint is
//! blended once, even with `alpha < 1`.

use nalgebra::{Point2, Vector2};

use super::canvas::Canvas;
use super::color::Rgb;

/// Distance from `p` to the segment `a`–`b`.
fn distance_to_segment(p: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    let ab: Vector2<f64> = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

fn finite(p: &Point2<f64>) -> bool {
    p.x.is_finite() && p.y.is_finite()
}

impl Canvas {
    /// A line from `a` to `b` (image coordinates), `thickness` pixels wide.
    pub fn draw_line(
        &mut self,
        a: Point2<f64>,
        b: Point2<f64>,
        thickness: f64,
        color: Rgb,
        alpha: f64,
    ) {
        self.draw_polyline(&[a, b], thickness, color, alpha);
    }

    /// A polyline through `points`; a non-finite point breaks it in two.
    pub fn draw_polyline(
        &mut self,
        points: &[Point2<f64>],
        thickness: f64,
        color: Rgb,
        alpha: f64,
    ) {
        for piece in points.split(|p| !finite(p)) {
            self.stroke(piece, thickness, color, alpha);
        }
    }

    fn stroke(&mut self, points: &[Point2<f64>], thickness: f64, color: Rgb, alpha: f64) {
        if points.is_empty() || !(thickness.is_finite() && thickness > 0.0) {
            return;
        }
        let r = thickness / 2.0;
        let reach = r + 0.5;
        // The stroke's box, clipped to the image: the coverage buffer never exceeds the canvas.
        let (mut lo, mut hi) = (points[0], points[0]);
        for p in points {
            lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        let x0 = (lo.x - reach).floor().max(0.0);
        let y0 = (lo.y - reach).floor().max(0.0);
        let x1 = (hi.x + reach).ceil().min(self.width() as f64 - 1.0);
        let y1 = (hi.y + reach).ceil().min(self.height() as f64 - 1.0);
        if x1 < x0 || y1 < y0 {
            return;
        }
        let (x0, y0, x1, y1) = (x0 as i64, y0 as i64, x1 as i64, y1 as i64);
        let w = (x1 - x0 + 1) as usize;
        let mut coverage = vec![0.0f64; w * (y1 - y0 + 1) as usize];
        let segments: Vec<(Point2<f64>, Point2<f64>)> = if points.len() == 1 {
            vec![(points[0], points[0])]
        } else {
            points.windows(2).map(|s| (s[0], s[1])).collect()
        };
        for (a, b) in segments {
            let sx0 = ((a.x.min(b.x) - reach).floor() as i64).max(x0);
            let sx1 = ((a.x.max(b.x) + reach).ceil() as i64).min(x1);
            let sy0 = ((a.y.min(b.y) - reach).floor() as i64).max(y0);
            let sy1 = ((a.y.max(b.y) + reach).ceil() as i64).min(y1);
            for y in sy0..=sy1 {
                for x in sx0..=sx1 {
                    let d = distance_to_segment(Point2::new(x as f64, y as f64), a, b);
                    let c = (reach - d).clamp(0.0, 1.0);
                    let cell = &mut coverage[(y - y0) as usize * w + (x - x0) as usize];
                    *cell = cell.max(c);
                }
            }
        }
        for (i, c) in coverage.iter().enumerate() {
            if *c > 0.0 {
                let (x, y) = (x0 + (i % w) as i64, y0 + (i / w) as i64);
                self.blend_pixel(x, y, color, alpha * c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    const BG: Rgb = [0, 0, 0];
    const INK: Rgb = [255, 255, 255];

    fn lit(c: &Canvas) -> Vec<(i64, i64)> {
        let mut out = Vec::new();
        for y in 0..c.height() as i64 {
            for x in 0..c.width() as i64 {
                if c.pixel(x, y) != Some(BG) {
                    out.push((x, y));
                }
            }
        }
        out
    }

    #[test]
    fn a_one_pixel_horizontal_line_sets_exactly_its_pixels() {
        let mut c = Canvas::new(12, 8, BG).unwrap();
        c.draw_line(Point2::new(2.0, 3.0), Point2::new(9.0, 3.0), 1.0, INK, 1.0);
        let expected: Vec<(i64, i64)> = (2..=9).map(|x| (x, 3)).collect();
        assert_eq!(lit(&c), expected);
        assert!(lit(&c).iter().all(|&(x, y)| c.pixel(x, y) == Some(INK)));
    }

    #[test]
    fn a_thick_vertical_line_covers_its_width() {
        let mut c = Canvas::new(10, 10, BG).unwrap();
        c.draw_line(Point2::new(5.0, 1.0), Point2::new(5.0, 8.0), 3.0, INK, 1.0);
        for y in 1..=8 {
            for x in 4..=6 {
                assert_eq!(c.pixel(x, y), Some(INK), "({x}, {y})");
            }
            assert_eq!(c.pixel(3, y), Some(BG));
            assert_eq!(c.pixel(7, y), Some(BG));
        }
    }

    #[test]
    fn a_diagonal_line_passes_through_the_diagonal_pixels_with_partial_edges() {
        let mut c = Canvas::new(10, 10, BG).unwrap();
        c.draw_line(Point2::new(1.0, 1.0), Point2::new(8.0, 8.0), 1.0, INK, 1.0);
        for i in 1..=8 {
            assert_eq!(c.pixel(i, i), Some(INK));
        }
        // Neighbours at distance 1/√2 from the line get a partial (anti-aliased) value.
        let edge = c.pixel(2, 1).unwrap()[0];
        assert!(edge > 0 && edge < 255, "{edge}");
        assert_eq!(c.pixel(1, 8), Some(BG));
    }

    #[test]
    fn a_translucent_polyline_blends_its_joints_once() {
        let mut c = Canvas::new(12, 12, BG).unwrap();
        let pts = [
            Point2::new(1.0, 1.0),
            Point2::new(6.0, 1.0),
            Point2::new(6.0, 6.0),
        ];
        c.draw_polyline(&pts, 1.0, INK, 0.5);
        assert_eq!(c.pixel(6, 1), c.pixel(3, 1));
        assert_eq!(c.pixel(3, 1), Some([128, 128, 128]));
    }

    #[test]
    fn lines_off_the_image_or_non_finite_are_clipped_not_panics() {
        let mut c = Canvas::new(8, 8, BG).unwrap();
        c.draw_line(Point2::new(-1e9, 4.0), Point2::new(1e9, 4.0), 1.0, INK, 1.0);
        assert_eq!(lit(&c).len(), 8);
        c.draw_polyline(
            &[Point2::new(0.0, 0.0), Point2::new(f64::NAN, 1.0)],
            f64::INFINITY,
            INK,
            1.0,
        );
        c.draw_line(
            Point2::new(50.0, 50.0),
            Point2::new(60.0, 60.0),
            2.0,
            INK,
            1.0,
        );
        assert_eq!(lit(&c).len(), 8);
    }
}
