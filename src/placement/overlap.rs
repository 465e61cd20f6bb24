//! How deep a placed object cloud cuts into its support, from the two partial clouds alone: the
//! geometric check that rejects the placements a stability classifier cannot see are impossible.
//!
//! **Owns:** [`SupportSurface`] (the support's planar surface patches and the table height, built
//! once per query), [`OverlapSettings`], and the depth and score factor of one placement.
//! **Must not touch:** meshes (only clouds come in), physics, the networks.
//!
//! Why: on the train split's validation slice, most of the learned method's accepted placements
//! that the judge rejects *intersect* the support (a hammer through a box wall, a fork through a
//! mug's bottom): the classifier saw few such poses in training. Intersection is plain geometry.
//!
//! The test, without normals' orientation (the clouds come without sensor origins): a support
//! point whose neighbourhood is planar gives a local plane; when the placed object has points on
//! **both** sides of that plane within `radius` of the point, the object passes through the
//! surface there, and the smaller of the two largest offsets is how deep. A body resting *on* a
//! surface has all its nearby points on one side. Edges and rims (non-planar neighbourhoods) are
//! skipped, so a tool leaning on a mug's rim is not mistaken for one cut by it. Separately, object
//! points below the table (the support cloud's lowest point) are a penetration of the table.
//!
//! Frames: every point in one frame (the classifier's support-centred frame when called from the
//! learned placer), z up.

use crate::geometry::PointIndex;
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

/// The thresholds of the overlap check (defaults chosen on the train split's validation slice,
/// `docs/placement.md`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OverlapSettings {
    /// Neighbourhood radius of a support point's plane fit, m (default 0.02: well above a
    /// wall's thickness, so both faces of a wall seen from two sides fit its mid-plane).
    pub fit_radius: f32,
    /// How far along a patch's normal object points are tested against it, m (default 0.012).
    pub radius: f32,
    /// Object points count for a patch only within this distance of its normal line, m
    /// (default 0.006): a plane fitted just below a wall's top edge must not claim the object
    /// passing over the edge.
    pub lateral_radius: f32,
    /// A neighbourhood is planar when its smallest covariance eigenvalue is at most this
    /// fraction of their sum (default 0.1; both faces of an 8 mm wall within `fit_radius` are at
    /// about 0.07).
    pub planarity: f32,
    /// A point whose neighbourhood's centroid lies farther than this from it along the plane is
    /// on the surface's boundary (a rim, an edge) and gives no patch, m (default 0.004): the
    /// plane of a wall must not extend above the wall's top.
    pub boundary_offset: f32,
    /// Object points needed on each side of a plane (default 2; one noisy point is not a cut).
    pub min_points_per_side: usize,
    /// Depth through a surface allowed for free, m (default 0.003, the judge's tolerance).
    pub free_depth: f32,
    /// How far above its pose a placement is released, less a margin, m (default 0.008; the
    /// judge and the executor release 1 cm above). The object is tested lifted by this much: a
    /// shallow overlap with a floor, a rim or the table is gone once it is released above it,
    /// one with a wall is not.
    pub release_lift: f32,
    /// Beyond the allowed depth the score factor falls linearly to 0 over this much, m
    /// (default 0.003).
    pub falloff: f32,
}

impl Default for OverlapSettings {
    fn default() -> Self {
        OverlapSettings {
            fit_radius: 0.02,
            radius: 0.012,
            lateral_radius: 0.005,
            planarity: 0.1,
            boundary_offset: 0.004,
            min_points_per_side: 2,
            free_depth: 0.003,
            release_lift: 0.008,
            falloff: 0.003,
        }
    }
}

/// How deep one placement cuts into the support and the table, m.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Overlap {
    /// The deepest cut through a planar patch of the support, the object lifted by
    /// `release_lift` (0 when nothing is cut).
    pub support_depth: f32,
    /// Deepest object point below the table, lifted likewise (0 when none is).
    pub table_depth: f32,
}

/// An object cloud in its own frame, indexed once to be tested at many placements
/// ([`SupportSurface::overlap_at`]).
pub struct IndexedObject {
    points: Vec<Point3<f32>>,
    index: PointIndex,
    bounds: Option<(Point3<f32>, Point3<f32>)>,
}

impl std::fmt::Debug for IndexedObject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("IndexedObject")
            .field("points", &self.points.len())
            .field("bounds", &self.bounds)
            .finish_non_exhaustive()
    }
}

impl IndexedObject {
    /// Indexes `points` (the object's frame).
    pub fn new(points: &[Point3<f32>]) -> IndexedObject {
        IndexedObject {
            points: points.to_vec(),
            index: PointIndex::new(points),
            bounds: bounds(points),
        }
    }
}

/// One planar patch of the support: a point, the unit normal of its neighbourhood (sign
/// arbitrary).
#[derive(Clone, Copy, Debug)]
struct Patch {
    point: Point3<f32>,
    normal: Vector3<f32>,
}

/// The support cloud prepared for overlap tests: its planar patches and the table height.
#[derive(Debug, Clone)]
pub struct SupportSurface {
    patches: Vec<Patch>,
    table_z: f32,
    settings: OverlapSettings,
}

impl SupportSurface {
    /// Fits the planar patches of `support` (one per point with a planar neighbourhood); the
    /// table is taken at the lowest support point. `None` for an empty cloud.
    pub fn new(support: &[Point3<f32>], settings: OverlapSettings) -> Option<SupportSurface> {
        let table_z = support.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
        if !table_z.is_finite() {
            return None;
        }
        let index = PointIndex::new(support);
        let patches = support
            .iter()
            .filter_map(|p| {
                let near = index.within(p, settings.fit_radius);
                planar_normal(support, &near, settings.planarity)
                    .filter(|(normal, centroid)| {
                        let d = centroid - p;
                        (d - normal * d.dot(normal)).norm() <= settings.boundary_offset
                    })
                    .map(|(normal, _)| Patch { point: *p, normal })
            })
            .collect();
        Some(SupportSurface {
            patches,
            table_z,
            settings,
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &OverlapSettings {
        &self.settings
    }

    /// Planar patches found (a test and diagnostics figure).
    pub fn patch_count(&self) -> usize {
        self.patches.len()
    }

    /// The table height, m (the support cloud's lowest point).
    pub fn table_z(&self) -> f32 {
        self.table_z
    }

    /// How deep the placed object points `object` (already moved to the placement, same frame
    /// as the support), lifted by `release_lift`, cut into the support and the table.
    pub fn overlap(&self, object: &[Point3<f32>]) -> Overlap {
        self.overlap_at(&IndexedObject::new(object), &Isometry3::identity())
    }

    /// How deep `object` at `placement` (its frame → the support's frame), lifted by
    /// `release_lift`, cuts into the support and the table: [`SupportSurface::overlap`] of the
    /// moved points, computed without moving them. The patches are moved into the object's frame
    /// instead, so the object's index is built once for every placement tested.
    pub fn overlap_at(&self, object: &IndexedObject, placement: &Isometry3<f32>) -> Overlap {
        let s = &self.settings;
        let Some((lo, hi)) = object.bounds else {
            return Overlap::default();
        };
        // Lowest placed point: z of R·p is p · (Rᵀ ẑ).
        let up = placement.rotation.inverse() * Vector3::z();
        let lowest = object
            .points
            .iter()
            .map(|p| p.coords.dot(&up))
            .fold(f32::INFINITY, f32::min)
            + placement.translation.z
            + s.release_lift;
        let table_depth = (self.table_z - lowest).max(0.0);
        // Lifting the object by `release_lift` is lowering the patches by it.
        let to_object = placement.inverse();
        let lift = Vector3::z() * s.release_lift;
        let r = s.radius;
        let near_box = |p: &Point3<f32>| (0..3).all(|k| p[k] >= lo[k] - r && p[k] <= hi[k] + r);
        let mut support_depth = 0.0f32;
        let (mut above, mut below) = (Vec::new(), Vec::new());
        for patch in &self.patches {
            let point = to_object * (patch.point - lift);
            if !near_box(&point) {
                continue;
            }
            let normal = to_object.rotation * patch.normal;
            above.clear();
            below.clear();
            for i in object.index.within(&point, r) {
                let d = object.points[i] - point;
                let offset = d.dot(&normal);
                if (d - normal * offset).norm_squared() > s.lateral_radius * s.lateral_radius {
                    continue;
                }
                if offset > 0.0 {
                    above.push(offset);
                } else {
                    below.push(-offset);
                }
            }
            let depth =
                side_depth(&mut above, s.min_points_per_side).min(side_depth(&mut below, s.min_points_per_side));
            support_depth = support_depth.max(depth);
        }
        Overlap {
            support_depth,
            table_depth,
        }
    }

    /// The factor a stability score is multiplied by for `overlap`: 1 within `free_depth`,
    /// falling linearly to 0 over `falloff` beyond it.
    pub fn score_factor(&self, overlap: &Overlap) -> f64 {
        let s = &self.settings;
        let excess = overlap.support_depth.max(overlap.table_depth) - s.free_depth;
        if excess <= 0.0 {
            1.0
        } else if s.falloff <= 0.0 {
            0.0
        } else {
            f64::from((1.0 - excess / s.falloff).max(0.0))
        }
    }
}

/// The `min_points`-th largest offset on one side (0 with fewer points): a cut must have that
/// many points past the plane, so a single noisy point does not count.
fn side_depth(offsets: &mut [f32], min_points: usize) -> f32 {
    let k = min_points.max(1);
    if offsets.len() < k {
        return 0.0;
    }
    offsets.sort_unstable_by(|a, b| b.total_cmp(a));
    offsets[k - 1]
}

/// The unit normal and the centroid of the points `near` of `points` when they are planar
/// (smallest covariance eigenvalue ≤ `planarity` × their sum), else `None` (also for fewer than 5
/// points).
fn planar_normal(points: &[Point3<f32>], near: &[usize], planarity: f32) -> Option<(Vector3<f32>, Point3<f32>)> {
    if near.len() < 5 {
        return None;
    }
    let n = near.len() as f64;
    let mean = near
        .iter()
        .fold(Vector3::<f64>::zeros(), |s, &i| s + points[i].coords.cast::<f64>())
        / n;
    let cov = near.iter().fold(Matrix3::<f64>::zeros(), |c, &i| {
        let d = points[i].coords.cast::<f64>() - mean;
        c + d * d.transpose()
    }) / n;
    let eig = cov.symmetric_eigen();
    let total: f64 = eig.eigenvalues.iter().sum();
    let (imin, min) =
        eig.eigenvalues.iter().enumerate().fold(
            (0, f64::INFINITY),
            |best, (i, &v)| if v < best.1 { (i, v) } else { best },
        );
    if total <= 0.0 || min > f64::from(planarity) * total {
        return None;
    }
    let normal: Vector3<f64> = eig.eigenvectors.column(imin).into_owned();
    let centroid = Point3::from(mean.cast::<f32>());
    normal.try_normalize(1e-12).map(|v| (v.cast::<f32>(), centroid))
}

fn bounds(points: &[Point3<f32>]) -> Option<(Point3<f32>, Point3<f32>)> {
    let first = points.first()?;
    Some(points.iter().fold((*first, *first), |(lo, hi), p| {
        (
            Point3::new(lo.x.min(p.x), lo.y.min(p.y), lo.z.min(p.z)),
            Point3::new(hi.x.max(p.x), hi.y.max(p.y), hi.z.max(p.z)),
        )
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An open box's cloud, 5 mm points: a 20 × 20 cm floor at z = 0.01 inside 8 mm thick,
    /// 8 cm tall walls (outer faces at x, y = ±0.108, inner faces at ±0.1, flat tops), standing
    /// on the table at z = 0 (the lowest points are the walls' feet).
    fn open_box() -> Vec<Point3<f32>> {
        let mut pts = Vec::new();
        let step = 0.005;
        let n = 41;
        for i in 0..n {
            for j in 0..n {
                let (x, y) = (-0.1 + step * i as f32, -0.1 + step * j as f32);
                pts.push(Point3::new(x, y, 0.01));
            }
        }
        let sides = |pts: &mut Vec<Point3<f32>>, u: f32, v: f32, z: f32| {
            pts.extend([
                Point3::new(-u, v, z),
                Point3::new(u, v, z),
                Point3::new(v, -u, z),
                Point3::new(v, u, z),
            ]);
        };
        for i in 0..n {
            let t = -0.1 + step * i as f32;
            for k in 0..17 {
                let z = step * k as f32;
                if z >= 0.01 {
                    sides(&mut pts, 0.1, t, z);
                }
                sides(&mut pts, 0.108, t, z);
            }
            for w in 0..3 {
                sides(&mut pts, 0.1 + 0.004 * w as f32, t, 0.08);
            }
        }
        pts
    }

    /// A 16 cm rod of radius 1 cm along x, centred at `centre`, 2 mm apart along its length.
    fn rod(centre: Point3<f32>, tilt_deg: f32) -> Vec<Point3<f32>> {
        let (s, c) = tilt_deg.to_radians().sin_cos();
        let mut pts = Vec::new();
        for i in 0..81 {
            let u = -0.08 + 0.002 * i as f32;
            for a in 0..12 {
                let phi = a as f32 * std::f32::consts::TAU / 12.0;
                let (y, z) = (0.01 * phi.cos(), 0.01 * phi.sin());
                // Tilted about y: x' = u c − z s, z' = u s + z c.
                pts.push(Point3::new(
                    centre.x + u * c - z * s,
                    centre.y + y,
                    centre.z + u * s + z * c,
                ));
            }
        }
        pts
    }

    #[test]
    fn a_rod_on_the_floor_does_not_overlap_and_one_through_a_wall_does() {
        let surface = SupportSurface::new(&open_box(), OverlapSettings::default()).unwrap();
        assert!(surface.patch_count() > 1000, "{}", surface.patch_count());
        assert!(surface.table_z().abs() < 1e-6);
        // Lying on the floor: the rod's lowest points touch z = 0.01.
        let resting = surface.overlap(&rod(Point3::new(0.0, 0.0, 0.021), 0.0));
        assert!(
            resting.support_depth < 0.001 && resting.table_depth == 0.0,
            "{resting:?}"
        );
        assert_eq!(surface.score_factor(&resting), 1.0);
        // 5 mm into the floor: released 1 cm above, it drops onto it.
        let shallow = surface.overlap(&rod(Point3::new(0.0, 0.0, 0.016), 0.0));
        assert_eq!(surface.score_factor(&shallow), 1.0, "{shallow:?}");
        // Tilted 30° through the floor: its lower half also goes through the table.
        let sunk = surface.overlap(&rod(Point3::new(0.0, 0.0, 0.01), 30.0));
        assert!(sunk.table_depth > 0.03, "{sunk:?}");
        assert_eq!(surface.score_factor(&sunk), 0.0);
        // Through the +x wall at mid-height, half of it outside the box: a wall allows 3 mm only.
        let through = surface.overlap(&rod(Point3::new(0.1, 0.0, 0.05), 0.0));
        assert!(through.support_depth > 0.006, "{through:?}");
        assert_eq!(surface.score_factor(&through), 0.0);
    }

    #[test]
    fn testing_an_indexed_object_at_a_placement_equals_testing_the_moved_points() {
        let surface = SupportSurface::new(&open_box(), OverlapSettings::default()).unwrap();
        let object = rod(Point3::origin(), 0.0);
        let indexed = IndexedObject::new(&object);
        // Resting on the floor, through a wall, tilted through the floor and table, turned in yaw.
        let placements = [
            Isometry3::translation(0.0, 0.0, 0.021),
            Isometry3::translation(0.1, 0.0, 0.05),
            Isometry3::new(
                Vector3::new(0.0, 0.0, 0.01),
                Vector3::new(0.0, -std::f32::consts::FRAC_PI_6, 0.0),
            ),
            Isometry3::new(Vector3::new(0.05, -0.03, 0.03), Vector3::new(0.1, 0.2, 1.1)),
        ];
        let mut cuts = 0;
        for placement in &placements {
            let moved: Vec<Point3<f32>> = object.iter().map(|p| placement * p).collect();
            let (a, b) = (surface.overlap(&moved), surface.overlap_at(&indexed, placement));
            assert!(
                (a.support_depth - b.support_depth).abs() < 1e-5 && (a.table_depth - b.table_depth).abs() < 1e-5,
                "{placement:?}: moved {a:?}, indexed {b:?}"
            );
            cuts += usize::from(surface.score_factor(&b) == 0.0);
        }
        assert!(cuts >= 2, "the wall and the tilted rod cut: {cuts}");
        assert_eq!(IndexedObject::new(&[]).bounds, None);
        assert_eq!(
            surface.overlap_at(&IndexedObject::new(&[]), &placements[0]),
            Overlap::default()
        );
    }

    #[test]
    fn a_rod_leaning_on_a_rim_is_not_a_cut() {
        let surface = SupportSurface::new(&open_box(), OverlapSettings::default()).unwrap();
        // Tilted 30°, its underside touching the top of the +x wall (z = 0.08) from inside.
        let (s, c) = 30f32.to_radians().sin_cos();
        // The rod's axis passes 1 cm (its radius) above the rim point (0.1, 0, 0.08) along the
        // normal of the axis.
        let centre = Point3::new(0.1 - 0.01 * s - 0.02 * c, 0.0, 0.08 + 0.01 * c - 0.02 * s);
        let leaning = surface.overlap(&rod(centre, 30.0));
        assert!(leaning.support_depth <= 0.003, "{leaning:?}");
        assert_eq!(surface.score_factor(&leaning), 1.0);
    }

    #[test]
    fn the_table_allows_a_shallow_overlap_only() {
        let table: Vec<Point3<f32>> = (0..40 * 40)
            .map(|i| Point3::new(0.005 * (i % 40) as f32, 0.005 * (i / 40) as f32, 0.0))
            .collect();
        let surface = SupportSurface::new(&table, OverlapSettings::default()).unwrap();
        // 5 mm below the table top: allowed (released 1 cm above, it drops onto the table).
        let shallow = surface.overlap(&rod(Point3::new(0.1, 0.1, 0.005), 0.0));
        assert_eq!(shallow.table_depth, 0.0, "{shallow:?}");
        assert_eq!(surface.score_factor(&shallow), 1.0);
        // 2 cm below is rejected.
        let deep = surface.overlap(&rod(Point3::new(0.1, 0.1, -0.01), 0.0));
        assert!((deep.table_depth - 0.012).abs() < 1e-4, "{deep:?}");
        assert_eq!(surface.score_factor(&deep), 0.0);
        let below = Overlap {
            support_depth: 0.0,
            table_depth: 0.0045,
        };
        assert!((surface.score_factor(&below) - 0.5).abs() < 1e-3);
        assert!(SupportSurface::new(&[], OverlapSettings::default()).is_none());
    }
}
