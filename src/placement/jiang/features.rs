//! The Jiang et al. features of a (placement, object cloud, support cloud) triple: how the placed
//! object's points sit over the support's height map and surface normals, and where its centre
//! falls against the support's footprint.
//!
//! **Owns:** [`FEATURE_NAMES`] and [`SceneFeatures`]. **Must not touch:** the SVM and its
//! training (see the parent module), meshes or physics.
//!
//! **Main types:** [`SceneFeatures`].

use crate::geometry::{Frame, PointCloud, PointIndex, Pose, estimate_normals, resample_to};
use crate::placement::{PlacementError, PlacementQuery};
use nalgebra::{Matrix2, Matrix3, Point2, Point3, Vector3};
use std::collections::HashMap;

/// Object points used for the features (the first points of the cloud's FPS order).
pub const OBJECT_POINTS: usize = 256;
/// Support points used for the features.
pub const SUPPORT_POINTS: usize = 1024;
/// Cell of the support height map, m.
pub const HEIGHT_CELL: f64 = 0.005;

/// The features, in order (lengths m; `gap` = object point height above the support surface
/// below it, from the support's height map, or above the floor where the map is empty).
pub const FEATURE_NAMES: [&str; 33] = [
    "gap_min",
    "gap_q05",
    "gap_q25",
    "gap_q50",
    "frac_gap_below_-10mm",
    "frac_gap_below_-3mm",
    "frac_gap_within_5mm",
    "frac_gap_within_10mm",
    "frac_gap_10_30mm",
    "frac_gap_30_100mm",
    "frac_gap_above_100mm",
    "log1p_support_points_within_5mm",
    "log1p_support_points_within_10mm",
    "contact_spread_major",
    "contact_spread_minor",
    "centre_inside_contact_hull",
    "centre_hull_margin",
    "log_contact_hull_area",
    "centre_height_above_contacts",
    "object_extent_z",
    "object_extent_xy",
    "axis1_cos_to_gravity",
    "axis2_cos_to_gravity",
    "axis3_cos_to_gravity",
    "support_normal_z_mean_near",
    "support_normal_z_min_near",
    "frac_support_normals_up_near",
    "frac_object_over_support",
    "object_min_z_above_support_top",
    "centre_xy_distance_to_support_centre",
    "frac_contacts_on_support",
    "contact_height_std",
    "centre_height_above_floor",
];

/// Number of features.
pub const NUM_FEATURES: usize = FEATURE_NAMES.len();

/// The per-query part of the features: the sampled clouds, the support's kd-tree, normals and
/// height map. Build once per query, then call [`SceneFeatures::features`] per placement.
pub struct SceneFeatures {
    object: Vec<Point3<f64>>,
    object_centre: Point3<f64>,
    object_axes: [Vector3<f64>; 3],
    support: Vec<Point3<f32>>,
    support_normals_z: Vec<f32>,
    index: PointIndex,
    heights: HashMap<(i64, i64), f64>,
    floor: f64,
    support_top: f64,
    support_centre: Point2<f64>,
}

fn cell_of(x: f64, y: f64) -> (i64, i64) {
    ((x / HEIGHT_CELL).floor() as i64, (y / HEIGHT_CELL).floor() as i64)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// 2-D convex hull (Andrew's monotone chain), counter-clockwise, no collinear points.
fn convex_hull(mut pts: Vec<Point2<f64>>) -> Vec<Point2<f64>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>| (a - o).perp(&(b - o));
    let chain = |it: &mut dyn Iterator<Item = &Point2<f64>>| {
        let mut h: Vec<Point2<f64>> = Vec::new();
        for p in it {
            while h.len() >= 2 && cross(&h[h.len() - 2], &h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(*p);
        }
        h.pop();
        h
    };
    let mut hull = chain(&mut pts.iter());
    hull.extend(chain(&mut pts.iter().rev()));
    hull
}

/// Signed distance of `p` to a counter-clockwise hull's boundary (positive inside) and its area.
fn hull_margin_area(hull: &[Point2<f64>], p: &Point2<f64>) -> (f64, f64) {
    if hull.len() < 3 {
        let d = hull.iter().map(|h| (h - p).norm()).fold(f64::INFINITY, f64::min);
        return (if d.is_finite() { -d } else { -0.1 }, 0.0);
    }
    let mut margin = f64::INFINITY;
    let mut area = 0.0;
    let mut outside = f64::INFINITY;
    let mut inside = true;
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let e = b - a;
        area += a.coords.perp(&b.coords) / 2.0;
        let len = e.norm().max(1e-12);
        let signed = e.perp(&(p - a)) / len;
        margin = margin.min(signed);
        if signed < 0.0 {
            inside = false;
        }
        let t = ((p - a).dot(&e) / (len * len)).clamp(0.0, 1.0);
        outside = outside.min((a + e * t - p).norm());
    }
    (if inside { margin } else { -outside }, area)
}

fn principal_axes(points: &[Point3<f64>], centre: &Point3<f64>) -> [Vector3<f64>; 3] {
    let cov = points.iter().fold(Matrix3::zeros(), |c, p| {
        let d = p - centre;
        c + d * d.transpose()
    });
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    order.map(|i| eig.eigenvectors.column(i).into_owned())
}

impl SceneFeatures {
    /// Prepares a query; fails when a cloud is empty.
    pub fn new(query: &PlacementQuery) -> Result<SceneFeatures, PlacementError> {
        if query.object.is_empty() {
            return Err(PlacementError::EmptyCloud { which: "object" });
        }
        if query.support.is_empty() {
            return Err(PlacementError::EmptyCloud { which: "support" });
        }
        let object: Vec<Point3<f64>> = resample_to(&query.object.points, OBJECT_POINTS)
            .iter()
            .map(|p| p.cast::<f64>())
            .collect();
        let object_centre = Point3::from(object.iter().map(|p| p.coords).sum::<Vector3<f64>>() / object.len() as f64);
        let object_axes = principal_axes(&object, &object_centre);
        let support = if query.support.len() > SUPPORT_POINTS {
            resample_to(&query.support.points, SUPPORT_POINTS)
        } else {
            query.support.points.clone()
        };
        let n = support.len() as f64;
        let sc = support
            .iter()
            .fold(Vector3::<f64>::zeros(), |s, p| s + p.coords.cast::<f64>())
            / n;
        let mut cloud = PointCloud::new(Frame::world(), support.clone());
        estimate_normals(
            &mut cloud,
            12,
            &Point3::new(sc.x as f32, sc.y as f32, sc.z as f32 + 1.0),
        );
        let support_normals_z = cloud
            .normals
            .map(|ns| ns.iter().map(|v| v.z).collect())
            .unwrap_or_else(|| vec![1.0; support.len()]);
        let floor = support.iter().map(|p| p.z as f64).fold(f64::INFINITY, f64::min);
        let support_top = support.iter().map(|p| p.z as f64).fold(f64::NEG_INFINITY, f64::max);
        let mut raw: HashMap<(i64, i64), f64> = HashMap::new();
        for p in &support {
            let h = raw.entry(cell_of(p.x as f64, p.y as f64)).or_insert(f64::NEG_INFINITY);
            *h = h.max(p.z as f64);
        }
        // Close one-cell holes: a cell's height is the highest of its 3 × 3 neighbourhood.
        let mut heights = HashMap::with_capacity(raw.len() * 3);
        for &(cx, cy) in raw.keys() {
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let key = (cx + dx, cy + dy);
                    if heights.contains_key(&key) {
                        continue;
                    }
                    let mut h = f64::NEG_INFINITY;
                    for ex in -1..=1 {
                        for ey in -1..=1 {
                            if let Some(v) = raw.get(&(key.0 + ex, key.1 + ey)) {
                                h = h.max(*v);
                            }
                        }
                    }
                    heights.insert(key, h);
                }
            }
        }
        Ok(SceneFeatures {
            index: PointIndex::new(&support),
            object,
            object_centre,
            object_axes,
            support,
            support_normals_z,
            heights,
            floor,
            support_top,
            support_centre: Point2::new(sc.x, sc.y),
        })
    }

    fn surface_below(&self, x: f64, y: f64) -> (f64, bool) {
        match self.heights.get(&cell_of(x, y)) {
            Some(&h) if h > self.floor + 0.005 => (h, true),
            Some(&h) => (h.max(self.floor), false),
            None => (self.floor, false),
        }
    }

    /// The raw (not standardised) features of placement `T`, in [`FEATURE_NAMES`] order.
    pub fn features(&self, placement: &Pose) -> [f64; NUM_FEATURES] {
        let q: Vec<Point3<f64>> = self.object.iter().map(|p| placement * p).collect();
        let centre = placement * self.object_centre;
        let n = q.len() as f64;
        let mut gaps = Vec::with_capacity(q.len());
        let mut over_support = 0usize;
        let mut contacts: Vec<(Point3<f64>, bool)> = Vec::new();
        for p in &q {
            let (h, on_support) = self.surface_below(p.x, p.y);
            let d = p.z - h;
            gaps.push(d);
            if self.heights.contains_key(&cell_of(p.x, p.y)) {
                over_support += 1;
            }
            if d <= 0.01 {
                contacts.push((*p, on_support));
            }
        }
        let frac = |f: &dyn Fn(f64) -> bool| gaps.iter().filter(|&&d| f(d)).count() as f64 / n;
        let mut sorted = gaps.clone();
        sorted.sort_by(f64::total_cmp);

        let mut near5 = vec![false; self.support.len()];
        let mut near10 = vec![false; self.support.len()];
        for p in &q {
            let pf = Point3::new(p.x as f32, p.y as f32, p.z as f32);
            for i in self.index.within(&pf, 0.01) {
                near10[i] = true;
                if (self.support[i] - pf).norm() <= 0.005 {
                    near5[i] = true;
                }
            }
        }
        let count5 = near5.iter().filter(|&&b| b).count();
        let near_nz: Vec<f64> = near10
            .iter()
            .zip(&self.support_normals_z)
            .filter(|(b, _)| **b)
            .map(|(_, z)| *z as f64)
            .collect();

        let cxy: Vec<Point2<f64>> = contacts.iter().map(|(p, _)| Point2::new(p.x, p.y)).collect();
        let (spread_major, spread_minor) = if cxy.len() >= 2 {
            let m = cxy.iter().map(|p| p.coords).sum::<nalgebra::Vector2<f64>>() / cxy.len() as f64;
            let cov = cxy.iter().fold(Matrix2::zeros(), |c, p| {
                let d = p.coords - m;
                c + d * d.transpose()
            }) / cxy.len() as f64;
            let e = cov.symmetric_eigen().eigenvalues;
            (e.max().max(0.0).sqrt(), e.min().max(0.0).sqrt())
        } else {
            (0.0, 0.0)
        };
        let hull = convex_hull(cxy);
        let (margin, area) = hull_margin_area(&hull, &Point2::new(centre.x, centre.y));
        let min_z = q.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let max_z = q.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let (mut lo, mut hi) = (
            Point2::new(f64::INFINITY, f64::INFINITY),
            Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for p in &q {
            lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        let contact_z: Vec<f64> = contacts.iter().map(|(p, _)| p.z).collect();
        let (cz_mean, cz_std) = if contact_z.is_empty() {
            (min_z, 0.0)
        } else {
            let m = contact_z.iter().sum::<f64>() / contact_z.len() as f64;
            let v = contact_z.iter().map(|z| (z - m) * (z - m)).sum::<f64>() / contact_z.len() as f64;
            (m, v.sqrt())
        };
        let axes = self.object_axes.map(|a| (placement.rotation * a).z.abs());
        [
            sorted[0],
            quantile(&sorted, 0.05),
            quantile(&sorted, 0.25),
            quantile(&sorted, 0.5),
            frac(&|d| d < -0.01),
            frac(&|d| d < -0.003),
            frac(&|d| d.abs() <= 0.005),
            frac(&|d| d.abs() <= 0.01),
            frac(&|d| d > 0.01 && d <= 0.03),
            frac(&|d| d > 0.03 && d <= 0.1),
            frac(&|d| d > 0.1),
            (count5 as f64).ln_1p(),
            (near_nz.len() as f64).ln_1p(),
            spread_major,
            spread_minor,
            if margin > 0.0 { 1.0 } else { 0.0 },
            margin.clamp(-0.1, 0.1),
            (area + 1e-6).ln(),
            centre.z - cz_mean,
            max_z - min_z,
            (hi - lo).norm(),
            axes[0],
            axes[1],
            axes[2],
            if near_nz.is_empty() {
                0.0
            } else {
                near_nz.iter().sum::<f64>() / near_nz.len() as f64
            },
            near_nz.iter().copied().fold(f64::INFINITY, f64::min).clamp(-1.0, 1.0)
                * f64::from(u8::from(!near_nz.is_empty())),
            if near_nz.is_empty() {
                0.0
            } else {
                near_nz.iter().filter(|&&z| z > 0.9).count() as f64 / near_nz.len() as f64
            },
            over_support as f64 / n,
            (min_z - self.support_top).clamp(-0.3, 0.3),
            (Point2::new(centre.x, centre.y) - self.support_centre).norm(),
            if contacts.is_empty() {
                0.0
            } else {
                contacts.iter().filter(|(_, s)| *s).count() as f64 / contacts.len() as f64
            },
            cz_std,
            (centre.z - self.floor).clamp(-0.3, 0.3),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_margin_is_positive_inside_and_negative_outside() {
        let sq = convex_hull(vec![
            Point2::new(0.0, 0.0),
            Point2::new(1.0, 0.0),
            Point2::new(1.0, 1.0),
            Point2::new(0.0, 1.0),
            Point2::new(0.5, 0.5),
        ]);
        assert_eq!(sq.len(), 4);
        let (m, a) = hull_margin_area(&sq, &Point2::new(0.5, 0.25));
        assert!((m - 0.25).abs() < 1e-12 && (a - 1.0).abs() < 1e-12, "{m} {a}");
        let (m, _) = hull_margin_area(&sq, &Point2::new(2.0, 0.5));
        assert!((m + 1.0).abs() < 1e-12, "{m}");
    }

    fn slab(z0: f32, half: f32, step: f32) -> Vec<Point3<f32>> {
        let k = (2.0 * half / step) as i32;
        let mut pts = Vec::new();
        for i in 0..=k {
            for j in 0..=k {
                pts.push(Point3::new(-half + i as f32 * step, -half + j as f32 * step, z0));
            }
        }
        pts
    }

    #[test]
    fn features_separate_resting_floating_and_penetrating() {
        // A flat 4 cm plate on a 20 cm floor patch.
        let query = PlacementQuery {
            object: PointCloud::new(Frame::world(), slab(0.0, 0.02, 0.002)),
            support: PointCloud::new(Frame::world(), slab(0.0, 0.1, 0.005)),
        };
        let s = SceneFeatures::new(&query).unwrap();
        let idx = |name: &str| FEATURE_NAMES.iter().position(|n| *n == name).unwrap();
        let rest = s.features(&Pose::translation(0.0, 0.0, 0.001));
        let high = s.features(&Pose::translation(0.0, 0.0, 0.2));
        let sunk = s.features(&Pose::translation(0.0, 0.0, -0.02));
        assert!(rest[idx("frac_gap_within_5mm")] > 0.9);
        assert_eq!(rest[idx("centre_inside_contact_hull")], 1.0);
        assert!(high[idx("frac_gap_above_100mm")] > 0.9 && high[idx("frac_gap_within_5mm")] == 0.0);
        assert!(sunk[idx("gap_min")] < -0.015 && sunk[idx("frac_gap_below_-10mm")] > 0.9);
        assert!(rest[idx("support_normal_z_mean_near")] > 0.9);
        assert!(rest.iter().chain(&high).chain(&sunk).all(|v| v.is_finite()));
    }
}
