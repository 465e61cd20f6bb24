//! The regrasp benchmark's problems (`regrasp eval plan`): a seeded suite across the paper's
//! categories, each problem a scene file and a task file that `regrasp plan` reads as they are.
//!
//! **Owns:** [`SuiteOptions`], [`ProblemKind`], [`SuiteProblem`], [`generate_problem`] and the
//! construction rules below. **Must not touch:** the planner (it never sees what is used here: a
//! problem reaches it only as a scene to render and a task), the outcomes and the report
//! ([`super::plan_report`]).
//!
//! The problem setter works on the true meshes, as a person writing a task for the cell knows
//! the objects. Every problem has the target (any of the nine categories) and one support (mug,
//! bowl or box, another category), both resting on the table, the target in front. Two kinds:
//! - **in-hand** (the paper's Figure 1): the target is held 10–16 cm above where it would rest,
//!   with a start grasp G0; the target grasp G* is another grasp of that rest, its contacts at
//!   least [`SuiteOptions::min_grasp_separation`] from G0's. The hand cannot change its grasp in
//!   the air, so every plan needs at least one placement.
//! - **blocked**: the target rests on the table and the support stands beside it, 8 mm from
//!   its footprint on the side of one of G*'s fingers, so that G* is refused (the finger or the
//!   hand would hit the support): a plan moves the target elsewhere, or moves the support away.
//! - **turn-over**: the target rests on the table; G* is a grasp of another rest, whose up
//!   direction differs by at least [`SuiteOptions::min_turn_deg`] (of the rests found by
//!   [`SuiteOptions::rests_tried`] drops, the least turned that qualifies), and G* is refused
//!   where the target starts (the fingers would enter the table, the arm cannot reach, ...): a
//!   plan must turn the object over.
//!
//! G0 and G* are synthesised on rendered partial clouds of the object at its rest (as
//! `regrasp grasps` does) and **executed in physics** on the true mesh, as planned and twice
//! 1.5 mm / 1.5° off; only grasps that hold all three times become task grasps, so a plan that fails verification fails for the planner's reasons, not
//! the task's. Rests are found by letting the object settle on the table in the judge's physics
//! and are confirmed stable by the judge.

use super::grasp::{GraspEvalError, GraspEvalOptions, ObjectBody, cameras_around, settle_on_table, simulate_grasp};
use super::scene_input::observe_scene;
use crate::geometry::{PointCloud, Pose};
use crate::grasp::{Grasp, GraspContext, check_grasp, synthesize};
use crate::placement::NoPlacements;
use crate::planner::graph::{check_goal_grasp, rejection_name};
use crate::planner::task_file::parse_task;
use crate::planner::{Planner, PlannerSettings, Problem};
use crate::robot::obstacles::{CollisionScene, Obstacle, ObstacleSettings};
use crate::seed;
use crate::shapes::{Category, Shape, Split};
use crate::sim::camera::{DepthCamera, RenderScene, Table};
use crate::sim::judge::Trial;
use crate::sim::scene::Scene;
use crate::sim::{JudgeSettings, StabilityJudge};
use nalgebra::{UnitQuaternion, Vector3, Vector4};
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use std::fmt::Write as _;
use std::path::Path;

/// How the suite is generated. Lengths in metres.
#[derive(Clone, Debug)]
pub struct SuiteOptions {
    /// Base seed: problem `i`, attempt `a` of kind `k` draws from `seed::rng(seed, "plan-suite",
    /// derive(i, "attempt", a + 1000 k))`.
    pub seed: u64,
    /// The catalogue half the objects come from. Default test (the benchmark); use train to
    /// choose settings.
    pub split: Split,
    /// Target categories, cycled over the problems. Default all nine.
    pub categories: Vec<Category>,
    /// Problem kinds, cycled over the problems. Default all three.
    pub kinds: Vec<ProblemKind>,
    /// Attempts (new instance, yaw, place) per problem before giving up. Default 12.
    pub attempts: usize,
    /// Least distance between the contact midpoints of G0 and G* (in-hand), m. Default 0.03.
    pub min_grasp_separation: f64,
    /// Least angle between the up directions (object frame) of the start and the goal rest
    /// (turn-over), degrees. Default 60.
    pub min_turn_deg: f64,
    /// Rests tried per turn-over attempt (dropped in uniformly random orientations). Default 6.
    pub rests_tried: usize,
    /// Synthesised grasps executed in physics per rest. Default 8.
    pub grasps_tried: usize,
    /// The planner's goal tolerance (its TCP lift, m): a target grasp counts as refused at the
    /// start only when it is refused raised by up to this much too, so the planner's goal test
    /// never finds a problem solved before its first step. Default
    /// [`PlannerSettings::goal_lift`] (4 mm).
    pub goal_lift: f64,
    /// The grasp simulation, the robot and the judge's physics.
    pub grasp: GraspEvalOptions,
}

impl Default for SuiteOptions {
    fn default() -> Self {
        SuiteOptions {
            seed: 0,
            split: Split::Test,
            categories: Category::ALL.to_vec(),
            kinds: ProblemKind::ALL.to_vec(),
            attempts: 12,
            min_grasp_separation: 0.03,
            min_turn_deg: 60.0,
            rests_tried: 6,
            grasps_tried: 8,
            goal_lift: PlannerSettings::default().goal_lift,
            grasp: GraspEvalOptions::default(),
        }
    }
}

/// How a problem starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProblemKind {
    /// Held in the hand with another grasp (Figure 1).
    InHand,
    /// Resting where the target grasp is blocked by the support standing beside it.
    Blocked,
    /// Resting with the target grasp's side against the table.
    TurnOver,
}

impl ProblemKind {
    /// Every kind, in the suite's order.
    pub const ALL: [ProblemKind; 3] = [ProblemKind::InHand, ProblemKind::Blocked, ProblemKind::TurnOver];

    /// Its name in files and reports.
    pub fn name(self) -> &'static str {
        match self {
            ProblemKind::InHand => "in-hand",
            ProblemKind::Blocked => "blocked",
            ProblemKind::TurnOver => "turn-over",
        }
    }
}

impl std::str::FromStr for ProblemKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        ProblemKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown problem kind `{s}`, expected in-hand, blocked or turn-over"))
    }
}

/// One generated problem.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SuiteProblem {
    /// Index in the suite.
    pub index: usize,
    /// `NN-<category>-<kind>`, usable as a folder name.
    pub name: String,
    /// How it starts.
    pub kind: ProblemKind,
    /// The target's category (the target's id in the scene).
    pub target: Category,
    /// The support's category (its id).
    pub support: Category,
    /// The attempt that produced it.
    pub attempt: usize,
    /// Why the target grasp is not available at the start.
    pub why_not_direct: String,
    /// The scene file's text.
    #[serde(skip)]
    pub scene_toml: String,
    /// The task file's text.
    #[serde(skip)]
    pub task_toml: String,
}

/// Why the suite could not be generated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SuiteError {
    /// Building, settling, rendering or grasping an object failed.
    #[error(transparent)]
    Eval(#[from] GraspEvalError),
    /// No attempt gave a problem.
    #[error("problem {index} ({category}): no {kind} or in-hand problem in {attempts} attempts each; last: {last}")]
    NoProblem {
        /// The problem.
        index: usize,
        /// Its target category.
        category: Category,
        /// The kind asked for.
        kind: &'static str,
        /// Attempts per kind.
        attempts: usize,
        /// Why the last attempt failed.
        last: String,
    },
    /// A generated problem could not be observed or set up as `regrasp eval plan` will.
    #[error("problem {problem}: cannot set it up as the planner will see it")]
    PlannerView {
        /// The problem's name.
        problem: String,
        /// Why.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// An option is out of range.
    #[error("option `{field}` = {value}, expected {expected}")]
    BadOption {
        /// The option.
        field: &'static str,
        /// The value found.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
}

/// The three cameras of every problem's scene (the demo's cell), position and look-at point.
const CAMERAS: [(&str, [f64; 3], [f64; 3]); 3] = [
    ("front", [0.45, -0.3, 0.45], [0.0, 0.05, 0.08]),
    ("left", [-0.25, 0.55, 0.5], [0.0, 0.05, 0.08]),
    ("back", [-0.35, -0.4, 0.5], [0.0, 0.05, 0.08]),
];

/// Seconds an object is left to settle on the table.
const SETTLE_S: f64 = 1.5;

/// Least gap between the target's and the support's footprints, m.
const MIN_GAP: f64 = 0.03;

/// How far off a task grasp is executed in the robustness check, m and degrees.
const ROBUST_OFFSET_M: f64 = 0.0015;
const ROBUST_OFFSET_DEG: f64 = 1.5;

/// The gap a blocking support is set down at, m.
const BLOCK_GAP: f64 = 0.008;

/// The kind and target category of problem `index`: kinds cycle (by default in-hand, blocked,
/// turn-over), categories cycle once per round of kinds, so each category gets every kind.
pub fn problem_slot(index: usize, options: &SuiteOptions) -> (ProblemKind, Category) {
    let kinds = options.kinds.len().max(1);
    let kind = options.kinds.get(index % kinds).copied().unwrap_or(ProblemKind::InHand);
    let n = options.categories.len().max(1);
    let category = options
        .categories
        .get((index / kinds) % n)
        .copied()
        .unwrap_or(Category::Spoon);
    (kind, category)
}

/// Generates problem `index` of the suite: its slot's kind, else (a blocked or turn-over problem
/// that no attempt could construct) an in-hand problem of the same category.
pub fn generate_problem(index: usize, options: &SuiteOptions) -> Result<SuiteProblem, SuiteError> {
    validate(options)?;
    let (kind, category) = problem_slot(index, options);
    let mut last = String::new();
    let kinds: &[ProblemKind] = match kind {
        ProblemKind::InHand => &[ProblemKind::InHand],
        ProblemKind::Blocked => &[ProblemKind::Blocked, ProblemKind::InHand],
        ProblemKind::TurnOver => &[ProblemKind::TurnOver, ProblemKind::InHand],
    };
    for &k in kinds {
        for attempt in 0..options.attempts {
            let mut rng = seed::rng(
                options.seed,
                "plan-suite",
                seed::derive(index as u64, "attempt", attempt as u64 + 1000 * k as u64),
            );
            match try_problem(index, k, category, attempt, options, &mut rng)? {
                Ok(p) => return Ok(p),
                Err(why) => last = why,
            }
        }
    }
    Err(SuiteError::NoProblem {
        index,
        category,
        kind: kind.name(),
        attempts: options.attempts,
        last,
    })
}

fn validate(options: &SuiteOptions) -> Result<(), SuiteError> {
    let bad =
        |field: &'static str, value: f64, expected: &'static str| SuiteError::BadOption { field, value, expected };
    if options.categories.is_empty() {
        return Err(bad("categories", 0.0, "at least one category"));
    }
    if options.kinds.is_empty() {
        return Err(bad("kinds", 0.0, "at least one kind"));
    }
    if options.attempts == 0 {
        return Err(bad("attempts", 0.0, ">= 1"));
    }
    if !(0.0..=0.2).contains(&options.min_grasp_separation) {
        return Err(bad("min_grasp_separation", options.min_grasp_separation, "0 ..= 0.2 m"));
    }
    if !(0.0..=180.0).contains(&options.min_turn_deg) {
        return Err(bad("min_turn_deg", options.min_turn_deg, "0 ..= 180 degrees"));
    }
    if options.rests_tried == 0 || options.grasps_tried == 0 {
        return Err(bad("rests_tried / grasps_tried", 0.0, ">= 1"));
    }
    Ok(())
}

/// One attempt: `Ok(Err(why))` when these draws give no problem.
fn try_problem(
    index: usize,
    kind: ProblemKind,
    category: Category,
    attempt: usize,
    options: &SuiteOptions,
    rng: &mut seed::Rng,
) -> Result<Result<SuiteProblem, String>, SuiteError> {
    let judge_settings = &options.grasp.judge;
    let supports: Vec<Category> = Category::SUPPORTS.into_iter().filter(|&c| c != category).collect();
    let support_category = supports[rng.random_range(0..supports.len())];
    let (instance, shape) = draw_instance(category, options.split, rng)?;
    let (support_instance, support) = draw_instance(support_category, options.split, rng)?;
    let judge = StabilityJudge::new(judge_settings.without_drop());

    let (x, y) = (rng.random_range(-0.03..0.03), rng.random_range(-0.08..-0.04));
    let rest = settle_on_table(&shape, judge_settings, &yaw(rng), x, y, SETTLE_S)?;
    if !resting_stable(&judge, &shape, &rest) {
        return Ok(Err(format!("{} does not rest stably where it settled", shape.name)));
    }
    let (sx, sy) = (rng.random_range(0.0..0.08), rng.random_range(0.14..0.19));
    let support_pose = settle_on_table(&support, judge_settings, &yaw(rng), sx, sy, SETTLE_S)?;
    if !resting_stable(&judge, &support, &support_pose) {
        return Ok(Err(format!("{} does not rest stably where it settled", support.name)));
    }
    if footprint_gap(&shape, &rest, &support, &support_pose) < MIN_GAP {
        return Ok(Err("the target and the support are too close".into()));
    }
    let context = &options.grasp.context;
    let render_seed = seed::derive(options.seed, "plan-suite/render", index as u64 * 100 + attempt as u64);

    let (target_grasp, start_grasp, target_pose, support_pose, why) = match kind {
        ProblemKind::InHand => {
            let (held, scene) = held_grasps(&shape, &rest, &support, &support_pose, render_seed, options)?;
            let Some(&target) = held.first() else {
                return Ok(Err(format!("no grasp of {} holds at its rest", shape.name)));
            };
            let Some(&start) = held
                .iter()
                .skip(1)
                .find(|g| (g.center() - target.center()).norm() >= options.min_grasp_separation)
            else {
                return Ok(Err(format!(
                    "no second grasp of {} holds {:.0} mm from the first",
                    shape.name,
                    options.min_grasp_separation * 1e3
                )));
            };
            let lift = rng.random_range(0.10..0.16);
            let in_hand = Pose::translation(0.0, 0.0, lift) * rest;
            if let Err(r) = check_grasp(&start, &in_hand, &scene, context, None) {
                return Ok(Err(format!("the start grasp is not reachable in the air: {r}")));
            }
            let why = format!(
                "held {:.0} cm up by another grasp, its contacts {:.0} mm from the target grasp's",
                lift * 100.0,
                (start.center() - target.center()).norm() * 1e3
            );
            (target, Some(start), in_hand, support_pose, why)
        }
        ProblemKind::Blocked => {
            let (held, _) = held_grasps(&shape, &rest, &support, &support_pose, render_seed, options)?;
            let mut found = None;
            'grasps: for g in held.iter().take(3) {
                for finger in [g.p, g.q] {
                    if let Some(b) = block(
                        &shape,
                        &rest,
                        &support,
                        &finger,
                        g,
                        judge_settings,
                        &judge,
                        render_seed,
                        context,
                        options.goal_lift,
                    )? {
                        found = Some((*g, b));
                        break 'grasps;
                    }
                }
            }
            let Some((target, (blocking_pose, gap, refusal))) = found else {
                return Ok(Err(format!(
                    "the {} blocks none of the {} held grasps of {} from beside it",
                    support.name,
                    held.len(),
                    shape.name
                )));
            };
            let why = format!(
                "the {} stands {:.0} mm beside it and the target grasp is refused ({}: {refusal})",
                support_category,
                gap * 1e3,
                rejection_name(&refusal)
            );
            (target, None, rest, blocking_pose, why)
        }
        ProblemKind::TurnOver => {
            // Refused on the table alone, so refused whatever else stands around.
            let start_scene = CollisionScene::default();
            let up_at_rest = rest.rotation.inverse() * Vector3::z();
            // The nearest other rest first: the smallest turn of at least `min_turn_deg`.
            let mut rests = Vec::new();
            for _ in 0..options.rests_tried {
                let goal = settle_on_table(&shape, judge_settings, &uniform_rotation(rng), x, y, SETTLE_S)?;
                let turn = (goal.rotation.inverse() * Vector3::z()).angle(&up_at_rest).to_degrees();
                if turn >= options.min_turn_deg && resting_stable(&judge, &shape, &goal) {
                    rests.push((turn, goal));
                }
            }
            rests.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut found = None;
            let mut last = format!("no rest of {} turned {:.0}° or more", shape.name, options.min_turn_deg);
            for (r, (turn, goal)) in rests.into_iter().enumerate() {
                let (held, _) = held_grasps(
                    &shape,
                    &goal,
                    &support,
                    &support_pose,
                    render_seed + 1 + r as u64,
                    options,
                )?;
                // The target grasp must be refused where the target starts.
                let refused = held.iter().find_map(|g| {
                    check_goal_grasp(g, &rest, &start_scene, context, options.goal_lift)
                        .err()
                        .map(|why| (*g, why))
                });
                match refused {
                    Some((g, why)) => {
                        found = Some((g, goal, why));
                        break;
                    }
                    None => {
                        last = format!(
                            "{} grasps hold at a rest turned {turn:.0}°, all valid at the start too",
                            held.len()
                        )
                    }
                }
            }
            let Some((target, goal, refusal)) = found else {
                return Ok(Err(last));
            };
            let turn = (goal.rotation.inverse() * Vector3::z()).angle(&up_at_rest).to_degrees();
            let why = format!(
                "the target grasp belongs to a rest turned {turn:.0}°; at the start it is refused ({}: {refusal})",
                rejection_name(&refusal)
            );
            (target, None, rest, support_pose, why)
        }
    };
    let name = format!("{index:02}-{}-{}", category, kind.name());
    let objects = [
        (category, options.split, instance, target_pose),
        (support_category, options.split, support_instance, support_pose),
    ];
    let problem = SuiteProblem {
        index,
        name: name.clone(),
        kind,
        target: category,
        support: support_category,
        attempt,
        why_not_direct: why.clone(),
        scene_toml: scene_toml(&name, options.seed, &why, &objects),
        task_toml: task_toml(&name, category, &target_grasp, start_grasp.as_ref()),
    };
    // A support that blocks the grasp by millimetres on this rendering may not on the one the
    // planner gets (the scene's cameras, another noise seed): the premise is checked there too.
    if kind == ProblemKind::Blocked && starts_solved(&problem, options)? {
        return Ok(Err(format!(
            "the {} blocks the target grasp on the suite's rendering but not on the planner's",
            support.name
        )));
    }
    Ok(Ok(problem))
}

/// The seed from which `regrasp eval plan` renders problem `index` of the suite of `seed` and
/// seeds its searches.
pub fn problem_seed(seed: u64, index: usize) -> u64 {
    seed::derive(seed, "eval-plan/problem", index as u64)
}

/// Whether the planner, given `problem` as `regrasp eval plan` gives it (the scene file read
/// back, observed with [`problem_seed`]), finds its target grasp valid at the start: its own
/// goal test, within its goal tolerance.
pub fn starts_solved(problem: &SuiteProblem, options: &SuiteOptions) -> Result<bool, SuiteError> {
    let view = |source: Box<dyn std::error::Error + Send + Sync>| SuiteError::PlannerView {
        problem: problem.name.clone(),
        source,
    };
    let scene = Scene::parse(&problem.scene_toml, Path::new("suite/scene.toml")).map_err(|e| view(Box::new(e)))?;
    let task = parse_task(&problem.task_toml, Path::new("suite/task.toml")).map_err(|e| view(Box::new(e)))?;
    let observation =
        observe_scene(&scene, problem_seed(options.seed, problem.index)).map_err(|e| view(Box::new(e)))?;
    let context = &options.grasp.context;
    let planning = Problem::new(&observation, &task, context.max_width()).map_err(|e| view(Box::new(e)))?;
    let settings = PlannerSettings {
        goal_lift: options.goal_lift,
        ..PlannerSettings::default()
    };
    let planner = Planner::new(planning, settings, &NoPlacements, context).map_err(|e| view(Box::new(e)))?;
    let start = planner.start();
    Ok(planner.goal(&start).map_err(|e| view(Box::new(e)))?.is_ok())
}

/// The support set down beside the target (at `rest`) on the side of `finger` (object frame),
/// as close as leaves a gap of [`BLOCK_GAP`] between their footprints, where it settles; `Some`
/// (its pose, the gap, why `grasp` is refused there) when it stands stably and refuses `grasp`.
#[allow(clippy::too_many_arguments)]
fn block(
    shape: &Shape,
    rest: &Pose,
    support: &Shape,
    finger: &nalgebra::Point3<f64>,
    grasp: &Grasp,
    judge_settings: &JudgeSettings,
    judge: &StabilityJudge,
    render_seed: u64,
    context: &GraspContext,
    goal_lift: f64,
) -> Result<Option<(Pose, f64, crate::grasp::GraspRejection)>, SuiteError> {
    let centre = rest * shape.aabb().center();
    let finger = rest * finger;
    let mut direction = Vector3::new(finger.x - centre.x, finger.y - centre.y, 0.0);
    if direction.norm() < 1e-6 {
        direction = rest.rotation * (grasp.q - grasp.p);
        direction.z = 0.0;
    }
    let Some(direction) = direction.try_normalize(1e-9) else {
        return Ok(None);
    };
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), direction.y.atan2(direction.x));
    // Walk outwards until the footprints are apart by the gap.
    let mut placed = None;
    for step in 0..60 {
        let r = 0.02 + 0.005 * step as f64;
        let at = centre + direction * r;
        let trial = support.pose_with_lowest_point_at(&yaw, at.x, at.y, 0.0);
        if footprint_gap(shape, rest, support, &trial) >= BLOCK_GAP {
            placed = Some(at);
            break;
        }
    }
    let Some(at) = placed else { return Ok(None) };
    let pose = settle_on_table(support, judge_settings, &yaw, at.x, at.y, SETTLE_S)?;
    let gap = footprint_gap(shape, rest, support, &pose);
    if gap < 0.002 || !resting_stable(judge, support, &pose) {
        return Ok(None);
    }
    let clouds = render_pair(shape, rest, support, &pose, render_seed + 7)?;
    let scene = scene_with(clouds.get(1), &support.name);
    Ok(check_goal_grasp(grasp, rest, &scene, context, goal_lift)
        .err()
        .map(|why| (pose, gap, why)))
}

/// A uniformly drawn instance of `category` in `split`, built.
fn draw_instance(category: Category, split: Split, rng: &mut seed::Rng) -> Result<(usize, Shape), SuiteError> {
    let count = crate::shapes::instance_count(category, split).max(1);
    let index = rng.random_range(0..count);
    let shape = crate::shapes::build(category, split, index).map_err(|source| GraspEvalError::Shape {
        category,
        index,
        source,
    })?;
    Ok((index, shape))
}

fn yaw(rng: &mut seed::Rng) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(
        &Vector3::z_axis(),
        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    )
}

/// A rotation uniform on SO(3) (a normalised Gaussian quaternion).
fn uniform_rotation(rng: &mut seed::Rng) -> UnitQuaternion<f64> {
    let v: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(rng));
    let q = Vector4::from(v);
    if q.norm() < 1e-9 {
        return UnitQuaternion::identity();
    }
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(q))
}

fn resting_stable(judge: &StabilityJudge, shape: &Shape, pose: &Pose) -> bool {
    judge
        .judge(None, shape, pose, &Trial::nominal())
        .is_ok_and(|v| v.stable)
}

/// The smallest gap between the two objects' footprints (world xy boxes), m; negative when they
/// overlap.
fn footprint_gap(a: &Shape, a_pose: &Pose, b: &Shape, b_pose: &Pose) -> f64 {
    let extent = |s: &Shape, p: &Pose| {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for v in &s.mesh.vertices {
            let w = p * v;
            for i in 0..2 {
                lo[i] = lo[i].min(w[i]);
                hi[i] = hi[i].max(w[i]);
            }
        }
        (lo, hi)
    };
    let ((alo, ahi), (blo, bhi)) = (extent(a, a_pose), extent(b, b_pose));
    let gap = |i: usize| (blo[i] - ahi[i]).max(alo[i] - bhi[i]);
    gap(0).max(gap(1))
}

/// The target's and the support's rendered clouds from three cameras around the target.
fn render_pair(
    shape: &Shape,
    pose: &Pose,
    support: &Shape,
    support_pose: &Pose,
    render_seed: u64,
) -> Result<Vec<PointCloud>, SuiteError> {
    let camera_err = |source| GraspEvalError::Camera {
        name: shape.name.clone(),
        source,
    };
    let scene = RenderScene::new(
        &[(shape, *pose), (support, *support_pose)],
        Table::Plane { height: 0.0 },
    )
    .map_err(camera_err)?;
    let center = pose * shape.aabb().center();
    let cameras = cameras_around(&center, GraspEvalOptions::default().camera_distance, render_seed);
    let mut rng = seed::rng(render_seed, "plan-suite/render", 0);
    Ok(DepthCamera::d435().render_object_clouds(&scene, &cameras, &mut rng))
}

fn scene_with(support_cloud: Option<&PointCloud>, id: &str) -> CollisionScene {
    let settings = ObstacleSettings {
        support_plane_z: Some(0.0),
        ..ObstacleSettings::default()
    };
    let obstacles = support_cloud
        .and_then(|c| Obstacle::from_cloud(id.to_string(), c, &settings).ok())
        .into_iter()
        .collect();
    CollisionScene {
        obstacles,
        ..CollisionScene::default()
    }
}

/// The grasps synthesised on the target's rendered cloud at `pose` that hold when executed in
/// physics on its true mesh, best first (object frame), and the collision scene they were
/// checked against.
fn held_grasps(
    shape: &Shape,
    pose: &Pose,
    support: &Shape,
    support_pose: &Pose,
    render_seed: u64,
    options: &SuiteOptions,
) -> Result<(Vec<Grasp>, CollisionScene), SuiteError> {
    let clouds = render_pair(shape, pose, support, support_pose, render_seed)?;
    let scene = scene_with(clouds.get(1), &support.name);
    let Some(cloud) = clouds.first() else {
        return Ok((Vec::new(), scene));
    };
    let context: &GraspContext = &options.grasp.context;
    let Ok(synthesis) = synthesize(cloud, pose, context, &scene, None, options.grasps_tried) else {
        return Ok((Vec::new(), scene));
    };
    let body = ObjectBody::new(shape)?;
    let mut rng = seed::rng(render_seed, "plan-suite/robust", 0);
    let held = synthesis
        .grasps
        .into_iter()
        .filter(|g| {
            // Held as planned and executed slightly off: a task grasp that only holds when
            // executed to the millimetre is not a task a cell can be given.
            let offsets = [Pose::identity(), small_offset(&mut rng), small_offset(&mut rng)];
            offsets
                .iter()
                .all(|d| simulate_grasp(&body, pose, &g.transformed(d), &options.grasp).held)
        })
        .collect();
    Ok((held, scene))
}

/// An execution error of a task grasp: [`ROBUST_OFFSET_M`] along a random direction and
/// [`ROBUST_OFFSET_DEG`] about a random axis, object frame.
fn small_offset(rng: &mut seed::Rng) -> Pose {
    let direction = |rng: &mut seed::Rng| {
        let v = Vector3::new(
            StandardNormal.sample(rng),
            StandardNormal.sample(rng),
            StandardNormal.sample(rng),
        );
        nalgebra::Unit::try_new(v, 1e-9).unwrap_or(Vector3::x_axis())
    };
    let t = direction(rng).into_inner() * ROBUST_OFFSET_M;
    let r = UnitQuaternion::from_axis_angle(&direction(rng), ROBUST_OFFSET_DEG.to_radians());
    Pose::from_parts(t.into(), r)
}

fn pose_toml(p: &Pose) -> String {
    let m = p.to_homogeneous();
    let values: Vec<String> = (0..4)
        .flat_map(|r| (0..4).map(move |c| (r, c)))
        .map(|(r, c)| format!("{}", m[(r, c)]))
        .collect();
    format!("{{ matrix = [{}] }}", values.join(", "))
}

fn scene_toml(name: &str, seed: u64, why: &str, objects: &[(Category, Split, usize, Pose)]) -> String {
    let mut s = format!(
        "# regrasp benchmark problem {name} (regrasp eval plan, suite seed {seed}).\n# {why}.\n# Poses: world frame, m; the table is the plane z = 0.\n"
    );
    for (category, split, index, pose) in objects {
        let _ = write!(
            s,
            "\n[[objects]]\nid = \"{category}\"\ncategory = \"{category}\"\nsplit = \"{split}\"\nindex = {index}\npose = {}\n",
            pose_toml(pose)
        );
    }
    for (camera, position, look_at) in CAMERAS {
        let _ = write!(
            s,
            "\n[[cameras]]\nname = \"{camera}\"\nposition = {position:?}\nlook_at = {look_at:?}\n"
        );
    }
    s
}

fn grasp_toml(table: &str, g: &Grasp) -> String {
    let v = |x: [f64; 3]| format!("[{}, {}, {}]", x[0], x[1], x[2]);
    format!(
        "\n[{table}]\np = {}\nq = {}\napproach = {}\ndepth = {}\n",
        v(g.p.coords.into()),
        v(g.q.coords.into()),
        v(g.approach.into()),
        g.depth
    )
}

fn task_toml(name: &str, target: Category, target_grasp: &Grasp, start: Option<&Grasp>) -> String {
    let mut s = format!(
        "# regrasp benchmark problem {name}: grasps in the {target}'s frame, m; both held in physics.\ntarget = \"{target}\"\n"
    );
    s += &grasp_toml("target_grasp", target_grasp);
    if let Some(g) = start {
        s += &grasp_toml("start_grasp", g);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::Start;

    /// A seed for which every kind can be built for the train box (not every seed can: with
    /// seed 7 no held grasp of a box turned 90° was refused upright in 12 attempts once the
    /// pads closed along the normals' mean).
    fn options() -> SuiteOptions {
        SuiteOptions {
            seed: 8,
            split: Split::Train,
            categories: vec![Category::Box, Category::Spoon],
            ..SuiteOptions::default()
        }
    }

    /// `scene_toml` with its second object (the support) moved `dx` along the world x.
    fn support_moved(scene_toml: &str, dx: f64) -> String {
        let key = "pose = { matrix = [";
        let start = scene_toml.match_indices(key).nth(1).expect("a second object").0 + key.len();
        let end = start + scene_toml[start..].find(']').expect("a matrix");
        let mut m: Vec<f64> = scene_toml[start..end]
            .split(',')
            .map(|v| v.trim().parse().expect("a number"))
            .collect();
        m[3] += dx;
        let matrix = m.iter().map(f64::to_string).collect::<Vec<_>>().join(", ");
        format!("{}{matrix}{}", &scene_toml[..start], &scene_toml[end..])
    }

    #[test]
    fn slots_alternate_kinds_and_cycle_categories() {
        let o = options();
        assert_eq!(problem_slot(0, &o), (ProblemKind::InHand, Category::Box));
        assert_eq!(problem_slot(1, &o), (ProblemKind::Blocked, Category::Box));
        assert_eq!(problem_slot(2, &o), (ProblemKind::TurnOver, Category::Box));
        assert_eq!(problem_slot(3, &o), (ProblemKind::InHand, Category::Spoon));
        assert_eq!(problem_slot(7, &o), (ProblemKind::Blocked, Category::Box));
    }

    /// A generated problem is a scene and a task `regrasp plan` accepts, deterministic for its
    /// seed, and its target grasp is not available at the start.
    #[test]
    fn problems_parse_are_deterministic_and_not_direct() {
        let o = options();
        for index in [0, 1, 2] {
            let p = generate_problem(index, &o).unwrap_or_else(|e| panic!("{e}"));
            let again = generate_problem(index, &o).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(p.scene_toml, again.scene_toml);
            assert_eq!(p.task_toml, again.task_toml);
            let scene = Scene::parse(&p.scene_toml, Path::new("suite/scene.toml")).unwrap_or_else(|e| panic!("{e}"));
            let task = parse_task(&p.task_toml, Path::new("suite/task.toml")).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(scene.objects.len(), 2);
            assert_eq!(task.target, "box");
            // Every kind is built for the box, none falls back to in-hand.
            assert_eq!(p.kind, problem_slot(index, &o).0, "{}: {}", p.name, p.why_not_direct);
            let shapes = scene.build_shapes().unwrap_or_else(|e| panic!("{e}"));
            let start = scene.objects[0].object_in_world;
            match p.kind {
                ProblemKind::InHand => {
                    let Start::InHand { grasp } = task.start else {
                        panic!("an in-hand task")
                    };
                    assert!((grasp.center() - task.target_grasp.center()).norm() >= o.min_grasp_separation);
                    // Held in the air, not resting.
                    let lowest = shapes[0]
                        .mesh
                        .vertices
                        .iter()
                        .map(|v| (start * v).z)
                        .fold(f64::INFINITY, f64::min);
                    assert!(lowest > 0.05, "lowest point {lowest}");
                }
                ProblemKind::Blocked => {
                    assert!(matches!(task.start, Start::Resting));
                    let context = &o.grasp.context;
                    let bare = check_grasp(&task.target_grasp, &start, &CollisionScene::default(), context, None);
                    assert!(bare.is_ok(), "{}: refused on the bare table: {bare:?}", p.name);
                    let support = scene.objects[1].object_in_world;
                    let clouds = render_pair(&shapes[0], &start, &shapes[1], &support, 99).unwrap();
                    let blocked = check_goal_grasp(
                        &task.target_grasp,
                        &start,
                        &scene_with(clouds.get(1), "support"),
                        context,
                        o.goal_lift,
                    );
                    assert!(
                        blocked.is_err(),
                        "{}: the support does not block the target grasp (raised up to the goal tolerance)",
                        p.name
                    );
                    // Nor does the planner find it solved, on the very clouds it will get; with
                    // the support moved 30 cm aside, it does.
                    assert!(!starts_solved(&p, &o).unwrap(), "{}: solved at the start", p.name);
                    let aside = SuiteProblem {
                        scene_toml: support_moved(&p.scene_toml, 0.3),
                        ..p.clone()
                    };
                    assert!(
                        starts_solved(&aside, &o).unwrap(),
                        "{}: the support aside still blocks",
                        p.name
                    );
                }
                ProblemKind::TurnOver => {
                    assert!(matches!(task.start, Start::Resting));
                    // Refused raised up to the goal tolerance too: the planner's goal test
                    // must not find the problem solved at the start.
                    let refused = check_goal_grasp(
                        &task.target_grasp,
                        &start,
                        &CollisionScene::default(),
                        &o.grasp.context,
                        o.goal_lift,
                    );
                    assert!(refused.is_err(), "{}: the target grasp is valid at the start", p.name);
                }
            }
        }
    }

    #[test]
    fn bad_options_are_named() {
        let o = SuiteOptions {
            attempts: 0,
            ..options()
        };
        let e = generate_problem(0, &o).unwrap_err().to_string();
        assert!(e.contains("attempts"), "{e}");
    }
}
