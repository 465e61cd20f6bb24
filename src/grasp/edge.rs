//! Footprint pinches ("edge pairs") across objects that lie low on the table.
//!
//! **Owns:** the strip walk that finds an object's outline along a horizontal closing line, the
//! contact height of such a pinch and its constants. **Must not touch:** collision and
//! reachability (see [`super::validity`]), physics, files.
//!
//! **Main function:** [`edge_pairs`].
//!
//! A spoon, fork or wrench resting on the table stands 2–10 mm tall (a raised handle end a
//! little more). Cameras 45° above it see its top face and hardly any of its sides, so the
//! antipodal test of [`super::antipodal`] finds no pair across it, and a pair it does find sits
//! so low that the pads would dig into the table. But the table bounds such an object from
//! below, and the outline of its top face is visible: a horizontal line across the top face,
//! ending where the points end, is a pinch whose pads come down beside the two edges with their
//! tips just above the table (the scene's fingertip limit) and close on the sides. The sides are
//! assumed vertical, so such a pair scores half the antipodality of a perfect antipodal pair;
//! the physics evaluation (`regrasp eval grasps`) measures whether the assumption holds.

use super::GraspSettings;
use super::antipodal::{ContactPair, MassEstimate, PreparedCloud, pair_quality};
use crate::geometry::Pose;
use nalgebra::{Point3, Vector3};
use std::collections::HashSet;

/// Horizontal closing directions tried per anchor, evenly spaced over 180°.
pub const EDGE_DIRECTIONS: usize = 12;
/// Half-width of the strip of points taken along a closing line, m.
const BAND: f64 = 0.004;
/// A larger gap between neighbouring points along the strip ends the object, m (the 3 mm voxel
/// filter spaces points about 3 mm apart; stereo dropouts leave single holes).
const MAX_GAP: f64 = 0.006;
/// The true edge lies about half a voxel beyond the last point seen, m.
const EDGE_EXTEND: f64 = 0.0015;
/// Least height of edge the pads must cover above their tips, m (thinner bites slip in the
/// physics evaluation).
const MIN_EDGE: f64 = 0.0035;
/// Height of edge above the pad tips at which a pinch gets its full antipodality credit, m.
const FULL_EDGE: f64 = 0.006;
/// Points within this distance of a strip's end give that end's height, m.
const END_WINDOW: f64 = 0.005;
/// Least |cos| between an anchor's normal and the vertical: walks start on top faces (the
/// side walls of taller objects never end in a footprint pinch and cost the most).
const MIN_TOP_FACING: f64 = 0.7;
/// Most anchors walked (spread over the low anchors).
const MAX_EDGE_ANCHORS: usize = 256;
/// Neighbourhood of an end point whose offsets give the outline's normal there, m.
const OUTLINE_RADIUS: f64 = 0.008;
/// Fewest neighbours (the end point included) that give an outline normal.
const MIN_OUTLINE_NEIGHBOURS: usize = 4;
/// Least mean horizontal offset of the neighbours for the end to be on an outline, m.
const MIN_OUTLINE_OFFSET: f64 = 0.0008;
/// The antipodality a footprint pinch is credited with at best (its side normals are not seen).
const EDGE_ANTIPODALITY: f64 = 0.5;

/// Footprint pinches of `cloud` (object frame) for the object at `object_in_world`, best first.
///
/// `tip_height` is the lowest world height the pad tips may reach (the table's fingertip limit
/// plus a hair), `max_width` the widest contact distance the gripper takes, `down` the world's
/// −z in the object frame, `mass` the cloud's [`PreparedCloud::mass_estimate`] for it. Anchors at most [`GraspSettings::edge_max_height`] above
/// `tip_height` whose normal is within about 45° of the vertical (`MIN_TOP_FACING`) are
/// walked: for each of `EDGE_DIRECTIONS` horizontal directions `u`, the points
/// within `BAND` of the line through the anchor along `u` are ordered along it and followed
/// from the anchor both ways until a gap wider than `MAX_GAP`; the two ends (pushed out by
/// `EDGE_EXTEND`) are the contacts when the run fits `[min_width, max_width]`. The contacts
/// sit halfway between `tip_height` and the lower of the two ends' tops (the highest point
/// within `END_WINDOW` of each end), which must stand `MIN_EDGE` above `tip_height`; the
/// pair's [`ContactPair::tip_margin`] puts the pad tips at `tip_height`. The outline's normal at
/// each end (the opposite of the mean horizontal offset of its neighbours within
/// `OUTLINE_RADIUS`) must lie within the friction cone of the closing line; the larger of the
/// two angles is the pair's `angle`. Each anchor keeps its
/// best direction, and of pairs whose midpoints share a cell of edge `2 · support_radius` only
/// the best. Quality as [`super::antipodal::contact_pairs`], with antipodality
/// `EDGE_ANTIPODALITY` · (1 − angle / atan(μ)) · min(1, bite / `FULL_EDGE`), the bite
/// being the edge height the pads cover (top − `tip_height`).
// The mass estimate is the caller's, shared with the antipodal pairs.
#[allow(clippy::too_many_arguments)]
pub fn edge_pairs(
    cloud: &PreparedCloud,
    object_in_world: &Pose,
    tip_height: f64,
    max_width: f64,
    max_tip_margin: f64,
    down: &Vector3<f64>,
    mass: &MassEstimate,
    settings: &GraspSettings,
) -> Vec<ContactPair> {
    if !settings.edge_pairs || !tip_height.is_finite() || max_width <= settings.min_width || cloud.is_empty() {
        return Vec::new();
    }
    let world: Vec<Point3<f64>> = cloud.points.iter().map(|p| object_in_world * p.cast::<f64>()).collect();
    let world_in_object = object_in_world.inverse();
    let low: Vec<usize> = cloud
        .anchors
        .iter()
        .copied()
        .filter(|&i| {
            let up = (object_in_world.rotation * cloud.normals[i].cast::<f64>()).z.abs();
            world[i].z - tip_height <= settings.edge_max_height && up >= MIN_TOP_FACING
        })
        .collect();
    let stride = low.len().div_ceil(MAX_EDGE_ANCHORS).max(1);
    // Every point of a run that fits the jaw lies within max_width of the anchor along the line;
    // the radius also covers the band and a height difference up to the edge height.
    let radius = (max_width + BAND + settings.edge_max_height) as f32;
    let directions: Vec<Vector3<f64>> = (0..EDGE_DIRECTIONS)
        .map(|k| {
            let t = std::f64::consts::PI * k as f64 / EDGE_DIRECTIONS as f64;
            Vector3::new(t.cos(), t.sin(), 0.0)
        })
        .collect();
    let mut pairs = Vec::new();
    let mut strip: Vec<(f64, usize)> = Vec::new();
    for &c in low.iter().step_by(stride) {
        let wc = world[c];
        let near = cloud.index.within(&cloud.points[c], radius);
        let mut best: Option<ContactPair> = None;
        for u in &directions {
            let v = Vector3::new(-u.y, u.x, 0.0);
            strip.clear();
            strip.extend(near.iter().filter_map(|&j| {
                let d = world[j] - wc;
                (d.dot(&v).abs() <= BAND).then_some((d.dot(u), j))
            }));
            strip.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let Some(at) = strip.iter().position(|&(_, j)| j == c) else {
                continue;
            };
            let mut hi = at;
            while hi + 1 < strip.len() && strip[hi + 1].0 - strip[hi].0 <= MAX_GAP {
                hi += 1;
            }
            let mut lo = at;
            while lo > 0 && strip[lo].0 - strip[lo - 1].0 <= MAX_GAP {
                lo -= 1;
            }
            let (s0, s1) = (strip[lo].0 - EDGE_EXTEND, strip[hi].0 + EDGE_EXTEND);
            let width = s1 - s0;
            if width < settings.min_width || width > max_width {
                continue;
            }
            let (i, j) = (strip[lo].1, strip[hi].1);
            // Each end's outline must face along the closing line, within the friction cone.
            let (Some(angle_i), Some(angle_j)) =
                (outline_angle(cloud, &world, i, &-u), outline_angle(cloud, &world, j, u))
            else {
                continue;
            };
            let angle = angle_i.max(angle_j);
            if angle > settings.cone_half_angle() {
                continue;
            }
            let run = &strip[lo..=hi];
            let top_near = |s_end: f64| {
                run.iter()
                    .filter(|(s, _)| (s - s_end).abs() <= END_WINDOW)
                    .map(|&(_, j)| world[j].z)
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let top = top_near(strip[lo].0).min(top_near(strip[hi].0));
            if top - tip_height < MIN_EDGE {
                continue;
            }
            let margin = (0.5 * (top - tip_height)).min(max_tip_margin);
            let at_height = |s: f64| {
                let mut p = wc + u * s;
                p.z = tip_height + margin;
                world_in_object * p
            };
            let (p, q) = (at_height(s0), at_height(s1));
            let bite = ((top - tip_height) / FULL_EDGE).min(1.0);
            let antipodal = EDGE_ANTIPODALITY * (1.0 - angle / settings.cone_half_angle()) * bite;
            let quality = pair_quality(cloud, mass, i, j, &p, &q, antipodal, max_width, down);
            let pair = ContactPair {
                i: i.min(j),
                j: i.max(j),
                p,
                q,
                angle,
                quality,
                tip_margin: Some(margin),
            };
            if best.is_none_or(|b| pair.quality > b.quality) {
                best = Some(pair);
            }
        }
        pairs.extend(best);
    }
    pairs.sort_by(|a, b| b.quality.total_cmp(&a.quality).then((a.i, a.j).cmp(&(b.i, b.j))));
    let cell = 2.0 * settings.support_radius;
    let mut seen = HashSet::new();
    pairs.retain(|pair| {
        let m = nalgebra::center(&pair.p, &pair.q);
        seen.insert((
            (m.x / cell).floor() as i64,
            (m.y / cell).floor() as i64,
            (m.z / cell).floor() as i64,
        ))
    });
    pairs
}

/// The angle between the outline's outward normal at cloud point `end` and the horizontal
/// unit `outward`, rad; `None` when `end` has too few neighbours to tell.
///
/// The neighbours of a point on a straight outline lie on its inner side: the mean of their
/// horizontal offsets points along the inward normal (at a corner, along the corner's bisector).
fn outline_angle(cloud: &PreparedCloud, world: &[Point3<f64>], end: usize, outward: &Vector3<f64>) -> Option<f64> {
    let near = cloud.index.within(&cloud.points[end], OUTLINE_RADIUS as f32);
    if near.len() < MIN_OUTLINE_NEIGHBOURS {
        return None;
    }
    let mut inward = Vector3::zeros();
    for &k in &near {
        let d = world[k] - world[end];
        inward += Vector3::new(d.x, d.y, 0.0);
    }
    inward /= near.len() as f64;
    if inward.norm() < MIN_OUTLINE_OFFSET {
        return None;
    }
    let normal = -inward.normalize();
    Some(normal.dot(outward).clamp(-1.0, 1.0).acos())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Frame, PointCloud};

    /// The top face (at `height`) of a `length` × `width` strip along x, points `s` apart, plus
    /// a sparse row along one long side as a camera 45° above would see it.
    fn flat_strip(length: f32, width: f32, height: f32, s: f32) -> PointCloud {
        let mut pts = Vec::new();
        let (nx, ny) = ((length / s).round() as i32, (width / s).round() as i32);
        for i in 0..=nx {
            for j in 0..=ny {
                pts.push(Point3::new(
                    -0.5 * length + s * i as f32,
                    -0.5 * width + s * j as f32,
                    height,
                ));
            }
        }
        for i in (0..=nx).step_by(3) {
            pts.push(Point3::new(-0.5 * length + s * i as f32, -0.5 * width, 0.5 * height));
        }
        PointCloud::new(Frame::named("object"), pts)
    }

    fn pairs_of(cloud: &PointCloud, object_in_world: &Pose, tip: f64) -> Vec<ContactPair> {
        let settings = GraspSettings::default();
        let prepared = PreparedCloud::new(cloud, &settings).unwrap();
        let down = object_in_world.rotation.inverse() * -Vector3::z();
        let mass = prepared.mass_estimate(&down);
        edge_pairs(&prepared, object_in_world, tip, 0.069, 0.0195, &down, &mass, &settings)
    }

    #[test]
    fn a_flat_handle_is_pinched_across_its_width_above_the_table() {
        // A 14 cm × 14 mm × 6 mm handle seen from above, resting on the table (z = 0).
        let cloud = flat_strip(0.14, 0.014, 0.006, 0.003);
        let tip = 0.0025;
        let pairs = pairs_of(&cloud, &Pose::identity(), tip);
        assert!(!pairs.is_empty());
        for pair in &pairs {
            let d = pair.q - pair.p;
            assert!(d.z.abs() < 1e-12, "a horizontal closing line: {pair:?}");
            assert!(d.x.abs() / d.norm() < 0.3, "across the handle, not along it: {pair:?}");
            assert!(
                (pair.width() - 0.017).abs() < 0.003,
                "the handle's width: {}",
                pair.width()
            );
            let m = pair.tip_margin.expect("a footprint pinch names its tip margin");
            assert!((pair.p.z - m - tip).abs() < 1e-9, "the pad tips stop at the limit");
            assert!(pair.p.z < 0.006 && pair.p.z > tip);
            assert!((0.0..=1.0).contains(&pair.quality));
        }
        assert!(pairs.windows(2).all(|w| w[0].quality >= w[1].quality));
    }

    #[test]
    fn pairs_follow_the_object_pose_into_its_frame() {
        let cloud = flat_strip(0.14, 0.014, 0.006, 0.003);
        let yawed = Pose::from_parts(
            nalgebra::Translation3::new(0.1, -0.05, 0.0),
            nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7),
        );
        let pairs = pairs_of(&cloud, &yawed, 0.0025);
        assert!(!pairs.is_empty());
        // In the object frame the pinch still crosses the strip's y extent at the same height.
        for pair in &pairs {
            assert!(((pair.q - pair.p).y.abs() - pair.width()).abs() < 0.006, "{pair:?}");
        }
    }

    #[test]
    fn tall_wide_or_too_thin_objects_give_no_footprint_pinch() {
        let tip = 0.0025;
        // The top face of a tall box: far above the fingertip limit.
        assert!(pairs_of(&flat_strip(0.05, 0.02, 0.09, 0.003), &Pose::identity(), tip).is_empty());
        // A 10 cm plate: wider than the jaw every way.
        assert!(pairs_of(&flat_strip(0.10, 0.10, 0.006, 0.003), &Pose::identity(), tip).is_empty());
        // A 3 mm sheet: too little edge above the pad tips.
        assert!(pairs_of(&flat_strip(0.14, 0.014, 0.003, 0.003), &Pose::identity(), tip).is_empty());
        // Switched off.
        let off = GraspSettings {
            edge_pairs: false,
            ..GraspSettings::default()
        };
        let cloud = flat_strip(0.14, 0.014, 0.006, 0.003);
        let prepared = PreparedCloud::new(&cloud, &off).unwrap();
        let mass = prepared.mass_estimate(&-Vector3::z());
        assert!(
            edge_pairs(
                &prepared,
                &Pose::identity(),
                tip,
                0.069,
                0.0195,
                &-Vector3::z(),
                &mass,
                &off
            )
            .is_empty()
        );
    }
}
