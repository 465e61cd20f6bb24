//! Whether a grasp can be executed: the open hand clear of the object's own cloud on its way in,
//! the gripper clear of the table and every other obstacle, and the arm able to reach the
//! pre-grasp and the grasp; and synthesis, which applies these checks to the antipodal pairs.
//!
//! **Owns:** [`GraspContext`] (settings + the robot models it calls), [`GraspRejection`], the
//! own-cloud sweep test, [`synthesize`] and [`is_valid`]. **Must not touch:** the collision
//! geometry of arm, gripper and obstacles (it calls `robot::collision`), IK (it calls
//! `robot::model`), physics, files.
//!
//! **Main types:** [`GraspContext`], [`GraspRejection`], [`Synthesis`], [`Rejections`].

use super::antipodal::{PreparedCloud, approach_directions, contact_pairs_for_mass};
use super::edge::edge_pairs;
use super::{Grasp, GraspError, GraspSettings, is_finite_pose};
use crate::geometry::{Frame, PointCloud, Pose};
use crate::robot::Joints;
use crate::robot::collision::{CheckOptions, Collision, CollisionModel, CollisionSettings};
use crate::robot::gripper::Gripper;
use crate::robot::ik::IkError;
use crate::robot::model::{RobotModel, default_base_in_world};
use crate::robot::obstacles::CollisionScene;
use nalgebra::{Point3, Vector3};

/// How far above the scene's fingertip limit a footprint pinch puts the pad tips, m.
const TIP_ABOVE_LIMIT: f64 = 0.0005;

/// Weight of the pair quality in a grasp's quality; the rest rewards approaching from above
/// (`(1 + cos(angle to world −z)) / 2`).
const W_PAIR: f64 = 0.8;

/// Why a grasp cannot be executed at an object pose.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GraspRejection {
    /// Coincident contacts, an approach along the contact line, or non-finite values.
    #[error("degenerate grasp: no TCP frame")]
    Degenerate,
    /// The contacts are farther apart than the gripper opens with its clearance.
    #[error("grasp width {width:.4} m, expected at most {max:.4} m (stroke minus clearance)")]
    TooWide {
        /// The width, m.
        width: f64,
        /// The widest accepted, m.
        max: f64,
    },
    /// The open hand, swept from the pre-grasp to the grasp, would pass through the object's own
    /// cloud.
    #[error("{part} sweeps through the object's own cloud")]
    OwnCloud {
        /// The gripper part hit first.
        part: &'static str,
    },
    /// The open gripper meets the table or an obstacle.
    #[error("{stage}: {collision}")]
    Gripper {
        /// Where along the grasp.
        stage: Stage,
        /// The pair in contact.
        collision: Collision,
    },
    /// The arm cannot reach the TCP pose.
    #[error("{stage}: unreachable")]
    Unreachable {
        /// Where along the grasp.
        stage: Stage,
        /// The IK's reason.
        #[source]
        source: IkError,
    },
    /// The arm (or gripper) at its IK solution meets the table, an obstacle or itself.
    #[error("{stage}: arm in collision: {collision}")]
    Arm {
        /// Where along the grasp.
        stage: Stage,
        /// The pair in contact.
        collision: Collision,
    },
}

/// A pose along the execution of a grasp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Stage {
    /// `pregrasp_distance` back along the approach, pads at the pre-grasp opening.
    PreGrasp,
    /// At the grasp, pads still open.
    Grasp,
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Stage::PreGrasp => "pre-grasp",
            Stage::Grasp => "grasp",
        })
    }
}

/// A grasp that passed every check at an object pose: the TCP poses and the arm configurations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReachedGrasp {
    /// TCP at the grasp, world frame.
    pub tcp_in_world: Pose,
    /// TCP at the pre-grasp, world frame.
    pub pregrasp_in_world: Pose,
    /// Pad opening on the way in, m.
    pub opening: f64,
    /// Arm configuration at the grasp (nearest to [`GraspContext::home`]), rad.
    pub grasp_joints: Joints,
    /// Arm configuration at the pre-grasp (nearest to `grasp_joints`), rad.
    pub pregrasp_joints: Joints,
}

/// A typical UR5 configuration with the tool pointing down above the table in front of the
/// base, rad: IK solutions are chosen nearest to it.
pub const HOME: Joints = [
    0.0,
    -std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    0.0,
];

/// Settings and models that synthesis and the validity check use.
#[derive(Clone, Debug)]
pub struct GraspContext {
    /// Synthesis parameters.
    pub settings: GraspSettings,
    /// Arm, gripper and their mount (`base_in_world`), for the collision and IK checks.
    pub collision: CollisionModel,
    /// The configuration IK solutions are chosen nearest to, rad. Default [`HOME`].
    pub home: Joints,
}

impl GraspContext {
    /// A context with `settings` (validated) and the given collision model.
    pub fn new(settings: GraspSettings, collision: CollisionModel) -> Result<GraspContext, GraspError> {
        settings.validate()?;
        Ok(GraspContext {
            settings,
            collision,
            home: HOME,
        })
    }

    /// The default settings with the UR5 at `robot::model::default_base_in_world()` and the
    /// embedded Robotiq 2F-85.
    pub fn default_2f85() -> GraspContext {
        GraspContext {
            settings: GraspSettings::default(),
            collision: CollisionModel::new(
                RobotModel::ur5(),
                Gripper::robotiq_2f85(),
                default_base_in_world(),
                CollisionSettings::default(),
            ),
            home: HOME,
        }
    }

    /// The gripper.
    pub fn gripper(&self) -> &Gripper {
        self.collision.gripper()
    }

    /// The widest contact distance accepted: stroke − 2 · clearance, m.
    pub fn max_width(&self) -> f64 {
        self.gripper().stroke() - 2.0 * self.settings.clearance
    }

    /// The opening at the pre-grasp for a grasp of `width`: width + 2 · clearance, at most the
    /// stroke, m.
    pub fn pregrasp_opening(&self, width: f64) -> f64 {
        (width + 2.0 * self.settings.clearance).min(self.gripper().stroke())
    }

    /// The pre-grasp TCP pose for a grasp TCP pose: `pregrasp_distance` back along its z.
    pub fn pregrasp_of(&self, tcp_in_world: &Pose) -> Pose {
        tcp_in_world * Pose::translation(0.0, 0.0, -self.settings.pregrasp_distance)
    }
}

/// How many candidate grasps each check rejected during synthesis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Rejections {
    /// The open hand would sweep through the object's own cloud.
    pub own_cloud: usize,
    /// The open gripper meets the table or another obstacle (grasp or pre-grasp).
    pub gripper: usize,
    /// No IK solution inside the joint limits (grasp or pre-grasp).
    pub unreachable: usize,
    /// The arm meets the table, an obstacle or itself.
    pub arm: usize,
}

impl Rejections {
    fn count(&mut self, r: &GraspRejection) {
        match r {
            GraspRejection::OwnCloud { .. } => self.own_cloud += 1,
            GraspRejection::Gripper { .. } => self.gripper += 1,
            GraspRejection::Unreachable { .. } => self.unreachable += 1,
            GraspRejection::Arm { .. } => self.arm += 1,
            GraspRejection::Degenerate | GraspRejection::TooWide { .. } => {}
        }
    }
}

/// What [`synthesize`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct Synthesis {
    /// Valid grasps, object frame, best quality first.
    pub grasps: Vec<Grasp>,
    /// Antipodal pairs found (after suppression of near-duplicates).
    pub pairs: usize,
    /// Pairs whose approach directions were checked.
    pub pairs_checked: usize,
    /// Approach directions checked in all.
    pub candidates_checked: usize,
    /// Rejections by check.
    pub rejections: Rejections,
}

/// An axis-aligned box in the TCP frame, m.
#[derive(Clone, Copy, Debug)]
struct PartBox {
    name: &'static str,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl PartBox {
    fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|k| p[k] >= self.lo[k] && p[k] <= self.hi[k])
    }
}

/// The gripper's parts at `opening` as TCP-frame boxes (each part's AABB) swept back along −z by
/// `sweep` m, the path from the pre-grasp to the grasp. The pads' inner faces stay at
/// ±opening/2, so points between the pads are never inside a part.
fn swept_boxes(gripper: &Gripper, opening: f64, sweep: f64) -> Vec<PartBox> {
    gripper
        .shapes(opening)
        .into_iter()
        .map(|part| {
            let (lo, hi) = primitive_aabb(&part.part_in_tcp, &part.primitive);
            let lo = Vector3::new(lo.x, lo.y, lo.z - sweep);
            PartBox {
                name: part.name,
                lo,
                hi,
            }
        })
        .collect()
}

/// The AABB of a primitive placed at `shape_in_tcp`, m.
fn primitive_aabb(shape_in_tcp: &Pose, primitive: &crate::robot::primitive::Primitive) -> (Vector3<f64>, Vector3<f64>) {
    use crate::robot::primitive::Primitive;
    let r = shape_in_tcp.rotation.to_rotation_matrix().into_inner();
    let c = shape_in_tcp.translation.vector;
    let half = match *primitive {
        Primitive::Sphere { radius } => Vector3::repeat(radius),
        Primitive::Cuboid { half_extents } => r.abs() * half_extents,
        Primitive::Capsule { half_length, radius } | Primitive::Cylinder { half_length, radius } => {
            // A segment along local z swept by a ball (conservative for a cylinder).
            let axis = r.column(2).abs() * half_length;
            axis + Vector3::repeat(radius)
        }
    };
    (c - half, c + half)
}

/// The anchors of the cloud (a farthest-point subset, a few mm apart: finer than the pads and
/// fingers are thick) around one contact pair, in the pair frame: `alpha` along the first approach
/// direction `a0`, `beta` along the contact line `u`, `gamma` along `u × a0`, origin at the
/// midpoint. An approach at angle θ with the TCP `depth` behind the midpoint has TCP coordinates
/// x = γ cos θ − α sin θ, y = β, z = α cos θ + γ sin θ + depth. Turning about the contact line
/// keeps β and ρ = √(α² + γ²), so each box only needs the points whose β and ρ it can hold:
/// `candidates[depth][box]`.
struct PairFrame {
    candidates: Vec<Vec<Vec<[f64; 3]>>>,
}

impl PairFrame {
    fn new(
        cloud: &PreparedCloud,
        mid: &Point3<f64>,
        a0: &Vector3<f64>,
        u: &Vector3<f64>,
        boxes: &[PartBox],
        depths: &[f64],
    ) -> Self {
        let b = u.cross(a0);
        let points: Vec<[f64; 4]> = cloud
            .anchors
            .iter()
            .map(|&i| {
                let v = cloud.points[i].cast::<f64>() - mid;
                let (alpha, gamma) = (v.dot(a0), v.dot(&b));
                [alpha, v.dot(u), gamma, alpha.hypot(gamma)]
            })
            .collect();
        let candidates = depths
            .iter()
            .map(|&depth| {
                boxes
                    .iter()
                    .map(|bx| {
                        // The box's (x, z) rectangle around the midpoint: ρ bounds.
                        let (x0, x1) = (bx.lo.x, bx.hi.x);
                        let (z0, z1) = (bx.lo.z - depth, bx.hi.z - depth);
                        let gap = |lo: f64, hi: f64| (lo.max(0.0) + (-hi).max(0.0)).max(0.0);
                        let rho_min = gap(x0, x1).hypot(gap(z0, z1));
                        let rho_max = x0.abs().max(x1.abs()).hypot(z0.abs().max(z1.abs()));
                        points
                            .iter()
                            .filter(|p| p[1] >= bx.lo.y && p[1] <= bx.hi.y && p[3] >= rho_min && p[3] <= rho_max)
                            .map(|p| [p[0], p[1], p[2]])
                            .collect()
                    })
                    .collect()
            })
            .collect();
        PairFrame { candidates }
    }

    /// A box holding a point at approach angle `theta` with the TCP `depths[k]` behind the
    /// midpoint.
    fn first_hit(&self, boxes: &[PartBox], theta: f64, k: usize, depth: f64) -> Option<&'static str> {
        let (s, c) = theta.sin_cos();
        for (bx, points) in boxes.iter().zip(&self.candidates[k]) {
            for &[alpha, beta, gamma] in points {
                let t = Vector3::new(gamma * c - alpha * s, beta, alpha * c + gamma * s + depth);
                if bx.contains(&t) {
                    return Some(bx.name);
                }
            }
        }
        None
    }
}

/// Synthesises up to `n` valid grasps of the object whose partial cloud is `cloud_in_world`
/// (world frame, [`Frame::world`]) and whose frame sits at `object_in_world`; the grasps are
/// returned in the object frame, best quality first.
///
/// `scene` holds the table and the obstacles the hand and arm must avoid, in the world frame;
/// it may contain the grasped object's own obstacle under `object_id`, which is then skipped
/// (the pads touch it by design; the object's own cloud is checked point by point instead).
///
/// Pairs are the antipodal pairs ([`super::antipodal::contact_pairs`]) and the footprint pinches of an object
/// lying low ([`edge_pairs`], tips at the scene's fingertip limit), taken best first; for each,
/// the approach directions are tried from the one closest to straight down (world −z) outwards,
/// each first with the pads centred on the contacts and then with the contacts `pad_tip_margin`
/// from the pad tips ([`Grasp::depth`]; a footprint pinch has the one depth that puts its tips
/// at the limit), and up to `grasps_per_pair` that pass every check ([`check_grasp`], after the own-cloud sweep) are kept, until `n` grasps are
/// found or `max_pairs` pairs are checked. A grasp's quality is
/// 0.8 · pair quality + 0.2 · (1 + cos(angle between approach and world −z)) / 2.
pub fn synthesize(
    cloud_in_world: &PointCloud,
    object_in_world: &Pose,
    context: &GraspContext,
    scene: &CollisionScene,
    object_id: Option<&str>,
    n: usize,
) -> Result<Synthesis, GraspError> {
    let (prepared, pairs, down_in_object) = prepare_pairs(cloud_in_world, object_in_world, context, scene)?;
    let mut out = Synthesis {
        grasps: Vec::new(),
        pairs: pairs.len(),
        pairs_checked: 0,
        candidates_checked: 0,
        rejections: Rejections::default(),
    };
    for pair in &pairs {
        if out.grasps.len() >= n {
            break;
        }
        out.pairs_checked += 1;
        let mut kept = 0;
        for (grasp, depths) in swept_candidates(&prepared, pair, context, &down_in_object, &mut out) {
            // One depth per direction: the first that passes.
            let Some(found) = depths.into_iter().find_map(|depth| {
                let g = Grasp { depth, ..grasp };
                match check_grasp(&g, object_in_world, scene, context, object_id) {
                    Ok(_) => Some(g),
                    Err(r) => {
                        out.rejections.count(&r);
                        None
                    }
                }
            }) else {
                continue;
            };
            out.grasps.push(found);
            kept += 1;
            if kept >= context.settings.grasps_per_pair || out.grasps.len() >= n {
                break;
            }
        }
    }
    out.grasps.sort_by(|a, b| b.quality.total_cmp(&a.quality));
    Ok(out)
}

/// Grasps of an object in its own frame that pass every check that does not depend on where
/// the object is (width, the own-cloud sweep), for a planner that re-checks reach and collision
/// at each pose ([`check_grasp`]) as it moves the object: pairs as [`synthesize`] finds them at
/// `object_in_world` (best first), and of each pair `per_pair` of the approach directions that
/// pass, spread evenly over the circle (the first depth of each), at most `n` in all. Unlike
/// [`synthesize`]'s, these include approaches that are only reachable once the object is
/// turned over.
pub fn object_grasps(
    cloud_in_world: &PointCloud,
    object_in_world: &Pose,
    context: &GraspContext,
    scene: &CollisionScene,
    n: usize,
    per_pair: usize,
) -> Result<Vec<Grasp>, GraspError> {
    let (prepared, pairs, down_in_object) = prepare_pairs(cloud_in_world, object_in_world, context, scene)?;
    let mut record = Synthesis {
        grasps: Vec::new(),
        pairs: pairs.len(),
        pairs_checked: 0,
        candidates_checked: 0,
        rejections: Rejections::default(),
    };
    let mut out = Vec::new();
    for pair in &pairs {
        if out.len() >= n {
            break;
        }
        let mut passing = swept_candidates(&prepared, pair, context, &down_in_object, &mut record);
        // Back into angle order about the contact line, then every k-th.
        let Some(u) = (pair.q - pair.p).try_normalize(1e-12) else {
            continue;
        };
        let a0 = passing.first().map(|(g, _)| g.approach).unwrap_or_else(Vector3::zeros);
        let b = u.cross(&a0);
        passing.sort_by(|(x, _), (y, _)| {
            let angle = |d: &Vector3<f64>| d.dot(&b).atan2(d.dot(&a0));
            angle(&x.approach).total_cmp(&angle(&y.approach))
        });
        let stride = passing.len().div_ceil(per_pair.max(1)).max(1);
        for (grasp, depths) in passing.into_iter().step_by(stride) {
            if let Some(&depth) = depths.first() {
                out.push(Grasp { depth, ..grasp });
            }
            if out.len() >= n {
                break;
            }
        }
    }
    Ok(out)
}

/// An object's contact pairs, found once where it was observed, from which grasps are drawn for
/// moves that turn it over ([`TurnGrasps::for_turn`]).
pub struct TurnGrasps {
    prepared: PreparedCloud,
    pairs: Vec<super::ContactPair>,
}

impl std::fmt::Debug for TurnGrasps {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TurnGrasps").field("pairs", &self.pairs.len()).finish()
    }
}

impl TurnGrasps {
    /// The pairs of the object's cloud (world frame) at `object_in_world`, as [`synthesize`]
    /// finds them there (the table of `scene` sets the footprint pinches).
    pub fn new(
        cloud_in_world: &PointCloud,
        object_in_world: &Pose,
        context: &GraspContext,
        scene: &CollisionScene,
    ) -> Result<TurnGrasps, GraspError> {
        let (prepared, pairs, _) = prepare_pairs(cloud_in_world, object_in_world, context, scene)?;
        Ok(TurnGrasps { prepared, pairs })
    }

    /// At most `n` grasps (object frame) for moving the object from the pose `from` to the pose
    /// `to` (both object in world) when the move turns it: the hand comes from above at both
    /// ends, so an approach is rated by the worse of its two angles to straight down, and none
    /// more than `max_tilt` (rad) off at either end is kept. A turn of 90° about the contact line
    /// is made with approaches 45° off vertical at both ends, which grasps spread every 90°
    /// around the contact line rarely include. Per pair (best first) the passing approach nearest
    /// the bisector of the two downs, its own cloud swept as [`synthesize`] sweeps it; one grasp
    /// per pair. Reach and collision at each end are the caller's ([`check_grasp`]).
    pub fn for_turn(&self, context: &GraspContext, from: &Pose, to: &Pose, n: usize, max_tilt: f64) -> Vec<Grasp> {
        let down_from = from.rotation.inverse() * -Vector3::z();
        let down_to = to.rotation.inverse() * -Vector3::z();
        // Nothing comes from above at both ends of a half turn.
        let Some(bisector) = (down_from + down_to).try_normalize(1e-6) else {
            return Vec::new();
        };
        let min_cos = max_tilt.cos();
        let worst = |d: &Vector3<f64>| d.dot(&down_from).min(d.dot(&down_to));
        let mut record = Synthesis {
            grasps: Vec::new(),
            pairs: self.pairs.len(),
            pairs_checked: 0,
            candidates_checked: 0,
            rejections: Rejections::default(),
        };
        let mut out = Vec::new();
        for pair in &self.pairs {
            if out.len() >= n {
                break;
            }
            let Some(u) = (pair.q - pair.p).try_normalize(1e-12) else {
                continue;
            };
            // The best approach of this pair is the bisector's part across the contact line.
            if u.dot(&bisector).abs() > (1.0 - min_cos * min_cos).sqrt() {
                continue;
            }
            let directions: Vec<(Vector3<f64>, f64)> =
                approach_directions(&pair.p, &pair.q, &bisector, context.settings.approaches)
                    .into_iter()
                    .map(|(d, _)| (d, worst(&d)))
                    .filter(|(_, w)| *w >= min_cos)
                    .collect();
            record.pairs_checked += 1;
            let swept = swept_directions(&self.prepared, pair, context, directions, &mut record);
            if let Some((grasp, depths)) = swept.into_iter().next()
                && let Some(&depth) = depths.first()
            {
                out.push(Grasp { depth, ..grasp });
            }
        }
        out
    }
}

/// The prepared cloud (object frame), its pairs (antipodal and footprint pinches, best first, at
/// most `max_pairs`) and the world's down in the object frame.
fn prepare_pairs(
    cloud_in_world: &PointCloud,
    object_in_world: &Pose,
    context: &GraspContext,
    scene: &CollisionScene,
) -> Result<(PreparedCloud, Vec<super::ContactPair>, Vector3<f64>), GraspError> {
    cloud_in_world.check_frame(&Frame::world())?;
    if !is_finite_pose(object_in_world) {
        return Err(GraspError::NonFinitePose {
            what: "object_in_world",
        });
    }
    let settings = &context.settings;
    settings.validate()?;
    let world_in_object = object_in_world.inverse();
    let cloud_in_object = cloud_in_world.transformed(&world_in_object, Frame::named("object"));
    let prepared = PreparedCloud::new(&cloud_in_object, settings)?;
    let max_width = context.max_width();
    let down_in_object = world_in_object.rotation * -Vector3::z();
    // One mass estimate for both kinds of pair: it depends on the cloud and down only.
    let mass = prepared.mass_estimate(&down_in_object);
    let mut pairs = contact_pairs_for_mass(&prepared, max_width, &down_in_object, &mass, settings);
    // The pads' tips may come this low beside an object lying flat (a hair above the limit,
    // so the grasp pose itself passes the fingertip test).
    let tip_height = scene.fingertip_limit() + TIP_ABOVE_LIMIT;
    pairs.extend(edge_pairs(
        &prepared,
        object_in_world,
        tip_height,
        max_width,
        context.gripper().pad_depth(),
        &down_in_object,
        &mass,
        settings,
    ));
    pairs.sort_by(|a, b| b.quality.total_cmp(&a.quality).then((a.i, a.j).cmp(&(b.i, b.j))));
    pairs.truncate(settings.max_pairs);
    Ok((prepared, pairs, down_in_object))
}

/// The approach directions of `pair` (closest to `down` first, of `settings.approaches` about the
/// contact line) whose hand sweep misses the object's own cloud at one depth at least, each as a
/// grasp (depth 0) with the depths that pass, in the order to try; counts the candidates and the
/// own-cloud rejections in `record`.
fn swept_candidates(
    prepared: &PreparedCloud,
    pair: &super::ContactPair,
    context: &GraspContext,
    down: &Vector3<f64>,
    record: &mut Synthesis,
) -> Vec<(Grasp, Vec<f64>)> {
    let directions = approach_directions(&pair.p, &pair.q, down, context.settings.approaches);
    swept_directions(prepared, pair, context, directions, record)
}

/// [`swept_candidates`] over given `directions` of `pair` (unit, across the contact line), each
/// with the cosine its grasp's quality rewards.
fn swept_directions(
    prepared: &PreparedCloud,
    pair: &super::ContactPair,
    context: &GraspContext,
    directions: Vec<(Vector3<f64>, f64)>,
    record: &mut Synthesis,
) -> Vec<(Grasp, Vec<f64>)> {
    let settings = &context.settings;
    let (Some(&(a0, _)), Some(u)) = (directions.first(), (pair.q - pair.p).try_normalize(1e-12)) else {
        return Vec::new();
    };
    let pad_depth = context.gripper().pad_depth();
    let opening = context.pregrasp_opening(pair.width());
    let boxes = swept_boxes(context.gripper(), opening, settings.pregrasp_distance);
    let depths = match pair.tip_margin {
        Some(margin) => vec![(pad_depth - margin).max(0.0)],
        None => vec![0.0, (pad_depth - settings.pad_tip_margin).max(0.0)],
    };
    let mid = nalgebra::center(&pair.p, &pair.q);
    let frame = PairFrame::new(prepared, &mid, &a0, &u, &boxes, &depths);
    let b = u.cross(&a0);
    let mut out = Vec::new();
    for (d, cos_down) in directions {
        let theta = d.dot(&b).atan2(d.dot(&a0));
        let mut passing = Vec::new();
        for (k, &depth) in depths.iter().enumerate() {
            if k > 0 && depth <= 0.0 {
                break;
            }
            record.candidates_checked += 1;
            match frame.first_hit(&boxes, theta, k, depth) {
                Some(part) => record.rejections.count(&GraspRejection::OwnCloud { part }),
                None => passing.push(depth),
            }
        }
        if !passing.is_empty() {
            let grasp = Grasp {
                p: pair.p,
                q: pair.q,
                approach: d,
                depth: 0.0,
                quality: W_PAIR * pair.quality + (1.0 - W_PAIR) * (1.0 + cos_down) / 2.0,
            };
            out.push((grasp, passing));
        }
    }
    out
}

/// Checks `grasp` (object frame) for the object at `object_in_world` against `scene` (world
/// frame; the obstacle `object_id`, the grasped object itself, is skipped): a TCP frame exists,
/// the width fits the stroke with the clearance, the open gripper is clear of the table and the
/// obstacles at the pre-grasp and at the grasp, both are reachable inside the joint limits, and
/// the arm is clear at both: the grasp's IK solutions are tried nearest to
/// [`GraspContext::home`] first (joint differences wrapped to (−π, π]), each with the pre-grasp
/// solution nearest to it, and the first pair clear of collisions wins; otherwise the first
/// solution's rejection is returned. The own-cloud sweep of synthesis is not repeated: it lives in the object frame, so it
/// holds at any object pose.
pub fn check_grasp(
    grasp: &Grasp,
    object_in_world: &Pose,
    scene: &CollisionScene,
    context: &GraspContext,
    object_id: Option<&str>,
) -> Result<ReachedGrasp, GraspRejection> {
    let tcp_in_world = grasp.tcp_in_world(object_in_world).ok_or(GraspRejection::Degenerate)?;
    let max = context.max_width();
    if grasp.width().is_nan() || grasp.width() > max {
        return Err(GraspRejection::TooWide {
            width: grasp.width(),
            max,
        });
    }
    let opening = context.pregrasp_opening(grasp.width());
    let pregrasp_in_world = context.pregrasp_of(&tcp_in_world);
    let model = &context.collision;
    for (stage, tcp) in [(Stage::Grasp, &tcp_in_world), (Stage::PreGrasp, &pregrasp_in_world)] {
        if let Some(collision) = model.gripper_collision(tcp, opening, scene, object_id) {
            return Err(GraspRejection::Gripper { stage, collision });
        }
    }
    let robot = model.robot();
    let world_in_base = model.base_in_world().inverse();
    let flange_in_tcp = context.gripper().tcp_in_flange().inverse();
    let flange_of = |tcp: &Pose| world_in_base * tcp * flange_in_tcp;
    let mut solutions = robot
        .ik(&flange_of(&tcp_in_world))
        .map_err(|source| GraspRejection::Unreachable {
            stage: Stage::Grasp,
            source,
        })?;
    // Nearest to home first (joint differences wrapped to (−π, π]); ties keep IK order.
    let distance = |q: &Joints| {
        q.iter()
            .zip(&context.home)
            .map(|(a, b)| crate::robot::ik::wrap_to_pi(a - b).powi(2))
            .sum::<f64>()
    };
    solutions.sort_by(|a, b| distance(a).total_cmp(&distance(b)));
    let ignore: Vec<&str> = object_id.into_iter().collect();
    let options = CheckOptions {
        ignore_obstacles: &ignore,
        held_support: None,
    };
    let mut first_failure = None;
    for grasp_joints in solutions {
        let attempt = robot
            .ik_nearest(&flange_of(&pregrasp_in_world), &grasp_joints)
            .map_err(|source| GraspRejection::Unreachable {
                stage: Stage::PreGrasp,
                source,
            })
            .and_then(|pregrasp_joints| {
                for (stage, q) in [(Stage::Grasp, &grasp_joints), (Stage::PreGrasp, &pregrasp_joints)] {
                    model
                        .check_with(q, opening, None, scene, &options)
                        .map_err(|collision| GraspRejection::Arm { stage, collision })?;
                }
                Ok(pregrasp_joints)
            });
        match attempt {
            Ok(pregrasp_joints) => {
                return Ok(ReachedGrasp {
                    tcp_in_world,
                    pregrasp_in_world,
                    opening,
                    grasp_joints,
                    pregrasp_joints,
                });
            }
            Err(r) => {
                first_failure.get_or_insert(r);
            }
        }
    }
    // `ik` returns at least one solution, so a failure was recorded.
    Err(first_failure.unwrap_or(GraspRejection::Degenerate))
}

/// Whether `grasp` (object frame) can be executed with the object at `object_in_world` in
/// `scene` (skipping the obstacle `object_id`): the arm configuration at the grasp, or why not.
/// See [`check_grasp`] for the checks and for the pre-grasp.
pub fn is_valid(
    grasp: &Grasp,
    object_in_world: &Pose,
    scene: &CollisionScene,
    context: &GraspContext,
    object_id: Option<&str>,
) -> Result<Joints, GraspRejection> {
    check_grasp(grasp, object_in_world, scene, context, object_id).map(|r| r.grasp_joints)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::antipodal::tests::box_cloud;

    fn context() -> GraspContext {
        GraspContext::default_2f85()
    }

    fn table() -> CollisionScene {
        CollisionScene::default()
    }

    #[test]
    fn a_box_on_the_table_is_grasped_across_its_narrow_side_from_above() {
        // A 0.03 × 0.10 × 0.06 box standing on the table, cloud in the world frame.
        let object_in_world = Pose::translation(0.05, 0.02, 0.03);
        let cloud = box_cloud([0.015, 0.05, 0.03], 0.004).transformed(&object_in_world, Frame::world());
        let ctx = context();
        let s = synthesize(&cloud, &object_in_world, &ctx, &table(), None, 20).unwrap();
        assert!(s.grasps.len() >= 10, "{s:?}");
        for g in &s.grasps {
            assert!(g.width() <= ctx.max_width() + 1e-9);
            assert!(g.approach.dot(&(g.q - g.p)).abs() < 1e-9);
            assert!(is_valid(g, &object_in_world, &table(), &ctx, None).is_ok());
        }
        let best = s.grasps[0];
        assert!((best.width() - 0.03).abs() < 0.006, "{best:?}");
        assert!(best.approach.z < -0.9, "from above: {best:?}");
        assert!(s.grasps.windows(2).all(|w| w[0].quality >= w[1].quality));
    }

    #[test]
    fn turn_grasps_come_from_above_at_both_ends_of_a_quarter_turn() {
        // The 0.03 × 0.10 × 0.06 box, then turned a quarter about its x axis onto its long side.
        let from = Pose::translation(0.05, 0.02, 0.03);
        let to = Pose::from_parts(
            nalgebra::Translation3::new(0.05, 0.02, 0.015),
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        );
        let cloud = box_cloud([0.015, 0.05, 0.03], 0.004).transformed(&from, Frame::world());
        let ctx = context();
        let turns = TurnGrasps::new(&cloud, &from, &ctx, &table()).unwrap();
        let max_tilt = 60f64.to_radians();
        let grasps = turns.for_turn(&ctx, &from, &to, 6, max_tilt);
        assert!(!grasps.is_empty() && grasps.len() <= 6, "{grasps:?}");
        let down = |pose: &Pose| pose.rotation.inverse() * -Vector3::z();
        for (i, g) in grasps.iter().enumerate() {
            let u = (g.q - g.p).normalize();
            assert!(g.approach.dot(&u).abs() < 1e-9, "{g:?}");
            // Only a pair across the turn axis keeps a grasp from above at both ends.
            assert!(u.x.abs() > 0.9, "{g:?}");
            for pose in [&from, &to] {
                assert!(g.approach.dot(&down(pose)) >= max_tilt.cos() - 1e-9, "{g:?}");
            }
            assert!(grasps[..i].iter().all(|o| (o.p, o.q) != (g.p, g.q)), "one per pair");
        }
        // About 45° off vertical at both ends: the bisector of the two downs.
        let best = grasps[0];
        let bisector = (down(&from) + down(&to)).normalize();
        assert!(best.approach.dot(&bisector) > 10f64.to_radians().cos(), "{best:?}");
        // Nothing comes from above at both ends of a half turn.
        let flipped = Pose::from_parts(
            nalgebra::Translation3::new(0.05, 0.02, 0.03),
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        assert!(turns.for_turn(&ctx, &from, &flipped, 6, max_tilt).is_empty());
    }

    #[test]
    fn inner_faces_of_two_thick_walls_are_never_pinched() {
        // Two 0.02 m thick walls with faces at |y| = 0.015 and 0.035. The pair of inner faces
        // (0.03 apart) is antipodal, but its fingers would sit inside the walls.
        let object_in_world = Pose::translation(0.0, 0.0, 0.03);
        let mut cloud = box_cloud([0.04, 0.01, 0.03], 0.003)
            .transformed(&Pose::translation(0.0, 0.025, 0.0), Frame::named("object"));
        cloud
            .extend(
                &box_cloud([0.04, 0.01, 0.03], 0.003)
                    .transformed(&Pose::translation(0.0, -0.025, 0.0), Frame::named("object")),
            )
            .unwrap();
        let cloud = cloud.transformed(&object_in_world, Frame::world());
        // No voxel averaging, so the points checked below are the ones synthesis saw.
        let mut ctx = context();
        ctx.settings.voxel = 0.0;
        let s = synthesize(&cloud, &object_in_world, &ctx, &table(), None, 200).unwrap();
        assert!(s.rejections.own_cloud > 0, "{:?}", s.rejections);
        assert!(!s.grasps.is_empty());
        for g in &s.grasps {
            let inner = g.p.y.abs() < 0.02 && g.q.y.abs() < 0.02 && g.p.y * g.q.y < 0.0;
            assert!(!inner, "pinches the inner faces: {g:?}");
            // The swept finger boxes at the pre-grasp opening hold no cloud point.
            let tcp = g.tcp_in_world(&object_in_world).unwrap();
            let boxes = swept_boxes(
                ctx.gripper(),
                ctx.pregrasp_opening(g.width()),
                ctx.settings.pregrasp_distance,
            );
            for p in &cloud.points {
                let t = tcp.inverse() * p.cast::<f64>();
                assert!(boxes.iter().all(|b| !b.contains(&t.coords)), "{g:?} hits {t:?}");
            }
        }
    }

    #[test]
    fn synthesis_is_deterministic_and_checks_its_input() {
        let object_in_world = Pose::translation(0.0, 0.0, 0.03);
        let cloud = box_cloud([0.015, 0.04, 0.03], 0.004).transformed(&object_in_world, Frame::world());
        let ctx = context();
        let a = synthesize(&cloud, &object_in_world, &ctx, &table(), None, 30).unwrap();
        let b = synthesize(&cloud, &object_in_world, &ctx, &table(), None, 30).unwrap();
        assert_eq!(a, b);
        let wrong = PointCloud::new(Frame::named("camera"), cloud.points.clone());
        assert!(synthesize(&wrong, &object_in_world, &ctx, &table(), None, 30).is_err());
        let mut nan_pose = object_in_world;
        nan_pose.translation.x = f64::NAN;
        assert!(matches!(
            synthesize(&cloud, &nan_pose, &ctx, &table(), None, 30),
            Err(GraspError::NonFinitePose { .. })
        ));
    }
}
