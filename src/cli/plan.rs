//! `regrasp plan`: plans a regrasp in a scene file for a task file, from what the scene's
//! cameras see, with the learned placement.
//!
//! **Owns:** the command's arguments, scene → observation (rendered clouds, the scene poses as
//! pose estimates), the plan file and the printed steps, and `--verify`'s planning again (a new
//! observation of the scene where physics left the objects, planned by the same search).
//! **Must not touch:** the planner's internals; meshes beyond rendering and verifying them.

use super::bad_input;
use super::plan_flags::PlacementFlags;
use anyhow::Context as _;
use regrasp::eval::verify::{ClosedLoop, VerifyOptions, execute_with_replanning};
use regrasp::grasp::GraspContext;
use regrasp::placement::cem::CemSettings;
use regrasp::placement::learned::LearnedPlacer;
use regrasp::placement::models::{Backend, ModelSettings, model_dir};
use regrasp::planner::plan::plan;
use regrasp::planner::{Observation, Planner, PlannerSettings, Problem, SearchKind, Start, Task, load_task};
use regrasp::sim::scene::Scene;
use std::path::PathBuf;

/// Arguments of `regrasp plan`.
#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// The scene (TOML, docs/camera.md); it is only rendered: the planner sees its cameras'
    /// clouds, and the scene poses as the objects' pose estimates.
    #[arg(long)]
    scene: PathBuf,
    /// The task (TOML, docs/planner.md): target object, target grasp, optional start grasp.
    #[arg(long)]
    task: PathBuf,
    /// The search: best-first (fewest steps, then least motion) or dfs (the paper's).
    #[arg(long, default_value = "best-first")]
    search: SearchKind,
    /// Base seed: camera noise and every placement query.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Most pick-and-place steps.
    #[arg(long, default_value_t = PlannerSettings::default().max_steps)]
    max_steps: usize,
    /// Most nodes expanded.
    #[arg(long, default_value_t = PlannerSettings::default().max_nodes)]
    max_nodes: usize,
    /// Wall-clock budget of the search, s.
    #[arg(long, default_value_t = PlannerSettings::default().time_budget_s)]
    time_budget: f64,
    /// Placements proposed per query (the paper: 128).
    #[arg(long, default_value_t = PlannerSettings::default().proposals)]
    proposals: usize,
    #[command(flatten)]
    placement: PlacementFlags,
    /// CEM generations refining each query's proposals (0: the proposals as scored).
    #[arg(long, default_value_t = regrasp::planner::PLANNING_CEM_ITERATIONS)]
    cem_iterations: usize,
    /// Only the target may be moved (no support moves).
    #[arg(long)]
    target_only: bool,
    /// Model folder; default `$REGRASP_MODELS`, else the crate's `models/`.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Inference back end: tract, or ort (a build with `--features ort`).
    #[arg(long, default_value = "tract")]
    backend: Backend,
    /// Execute the plan in physics on the scene's true meshes (`eval::verify`, with
    /// re-perception before every grasp) and report success or the first failing step; writes
    /// `<out>.verify.json` beside the plan. Exit code 1 when it fails.
    #[arg(long)]
    verify: bool,
    /// With `--verify`: most times to plan again, from a new observation, after a run that
    /// left the objects somewhere the cell can plan from (a placement that moved or turned too
    /// far and came to rest, a target grasp no longer executable). 0: the plan as found only.
    #[arg(long, default_value_t = 2)]
    replans: usize,
    /// The plan (JSON).
    #[arg(long)]
    out: PathBuf,
}

/// The observation of a scene file ([`regrasp::eval::scene_input::observe_scene`]); a scene that gives
/// none is bad input.
pub fn observe(scene: &Scene, seed: u64) -> anyhow::Result<Observation> {
    regrasp::eval::scene_input::observe_scene(scene, seed).map_err(bad_input)
}

/// Runs the command.
pub fn run(args: PlanArgs) -> anyhow::Result<()> {
    let scene = Scene::load(&args.scene).map_err(bad_input)?;
    let task = load_task(&args.task).map_err(bad_input)?;
    let observation = observe(&scene, args.seed)?;
    let context = GraspContext::default_2f85();
    let problem = Problem::new(&observation, &task, context.max_width()).map_err(bad_input)?;
    let settings = PlannerSettings {
        max_steps: args.max_steps,
        max_nodes: args.max_nodes,
        time_budget_s: args.time_budget,
        proposals: args.proposals,
        turned_rests_per_support: args.placement.turned_rests,
        start_grasps_per_object: args.placement.start_grasps,
        start_grasps_when_unpickable: args.placement.unpickable_grasps,
        max_rest_tilt_deg: args.placement.max_rest_tilt,
        observed_rests: args.placement.observed_rests,
        leans_per_support: args.placement.leans,
        lean_trials: args.placement.lean_trials,
        turn_grasps: args.placement.turn_grasps,
        share_table_queries: !args.placement.query_every_patch,
        move_others: !args.target_only,
        seed: args.seed,
        ..PlannerSettings::default()
    };
    let model_settings = ModelSettings {
        backend: args.backend,
        ..ModelSettings::default()
    };
    let placer = LearnedPlacer::load(
        &model_dir(args.models.as_deref()),
        &model_settings,
        CemSettings {
            iterations: args.cem_iterations,
            ..CemSettings::default()
        },
    )
    .map_err(bad_input)?;
    let planner = Planner::new(problem, settings, &placer, &context).map_err(bad_input)?;
    eprintln!(
        "planning: {} objects observed ({}), target `{}`, seed {}",
        observation.objects.len(),
        observation
            .objects
            .iter()
            .map(|o| format!("{} {} pts", o.id, o.cloud.len()))
            .collect::<Vec<_>>()
            .join(", "),
        task.target,
        args.seed
    );
    let (found, stats) = plan(&planner, args.search)?;
    let json = match &found {
        Ok(p) => p.to_json(&stats),
        Err(no) => {
            serde_json::json!({ "search": args.search, "no_plan": no.to_string(), "reason": no, "stats": stats })
        }
    };
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(&args.out, serde_json::to_string_pretty(&json)? + "\n")
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let c = &stats.counters;
    eprintln!(
        "searched {:.2} s: {} nodes expanded, {} placement queries ({} placements accepted), {} of {} edges valid",
        stats.seconds, stats.nodes_expanded, c.placement_queries, c.placements_accepted, c.edges_valid, c.edges_checked
    );
    eprintln!(
        "  time: placement {:.2} s, grasp synthesis {:.2} s, edge checks {:.2} s, goal tests {:.2} s",
        c.placement_s, c.grasp_synthesis_s, c.edge_check_s, c.goal_test_s
    );
    match found {
        Ok(p) => {
            println!(
                "plan: {} pick-and-place steps, motion {:.2} rad",
                p.steps.len(),
                p.motion_cost
            );
            for (i, s) in p.steps.iter().enumerate() {
                let t = s.to.translation.vector;
                println!(
                    "  {}. {} {} → {} {} at ({:.3}, {:.3}, {:.3}) (score {:.2})",
                    i + 1,
                    if s.pick_joints.is_some() {
                        "pick"
                    } else {
                        "from the hand:"
                    },
                    s.object,
                    if s.leaning { "leaning on" } else { "on" },
                    s.support,
                    t.x,
                    t.y,
                    t.z,
                    s.score
                );
            }
            println!(
                "  then grasp {} with the target grasp; wrote {}",
                p.target,
                args.out.display()
            );
            if args.verify {
                verify(&scene, &planner, &p, &context, &args)?;
            }
            Ok(())
        }
        Err(no) => {
            println!("no plan: {no}; wrote {}", args.out.display());
            Err(anyhow::anyhow!("no plan: {no}"))
        }
    }
}

/// `--verify`: the plan executed in physics (and planned again after a failed run, up to
/// `--replans` times), written beside the plan and reported.
fn verify(
    scene: &Scene,
    planner: &Planner<'_>,
    plan: &regrasp::planner::Plan,
    context: &GraspContext,
    args: &PlanArgs,
) -> anyhow::Result<()> {
    let run = execute_in_physics(
        scene,
        planner,
        plan,
        context,
        args.seed,
        VerifyOptions::default().trials,
        args.replans,
    )?;
    let path = args.out.with_extension("verify.json");
    std::fs::write(&path, serde_json::to_string_pretty(&run)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    for (i, v) in run.runs.iter().enumerate() {
        let which = if i == 0 {
            "the plan".to_string()
        } else {
            format!("re-plan {i}")
        };
        match &v.first_failure {
            None => println!("{which}: verified in physics: every placement stable, the final grasp held"),
            Some(why) => println!("{which}: failed in physics: {why}"),
        }
    }
    if let Some(why) = &run.no_replan {
        println!("{why}");
    }
    println!("wrote {}", path.display());
    if run.success {
        Ok(())
    } else {
        let why = run
            .runs
            .last()
            .and_then(|v| v.first_failure.clone())
            .unwrap_or_else(|| "not verified".into());
        Err(anyhow::anyhow!("verification failed: {why}"))
    }
}

/// `plan` executed in physics on the true shapes of `scene` (`eval::verify`, re-perceiving with
/// the scene's cameras before every grasp), placements judged in `trials` trials, seeded by
/// `seed`; after a run that failed where the cell can plan again, planned again from a new
/// observation of the objects where they came to rest (the target resting, the scene poses
/// as pose estimates as at the start, the same search and settings) and executed, up to
/// `max_replans` times. The first run is the plan as found.
pub fn execute_in_physics(
    scene: &Scene,
    planner: &Planner<'_>,
    plan: &regrasp::planner::Plan,
    context: &GraspContext,
    seed: u64,
    trials: usize,
    max_replans: usize,
) -> anyhow::Result<ClosedLoop> {
    let shapes = scene.build_shapes().map_err(bad_input)?;
    let ids: Vec<String> = scene.objects.iter().map(|o| o.id.clone()).collect();
    let poses: Vec<_> = scene.objects.iter().map(|o| o.object_in_world).collect();
    let models: Vec<_> = planner
        .problem
        .objects
        .iter()
        .map(|o| o.cloud_in_object.clone())
        .collect();
    let observe_clouds = |poses: &[regrasp::geometry::Pose], noise_seed: u64| {
        super::observed::render_objects(scene, &shapes, poses, noise_seed, "plan/reperceive")
    };
    let options = VerifyOptions {
        seed,
        trials,
        ..VerifyOptions::default()
    };
    let task = Task {
        target: planner.problem.objects[planner.problem.target].id.clone(),
        target_grasp: planner.problem.target_grasp,
        start: Start::Resting,
    };
    let mut replan = |world: &[regrasp::geometry::Pose], attempt: usize| -> Result<regrasp::planner::Plan, String> {
        let mut moved = scene.clone();
        for (o, p) in moved.objects.iter_mut().zip(world) {
            o.object_in_world = *p;
        }
        let attempt_seed = regrasp::seed::derive(seed, "plan/replan", attempt as u64);
        let observation = observe(&moved, attempt_seed).map_err(|e| format!("{e:#}"))?;
        let problem = Problem::new(&observation, &task, context.max_width()).map_err(|e| e.to_string())?;
        let settings = PlannerSettings {
            seed: attempt_seed,
            ..planner.settings.clone()
        };
        let again = Planner::new(problem, settings, planner.placer(), context).map_err(|e| e.to_string())?;
        let (found, _) = regrasp::planner::plan::plan(&again, plan.search).map_err(|e| e.to_string())?;
        found.map_err(|no| format!("planning again found no plan: {no}"))
    };
    Ok(execute_with_replanning(
        plan,
        &ids,
        &shapes,
        &poses,
        &models,
        &observe_clouds,
        context,
        &options,
        max_replans,
        &mut replan,
    )?)
}
