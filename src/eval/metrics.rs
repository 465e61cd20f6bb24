//! The placement metrics of the paper (§10) with the fixes of §13: per-pair accuracy, diversity of
//! predicted and of settled poses, coverage, and the averaging over pairs, rounds and categories.
//!
//! **Owns:** the definitions of the numbers in an evaluation report. **Must not touch:** placing,
//! judging, files (it takes judged placements and returns numbers).
//! **Main types:** [`DistinctThresholds`], [`Judged`], [`Failure`], [`Failures`],
//! [`PairOutcome`], [`CategorySummary`], [`MethodSummary`].

use crate::geometry::{Pose, pose_delta};
use std::collections::BTreeMap;

/// When two poses count as distinct for diversity: more than `translation` apart (m, distance of
/// the origins) **or** more than `rotation` apart (rad, angle of the relative rotation).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct DistinctThresholds {
    /// τ1, m.
    pub translation: f64,
    /// τ2, rad.
    pub rotation: f64,
}

impl Default for DistinctThresholds {
    /// The paper's τ1 = 0.03 m, τ2 = 30°.
    fn default() -> Self {
        DistinctThresholds {
            translation: 0.03,
            rotation: 30f64.to_radians(),
        }
    }
}

/// Greedy count of distinct poses (paper `count_diff_pose`): walking the poses in order, a pose is
/// kept when it differs from **every** kept pose by more than τ1 in translation or more than τ2 in
/// rotation. All poses must be in one frame (here: object in support frame).
pub fn count_distinct(poses: &[Pose], thresholds: &DistinctThresholds) -> usize {
    let mut kept: Vec<&Pose> = Vec::new();
    for p in poses {
        let new = kept.iter().all(|k| {
            let d = pose_delta(k, p);
            d.translation > thresholds.translation || d.rotation > thresholds.rotation
        });
        if new {
            kept.push(p);
        }
    }
    kept.len()
}

/// One proposed placement after judging (or not judged, when not accepted).
#[derive(Clone, Debug, PartialEq)]
pub struct Judged {
    /// The method's score.
    pub score: f64,
    /// Whether the score passed the threshold (strictly greater, unrounded).
    pub accepted: bool,
    /// The predicted placement, object in support frame.
    pub object_in_support: Pose,
    /// For accepted placements: the judge's verdict (stable) and where the object came to rest
    /// (object in support frame); `None` when not accepted (never judged).
    pub verdict: Option<(bool, Pose)>,
    /// For accepted placements the judge found unstable: why.
    pub failure: Option<Failure>,
}

/// Why the judge found an accepted placement unstable, coarser than [`crate::sim::Reason`]: what
/// a report tallies to say where a method's errors come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Failure {
    /// The pose intersects the support or the table.
    Penetration,
    /// The object slid, fell or rolled farther than the drift limit.
    ObjectMoved,
    /// The object tipped beyond the rotation limit.
    ObjectRotated,
    /// The placement pushed the support (translation or rotation beyond its limit).
    SupportMoved,
    /// The horizon ended with the bodies still moving.
    NotSettled,
    /// The method returned a non-finite pose.
    NonFinite,
}

impl Failure {
    /// The failure of an unstable ending; `None` for the stable ones.
    pub fn of(reason: &crate::sim::Reason) -> Option<Failure> {
        use crate::sim::Reason;
        match reason {
            Reason::Settled | Reason::Rocking => None,
            Reason::Penetration { .. } => Some(Failure::Penetration),
            Reason::ObjectMoved { .. } => Some(Failure::ObjectMoved),
            Reason::ObjectRotated { .. } => Some(Failure::ObjectRotated),
            Reason::SupportMoved { .. } | Reason::SupportRotated { .. } => Some(Failure::SupportMoved),
            Reason::NotSettled => Some(Failure::NotSettled),
        }
    }
}

/// Unstable accepted placements counted by [`Failure`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Failures {
    /// [`Failure::Penetration`].
    pub penetration: usize,
    /// [`Failure::ObjectMoved`].
    pub object_moved: usize,
    /// [`Failure::ObjectRotated`].
    pub object_rotated: usize,
    /// [`Failure::SupportMoved`].
    pub support_moved: usize,
    /// [`Failure::NotSettled`].
    pub not_settled: usize,
    /// [`Failure::NonFinite`].
    pub non_finite: usize,
}

impl Failures {
    /// Counts one more failure.
    pub fn add(&mut self, failure: Failure) {
        *match failure {
            Failure::Penetration => &mut self.penetration,
            Failure::ObjectMoved => &mut self.object_moved,
            Failure::ObjectRotated => &mut self.object_rotated,
            Failure::SupportMoved => &mut self.support_moved,
            Failure::NotSettled => &mut self.not_settled,
            Failure::NonFinite => &mut self.non_finite,
        } += 1;
    }

    /// The sum of two tallies.
    pub fn merged(self, other: Failures) -> Failures {
        Failures {
            penetration: self.penetration + other.penetration,
            object_moved: self.object_moved + other.object_moved,
            object_rotated: self.object_rotated + other.object_rotated,
            support_moved: self.support_moved + other.support_moved,
            not_settled: self.not_settled + other.not_settled,
            non_finite: self.non_finite + other.non_finite,
        }
    }

    /// Failures in all.
    pub fn total(&self) -> usize {
        self.penetration
            + self.object_moved
            + self.object_rotated
            + self.support_moved
            + self.not_settled
            + self.non_finite
    }
}

/// The numbers of one (method, pair, round).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PairOutcome {
    /// Placements the method returned.
    pub proposed: usize,
    /// Placements with score > threshold (all of them judged).
    pub accepted: usize,
    /// Accepted placements the judge finds stable.
    pub stable: usize,
    /// Distinct stable accepted placements, by their predicted poses (the paper's diversity).
    pub diversity: usize,
    /// Distinct stable accepted placements, by the poses they settled in (§13 item 8).
    pub diversity_settled: usize,
    /// Why the unstable accepted placements failed (`accepted - stable` in all).
    pub failures: Failures,
}

impl PairOutcome {
    /// The numbers of a judged proposal list.
    pub fn of(judged: &[Judged], thresholds: &DistinctThresholds) -> PairOutcome {
        let stable: Vec<&Judged> = judged
            .iter()
            .filter(|j| j.accepted && matches!(j.verdict, Some((true, _))))
            .collect();
        let predicted: Vec<Pose> = stable.iter().map(|j| j.object_in_support).collect();
        let settled: Vec<Pose> = stable.iter().filter_map(|j| j.verdict.map(|(_, p)| p)).collect();
        let mut failures = Failures::default();
        for f in judged.iter().filter(|j| j.accepted).filter_map(|j| j.failure) {
            failures.add(f);
        }
        PairOutcome {
            proposed: judged.len(),
            accepted: judged.iter().filter(|j| j.accepted).count(),
            stable: stable.len(),
            diversity: count_distinct(&predicted, thresholds),
            diversity_settled: count_distinct(&settled, thresholds),
            failures,
        }
    }

    /// stable / accepted; `None` (undefined) when nothing was accepted.
    pub fn accuracy(&self) -> Option<f64> {
        (self.accepted > 0).then(|| self.stable as f64 / self.accepted as f64)
    }

    /// Whether at least one placement was accepted.
    pub fn covered(&self) -> bool {
        self.accepted > 0
    }
}

/// Mean and population standard deviation (ddof 0, as numpy's default); `None` for no values.
pub fn mean_std(values: &[f64]) -> Option<(f64, f64)> {
    if values.is_empty() {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    Some((mean, var.sqrt()))
}

/// One category's numbers, pooled over its pairs and all rounds (paper `stats`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CategorySummary {
    /// (pair, round) entries.
    pub entries: usize,
    /// Entries with at least one accepted placement (those with a defined accuracy).
    pub covered: usize,
    /// `covered / entries`.
    pub coverage: f64,
    /// Mean per-entry accuracy over the covered entries; `None` when no entry is covered.
    pub accuracy: Option<f64>,
    /// Population std of the per-entry accuracies.
    pub accuracy_std: Option<f64>,
    /// Mean diversity over **all** entries (an entry with nothing accepted has diversity 0).
    pub diversity: f64,
    /// Population std of the per-entry diversities.
    pub diversity_std: f64,
    /// Mean settled-pose diversity over all entries.
    pub diversity_settled: f64,
    /// Accepted placements in all.
    pub accepted: usize,
    /// Stable accepted placements in all.
    pub stable: usize,
    /// Why the unstable accepted placements failed, in all.
    pub failures: Failures,
}

impl CategorySummary {
    /// Pools the outcomes of one category's (pair, round) entries.
    pub fn of(outcomes: &[PairOutcome]) -> CategorySummary {
        let accuracies: Vec<f64> = outcomes.iter().filter_map(PairOutcome::accuracy).collect();
        let diversity: Vec<f64> = outcomes.iter().map(|o| o.diversity as f64).collect();
        let settled: Vec<f64> = outcomes.iter().map(|o| o.diversity_settled as f64).collect();
        let acc = mean_std(&accuracies);
        let div = mean_std(&diversity).unwrap_or((0.0, 0.0));
        let covered = accuracies.len();
        CategorySummary {
            entries: outcomes.len(),
            covered,
            coverage: if outcomes.is_empty() {
                0.0
            } else {
                covered as f64 / outcomes.len() as f64
            },
            accuracy: acc.map(|a| a.0),
            accuracy_std: acc.map(|a| a.1),
            diversity: div.0,
            diversity_std: div.1,
            diversity_settled: mean_std(&settled).map_or(0.0, |s| s.0),
            accepted: outcomes.iter().map(|o| o.accepted).sum(),
            stable: outcomes.iter().map(|o| o.stable).sum(),
            failures: outcomes.iter().fold(Failures::default(), |a, o| a.merged(o.failures)),
        }
    }
}

/// A method's headline numbers.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MethodSummary {
    /// Unweighted mean over the categories whose accuracy is defined; `None` when none is.
    pub mean_accuracy: Option<f64>,
    /// Unweighted mean of the category diversities (every category counts).
    pub mean_diversity: f64,
    /// Unweighted mean of the category settled-pose diversities.
    pub mean_diversity_settled: f64,
    /// Fraction of all (pair, round) entries with at least one accepted placement.
    pub coverage: f64,
    /// (pair, round) entries in all.
    pub entries: usize,
    /// Entries with nothing accepted (undefined accuracy; counted in `coverage`, never dropped
    /// silently).
    pub uncovered_entries: usize,
    /// Categories without a single accepted placement: left out of `mean_accuracy` and listed here.
    pub categories_without_accuracy: Vec<String>,
}

impl MethodSummary {
    /// The headline numbers from the per-category summaries.
    pub fn of(categories: &BTreeMap<String, CategorySummary>) -> MethodSummary {
        let accuracies: Vec<f64> = categories.values().filter_map(|c| c.accuracy).collect();
        let diversities: Vec<f64> = categories.values().map(|c| c.diversity).collect();
        let settled: Vec<f64> = categories.values().map(|c| c.diversity_settled).collect();
        let entries: usize = categories.values().map(|c| c.entries).sum();
        let covered: usize = categories.values().map(|c| c.covered).sum();
        MethodSummary {
            mean_accuracy: mean_std(&accuracies).map(|m| m.0),
            mean_diversity: mean_std(&diversities).map_or(0.0, |m| m.0),
            mean_diversity_settled: mean_std(&settled).map_or(0.0, |m| m.0),
            coverage: if entries == 0 {
                0.0
            } else {
                covered as f64 / entries as f64
            },
            entries,
            uncovered_entries: entries - covered,
            categories_without_accuracy: categories
                .iter()
                .filter(|(_, c)| c.accuracy.is_none())
                .map(|(k, _)| k.clone())
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn at(x: f64, yaw_deg: f64) -> Pose {
        Pose::from_parts(
            nalgebra::Translation3::new(x, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()),
        )
    }

    #[test]
    fn distinct_needs_translation_or_rotation_beyond_the_thresholds() {
        let t = DistinctThresholds::default();
        // 2 cm and 20° from the first: the same pose.
        assert_eq!(count_distinct(&[at(0.0, 0.0), at(0.02, 20.0)], &t), 1);
        // 4 cm apart: distinct; 31° apart: distinct.
        assert_eq!(count_distinct(&[at(0.0, 0.0), at(0.04, 0.0)], &t), 2);
        assert_eq!(count_distinct(&[at(0.0, 0.0), at(0.0, 31.0)], &t), 2);
        // Greedy: the third is within τ of the second (kept) but not of the first, so it is not new.
        assert_eq!(count_distinct(&[at(0.0, 0.0), at(0.04, 0.0), at(0.06, 0.0)], &t), 2);
        // Exactly at the threshold is not "more than".
        assert_eq!(count_distinct(&[at(0.0, 0.0), at(0.0, 30.0)], &t), 1);
        assert_eq!(count_distinct(&[], &t), 0);
    }

    fn judged(accepted: bool, stable: bool, x: f64, settled_x: f64) -> Judged {
        Judged {
            score: if accepted { 0.9 } else { 0.1 },
            accepted,
            object_in_support: at(x, 0.0),
            verdict: accepted.then(|| (stable, at(settled_x, 0.0))),
            failure: (accepted && !stable).then_some(Failure::ObjectMoved),
        }
    }

    #[test]
    fn pair_outcome_counts_only_accepted_and_stable_for_diversity() {
        let t = DistinctThresholds::default();
        let list = [
            judged(true, true, 0.0, 0.0),
            judged(true, true, 0.1, 0.0), // distinct prediction, same settled pose
            judged(true, false, 0.2, 0.2),
            judged(false, false, 0.3, 0.3),
        ];
        let o = PairOutcome::of(&list, &t);
        assert_eq!((o.proposed, o.accepted, o.stable), (4, 3, 2));
        assert_eq!((o.diversity, o.diversity_settled), (2, 1));
        assert!((o.accuracy().unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!((o.failures.object_moved, o.failures.total()), (1, 1));
        let empty = PairOutcome::of(&[judged(false, false, 0.0, 0.0)], &t);
        assert_eq!(empty.accuracy(), None);
        assert!(!empty.covered());
    }

    fn outcome(accepted: usize, stable: usize, diversity: usize) -> PairOutcome {
        PairOutcome {
            proposed: 8,
            accepted,
            stable,
            diversity,
            diversity_settled: diversity,
            failures: Failures {
                not_settled: accepted - stable,
                ..Failures::default()
            },
        }
    }

    #[test]
    fn empty_entries_lower_coverage_and_diversity_but_not_accuracy() {
        let c = CategorySummary::of(&[outcome(4, 2, 2), outcome(0, 0, 0), outcome(2, 2, 1), outcome(0, 0, 0)]);
        assert_eq!((c.entries, c.covered), (4, 2));
        assert!((c.coverage - 0.5).abs() < 1e-12);
        assert!((c.accuracy.unwrap() - 0.75).abs() < 1e-12); // mean of 0.5 and 1.0
        assert!((c.accuracy_std.unwrap() - 0.25).abs() < 1e-12);
        assert!((c.diversity - 0.75).abs() < 1e-12); // (2 + 0 + 1 + 0) / 4
        assert_eq!((c.accepted, c.stable), (6, 4));
        assert_eq!(c.failures.not_settled, 2);
        let none = CategorySummary::of(&[outcome(0, 0, 0)]);
        assert_eq!(none.accuracy, None);
        assert_eq!(none.coverage, 0.0);
    }

    #[test]
    fn method_means_are_unweighted_over_categories_and_list_empty_ones() {
        let mut cats = BTreeMap::new();
        // 1 entry at accuracy 1.0, 3 entries at 0.0: the unweighted mean is 0.5, not 0.25.
        cats.insert("a".to_string(), CategorySummary::of(&[outcome(2, 2, 4)]));
        cats.insert(
            "b".to_string(),
            CategorySummary::of(&[outcome(2, 0, 0), outcome(2, 0, 0), outcome(2, 0, 0)]),
        );
        cats.insert("c".to_string(), CategorySummary::of(&[outcome(0, 0, 0)]));
        let m = MethodSummary::of(&cats);
        assert!((m.mean_accuracy.unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(m.categories_without_accuracy, vec!["c".to_string()]);
        assert!((m.mean_diversity - 4.0 / 3.0).abs() < 1e-12);
        assert_eq!((m.entries, m.uncovered_entries), (5, 1));
        assert!((m.coverage - 0.8).abs() < 1e-12);
        assert_eq!(MethodSummary::of(&BTreeMap::new()).mean_accuracy, None);
    }
}
