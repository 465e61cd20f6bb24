//! The point preprocessing shared with the Python training code: a cloud brought to 1024 points in
//! farthest-point order and centred, placements between world and centred frames, and the 6-vector
//! of a pose.
//!
//! **Owns:** [`PreparedCloud`] (its point count, order and centring offset) and the pose
//! conversions of the placement contract (`docs/placement.md`). **Must not touch:** the networks,
//! files, randomness.
//!
//! **Main types:** [`PreparedCloud`]; functions [`centre_offset`], [`centred_from_world`],
//! [`world_from_centred`], [`pose_to_vector`], [`vector_to_pose`].
//!
//! The rules, identical in `tools/train`: (1) the cloud's finite points are resampled with
//! [`resample_to`] to [`POINTS_PER_CLOUD`] points, in FPS order (so any prefix of length k is the
//! k-point FPS subset); (2) the offset `c = (mean x, mean y, min z)` of those points is computed in
//! f64, and the networks see `(p − c)` computed in f64 and rounded to f32; (3) a world-frame
//! placement `T` (placed object = `T` · observed object) is seen by the networks as
//! `T_c = translate(−c_support) · T · translate(c_object)`; (4) a pose's 6-vector is
//! `[tx, ty, tz, rx, ry, rz]`, translation in m and the axis-angle vector (angle in [0, π]) in rad.

use crate::geometry::{Pose, axis_angle_to_rotation, resample_to, rotation_to_axis_angle};
use nalgebra::{Point3, Translation3, Vector3};

/// Points per prepared cloud (the networks' input size of one cloud).
pub const POINTS_PER_CLOUD: usize = 1024;

/// A cloud ready for the networks: [`POINTS_PER_CLOUD`] points in FPS order, centred by their own
/// offset.
#[derive(Clone, Debug, PartialEq)]
pub struct PreparedCloud {
    /// The resampled points minus [`PreparedCloud::offset`], m, in FPS order (centred frame: the
    /// input cloud's frame shifted by the offset).
    pub centred: Vec<[f32; 3]>,
    /// The centring offset `(mean x, mean y, min z)` of the resampled points, in the input cloud's
    /// frame, m.
    pub offset: Vector3<f64>,
}

impl PreparedCloud {
    /// Prepares `points` (any count) with [`POINTS_PER_CLOUD`] points; `None` when no point is
    /// finite. Non-finite points are dropped first (the Python side never sees any).
    pub fn new(points: &[Point3<f32>]) -> Option<PreparedCloud> {
        PreparedCloud::with_points(points, POINTS_PER_CLOUD)
    }

    /// [`PreparedCloud::new`] with `n` points instead of [`POINTS_PER_CLOUD`] (`None` also for
    /// `n = 0`).
    pub fn with_points(points: &[Point3<f32>], n: usize) -> Option<PreparedCloud> {
        let finite: Vec<Point3<f32>>;
        let points = if points.iter().all(|p| p.coords.iter().all(|v| v.is_finite())) {
            points
        } else {
            finite = points
                .iter()
                .copied()
                .filter(|p| p.coords.iter().all(|v| v.is_finite()))
                .collect();
            &finite
        };
        let sampled = resample_to(points, n);
        let offset = centre_offset(&sampled)?;
        let centred = sampled
            .iter()
            .map(|p| {
                [
                    (f64::from(p.x) - offset.x) as f32,
                    (f64::from(p.y) - offset.y) as f32,
                    (f64::from(p.z) - offset.z) as f32,
                ]
            })
            .collect();
        Some(PreparedCloud { centred, offset })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.centred.len()
    }

    /// Whether the cloud has no points (never true for a cloud built by [`PreparedCloud::new`]).
    pub fn is_empty(&self) -> bool {
        self.centred.is_empty()
    }

    /// The centred points flattened row by row (`x0 y0 z0 x1 …`), as the networks take them.
    pub fn flat(&self) -> Vec<f32> {
        self.centred.iter().flatten().copied().collect()
    }

    /// The largest centred height, m: the top of the cloud above its lowest point.
    pub fn height(&self) -> f64 {
        self.centred.iter().map(|p| f64::from(p[2])).fold(0.0, f64::max)
    }
}

/// The centring offset `(mean x, mean y, min z)` of `points` (f64 accumulation, summed in order),
/// in their frame, m; `None` when empty.
pub fn centre_offset(points: &[Point3<f32>]) -> Option<Vector3<f64>> {
    if points.is_empty() {
        return None;
    }
    let (mut sx, mut sy, mut min_z) = (0.0f64, 0.0f64, f64::INFINITY);
    for p in points {
        sx += f64::from(p.x);
        sy += f64::from(p.y);
        min_z = min_z.min(f64::from(p.z));
    }
    let n = points.len() as f64;
    Some(Vector3::new(sx / n, sy / n, min_z))
}

/// The placement between centred clouds, `T_c = translate(−support_offset) · T ·
/// translate(object_offset)`, of the world-frame placement `placement_in_world` (`T`, placed
/// object = `T` · observed object). Offsets are the clouds' [`PreparedCloud::offset`]s, world
/// frame, m.
pub fn centred_from_world(
    placement_in_world: &Pose,
    object_offset: &Vector3<f64>,
    support_offset: &Vector3<f64>,
) -> Pose {
    Translation3::from(-support_offset) * placement_in_world * Translation3::from(*object_offset)
}

/// The world-frame placement `T = translate(support_offset) · T_c · translate(−object_offset)` of
/// the centred placement `placement_centred` (inverse of [`centred_from_world`]).
pub fn world_from_centred(
    placement_centred: &Pose,
    object_offset: &Vector3<f64>,
    support_offset: &Vector3<f64>,
) -> Pose {
    Translation3::from(*support_offset) * placement_centred * Translation3::from(-object_offset)
}

/// The 6-vector `[tx, ty, tz, rx, ry, rz]` of `pose`: translation in m, axis-angle vector in rad
/// (angle in [0, π]). Frames are those of the pose.
pub fn pose_to_vector(pose: &Pose) -> [f64; 6] {
    let t = pose.translation.vector;
    let r = rotation_to_axis_angle(&pose.rotation);
    [t.x, t.y, t.z, r.x, r.y, r.z]
}

/// The pose of a 6-vector (inverse of [`pose_to_vector`]; any axis-angle length is accepted, the
/// angle being the vector's norm in rad).
pub fn vector_to_pose(v: &[f64; 6]) -> Pose {
    Pose::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        axis_angle_to_rotation(&Vector3::new(v[3], v[4], v[5])),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::farthest_point_sample;

    #[derive(serde::Deserialize)]
    struct Fixture {
        clouds: Vec<Case>,
    }

    #[derive(serde::Deserialize)]
    struct Case {
        name: String,
        points: Vec<[f32; 3]>,
        n: usize,
        fps_indices: Vec<usize>,
        centre: [f64; 3],
    }

    const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/preprocess.json");

    #[test]
    fn preprocessing_matches_the_python_fixture() {
        let text = std::fs::read_to_string(FIXTURE).unwrap_or_else(|e| {
            panic!("{FIXTURE}: {e}; the fixture is written by tools/train/make_fixtures.py (placement contract)")
        });
        let fixture: Fixture = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{FIXTURE}: {e}"));
        assert!(fixture.clouds.len() >= 3, "{FIXTURE}: expected at least 3 cases");
        let (mut more, mut fewer) = (false, false);
        for case in &fixture.clouds {
            let points: Vec<Point3<f32>> = case.points.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect();
            more |= points.len() > case.n;
            fewer |= points.len() < case.n;
            let indices = farthest_point_sample(&points, case.n);
            assert_eq!(indices, case.fps_indices, "case {}: FPS indices", case.name);
            let prepared = PreparedCloud::with_points(&points, case.n).expect("fixture clouds are not empty");
            assert_eq!(prepared.len(), case.n, "case {}", case.name);
            for k in 0..3 {
                assert!(
                    (prepared.offset[k] - case.centre[k]).abs() < 1e-6,
                    "case {}: centre {:?}, python {:?}",
                    case.name,
                    prepared.offset,
                    case.centre
                );
            }
            // The centred points are the FPS points minus the centre.
            for (q, &i) in prepared.centred.iter().zip(&case.fps_indices) {
                for (k, v) in q.iter().enumerate() {
                    let expected = f64::from(case.points[i][k]) - case.centre[k];
                    assert!((f64::from(*v) - expected).abs() < 1e-6, "case {}", case.name);
                }
            }
        }
        assert!(
            more && fewer,
            "{FIXTURE}: expected a case with N > n and one with N < n"
        );
    }

    #[test]
    fn prepared_clouds_are_centred_in_fps_order() {
        let points: Vec<Point3<f32>> = (0..3000)
            .map(|i| {
                let a = i as f32 * 0.01;
                Point3::new(
                    0.3 + 0.05 * a.cos(),
                    -0.2 + 0.03 * a.sin(),
                    0.1 + (i % 17) as f32 * 0.002,
                )
            })
            .collect();
        let p = PreparedCloud::new(&points).unwrap();
        assert_eq!(p.len(), POINTS_PER_CLOUD);
        let n = p.len() as f64;
        let mean_x: f64 = p.centred.iter().map(|q| f64::from(q[0])).sum::<f64>() / n;
        let mean_y: f64 = p.centred.iter().map(|q| f64::from(q[1])).sum::<f64>() / n;
        let min_z = p.centred.iter().map(|q| f64::from(q[2])).fold(f64::INFINITY, f64::min);
        assert!(mean_x.abs() < 1e-6 && mean_y.abs() < 1e-6 && min_z.abs() < 1e-7);
        assert!((p.offset.z - 0.1).abs() < 1e-6);
        assert!((p.height() - 0.032).abs() < 1e-5, "{}", p.height());
        // The prefix of 256 is the 256-point FPS subset.
        let idx = farthest_point_sample(&points, 256);
        for (q, &i) in p.centred.iter().zip(&idx) {
            assert!((f64::from(q[0]) + p.offset.x - f64::from(points[i].x)).abs() < 1e-6);
        }
    }

    #[test]
    fn non_finite_points_are_dropped_and_empty_clouds_refused() {
        assert!(PreparedCloud::new(&[]).is_none());
        assert!(PreparedCloud::new(&[Point3::new(f32::NAN, 0.0, 0.0)]).is_none());
        let p = PreparedCloud::new(&[Point3::new(f32::NAN, 0.0, 0.0), Point3::new(1.0, 2.0, 3.0)]).unwrap();
        assert_eq!(p.offset, Vector3::new(1.0, 2.0, 3.0));
        assert!(p.centred.iter().all(|q| *q == [0.0, 0.0, 0.0]));
    }

    #[test]
    fn centred_and_world_placements_round_trip() {
        let t = Pose::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -0.6));
        let co = Vector3::new(0.5, 0.1, 0.02);
        let cs = Vector3::new(-0.1, 0.3, 0.0);
        let tc = centred_from_world(&t, &co, &cs);
        // A point of the object cloud: world p ↦ T p; centred p - co ↦ T_c (p - co) = T p - cs.
        let p = Point3::new(0.52, 0.13, 0.05);
        let lhs = tc * Point3::from(p.coords - co);
        let rhs = t * p - cs;
        assert!((lhs - rhs).norm() < 1e-12);
        let back = world_from_centred(&tc, &co, &cs);
        assert!((back.to_homogeneous() - t.to_homogeneous()).abs().max() < 1e-12);
    }

    #[test]
    fn six_vectors_round_trip() {
        let pose = Pose::new(Vector3::new(0.01, 0.02, -0.03), Vector3::new(1.0, -2.0, 0.5));
        let v = pose_to_vector(&pose);
        assert!((Vector3::new(v[3], v[4], v[5]).norm() - pose.rotation.angle()).abs() < 1e-12);
        let back = vector_to_pose(&v);
        assert!((back.to_homogeneous() - pose.to_homogeneous()).abs().max() < 1e-12);
        assert_eq!(pose_to_vector(&Pose::identity()), [0.0; 6]);
    }
}
