//! `regrasp grasps`: grasp synthesis on an object's partial cloud in a scene; and
//! `regrasp eval grasps`: the physics evaluation of synthesised grasps (docs/grasp.md).
//!
//! **Owns:** both commands' arguments, their validation as bad input, the progress output and the
//! output files (`grasps.json`; `report.md` + `report.json`). **Must not touch:** synthesis and
//! the evaluation protocol (`regrasp::grasp`, `regrasp::eval::grasp`); it only calls them.
//! **Main types:** `GraspsArgs`, `EvalGraspsArgs`.

use super::bad_input;
use anyhow::Context as _;
use regrasp::eval::grasp::{GraspEvalOptions, evaluate_grasps};
use regrasp::shapes::Category;
use std::path::{Path, PathBuf};

/// Arguments of `regrasp grasps`.
#[derive(clap::Args, Debug)]
pub struct GraspsArgs {
    /// The grasped object's partial cloud, world frame (PLY vertices, m), e.g. an
    /// `objects/<id>.ply` written by `regrasp render`.
    #[arg(long)]
    cloud: PathBuf,
    /// The scene (TOML, docs/camera.md): its table, and its objects as obstacles, each seen only
    /// as the partial cloud its cameras render (never its mesh).
    #[arg(long)]
    scene: PathBuf,
    /// The id of the scene object the cloud shows: its scene pose is the object frame the grasps
    /// are stored in, and its own obstacle is skipped (the pads touch it; the cloud itself is
    /// checked instead). Without it the object frame is the world frame and every scene object is
    /// an obstacle.
    #[arg(long)]
    object: Option<String>,
    /// Grasps wanted.
    #[arg(long, default_value_t = 50)]
    n: usize,
    /// Seed of the camera noise of the obstacle renderings (camera `i` draws from
    /// `seed::rng(seed, "grasps/obstacles", i)`).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output JSON file.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `regrasp grasps`.
pub fn run(args: GraspsArgs) -> anyhow::Result<()> {
    use regrasp::geometry::{Frame, PointCloud, Pose, pose_to_row_major};
    use regrasp::grasp::{GraspContext, check_grasp, synthesize};
    use regrasp::sim::scene::Scene;

    if args.n == 0 {
        return Err(bad_input(anyhow::anyhow!("--n 0: expected at least 1 grasp")));
    }
    let ply = regrasp::geometry::ply::read_ply(&args.cloud)
        .with_context(|| format!("--cloud {}", args.cloud.display()))
        .map_err(bad_input)?;
    let points = ply
        .vertices
        .iter()
        .map(|p| nalgebra::Point3::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let cloud_in_world = PointCloud::new(Frame::world(), points);
    let scene = Scene::load(&args.scene).map_err(bad_input)?;
    let object_in_world = match &args.object {
        None => Pose::identity(),
        Some(id) => match scene.objects.iter().find(|o| &o.id == id) {
            Some(o) => o.object_in_world,
            None => {
                let ids: Vec<&str> = scene.objects.iter().map(|o| o.id.as_str()).collect();
                return Err(bad_input(anyhow::anyhow!(
                    "--object `{id}`: no such object in {}, expected one of {}",
                    args.scene.display(),
                    ids.join(", ")
                )));
            }
        },
    };
    // Obstacles: each scene object as its cameras see it.
    let collision_scene = super::observed::scene_obstacles(&scene, args.seed, "grasps/obstacles")?;
    let context = GraspContext::default_2f85();
    let started = std::time::Instant::now();
    let found = synthesize(
        &cloud_in_world,
        &object_in_world,
        &context,
        &collision_scene,
        args.object.as_deref(),
        args.n,
    )
    .with_context(|| format!("--cloud {}", args.cloud.display()))
    .map_err(bad_input)?;
    let seconds = started.elapsed().as_secs_f64();
    let mut grasps = Vec::new();
    for g in &found.grasps {
        // Every returned grasp passed these checks; this recovers its poses and joints.
        let Ok(reached) = check_grasp(g, &object_in_world, &collision_scene, &context, args.object.as_deref()) else {
            continue;
        };
        grasps.push(serde_json::json!({
            "p": [g.p.x, g.p.y, g.p.z],
            "q": [g.q.x, g.q.y, g.q.z],
            "approach": [g.approach.x, g.approach.y, g.approach.z],
            "depth": g.depth,
            "width": g.width(),
            "quality": g.quality,
            "tcp_in_object": g.tcp_in_object().map(|p| pose_to_row_major(&p).to_vec()),
            "tcp_in_world": pose_to_row_major(&reached.tcp_in_world).to_vec(),
            "pregrasp_in_world": pose_to_row_major(&reached.pregrasp_in_world).to_vec(),
            "opening": reached.opening,
            "grasp_joints": reached.grasp_joints,
            "pregrasp_joints": reached.pregrasp_joints,
        }));
    }
    let out = serde_json::json!({
        "cloud": args.cloud.display().to_string(),
        "scene": args.scene.display().to_string(),
        "object": args.object,
        "object_in_world": pose_to_row_major(&object_in_world).to_vec(),
        "frame": "grasps p, q, approach and tcp_in_object are in the object frame; poses row-major 4x4",
        "obstacles": collision_scene.obstacles.iter().map(|o| o.id().to_string()).collect::<Vec<_>>(),
        "settings": context.settings,
        "pairs": found.pairs,
        "candidates_checked": found.candidates_checked,
        "rejections": found.rejections,
        "seconds": seconds,
        "grasps": grasps,
    });
    write_file(&args.out, &serde_json::to_string_pretty(&out)?)?;
    println!(
        "{} grasps ({} pairs, {} candidates checked) in {:.1} ms; wrote {}",
        found.grasps.len(),
        found.pairs,
        found.candidates_checked,
        1000.0 * seconds,
        args.out.display()
    );
    Ok(())
}

/// Arguments of `regrasp eval grasps`.
#[derive(clap::Args, Debug)]
pub struct EvalGraspsArgs {
    /// The split the objects come from: `test` for the reported figures, `train` for choosing
    /// settings.
    #[arg(long, default_value = "test")]
    split: String,
    /// Objects per category (3 per category in the test split, 9 in the train split).
    #[arg(long, default_value_t = 3)]
    objects: usize,
    /// Comma-separated categories (default: all nine).
    #[arg(long)]
    categories: Option<String>,
    /// Base seed (object placement and camera noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Grasps executed per object, best first.
    #[arg(long, default_value_t = 10)]
    top: usize,
    /// Exact depth: no camera noise.
    #[arg(long)]
    no_noise: bool,
    /// Clearance the gripper keeps above the table in synthesis, m.
    #[arg(long, default_value_t = 0.005)]
    table_clearance: f64,
    /// Clearance the fingers and pads keep above the table in synthesis, m.
    #[arg(long, default_value_t = 0.002)]
    fingertip_clearance: f64,
    /// No footprint pinches of objects lying low on the table (antipodal pairs only).
    #[arg(long)]
    no_edge_pairs: bool,
    /// Least distance of the contacts from the pad tips when the hand holds an object near its
    /// tips, m (grasp settings `pad_tip_margin`).
    #[arg(long, default_value_t = 0.005)]
    pad_tip_margin: f64,
    /// Worker threads; results do not depend on it.
    #[arg(long, default_value_t = std::thread::available_parallelism().map_or(1, |n| n.get()))]
    jobs: usize,
    /// The Markdown report; report.json is written next to it (same name, .json).
    #[arg(long)]
    out: PathBuf,
}

fn parse_categories(text: &str) -> anyhow::Result<Vec<Category>> {
    let mut out = Vec::new();
    for name in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let c: Category = name
            .parse()
            .map_err(|e| anyhow::anyhow!("--categories: `{name}`: {e}"))?;
        if !out.contains(&c) {
            out.push(c);
        }
    }
    if out.is_empty() {
        anyhow::bail!("--categories `{text}`: expected at least one category");
    }
    Ok(out)
}

fn write_file(path: &Path, text: &str) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Runs `regrasp eval grasps`.
pub fn run_eval(args: EvalGraspsArgs) -> anyhow::Result<()> {
    if args.objects == 0 {
        return Err(bad_input(anyhow::anyhow!("--objects 0: expected at least 1")));
    }
    if args.top == 0 {
        return Err(bad_input(anyhow::anyhow!("--top 0: expected at least 1")));
    }
    let categories = match &args.categories {
        Some(text) => parse_categories(text).map_err(bad_input)?,
        None => Category::ALL.to_vec(),
    };
    if !(0.0..=0.1).contains(&args.table_clearance) {
        return Err(bad_input(anyhow::anyhow!(
            "--table-clearance {}: expected 0 <= value <= 0.1 m",
            args.table_clearance
        )));
    }
    if !(0.0..=0.1).contains(&args.fingertip_clearance) {
        return Err(bad_input(anyhow::anyhow!(
            "--fingertip-clearance {}: expected 0 <= value <= 0.1 m",
            args.fingertip_clearance
        )));
    }
    let split: regrasp::shapes::Split = args
        .split
        .parse()
        .map_err(|e| bad_input(anyhow::anyhow!("--split `{}`: {e}", args.split)))?;
    let mut context = regrasp::grasp::GraspContext::default_2f85();
    context.settings.pad_tip_margin = args.pad_tip_margin;
    context.settings.edge_pairs = !args.no_edge_pairs;
    context.settings.validate().map_err(bad_input)?;
    let options = GraspEvalOptions {
        categories,
        context,
        table_clearance: args.table_clearance,
        fingertip_clearance: args.fingertip_clearance,
        split,
        objects_per_category: args.objects,
        seed: args.seed,
        top_k: args.top,
        camera_noise: !args.no_noise,
        jobs: args.jobs.max(1),
        ..GraspEvalOptions::default()
    };
    let started = std::time::Instant::now();
    let report = evaluate_grasps(&options, &|done, all| {
        eprintln!("[{:>6.1} s] {done}/{all} objects", started.elapsed().as_secs_f64());
    })?;
    write_file(&args.out, &report.to_markdown())?;
    let json_path = args.out.with_extension("json");
    write_file(&json_path, &serde_json::to_string_pretty(&report)?)?;
    for t in report.categories.iter().chain(std::iter::once(&report.overall)) {
        let f = t
            .held_fraction()
            .map_or("-".to_string(), |f| format!("{:.1} %", 100.0 * f));
        println!(
            "{:<10} objects {:>2} (with grasps {:>2})  held {:>3}/{:<3} {f}",
            t.category, t.objects, t.objects_with_grasps, t.held, t.trials
        );
    }
    println!("wrote {} and {}", args.out.display(), json_path.display());
    Ok(())
}
