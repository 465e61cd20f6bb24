//! `regrasp place`: predicts stable placements of an object cloud on a support cloud and writes
//! the accepted ones as `regrasp judge` reads them, with their scores beside.
//!
//! **Owns:** the command's arguments, the PLY-to-query step, the acceptance threshold, the output
//! files (`--out`: JSON list of row-major 4×4 matrices; `--scores`: the scores and run facts).
//! **Must not touch:** the placement methods themselves (`regrasp::placement`); it only calls them.
//!
//! **Main types:** [`PlaceArgs`], [`Method`]; function [`run`].

use super::bad_input;
use super::learned_flags::LearnedFlags;
use anyhow::Context as _;
use regrasp::geometry::{Frame, PointCloud, Pose, pose_from_row_major, pose_to_row_major};
use regrasp::placement::baselines::{HeuristicPlacer, RandomPlacer};
use regrasp::placement::cem::CemSettings;
use regrasp::placement::jiang::{CandidateSampler, JiangModel, JiangPlacer};
use regrasp::placement::learned::LearnedPlacer;
use regrasp::placement::models::{Backend, DEFAULT_CLASSIFIER_BATCH, ModelSettings, model_dir};
use regrasp::placement::{PlacementError, PlacementQuery, Placer};
use regrasp::seed;
use std::path::{Path, PathBuf};

/// A placement method.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Proposal network + CEM refinement scored by the stability classifier.
    Learned,
    /// The paper's Random baseline (score 1 for every pose).
    Random,
    /// Jiang et al.: random candidates scored by the SVM (`--jiang-model`).
    Jiang,
    /// Jiang et al. + heuristic: the paper's heuristic candidates scored by the SVM.
    Heuristic,
    /// The heuristic candidates alone, score 1 (no classifier).
    HeuristicSampler,
}

/// Arguments of `regrasp place`.
#[derive(clap::Args, Debug)]
pub struct PlaceArgs {
    /// The object's cloud (PLY, vertices only are read), world frame, m.
    #[arg(long)]
    object: PathBuf,
    /// The support's cloud (PLY), same frame as the object's.
    #[arg(long)]
    support: PathBuf,
    /// Placements to propose (the learned method: noise rows; baselines: candidates).
    #[arg(long, default_value_t = 128)]
    n: usize,
    /// The method.
    #[arg(long, value_enum, default_value_t = Method::Learned)]
    method: Method,
    /// A pose is accepted (written to `--out`) when its score is strictly above this, in [0, 1).
    #[arg(long, default_value_t = 0.8)]
    threshold: f64,
    /// Base seed; the method draws from `seed::rng(seed, "place", 0)`.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Model folder (manifest.json + the two ONNX files); default `$REGRASP_MODELS`, else the
    /// crate's `models/`.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Inference back end of the learned method: tract, or ort (needs a build with `--features
    /// ort` and ORT_DYLIB_PATH).
    #[arg(long, default_value = "tract")]
    backend: Backend,
    /// Classifier mini-batch (candidates per network call) of the learned method.
    #[arg(long, default_value_t = DEFAULT_CLASSIFIER_BATCH)]
    batch: usize,
    /// CEM generations of the learned method (0: score the proposals only).
    #[arg(long, default_value_t = CemSettings::default().iterations)]
    cem_iterations: usize,
    /// CEM candidates per proposal and generation.
    #[arg(long, default_value_t = CemSettings::default().population)]
    cem_population: usize,
    /// The learned method's overlap check and pool.
    #[command(flatten)]
    learned: LearnedFlags,
    /// The Jiang SVM model file of `jiang` and `heuristic`; default `<models>/jiang-svm.json`.
    #[arg(long)]
    jiang_model: Option<PathBuf>,
    /// The object's pose in the world when its cloud was observed (16 comma-separated numbers of
    /// a row-major 4×4 matrix); default identity.
    #[arg(long, value_parser = parse_pose)]
    object_in_world: Option<Pose>,
    /// The support's pose in the world (16 comma-separated numbers, row-major); default identity.
    #[arg(long, value_parser = parse_pose)]
    support_in_world: Option<Pose>,
    /// Output: a JSON list of the accepted poses, best score first, each the 16 numbers of the
    /// row-major 4×4 matrix of the object in the support's frame,
    /// `support_in_world⁻¹ · T · object_in_world` (T: the world-frame motion of the observed
    /// object; with both poses at the identity, T itself), as `regrasp judge --poses` reads.
    #[arg(long)]
    out: PathBuf,
    /// Output: the scores, a JSON object `{method, seed, n, threshold, accepted, scores,
    /// rejected_scores, ...}` where `scores[i]` is the score of pose i of `--out`; default: `--out`
    /// with `.json` replaced by `.scores.json`.
    #[arg(long)]
    scores: Option<PathBuf>,
}

fn parse_pose(text: &str) -> Result<Pose, String> {
    let numbers: Result<Vec<f64>, _> = text.split(',').map(|s| s.trim().parse::<f64>()).collect();
    let numbers = numbers.map_err(|e| format!("`{text}`: {e}, expected 16 comma-separated numbers"))?;
    let m: [f64; 16] = numbers
        .try_into()
        .map_err(|v: Vec<f64>| format!("{} numbers, expected 16 (a row-major 4x4 matrix)", v.len()))?;
    pose_from_row_major(&m).map_err(|e| e.to_string())
}

/// Reads a PLY cloud as world-frame points; an unreadable file or one without points is bad input.
fn read_cloud(path: &Path, which: &str) -> anyhow::Result<PointCloud> {
    let data = regrasp::geometry::ply::read_ply(path)
        .map_err(bad_input)
        .with_context(|| format!("the {which} cloud"))?;
    let points: Vec<nalgebra::Point3<f32>> = data
        .vertices
        .iter()
        .filter(|p| p.coords.iter().all(|v| v.is_finite()))
        .map(|p| p.cast::<f32>())
        .collect();
    if points.is_empty() {
        return Err(bad_input(anyhow::anyhow!(
            "the {which} cloud {} has no finite points ({} vertices), expected at least one",
            path.display(),
            data.vertices.len()
        )));
    }
    Ok(PointCloud::new(Frame::world(), points))
}

fn scores_path(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = name.strip_suffix(".json").unwrap_or(&name);
    out.with_file_name(format!("{stem}.scores.json"))
}

fn write_json(path: &Path, value: &serde_json::Value) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}

/// Builds the method; model files that are missing or corrupt are bad input.
fn placer(args: &PlaceArgs) -> anyhow::Result<Box<dyn Placer>> {
    let dir = model_dir(args.models.as_deref());
    let jiang = |candidates| -> anyhow::Result<Box<dyn Placer>> {
        let path = args.jiang_model.clone().unwrap_or_else(|| dir.join("jiang-svm.json"));
        let model = JiangModel::load(&path).map_err(bad_input)?;
        Ok(Box::new(JiangPlacer { model, candidates }))
    };
    Ok(match args.method {
        Method::Random => Box::new(RandomPlacer),
        Method::HeuristicSampler => Box::new(HeuristicPlacer),
        Method::Jiang => jiang(CandidateSampler::Random)?,
        Method::Heuristic => jiang(CandidateSampler::Heuristic)?,
        Method::Learned => {
            let settings = ModelSettings {
                backend: args.backend,
                classifier_batch: args.batch,
                ..ModelSettings::default()
            };
            let cem = CemSettings {
                iterations: args.cem_iterations,
                population: args.cem_population,
                elites: CemSettings::default().elites.min(args.cem_population.max(1)),
                ..CemSettings::default()
            };
            let placer = LearnedPlacer::load(&dir, &settings, cem).map_err(|e| match e {
                PlacementError::Model(_) | PlacementError::BadSetting { .. } => bad_input(e),
                other => other.into(),
            })?;
            Box::new(args.learned.apply(placer).map_err(bad_input)?)
        }
    })
}

/// Runs the command.
pub fn run(args: PlaceArgs) -> anyhow::Result<()> {
    if !(args.threshold.is_finite() && (0.0..1.0).contains(&args.threshold)) {
        return Err(bad_input(anyhow::anyhow!(
            "--threshold {}, expected a number in [0, 1)",
            args.threshold
        )));
    }
    if args.n == 0 || args.batch == 0 {
        return Err(bad_input(anyhow::anyhow!(
            "--n {} --batch {}, expected both at least 1",
            args.n,
            args.batch
        )));
    }
    let query = PlacementQuery {
        object: read_cloud(&args.object, "object")?,
        support: read_cloud(&args.support, "support")?,
    };
    let placer = placer(&args)?;
    let mut rng = seed::rng(args.seed, "place", 0);
    let start = std::time::Instant::now();
    let mut scored = placer.place(&query, args.n, &mut rng)?;
    let elapsed = start.elapsed();
    // Best first; equal scores keep the method's order.
    scored.sort_by(|a, b| b.score.total_cmp(&a.score));
    let object_in_world = args.object_in_world.unwrap_or_else(Pose::identity);
    let support_in_world_inv = args.support_in_world.unwrap_or_else(Pose::identity).inverse();
    let (accepted, rejected): (Vec<_>, Vec<_>) = scored.iter().partition(|s| s.score > args.threshold);
    let poses: Vec<serde_json::Value> = accepted
        .iter()
        .map(|s| {
            serde_json::json!(pose_to_row_major(
                &(support_in_world_inv * s.placement * object_in_world)
            ))
        })
        .collect();
    write_json(&args.out, &serde_json::Value::Array(poses))?;
    let scores_file = args.scores.clone().unwrap_or_else(|| scores_path(&args.out));
    write_json(
        &scores_file,
        &serde_json::json!({
            "method": placer.name(),
            "seed": args.seed,
            "n": args.n,
            "threshold": args.threshold,
            "proposed": scored.len(),
            "accepted": accepted.len(),
            "scores": accepted.iter().map(|s| s.score).collect::<Vec<_>>(),
            "rejected_scores": rejected.iter().map(|s| s.score).collect::<Vec<_>>(),
            "poses_file": args.out.display().to_string(),
            "seconds": elapsed.as_secs_f64(),
        }),
    )?;
    println!(
        "{}: {} of {} placements above {} -> {} (scores: {}), {:.3} s",
        placer.name(),
        accepted.len(),
        scored.len(),
        args.threshold,
        args.out.display(),
        scores_file.display(),
        elapsed.as_secs_f64()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_file_sits_beside_the_poses() {
        assert_eq!(
            scores_path(Path::new("a/poses.json")),
            PathBuf::from("a/poses.scores.json")
        );
        assert_eq!(scores_path(Path::new("out")), PathBuf::from("out.scores.json"));
    }

    #[test]
    fn poses_parse_from_sixteen_numbers() {
        let p = parse_pose("1,0,0,0.1, 0,1,0,0.2, 0,0,1,0.3, 0,0,0,1").unwrap();
        assert_eq!(p.translation.vector, nalgebra::Vector3::new(0.1, 0.2, 0.3));
        assert!(parse_pose("1,0,0").unwrap_err().contains("3 numbers"));
        assert!(parse_pose("2,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1").is_err());
    }
}
