//! `regrasp train`: trains the classical baselines' models; today the Jiang et al. SVM.
//!
//! **Owns:** the command's arguments, the train/validation/calibration split of the training
//! data, the report printed. **Must not touch:** the features and the SVM (`placement::jiang`),
//! the dataset format (`eval::data`). **Main types:** `TrainArgs`, `TrainCommand`.

use super::bad_input;
use anyhow::Context as _;
use rand::seq::SliceRandom as _;
use regrasp::eval::data::Dataset;
use regrasp::placement::jiang::{self, Sample, SceneFeatures, TrainSettings};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `regrasp train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    #[command(subcommand)]
    model: TrainCommand,
}

/// The models `regrasp train` can train.
#[derive(clap::Subcommand, Debug)]
pub enum TrainCommand {
    /// The Jiang et al. (ICRA 2012) SVM on hand-crafted features, from a TRAIN-split dataset.
    Jiang(JiangArgs),
}

/// Arguments of `regrasp train jiang`.
#[derive(clap::Args, Debug)]
pub struct JiangArgs {
    /// A dataset folder of the train split (`regrasp dataset generate --split train`).
    #[arg(long)]
    data: PathBuf,
    /// The model file to write.
    #[arg(long, default_value = "models/jiang-svm.json")]
    out: PathBuf,
    /// Seed of the subsampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Samples the SVM is trained on (a seeded subsample of the training items' candidates).
    #[arg(long, default_value_t = 4000)]
    max_samples: usize,
    /// Separate samples the Platt logistic is fitted on.
    #[arg(long, default_value_t = 2000)]
    calibration_samples: usize,
    /// SVM box constraint C.
    #[arg(long, default_value_t = 1.0)]
    c: f64,
    /// Gaussian kernel width eps (exp(-d²/eps) on standardised features); default: the number of
    /// features.
    #[arg(long)]
    eps: Option<f64>,
    /// Accept a dataset of the test split (for smoke tests only; never for a reported model).
    #[arg(long)]
    allow_test_split: bool,
}

/// Runs the command.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    match args.model {
        TrainCommand::Jiang(a) => run_jiang(a),
    }
}

struct ItemSamples {
    index: usize,
    samples: Vec<Sample>,
}

fn run_jiang(args: JiangArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    if args.max_samples < 2 || args.calibration_samples < 2 {
        return Err(bad_input(anyhow::anyhow!(
            "--max-samples {} / --calibration-samples {}: expected at least 2",
            args.max_samples,
            args.calibration_samples
        )));
    }
    if !(args.c.is_finite() && args.c > 0.0) || args.eps.is_some_and(|e| !(e.is_finite() && e > 0.0)) {
        return Err(bad_input(anyhow::anyhow!(
            "--c {} / --eps {:?}: expected positive numbers",
            args.c,
            args.eps
        )));
    }
    let dataset = Dataset::open(&args.data)
        .with_context(|| format!("--data {}", args.data.display()))
        .map_err(bad_input)?;
    if dataset.split != "train" && !args.allow_test_split {
        return Err(bad_input(anyhow::anyhow!(
            "--data {} is of split `{}`; the Jiang SVM is trained on the train split only",
            args.data.display(),
            dataset.split
        )));
    }
    let mut items = Vec::new();
    let mut incomplete = 0usize;
    let mut dropped_stable_without_contact = 0usize;
    for entry in &dataset.items {
        if !dataset.is_complete(entry) {
            incomplete += 1;
            continue;
        }
        let clouds = dataset.clouds(entry)?;
        let cands = dataset.candidates(entry)?;
        let query = clouds.query(&[0, 1])?;
        let scene = SceneFeatures::new(&query)?;
        let mut samples = Vec::with_capacity(cands.poses.len());
        for i in 0..cands.poses.len() {
            // The paper's classifier filter: drop stable poses without support contact.
            if cands.stable[i] && cands.contact[i] == 0 {
                dropped_stable_without_contact += 1;
                continue;
            }
            samples.push(Sample {
                features: scene.features(&clouds.world_transform(&cands.poses[i])),
                stable: cands.stable[i],
            });
        }
        items.push(ItemSamples {
            index: entry.index,
            samples,
        });
    }
    let feature_time = start.elapsed().as_secs_f64();
    let is_val = |i: &ItemSamples| i.index % 10 == 9;
    let val: Vec<Sample> = items
        .iter()
        .filter(|i| is_val(i))
        .flat_map(|i| i.samples.clone())
        .collect();
    let mut pool: Vec<Sample> = items
        .iter()
        .filter(|i| !is_val(i))
        .flat_map(|i| i.samples.clone())
        .collect();
    let pool_size = pool.len();
    let mut rng = regrasp::seed::rng(args.seed, "jiang-subsample", 0);
    pool.shuffle(&mut rng);
    let n_svm = args.max_samples.min(pool.len() * 2 / 3);
    let n_cal = args.calibration_samples.min(pool.len() - n_svm);
    let (svm, rest) = pool.split_at(n_svm);
    let cal = &rest[..n_cal];
    let settings = TrainSettings {
        c: args.c,
        eps: args.eps,
        ..TrainSettings::default()
    };
    let positives = |s: &[Sample]| s.iter().filter(|x| x.stable).count();
    let info = serde_json::json!({
        "data": args.data.display().to_string(),
        "split": dataset.split,
        "dataset_seed": dataset.seed,
        "generator_version": env!("CARGO_PKG_VERSION"),
        "items_in_manifest": dataset.items.len(),
        "items_used": items.len(),
        "items_incomplete_skipped": incomplete,
        "validation_rule": "items with index % 10 == 9 (never used for fitting)",
        "validation_items": items.iter().filter(|i| is_val(i)).count(),
        "query_views": [0, 1],
        "filter": "candidates with stable == 1 and contact == 0 dropped",
        "dropped_stable_without_contact": dropped_stable_without_contact,
        "training_pool": pool_size,
        "seed": args.seed,
        "subsample_rule": "shuffle the training pool with seed::rng(seed, \"jiang-subsample\", 0); first max_samples for the SVM, the next calibration_samples for Platt",
        "svm_samples": svm.len(),
        "svm_stable": positives(svm),
        "calibration_samples": cal.len(),
        "calibration_stable": positives(cal),
        "settings": settings,
    });
    let fit_start = Instant::now();
    let mut model = jiang::train(svm, cal, &settings, info)?;
    let fit_time = fit_start.elapsed().as_secs_f64();
    let probs: Vec<(f64, f64, bool)> = val
        .iter()
        .map(|s| {
            let d = model.decision(&s.features);
            (d, model.probability_of_decision(d), s.stable)
        })
        .collect();
    let n_val = probs.len().max(1) as f64;
    let acc_decision = probs.iter().filter(|(d, _, y)| (*d >= 0.0) == *y).count() as f64 / n_val;
    let acc_platt = probs.iter().filter(|(_, p, y)| (*p > 0.5) == *y).count() as f64 / n_val;
    let accepted: Vec<&(f64, f64, bool)> = probs.iter().filter(|(_, p, _)| *p > 0.8).collect();
    let precision_08 =
        (!accepted.is_empty()).then(|| accepted.iter().filter(|(_, _, y)| *y).count() as f64 / accepted.len() as f64);
    let base_rate = probs.iter().filter(|(_, _, y)| *y).count() as f64 / n_val;
    let validation = serde_json::json!({
        "samples": probs.len(),
        "stable_fraction": base_rate,
        "accuracy_decision": acc_decision,
        "accuracy_platt_0.5": acc_platt,
        "accepted_fraction_0.8": accepted.len() as f64 / n_val,
        "precision_0.8": precision_08,
    });
    if let Some(obj) = model.training.as_object_mut() {
        obj.insert("support_vectors".into(), model.support_vectors.len().into());
        obj.insert("validation".into(), validation.clone());
        obj.insert(
            "feature_seconds".into(),
            serde_json::json!((feature_time * 10.0).round() / 10.0),
        );
        obj.insert(
            "fit_seconds".into(),
            serde_json::json!((fit_time * 10.0).round() / 10.0),
        );
    }
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    model.save(&args.out)?;
    println!(
        "jiang svm: {} items ({} incomplete skipped), {} svm + {} calibration samples of {} ({} stable in svm), \
         {} support vectors; validation ({} samples, {:.1}% stable): accuracy {:.3} (decision), {:.3} (p > 0.5), \
         accepted at p > 0.8: {:.1}%, precision {}; features {:.1} s, fit {:.1} s; wrote {}",
        items.len(),
        incomplete,
        svm.len(),
        cal.len(),
        pool_size,
        positives(svm),
        model.support_vectors.len(),
        probs.len(),
        100.0 * base_rate,
        acc_decision,
        acc_platt,
        100.0 * accepted.len() as f64 / n_val,
        precision_08.map_or_else(|| "undefined".to_string(), |p| format!("{p:.3}")),
        feature_time,
        fit_time,
        args.out.display()
    );
    Ok(())
}
