//! The evaluation loop: rounds × pairs × methods, each method placing on clouds only, each
//! accepted placement judged once in physics, then the averaging of [`super::metrics`].
//!
//! **Owns:** which items are evaluated, the query of an item, the seeds of every round and
//! method, the parallel judging (results independent of the number of workers).
//! **Must not touch:** the methods' internals, the judge's physics.
//! **Main types:** [`EvalOptions`], [`evaluate`], [`EvalResults`], [`MethodReport`].

use super::EvalError;
use super::data::{Dataset, DatasetEntry, ItemClouds};
use super::metrics::{CategorySummary, DistinctThresholds, Failure, Judged, MethodSummary, PairOutcome, mean_std};
use crate::placement::{PlacementQuery, Placer};
use crate::seed;
use crate::shapes::{Category, Shape, Split};
use crate::sim::{JudgeSettings, StabilityJudge, Trial};
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The settings of one evaluation run.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Rounds; round `r` seeds everything from `seed::derive(seed, "round", r)`.
    pub rounds: usize,
    /// Placements asked of each method per query.
    pub n: usize,
    /// A placement is accepted when its score is strictly greater (unrounded).
    pub threshold: f64,
    /// The base seed.
    pub seed: u64,
    /// Evaluate only the first N selected items (in dataset order); `None`: all.
    pub pairs: Option<usize>,
    /// Also evaluate the table items (object or support on the bare table).
    pub include_table: bool,
    /// Only the items of the training's validation slice ([`is_validation_item`]).
    pub validation_slice: bool,
    /// Worker threads for placing and judging (≥ 1); results do not depend on it.
    pub jobs: usize,
    /// The views concatenated into each query cloud (the paper: 0 and 1).
    pub views: Vec<usize>,
    /// The judge's settings.
    pub judge: JudgeSettings,
    /// Diversity thresholds.
    pub distinct: DistinctThresholds,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            rounds: 5,
            n: 128,
            threshold: 0.8,
            seed: 0,
            pairs: None,
            include_table: false,
            validation_slice: false,
            jobs: 1,
            views: vec![0, 1],
            judge: JudgeSettings::default(),
            distinct: DistinctThresholds::default(),
        }
    }
}

/// The seed of round `r`.
pub fn round_seed(base: u64, round: usize) -> u64 {
    seed::derive(base, "round", round as u64)
}

/// The seed of method `method` on item `index` in a round (`seed::rng` of it is the method's RNG).
pub fn method_seed(round_seed: u64, method: &str, index: usize) -> u64 {
    seed::derive(round_seed, method, index as u64)
}

/// The result of one (method, round, item).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EntryResult {
    /// Method name.
    pub method: String,
    /// Round index.
    pub round: usize,
    /// Item index in the dataset.
    pub item: usize,
    /// Item folder name.
    pub name: String,
    /// Category (group) name, e.g. `mug-fork`.
    pub group: String,
    /// The seed of the method's RNG for this entry.
    pub seed: u64,
    /// The counts.
    #[serde(flatten)]
    pub outcome: PairOutcome,
    /// stable / accepted; `null` when nothing was accepted.
    pub accuracy: Option<f64>,
    /// Every placement of the entry with its verdict, in the method's order (not in report.json:
    /// `regrasp eval placement --judged-out` writes the accepted ones, hard examples for training).
    #[serde(skip)]
    pub judged: Vec<Judged>,
}

/// A method's numbers in one round.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RoundSummary {
    /// Round index.
    pub round: usize,
    /// The round's seed.
    pub seed: u64,
    /// The round's headline numbers.
    #[serde(flatten)]
    pub summary: MethodSummary,
}

/// Everything reported about one method.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MethodReport {
    /// Headline numbers over all rounds (the paper's pair categories only).
    #[serde(flatten)]
    pub summary: MethodSummary,
    /// Population std over rounds of the per-round mean accuracy (rounds with one defined).
    pub accuracy_std_over_rounds: Option<f64>,
    /// Population std over rounds of the per-round mean diversity.
    pub diversity_std_over_rounds: f64,
    /// Population std over rounds of the per-round coverage.
    pub coverage_std_over_rounds: f64,
    /// Per category (every evaluated group, table groups included when evaluated), pooled over
    /// pairs and rounds.
    pub categories: BTreeMap<String, CategorySummary>,
    /// Per round.
    pub per_round: Vec<RoundSummary>,
}

/// The results of [`evaluate`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EvalResults {
    /// The seed of each round.
    pub round_seeds: Vec<u64>,
    /// The evaluated items (index, name, group).
    pub items: Vec<DatasetEntry>,
    /// Per method, in the order given.
    pub methods: Vec<(String, MethodReport)>,
    /// Every (method, round, item) entry, in (round, item, method) order.
    pub entries: Vec<EntryResult>,
}

/// Reported after each finished (round, item, method) unit.
#[derive(Clone, Debug)]
pub struct UnitDone<'a> {
    /// Units finished so far.
    pub done: usize,
    /// Units in all.
    pub total: usize,
    /// The method.
    pub method: &'a str,
    /// The item's name.
    pub item: &'a str,
    /// The round.
    pub round: usize,
}

/// Parses `<category>-<split>-<index>` and builds the catalogue shape; `table` is `None`.
pub fn shape_by_name(name: &str) -> Result<Option<Shape>, EvalError> {
    if name == "table" {
        return Ok(None);
    }
    let bad = || EvalError::InstanceName { name: name.into() };
    let mut parts = name.rsplitn(3, '-');
    let index: usize = parts.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
    let split: Split = parts.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
    let category: Category = parts.next().and_then(|s| s.parse().ok()).ok_or_else(bad)?;
    crate::shapes::build(category, split, index)
        .map(Some)
        .map_err(|source| EvalError::Shape {
            name: name.into(),
            source: Box::new(source),
        })
}

/// Whether a train-split item is in the slice `tools/train` holds out for validation
/// (`data.py`'s `is_validation`): index % 10 == 9.
pub fn is_validation_item(index: usize) -> bool {
    index % 10 == 9
}

/// The items an evaluation covers: pairs (and table items if asked), of the validation slice if
/// asked, the first `pairs` of them.
pub fn select_items(dataset: &Dataset, options: &EvalOptions) -> Result<Vec<DatasetEntry>, EvalError> {
    let mut items: Vec<DatasetEntry> = dataset
        .items
        .iter()
        .filter(|e| e.is_pair() || options.include_table)
        .filter(|e| !options.validation_slice || is_validation_item(e.index))
        .cloned()
        .collect();
    if let Some(n) = options.pairs {
        items.truncate(n);
    }
    if items.is_empty() {
        return Err(EvalError::NoItems {
            path: dataset.root.clone(),
            what: format!(
                "{} items in the manifest, include_table = {}, validation_slice = {}, pairs = {:?}",
                dataset.items.len(),
                options.include_table,
                options.validation_slice,
                options.pairs
            ),
        });
    }
    Ok(items)
}

struct Prepared {
    entry: DatasetEntry,
    clouds: ItemClouds,
    query: PlacementQuery,
    support: Option<Shape>,
    object: Shape,
}

fn check_options(options: &EvalOptions) -> Result<(), EvalError> {
    let bad = |field, value: String, expected| Err(EvalError::BadOption { field, value, expected });
    if options.rounds == 0 {
        return bad("--rounds", options.rounds.to_string(), "at least 1");
    }
    if options.n == 0 {
        return bad("--n", options.n.to_string(), "at least 1");
    }
    if !options.threshold.is_finite() {
        return bad("--threshold", options.threshold.to_string(), "a finite number");
    }
    if options.jobs == 0 {
        return bad("--jobs", options.jobs.to_string(), "at least 1");
    }
    if options.pairs == Some(0) {
        return bad("--pairs", "0".into(), "at least 1");
    }
    Ok(())
}

/// Runs the protocol: for every round, selected item and method, the method places `n` times on
/// the item's clouds (views `options.views` concatenated, world frame) with its own seeded RNG;
/// every placement with score > threshold is converted to `object_in_support` and judged once
/// ([`Trial::nominal`]); the counts are averaged as [`super::metrics`] defines. `progress` is
/// called after each unit, from worker threads.
pub fn evaluate(
    dataset: &Dataset,
    methods: &[(&str, &(dyn Placer + Sync))],
    options: &EvalOptions,
    progress: &(dyn Fn(UnitDone<'_>) + Sync),
) -> Result<EvalResults, EvalError> {
    check_options(options)?;
    let items = select_items(dataset, options)?;
    let mut prepared = Vec::with_capacity(items.len());
    for entry in &items {
        if !dataset.is_complete(entry) {
            return Err(EvalError::IncompleteItem {
                path: dataset.item_dir(entry),
            });
        }
        let clouds = dataset.clouds(entry)?;
        let query = clouds.query(&options.views)?;
        prepared.push(Prepared {
            support: shape_by_name(&entry.support)?,
            object: shape_by_name(&entry.object)?.ok_or_else(|| EvalError::InstanceName {
                name: entry.object.clone(),
            })?,
            entry: entry.clone(),
            clouds,
            query,
        });
    }
    let round_seeds: Vec<u64> = (0..options.rounds).map(|r| round_seed(options.seed, r)).collect();
    let judge = StabilityJudge::new(options.judge.clone());
    let (n_items, n_methods) = (prepared.len(), methods.len());
    let total = options.rounds * n_items * n_methods;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<Result<EntryResult, EvalError>>>> = Mutex::new((0..total).map(|_| None).collect());
    let work = || {
        loop {
            let u = next.fetch_add(1, Ordering::Relaxed);
            if u >= total {
                break;
            }
            let (round, rest) = (u / (n_items * n_methods), u % (n_items * n_methods));
            let (item, m) = (&prepared[rest / n_methods], rest % n_methods);
            let (name, placer) = methods[m];
            let result = run_unit(item, name, placer, round, round_seeds[round], &judge, options);
            if let Ok(mut s) = slots.lock() {
                s[u] = Some(result);
            }
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(UnitDone {
                done: d,
                total,
                method: name,
                item: &item.entry.name,
                round,
            });
        }
    };
    std::thread::scope(|s| {
        for _ in 1..options.jobs.min(total.max(1)) {
            s.spawn(work);
        }
        work();
    });
    let slots = slots.into_inner().unwrap_or_else(|p| p.into_inner());
    let mut entries = Vec::with_capacity(total);
    for slot in slots.into_iter().flatten() {
        entries.push(slot?);
    }
    let methods_out = methods
        .iter()
        .map(|(name, _)| (name.to_string(), method_report(name, &entries, &round_seeds)))
        .collect();
    Ok(EvalResults {
        round_seeds,
        items,
        methods: methods_out,
        entries,
    })
}

fn run_unit(
    item: &Prepared,
    method: &str,
    placer: &(dyn Placer + Sync),
    round: usize,
    round_seed: u64,
    judge: &StabilityJudge,
    options: &EvalOptions,
) -> Result<EntryResult, EvalError> {
    let seed = method_seed(round_seed, method, item.entry.index);
    let mut rng = <seed::Rng as rand::SeedableRng>::seed_from_u64(seed);
    let placements = placer
        .place(&item.query, options.n, &mut rng)
        .map_err(|source| EvalError::Placement {
            method: method.into(),
            item: item.entry.name.clone(),
            source: Box::new(source),
        })?;
    let mut judged = Vec::with_capacity(placements.len());
    for (i, p) in placements.iter().enumerate() {
        let object_in_support = item.clouds.object_in_support(&p.placement);
        let accepted = p.score > options.threshold;
        let verdict = if accepted {
            match judge.judge(
                item.support.as_ref(),
                &item.object,
                &object_in_support,
                &Trial::nominal(),
            ) {
                Ok(v) => Some((v.stable, v.settled_object_in_support, Failure::of(&v.reason))),
                // A non-finite placement is the method's fault: accepted and not stable.
                Err(crate::sim::judge::JudgeError::NonFinitePose) => {
                    Some((false, object_in_support, Some(Failure::NonFinite)))
                }
                Err(source) => {
                    return Err(EvalError::Judge {
                        item: item.entry.name.clone(),
                        method: method.into(),
                        index: i,
                        source: Box::new(source),
                    });
                }
            }
        } else {
            None
        };
        judged.push(Judged {
            score: p.score,
            accepted,
            object_in_support,
            verdict: verdict.map(|(stable, settled, _)| (stable, settled)),
            failure: verdict.and_then(|(_, _, failure)| failure),
        });
    }
    let outcome = PairOutcome::of(&judged, &options.distinct);
    Ok(EntryResult {
        method: method.into(),
        round,
        item: item.entry.index,
        name: item.entry.name.clone(),
        group: item.entry.group.clone(),
        seed,
        accuracy: outcome.accuracy(),
        outcome,
        judged,
    })
}

/// The paper's eight support–object categories (the headline mean is over these).
pub fn is_pair_group(group: &str) -> bool {
    !group.starts_with("table-")
}

fn categories_of<'a>(entries: impl Iterator<Item = &'a EntryResult>) -> BTreeMap<String, CategorySummary> {
    let mut by: BTreeMap<String, Vec<PairOutcome>> = BTreeMap::new();
    for e in entries {
        by.entry(e.group.clone()).or_default().push(e.outcome);
    }
    by.into_iter().map(|(k, v)| (k, CategorySummary::of(&v))).collect()
}

fn pair_only(categories: &BTreeMap<String, CategorySummary>) -> BTreeMap<String, CategorySummary> {
    categories
        .iter()
        .filter(|(k, _)| is_pair_group(k))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect()
}

fn method_report(method: &str, entries: &[EntryResult], round_seeds: &[u64]) -> MethodReport {
    let mine = || entries.iter().filter(move |e| e.method == method);
    let categories = categories_of(mine());
    let summary = MethodSummary::of(&pair_only(&categories));
    let per_round: Vec<RoundSummary> = round_seeds
        .iter()
        .enumerate()
        .map(|(r, &seed)| RoundSummary {
            round: r,
            seed,
            summary: MethodSummary::of(&pair_only(&categories_of(mine().filter(|e| e.round == r)))),
        })
        .collect();
    let acc: Vec<f64> = per_round.iter().filter_map(|r| r.summary.mean_accuracy).collect();
    let div: Vec<f64> = per_round.iter().map(|r| r.summary.mean_diversity).collect();
    let cov: Vec<f64> = per_round.iter().map(|r| r.summary.coverage).collect();
    MethodReport {
        summary,
        accuracy_std_over_rounds: mean_std(&acc).map(|m| m.1),
        diversity_std_over_rounds: mean_std(&div).map_or(0.0, |m| m.1),
        coverage_std_over_rounds: mean_std(&cov).map_or(0.0, |m| m.1),
        categories,
        per_round,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instance_names_parse_into_catalogue_shapes() {
        assert!(shape_by_name("table").unwrap().is_none());
        let s = shape_by_name("fork-test-01").unwrap().unwrap();
        assert_eq!(s.name, "fork-test-01");
        for bad in ["fork", "fork-val-01", "fork-test-x", "plate-test-00"] {
            assert!(shape_by_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn seeds_differ_by_round_method_and_item() {
        let r0 = round_seed(0, 0);
        assert_ne!(r0, round_seed(0, 1));
        assert_ne!(method_seed(r0, "random", 3), method_seed(r0, "jiang", 3));
        assert_ne!(method_seed(r0, "random", 3), method_seed(r0, "random", 4));
    }
}
