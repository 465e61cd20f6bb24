//! Lean placements: a long object stood up steeply, its lower end on the table and its side
//! against a support object (a mug, a bowl, a box), as candidates for turning it over.
//!
//! **Owns:** [`lean_placements`], [`LeanSettings`], [`Lean`]. **Must not touch:** the learned
//! networks, ground-truth meshes, physics (the verifier has the last word).
//!
//! Why: a two-finger hand that comes from above cannot turn a flat tool face down in one move.
//! The up direction turns by no more than the two ends' approach tilts together, and a tool
//! lying flat is picked and put down from nearly straight above, so a half turn needs an
//! arrangement in between where the tool stands steeply and can be taken from either side,
//! roughly horizontally, above its support. The proposal network never proposes one (it keeps
//! on a support the face up that it sees up), so these are built from the two clouds' hulls:
//! the object turned about its width axis to `angle` from the horizontal, its upper end toward
//! the support, moved along the table until its hull touches the support's, and kept when the
//! statics of a ladder hold: its weight, the table's reaction at the lowest point and a
//! frictionless push from the support normal to their contact balance with a friction at the
//! table of at most `friction`.

use crate::geometry::Pose;
use crate::geometry::glam_adapter::{from_glam_point, from_glam_vector, to_glam_point, to_glam_pose};
use nalgebra::{Matrix3, Point3, Rotation3, SymmetricEigen, UnitQuaternion, Vector3};
use parry3d::query;
use parry3d::shape::SharedShape;

/// How lean placements are made and kept.
#[derive(Clone, Debug, PartialEq)]
pub struct LeanSettings {
    /// Angles of the object's long axis above the horizontal, deg. Default 70 and 80: steep
    /// enough that a half turn splits into two moves the hand can make.
    pub angles_deg: Vec<f64>,
    /// Directions around the support from which the object leans on it. Default 8.
    pub headings: usize,
    /// Least ratio of the object's longest extent to its second: only long objects lean.
    /// Default 2.
    pub min_elongation: f64,
    /// Least height of the contact with the support above the table, m: lower, the object only
    /// slides into the support's foot. Default 0.02.
    pub min_contact_height: f64,
    /// Most friction the table may have to supply at the lower end. Default 0.3 (half of a
    /// dry steel-on-wood coefficient).
    pub friction: f64,
    /// Gap left between the hulls, m. Default 0.001.
    pub gap: f64,
    /// The contact must lie within this distance of a support point, m. Default 0.01.
    pub seen_radius: f64,
}

impl Default for LeanSettings {
    fn default() -> Self {
        LeanSettings {
            angles_deg: vec![70.0, 80.0],
            headings: 8,
            min_elongation: 2.0,
            min_contact_height: 0.02,
            friction: 0.3,
            gap: 0.001,
            seen_radius: 0.01,
        }
    }
}

/// One lean placement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lean {
    /// World-frame rigid motion taking the observed object to its leaning pose.
    pub placement: Pose,
    /// The long axis's angle above the horizontal, rad.
    pub angle: f64,
    /// Where it touches the support, world frame.
    pub contact: Point3<f64>,
    /// Height of the contact with the support above the table, m.
    pub contact_height: f64,
    /// Friction the table must supply at the lower end (tangential over normal force).
    pub friction_needed: f64,
    /// Which of the leans of one heading this is: angle index × 4 + (end up, face to the
    /// support), so that a caller keeping a few can keep every kind.
    pub variant: usize,
}

impl Lean {
    /// How much of the friction budget is left, in [0, 1]: 1 − needed / allowed.
    pub fn margin(&self, settings: &LeanSettings) -> f64 {
        (1.0 - self.friction_needed / settings.friction).clamp(0.0, 1.0)
    }
}

/// The lean placements of an object against a support, steadiest first (least friction needed).
///
/// `object`: the object's points as observed (world frame, completed by whatever stands for its
/// unseen side); `com`: its estimated centre of mass there; `support`: the support's points
/// (world frame, down to the table; a lean touches it only near one of them);
/// `table_height`: the table's top, world z.
pub fn lean_placements(
    object: &[Point3<f64>],
    com: &Point3<f64>,
    support: &[Point3<f64>],
    table_height: f64,
    settings: &LeanSettings,
) -> Vec<Lean> {
    let Some(long) = long_axis(object, settings.min_elongation) else {
        return Vec::new();
    };
    let (Some(object_hull), Some(support_hull)) = (hull(object), hull(support)) else {
        return Vec::new();
    };
    let support_centre = centroid(support);
    let reach = object.iter().map(|p| (p - com).norm()).fold(0.0, f64::max)
        + support
            .iter()
            .map(|p| (p.xy() - support_centre.xy()).norm())
            .fold(0.0, f64::max);
    let mut out = Vec::new();
    for (a, &angle_deg) in settings.angles_deg.iter().enumerate() {
        let angle = angle_deg.to_radians();
        for i in 0..settings.headings.max(1) {
            let psi = i as f64 * std::f64::consts::TAU / settings.headings.max(1) as f64;
            let heading = Vector3::new(psi.cos(), psi.sin(), 0.0);
            // Either end up, either face toward the support.
            for (v, (end, roll)) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
                .into_iter()
                .enumerate()
            {
                // The support must push straight back along the heading: a push with a part
                // across it (a round rim met off its centre line) slides the object around the
                // support. So the heading turns to the push and the line runs through the
                // contact, until the two agree.
                let (mut heading, mut anchor) = (heading, support_centre);
                for _ in 0..MAX_ALIGNMENTS {
                    let rotation = lean_rotation(&(long * end), roll, &heading, angle);
                    let Some((mut lean, contact, push)) = place_against(
                        object,
                        com,
                        &object_hull,
                        support,
                        &support_hull,
                        &anchor,
                        &rotation,
                        &heading,
                        reach,
                        table_height,
                        settings,
                    ) else {
                        break;
                    };
                    if push.angle(&heading) <= MAX_SIDEWAYS_PUSH_DEG.to_radians() {
                        lean.angle = angle;
                        lean.variant = a * 4 + v;
                        out.push(lean);
                        break;
                    }
                    (heading, anchor) = (push, contact);
                }
            }
        }
    }
    out.sort_by(|a, b| a.friction_needed.total_cmp(&b.friction_needed));
    out
}

/// At most `n` of `leans` (steadiest first), every variant's steadiest before any variant's
/// second: the kinds differ in which face meets the support, which decides what the hand can
/// do next, so none should crowd the others out.
pub fn spread(leans: &[Lean], n: usize) -> Vec<Lean> {
    let mut rank = std::collections::HashMap::new();
    let mut keyed: Vec<(usize, usize, Lean)> = leans
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let r = rank.entry(l.variant).or_insert(0usize);
            *r += 1;
            (*r, i, *l)
        })
        .collect();
    keyed.sort_by_key(|&(r, i, _)| (r, i));
    keyed.into_iter().take(n).map(|(_, _, l)| l).collect()
}

/// Most times a lean's heading is turned to the support's push before the lean is given up.
const MAX_ALIGNMENTS: usize = 4;

/// Most angle between the heading and the horizontal part of the support's push, deg.
const MAX_SIDEWAYS_PUSH_DEG: f64 = 3.0;

/// The rotation (about the origin) that takes the horizontal direction of `long` to `angle`
/// above `heading`, keeping the object's width axis horizontal; `roll` −1 first turns it over
/// about its long axis, so the other face meets the support.
fn lean_rotation(long: &Vector3<f64>, roll: f64, heading: &Vector3<f64>, angle: f64) -> UnitQuaternion<f64> {
    let z = Vector3::z();
    let a = Vector3::new(long.x, long.y, 0.0).normalize();
    let b = z.cross(&a) * roll;
    let c = a.cross(&b);
    let a2 = heading * angle.cos() + z * angle.sin();
    let b2 = z.cross(heading);
    let c2 = a2.cross(&b2);
    let from = Matrix3::from_columns(&[a, b, c]);
    let to = Matrix3::from_columns(&[a2, b2, c2]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(to * from.transpose()))
}

/// The object turned by `rotation` about `com`, stood on the table and moved along `heading`
/// on the vertical plane through `anchor` until it meets the support, with the contact point
/// and the horizontal direction of the support's push reversed (towards the support); `None`
/// when it misses the support, meets it too low, or the statics do not hold.
#[allow(clippy::too_many_arguments)]
fn place_against(
    object: &[Point3<f64>],
    com: &Point3<f64>,
    object_hull: &SharedShape,
    support: &[Point3<f64>],
    support_hull: &SharedShape,
    anchor: &Point3<f64>,
    rotation: &UnitQuaternion<f64>,
    heading: &Vector3<f64>,
    reach: f64,
    table_height: f64,
    settings: &LeanSettings,
) -> Option<(Lean, Point3<f64>, Vector3<f64>)> {
    let turned: Vec<Point3<f64>> = object.iter().map(|p| com + rotation * (p - com)).collect();
    let lowest = turned.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    // Start a reach away on the far side of the heading, the lower end on the table.
    let start = anchor.xy() - heading.xy() * (reach + 0.05);
    // The lowest point once turned: where the object will stand on the table.
    let low = (0..turned.len()).min_by(|&a, &b| turned[a].z.total_cmp(&turned[b].z))?;
    let (bottom, turned_bottom) = (object[low], turned[low]);
    let shift = Vector3::new(
        start.x - turned_bottom.x,
        start.y - turned_bottom.y,
        table_height - lowest + settings.gap,
    );
    let mut placement = Pose::translation(shift.x, shift.y, shift.z)
        * Pose::from_parts(nalgebra::Translation3::from(com.coords), *rotation)
        * Pose::translation(-com.x, -com.y, -com.z);
    let support_pose = to_glam_pose(&Pose::identity());
    // Conservative advancement: moving by the hulls' distance cannot make them overlap.
    let mut travelled = 0.0;
    let mut gap = f64::INFINITY;
    for _ in 0..64 {
        let d = query::distance(
            &to_glam_pose(&placement),
            object_hull.as_ref(),
            &support_pose,
            support_hull.as_ref(),
        )
        .ok()?
        .distance as f64;
        gap = d;
        if d <= settings.gap * 1.5 {
            break;
        }
        let step = d - settings.gap;
        travelled += step;
        if travelled > 2.0 * (reach + 0.05) {
            return None;
        }
        placement = Pose::translation(heading.x * step, heading.y * step, 0.0) * placement;
    }
    if gap > settings.gap * 1.5 {
        return None;
    }
    let contact = query::contact(
        &to_glam_pose(&placement),
        object_hull.as_ref(),
        &support_pose,
        support_hull.as_ref(),
        (4.0 * settings.gap) as f32,
    )
    .ok()??;
    let at = from_glam_point(contact.point2);
    // The support pushes the object away from itself: its outward normal at the contact.
    let normal = from_glam_vector(contact.normal2).try_normalize(1e-9)?;
    let contact_height = at.z - table_height;
    if contact_height < settings.min_contact_height {
        return None;
    }
    // Lean only where the support was seen: the hull spans its unseen side with flat faces
    // that the true surface may bulge beyond.
    let seen = support
        .iter()
        .any(|p| (p - at).norm_squared() <= settings.seen_radius * settings.seen_radius);
    if !seen {
        return None;
    }
    let placed_com = placement * com;
    let placed_bottom = placement * bottom;
    let friction_needed = ladder_friction(&placed_bottom, &placed_com, &at, &normal)?;
    if friction_needed > settings.friction {
        return None;
    }
    let toward = Vector3::new(-normal.x, -normal.y, 0.0).try_normalize(1e-6)?;
    let lean = Lean {
        placement,
        angle: 0.0,
        contact: at,
        contact_height,
        friction_needed,
        variant: 0,
    };
    Some((lean, at, toward))
}

/// The friction the table must supply at `bottom` for an object with its weight at `com` and a
/// frictionless push of the support along `normal` at `contact` (moments about `bottom` in the
/// vertical plane of the push); `None` when no push can hold it (it falls away from the support)
/// or the push would lift the lower end.
fn ladder_friction(
    bottom: &Point3<f64>,
    com: &Point3<f64>,
    contact: &Point3<f64>,
    normal: &Vector3<f64>,
) -> Option<f64> {
    let horizontal = Vector3::new(-normal.x, -normal.y, 0.0).try_normalize(1e-6)?;
    let along = |v: Vector3<f64>| v.dot(&horizontal);
    let (g, c) = (com - bottom, contact - bottom);
    let (nx, nz) = (along(*normal), normal.z);
    // Moments about the lower end, per unit weight: the weight's arm against the push's.
    let arm = along(c) * nz - c.z * nx;
    if along(g) <= 0.0 || arm <= 1e-9 {
        return None;
    }
    let push = along(g) / arm;
    let normal_force = 1.0 - push * nz;
    if normal_force <= 1e-6 {
        return None;
    }
    Some((push * nx).abs() / normal_force)
}

/// The object's long axis (unit, largest principal direction of the points), when its extent
/// along it is at least `min_elongation` times its extent along the second; `None` otherwise
/// or when it stands steeply already.
fn long_axis(points: &[Point3<f64>], min_elongation: f64) -> Option<Vector3<f64>> {
    if points.len() < 8 {
        return None;
    }
    let c = centroid(points);
    let cov = points.iter().fold(Matrix3::zeros(), |acc, p| {
        let d = p - c;
        acc + d * d.transpose()
    }) / points.len() as f64;
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let axis: Vector3<f64> = eig.eigenvectors.column(order[0]).into_owned();
    let second: Vector3<f64> = eig.eigenvectors.column(order[1]).into_owned();
    let extent = |v: &Vector3<f64>| {
        let (lo, hi) = points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            let t = (p - c).dot(v);
            (lo.min(t), hi.max(t))
        });
        hi - lo
    };
    let (e1, e2) = (extent(&axis), extent(&second));
    if e1 < min_elongation * e2 || axis.z.abs() > 0.7 {
        return None;
    }
    Some(axis)
}

fn centroid(points: &[Point3<f64>]) -> Point3<f64> {
    let n = points.len().max(1) as f64;
    Point3::from(points.iter().fold(Vector3::zeros(), |acc, p| acc + p.coords) / n)
}

fn hull(points: &[Point3<f64>]) -> Option<SharedShape> {
    let pts: Vec<_> = points.iter().map(to_glam_point).collect();
    SharedShape::convex_hull(&pts)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat bar `length` × `width` × `thickness` lying on the table (z = 0) along x.
    fn bar(length: f64, width: f64, thickness: f64) -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        let n = 40;
        for i in 0..=n {
            for j in 0..=4 {
                for k in 0..=1 {
                    pts.push(Point3::new(
                        -length / 2.0 + length * i as f64 / n as f64,
                        -width / 2.0 + width * j as f64 / 4.0,
                        thickness * k as f64,
                    ));
                }
            }
        }
        pts
    }

    /// A box `side` × `side` × `height` standing on the table, centred at (x, 0).
    fn block(x: f64, side: f64, height: f64) -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for i in 0..=1 {
            for j in 0..=1 {
                for k in 0..=1 {
                    pts.push(Point3::new(
                        x - side / 2.0 + side * i as f64,
                        -side / 2.0 + side * j as f64,
                        height * k as f64,
                    ));
                }
            }
        }
        pts
    }

    #[test]
    fn a_bar_leans_steeply_on_a_block_with_its_end_on_the_table() {
        let object = bar(0.18, 0.02, 0.004);
        let com = Point3::new(0.0, 0.0, 0.002);
        let support = block(0.3, 0.1, 0.09);
        let leans = lean_placements(&object, &com, &support, 0.0, &LeanSettings::default());
        assert!(!leans.is_empty());
        for lean in &leans {
            let placed: Vec<_> = object.iter().map(|p| lean.placement * p).collect();
            let lowest = placed.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
            assert!(
                (lowest - 0.001).abs() < 1e-6,
                "lower end 1 mm above the table: {lowest}"
            );
            // Nothing inside the block (the hulls are 1 mm apart).
            let inside = placed
                .iter()
                .filter(|p| (p.x - 0.3).abs() < 0.0495 && p.y.abs() < 0.0495 && p.z < 0.0895);
            assert_eq!(inside.count(), 0);
            // Steep, touching the block at least 2 cm up, within the friction budget.
            let up = lean.placement.rotation * Vector3::x();
            assert!(up.z.abs().asin().to_degrees() > 65.0);
            assert!(lean.contact_height >= 0.02 && lean.friction_needed <= 0.3);
        }
        // Both faces are offered against the block: the bar's up direction ends up facing
        // away from it in some leans and towards it in others.
        let faces: Vec<f64> = leans
            .iter()
            .map(|l| {
                let n = l.placement.rotation * Vector3::z();
                let to_block = Vector3::new(0.3, 0.0, 0.0) - (l.placement * com).coords;
                n.dot(&Vector3::new(to_block.x, to_block.y, 0.0).normalize())
            })
            .collect();
        assert!(faces.iter().any(|&f| f > 0.5) && faces.iter().any(|&f| f < -0.5));
    }

    #[test]
    fn on_a_round_support_seen_from_one_side_the_lean_touches_the_seen_side() {
        // A cylinder of radius 4 cm, 9 cm tall, axis at (0, 0.2); only its half facing −y is
        // seen, so its hull has a flat face across the axis where the true wall bulges out.
        let mut support = Vec::new();
        for i in 0..=24 {
            let phi = std::f64::consts::PI * (1.0 + i as f64 / 24.0);
            for k in 0..=9 {
                support.push(Point3::new(0.04 * phi.cos(), 0.2 + 0.04 * phi.sin(), 0.01 * k as f64));
            }
        }
        let shadows: Vec<_> = support.iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
        support.extend(shadows);
        let object = bar(0.18, 0.02, 0.004);
        let com = Point3::new(0.0, 0.0, 0.002);
        let leans = lean_placements(&object, &com, &support, 0.0, &LeanSettings::default());
        assert!(!leans.is_empty());
        for lean in &leans {
            // On the true wall, not on the flat face across the unseen half.
            let from_axis = (lean.contact.xy() - Point3::new(0.0, 0.2, 0.0).xy()).norm();
            assert!(from_axis > 0.038, "contact inside the cylinder: {:?}", lean.contact);
            // The bar leans on the wall: its top is over the cylinder, its foot outside.
            let foot = lean.placement * Point3::new(0.0, 0.0, 0.002);
            assert!((foot.xy() - Point3::new(0.0, 0.2, 0.0).xy()).norm() > 0.04);
        }
    }

    #[test]
    fn short_or_round_objects_do_not_lean() {
        let support = block(0.3, 0.1, 0.09);
        let cube = block(0.0, 0.05, 0.05);
        let com = Point3::new(0.0, 0.0, 0.025);
        assert!(lean_placements(&cube, &com, &support, 0.0, &LeanSettings::default()).is_empty());
    }

    #[test]
    fn a_low_support_gives_no_lean_that_only_touches_its_foot() {
        let object = bar(0.18, 0.02, 0.004);
        let com = Point3::new(0.0, 0.0, 0.002);
        let low = block(0.3, 0.1, 0.015);
        assert!(lean_placements(&object, &com, &low, 0.0, &LeanSettings::default()).is_empty());
    }

    #[test]
    fn ladder_statics() {
        // A 1 m ladder at 60° on a frictionless wall at x = 0.5: the classic μ = 1 / (2 tan 60°).
        let bottom = Point3::new(0.0, 0.0, 0.0);
        let top = Point3::new(0.5, 0.0, 0.5 * 60f64.to_radians().tan());
        let com = Point3::from((bottom.coords + top.coords) / 2.0);
        let mu = ladder_friction(&bottom, &com, &top, &-Vector3::x()).unwrap();
        assert!((mu - 1.0 / (2.0 * 60f64.to_radians().tan())).abs() < 1e-9, "{mu}");
        // Leaning away from the wall, nothing holds it.
        let away = Point3::new(-0.1, 0.0, 0.4);
        assert!(ladder_friction(&bottom, &away, &top, &-Vector3::x()).is_none());
    }
}
