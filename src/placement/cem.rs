//! Cross-entropy-method refinement of proposed placements, the classifier's stable probability
//! being the value to maximise.
//!
//! **Owns:** [`CemSettings`] (defaults, validation) and the search loop: sampling, elite
//! selection, mean/std updates, keeping the best candidate seen and the value it reports.
//! **Must not touch:** the networks themselves (the value comes in as a closure), files.
//!
//! **Main types:** [`CemSettings`], [`Refined`]; functions [`refine`], [`refine_scored`].
//!
//! The search variable of each proposal is the 6-vector `δ = [δt (m), δr (rad)]` of a correction
//! of the proposal `(t₀, R₀)` (a centred placement `T_c`): the candidate is
//! `(t₀ + δt, exp(δr) · R₀)`, i.e. a shift in the support's centred frame and a rotation about the
//! placed object's centred origin. `δ` starts at mean 0 with the initial stds, every draw's
//! perturbation is clipped per dimension, the mean moves to the log-rank-weighted mean of the
//! elites, and the std to their weighted spread around the old mean (floored at `min_std`). This
//! is the paper's search (`ES.py`) with two documented changes: the space is the tangent space at
//! the proposal instead of Euler angles, and the **unrefined proposal is scored too** (the official
//! code injects a near-identity "elite" instead and never scores the proposal). Each proposal's
//! result is the best candidate seen over all iterations, scored by default with the mean of every
//! value seen for it ([`RefinedScore`]). All proposals are searched together: one
//! value call per generation covers every proposal's population. A proposal scored below
//! [`CemSettings::refine_above`] is not searched at all ([`refine_scored`] also takes values
//! already known, as an oversampling pool's).

use super::PlacementError;
use crate::geometry::Pose;
use crate::seed::Rng;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand_distr::{Distribution, StandardNormal};

/// The search parameters (the paper's test-time setting by default).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CemSettings {
    /// Generations (default 1, as the paper's evaluation; 0 = score the proposals only).
    pub iterations: usize,
    /// Candidates drawn per proposal and generation (default 4, ≥ 1).
    pub population: usize,
    /// Elites that set the next mean (default 2, 1 ..= population).
    pub elites: usize,
    /// Initial std of the translation correction, m (default 0.01).
    pub initial_std_translation: f64,
    /// Initial std of the rotation correction, rad (default 0.01).
    pub initial_std_rotation: f64,
    /// Bound of each translation perturbation per axis, m (default 0.003, the paper's clip).
    pub clip_translation: f64,
    /// Bound of each rotation perturbation per axis, rad (default 0.003, the paper's clip).
    pub clip_rotation: f64,
    /// Floor of every std after an update, m or rad (default 0.001).
    pub min_std: f64,
    /// What a refined placement's value is (default [`RefinedScore::Mean`]).
    #[serde(default)]
    pub score: RefinedScore,
    /// Proposals whose unrefined value is below this are not refined: they keep their own pose
    /// and value, and cost no draws (default 0.5; 0: every proposal is refined, as the paper).
    /// With [`RefinedScore::Mean`] a proposal at 0.5 passes the 0.8 threshold only if its four
    /// draws within 3 mm of it average 0.875, which is the classifier's noise rather than a better
    /// placement; the gate saves their classifier calls. On the train split's validation items
    /// gates of 0, 0.3 and 0.5 gave the same figures within one placement of the single-pair
    /// categories (`docs/placement.md`). `0 ..= 1`.
    #[serde(default)]
    pub refine_above: f64,
}

/// The value [`refine`] reports for a proposal's result. The placement is the best candidate
/// seen either way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RefinedScore {
    /// The best candidate's own value: the paper's. The maximum of several noisy scores of
    /// nearly one pose is biased up, so borderline placements pass the threshold on noise.
    Best,
    /// The mean of every value seen for the proposal: the unrefined proposal's and every CEM
    /// draw's. With the default clip every draw is within 3 mm and 0.003 rad of the proposal,
    /// far below what a depth camera resolves, so this is the classifier's estimate that a
    /// placement *there* is stable, robust to its noise. On the train split (classifier v3) it
    /// raised accuracy from 0.755 to 0.798 (`docs/placement.md`).
    #[default]
    Mean,
}

impl Default for CemSettings {
    fn default() -> Self {
        CemSettings {
            iterations: 1,
            population: 4,
            elites: 2,
            initial_std_translation: 0.01,
            initial_std_rotation: 0.01,
            clip_translation: 0.003,
            clip_rotation: 0.003,
            min_std: 0.001,
            score: RefinedScore::default(),
            refine_above: 0.5,
        }
    }
}

impl RefinedScore {
    /// The name `--cem-score` takes.
    pub fn name(&self) -> &'static str {
        match self {
            RefinedScore::Best => "best",
            RefinedScore::Mean => "mean",
        }
    }
}

impl std::fmt::Display for RefinedScore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for RefinedScore {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "best" => Ok(RefinedScore::Best),
            "mean" => Ok(RefinedScore::Mean),
            other => Err(format!("unknown CEM score `{other}`, expected best or mean")),
        }
    }
}

impl CemSettings {
    /// Checks every field; the error names the first one out of range.
    pub fn validate(&self) -> Result<(), PlacementError> {
        let bad = |field: &'static str, value: f64, expected: &'static str| {
            Err(PlacementError::BadSetting { field, value, expected })
        };
        if self.iterations > 100 {
            return bad("cem.iterations", self.iterations as f64, "0 ..= 100");
        }
        if !(1..=1000).contains(&self.population) {
            return bad("cem.population", self.population as f64, "1 ..= 1000");
        }
        if !(1..=self.population).contains(&self.elites) {
            return bad("cem.elites", self.elites as f64, "1 ..= population");
        }
        let lengths = [
            ("cem.initial_std_translation", self.initial_std_translation, "0 ..= 1 m"),
            ("cem.initial_std_rotation", self.initial_std_rotation, "0 ..= 1 rad"),
            ("cem.clip_translation", self.clip_translation, "0 ..= 1 m"),
            ("cem.clip_rotation", self.clip_rotation, "0 ..= 1 rad"),
            ("cem.min_std", self.min_std, "0 ..= 1"),
            ("cem.refine_above", self.refine_above, "0 ..= 1"),
        ];
        for (field, v, expected) in lengths {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return bad(field, v, expected);
            }
        }
        Ok(())
    }

    /// Value evaluations per proposal: the unrefined proposal plus `iterations · population`
    /// (for a proposal [`CemSettings::refine_above`] lets through).
    pub fn evaluations_per_proposal(&self) -> usize {
        1 + self.iterations * self.population
    }
}

/// The outcome for one proposal.
#[derive(Clone, Debug, PartialEq)]
pub struct Refined {
    /// The best candidate seen, same frames as the proposal.
    pub placement: Pose,
    /// Its value (stable probability) as [`CemSettings::score`] defines it.
    pub value: f64,
    /// The unrefined proposal's value.
    pub initial_value: f64,
}

/// The candidate for correction `delta` of `proposal` (see the module doc).
pub fn apply_correction(proposal: &Pose, delta: &[f64; 6]) -> Pose {
    let t = proposal.translation.vector + Vector3::new(delta[0], delta[1], delta[2]);
    let r = UnitQuaternion::from_scaled_axis(Vector3::new(delta[3], delta[4], delta[5])) * proposal.rotation;
    Pose::from_parts(Translation3::from(t), r)
}

/// Refines every proposal (centred placements, or any frame the value understands). `value` gets
/// a batch of candidates and returns one value per candidate, higher is better; it is called once
/// for the unrefined proposals and once per generation for all proposals' populations together.
/// Random draws come from `rng`, in a fixed order (generation, proposal, member, dimension).
pub fn refine<E>(
    proposals: &[Pose],
    settings: &CemSettings,
    rng: &mut Rng,
    mut value: impl FnMut(&[Pose]) -> Result<Vec<f64>, E>,
) -> Result<Vec<Refined>, E>
where
    E: From<PlacementError>,
{
    settings.validate()?;
    if proposals.is_empty() {
        return Ok(Vec::new());
    }
    let initial = value(proposals)?;
    refine_scored(proposals, &initial, settings, rng, value)
}

/// [`refine`] of proposals whose unrefined values are already known (`initial[i]` is the value
/// of `proposals[i]`, e.g. from scoring an oversampling pool), so they are not scored again.
/// `value` is called once per generation; a proposal below [`CemSettings::refine_above`] draws
/// nothing, and a generation with no proposal left to refine makes no call.
pub fn refine_scored<E>(
    proposals: &[Pose],
    initial: &[f64],
    settings: &CemSettings,
    rng: &mut Rng,
    mut value: impl FnMut(&[Pose]) -> Result<Vec<f64>, E>,
) -> Result<Vec<Refined>, E>
where
    E: From<PlacementError>,
{
    settings.validate()?;
    let n = proposals.len();
    check_len(initial.len(), n)?;
    let mut best: Vec<Refined> = proposals
        .iter()
        .zip(initial)
        .map(|(p, &v)| Refined {
            placement: *p,
            value: v,
            initial_value: v,
        })
        .collect();
    // A NaN value is refined rather than silently kept.
    let live: Vec<usize> = (0..n)
        .filter(|&i| initial[i] >= settings.refine_above || initial[i].is_nan())
        .collect();
    let (st, sr) = (settings.initial_std_translation, settings.initial_std_rotation);
    let mut mean = vec![[0.0f64; 6]; n];
    let mut std = vec![[st, st, st, sr, sr, sr]; n];
    let clip = [
        settings.clip_translation,
        settings.clip_translation,
        settings.clip_translation,
        settings.clip_rotation,
        settings.clip_rotation,
        settings.clip_rotation,
    ];
    let m = settings.population;
    let weights = elite_weights(settings.elites);
    // Per proposal: the sum and count of every value seen, for `RefinedScore::Mean`.
    let mut seen: Vec<(f64, usize)> = initial.iter().map(|&v| (v, 1)).collect();
    for _ in 0..settings.iterations {
        if live.is_empty() {
            break;
        }
        let mut deltas = Vec::with_capacity(live.len() * m);
        for &i in &live {
            let (mu, sd) = (&mean[i], &std[i]);
            for _ in 0..m {
                let mut d = [0.0f64; 6];
                for k in 0..6 {
                    let eps: f64 = StandardNormal.sample(rng);
                    d[k] = mu[k] + (sd[k] * eps).clamp(-clip[k], clip[k]);
                }
                deltas.push(d);
            }
        }
        let candidates: Vec<Pose> = deltas
            .iter()
            .enumerate()
            .map(|(j, d)| apply_correction(&proposals[live[j / m]], d))
            .collect();
        let values = value(&candidates)?;
        check_len(values.len(), candidates.len())?;
        for (slot, &i) in live.iter().enumerate() {
            let vals = &values[slot * m..(slot + 1) * m];
            let ds = &deltas[slot * m..(slot + 1) * m];
            seen[i].0 += vals.iter().sum::<f64>();
            seen[i].1 += m;
            // Members by decreasing value; ties (and NaN) keep draw order.
            let mut order: Vec<usize> = (0..m).collect();
            order.sort_by(|&a, &b| vals[b].partial_cmp(&vals[a]).unwrap_or(std::cmp::Ordering::Equal));
            if let Some(&top) = order.first()
                && vals[top] > best[i].value
            {
                best[i].value = vals[top];
                best[i].placement = candidates[slot * m + top];
            }
            let old = mean[i];
            let mut new_mean = [0.0f64; 6];
            let mut var = [0.0f64; 6];
            for (w, &j) in weights.iter().zip(&order) {
                for k in 0..6 {
                    new_mean[k] += w * ds[j][k];
                    var[k] += w * (ds[j][k] - old[k]).powi(2);
                }
            }
            mean[i] = new_mean;
            for k in 0..6 {
                std[i][k] = var[k].sqrt().max(settings.min_std);
            }
        }
    }
    if settings.score == RefinedScore::Mean {
        for (b, &(sum, count)) in best.iter_mut().zip(&seen) {
            b.value = sum / count as f64;
        }
    }
    Ok(best)
}

/// Log-rank weights `ln((e + 1) / i)`, i = 1..=e, normalised (e = 2: ≈ 0.73, 0.27).
fn elite_weights(elites: usize) -> Vec<f64> {
    let e = elites as f64;
    let raw: Vec<f64> = (1..=elites).map(|i| ((e + 1.0) / i as f64).ln()).collect();
    let sum: f64 = raw.iter().sum();
    raw.iter().map(|w| w / sum).collect()
}

fn check_len(found: usize, expected: usize) -> Result<(), PlacementError> {
    if found == expected {
        Ok(())
    } else {
        Err(PlacementError::ValueCount { found, expected })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed;

    /// A smooth value peaked at translation `goal` (and the identity rotation).
    fn peaked(goal: Vector3<f64>) -> impl FnMut(&[Pose]) -> Result<Vec<f64>, PlacementError> {
        move |poses| {
            Ok(poses
                .iter()
                .map(|p| {
                    let d = (p.translation.vector - goal).norm_squared() + p.rotation.angle().powi(2) * 0.01;
                    (-d / 1e-4).exp()
                })
                .collect())
        }
    }

    #[test]
    fn refinement_never_loses_the_proposal_and_climbs() {
        let proposals = vec![Pose::translation(0.01, 0.0, 0.0), Pose::translation(0.0, 0.0, 0.0)];
        let settings = CemSettings {
            iterations: 10,
            population: 16,
            elites: 4,
            clip_translation: 0.01,
            score: RefinedScore::Best,
            refine_above: 0.0,
            ..CemSettings::default()
        };
        let mut calls = Vec::new();
        let goal = Vector3::new(0.0, 0.0, 0.0);
        let mut value = peaked(goal);
        let out = refine(&proposals, &settings, &mut seed::rng(1, "test", 0), |p: &[Pose]| {
            calls.push(p.len());
            value(p)
        })
        .unwrap();
        // One batched call for the proposals, then one per generation for all populations.
        assert_eq!(
            calls,
            [2].into_iter().chain(std::iter::repeat_n(32, 10)).collect::<Vec<_>>()
        );
        // The second proposal is already at the peak: the unrefined candidate must be kept.
        assert_eq!(out[1].placement, proposals[1]);
        assert!((out[1].value - 1.0).abs() < 1e-12);
        // The first climbs well above its start.
        assert!(out[0].initial_value < 0.4, "{}", out[0].initial_value);
        assert!(out[0].value > 0.9, "{}", out[0].value);
        for r in &out {
            assert!(r.value >= r.initial_value);
        }
    }

    #[test]
    fn perturbations_respect_the_clip_and_zero_iterations_only_score() {
        let proposal = Pose::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.5, -0.2, 0.1));
        let settings = CemSettings::default();
        let mut seen = Vec::new();
        refine(&[proposal], &settings, &mut seed::rng(2, "test", 0), |p: &[Pose]| {
            seen.extend_from_slice(p);
            Ok::<_, PlacementError>(vec![0.5; p.len()])
        })
        .unwrap();
        assert_eq!(seen.len(), settings.evaluations_per_proposal());
        assert_eq!(seen[0], proposal);
        for c in &seen[1..] {
            let dt = c.translation.vector - proposal.translation.vector;
            assert!(dt.iter().all(|v| v.abs() <= 0.003 + 1e-12), "{dt:?}");
            let dr = (c.rotation * proposal.rotation.inverse()).scaled_axis();
            assert!(dr.iter().all(|v| v.abs() <= 0.003 + 1e-9), "{dr:?}");
            assert_ne!(*c, proposal);
        }
        let none = CemSettings {
            iterations: 0,
            ..settings
        };
        let mut count = 0;
        let out = refine(&[proposal], &none, &mut seed::rng(2, "test", 0), |p: &[Pose]| {
            count += p.len();
            Ok::<_, PlacementError>(vec![0.25; p.len()])
        })
        .unwrap();
        assert_eq!((count, out[0].value, out[0].placement), (1, 0.25, proposal));
    }

    #[test]
    fn the_mean_score_is_the_mean_of_every_value_seen_at_the_best_candidate() {
        let proposals = vec![Pose::translation(0.004, 0.0, 0.0), Pose::translation(0.0, 0.0, 0.0)];
        let run = |score| {
            let settings = CemSettings {
                iterations: 2,
                score,
                ..CemSettings::default()
            };
            let mut value = peaked(Vector3::zeros());
            let mut values: Vec<Vec<f64>> = Vec::new();
            let out = refine(&proposals, &settings, &mut seed::rng(3, "test", 0), |p: &[Pose]| {
                let v = value(p)?;
                values.push(v.clone());
                Ok::<_, PlacementError>(v)
            })
            .unwrap();
            (out, values)
        };
        let (mean, values) = run(RefinedScore::Mean);
        let population = CemSettings::default().population;
        for (i, r) in mean.iter().enumerate() {
            // Proposal i's values: its unrefined one, then its population of each generation.
            let mut own = vec![values[0][i]];
            for generation in &values[1..] {
                own.extend_from_slice(&generation[i * population..(i + 1) * population]);
            }
            let expected = own.iter().sum::<f64>() / own.len() as f64;
            assert!((r.value - expected).abs() < 1e-12, "{} against {expected}", r.value);
            assert!(r.value < own.iter().copied().fold(f64::MIN, f64::max));
        }
        // The same draws with the best value: the same placements, each scored by its own value.
        let (best, _) = run(RefinedScore::Best);
        let mut value = peaked(Vector3::zeros());
        for (m, b) in mean.iter().zip(&best) {
            assert_eq!(m.placement, b.placement);
            assert_eq!(b.value, value(&[b.placement]).unwrap()[0]);
        }
    }

    #[test]
    fn proposals_below_the_gate_draw_nothing_and_known_values_are_not_rescored() {
        let proposals = vec![
            Pose::translation(0.004, 0.0, 0.0),
            Pose::translation(0.02, 0.0, 0.0),
            Pose::translation(0.0, 0.0, 0.0),
        ];
        let mut value = peaked(Vector3::zeros());
        let initial = value(&proposals).unwrap();
        assert!(initial[1] < 0.1 && initial[0] > 0.1, "{initial:?}");
        let settings = CemSettings {
            iterations: 2,
            refine_above: 0.1,
            ..CemSettings::default()
        };
        let mut seen: Vec<Vec<Pose>> = Vec::new();
        let out = refine_scored(
            &proposals,
            &initial,
            &settings,
            &mut seed::rng(7, "test", 0),
            |p: &[Pose]| {
                seen.push(p.to_vec());
                value(p)
            },
        )
        .unwrap();
        // No call for the known values; each generation draws for proposals 0 and 2 only.
        let m = settings.population;
        assert_eq!(seen.iter().map(Vec::len).collect::<Vec<_>>(), [2 * m, 2 * m]);
        for generation in &seen {
            for c in generation {
                let near = |i: usize| (c.translation.vector - proposals[i].translation.vector).norm() < 0.01;
                assert!(near(0) || near(2), "a draw of the gated proposal: {c:?}");
            }
        }
        assert_eq!((out[1].placement, out[1].value), (proposals[1], initial[1]));
        assert!(out[0].value != initial[0] && out[2].value != initial[2]);
        // The gate at 0 refines everything, as `refine`, from the same draws.
        let all = CemSettings {
            refine_above: 0.0,
            ..settings
        };
        let direct = refine(&proposals, &all, &mut seed::rng(7, "test", 0), peaked(Vector3::zeros())).unwrap();
        let known = refine_scored(
            &proposals,
            &initial,
            &all,
            &mut seed::rng(7, "test", 0),
            peaked(Vector3::zeros()),
        );
        assert_eq!(known.unwrap(), direct);
        // Every proposal gated (the two below the peak): no call at all.
        let none = CemSettings {
            refine_above: 1.0,
            ..settings
        };
        let out = refine_scored(
            &proposals[..2],
            &initial[..2],
            &none,
            &mut seed::rng(7, "test", 0),
            |_: &[Pose]| Err::<Vec<f64>, _>(PlacementError::ValueCount { found: 0, expected: 0 }),
        )
        .unwrap();
        assert_eq!(out.iter().map(|r| r.value).collect::<Vec<_>>(), initial[..2]);
        let err = CemSettings {
            refine_above: 1.5,
            ..CemSettings::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(err.contains("cem.refine_above") && err.contains("1.5"), "{err}");
    }

    #[test]
    fn refinement_is_reproducible_from_the_seed() {
        let proposals = vec![Pose::translation(0.004, -0.002, 0.001); 3];
        let settings = CemSettings {
            iterations: 3,
            ..CemSettings::default()
        };
        let run = |s| {
            refine(
                &proposals,
                &settings,
                &mut seed::rng(s, "test", 0),
                peaked(Vector3::zeros()),
            )
            .unwrap()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn bad_settings_and_bad_value_counts_are_errors() {
        let s = CemSettings {
            elites: 5,
            ..CemSettings::default()
        };
        let err = s.validate().unwrap_err().to_string();
        assert!(err.contains("cem.elites") && err.contains('5'), "{err}");
        let err = refine(
            &[Pose::identity()],
            &CemSettings::default(),
            &mut seed::rng(0, "t", 0),
            |_| Ok::<_, PlacementError>(vec![]),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("0 values") && err.contains("expected 1"), "{err}");
        assert!((elite_weights(2)[0] - 0.7304).abs() < 1e-3);
    }
}
