//! The evaluation report: `report.json` (every number, seed and setting) and `report.md` (the
//! tables of the paper's Tables 1–2 with coverage beside them).
//!
//! **Owns:** the report's fields and layout. **Must not touch:** the metrics' definitions.
//! **Main types:** [`ReportContext`]; [`report_json`], [`report_markdown`], [`write_reports`].

use super::EvalError;
use super::protocol::{EvalOptions, EvalResults, is_pair_group};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The `format` field of `report.json`.
pub const REPORT_FORMAT: &str = "regrasp-placement-eval";
/// The `version` field of `report.json`.
pub const REPORT_VERSION: u32 = 1;

/// What the report records about how it was made.
#[derive(Clone, Debug)]
pub struct ReportContext {
    /// The command line.
    pub command: String,
    /// The dataset folder.
    pub data: PathBuf,
    /// The dataset's split.
    pub split: String,
    /// The dataset's generation seed.
    pub dataset_seed: u64,
    /// Per method, what it is (model file, candidate sampler...), as JSON.
    pub method_info: Vec<(String, serde_json::Value)>,
}

/// The full JSON report.
pub fn report_json(results: &EvalResults, options: &EvalOptions, ctx: &ReportContext) -> serde_json::Value {
    let methods: serde_json::Map<String, serde_json::Value> = results
        .methods
        .iter()
        .map(|(name, r)| {
            let mut v = serde_json::to_value(r).unwrap_or(serde_json::Value::Null);
            if let (Some(obj), Some((_, info))) = (v.as_object_mut(), ctx.method_info.iter().find(|(n, _)| n == name)) {
                obj.insert("method".into(), info.clone());
            }
            (name.clone(), v)
        })
        .collect();
    serde_json::json!({
        "format": REPORT_FORMAT,
        "version": REPORT_VERSION,
        "command": ctx.command,
        "data": ctx.data.display().to_string(),
        "split": ctx.split,
        "dataset_seed": ctx.dataset_seed,
        "generator_version": env!("CARGO_PKG_VERSION"),
        "options": {
            "rounds": options.rounds,
            "n": options.n,
            "threshold": options.threshold,
            "threshold_rule": "score > threshold, unrounded",
            "seed": options.seed,
            "pairs": options.pairs,
            "include_table": options.include_table,
            "validation_slice": options.validation_slice,
            "views": options.views,
            "diversity_translation_m": options.distinct.translation,
            "diversity_rotation_deg": options.distinct.rotation.to_degrees(),
            "judging": "StabilityJudge::judge once per accepted placement, Trial::nominal",
            "seed_rule": "round r: seed::derive(seed, \"round\", r); method m on item k: seed::derive(round_seed, m, k)",
            "averaging": "per category: pooled over pairs and rounds; accuracy over entries with >= 1 accepted; diversity over all entries; mean: unweighted over the pair categories with a defined value (accuracy) or all (diversity); coverage: pooled over all pair entries; std: population (ddof 0)",
        },
        "judge": options.judge.raw(),
        "round_seeds": results.round_seeds,
        "items": results.items,
        "methods": methods,
        "entries": results.entries,
    })
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_string(), |x| format!("{x:.digits$}"))
}

/// The Markdown report.
pub fn report_markdown(results: &EvalResults, options: &EvalOptions, ctx: &ReportContext) -> String {
    let mut s = String::new();
    s.push_str("# Placement evaluation\n\n");
    s.push_str(&format!("Command: `{}`\n\n", ctx.command));
    s.push_str(&format!(
        "Data: `{}` (split `{}`, generated with seed {}), {} items, {} rounds (seeds {:?}), n = {}, \
         accepted: score > {} (unrounded), each accepted placement judged once (nominal trial, judge \
         settings in report.json). Diversity: τ1 = {} m, τ2 = {:.0}°.\n\n",
        ctx.data.display(),
        ctx.split,
        ctx.dataset_seed,
        results.items.len(),
        options.rounds,
        results.round_seeds,
        options.n,
        options.threshold,
        options.distinct.translation,
        options.distinct.rotation.to_degrees(),
    ));
    s.push_str("## Summary (mean over the pair categories)\n\n");
    s.push_str(
        "| method | accuracy | ± over rounds | diversity | ± over rounds | settled diversity | coverage | \
         entries without accepted pose | categories without accuracy |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for (name, r) in &results.methods {
        let m = &r.summary;
        s.push_str(&format!(
            "| {name} | {} | {} | {:.2} | {:.2} | {:.2} | {:.3} | {} / {} | {} |\n",
            opt(m.mean_accuracy, 3),
            opt(r.accuracy_std_over_rounds, 3),
            m.mean_diversity,
            r.diversity_std_over_rounds,
            m.mean_diversity_settled,
            m.coverage,
            m.uncovered_entries,
            m.entries,
            if m.categories_without_accuracy.is_empty() {
                "none".to_string()
            } else {
                m.categories_without_accuracy.join(", ")
            },
        ));
    }
    let groups: BTreeSet<&String> = results.methods.iter().flat_map(|(_, r)| r.categories.keys()).collect();
    let mut ordered: Vec<&String> = groups.iter().copied().filter(|g| is_pair_group(g)).collect();
    ordered.extend(groups.iter().copied().filter(|g| !is_pair_group(g)));
    let table = |title: &str, cell: &dyn Fn(&super::metrics::CategorySummary) -> String| {
        let mut t = format!("\n## {title}\n\n| category |");
        for (name, _) in &results.methods {
            t.push_str(&format!(" {name} |"));
        }
        t.push_str("\n|---|");
        t.push_str(&"---|".repeat(results.methods.len()));
        t.push('\n');
        for g in &ordered {
            t.push_str(&format!("| {g} |"));
            for (_, r) in &results.methods {
                t.push_str(&format!(" {} |", r.categories.get(*g).map_or_else(|| "–".into(), cell)));
            }
            t.push('\n');
        }
        t
    };
    s.push_str(&table(
        "Accuracy per category (mean ± std over pairs and rounds with an accepted pose)",
        &|c| format!("{} ± {}", opt(c.accuracy, 3), opt(c.accuracy_std, 3)),
    ));
    s.push_str(&table(
        "Diversity per category (distinct stable predicted poses)",
        &|c| format!("{:.2} ± {:.2}", c.diversity, c.diversity_std),
    ));
    s.push_str(&table("Settled-pose diversity per category", &|c| {
        format!("{:.2}", c.diversity_settled)
    }));
    s.push_str(&table(
        "Coverage per category (entries with ≥ 1 accepted pose)",
        &|c| format!("{:.3} ({}/{})", c.coverage, c.covered, c.entries),
    ));
    s.push_str(&table(
        "Why accepted poses failed, per category (penetration / moved / tipped / support moved / not settled, of accepted)",
        &|c| {
            let f = &c.failures;
            let share = |n: usize| {
                if c.accepted == 0 {
                    "–".to_string()
                } else {
                    format!("{:.2}", n as f64 / c.accepted as f64)
                }
            };
            format!(
                "{} / {} / {} / {} / {}",
                share(f.penetration + f.non_finite),
                share(f.object_moved),
                share(f.object_rotated),
                share(f.support_moved),
                share(f.not_settled)
            )
        },
    ));
    s.push_str(
        "\nTable categories (`table-*`), when evaluated, are listed but not in the means. An entry is \
         one (pair, round).\n",
    );
    s
}

/// Writes `report.md` to `md_path` and `report.json` next to it (same stem, `.json`); returns the
/// JSON path.
pub fn write_reports(
    md_path: &Path,
    results: &EvalResults,
    options: &EvalOptions,
    ctx: &ReportContext,
) -> Result<PathBuf, EvalError> {
    let json_path = md_path.with_extension("json");
    if let Some(dir) = md_path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
            action: "create folder",
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let write = |path: &Path, text: String| {
        std::fs::write(path, text).map_err(|source| EvalError::Io {
            action: "write",
            path: path.to_path_buf(),
            source,
        })
    };
    let mut json = serde_json::to_string_pretty(&report_json(results, options, ctx)).unwrap_or_default();
    json.push('\n');
    write(&json_path, json)?;
    write(md_path, report_markdown(results, options, ctx))?;
    Ok(json_path)
}
