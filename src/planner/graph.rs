//! The regrasp graph, built lazily: object poses and their ids, collision scenes of
//! arrangements, each object's grasps, cached placement queries, and the pick/place checks that
//! make an edge.
//!
//! **Owns:** [`Planner`] (the problem, its settings and every cache), [`PlannerSettings`],
//! [`Support`], [`Node`], [`Edge`]. **Must not touch:** the search order (see [`super::search`]),
//! meshes, physics.
//!
//! Poses are interned: every pose an object takes (its observed pose, or a placement) gets a
//! [`PoseId`] per object, so a node is a short vector of ids, duplicates are found by equality,
//! and the collision volume of an object at a pose is built once.

use super::PlanError;
use super::problem::{Problem, Start};
use crate::geometry::{Frame, PointCloud, Pose};
use crate::grasp::{
    Grasp, GraspContext, GraspRejection, ReachedGrasp, TurnGrasps, check_grasp, object_grasps, synthesize,
};
use crate::placement::{PlacementQuery, Placer, ScoredPlacement, lean, rests};
use crate::robot::Joints;
use crate::robot::collision::{CheckOptions, Support as HeldSupport};
use crate::robot::obstacles::{CollisionScene, HeldObject, Obstacle, ObstacleSettings};
use crate::seed;
use crate::shapes::{ConvexPart, Shape};
use crate::sim::judge::StabilityJudge;
use crate::sim::settings::JudgeSettings;
use nalgebra::{Point3, Vector3};
use std::cell::RefCell;
use std::collections::HashMap;
use std::rc::Rc;
use std::time::Instant;

/// Parameters of the planner. Lengths in metres.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerSettings {
    /// Placements asked of the placer per (object, support) query (the paper's 128).
    pub proposals: usize,
    /// A placement is used when its score is strictly greater. Default 0.8 (the paper's).
    pub threshold: f64,
    /// Most accepted placements kept per query, best score first. Default 8.
    pub placements_per_support: usize,
    /// Most turned rests added to a table query, best score first (0: none): faces of the
    /// object's hull it can be turned onto ([`crate::placement::rests`]), scored by the placer's
    /// classifier and kept above `threshold`, because the proposal network keeps the face up
    /// that it sees up. Default 6 (every face [`crate::placement::rests`] returns by default).
    pub turned_rests_per_support: usize,
    /// A hull face counts as a turned rest when putting it down turns the object's up direction
    /// by at least this much, deg (smaller turns the network proposes itself). Default 30.
    pub min_rest_turn_deg: f64,
    /// Headings at which a table query of an object observed resting on the table also offers
    /// that rest, the observed orientation put down at the patch centre (0: none; at most 4,
    /// 180° apart for 2), with the score 1: it was seen to rest so, on this table. For the
    /// bowls of three blocked problems of the train suite (seed 3) the proposal network's only
    /// accepted placements were tilted 34–47°, and they rolled, so the bowl standing in the way
    /// of a target grasp could not be moved aside. Default 2. An object observed in the hand
    /// is offered the same way lowered as it is held, as a fallback: when no learned table
    /// placement keeps its up direction within `max_rest_tilt_deg`, and the classifier scores
    /// it above `threshold` or a stable face of its cloud's hull points within
    /// `max_rest_tilt_deg` of down. For bowls held upright the classifier scored the upright
    /// placement 0.51 and only placements tilted 39–52° onto the rim above the threshold
    /// (train in-hand suite, seed 3, problem 16); released tilted, they rolled.
    pub observed_rests: usize,
    /// A learned table placement of an object observed resting on the table is kept only when
    /// its down direction is within this angle of a face the object can rest on: a stable face
    /// of its cloud's convex hull completed down to the table ([`crate::placement::rests`]),
    /// deg (0: no such check). The classifier scored a bowl tilted 38° onto its rim and foot at
    /// 0.83; released there it rolled 31° (train suite, seed 3). An object observed in the hand
    /// has no floor under its cloud, so its hull's faces are not its rests and it is not checked.
    /// Default 15; valid [0, 90].
    pub max_rest_tilt_deg: f64,
    /// Most lean placements added to a query on another object (0: none): the object stood up
    /// steeply against it, its lower end on the table ([`crate::placement::lean`]), so that a
    /// half turn splits into two moves the hand can make. Default 8.
    pub leans_per_support: usize,
    /// Physics trials a lean must survive before it is offered, on the planner's own estimates
    /// (the convex hulls of the two clouds, completed down to the table) with the verifier's
    /// release and the judge's randomized friction, mass and push (0: the statics alone).
    /// Default 0: on the train split's turn-over problems 3 trials verified as many plans (2 of
    /// 18) and solved one fewer after planning again (a hammer lean that slid 30 mm and was
    /// planned on from where it lay), at about 1 s more per search.
    pub lean_trials: usize,
    /// Grasps kept per object (best pairs first). Default 32.
    pub grasps_per_object: usize,
    /// Approach directions kept per contact pair, spread around the contact line. Default 4.
    pub approaches_per_pair: usize,
    /// Grasps chosen for a move that turns the object over (its up direction by at least
    /// `min_rest_turn_deg`), tried when none of the object's list makes the move
    /// ([`TurnGrasps::for_turn`]: from above at both ends, one per contact pair). Default 8
    /// (0: none).
    pub turn_grasps: usize,
    /// Most a turn grasp's approach may be off straight down at either end of the move, deg.
    /// Default 60 (a 90° turn needs 45°, a 120° one 60°); valid (0, 90].
    pub max_turn_grasp_tilt_deg: f64,
    /// Grasps of a resting object that pass every check where it was observed (synthesised
    /// there on the bare table), merged with the spread ones in quality order. Default 0: on
    /// the train suite they found one more turn-over plan, whose pick slipped in physics, and
    /// lost a blocked problem to a pick that slipped.
    pub start_grasps_per_object: usize,
    /// Grasps synthesised where a resting object was observed, tried for a move that turns it
    /// over (like `turn_grasps`, after them) when none of its list picks it there on the bare
    /// table. Default 8 (0: none). The list's approaches are spread around each contact line
    /// for the far ends of moves, and a thin tool lying flat is picked only from nearly
    /// straight above, which the spread may miss; without these it could not start a turn.
    /// Only for turns: merged into every move (`start_grasps_per_object`), they made the train
    /// suite's blocked problems move the target, whose picks slipped, instead of the support.
    pub start_grasps_when_unpickable: usize,
    /// Whether one placement query per object serves every table patch (default true): the
    /// patches are the same flat square, the networks see both clouds centred, so a query on
    /// patch 0 holds on every patch once moved there (see `Planner::moved_to_patch`), at a
    /// third of the queries. `false`: each patch is queried with its own seed.
    pub share_table_queries: bool,
    /// Centres (x, y) of the table patches offered as supports, world frame. Default: the
    /// workspace centre and 18 cm to either side.
    pub table_regions: Vec<[f64; 2]>,
    /// Side of a table patch, m. Default 0.3 (the dataset's).
    pub table_patch: f64,
    /// Spacing of a table patch's points, m. Default 0.01.
    pub table_spacing: f64,
    /// How far above a predicted placement the hand lets go, m: the place is checked there and
    /// the object drops the rest of the way (a placement predicted a hair too low would
    /// otherwise put the fingertips into the table). Default 0.005; valid [0, 0.05].
    pub release_height: f64,
    /// How far above the hand lets go of an object put down in the rest it was observed in
    /// (`observed_rests`, an object seen resting on the table), m. Default 0.001; valid
    /// [0, `release_height`]. Why: that rest's height is the table's, known exactly, and a bowl
    /// dropped onto its round foot rocks: released upright on the bare table in physics (the 8
    /// train bowls at 40 headings, 3 trials each), 37 of 320 were still rocking when the
    /// judge's window closed from 5 mm, 16 from 1 mm.
    pub rest_release_height: f64,
    /// Goal tolerance: the target grasp counts as valid when it is with the TCP raised by up to
    /// this much (world z), m, tried in 1 mm steps. Default 0.004; valid [0, 0.02].
    pub goal_lift: f64,
    /// Whether objects other than the target may be moved. Default true.
    pub move_others: bool,
    /// Most pick-and-place steps in a plan. Default 4.
    pub max_steps: usize,
    /// Most nodes expanded before giving up. Default 200.
    pub max_nodes: usize,
    /// Wall-clock budget of a search, s. Default 60.
    pub time_budget_s: f64,
    /// Seed of every placement query (per query: `seed::rng(seed, "planner/place", key)`).
    pub seed: u64,
    /// How partial clouds become collision volumes.
    pub obstacles: ObstacleSettings,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        PlannerSettings {
            proposals: 128,
            threshold: 0.8,
            placements_per_support: 8,
            turned_rests_per_support: 6,
            min_rest_turn_deg: 30.0,
            max_rest_tilt_deg: 15.0,
            observed_rests: 2,
            leans_per_support: 8,
            lean_trials: 0,
            grasps_per_object: 32,
            approaches_per_pair: 4,
            turn_grasps: 8,
            max_turn_grasp_tilt_deg: 60.0,
            start_grasps_per_object: 0,
            start_grasps_when_unpickable: 8,
            share_table_queries: true,
            table_regions: vec![[0.0, 0.0], [0.0, 0.18], [0.0, -0.18]],
            table_patch: 0.3,
            table_spacing: 0.01,
            release_height: 0.005,
            rest_release_height: 0.001,
            goal_lift: 0.004,
            move_others: true,
            max_steps: 4,
            max_nodes: 200,
            time_budget_s: 60.0,
            seed: 0,
            obstacles: ObstacleSettings::default(),
        }
    }
}

impl PlannerSettings {
    /// Checks every numeric field against its documented range.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad =
            |field: &'static str, value: f64, expected: &'static str| PlanError::BadSetting { field, value, expected };
        if self.proposals == 0 {
            return Err(bad("proposals", 0.0, ">= 1"));
        }
        if !(0.0..1.0).contains(&self.threshold) {
            return Err(bad("threshold", self.threshold, "0 <= value < 1"));
        }
        if self.placements_per_support == 0 {
            return Err(bad("placements_per_support", 0.0, ">= 1"));
        }
        if !(0.0..=180.0).contains(&self.min_rest_turn_deg) {
            return Err(bad(
                "min_rest_turn_deg",
                self.min_rest_turn_deg,
                "0 <= value <= 180 deg",
            ));
        }
        if !(0.0..=90.0).contains(&self.max_rest_tilt_deg) {
            return Err(bad("max_rest_tilt_deg", self.max_rest_tilt_deg, "0 <= value <= 90 deg"));
        }
        if self.observed_rests > 4 {
            return Err(bad("observed_rests", self.observed_rests as f64, "0 <= value <= 4"));
        }
        if self.grasps_per_object == 0 {
            return Err(bad("grasps_per_object", 0.0, ">= 1"));
        }
        if self.approaches_per_pair == 0 {
            return Err(bad("approaches_per_pair", 0.0, ">= 1"));
        }
        if !(self.max_turn_grasp_tilt_deg > 0.0 && self.max_turn_grasp_tilt_deg <= 90.0) {
            return Err(bad(
                "max_turn_grasp_tilt_deg",
                self.max_turn_grasp_tilt_deg,
                "0 < value <= 90 deg",
            ));
        }
        if !(self.table_patch > 0.0 && self.table_patch <= 2.0) {
            return Err(bad("table_patch", self.table_patch, "0 < value <= 2 m"));
        }
        if !(self.table_spacing >= 0.002 && self.table_spacing <= self.table_patch) {
            return Err(bad(
                "table_spacing",
                self.table_spacing,
                "0.002 m <= value <= table_patch",
            ));
        }
        if !(0.0..=0.05).contains(&self.release_height) {
            return Err(bad("release_height", self.release_height, "0 <= value <= 0.05 m"));
        }
        if !(0.0..=self.release_height).contains(&self.rest_release_height) {
            return Err(bad(
                "rest_release_height",
                self.rest_release_height,
                "0 <= value <= release_height",
            ));
        }
        if !(0.0..=0.02).contains(&self.goal_lift) {
            return Err(bad("goal_lift", self.goal_lift, "0 <= value <= 0.02 m"));
        }
        if let Some(r) = self.table_regions.iter().find(|r| !r.iter().all(|v| v.is_finite())) {
            return Err(bad("table_regions", r[0], "finite (x, y) centres"));
        }
        if self.max_steps == 0 {
            return Err(bad("max_steps", 0.0, ">= 1"));
        }
        if self.max_nodes == 0 {
            return Err(bad("max_nodes", 0.0, ">= 1"));
        }
        if !(self.time_budget_s > 0.0 && self.time_budget_s.is_finite()) {
            return Err(bad("time_budget_s", self.time_budget_s, "a finite value > 0 s"));
        }
        Ok(())
    }
}

/// Step of the goal tolerance's TCP lift, m.
const GOAL_LIFT_STEP: f64 = 0.001;

/// Added to an exact table deficit so that the raised gripper is clear of the limit, not on it, m.
const DEFICIT_EPSILON: f64 = 1e-6;

/// The object poses the goal tolerance tries for `grasp`, in order: `pose` as it is; raised by
/// exactly what the gripper lacks there to clear the table limits of `scene` (at the grasp and
/// the pre-grasp; [`crate::robot::collision::CollisionModel::gripper_table_deficit`]), when that
/// is within `lift`; then raised in 1 mm steps up to `lift`. Why: a predicted pose is a few
/// millimetres off and a pinch a little higher still holds, but a pinch of a thin handle with
/// its tips at the limit slips out when it rises a whole millimetre for a pose estimate 0.3 mm
/// low (the 23 blocked problems of two train suites: every target grasp held where the suite
/// chose it; raised 0.25 mm, 2 slipped; 2 mm, 6).
pub fn goal_raises(grasp: &Grasp, pose: &Pose, scene: &CollisionScene, context: &GraspContext, lift: f64) -> Vec<Pose> {
    let raised = |dz: f64| Pose::translation(0.0, 0.0, dz) * pose;
    let deficit = grasp.tcp_in_world(pose).map_or(0.0, |tcp| {
        let opening = context.pregrasp_opening(grasp.width());
        let model = &context.collision;
        model
            .gripper_table_deficit(&tcp, opening, scene)
            .max(model.gripper_table_deficit(&context.pregrasp_of(&tcp), opening, scene))
    });
    let steps = (lift / GOAL_LIFT_STEP).round() as usize;
    let mut out = vec![*pose];
    if deficit > 0.0 && deficit + DEFICIT_EPSILON <= lift {
        out.push(raised(deficit + DEFICIT_EPSILON));
    }
    out.extend(
        (1..=steps)
            .map(|i| i as f64 * GOAL_LIFT_STEP)
            .filter(|&dz| dz > deficit + DEFICIT_EPSILON)
            .map(raised),
    );
    out
}

/// The target grasp checked on the object at `pose` within the goal tolerance
/// ([`goal_raises`]): the first raise that is valid, else the unraised grasp's rejection. The
/// planner's goal test, and the benchmark's check that a target grasp is not already reachable
/// at the start, both use it, so a problem never starts at its goal.
pub fn check_goal_grasp(
    grasp: &Grasp,
    pose: &Pose,
    scene: &CollisionScene,
    context: &GraspContext,
    lift: f64,
) -> Result<ReachedGrasp, GraspRejection> {
    let mut unraised = None;
    for raised in goal_raises(grasp, pose, scene, context, lift) {
        let checked = check_grasp(grasp, &raised, scene, context, None);
        if checked.is_ok() {
            return checked;
        }
        unraised.get_or_insert(checked);
    }
    unraised.unwrap_or(Err(GraspRejection::Degenerate))
}

/// Density of the planner's estimated hulls when physics judges a lean, kg/m³: a guess (a
/// cloud shows no material); a lean's statics do not depend on it.
const ESTIMATE_DENSITY: f64 = 1000.0;

/// Index of a pose in an object's pose table.
pub type PoseId = usize;

/// A placement query's cache key: (object, support, the support object's pose id).
type PlacementKey = (usize, Support, Option<PoseId>);

/// What an object rests on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Support {
    /// The table patch at `PlannerSettings::table_regions[i]` (or, for an object observed on the
    /// table, the table at large: `usize::MAX`).
    Table(usize),
    /// Another object, by index.
    Object(usize),
    /// Nothing: the target in the hand at the start.
    Hand,
}

/// A node of the regrasp graph.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Node {
    /// Pose id of every object.
    pub poses: Vec<PoseId>,
    /// What each object rests on.
    pub supports: Vec<Support>,
    /// Whether the target is still in the hand with its start grasp.
    pub in_hand: bool,
}

/// A validated edge: object `object` picked with `grasp` (at `pick`, `None` when it starts in
/// the hand) and placed at pose `to` on `support`.
#[derive(Clone, Debug)]
pub struct Edge {
    /// The moved object.
    pub object: usize,
    /// The grasp used, object frame.
    pub grasp: Grasp,
    /// The pose it is placed at.
    pub to: PoseId,
    /// What it is placed on.
    pub support: Support,
    /// The pick, checked (none for the first place of an in-hand start).
    pub pick: Option<ReachedGrasp>,
    /// The place, checked with the object held.
    pub place: ReachedGrasp,
    /// The placement's score.
    pub score: f64,
}

/// Counters of one search, for its report and for telling why it failed.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Counters {
    /// Placement queries run.
    pub placement_queries: usize,
    /// Placements accepted (score above threshold) over all queries.
    pub placements_accepted: usize,
    /// Learned table placements above the threshold refused because no resting face of the
    /// object's hull lies within `max_rest_tilt_deg` of their down direction.
    pub placements_off_rest: usize,
    /// Placements kept as nodes (at most `placements_per_support` per query, plus the turned
    /// rests and leans).
    pub placements_kept: usize,
    /// Of which: turned rests on the table (at most `turned_rests_per_support` per query).
    pub turned_rests_kept: usize,
    /// Of which: observed rests on the table (`observed_rests` per query).
    pub observed_rests_kept: usize,
    /// Of which: leans on other objects (at most `leans_per_support` per query).
    pub leans_kept: usize,
    /// Candidate edges (placement × grasp) checked.
    pub edges_checked: usize,
    /// Edges found valid.
    pub edges_valid: usize,
    /// Of which: made by a grasp chosen for the turn ([`PlannerSettings::turn_grasps`]).
    pub turn_edges: usize,
    /// Candidate edges refused, by the first rejection of the place (`gripper`, `arm`, ...).
    pub edge_rejections: std::collections::BTreeMap<String, usize>,
    /// Goal tests run.
    pub goal_tests: usize,
    /// Goal tests failed, by the target grasp's first rejection (`unreachable`, `gripper`, ...).
    pub goal_rejections: std::collections::BTreeMap<String, usize>,
    /// Time in placement queries, s.
    pub placement_s: f64,
    /// Time synthesising the objects' grasps, s.
    pub grasp_synthesis_s: f64,
    /// Time checking edges (picks, places, collision volumes), s; placement queries excluded.
    pub edge_check_s: f64,
    /// Time in goal tests, s.
    pub goal_test_s: f64,
}

/// A hull face an object can be turned onto, scored once (see [`Planner::scored_rests`]).
#[derive(Clone, Copy, Debug)]
struct TurnedRest {
    /// The world-frame rotation that puts the face down.
    rotation: nalgebra::UnitQuaternion<f64>,
    /// The estimated centre of mass at the observed pose, world frame.
    com: Point3<f64>,
    /// The lowest point of the (completed) cloud once turned, relative to `com`, m.
    lowest: f64,
    /// The tilt the rest survives before it tips over an edge of its face, rad.
    tip_angle: f64,
    /// The placer's score.
    score: f64,
}

impl TurnedRest {
    /// The placement putting the rest down on a table at `height` with its centre of mass over
    /// (`x`, `y`), turned `quarter` × 90° about the vertical.
    fn at(&self, x: f64, y: f64, height: f64, quarter: u8) -> Pose {
        let yaw = nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::z_axis(),
            f64::from(quarter) * std::f64::consts::FRAC_PI_2,
        );
        Pose::from_parts(
            nalgebra::Translation3::new(x, y, height - self.lowest),
            yaw * self.rotation,
        ) * nalgebra::Translation3::from(-self.com.coords)
    }
}

/// An object's hull as the planner estimates it, computed once per object (see
/// [`Planner::object_hull`]).
struct ObjectHull {
    /// The observed cloud's points, world frame; a resting object's with their shadows on the
    /// table (its unseen underside is there).
    points: Vec<Point3<f64>>,
    /// The centre of the points' solid convex hull, the centre of mass estimate; `None` when
    /// the hull has no volume.
    com: Option<Point3<f64>>,
    /// Every rest of the hull ([`rests::hull_rests`] without a count limit), steadiest first.
    rests: Vec<rests::Rest>,
}

/// An object's table query, shared by the patches (see `share_table_queries`).
#[derive(Clone, Debug)]
struct TableQuery {
    /// The kept placements, on patch 0.
    kept: Vec<ScoredPlacement>,
    /// How many the placer scored above the threshold.
    accepted: usize,
    /// The query (the object's cloud, patch 0's).
    query: PlacementQuery,
}

/// `points` and their shadows on the table at `table` (z): the hull of a resting object's seen
/// points, completed down to the table where its unseen underside is. Points below the table
/// are raised onto it: nothing of a resting object is below the table top, and depth noise
/// beside the object's foot reads a few millimetres low (left there, the hull's lowest point
/// sat 2–4 mm under the table, and every placement put down by it was released that high).
fn with_shadows(mut points: Vec<Point3<f64>>, table: f64) -> Vec<Point3<f64>> {
    points.iter_mut().for_each(|p| p.z = p.z.max(table));
    let shadows: Vec<Point3<f64>> = points.iter().map(|p| Point3::new(p.x, p.y, table)).collect();
    points.extend(shadows);
    points
}

/// The (x, y) centre of a cloud's bounding box.
fn query_centre(cloud: &PointCloud) -> [f64; 2] {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &cloud.points {
        for (a, v) in [f64::from(p.x), f64::from(p.y)].into_iter().enumerate() {
            lo[a] = lo[a].min(v);
            hi[a] = hi[a].max(v);
        }
    }
    [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0]
}

/// The planner for one problem: settings, the placer, the robot and every cache.
pub struct Planner<'a> {
    /// The problem.
    pub problem: Problem,
    /// Its settings.
    pub settings: PlannerSettings,
    placer: &'a dyn Placer,
    context: &'a GraspContext,
    poses: RefCell<Vec<Vec<Pose>>>,
    obstacles: RefCell<HashMap<(usize, PoseId), Obstacle>>,
    grasps: RefCell<HashMap<usize, Vec<Grasp>>>,
    turn_grasps: RefCell<HashMap<usize, Rc<TurnGrasps>>>,
    unpickable_grasps: RefCell<HashMap<usize, Rc<Vec<Grasp>>>>,
    held: RefCell<HashMap<usize, HeldObject>>,
    placements: RefCell<HashMap<PlacementKey, Vec<(PoseId, f64)>>>,
    turned: RefCell<HashMap<usize, Vec<TurnedRest>>>,
    /// The classifier's score of each object observed in the hand, lowered as held.
    held_rest_scores: RefCell<HashMap<usize, f64>>,
    table_queries: RefCell<HashMap<usize, TableQuery>>,
    hulls: RefCell<HashMap<usize, Rc<ObjectHull>>>,
    /// (object, pose id) of every lean placement: it touches the table and its support.
    leaning: RefCell<std::collections::HashSet<(usize, PoseId)>>,
    /// (object, pose id) of every observed rest of an object seen resting on the table: its
    /// height is the table's ([`PlannerSettings::rest_release_height`]).
    exact_rests: RefCell<std::collections::HashSet<(usize, PoseId)>>,
    /// Judges leans on the planner's estimated hulls (never the true meshes).
    judge: StabilityJudge,
    /// The search's counters.
    pub counters: RefCell<Counters>,
}

impl<'a> Planner<'a> {
    /// A planner for `problem` placing with `placer` and checking grasps with `context`.
    pub fn new(
        problem: Problem,
        settings: PlannerSettings,
        placer: &'a dyn Placer,
        context: &'a GraspContext,
    ) -> Result<Planner<'a>, PlanError> {
        settings.validate()?;
        let poses = problem.initial.poses.iter().map(|p| vec![*p]).collect();
        Ok(Planner {
            problem,
            settings,
            placer,
            context,
            poses: RefCell::new(poses),
            obstacles: RefCell::new(HashMap::new()),
            grasps: RefCell::new(HashMap::new()),
            turn_grasps: RefCell::new(HashMap::new()),
            unpickable_grasps: RefCell::new(HashMap::new()),
            held: RefCell::new(HashMap::new()),
            placements: RefCell::new(HashMap::new()),
            turned: RefCell::new(HashMap::new()),
            held_rest_scores: RefCell::new(HashMap::new()),
            table_queries: RefCell::new(HashMap::new()),
            hulls: RefCell::new(HashMap::new()),
            leaning: RefCell::new(std::collections::HashSet::new()),
            exact_rests: RefCell::new(std::collections::HashSet::new()),
            judge: StabilityJudge::new(JudgeSettings::default().without_drop()),
            counters: RefCell::new(Counters::default()),
        })
    }

    /// The placer it places with.
    pub fn placer(&self) -> &'a dyn Placer {
        self.placer
    }

    /// The grasp context (robot, gripper, synthesis settings).
    pub fn context(&self) -> &GraspContext {
        self.context
    }

    /// The start node: every object at its observed pose, on the table, the target in the hand
    /// when the task starts so.
    pub fn start(&self) -> Node {
        let n = self.problem.objects.len();
        let in_hand = matches!(self.problem.start, Start::InHand { .. });
        let mut supports = vec![Support::Table(usize::MAX); n];
        if in_hand {
            supports[self.problem.target] = Support::Hand;
        }
        Node {
            poses: vec![0; n],
            supports,
            in_hand,
        }
    }

    /// Pose `id` of object `k`.
    pub fn pose(&self, k: usize, id: PoseId) -> Pose {
        self.poses.borrow()[k][id]
    }

    /// Whether pose `id` of object `k` is a lean placement (it touches the table and its
    /// support).
    pub fn is_lean(&self, k: usize, id: PoseId) -> bool {
        self.leaning.borrow().contains(&(k, id))
    }

    fn intern(&self, k: usize, pose: Pose) -> PoseId {
        let mut poses = self.poses.borrow_mut();
        poses[k].push(pose);
        poses[k].len() - 1
    }

    /// The collision scene of `node` without object `skip` (and without the target while it is
    /// in the hand): the table and every other object's volume.
    pub fn scene_without(&self, node: &Node, skip: usize) -> Result<CollisionScene, PlanError> {
        let mut obstacles = Vec::new();
        for (k, &id) in node.poses.iter().enumerate() {
            if k == skip || (node.in_hand && k == self.problem.target) {
                continue;
            }
            obstacles.push(self.obstacle(k, id)?);
        }
        Ok(CollisionScene {
            table_height: self.problem.table_height,
            obstacles,
            ..CollisionScene::default()
        })
    }

    fn obstacle(&self, k: usize, id: PoseId) -> Result<Obstacle, PlanError> {
        if let Some(o) = self.obstacles.borrow().get(&(k, id)) {
            return Ok(o.clone());
        }
        let object = &self.problem.objects[k];
        let cloud = object.cloud_at(&self.pose(k, id));
        let settings = ObstacleSettings {
            support_plane_z: Some(self.problem.table_height),
            ..self.settings.obstacles
        };
        let o = Obstacle::from_cloud(object.id.clone(), &cloud, &settings).map_err(|source| PlanError::Obstacle {
            object: object.id.clone(),
            source: Box::new(source),
        })?;
        self.obstacles.borrow_mut().insert((k, id), o.clone());
        Ok(o)
    }

    /// The grasps of object `k` (object frame), found once on its cloud at its observed pose
    /// ([`object_grasps`]: pose-independent checks only, approaches spread around each contact
    /// line, so turning the object over can make new ones reachable); the target's also hold
    /// the target grasp (first) and the start grasp.
    pub fn grasps(&self, k: usize) -> Result<Vec<Grasp>, PlanError> {
        if let Some(g) = self.grasps.borrow().get(&k) {
            return Ok(g.clone());
        }
        let started = Instant::now();
        let object = &self.problem.objects[k];
        let pose = self.problem.initial.poses[k];
        let table = self.bare_table();
        let mut grasps = object_grasps(
            &object.cloud_at(&pose),
            &pose,
            self.context,
            &table,
            self.settings.grasps_per_object,
            self.settings.approaches_per_pair,
        )
        .map_err(|source| PlanError::Grasp {
            object: object.id.clone(),
            source: Box::new(source),
        })?;
        // The spread approaches serve the far ends of edges (a turned placement); an object
        // resting where it was observed also needs grasps that pick it there.
        if !self.starts_in_hand(k) && self.settings.start_grasps_per_object > 0 {
            let picks = synthesize(
                &object.cloud_at(&pose),
                &pose,
                self.context,
                &table,
                None,
                self.settings.start_grasps_per_object,
            )
            .map_err(|source| PlanError::Grasp {
                object: object.id.clone(),
                source: Box::new(source),
            })?;
            // One list in quality order (both lists rate a grasp alike, at the observed pose);
            // the sort is stable, so equal grasps keep the spread list's first.
            grasps.extend(picks.grasps);
            grasps.sort_by(|a, b| b.quality.total_cmp(&a.quality));
            grasps.dedup_by(|a, b| a == b);
        }
        if k == self.problem.target {
            grasps.insert(0, self.problem.target_grasp);
            if let Start::InHand { grasp } = self.problem.start {
                grasps.push(grasp);
            }
        }
        self.grasps.borrow_mut().insert(k, grasps.clone());
        self.counters.borrow_mut().grasp_synthesis_s += started.elapsed().as_secs_f64();
        Ok(grasps)
    }

    /// The supports object `k` may be placed on in `node`: every table patch, then every other
    /// object that is not resting on `k` (and not in the hand).
    pub fn supports_for(&self, node: &Node, k: usize) -> Vec<Support> {
        let mut out: Vec<Support> = (0..self.settings.table_regions.len()).map(Support::Table).collect();
        for j in 0..self.problem.objects.len() {
            let in_hand = node.in_hand && j == self.problem.target;
            if j != k && !in_hand && node.supports[j] != Support::Object(k) {
                out.push(Support::Object(j));
            }
        }
        out
    }

    /// Whether object `k` may be picked in `node`: nothing rests on it.
    pub fn is_free(&self, node: &Node, k: usize) -> bool {
        !node.supports.contains(&Support::Object(k))
    }

    /// The accepted placements of object `k` on `support` (world poses of `k` as pose ids, with
    /// their scores, best first), queried once per (object, support, support pose).
    pub fn placements(&self, node: &Node, k: usize, support: Support) -> Result<Vec<(PoseId, f64)>, PlanError> {
        let support_pose = match support {
            Support::Object(j) => Some(node.poses[j]),
            _ => None,
        };
        let key = (k, support, support_pose);
        if let Some(p) = self.placements.borrow().get(&key) {
            return Ok(p.clone());
        }
        let object = &self.problem.objects[k];
        let observed = self.problem.initial.poses[k];
        let started = Instant::now();
        let (scored, accepted, query, queried) = match support {
            Support::Table(i) if self.settings.share_table_queries => {
                let (q, queried) = self.table_query(k)?;
                let moved = q.kept.iter().map(|s| self.moved_to_patch(k, s, i)).collect();
                // Accepted placements are counted once, with the query that found them.
                (moved, if queried { q.accepted } else { 0 }, q.query, queried)
            }
            _ => {
                let (support_name, support_cloud) = match support {
                    Support::Table(i) => ("table".to_string(), self.table_patch(i)),
                    Support::Object(j) => (
                        self.problem.objects[j].id.clone(),
                        self.problem.objects[j].cloud_at(&self.pose(j, node.poses[j])),
                    ),
                    Support::Hand => return Ok(Vec::new()),
                };
                // Each table patch draws its own proposals: the network centres both clouds, so
                // one seed for all patches would repeat the same placements relative to each.
                let seed_tag = match support {
                    Support::Table(i) => format!("table/{i}"),
                    _ => support_name.clone(),
                };
                let query = PlacementQuery {
                    object: object.cloud_at(&observed),
                    support: support_cloud,
                };
                let index = seed::derive(k as u64, &seed_tag, support_pose.unwrap_or(0) as u64);
                let on_table = matches!(support, Support::Table(_));
                let (scored, accepted) = self.query(k, &query, &support_name, index, on_table)?;
                (scored, accepted, query, true)
            }
        };
        let mut scored = scored;
        let observed_rests = match support {
            Support::Table(i) => self.observed_rests(k, i, &query, &scored)?,
            _ => Vec::new(),
        };
        let observed_kept = observed_rests.len();
        let turned = match support {
            Support::Table(i) => {
                let mut rests = observed_rests;
                rests.extend(self.turned_rests(k, i, &query)?);
                rests
            }
            Support::Object(_) => self.leans(k, &query),
            Support::Hand => Vec::new(),
        };
        let accepted = accepted + turned.len();
        let turned_kept = turned.len();
        let first_lean = match support {
            Support::Object(_) => scored.len(),
            _ => usize::MAX,
        };
        // The observed rests come first among the table's additions.
        let exact = match support {
            Support::Table(_) if !self.starts_in_hand(k) => scored.len()..scored.len() + observed_kept,
            _ => 0..0,
        };
        scored.extend(turned);
        // How far each kept placement turns the object's up direction (diagnostics; tracing
        // evaluates it only when the event is enabled).
        let up = observed.rotation.inverse() * nalgebra::Vector3::z();
        let turned_deg = |scored: &[crate::placement::ScoredPlacement]| -> Vec<f64> {
            scored
                .iter()
                .map(|s| {
                    let r = (s.placement * observed).rotation;
                    (r.inverse() * nalgebra::Vector3::z()).angle(&up).to_degrees().round()
                })
                .collect()
        };
        tracing::debug!(object = %object.id, turned_deg = ?turned_deg(&scored), "placements kept");
        let out: Vec<(PoseId, f64)> = scored
            .into_iter()
            .enumerate()
            .map(|(i, s)| {
                let pose = s.placement * observed;
                let pose = match support {
                    Support::Table(_) => self.above_table(k, pose),
                    _ => pose,
                };
                let id = self.intern(k, pose);
                if i >= first_lean {
                    self.leaning.borrow_mut().insert((k, id));
                }
                if exact.contains(&i) {
                    self.exact_rests.borrow_mut().insert((k, id));
                }
                (id, s.score)
            })
            .collect();
        let mut counters = self.counters.borrow_mut();
        counters.placement_queries += usize::from(queried);
        counters.placements_accepted += accepted;
        counters.placements_kept += out.len();
        match support {
            Support::Object(_) => counters.leans_kept += turned_kept,
            _ => {
                counters.observed_rests_kept += observed_kept;
                counters.turned_rests_kept += turned_kept - observed_kept;
            }
        }
        counters.placement_s += started.elapsed().as_secs_f64();
        tracing::debug!(
            object = %object.id,
            support = ?support,
            accepted,
            kept = out.len(),
            seconds = started.elapsed().as_secs_f64(),
            "placement query"
        );
        drop(counters);
        self.placements.borrow_mut().insert(key, out.clone());
        Ok(out)
    }

    /// The placer's placements of object `k` for `query` (the network's seed from `index`):
    /// those above `threshold` (on the table, `on_table`: and within `max_rest_tilt_deg` of a
    /// resting face), best first, at most `placements_per_support`, and how many were accepted.
    fn query(
        &self,
        k: usize,
        query: &PlacementQuery,
        support_name: &str,
        index: u64,
        on_table: bool,
    ) -> Result<(Vec<ScoredPlacement>, usize), PlanError> {
        let mut rng = seed::rng(self.settings.seed, "planner/place", index);
        let mut scored = self
            .placer
            .place(query, self.settings.proposals, &mut rng)
            .map_err(|source| PlanError::Placement {
                object: self.problem.objects[k].id.clone(),
                support: support_name.to_string(),
                source: Box::new(source),
            })?;
        scored.retain(|s| s.score > self.settings.threshold);
        let accepted = scored.len();
        if on_table && let Some(faces) = self.rest_faces(k) {
            let cos_max = self.settings.max_rest_tilt_deg.to_radians().cos();
            scored.retain(|s| {
                // The placed object's down direction in the query cloud's frame.
                let down = s.placement.rotation.inverse() * -nalgebra::Vector3::z();
                faces.iter().any(|n| n.dot(&down) >= cos_max)
            });
            self.counters.borrow_mut().placements_off_rest += accepted - scored.len();
        }
        let accepted = scored.len();
        scored.sort_by(|a, b| b.score.total_cmp(&a.score));
        scored.truncate(self.settings.placements_per_support);
        Ok((scored, accepted))
    }

    /// The outward normals of the faces object `k` can rest on (its query cloud's frame): the
    /// stable faces of the hull of `query`'s object cloud completed down to the table. `None`
    /// when placements are not checked: the check is off, the object was observed in the hand
    /// (no floor completes its underside), or the hull has no volume.
    fn rest_faces(&self, k: usize) -> Option<Vec<nalgebra::Vector3<f64>>> {
        if self.settings.max_rest_tilt_deg <= 0.0 || self.starts_in_hand(k) {
            return None;
        }
        let hull = self.object_hull(k);
        hull.com?;
        Some(hull.rests.iter().map(|r| r.normal).collect())
    }

    /// Object `k`'s [`ObjectHull`], from its cloud where it was observed (what every query of
    /// `k` places), computed on first use.
    fn object_hull(&self, k: usize) -> Rc<ObjectHull> {
        if let Some(h) = self.hulls.borrow().get(&k) {
            return Rc::clone(h);
        }
        let cloud = self.problem.objects[k].cloud_at(&self.problem.initial.poses[k]);
        let points = self.completed_points(k, &cloud);
        let com = rests::hull_centroid(&points);
        let settings = rests::RestSettings {
            max_rests: usize::MAX,
            ..rests::RestSettings::default()
        };
        let rests = com.map_or_else(Vec::new, |c| rests::hull_rests(&points, &c, &settings));
        let hull = Rc::new(ObjectHull { points, com, rests });
        self.hulls.borrow_mut().insert(k, Rc::clone(&hull));
        hull
    }

    /// Object `k`'s placements on the table, queried once on patch 0 (see
    /// `share_table_queries`), and whether this call ran the query (`false`: from the cache).
    fn table_query(&self, k: usize) -> Result<(TableQuery, bool), PlanError> {
        if let Some(q) = self.table_queries.borrow().get(&k) {
            return Ok((q.clone(), false));
        }
        let object = &self.problem.objects[k];
        let query = PlacementQuery {
            object: object.cloud_at(&self.problem.initial.poses[k]),
            support: self.table_patch(0),
        };
        let index = seed::derive(k as u64, "table", 0);
        let (kept, accepted) = self.query(k, &query, "table", index, true)?;
        let q = TableQuery { kept, accepted, query };
        self.table_queries.borrow_mut().insert(k, q.clone());
        Ok((q, true))
    }

    /// A table placement of object `k` made on patch 0, moved to patch `i`: turned `i` × 90°
    /// about the vertical through the placed cloud's centroid, then shifted by the patches'
    /// offset. On a flat table neither changes whether it rests; the turn gives each patch
    /// other headings for the arm.
    fn moved_to_patch(&self, k: usize, s: &ScoredPlacement, i: usize) -> ScoredPlacement {
        if i == 0 {
            return s.clone();
        }
        let cloud = self.problem.objects[k].cloud_at(&self.problem.initial.poses[k]);
        let n = cloud.points.len().max(1) as f64;
        let centroid = cloud
            .points
            .iter()
            .fold(nalgebra::Vector3::zeros(), |acc, p| acc + p.coords.cast::<f64>())
            / n;
        let placed = s.placement * Point3::from(centroid);
        let [x0, y0] = self.settings.table_regions[0];
        let [xi, yi] = self.settings.table_regions[i];
        let yaw = nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::z_axis(),
            (i % 4) as f64 * std::f64::consts::FRAC_PI_2,
        );
        let turn = Pose::from_parts(nalgebra::Translation3::from(placed.coords), yaw)
            * nalgebra::Translation3::from(-placed.coords);
        ScoredPlacement {
            placement: Pose::translation(xi - x0, yi - y0, 0.0) * turn * s.placement,
            score: s.score,
        }
    }

    /// The table alone, as a collision scene.
    fn bare_table(&self) -> CollisionScene {
        CollisionScene {
            table_height: self.problem.table_height,
            ..CollisionScene::default()
        }
    }

    /// Whether object `k` is the target held in the hand at the start (observed there, not on
    /// the table).
    fn starts_in_hand(&self, k: usize) -> bool {
        k == self.problem.target && matches!(self.problem.start, Start::InHand { .. })
    }

    /// Object `k`'s observed rest on table patch `i` (see [`PlannerSettings::observed_rests`]):
    /// its observed orientation with the centre of its completed hull over the patch centre, at
    /// `observed_rests` headings 360° / `observed_rests` apart (patch `i` starting at `i` × 90°),
    /// scored 1. An object observed in the hand is lowered as held, scored by the classifier
    /// once on `query` (a table query of `k`), and offered only when none of `learned` (the
    /// query's kept placements) keeps its up direction and the classifier or its hull finds it
    /// a rest.
    fn observed_rests(
        &self,
        k: usize,
        i: usize,
        query: &PlacementQuery,
        learned: &[ScoredPlacement],
    ) -> Result<Vec<ScoredPlacement>, PlanError> {
        let n = self.settings.observed_rests;
        if n == 0 || (self.starts_in_hand(k) && self.keeps_up(learned)) {
            return Ok(Vec::new());
        }
        let hull = self.object_hull(k);
        let Some(com) = hull.com else {
            return Ok(Vec::new());
        };
        let mut rest = TurnedRest {
            rotation: nalgebra::UnitQuaternion::identity(),
            com,
            lowest: hull.points.iter().map(|p| p.z - com.z).fold(f64::INFINITY, f64::min),
            tip_angle: 0.0,
            score: 1.0,
        };
        if self.starts_in_hand(k) {
            rest.score = self.held_rest_score(k, &rest, query)?;
            if rest.score <= self.settings.threshold && !self.held_on_a_rest(&hull) {
                return Ok(Vec::new());
            }
        }
        let [cx, cy] = self.settings.table_regions[i];
        Ok((0..n)
            .map(|j| ScoredPlacement {
                placement: rest.at(cx, cy, self.problem.table_height, ((i + j * 4 / n) % 4) as u8),
                score: rest.score,
            })
            .collect())
    }

    /// Whether one of `learned` (placements of an object) keeps its up direction within
    /// `max_rest_tilt_deg` of where it was observed.
    fn keeps_up(&self, learned: &[ScoredPlacement]) -> bool {
        let cos_max = self.settings.max_rest_tilt_deg.to_radians().cos();
        learned
            .iter()
            .any(|s| (s.placement.rotation * Vector3::z()).z >= cos_max)
    }

    /// Whether an object held as observed has a stable face of its hull (`hull`, world frame)
    /// within `max_rest_tilt_deg` of straight down.
    fn held_on_a_rest(&self, hull: &ObjectHull) -> bool {
        let cos_max = self.settings.max_rest_tilt_deg.to_radians().cos();
        self.settings.max_rest_tilt_deg > 0.0 && hull.rests.iter().any(|r| r.normal.dot(&-Vector3::z()) >= cos_max)
    }

    /// The classifier's score of `rest` (object `k` lowered as held) on the table of `query`,
    /// computed once per object; 0 when the placer cannot score a pose it did not propose.
    fn held_rest_score(&self, k: usize, rest: &TurnedRest, query: &PlacementQuery) -> Result<f64, PlanError> {
        if let Some(&s) = self.held_rest_scores.borrow().get(&k) {
            return Ok(s);
        }
        let [cx, cy] = query_centre(&query.support);
        let pose = rest.at(cx, cy, self.problem.table_height, 0);
        let score = match self.placer.score(query, &[pose]) {
            Some(scores) => scores
                .map_err(|source| PlanError::Placement {
                    object: self.problem.objects[k].id.clone(),
                    support: "table".into(),
                    source: Box::new(source),
                })?
                .first()
                .copied()
                .unwrap_or(0.0),
            None => 0.0,
        };
        tracing::debug!(object = %self.problem.objects[k].id, score, "lowered as held");
        self.held_rest_scores.borrow_mut().insert(k, score);
        Ok(score)
    }

    /// The turned rests of object `k` on table patch `i`, at most `turned_rests_per_support`:
    /// each accepted rest of [`Planner::scored_rests`] put down at the patch centre, every rest
    /// at one heading before any at the next (90° apart, patch `i` starting at `i` × 90°), so
    /// that every face makes the cut before a second heading and the patches differ in heading.
    fn turned_rests(&self, k: usize, i: usize, query: &PlacementQuery) -> Result<Vec<ScoredPlacement>, PlanError> {
        if self.settings.turned_rests_per_support == 0 {
            return Ok(Vec::new());
        }
        let rests = self.scored_rests(k, query)?;
        let [cx, cy] = self.settings.table_regions[i];
        let out = (0..4)
            .flat_map(|j| rests.iter().map(move |r| ((i + j) % 4, r)))
            .take(self.settings.turned_rests_per_support)
            .map(|(quarter, r)| ScoredPlacement {
                placement: r.at(cx, cy, self.problem.table_height, quarter as u8),
                score: r.score,
            })
            .collect();
        Ok(out)
    }

    /// Object `k`'s points where it was observed, for its hull: an object resting on the table
    /// has its unseen underside on the table, so the points' shadows there complete it (a held
    /// object has no such floor).
    fn completed_points(&self, k: usize, cloud: &PointCloud) -> Vec<Point3<f64>> {
        let points: Vec<Point3<f64>> = cloud.points.iter().map(|p| p.cast::<f64>()).collect();
        if self.starts_in_hand(k) {
            points
        } else {
            with_shadows(points, self.problem.table_height)
        }
    }

    /// The lean placements of object `k` against the support of `query` (its cloud where the
    /// support is now), at most `leans_per_support`, spread over their kinds
    /// ([`lean::spread`]). Scored by their statics, not by the classifier: 1 − the friction
    /// needed at the lower end (below 0.3 by construction), which ranks them; the classifier
    /// never saw a table beside a support.
    fn leans(&self, k: usize, query: &PlacementQuery) -> Vec<ScoredPlacement> {
        if self.settings.leans_per_support == 0 {
            return Vec::new();
        }
        let table = self.problem.table_height;
        let hull = self.object_hull(k);
        let object = &hull.points;
        let Some(com) = hull.com else {
            return Vec::new();
        };
        // A support stands on the table: its hull goes down to it.
        let support = with_shadows(query.support.points.iter().map(|p| p.cast::<f64>()).collect(), table);
        let settings = lean::LeanSettings::default();
        let all = lean::lean_placements(object, &com, &support, table, &settings);
        let n = self.settings.leans_per_support;
        let (kept, judged) = if self.settings.lean_trials == 0 {
            (lean::spread(&all, n), 0)
        } else {
            self.judged_leans(k, object, &support, &lean::spread(&all, all.len()), n)
        };
        tracing::debug!(
            object = %self.problem.objects[k].id,
            found = all.len(),
            judged,
            friction = ?kept.iter().map(|l| (l.friction_needed * 100.0).round() / 100.0).collect::<Vec<_>>(),
            "leans"
        );
        kept.into_iter()
            .map(|l| ScoredPlacement {
                placement: l.placement,
                score: 1.0 - l.friction_needed,
            })
            .collect()
    }

    /// The first `n` of `leans` that stay in physics on the planner's estimates
    /// ([`PlannerSettings::lean_trials`]), judging at most `2n`; and how many were judged. The
    /// statics of [`lean`] hold for a point foot and a frictionless push, but not against
    /// toppling sideways: a narrow object leaning on a round rim turns about its foot, meets the
    /// rim farther out and leans lower, held only by friction.
    fn judged_leans(
        &self,
        k: usize,
        object: &[Point3<f64>],
        support: &[Point3<f64>],
        leans: &[lean::Lean],
        n: usize,
    ) -> (Vec<lean::Lean>, usize) {
        // The judge's table top is z = 0.
        let down = Pose::translation(0.0, 0.0, -self.problem.table_height);
        let hull = |name: &str, points: &[Point3<f64>]| {
            let vertices = points.iter().map(|p| down * p).collect();
            Shape::from_parts(
                name,
                None,
                vec![ConvexPart::new(vertices, ESTIMATE_DENSITY)],
                ESTIMATE_DENSITY,
            )
            .ok()
        };
        let (Some(object_shape), Some(support_shape)) =
            (hull("object estimate", object), hull("support estimate", support))
        else {
            return (Vec::new(), 0);
        };
        let mut kept = Vec::new();
        let mut judged = 0;
        for (i, l) in leans.iter().enumerate().take(2 * n) {
            if kept.len() == n {
                break;
            }
            judged += 1;
            let released =
                Pose::translation(0.0, 0.0, self.settings.release_height) * down * l.placement * down.inverse();
            let stable = self
                .judge
                .judge_robust(
                    Some(&support_shape),
                    &object_shape,
                    &released,
                    self.settings.lean_trials,
                    seed::derive(self.settings.seed, "planner/lean", (k * 1000 + i) as u64),
                )
                .is_ok_and(|v| v.stable);
            if stable {
                kept.push(*l);
            }
        }
        (kept, judged)
    }

    /// The turned rests of object `k` that the placer scores above `threshold`, best first,
    /// computed once per object: on a flat table a rest's score does not depend on where it is
    /// put (the classifier sees both clouds centred) nor, for the classifier, much on its
    /// heading, so one scoring at heading 0 serves every patch and heading. `query`: a table
    /// query of `k` (its clouds are what is scored). Empty when the placer cannot score a pose it
    /// did not propose.
    fn scored_rests(&self, k: usize, query: &PlacementQuery) -> Result<Vec<TurnedRest>, PlanError> {
        if let Some(r) = self.turned.borrow().get(&k) {
            return Ok(r.clone());
        }
        let table = self.problem.table_height;
        let hull = self.object_hull(k);
        let points = &hull.points;
        let min_turn = self.settings.min_rest_turn_deg.to_radians();
        let mut candidates: Vec<TurnedRest> = match hull.com {
            Some(com) => hull
                .rests
                .iter()
                .take(rests::RestSettings::default().max_rests)
                .filter(|rest| rest.normal.angle(&-nalgebra::Vector3::z()) >= min_turn)
                .map(|rest| TurnedRest {
                    rotation: rest.rotation,
                    com,
                    lowest: points
                        .iter()
                        .map(|p| (rest.rotation * (p - com)).z)
                        .fold(f64::INFINITY, f64::min),
                    tip_angle: rest.tip_angle(),
                    score: 0.0,
                })
                .collect(),
            None => Vec::new(),
        };
        if !candidates.is_empty() {
            let [cx, cy] = query_centre(&query.support);
            let poses: Vec<Pose> = candidates.iter().map(|r| r.at(cx, cy, table, 0)).collect();
            let object = &self.problem.objects[k];
            match self.placer.score(query, &poses) {
                Some(scores) => {
                    let scores = scores.map_err(|source| PlanError::Placement {
                        object: object.id.clone(),
                        support: "table".into(),
                        source: Box::new(source),
                    })?;
                    for (r, s) in candidates.iter_mut().zip(scores) {
                        r.score = s;
                    }
                }
                None => candidates.clear(),
            }
            tracing::debug!(
                object = %object.id,
                scores = ?candidates.iter().map(|r| (r.score * 100.0).round() / 100.0).collect::<Vec<_>>(),
                tip_deg = ?candidates.iter().map(|r| r.tip_angle.to_degrees().round()).collect::<Vec<_>>(),
                "turned rests"
            );
        }
        candidates.retain(|r| r.score > self.settings.threshold);
        candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
        self.turned.borrow_mut().insert(k, candidates.clone());
        Ok(candidates)
    }

    /// `pose` of object `k`, raised so that no point of its cloud lies below the table. The
    /// table is a plane the planner knows exactly; the network's height is millimetres off
    /// either way, and a support object (mug, bowl, box) predicted 5–10 mm deep would be
    /// released stuck in it. Points that were below the table where the object was observed
    /// are depth noise, not object, and do not count: they raised every placement of a resting
    /// object by 2–4 mm, and a bowl released that much higher rocked past the judge's window.
    fn above_table(&self, k: usize, pose: Pose) -> Pose {
        let cloud = &self.problem.objects[k].cloud_in_object;
        let observed = self.problem.initial.poses[k];
        let table = self.problem.table_height;
        let lowest = cloud
            .points
            .iter()
            .map(|p| p.cast::<f64>())
            .filter(|p| (observed * p).z >= table)
            .map(|p| (pose * p).z)
            .fold(f64::INFINITY, f64::min);
        let below = table - lowest;
        if below.is_finite() && below > 0.0 {
            Pose::translation(0.0, 0.0, below) * pose
        } else {
            pose
        }
    }

    /// The table patch of region `i`: a square grid at the table height.
    fn table_patch(&self, i: usize) -> PointCloud {
        let [cx, cy] = self.settings.table_regions[i];
        let n = (self.settings.table_patch / self.settings.table_spacing)
            .round()
            .max(1.0) as usize;
        let h = self.settings.table_patch / 2.0;
        let mut points = Vec::with_capacity((n + 1) * (n + 1));
        for a in 0..=n {
            for b in 0..=n {
                let x = cx - h + self.settings.table_patch * a as f64 / n as f64;
                let y = cy - h + self.settings.table_patch * b as f64 / n as f64;
                points.push(Point3::new(x as f32, y as f32, self.problem.table_height as f32));
            }
        }
        PointCloud::new(Frame::world(), points)
    }

    /// The valid edges moving object `k` from `node` onto `support`, best placement first; for
    /// each placement the first grasp (in quality order) valid at both ends.
    pub fn edges(&self, node: &Node, k: usize, support: Support) -> Result<Vec<(Edge, Node)>, PlanError> {
        let placements = self.placements(node, k, support)?;
        let in_hand = node.in_hand && k == self.problem.target;
        let grasps = match (in_hand, self.problem.start) {
            (true, Start::InHand { grasp }) => vec![grasp],
            _ => self.grasps(k)?,
        };
        let started = Instant::now();
        let out = self.check_edges(node, k, support, &grasps, &placements, in_hand);
        self.counters.borrow_mut().edge_check_s += started.elapsed().as_secs_f64();
        out
    }

    /// The edges of [`Planner::edges`] once its grasps and placements are known.
    fn check_edges(
        &self,
        node: &Node,
        k: usize,
        support: Support,
        grasps: &[Grasp],
        placements: &[(PoseId, f64)],
        in_hand: bool,
    ) -> Result<Vec<(Edge, Node)>, PlanError> {
        let scene = self.scene_without(node, k)?;
        let from = self.pose(k, node.poses[k]);
        let picks: Vec<Option<ReachedGrasp>> = grasps
            .iter()
            .map(|g| {
                if in_hand {
                    None
                } else {
                    check_grasp(g, &from, &scene, self.context, None).ok()
                }
            })
            .collect();
        tracing::trace!(
            object = k,
            support = ?support,
            grasps = grasps.len(),
            picks = picks.iter().filter(|p| p.is_some()).count(),
            placements = placements.len(),
            "edge group"
        );
        // The held volume is built once per object; each grasp only changes its pose in the hand.
        let held = self.held(k)?;
        let mut unpickable_picks: Option<Vec<(Grasp, ReachedGrasp)>> = None;
        let mut out = Vec::new();
        for &(to, score) in placements {
            // The hand lets go a little above the predicted pose; the object drops onto it.
            let release = if self.exact_rests.borrow().contains(&(k, to)) {
                self.settings.rest_release_height
            } else {
                self.settings.release_height
            };
            let pose = Pose::translation(0.0, 0.0, release) * self.pose(k, to);
            let leaning = self.is_lean(k, to);
            let mut found = grasps
                .iter()
                .zip(&picks)
                .filter(|(_, pick)| in_hand || pick.is_some())
                .find_map(|(g, pick)| {
                    Some((
                        *g,
                        *pick,
                        self.checked_place(g, &held, &pose, &scene, support, leaning)?,
                    ))
                });
            // A move that turns the object over may need a grasp that comes from above at both
            // ends, which the object's list rarely holds.
            if found.is_none() && !in_hand && self.turns_over(&from, &pose) {
                found = self.turn_grasps_between(k, &from, &pose)?.into_iter().find_map(|g| {
                    let pick = check_grasp(&g, &from, &scene, self.context, None).ok()?;
                    let place = self.checked_place(&g, &held, &pose, &scene, support, leaning)?;
                    self.counters.borrow_mut().turn_edges += 1;
                    Some((g, Some(pick), place))
                });
            }
            if found.is_none() && !in_hand && self.turns_over(&from, &pose) {
                // Their picks are the same for every placement: checked once per group.
                if unpickable_picks.is_none() {
                    let picks: Vec<(Grasp, ReachedGrasp)> = self
                        .unpickable_grasps(k)?
                        .iter()
                        .filter_map(|g| Some((*g, check_grasp(g, &from, &scene, self.context, None).ok()?)))
                        .collect();
                    unpickable_picks = Some(picks);
                }
                found = unpickable_picks.iter().flatten().find_map(|(g, pick)| {
                    let place = self.checked_place(g, &held, &pose, &scene, support, leaning)?;
                    self.counters.borrow_mut().turn_edges += 1;
                    Some((*g, Some(*pick), place))
                });
            }
            let Some((grasp, pick, place)) = found else {
                continue;
            };
            self.counters.borrow_mut().edges_valid += 1;
            let mut next = node.clone();
            next.poses[k] = to;
            next.supports[k] = support;
            if in_hand {
                next.in_hand = false;
            }
            let edge = Edge {
                object: k,
                grasp,
                to,
                support,
                pick,
                place,
                score,
            };
            out.push((edge, next));
        }
        Ok(out)
    }

    /// [`Planner::check_place`], counted: the place, or `None` with its rejection tallied.
    fn checked_place(
        &self,
        grasp: &Grasp,
        held: &HeldObject,
        pose: &Pose,
        scene: &CollisionScene,
        support: Support,
        leaning: bool,
    ) -> Option<ReachedGrasp> {
        self.counters.borrow_mut().edges_checked += 1;
        match self.check_place(grasp, held, pose, scene, support, leaning) {
            Ok(place) => Some(place),
            Err(r) => {
                tracing::trace!(support = ?support, rejection = %r, "place refused");
                *self
                    .counters
                    .borrow_mut()
                    .edge_rejections
                    .entry(rejection_name(&r).to_string())
                    .or_default() += 1;
                None
            }
        }
    }

    /// Whether moving an object from `from` to `to` turns its up direction by at least
    /// [`PlannerSettings::min_rest_turn_deg`].
    fn turns_over(&self, from: &Pose, to: &Pose) -> bool {
        let up_from = from.rotation.inverse() * Vector3::z();
        let up_to = to.rotation.inverse() * Vector3::z();
        up_from.angle(&up_to) >= self.settings.min_rest_turn_deg.to_radians()
    }

    /// The grasps of object `k` for moving it from `from` to `to` when the move turns it over
    /// ([`PlannerSettings::turn_grasps`]); its pairs are found once, where it was observed.
    fn turn_grasps_between(&self, k: usize, from: &Pose, to: &Pose) -> Result<Vec<Grasp>, PlanError> {
        if self.settings.turn_grasps == 0 {
            return Ok(Vec::new());
        }
        let cached = self.turn_grasps.borrow().get(&k).cloned();
        let pairs = match cached {
            Some(pairs) => pairs,
            None => {
                let started = Instant::now();
                let object = &self.problem.objects[k];
                let pose = self.problem.initial.poses[k];
                let table = self.bare_table();
                let pairs = TurnGrasps::new(&object.cloud_at(&pose), &pose, self.context, &table)
                    .map(Rc::new)
                    .map_err(|source| PlanError::Grasp {
                        object: object.id.clone(),
                        source: Box::new(source),
                    })?;
                self.turn_grasps.borrow_mut().insert(k, pairs.clone());
                self.counters.borrow_mut().grasp_synthesis_s += started.elapsed().as_secs_f64();
                pairs
            }
        };
        Ok(pairs.for_turn(
            self.context,
            from,
            to,
            self.settings.turn_grasps,
            self.settings.max_turn_grasp_tilt_deg.to_radians(),
        ))
    }

    /// Grasps of object `k` synthesised where it was observed, when none of its list picks it
    /// there on the bare table ([`PlannerSettings::start_grasps_when_unpickable`]); empty
    /// otherwise. Found once.
    fn unpickable_grasps(&self, k: usize) -> Result<Rc<Vec<Grasp>>, PlanError> {
        if let Some(g) = self.unpickable_grasps.borrow().get(&k) {
            return Ok(g.clone());
        }
        let list = self.grasps(k)?;
        let started = Instant::now();
        let object = &self.problem.objects[k];
        let pose = self.problem.initial.poses[k];
        let table = self.bare_table();
        let n = self.settings.start_grasps_when_unpickable;
        let pickable = || {
            list.iter()
                .any(|g| check_grasp(g, &pose, &table, self.context, None).is_ok())
        };
        let grasps = if n == 0 || self.starts_in_hand(k) || pickable() {
            Vec::new()
        } else {
            synthesize(&object.cloud_at(&pose), &pose, self.context, &table, None, n)
                .map_err(|source| PlanError::Grasp {
                    object: object.id.clone(),
                    source: Box::new(source),
                })?
                .grasps
        };
        tracing::debug!(object = %object.id, grasps = grasps.len(), "grasps for turning an unpickable object");
        let grasps = Rc::new(grasps);
        self.unpickable_grasps.borrow_mut().insert(k, grasps.clone());
        self.counters.borrow_mut().grasp_synthesis_s += started.elapsed().as_secs_f64();
        Ok(grasps)
    }

    /// Object `k`'s volume as held (object frame), built from its cloud once.
    fn held(&self, k: usize) -> Result<HeldObject, PlanError> {
        if let Some(h) = self.held.borrow().get(&k) {
            return Ok(h.clone());
        }
        let object = &self.problem.objects[k];
        let h = HeldObject::from_cloud(
            object.id.clone(),
            &object.cloud_in_object,
            Pose::identity(),
            &self.settings.obstacles,
        )
        .map_err(|source| PlanError::Obstacle {
            object: object.id.clone(),
            source: Box::new(source),
        })?;
        self.held.borrow_mut().insert(k, h.clone());
        Ok(h)
    }

    /// The place of the object `held` (its volume) with `grasp` at `pose`: the hand and arm at the grasp and the
    /// pre-grasp ([`check_grasp`]), and the arm holding the object there, its contact with
    /// `support` allowed (and with the table too when it is `leaning` there).
    fn check_place(
        &self,
        grasp: &Grasp,
        held: &HeldObject,
        pose: &Pose,
        scene: &CollisionScene,
        support: Support,
        leaning: bool,
    ) -> Result<ReachedGrasp, GraspRejection> {
        let reached = check_grasp(grasp, pose, scene, self.context, None)?;
        let object_in_tcp = grasp.tcp_in_object().ok_or(GraspRejection::Degenerate)?.inverse();
        let held = held.regrasped(object_in_tcp);
        let support_id;
        let held_support = match support {
            Support::Object(j) => {
                support_id = self.problem.objects[j].id.clone();
                Some(if leaning {
                    HeldSupport::Leaning(&support_id)
                } else {
                    HeldSupport::Obstacle(&support_id)
                })
            }
            _ => Some(HeldSupport::Table),
        };
        let options = CheckOptions {
            ignore_obstacles: &[],
            held_support,
        };
        let width = grasp.width();
        self.context
            .collision
            .check_with(&reached.grasp_joints, width, Some(&held), scene, &options)
            .map_err(|collision| GraspRejection::Arm {
                stage: crate::grasp::Stage::Grasp,
                collision,
            })?;
        // Lifted by the pre-grasp distance, the held object touches nothing.
        self.context
            .collision
            .check_with(
                &reached.pregrasp_joints,
                width,
                Some(&held),
                scene,
                &CheckOptions::default(),
            )
            .map_err(|collision| GraspRejection::Arm {
                stage: crate::grasp::Stage::PreGrasp,
                collision,
            })?;
        Ok(reached)
    }

    /// Whether `node` is a goal: the target rests and its target grasp is valid there (the
    /// reached grasp), or the target grasp's first rejection.
    pub fn goal(&self, node: &Node) -> Result<Result<ReachedGrasp, GraspRejection>, PlanError> {
        if node.in_hand {
            return Ok(Err(GraspRejection::Degenerate));
        }
        let started = Instant::now();
        let t = self.problem.target;
        let scene = self.scene_without(node, t)?;
        let pose = self.pose(t, node.poses[t]);
        let result = check_goal_grasp(
            &self.problem.target_grasp,
            &pose,
            &scene,
            self.context,
            self.settings.goal_lift,
        );
        tracing::debug!(
            turn_deg = (pose.rotation.inverse() * nalgebra::Vector3::z())
                .angle(&(self.problem.initial.poses[t].rotation.inverse() * nalgebra::Vector3::z()))
                .to_degrees(),
            reached = result.is_ok(),
            "goal test"
        );
        let mut counters = self.counters.borrow_mut();
        counters.goal_tests += 1;
        counters.goal_test_s += started.elapsed().as_secs_f64();
        if let Err(r) = &result {
            *counters
                .goal_rejections
                .entry(rejection_name(r).to_string())
                .or_default() += 1;
        }
        Ok(result)
    }

    /// The configuration the arm is in at the start: at the in-hand grasp for an in-hand start,
    /// else the context's home.
    pub fn start_joints(&self) -> Joints {
        if let Start::InHand { grasp } = self.problem.start {
            let t = self.problem.target;
            let scene = self.bare_table();
            if let Ok(r) = check_grasp(&grasp, &self.problem.initial.poses[t], &scene, self.context, None) {
                return r.grasp_joints;
            }
        }
        self.context.home
    }
}

/// A short name of a rejection's kind, for counters.
pub fn rejection_name(r: &GraspRejection) -> &'static str {
    match r {
        GraspRejection::Degenerate => "degenerate",
        GraspRejection::TooWide { .. } => "too_wide",
        GraspRejection::OwnCloud { .. } => "own_cloud",
        GraspRejection::Gripper { .. } => "gripper",
        GraspRejection::Unreachable { .. } => "unreachable",
        GraspRejection::Arm { .. } => "arm",
    }
}
