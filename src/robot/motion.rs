//! Pick-and-place motions: the waypoints of one pick and one place (pre-grasp, approach, close,
//! lift, transfer, descend, open, retreat), each stage collision-checked with the right bodies,
//! joined by free-space paths and timed.
//!
//! **Owns:** [`MotionSettings`], the stage sequence and what each stage checks, straight TCP
//! moves as joint paths within a Cartesian tolerance, [`Segment`]. **Must not touch:** the
//! choice of grasps and placements (the caller gives TCP poses), the controller protocol.
//!
//! **Main types:** [`PickPlaceRequest`], [`Segment`], [`Stage`], [`MotionError`],
//! [`plan_pick_place`], [`plan_transit`].
//!
//! What each stage checks (the scene's obstacle of the moved object is skipped from the approach
//! on: the fingers close around it, and once lifted it travels as the held object):
//!
//! | stage | gripper opening | held object | allowed contact |
//! |---|---|---|---|
//! | transit to pre-grasp | pre-grasp | none | none |
//! | approach (straight along the TCP's z) | pre-grasp | none | the object (its grasp was checked by grasp synthesis) |
//! | close | pre-grasp → grasp width | — | standstill |
//! | lift (straight up) | grasp width | attached | held object vs its pick support |
//! | transfer to pre-place | grasp width | attached | none |
//! | descend (straight down) | grasp width | attached | held object vs its place support |
//! | open | grasp width → pre-grasp | — | standstill |
//! | retreat (straight back along the TCP's z) | pre-grasp | none | the released object |
//!
//! Straight moves are executed as joint-space lines between IK solutions on one branch; a line
//! is split at its Cartesian midpoint until the TCP never strays more than
//! [`MotionSettings::cartesian_tolerance`] from the straight segment. The arm stops between
//! stages (see `timing`).

use super::Joints;
use super::collision::{CheckOptions, Collision, CollisionModel, Support};
use super::ik::IkError;
use super::obstacles::{CollisionScene, HeldObject};
use super::path::{PathError, PathSettings, plan_path, segment_is_free};
use super::timing::{E_SERIES_PERIOD, MotionLimits, TimingError, Trajectory, time_path};
use crate::geometry::Pose;
use crate::seed::Rng;
use nalgebra::{Translation3, Vector3};
use std::time::Duration;

/// Settings of the pick-and-place motions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionSettings {
    /// Distance of the pre-grasp pose behind the grasp along the TCP's z, m (default 0.10).
    pub approach_distance: f64,
    /// Height of the lift after closing and of the pre-place pose above the place pose, m
    /// (default 0.10).
    pub lift_height: f64,
    /// Distance of the retreat after opening, back along the TCP's z, m (default 0.10).
    pub retreat_distance: f64,
    /// Largest distance of the TCP from the straight segment of a straight move, m (default
    /// 0.003).
    pub cartesian_tolerance: f64,
    /// Free-space path search (transit and transfer).
    pub path: PathSettings,
    /// Joint velocity and acceleration limits of the timed motion.
    pub limits: MotionLimits,
    /// Sampling period of the trajectories (default 2 ms, e-Series).
    pub period: Duration,
}

impl Default for MotionSettings {
    fn default() -> Self {
        MotionSettings {
            approach_distance: 0.10,
            lift_height: 0.10,
            retreat_distance: 0.10,
            cartesian_tolerance: 0.003,
            path: PathSettings::default(),
            limits: MotionLimits::default(),
            period: E_SERIES_PERIOD,
        }
    }
}

/// The stages of a pick and place, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Free-space move to the pre-grasp pose (or any transit).
    Transit,
    /// Straight along the TCP's z to the grasp.
    Approach,
    /// The gripper closes (the arm stands still).
    Close,
    /// Straight up with the object.
    Lift,
    /// Free-space move with the object to the pre-place pose.
    Transfer,
    /// Straight down to the place pose.
    Descend,
    /// The gripper opens (the arm stands still).
    Open,
    /// Straight back along the TCP's z.
    Retreat,
}

/// One stage of a motion: its timed joint trajectory and the gripper during it.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// Which stage.
    pub stage: Stage,
    /// Opening between the pads at the end of the stage, m (during it for moving stages).
    pub opening: f64,
    /// Whether the object is in the hand during the stage.
    pub carrying: bool,
    /// The joint waypoints the trajectory passes through (collision-checked lines between them).
    pub waypoints: Vec<Joints>,
    /// The timed motion (one sample for `Close` and `Open`).
    pub trajectory: Trajectory,
}

/// What to pick and where to put it.
#[derive(Clone, Copy, Debug)]
pub struct PickPlaceRequest<'a> {
    /// The scene obstacle id of the object.
    pub object_id: &'a str,
    /// The object as it will be held (its volume and `object_in_tcp` from the grasp).
    pub held: &'a HeldObject,
    /// TCP pose at the grasp, world frame.
    pub tcp_pick_in_world: Pose,
    /// TCP pose at the placement (the same grasp on the object at its new pose), world frame.
    pub tcp_place_in_world: Pose,
    /// Opening of the approach and the retreat, m.
    pub pre_grasp_opening: f64,
    /// Opening when closed on the object (its width at the contacts), m.
    pub grasp_opening: f64,
    /// What the object rests on at the pick.
    pub pick_support: Support<'a>,
    /// What the object will rest on at the place.
    pub place_support: Support<'a>,
}

/// Why a motion could not be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MotionError {
    /// A TCP pose of a stage has no IK solution inside the limits.
    #[error("{stage:?}: the tcp pose {what} has no inverse kinematics solution")]
    Unreachable {
        /// The stage.
        stage: Stage,
        /// Which pose (`pre-grasp`, `grasp`, `lifted`, `pre-place`, `place`, `retreat`, `goal`).
        what: &'static str,
        /// Why.
        #[source]
        source: IkError,
    },
    /// Every IK solution of a stage's pose collides.
    #[error("{stage:?}: every configuration reaching the {what} pose collides ({collision})")]
    InCollision {
        /// The stage.
        stage: Stage,
        /// Which pose.
        what: &'static str,
        /// The collision of the nearest solution.
        collision: Collision,
    },
    /// A straight move collides or cannot stay within the Cartesian tolerance on one IK branch.
    #[error("{stage:?}: the straight move is blocked or leaves its IK branch: {reason}")]
    StraightMove {
        /// The stage.
        stage: Stage,
        /// What happened.
        reason: String,
    },
    /// No free path for a transit or transfer.
    #[error("{stage:?}: no free path")]
    NoPath {
        /// The stage.
        stage: Stage,
        /// Why.
        #[source]
        source: PathError,
    },
    /// A path could not be timed.
    #[error("{stage:?}: timing failed")]
    Timing {
        /// The stage.
        stage: Stage,
        /// Why.
        #[source]
        source: TimingError,
    },
}

/// What a stage's configurations are checked with.
#[derive(Clone, Copy)]
struct StageCheck<'a> {
    opening: f64,
    held: Option<&'a HeldObject>,
    options: CheckOptions<'a>,
}

impl StageCheck<'_> {
    fn collision(&self, model: &CollisionModel, scene: &CollisionScene, q: &Joints) -> Result<(), Collision> {
        model.check_with(q, self.opening, self.held, scene, &self.options)
    }
}

/// The flange pose (base frame) that puts the TCP at `tcp_in_world`.
fn flange_for(model: &CollisionModel, tcp_in_world: &Pose) -> Pose {
    model.base_in_world().inverse() * tcp_in_world * model.gripper().tcp_in_flange().inverse()
}

/// The configuration reaching `tcp_in_world` nearest to `current` that passes `check`.
fn reach(
    model: &CollisionModel,
    scene: &CollisionScene,
    tcp_in_world: &Pose,
    current: &Joints,
    check: &StageCheck<'_>,
    stage: Stage,
    what: &'static str,
) -> Result<Joints, MotionError> {
    let flange = flange_for(model, tcp_in_world);
    let robot = model.robot();
    let unreachable = |source| MotionError::Unreachable { stage, what, source };
    let nearest = robot.ik_nearest(&flange, current).map_err(unreachable)?;
    let mut candidates = vec![nearest];
    candidates.extend(robot.ik(&flange).map_err(unreachable)?);
    let weights = robot.ik_weights();
    candidates[1..].sort_by(|a, b| {
        super::ik::joint_distance(a, current, &weights).total_cmp(&super::ik::joint_distance(b, current, &weights))
    });
    let mut first_collision = None;
    for q in candidates {
        match check.collision(model, scene, &q) {
            Ok(()) => return Ok(q),
            Err(c) => {
                first_collision.get_or_insert(c);
            }
        }
    }
    Err(MotionError::InCollision {
        stage,
        what,
        collision: first_collision.unwrap_or(Collision {
            a: super::collision::Body::Input,
            b: super::collision::Body::Input,
            cause: super::collision::Cause::NotFinite,
        }),
    })
}

/// The TCP pose a fraction `s` along the straight move from `a` to `b` (translation linear,
/// rotation slerped).
fn tcp_between(a: &Pose, b: &Pose, s: f64) -> Pose {
    let t = a.translation.vector.lerp(&b.translation.vector, s);
    let r = a.rotation.slerp(&b.rotation, s);
    Pose::from_parts(Translation3::from(t), r)
}

/// Joint waypoints from `q_from` (at `tcp_from`) to `tcp_to` whose joint-space lines keep the TCP
/// within `tolerance` of the straight move, all on `q_from`'s IK branch and free under `check`.
#[allow(clippy::too_many_arguments)]
fn straight_move(
    model: &CollisionModel,
    scene: &CollisionScene,
    q_from: &Joints,
    tcp_from: &Pose,
    tcp_to: &Pose,
    check: &StageCheck<'_>,
    settings: &MotionSettings,
    stage: Stage,
) -> Result<Vec<Joints>, MotionError> {
    let robot = model.robot();
    let branch = super::ik::IkBranch::of(&robot.kinematics, q_from);
    let fail = |reason: String| MotionError::StraightMove { stage, reason };
    let solve = |tcp: &Pose, near: &Joints| {
        robot
            .ik_on_branch(&flange_for(model, tcp), branch, near)
            .map_err(|e| fail(format!("{e}")))
    };
    let q_to = solve(tcp_to, q_from)?;
    // (s_from, q) of accepted waypoints; split segments until each is within tolerance.
    let mut out = vec![(0.0, *q_from)];
    let mut stack = vec![(1.0, q_to)];
    let mut splits = 0;
    while let Some((s_to, q_end)) = stack.pop() {
        let (s_start, q_start) = *out.last().ok_or_else(|| fail("no start".into()))?;
        let within = (1..4).all(|k| {
            let f = k as f64 / 4.0;
            let q: Joints = std::array::from_fn(|j| q_start[j] + f * (q_end[j] - q_start[j]));
            let on_line = tcp_between(tcp_from, tcp_to, s_start + f * (s_to - s_start));
            let tcp = model.tcp_in_world(&q);
            (tcp.translation.vector - on_line.translation.vector).norm() <= settings.cartesian_tolerance
        });
        if within {
            out.push((s_to, q_end));
            continue;
        }
        splits += 1;
        if splits > 64 {
            return Err(fail(format!(
                "more than 64 splits needed to stay within {} m of the line",
                settings.cartesian_tolerance
            )));
        }
        let s_mid = 0.5 * (s_start + s_to);
        let q_mid = solve(&tcp_between(tcp_from, tcp_to, s_mid), &q_start)?;
        stack.push((s_to, q_end));
        stack.push((s_mid, q_mid));
    }
    let waypoints: Vec<Joints> = out.into_iter().map(|(_, q)| q).collect();
    for (i, q) in waypoints.iter().enumerate() {
        if let Err(c) = check.collision(model, scene, q) {
            return Err(fail(format!("waypoint {i} of {} collides: {c}", waypoints.len())));
        }
    }
    for (i, pair) in waypoints.windows(2).enumerate() {
        let mut first = None;
        let mut is_free = |q: &Joints| match check.collision(model, scene, q) {
            Ok(()) => true,
            Err(c) => {
                first.get_or_insert(c);
                false
            }
        };
        if !segment_is_free(&pair[0], &pair[1], settings.path.resolution, &mut is_free) {
            let what = first.map_or_else(String::new, |c| format!(": {c}"));
            return Err(fail(format!("the line after waypoint {i} collides{what}")));
        }
    }
    Ok(waypoints)
}

fn timed(
    stage: Stage,
    opening: f64,
    carrying: bool,
    waypoints: Vec<Joints>,
    settings: &MotionSettings,
) -> Result<Segment, MotionError> {
    let trajectory = time_path(&waypoints, &settings.limits, settings.period)
        .map_err(|source| MotionError::Timing { stage, source })?;
    Ok(Segment {
        stage,
        opening,
        carrying,
        waypoints,
        trajectory,
    })
}

/// A free-space move from `start` to the configuration nearest it that puts the TCP at
/// `tcp_goal_in_world`, with the gripper at `opening` and nothing held.
pub fn plan_transit(
    model: &CollisionModel,
    scene: &CollisionScene,
    start: &Joints,
    tcp_goal_in_world: &Pose,
    opening: f64,
    settings: &MotionSettings,
    rng: &mut Rng,
) -> Result<Segment, MotionError> {
    let check = StageCheck {
        opening,
        held: None,
        options: CheckOptions::default(),
    };
    let goal = reach(model, scene, tcp_goal_in_world, start, &check, Stage::Transit, "goal")?;
    free_move(model, scene, start, &goal, &check, settings, rng, Stage::Transit, false)
}

#[allow(clippy::too_many_arguments)]
fn free_move(
    model: &CollisionModel,
    scene: &CollisionScene,
    start: &Joints,
    goal: &Joints,
    check: &StageCheck<'_>,
    settings: &MotionSettings,
    rng: &mut Rng,
    stage: Stage,
    carrying: bool,
) -> Result<Segment, MotionError> {
    let limits = &model.robot().limits;
    let waypoints = plan_path(start, goal, &limits.lower, &limits.upper, &settings.path, rng, |q| {
        check.collision(model, scene, q).is_ok()
    })
    .map_err(|source| MotionError::NoPath { stage, source })?;
    timed(stage, check.opening, carrying, waypoints, settings)
}

/// One pick and place from the arm at `start` (gripper free): the eight stages of the module
/// doc, each collision-checked, timed at `settings.period`.
pub fn plan_pick_place(
    model: &CollisionModel,
    scene: &CollisionScene,
    start: &Joints,
    request: &PickPlaceRequest<'_>,
    settings: &MotionSettings,
    rng: &mut Rng,
) -> Result<Vec<Segment>, MotionError> {
    let ignore = [request.object_id];
    let free = StageCheck {
        opening: request.pre_grasp_opening,
        held: None,
        options: CheckOptions::default(),
    };
    let around_object = StageCheck {
        options: CheckOptions {
            ignore_obstacles: &ignore,
            held_support: None,
        },
        ..free
    };
    let holding = |support| StageCheck {
        opening: request.grasp_opening,
        held: Some(request.held),
        options: CheckOptions {
            ignore_obstacles: &ignore,
            held_support: support,
        },
    };
    let back = |tcp: &Pose, distance: f64| tcp * Translation3::from(Vector3::new(0.0, 0.0, -distance));
    let up = |tcp: &Pose, height: f64| Translation3::from(Vector3::new(0.0, 0.0, height)) * tcp;

    let pick = request.tcp_pick_in_world;
    let place = request.tcp_place_in_world;
    let pre_grasp = back(&pick, settings.approach_distance);
    let lifted = up(&pick, settings.lift_height);
    let pre_place = up(&place, settings.lift_height);
    let retreat = back(&place, settings.retreat_distance);

    let mut segments = Vec::with_capacity(8);
    // Transit: the pre-grasp configuration, then a free path to it.
    let q_pre = reach(model, scene, &pre_grasp, start, &free, Stage::Transit, "pre-grasp")?;
    segments.push(free_move(
        model,
        scene,
        start,
        &q_pre,
        &free,
        settings,
        rng,
        Stage::Transit,
        false,
    )?);
    let approach = straight_move(
        model,
        scene,
        &q_pre,
        &pre_grasp,
        &pick,
        &around_object,
        settings,
        Stage::Approach,
    )?;
    let q_grasp = *approach.last().unwrap_or(&q_pre);
    segments.push(timed(
        Stage::Approach,
        request.pre_grasp_opening,
        false,
        approach,
        settings,
    )?);
    segments.push(timed(
        Stage::Close,
        request.grasp_opening,
        true,
        vec![q_grasp],
        settings,
    )?);
    let lift_check = holding(Some(request.pick_support));
    let lift = straight_move(
        model,
        scene,
        &q_grasp,
        &pick,
        &lifted,
        &lift_check,
        settings,
        Stage::Lift,
    )?;
    let q_lifted = *lift.last().unwrap_or(&q_grasp);
    segments.push(timed(Stage::Lift, request.grasp_opening, true, lift, settings)?);
    // Transfer: the pre-place configuration reached from the lifted one, then a free path.
    let carry = holding(None);
    let q_pre_place = reach(
        model,
        scene,
        &pre_place,
        &q_lifted,
        &carry,
        Stage::Transfer,
        "pre-place",
    )?;
    segments.push(free_move(
        model,
        scene,
        &q_lifted,
        &q_pre_place,
        &carry,
        settings,
        rng,
        Stage::Transfer,
        true,
    )?);
    let descend_check = holding(Some(request.place_support));
    let descend = straight_move(
        model,
        scene,
        &q_pre_place,
        &pre_place,
        &place,
        &descend_check,
        settings,
        Stage::Descend,
    )?;
    let q_place = *descend.last().unwrap_or(&q_pre_place);
    segments.push(timed(Stage::Descend, request.grasp_opening, true, descend, settings)?);
    segments.push(timed(
        Stage::Open,
        request.pre_grasp_opening,
        false,
        vec![q_place],
        settings,
    )?);
    let retreat_moves = straight_move(
        model,
        scene,
        &q_place,
        &place,
        &retreat,
        &around_object,
        settings,
        Stage::Retreat,
    )?;
    segments.push(timed(
        Stage::Retreat,
        request.pre_grasp_opening,
        false,
        retreat_moves,
        settings,
    )?);
    Ok(segments)
}

#[cfg(test)]
mod tests;
