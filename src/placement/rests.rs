//! Resting faces of a partial cloud: the faces of its convex hull on which its estimated centre
//! of mass stands, as the rotations that put each face down on a horizontal support.
//!
//! **Owns:** [`hull_rests`] and [`RestSettings`]. **Must not touch:** scoring (the caller asks
//! the stability classifier), where on a support a rest is put, ground-truth meshes.
//!
//! Why: the proposal network places an object with the face up that it sees up (every table
//! placement it keeps turns the object by less than 10°), so a task whose target grasp needs the
//! object turned over has no node to reach. The hull's faces are the classical candidates for
//! quasi-static rests (an object on a plane rests on a face of its hull when the vertical through
//! its centre of mass meets that face inside). They are only candidates: the caller scores each
//! with the learned classifier and keeps the ones it finds stable, and physics has the last word.

use crate::geometry::glam_adapter;
use nalgebra::{Point2, Point3, UnitQuaternion, Vector2, Vector3};

/// How hull faces become rests.
#[derive(Clone, Debug, PartialEq)]
pub struct RestSettings {
    /// Hull triangles whose normals are within this angle of a face's mean normal join that
    /// face, deg: a curved side (a mug's wall) is many thin triangles. Default 10.
    pub merge_deg: f64,
    /// Hull vertices within this distance of a face's supporting plane touch the plane, m.
    /// Default 0.002.
    pub contact_tolerance: f64,
    /// Least distance from the centre of mass's vertical to the edge of the contact polygon,
    /// m. Default 0.003.
    pub min_margin: f64,
    /// Most rests returned, steadiest first. Default 6.
    pub max_rests: usize,
}

impl Default for RestSettings {
    fn default() -> Self {
        RestSettings {
            merge_deg: 10.0,
            contact_tolerance: 0.002,
            min_margin: 0.003,
            max_rests: 6,
        }
    }
}

/// One resting face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rest {
    /// The smallest rotation (in the cloud's frame) that turns the face's outward normal to
    /// −z, so the face lies down on a horizontal plane.
    pub rotation: UnitQuaternion<f64>,
    /// The face's outward normal, in the cloud's frame.
    pub normal: Vector3<f64>,
    /// Distance from the centre of mass's vertical to the nearest edge of the contact polygon, m.
    pub margin: f64,
    /// Height of the centre of mass above the face, m.
    pub height: f64,
}

impl Rest {
    /// The tilt the rest survives before it tips over an edge, rad: `atan(margin / height)`.
    pub fn tip_angle(&self) -> f64 {
        self.margin.atan2(self.height.max(1e-9))
    }
}

/// The rests of `points` whose centre of mass is `com` (same frame), steadiest first (largest
/// tip angle). Empty when the points span no volume (fewer than four, flat, or not finite).
pub fn hull_rests(points: &[Point3<f64>], com: &Point3<f64>, settings: &RestSettings) -> Vec<Rest> {
    let Some((vertices, triangles)) = hull(points) else {
        return Vec::new();
    };
    let cos_merge = settings.merge_deg.to_radians().cos();
    // Triangles as (unit normal, area), largest first: the large ones seed the faces.
    let mut tris: Vec<(Vector3<f64>, f64)> = triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            let cross = (b - a).cross(&(c - a));
            let area = cross.norm() / 2.0;
            (area > 1e-12).then(|| (cross / (2.0 * area), area))
        })
        .collect();
    tris.sort_by(|x, y| y.1.total_cmp(&x.1));
    // Faces as area-weighted normal sums.
    let mut faces: Vec<Vector3<f64>> = Vec::new();
    for (n, area) in tris {
        match faces.iter_mut().find(|sum| sum.normalize().dot(&n) >= cos_merge) {
            Some(sum) => *sum += n * area,
            None => faces.push(n * area),
        }
    }
    let mut rests: Vec<Rest> = faces
        .iter()
        .filter_map(|sum| rest_on(&vertices, com, &sum.normalize(), settings))
        .filter(|r| r.margin >= settings.min_margin)
        .collect();
    rests.sort_by(|a, b| b.tip_angle().total_cmp(&a.tip_angle()));
    rests.truncate(settings.max_rests);
    rests
}

/// The centroid of the solid convex hull of `points`: the centre of mass of a uniformly dense
/// object that fills it, the estimate a partial cloud allows. `None` when the hull has no
/// volume.
pub fn hull_centroid(points: &[Point3<f64>]) -> Option<Point3<f64>> {
    let (vertices, triangles) = hull(points)?;
    let apex = vertices[0];
    let (mut volume, mut moment) = (0.0, Vector3::zeros());
    for t in &triangles {
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        let v = (a - apex).dot(&(b - apex).cross(&(c - apex))) / 6.0;
        volume += v;
        moment += (apex.coords + a.coords + b.coords + c.coords) * (v / 4.0);
    }
    (volume > 1e-12).then(|| Point3::from(moment / volume))
}

/// A convex hull: its vertices and outward-wound triangles (indices into the vertices).
type Hull = (Vec<Point3<f64>>, Vec<[u32; 3]>);

/// The convex hull of `points`, `None` when it has no volume.
fn hull(points: &[Point3<f64>]) -> Option<Hull> {
    if points.len() < 4 || points.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return None;
    }
    let pts: Vec<_> = points.iter().map(glam_adapter::to_glam_point).collect();
    let (v, f) = parry3d::transformation::try_convex_hull(&pts).ok()?;
    if f.len() < 4 {
        return None;
    }
    let vertices: Vec<Point3<f64>> = v
        .iter()
        .map(|p| Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)))
        .collect();
    // Wind every triangle outward: its normal must point away from the hull's centroid.
    let centre = Point3::from(vertices.iter().map(|p| p.coords).sum::<Vector3<f64>>() / vertices.len() as f64);
    let triangles = f
        .into_iter()
        .map(|[a, b, c]| {
            let [pa, pb, pc] = [a, b, c].map(|i| vertices[i as usize]);
            if (pb - pa).cross(&(pc - pa)).dot(&(pa - centre)) < 0.0 {
                [a, c, b]
            } else {
                [a, b, c]
            }
        })
        .collect();
    Some((vertices, triangles))
}

/// The rest on the supporting plane with outward normal `n`, `None` when fewer than three hull
/// vertices touch it (an edge or a corner is no rest).
fn rest_on(vertices: &[Point3<f64>], com: &Point3<f64>, n: &Vector3<f64>, settings: &RestSettings) -> Option<Rest> {
    let level = vertices
        .iter()
        .map(|v| v.coords.dot(n))
        .fold(f64::NEG_INFINITY, f64::max);
    let (u, w) = plane_basis(n);
    let contacts: Vec<Point2<f64>> = vertices
        .iter()
        .filter(|v| v.coords.dot(n) >= level - settings.contact_tolerance)
        .map(|v| Point2::new(v.coords.dot(&u), v.coords.dot(&w)))
        .collect();
    let polygon = convex_polygon(contacts);
    if polygon.len() < 3 {
        return None;
    }
    let c = Point2::new(com.coords.dot(&u), com.coords.dot(&w));
    let rotation = UnitQuaternion::rotation_between(n, &-Vector3::z())
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    Some(Rest {
        rotation,
        normal: *n,
        margin: signed_margin(&polygon, &c),
        height: level - com.coords.dot(n),
    })
}

/// Two unit vectors spanning the plane normal to unit `n`.
fn plane_basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = n.cross(&helper).normalize();
    (u, n.cross(&u))
}

/// The convex hull of 2-D points, counter-clockwise, without collinear points (Andrew's
/// monotone chain).
fn convex_polygon(mut points: Vec<Point2<f64>>) -> Vec<Point2<f64>> {
    points.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    points.dedup_by(|a, b| (*a - *b).norm() < 1e-9);
    if points.len() < 3 {
        return points;
    }
    let cross = |o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Point2<f64>> = Vec::with_capacity(2 * points.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Point2<f64>>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for p in iter {
            while hull.len() >= start + 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 1e-12 {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop();
    }
    hull
}

/// Distance from `c` to the boundary of the counter-clockwise convex `polygon`, positive
/// inside, negative outside (then: minus the largest violation of an edge).
fn signed_margin(polygon: &[Point2<f64>], c: &Point2<f64>) -> f64 {
    (0..polygon.len())
        .map(|i| {
            let a = polygon[i];
            let b = polygon[(i + 1) % polygon.len()];
            let edge = b - a;
            // The inward normal of a counter-clockwise edge is its left side.
            let inward = Vector2::new(-edge.y, edge.x).normalize();
            (c - a).dot(&inward)
        })
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The corners of an axis-aligned box with half extents `h`, plus points on its faces.
    fn cuboid(h: [f64; 3]) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        for i in 0..=4 {
            for j in 0..=4 {
                for k in 0..=4 {
                    let s = |t: usize| t as f64 / 2.0 - 1.0;
                    out.push(Point3::new(h[0] * s(i), h[1] * s(j), h[2] * s(k)));
                }
            }
        }
        out
    }

    #[test]
    fn a_box_rests_on_its_six_faces_the_broad_ones_first() {
        let points = cuboid([0.1, 0.05, 0.02]);
        let rests = hull_rests(&points, &Point3::origin(), &RestSettings::default());
        assert_eq!(rests.len(), 6);
        // The two broad faces (±z) tip least easily: margin 5 cm at height 2 cm.
        for r in &rests[..2] {
            assert!(r.normal.z.abs() > 0.999, "{r:?}");
            assert!(
                (r.margin - 0.05).abs() < 1e-6 && (r.height - 0.02).abs() < 1e-6,
                "{r:?}"
            );
        }
        // The narrow ends (±x) last: margin 2 cm at height 10 cm.
        for r in &rests[4..] {
            assert!(r.normal.x.abs() > 0.999, "{r:?}");
        }
        // Each rotation puts its face down.
        for r in &rests {
            assert!((r.rotation * r.normal + Vector3::z()).norm() < 1e-9);
        }
    }

    #[test]
    fn a_face_the_centre_of_mass_overhangs_is_no_rest() {
        // The centre of mass 2 mm from the +x end: over the ±y and ±z faces it stands 2 mm from
        // an edge (< 3 mm), so only the two ends remain.
        let points = cuboid([0.1, 0.05, 0.02]);
        let com = Point3::new(0.098, 0.0, 0.0);
        let rests = hull_rests(&points, &com, &RestSettings::default());
        assert_eq!(rests.len(), 2, "{rests:?}");
        assert!(rests.iter().all(|r| r.normal.x.abs() > 0.999), "{rests:?}");
    }

    #[test]
    fn a_curved_side_is_one_face() {
        // A cylinder of radius 4 cm, 10 cm tall, standing on z: 36 facets around its wall
        // merge into faces of 10°, and it rests on its ends and on its side.
        let mut points = Vec::new();
        for i in 0..36 {
            let a = i as f64 * std::f64::consts::TAU / 36.0;
            for z in [-0.05, 0.05] {
                points.push(Point3::new(0.04 * a.cos(), 0.04 * a.sin(), z));
            }
        }
        let rests = hull_rests(&points, &Point3::origin(), &RestSettings::default());
        assert!(rests.len() >= 3, "{rests:?}");
        assert!(
            rests[..2].iter().all(|r| r.normal.z.abs() > 0.999),
            "ends first: {rests:?}"
        );
        assert!(rests[2].normal.z.abs() < 0.01, "then the side: {rests:?}");
    }

    #[test]
    fn the_hull_centroid_is_the_solid_centre() {
        // A box about the origin whose points crowd a corner of its top face: the centroid of
        // the points is there, that of the solid at the origin.
        let mut points = cuboid([0.1, 0.05, 0.02]);
        points.extend((0..400).map(|i| Point3::new(0.0005 * (i % 20) as f64, 0.0005 * (i / 20) as f64, 0.02)));
        let c = hull_centroid(&points).unwrap();
        assert!(c.coords.norm() < 1e-9, "{c}");
        assert!(hull_centroid(&points[..3]).is_none());
    }

    #[test]
    fn degenerate_clouds_have_no_rests() {
        let flat: Vec<Point3<f64>> = (0..20).map(|i| Point3::new(i as f64, (i * i) as f64, 0.0)).collect();
        assert!(hull_rests(&flat, &Point3::origin(), &RestSettings::default()).is_empty());
        assert!(hull_rests(&[], &Point3::origin(), &RestSettings::default()).is_empty());
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0); 8];
        assert!(hull_rests(&nan, &Point3::origin(), &RestSettings::default()).is_empty());
    }
}
