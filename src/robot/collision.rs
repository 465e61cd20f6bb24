//! Collision checks of the UR5, its 2F-85 gripper at a given opening and a held object against
//! the table and obstacles known from partial clouds, and against themselves.
//!
//! **Owns:** [`CollisionModel`] (the arm's and gripper's parry shapes, built once, and the
//! self-collision pairs to test), [`CollisionSettings`], [`CheckOptions`], the report types
//! [`Collision`], [`Body`] and [`Cause`]. **Must not touch:** ground-truth meshes, inverse
//! kinematics and planning (callers pass joint vectors), physics.
//!
//! **Main types:** [`CollisionModel`], [`CollisionSettings`], [`CheckOptions`], [`Support`],
//! [`Collision`], [`Body`].
//!
//! How a check runs (no broad phase; a handful of bodies against a handful of obstacles):
//! every piece (one primitive of a link, of the gripper, or the held object's volume) is placed in
//! the world, its world AABB is computed, and only pieces whose AABB meets an obstacle's AABB get
//! parry's exact `intersection_test`. The table is the half-space below `table_height +
//! table_clearance` (`+ fingertip_clearance` for the fingers and pads); the lowest point of a convex piece is exactly its AABB's lowest corner, so
//! the AABB alone decides table contact. A pair parry's intersection test calls intersecting is
//! confirmed with its distance query (the GJK intersection test alone reported a cylinder and a
//! capsule 0.93 mm apart as touching). Pairs parry cannot test count as collisions.
//!
//! Which pairs are tested:
//! - every link piece, gripper part and the held object against the table (except links fixed to
//!   the base, which stands on the table) and against every obstacle not ignored;
//! - self-collision: link pieces of non-adjacent links (chain index differs by more than one) and
//!   gripper parts against every link but the last (`wrist_3_link`, which carries the gripper),
//!   minus the pairs found in contact in every one of [`SELF_COLLISION_SAMPLES`] random
//!   configurations when the model is built (they overlap by construction, as MoveIt's setup
//!   assistant's "always in collision" pairs; listed by [`CollisionModel::disabled_pairs`]);
//! - the held object against every link (it is rigidly attached to the gripper, so it is not
//!   tested against the gripper, whose pads legitimately touch it).
//!
//! The grasped object and its support: grasp synthesis tests the gripper alone with
//! [`CollisionModel::gripper_collision`], whose `ignore` skips the grasped object's own obstacle.
//! When an object is held, the caller removes its cloud's obstacle from the scene or names it in
//! [`CheckOptions::ignore_obstacles`]. At a pick or place pose the held object rests on its
//! support (the table or another obstacle) and its margin-grown volume overlaps the support's:
//! [`CheckOptions::held_support`] skips exactly that one pair (held object vs its support); the
//! arm and the gripper are still tested against the support. Motion code sets it only for the
//! waypoints within the approach distance of the pick/place pose.

use super::Joints;
use super::gripper::Gripper;
use super::model::RobotModel;
use super::obstacles::{CollisionScene, HeldObject, Obstacle};
use crate::geometry::{Pose, glam_adapter};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::Pose3;
use parry3d::query;
use parry3d::shape::SharedShape;
use rand::Rng;
use std::fmt;

/// Random configurations sampled when a model is built to find link pairs that always overlap.
pub const SELF_COLLISION_SAMPLES: usize = 256;

/// A part of the robot, of the held object or of the scene, as named in collision reports.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Body {
    /// An arm link, by its URDF name.
    Link(String),
    /// A gripper part (`palm`, `left_pad`, ...).
    Gripper(&'static str),
    /// The held object, by its id.
    Held(String),
    /// A scene obstacle, by its id.
    Obstacle(String),
    /// The table.
    Table,
    /// The joint vector, the opening or a pose given to the check (when it is not finite).
    Input,
}

impl fmt::Display for Body {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Body::Link(name) => f.write_str(name),
            Body::Gripper(part) => write!(f, "gripper {part}"),
            Body::Held(id) => write!(f, "held object {id}"),
            Body::Obstacle(id) => write!(f, "obstacle {id}"),
            Body::Table => f.write_str("table"),
            Body::Input => f.write_str("input"),
        }
    }
}

/// Why two bodies are reported.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Cause {
    /// Their volumes (margins included) intersect.
    Contact,
    /// parry cannot test this pair of shapes; counted as a collision to stay safe.
    Unsupported,
    /// A joint value, the opening or a pose is NaN or infinite: nothing can be checked.
    NotFinite,
}

/// A failed collision check: the first pair found in contact.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}", describe(.a, .b, .cause))]
pub struct Collision {
    /// The robot-side body (link, gripper part or held object).
    pub a: Body,
    /// What it meets (obstacle, table, another link or part).
    pub b: Body,
    /// Why.
    pub cause: Cause,
}

fn describe(a: &Body, b: &Body, cause: &Cause) -> String {
    match cause {
        Cause::Contact => format!("{a} vs {b}"),
        Cause::Unsupported => format!("{a} vs {b} (pair not supported by parry, counted as a collision)"),
        Cause::NotFinite => format!("{a}: a joint value, the opening or a pose is not finite"),
    }
}

/// Margins added to the robot's own shapes, m (obstacles carry their own, see
/// `ObstacleSettings::margin`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionSettings {
    /// Added to every arm link primitive. Default 0 (the URDF shapes already enclose the links);
    /// valid 0..=0.05.
    pub link_margin: f64,
    /// Added to every gripper part. Default 0; valid 0..=0.05.
    pub gripper_margin: f64,
    /// Seed of the sampled configurations that find always-overlapping link pairs. Default 0.
    pub seed: u64,
}

impl Default for CollisionSettings {
    fn default() -> Self {
        CollisionSettings {
            link_margin: 0.0,
            gripper_margin: 0.0,
            seed: 0,
        }
    }
}

/// What a held object may touch without it being a collision.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Support<'a> {
    /// It rests on the table.
    Table,
    /// It rests on (or in) the obstacle with this id.
    Obstacle(&'a str),
    /// It stands on the table and leans on the obstacle with this id: both contacts allowed.
    Leaning(&'a str),
}

/// Per-check options of [`CollisionModel::check_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CheckOptions<'a> {
    /// Obstacles skipped entirely, by id (e.g. the held object's own cloud left in the scene).
    pub ignore_obstacles: &'a [&'a str],
    /// At a pick or place pose: the held object's contact with this support is allowed (only the
    /// held-object-vs-support pair is skipped).
    pub held_support: Option<Support<'a>>,
}

/// Who carries a piece.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Owner {
    /// Index into `RobotModel::links`.
    Link(usize),
    /// Index into the gripper's parts.
    Gripper(usize),
}

/// One convex shape (or compound) in its owner's frame.
#[derive(Clone)]
struct Piece {
    owner: Owner,
    shape_in_owner: Pose3,
    shape: SharedShape,
    /// For gripper parts: +1/−1 when it moves with the left/right finger (by ±opening/2 along the
    /// TCP's y), 0 when fixed.
    finger_sign: f32,
}

/// A piece placed in the world.
#[derive(Clone, Copy)]
struct Placed {
    pose: Pose3,
    aabb: Aabb,
}

/// The arm, gripper and self-collision pairs, ready for repeated checks.
#[derive(Clone)]
pub struct CollisionModel {
    robot: RobotModel,
    gripper: Gripper,
    base_in_world: Pose,
    settings: CollisionSettings,
    gripper_names: Vec<&'static str>,
    link_pieces: Vec<Piece>,
    gripper_pieces: Vec<Piece>,
    /// Links that are fixed to the base (not tested against the table).
    on_base: Vec<bool>,
    /// Index of the link that carries the gripper (the last link with shapes or the chain tip).
    wrist_link: usize,
    /// Self-collision pairs as (piece, piece) indices into `link_pieces ++ gripper_pieces`.
    self_pairs: Vec<(usize, usize)>,
    disabled: Vec<(Body, Body)>,
}

impl fmt::Debug for CollisionModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("CollisionModel")
            .field("robot", &self.robot.name)
            .field("gripper", &self.gripper.name())
            .field("base_in_world", &self.base_in_world)
            .field("settings", &self.settings)
            .field("link_pieces", &self.link_pieces.len())
            .field("gripper_pieces", &self.gripper_pieces.len())
            .field("self_pairs", &self.self_pairs.len())
            .field("disabled", &self.disabled)
            .finish()
    }
}

/// The pose `shape_in_frame` as parry's pose and shape, margin applied.
fn piece(owner: Owner, shape_in_owner: &Pose, primitive: &super::primitive::Primitive, margin: f64) -> Piece {
    let (shape_in_owner, shape) = primitive.to_parry(shape_in_owner, margin);
    Piece {
        owner,
        shape_in_owner,
        shape,
        finger_sign: 0.0,
    }
}

fn intersects(a: &Placed, sa: &SharedShape, b: &Placed, sb: &SharedShape) -> Result<bool, Cause> {
    if !a.aabb.intersects(&b.aabb) {
        return Ok(false);
    }
    match query::intersection_test(&a.pose, sa.as_ref(), &b.pose, sb.as_ref()) {
        Ok(r) if !r.intersecting => Ok(false),
        // parry's GJK intersection test reports pairs up to about 1 mm apart as intersecting
        // (seen for a cylinder and a capsule 0.93 mm apart); confirm with the distance query,
        // which only runs for the rare pairs that are in contact or nearly so.
        Ok(_) => match query::distance(&a.pose, sa.as_ref(), &b.pose, sb.as_ref()) {
            Ok(d) => Ok(d.distance <= 0.0),
            Err(_) => Err(Cause::Unsupported),
        },
        Err(_) => Err(Cause::Unsupported),
    }
}

impl CollisionModel {
    /// Builds the shapes of `robot`'s links and `gripper`'s parts, mounted at `base_in_world`
    /// (the base frame in the world, e.g. `model::default_base_in_world()`), and finds the
    /// always-overlapping self-collision pairs. Margins outside 0..=0.05 m are clamped.
    pub fn new(robot: RobotModel, gripper: Gripper, base_in_world: Pose, settings: CollisionSettings) -> Self {
        let settings = CollisionSettings {
            link_margin: settings.link_margin.clamp(0.0, 0.05),
            gripper_margin: settings.gripper_margin.clamp(0.0, 0.05),
            ..settings
        };
        let mut link_pieces = Vec::new();
        for (i, link) in robot.links.iter().enumerate() {
            for (shape_in_link, primitive) in &link.shapes {
                link_pieces.push(piece(Owner::Link(i), shape_in_link, primitive, settings.link_margin));
            }
        }
        let on_base = robot.links.iter().map(|l| l.dh_frame == 0).collect();
        let wrist_link = robot
            .links
            .iter()
            .rposition(|l| !l.shapes.is_empty())
            .unwrap_or(robot.links.len().saturating_sub(1));
        let parts = gripper.shapes(0.0);
        let gripper_names = parts.iter().map(|p| p.name).collect();
        let gripper_pieces = parts
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let mut pc = piece(Owner::Gripper(k), &p.part_in_tcp, &p.primitive, settings.gripper_margin);
                pc.finger_sign = p.kind.side().map_or(0.0, |s| s.sign() as f32);
                pc
            })
            .collect();
        let mut model = CollisionModel {
            robot,
            gripper,
            base_in_world,
            settings,
            gripper_names,
            link_pieces,
            gripper_pieces,
            on_base,
            wrist_link,
            self_pairs: Vec::new(),
            disabled: Vec::new(),
        };
        model.find_self_pairs();
        model
    }

    /// The candidate self-collision pairs, minus those in contact at every sampled configuration.
    fn find_self_pairs(&mut self) {
        let all: Vec<Piece> = self.link_pieces.iter().chain(&self.gripper_pieces).cloned().collect();
        let mut candidates = Vec::new();
        for a in 0..all.len() {
            for b in a + 1..all.len() {
                let keep = match (all[a].owner, all[b].owner) {
                    (Owner::Link(i), Owner::Link(j)) => i.abs_diff(j) > 1,
                    (Owner::Link(i), Owner::Gripper(_)) => i < self.wrist_link,
                    _ => false,
                };
                if keep {
                    candidates.push((a, b));
                }
            }
        }
        let mut rng = crate::seed::rng(self.settings.seed, "robot::collision::self_pairs", 0);
        let mut always = vec![true; candidates.len()];
        let opening = self.gripper.stroke();
        let mut placed = Vec::with_capacity(all.len());
        for _ in 0..SELF_COLLISION_SAMPLES {
            let q: Joints = std::array::from_fn(|_| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI));
            placed.clear();
            self.place_links(&q, &mut placed);
            let tcp = self.tcp_in_world_glam(&q);
            self.place_gripper(&tcp, opening, &mut placed);
            for (k, &(a, b)) in candidates.iter().enumerate() {
                if always[k] && !intersects(&placed[a], &all[a].shape, &placed[b], &all[b].shape).unwrap_or(true) {
                    always[k] = false;
                }
            }
        }
        let mut disabled_owners = Vec::new();
        for (k, &(a, b)) in candidates.iter().enumerate() {
            if always[k] {
                let pair = (self.body_of(all[a].owner), self.body_of(all[b].owner));
                if !disabled_owners.contains(&pair) {
                    disabled_owners.push(pair);
                }
            } else {
                self.self_pairs.push((a, b));
            }
        }
        debug_assert!(
            self.self_pairs
                .iter()
                .all(|&(a, b)| a < all.len() && b < all.len() && a < b)
        );
        self.disabled = disabled_owners;
    }

    /// The robot model.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// The gripper.
    pub fn gripper(&self) -> &Gripper {
        &self.gripper
    }

    /// The base frame in the world.
    pub fn base_in_world(&self) -> Pose {
        self.base_in_world
    }

    /// The settings in use (margins after clamping).
    pub fn settings(&self) -> &CollisionSettings {
        &self.settings
    }

    /// Self-collision pairs that are never tested, because they overlap in every sampled
    /// configuration (by construction of the link shapes).
    pub fn disabled_pairs(&self) -> &[(Body, Body)] {
        &self.disabled
    }

    /// Number of self-collision piece pairs tested per check.
    pub fn self_pair_count(&self) -> usize {
        self.self_pairs.len()
    }

    /// The TCP pose in the world at `q`: `base_in_world * flange_in_base(q) * tcp_in_flange`.
    pub fn tcp_in_world(&self, q: &Joints) -> Pose {
        self.base_in_world * self.robot.flange_in_base(q) * self.gripper.tcp_in_flange()
    }

    fn tcp_in_world_glam(&self, q: &Joints) -> Pose3 {
        glam_adapter::to_glam_pose(&self.tcp_in_world(q))
    }

    fn body_of(&self, owner: Owner) -> Body {
        match owner {
            Owner::Link(i) => Body::Link(self.robot.links[i].name.clone()),
            Owner::Gripper(k) => Body::Gripper(self.gripper_names[k]),
        }
    }

    /// Appends the world placement of every link piece, in `link_pieces` order.
    fn place_links(&self, q: &Joints, out: &mut Vec<Placed>) {
        let frames = self.robot.kinematics.frames_in_base(q);
        let links_in_world: Vec<Pose3> = self
            .robot
            .links
            .iter()
            .map(|l| {
                let link_in_world = self.base_in_world * frames[l.dh_frame.min(frames.len() - 1)] * l.link_in_dh_frame;
                glam_adapter::to_glam_pose(&link_in_world)
            })
            .collect();
        for p in &self.link_pieces {
            let Owner::Link(i) = p.owner else { continue };
            let pose = links_in_world[i] * p.shape_in_owner;
            out.push(Placed {
                pose,
                aabb: p.shape.compute_aabb(&pose),
            });
        }
    }

    /// Appends the world placement of every gripper part at `opening`, in `gripper_pieces` order.
    fn place_gripper(&self, tcp_in_world: &Pose3, opening: f64, out: &mut Vec<Placed>) {
        let half = (self.gripper.clamp_opening(opening) / 2.0) as f32;
        for p in &self.gripper_pieces {
            let mut part_in_tcp = p.shape_in_owner;
            part_in_tcp.translation.y += p.finger_sign * half;
            let pose = *tcp_in_world * part_in_tcp;
            out.push(Placed {
                pose,
                aabb: p.shape.compute_aabb(&pose),
            });
        }
    }

    /// The table height below which `piece` collides: the fingertip limit for the fingers and
    /// pads (the pieces that move with the opening), the table limit for everything else.
    fn table_limit_of(&self, piece: &Piece, scene: &CollisionScene) -> f64 {
        if piece.finger_sign != 0.0 {
            scene.fingertip_limit()
        } else {
            scene.table_limit()
        }
    }

    /// Tests one placed piece against the table (below `table_limit`; `None`: not tested) and
    /// the scene's obstacles.
    fn against_scene(
        &self,
        placed: &Placed,
        shape: &SharedShape,
        table_limit: Option<f64>,
        scene: &CollisionScene,
        skip: impl Fn(&Obstacle) -> bool,
        a: impl Fn() -> Body,
    ) -> Result<(), Collision> {
        if table_limit.is_some_and(|limit| (placed.aabb.mins.z as f64) < limit) {
            return Err(Collision {
                a: a(),
                b: Body::Table,
                cause: Cause::Contact,
            });
        }
        for o in &scene.obstacles {
            if skip(o) {
                continue;
            }
            let target = Placed {
                pose: Pose3::IDENTITY,
                aabb: *o.local_aabb(),
            };
            match intersects(placed, shape, &target, o.shape()) {
                Ok(false) => {}
                Ok(true) => {
                    return Err(Collision {
                        a: a(),
                        b: Body::Obstacle(o.id().to_string()),
                        cause: Cause::Contact,
                    });
                }
                Err(cause) => {
                    return Err(Collision {
                        a: a(),
                        b: Body::Obstacle(o.id().to_string()),
                        cause,
                    });
                }
            }
        }
        Ok(())
    }

    /// Checks the arm at `q` (radians), the gripper at `opening` (m between the pads, clamped to
    /// the stroke) and the `held` object against the scene and themselves; `Err` names the first
    /// pair found in contact. Same as [`CollisionModel::check_with`] with default options.
    pub fn check(
        &self,
        q: &Joints,
        opening: f64,
        held: Option<&HeldObject>,
        scene: &CollisionScene,
    ) -> Result<(), Collision> {
        self.check_with(q, opening, held, scene, &CheckOptions::default())
    }

    /// [`CollisionModel::check`] with options: obstacles to ignore and the held object's support
    /// (see the module doc).
    pub fn check_with(
        &self,
        q: &Joints,
        opening: f64,
        held: Option<&HeldObject>,
        scene: &CollisionScene,
        options: &CheckOptions,
    ) -> Result<(), Collision> {
        let not_finite = || Collision {
            a: Body::Input,
            b: Body::Input,
            cause: Cause::NotFinite,
        };
        if !q.iter().all(|v| v.is_finite()) || !opening.is_finite() {
            return Err(not_finite());
        }
        let held_id = held.map_or("", |h| h.id());
        let ignored = |o: &Obstacle| options.ignore_obstacles.contains(&o.id());
        let mut placed = Vec::with_capacity(self.link_pieces.len() + self.gripper_pieces.len() + 1);
        self.place_links(q, &mut placed);
        let tcp_in_world = self.tcp_in_world(q);
        let tcp = glam_adapter::to_glam_pose(&tcp_in_world);
        self.place_gripper(&tcp, opening, &mut placed);
        let all = || self.link_pieces.iter().chain(&self.gripper_pieces);
        // Robot vs table and obstacles.
        for (p, pl) in all().zip(&placed) {
            let table_limit = match p.owner {
                Owner::Link(i) if self.on_base[i] => None,
                _ => Some(self.table_limit_of(p, scene)),
            };
            self.against_scene(pl, &p.shape, table_limit, scene, ignored, || self.body_of(p.owner))?;
        }
        // Held object vs table, obstacles and links.
        if let Some(h) = held {
            let object_in_world = tcp_in_world * h.object_in_tcp();
            if !object_in_world.translation.vector.iter().all(|v| v.is_finite()) {
                return Err(not_finite());
            }
            let pose = glam_adapter::to_glam_pose(&object_in_world);
            let shape = h.volume().shape();
            let pl = Placed {
                pose,
                aabb: shape.compute_aabb(&pose),
            };
            let on_table = matches!(options.held_support, Some(Support::Table | Support::Leaning(_)));
            let skip = |o: &Obstacle| {
                ignored(o)
                    || matches!(options.held_support,
                        Some(Support::Obstacle(id) | Support::Leaning(id)) if id == o.id())
            };
            let table_limit = (!on_table).then(|| scene.table_limit());
            self.against_scene(&pl, shape, table_limit, scene, skip, || Body::Held(held_id.to_string()))?;
            for (p, lp) in self.link_pieces.iter().zip(&placed) {
                match intersects(&pl, shape, lp, &p.shape) {
                    Ok(false) => {}
                    Ok(true) => {
                        return Err(Collision {
                            a: Body::Held(held_id.to_string()),
                            b: self.body_of(p.owner),
                            cause: Cause::Contact,
                        });
                    }
                    Err(cause) => {
                        return Err(Collision {
                            a: Body::Held(held_id.to_string()),
                            b: self.body_of(p.owner),
                            cause,
                        });
                    }
                }
            }
        }
        // Self-collision.
        let pieces: Vec<&Piece> = all().collect();
        for &(a, b) in &self.self_pairs {
            let hit = intersects(&placed[a], &pieces[a].shape, &placed[b], &pieces[b].shape);
            let cause = match hit {
                Ok(false) => continue,
                Ok(true) => Cause::Contact,
                Err(c) => c,
            };
            return Err(Collision {
                a: self.body_of(pieces[b].owner),
                b: self.body_of(pieces[a].owner),
                cause,
            });
        }
        Ok(())
    }

    /// How far the gripper with its TCP at `tcp_in_world` and the pads `opening` apart reaches
    /// below the table limits of [`Self::gripper_collision`] (the fingertip limit for the
    /// fingers, the table limit for the rest), m; 0 when every piece is above its limit. Raising
    /// the TCP by this much (and no more) clears the table: a pinch of a thin handle that rises
    /// a millimetre further holds it above its widest point and lets it slip out.
    pub fn gripper_table_deficit(&self, tcp_in_world: &Pose, opening: f64, scene: &CollisionScene) -> f64 {
        let tcp = glam_adapter::to_glam_pose(tcp_in_world);
        self.gripper_pieces
            .iter()
            .map(|p| {
                let lowest = self.gripper_piece_at(p, &tcp, opening).aabb.mins.z as f64;
                self.table_limit_of(p, scene) - lowest
            })
            .fold(0.0, f64::max)
    }

    /// Gripper piece `piece` placed for the TCP at `tcp` with the pads `opening` apart (clamped
    /// to the stroke).
    fn gripper_piece_at(&self, piece: &Piece, tcp: &Pose3, opening: f64) -> Placed {
        let half = (self.gripper.clamp_opening(opening) / 2.0) as f32;
        let mut part_in_tcp = piece.shape_in_owner;
        part_in_tcp.translation.y += piece.finger_sign * half;
        let pose = *tcp * part_in_tcp;
        Placed {
            pose,
            aabb: piece.shape.compute_aabb(&pose),
        }
    }

    /// The gripper alone, with its TCP at `tcp_in_world` and the pads `opening` apart (m, clamped
    /// to the stroke), against the table and every obstacle except the one named `ignore` (the
    /// grasped object, whose cloud the pads touch). `None` when free.
    pub fn gripper_collision(
        &self,
        tcp_in_world: &Pose,
        opening: f64,
        scene: &CollisionScene,
        ignore: Option<&str>,
    ) -> Option<Collision> {
        let finite = tcp_in_world.translation.vector.iter().all(|v| v.is_finite())
            && tcp_in_world.rotation.coords.iter().all(|v| v.is_finite())
            && !opening.is_infinite();
        if !finite {
            return Some(Collision {
                a: Body::Input,
                b: Body::Input,
                cause: Cause::NotFinite,
            });
        }
        let tcp = glam_adapter::to_glam_pose(tcp_in_world);
        let skip = |o: &Obstacle| Some(o.id()) == ignore;
        for (k, p) in self.gripper_pieces.iter().enumerate() {
            let placed = self.gripper_piece_at(p, &tcp, opening);
            let table_limit = Some(self.table_limit_of(p, scene));
            if let Err(c) = self.against_scene(&placed, &p.shape, table_limit, scene, skip, || {
                Body::Gripper(self.gripper_names[k])
            }) {
                return Some(c);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests;
