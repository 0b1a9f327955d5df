//! A subtask's goal: the end state the demos reached at t_e, with their spread, which the
//! executor observes and checks after the subtask (docs/EXECUTOR.md, "End-state checks").
//!
//! The relation is measured in object frames (what perception gives the robot), not in the
//! keypoint frames ℱ the program works in:
//! - [`GoalRelation::SlaveInMaster`]: O_s's pose in O_m's frame at t_e,
//!   master_from_slave = ℱ_m · χ(t_e) · ℱ_s⁻¹ (the skill's χ is in the keypoint frames);
//! - [`GoalRelation::HeldDisplacement`]: a motion of the gripper holding O_m (a drawer pulled,
//!   a cup lifted): O_m's pose at t_e in its own frame at the grasp, M(t_e) = g · χ(t_e) · g⁻¹
//!   with g = object_from_grasp;
//! - [`GoalRelation::Holding`]: a grasp: the fingers hold O_m.
//!
//! For an object frame that is only defined up to a turn about its z axis (a master, or a held
//! object, symmetric about z) the position is compared in cylindrical coordinates (distance
//! from the axis, 0, height), which such a turn does not change; the angle is the tilt between
//! the two z axes (slave in master) or the rotation's angle (a displacement).

use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use crate::validate::{self as v, Validate, ValidationError};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalRelation {
    /// The gripper holds the master (a grasp).
    Holding,
    /// The slave's pose in the master's frame.
    SlaveInMaster,
    /// The held master's pose in its own frame at the grasp.
    HeldDisplacement,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubtaskGoal {
    pub relation: GoalRelation,
    /// Position compared about the reference frame's z axis ([`goal_coordinates`]).
    pub about_axis: bool,
    /// Mean of the demos' relation at t_e in [`goal_coordinates`] (metres).
    pub position_m: [f64; 3],
    /// The demos' spread about it: the largest deviation per coordinate (metres).
    pub spread_m: [f64; 3],
    /// Mean of the demos' angle ([`goal_angle`], radians) and its spread.
    pub angle_rad: f64,
    pub angle_spread_rad: f64,
    /// Whether the fingers still hold the slave (or, displaced, the master) at t_e.
    pub holding: bool,
    /// How many demos the goal is learned from.
    pub demos: u32,
}

/// The coordinates a goal compares a relation's position in: x, y, z of `relation`, or
/// (√(x² + y²), 0, z) about the axis.
pub fn goal_coordinates(relation: &Isometry3<f64>, about_axis: bool) -> [f64; 3] {
    let t = relation.translation.vector;
    if about_axis {
        [t.x.hypot(t.y), 0.0, t.z]
    } else {
        [t.x, t.y, t.z]
    }
}

/// The angle a goal compares: the tilt of the slave's z axis from the master's, or a
/// displacement's rotation angle.
pub fn goal_angle(relation: &Isometry3<f64>, kind: GoalRelation) -> f64 {
    match kind {
        GoalRelation::HeldDisplacement => relation.rotation.angle(),
        GoalRelation::SlaveInMaster | GoalRelation::Holding => {
            let z = relation.rotation * Vector3::z();
            z.z.clamp(-1.0, 1.0).acos()
        }
    }
}

/// How far an observed relation is from a goal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalMiss {
    /// The observed relation in [`goal_coordinates`] minus the goal's (metres).
    pub position_error_m: [f64; 3],
    pub angle_error_rad: f64,
    /// The error against the tolerance: at most 1 within it (the largest of the position's
    /// ellipsoid norm and the angle's ratio).
    pub ratio: f64,
}

/// The tolerances of a check: the demos' spread, widened by `spread_factor`, plus the
/// perception error the check must allow (`floor_m`, `floor_rad`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalTolerance {
    pub floor_m: f64,
    pub floor_rad: f64,
    pub spread_factor: f64,
}

impl SubtaskGoal {
    /// The goal of a grasp.
    pub fn holding(demos: u32) -> Self {
        Self {
            relation: GoalRelation::Holding,
            about_axis: false,
            position_m: [0.0; 3],
            spread_m: [0.0; 3],
            angle_rad: 0.0,
            angle_spread_rad: 0.0,
            holding: true,
            demos,
        }
    }

    /// The goal learned from each demo's relation at t_e; `None` without a demo.
    pub fn from_demos(
        relation: GoalRelation,
        about_axis: bool,
        relations: &[Isometry3<f64>],
        holding: bool,
    ) -> Option<Self> {
        if relations.is_empty() {
            return None;
        }
        let n = relations.len() as f64;
        let coords: Vec<[f64; 3]> = relations
            .iter()
            .map(|r| goal_coordinates(r, about_axis))
            .collect();
        let angles: Vec<f64> = relations.iter().map(|r| goal_angle(r, relation)).collect();
        let mut position_m = [0.0; 3];
        for c in &coords {
            for k in 0..3 {
                position_m[k] += c[k] / n;
            }
        }
        let mut spread_m = [0.0f64; 3];
        for c in &coords {
            for k in 0..3 {
                spread_m[k] = spread_m[k].max((c[k] - position_m[k]).abs());
            }
        }
        let angle_rad = angles.iter().sum::<f64>() / n;
        let angle_spread_rad = angles
            .iter()
            .map(|a| (a - angle_rad).abs())
            .fold(0.0, f64::max);
        Some(Self {
            relation,
            about_axis,
            position_m,
            spread_m,
            angle_rad,
            angle_spread_rad,
            holding,
            demos: relations.len() as u32,
        })
    }

    /// How far `observed` (the relation this goal is of) lies from it under `tolerance`.
    pub fn miss(&self, observed: &Isometry3<f64>, tolerance: &GoalTolerance) -> GoalMiss {
        let c = goal_coordinates(observed, self.about_axis);
        let mut position_error_m = [0.0; 3];
        let mut sum = 0.0;
        for k in 0..3 {
            position_error_m[k] = c[k] - self.position_m[k];
            let tol = tolerance.floor_m + tolerance.spread_factor * self.spread_m[k];
            sum += (position_error_m[k] / tol.max(1e-9)).powi(2);
        }
        let angle_error_rad = goal_angle(observed, self.relation) - self.angle_rad;
        let angle_tol = tolerance.floor_rad + tolerance.spread_factor * self.angle_spread_rad;
        let ratio = sum.sqrt().max(angle_error_rad.abs() / angle_tol.max(1e-9));
        GoalMiss {
            position_error_m,
            angle_error_rad,
            ratio,
        }
    }
}

impl Validate for SubtaskGoal {
    fn validate(&self) -> Result<(), ValidationError> {
        for (field, values) in [
            ("position_m", &self.position_m),
            ("spread_m", &self.spread_m),
        ] {
            v::finite_all(field, values)?;
            for x in values {
                v::in_range(field, *x, -10.0, 10.0)?;
            }
        }
        for x in &self.spread_m {
            v::in_range("spread_m", *x, 0.0, 10.0)?;
        }
        v::in_range(
            "angle_rad",
            self.angle_rad,
            0.0,
            std::f64::consts::PI + 1e-9,
        )?;
        v::in_range(
            "angle_spread_rad",
            self.angle_spread_rad,
            0.0,
            std::f64::consts::PI + 1e-9,
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    const TOL: GoalTolerance = GoalTolerance {
        floor_m: 0.008,
        floor_rad: 0.1,
        spread_factor: 1.0,
    };

    fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::translation(x, y, z)
    }

    #[test]
    fn a_goal_is_the_demos_mean_with_their_largest_deviation() {
        let g = SubtaskGoal::from_demos(
            GoalRelation::SlaveInMaster,
            false,
            &[at(0.0, 0.0, 0.02), at(0.01, 0.0, 0.03)],
            false,
        )
        .unwrap();
        approx::assert_relative_eq!(g.position_m[0], 0.005, epsilon = 1e-12);
        approx::assert_relative_eq!(g.position_m[2], 0.025, epsilon = 1e-12);
        approx::assert_relative_eq!(g.spread_m[0], 0.005, epsilon = 1e-12);
        approx::assert_relative_eq!(g.spread_m[1], 0.0, epsilon = 1e-12);
        assert_eq!(g.demos, 2);
        assert!(g.validate().is_ok());
        assert!(SubtaskGoal::from_demos(GoalRelation::SlaveInMaster, false, &[], false).is_none());
    }

    #[test]
    fn a_peg_left_on_top_of_its_hole_misses_and_one_inside_does_not() {
        // Inserted 20 mm deep in the demos; the tolerance is 8 mm plus the spread.
        let g = SubtaskGoal::from_demos(
            GoalRelation::SlaveInMaster,
            true,
            &[at(0.0, 0.0, -0.020), at(0.001, 0.0, -0.021)],
            false,
        )
        .unwrap();
        let inside = g.miss(&at(0.002, -0.002, -0.018), &TOL);
        assert!(inside.ratio <= 1.0, "{inside:?}");
        let on_top = g.miss(&at(0.0, 0.0, 0.0), &TOL);
        assert!(on_top.ratio > 2.0, "{on_top:?}");
        approx::assert_relative_eq!(on_top.position_error_m[2], 0.0205, epsilon = 1e-9);
    }

    #[test]
    fn about_the_axis_a_turn_of_the_master_changes_nothing() {
        let g = SubtaskGoal::from_demos(
            GoalRelation::SlaveInMaster,
            true,
            &[at(0.03, 0.0, 0.01)],
            false,
        )
        .unwrap();
        let turned = Isometry3::from_parts(
            Translation3::new(0.0, 0.03, 0.01),
            UnitQuaternion::identity(),
        );
        assert!(g.miss(&turned, &TOL).ratio < 1e-9);
        let fixed = SubtaskGoal::from_demos(
            GoalRelation::SlaveInMaster,
            false,
            &[at(0.03, 0.0, 0.01)],
            false,
        )
        .unwrap();
        assert!(fixed.miss(&turned, &TOL).ratio > 1.0);
    }

    #[test]
    fn a_displacement_compares_the_rotation_angle_and_a_relation_the_tilt() {
        let door = Isometry3::from_parts(
            Translation3::new(0.1, 0.05, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.2),
        );
        let g =
            SubtaskGoal::from_demos(GoalRelation::HeldDisplacement, false, &[door], true).unwrap();
        approx::assert_relative_eq!(g.angle_rad, 1.2, epsilon = 1e-9);
        let half_open = Isometry3::from_parts(
            Translation3::new(0.1, 0.05, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.6),
        );
        let miss = g.miss(&half_open, &TOL);
        approx::assert_relative_eq!(miss.angle_error_rad, -0.6, epsilon = 1e-9);
        assert!(miss.ratio > 5.0);
        // A turn about z is no tilt.
        let upright = g.clone();
        let tilted = SubtaskGoal {
            relation: GoalRelation::SlaveInMaster,
            ..upright
        };
        assert!(goal_angle(&door, tilted.relation) < 1e-9);
    }

    #[test]
    fn a_goal_with_a_nan_is_refused() {
        let mut g = SubtaskGoal::holding(1);
        assert!(g.validate().is_ok());
        g.position_m[1] = f64::NAN;
        assert!(g.validate().is_err());
    }
}
