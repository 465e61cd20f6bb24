//! The learned placement predictor: proposal network, then CEM refinement scored by the stability
//! classifier.
//!
//! **Owns:** [`LearnedPlacer`]: the order of a query (prepare both clouds, draw the noise rows, one
//! proposal call, batched classifier calls inside CEM, back to world frame) and its timing
//! breakdown. **Must not touch:** model files (loaded by [`super::models`]), physics, the CLI.
//!
//! **Main types:** [`LearnedPlacer`], [`QueryTimings`].

use super::baselines::check_query;
use super::cem::{CemSettings, refine, refine_scored};
use super::models::{CLASSIFIER_ROWS, ModelError, ModelSettings, PlacementModels, sigmoid};
use super::overlap::{IndexedObject, OverlapSettings, SupportSurface};
use super::preprocess::{POINTS_PER_CLOUD, PreparedCloud, centred_from_world, vector_to_pose, world_from_centred};
use super::{PlacementError, PlacementQuery, Placer, ScoredPlacement};
use crate::geometry::Pose;
use crate::seed::Rng;
use rand_distr::{Distribution, StandardNormal};
use std::path::Path;
use std::time::{Duration, Instant};

/// Where the time of one query went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct QueryTimings {
    /// Resampling and centring both clouds.
    pub preprocess: Duration,
    /// The proposal network call.
    pub proposal: Duration,
    /// Building the classifier's `[B, 2048, 4]` inputs (posing the object cloud).
    pub classifier_inputs: Duration,
    /// The classifier calls (wall time), the kNN grouping of their inputs included.
    pub classifier: Duration,
    /// Of which: computing the classifier's kNN inputs ([`super::grouping`]), summed over the
    /// threads that computed them (thread time: with several threads it exceeds its share of
    /// [`QueryTimings::classifier`]).
    pub grouping: Duration,
    /// The overlap check of every candidate (0 with the check off).
    pub overlap: Duration,
    /// Everything else: noise, CEM sampling and updates, pool selection, frame changes.
    pub bookkeeping: Duration,
    /// Classifier evaluations (candidates scored).
    pub evaluations: usize,
    /// Candidates the overlap check scored 0 before the classifier saw them (not in
    /// [`QueryTimings::evaluations`]).
    pub overlap_rejected: usize,
}

/// The learned method (name `learned`): `n` proposals from the proposal network (noise row 0 is
/// zero, the others N(0, I) from the caller's rng), each refined by CEM with the classifier's
/// stable probability as value; returns one world-frame placement per proposal, in proposal order,
/// scored by `sigmoid(stable_logit)` of the returned placement. With the overlap check on (the
/// default), every value and score is multiplied by the [`SupportSurface::score_factor`] of the
/// candidate: a placement that cuts through the support's cloud scores 0 whatever the
/// classifier says. With [`Oversampling`] beyond (1, 1), a larger pool of proposals is scored
/// first and the `n` refined are chosen from it, distinct first.
#[derive(Debug)]
pub struct LearnedPlacer {
    models: PlacementModels,
    cem: CemSettings,
    overlap: Option<OverlapSettings>,
    oversampling: Oversampling,
}

/// Test-time oversampling for diverse placements: a pool of `proposals × turns × (1 + shifts)`
/// candidates per placement asked, scored once, from which the `n` placements returned are
/// chosen distinct first (see [`select_diverse`]) and then refined by CEM. The default (1, 1, 0)
/// is the paper's method: the `n` proposals as they come. The overlap check runs first on the
/// whole pool, and only the candidates it does not reject go to the classifier.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Oversampling {
    /// Proposals drawn per placement asked (≥ 1).
    pub proposals: usize,
    /// Copies of each proposal turned about the support's vertical centre line, evenly over a
    /// full turn, the proposal itself included (≥ 1): a tool leaning in a mug or lying in a
    /// box rests as well a quarter turn round.
    pub turns: usize,
    /// Copies of each (turned) proposal moved horizontally by [`SHIFT_M`], in this many
    /// directions evenly round (0: none). It raises diversity but not accuracy: a copy that cuts
    /// a wall is rejected by the overlap check, but one left floating over a bowl's curved floor or
    /// a mug's is one the classifier has never seen and it misjudges many of them
    /// (`docs/placement.md`), so the default is none.
    #[serde(default)]
    pub shifts: usize,
}

/// How far [`Oversampling::shifts`] moves a copy: beyond the 3 cm at which two placements count
/// as distinct, within a bowl's or a box's floor.
pub const SHIFT_M: f64 = 0.04;

impl Default for Oversampling {
    fn default() -> Self {
        Oversampling {
            proposals: 1,
            turns: 1,
            shifts: 0,
        }
    }
}

impl Oversampling {
    /// The pool `regrasp place` and `regrasp eval placement` use by default: 2 proposals, each
    /// in 11 turns (32.7° apart, just over the 30° at which two placements are distinct), per
    /// placement asked. Chosen on the train split's validation items (`docs/placement.md`):
    /// against 2 × 4 it raised both the accuracy and the distinct stable placements.
    pub const DIVERSE: Oversampling = Oversampling {
        proposals: 2,
        turns: 11,
        shifts: 0,
    };

    /// Candidates pooled per placement asked.
    pub fn factor(&self) -> usize {
        self.proposals * self.turns * (1 + self.shifts)
    }

    /// The pool of centred `proposals` (support centred frame): each proposal, then its copies,
    /// turn by turn and, within a turn, shift by shift.
    fn pool(&self, proposals: &[Pose]) -> Vec<Pose> {
        let mut pool = Vec::with_capacity(proposals.len() * self.factor());
        for p in proposals {
            for k in 0..self.turns {
                let angle = std::f64::consts::TAU * k as f64 / self.turns as f64;
                let turned = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), angle) * *p;
                pool.push(turned);
                for j in 0..self.shifts {
                    let heading = std::f64::consts::TAU * j as f64 / self.shifts as f64;
                    pool.push(
                        nalgebra::Translation3::new(SHIFT_M * heading.cos(), SHIFT_M * heading.sin(), 0.0) * turned,
                    );
                }
            }
        }
        pool
    }

    /// Checks every count; the error names the first out of range.
    pub fn validate(&self) -> Result<(), PlacementError> {
        for (field, v, range, expected) in [
            ("oversampling.proposals", self.proposals, 1..=64, "1 ..= 64"),
            ("oversampling.turns", self.turns, 1..=64, "1 ..= 64"),
            ("oversampling.shifts", self.shifts, 0..=16, "0 ..= 16"),
        ] {
            if !range.contains(&v) {
                return Err(PlacementError::BadSetting {
                    field,
                    value: v as f64,
                    expected,
                });
            }
        }
        Ok(())
    }
}

impl LearnedPlacer {
    /// A placer over loaded models; fails when `cem` is out of range.
    pub fn new(models: PlacementModels, cem: CemSettings) -> Result<LearnedPlacer, PlacementError> {
        cem.validate()?;
        Ok(LearnedPlacer {
            models,
            cem,
            overlap: Some(OverlapSettings::default()),
            oversampling: Oversampling::default(),
        })
    }

    /// The same placer with `oversampling`; fails when it is out of range.
    pub fn with_oversampling(self, oversampling: Oversampling) -> Result<LearnedPlacer, PlacementError> {
        oversampling.validate()?;
        Ok(LearnedPlacer { oversampling, ..self })
    }

    /// The same placer with `cem`; fails when it is out of range.
    pub fn with_cem(self, cem: CemSettings) -> Result<LearnedPlacer, PlacementError> {
        cem.validate()?;
        Ok(LearnedPlacer { cem, ..self })
    }

    /// The oversampling in use.
    pub fn oversampling(&self) -> Oversampling {
        self.oversampling
    }

    /// The same placer with the overlap check set (`None`: the classifier's score alone, the
    /// paper's method).
    pub fn with_overlap(self, overlap: Option<OverlapSettings>) -> LearnedPlacer {
        LearnedPlacer { overlap, ..self }
    }

    /// The overlap check in use.
    pub fn overlap(&self) -> Option<&OverlapSettings> {
        self.overlap.as_ref()
    }

    /// Loads the models of `dir` (see [`super::models::model_dir`]) and builds the placer.
    pub fn load(dir: &Path, settings: &ModelSettings, cem: CemSettings) -> Result<LearnedPlacer, PlacementError> {
        LearnedPlacer::new(PlacementModels::load(dir, settings)?, cem)
    }

    /// The models in use.
    pub fn models(&self) -> &PlacementModels {
        &self.models
    }

    /// The CEM settings in use.
    pub fn cem(&self) -> &CemSettings {
        &self.cem
    }

    /// [`Placer::place`] with the time spent in each stage.
    pub fn place_timed(
        &self,
        query: &PlacementQuery,
        n: usize,
        rng: &mut Rng,
    ) -> Result<(Vec<ScoredPlacement>, QueryTimings), PlacementError> {
        let start = Instant::now();
        let mut timings = QueryTimings::default();
        check_query(query)?;
        let object = PreparedCloud::new(&query.object.points).ok_or(PlacementError::EmptyCloud { which: "object" })?;
        let support =
            PreparedCloud::new(&query.support.points).ok_or(PlacementError::EmptyCloud { which: "support" })?;
        timings.preprocess = start.elapsed();
        if n == 0 {
            return Ok((Vec::new(), timings));
        }
        let pool = n * self.oversampling.proposals;
        let noise: Vec<[f32; 3]> = (0..pool)
            .map(|i| {
                if i == 0 {
                    [0.0; 3]
                } else {
                    [
                        StandardNormal.sample(rng),
                        StandardNormal.sample(rng),
                        StandardNormal.sample(rng),
                    ]
                }
            })
            .collect();
        let t = Instant::now();
        let vectors = self.models.proposal.propose(&object, &support, &noise)?;
        timings.proposal = t.elapsed();
        let mut proposals: Vec<Pose> = vectors.iter().map(|v| vector_to_pose(&v.map(f64::from))).collect();
        if self.oversampling.factor() > 1 {
            proposals = self.oversampling.pool(&proposals);
        }
        let support_rows: Vec<[f32; 4]> = support.centred.iter().map(|p| [p[0], p[1], p[2], 0.0]).collect();
        let check = self.overlap_check(&object, &support);
        let mut inputs_time = Duration::ZERO;
        let mut classifier_time = Duration::ZERO;
        let mut grouping_time = Duration::ZERO;
        let mut overlap_time = Duration::ZERO;
        let mut evaluations = 0;
        let mut overlap_rejected = 0;
        let mut value = |candidates: &[Pose]| {
            let t = Instant::now();
            let factors = overlap_factors(check.as_ref(), candidates);
            overlap_time += t.elapsed();
            let mut classify = |live: &[Pose]| {
                let t = Instant::now();
                let points = classifier_input(&object, &support_rows, live);
                inputs_time += t.elapsed();
                let t = Instant::now();
                let (logits, grouping) = self.models.classifier.stable_logits_timed(&points)?;
                classifier_time += t.elapsed();
                grouping_time += grouping;
                evaluations += live.len();
                Ok::<_, ModelError>(logits)
            };
            overlap_rejected += factors.iter().filter(|f| **f == 0.0).count();
            Ok::<_, PlacementError>(scored_where_not_cut(candidates, &factors, &mut classify)?)
        };
        // A pool is scored once: the chosen proposals keep their pool scores as CEM's start.
        let refined = if proposals.len() > n {
            let scores = value(&proposals)?;
            let chosen = select_diverse(&proposals, &scores, n, &DIVERSE);
            let initial: Vec<f64> = chosen.iter().map(|&i| scores[i]).collect();
            let chosen: Vec<Pose> = chosen.iter().map(|&i| proposals[i]).collect();
            refine_scored(&chosen, &initial, &self.cem, rng, value)?
        } else {
            refine(&proposals, &self.cem, rng, value)?
        };
        let out = refined
            .into_iter()
            .map(|r| ScoredPlacement {
                placement: world_from_centred(&r.placement, &object.offset, &support.offset),
                score: r.value,
            })
            .collect();
        timings.classifier_inputs = inputs_time;
        timings.classifier = classifier_time;
        timings.grouping = grouping_time;
        timings.overlap = overlap_time;
        timings.evaluations = evaluations;
        timings.overlap_rejected = overlap_rejected;
        timings.bookkeeping = start
            .elapsed()
            .saturating_sub(timings.preprocess + timings.proposal + inputs_time + classifier_time + overlap_time);
        Ok((out, timings))
    }

    /// The stable probabilities of world-frame `placements` of the query (as
    /// [`ScoredPlacement::placement`]), in batched classifier calls.
    pub fn score_world(&self, query: &PlacementQuery, placements: &[Pose]) -> Result<Vec<f64>, PlacementError> {
        check_query(query)?;
        let object = PreparedCloud::new(&query.object.points).ok_or(PlacementError::EmptyCloud { which: "object" })?;
        let support =
            PreparedCloud::new(&query.support.points).ok_or(PlacementError::EmptyCloud { which: "support" })?;
        if placements.is_empty() {
            return Ok(Vec::new());
        }
        let centred: Vec<Pose> = placements
            .iter()
            .map(|t| centred_from_world(t, &object.offset, &support.offset))
            .collect();
        Ok(self.score_centred(&object, &support, &centred)?)
    }

    /// The stable probabilities of centred placements `placements_centred` (`T_c`, object
    /// centred frame → support centred frame) of prepared clouds, in batched classifier calls.
    pub fn score_centred(
        &self,
        object: &PreparedCloud,
        support: &PreparedCloud,
        placements_centred: &[Pose],
    ) -> Result<Vec<f64>, ModelError> {
        let support_rows: Vec<[f32; 4]> = support.centred.iter().map(|p| [p[0], p[1], p[2], 0.0]).collect();
        let factors = overlap_factors(self.overlap_check(object, support).as_ref(), placements_centred);
        scored_where_not_cut(placements_centred, &factors, &mut |live: &[Pose]| {
            self.models
                .classifier
                .stable_logits(&classifier_input(object, &support_rows, live))
        })
    }

    fn overlap_check(&self, object: &PreparedCloud, support: &PreparedCloud) -> Option<OverlapCheck> {
        let settings = self.overlap?;
        let points =
            |c: &PreparedCloud| -> Vec<nalgebra::Point3<f32>> { c.centred.iter().map(|p| (*p).into()).collect() };
        Some(OverlapCheck {
            surface: SupportSurface::new(&points(support), settings)?,
            object: IndexedObject::new(&points(object)),
        })
    }
}

/// One query's overlap test: the support's surface and the object cloud, both centred as the
/// classifier's inputs.
struct OverlapCheck {
    surface: SupportSurface,
    object: IndexedObject,
}

/// Poses this close in both translation and rotation count as one placement for
/// [`select_diverse`]: the paper's diversity thresholds (τ1 = 0.03 m, τ2 = 30°).
const DIVERSE: (f64, f64) = (0.03, 0.5235987755982988);

/// The indices of `n` of the scored `poses`: walking them by decreasing score, first each pose
/// farther than `distinct` (m, rad) from every one chosen, then the best of the rest; in the order
/// chosen.
pub fn select_diverse(poses: &[Pose], scores: &[f64], n: usize, distinct: &(f64, f64)) -> Vec<usize> {
    let mut order: Vec<usize> = (0..poses.len().min(scores.len())).collect();
    order.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let mut chosen: Vec<usize> = Vec::with_capacity(n);
    let mut taken = vec![false; poses.len()];
    for &i in &order {
        if chosen.len() == n {
            break;
        }
        let new = chosen.iter().all(|&j| {
            let d = crate::geometry::pose_delta(&poses[j], &poses[i]);
            d.translation > distinct.0 || d.rotation > distinct.1
        });
        if new {
            chosen.push(i);
            taken[i] = true;
        }
    }
    for &i in &order {
        if chosen.len() == n {
            break;
        }
        if !taken[i] {
            chosen.push(i);
        }
    }
    chosen
}

/// The overlap check's factor of each centred candidate (1 without the check).
fn overlap_factors(check: Option<&OverlapCheck>, candidates: &[Pose]) -> Vec<f64> {
    match check {
        Some(check) => candidates
            .iter()
            .map(|pose| {
                check
                    .surface
                    .score_factor(&check.surface.overlap_at(&check.object, &pose.cast::<f32>()))
            })
            .collect(),
        None => vec![1.0; candidates.len()],
    }
}

/// Stable logits of the centred candidates handed to it.
type Classify<'a> = dyn FnMut(&[Pose]) -> Result<Vec<f32>, ModelError> + 'a;

/// The score of each candidate: `sigmoid(logit) · factor`, where `classify` gives the logits of
/// the candidates it is handed. A candidate whose overlap `factor` is 0 scores 0 whatever the
/// classifier would say, so it is never handed over: the check costs a fraction of a classifier
/// evaluation (in the placement bench's query it rejects 168 of 640 candidates).
fn scored_where_not_cut(
    candidates: &[Pose],
    factors: &[f64],
    classify: &mut Classify<'_>,
) -> Result<Vec<f64>, ModelError> {
    let live: Vec<usize> = (0..candidates.len()).filter(|&i| factors[i] > 0.0).collect();
    let mut scores = vec![0.0; candidates.len()];
    if live.is_empty() {
        return Ok(scores);
    }
    let poses: Vec<Pose> = live.iter().map(|&i| candidates[i]).collect();
    let logits = classify(&poses)?;
    for (&i, logit) in live.iter().zip(logits) {
        scores[i] = sigmoid(logit) * factors[i];
    }
    Ok(scores)
}

/// The classifier rows of each candidate: the centred object moved by the candidate (mask 1),
/// then `support_rows` (mask 0).
fn classifier_input(object: &PreparedCloud, support_rows: &[[f32; 4]], candidates: &[Pose]) -> Vec<[f32; 4]> {
    let mut rows = Vec::with_capacity(candidates.len() * CLASSIFIER_ROWS);
    for pose in candidates {
        let m = pose.to_homogeneous().cast::<f32>();
        for p in object.centred.iter().take(POINTS_PER_CLOUD) {
            let x = m[(0, 0)] * p[0] + m[(0, 1)] * p[1] + m[(0, 2)] * p[2] + m[(0, 3)];
            let y = m[(1, 0)] * p[0] + m[(1, 1)] * p[1] + m[(1, 2)] * p[2] + m[(1, 3)];
            let z = m[(2, 0)] * p[0] + m[(2, 1)] * p[1] + m[(2, 2)] * p[2] + m[(2, 3)];
            rows.push([x, y, z, 1.0]);
        }
        rows.extend_from_slice(support_rows);
    }
    rows
}

impl Placer for LearnedPlacer {
    fn name(&self) -> &'static str {
        "learned"
    }

    fn place(&self, query: &PlacementQuery, n: usize, rng: &mut Rng) -> Result<Vec<ScoredPlacement>, PlacementError> {
        self.place_timed(query, n, rng).map(|(out, _)| out)
    }

    fn score(&self, query: &PlacementQuery, placements: &[Pose]) -> Option<Result<Vec<f64>, PlacementError>> {
        Some(self.score_world(query, placements))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Frame, PointCloud};
    use crate::placement::cem::RefinedScore;
    use crate::placement::models::model_dir;
    use crate::seed;
    use nalgebra::Point3;

    /// A 10 cm bar above a 20 × 20 cm slab, world frame, away from the origin.
    fn query() -> PlacementQuery {
        let object = (0..600)
            .map(|i| Point3::new(0.4 + 0.1 * (i % 60) as f32 / 59.0, 0.2 + 0.002 * (i / 60) as f32, 0.3))
            .collect();
        let support = (0..2000)
            .map(|i| {
                Point3::new(
                    -0.1 + 0.2 * (i % 40) as f32 / 39.0,
                    -0.1 + 0.2 * (i / 40) as f32 / 49.0,
                    0.02,
                )
            })
            .collect();
        PlacementQuery {
            object: PointCloud::new(Frame::world(), object),
            support: PointCloud::new(Frame::world(), support),
        }
    }

    #[test]
    fn diverse_selection_takes_distinct_poses_first_then_the_best_of_the_rest() {
        let at = |x: f64, yaw_deg: f64| {
            Pose::from_parts(
                nalgebra::Translation3::new(x, 0.0, 0.0),
                nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), yaw_deg.to_radians()),
            )
        };
        // 0 and 1 are one placement (1 cm, 10° apart); 2 is 5 cm away; 3 is turned 90°.
        let poses = [
            at(0.0, 0.0),
            at(0.01, 10.0),
            at(0.05, 0.0),
            at(0.0, 90.0),
            at(0.011, 5.0),
        ];
        let scores = [0.9, 0.95, 0.5, 0.3, 0.94];
        // By score: 1 (0.95), then 4 and 0 are near 1, 2 is new, 3 is new.
        assert_eq!(select_diverse(&poses, &scores, 3, &DIVERSE), [1, 2, 3]);
        // Asked for more than there are distinct ones: the best duplicates fill in, by score.
        assert_eq!(select_diverse(&poses, &scores, 5, &DIVERSE), [1, 2, 3, 4, 0]);
        assert!(select_diverse(&poses, &scores, 0, &DIVERSE).is_empty());
    }

    #[test]
    fn the_pool_holds_each_proposal_turned_and_each_turn_shifted() {
        let p = Pose::from_parts(
            nalgebra::Translation3::new(0.01, 0.0, 0.02),
            nalgebra::UnitQuaternion::identity(),
        );
        let pool = Oversampling {
            proposals: 1,
            turns: 2,
            shifts: 4,
        };
        let out = pool.pool(&[p]);
        assert_eq!(out.len(), pool.factor());
        assert_eq!(out[0], p, "the proposal itself comes first");
        // The half turn about the support's vertical centre line, then its shifts.
        let turned = out[5];
        assert!((turned.translation.vector - nalgebra::Vector3::new(-0.01, 0.0, 0.02)).norm() < 1e-12);
        assert!((turned.rotation.angle() - std::f64::consts::PI).abs() < 1e-9);
        for (source, copies) in [(out[0], &out[1..5]), (turned, &out[6..10])] {
            for c in copies {
                let d = c.translation.vector - source.translation.vector;
                assert!((d.xy().norm() - SHIFT_M).abs() < 1e-12 && d.z.abs() < 1e-12);
                assert!(c.rotation.angle_to(&source.rotation) < 1e-12);
            }
        }
    }

    #[test]
    fn a_candidate_the_overlap_check_rejects_never_reaches_the_classifier() {
        let at = |x: f64| {
            Pose::from_parts(
                nalgebra::Translation3::new(x, 0.0, 0.0),
                nalgebra::UnitQuaternion::identity(),
            )
        };
        let candidates = [at(0.0), at(1.0), at(2.0), at(3.0)];
        let factors = [1.0, 0.0, 0.5, 0.0];
        let mut handed = Vec::new();
        let scores = scored_where_not_cut(&candidates, &factors, &mut |live: &[Pose]| {
            handed.extend_from_slice(live);
            Ok(vec![0.0; live.len()])
        })
        .unwrap();
        assert_eq!(handed, vec![candidates[0], candidates[2]]);
        assert_eq!(scores, vec![0.5, 0.0, 0.25, 0.0]);
        let mut called = false;
        let none = scored_where_not_cut(&candidates[1..2], &factors[1..2], &mut |_: &[Pose]| {
            called = true;
            Ok(Vec::new())
        })
        .unwrap();
        assert!(!called && none == vec![0.0]);
    }

    #[test]
    fn a_pool_is_scored_once_and_n_placements_come_back() {
        let settings = ModelSettings::default();
        let cem = CemSettings {
            refine_above: 0.0,
            ..CemSettings::default()
        };
        let placer = LearnedPlacer::load(&model_dir(None), &settings, cem).unwrap_or_else(|e| panic!("{e}"));
        assert!(placer.overlap().is_some(), "the overlap check is on by default");
        let pool = Oversampling {
            proposals: 2,
            turns: 3,
            shifts: 1,
        };
        let placer = placer.with_oversampling(pool).unwrap();
        let n = 4;
        let (out, timings) = placer.place_timed(&query(), n, &mut seed::rng(1, "test", 0)).unwrap();
        assert_eq!(out.len(), n);
        // The pool (2 · 3 · 2 per placement) once, then CEM's draws for the n chosen, which keep
        // their pool scores (every one refined here). A candidate the overlap check rejects is
        // not handed to the classifier.
        assert_eq!(
            timings.evaluations + timings.overlap_rejected,
            n * pool.factor() + n * cem.iterations * cem.population
        );
        let again = placer.place(&query(), n, &mut seed::rng(1, "test", 0)).unwrap();
        assert_eq!(out, again, "the same seed gives the same placements");
        let bad = Oversampling {
            proposals: 0,
            ..Oversampling::default()
        };
        let placer = placer.with_oversampling(Oversampling::default()).unwrap();
        assert!(matches!(
            placer.with_oversampling(bad),
            Err(PlacementError::BadSetting {
                field: "oversampling.proposals",
                ..
            })
        ));
    }

    #[test]
    fn scores_are_the_classifiers_and_refinement_never_lowers_them() {
        let settings = ModelSettings::default();
        let dir = model_dir(None);
        // Every proposal refined (no gate), so the draws of the three placers line up.
        let all = CemSettings {
            refine_above: 0.0,
            ..CemSettings::default()
        };
        let best = CemSettings {
            score: RefinedScore::Best,
            ..all
        };
        let refined = LearnedPlacer::load(&dir, &settings, best).unwrap_or_else(|e| panic!("{e}"));
        let mean = LearnedPlacer::load(&dir, &settings, all).unwrap();
        let unrefined = LearnedPlacer::load(&dir, &settings, CemSettings { iterations: 0, ..all }).unwrap();
        let q = query();
        let n = 6;
        let (out, timings) = refined.place_timed(&q, n, &mut seed::rng(4, "test", 0)).unwrap();
        assert_eq!(out.len(), n);
        assert_eq!(
            timings.evaluations + timings.overlap_rejected,
            n * CemSettings::default().evaluations_per_proposal()
        );
        // The same seed gives the same noise, hence the same proposals (and the same draws).
        let base = unrefined.place(&q, n, &mut seed::rng(4, "test", 0)).unwrap();
        let averaged = mean.place(&q, n, &mut seed::rng(4, "test", 0)).unwrap();
        let object = PreparedCloud::new(&q.object.points).unwrap();
        let support = PreparedCloud::new(&q.support.points).unwrap();
        let centred: Vec<Pose> = out
            .iter()
            .map(|s| centred_from_world(&s.placement, &object.offset, &support.offset))
            .collect();
        let rescored = refined.score_centred(&object, &support, &centred).unwrap();
        for (((s, b), r), m) in out.iter().zip(&base).zip(&rescored).zip(&averaged) {
            assert!((0.0..=1.0).contains(&s.score));
            assert!(s.score >= b.score, "refined {} < unrefined {}", s.score, b.score);
            // The world-frame placement maps back to the centred candidate that was scored.
            assert!(
                (s.score - r).abs() < 1e-3,
                "score {} but the classifier says {r}",
                s.score
            );
            // The mean score: the same placement, scored at most as high as the best value.
            assert_eq!(m.placement, s.placement);
            assert!(m.score <= s.score + 1e-12, "mean {} > best {}", m.score, s.score);
        }
    }
}
