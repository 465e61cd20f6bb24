//! Antipodal contact pairs on a partial cloud and the approach directions about their contact
//! line.
//!
//! **Owns:** the prepared cloud (down-sampled points, unoriented normals, kd-tree), the
//! friction-cone test, the mass estimate gravity's torque is taken over, the pair quality and the
//! order of approach directions. **Must not touch:** collision and reachability (see
//! [`super::validity`]), physics, files.
//!
//! **Main types:** [`PreparedCloud`], [`MassEstimate`], [`ContactPair`]; functions
//! [`contact_pairs`], [`approach_directions`].
//!
//! Normals of a fused partial cloud cannot be oriented reliably (several viewpoints, concave
//! objects), so the test treats them as unoriented lines: a pair `(p, q)` is antipodal when the
//! line through `p` and `q` lies within the friction cone `atan(μ)` of both normals' lines. The
//! own-cloud collision test of the fingers (in [`super::validity`]) then rejects the pairs that
//! no finger could reach from outside (for example two inner faces of one wall).

use super::{GraspError, GraspSettings, MIN_CLOUD_POINTS};
use crate::geometry::{PointCloud, PointIndex, estimate_normals, farthest_point_sample, voxel_downsample};
use nalgebra::{Matrix3, Point3, Vector3};
use std::collections::{HashMap, HashSet};

/// Weights of the pair quality (they sum to 1): antipodality, centrality, support, width.
const W_ANTIPODAL: f64 = 0.45;
const W_CENTRAL: f64 = 0.30;
const W_SUPPORT: f64 = 0.15;
const W_WIDTH: f64 = 0.10;
/// Weight of the torque the pads' faces resist against the torsion about the closing line, which
/// only friction resists: a face spreads its normal force over the pad's length, friction acts
/// over a contact patch a few millimetres across. Chosen on the training objects with the
/// volume's [`MassEstimate`] (seeds 0 and 1, held of 783 / 791): 0.10 held 695 / 708, 0 697 /
/// 708, 0.15 693 / 706, 0.25 691 / 700, 0.40 682 / 693. Kept above 0 because a face's resistance
/// is finite: a heavy box held by one wall tilts in the pads.
const W_FACE_TORQUE: f64 = 0.10;
/// Largest |cos| between a closing line and the vertical: a nearly vertical pinch puts one pad
/// under a surface the cameras above never see, so nothing checks the path that pad comes in on
/// (of the training objects' top-10 grasps, seeds 0 and 1, 4 of the 17 such held, all on bowls,
/// against 86 % of the rest).
const MAX_VERTICAL_CLOSING_COS: f32 = 0.9;
/// Support points (within `support_radius`) at which a contact counts as fully supported.
const FULL_SUPPORT: usize = 6;

/// A cloud ready for pair search: the voxel-averaged points, at most `max_points` of them
/// (farthest-point sampled), one unit (unoriented) normal per point, the anchors (at most
/// `anchors` farthest-point-sampled indices), a kd-tree, the centroid and the largest distance of
/// a point from it.
pub struct PreparedCloud {
    /// Indices of the anchor points, increasing.
    pub anchors: Vec<usize>,
    /// The points, object frame, m.
    pub points: Vec<Point3<f32>>,
    /// Unit normals, one per point (sign meaningless).
    pub normals: Vec<Vector3<f32>>,
    /// Number of points within `support_radius` of each point (itself included).
    pub support: Vec<usize>,
    /// kd-tree over `points`.
    pub index: PointIndex,
    /// Centroid of the points, m.
    pub centroid: Point3<f64>,
    /// Largest distance of a point from the centroid, m (> 0).
    pub radius: f64,
    /// Covariance of the points about the centroid, m² (the fallback of
    /// [`PreparedCloud::mass_estimate`] for a cloud on one plane).
    pub covariance: Matrix3<f64>,
}

impl PreparedCloud {
    /// Averages `cloud` (any frame; the result is in the same frame) over voxels of
    /// `settings.voxel`, down-samples it to `settings.max_points` by farthest-point sampling,
    /// estimates normals (those of the cloud are kept when it has one per point and no voxel
    /// filter applies), picks the anchors and counts each point's support. Fails on fewer than [`MIN_CLOUD_POINTS`] points or a
    /// non-finite coordinate.
    pub fn new(cloud: &PointCloud, settings: &GraspSettings) -> Result<PreparedCloud, GraspError> {
        settings.validate()?;
        if cloud.len() < MIN_CLOUD_POINTS {
            return Err(GraspError::TooFewPoints {
                points: cloud.len(),
                expected: MIN_CLOUD_POINTS,
            });
        }
        if let Some(index) = cloud
            .points
            .iter()
            .position(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            let p = cloud.points[index];
            return Err(GraspError::NonFinitePoint {
                index,
                value: [p.x, p.y, p.z],
            });
        }
        let voxelled;
        let source = if settings.voxel > 0.0 {
            let points = voxel_downsample(&cloud.points, settings.voxel as f32);
            voxelled = PointCloud::new(cloud.frame.clone(), points);
            &voxelled
        } else {
            cloud
        };
        if source.len() < MIN_CLOUD_POINTS {
            return Err(GraspError::TooFewPoints {
                points: source.len(),
                expected: MIN_CLOUD_POINTS,
            });
        }
        let picked = if source.len() > settings.max_points {
            let mut idx = farthest_point_sample(&source.points, settings.max_points);
            idx.sort_unstable();
            idx
        } else {
            (0..source.len()).collect()
        };
        let mut sub = source.select(&picked);
        let has_normals = sub
            .normals
            .as_ref()
            .is_some_and(|n| n.len() == sub.len() && n.iter().all(|v| v.iter().all(|c| c.is_finite())));
        if !has_normals {
            // Orientation is ignored (unoriented test), any viewpoint does.
            let centroid = sub.centroid().unwrap_or_else(Point3::origin);
            estimate_normals(&mut sub, settings.normal_neighbours, &(centroid + Vector3::z()));
        }
        let normals: Vec<Vector3<f32>> = sub
            .normals
            .take()
            .unwrap_or_default()
            .into_iter()
            .map(|n| n.try_normalize(1e-12).unwrap_or(Vector3::z()))
            .collect();
        let index = PointIndex::new(&sub.points);
        let r = settings.support_radius as f32;
        let support = sub.points.iter().map(|p| index.within(p, r).len()).collect();
        let n = sub.len() as f64;
        let centroid = Point3::from(
            sub.points
                .iter()
                .fold(Vector3::<f64>::zeros(), |s, p| s + p.coords.cast::<f64>())
                / n,
        );
        let radius = sub
            .points
            .iter()
            .map(|p| (p.cast::<f64>() - centroid).norm())
            .fold(0.0, f64::max)
            .max(1e-6);
        let covariance = sub.points.iter().fold(Matrix3::<f64>::zeros(), |s, p| {
            let d = p.cast::<f64>() - centroid;
            s + d * d.transpose()
        }) / n;
        let anchors = if sub.len() > settings.anchors {
            let mut idx = farthest_point_sample(&sub.points, settings.anchors);
            idx.sort_unstable();
            idx.dedup();
            idx
        } else {
            (0..sub.len()).collect()
        };
        Ok(PreparedCloud {
            anchors,
            points: sub.points,
            normals,
            support,
            index,
            centroid,
            radius,
            covariance,
        })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Point `i` in double precision.
    pub fn point(&self, i: usize) -> Point3<f64> {
        self.points[i].cast::<f64>()
    }

    /// The volume under the seen surface for gravity along `down` (unit, cloud frame): columns
    /// 6 mm across (`MASS_COLUMN`), each solid from the cloud's lowest point up to the highest
    /// point in it. Falls back to the points' centroid and covariance when that volume is empty
    /// (every point at one height).
    pub fn mass_estimate(&self, down: &Vector3<f64>) -> MassEstimate {
        let of_points = MassEstimate {
            centroid: self.centroid,
            covariance: self.covariance,
        };
        let Some(down) = down.try_normalize(1e-12) else {
            return of_points;
        };
        let helper = if down.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let e1 = down.cross(&helper).normalize();
        let e2 = down.cross(&e1);
        let up = -down;
        let floor = self
            .points
            .iter()
            .map(|p| p.cast::<f64>().coords.dot(&up))
            .fold(f64::INFINITY, f64::min);
        let mut columns: HashMap<(i64, i64), Column> = HashMap::new();
        for p in &self.points {
            let c = p.cast::<f64>().coords;
            let (a, b, h) = (c.dot(&e1), c.dot(&e2), c.dot(&up));
            let key = ((a / MASS_COLUMN).floor() as i64, (b / MASS_COLUMN).floor() as i64);
            let column = columns.entry(key).or_insert(Column {
                sum_a: 0.0,
                sum_b: 0.0,
                count: 0,
                top: f64::NEG_INFINITY,
            });
            column.sum_a += a;
            column.sum_b += b;
            column.count += 1;
            column.top = column.top.max(h);
        }
        // Sorted, so the sums below do not depend on the map's order.
        let mut keys: Vec<(i64, i64)> = columns.keys().copied().collect();
        keys.sort_unstable();
        // (centre, height); a column's volume is its height times the (equal) cell area.
        let solids: Vec<(Vector3<f64>, f64)> = keys
            .iter()
            .map(|k| &columns[k])
            .map(|c| {
                let n = c.count as f64;
                let height = c.top - floor;
                (
                    e1 * (c.sum_a / n) + e2 * (c.sum_b / n) + up * (floor + 0.5 * height),
                    height,
                )
            })
            .filter(|&(_, height)| height > 0.0)
            .collect();
        let total: f64 = solids.iter().map(|s| s.1).sum();
        if total <= 1e-9 {
            return of_points;
        }
        let centroid = solids.iter().fold(Vector3::zeros(), |s, (m, h)| s + m * *h) / total;
        // Each column adds its offset's spread plus its own: a square cell across, a uniform
        // segment of its height along `up`.
        let in_cell = (e1 * e1.transpose() + e2 * e2.transpose()) * (MASS_COLUMN * MASS_COLUMN / 12.0);
        let covariance = solids.iter().fold(Matrix3::zeros(), |s, (m, h)| {
            let d = m - centroid;
            s + (d * d.transpose() + in_cell + up * up.transpose() * (h * h / 12.0)) * *h
        }) / total;
        MassEstimate {
            centroid: Point3::from(centroid),
            covariance,
        }
    }
}

/// Where the object's weight may act, estimated from its cloud for a given `down`: the centroid
/// and covariance of the volume under the seen surface (each column of the cloud, seen from
/// above, solid from the lowest point up to its highest), in the cloud's frame.
///
/// Why a volume, not the points: a cloud samples surface, and a thin handle has as much surface
/// per length as a bulky head has per length of its top, while the head holds several times the
/// material (a hammer's surface points centre on its handle; its volume centres near the head).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassEstimate {
    /// Centre of the estimated volume, m.
    pub centroid: Point3<f64>,
    /// Covariance of the estimated volume about `centroid`, m².
    pub covariance: Matrix3<f64>,
}

/// Edge of the columns of [`PreparedCloud::mass_estimate`], m (coarser than the 3 mm voxels,
/// so a column holds a few points and its top is not one noisy sample).
const MASS_COLUMN: f64 = 0.006;

/// One column of [`PreparedCloud::mass_estimate`]: the sums of its points' in-plane
/// coordinates, their number and the highest point's height.
struct Column {
    sum_a: f64,
    sum_b: f64,
    count: usize,
    top: f64,
}

/// Two cloud points that pass the friction-cone test, in the cloud's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactPair {
    /// Index of the first contact in the prepared cloud.
    pub i: usize,
    /// Index of the second contact.
    pub j: usize,
    /// First contact, m (for an antipodal pair, cloud point `i` moved onto the closing line
    /// through the two points' midpoint).
    pub p: Point3<f64>,
    /// Second contact, m (likewise for point `j`).
    pub q: Point3<f64>,
    /// The larger of the two angles between a normal's line and the line between the points, rad
    /// (≤ `atan(μ)`).
    pub angle: f64,
    /// The pair quality in [0, 1] (see [`contact_pairs`]).
    pub quality: f64,
    /// For a footprint pinch ([`super::edge::edge_pairs`]): the distance from the contacts to the
    /// pad tips along the approach that puts the tips at the fingertip limit, m. `None` for an
    /// antipodal pair, which tries the pads centred and `pad_tip_margin` from the tips.
    pub tip_margin: Option<f64>,
}

impl ContactPair {
    /// Distance between the contacts, m.
    pub fn width(&self) -> f64 {
        (self.q - self.p).norm()
    }
}

/// The antipodal pairs of `cloud`, best first, at most `settings.max_pairs`.
///
/// A pair qualifies when its width lies in `[min_width, max_width]` (`max_width` is the widest
/// contact distance the gripper can take with its clearance: stroke − 2 · clearance) and the
/// line between the points is within `atan(μ)` of both (unoriented) normals. The pads close along
/// the normals' mean (`closing_line`): the contacts keep their midpoint and distance and lie on
/// that line, which must be more than about 26° from the vertical (`MAX_VERTICAL_CLOSING_COS`).
/// Every anchor is paired with its
/// best partner among all kept points, and of pairs whose midpoints fall in the same cell of edge
/// `2 · support_radius` only the best, so the list spreads over the object.
///
/// Quality = 0.45 · antipodality + 0.30 · centrality + 0.15 · support + 0.10 · width margin, where
/// antipodality = 1 − angle / atan(μ); centrality = 1 − (τ∥ + τ⊥ / 10) / radius, where τ is
/// gravity's torque about the midpoint per unit weight, `(c − midpoint) × down` (`down` the
/// world's −z in the cloud's frame), τ∥ its part about the closing line (resisted by friction
/// alone) and τ⊥ the rest (resisted by the pads' faces), each the root mean square over a centre
/// of mass `c` spread as the volume under the seen surface is ([`PreparedCloud::mass_estimate`]:
/// a cloud shows shape, not density, and its points crowd on thin parts, so a hammer's surface
/// points centre on its handle while its volume lies nearer the head); support = min(1, n / 6)
/// with n the fewer cloud points within `support_radius` of either contact (isolated noisy
/// points score low); width margin = 1 − width / max_width.
pub fn contact_pairs(
    cloud: &PreparedCloud,
    max_width: f64,
    down: &Vector3<f64>,
    settings: &GraspSettings,
) -> Vec<ContactPair> {
    contact_pairs_for_mass(cloud, max_width, down, &cloud.mass_estimate(down), settings)
}

/// [`contact_pairs`] with the cloud's [`PreparedCloud::mass_estimate`] for `down` computed by the
/// caller, who shares it with [`super::edge::edge_pairs`].
pub fn contact_pairs_for_mass(
    cloud: &PreparedCloud,
    max_width: f64,
    down: &Vector3<f64>,
    mass: &MassEstimate,
    settings: &GraspSettings,
) -> Vec<ContactPair> {
    let cone = settings.cone_half_angle();
    let cos_cone = cone.cos() as f32;
    let min_w = settings.min_width as f32;
    let max_w = max_width as f32;
    if max_w <= min_w || cloud.is_empty() {
        return Vec::new();
    }
    let down32: Vector3<f32> = down.cast();
    let mut best: Vec<Option<ContactPair>> = vec![None; cloud.anchors.len()];
    for (slot, &i) in best.iter_mut().zip(&cloud.anchors) {
        let (pi, ni) = (&cloud.points[i], &cloud.normals[i]);
        for j in cloud.index.within(pi, max_w) {
            if j == i {
                continue;
            }
            let d = cloud.points[j] - pi;
            let w = d.norm();
            if w < min_w || w > max_w {
                continue;
            }
            let u = d / w;
            let nj = &cloud.normals[j];
            let ci = ni.dot(&u).abs();
            let cj = nj.dot(&u).abs();
            if ci < cos_cone || cj < cos_cone {
                continue;
            }
            let closing = closing_line(ni, nj, &u);
            if closing.dot(&down32).abs() > MAX_VERTICAL_CLOSING_COS {
                continue;
            }
            let angle = (ci.min(cj).min(1.0) as f64).acos();
            let (a, b, closing) = if i < j { (i, j, closing) } else { (j, i, -closing) };
            let pair = score(cloud, mass, a, b, &closing.cast(), angle, cone, max_width, down);
            if slot.is_none_or(|best| pair.quality > best.quality) {
                *slot = Some(pair);
            }
        }
    }
    let mut pairs: Vec<ContactPair> = best.into_iter().flatten().collect();
    pairs.sort_by(|a, b| b.quality.total_cmp(&a.quality).then((a.i, a.j).cmp(&(b.i, b.j))));
    pairs.dedup_by(|a, b| (a.i, a.j) == (b.i, b.j));
    // `dedup_by` removes only neighbours; equal pairs have equal quality and sort together.
    let cell = 2.0 * settings.support_radius;
    let mut seen = HashSet::new();
    pairs.retain(|pair| {
        let m = nalgebra::center(&pair.p, &pair.q);
        let key = (
            (m.x / cell).floor() as i64,
            (m.y / cell).floor() as i64,
            (m.z / cell).floor() as i64,
        );
        seen.insert(key)
    });
    pairs.truncate(settings.max_pairs);
    pairs
}

/// The direction the pads close along for contacts whose unoriented normals are `ni`, `nj` and
/// whose points lie along `u` (unit): the normals' mean, oriented along `u`.
///
/// Why not `u` itself: across a wall a few millimetres thick, the depth noise of the two points
/// (about 1 mm at the working distance) tilts the line between them by 10–20°, and a flat pad
/// closing along that line meets a flat wall on its edge. The normals, each fitted over a
/// neighbourhood, follow the wall (on the training objects, seeds 0 and 1, box pinches whose
/// line between the points was tilted ≥ 0.2 from the horizontal held 14 of 35, against 139 of
/// 143 of the others). Falls back to `u` when the normals cancel.
fn closing_line(ni: &Vector3<f32>, nj: &Vector3<f32>, u: &Vector3<f32>) -> Vector3<f32> {
    let mean = ni * ni.dot(u).signum() + nj * nj.dot(u).signum();
    mean.try_normalize(1e-6).unwrap_or(*u)
}

#[allow(clippy::too_many_arguments)]
fn score(
    cloud: &PreparedCloud,
    mass: &MassEstimate,
    i: usize,
    j: usize,
    closing: &Vector3<f64>,
    angle: f64,
    cone: f64,
    max_width: f64,
    down: &Vector3<f64>,
) -> ContactPair {
    // The contacts keep their midpoint and distance and turn onto the closing line.
    let (a, b) = (cloud.point(i), cloud.point(j));
    let mid = nalgebra::center(&a, &b);
    let half = 0.5 * (b - a).norm();
    let p = mid - closing * half;
    let q = mid + closing * half;
    let antipodal = (1.0 - angle / cone).clamp(0.0, 1.0);
    ContactPair {
        i,
        j,
        p,
        q,
        angle,
        quality: pair_quality(cloud, mass, i, j, &p, &q, antipodal, max_width, down),
        tip_margin: None,
    }
}

/// The pair quality of [`contact_pairs`] for contacts `p`, `q` (cloud frame) whose support is
/// counted at cloud points `i`, `j`, given the antipodality term in [0, 1] and the cloud's
/// [`PreparedCloud::mass_estimate`] for `down`.
#[allow(clippy::too_many_arguments)]
pub(super) fn pair_quality(
    cloud: &PreparedCloud,
    mass: &MassEstimate,
    i: usize,
    j: usize,
    p: &Point3<f64>,
    q: &Point3<f64>,
    antipodal: f64,
    max_width: f64,
    down: &Vector3<f64>,
) -> f64 {
    let mid = nalgebra::center(p, q);
    // Gravity's torque about the grasp per unit weight: the part about the closing line only
    // friction resists (torsion), the rest the pads' faces.
    let torque = (mass.centroid - mid).cross(down);
    let u = (q - p).try_normalize(1e-12).unwrap_or_else(Vector3::y);
    // Root mean squares over the centre of mass spread as the volume is: (c − m) × down · u is
    // (c − m) · (down × u), whose mean square adds the volume's variance along `down × u`.
    let lever = down.cross(&u);
    let torsion = (torque.dot(&u).powi(2) + lever.dot(&(mass.covariance * lever)).max(0.0)).sqrt();
    let spread = mass.covariance.trace() - down.dot(&(mass.covariance * down));
    let rest = (torque.norm_squared() + spread - torsion * torsion).max(0.0).sqrt();
    let central = (1.0 - (torsion + W_FACE_TORQUE * rest) / cloud.radius).clamp(0.0, 1.0);
    let support = (cloud.support[i].min(cloud.support[j]) as f64 / FULL_SUPPORT as f64).min(1.0);
    let margin = (1.0 - (q - p).norm() / max_width).clamp(0.0, 1.0);
    W_ANTIPODAL * antipodal + W_CENTRAL * central + W_SUPPORT * support + W_WIDTH * margin
}

/// The `n` approach directions evenly spaced (2π/n apart) in the plane perpendicular to the
/// contact line `q − p`, each with its cosine to `preferred` (a unit direction in the same frame,
/// usually the world's −z so the hand comes from above), ordered from the one closest to
/// `preferred` outwards (0, +1, −1, +2, −2, … steps). When `preferred` is parallel to the line,
/// the first direction is an arbitrary perpendicular. Returns nothing for coincident contacts.
pub fn approach_directions(
    p: &Point3<f64>,
    q: &Point3<f64>,
    preferred: &Vector3<f64>,
    n: usize,
) -> Vec<(Vector3<f64>, f64)> {
    let Some(u) = (q - p).try_normalize(1e-12) else {
        return Vec::new();
    };
    let along = preferred - u * preferred.dot(&u);
    let a0 = along.try_normalize(1e-9).unwrap_or_else(|| {
        let helper = if u.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        u.cross(&helper).normalize()
    });
    let b = u.cross(&a0);
    let mut order = Vec::with_capacity(n);
    order.push(0usize);
    for s in 1..=n / 2 {
        order.push(s);
        if n - s != s {
            order.push(n - s);
        }
    }
    order
        .into_iter()
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / n as f64;
            let d = a0 * t.cos() + b * t.sin();
            (d, d.dot(preferred))
        })
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geometry::Frame;

    /// Points on the faces of an axis-aligned box of half extents `h`, spacing `s`.
    pub(crate) fn box_cloud(h: [f32; 3], s: f32) -> PointCloud {
        let mut pts = Vec::new();
        let steps = |e: f32| ((2.0 * e / s).round() as i32).max(1);
        for axis in 0..3 {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            for sign in [-1.0f32, 1.0] {
                for i in 0..=steps(h[a]) {
                    for j in 0..=steps(h[b]) {
                        let mut p = [0.0f32; 3];
                        p[axis] = sign * h[axis];
                        p[a] = -h[a] + 2.0 * h[a] * i as f32 / steps(h[a]) as f32;
                        p[b] = -h[b] + 2.0 * h[b] * j as f32 / steps(h[b]) as f32;
                        pts.push(Point3::new(p[0], p[1], p[2]));
                    }
                }
            }
        }
        PointCloud::new(Frame::named("object"), pts)
    }

    #[test]
    fn box_pairs_span_the_narrow_faces() {
        // A 0.03 × 0.12 × 0.08 box: only x-pairs (0.03 m) fit an 0.069 m jaw; the z-pairs
        // (0.08 m) and y-pairs (0.12 m) never do.
        let settings = GraspSettings::default();
        let cloud = PreparedCloud::new(&box_cloud([0.015, 0.06, 0.04], 0.004), &settings).unwrap();
        let pairs = contact_pairs(&cloud, 0.069, &-Vector3::z(), &settings);
        assert!(!pairs.is_empty());
        for pair in &pairs {
            let d = pair.q - pair.p;
            let w = d.norm();
            assert!(w <= 0.069 + 1e-6 && w >= settings.min_width, "width {w}");
            assert!(pair.angle <= settings.cone_half_angle() + 1e-9);
            assert!(d.y.abs() / w < 0.5, "a pair along the long axis: {pair:?}");
            assert!(d.z.abs() / w < 0.5, "a pair across the 0.08 m height: {pair:?}");
            assert!((0.0..=1.0).contains(&pair.quality));
        }
        assert!(pairs.windows(2).all(|w| w[0].quality >= w[1].quality));
        // The best pair crosses the thinnest dimension near the centre.
        let best = pairs[0];
        assert!((best.width() - 0.03).abs() < 0.005, "{best:?}");
    }

    #[test]
    fn a_heavy_head_is_grasped_across_its_thickness_not_the_handle_by_the_centroid() {
        // A hammer's outline: a 0.237 m handle (0.025 wide, 0.02 tall) along x ending in a head
        // 0.026 m thick along x and 0.1 m long along y. Most points lie on the handle, so their
        // centroid is on it; a pinch across the handle there turns about its closing line if the
        // mass sits in the head. Across the head's thickness the closing line runs along the
        // handle, and whatever the density along x, gravity's pull turns the object about a line
        // the pads' faces resist.
        let settings = GraspSettings::default();
        let mut handle = box_cloud([0.1185, 0.0125, 0.01], 0.004);
        handle
            .points
            .iter_mut()
            .for_each(|p| *p += Vector3::new(0.1185, 0.0, 0.01));
        let mut head = box_cloud([0.013, 0.05, 0.013], 0.004);
        head.points
            .iter_mut()
            .for_each(|p| *p += Vector3::new(0.25, 0.0, 0.013));
        handle.points.extend(head.points);
        let cloud = PreparedCloud::new(&handle, &settings).unwrap();
        assert!(
            cloud.centroid.x < 0.2,
            "the centroid lies on the handle: {}",
            cloud.centroid
        );
        let pairs = contact_pairs(&cloud, 0.069, &-Vector3::z(), &settings);
        // A hand from above takes the pairs that close near the horizontal.
        let horizontal = |pair: &&ContactPair| (pair.q - pair.p).normalize().z.abs() < 0.5;
        let best = pairs.iter().find(horizontal).expect("horizontal pairs");
        let u = (best.q - best.p).normalize();
        let mid = nalgebra::center(&best.p, &best.q);
        assert!(u.x.abs() > 0.9, "the best pair closes along the handle: {best:?}");
        assert!(mid.x > 0.23, "the best pair is on the head: {best:?}");
    }

    #[test]
    fn the_mass_estimate_follows_volume_not_surface() {
        // A thin handle (0.2 × 0.02 × 0.006 m) ending in a bulky head (0.03 × 0.08 × 0.03 m):
        // about as much surface each, but the head holds three times the handle's volume. The
        // volume's centre is at x = 0.186 m; the points' centroid stays near 0.16 m.
        let settings = GraspSettings::default();
        let mut cloud = box_cloud([0.1, 0.01, 0.003], 0.003);
        cloud
            .points
            .iter_mut()
            .for_each(|p| *p += Vector3::new(0.1, 0.0, 0.003));
        let mut head = box_cloud([0.015, 0.04, 0.015], 0.003);
        head.points
            .iter_mut()
            .for_each(|p| *p += Vector3::new(0.215, 0.0, 0.015));
        cloud.points.extend(head.points);
        let prepared = PreparedCloud::new(&cloud, &settings).unwrap();
        let mass = prepared.mass_estimate(&-Vector3::z());
        assert!(prepared.centroid.x < 0.17, "points' centroid {}", prepared.centroid);
        assert!(
            (mass.centroid.x - 0.186).abs() < 0.008,
            "volume centre {}",
            mass.centroid
        );
        assert!(
            mass.centroid.y.abs() < 0.002 && mass.centroid.z > 0.0,
            "{}",
            mass.centroid
        );
        // Along the handle the volume spreads less than the points (it gathers in the head).
        assert!(mass.covariance[(0, 0)] < prepared.covariance[(0, 0)]);
    }

    #[test]
    fn a_cloud_on_one_plane_falls_back_to_its_points() {
        let settings = GraspSettings::default();
        let points = (0..400)
            .map(|k| Point3::new(0.002 * (k % 20) as f32, 0.002 * (k / 20) as f32, 0.01))
            .collect();
        let prepared = PreparedCloud::new(&PointCloud::new(Frame::named("object"), points), &settings).unwrap();
        let mass = prepared.mass_estimate(&-Vector3::z());
        assert_eq!(mass.centroid, prepared.centroid);
        assert_eq!(mass.covariance, prepared.covariance);
    }

    #[test]
    fn pads_close_along_the_wall_normal_not_the_tilted_line_between_noisy_points() {
        // A wall 6 mm thick, its faces sampled every 2 mm with the far face's rows 1 mm higher
        // (as depth noise and voxels leave them): every line between a point and its best
        // partner across the wall tilts about 9.5°, inside the friction cone, while both faces'
        // normals are horizontal.
        let settings = GraspSettings {
            voxel: 0.0,
            ..GraspSettings::default()
        };
        let mut pts = Vec::new();
        for (x, dz) in [(-0.003f32, 0.0f32), (0.003, 0.001)] {
            for iy in 0..=20 {
                for iz in 0..15 {
                    pts.push(Point3::new(x, -0.02 + 0.002 * iy as f32, 0.002 * iz as f32 + dz));
                }
            }
        }
        let cloud = PreparedCloud::new(&PointCloud::new(Frame::named("object"), pts), &settings).unwrap();
        let pairs = contact_pairs(&cloud, 0.069, &-Vector3::z(), &settings);
        assert!(!pairs.is_empty());
        for pair in &pairs {
            let (a, b) = (cloud.point(pair.i), cloud.point(pair.j));
            let between = (b - a).normalize();
            assert!(between.z.abs() > 0.1, "the points' line tilts: {pair:?}");
            let closing = (pair.q - pair.p).normalize();
            assert!(closing.z.abs() < 0.02, "the pads close horizontally: {pair:?}");
            assert!(closing.dot(&between) > 0.9, "p stays on i's side: {pair:?}");
            assert!((pair.width() - (b - a).norm()).abs() < 1e-9);
            assert!((nalgebra::center(&pair.p, &pair.q) - nalgebra::center(&a, &b)).norm() < 1e-9);
        }
    }

    #[test]
    fn no_pair_closes_vertically() {
        // A 4 mm plate, 50 mm square: lying flat, its thickness is a vertical pinch (one pad
        // under the plate); standing on an edge, the same pinch is horizontal.
        let settings = GraspSettings::default();
        let cloud = PreparedCloud::new(&box_cloud([0.025, 0.025, 0.002], 0.002), &settings).unwrap();
        let across = |down: &Vector3<f64>| {
            contact_pairs(&cloud, 0.069, down, &settings)
                .iter()
                .filter(|pair| (pair.q - pair.p).normalize().z.abs() > 0.9)
                .count()
        };
        assert_eq!(across(&-Vector3::z()), 0);
        assert!(
            across(&-Vector3::x()) > 0,
            "standing on an edge, the thickness is a pinch"
        );
    }

    #[test]
    fn tighter_friction_keeps_fewer_pairs() {
        let loose = GraspSettings {
            friction: 1.0,
            ..GraspSettings::default()
        };
        let tight = GraspSettings {
            friction: 0.05,
            ..GraspSettings::default()
        };
        let mut cloud = box_cloud([0.015, 0.02, 0.03], 0.004);
        // Jitter the points so normals are not all exact.
        let mut rng = crate::seed::rng(3, "test", 0);
        for p in &mut cloud.points {
            use rand::Rng;
            p.coords += Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0) * 0.0008;
        }
        let a = contact_pairs(
            &PreparedCloud::new(&cloud, &loose).unwrap(),
            0.069,
            &-Vector3::z(),
            &loose,
        );
        let b = contact_pairs(
            &PreparedCloud::new(&cloud, &tight).unwrap(),
            0.069,
            &-Vector3::z(),
            &tight,
        );
        assert!(a.len() > b.len(), "{} vs {}", a.len(), b.len());
        assert!(b.iter().all(|p| p.angle <= 0.05f64.atan() + 1e-9));
    }

    #[test]
    fn approaches_are_evenly_spaced_perpendicular_and_ordered() {
        let p = Point3::new(0.0, -0.02, 0.0);
        let q = Point3::new(0.01, 0.02, 0.0);
        let down = -Vector3::z();
        let dirs = approach_directions(&p, &q, &down, 36);
        assert_eq!(dirs.len(), 36);
        let u = (q - p).normalize();
        for (d, c) in &dirs {
            assert!(d.dot(&u).abs() < 1e-12 && (d.norm() - 1.0).abs() < 1e-12);
            assert!((d.dot(&down) - c).abs() < 1e-12);
        }
        assert!((dirs[0].0 - down).norm() < 1e-12, "first is straight down");
        assert!(
            dirs.windows(2).all(|w| w[0].1 >= w[1].1 - 1e-12),
            "closest to down first"
        );
        // Every multiple of 10° appears once.
        let mut angles: Vec<i64> = dirs
            .iter()
            .map(|(d, _)| {
                let b = u.cross(&down);
                (d.dot(&b).atan2(d.dot(&down)).to_degrees().round() as i64).rem_euclid(360)
            })
            .collect();
        angles.sort_unstable();
        assert_eq!(angles, (0..36).map(|k| k * 10).collect::<Vec<_>>());
        assert!(approach_directions(&p, &p, &down, 36).is_empty());
    }

    #[test]
    fn bad_clouds_are_named_errors() {
        let s = GraspSettings::default();
        let small = PointCloud::new(Frame::named("object"), vec![Point3::origin(); 5]);
        assert!(matches!(
            PreparedCloud::new(&small, &s),
            Err(GraspError::TooFewPoints { points: 5, .. })
        ));
        let mut nan = box_cloud([0.01, 0.01, 0.01], 0.004);
        nan.points[7].y = f32::NAN;
        let err = PreparedCloud::new(&nan, &s).err().unwrap();
        assert!(err.to_string().contains("point 7"), "{err}");
    }
}
