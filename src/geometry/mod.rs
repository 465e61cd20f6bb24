//! Rigid poses, point clouds with explicit frames, and the point-set algorithms every other module
//! builds on.
//!
//! **Owns:** the [`Pose`] and [`PointCloud`] types, SO(3) sampling and axis-angle conversion, the
//! paper's pose distances, farthest-point and voxel down-sampling, normal estimation, the kd-tree
//! adapter over `kiddo`, and the PLY reader/writer for clouds and meshes.
//!
//! **Must not touch:** physics, rendering, files other than the PLY it is asked to read or write,
//! and any global or OS-seeded randomness (every randomized function takes an RNG).
//!
//! **Main types:** [`Pose`], [`Frame`], [`PointCloud`], [`PointIndex`], [`GeometryError`].

mod cloud;
mod distance;
pub mod glam_adapter;
pub mod icp;
mod kdtree;
mod normals;
pub mod ply;
mod sampling;
mod so3;

pub use cloud::{Frame, PointCloud};
pub use distance::{PoseDelta, mean_point_distance, pose_delta};
pub use kdtree::PointIndex;
pub use normals::estimate_normals;
pub use sampling::{farthest_point_sample, resample_to, voxel_downsample};
pub use so3::{axis_angle_to_rotation, rotation_to_axis_angle, uniform_rotation};

use nalgebra::{Isometry3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion};

/// A rigid transform. Name values `<thing>_in_<frame>`: the pose maps coordinates in `thing`'s
/// frame into `frame`'s coordinates, so `object_in_world = support_in_world * object_in_support`.
/// The world frame is the robot base frame. Translations are in metres.
pub type Pose = Isometry3<f64>;

/// Errors of the geometry layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GeometryError {
    /// A cloud was handed to a function that expects another frame.
    #[error("point cloud is in frame `{found}`, expected frame `{expected}`")]
    WrongFrame {
        /// The frame the function expects.
        expected: String,
        /// The frame the cloud carries.
        found: String,
    },
    /// A 4×4 matrix is not a finite rigid transform.
    #[error("matrix is not a rigid transform: {defect}")]
    NotRigid {
        /// What is wrong with it.
        defect: RigidDefect,
    },
    /// A PLY file could not be read or written.
    #[error("{path}")]
    Ply {
        /// The file.
        path: String,
        /// What was wrong and what was expected (boxed to keep this error small).
        #[source]
        source: Box<ply::PlyError>,
    },
    /// An I/O error on a file.
    #[error("{path}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// Why a row-major 4×4 matrix is not a rigid transform (see [`pose_from_row_major`]).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RigidDefect {
    /// An entry is NaN or infinite.
    #[error("entry {index} is {value}, expected a finite number")]
    NonFiniteEntry {
        /// 0-based row-major index (0..16).
        index: usize,
        /// The entry as found.
        value: f64,
    },
    /// The last row is not `[0 0 0 1]` within [`RIGID_TOLERANCE`] (sum of absolute deviations).
    #[error("last row is {row:?}, expected [0, 0, 0, 1]")]
    BadLastRow {
        /// The last row as found.
        row: [f64; 4],
    },
    /// The rotation block is not orthonormal with determinant +1 within [`RIGID_TOLERANCE`].
    #[error(
        "rotation block has |RᵀR − I| = {orthogonality_error:.2e} and det = {determinant:.6}, expected an orthonormal matrix with det = +1"
    )]
    NotOrthonormal {
        /// Largest absolute entry of `RᵀR − I`.
        orthogonality_error: f64,
        /// Determinant of the rotation block.
        determinant: f64,
    },
}

/// Tolerance on `RᵀR = I` and `det R = 1` accepted by [`pose_from_row_major`]; matrices printed
/// with 6–7 significant digits pass, shears and scales do not.
pub const RIGID_TOLERANCE: f64 = 1e-4;

/// Builds a pose from 16 numbers of a row-major 4×4 homogeneous matrix, rejecting non-finite
/// entries, a last row other than `[0 0 0 1]`, and rotations that are not orthonormal with
/// determinant +1 (within [`RIGID_TOLERANCE`]). The rotation is re-orthonormalised.
pub fn pose_from_row_major(m: &[f64; 16]) -> Result<Pose, GeometryError> {
    if let Some(i) = m.iter().position(|v| !v.is_finite()) {
        return Err(GeometryError::NotRigid {
            defect: RigidDefect::NonFiniteEntry { index: i, value: m[i] },
        });
    }
    let last = [m[12], m[13], m[14], m[15]];
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > RIGID_TOLERANCE {
        return Err(GeometryError::NotRigid {
            defect: RigidDefect::BadLastRow { row: last },
        });
    }
    let r = nalgebra::Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let orth = (r.transpose() * r - nalgebra::Matrix3::identity()).abs().max();
    let det = r.determinant();
    if orth > RIGID_TOLERANCE || (det - 1.0).abs() > RIGID_TOLERANCE {
        return Err(GeometryError::NotRigid {
            defect: RigidDefect::NotOrthonormal {
                orthogonality_error: orth,
                determinant: det,
            },
        });
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
    Ok(Pose::from_parts(Translation3::new(m[3], m[7], m[11]), rotation))
}

/// The 16 numbers of `pose` as a row-major 4×4 homogeneous matrix.
pub fn pose_to_row_major(pose: &Pose) -> [f64; 16] {
    let h: Matrix4<f64> = pose.to_homogeneous();
    let mut out = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            out[r * 4 + c] = h[(r, c)];
        }
    }
    out
}

/// Applies `a_in_b` to a point given in `a`'s frame, in single precision as clouds are stored.
pub fn transform_point_f32(a_in_b: &Pose, p_in_a: &Point3<f32>) -> Point3<f32> {
    let p = a_in_b * Point3::new(p_in_a.x as f64, p_in_a.y as f64, p_in_a.z as f64);
    Point3::new(p.x as f32, p.y as f32, p.z as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    proptest::proptest! {
        #[test]
        fn row_major_round_trip_any_pose(
            t in proptest::array::uniform3(-2.0f64..2.0),
            r in proptest::array::uniform3(-3.0f64..3.0),
        ) {
            let pose = Pose::new(Vector3::from(t), Vector3::from(r));
            let back = pose_from_row_major(&pose_to_row_major(&pose)).unwrap();
            proptest::prop_assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
            proptest::prop_assert!(back.rotation.angle_to(&pose.rotation) < 1e-9);
        }

        #[test]
        fn glam_round_trip_any_pose(
            t in proptest::array::uniform3(-2.0f64..2.0),
            r in proptest::array::uniform3(-3.0f64..3.0),
            p in proptest::array::uniform3(-0.3f64..0.3),
        ) {
            use glam_adapter::{from_glam_point, from_glam_pose, to_glam_point, to_glam_pose};
            let pose = Pose::new(Vector3::from(t), Vector3::from(r));
            let back = from_glam_pose(&to_glam_pose(&pose));
            proptest::prop_assert!((back.translation.vector - pose.translation.vector).norm() < 1e-6);
            proptest::prop_assert!(back.rotation.angle_to(&pose.rotation) < 1e-5);
            let point = Point3::from(p);
            let via_glam = from_glam_point(to_glam_pose(&pose) * to_glam_point(&point));
            proptest::prop_assert!((via_glam - pose * point).norm() < 1e-5);
        }
    }

    #[test]
    fn row_major_round_trip() {
        let pose = Pose::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -0.6));
        let back = pose_from_row_major(&pose_to_row_major(&pose)).unwrap();
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&pose.rotation) < 1e-9);
    }

    #[test]
    fn scaled_and_nan_matrices_are_rejected() {
        let defect = |m: &[f64; 16]| match pose_from_row_major(m) {
            Err(GeometryError::NotRigid { defect }) => defect,
            other => panic!("expected NotRigid, got {other:?}"),
        };
        let mut m = pose_to_row_major(&Pose::identity());
        m[0] = 2.0;
        let d = defect(&m);
        assert!(
            matches!(d, RigidDefect::NotOrthonormal { orthogonality_error, determinant }
                if (orthogonality_error - 3.0).abs() < 1e-12 && (determinant - 2.0).abs() < 1e-12),
            "{d:?}"
        );
        assert!(d.to_string().contains("orthonormal"), "{d}");
        let mut m = pose_to_row_major(&Pose::identity());
        m[5] = f64::NAN;
        let d = defect(&m);
        assert!(
            matches!(d, RigidDefect::NonFiniteEntry { index: 5, value } if value.is_nan()),
            "{d:?}"
        );
        let err = pose_from_row_major(&m).unwrap_err().to_string();
        assert!(err.contains("entry 5"), "{err}");
        let mut m = pose_to_row_major(&Pose::identity());
        m[14] = 1.0;
        assert_eq!(
            defect(&m),
            RigidDefect::BadLastRow {
                row: [0.0, 0.0, 1.0, 1.0]
            }
        );
        let mut m = pose_to_row_major(&Pose::identity());
        m[0] = -1.0; // a reflection: det = -1
        assert!(matches!(defect(&m), RigidDefect::NotOrthonormal { determinant, .. } if determinant < 0.0));
    }
}
