//! The learned placement predictor: proposal network, then CEM refinement scored by the stability
//! classifier.
//!
//! **Owns:** [`LearnedPlacer`]: the order of a query (prepare both clouds, draw the noise rows, one
//! proposal call, batched classifier calls inside CEM, back to world frame) and its timing
//! breakdown. **Must not touch:** model files (loaded by [`super::models`]), physics, the CLI.
//!
//! **Main types:** [`LearnedPlacer`], [`QueryTimings`].

use super::baselines::check_query;
use super::cem::{CemSettings, refine};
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

/// Test-time oversampling for diverse placements: a pool of `proposals × turns` candidates per
/// placement asked, scored once, from which the `n` placements returned are chosen distinct
/// first (see [`select_diverse`]) and then refined by CEM. The default (1, 1) is the paper's
/// method: the `n` proposals as they come.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Oversampling {
    /// Proposals drawn per placement asked (≥ 1).
    pub proposals: usize,
    /// Copies of each proposal turned about the support's vertical centre line, evenly over a
    /// full turn, the proposal itself included (≥ 1): a tool leaning in a mug or lying in a
    /// box rests as well a quarter turn round.
    pub turns: usize,
}

impl Default for Oversampling {
    fn default() -> Self {
        Oversampling { proposals: 1, turns: 1 }
    }
}

impl Oversampling {
    /// The pool `regrasp place` and `regrasp eval placement` use by default: 2 proposals, each
    /// in 4 turns, per placement asked. Chosen on the train split (`docs/placement.md`): it
    /// nearly doubles the distinct stable placements for about 2.6 times the classifier calls.
    pub const DIVERSE: Oversampling = Oversampling { proposals: 2, turns: 4 };

    /// Candidates pooled per placement asked.
    pub fn factor(&self) -> usize {
        self.proposals * self.turns
    }

    /// Checks both counts; the error names the first out of range.
    pub fn validate(&self) -> Result<(), PlacementError> {
        for (field, v) in [
            ("oversampling.proposals", self.proposals),
            ("oversampling.turns", self.turns),
        ] {
            if !(1..=64).contains(&v) {
                return Err(PlacementError::BadSetting {
                    field,
                    value: v as f64,
                    expected: "1 ..= 64",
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
        let turns = self.oversampling.turns;
        if turns > 1 {
            proposals = proposals
                .iter()
                .flat_map(|p| {
                    (0..turns).map(move |k| {
                        let angle = std::f64::consts::TAU * k as f64 / turns as f64;
                        nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), angle) * *p
                    })
                })
                .collect();
        }
        let support_rows: Vec<[f32; 4]> = support.centred.iter().map(|p| [p[0], p[1], p[2], 0.0]).collect();
        let check = self.overlap_check(&object, &support);
        let mut inputs_time = Duration::ZERO;
        let mut classifier_time = Duration::ZERO;
        let mut grouping_time = Duration::ZERO;
        let mut overlap_time = Duration::ZERO;
        let mut evaluations = 0;
        let mut value = |candidates: &[Pose]| {
            let t = Instant::now();
            let points = classifier_input(&object, &support_rows, candidates);
            inputs_time += t.elapsed();
            let t = Instant::now();
            let (logits, grouping) = self.models.classifier.stable_logits_timed(&points)?;
            classifier_time += t.elapsed();
            grouping_time += grouping;
            evaluations += candidates.len();
            let t = Instant::now();
            let scores = overlap_scored(check.as_ref(), candidates, logits);
            overlap_time += t.elapsed();
            Ok::<_, PlacementError>(scores)
        };
        if proposals.len() > n {
            let scores = value(&proposals)?;
            proposals = select_diverse(&proposals, &scores, n, &DIVERSE);
        }
        let refined = refine(&proposals, &self.cem, rng, value)?;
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
        let points = classifier_input(object, &support_rows, placements_centred);
        let logits = self.models.classifier.stable_logits(&points)?;
        Ok(overlap_scored(
            self.overlap_check(object, support).as_ref(),
            placements_centred,
            logits,
        ))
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

/// `n` of the scored `poses`: walking them by decreasing score, first each pose farther than
/// `distinct` (m, rad) from every one chosen, then the best of the rest; in the order chosen.
pub fn select_diverse(poses: &[Pose], scores: &[f64], n: usize, distinct: &(f64, f64)) -> Vec<Pose> {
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
    chosen.into_iter().map(|i| poses[i]).collect()
}

/// The stable probabilities of `candidates` (centred placements) from their classifier
/// `logits`, times the overlap factor of each when `check` is given.
fn overlap_scored(check: Option<&OverlapCheck>, candidates: &[Pose], logits: Vec<f32>) -> Vec<f64> {
    logits
        .into_iter()
        .zip(candidates)
        .map(|(logit, pose)| {
            let p = sigmoid(logit);
            match check {
                Some(check) => {
                    p * check
                        .surface
                        .score_factor(&check.surface.overlap_at(&check.object, &pose.cast::<f32>()))
                }
                None => p,
            }
        })
        .collect()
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
        let chosen = select_diverse(&poses, &scores, 3, &DIVERSE);
        // By score: 1 (0.95), then 4 and 0 are near 1, 2 is new, 3 is new.
        assert_eq!(chosen, vec![poses[1], poses[2], poses[3]]);
        // Asked for more than there are distinct ones: the best duplicates fill in, by score.
        let chosen = select_diverse(&poses, &scores, 5, &DIVERSE);
        assert_eq!(chosen, vec![poses[1], poses[2], poses[3], poses[4], poses[0]]);
        assert!(select_diverse(&poses, &scores, 0, &DIVERSE).is_empty());
    }

    #[test]
    fn a_pool_is_scored_once_and_n_placements_come_back() {
        let settings = ModelSettings::default();
        let placer =
            LearnedPlacer::load(&model_dir(None), &settings, CemSettings::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(placer.overlap().is_some(), "the overlap check is on by default");
        let pool = Oversampling { proposals: 2, turns: 3 };
        let placer = placer.with_oversampling(pool).unwrap();
        let n = 4;
        let (out, timings) = placer.place_timed(&query(), n, &mut seed::rng(1, "test", 0)).unwrap();
        assert_eq!(out.len(), n);
        // The pool (2 · 3 per placement) once, then CEM on the n chosen.
        assert_eq!(
            timings.evaluations,
            n * pool.factor() + n * CemSettings::default().evaluations_per_proposal()
        );
        let again = placer.place(&query(), n, &mut seed::rng(1, "test", 0)).unwrap();
        assert_eq!(out, again, "the same seed gives the same placements");
        let bad = Oversampling { proposals: 0, turns: 1 };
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
        let best = CemSettings {
            score: RefinedScore::Best,
            ..CemSettings::default()
        };
        let refined = LearnedPlacer::load(&dir, &settings, best).unwrap_or_else(|e| panic!("{e}"));
        let mean = LearnedPlacer::load(&dir, &settings, CemSettings::default()).unwrap();
        let unrefined = LearnedPlacer::load(
            &dir,
            &settings,
            CemSettings {
                iterations: 0,
                ..CemSettings::default()
            },
        )
        .unwrap();
        let q = query();
        let n = 6;
        let (out, timings) = refined.place_timed(&q, n, &mut seed::rng(4, "test", 0)).unwrap();
        assert_eq!(out.len(), n);
        assert_eq!(
            timings.evaluations,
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
