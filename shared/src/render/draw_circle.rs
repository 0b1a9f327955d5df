//! Anti-aliased circles: filled discs and outlines, coverage as for strokes
//! (`clamp(r + ½ − d, 0, 1)`).

use nalgebra::Point2;

use super::canvas::Canvas;
use super::color::Rgb;

impl Canvas {
    /// A disc of `radius` pixels centred on `centre`.
    pub fn fill_circle(&mut self, centre: Point2<f64>, radius: f64, color: Rgb, alpha: f64) {
        self.circle_coverage(centre, radius + 0.5, |d| radius + 0.5 - d, color, alpha);
    }

    /// A ring of `radius` pixels, `thickness` pixels wide, centred on `centre`.
    pub fn stroke_circle(
        &mut self,
        centre: Point2<f64>,
        radius: f64,
        thickness: f64,
        color: Rgb,
        alpha: f64,
    ) {
        let half = thickness / 2.0;
        let reach = radius + half + 0.5;
        self.circle_coverage(
            centre,
            reach,
            |d| half + 0.5 - (d - radius).abs(),
            color,
            alpha,
        );
    }

    fn circle_coverage(
        &mut self,
        centre: Point2<f64>,
        reach: f64,
        coverage: impl Fn(f64) -> f64,
        color: Rgb,
        alpha: f64,
    ) {
        if !(centre.x.is_finite() && centre.y.is_finite() && reach.is_finite() && reach > 0.0) {
            return;
        }
        let x0 = (centre.x - reach).floor().max(0.0) as i64;
        let y0 = (centre.y - reach).floor().max(0.0) as i64;
        let x1 = (centre.x + reach).ceil().min(self.width() as f64 - 1.0) as i64;
        let y1 = (centre.y + reach).ceil().min(self.height() as f64 - 1.0) as i64;
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = (Point2::new(x as f64, y as f64) - centre).norm();
                let c = coverage(d).clamp(0.0, 1.0);
                if c > 0.0 {
                    self.blend_pixel(x, y, color, alpha * c);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_disc_covers_its_radius_and_nothing_beyond() {
        let rim = {
            let mut c = Canvas::new(21, 21, [0; 3]).unwrap();
            c.fill_circle(Point2::new(10.0, 10.0), 4.0, [255; 3], 1.0);
            c.pixel(10, 6).unwrap()[0]
        };
        assert_eq!(rim, 128);
        let mut c = Canvas::new(21, 21, [0; 3]).unwrap();
        c.fill_circle(Point2::new(10.0, 10.0), 4.0, [255; 3], 1.0);
        for y in 0..21i64 {
            for x in 0..21i64 {
                let d = (((x - 10).pow(2) + (y - 10).pow(2)) as f64).sqrt();
                let v = c.pixel(x, y).unwrap()[0];
                // A pixel centre on the rim is half covered.
                if d <= 3.5 {
                    assert_eq!(v, 255, "({x}, {y}) at {d}");
                } else if d >= 4.5 {
                    assert_eq!(v, 0, "({x}, {y}) at {d}");
                }
            }
        }
    }

    #[test]
    fn a_ring_leaves_its_centre_untouched() {
        let mut c = Canvas::new(21, 21, [0; 3]).unwrap();
        c.stroke_circle(Point2::new(10.0, 10.0), 6.0, 1.0, [255; 3], 1.0);
        assert_eq!(c.pixel(10, 10), Some([0; 3]));
        assert_eq!(c.pixel(16, 10), Some([255; 3]));
        assert_eq!(c.pixel(10, 4), Some([255; 3]));
        assert_eq!(c.pixel(13, 10), Some([0; 3]));
        // Partly off the image: clipped.
        c.stroke_circle(Point2::new(0.0, 0.0), 30.0, 2.0, [255; 3], 1.0);
    }
}
