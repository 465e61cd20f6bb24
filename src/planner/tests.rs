//! Planner tests on boxes, with a placer that puts a box face-down on a support: what any
//! stable-placement predictor should propose for a box, without the networks' cost.

use super::graph::Support;
use super::*;
use crate::geometry::{Frame, PointCloud, Pose};
use crate::grasp::antipodal::tests::box_cloud;
use crate::grasp::{Grasp, GraspContext, check_grasp};
use crate::placement::{NoPlacements, PlacementError, PlacementQuery, Placer, ScoredPlacement};
use crate::robot::obstacles::CollisionScene;
use crate::seed::Rng;
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};

/// Places the object with each of its six box faces down (four yaws each) on the support's top,
/// centred over the support's points; every placement scores 0.9.
struct FaceDownPlacer;

impl Placer for FaceDownPlacer {
    fn name(&self) -> &'static str {
        "face-down"
    }

    fn place(&self, query: &PlacementQuery, n: usize, _rng: &mut Rng) -> Result<Vec<ScoredPlacement>, PlacementError> {
        let centroid = |c: &PointCloud| {
            c.points
                .iter()
                .fold(Vector3::zeros(), |s, p| s + p.coords.cast::<f64>())
                / c.len() as f64
        };
        let (o, s) = (centroid(&query.object), centroid(&query.support));
        let top = query
            .support
            .points
            .iter()
            .map(|p| p.z as f64)
            .fold(f64::NEG_INFINITY, f64::max);
        let tilts = [
            UnitQuaternion::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2),
        ];
        let mut out = Vec::new();
        for tilt in tilts {
            for yaw in 0..4 {
                let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw as f64 * std::f64::consts::FRAC_PI_2)
                    * tilt;
                let lowest = query
                    .object
                    .points
                    .iter()
                    .map(|p| (r * (p.coords.cast::<f64>() - o)).z)
                    .fold(f64::INFINITY, f64::min);
                // Rotate about the object's centroid, then bring it over the support, resting on top.
                let t = Translation3::from(Vector3::new(s.x, s.y, top - lowest + 0.001)) * r * Translation3::from(-o);
                out.push(ScoredPlacement {
                    placement: Pose::from_parts(t.translation, t.rotation),
                    score: 0.9,
                });
            }
        }
        out.truncate(n);
        Ok(out)
    }
}

/// A 4 × 6 × 10 cm box (half extents 2, 3, 5 cm) held in the hand 15 cm above the table with a
/// top-down pinch across its x.
fn held_box() -> (Observation, Grasp) {
    let pose = Pose::translation(0.0, 0.1, 0.15);
    let cloud = box_cloud([0.02, 0.03, 0.05], 0.005).transformed(&pose, Frame::world());
    let observation = Observation {
        table_height: 0.0,
        objects: vec![ObservedObject {
            id: "box".into(),
            cloud,
            pose_estimate: pose,
        }],
    };
    let g0 = Grasp {
        p: Point3::new(-0.02, 0.0, 0.0),
        q: Point3::new(0.02, 0.0, 0.0),
        approach: -Vector3::z(),
        depth: 0.0,
        quality: 1.0,
    };
    (observation, g0)
}

/// A top-down pinch across the box's y near its top (object frame).
fn top_pinch() -> Grasp {
    Grasp {
        p: Point3::new(0.0, -0.03, 0.03),
        q: Point3::new(0.0, 0.03, 0.03),
        approach: -Vector3::z(),
        depth: 0.0,
        quality: 1.0,
    }
}

/// The held box of [`held_box`] and a task whose target grasp approaches along the box's +z:
/// from below while it stands as observed.
fn held_box_to_grasp_from_below() -> (Observation, Task) {
    let (observation, g0) = held_box();
    let from_below = Grasp {
        approach: Vector3::z(),
        ..top_pinch()
    };
    let task = Task {
        target: "box".into(),
        target_grasp: from_below,
        start: Start::InHand { grasp: g0 },
    };
    (observation, task)
}

fn settings() -> PlannerSettings {
    PlannerSettings {
        proposals: 24,
        placements_per_support: 24,
        ..PlannerSettings::default()
    }
}

#[test]
fn a_box_held_from_above_is_put_down_once_and_regrasped() {
    let (observation, g0) = held_box();
    let task = Task {
        target: "box".into(),
        target_grasp: top_pinch(),
        start: Start::InHand { grasp: g0 },
    };
    let context = GraspContext::default_2f85();
    let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
    let planner = Planner::new(problem, settings(), &FaceDownPlacer, &context).unwrap();
    let (plan, stats) = plan::plan(&planner, SearchKind::BestFirst).unwrap();
    let plan = plan.unwrap_or_else(|e| panic!("{e}; {stats:?}"));
    // In the hand the target grasp is never a goal: one placement is needed, and one suffices.
    assert_eq!(plan.steps.len(), 1, "{plan:#?}");
    let step = &plan.steps[0];
    assert_eq!(step.grasp, g0, "the first place keeps the start grasp");
    assert!(step.pick_joints.is_none());
    assert_eq!(step.support, "table");
    // The placement rests on the table and the target grasp is valid there, checked afresh.
    assert!((step.to.translation.z - 0.0).abs() < 0.06, "{:?}", step.to);
    let reached = check_grasp(&top_pinch(), &step.to, &CollisionScene::default(), &context, None).unwrap();
    assert_eq!(reached.grasp_joints, plan.final_joints);
    // Deterministic: the same problem gives the same plan.
    let planner = Planner::new(
        Problem::new(&observation, &task, context.max_width()).unwrap(),
        settings(),
        &FaceDownPlacer,
        &context,
    )
    .unwrap();
    let (again, _) = plan::plan(&planner, SearchKind::BestFirst).unwrap();
    assert_eq!(again.unwrap(), plan);
    // The JSON names every step's joints.
    let json = plan.to_json(&stats);
    assert_eq!(json["steps"][0]["object"], "box");
    assert_eq!(json["steps"][0]["place_joints"].as_array().map(Vec::len), Some(6));
}

#[test]
fn a_grasp_from_below_needs_the_box_turned_over_and_a_step_limit_says_why_not() {
    let (observation, task) = held_box_to_grasp_from_below();
    let from_below = task.target_grasp;
    let context = GraspContext::default_2f85();
    let limited = PlannerSettings {
        max_steps: 1,
        ..settings()
    };
    let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
    let planner = Planner::new(problem, limited, &FaceDownPlacer, &context).unwrap();
    let (plan, stats) = plan::plan(&planner, SearchKind::BestFirst).unwrap();
    // With G0 the box can only be set down upright (G0 would come from below otherwise), and
    // upright the target grasp comes from below: no one-step plan.
    match plan {
        Err(NoPlan::TargetGraspUnreachable { goal_tests, .. }) => assert!(goal_tests >= 1, "{stats:?}"),
        other => panic!("expected an unreachable target grasp, got {other:?}"),
    }
    assert!(stats.counters.edges_valid >= 1);

    // Without the limit: set it down upright with G0, lay it on its side with a grasp from
    // above-aside, then turn it upside down the same way. Each step can turn it by a quarter at
    // most (the approach must come from above at both ends), so three steps are the fewest.
    let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
    let planner = Planner::new(problem, settings(), &FaceDownPlacer, &context).unwrap();
    let (plan, stats) = plan::plan(&planner, SearchKind::BestFirst).unwrap();
    let plan = plan.unwrap_or_else(|e| panic!("{e}; {stats:?}"));
    assert_eq!(plan.steps.len(), 3, "{plan:#?}");
    let table = CollisionScene::default();
    for (i, step) in plan.steps.iter().enumerate() {
        if i > 0 {
            assert!(
                check_grasp(&step.grasp, &step.from, &table, &context, None).is_ok(),
                "step {i} pick"
            );
        }
        assert!(
            check_grasp(&step.grasp, &step.to, &table, &context, None).is_ok(),
            "step {i} place"
        );
        assert_eq!(step.arrangement, vec![step.to]);
    }
    let last = plan.steps[2].to;
    assert!(
        (last.rotation * Vector3::z()).z < -0.99,
        "upside down at the end: {last:?}"
    );
    // Valid there within the goal tolerance (the TCP at most 4 mm higher).
    assert!((0..=4).any(|mm| {
        let raised = Pose::translation(0.0, 0.0, mm as f64 * 0.001) * last;
        check_grasp(&from_below, &raised, &table, &context, None).is_ok()
    }));
    // Depth-first also finds a plan, never a shorter one.
    let (dfs, _) = plan::plan(&planner, SearchKind::DepthFirst).unwrap();
    assert!(dfs.unwrap().steps.len() >= 3);
}

/// Places the object as it was observed, only moved over the support (the face up that it
/// sees up, as the proposal network does), and scores any placement 0.9: a learned placer
/// without the network's cost.
struct UprightPlacer;

impl Placer for UprightPlacer {
    fn name(&self) -> &'static str {
        "upright"
    }

    fn place(&self, query: &PlacementQuery, n: usize, rng: &mut Rng) -> Result<Vec<ScoredPlacement>, PlacementError> {
        let upright = FaceDownPlacer.place(query, 4, rng)?;
        Ok(upright.into_iter().take(n).collect())
    }

    fn score(&self, _query: &PlacementQuery, placements: &[Pose]) -> Option<Result<Vec<f64>, PlacementError>> {
        Some(Ok(vec![0.9; placements.len()]))
    }
}

/// The best-first plan of `task` with [`UprightPlacer`] and `settings`.
fn plan_upright(
    observation: &Observation,
    task: &Task,
    settings: PlannerSettings,
) -> (Result<plan::Plan, NoPlan>, search::SearchStats) {
    let context = GraspContext::default_2f85();
    let problem = Problem::new(observation, task, context.max_width()).unwrap();
    let planner = Planner::new(problem, settings, &UprightPlacer, &context).unwrap();
    plan::plan(&planner, SearchKind::BestFirst).unwrap()
}

#[test]
fn turned_rests_let_a_placer_that_keeps_the_face_up_turn_the_box_over() {
    let (observation, task) = held_box_to_grasp_from_below();
    let context = GraspContext::default_2f85();
    let plan_with = |turned: usize| {
        let settings = PlannerSettings {
            turned_rests_per_support: turned,
            ..settings()
        };
        plan_upright(&observation, &task, settings)
    };
    // Upright placements only: the box never turns, the grasp from below is never valid.
    let (plan, stats) = plan_with(0);
    assert!(
        matches!(plan, Err(NoPlan::TargetGraspUnreachable { .. })),
        "{plan:?}; {stats:?}"
    );
    assert_eq!(stats.counters.turned_rests_kept, 0);
    // With the hull's faces as candidates the box is turned a quarter at a time.
    let (plan, stats) = plan_with(PlannerSettings::default().turned_rests_per_support);
    let plan = plan.unwrap_or_else(|e| panic!("{e}; {stats:?}"));
    assert!(stats.counters.turned_rests_kept > 0);
    let table = CollisionScene::default();
    for (i, step) in plan.steps.iter().enumerate() {
        assert!(
            check_grasp(&step.grasp, &step.to, &table, &context, None).is_ok(),
            "step {i} place"
        );
        // A turned rest stands on the table (the box's lowest corner at z = 0).
        let lowest = box_cloud([0.02, 0.03, 0.05], 0.005)
            .points
            .iter()
            .map(|p| (step.to * p.cast::<f64>()).z)
            .fold(f64::INFINITY, f64::min);
        assert!(lowest.abs() < 0.004, "step {i} rests at {lowest} m");
    }
    let last = plan.steps.last().map(|s| s.to).unwrap();
    assert!(
        (last.rotation * Vector3::z()).z < -0.99,
        "upside down at the end: {last:?}"
    );
}

#[test]
fn grasps_chosen_for_the_turn_turn_the_box_over_when_the_list_has_none() {
    let (observation, task) = held_box_to_grasp_from_below();
    let context = GraspContext::default_2f85();
    // One approach per pair, the one nearest straight down where the box was observed: a
    // quarter turn leaves each of them horizontal.
    let plan_with = |turn_grasps: usize| {
        let settings = PlannerSettings {
            approaches_per_pair: 1,
            turn_grasps,
            ..settings()
        };
        plan_upright(&observation, &task, settings)
    };
    let (plan, stats) = plan_with(0);
    assert!(plan.is_err(), "{plan:?}; {stats:?}");
    assert_eq!(stats.counters.turn_edges, 0);
    let (plan, stats) = plan_with(PlannerSettings::default().turn_grasps);
    let plan = plan.unwrap_or_else(|e| panic!("{e}; {stats:?}"));
    assert!(stats.counters.turn_edges > 0, "{stats:?}");
    let table = CollisionScene::default();
    for (i, step) in plan.steps.iter().enumerate().skip(1) {
        for (end, pose) in [("pick", &step.from), ("place", &step.to)] {
            assert!(
                check_grasp(&step.grasp, pose, &table, &context, None).is_ok(),
                "step {i} {end}"
            );
        }
    }
    let last = plan.steps.last().map(|s| s.to).unwrap();
    assert!(
        (last.rotation * Vector3::z()).z < -0.99,
        "upside down at the end: {last:?}"
    );
}

#[test]
fn one_table_query_serves_every_patch() {
    let (observation, g0) = held_box();
    let task = Task {
        target: "box".into(),
        target_grasp: top_pinch(),
        start: Start::InHand { grasp: g0 },
    };
    let context = GraspContext::default_2f85();
    let placed = |share: bool| {
        let settings = PlannerSettings {
            share_table_queries: share,
            ..settings()
        };
        let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
        let planner = Planner::new(problem, settings, &FaceDownPlacer, &context).unwrap();
        let start = planner.start();
        let poses: Vec<Vec<Pose>> = (0..3)
            .map(|i| {
                let placements = planner.placements(&start, 0, Support::Table(i)).unwrap();
                placements.iter().map(|(id, _)| planner.pose(0, *id)).collect()
            })
            .collect();
        let queries = planner.counters.borrow().placement_queries;
        (poses, queries)
    };
    assert_eq!(placed(false).1, 3, "one query per patch");
    let (poses, queries) = placed(true);
    assert_eq!(queries, 1, "one query for the three patches");
    // Patch 2 (centred at y = −0.18) holds patch 0's placements turned half a turn about the
    // box's vertical (its centroid is its frame's origin, to the f32 cloud's precision) and
    // moved 18 cm.
    let half = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
    assert_eq!(poses[2].len(), poses[0].len());
    for (a, b) in poses[0].iter().zip(&poses[2]) {
        let shift = b.translation.vector - a.translation.vector;
        assert!((shift - Vector3::new(0.0, -0.18, 0.0)).norm() < 1e-6, "{shift}");
        assert!((half * a.rotation).angle_to(&b.rotation) < 1e-9);
    }
}

#[test]
fn a_box_resting_beside_another_can_be_planned_and_supports_are_offered() {
    // Two boxes on the table; the target rests, so other objects may move.
    let a = Pose::translation(0.0, 0.0, 0.05);
    let b = Pose::translation(0.0, -0.18, 0.05);
    let cloud = |pose: &Pose| box_cloud([0.02, 0.03, 0.05], 0.005).transformed(pose, Frame::world());
    let observation = Observation {
        table_height: 0.0,
        objects: vec![
            ObservedObject {
                id: "a".into(),
                cloud: cloud(&a),
                pose_estimate: a,
            },
            ObservedObject {
                id: "b".into(),
                cloud: cloud(&b),
                pose_estimate: b,
            },
        ],
    };
    let task = Task {
        target: "a".into(),
        target_grasp: top_pinch(),
        start: Start::Resting,
    };
    let context = GraspContext::default_2f85();
    let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
    let planner = Planner::new(problem, settings(), &FaceDownPlacer, &context).unwrap();
    let start = planner.start();
    assert_eq!(
        planner.supports_for(&start, 0),
        vec![
            Support::Table(0),
            Support::Table(1),
            Support::Table(2),
            Support::Object(1)
        ]
    );
    // The target grasp is valid where the box already stands: a plan of no steps.
    let (plan, _) = plan::plan(&planner, SearchKind::BestFirst).unwrap();
    assert!(plan.unwrap().steps.is_empty());
}

#[test]
fn bad_tasks_are_named_errors() {
    let (observation, g0) = held_box();
    let context = GraspContext::default_2f85();
    let task = |target: &str, target_grasp: Grasp| Task {
        target: target.into(),
        target_grasp,
        start: Start::InHand { grasp: g0 },
    };
    let err = Problem::new(&observation, &task("mug", top_pinch()), context.max_width()).unwrap_err();
    assert!(matches!(err, PlanError::UnknownObject { .. }), "{err}");
    assert!(
        err.to_string().contains("`mug`") && err.to_string().contains("box"),
        "{err}"
    );
    let wide = Grasp {
        p: Point3::new(-0.06, 0.0, 0.0),
        q: Point3::new(0.06, 0.0, 0.0),
        ..top_pinch()
    };
    let err = Problem::new(&observation, &task("box", wide), context.max_width()).unwrap_err();
    assert!(
        matches!(
            err,
            PlanError::BadGrasp {
                what: "target grasp",
                ..
            }
        ),
        "{err}"
    );
    let empty = Observation {
        table_height: 0.0,
        objects: Vec::new(),
    };
    assert!(matches!(
        Problem::new(&empty, &task("box", top_pinch()), context.max_width()),
        Err(PlanError::EmptyObservation)
    ));
    let mut sparse = observation.clone();
    sparse.objects[0].cloud.points.truncate(3);
    let err = Problem::new(&sparse, &task("box", top_pinch()), context.max_width()).unwrap_err();
    assert!(err.to_string().contains("3 points"), "{err}");
    let problem = Problem::new(&observation, &task("box", top_pinch()), context.max_width()).unwrap();
    let bad = PlannerSettings {
        threshold: 1.5,
        ..PlannerSettings::default()
    };
    assert!(matches!(
        Planner::new(problem, bad, &FaceDownPlacer, &context),
        Err(PlanError::BadSetting { field: "threshold", .. })
    ));
}

/// A bar 20 × 3 × 1.2 cm lying flat at the origin and a 10 × 10 × 9 cm block 18 cm beside it
/// along y; the task: pinch the bar across its width from below (its +z), which only a bar
/// turned well past a quarter allows.
fn bar_beside_a_block() -> (Observation, Task) {
    let bar = Pose::translation(0.0, 0.0, 0.006);
    let block = Pose::translation(0.0, 0.18, 0.045);
    let observation = Observation {
        table_height: 0.0,
        objects: vec![
            ObservedObject {
                id: "bar".into(),
                cloud: box_cloud([0.1, 0.015, 0.006], 0.004).transformed(&bar, Frame::world()),
                pose_estimate: bar,
            },
            ObservedObject {
                id: "block".into(),
                cloud: box_cloud([0.05, 0.05, 0.045], 0.005).transformed(&block, Frame::world()),
                pose_estimate: block,
            },
        ],
    };
    let from_below = Grasp {
        p: Point3::new(0.05, -0.015, 0.0),
        q: Point3::new(0.05, 0.015, 0.0),
        approach: Vector3::z(),
        depth: 0.0,
        quality: 1.0,
    };
    let task = Task {
        target: "bar".into(),
        target_grasp: from_below,
        start: Start::Resting,
    };
    (observation, task)
}

#[test]
fn a_bar_is_turned_over_by_leaning_it_on_a_block() {
    let (observation, task) = bar_beside_a_block();
    // The placer keeps the face up and no hull face is offered: only a lean turns the bar.
    let plan_with = |leans: usize, lean_trials: usize| {
        let settings = PlannerSettings {
            turned_rests_per_support: 0,
            leans_per_support: leans,
            lean_trials,
            ..settings()
        };
        plan_upright(&observation, &task, settings)
    };
    let (plan, stats) = plan_with(0, 0);
    assert!(plan.is_err(), "{plan:?}; {stats:?}");
    // A bar on a block's straight edge stays in physics too (on the planner's estimates).
    let (judged, stats) = plan_with(PlannerSettings::default().leans_per_support, 3);
    assert!(judged.is_ok(), "{judged:?}; {stats:?}");
    let (plan, stats) = plan_with(PlannerSettings::default().leans_per_support, 0);
    let plan = plan.unwrap_or_else(|e| panic!("{e}; {stats:?}"));
    assert!(
        stats.counters.leans_kept > 0 && stats.counters.turned_rests_kept == 0,
        "{stats:?}"
    );
    let leans: Vec<_> = plan.steps.iter().filter(|s| s.support == "block").collect();
    assert!(!leans.is_empty(), "{plan:?}");
    assert!(leans.iter().all(|s| s.leaning), "every step onto the block is a lean");
    let json = plan.to_json(&stats);
    assert!(json["steps"].as_array().unwrap().iter().any(|s| s["leaning"] == true));
    for step in leans {
        // Steep, its lower end on the table, its up direction turned by more than 60°.
        let long = step.to.rotation * Vector3::x();
        assert!(long.z.abs() > 0.9, "long axis {long:?}");
        let lowest = box_cloud([0.1, 0.015, 0.006], 0.004)
            .points
            .iter()
            .map(|p| (step.to * p.cast::<f64>()).z)
            .fold(f64::INFINITY, f64::min);
        assert!((0.0..0.004).contains(&lowest), "lower end at {lowest} m");
    }
    let last = plan.steps.last().map(|s| s.to).unwrap();
    assert!((last.rotation * Vector3::z()).z < 0.5, "turned at the end: {last:?}");
}

#[test]
fn a_lean_on_a_round_rim_that_physics_topples_is_not_offered_when_judged() {
    // The bar of `bar_beside_a_block` beside a cylinder of radius 4 cm, 9 cm tall, seen all
    // round: a narrow bar on a round rim turns about its foot and falls.
    let (mut observation, task) = bar_beside_a_block();
    let mut points = Vec::new();
    for i in 0..48 {
        let phi = std::f32::consts::TAU * i as f32 / 48.0;
        for k in 0..=18 {
            points.push(Point3::new(0.04 * phi.cos(), 0.18 + 0.04 * phi.sin(), 0.005 * k as f32));
        }
    }
    observation.objects[1].cloud = PointCloud::new(Frame::world(), points);
    observation.objects[1].pose_estimate = Pose::translation(0.0, 0.18, 0.0);
    let leans_kept = |lean_trials: usize| {
        let settings = PlannerSettings {
            turned_rests_per_support: 0,
            lean_trials,
            ..settings()
        };
        let context = GraspContext::default_2f85();
        let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
        let planner = Planner::new(problem, settings, &UprightPlacer, &context).unwrap();
        let placements = planner.placements(&planner.start(), 0, Support::Object(1)).unwrap();
        placements.iter().filter(|(id, _)| planner.is_lean(0, *id)).count()
    };
    let unjudged = leans_kept(0);
    let judged = leans_kept(3);
    assert!(unjudged > 0, "the statics keep leans on the rim");
    assert!(judged < unjudged, "physics keeps {judged} of {unjudged}");
}

/// [`FaceDownPlacer`]'s placements, each also tilted by 10° and by 30° about the world x axis
/// through the placed centroid; every one scores 0.9.
struct TiltingPlacer;

impl Placer for TiltingPlacer {
    fn name(&self) -> &'static str {
        "tilting"
    }

    fn place(&self, query: &PlacementQuery, n: usize, rng: &mut Rng) -> Result<Vec<ScoredPlacement>, PlacementError> {
        let n_points = query.object.len() as f64;
        let centroid = Point3::from(
            query
                .object
                .points
                .iter()
                .fold(Vector3::zeros(), |s, p| s + p.coords.cast::<f64>())
                / n_points,
        );
        let mut out = Vec::new();
        for s in FaceDownPlacer.place(query, usize::MAX, rng)? {
            let placed = s.placement * centroid;
            for deg in [0.0f64, 10.0, 30.0] {
                let tilt = Pose::from_parts(
                    Translation3::from(placed.coords),
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), deg.to_radians()),
                ) * Translation3::from(-placed.coords);
                out.push(ScoredPlacement {
                    placement: tilt * s.placement,
                    score: 0.9,
                });
            }
        }
        out.truncate(n);
        Ok(out)
    }
}

/// The 4 × 6 × 10 cm box of [`held_box`] standing on the table at `pose` (its centre, 5 cm up
/// for an upright box), seen all round; the task: the top pinch, the box resting at the start.
fn resting_box(pose: Pose) -> (Observation, Task) {
    let observation = Observation {
        table_height: 0.0,
        objects: vec![ObservedObject {
            id: "box".into(),
            cloud: box_cloud([0.02, 0.03, 0.05], 0.005).transformed(&pose, Frame::world()),
            pose_estimate: pose,
        }],
    };
    let task = Task {
        target: "box".into(),
        target_grasp: top_pinch(),
        start: Start::Resting,
    };
    (observation, task)
}

#[test]
fn depth_noise_below_the_table_does_not_raise_an_observed_rest() {
    // The resting box's cloud with a few points 3 mm under the table beside its foot, as depth
    // noise leaves them: its rest, offered on another patch, still stands on the table.
    let pose = Pose::translation(0.05, 0.0, 0.05);
    let (mut observation, task) = resting_box(pose);
    let cloud = &mut observation.objects[0].cloud;
    for k in 0..5 {
        cloud.points.push(Point3::new(0.03 + 0.004 * k as f32, 0.031, -0.003));
    }
    let context = GraspContext::default_2f85();
    let settings = PlannerSettings {
        turned_rests_per_support: 0,
        observed_rests: 1,
        ..PlannerSettings::default()
    };
    let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
    let planner = Planner::new(problem, settings, &NoPlacements, &context).unwrap();
    let start = planner.start();
    let offered = planner.placements(&start, 0, Support::Table(1)).unwrap();
    assert_eq!(offered.len(), 1);
    let placed = planner.pose(0, offered[0].0);
    let z = placed.translation.vector.z;
    assert!((z - 0.05).abs() < 5e-4, "the box's centre at {z} m, 0.05 m as observed");
}

#[test]
fn table_placements_that_put_no_resting_face_down_are_refused() {
    // A box resting on the table: its cloud's hull, completed down to the table, has six faces
    // to rest on; a placement tilted 30° off every one of them would roll or tip.
    let (observation, task) = resting_box(Pose::translation(0.0, 0.0, 0.05));
    let context = GraspContext::default_2f85();
    let kept = |max_rest_tilt_deg: f64| {
        let settings = PlannerSettings {
            proposals: 200,
            placements_per_support: 200,
            turned_rests_per_support: 0,
            observed_rests: 0,
            max_rest_tilt_deg,
            ..PlannerSettings::default()
        };
        let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
        let planner = Planner::new(problem, settings, &TiltingPlacer, &context).unwrap();
        let start = planner.start();
        let poses: Vec<Pose> = planner
            .placements(&start, 0, Support::Table(0))
            .unwrap()
            .iter()
            .map(|(id, _)| planner.pose(0, *id))
            .collect();
        let refused = planner.counters.borrow().placements_off_rest;
        (poses, refused)
    };
    // The placer proposes the 24 face-down poses, each also tilted 10° and 30°.
    let (all, refused) = kept(0.0);
    assert_eq!((all.len(), refused), (72, 0), "no check: every placement is kept");
    let (poses, refused) = kept(15.0);
    assert_eq!(
        (poses.len(), refused),
        (48, 24),
        "the 30° tilts are refused, the 10° kept"
    );
    for pose in &poses {
        // The box frame's axes are its faces' normals: one of them points within 15° of down.
        let down = pose.rotation.inverse() * -Vector3::z();
        let off = [Vector3::x(), Vector3::y(), Vector3::z()]
            .iter()
            .map(|a| a.dot(&down).abs().acos().to_degrees())
            .fold(f64::INFINITY, f64::min);
        assert!(off <= 15.0 + 1e-6, "a kept placement is {off:.1}° off every face");
    }
}

#[test]
fn an_object_seen_resting_is_offered_its_rest_elsewhere_on_the_table() {
    // A box standing on the table, yawed 30°; the placer proposes nothing.
    let pose = Pose::from_parts(
        Translation3::new(0.05, 0.0, 0.05),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians()),
    );
    let (observation, task) = resting_box(pose);
    let context = GraspContext::default_2f85();
    let offered = |observed_rests: usize| {
        let settings = PlannerSettings {
            turned_rests_per_support: 0,
            observed_rests,
            ..PlannerSettings::default()
        };
        let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
        let planner = Planner::new(problem, settings, &NoPlacements, &context).unwrap();
        let start = planner.start();
        planner
            .placements(&start, 0, Support::Table(1))
            .unwrap()
            .iter()
            .map(|(id, score)| (planner.pose(0, *id), *score))
            .collect::<Vec<_>>()
    };
    assert!(offered(0).is_empty(), "nothing proposed, nothing offered");
    let rests = offered(2);
    assert_eq!(rests.len(), 2);
    let [cx, cy] = PlannerSettings::default().table_regions[1];
    let mut yaws = Vec::new();
    for (placed, score) in &rests {
        assert_eq!(*score, 1.0);
        // Standing as it was seen (its up still up), on the table, over patch 1's centre.
        assert!((placed.rotation * Vector3::z()).angle(&Vector3::z()) < 1e-9);
        let t = placed.translation.vector;
        assert!((t.x - cx).abs() < 2e-3 && (t.y - cy).abs() < 2e-3, "{t}");
        assert!((t.z - 0.05).abs() < 2e-3, "{t}");
        yaws.push((placed.rotation * pose.rotation.inverse()).scaled_axis().z.to_degrees());
    }
    // Patch 1 starts a quarter turn on from the observed heading; the second is half a turn on.
    yaws.sort_by(f64::total_cmp);
    assert!(
        (yaws[0] + 90.0).abs() < 1e-6 && (yaws[1] - 90.0).abs() < 1e-6,
        "{yaws:?}"
    );
}

/// The box of [`held_box`] held at `pose`, its underside unseen (the cameras look down on the
/// hand), and a task that starts with it in the hand.
fn box_held_at(pose: Pose) -> (Observation, Task) {
    let mut cloud = box_cloud([0.02, 0.03, 0.05], 0.005);
    // The bottom face unseen; the sides are seen down to their lower edges.
    cloud
        .points
        .retain(|p| p.z > -0.049 || p.x.abs() > 0.019 || p.y.abs() > 0.029);
    let observation = Observation {
        table_height: 0.0,
        objects: vec![ObservedObject {
            id: "box".into(),
            cloud: cloud.transformed(&pose, Frame::world()),
            pose_estimate: pose,
        }],
    };
    let (_, g0) = held_box();
    let task = Task {
        target: "box".into(),
        target_grasp: top_pinch(),
        start: Start::InHand { grasp: g0 },
    };
    (observation, task)
}

#[test]
fn an_object_held_on_a_face_is_offered_lowered_as_held_when_the_placer_keeps_it_up_nowhere() {
    let context = GraspContext::default_2f85();
    let offered = |pose: Pose, placer: &dyn Placer| {
        let (observation, task) = box_held_at(pose);
        let settings = PlannerSettings {
            turned_rests_per_support: 0,
            ..PlannerSettings::default()
        };
        let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
        let planner = Planner::new(problem, settings, placer, &context).unwrap();
        let start = planner.start();
        let poses: Vec<Pose> = planner
            .placements(&start, 0, Support::Table(1))
            .unwrap()
            .iter()
            .map(|(id, _)| planner.pose(0, *id))
            .collect();
        let lowered = planner.counters.borrow().observed_rests_kept;
        (poses, lowered)
    };
    // The placer proposes nothing and scores nothing: only the hull says whether the object
    // held as observed would rest. Held upright 15 cm up: lowered as it is, at both headings,
    // onto patch 1.
    let held = Pose::translation(0.0, 0.1, 0.15);
    let (upright, lowered) = offered(held, &NoPlacements);
    assert_eq!((upright.len(), lowered), (2, 2));
    let [cx, cy] = PlannerSettings::default().table_regions[1];
    for placed in &upright {
        assert!((placed.rotation * Vector3::z()).angle(&Vector3::z()) < 1e-9);
        let t = placed.translation.vector;
        assert!((t.x - cx).abs() < 2e-3 && (t.y - cy).abs() < 2e-3, "{t}");
        // Its lowest seen points, the bottom edges, on the table: the centre 5 cm up.
        assert!((t.z - 0.05).abs() < 2e-3, "{t}");
    }
    // A placer that puts it down upright itself: its placements are used, not the guess.
    let (learned, lowered) = offered(held, &FaceDownPlacer);
    assert!(!learned.is_empty());
    assert_eq!(lowered, 0);
    // Held tilted 40° onto an edge: no face of its hull is down, so nothing is offered.
    let tilted = Pose::from_parts(
        Translation3::new(0.0, 0.1, 0.15),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 40f64.to_radians()),
    );
    assert_eq!(offered(tilted, &NoPlacements), (Vec::new(), 0));
}

/// A target grasp whose fingertips reach 0.3 mm below the table limit (a pose estimate a hair
/// low) is raised by what it lacks, not by the goal tolerance's whole millimetre: a pinch of a
/// thin handle that rises further slips out.
#[test]
fn a_target_grasp_a_hair_too_low_is_raised_by_what_it_lacks_and_no_more() {
    let context = GraspContext::default_2f85();
    let scene = CollisionScene::default();
    // The box of `held_box` standing on the table.
    let pose = Pose::translation(0.0, 0.1, 0.05);
    let pinch_at = |z: f64| Grasp {
        p: Point3::new(0.0, -0.03, z),
        q: Point3::new(0.0, 0.03, z),
        ..top_pinch()
    };
    let deficit = |g: &Grasp| {
        let tcp = g.tcp_in_world(&pose).expect("a proper grasp");
        context
            .collision
            .gripper_table_deficit(&tcp, context.pregrasp_opening(g.width()), &scene)
    };
    let low = pinch_at(-0.0495);
    let reach = deficit(&low);
    assert!(reach > 0.001, "the low pinch reaches {reach} m below the limit");
    let grasp = pinch_at(-0.0495 + reach - 0.0003);
    assert!((deficit(&grasp) - 0.0003).abs() < 1e-6);
    assert!(check_grasp(&grasp, &pose, &scene, &context, None).is_err());

    let lift = PlannerSettings::default().goal_lift;
    let raises = graph::goal_raises(&grasp, &pose, &scene, &context, lift);
    let heights: Vec<f64> = raises.iter().map(|p| p.translation.z - pose.translation.z).collect();
    assert!((heights[1] - 0.0003).abs() < 1e-5, "raises {heights:?}");
    assert!(heights.windows(2).all(|w| w[0] < w[1]) && heights.last().is_some_and(|&h| h <= lift + 1e-9));
    let reached = graph::check_goal_grasp(&grasp, &pose, &scene, &context, lift).expect("valid once raised");
    let unraised = grasp.tcp_in_world(&pose).expect("a proper grasp");
    let rise = reached.tcp_in_world.translation.z - unraised.translation.z;
    assert!((rise - 0.0003).abs() < 1e-5, "raised {rise} m");
}

/// The hand lets go of an object put down in the rest it was seen in 1 mm above it (that
/// height is the table's), and of any other placement 5 mm above (predicted heights are a
/// few millimetres off).
#[test]
fn an_object_put_down_in_its_observed_rest_is_let_go_lower_than_a_predicted_placement() {
    let pose = Pose::translation(0.05, 0.0, 0.05);
    let (observation, task) = resting_box(pose);
    let context = GraspContext::default_2f85();
    let settings = PlannerSettings {
        turned_rests_per_support: 0,
        observed_rests: 2,
        ..PlannerSettings::default()
    };
    let problem = Problem::new(&observation, &task, context.max_width()).unwrap();
    let planner = Planner::new(problem, settings.clone(), &FaceDownPlacer, &context).unwrap();
    let start = planner.start();
    let edges = planner.edges(&start, 0, Support::Table(1)).unwrap();
    let (mut rests, mut predicted) = (0, 0);
    for (edge, _) in &edges {
        let placed = planner.pose(0, edge.to);
        let at_tcp = placed * edge.grasp.tcp_in_object().unwrap();
        let release = edge.place.tcp_in_world.translation.z - at_tcp.translation.z;
        // The observed rests stand on the table (origin 5 cm up); the placer's 1 mm above it.
        let observed_rest =
            (placed.rotation * Vector3::z()).z > 1.0 - 1e-9 && (placed.translation.z - 0.05).abs() < 2e-4;
        if observed_rest {
            rests += 1;
            assert!(
                (release - settings.rest_release_height).abs() < 1e-9,
                "released {release} m up"
            );
        } else {
            predicted += 1;
            assert!(
                (release - settings.release_height).abs() < 1e-9,
                "released {release} m up"
            );
        }
    }
    assert!(
        rests > 0 && predicted > 0,
        "{rests} observed rests and {predicted} predicted placements"
    );
}
