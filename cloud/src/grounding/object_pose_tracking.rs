//! Object pose tracks ξ_O (paper: interaction estimation; our stand-in for FoundationPose):
//! global registration of the object's first observed points against its model (FPFH + RANSAC,
//! then point-to-plane ICP), then frame-to-frame point-to-plane ICP from the previous pose.
//!
//! The observed points (source) are registered to the model (target): every observed point has
//! a model point behind it, while most of the model is unseen in one view.

use fmimic_shared::geometry::{
    FpfhParams, GeometryError, GlobalRegistrationParams, IcpConvergence, IcpParams, KdTree3,
    NeighbourSearch, NormalOrientation, NormalParams, PointCloud, RegisterParams,
    RegistrationTarget, RobustKernel, UnseenTurns, compute_fpfh, global_registration,
    icp_point_to_plane, icp_point_to_plane_translation, prepare_features, voxel_downsample,
};
use nalgebra::{Isometry3, Point3, Quaternion, Unit, UnitQuaternion, Vector3, Vector4};

use super::object_model::ObjectModel;
use super::object_symmetry::ObjectSymmetry;
use super::view_consistency::{SceneDepth, ViewConsistency, back_facing_fraction};

/// Parameters of the tracker; the voxel size follows the object's size unless set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerParams {
    /// Fewer observed points than this: the object counts as unseen in the frame.
    pub min_points: usize,
    /// Voxel size of global registration as a fraction of the model diameter …
    pub voxel_fraction: f64,
    /// … clamped to this range, metres.
    pub voxel_min_m: f64,
    pub voxel_max_m: f64,
    /// Global registration hypotheses (RANSAC seeds), each refined by ICP; the best is kept.
    pub hypotheses: u64,
    /// Frame-to-frame ICP correspondence distance, metres.
    pub tracking_distance_m: f64,
    /// Observed points used per ICP step at most (uniformly strided) in detection refinement.
    pub max_icp_points: usize,
    /// Observed points per frame-to-frame ICP step at most (uniformly strided): a few
    /// hundred constrain a rigid pose as well as thousands do, at a fraction of the cost.
    pub tracking_points: usize,
    /// Tracking-quality gate: a frame-to-frame estimate is kept when at least this fraction of
    /// the observed points lies within `tracking_distance_m` of the model.
    pub min_tracking_fitness: f64,
    /// When the prediction fails the gate, ICP from the last pose with correspondences this
    /// far, metres, before a global re-detection.
    pub recovery_distance_m: f64,
    /// Detection screens every start (RANSAC hypotheses, cube rotations) by ICP on this many
    /// observed points, then refines the best `refined_starts` on `max_icp_points`.
    pub screening_points: usize,
    pub refined_starts: usize,
    /// Tracking-quality gate: at most this fraction of the observed points may lie on model
    /// faces turned away from the camera.
    pub max_back_facing: f64,
}

impl Default for TrackerParams {
    fn default() -> Self {
        Self {
            min_points: 30,
            voxel_fraction: 1.0 / 20.0,
            voxel_min_m: 0.003,
            voxel_max_m: 0.015,
            hypotheses: 6,
            tracking_distance_m: 0.01,
            max_icp_points: 3000,
            tracking_points: 800,
            min_tracking_fitness: 0.5,
            recovery_distance_m: 0.05,
            screening_points: 600,
            refined_starts: 3,
            max_back_facing: 0.2,
        }
    }
}

impl TrackerParams {
    /// The tracker as it was before the tracking-quality gate and the subsampling: every
    /// frame-to-frame step on `max_icp_points`, no recovery before a re-detection, detection
    /// screened on every point. Kept for the speed benchmark's comparison.
    pub fn unsampled() -> Self {
        Self {
            tracking_points: 3000,
            recovery_distance_m: 0.0,
            screening_points: 3000,
            refined_starts: 1,
            ..Self::default()
        }
    }
}

/// What the tracker did, frame by frame, so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackerStats {
    /// Frames given to [`ObjectTracker::track`] with enough points.
    pub frames: usize,
    /// Frames kept from the constant-velocity prediction.
    pub predicted: usize,
    /// Frames kept by the recovery from the last pose.
    pub recovered: usize,
    /// Global registrations (the first detection and every re-detection).
    pub detections: usize,
}

/// One pose estimate and how well the observation supports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEstimate {
    pub camera_from_object: Isometry3<f64>,
    /// Fraction of observed points within the correspondence distance of the model.
    pub fitness: f64,
    pub inlier_rmse_m: f64,
    pub observed_points: usize,
}

/// Tracks one object through a demo.
#[derive(Debug)]
pub struct ObjectTracker {
    model: ObjectModel,
    target: RegistrationTarget,
    params: TrackerParams,
    voxel_m: f64,
    last: Option<PoseEstimate>,
    /// The estimate before `last`, for the constant-velocity prediction.
    previous: Option<PoseEstimate>,
    stats: TrackerStats,
    /// The model's downsampled cloud and FPFH features, computed once.
    model_down: PointCloud,
    model_features: Vec<fmimic_shared::geometry::FpfhFeature>,
    /// The identity and the half turns about the model's principal axes through its centroid
    /// (object frame), tried on every global-registration hypothesis.
    flips: Vec<Isometry3<f64>>,
    symmetry: ObjectSymmetry,
    /// The world's up direction in the camera frame, when known: a detection with no track
    /// before it picks the upright one of the poses the model's symmetry makes equivalent.
    up_in_camera: Option<Unit<Vector3<f64>>>,
    /// The pose of the hand holding the object in the frame about to be tracked
    /// (`camera_from_gripper`), when it is held then ([`Self::set_holder`]) …
    holder: Option<Isometry3<f64>>,
    /// … and in the frame of `last`.
    last_holder: Option<Isometry3<f64>>,
    /// The object is a free body, moved only by what holds it ([`Self::set_free_body`]): while
    /// it is held, no fresh detection replaces the hand's prediction.
    free_body: bool,
}

/// A fine-stage-only track is kept from this fitness up (else coarse to fine).
const FINE_ONLY_FITNESS: f64 = 0.9;
/// A detection start whose fitness reaches this ends the search for more.
const FULL_SUPPORT: f64 = 0.98;
/// Registration's best start explains the view when it reaches this fitness...
const EXPLAINING_FITNESS: f64 = 0.9;
/// ...and would hide at most this share of its model's surface behind what the camera saw in
/// front of it (a right start hides at most 4 % in the sim's demos; a closed drawer turned
/// upside down about its front fits 92 % of the view and hides 24 %).
const EXPLAINING_HIDDEN: f64 = 0.1;
/// Observed points the tracking gate's back-face test looks at.
const VIEW_SAMPLE_POINTS: usize = 300;
/// Smallest depth margin of the free-space check, metres.
const VIEW_MARGIN_MIN_M: f64 = 0.008;
/// The refinement of a symmetric copy may turn it this far (a 16-sided prism snaps to its
/// facets, at most 11.25° away), radians; farther, it has left the copy.
const COPY_SETTLE_RAD: f64 = 0.25;
/// Two starts this close modulo the model's symmetry are the same start, radians.
const SAME_START_RAD: f64 = 0.05;

/// A start of the first detection's search, screened on a few observed points.
#[derive(Debug, Clone, Copy)]
struct Start {
    estimate: PoseEstimate,
    /// The share of the model that would stand in front of what the camera saw.
    hidden: f64,
    /// Fitness, less the inlier RMSE in voxels, less `hidden`.
    score: f64,
}

/// The ICP of tracking and refinement with correspondences up to `distance`, metres, on a
/// model whose shape does not see `unseen_turns`.
fn tracking_icp(distance: f64, unseen_turns: UnseenTurns) -> IcpParams {
    IcpParams {
        max_correspondence_distance: distance,
        kernel: RobustKernel::Huber { k: distance / 2.0 },
        // Open3D's relative test, or a step under 0.01 mm and 0.006° (KISS-ICP's test):
        // a symmetric object's pose creeps about its axis long after it stopped mattering.
        convergence: IcpConvergence {
            max_iterations: 40,
            step_translation: 1e-5,
            step_rotation: 1e-4,
            // … and a turn about a round model's axis, or any turn of a ball, is no step.
            unseen_turns,
            ..IcpConvergence::default()
        },
    }
}

fn strided(points: &[Point3<f64>], max: usize) -> Vec<Point3<f64>> {
    let step = points.len().div_ceil(max.max(1)).max(1);
    points.iter().step_by(step).copied().collect()
}

impl ObjectTracker {
    pub fn new(model: ObjectModel, params: TrackerParams) -> Result<Self, GeometryError> {
        let target = RegistrationTarget::new(model.points_in_object.clone())?;
        let voxel_m = (model.diameter_m * params.voxel_fraction)
            .clamp(params.voxel_min_m, params.voxel_max_m);
        // The model keeps its exact face normals (PCA signs would be wrong on concave parts).
        let model_down = voxel_downsample(&model.points_in_object, voxel_m)?;
        let model_tree = KdTree3::new(&model_down.points)?;
        let model_features = compute_fpfh(
            &model_down,
            &model_tree,
            &FpfhParams {
                radius: 5.0 * voxel_m,
                max_neighbours: 100,
            },
        )?;
        let flips = half_turns(&model.points_in_object.points);
        let symmetry = ObjectSymmetry::of(&model)?;
        Ok(Self {
            flips,
            symmetry,
            up_in_camera: None,
            holder: None,
            last_holder: None,
            free_body: false,
            model,
            target,
            params,
            voxel_m,
            last: None,
            previous: None,
            stats: TrackerStats::default(),
            model_down,
            model_features,
        })
    }

    pub fn model(&self) -> &ObjectModel {
        &self.model
    }

    /// The model's symmetry, as the tracker found it.
    pub fn symmetry(&self) -> &ObjectSymmetry {
        &self.symmetry
    }

    /// Sets the world's up direction in the camera frame (the camera's pose in the world
    /// gives it). A first detection then returns the upright copy among the poses equivalent
    /// under the model's symmetry (z up: a symmetric object rests on its base in the first
    /// frame); without it, whichever copy registration found. A zero or non-finite vector
    /// clears it.
    pub fn set_up_in_camera(&mut self, up_in_camera: &Vector3<f64>) {
        self.up_in_camera = up_in_camera
            .iter()
            .all(|v| v.is_finite())
            .then(|| Unit::try_new(*up_in_camera, 1e-9))
            .flatten();
    }

    /// Sets the pose of the hand holding the object in the next frame given to
    /// [`Self::track`] (`camera_from_gripper` of that frame), or `None` when nothing holds it
    /// then. Held in this frame and the last tracked one, the object is predicted to have
    /// moved with the hand (its pose in the hand kept) instead of at constant velocity: a
    /// lifted cup shows its walls only, whose ICP cannot see a slide along the cup's axis, and
    /// a block half hidden by the fingers shows one face, which cannot see a slide across it;
    /// ICP corrects what the view constrains and keeps the hand's motion for the rest. A
    /// non-finite pose counts as none.
    pub fn set_holder(&mut self, camera_from_holder: Option<&Isometry3<f64>>) {
        self.holder = camera_from_holder
            .filter(|h| {
                h.translation.vector.iter().all(|v| v.is_finite())
                    && h.rotation.coords.iter().all(|v| v.is_finite())
            })
            .copied();
    }

    /// Whether the object is a free body (no joint: a cup, a block, a tool), which moves only
    /// with the hand while held. A jointed part the fingers close on (a button cap pressed, a
    /// door's handle) moves as its joint lets it, and a view that fails the tracking gate there
    /// may still be re-detected. False until set.
    pub fn set_free_body(&mut self, free: bool) {
        self.free_body = free;
    }

    /// The turns of the model its shape does not show (its continuous symmetry).
    fn unseen_turns(&self) -> UnseenTurns {
        let point = self.symmetry.center_in_object;
        match (self.symmetry.spherical, self.symmetry.axis_in_object) {
            (true, _) => UnseenTurns::All { point },
            (false, Some(axis)) => UnseenTurns::Axis { point, axis },
            (false, None) => UnseenTurns::None,
        }
    }

    /// The k-d tree of the model's surface sample, in the object frame.
    pub fn model_tree(&self) -> &KdTree3 {
        self.target.tree()
    }

    /// The copy of a fresh detection the track continues with: the one nearest the last
    /// tracked pose when there is one (a re-detection must not jump between equivalent poses),
    /// else the upright one when the up direction is known, else the detection as it is. A
    /// changed pose is refined once on the view (the sim's cylinders are 16-sided prisms, so a
    /// turn about the axis moves the surface by up to 2 % of the radius).
    fn canonical_copy(
        &self,
        points_in_camera: &[Point3<f64>],
        estimate: PoseEstimate,
    ) -> Result<PoseEstimate, GeometryError> {
        if self.symmetry.is_asymmetric() {
            return Ok(estimate);
        }
        let pose = estimate.camera_from_object;
        let copy = match (&self.last, &self.up_in_camera) {
            (Some(last), _) => self.symmetry.nearest_copy(&pose, &last.camera_from_object),
            (None, Some(up)) => self.symmetry.upright_copy(&pose, up),
            (None, None) => return Ok(estimate),
        };
        let change = pose.inverse() * copy;
        if change.rotation.angle() < 1e-9 && change.translation.vector.norm() < 1e-12 {
            return Ok(estimate);
        }
        let refined = lost_as_none(self.refine_on(
            points_in_camera,
            &copy.inverse(),
            0.5 * self.voxel_m,
            self.params.max_icp_points,
        ))?;
        Ok(match refined {
            // The refinement may only settle the copy on the surface, not undo it.
            Some(r)
                if r.camera_from_object.rotation.angle_to(&copy.rotation) < COPY_SETTLE_RAD
                    && r.fitness >= estimate.fitness - 0.05 =>
            {
                r
            }
            _ => PoseEstimate {
                camera_from_object: copy,
                ..estimate
            },
        })
    }

    /// Global registrations run so far (the first detection and every re-detection).
    pub fn detections(&self) -> usize {
        self.stats.detections
    }

    /// The free-space check of a view: rays binned at two voxels, a depth margin of two voxels
    /// (at least 8 mm, above the sensor's depth noise).
    fn view_of(&self, points_in_camera: &[Point3<f64>]) -> Option<ViewConsistency> {
        ViewConsistency::new(points_in_camera, 2.0 * self.voxel_m, self.view_margin_m())
    }

    /// The depth tolerance of the free-space checks, metres.
    fn view_margin_m(&self) -> f64 {
        (2.0 * self.voxel_m).max(VIEW_MARGIN_MIN_M)
    }

    /// How well an estimate explains the view: its fitness, less its inlier RMSE in voxels,
    /// less the fraction of the observed points it would hide from the camera, less the
    /// fraction it puts on faces turned away from the camera.
    fn score(&self, view: Option<&ViewConsistency>, e: &PoseEstimate) -> f64 {
        let hidden = view.map_or(0.0, |v| {
            v.violation(&self.model_down.points, &e.camera_from_object)
        });
        let back_facing = view.map_or(0.0, |v| {
            back_facing_fraction(
                v.sample(),
                &self.target,
                &e.camera_from_object,
                self.voxel_m,
            )
        });
        e.fitness - e.inlier_rmse_m / self.voxel_m - hidden - back_facing
    }

    /// A detection start, refined against the whole surface, scored by [`Self::score`]
    /// without the back-face test. The coarse stage (correspondences within 1.5 voxels) cannot
    /// tell the two faces of a wall thinner than a voxel apart, so a start may put the view on
    /// the inner faces of the right pose (a microwave's 1 cm walls at a 1.5 cm voxel) and lose
    /// to a wrong pose that happens to land on outer faces; the back-face test is applied once
    /// a start is refined against the faces the camera can see.
    fn screened(&self, view: Option<&ViewConsistency>, estimate: PoseEstimate) -> Start {
        let hidden = view.map_or(0.0, |v| {
            v.violation(&self.model_down.points, &estimate.camera_from_object)
        });
        Start {
            estimate,
            hidden,
            score: estimate.fitness - estimate.inlier_rmse_m / self.voxel_m - hidden,
        }
    }

    /// Whether two poses are the same start: within [`SAME_START_RAD`] modulo the model's
    /// symmetry and a voxel apart.
    fn same_start(&self, a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
        let e = self.symmetry.pose_error(a, b);
        e.rotation_rad < SAME_START_RAD && e.translation_m < self.voxel_m
    }

    /// What the tracker did so far.
    pub fn stats(&self) -> TrackerStats {
        self.stats
    }

    /// The latest estimate.
    pub fn last(&self) -> Option<&PoseEstimate> {
        self.last.as_ref()
    }

    fn register_params(&self, orientation: NormalOrientation) -> RegisterParams {
        let v = self.voxel_m;
        RegisterParams {
            voxel_size: v,
            normals: NormalParams {
                search: NeighbourSearch::Hybrid {
                    radius: 2.5 * v,
                    max_nn: 30,
                },
                orientation,
            },
            fpfh: FpfhParams {
                radius: 5.0 * v,
                max_neighbours: 100,
            },
            global: GlobalRegistrationParams::new(1.5 * v),
            icp: IcpParams::new(v),
        }
    }

    fn refine_on(
        &self,
        observed: &[Point3<f64>],
        object_from_camera: &Isometry3<f64>,
        distance: f64,
        max_points: usize,
    ) -> Result<PoseEstimate, GeometryError> {
        self.refine_against(
            &self.target,
            observed,
            object_from_camera,
            distance,
            max_points,
        )
    }

    fn refine_against(
        &self,
        target: &RegistrationTarget,
        observed: &[Point3<f64>],
        object_from_camera: &Isometry3<f64>,
        distance: f64,
        max_points: usize,
    ) -> Result<PoseEstimate, GeometryError> {
        let source = strided(observed, max_points);
        let params = tracking_icp(distance, self.unseen_turns());
        let r = icp_point_to_plane(&source, target, object_from_camera, &params)?;
        Ok(PoseEstimate {
            camera_from_object: renormalized(&r.target_from_source.inverse()),
            fitness: r.fitness,
            inlier_rmse_m: r.inlier_rmse,
            observed_points: observed.len(),
        })
    }

    fn refine_coarse_to_fine(
        &self,
        observed: &[Point3<f64>],
        object_from_camera: &Isometry3<f64>,
        max_points: usize,
    ) -> Result<PoseEstimate, GeometryError> {
        let coarse =
            self.refine_on(observed, object_from_camera, 1.5 * self.voxel_m, max_points)?;
        self.refine_on(
            observed,
            &coarse.camera_from_object.inverse(),
            0.5 * self.voxel_m,
            max_points,
        )
    }

    /// The model samples whose outward normals face the camera with the object at
    /// `camera_from_object`: the only surface the camera can see.
    fn facing_camera(
        &self,
        camera_from_object: &Isometry3<f64>,
    ) -> Result<Option<RegistrationTarget>, GeometryError> {
        let cloud = &self.model.points_in_object;
        let Some(normals) = cloud.normals.as_ref() else {
            return Ok(None);
        };
        let camera_in_object = camera_from_object.inverse() * Point3::origin();
        let (points, normals): (Vec<_>, Vec<_>) = cloud
            .points
            .iter()
            .zip(normals)
            .filter(|(p, n)| n.dot(&(camera_in_object - *p)) > 0.0)
            .map(|(p, n)| (*p, *n))
            .unzip();
        if points.len() < self.params.min_points {
            return Ok(None);
        }
        let mut visible = PointCloud::new(points);
        visible.normals = Some(normals);
        RegistrationTarget::new(visible).map(Some)
    }

    /// Coarse-to-fine ICP against the faces turned toward the camera only, culled again at the
    /// coarse result. Against the whole surface an observed wall may settle on the inner face
    /// of the model's wall a thickness away (a cup 4 mm off, every point fitted); the culled
    /// surface has no such face.
    fn refine_visible(
        &self,
        observed: &[Point3<f64>],
        camera_from_object: &Isometry3<f64>,
        max_points: usize,
    ) -> Result<PoseEstimate, GeometryError> {
        let Some(target) = self.facing_camera(camera_from_object)? else {
            return self.refine_coarse_to_fine(observed, &camera_from_object.inverse(), max_points);
        };
        let coarse = self.refine_against(
            &target,
            observed,
            &camera_from_object.inverse(),
            1.5 * self.voxel_m,
            max_points,
        )?;
        let Some(target) = self.facing_camera(&coarse.camera_from_object)? else {
            return Ok(coarse);
        };
        let fine = self.refine_against(
            &target,
            observed,
            &coarse.camera_from_object.inverse(),
            0.5 * self.voxel_m,
            max_points,
        )?;
        // Fitness and RMSE against the whole surface, comparable with every other estimate.
        self.refine_on(
            observed,
            &fine.camera_from_object.inverse(),
            0.5 * self.voxel_m,
            max_points,
        )
        .map(|whole| PoseEstimate {
            camera_from_object: fine.camera_from_object,
            ..whole
        })
    }

    /// First detection: global registration, then ICP. The camera looks down +z from the origin
    /// of the camera frame, so observed normals are turned toward it.
    pub fn initialize(
        &mut self,
        points_in_camera: &[Point3<f64>],
    ) -> Result<PoseEstimate, GeometryError> {
        if points_in_camera.len() < self.params.min_points {
            return Err(GeometryError::TooFewPoints {
                what: "object pose initialisation",
                found: points_in_camera.len(),
                required: self.params.min_points,
            });
        }
        self.stats.detections += 1;
        let observed = PointCloud::new(points_in_camera.to_vec());
        let (source_down, source_features) = prepare_features(
            &observed,
            &self.register_params(NormalOrientation::TowardViewpoint(Point3::origin())),
        )?;
        let (target_down, target_features) = (&self.model_down, &self.model_features);
        // A partial view matches its model less cleanly than two full clouds do: several RANSAC
        // hypotheses, each refined, and the one the observation supports best wins. Every start
        // is screened on a few observed points; the best few are refined on all of them.
        let screen = strided(points_in_camera, self.params.screening_points);
        // Each start with its score: fit to the model, less the share of the view it would
        // hide (a cup turned over fits its walls as well as the upright one).
        let view = self.view_of(points_in_camera);
        let mut starts: Vec<Start> = Vec::new();
        let consider = |starts: &mut Vec<Start>, candidate: Option<PoseEstimate>| {
            if let Some(c) = candidate {
                starts.push(self.screened(view.as_ref(), c));
            }
        };
        let best_start = |starts: &Vec<Start>| {
            starts
                .iter()
                .max_by(|a, b| a.score.total_cmp(&b.score))
                .copied()
        };
        // The fitness of the best-scoring start.
        let best_fitness =
            |starts: &Vec<Start>| best_start(starts).map_or(0.0, |s| s.estimate.fitness);
        for seed in 0..self.params.hypotheses.max(1) {
            let mut global_params = self.register_params(NormalOrientation::Unoriented).global;
            global_params.seed = seed;
            let global = match global_registration(
                &source_down,
                &source_features,
                target_down,
                target_features,
                &global_params,
            ) {
                Ok(g) => g,
                Err(GeometryError::NoConsensus { .. }) => break,
                Err(e) => return Err(e),
            };
            // A flat or nearly symmetric object matches its turned-over self almost as well
            // (a plate's top face against its bottom): each hypothesis is also tried turned
            // half about the model's principal axes, and the view decides.
            for flip in &self.flips {
                consider(
                    &mut starts,
                    lost_as_none(self.refine_coarse_to_fine(
                        &screen,
                        &(flip * global.target_from_source),
                        screen.len(),
                    ))?,
                );
            }
        }
        // Small or symmetric objects give FPFH little to match: when no hypothesis explains the
        // view well, start ICP from the 24 rotations of the cube group, each also turned about
        // the viewing axis, with the model centred behind the observed surface. A hypothesis
        // that fits but would stand in front of what the camera saw does not explain it: a
        // closed drawer shows its front and rims, which fit the drawer turned upside down
        // about its front, and no RANSAC hypothesis may lie near the right pose.
        if best_start(&starts)
            .is_none_or(|b| b.estimate.fitness < EXPLAINING_FITNESS || b.hidden > EXPLAINING_HIDDEN)
        {
            let observed_centroid = fmimic_shared::geometry::centroid(points_in_camera).ok_or(
                GeometryError::EmptyInput {
                    what: "object pose initialisation",
                },
            )?;
            let model_centroid = self
                .model
                .points_in_object
                .centroid()
                .unwrap_or_else(Point3::origin);
            let behind = observed_centroid.coords.normalize() * (self.model.diameter_m / 4.0);
            // Starts the model's symmetry makes equivalent to one tried are skipped (a ball
            // needs one, a cylinder one per axis direction); the search stops at a start the
            // view supports fully.
            let mut tried: Vec<nalgebra::UnitQuaternion<f64>> = Vec::new();
            for rotation in cube_rotations() {
                for k in 0..3 {
                    if best_fitness(&starts) >= FULL_SUPPORT {
                        break;
                    }
                    let turn = nalgebra::UnitQuaternion::from_axis_angle(
                        &nalgebra::Vector3::z_axis(),
                        k as f64 * std::f64::consts::FRAC_PI_6,
                    );
                    let camera_from_object_rotation = turn * rotation;
                    let equivalent = |r: &nalgebra::UnitQuaternion<f64>| {
                        self.symmetry
                            .pose_error(
                                &Isometry3::from_parts(
                                    Default::default(),
                                    camera_from_object_rotation,
                                ),
                                &Isometry3::from_parts(Default::default(), *r),
                            )
                            .rotation_rad
                            < SAME_START_RAD
                    };
                    if tried.iter().any(equivalent) {
                        continue;
                    }
                    tried.push(camera_from_object_rotation);
                    let t = observed_centroid.coords + behind
                        - camera_from_object_rotation * model_centroid.coords;
                    let camera_from_object =
                        Isometry3::from_parts(t.into(), camera_from_object_rotation);
                    consider(
                        &mut starts,
                        lost_as_none(self.refine_coarse_to_fine(
                            &screen,
                            &camera_from_object.inverse(),
                            screen.len(),
                        ))?,
                    );
                }
            }
        }
        starts.sort_by(|a, b| b.score.total_cmp(&a.score));
        // The best few distinct starts (several RANSAC seeds often converge on one pose) are
        // refined on every point against the faces the camera can see, and scored in full.
        let mut chosen: Vec<PoseEstimate> = Vec::new();
        for start in &starts {
            if chosen.len() >= self.params.refined_starts.max(1) {
                break;
            }
            let start = start.estimate;
            if !chosen
                .iter()
                .any(|c| self.same_start(&c.camera_from_object, &start.camera_from_object))
            {
                chosen.push(start);
            }
        }
        let mut best: Option<(PoseEstimate, f64)> =
            chosen.first().map(|s| (*s, self.score(view.as_ref(), s)));
        for start in &chosen {
            let refined = lost_as_none(self.refine_visible(
                points_in_camera,
                &start.camera_from_object,
                self.params.max_icp_points,
            ))?;
            if let Some(r) = refined {
                let r_score = self.score(view.as_ref(), &r);
                if best.as_ref().is_none_or(|b| r_score > b.1) {
                    best = Some((r, r_score));
                }
            }
        }
        let (estimate, _) = best.ok_or(GeometryError::NoConsensus {
            what: "object pose initialisation",
            best: 0,
            required: 1,
        })?;
        let estimate = self.canonical_copy(points_in_camera, estimate)?;
        self.settle(estimate);
        Ok(estimate)
    }

    /// Takes `e` as the pose of the frame just tracked, with no velocity known (it did not
    /// come from the prediction), and the hand that held the object then.
    fn settle(&mut self, e: PoseEstimate) {
        self.previous = None;
        self.last = Some(e);
        self.last_holder = self.holder;
    }

    /// Where the object should be now: the last pose moved on by the last inter-frame motion.
    fn predicted(&self) -> Option<Isometry3<f64>> {
        let last = self.last?.camera_from_object;
        if let (Some(now), Some(then)) = (self.holder, self.last_holder) {
            return Some(renormalized(&(now * (then.inverse() * last))));
        }
        // Renormalised: the product compounds rounding in the quaternion's norm
        // (n_k = n_{k-1}² · n_{k-2}), which grows without bound over a long track.
        let p = match self.previous {
            Some(previous) => last * (previous.camera_from_object.inverse() * last),
            None => last,
        };
        Some(renormalized(&p))
    }

    /// ICP from `camera_from_object` through the correspondence distances `distances_m` in
    /// turn, on at most `max_points` observed points; `None` when it loses the object.
    fn follow(
        &self,
        observed: &[Point3<f64>],
        camera_from_object: &Isometry3<f64>,
        distances_m: &[f64],
        max_points: usize,
    ) -> Result<Option<PoseEstimate>, GeometryError> {
        let mut pose = *camera_from_object;
        let mut estimate = None;
        for &d in distances_m {
            match lost_as_none(self.refine_on(observed, &pose.inverse(), d, max_points))? {
                Some(e) => {
                    pose = e.camera_from_object;
                    estimate = Some(e);
                }
                None => return Ok(None),
            }
        }
        Ok(estimate)
    }

    /// The next frame: coarse-to-fine ICP from the constant-velocity prediction, kept when it
    /// passes the tracking-quality gate; else ICP from the last pose with a wide window; a
    /// global re-detection only when both fail. Too few points (occlusion), or a frame the
    /// object cannot be found in, keeps the previous pose and returns `None`; bad input
    /// (non-finite points) is an error.
    pub fn track(
        &mut self,
        points_in_camera: &[Point3<f64>],
    ) -> Result<Option<PoseEstimate>, GeometryError> {
        if points_in_camera.len() < self.params.min_points {
            return Ok(None);
        }
        fmimic_shared::geometry::check_points(points_in_camera, "object pose tracking")?;
        self.stats.frames += 1;
        let d = self.params.tracking_distance_m;
        let n = self.params.tracking_points;
        // The gate: enough of the view on the model, and on faces the camera can see (a box
        // slid by its own width fits its far face as well as the near one).
        let sample = strided(points_in_camera, VIEW_SAMPLE_POINTS);
        let passes = |e: &PoseEstimate| {
            e.fitness >= self.params.min_tracking_fitness
                && back_facing_fraction(&sample, &self.target, &e.camera_from_object, d)
                    <= self.params.max_back_facing
        };
        // Near the prediction the fine stage alone suffices when nearly every point finds the
        // model; otherwise coarse to fine.
        let predicted = match self.predicted() {
            Some(prediction) => {
                match self
                    .follow(points_in_camera, &prediction, &[d], n)?
                    .filter(|e| e.fitness >= FINE_ONLY_FITNESS)
                {
                    Some(e) => Some(e),
                    None => self.follow(points_in_camera, &prediction, &[3.0 * d, d], n)?,
                }
            }
            None => None,
        };
        if let Some(e) = predicted.filter(passes) {
            self.stats.predicted += 1;
            self.previous = self.last;
            self.last = Some(e);
            self.last_holder = self.holder;
            return Ok(Some(e));
        }
        // From the last pose, or where the hand took it when it is held.
        let recovery_start = match (self.holder, self.last_holder) {
            (Some(_), Some(_)) => self.predicted(),
            _ => self.last.map(|l| l.camera_from_object),
        };
        let recovered = match recovery_start {
            Some(start) if self.params.recovery_distance_m > 3.0 * d => self.follow(
                points_in_camera,
                &start,
                &[self.params.recovery_distance_m, 3.0 * d, d],
                n,
            )?,
            _ => None,
        };
        if let Some(e) = recovered.filter(passes) {
            self.stats.recovered += 1;
            self.settle(e);
            return Ok(Some(e));
        }
        // A weak track is replaced by a fresh detection only when that explains the view better.
        let view = self.view_of(points_in_camera);
        let score = |e: &PoseEstimate| self.score(view.as_ref(), e);
        let weak = match (predicted, recovered) {
            (Some(p), Some(r)) => Some(if score(&r) > score(&p) { r } else { p }),
            (p, r) => p.or(r),
        };
        // A held free body moves with the hand: a view that fails the gate while the hold lasts
        // (the fingers or an occluder hide much of it, noise on what is left) does not make it
        // jump to a fresh detection — a half-hidden cup in 5 mm noise was re-detected turned
        // over, 9 cm off, in the middle of its lift. The best ICP result from the hand's
        // prediction stands; a frame where ICP lost it is left out.
        if self.free_body && self.holder.is_some() && self.last_holder.is_some() {
            if let Some(e) = weak {
                self.stats.recovered += 1;
                self.settle(e);
            }
            return Ok(weak);
        }
        let weak = weak.map(|w| (w, score(&w)));
        let last = self.last;
        let redetected = lost_as_none(self.initialize(points_in_camera))?
            .filter(|i| !self.tips_over_unheld(last.as_ref(), i));
        let estimate = match (weak, redetected) {
            (Some((t, t_score)), Some(i)) => Some(if self.score(view.as_ref(), &i) > t_score {
                i
            } else {
                t
            }),
            (t, i) => i.or(t.map(|(t, _)| t)),
        };
        match estimate {
            Some(e) => self.settle(e),
            // A rejected re-detection left its pose as the last one.
            None => self.last = last,
        }
        Ok(estimate)
    }

    /// Whether `e` tips over a free body that stood upright (z within [`MAX_UNHELD_TILT_RAD`]
    /// of up) in its `last` pose with nothing holding it (now or in the last tracked frame):
    /// the world's up direction in the object frame then and now more than that apart (a turn
    /// about the vertical is no tilt). A cup nobody touches does not tip over, yet a view of it
    /// mostly hidden behind the cup pouring into it fits a re-detection upside down, 4–7 cm
    /// off. A last pose that is not upright may itself be the error (a first detection in
    /// noise upside down), which a re-detection may put right. False without an up direction,
    /// a last pose, or for a ball (every turn of it looks the same).
    fn tips_over_unheld(&self, last: Option<&PoseEstimate>, e: &PoseEstimate) -> bool {
        let (Some(last), Some(up)) = (last, self.up_in_camera) else {
            return false;
        };
        if !self.free_body
            || self.holder.is_some()
            || self.last_holder.is_some()
            || self.symmetry.spherical
        {
            return false;
        }
        let then = last.camera_from_object.rotation.inverse() * up.into_inner();
        let now = e.camera_from_object.rotation.inverse() * up.into_inner();
        then.angle(&Vector3::z()) < MAX_UNHELD_TILT_RAD && then.angle(&now) > MAX_UNHELD_TILT_RAD
    }
}

/// A free body standing upright (its z axis within this of up, radians: 30°) that nothing
/// holds keeps its tilt within this through a re-detection
/// ([`ObjectTracker::tips_over_unheld`]).
const MAX_UNHELD_TILT_RAD: f64 = std::f64::consts::FRAC_PI_6;

/// A tracked frame agrees with the orientation of a part that cannot turn when its rotation is
/// this close to it modulo the model's symmetry, radians (10°).
const HELD_ORIENTATION_RAD: f64 = 0.1745;

/// A demonstrator's point counts as inside a model deeper than this below its surface,
/// metres. The camera sees the fingers' far side from a face they press, a finger's thickness
/// off it; 5 mm depth noise put at most 1 point of a pressing gripper's 40 near a button cap
/// deeper than this in the right pose, and 9–11 in the pose at rest.
const PENETRATION_M: f64 = 0.002;
/// A pose holding fewer of the demonstrator's points than this is clear of the hand.
const MIN_POINTS_INSIDE: usize = 5;
/// Candidate positions out of the hand are this far apart at least, metres …
const CANDIDATE_SPACING_M: f64 = 0.002;
/// … and this many at most, the nearest frames in time first.
const MAX_CANDIDATES: usize = 6;

/// Mean advantage per frame (share of the view) a near-symmetric copy of a whole track must
/// have over the track to replace it ([`ObjectTracker::resolve_near_turns`]).
const NEAR_TURN_MARGIN: f64 = 0.01;
/// A frame counts for a copy (or against it) when the scores differ by more than this.
const NEAR_TURN_FRAME_MARGIN: f64 = 0.002;

impl ObjectTracker {
    /// How well a pose explains one view, for the choice among near-symmetric copies: the
    /// share of the view (strided) within half a voxel of the model, less the share of the
    /// view it would hide from the camera, less the share of the model that would stand in
    /// front of the rest of the scene (`scene`, the frame's whole depth image).
    fn view_score(
        &self,
        sample: &[Point3<f64>],
        view: Option<&ViewConsistency>,
        scene: Option<&SceneDepth>,
        camera_from_object: &Isometry3<f64>,
    ) -> f64 {
        if sample.is_empty() {
            return 0.0;
        }
        let object_from_camera = camera_from_object.inverse();
        let r = 0.5 * self.voxel_m;
        let inliers = sample
            .iter()
            .filter(|p| {
                self.target
                    .tree()
                    .nearest(&(object_from_camera * **p))
                    .distance_sq
                    <= r * r
            })
            .count();
        let hidden = view.map_or(0.0, |v| {
            v.violation(&self.model_down.points, camera_from_object)
        });
        let in_front = scene.map_or(0.0, |s| {
            s.violation(
                &self.model_down.points,
                camera_from_object,
                self.view_margin_m(),
            )
        });
        inliers as f64 / sample.len() as f64 - hidden - in_front
    }

    /// The choice among the model's near symmetries (`ObjectSymmetry::near_turns`) over the
    /// whole track: frame to frame, a track stays on whichever copy its first detection found,
    /// and a view without the telling part (a mug's handle turned away, a board's hole
    /// foreshortened) cannot decide it. Every copy of the whole track (each pose turned by the
    /// same near turn: the object is rigid) is scored on every tracked view, and a copy that
    /// explains the views better by [`NEAR_TURN_MARGIN`] on average, and in more frames than
    /// not, replaces the track, each turned pose refined by ICP on its view. `clouds` are the
    /// observed points per frame, as tracked; `scenes` the frames' whole depth images, where
    /// known: the object's own points cannot place a part no view shows (a mug's handle
    /// turned away), but the rest of the image rules out every copy that would show it.
    /// Returns the turn applied, if any.
    pub fn resolve_near_turns(
        &self,
        clouds: &[(u64, Vec<Point3<f64>>)],
        scenes: &std::collections::BTreeMap<u64, SceneDepth>,
        track: &mut [(u64, PoseEstimate)],
    ) -> Option<Isometry3<f64>> {
        let turns = &self.symmetry.near_turns;
        if turns.is_empty() || track.is_empty() {
            return None;
        }
        let views: std::collections::BTreeMap<u64, &[Point3<f64>]> =
            clouds.iter().map(|(f, p)| (*f, p.as_slice())).collect();
        let scored: Vec<(f64, Vec<f64>)> = track
            .iter()
            .filter_map(|(frame, e)| {
                let points = views.get(frame)?;
                // The frame's sample and free-space bins, shared by every copy scored on it.
                let sample = strided(points, VIEW_SAMPLE_POINTS);
                let view = self.view_of(points);
                let scene = scenes.get(frame);
                let pose = e.camera_from_object;
                Some((
                    self.view_score(&sample, view.as_ref(), scene, &pose),
                    turns
                        .iter()
                        .map(|t| self.view_score(&sample, view.as_ref(), scene, &(pose * t)))
                        .collect(),
                ))
            })
            .collect();
        if scored.is_empty() {
            return None;
        }
        let frames = scored.len() as f64;
        let (best, advantage) = (0..turns.len())
            .map(|k| {
                (
                    k,
                    scored.iter().map(|(s0, s)| s[k] - s0).sum::<f64>() / frames,
                )
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        let wins = scored
            .iter()
            .filter(|(s0, s)| s[best] - s0 > NEAR_TURN_FRAME_MARGIN)
            .count();
        let losses = scored
            .iter()
            .filter(|(s0, s)| s0 - s[best] > NEAR_TURN_FRAME_MARGIN)
            .count();
        if advantage < NEAR_TURN_MARGIN || wins <= losses {
            return None;
        }
        // Each turned pose is a start, refined on its own view: the turn's centre is only as
        // good as the near-symmetry test's tolerance (2.5 % of the object's radius), and the
        // track fitted the other copy. A door turned back about a centre 2 mm off its panel's
        // sat 3.9 mm low for the whole track.
        let turn = turns[best];
        let d = self.params.tracking_distance_m;
        for (frame, e) in track.iter_mut() {
            let turned = renormalized(&(e.camera_from_object * turn));
            let refined = views.get(frame).and_then(|points| {
                self.follow(points, &turned, &[3.0 * d, d], self.params.tracking_points)
                    .ok()
                    .flatten()
            });
            *e = match refined {
                Some(r) if r.fitness >= e.fitness.min(self.params.min_tracking_fitness) => r,
                _ => PoseEstimate {
                    camera_from_object: turned,
                    ..*e
                },
            };
        }
        Some(turn)
    }

    /// A part that cannot turn (on a slide joint, or fixed in place) keeps one orientation in
    /// the world for the whole track. Frame-to-frame tracking does not know it: a small cap
    /// in 5 mm depth noise, half hidden by the fingers, fits a view as well turned 90° on its
    /// side, and a re-detection may take that. The orientation most tracked frames agree on
    /// (within [`HELD_ORIENTATION_RAD`] modulo the symmetry; more than half of them, or
    /// nothing changes) is averaged over those frames, and every frame is re-fitted by
    /// translation-only ICP from that orientation, started about the symmetry centre of its
    /// own estimate, or of the nearest agreeing frame's where it disagreed.
    /// `world_from_camera` gives the camera's pose per frame (identity: a static camera).
    /// Returns the orientation held (`world_from_object`), if any.
    pub fn hold_orientation(
        &self,
        clouds: &[(u64, Vec<Point3<f64>>)],
        hand: &std::collections::BTreeMap<u64, Vec<Point3<f64>>>,
        track: &mut [(u64, PoseEstimate)],
        world_from_camera: impl Fn(u64) -> Isometry3<f64>,
    ) -> Option<UnitQuaternion<f64>> {
        let in_world: Vec<Isometry3<f64>> = track
            .iter()
            .map(|(frame, e)| world_from_camera(*frame) * e.camera_from_object)
            .collect();
        let agrees = |a: &Isometry3<f64>, b: &Isometry3<f64>| {
            self.symmetry.pose_error(a, b).rotation_rad < HELD_ORIENTATION_RAD
        };
        let (best, support) = (0..in_world.len())
            .map(|i| {
                let support = in_world.iter().filter(|p| agrees(p, &in_world[i])).count();
                (i, support)
            })
            // The most support; the earliest frame among equals.
            .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))?;
        if 2 * support <= in_world.len() {
            return None;
        }
        // The agreeing rotations as their copies nearest the best frame's, averaged (the
        // chordal mean: the normalised sum of sign-aligned quaternions).
        let reference = in_world[best];
        let agreeing: Vec<usize> = (0..in_world.len())
            .filter(|&i| agrees(&in_world[i], &reference))
            .collect();
        let sum: Vector4<f64> = agreeing
            .iter()
            .map(|&i| &in_world[i])
            .map(|p| {
                let q = self
                    .symmetry
                    .nearest_copy(p, &reference)
                    .rotation
                    .into_inner()
                    .coords;
                if q.dot(&reference.rotation.coords) < 0.0 {
                    -q
                } else {
                    q
                }
            })
            .sum();
        let held = UnitQuaternion::from_quaternion(Quaternion::from(sum));
        let views: std::collections::BTreeMap<u64, &[Point3<f64>]> =
            clouds.iter().map(|(f, p)| (*f, p.as_slice())).collect();
        let center = self.symmetry.center_in_object;
        let d = self.params.tracking_distance_m;
        let frames: Vec<u64> = track.iter().map(|(f, _)| *f).collect();
        for (frame, e) in track.iter_mut() {
            let world_from_camera = world_from_camera(*frame);
            // The held orientation about the centre of this frame's estimate when it agrees,
            // else of the agreeing frame nearest in time (a turned fit's centre may be off).
            let source = *agreeing
                .iter()
                .min_by_key(|&&i| frames[i].abs_diff(*frame))
                .expect("a majority agrees");
            let rotation = world_from_camera.rotation.inverse() * held;
            let centre_in_camera = world_from_camera.inverse() * (in_world[source] * center);
            let start =
                Isometry3::from_parts((centre_in_camera - rotation * center).into(), rotation);
            let refit = views
                .get(frame)
                .and_then(|points| self.refit_translation(points, &start, &[3.0 * d, d]));
            *e = match refit {
                Some(r) if r.fitness >= e.fitness.min(self.params.min_tracking_fitness) => r,
                _ => PoseEstimate {
                    camera_from_object: start,
                    ..*e
                },
            };
        }
        self.out_of_the_hand(&views, hand, track, &world_from_camera);
        Some(held)
    }

    /// A fixed part neither turns nor moves: [`hold_orientation`](Self::hold_orientation), then
    /// one position for the whole track, the per-axis median over the tracked frames of the
    /// world position of the symmetry centre (a mark 1 mm thick on the table, in 5 mm depth
    /// noise, slid up to 23 mm along it from frame to frame, and 44 mm in its first frame).
    /// Returns the pose held (`world_from_object`), if any.
    pub fn hold_pose(
        &self,
        clouds: &[(u64, Vec<Point3<f64>>)],
        hand: &std::collections::BTreeMap<u64, Vec<Point3<f64>>>,
        track: &mut [(u64, PoseEstimate)],
        world_from_camera: impl Fn(u64) -> Isometry3<f64>,
    ) -> Option<Isometry3<f64>> {
        let held = self.hold_orientation(clouds, hand, track, &world_from_camera)?;
        let center = self.symmetry.center_in_object;
        let centres: Vec<Point3<f64>> = track
            .iter()
            .map(|(frame, e)| world_from_camera(*frame) * (e.camera_from_object * center))
            .collect();
        let median = |k: usize| {
            let mut v: Vec<f64> = centres.iter().map(|c| c[k]).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let centre_in_world = Point3::new(median(0), median(1), median(2));
        let world_from_object =
            Isometry3::from_parts((centre_in_world - held * center).into(), held);
        for (frame, e) in track.iter_mut() {
            e.camera_from_object = world_from_camera(*frame).inverse() * world_from_object;
        }
        Some(world_from_object)
    }

    /// The observed points of `points` (the demonstrator's) that a model at
    /// `camera_from_object` would hold inside it, deeper than [`PENETRATION_M`] below the
    /// surface (the nearest model point's outward face normal tells the side).
    fn points_inside(&self, points: &[Point3<f64>], camera_from_object: &Isometry3<f64>) -> usize {
        let Some(normals) = self.target.cloud().normals.as_deref() else {
            return 0;
        };
        let surface = &self.target.cloud().points;
        let object_from_camera = camera_from_object.inverse();
        let center = self.symmetry.center_in_object;
        points
            .iter()
            .map(|p| object_from_camera * p)
            // Farther from the centre than the model's diameter: outside whatever its shape.
            .filter(|p| (p - center).norm() <= self.model.diameter_m)
            .filter(|p| {
                let hit = self.target.tree().nearest(p);
                (p - surface[hit.index]).dot(&normals[hit.index]) < -PENETRATION_M
            })
            .count()
    }

    /// The hand is solid: a frame whose pose puts the part through the demonstrator's
    /// observed points is re-fitted (translation only, the held orientation kept) from the
    /// positions of the frames that are clear of the hand, nearest in time first, and the
    /// candidate with the fewest points inside replaces it when it halves them. A cap pressed
    /// into its base shows a strip of its sides under the fingers, which fits as well at rest
    /// (the strip the bottom of the sides) as pressed (the top); at rest the cap would hold
    /// the fingertips.
    fn out_of_the_hand(
        &self,
        views: &std::collections::BTreeMap<u64, &[Point3<f64>]>,
        hand: &std::collections::BTreeMap<u64, Vec<Point3<f64>>>,
        track: &mut [(u64, PoseEstimate)],
        world_from_camera: &impl Fn(u64) -> Isometry3<f64>,
    ) {
        if hand.is_empty() {
            return;
        }
        let inside: Vec<usize> = track
            .iter()
            .map(|(f, e)| {
                hand.get(f)
                    .map_or(0, |h| self.points_inside(h, &e.camera_from_object))
            })
            .collect();
        let in_world: Vec<Isometry3<f64>> = track
            .iter()
            .map(|(f, e)| world_from_camera(*f) * e.camera_from_object)
            .collect();
        let clear: Vec<usize> = (0..track.len())
            .filter(|&i| inside[i] < MIN_POINTS_INSIDE)
            .collect();
        let d = self.params.tracking_distance_m;
        let mut replaced = Vec::new();
        for k in (0..track.len()).filter(|&k| inside[k] >= MIN_POINTS_INSIDE) {
            let frame = track[k].0;
            let (Some(points), Some(hand_points)) = (views.get(&frame), hand.get(&frame)) else {
                continue;
            };
            let mut nearest = clear.clone();
            nearest.sort_by_key(|&j| track[j].0.abs_diff(frame));
            let mut starts: Vec<Vector3<f64>> = Vec::new();
            for j in nearest {
                let t = in_world[j].translation.vector;
                if starts.iter().all(|s| (s - t).norm() > CANDIDATE_SPACING_M) {
                    starts.push(t);
                    if starts.len() == MAX_CANDIDATES {
                        break;
                    }
                }
            }
            let camera_from_world = world_from_camera(frame).inverse();
            let mut best: Option<(usize, PoseEstimate)> = None;
            for t in starts {
                let start =
                    camera_from_world * Isometry3::from_parts(t.into(), in_world[k].rotation);
                let Some(r) = self.refit_translation(points, &start, &[3.0 * d, d]) else {
                    continue;
                };
                if r.fitness < self.params.min_tracking_fitness {
                    continue;
                }
                let n = self.points_inside(hand_points, &r.camera_from_object);
                if best.as_ref().is_none_or(|(m, _)| n < *m) {
                    best = Some((n, r));
                }
            }
            if let Some((n, r)) = best
                && 2 * n < inside[k]
            {
                replaced.push((k, r));
            }
        }
        for (k, r) in replaced {
            track[k].1 = r;
        }
    }

    /// Translation-only ICP from `camera_from_object` through the correspondence distances
    /// `distances_m` in turn; `None` when it loses the object.
    fn refit_translation(
        &self,
        observed: &[Point3<f64>],
        camera_from_object: &Isometry3<f64>,
        distances_m: &[f64],
    ) -> Option<PoseEstimate> {
        let source = strided(observed, self.params.tracking_points);
        let mut object_from_camera = camera_from_object.inverse();
        let mut estimate = None;
        for &distance in distances_m {
            let r = icp_point_to_plane_translation(
                &source,
                &self.target,
                &object_from_camera,
                &tracking_icp(distance, self.unseen_turns()),
            )
            .ok()?;
            object_from_camera = r.target_from_source;
            estimate = Some(PoseEstimate {
                camera_from_object: object_from_camera.inverse(),
                fitness: r.fitness,
                inlier_rmse_m: r.inlier_rmse,
                observed_points: observed.len(),
            });
        }
        estimate
    }
}

/// Tracks an object through its observed clouds `(frame index, points in camera)` in frame
/// order: the first detection initialises, then frame to frame. Frames where the object is not
/// found are left out; an error names the frame it came from.
pub fn track_sequence(
    tracker: &mut ObjectTracker,
    clouds: &[(u64, Vec<Point3<f64>>)],
) -> Result<Vec<(u64, PoseEstimate)>, (u64, GeometryError)> {
    let mut out = Vec::with_capacity(clouds.len());
    for (frame, points) in clouds {
        if let Some(estimate) = tracker.track(points).map_err(|e| (*frame, e))? {
            out.push((*frame, estimate));
        }
    }
    Ok(out)
}

/// The identity and the three half turns about the principal axes through the centroid.
fn half_turns(points: &[Point3<f64>]) -> Vec<Isometry3<f64>> {
    let mut out = vec![Isometry3::identity()];
    let Some(c) = fmimic_shared::geometry::centroid(points) else {
        return out;
    };
    let covariance = points.iter().fold(nalgebra::Matrix3::zeros(), |a, p| {
        let d = p - c;
        a + d * d.transpose()
    });
    let eigen = nalgebra::SymmetricEigen::new(covariance);
    for i in 0..3 {
        if let Some(axis) = nalgebra::Unit::try_new(eigen.eigenvectors.column(i).into_owned(), 1e-9)
        {
            out.push(Isometry3::rotation_wrt_point(
                nalgebra::UnitQuaternion::from_axis_angle(&axis, std::f64::consts::PI),
                c,
            ));
        }
    }
    out
}

/// The 24 proper rotations of the cube (the octahedral group).
fn cube_rotations() -> Vec<nalgebra::UnitQuaternion<f64>> {
    use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
    let axes: [Vector3<f64>; 6] = [
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
    ];
    let mut out = Vec::with_capacity(24);
    for x in &axes {
        for y in &axes {
            if x.dot(y).abs() > 0.5 {
                continue;
            }
            let z = x.cross(y);
            let m = Matrix3::from_columns(&[*x, *y, z]);
            out.push(UnitQuaternion::from_rotation_matrix(
                &Rotation3::from_matrix_unchecked(m),
            ));
        }
    }
    out
}

/// The pose with its rotation quaternion normalised again.
fn renormalized(p: &Isometry3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        p.translation,
        nalgebra::UnitQuaternion::from_quaternion(*p.rotation.quaternion()),
    )
}

/// Failures that mean "not found in this frame" become `None`; others stay errors.
fn lost_as_none(
    r: Result<PoseEstimate, GeometryError>,
) -> Result<Option<PoseEstimate>, GeometryError> {
    match r {
        Ok(e) => Ok(Some(e)),
        Err(
            GeometryError::TooFewPoints { .. }
            | GeometryError::NoConsensus { .. }
            | GeometryError::Degenerate { .. },
        ) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Pose errors against a reference pose of the same model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseError {
    /// Distance between the object origins, metres.
    pub translation_m: f64,
    /// Rotation angle between the two orientations, radians (meaningless for symmetric objects).
    pub rotation_rad: f64,
    /// ADD-S (Hinterstoisser et al. 2012): mean distance from each model point under the
    /// estimate to the model surface under the reference — fair to symmetric objects. The
    /// surface distance is the point-to-plane distance to the nearest reference sample (capped
    /// by the point distance), so the sampling density of the model does not bias it. Metres.
    pub add_s_m: f64,
}

pub fn pose_error(
    model: &ObjectModel,
    estimate: &Isometry3<f64>,
    reference: &Isometry3<f64>,
) -> Result<PoseError, GeometryError> {
    let reference_cloud = model.points_in_object.transformed(reference);
    let normals = reference_cloud
        .normals
        .as_ref()
        .ok_or(GeometryError::EmptyInput {
            what: "model normals",
        })?;
    let tree = KdTree3::new(&reference_cloud.points)?;
    let queries = strided(&model.points_in_object.points, 2000);
    let add_s = queries
        .iter()
        .map(|p| {
            let q = estimate * p;
            let nn = tree.nearest(&q);
            let plane = normals[nn.index]
                .dot(&(q - reference_cloud.points[nn.index]))
                .abs();
            plane.min(nn.distance_sq.sqrt())
        })
        .sum::<f64>()
        / queries.len() as f64;
    Ok(PoseError {
        translation_m: (estimate.translation.vector - reference.translation.vector).norm(),
        rotation_rad: estimate.rotation.angle_to(&reference.rotation),
        add_s_m: add_s,
    })
}

/// Voxel-downsamples a cloud for display or speed (re-exported convenience).
pub fn downsample(points: &[Point3<f64>], voxel_m: f64) -> Result<Vec<Point3<f64>>, GeometryError> {
    Ok(voxel_downsample(&PointCloud::new(points.to_vec()), voxel_m)?.points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::{ObjectDescription, ObjectPiece, PieceShape};
    use fmimic_shared::geometry::DepthImage;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use std::collections::BTreeMap;

    /// An L-shaped object (no symmetry) seen from a camera: points of the faces toward it.
    fn l_object() -> ObjectModel {
        let piece = |hx, hy, hz, x, z| ObjectPiece {
            shape: PieceShape::Box {
                half_extents: Vector3::new(hx, hy, hz),
            },
            object_from_piece: Isometry3::translation(x, 0.0, z),
            collides: true,
        };
        ObjectModel::from_description(&ObjectDescription {
            name: "l".into(),
            mask_id: 1,
            joint: "free".into(),
            parent: String::new(),
            pieces: vec![
                piece(0.06, 0.03, 0.01, 0.0, 0.01),
                piece(0.01, 0.03, 0.04, -0.05, 0.05),
            ],
        })
        .unwrap()
    }

    /// Model points visible from the camera origin (normal toward the camera), in the camera frame.
    fn view(model: &ObjectModel, camera_from_object: &Isometry3<f64>) -> Vec<Point3<f64>> {
        let cloud = model.points_in_object.transformed(camera_from_object);
        let normals = cloud.normals.clone().unwrap();
        cloud
            .points
            .iter()
            .zip(normals)
            .filter(|(p, n)| n.dot(&p.coords) < -1e-3)
            .map(|(p, _)| *p)
            .collect()
    }

    /// A 9 × 9 × 2.5 cm slab with a 3 × 3 × 1.5 cm block on its top near one edge: its
    /// quarter turns about z keep all but the block.
    fn slab_with_a_block() -> ObjectModel {
        let piece = |h: Vector3<f64>, at: Vector3<f64>| ObjectPiece {
            shape: PieceShape::Box { half_extents: h },
            object_from_piece: Isometry3::translation(at.x, at.y, at.z),
            collides: true,
        };
        ObjectModel::from_description(&ObjectDescription {
            name: "slab".into(),
            mask_id: 1,
            joint: "free".into(),
            parent: String::new(),
            pieces: vec![
                piece(
                    Vector3::new(0.045, 0.045, 0.0125),
                    Vector3::new(0.0, 0.0, 0.0125),
                ),
                piece(
                    Vector3::new(0.015, 0.015, 0.0075),
                    Vector3::new(0.025, 0.0, 0.0325),
                ),
            ],
        })
        .unwrap()
    }

    /// A track of `poses` on frames 0, 1, … with the points of `clouds`, fully supported
    /// (fitness 1) at an inlier RMSE of `inlier_rmse_m`.
    fn exact_track(
        poses: impl IntoIterator<Item = Isometry3<f64>>,
        clouds: &[(u64, Vec<Point3<f64>>)],
        inlier_rmse_m: f64,
    ) -> Vec<(u64, PoseEstimate)> {
        poses
            .into_iter()
            .enumerate()
            .map(|(k, camera_from_object)| {
                let e = PoseEstimate {
                    camera_from_object,
                    fitness: 1.0,
                    inlier_rmse_m,
                    observed_points: clouds[k].1.len(),
                };
                (k as u64, e)
            })
            .collect()
    }

    #[test]
    fn a_track_on_a_near_symmetric_copy_is_turned_back_when_the_views_tell() {
        let model = slab_with_a_block();
        let tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
        let near = &tracker.symmetry().near_turns;
        let quarter = near
            .iter()
            .find(|t| {
                (t.rotation.angle() - std::f64::consts::FRAC_PI_2).abs() < 1e-6
                    && t.rotation.axis().is_some_and(|a| a.z.abs() > 0.999)
            })
            .copied()
            .unwrap_or_else(|| panic!("no quarter turn: {:?}", tracker.symmetry()));
        let camera_from_world = camera_from_world();
        let truths: Vec<Isometry3<f64>> = (0..8)
            .map(|k| {
                camera_from_world
                    * Isometry3::new(
                        Vector3::new(0.004 * k as f64, 0.0, 0.0),
                        Vector3::z() * (0.3 + 0.05 * k as f64),
                    )
            })
            .collect();
        let clouds: Vec<(u64, Vec<Point3<f64>>)> = truths
            .iter()
            .enumerate()
            .map(|(k, t)| (k as u64, view(&model, t)))
            .collect();
        // A track on the quarter-turned copy of every pose: the block is seen where the copy
        // has none.
        let mut track = exact_track(truths.iter().map(|t| t * quarter), &clouds, 0.0);
        assert!(
            tracker
                .resolve_near_turns(&clouds, &Default::default(), &mut track)
                .is_some()
        );
        // Turned back, then refined on each view (ICP against the model's samples: within a
        // tenth of a millimetre of the truth).
        for ((_, e), truth) in track.iter().zip(&truths) {
            let error = pose_error(&model, &e.camera_from_object, truth).unwrap();
            assert!(
                error.translation_m < 2e-4 && error.rotation_rad < 2e-3,
                "{error:?}"
            );
        }
        // A track whose turn back lands 3 mm off in the slab's plane (a turn's centre is only as
        // good as the symmetry test's tolerance) is refined onto the views.
        let slide = Isometry3::translation(0.003, -0.002, 0.0);
        let inverse = quarter.inverse();
        let mut off = exact_track(truths.iter().map(|t| t * slide * inverse), &clouds, 0.0);
        assert!(
            tracker
                .resolve_near_turns(&clouds, &Default::default(), &mut off)
                .is_some()
        );
        for ((_, e), truth) in off.iter().zip(&truths) {
            let error = pose_error(&model, &e.camera_from_object, truth).unwrap();
            assert!(
                error.translation_m < 5e-4 && error.rotation_rad < 5e-3,
                "{error:?}"
            );
        }
        // A right track is kept.
        let mut right = exact_track(truths.iter().copied(), &clouds, 0.0);
        assert!(
            tracker
                .resolve_near_turns(&clouds, &Default::default(), &mut right)
                .is_none()
        );
        assert!(
            right
                .iter()
                .zip(&truths)
                .all(|((_, e), t)| e.camera_from_object == *t)
        );
    }

    /// A test scene's solid: a z-axis cylinder (radius, half height) or a box (half extents),
    /// about a centre in the object frame.
    enum Solid {
        Cylinder(Vector3<f64>, f64, f64),
        Box(Vector3<f64>, Vector3<f64>),
    }

    impl Solid {
        /// The nearest positive ray parameter of `origin + t · direction` on the solid.
        fn hit(&self, origin: &Point3<f64>, direction: &Vector3<f64>) -> Option<f64> {
            match self {
                Solid::Box(centre, half) => {
                    let (mut near, mut far) = (f64::NEG_INFINITY, f64::INFINITY);
                    for i in 0..3 {
                        let o = origin[i] - centre[i];
                        if direction[i].abs() < 1e-12 {
                            if o.abs() > half[i] {
                                return None;
                            }
                            continue;
                        }
                        let (a, b) = ((-half[i] - o) / direction[i], (half[i] - o) / direction[i]);
                        near = near.max(a.min(b));
                        far = far.min(a.max(b));
                    }
                    (near <= far && near > 0.0).then_some(near)
                }
                Solid::Cylinder(centre, radius, half_height) => {
                    let o = origin - centre;
                    let (d, r2) = (direction, radius * radius);
                    let within_height = |t: f64| (o.z + t * d.z).abs() <= *half_height;
                    let within_radius =
                        |t: f64| (o.x + t * d.x).powi(2) + (o.y + t * d.y).powi(2) <= r2;
                    let (a, b) = (d.x * d.x + d.y * d.y, o.x * d.x + o.y * d.y);
                    let c = o.x * o.x + o.y * o.y - r2;
                    let side = (a > 1e-12 && b * b - a * c >= 0.0)
                        .then(|| (-b - (b * b - a * c).sqrt()) / a)
                        .filter(|t| *t > 0.0 && within_height(*t));
                    let caps = [-*half_height, *half_height]
                        .into_iter()
                        .filter(|_| d.z.abs() > 1e-12)
                        .map(|z| (z - o.z) / d.z)
                        .filter(|t| *t > 0.0 && within_radius(*t));
                    side.into_iter().chain(caps).min_by(f64::total_cmp)
                }
            }
        }
    }

    /// A mug: a solid cylinder (radius 2.5 cm, 11 cm tall) with a 1 × 1.5 × 4 cm handle on its
    /// +y side, nearer its top; its near turns about z keep all but the handle.
    fn mug() -> (ObjectModel, Vec<Solid>) {
        let (body, handle) = (
            (Vector3::new(0.0, 0.0, 0.055), 0.025, 0.055),
            (
                Vector3::new(0.0, 0.0325, 0.07),
                Vector3::new(0.005, 0.0075, 0.02),
            ),
        );
        let model = ObjectModel::from_description(&ObjectDescription {
            name: "mug".into(),
            mask_id: 1,
            joint: "free".into(),
            parent: String::new(),
            pieces: vec![
                ObjectPiece {
                    shape: PieceShape::Cylinder {
                        radius: body.1,
                        half_height: body.2,
                    },
                    object_from_piece: Isometry3::translation(body.0.x, body.0.y, body.0.z),
                    collides: true,
                },
                ObjectPiece {
                    shape: PieceShape::Box {
                        half_extents: handle.1,
                    },
                    object_from_piece: Isometry3::translation(handle.0.x, handle.0.y, handle.0.z),
                    collides: true,
                },
            ],
        })
        .unwrap();
        let solids = vec![
            Solid::Cylinder(body.0, body.1, body.2),
            Solid::Box(handle.0, handle.1),
        ];
        (model, solids)
    }

    /// Ray casting of solids (object frame) standing on the floor (the world's z = 0) into a
    /// depth image: the depth per pixel, and the points (camera frame) of the pixels where a
    /// solid is nearer than the floor, with the index of the solid each lies on.
    fn render_on_floor(
        intrinsics: &fmimic_shared::geometry::PinholeIntrinsics,
        solids: &[Solid],
        camera_from_object: &Isometry3<f64>,
        camera_from_world: &Isometry3<f64>,
    ) -> (Vec<f32>, Vec<(Point3<f64>, usize)>) {
        let object_from_camera = camera_from_object.inverse();
        let world_from_camera = camera_from_world.inverse();
        let eye_in_object = object_from_camera * Point3::origin();
        let eye_in_world = world_from_camera * Point3::origin();
        let mut depth = vec![0.0f32; intrinsics.width * intrinsics.height];
        let mut points = Vec::new();
        for v in 0..intrinsics.height {
            for u in 0..intrinsics.width {
                // The ray's direction with unit depth: a hit at parameter t has depth t.
                let ray = Vector3::new(
                    (u as f64 - intrinsics.cx) / intrinsics.fx,
                    (v as f64 - intrinsics.cy) / intrinsics.fy,
                    1.0,
                );
                let in_world = world_from_camera.rotation * ray;
                let floor = (in_world.z < 0.0).then(|| -eye_in_world.z / in_world.z);
                let in_object = object_from_camera.rotation * ray;
                let object = solids
                    .iter()
                    .enumerate()
                    .filter_map(|(i, s)| s.hit(&eye_in_object, &in_object).map(|t| (t, i)))
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                let t = match (object, floor) {
                    (Some((t, i)), f) if f.is_none_or(|f| t < f) => {
                        points.push((Point3::from(ray * t), i));
                        t
                    }
                    (_, f) => f.unwrap_or(0.0),
                };
                depth[v * intrinsics.width + u] = t as f32;
            }
        }
        (depth, points)
    }

    #[test]
    fn a_part_no_view_shows_is_placed_where_the_rest_of_the_image_allows() {
        let (model, solids) = mug();
        let tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
        // The widest near turn about the axis (60°: the handle then sticks out sideways).
        let turn = tracker
            .symmetry()
            .near_turns
            .iter()
            .filter(|t| t.rotation.axis().is_some_and(|a| a.z.abs() > 0.999))
            .max_by(|a, b| a.rotation.angle().total_cmp(&b.rotation.angle()))
            .copied()
            .unwrap_or_else(|| panic!("no near turn: {:?}", tracker.symmetry()));
        assert!(turn.rotation.angle() > 1.0, "{turn:?}");
        let intrinsics =
            fmimic_shared::geometry::PinholeIntrinsics::new(400.0, 400.0, 160.0, 120.0, 320, 240)
                .unwrap();
        let camera_from_world = camera_from_world();
        // The handle faces away from the camera (+y) in every frame, turned at most 6°.
        let truths: Vec<Isometry3<f64>> = (0..6)
            .map(|k| {
                camera_from_world
                    * Isometry3::new(
                        Vector3::new(0.004 * k as f64, 0.05, 0.0),
                        Vector3::z() * (-0.1 + 0.02 * k as f64),
                    )
            })
            .collect();
        let mut clouds: Vec<(u64, Vec<Point3<f64>>)> = Vec::new();
        let mut scenes = BTreeMap::new();
        for (k, truth) in truths.iter().enumerate() {
            let (depth, points) = render_on_floor(&intrinsics, &solids, truth, &camera_from_world);
            // No view shows the handle.
            assert!(points.len() > 500 && points.iter().all(|(_, solid)| *solid == 0));
            clouds.push((k as u64, points.into_iter().map(|(p, _)| p).collect()));
            let depth = DepthImage::Metres(&depth);
            scenes.insert(k as u64, SceneDepth::new(&intrinsics, depth, 2, 1).unwrap());
        }
        // A track with the handle turned out sideways: the body's points cannot tell …
        let mut track = exact_track(truths.iter().map(|t| t * turn), &clouds, 0.0);
        let none = BTreeMap::new();
        assert!(
            tracker
                .resolve_near_turns(&clouds, &none, &mut track)
                .is_none()
        );
        // … but the camera saw the floor where the handle would stand.
        assert!(
            tracker
                .resolve_near_turns(&clouds, &scenes, &mut track)
                .is_some()
        );
        // Turned back, then refined on the body's points, which do not fix the turn about the
        // axis: every turn that keeps the handle hidden explains the views (2° off seen).
        for ((_, e), truth) in track.iter().zip(&truths) {
            let error = pose_error(&model, &e.camera_from_object, truth).unwrap();
            assert!(
                error.translation_m < 1e-3 && error.rotation_rad < 5f64.to_radians(),
                "{error:?}"
            );
        }
        // The right track is kept.
        let mut right = exact_track(truths.iter().copied(), &clouds, 0.0);
        assert!(
            tracker
                .resolve_near_turns(&clouds, &scenes, &mut right)
                .is_none()
        );
    }

    #[test]
    fn a_held_object_is_predicted_to_move_with_the_hand() {
        let model = based_box();
        let mut tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
        let camera_from_world = camera_from_world();
        let in_camera = |world: Isometry3<f64>| camera_from_world * world;
        let box0 = in_camera(Isometry3::translation(0.0, 0.0, 0.0));
        let hand0 = in_camera(Isometry3::new(
            Vector3::new(0.0, 0.0, 0.08),
            Vector3::x() * std::f64::consts::PI,
        ));
        tracker.set_holder(Some(&hand0));
        let first = tracker
            .track(&view(&model, &box0))
            .unwrap()
            .unwrap()
            .camera_from_object;
        // The hand lifts 3 cm and turns 0.2 rad about the vertical; the box goes with it.
        let motion = Isometry3::new(Vector3::new(0.0, 0.01, 0.03), Vector3::z() * 0.2);
        let moved = |pose: &Isometry3<f64>| in_camera(motion * camera_from_world.inverse() * pose);
        let (hand1, box1) = (moved(&hand0), moved(&box0));
        tracker.set_holder(Some(&hand1));
        // The first estimate (the detection, a copy of the box under its symmetry) moved as
        // the hand moved.
        let predicted = tracker.predicted().unwrap();
        let expected = moved(&first);
        assert!(
            (predicted.translation.vector - expected.translation.vector).norm() < 1e-9
                && predicted.rotation.angle_to(&expected.rotation) < 1e-9,
            "{predicted} vs {expected}"
        );
        let tracked = tracker.track(&view(&model, &box1)).unwrap().unwrap();
        let error = pose_error(&model, &tracked.camera_from_object, &box1).unwrap();
        assert!(
            error.translation_m < 1e-3 && error.rotation_rad < 0.01,
            "{error:?}"
        );
        // Let go (or a non-finite hand): constant velocity again, the last motion repeated.
        let mut nan = hand1;
        nan.translation.vector.x = f64::NAN;
        tracker.set_holder(Some(&nan));
        let coasting = tracker.predicted().unwrap();
        assert!((coasting.translation.vector - box1.translation.vector).norm() > 0.02);
    }

    #[test]
    fn a_free_body_nothing_holds_is_not_re_detected_tipped_over() {
        let model = l_object();
        let camera_from_world = camera_from_world();
        let up = camera_from_world.rotation * Vector3::z();
        let upright = camera_from_world * Isometry3::translation(0.0, 0.0, 0.0);
        // The next view is of the L upside down and 5 cm on: the gate fails, and a re-detection
        // finds it there.
        let tipped = camera_from_world
            * Isometry3::new(
                Vector3::new(0.05, 0.0, 0.08),
                Vector3::x() * std::f64::consts::PI,
            );
        let tilt =
            |e: &PoseEstimate| (e.camera_from_object.rotation.inverse() * up).angle(&Vector3::z());
        for free in [true, false] {
            let mut tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
            tracker.set_free_body(free);
            tracker.set_up_in_camera(&up);
            tracker.track(&view(&model, &upright)).unwrap().unwrap();
            let e = tracker.track(&view(&model, &tipped)).unwrap();
            assert_eq!(tracker.detections(), 2, "free {free}");
            if free {
                // Rejected: whatever ICP kept, nothing tipped, and the last pose stays upright.
                assert!(e.is_none_or(|e| tilt(&e) < MAX_UNHELD_TILT_RAD), "{e:?}");
                assert!(tilt(tracker.last().unwrap()) < MAX_UNHELD_TILT_RAD);
            } else {
                // A jointed part (a door swung open) may be found turned.
                let error = pose_error(&model, &e.unwrap().camera_from_object, &tipped).unwrap();
                assert!(error.translation_m < 0.005, "{error:?}");
            }
        }
    }

    #[test]
    fn a_held_free_body_is_not_re_detected_when_its_view_fails_the_gate() {
        let model = based_box();
        let camera_from_world = camera_from_world();
        let in_camera = |world: Isometry3<f64>| camera_from_world * world;
        let box0 = in_camera(Isometry3::identity());
        let hand = in_camera(Isometry3::new(
            Vector3::new(0.0, 0.0, 0.08),
            Vector3::x() * std::f64::consts::PI,
        ));
        // The box's own view and, twice as many points, two more boxes 15 and 30 cm off: most of
        // the view is off the model, so the tracking gate fails.
        let mut cluttered = view(&model, &box0);
        for k in [1.0, 2.0] {
            cluttered.extend(view(
                &model,
                &in_camera(Isometry3::translation(0.15 * k, 0.0, 0.0)),
            ));
        }
        for free in [true, false] {
            let mut tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
            tracker.set_free_body(free);
            tracker.set_holder(Some(&hand));
            tracker.track(&view(&model, &box0)).unwrap().unwrap();
            assert_eq!(tracker.detections(), 1);
            tracker.set_holder(Some(&hand));
            let e = tracker.track(&cluttered).unwrap().unwrap();
            if free {
                // The hand's prediction, refined on the box's own points, stands.
                assert_eq!(tracker.detections(), 1);
                let error = pose_error(&model, &e.camera_from_object, &box0).unwrap();
                assert!(error.translation_m < 1e-3, "{error:?}");
            } else {
                // A jointed part may be detected afresh.
                assert_eq!(tracker.detections(), 2);
            }
        }
    }

    #[test]
    fn initialises_from_one_view_and_tracks_a_motion() {
        let model = l_object();
        let mut tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
        let mut truth = Isometry3::from_parts(
            Translation3::new(0.05, -0.03, 0.6),
            UnitQuaternion::from_euler_angles(2.2, 0.4, -0.9),
        );
        let first = tracker.initialize(&view(&model, &truth)).unwrap();
        let e = pose_error(&model, &first.camera_from_object, &truth).unwrap();
        assert!(e.translation_m < 0.003 && e.rotation_rad < 0.03, "{e:?}");
        let step = Isometry3::new(
            Vector3::new(0.004, 0.002, -0.003),
            Vector3::new(0.02, -0.01, 0.03),
        );
        for _ in 0..10 {
            truth = step * truth;
            let est = tracker.track(&view(&model, &truth)).unwrap().unwrap();
            let e = pose_error(&model, &est.camera_from_object, &truth).unwrap();
            assert!(e.translation_m < 0.002 && e.rotation_rad < 0.02, "{e:?}");
        }
    }

    #[test]
    fn a_pressed_cap_that_would_hold_the_fingertips_is_moved_out_of_the_hand() {
        // A 30 × 30 × 20 mm cap on a slide joint (as in press_button unseen), seen obliquely.
        let cap = ObjectModel::from_description(&ObjectDescription {
            name: "button".into(),
            mask_id: 1,
            joint: "slide".into(),
            parent: String::new(),
            pieces: vec![ObjectPiece {
                shape: PieceShape::Box {
                    half_extents: Vector3::new(0.015, 0.015, 0.01),
                },
                object_from_piece: Isometry3::translation(0.0, 0.0, 0.01),
                collides: true,
            }],
        })
        .unwrap();
        let tracker = ObjectTracker::new(cap.clone(), TrackerParams::default()).unwrap();
        let rest = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.5),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI - 0.7, 0.0, 0.5),
        );
        let pressed = rest * Isometry3::translation(0.0, 0.0, -0.012);
        // Frames 0–3 at rest, 4–7 pressed 12 mm into the base: the fingers hide the top, the
        // base all but the top 8 mm of the sides.
        let truth: Vec<Isometry3<f64>> =
            (0..8).map(|k| if k < 4 { rest } else { pressed }).collect();
        let clouds: Vec<(u64, Vec<Point3<f64>>)> = truth
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let points = view(&cap, t);
                if k < 4 {
                    return (k as u64, points);
                }
                let strip = points
                    .into_iter()
                    .filter(|p| {
                        let z = (t.inverse() * p).z;
                        (0.012..0.0195).contains(&z)
                    })
                    .collect();
                (k as u64, strip)
            })
            .collect();
        // A 20 × 20 × 15 mm fingertip on the pressed top: its top face and two sides.
        let mut fingertip = Vec::new();
        for i in 0..=10 {
            for j in 0..=10 {
                let (a, b) = (-0.01 + 0.002 * i as f64, 0.02 + 0.0015 * j as f64);
                fingertip.push(Point3::new(a, -0.01 + 0.002 * j as f64, 0.035));
                fingertip.push(Point3::new(0.01, a, b));
                fingertip.push(Point3::new(-0.01, a, b));
            }
        }
        let hand: BTreeMap<u64, Vec<Point3<f64>>> = (4..8)
            .map(|k| (k, fingertip.iter().map(|p| pressed * p).collect()))
            .collect();
        // Frame 6 tracked at rest: its strip fits the bottom of the sides there.
        let poses = truth
            .iter()
            .enumerate()
            .map(|(k, t)| if k == 6 { rest } else { *t });
        let track = exact_track(poses, &clouds, 0.001);
        let error_at_6 = |track: &[(u64, PoseEstimate)]| {
            pose_error(&cap, &track[6].1.camera_from_object, &pressed)
                .unwrap()
                .translation_m
        };
        let mut blind = track.clone();
        tracker.hold_orientation(&clouds, &BTreeMap::new(), &mut blind, |_| {
            Isometry3::identity()
        });
        assert!(
            error_at_6(&blind) > 0.01,
            "the view alone tells: {}",
            error_at_6(&blind)
        );
        let mut seen = track;
        tracker.hold_orientation(&clouds, &hand, &mut seen, |_| Isometry3::identity());
        assert!(error_at_6(&seen) < 0.001, "{}", error_at_6(&seen));
        for ((frame, e), t) in seen.iter().zip(&truth) {
            let error = pose_error(&cap, &e.camera_from_object, t).unwrap();
            assert!(error.translation_m < 0.001, "frame {frame}: {error:?}");
        }
    }

    #[test]
    fn a_part_that_cannot_turn_keeps_the_orientation_most_frames_agree_on() {
        let model = l_object();
        let tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
        let world_from_object = |k: usize| {
            Isometry3::from_parts(
                Translation3::new(0.003 * k as f64, 0.0, -0.002 * k as f64),
                UnitQuaternion::from_euler_angles(0.3, -0.2, 0.8),
            )
        };
        // The camera turns 2° a frame about its own y axis: in the camera the part turns; in
        // the world it does not.
        let world_from_camera = |frame: u64| {
            Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 0.6),
                UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.035 * frame as f64, 0.0),
            )
        };
        let truth: Vec<Isometry3<f64>> = (0..12)
            .map(|k| world_from_camera(k as u64).inverse() * world_from_object(k))
            .collect();
        let clouds: Vec<(u64, Vec<Point3<f64>>)> = truth
            .iter()
            .enumerate()
            .map(|(k, t)| (k as u64, view(&model, t)))
            .collect();
        // Frames 3 and 8 tracked turned 90° on their side and 8 mm off, the rest 1° off.
        let slight = Isometry3::rotation(Vector3::new(0.0, 0.0, 1f64.to_radians()));
        let wrong = Isometry3::new(
            Vector3::new(0.008, 0.0, 0.0),
            Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
        );
        let estimate = |pose: Isometry3<f64>| PoseEstimate {
            camera_from_object: pose,
            fitness: 0.9,
            inlier_rmse_m: 0.001,
            observed_points: 100,
        };
        let mut track: Vec<(u64, PoseEstimate)> = truth
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let off = if k == 3 || k == 8 { wrong } else { slight };
                (k as u64, estimate(t * off))
            })
            .collect();
        let held = tracker
            .hold_orientation(&clouds, &BTreeMap::new(), &mut track, world_from_camera)
            .unwrap();
        assert!(
            held.angle_to(&world_from_object(0).rotation) < 0.02,
            "{held:?}"
        );
        for ((frame, e), t) in track.iter().zip(&truth) {
            let error = pose_error(&model, &e.camera_from_object, t).unwrap();
            assert!(
                error.translation_m < 0.001 && error.rotation_rad < 0.02,
                "frame {frame}: {error:?}"
            );
        }
        // Without a majority on one orientation nothing changes.
        let mut split: Vec<(u64, PoseEstimate)> = truth
            .iter()
            .enumerate()
            .map(|(k, t)| (k as u64, estimate(if k % 2 == 0 { *t } else { t * wrong })))
            .collect();
        let before = split.clone();
        assert_eq!(
            tracker.hold_orientation(&clouds, &BTreeMap::new(), &mut split, world_from_camera),
            None
        );
        assert_eq!(split, before);
    }

    #[test]
    fn a_fixed_part_keeps_the_position_most_frames_agree_on() {
        let model = l_object();
        let tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
        let world_from_object = Isometry3::from_parts(
            Translation3::new(0.02, -0.01, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.8),
        );
        let world_from_camera = |frame: u64| {
            Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 0.6),
                UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.035 * frame as f64, 0.0),
            )
        };
        let truth: Vec<Isometry3<f64>> = (0..11)
            .map(|k| world_from_camera(k as u64).inverse() * world_from_object)
            .collect();
        // Four frames slid 10 to 40 mm, their views too poor to refit (none at all); the rest
        // within 0.5 mm.
        let slid = [(2usize, 0.01), (5, 0.04), (6, -0.02), (9, 0.03)];
        let clouds: Vec<(u64, Vec<Point3<f64>>)> = truth
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let points = if slid.iter().any(|(s, _)| *s == k) {
                    Vec::new()
                } else {
                    view(&model, t)
                };
                (k as u64, points)
            })
            .collect();
        let mut track: Vec<(u64, PoseEstimate)> = truth
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let off = slid
                    .iter()
                    .find(|(s, _)| *s == k)
                    .map_or(0.0005, |(_, d)| *d);
                let pose = Isometry3::translation(off, 0.0, 0.0) * t;
                (
                    k as u64,
                    PoseEstimate {
                        camera_from_object: pose,
                        fitness: 0.9,
                        inlier_rmse_m: 0.001,
                        observed_points: 100,
                    },
                )
            })
            .collect();
        let mut turned_only = track.clone();
        tracker.hold_orientation(
            &clouds,
            &BTreeMap::new(),
            &mut turned_only,
            world_from_camera,
        );
        let error = |e: &PoseEstimate, t| pose_error(&model, &e.camera_from_object, t).unwrap();
        assert!(error(&turned_only[5].1, &truth[5]).translation_m > 0.03);
        let held = tracker
            .hold_pose(&clouds, &BTreeMap::new(), &mut track, world_from_camera)
            .unwrap();
        assert!(
            (held.translation.vector - world_from_object.translation.vector).norm() < 0.001,
            "{held:?}"
        );
        for ((frame, e), t) in track.iter().zip(&truth) {
            let error = error(e, t);
            assert!(
                error.translation_m < 0.001 && error.rotation_rad < 0.01,
                "frame {frame}: {error:?}"
            );
        }
    }

    #[test]
    fn too_few_points_is_reported() {
        let mut tracker = ObjectTracker::new(l_object(), TrackerParams::default()).unwrap();
        assert!(matches!(
            tracker.initialize(&[Point3::origin(); 3]),
            Err(GeometryError::TooFewPoints { .. })
        ));
        assert_eq!(tracker.track(&[Point3::origin(); 3]).unwrap(), None);
    }

    /// A 4 × 6 × 10 cm box with its origin at the middle of its base: symmetric under its
    /// three half turns, and a turned-over copy moves the origin by 10 cm.
    fn based_box() -> ObjectModel {
        ObjectModel::from_description(&ObjectDescription {
            name: "box".into(),
            mask_id: 1,
            joint: "free".into(),
            parent: String::new(),
            pieces: vec![ObjectPiece {
                shape: PieceShape::Box {
                    half_extents: Vector3::new(0.02, 0.03, 0.05),
                },
                object_from_piece: Isometry3::translation(0.0, 0.0, 0.05),
                collides: true,
            }],
        })
        .unwrap()
    }

    /// A camera 0.75 m from the scene looking down at about 40° (optical frame: z forward,
    /// y down).
    fn camera_from_world() -> Isometry3<f64> {
        let eye = Point3::new(0.0, -0.55, 0.5);
        let forward = (Point3::new(0.0, 0.0, 0.05) - eye).normalize();
        let x = forward.cross(&Vector3::z()).normalize();
        let y = forward.cross(&x);
        let rotation =
            nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
                x, y, forward,
            ]));
        Isometry3::from_parts(eye.into(), UnitQuaternion::from_rotation_matrix(&rotation)).inverse()
    }

    #[test]
    fn a_first_detection_is_upright_and_a_re_detection_keeps_the_copy_nearest_the_last_pose() {
        let model = based_box();
        let camera_from_world = camera_from_world();
        let up = camera_from_world.rotation * Vector3::z();
        let mut tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
        assert_eq!(tracker.symmetry().discrete.len(), 4);
        tracker.set_up_in_camera(&up);
        let truth =
            camera_from_world * Isometry3::new(Vector3::new(0.02, 0.05, 0.0), Vector3::z() * 0.4);
        let first = tracker.track(&view(&model, &truth)).unwrap().unwrap();
        // Upright (z up), so the origin is the true one, not 10 cm above it.
        let tilt = (first.camera_from_object.rotation * Vector3::z()).angle(&up);
        let raw_mm =
            (first.camera_from_object.translation.vector - truth.translation.vector).norm() * 1e3;
        assert!(
            tilt.to_degrees() < 2.0 && raw_mm < 3.0,
            "tilt {tilt} rad, origin {raw_mm} mm"
        );

        // Re-detections from a last pose near each copy in turn: the one kept is the copy of
        // the detection nearest the last pose (within the 4° the last pose is off by).
        let symmetry = tracker.symmetry().clone();
        let moved =
            camera_from_world * Isometry3::new(Vector3::new(-0.1, 0.12, 0.0), Vector3::z() * 0.9);
        let points = view(&model, &moved);
        for s in &symmetry.discrete {
            let last = symmetry.copy(&moved, s)
                * Isometry3::new(
                    Vector3::new(0.002, 0.0, -0.001),
                    Vector3::new(0.04, 0.05, 0.0),
                );
            tracker.last = Some(PoseEstimate {
                camera_from_object: last,
                ..first
            });
            let detected = tracker.initialize(&points).unwrap();
            let e = symmetry.pose_error(&detected.camera_from_object, &moved);
            assert!(e.translation_m < 0.003 && e.rotation_rad < 0.03, "{e:?}");
            let angle = detected
                .camera_from_object
                .rotation
                .angle_to(&last.rotation);
            assert!(
                angle.to_degrees() < 5.0,
                "{angle} rad from the last pose (copy {s:?})"
            );
        }
    }

    #[test]
    fn a_bad_up_direction_is_ignored() {
        let mut tracker = ObjectTracker::new(based_box(), TrackerParams::default()).unwrap();
        tracker.set_up_in_camera(&Vector3::new(f64::NAN, 0.0, 1.0));
        assert!(tracker.up_in_camera.is_none());
        tracker.set_up_in_camera(&Vector3::zeros());
        assert!(tracker.up_in_camera.is_none());
        tracker.set_up_in_camera(&Vector3::new(0.0, -2.0, 0.0));
        assert!((tracker.up_in_camera.unwrap().y + 1.0).abs() < 1e-12);
    }

    /// Boxes as (centre, half extents) in the object frame.
    type Boxes = Vec<(Vector3<f64>, Vector3<f64>)>;

    /// A microwave-like body (the sim's `_hinged` build: 34 × 24 × 19 cm, 1 cm walls, open
    /// front with a control panel over its right 28 %), origin at the middle of its base front
    /// edge, front facing +x. Its door is a separate object.
    fn thin_walled_cabinet() -> (ObjectModel, Boxes) {
        let (w, d, h, t) = (0.34, 0.24, 0.19, 0.01);
        let pw = w * 0.28;
        let boxes = [
            (
                Vector3::new(-d / 2.0, 0.0, t / 2.0),
                Vector3::new(d / 2.0, w / 2.0, t / 2.0),
            ),
            (
                Vector3::new(-d / 2.0, 0.0, h - t / 2.0),
                Vector3::new(d / 2.0, w / 2.0, t / 2.0),
            ),
            (
                Vector3::new(-d / 2.0, w / 2.0 - t / 2.0, h / 2.0),
                Vector3::new(d / 2.0, t / 2.0, h / 2.0),
            ),
            (
                Vector3::new(-d / 2.0, -(w / 2.0 - t / 2.0), h / 2.0),
                Vector3::new(d / 2.0, t / 2.0, h / 2.0),
            ),
            (
                Vector3::new(-d + t / 2.0, 0.0, h / 2.0),
                Vector3::new(t / 2.0, w / 2.0, h / 2.0),
            ),
            (
                Vector3::new(0.006, -(w / 2.0 - pw / 2.0), h / 2.0),
                Vector3::new(0.006, pw / 2.0, h / 2.0),
            ),
        ];
        let model = model_of_boxes("cabinet", &boxes);
        // The closed door over the rest of the front (an occluder of the open face).
        let door_w = w - pw;
        let door = vec![(
            Vector3::new(0.007, w / 2.0 - door_w / 2.0, h / 2.0),
            Vector3::new(0.006, door_w / 2.0 - 0.002, h / 2.0 - 0.002),
        )];
        (model, door)
    }

    /// What a depth camera at the origin sees of `model` at `camera_from_object`, with boxes
    /// (object frame) in front of it hiding it: per viewing-ray bin (about 2 mm at 0.7 m), the
    /// nearest surface point, kept when it is the model's.
    fn rendered_view(
        model: &ObjectModel,
        occluders: &[(Vector3<f64>, Vector3<f64>)],
        camera_from_object: &Isometry3<f64>,
    ) -> Vec<Point3<f64>> {
        use std::collections::HashMap;
        const BIN: f64 = 0.003;
        let key = |p: &Point3<f64>| {
            (
                (p.x / p.z / BIN).floor() as i64,
                (p.y / p.z / BIN).floor() as i64,
            )
        };
        // Per ray bin: the nearest depth, and the point when it is the model's.
        type Nearest = HashMap<(i64, i64), (f64, Option<Point3<f64>>)>;
        let mut nearest: Nearest = HashMap::new();
        let mut put = |p: Point3<f64>, own: bool| {
            let e = nearest.entry(key(&p)).or_insert((f64::INFINITY, None));
            if p.z < e.0 {
                *e = (p.z, own.then_some(p));
            }
        };
        for p in &model.points_in_object.points {
            put(camera_from_object * p, true);
        }
        // The occluders' faces, sampled every 2 mm.
        for (c, half) in occluders {
            let n = |h: f64| ((2.0 * h / 0.002).ceil() as usize).max(1);
            let (nx, ny, nz) = (n(half.x), n(half.y), n(half.z));
            for i in 0..=nx {
                for j in 0..=ny {
                    for k in 0..=nz {
                        if i != 0 && i != nx && j != 0 && j != ny && k != 0 && k != nz {
                            continue;
                        }
                        let q = c + Vector3::new(
                            -half.x + 2.0 * half.x * i as f64 / nx as f64,
                            -half.y + 2.0 * half.y * j as f64 / ny as f64,
                            -half.z + 2.0 * half.z * k as f64 / nz as f64,
                        );
                        put(camera_from_object * Point3::from(q), false);
                    }
                }
            }
        }
        nearest.into_values().filter_map(|(_, p)| p).collect()
    }

    #[test]
    fn a_thin_walled_cabinet_is_detected_the_right_way_round() {
        // The cabinet with its door closed, facing the camera of `camera_from_world` at a few
        // yaws: turned about its vertical (open face to the back) or over about its width
        // axis, it fits the view within a few millimetres too; the first detection must find
        // the true pose (seen from the front, the walls are thinner than the voxel).
        let (model, door) = thin_walled_cabinet();
        assert!(
            ObjectTracker::new(model.clone(), TrackerParams::default())
                .unwrap()
                .symmetry()
                .is_asymmetric()
        );
        assert_first_detections_right(
            &model,
            &door,
            Vector3::new(0.03, 0.12, 0.0),
            &[-0.4, 0.0, 0.35],
        );
    }

    /// The first detection of `model` at `at` (world) facing the camera of `camera_from_world`
    /// from each yaw (its +x turned towards the camera, then by the yaw), the world's up known,
    /// seen through `occluders` (boxes in the object frame): within 5 mm and 2°.
    fn assert_first_detections_right(
        model: &ObjectModel,
        occluders: &[(Vector3<f64>, Vector3<f64>)],
        at: Vector3<f64>,
        yaws: &[f64],
    ) {
        let camera_from_world = camera_from_world();
        let up = camera_from_world.rotation * Vector3::z();
        for &yaw in yaws {
            let truth = camera_from_world
                * Isometry3::new(at, Vector3::z() * (-std::f64::consts::FRAC_PI_2 + yaw));
            let points = rendered_view(model, occluders, &truth);
            let mut tracker = ObjectTracker::new(model.clone(), TrackerParams::default()).unwrap();
            tracker.set_up_in_camera(&up);
            let detected = tracker.track(&points).unwrap().unwrap();
            let e = pose_error(model, &detected.camera_from_object, &truth).unwrap();
            assert!(
                e.translation_m < 0.005 && e.rotation_rad.to_degrees() < 2.0,
                "yaw {yaw}: {e:?}"
            );
        }
    }

    /// Boxes as one object model, each a collision piece.
    fn model_of_boxes(name: &str, boxes: &[(Vector3<f64>, Vector3<f64>)]) -> ObjectModel {
        ObjectModel::from_description(&ObjectDescription {
            name: name.into(),
            mask_id: 1,
            joint: "fixed".into(),
            parent: String::new(),
            pieces: boxes
                .iter()
                .map(|(c, half)| ObjectPiece {
                    shape: PieceShape::Box {
                        half_extents: *half,
                    },
                    object_from_piece: Isometry3::translation(c.x, c.y, c.z),
                    collides: true,
                })
                .collect(),
        })
        .unwrap()
    }

    /// The sim's seen drawer (`open_drawer`: an open box behind a 24 × 11 cm front, a bar
    /// handle on standoffs 1.5 cm below the front's top edge), origin at the middle of its base
    /// front edge, front facing +x; and its cabinet's bottom, sides and back (no top), which
    /// hide all of the closed drawer but its front, its handle and the top of its walls.
    fn drawer_in_cabinet() -> (ObjectModel, Boxes) {
        let (d, w, h, t, standoff, ht) = (0.2, 0.24, 0.12, 0.01, 0.04, 0.006);
        let (iw, dh, depth) = (w / 2.0 - t - 0.004, h - t - 0.02, d - 0.03);
        let (hz, hx) = (h - t - 0.015, 0.012 + standoff);
        let v = Vector3::new;
        let mut drawer = vec![
            (
                v(0.006, 0.0, (h - t) / 2.0),
                v(0.006, w / 2.0 - 0.002, (h - t) / 2.0 - 0.001),
            ),
            (v(-depth / 2.0, 0.0, 0.004), v(depth / 2.0, iw, 0.004)),
            (v(-depth, 0.0, dh / 2.0), v(0.004, iw, dh / 2.0)),
            (v(hx, 0.0, hz), v(ht, 0.055, ht)),
        ];
        let mut cabinet = vec![
            (v(-d / 2.0, 0.0, -t / 2.0), v(d / 2.0, w / 2.0, t / 2.0)),
            (
                v(-d + t / 2.0, 0.0, h / 2.0 - t),
                v(t / 2.0, w / 2.0, h / 2.0),
            ),
        ];
        for side in [-1.0, 1.0] {
            drawer.push((
                v(-depth / 2.0, side * (iw - 0.004), dh / 2.0),
                v(depth / 2.0, 0.004, dh / 2.0),
            ));
            drawer.push((
                v((0.012 + hx) / 2.0, side * 0.05, hz),
                v((hx - 0.012) / 2.0, 0.005, 0.005),
            ));
            cabinet.push((
                v(-d / 2.0, side * (w / 2.0 - t / 2.0), h / 2.0 - t),
                v(d / 2.0, t / 2.0, h / 2.0),
            ));
        }
        (model_of_boxes("drawer", &drawer), cabinet)
    }

    #[test]
    fn a_closed_drawer_is_detected_the_right_way_up() {
        // Turned upside down about the normal of its front, the closed drawer fits most of the
        // view (the front, the top of its walls), but its bottom would then stand where the
        // camera sees into the drawer. The first detection must find the true pose. (In the
        // sim's open_drawer seen demo at seed 1, registration proposed only the upside-down
        // pose, which `tests/grounding_sim.rs` covers; these views find the truth directly.)
        let (model, cabinet) = drawer_in_cabinet();
        assert_first_detections_right(
            &model,
            &cabinet,
            Vector3::new(-0.01, 0.1, 0.01),
            &[-0.35, 0.0, 0.17],
        );
    }
}
