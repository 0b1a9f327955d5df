//! A sweep's free values, chosen for the scene (paper eq. for Φ_g = G_l(Φ_s, I, P_o): the
//! manipulation constraint adapted to the perceived objects). A stroke that gathers small
//! objects into a region (`SkillContent::gathered`) leaves its lane, its start and its end free
//! within the demos' range (`trajectory_families/stroke.rs` in the learner): a person sweeps
//! a lane through the crumbs they see. At plan time the adapter searches those values so that
//! the tool's band over the push covers the gathered objects still short of the region and
//! pushes them into its footprint.
//!
//! The push model: the tool is down while its box's bottom is within [`DOWN_M`] of its lowest
//! over the program's path; the push runs from the box's centre at the first such waypoint to
//! the centre at the last, along the horizontal d between them. An object is pushed when it
//! lies ahead of the start centre, within [`REACH_OF_HALF_WIDTH`] of the tool's half width
//! across d from the line, and not beyond the tool's front at the end; it ends at the front
//! at the end, at its own offset across d. Objects elsewhere stay put.
//!
//! The choice: coordinate search over the declared ranges (9 values each, two passes, from the
//! defaults). A stroke is scored by whether it brings the object furthest to one side across
//! the lane into the region (so that the task's strokes cover the objects side by side, as
//! the greedy cover of points by intervals does — each side is tried, the better kept), then by
//! how many gathered objects end inside the footprint, then by how far the pushed ones lie
//! inside the band and ahead of the start (up to [`MARGIN_CAP_M`]), and last by closeness to
//! the defaults. The predicted positions carry on to the task's next stroke.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3, Vector3};

use fmimic_shared::model::ObjectProperties;
use fmimic_shared::program::FreeParameter;

/// How far from the lane, in half widths of the tool across it, an object is still pushed.
pub const REACH_OF_HALF_WIDTH: f64 = 0.7;
/// Height above its lowest at which the tool's box still counts as down on the surface (m).
pub const DOWN_M: f64 = 0.01;
/// Margins (across the band, ahead of the start) above this count the same (m).
pub const MARGIN_CAP_M: f64 = 0.01;
/// Values tried per parameter and pass of the coordinate search.
const GRID: usize = 9;
const PASSES: usize = 2;

/// Half the extent across the horizontal unit `lateral` of `tool`'s bounding box at
/// `world_from_tool`.
pub fn half_width_across(
    tool: &ObjectProperties,
    world_from_tool: &Isometry3<f64>,
    lateral: &Vector3<f64>,
) -> f64 {
    let r = (world_from_tool * tool.object_from_bbox).rotation;
    (0..3)
        .map(|k| {
            let axis = r * Vector3::ith(k, 1.0);
            axis.dot(lateral).abs() * tool.bbox_size_m[k] / 2.0
        })
        .sum()
}

/// Whether the world point `p` lies in the footprint of `region`'s bounding box at
/// `world_from_region`.
pub fn in_footprint(
    p: &Point3<f64>,
    region: &ObjectProperties,
    world_from_region: &Isometry3<f64>,
) -> bool {
    let q = (world_from_region * region.object_from_bbox).inverse() * p;
    q.x.abs() <= region.bbox_size_m[0] / 2.0 && q.y.abs() <= region.bbox_size_m[1] / 2.0
}

/// The push of one stroke: start centre, unit horizontal direction, length, the tool's half
/// width across it and half depth along it.
#[derive(Debug, Clone, Copy)]
struct Push {
    start: Point3<f64>,
    d: Vector3<f64>,
    length: f64,
    half_width: f64,
    half_depth: f64,
}

impl Push {
    /// The push of the tool at `world_from_tool` (each waypoint of the stroke); `None` when it
    /// does not move horizontally while down.
    fn of(tool: &ObjectProperties, world_from_tool: &[Isometry3<f64>]) -> Option<Self> {
        let bottom = |p: &Isometry3<f64>| {
            let b = p * tool.object_from_bbox;
            let h = Vector3::from(tool.bbox_size_m) / 2.0;
            (0..8)
                .map(|k| {
                    let corner = Vector3::new(
                        if k & 1 == 0 { -h.x } else { h.x },
                        if k & 2 == 0 { -h.y } else { h.y },
                        if k & 4 == 0 { -h.z } else { h.z },
                    );
                    (b * Point3::from(corner)).z
                })
                .fold(f64::INFINITY, f64::min)
        };
        let bottoms: Vec<f64> = world_from_tool.iter().map(bottom).collect();
        let lowest = bottoms.iter().copied().fold(f64::INFINITY, f64::min);
        let down: Vec<usize> = (0..bottoms.len())
            .filter(|&i| bottoms[i] <= lowest + DOWN_M)
            .collect();
        let (&a, &b) = (down.first()?, down.last()?);
        let centre = |i: usize| {
            Point3::from(
                (world_from_tool[i] * tool.object_from_bbox)
                    .translation
                    .vector,
            )
        };
        let (start, end) = (centre(a), centre(b));
        let mut d = end - start;
        d.z = 0.0;
        let length = d.norm();
        if !length.is_finite() || length < 1e-3 {
            return None;
        }
        let d = d / length;
        let lateral = Vector3::z().cross(&d);
        Some(Self {
            start,
            d,
            length,
            half_width: half_width_across(tool, &world_from_tool[a], &lateral),
            half_depth: half_width_across(tool, &world_from_tool[a], &d),
        })
    }

    fn lateral(&self) -> Vector3<f64> {
        Vector3::z().cross(&self.d)
    }

    /// Where `p` is after the push, and, when pushed, its margin (m): how far inside the band
    /// and ahead of the start it lay.
    fn apply(&self, p: &Point3<f64>) -> (Point3<f64>, Option<f64>) {
        let rel = p - self.start;
        let (u, v) = (rel.dot(&self.d), rel.dot(&self.lateral()));
        let reach = REACH_OF_HALF_WIDTH * self.half_width;
        let front = self.length + self.half_depth;
        if u < 0.0 || u > front || v.abs() > reach {
            return (*p, None);
        }
        let moved = self.start + self.d * front + self.lateral() * v;
        (
            Point3::new(moved.x, moved.y, p.z),
            Some((reach - v.abs()).min(u)),
        )
    }
}

/// The gathering stroke's scene: the region, the tool and where the gathered objects are.
#[derive(Debug)]
pub struct Gathering<'a> {
    pub region: &'a ObjectProperties,
    /// The region's perceived pose (its own frame, the one its properties' box is in).
    pub world_from_region: Isometry3<f64>,
    pub tool: &'a ObjectProperties,
    /// The gathered objects' positions before the stroke (as perceived, or as predicted after
    /// the task's earlier strokes).
    pub objects: Vec<(String, Point3<f64>)>,
}

/// The chosen values and the objects' predicted positions after the stroke.
#[derive(Debug, Clone, PartialEq)]
pub struct GatherChoice {
    pub values: BTreeMap<String, f64>,
    pub objects_after: Vec<(String, Point3<f64>)>,
    /// Gathered objects predicted inside the region's footprint after the stroke.
    pub inside_after: usize,
}

/// A candidate's score, compared lexicographically (see the module).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
struct Score {
    brings_extreme: bool,
    inside: usize,
    margin_mm: i64,
    closeness: f64,
}

impl Gathering<'_> {
    /// Chooses values for the `free` parameters; `tool_path(values)` gives the tool's poses
    /// (its own frame) at the program's waypoints run with those values, `None` when the
    /// program refuses them. `None` when nothing is free, nothing is short of the region or
    /// the defaults' path is no push.
    pub fn choose(
        &self,
        free: &[FreeParameter],
        mut tool_path: impl FnMut(&BTreeMap<String, f64>) -> Option<Vec<Isometry3<f64>>>,
    ) -> Option<GatherChoice> {
        if free.is_empty() {
            return None;
        }
        let defaults: BTreeMap<String, f64> = free
            .iter()
            .map(|p| (p.name.clone(), p.default.unwrap_or((p.lo + p.hi) / 2.0)))
            .collect();
        let inside = |p: &Point3<f64>| in_footprint(p, self.region, &self.world_from_region);
        let short: Vec<usize> = (0..self.objects.len())
            .filter(|&i| !inside(&self.objects[i].1))
            .collect();
        if short.is_empty() {
            return None;
        }
        let reference = Push::of(self.tool, &tool_path(&defaults)?)?;
        let across = |i: usize| (self.objects[i].1 - reference.start).dot(&reference.lateral());
        let sides = [
            short
                .iter()
                .copied()
                .min_by(|&a, &b| across(a).total_cmp(&across(b)))?,
            short
                .iter()
                .copied()
                .max_by(|&a, &b| across(a).total_cmp(&across(b)))?,
        ];
        let closeness = |values: &BTreeMap<String, f64>| {
            -free
                .iter()
                .map(|p| {
                    let span = (p.hi - p.lo).max(1e-12);
                    ((values[&p.name] - defaults[&p.name]) / span).powi(2)
                })
                .sum::<f64>()
        };
        let mut best: Option<(Score, GatherChoice)> = None;
        for extreme in sides {
            let mut evaluate = |values: &BTreeMap<String, f64>| -> Option<(Score, GatherChoice)> {
                let push = Push::of(self.tool, &tool_path(values)?)?;
                let mut margin = MARGIN_CAP_M;
                let mut brings_extreme = false;
                let mut inside_after = 0;
                let objects_after: Vec<(String, Point3<f64>)> = self
                    .objects
                    .iter()
                    .enumerate()
                    .map(|(i, (name, p))| {
                        let (q, pushed) = push.apply(p);
                        let ends_inside = inside(&q);
                        inside_after += usize::from(ends_inside);
                        if let Some(m) = pushed.filter(|_| ends_inside) {
                            margin = margin.min(m);
                            brings_extreme |= i == extreme;
                        }
                        (name.clone(), q)
                    })
                    .collect();
                let score = Score {
                    brings_extreme,
                    inside: inside_after,
                    margin_mm: (margin * 1e3).round() as i64,
                    closeness: closeness(values),
                };
                Some((
                    score,
                    GatherChoice {
                        values: values.clone(),
                        objects_after,
                        inside_after,
                    },
                ))
            };
            let mut current = evaluate(&defaults)?;
            for _ in 0..PASSES {
                for p in free {
                    for k in 0..GRID {
                        let mut values = current.1.values.clone();
                        values.insert(
                            p.name.clone(),
                            p.lo + (p.hi - p.lo) * k as f64 / (GRID - 1) as f64,
                        );
                        if let Some(c) = evaluate(&values)
                            && c.0 > current.0
                        {
                            current = c;
                        }
                    }
                }
            }
            // Between the sides: the more objects inside, then the margin and the closeness.
            let rank = |s: &Score| (s.inside, s.margin_mm);
            if best.as_ref().is_none_or(|(b, _)| {
                rank(&current.0) > rank(b)
                    || (rank(&current.0) == rank(b) && current.0.closeness > b.closeness)
            }) {
                best = Some(current);
            }
        }
        best.map(|(_, c)| c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn props(name: &str, size: [f64; 3]) -> ObjectProperties {
        ObjectProperties {
            name: name.into(),
            category: name.into(),
            bbox_size_m: size,
            object_from_bbox: Isometry3::identity(),
            mesh: None,
            perceived_symmetry: None,
        }
    }

    /// A straight stroke along x from `start` to `end` in lane y = `lane`, the tool's box
    /// centre 1 cm up, then a lift.
    fn stroke(values: &BTreeMap<String, f64>) -> Option<Vec<Isometry3<f64>>> {
        let (lane, start, end) = (values["lane"], values["start"], values["end"]);
        let mut out: Vec<Isometry3<f64>> = (0..20)
            .map(|i| {
                let s = i as f64 / 19.0;
                Isometry3::translation(start + (end - start) * s, lane, 0.01)
            })
            .collect();
        out.push(Isometry3::translation(end, lane, 0.05));
        Some(out)
    }

    fn free() -> Vec<FreeParameter> {
        let p = |name: &str, lo, hi, default| FreeParameter {
            name: name.into(),
            lo,
            hi,
            default: Some(default),
        };
        vec![
            p("lane", -0.10, 0.10, 0.0),
            p("start", -0.30, -0.15, -0.25),
            p("end", -0.02, 0.02, 0.0),
        ]
    }

    #[test]
    fn two_strokes_cover_objects_in_two_lanes_and_push_them_into_the_region() {
        // A 10 × 20 cm region centred at the origin, a tool 6 cm wide across the push (2 cm
        // deep); crumbs in two lanes 8 cm apart, none in the default lane (y = 0).
        let region = props("area", [0.10, 0.20, 0.001]);
        let tool = props("brush", [0.02, 0.06, 0.02]);
        let crumbs = [
            (-0.20, 0.05),
            (-0.12, 0.055),
            (-0.18, -0.04),
            (-0.10, -0.035),
        ];
        let mut objects: Vec<(String, Point3<f64>)> = crumbs
            .iter()
            .enumerate()
            .map(|(i, (x, y))| (format!("crumb{i}"), Point3::new(*x, *y, 0.005)))
            .collect();
        let inside_at_defaults = {
            let g = Gathering {
                region: &region,
                world_from_region: Isometry3::identity(),
                tool: &tool,
                objects: objects.clone(),
            };
            let mut defaults = BTreeMap::new();
            for p in free() {
                defaults.insert(p.name.clone(), p.default.unwrap());
            }
            let push = Push::of(g.tool, &stroke(&defaults).unwrap()).unwrap();
            objects
                .iter()
                .filter(|(_, p)| in_footprint(&push.apply(p).0, &region, &Isometry3::identity()))
                .count()
        };
        assert_eq!(inside_at_defaults, 0, "the default lane misses every crumb");
        let mut lanes = Vec::new();
        for _ in 0..2 {
            let g = Gathering {
                region: &region,
                world_from_region: Isometry3::identity(),
                tool: &tool,
                objects: objects.clone(),
            };
            let c = g.choose(&free(), stroke).expect("a choice");
            lanes.push(c.values["lane"]);
            // The stroke starts behind every crumb it pushes.
            assert!(c.values["start"] <= -0.20 + 1e-9, "{:?}", c.values);
            objects = c.objects_after;
        }
        assert!(
            objects
                .iter()
                .all(|(_, p)| in_footprint(p, &region, &Isometry3::identity())),
            "{objects:?}"
        );
        // One lane on each side, each within reach (0.7 × 3 cm) of its two crumbs.
        lanes.sort_by(f64::total_cmp);
        assert!((lanes[0] + 0.0375).abs() <= 0.021 - 0.0025, "{lanes:?}");
        assert!((lanes[1] - 0.0525).abs() <= 0.021 - 0.0025, "{lanes:?}");
    }

    #[test]
    fn nothing_is_chosen_without_free_values_or_objects_short_of_the_region() {
        let region = props("area", [0.10, 0.20, 0.001]);
        let tool = props("brush", [0.02, 0.06, 0.02]);
        let g = Gathering {
            region: &region,
            world_from_region: Isometry3::identity(),
            tool: &tool,
            objects: vec![("crumb".into(), Point3::new(0.01, 0.0, 0.005))],
        };
        assert!(
            g.choose(&free(), stroke).is_none(),
            "the crumb is inside already"
        );
        let g = Gathering {
            objects: vec![("crumb".into(), Point3::new(-0.2, 0.0, 0.005))],
            ..g
        };
        assert!(g.choose(&[], stroke).is_none());
        // A program that refuses the defaults gives no choice, not a panic.
        assert!(g.choose(&free(), |_| None).is_none());
    }

    #[test]
    fn an_object_behind_the_start_or_beside_the_band_stays_put() {
        let tool = props("brush", [0.02, 0.06, 0.02]);
        let mut v = BTreeMap::new();
        v.insert("lane".to_owned(), 0.0);
        v.insert("start".to_owned(), -0.2);
        v.insert("end".to_owned(), 0.0);
        let push = Push::of(&tool, &stroke(&v).unwrap()).unwrap();
        assert!((push.length - 0.2).abs() < 1e-9 && (push.half_width - 0.03).abs() < 1e-9);
        let behind = Point3::new(-0.25, 0.0, 0.0);
        let beside = Point3::new(-0.1, 0.025, 0.0);
        let ahead = Point3::new(-0.1, 0.01, 0.0);
        assert_eq!(push.apply(&behind).0, behind);
        assert_eq!(push.apply(&beside).0, beside);
        let (q, m) = push.apply(&ahead);
        assert!((q - Point3::new(0.01, 0.01, 0.0)).norm() < 1e-9, "{q}");
        assert!((m.unwrap() - (0.021 - 0.01)).abs() < 1e-9);
    }
}
