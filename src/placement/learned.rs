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
    /// Everything else: noise, CEM sampling and updates, frame changes.
    pub bookkeeping: Duration,
    /// Classifier evaluations (candidates scored).
    pub evaluations: usize,
}

/// The learned method (name `learned`): `n` proposals from the proposal network (noise row 0 is
/// zero, the others N(0, I) from the caller's rng), each refined by CEM with the classifier's
/// stable probability as value; returns one world-frame placement per proposal, in proposal order,
/// scored by `sigmoid(stable_logit)` of the returned placement.
#[derive(Debug)]
pub struct LearnedPlacer {
    models: PlacementModels,
    cem: CemSettings,
}

impl LearnedPlacer {
    /// A placer over loaded models; fails when `cem` is out of range.
    pub fn new(models: PlacementModels, cem: CemSettings) -> Result<LearnedPlacer, PlacementError> {
        cem.validate()?;
        Ok(LearnedPlacer { models, cem })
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
        let noise: Vec<[f32; 3]> = (0..n)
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
        let proposals: Vec<Pose> = vectors.iter().map(|v| vector_to_pose(&v.map(f64::from))).collect();
        let support_rows: Vec<[f32; 4]> = support.centred.iter().map(|p| [p[0], p[1], p[2], 0.0]).collect();
        let mut inputs_time = Duration::ZERO;
        let mut classifier_time = Duration::ZERO;
        let mut grouping_time = Duration::ZERO;
        let mut evaluations = 0;
        let refined = refine(&proposals, &self.cem, rng, |candidates: &[Pose]| {
            let t = Instant::now();
            let points = classifier_input(&object, &support_rows, candidates);
            inputs_time += t.elapsed();
            let t = Instant::now();
            let (logits, grouping) = self.models.classifier.stable_logits_timed(&points)?;
            classifier_time += t.elapsed();
            grouping_time += grouping;
            evaluations += candidates.len();
            Ok::<_, PlacementError>(logits.into_iter().map(sigmoid).collect())
        })?;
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
        timings.evaluations = evaluations;
        timings.bookkeeping = start
            .elapsed()
            .saturating_sub(timings.preprocess + timings.proposal + inputs_time + classifier_time);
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
        Ok(self
            .models
            .classifier
            .stable_logits(&points)?
            .into_iter()
            .map(sigmoid)
            .collect())
    }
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
    fn scores_are_the_classifiers_and_refinement_never_lowers_them() {
        let settings = ModelSettings::default();
        let dir = model_dir(None);
        let refined = LearnedPlacer::load(&dir, &settings, CemSettings::default()).unwrap_or_else(|e| panic!("{e}"));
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
        // The same seed gives the same noise, hence the same proposals.
        let base = unrefined.place(&q, n, &mut seed::rng(4, "test", 0)).unwrap();
        let object = PreparedCloud::new(&q.object.points).unwrap();
        let support = PreparedCloud::new(&q.support.points).unwrap();
        let centred: Vec<Pose> = out
            .iter()
            .map(|s| centred_from_world(&s.placement, &object.offset, &support.offset))
            .collect();
        let rescored = refined.score_centred(&object, &support, &centred).unwrap();
        for ((s, b), r) in out.iter().zip(&base).zip(&rescored) {
            assert!((0.0..=1.0).contains(&s.score));
            assert!(s.score >= b.score, "refined {} < unrefined {}", s.score, b.score);
            // The world-frame placement maps back to the centred candidate that was scored.
            assert!(
                (s.score - r).abs() < 1e-3,
                "score {} but the classifier says {r}",
                s.score
            );
        }
    }
}
