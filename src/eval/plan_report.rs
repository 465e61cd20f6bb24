//! The regrasp benchmark's outcomes and report (`regrasp eval plan`): per problem and search,
//! whether a plan was found, how long the search took, its steps, and whether it worked in
//! physics; aggregated per search, per category and per kind.
//!
//! **Owns:** [`SearchOutcome`], [`ProblemOutcome`], [`SearchSummary`], [`PlanSuiteReport`] and
//! its Markdown. **Must not touch:** planning, verification, problem generation (it reads their
//! results).
//!
//! Every problem counts in every rate: a problem without a plan is a verification failure, and
//! its search time (up to its budget) is in the planning-time percentiles, so a planner cannot
//! look fast or reliable by giving up.

use super::plan_suite::{ProblemKind, SuiteProblem};
use crate::planner::SearchKind;
use crate::shapes::Category;
use std::fmt::Write as _;

/// One search on one problem.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SearchOutcome {
    /// The search.
    pub search: SearchKind,
    /// Whether it returned a plan.
    pub found: bool,
    /// Why not, when it did not.
    pub no_plan: Option<String>,
    /// Wall-clock search time, s.
    pub planning_s: f64,
    /// Placement queries run.
    pub placement_queries: usize,
    /// Time in placement queries, s.
    pub placement_s: f64,
    /// Pick-and-place steps of the plan.
    pub steps: Option<usize>,
    /// Steps that move an object other than the target.
    pub other_moves: Option<usize>,
    /// The plan's motion cost, rad.
    pub motion_rad: Option<f64>,
    /// Whether the plan worked in physics (`None`: no plan, or not verified).
    pub verified: Option<bool>,
    /// The first failing step and why.
    pub failure: Option<String>,
    /// Why the problem failed as found, in a few words (`NoPlan::label`, `RunFailure::label`);
    /// `None` when it was verified.
    pub cause: Option<String>,
    /// Plans made again from where a failed run left the objects (`eval::verify::ClosedLoop`).
    pub replans: usize,
    /// Whether a run ended with the target grasp held, re-plans included (`None`: no plan).
    pub closed_loop: Option<bool>,
    /// How the last run after re-planning failed, or why planning again gave no plan.
    pub closed_loop_failure: Option<String>,
}

impl SearchOutcome {
    /// Whether the problem counts as solved: a plan found and verified in physics.
    pub fn success(&self) -> bool {
        self.verified == Some(true)
    }
}

/// A problem and its searches.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ProblemOutcome {
    /// The problem.
    pub problem: SuiteProblem,
    /// One outcome per search, in the report's search order.
    pub searches: Vec<SearchOutcome>,
}

/// The figures of one search over a set of problems.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SearchSummary {
    /// The search.
    pub search: SearchKind,
    /// Problems.
    pub problems: usize,
    /// Problems with a plan.
    pub plans_found: usize,
    /// Problems whose plan worked in physics.
    pub verified: usize,
    /// `plans_found / problems`.
    pub plan_found_rate: f64,
    /// `verified / problems`.
    pub verified_success_rate: f64,
    /// Problems solved with re-planning (the verified ones among them).
    pub closed_loop: usize,
    /// `closed_loop / problems`.
    pub closed_loop_success_rate: f64,
    /// Median search time over all problems, s.
    pub median_planning_s: f64,
    /// 95th percentile (nearest rank), s.
    pub p95_planning_s: f64,
    /// Median time in placement queries, s.
    pub median_placement_s: f64,
    /// Mean steps over the plans found.
    pub mean_steps: Option<f64>,
    /// Plans that move another object.
    pub plans_moving_others: usize,
}

/// The summary of `outcomes` (those of `search`).
pub fn summarize(search: SearchKind, outcomes: &[&SearchOutcome]) -> SearchSummary {
    let problems = outcomes.len();
    let plans_found = outcomes.iter().filter(|o| o.found).count();
    let verified = outcomes.iter().filter(|o| o.success()).count();
    let closed_loop = outcomes.iter().filter(|o| o.closed_loop == Some(true)).count();
    let rate = |n: usize| if problems == 0 { 0.0 } else { n as f64 / problems as f64 };
    let times: Vec<f64> = outcomes.iter().map(|o| o.planning_s).collect();
    let placement: Vec<f64> = outcomes.iter().map(|o| o.placement_s).collect();
    let steps: Vec<usize> = outcomes.iter().filter_map(|o| o.steps).collect();
    SearchSummary {
        search,
        problems,
        plans_found,
        verified,
        plan_found_rate: rate(plans_found),
        verified_success_rate: rate(verified),
        closed_loop,
        closed_loop_success_rate: rate(closed_loop),
        median_planning_s: percentile(&times, 0.5),
        p95_planning_s: percentile(&times, 0.95),
        median_placement_s: percentile(&placement, 0.5),
        mean_steps: (!steps.is_empty()).then(|| steps.iter().sum::<usize>() as f64 / steps.len() as f64),
        plans_moving_others: outcomes.iter().filter(|o| o.other_moves.is_some_and(|n| n > 0)).count(),
    }
}

/// The `q` quantile by nearest rank (the median of an even count is the mean of the middle
/// two); 0 for no values.
pub fn percentile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    if (q - 0.5).abs() < 1e-12 {
        let n = v.len();
        return if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        };
    }
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

/// The whole report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PlanSuiteReport {
    /// The default search's (the first's) verified success rate.
    pub verified_success_rate: f64,
    /// The default search's success rate with re-planning after a failed run.
    pub closed_loop_success_rate: f64,
    /// The default search's median planning time, s.
    pub median_planning_s: f64,
    /// Per search, over all problems.
    pub searches: Vec<SearchSummary>,
    /// Per (category, search).
    pub categories: Vec<(Category, Vec<SearchSummary>)>,
    /// Per (kind, search).
    pub kinds: Vec<(ProblemKind, Vec<SearchSummary>)>,
    /// Every problem.
    pub problems: Vec<ProblemOutcome>,
    /// The command's parameters, for the record.
    pub protocol: serde_json::Value,
}

impl PlanSuiteReport {
    /// The report of `problems` searched with `searches` (each problem's outcomes in that order).
    pub fn new(searches: &[SearchKind], problems: Vec<ProblemOutcome>, protocol: serde_json::Value) -> Self {
        let summaries = |filter: &dyn Fn(&ProblemOutcome) -> bool| -> Vec<SearchSummary> {
            searches
                .iter()
                .enumerate()
                .map(|(i, &s)| {
                    let outcomes: Vec<&SearchOutcome> = problems
                        .iter()
                        .filter(|p| filter(p))
                        .filter_map(|p| p.searches.get(i))
                        .collect();
                    summarize(s, &outcomes)
                })
                .collect()
        };
        let all = summaries(&|_| true);
        let mut categories: Vec<Category> = problems.iter().map(|p| p.problem.target).collect();
        categories.sort_by_key(|c| Category::ALL.iter().position(|a| a == c));
        categories.dedup();
        let mut kinds: Vec<ProblemKind> = problems.iter().map(|p| p.problem.kind).collect();
        kinds.sort();
        kinds.dedup();
        PlanSuiteReport {
            verified_success_rate: all.first().map_or(0.0, |s| s.verified_success_rate),
            closed_loop_success_rate: all.first().map_or(0.0, |s| s.closed_loop_success_rate),
            median_planning_s: all.first().map_or(0.0, |s| s.median_planning_s),
            categories: categories
                .into_iter()
                .map(|c| (c, summaries(&|p| p.problem.target == c)))
                .collect(),
            kinds: kinds
                .into_iter()
                .map(|k| (k, summaries(&|p| p.problem.kind == k)))
                .collect(),
            searches: all,
            problems,
            protocol,
        }
    }

    /// The report as Markdown: the summary side by side, per kind and category, every problem.
    pub fn to_markdown(&self, command: &str) -> String {
        let mut s = String::from("# Regrasp benchmark\n\n");
        let _ = writeln!(s, "Command: `{command}`\n");
        let _ = writeln!(
            s,
            "Every problem counts in every rate: no plan is a failure, and search times include failed searches. \
             Verified: the plan as found, executed in physics on the true meshes with re-perception (`eval::verify`). \
             With re-planning: after a run that left the objects somewhere the cell can plan from (a placement that moved or turned \
             too far and came to rest, a target grasp no longer executable), planned again from a new observation and executed, \
             up to the command's `--replans`.\n"
        );
        let name = |k: SearchKind| match k {
            SearchKind::BestFirst => "best-first",
            SearchKind::DepthFirst => "depth-first",
        };
        s += "| search | problems | plan found | verified success | with re-planning | median planning | p95 planning | median in placement queries | mean steps | plans moving a support |\n";
        s += "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
        for m in &self.searches {
            let _ = writeln!(
                s,
                "| {} | {} | {:.1} % ({}) | **{:.1} %** ({}) | {:.1} % ({}) | **{:.2} s** | {:.2} s | {:.2} s | {} | {} |",
                name(m.search),
                m.problems,
                100.0 * m.plan_found_rate,
                m.plans_found,
                100.0 * m.verified_success_rate,
                m.verified,
                100.0 * m.closed_loop_success_rate,
                m.closed_loop,
                m.median_planning_s,
                m.p95_planning_s,
                m.median_placement_s,
                m.mean_steps.map_or("–".into(), |v| format!("{v:.2}")),
                m.plans_moving_others
            );
        }
        let breakdown = |s: &mut String, title: &str, rows: Vec<(String, &Vec<SearchSummary>)>| {
            let _ = writeln!(s, "\n## {title}\n");
            s.push_str("| | problems |");
            for m in &self.searches {
                let _ = write!(s, " {0} verified (with re-planning) | {0} median s |", name(m.search));
            }
            s.push_str("\n|---|---:|");
            for _ in &self.searches {
                s.push_str("---:|---:|");
            }
            s.push('\n');
            for (label, sums) in rows {
                let _ = write!(s, "| {label} | {} |", sums.first().map_or(0, |m| m.problems));
                for m in sums {
                    let _ = write!(
                        s,
                        " {}/{} ({}) | {:.2} |",
                        m.verified, m.problems, m.closed_loop, m.median_planning_s
                    );
                }
                s.push('\n');
            }
        };
        breakdown(
            &mut s,
            "Per kind",
            self.kinds.iter().map(|(k, v)| (k.name().to_string(), v)).collect(),
        );
        breakdown(
            &mut s,
            "Per target category",
            self.categories.iter().map(|(c, v)| (c.to_string(), v)).collect(),
        );
        self.causes_table(&mut s, &name);
        s += "\n## Problems\n\n| problem | support | why not direct | search | plan | s | verified |\n|---|---|---|---|---|---:|---|\n";
        for p in &self.problems {
            for o in &p.searches {
                let plan = if o.found {
                    format!(
                        "{} step(s){}",
                        o.steps.unwrap_or(0),
                        if o.other_moves.is_some_and(|n| n > 0) {
                            ", moves the support"
                        } else {
                            ""
                        }
                    )
                } else {
                    format!("none: {}", o.no_plan.as_deref().unwrap_or("?"))
                };
                let mut verified = match (o.verified, &o.failure) {
                    (Some(true), _) => "yes".to_string(),
                    (Some(false), Some(why)) => format!("no: {why}"),
                    (Some(false), None) => "no".to_string(),
                    (None, _) => "–".to_string(),
                };
                if o.replans > 0 {
                    let after = match (o.closed_loop, &o.closed_loop_failure) {
                        (Some(true), _) => "yes".to_string(),
                        (_, Some(why)) => format!("no: {why}"),
                        _ => "no".to_string(),
                    };
                    let _ = write!(verified, "; re-planned {}×: {after}", o.replans);
                }
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {:.2} | {} |",
                    p.problem.name,
                    p.problem.support,
                    p.problem.why_not_direct,
                    name(o.search),
                    plan,
                    o.planning_s,
                    verified
                );
            }
        }
        s
    }

    /// Failures as found, counted by cause per search (most frequent in the first search first).
    fn causes_table(&self, s: &mut String, name: &dyn Fn(SearchKind) -> &'static str) {
        let mut causes: Vec<(String, Vec<usize>)> = Vec::new();
        for p in &self.problems {
            for (i, o) in p.searches.iter().enumerate() {
                let Some(cause) = &o.cause else { continue };
                let row = match causes.iter().position(|(c, _)| c == cause) {
                    Some(r) => r,
                    None => {
                        causes.push((cause.clone(), vec![0; self.searches.len()]));
                        causes.len() - 1
                    }
                };
                if let Some(n) = causes[row].1.get_mut(i) {
                    *n += 1;
                }
            }
        }
        if causes.is_empty() {
            return;
        }
        causes.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        let _ = writeln!(s, "\n## Why problems failed (as found)\n");
        s.push_str("| cause |");
        for m in &self.searches {
            let _ = write!(s, " {} |", name(m.search));
        }
        s.push_str("\n|---|");
        for _ in &self.searches {
            s.push_str("---:|");
        }
        s.push('\n');
        for (cause, counts) in causes {
            let _ = write!(s, "| {cause} |");
            for n in counts {
                let _ = write!(s, " {n} |");
            }
            s.push('\n');
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(found: bool, verified: Option<bool>, s: f64) -> SearchOutcome {
        SearchOutcome {
            search: SearchKind::BestFirst,
            found,
            no_plan: (!found).then(|| "budget".into()),
            planning_s: s,
            placement_queries: 1,
            placement_s: s / 2.0,
            steps: found.then_some(2),
            other_moves: found.then_some(0),
            motion_rad: None,
            verified,
            failure: None,
            cause: None,
            replans: 0,
            closed_loop: verified,
            closed_loop_failure: None,
        }
    }

    #[test]
    fn the_report_counts_failures_by_cause_for_each_search() {
        let failed = |cause: &str, found: bool| SearchOutcome {
            cause: Some(cause.into()),
            ..outcome(found, found.then_some(false), 1.0)
        };
        let problem = |i: usize, searches: Vec<SearchOutcome>| ProblemOutcome {
            problem: SuiteProblem {
                index: i,
                name: format!("{i:02}-spoon-in-hand"),
                kind: ProblemKind::InHand,
                target: Category::Spoon,
                support: Category::Mug,
                attempt: 0,
                why_not_direct: "held by another grasp".into(),
                scene_toml: String::new(),
                task_toml: String::new(),
            },
            searches,
        };
        let slipped = "a pick slipped";
        let budget = "no plan: the search budget ran out";
        let problems = vec![
            problem(0, vec![failed(slipped, true), outcome(true, Some(true), 1.0)]),
            problem(1, vec![failed(slipped, true), failed(budget, false)]),
            problem(2, vec![failed(budget, false), failed(budget, false)]),
            problem(3, vec![outcome(true, Some(true), 1.0), outcome(true, Some(true), 1.0)]),
        ];
        let searches = [SearchKind::BestFirst, SearchKind::DepthFirst];
        let md = PlanSuiteReport::new(&searches, problems, serde_json::json!({})).to_markdown("regrasp eval plan");
        let table = md
            .split("## Why problems failed (as found)")
            .nth(1)
            .expect("the causes table");
        // Best-first: 2 slips, 1 budget; depth-first: 0 slips, 2 budgets. Most frequent first.
        let rows: Vec<&str> = table
            .lines()
            .filter(|l| l.starts_with("| a ") || l.starts_with("| no "))
            .collect();
        assert_eq!(
            rows,
            vec![
                "| a pick slipped | 2 | 0 |",
                "| no plan: the search budget ran out | 1 | 2 |"
            ]
        );
        let clean = vec![problem(
            0,
            vec![outcome(true, Some(true), 1.0), outcome(true, Some(true), 1.0)],
        )];
        let md = PlanSuiteReport::new(&searches, clean, serde_json::json!({})).to_markdown("regrasp eval plan");
        assert!(!md.contains("Why problems failed"), "no table when nothing failed");
    }

    #[test]
    fn a_plan_that_worked_after_planning_again_counts_with_re_planning_only() {
        let mut replanned = outcome(true, Some(false), 1.0);
        replanned.failure = Some("step 1: the bowl on the table is not stable in physics".into());
        replanned.replans = 1;
        replanned.closed_loop = Some(true);
        let o = [replanned, outcome(true, Some(true), 1.0), outcome(false, None, 1.0)];
        let refs: Vec<&SearchOutcome> = o.iter().collect();
        let m = summarize(SearchKind::BestFirst, &refs);
        assert_eq!((m.verified, m.closed_loop), (1, 2));
        assert!((m.closed_loop_success_rate - 2.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn failures_count_in_every_rate_and_time() {
        let o = [
            outcome(true, Some(true), 1.0),
            outcome(true, Some(false), 2.0),
            outcome(false, None, 10.0),
            outcome(true, Some(true), 3.0),
        ];
        let refs: Vec<&SearchOutcome> = o.iter().collect();
        let m = summarize(SearchKind::BestFirst, &refs);
        assert_eq!((m.problems, m.plans_found, m.verified), (4, 3, 2));
        assert_eq!(m.closed_loop, 2);
        assert!((m.verified_success_rate - 0.5).abs() < 1e-12);
        assert!((m.plan_found_rate - 0.75).abs() < 1e-12);
        // The failed search's 10 s is in the percentiles.
        assert!((m.median_planning_s - 2.5).abs() < 1e-12);
        assert!((m.p95_planning_s - 10.0).abs() < 1e-12);
        assert_eq!(m.mean_steps, Some(2.0));
    }

    #[test]
    fn percentiles_by_nearest_rank() {
        assert_eq!(percentile(&[], 0.5), 0.0);
        assert_eq!(percentile(&[3.0, 1.0, 2.0], 0.5), 2.0);
        let v: Vec<f64> = (1..=20).map(f64::from).collect();
        assert_eq!(percentile(&v, 0.95), 19.0);
    }
}
