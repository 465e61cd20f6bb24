//! The paper's classical candidate samplers, from clouds only: the Random baseline and the
//! heuristic rule of "Jiang et al. + heuristic".
//!
//! **Owns:** how random and heuristic candidate placements are drawn from an object and a support
//! cloud, and [`RandomPlacer`] / [`HeuristicPlacer`] (score 1: no classifier). **Must not touch:**
//! the Jiang classifier (`jiang` combines these samplers with its SVM), the networks, physics.
//!
//! **Main types:** [`RandomPlacer`], [`HeuristicPlacer`]; functions [`random_candidates`],
//! [`heuristic_candidates`].
//!
//! Readings of the paper's definitions (protocol §11; the paper leaves them open):
//! - **Random**: the "support frame" is the support cloud's centred frame (origin at its
//!   `(mean x, mean y, min z)`, [`super::preprocess`]), the object's reference point is its own
//!   centring offset (bottom centre of its cloud), "z" is the support cloud's maximal height above
//!   its lowest point, and "z + 0.02" is read as uniform in `[z_top, z_top + 0.02]` (as the
//!   dataset's random poses, `dataset::sampling::random_pose`). Rotation uniform on SO(3) about
//!   the object's reference point; xy uniform in ±0.05 m.
//! - **Heuristic**: the support's centre is the centre of its cloud's xy bounding box and its
//!   radius r half the smaller side of that box; the object's centroid lands uniformly (by area) in
//!   the disc of radius 0.9 r; the object's longest axis (first principal axis of its cloud) is
//!   horizontal, with a uniform roll about it and a uniform yaw; "z = height + 0.01" is read as
//!   the support's height *under the object*: the object is lowered until its lowest clearance
//!   above the support cloud's height map (5 mm cells, the highest point of each cell and its 8
//!   neighbours; the cloud's lowest point where there is no support) is 0.01 m. (Lifting it 1 cm
//!   above the support's *highest* point puts cutlery 1 cm over a bowl's or mug's rim, from where
//!   nearly every candidate falls in and moves; the SVM then accepts almost none.)

use super::preprocess::PreparedCloud;
use super::{PlacementError, PlacementQuery, Placer, ScoredPlacement};
use crate::geometry::{Pose, uniform_rotation};
use crate::seed::Rng;
use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::Rng as _;

/// Half width of the Random baseline's xy box, m.
pub const RANDOM_HALF_WIDTH: f64 = 0.05;
/// Height range of the Random baseline above the support's top, m.
pub const RANDOM_HEIGHT: f64 = 0.02;
/// The heuristic's disc radius as a fraction of the support radius.
pub const HEURISTIC_RADIUS_FRACTION: f64 = 0.9;
/// The heuristic's clearance of the object above the support surface under it, m.
pub const HEURISTIC_CLEARANCE: f64 = 0.01;
/// Cell size of the support height map the heuristic lowers candidates onto, m.
pub const HEIGHT_MAP_CELL: f64 = 0.005;

/// The support cloud's height map: the highest point of each `HEIGHT_MAP_CELL` cell. Empty cells
/// within `HOLE_FILL_CELLS` of occupied ones (occlusion holes of a partial cloud) take the highest
/// occupied neighbour, so a candidate is not lowered into a hole; elsewhere the floor is the
/// cloud's lowest point.
struct HeightMap {
    cells: std::collections::HashMap<(i64, i64), f64>,
    floor: f64,
}

/// How many cells an occlusion hole is bridged across, from each side.
const HOLE_FILL_CELLS: usize = 2;

impl HeightMap {
    fn new(points: &[Point3<f64>]) -> HeightMap {
        let mut cells = std::collections::HashMap::new();
        let mut floor = f64::INFINITY;
        for p in points {
            let h = cells.entry(Self::cell(p.x, p.y)).or_insert(f64::NEG_INFINITY);
            *h = p.z.max(*h);
            floor = floor.min(p.z);
        }
        for _ in 0..HOLE_FILL_CELLS {
            let mut grown = cells.clone();
            for (&(i, j), &z) in &cells {
                for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                    grown.entry((i + di, j + dj)).or_insert(z);
                }
            }
            // A cell reached from several sides keeps the highest; occupied cells keep their own.
            for (&(i, j), z) in grown.iter_mut() {
                if cells.contains_key(&(i, j)) {
                    continue;
                }
                for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                    if let Some(n) = cells.get(&(i + di, j + dj)) {
                        *z = z.max(*n);
                    }
                }
            }
            cells = grown;
        }
        HeightMap { cells, floor }
    }

    fn cell(x: f64, y: f64) -> (i64, i64) {
        (
            (x / HEIGHT_MAP_CELL).floor() as i64,
            (y / HEIGHT_MAP_CELL).floor() as i64,
        )
    }

    /// The support's height under (x, y): the highest point of its cell and the 8 around it.
    fn height(&self, x: f64, y: f64) -> f64 {
        let (i, j) = Self::cell(x, y);
        let mut h = self.floor;
        for di in -1..=1 {
            for dj in -1..=1 {
                if let Some(z) = self.cells.get(&(i + di, j + dj)) {
                    h = h.max(*z);
                }
            }
        }
        h
    }
}

fn finite_points(points: &[Point3<f32>]) -> Vec<Point3<f64>> {
    points
        .iter()
        .filter(|p| p.coords.iter().all(|v| v.is_finite()))
        .map(|p| p.cast::<f64>())
        .collect()
}

/// Fails when a cloud has no finite point or the clouds' frames differ.
pub(crate) fn check_query(query: &PlacementQuery) -> Result<(), PlacementError> {
    if query.object.frame != query.support.frame {
        return Err(PlacementError::FrameMismatch {
            object: query.object.frame.to_string(),
            support: query.support.frame.to_string(),
        });
    }
    for (which, cloud) in [("object", &query.object), ("support", &query.support)] {
        if !cloud.points.iter().any(|p| p.coords.iter().all(|v| v.is_finite())) {
            return Err(PlacementError::EmptyCloud { which });
        }
    }
    Ok(())
}

/// `n` placements of the Random baseline (see the module doc), world frame (placed object = `T` ·
/// observed object). Empty when either cloud has no finite point.
pub fn random_candidates(query: &PlacementQuery, n: usize, rng: &mut Rng) -> Vec<Pose> {
    let (Some(object), Some(support)) = (
        PreparedCloud::new(&query.object.points),
        PreparedCloud::new(&query.support.points),
    ) else {
        return Vec::new();
    };
    let top = finite_points(&query.support.points)
        .iter()
        .map(|p| p.z)
        .fold(f64::NEG_INFINITY, f64::max)
        - support.offset.z;
    let to_centred_object = Translation3::from(-object.offset);
    let from_centred_support = Translation3::from(support.offset);
    (0..n)
        .map(|_| {
            let rotation = uniform_rotation(rng);
            let w = RANDOM_HALF_WIDTH;
            let x = w * (rng.random::<f64>() * 2.0 - 1.0);
            let y = w * (rng.random::<f64>() * 2.0 - 1.0);
            let z = top + RANDOM_HEIGHT * rng.random::<f64>();
            let placement_centred = Pose::from_parts(Translation3::new(x, y, z), rotation);
            from_centred_support * placement_centred * to_centred_object
        })
        .collect()
}

/// The principal axes of `points` about their centroid, by decreasing variance, as a right-handed
/// orthonormal basis (columns), and the centroid. `None` when empty.
pub fn principal_axes(points: &[Point3<f64>]) -> Option<(Rotation3<f64>, Point3<f64>)> {
    if points.is_empty() {
        return None;
    }
    let n = points.len() as f64;
    let c = points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let cov = points.iter().fold(Matrix3::zeros(), |s, p| {
        let d = p.coords - c;
        s + d * d.transpose()
    }) / n;
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let e0 = eig.eigenvectors.column(order[0]).into_owned();
    let e1 = eig.eigenvectors.column(order[1]).into_owned();
    let e2 = e0.cross(&e1);
    let basis = Matrix3::from_columns(&[e0, e1, e2]);
    Some((Rotation3::from_matrix(&basis), Point3::from(c)))
}

/// `n` placements of the paper's heuristic sampler (see the module doc), world frame (placed
/// object = `T` · observed object). Empty when either cloud has no finite point.
pub fn heuristic_candidates(query: &PlacementQuery, n: usize, rng: &mut Rng) -> Vec<Pose> {
    let object = finite_points(&query.object.points);
    let support = finite_points(&query.support.points);
    let (Some((axes, centroid)), Some(first)) = (principal_axes(&object), support.first()) else {
        return Vec::new();
    };
    let (lo, hi) = support
        .iter()
        .fold((*first, *first), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
    let centre = (lo.coords + hi.coords) / 2.0;
    let radius = 0.5 * (hi.x - lo.x).min(hi.y - lo.y);
    let heights = HeightMap::new(&support);
    // Object coordinates about its centroid, in its principal frame (longest axis = x).
    let level = UnitQuaternion::from_rotation_matrix(&axes.inverse());
    (0..n)
        .map(|_| {
            let roll =
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rng.random_range(0.0..std::f64::consts::TAU));
            let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(0.0..std::f64::consts::TAU));
            let rotation = yaw * roll * level;
            let rho = HEURISTIC_RADIUS_FRACTION * radius * rng.random::<f64>().sqrt();
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            let (x, y) = (centre.x + rho * phi.cos(), centre.y + rho * phi.sin());
            // Lowest clearance of the object (centroid at height 0) above the surface under it.
            let clearance = object
                .iter()
                .map(|p| {
                    let q = rotation * (p - centroid);
                    q.z - heights.height(x + q.x, y + q.y)
                })
                .fold(f64::INFINITY, f64::min);
            let target = Vector3::new(x, y, HEURISTIC_CLEARANCE - clearance);
            Translation3::from(target) * rotation * Translation3::from(-centroid.coords)
        })
        .collect()
}

/// The Random baseline as a [`Placer`] (name `random`): [`random_candidates`], each with score 1.
#[derive(Clone, Copy, Debug, Default)]
pub struct RandomPlacer;

impl Placer for RandomPlacer {
    fn name(&self) -> &'static str {
        "random"
    }

    fn place(&self, query: &PlacementQuery, n: usize, rng: &mut Rng) -> Result<Vec<ScoredPlacement>, PlacementError> {
        check_query(query)?;
        Ok(random_candidates(query, n, rng)
            .into_iter()
            .map(|placement| ScoredPlacement { placement, score: 1.0 })
            .collect())
    }
}

/// The heuristic sampler alone as a [`Placer`] (name `heuristic-sampler`; the paper's "Jiang et
/// al. + heuristic" scores these candidates with the SVM, in `jiang`): score 1.
#[derive(Clone, Copy, Debug, Default)]
pub struct HeuristicPlacer;

impl Placer for HeuristicPlacer {
    fn name(&self) -> &'static str {
        "heuristic-sampler"
    }

    fn place(&self, query: &PlacementQuery, n: usize, rng: &mut Rng) -> Result<Vec<ScoredPlacement>, PlacementError> {
        check_query(query)?;
        Ok(heuristic_candidates(query, n, rng)
            .into_iter()
            .map(|placement| ScoredPlacement { placement, score: 1.0 })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Frame, PointCloud};
    use crate::seed;

    /// A rod along world y (0.2 × 0.02 × 0.02 m, bottom at z = 0.3, centred at (1, 2)) and a
    /// 0.3 × 0.2 m slab (≈ 5 mm point spacing) with its top at z = 0.05, centred at (0.5, -0.5).
    fn query() -> PlacementQuery {
        let mut rod = Vec::new();
        let mut slab = Vec::new();
        for i in 0..40 {
            for j in 0..5 {
                for k in 0..5 {
                    rod.push(Point3::new(
                        1.0 - 0.01 + 0.005 * j as f32,
                        2.0 - 0.1 + 0.2 * i as f32 / 39.0,
                        0.3 + 0.005 * k as f32,
                    ));
                    for m in 0..8 {
                        slab.push(Point3::new(
                            0.35 + 0.3 * i as f32 / 39.0,
                            -0.6 + 0.2 * (8 * j + m) as f32 / 39.0,
                            0.05 * k as f32 / 4.0,
                        ));
                    }
                }
            }
        }
        PlacementQuery {
            object: PointCloud::new(Frame::world(), rod),
            support: PointCloud::new(Frame::world(), slab),
        }
    }

    fn placed(query: &PlacementQuery, pose: &Pose) -> Vec<Point3<f64>> {
        query.object.points.iter().map(|p| pose * p.cast::<f64>()).collect()
    }

    #[test]
    fn random_candidates_stay_in_the_papers_box_above_the_support() {
        let q = query();
        let object = PreparedCloud::new(&q.object.points).unwrap();
        let support = PreparedCloud::new(&q.support.points).unwrap();
        let poses = random_candidates(&q, 200, &mut seed::rng(1, "test", 0));
        assert_eq!(poses.len(), 200);
        let mut lowest_z = f64::INFINITY;
        for pose in &poses {
            // The object's reference point (its bottom centre) lands in the box.
            let p = pose * Point3::from(object.offset) - support.offset;
            assert!(p.x.abs() <= 0.05 + 1e-9 && p.y.abs() <= 0.05 + 1e-9, "{p:?}");
            assert!((0.05 - 1e-6..=0.07 + 1e-6).contains(&p.z), "{p:?}");
            lowest_z = lowest_z.min(p.z);
        }
        assert!(lowest_z < 0.052, "heights do not cover the range: {lowest_z}");
        // Rotations vary: the rod's direction is spread over the sphere.
        let ups = poses.iter().filter(|p| (p.rotation * Vector3::y()).z > 0.5).count();
        assert!((20..=80).contains(&ups), "{ups} of 200 point up");
    }

    #[test]
    fn heuristic_candidates_lie_the_long_axis_flat_just_above_the_top() {
        let q = query();
        let poses = heuristic_candidates(&q, 100, &mut seed::rng(2, "test", 0));
        assert_eq!(poses.len(), 100);
        let mut yaws = Vec::new();
        for pose in &poses {
            let axis = pose.rotation * Vector3::y();
            assert!(axis.z.abs() < 1e-6, "long axis not horizontal: {axis:?}");
            yaws.push(axis.y.atan2(axis.x));
            let pts = placed(&q, pose);
            let low = pts.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
            assert!((low - 0.06).abs() < 1e-5, "lowest point at {low}");
            let n = pts.len() as f64;
            let c = pts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
            let r = ((c.x - 0.5).powi(2) + (c.y + 0.5).powi(2)).sqrt();
            assert!(r <= 0.9 * 0.1 + 1e-6, "centroid {r} m from the centre");
        }
        let spread =
            yaws.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - yaws.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(spread > 4.0, "yaw spread {spread}");
    }

    /// A basin (floor disc of radius 0.08 m at z = 0, wall up to 0.05 m) and a 4 cm rod: a rod
    /// placed well inside rests 1 cm above the floor, not 1 cm above the rim.
    #[test]
    fn heuristic_candidates_are_lowered_onto_the_surface_under_the_object() {
        let mut basin = Vec::new();
        for i in 0..64 {
            let a = i as f32 / 64.0 * std::f32::consts::TAU;
            for k in 0..11 {
                basin.push(Point3::new(0.08 * a.cos(), 0.08 * a.sin(), 0.005 * k as f32));
            }
            for r in 0..16 {
                let rr = 0.005 * r as f32;
                basin.push(Point3::new(rr * a.cos(), rr * a.sin(), 0.0));
            }
        }
        let rod: Vec<Point3<f32>> = (0..41)
            .flat_map(|i| {
                (0..3).map(move |j| Point3::new(0.3 + 0.001 * i as f32, 0.2 + 0.005 * j as f32, 0.4 + 0.005 * j as f32))
            })
            .collect();
        let q = PlacementQuery {
            object: PointCloud::new(Frame::world(), rod),
            support: PointCloud::new(Frame::world(), basin),
        };
        let poses = heuristic_candidates(&q, 200, &mut seed::rng(4, "test", 0));
        let mut inside = 0;
        for pose in &poses {
            let pts = placed(&q, pose);
            if pts.iter().all(|p| (p.x * p.x + p.y * p.y).sqrt() < 0.065) {
                inside += 1;
                let low = pts.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
                assert!(
                    (low - 0.01).abs() < 1e-6,
                    "lowest point at {low}, expected 1 cm above the floor"
                );
            }
        }
        assert!(inside > 50, "only {inside} of 200 candidates well inside the basin");
    }

    #[test]
    fn placers_score_one_and_refuse_empty_or_mismatched_clouds() {
        let q = query();
        let out = RandomPlacer.place(&q, 5, &mut seed::rng(3, "test", 0)).unwrap();
        assert_eq!(out.len(), 5);
        assert!(out.iter().all(|s| s.score == 1.0));
        assert_eq!(
            HeuristicPlacer
                .place(&q, 3, &mut seed::rng(3, "test", 0))
                .unwrap()
                .len(),
            3
        );
        let mut empty = q.clone();
        empty.support.points.clear();
        let err = RandomPlacer.place(&empty, 5, &mut seed::rng(3, "test", 0)).unwrap_err();
        assert!(matches!(err, PlacementError::EmptyCloud { which: "support" }), "{err}");
        assert!(random_candidates(&empty, 5, &mut seed::rng(3, "test", 0)).is_empty());
        let mut other = q.clone();
        other.object.frame = Frame::named("camera");
        let err = HeuristicPlacer
            .place(&other, 5, &mut seed::rng(3, "test", 0))
            .unwrap_err();
        assert!(err.to_string().contains("camera"), "{err}");
    }

    #[test]
    fn principal_axes_find_the_longest_direction() {
        let q = query();
        let pts = finite_points(&q.object.points);
        let (axes, c) = principal_axes(&pts).unwrap();
        assert!((axes * Vector3::x()).y.abs() > 0.999);
        assert!((c - Point3::new(1.0, 2.0, 0.31)).norm() < 1e-6);
        assert!((axes.matrix().determinant() - 1.0).abs() < 1e-9);
    }
}
