//! `regrasp eval placement`: the paper's Tables 1–2 protocol on a held-out dataset (docs/evaluation.md).
//!
//! **Owns:** the command's arguments and their validation as bad input, loading the methods,
//! the progress bar and the report files. **Must not touch:** the protocol and metrics
//! (`regrasp::eval`), the methods (`regrasp::placement`). **Main types:** `EvalArgs`.

use super::bad_input;
use super::learned_flags::LearnedFlags;
use anyhow::Context as _;
use regrasp::eval::data::Dataset;
use regrasp::eval::report::{ReportContext, write_reports};
use regrasp::eval::{EvalOptions, UnitDone, evaluate};
use regrasp::placement::Placer;
use regrasp::placement::baselines::RandomPlacer;
use regrasp::placement::cem::CemSettings;
use regrasp::placement::jiang::{CandidateSampler, JiangModel, JiangPlacer};
use regrasp::placement::learned::LearnedPlacer;
use regrasp::placement::models::{Backend, ModelSettings, model_dir};
use regrasp::sim::JudgeSettings;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `regrasp eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    #[command(subcommand)]
    what: EvalCommand,
}

/// What `regrasp eval` evaluates.
#[derive(clap::Subcommand, Debug)]
enum EvalCommand {
    /// Placement methods on a dataset's pairs: accuracy, diversity and coverage per category.
    Placement(PlacementArgs),
    /// Synthesised grasps on rendered partial clouds, executed and lifted in physics.
    Grasps(super::grasps::EvalGraspsArgs),
    /// The regrasp benchmark: a seeded suite of problems planned and verified in physics.
    Plan(super::eval_plan::EvalPlanArgs),
}

/// The method names `--methods` accepts (`jiang+heuristic` is another name of `heuristic`).
const METHODS: [&str; 4] = ["learned", "random", "jiang", "heuristic"];

/// File name of the Jiang et al. SVM in the models folder.
const JIANG_MODEL_FILE: &str = "jiang-svm.json";

#[derive(clap::Args, Debug)]
struct PlacementArgs {
    /// A dataset folder (`regrasp dataset generate --split test`).
    #[arg(long)]
    data: PathBuf,
    /// Comma-separated methods: learned, random, jiang, heuristic (= jiang+heuristic).
    #[arg(long, default_value = "learned,random,jiang,heuristic")]
    methods: String,
    /// Rounds (each with its own seed).
    #[arg(long, default_value_t = 5)]
    rounds: usize,
    /// Placements asked of each method per pair.
    #[arg(long, default_value_t = 128)]
    n: usize,
    /// Accepted: score > threshold (unrounded).
    #[arg(long, default_value_t = 0.8)]
    threshold: f64,
    /// Base seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Only the first N pairs (dataset order).
    #[arg(long)]
    pairs: Option<usize>,
    /// Also evaluate the table items (reported per category, not in the means).
    #[arg(long)]
    include_table: bool,
    /// The learned method's overlap check and pool.
    #[command(flatten)]
    learned: LearnedFlags,
    /// Only the items the training held out for validation (index % 10 == 9): tuning on the
    /// train split without the classifier's own training items.
    #[arg(long)]
    validation_slice: bool,
    /// Models folder (placement-*.onnx, manifest.json, jiang-svm.json); default: $REGRASP_MODELS
    /// or the crate's models/.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Inference engine of the learned method: tract (built in) or ort (needs the `ort` cargo
    /// feature and ORT_DYLIB_PATH).
    #[arg(long, default_value = "tract")]
    backend: Backend,
    /// Worker threads for placing and judging; results do not depend on it.
    #[arg(long, default_value_t = std::thread::available_parallelism().map_or(1, |n| n.get()))]
    jobs: usize,
    /// Judge settings TOML (docs/physics.md); the defaults when absent.
    #[arg(long)]
    judge_settings: Option<PathBuf>,
    /// The Markdown report; report.json is written next to it (same name, .json).
    #[arg(long)]
    out: PathBuf,
    /// Also write every accepted placement with its verdict to this JSON Lines file: the hard
    /// examples `tools/train/finetune.py` trains the classifier on (train split only).
    #[arg(long)]
    judged_out: Option<PathBuf>,
}

/// Runs the command.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    match args.what {
        EvalCommand::Placement(a) => run_placement(a),
        EvalCommand::Grasps(a) => super::grasps::run_eval(a),
        EvalCommand::Plan(a) => super::eval_plan::run(a),
    }
}

fn parse_methods(text: &str) -> anyhow::Result<Vec<&'static str>> {
    let mut out: Vec<&'static str> = Vec::new();
    for raw in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let name = if raw == "jiang+heuristic" { "heuristic" } else { raw };
        let Some(m) = METHODS.iter().find(|m| **m == name) else {
            anyhow::bail!(
                "--methods: unknown method `{raw}`, expected some of {}",
                METHODS.join(", ")
            );
        };
        if !out.contains(m) {
            out.push(m);
        }
    }
    if out.is_empty() {
        anyhow::bail!("--methods `{text}`: expected at least one of {}", METHODS.join(", "));
    }
    Ok(out)
}

fn run_placement(args: PlacementArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let names = parse_methods(&args.methods).map_err(bad_input)?;
    let dataset = Dataset::open(&args.data)
        .with_context(|| format!("--data {}", args.data.display()))
        .map_err(bad_input)?;
    let judge = match &args.judge_settings {
        Some(p) => JudgeSettings::load(p).map_err(bad_input)?,
        None => JudgeSettings::default(),
    };
    let options = EvalOptions {
        rounds: args.rounds,
        n: args.n,
        threshold: args.threshold,
        seed: args.seed,
        pairs: args.pairs,
        include_table: args.include_table,
        validation_slice: args.validation_slice,
        jobs: args.jobs,
        judge,
        ..EvalOptions::default()
    };
    let dir = model_dir(args.models.as_deref());
    let mut placers: Vec<(&'static str, Box<dyn Placer + Sync>, serde_json::Value)> = Vec::new();
    for name in names {
        let (placer, info): (Box<dyn Placer + Sync>, serde_json::Value) = match name {
            "random" => (
                Box::new(RandomPlacer),
                serde_json::json!({"score": "1 for every placement"}),
            ),
            "jiang" | "heuristic" => {
                let path = dir.join(JIANG_MODEL_FILE);
                let model = JiangModel::load(&path)
                    .with_context(|| format!("method {name}"))
                    .map_err(bad_input)?;
                let candidates = if name == "jiang" {
                    CandidateSampler::Random
                } else {
                    CandidateSampler::Heuristic
                };
                let info = serde_json::json!({
                    "model": path.display().to_string(),
                    "candidates": format!("{candidates:?}"),
                    "candidate_count": regrasp::placement::jiang::CANDIDATES,
                    "support_vectors": model.support_vectors.len(),
                    "training": model.training,
                });
                (Box::new(JiangPlacer { model, candidates }), info)
            }
            _ => {
                let cem = CemSettings::default();
                let placer = LearnedPlacer::load(
                    &dir,
                    &ModelSettings {
                        backend: args.backend,
                        ..ModelSettings::default()
                    },
                    cem,
                )
                .with_context(|| format!("method learned, models {}", dir.display()))
                .map_err(bad_input)?;
                let placer = args
                    .learned
                    .apply(placer)
                    .with_context(|| "method learned".to_string())
                    .map_err(bad_input)?;
                let oversampling = placer.oversampling();
                let overlap = placer.overlap().copied();
                let cem = *placer.cem();
                (
                    Box::new(placer),
                    serde_json::json!({"models": dir.display().to_string(), "backend": format!("{:?}", args.backend), "cem": format!("{cem:?}"), "overlap": overlap, "oversampling": oversampling}),
                )
            }
        };
        placers.push((name, placer, info));
    }
    let methods: Vec<(&str, &(dyn Placer + Sync))> = placers.iter().map(|(n, p, _)| (*n, p.as_ref())).collect();

    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} (round, pair, method), ETA {eta_precise} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let on_progress = |u: UnitDone<'_>| {
        bar.set_length(u.total as u64);
        bar.set_position(u.done as u64);
        bar.set_message(format!("round {} {} {}", u.round, u.item, u.method));
    };
    let results = evaluate(&dataset, &methods, &options, &on_progress);
    bar.finish_and_clear();
    let results = results.map_err(|e| match e {
        regrasp::eval::EvalError::BadOption { .. } | regrasp::eval::EvalError::NoItems { .. } => bad_input(e),
        other => anyhow::Error::new(other).context(format!("evaluating {}", args.data.display())),
    })?;
    let ctx = ReportContext {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        data: args.data.clone(),
        split: dataset.split.clone(),
        dataset_seed: dataset.seed,
        method_info: placers.iter().map(|(n, _, i)| (n.to_string(), i.clone())).collect(),
    };
    let json = write_reports(&args.out, &results, &options, &ctx)?;
    if let Some(path) = &args.judged_out {
        let lines = write_judged(path, &results.entries)?;
        println!("wrote {lines} judged placements to {}", path.display());
    }
    for (name, r) in &results.methods {
        let m = &r.summary;
        println!(
            "{name}: accuracy {} diversity {:.2} (settled {:.2}) coverage {:.3} ({} of {} entries without an accepted pose)",
            m.mean_accuracy
                .map_or_else(|| "undefined".to_string(), |a| format!("{a:.3}")),
            m.mean_diversity,
            m.mean_diversity_settled,
            m.coverage,
            m.uncovered_entries,
            m.entries
        );
    }
    println!(
        "{} items x {} rounds x {} methods in {:.1} s; wrote {} and {}",
        results.items.len(),
        options.rounds,
        methods.len(),
        started.elapsed().as_secs_f64(),
        args.out.display(),
        json.display()
    );
    Ok(())
}

/// Writes the accepted placements of `entries` as JSON Lines, one per placement: item name and
/// index, category, method, round, score, `object_in_support` (16 numbers, a 4 × 4 matrix
/// row-major), the verdict
/// and the failure (`null` when stable). Returns the number of lines.
fn write_judged(path: &std::path::Path, entries: &[regrasp::eval::protocol::EntryResult]) -> anyhow::Result<usize> {
    use std::io::Write;
    let file = std::fs::File::create(path).with_context(|| format!("--judged-out {}", path.display()))?;
    let mut out = std::io::BufWriter::new(file);
    let mut lines = 0;
    for e in entries {
        for j in &e.judged {
            let Some((stable, _)) = j.verdict else { continue };
            let line = serde_json::json!({
                "item": e.name,
                "index": e.item,
                "group": e.group,
                "method": e.method,
                "round": e.round,
                "score": j.score,
                "object_in_support": regrasp::geometry::pose_to_row_major(&j.object_in_support),
                "stable": stable,
                "failure": j.failure.map(|f| format!("{f:?}")),
            });
            writeln!(out, "{line}").with_context(|| format!("writing {}", path.display()))?;
            lines += 1;
        }
    }
    out.flush().with_context(|| format!("writing {}", path.display()))?;
    Ok(lines)
}
