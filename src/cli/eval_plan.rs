//! `regrasp eval plan`: the regrasp benchmark. Generates a seeded suite of regrasp problems
//! (`eval::plan_suite`), plans each from its rendered clouds with every search asked for, executes
//! every plan in physics on the true meshes (`eval::verify`) and writes the report.
//!
//! **Owns:** the command's arguments, the worker pool over problems, the per-problem files and
//! the progress lines. **Must not touch:** problem construction, planning, verification and the
//! report's figures (library calls); it runs each problem exactly as `regrasp plan --verify`
//! would, from the scene and task files it writes.

use super::bad_input;
use super::plan::{execute_in_physics, observe};
use super::plan_flags::PlacementFlags;
use anyhow::Context as _;
use regrasp::eval::plan_report::{PlanSuiteReport, ProblemOutcome, SearchOutcome};
use regrasp::eval::plan_suite::{ProblemKind, SuiteOptions, SuiteProblem, generate_problem};
use regrasp::grasp::GraspContext;
use regrasp::placement::cem::CemSettings;
use regrasp::placement::learned::LearnedPlacer;
use regrasp::placement::models::{Backend, ModelSettings, model_dir};
use regrasp::planner::plan::plan;
use regrasp::planner::{Planner, PlannerSettings, Problem, SearchKind, load_task};
use regrasp::shapes::Split;
use regrasp::sim::scene::Scene;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Arguments of `regrasp eval plan`.
#[derive(clap::Args, Debug)]
pub struct EvalPlanArgs {
    /// Problems in the suite (kinds alternate in-hand / turn-over, target categories cycle).
    #[arg(long, default_value_t = 50)]
    problems: usize,
    /// Base seed of the suite, the camera noise, the placement queries and the physics trials.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Catalogue half of the objects: test (the benchmark) or train (to choose settings on).
    #[arg(long, default_value = "test")]
    split: Split,
    /// Comma-separated problem kinds, cycled: in-hand, blocked, turn-over.
    #[arg(long, default_value = "in-hand,blocked,turn-over")]
    kinds: String,
    /// Comma-separated searches, the first is the headline: best-first, dfs.
    #[arg(long, default_value = "best-first,dfs")]
    searches: String,
    /// Placements proposed per placement query.
    #[arg(long, default_value_t = PlannerSettings::default().proposals)]
    proposals: usize,
    #[command(flatten)]
    placement: PlacementFlags,
    /// CEM generations refining each query's proposals (0: the proposals as scored).
    #[arg(long, default_value_t = regrasp::planner::PLANNING_CEM_ITERATIONS)]
    cem_iterations: usize,
    /// Most pick-and-place steps.
    #[arg(long, default_value_t = PlannerSettings::default().max_steps)]
    max_steps: usize,
    /// Most nodes each search expands.
    #[arg(long, default_value_t = PlannerSettings::default().max_nodes)]
    max_nodes: usize,
    /// Wall-clock budget of each search, s.
    #[arg(long, default_value_t = 30.0)]
    time_budget: f64,
    /// Randomized physics trials per executed placement (trial 0 unperturbed).
    #[arg(long, default_value_t = 3)]
    trials: usize,
    /// Most times to plan again after a run that left the objects somewhere the cell can plan
    /// from (the report's "with re-planning"); 0: the plan as found only.
    #[arg(long, default_value_t = 2)]
    replans: usize,
    /// Model folder; default `$REGRASP_MODELS`, else the crate's `models/`.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Inference back end: tract, or ort (a build with `--features ort`).
    #[arg(long, default_value = "tract")]
    backend: Backend,
    /// Problems run at once. Search times are wall-clock per search: with more jobs than
    /// free cores they include waiting for a core, so time with 1 job (the default).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// The report (Markdown); `<stem>.json` beside it, the problems' files in `<stem>-problems/`.
    #[arg(long)]
    out: PathBuf,
}

/// Runs the command.
pub fn run(args: EvalPlanArgs) -> anyhow::Result<()> {
    if args.problems == 0 {
        return Err(bad_input(anyhow::anyhow!("--problems 0: expected at least 1 problem")));
    }
    if args.jobs == 0 || args.trials == 0 {
        return Err(bad_input(anyhow::anyhow!("--jobs and --trials: expected at least 1")));
    }
    let searches = parse_searches(&args.searches)?;
    let kinds = args
        .kinds
        .split(',')
        .map(|k| k.trim().parse::<ProblemKind>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| bad_input(anyhow::anyhow!("--kinds {}: {e}", args.kinds)))?;
    let settings = PlannerSettings {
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
        max_steps: args.max_steps,
        max_nodes: args.max_nodes,
        time_budget_s: args.time_budget,
        ..PlannerSettings::default()
    };
    settings.validate().map_err(bad_input)?;
    let suite = SuiteOptions {
        seed: args.seed,
        split: args.split,
        kinds,
        ..SuiteOptions::default()
    };
    let placer = LearnedPlacer::load(
        &model_dir(args.models.as_deref()),
        &ModelSettings {
            backend: args.backend,
            ..ModelSettings::default()
        },
        CemSettings {
            iterations: args.cem_iterations,
            ..CemSettings::default()
        },
    )
    .map_err(bad_input)?;
    let context = GraspContext::default_2f85();
    let stem = args
        .out
        .file_stem()
        .map_or_else(|| "report".into(), |s| s.to_string_lossy().to_string());
    let problems_dir = args.out.with_file_name(format!("{stem}-problems"));
    std::fs::create_dir_all(&problems_dir).with_context(|| format!("cannot create {}", problems_dir.display()))?;
    eprintln!(
        "regrasp benchmark: {} problems ({} split), seed {}, searches {}, {} proposals per query, {} job(s); files in {}",
        args.problems,
        args.split,
        args.seed,
        args.searches,
        args.proposals,
        args.jobs,
        problems_dir.display()
    );

    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, anyhow::Result<Option<ProblemOutcome>>)>> = Mutex::new(Vec::new());
    let run_one = |i: usize| -> anyhow::Result<Option<ProblemOutcome>> {
        let problem = match generate_problem(i, &suite) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("warning: problem {i} not generated: {e}");
                return Ok(None);
            }
        };
        let outcome = run_problem(&problem, &problems_dir, &searches, &settings, &placer, &context, &args)?;
        Ok(Some(outcome))
    };
    std::thread::scope(|s| {
        for _ in 0..args.jobs.min(args.problems) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    if i >= args.problems {
                        break;
                    }
                    let r = run_one(i);
                    let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                    match &r {
                        Ok(Some(o)) => eprintln!("[{n}/{}] {}", args.problems, progress_line(o)),
                        Ok(None) => eprintln!("[{n}/{}] problem {i}: not generated", args.problems),
                        Err(e) => eprintln!("[{n}/{}] problem {i}: error: {e:#}", args.problems),
                    }
                    results.lock().unwrap_or_else(|p| p.into_inner()).push((i, r));
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    results.sort_by_key(|(i, _)| *i);
    let mut outcomes = Vec::new();
    let mut not_generated = Vec::new();
    for (i, r) in results {
        match r? {
            Some(o) => outcomes.push(o),
            None => not_generated.push(i),
        }
    }
    let protocol = serde_json::json!({
        "problems_asked": args.problems,
        "problems_not_generated": not_generated,
        "seed": args.seed,
        "split": args.split.to_string(),
        "kinds": args.kinds,
        "proposals": args.proposals,
        "turned_rests": args.placement.turned_rests,
        "start_grasps": args.placement.start_grasps,
        "unpickable_grasps": args.placement.unpickable_grasps,
        "max_rest_tilt_deg": args.placement.max_rest_tilt,
        "observed_rests": args.placement.observed_rests,
        "leans": args.placement.leans,
        "lean_trials": args.placement.lean_trials,
        "turn_grasps": args.placement.turn_grasps,
        "query_every_patch": args.placement.query_every_patch,
        "cem_iterations": args.cem_iterations,
        "max_steps": args.max_steps,
        "max_nodes": args.max_nodes,
        "time_budget_s": args.time_budget,
        "trials": args.trials,
        "replans": args.replans,
        "backend": format!("{:?}", args.backend).to_lowercase(),
        "jobs": args.jobs,
        "threshold": settings.threshold,
    });
    let report = PlanSuiteReport::new(&searches, outcomes, protocol);
    let command = format!(
        "regrasp eval plan --problems {} --seed {} --split {} --kinds {} --searches {} --proposals {} --turned-rests {} --start-grasps {} --unpickable-grasps {} --observed-rests {} --max-rest-tilt {} --leans {} --lean-trials {} --turn-grasps {}{} --cem-iterations {} --max-steps {} --max-nodes {} --time-budget {} --trials {} --replans {} --backend {} --jobs {} --out {}",
        args.problems,
        args.seed,
        args.split,
        args.kinds,
        args.searches,
        args.proposals,
        args.placement.turned_rests,
        args.placement.start_grasps,
        args.placement.unpickable_grasps,
        args.placement.observed_rests,
        args.placement.max_rest_tilt,
        args.placement.leans,
        args.placement.lean_trials,
        args.placement.turn_grasps,
        if args.placement.query_every_patch {
            " --query-every-patch"
        } else {
            ""
        },
        args.cem_iterations,
        args.max_steps,
        args.max_nodes,
        args.time_budget,
        args.trials,
        args.replans,
        format!("{:?}", args.backend).to_lowercase(),
        args.jobs,
        args.out.display()
    );
    let mut md = report.to_markdown(&command);
    if !not_generated.is_empty() {
        md += &format!(
            "\nNot generated (no problem could be constructed; not in any rate): problems {not_generated:?}\n"
        );
    }
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(&args.out, &md).with_context(|| format!("cannot write {}", args.out.display()))?;
    let json_path = args.out.with_extension("json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    for m in &report.searches {
        println!(
            "{:<11} plan found {:5.1} %  verified {:5.1} %  with re-planning {:5.1} %  median {:.2} s  p95 {:.2} s  mean steps {}",
            m.search.name(),
            100.0 * m.plan_found_rate,
            100.0 * m.verified_success_rate,
            100.0 * m.closed_loop_success_rate,
            m.median_planning_s,
            m.p95_planning_s,
            m.mean_steps.map_or("–".into(), |v| format!("{v:.2}"))
        );
    }
    println!("wrote {} and {}", args.out.display(), json_path.display());
    Ok(())
}

fn parse_searches(list: &str) -> anyhow::Result<Vec<SearchKind>> {
    let searches: Vec<SearchKind> = list
        .split(',')
        .map(|s| s.trim().parse::<SearchKind>())
        .collect::<Result<_, _>>()
        .map_err(|e| bad_input(anyhow::anyhow!("--searches {list}: {e}")))?;
    Ok(searches)
}

/// Why a suite problem whose plan has no step counts as a failure.
const STARTS_SOLVED: &str = "the target grasp is valid at the start as the planner sees the scene, though the suite built the problem so that it is not; counted as a failure";

/// Writes the problem's scene and task, reads them back as `regrasp plan` does, and runs every
/// search on it: plan from the rendered clouds, then verify in physics.
fn run_problem(
    problem: &SuiteProblem,
    problems_dir: &Path,
    searches: &[SearchKind],
    settings: &PlannerSettings,
    placer: &LearnedPlacer,
    context: &GraspContext,
    args: &EvalPlanArgs,
) -> anyhow::Result<ProblemOutcome> {
    let dir = problems_dir.join(&problem.name);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let scene_path = dir.join("scene.toml");
    let task_path = dir.join("task.toml");
    std::fs::write(&scene_path, &problem.scene_toml)
        .with_context(|| format!("cannot write {}", scene_path.display()))?;
    std::fs::write(&task_path, &problem.task_toml).with_context(|| format!("cannot write {}", task_path.display()))?;
    let scene = Scene::load(&scene_path)?;
    let task = load_task(&task_path)?;
    let problem_seed = regrasp::eval::plan_suite::problem_seed(args.seed, problem.index);
    let observation = observe(&scene, problem_seed)?;
    let mut outcomes = Vec::new();
    for &search in searches {
        let planning_problem = Problem::new(&observation, &task, context.max_width())?;
        let planner = Planner::new(
            planning_problem,
            PlannerSettings {
                seed: problem_seed,
                ..settings.clone()
            },
            placer,
            context,
        )?;
        let (found, stats) = plan(&planner, search)?;
        let name = search.name();
        let json = match &found {
            Ok(p) => p.to_json(&stats),
            Err(no) => serde_json::json!({ "search": search, "no_plan": no.to_string(), "reason": no, "stats": stats }),
        };
        let plan_path = dir.join(format!("{name}.plan.json"));
        std::fs::write(&plan_path, serde_json::to_string_pretty(&json)? + "\n")
            .with_context(|| format!("cannot write {}", plan_path.display()))?;
        let c = &stats.counters;
        let mut outcome = SearchOutcome {
            search,
            found: found.is_ok(),
            no_plan: found.as_ref().err().map(|n| n.to_string()),
            planning_s: stats.seconds,
            placement_queries: c.placement_queries,
            placement_s: c.placement_s,
            steps: None,
            other_moves: None,
            motion_rad: None,
            verified: None,
            failure: None,
            cause: found.as_ref().err().map(|n| n.label().to_string()),
            replans: 0,
            closed_loop: None,
            closed_loop_failure: None,
        };
        if let Ok(p) = &found
            && p.steps.is_empty()
        {
            // Every suite problem needs a step (`plan_suite::starts_solved` checks it on this
            // very observation); should one not, a 0-step "plan" must not count as verified.
            outcome.steps = Some(0);
            outcome.verified = Some(false);
            outcome.closed_loop = Some(false);
            outcome.failure = Some(STARTS_SOLVED.to_string());
            outcome.cause = Some("the planner found it solved at the start".into());
            outcome.closed_loop_failure = outcome.failure.clone();
        } else if let Ok(p) = &found {
            outcome.steps = Some(p.steps.len());
            outcome.other_moves = Some(p.steps.iter().filter(|s| s.object != p.target).count());
            outcome.motion_rad = Some(p.motion_cost);
            let run = execute_in_physics(&scene, &planner, p, context, problem_seed, args.trials, args.replans)?;
            let verify_path = dir.join(format!("{name}.verify.json"));
            std::fs::write(&verify_path, serde_json::to_string_pretty(&run)? + "\n")
                .with_context(|| format!("cannot write {}", verify_path.display()))?;
            let first = run.runs.first();
            outcome.verified = Some(first.is_some_and(|v| v.success));
            outcome.failure = first.and_then(|v| v.first_failure.clone());
            outcome.cause = first
                .filter(|v| !v.success)
                .map(|v| v.failure_kind.map_or("other", |k| k.label()).to_string());
            outcome.replans = run.replans();
            outcome.closed_loop = Some(run.success);
            outcome.closed_loop_failure = run
                .no_replan
                .clone()
                .or_else(|| run.runs.last().and_then(|v| v.first_failure.clone()));
        }
        outcomes.push(outcome);
    }
    Ok(ProblemOutcome {
        problem: problem.clone(),
        searches: outcomes,
    })
}

fn progress_line(o: &ProblemOutcome) -> String {
    let runs: Vec<String> = o
        .searches
        .iter()
        .map(|s| {
            let name = s.search.name();
            match (s.steps, s.verified) {
                (Some(n), Some(v)) => format!(
                    "{name} {n} step(s) {:.1} s {}{}",
                    s.planning_s,
                    if v { "verified" } else { "NOT verified" },
                    match (s.replans, s.closed_loop) {
                        (0, _) => String::new(),
                        (r, Some(true)) => format!(", succeeded after {r} re-plan(s)"),
                        (r, _) => format!(", failed after {r} re-plan(s)"),
                    }
                ),
                _ => format!("{name} no plan {:.1} s", s.planning_s),
            }
        })
        .collect();
    format!("{}: {}", o.problem.name, runs.join("; "))
}
