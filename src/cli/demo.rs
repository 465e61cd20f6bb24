//! `regrasp demo`: the paper's Figure 1 on the embedded simulated cell. The robot holds a spoon by
//! its bowl; the next task needs it by the handle. The demo renders the scene with the virtual
//! D435, plans the regrasp from the rendered clouds with the learned placement and the UR5's
//! checks, prints the steps, executes the plan in physics on the true meshes
//! (`eval::verify`), and writes the scene, the clouds, the plan and every intermediate arrangement as files a viewer
//! can open.
//!
//! **Owns:** the demo's arguments, its output layout under `--out` and its printout. **Must not
//! touch:** the planner, judge, camera and shape internals; it calls their public APIs on the
//! embedded scene `config/scenes/spoon-in-hand.toml` and task `config/tasks/spoon-by-handle.toml`.
//! **Main types:** `DemoArgs`.

use anyhow::{Context, bail};
use regrasp::eval::verify::{VerifyOptions, verify_plan};
use regrasp::geometry::ply::{CloudAttributes, write_cloud_ply};
use regrasp::geometry::{Frame, PointCloud, Pose};
use regrasp::grasp::GraspContext;
use regrasp::placement::cem::CemSettings;
use regrasp::placement::learned::LearnedPlacer;
use regrasp::placement::models::{ModelSettings, model_dir};
use regrasp::planner::plan::{Plan, plan};
use regrasp::planner::task_file::parse_task;
use regrasp::planner::{Observation, ObservedObject, Planner, PlannerSettings, Problem, SearchKind};
use regrasp::seed;
use regrasp::shapes::{Shape, TriangleMesh, write_obj};
use regrasp::sim::camera::{DepthCamera, RenderScene};
use regrasp::sim::observe::table_height;
use regrasp::sim::scene::Scene;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::viewer;

/// The embedded default scene: a test-split spoon held above the table beside a test-split mug.
const SCENE_TOML: &str = include_str!("../../config/scenes/spoon-in-hand.toml");
const SCENE_PATH: &str = "config/scenes/spoon-in-hand.toml";
/// The embedded task: from the bowl grasp to a grasp across the handle.
const TASK_TOML: &str = include_str!("../../config/tasks/spoon-by-handle.toml");
const TASK_PATH: &str = "config/tasks/spoon-by-handle.toml";

/// Arguments of `regrasp demo`.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Output folder for the scene, clouds, plan and arrangements.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Base seed of the camera noise and the placement queries. Not every seed verifies: see
    /// docs/planner.md for the measured rate.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Randomized physics trials per planned placement (trial 0 is unperturbed).
    #[arg(long, default_value_t = 3)]
    trials: usize,
    /// The search: best-first or dfs.
    #[arg(long, default_value = "best-first")]
    search: SearchKind,
    /// Model folder; default `$REGRASP_MODELS`, else the crate's `models/`.
    #[arg(long)]
    models: Option<PathBuf>,
}

/// Runs the demo.
pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    if args.trials == 0 {
        return Err(super::bad_input(anyhow::anyhow!(
            "--trials 0: expected at least 1 trial"
        )));
    }
    let scene = Scene::parse(SCENE_TOML, Path::new(SCENE_PATH)).context("embedded demo scene")?;
    let task = parse_task(TASK_TOML, Path::new(TASK_PATH)).context("embedded demo task")?;
    let shapes = scene.build_shapes().context("building the demo scene's shapes")?;
    let Some(table_z) = table_height(scene.table) else {
        bail!("{SCENE_PATH}: the demo scene needs a table");
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    println!("regrasp demo · seed {} · output {}", args.seed, args.out.display());
    println!(
        "scene: {} held by its bowl above the table, {} beside it ({SCENE_PATH}); task: take it by the handle ({TASK_PATH})",
        shapes[0].name, shapes[1].name
    );

    // 1. The scene as meshes, in the world frame (for the viewer only).
    let scene_dir = args.out.join("scene");
    std::fs::create_dir_all(&scene_dir)?;
    for (object, shape) in scene.objects.iter().zip(&shapes) {
        let path = scene_dir.join(format!("{}.obj", object.id));
        write_obj(
            &path,
            &posed_mesh(shape, &object.object_in_world),
            &format!("{} in the world frame", shape.name),
        )?;
    }

    // 2. The virtual D435 views: all the planner will know of the objects.
    let posed: Vec<(&Shape, Pose)> = shapes
        .iter()
        .zip(&scene.objects)
        .map(|(s, o)| (s, o.object_in_world))
        .collect();
    let render_scene = RenderScene::new(&posed, scene.table).context("building the render scene")?;
    let camera = DepthCamera::d435();
    println!("\nvirtual D435 (640×480, stereo noise model)");
    let header: Vec<String> = scene.objects.iter().map(|o| format!("{} pts", o.id)).collect();
    println!(
        "  {:<8} {:>9} {}",
        "camera",
        "valid px",
        header.iter().map(|h| format!("{h:>11}")).collect::<String>()
    );
    let mut fused: Vec<Vec<nalgebra::Point3<f32>>> = vec![Vec::new(); shapes.len()];
    for (i, cam) in scene.cameras.iter().enumerate() {
        let mut rng = seed::rng(args.seed, "demo-render", i as u64);
        let view = camera.render(&render_scene, &cam.camera_in_world, &mut rng);
        let dir = args.out.join("views").join(&cam.name);
        std::fs::create_dir_all(&dir)?;
        super::render::write_depth_png(&dir.join("depth.png"), &view.depth)?;
        let attrs = CloudAttributes {
            labels: Some(&view.point_labels),
            ..CloudAttributes::default()
        };
        write_cloud_ply(&dir.join("cloud.ply"), &view.cloud_in_world.points, attrs)?;
        let counts: String = (0..shapes.len())
            .map(|label| {
                let cloud = view.cloud_of(label as i32);
                fused[label].extend_from_slice(&cloud.points);
                format!("{:>11}", cloud.len())
            })
            .collect();
        println!("  {:<8} {:>9} {counts}", cam.name, view.depth.valid_count());
    }
    for (object, points) in scene.objects.iter().zip(&fused) {
        write_cloud_ply(
            &args.out.join(format!("{}_cloud.ply", object.id)),
            points,
            CloudAttributes::default(),
        )?;
    }

    // 3. Plan from the clouds.
    let observation = Observation {
        table_height: table_z,
        objects: scene
            .objects
            .iter()
            .zip(&fused)
            .map(|(o, points)| ObservedObject {
                id: o.id.clone(),
                cloud: PointCloud::new(Frame::world(), points.clone()),
                pose_estimate: o.object_in_world,
            })
            .collect(),
    };
    let context = GraspContext::default_2f85();
    let problem = Problem::new(&observation, &task, context.max_width()).context("the demo's problem")?;
    let placer = LearnedPlacer::load(
        &model_dir(args.models.as_deref()),
        &ModelSettings::default(),
        CemSettings {
            iterations: regrasp::planner::PLANNING_CEM_ITERATIONS,
            ..CemSettings::default()
        },
    )
    .map_err(super::bad_input)?;
    let settings = PlannerSettings {
        seed: args.seed,
        ..PlannerSettings::default()
    };
    let planner = Planner::new(problem, settings, &placer, &context)?;
    let search_name = match args.search {
        SearchKind::BestFirst => "best-first",
        SearchKind::DepthFirst => "depth-first",
    };
    println!("\nplanning ({search_name} search; learned placement on the clouds, UR5 + 2F-85 checks)");
    let (found, stats) = plan(&planner, args.search)?;
    let c = &stats.counters;
    println!(
        "  {:.1} s: {} nodes, {} placement queries ({} placements above 0.8), {} of {} edges valid",
        stats.seconds, stats.nodes_expanded, c.placement_queries, c.placements_accepted, c.edges_valid, c.edges_checked
    );
    let plan_path = args.out.join("plan.json");
    let found = match found {
        Ok(p) => p,
        Err(no) => {
            let json = serde_json::json!({ "no_plan": no.to_string(), "reason": no, "stats": stats });
            std::fs::write(&plan_path, serde_json::to_string_pretty(&json)? + "\n")?;
            bail!("no plan: {no} (wrote {})", plan_path.display());
        }
    };
    std::fs::write(&plan_path, serde_json::to_string_pretty(&found.to_json(&stats))? + "\n")
        .with_context(|| format!("cannot write {}", plan_path.display()))?;

    // 4. The steps and the arrangements they lead to.
    let index = |id: &str| scene.objects.iter().position(|o| o.id == id);
    println!(
        "\nplan: {} pick-and-place step(s), arm motion {:.2} rad",
        found.steps.len(),
        found.motion_cost
    );
    for (i, step) in found.steps.iter().enumerate() {
        index(&step.object).context("a planned object is not in the scene")?;
        let t = step.to.translation.vector;
        println!(
            "  {}. {} the {} → {} the {} at ({:.3}, {:.3}, {:.3}) m, score {:.2}",
            i + 1,
            if step.pick_joints.is_some() {
                "pick"
            } else {
                "place from the hand:"
            },
            step.object,
            if step.leaning { "leaning on" } else { "on" },
            step.support,
            t.x,
            t.y,
            t.z,
            step.score
        );
        let dir = args.out.join("arrangements").join(format!("step_{}", i + 1));
        std::fs::create_dir_all(&dir)?;
        for ((object, shape), (pose, points)) in scene
            .objects
            .iter()
            .zip(&shapes)
            .zip(step.arrangement.iter().zip(&fused))
        {
            write_obj(
                &dir.join(format!("{}.obj", object.id)),
                &posed_mesh(shape, pose),
                &format!("{} after step {}, world frame", shape.name, i + 1),
            )?;
            // The observed cloud carried along with its object.
            let moved = *pose * object.object_in_world.inverse();
            let cloud: Vec<_> = points.iter().map(|p| (moved * p.cast::<f64>()).cast::<f32>()).collect();
            write_cloud_ply(
                &dir.join(format!("{}_cloud.ply", object.id)),
                &cloud,
                CloudAttributes::default(),
            )?;
        }
    }
    println!(
        "  then take the {} with the target grasp (across the handle)",
        found.target
    );
    let viewer_path = args.out.join("viewer.html");
    std::fs::write(&viewer_path, plan_viewer(&scene, &shapes, &found, args.seed)?)
        .with_context(|| format!("cannot write {}", viewer_path.display()))?;

    // 5. Executed in physics on the true meshes.
    let started = Instant::now();
    let ids: Vec<String> = scene.objects.iter().map(|o| o.id.clone()).collect();
    let true_poses: Vec<Pose> = scene.objects.iter().map(|o| o.object_in_world).collect();
    let options = VerifyOptions {
        trials: args.trials,
        seed: args.seed,
        ..VerifyOptions::default()
    };
    let models: Vec<PointCloud> = planner
        .problem
        .objects
        .iter()
        .map(|o| o.cloud_in_object.clone())
        .collect();
    let observe = |poses: &[Pose], noise_seed: u64| {
        super::observed::render_objects(&scene, &shapes, poses, noise_seed, "demo/reperceive")
    };
    let verification = verify_plan(
        &found,
        &ids,
        &shapes,
        &true_poses,
        &models,
        &observe,
        &context,
        &options,
    )?;
    println!(
        "\nexecuted in physics on the true meshes ({:.1} s):",
        started.elapsed().as_secs_f64()
    );
    for (i, o) in verification.steps.iter().enumerate() {
        let pick = match o.pick_held {
            Some(true) => "pick held, ",
            Some(false) => "pick slipped, ",
            None => "",
        };
        let placed = if o.placed_stable { "stable" } else { "NOT stable" };
        println!(
            "  {}. {pick}placement {placed}, settled {:.1} mm / {:.1}° from the prediction",
            i + 1,
            o.settle_offset_m * 1e3,
            o.settle_angle_deg
        );
    }
    if let (Some(held), Some(d), Some(a)) = (
        verification.final_held,
        verification.final_offset_m,
        verification.final_angle_deg,
    ) {
        println!(
            "  final grasp {}, {:.1} mm / {:.1}° from the target grasp",
            if held { "held" } else { "slipped" },
            d * 1e3,
            a
        );
    }
    match &verification.first_failure {
        None => println!("  verified: the spoon is held by the handle"),
        Some(why) => println!("  NOT verified: {why}"),
    }
    let verification_path = args.out.join("verification.json");
    std::fs::write(&verification_path, serde_json::to_string_pretty(&verification)? + "\n")
        .with_context(|| format!("cannot write {}", verification_path.display()))?;
    println!("\nwrote, under {}:", args.out.display());
    println!("  scene/*.obj                    the spoon (in the hand) and the mug, world frame");
    println!("  views/<camera>/depth.png       16-bit depth (1 mm per count); cloud.ply with labels");
    println!("  <object>_cloud.ply             each object's partial cloud fused over the views");
    println!("  plan.json                      the steps: grasps, poses, arm configurations, search statistics");
    println!("  arrangements/step_<i>/         every object's mesh and cloud after step i, world frame");
    println!("  verification.json              the plan executed in physics: placements, picks, final grasp");
    println!("  viewer.html                    every arrangement in 3-D, for a browser (offline, no set-up)");
    Ok(())
}

/// The viewer page of `plan` in `scene`: the start, then the arrangement after each step with
/// the hand where it lets go, then the target grasp.
fn plan_viewer(scene: &Scene, shapes: &[Shape], plan: &Plan, seed: u64) -> anyhow::Result<String> {
    let tcp = |object: &Pose, grasp: &regrasp::grasp::Grasp| grasp.tcp_in_object().map(|t| object * t);
    let start: Vec<Pose> = scene.objects.iter().map(|o| o.object_in_world).collect();
    let mut frames = vec![viewer::ViewerFrame {
        label: "start: the spoon held by its bowl".into(),
        tcp: plan
            .steps
            .first()
            .filter(|s| s.pick_joints.is_none())
            .and_then(|s| tcp(&s.from, &s.grasp)),
        poses: start.clone(),
    }];
    for (i, step) in plan.steps.iter().enumerate() {
        frames.push(viewer::ViewerFrame {
            label: format!(
                "after step {}: the {} {} the {} (planned pose)",
                i + 1,
                step.object,
                if step.leaning { "leaning on" } else { "on" },
                step.support
            ),
            poses: step.arrangement.clone(),
            tcp: tcp(&step.to, &step.grasp),
        });
    }
    let last = plan.steps.last().map_or(start, |s| s.arrangement.clone());
    let target = scene
        .objects
        .iter()
        .position(|o| o.id == plan.target)
        .context("the plan's target is not in the scene")?;
    frames.push(viewer::ViewerFrame {
        label: format!("the target grasp on the {}", plan.target),
        tcp: tcp(&last[target], &plan.target_grasp),
        poses: last,
    });
    let objects: Vec<viewer::ViewerObject<'_>> = scene
        .objects
        .iter()
        .zip(shapes)
        .enumerate()
        .map(|(i, (o, shape))| viewer::ViewerObject {
            id: &o.id,
            mesh: &shape.mesh,
            color: viewer::PALETTE[i % viewer::PALETTE.len()],
        })
        .collect();
    Ok(viewer::viewer_html(
        &format!("regrasp demo, seed {seed}: the planned arrangements"),
        &objects,
        &frames,
    ))
}

/// `shape`'s surface moved into the world by `shape_in_world`.
fn posed_mesh(shape: &Shape, shape_in_world: &Pose) -> TriangleMesh {
    TriangleMesh {
        vertices: shape.mesh.vertices.iter().map(|v| shape_in_world * v).collect(),
        faces: shape.mesh.faces.clone(),
    }
}
