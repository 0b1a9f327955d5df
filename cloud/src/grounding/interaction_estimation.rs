//! Interaction estimation (paper: "Interaction estimation"): the gripper pose track ξ_G, from
//! hand keypoints by the paper's construction or from a recorded gripper pose, in the camera
//! frame. Object pose tracks ξ_O are in `object_pose_tracking`.

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, SymmetricEigen, Translation3, UnitQuaternion, Vector3,
};
use thiserror::Error;

use crate::ingest::{Frame, HAND_KEYPOINTS};

/// MediaPipe indices of the thumb (CMC..TIP) and index finger (MCP..TIP) joints, and the wrist.
const THUMB: [usize; 4] = [1, 2, 3, 4];
const INDEX: [usize; 4] = [5, 6, 7, 8];
const THUMB_TIP: usize = 4;
const INDEX_TIP: usize = 8;
const WRIST: usize = 0;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum HandPoseError {
    #[error("hand keypoints: {found} given, {expected} expected")]
    WrongCount { found: usize, expected: usize },
    #[error("hand keypoint {index} is not finite")]
    NonFinite { index: usize },
    #[error("hand keypoints are degenerate: {reason}")]
    Degenerate { reason: &'static str },
}

/// The gripper pose of a hand, in the keypoints' frame (paper, Fig. "hand pose"): the grasp
/// point is the midpoint of the thumb and index tips; X is perpendicular to the plane of all
/// thumb and index points; Y points from the grasp point toward the index tip; Z = X × Y.
///
/// The plane normal's sign is free; it is chosen so that Z points from the wrist toward the
/// grasp point (the approach direction, as the gripper's TCP frame has it).
pub fn gripper_pose_from_hand(keypoints: &[Point3<f64>]) -> Result<Isometry3<f64>, HandPoseError> {
    if keypoints.len() != HAND_KEYPOINTS {
        return Err(HandPoseError::WrongCount {
            found: keypoints.len(),
            expected: HAND_KEYPOINTS,
        });
    }
    if let Some(index) = keypoints
        .iter()
        .position(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(HandPoseError::NonFinite { index });
    }
    let finger_points: Vec<Point3<f64>> =
        THUMB.iter().chain(&INDEX).map(|&i| keypoints[i]).collect();
    let mean = finger_points
        .iter()
        .fold(Vector3::zeros(), |a, p| a + p.coords)
        / finger_points.len() as f64;
    let covariance = finger_points.iter().fold(Matrix3::zeros(), |a, p| {
        let d = p.coords - mean;
        a + d * d.transpose()
    });
    let eigen = SymmetricEigen::new(covariance);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let (smallest, middle) = (eigen.eigenvalues[order[0]], eigen.eigenvalues[order[1]]);
    if middle <= 1e-12 || smallest > 0.5 * middle {
        return Err(HandPoseError::Degenerate {
            reason: "thumb and index points do not span a plane",
        });
    }
    let mut x = eigen.eigenvectors.column(order[0]).into_owned();
    let grasp = nalgebra::center(&keypoints[THUMB_TIP], &keypoints[INDEX_TIP]);
    let to_index = keypoints[INDEX_TIP] - grasp;
    // Y toward the index tip, made exactly perpendicular to X.
    let y = to_index - x * x.dot(&to_index);
    if y.norm() < 1e-6 {
        return Err(HandPoseError::Degenerate {
            reason: "thumb and index tips coincide",
        });
    }
    let y = y.normalize();
    if x.cross(&y).dot(&(grasp - keypoints[WRIST])) < 0.0 {
        x = -x;
    }
    let z = x.cross(&y);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Ok(Isometry3::from_parts(
        Translation3::from(grasp.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// Where a frame's gripper pose came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GripperSource {
    /// The recorded gripper pose channel (robot demos).
    GripperChannel,
    /// The hand keypoints, by [`gripper_pose_from_hand`].
    HandKeypoints,
}

/// The gripper pose of one frame in the camera frame, if the frame has one.
pub fn gripper_in_camera(
    frame: &Frame,
) -> Result<Option<(Isometry3<f64>, GripperSource)>, HandPoseError> {
    if let Some(pose) = frame.camera_from_gripper {
        return Ok(Some((pose, GripperSource::GripperChannel)));
    }
    match &frame.hand_keypoints_in_camera {
        Some(k) => Ok(Some((
            gripper_pose_from_hand(k)?,
            GripperSource::HandKeypoints,
        ))),
        None => Ok(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand whose thumb and index lie in the gripper's y–z plane around `camera_from_gripper`.
    fn hand(camera_from_gripper: &Isometry3<f64>, width: f64) -> Vec<Point3<f64>> {
        let mut k = vec![Point3::new(0.0, 0.0, -0.12); HAND_KEYPOINTS];
        for (j, &i) in INDEX.iter().enumerate() {
            let s = j as f64 / 3.0;
            k[i] = Point3::new(0.0, width / 2.0 + 0.02 * (1.0 - s), -0.08 * (1.0 - s));
        }
        for (j, &i) in THUMB.iter().enumerate() {
            let s = j as f64 / 3.0;
            k[i] = Point3::new(0.0, -width / 2.0 - 0.03 * (1.0 - s), -0.06 * (1.0 - s));
        }
        for (i, p) in k.iter_mut().enumerate().skip(9) {
            *p = Point3::new(0.01 * (i % 3) as f64, 0.03, -0.09);
        }
        k.iter().map(|p| camera_from_gripper * p).collect()
    }

    #[test]
    fn recovers_the_gripper_frame_of_a_hand() {
        let truth = Isometry3::new(Vector3::new(0.1, -0.05, 0.7), Vector3::new(0.4, -1.2, 0.3));
        let pose = gripper_pose_from_hand(&hand(&truth, 0.05)).unwrap();
        assert!((pose.translation.vector - truth.translation.vector).norm() < 1e-12);
        assert!(
            pose.rotation.angle_to(&truth.rotation) < 1e-9,
            "{}",
            pose.rotation.angle_to(&truth.rotation)
        );
    }

    #[test]
    fn degenerate_hands_are_errors() {
        let truth = Isometry3::identity();
        let mut k = hand(&truth, 0.05);
        assert!(matches!(
            gripper_pose_from_hand(&k[..20]),
            Err(HandPoseError::WrongCount { .. })
        ));
        k[3].x = f64::NAN;
        assert_eq!(
            gripper_pose_from_hand(&k),
            Err(HandPoseError::NonFinite { index: 3 })
        );
        // All finger points on one line: no plane.
        let line: Vec<Point3<f64>> = (0..HAND_KEYPOINTS)
            .map(|i| Point3::new(0.0, 0.01 * i as f64, 0.0))
            .collect();
        assert!(matches!(
            gripper_pose_from_hand(&line),
            Err(HandPoseError::Degenerate { .. })
        ));
    }
}
