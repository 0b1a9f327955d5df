//! Geometry kernels: one file per kernel, each with tests against known answers beside it.
//!
//! Points are `nalgebra::Point3<f64>` in metres; transforms are `Isometry3<f64>` named
//! `b_from_a` (`p_b = b_from_a * p_a`). Every kernel checks its input and returns
//! [`GeometryError`] values; none panics on bad input.

mod error;
mod kdtree;
mod point_cloud;

pub use error::{GeometryError, GeometryResult};
pub use kdtree::{KdTree3, Neighbour};
pub use point_cloud::{PointCloud, centroid, check_points};

// Keypoint-transfer, trajectory and camera kernels (Otsu, best buddies, CPD, SQUISH-E,
// depth projection, SE(3) helpers).
mod best_buddies;
mod cpd;
mod cpd_deformable;
mod cpd_rigid;
mod depth_projection;
mod otsu;
mod se3;
mod squish_e;

pub use best_buddies::{
    BestBuddiesConfig, BuddyPair, FeatureDistance, best_buddies, mutual_nearest_neighbours,
};
pub use cpd::{CpdConfig, CpdRegistration, matrix_from_points, points_from_matrix};
pub use cpd_deformable::{CpdDeformableConfig, CpdDeformableResult, cpd_deformable};
pub use cpd_rigid::{CpdRigidConfig, CpdRigidResult, cpd_rigid};
pub use depth_projection::{
    BackProjectionOptions, DepthImage, DepthPoints, InstanceMask, PinholeIntrinsics,
    back_project_depth,
};
pub use otsu::{OtsuConfig, OtsuSplit, otsu};
pub use se3::{
    QUATERNION_NORM_TOLERANCE, average_poses, check_pose, check_poses, exp_se3, interpolate,
    interpolate_screw, log_se3, rotation_angle, slerp, to_parry, translation_distance,
};
pub use squish_e::{SquishEConfig, StampedPose, max_sed_error, pose_sed, squish_e};

// Registration and segmentation kernels.
mod euclidean_clustering;
mod fpfh;
mod global_registration;
mod icp;
mod icp_point_to_plane;
mod icp_point_to_point;
mod kabsch;
mod mesh_sampling;
mod normals;
mod parallel;
mod ransac;
mod table_plane;
mod voxel_downsample;

pub use euclidean_clustering::{ClusteringParams, euclidean_clusters};
pub use fpfh::{FPFH_DIM, FpfhFeature, FpfhParams, compute_fpfh};
pub use global_registration::{
    FeatureMatcher, GlobalRegistrationParams, GlobalRegistrationResult, RegisterParams,
    RegisterResult, global_registration, match_features, prepare_features, register,
};
pub use icp::{
    IcpConvergence, IcpParams, IcpResult, RegistrationTarget, RobustKernel, UnseenTurns,
    evaluate_registration,
};
pub use icp_point_to_plane::{icp_point_to_plane, icp_point_to_plane_translation};
pub use icp_point_to_point::icp_point_to_point;
pub use kabsch::{SimilarityFit, fit_rigid, fit_similarity};
pub use mesh_sampling::{TriangleMesh, add_gaussian_noise, random_isometry};
pub use normals::{
    NeighbourSearch, NormalEstimate, NormalOrientation, NormalParams, estimate_normals,
};
pub use ransac::{
    Plane, PlaneFit, PlaneProblem, RansacOutcome, RansacParams, RansacProblem, RigidFit,
    RigidProblem, fit_plane_ransac, fit_rigid_ransac, ransac,
};
pub use table_plane::{TablePlane, TablePlaneParams, segment_table_plane};
pub use voxel_downsample::voxel_downsample;
