//! What the ICP variants share (Besl & McKay 1992; Chen & Medioni 1992): the target indexed
//! once, nearest-neighbour correspondences within a maximum distance, robust IRLS weights,
//! Open3D-style convergence criteria, and the outer loop. Each variant supplies one step
//! (`icp_point_to_point`, `icp_point_to_plane`).

use nalgebra::{Isometry3, Point3, Quaternion, Unit, UnitQuaternion, Vector3};

use super::error::{GeometryError, GeometryResult};
use super::kdtree::KdTree3;
use super::parallel::map_indices;
use super::point_cloud::{PointCloud, check_points};

/// Robust kernel ρ of the residual, applied as IRLS weights `w(r) = ρ'(r) / r`
/// (Zhang 1997 Table 1; Babin et al. 2019 for ICP).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobustKernel {
    /// Plain least squares: `w = 1`.
    L2,
    /// Huber: `w = 1` for `|r| ≤ k`, `k / |r|` beyond.
    Huber { k: f64 },
    /// Tukey biweight: `w = (1 - (r/k)²)²` for `|r| ≤ k`, 0 beyond.
    Tukey { k: f64 },
    /// Cauchy: `w = 1 / (1 + (r/k)²)`.
    Cauchy { k: f64 },
}

impl RobustKernel {
    /// The IRLS weight of residual `r`.
    pub fn weight(&self, r: f64) -> f64 {
        match *self {
            Self::L2 => 1.0,
            Self::Huber { k } => {
                if r.abs() <= k {
                    1.0
                } else {
                    k / r.abs()
                }
            }
            Self::Tukey { k } => {
                if r.abs() <= k {
                    (1.0 - (r / k).powi(2)).powi(2)
                } else {
                    0.0
                }
            }
            Self::Cauchy { k } => 1.0 / (1.0 + (r / k).powi(2)),
        }
    }

    fn check(&self) -> GeometryResult<()> {
        match *self {
            Self::L2 => Ok(()),
            Self::Huber { k } | Self::Tukey { k } | Self::Cauchy { k }
                if k.is_finite() && k > 0.0 =>
            {
                Ok(())
            }
            Self::Huber { k } | Self::Tukey { k } | Self::Cauchy { k } => {
                Err(GeometryError::InvalidParameter {
                    name: "robust kernel k",
                    value: k,
                    expected: "a finite, positive scale",
                })
            }
        }
    }
}

/// When ICP stops (Open3D's `ICPConvergenceCriteria`): after an iteration that changes the
/// fitness by less than `relative_fitness` and the inlier RMSE by less than `relative_rmse`
/// (absolute differences, as Open3D computes them), or after `max_iterations`.
///
/// The RMSE is of second order in a small pose error, so on weakly constrained shapes (a mug
/// turning about its axis) the Open3D test can stop while the pose still creeps. The step test
/// (KISS-ICP's criterion, Vizzo et al. 2023) stops instead when an increment moves less than
/// `step_translation` metres and `step_rotation` radians; set the relative thresholds to 0 to
/// use it alone. Both step thresholds are 0 (off) by default. A symmetric target's unseen
/// turns (`unseen_turns`) do not count toward the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpConvergence {
    pub relative_fitness: f64,
    pub relative_rmse: f64,
    pub max_iterations: usize,
    pub step_translation: f64,
    pub step_rotation: f64,
    pub unseen_turns: UnseenTurns,
}

/// Turns of the source that the target's shape does not see: about a round object's axis, or
/// any turn of a ball. They move no source point off the surface, so a pose creeping along
/// them has converged for every purpose; the step test measures an increment less its unseen
/// turn (its swing, and the displacement of a point the turns fix).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum UnseenTurns {
    /// Every turn is seen.
    #[default]
    None,
    /// Turns about the line through `point` along `axis`, target frame.
    Axis {
        point: Point3<f64>,
        axis: Unit<Vector3<f64>>,
    },
    /// Every turn about `point`, target frame.
    All { point: Point3<f64> },
}

impl UnseenTurns {
    /// The translation (metres) and rotation (radians) an increment `update` makes, less its
    /// unseen turn. With `update = T ∘ S` (twist T about the axis, swing S: the swing-twist
    /// decomposition of its rotation), the rotation is S's angle and the translation the
    /// displacement of the axis point, which T does not move.
    pub fn step(&self, update: &Isometry3<f64>) -> (f64, f64) {
        match self {
            Self::None => (update.translation.vector.norm(), update.rotation.angle()),
            Self::Axis { point, axis } => {
                let q = update.rotation.quaternion();
                let a = axis.into_inner();
                let twist = Quaternion::from_parts(q.w, a * q.imag().dot(&a));
                let swing = if twist.norm() < 1e-12 {
                    // A half turn about an axis perpendicular to `axis`: all swing.
                    update.rotation.angle()
                } else {
                    (update.rotation * UnitQuaternion::from_quaternion(twist).inverse()).angle()
                };
                ((update * point - point).norm(), swing)
            }
            Self::All { point } => ((update * point - point).norm(), 0.0),
        }
    }
}

impl Default for IcpConvergence {
    /// Open3D's defaults, step test off.
    fn default() -> Self {
        Self {
            relative_fitness: 1e-6,
            relative_rmse: 1e-6,
            max_iterations: 30,
            step_translation: 0.0,
            step_rotation: 0.0,
            unseen_turns: UnseenTurns::None,
        }
    }
}

impl IcpConvergence {
    /// Only the step test, at `translation` metres and `rotation` radians, within `max_iterations`.
    pub fn by_step(translation: f64, rotation: f64, max_iterations: usize) -> Self {
        Self {
            relative_fitness: 0.0,
            relative_rmse: 0.0,
            max_iterations,
            step_translation: translation,
            step_rotation: rotation,
            unseen_turns: UnseenTurns::None,
        }
    }
}

/// ICP parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpParams {
    /// Source points farther than this (metres) from their nearest target point are ignored.
    pub max_correspondence_distance: f64,
    pub kernel: RobustKernel,
    pub convergence: IcpConvergence,
}

impl IcpParams {
    pub fn new(max_correspondence_distance: f64) -> Self {
        Self {
            max_correspondence_distance,
            kernel: RobustKernel::L2,
            convergence: IcpConvergence::default(),
        }
    }
}

/// The ICP answer, scored as Open3D scores it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpResult {
    pub target_from_source: Isometry3<f64>,
    /// Fraction of source points with a target point within the maximum distance.
    pub fitness: f64,
    /// RMSE (metres) of the point-to-point distances of those correspondences.
    pub inlier_rmse: f64,
    pub correspondences: usize,
    pub iterations: usize,
    /// True when the relative criteria stopped the loop before `max_iterations`.
    pub converged: bool,
}

/// The target cloud of a registration with its k-d tree, built once and reusable (tracking).
#[derive(Debug)]
pub struct RegistrationTarget {
    cloud: PointCloud,
    tree: KdTree3,
}

impl RegistrationTarget {
    pub fn new(cloud: PointCloud) -> GeometryResult<Self> {
        cloud.check("registration target")?;
        let tree = KdTree3::new(&cloud.points)?;
        Ok(Self { cloud, tree })
    }

    pub fn cloud(&self) -> &PointCloud {
        &self.cloud
    }

    pub fn tree(&self) -> &KdTree3 {
        &self.tree
    }
}

/// One source ↔ target nearest-neighbour pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Correspondence {
    pub source: usize,
    pub target: usize,
    pub distance_sq: f64,
}

/// Nearest target point of each source point within `max_distance` (in source order).
pub(crate) fn correspondences(
    points_in_target: &[Point3<f64>],
    tree: &KdTree3,
    max_distance: f64,
) -> Vec<Correspondence> {
    let max_sq = max_distance * max_distance;
    map_indices(points_in_target.len(), |i| {
        let hit = tree.nearest(&points_in_target[i]);
        (hit.distance_sq <= max_sq).then_some(Correspondence {
            source: i,
            target: hit.index,
            distance_sq: hit.distance_sq,
        })
    })
    .into_iter()
    .flatten()
    .collect()
}

/// Fitness and inlier RMSE of a correspondence set over `source_len` points.
fn score(found: &[Correspondence], source_len: usize) -> (f64, f64) {
    if found.is_empty() {
        return (0.0, 0.0);
    }
    let sum_sq: f64 = found.iter().map(|c| c.distance_sq).sum();
    (
        found.len() as f64 / source_len as f64,
        (sum_sq / found.len() as f64).sqrt(),
    )
}

/// Fitness, inlier RMSE and correspondence count of `target_from_source` (Open3D's
/// `evaluate_registration`).
pub fn evaluate_registration(
    source: &[Point3<f64>],
    target: &RegistrationTarget,
    target_from_source: &Isometry3<f64>,
    max_correspondence_distance: f64,
) -> GeometryResult<(f64, f64, usize)> {
    check_points(source, "registration source")?;
    let moved: Vec<_> = source.iter().map(|p| target_from_source * p).collect();
    let found = correspondences(&moved, &target.tree, max_correspondence_distance);
    let (fitness, rmse) = score(&found, source.len());
    Ok((fitness, rmse, found.len()))
}

/// The ICP outer loop (Open3D `RegistrationICP`): correspondences, one `step` giving the
/// increment `update` (so that `target_from_source ← update · target_from_source`), rescoring,
/// and the convergence test.
pub(crate) fn run_icp<S>(
    source: &[Point3<f64>],
    target: &RegistrationTarget,
    initial_target_from_source: &Isometry3<f64>,
    params: &IcpParams,
    min_correspondences: usize,
    step: S,
) -> GeometryResult<IcpResult>
where
    S: Fn(&[Point3<f64>], &[Correspondence]) -> GeometryResult<Isometry3<f64>>,
{
    check_points(source, "ICP source")?;
    let d = params.max_correspondence_distance;
    if !(d.is_finite() && d > 0.0) {
        return Err(GeometryError::InvalidParameter {
            name: "max_correspondence_distance",
            value: d,
            expected: "a finite, positive distance",
        });
    }
    params.kernel.check()?;
    let mut target_from_source = *initial_target_from_source;
    let mut moved: Vec<Point3<f64>> = source.iter().map(|p| target_from_source * p).collect();
    let mut found = correspondences(&moved, &target.tree, d);
    let (mut fitness, mut rmse) = score(&found, source.len());
    let (mut iterations, mut converged) = (0, false);
    while iterations < params.convergence.max_iterations {
        if found.len() < min_correspondences {
            return Err(GeometryError::TooFewPoints {
                what: "ICP correspondences",
                found: found.len(),
                required: min_correspondences,
            });
        }
        let update = step(&moved, &found)?;
        target_from_source = update * target_from_source;
        moved
            .iter_mut()
            .zip(source)
            .for_each(|(m, p)| *m = target_from_source * p);
        found = correspondences(&moved, &target.tree, d);
        let (new_fitness, new_rmse) = score(&found, source.len());
        iterations += 1;
        let c = &params.convergence;
        let (step_translation, step_rotation) = c.unseen_turns.step(&update);
        let small = ((new_fitness - fitness).abs() < c.relative_fitness
            && (new_rmse - rmse).abs() < c.relative_rmse)
            || (step_translation < c.step_translation && step_rotation < c.step_rotation);
        (fitness, rmse) = (new_fitness, new_rmse);
        if small {
            converged = true;
            break;
        }
    }
    Ok(IcpResult {
        target_from_source,
        fitness,
        inlier_rmse: rmse,
        correspondences: found.len(),
        iterations,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn kernel_weights_match_their_definitions() {
        assert_eq!(RobustKernel::L2.weight(5.0), 1.0);
        assert_eq!(RobustKernel::Huber { k: 1.0 }.weight(0.5), 1.0);
        assert_relative_eq!(RobustKernel::Huber { k: 1.0 }.weight(-4.0), 0.25);
        assert_relative_eq!(RobustKernel::Tukey { k: 2.0 }.weight(1.0), 0.5625);
        assert_eq!(RobustKernel::Tukey { k: 2.0 }.weight(3.0), 0.0);
        assert_relative_eq!(RobustKernel::Cauchy { k: 1.0 }.weight(1.0), 0.5);
        assert!(RobustKernel::Cauchy { k: 0.0 }.check().is_err());
        assert!(RobustKernel::Huber { k: f64::NAN }.check().is_err());
    }

    #[test]
    fn a_step_less_its_unseen_turn() {
        let point = Point3::new(0.1, -0.2, 0.3);
        let axis = Vector3::z_axis();
        let about = |r: UnitQuaternion<f64>| Isometry3::rotation_wrt_point(r, point);
        let twist = about(UnitQuaternion::from_axis_angle(&axis, 0.2));
        let round = UnseenTurns::Axis { point, axis };
        let (t, r) = round.step(&twist);
        assert!(t < 1e-12 && r < 1e-12, "{t} {r}");
        // The plain step sees the turn: 0.2 rad, and the origin moved.
        let (t, r) = UnseenTurns::None.step(&twist);
        assert_relative_eq!(r, 0.2, epsilon = 1e-12);
        assert!(t > 0.04);
        // A tilt of 0.01 rad and a 2 mm slide on top of the twist are seen.
        let tilt = about(UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.01));
        let slide = Isometry3::translation(0.0, 0.0, 0.002);
        let (t, r) = round.step(&(slide * twist * tilt));
        assert_relative_eq!(r, 0.01, epsilon = 1e-9);
        assert_relative_eq!(t, 0.002, epsilon = 1e-9);
        // A ball sees no turn at all, only its centre's displacement.
        let ball = UnseenTurns::All { point };
        let (t, r) = ball.step(&(slide * tilt));
        assert_relative_eq!(t, 0.002, epsilon = 1e-9);
        assert_eq!(r, 0.0);
    }

    #[test]
    fn evaluation_counts_pairs_within_the_distance() {
        let target = RegistrationTarget::new(PointCloud::new(vec![
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
        ]))
        .unwrap();
        let source = [
            Point3::new(0.0, 0.1, 0.0),
            Point3::new(1.0, 0.0, 0.3),
            Point3::new(5.0, 0.0, 0.0),
        ];
        let (fitness, rmse, n) =
            evaluate_registration(&source, &target, &Isometry3::identity(), 0.5).unwrap();
        assert_eq!(n, 2);
        assert_relative_eq!(fitness, 2.0 / 3.0);
        assert_relative_eq!(rmse, ((0.01 + 0.09) / 2.0f64).sqrt());
        assert!(RegistrationTarget::new(PointCloud::default()).is_err());
    }
}
