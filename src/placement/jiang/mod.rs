//! The Jiang et al. baseline (ICRA 2012, "Learning to place new objects"), from clouds only:
//! hand-crafted geometric features of a (placement, object cloud, support cloud) triple scored by
//! a Gaussian-kernel SVM with a Platt-scaled probability, over random or heuristic candidates.
//!
//! **Owns:** the feature definitions ([`FEATURE_NAMES`], in `features.rs`), the SVM model file
//! (`models/jiang-svm.json`, [`JiangModel`]) and its training ([`train`]), and [`JiangPlacer`].
//! **Must not touch:** meshes or physics (only the query's clouds are used), the dataset files
//! (training takes in-memory samples), the candidate samplers (they are `baselines`').
//! **Main types:** [`SceneFeatures`], [`JiangModel`], [`TrainSettings`], [`JiangPlacer`],
//! [`CandidateSampler`], [`JiangError`].
//!
//! Frames: the query's clouds are in the world frame (z up, table top near the support cloud's
//! lowest point); a placement `T` moves the observed object (placed point = `T` · observed point).

mod features;

pub use features::{FEATURE_NAMES, HEIGHT_CELL, NUM_FEATURES, OBJECT_POINTS, SUPPORT_POINTS, SceneFeatures};

use super::{PlacementError, PlacementQuery, Placer, ScoredPlacement};
use crate::geometry::Pose;
use crate::seed::Rng;
use std::path::{Path, PathBuf};

/// Candidates scored per query by [`JiangPlacer`] (the paper's 128).
pub const CANDIDATES: usize = 128;

/// The `format` field of the model file.
pub const MODEL_FORMAT: &str = "regrasp-jiang-svm";
/// The `version` field of the model file.
pub const MODEL_VERSION: u32 = 1;

/// Why the Jiang et al. baseline failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JiangError {
    /// The model file could not be read or written.
    #[error("cannot {action} {}", path.display())]
    Io {
        /// `read` or `write`.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The model file is not valid JSON of the expected structure.
    #[error("{}: invalid model JSON", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// A field of the model file has a wrong value.
    #[error("{}: field `{field}` is {found}, expected {expected}", path.display())]
    BadField {
        /// The file.
        path: PathBuf,
        /// The field (dotted path, with an index where it applies).
        field: String,
        /// What was found.
        found: String,
        /// What was expected.
        expected: String,
    },
    /// Training got unusable data.
    #[error("training data: {what}")]
    TrainingData {
        /// What was wrong.
        what: String,
    },
    /// The SVM solver failed.
    #[error("svm training failed")]
    Svm {
        /// The cause.
        #[source]
        source: linfa_svm::SvmError,
    },
    /// The Platt calibration failed.
    #[error("platt calibration failed: {reason}")]
    Platt {
        /// The cause, as linfa reports it.
        reason: String,
    },
}

/// The SVM's kernel.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum SvmKernel {
    /// `k(x, y) = exp(−|x − y|² / eps)` (linfa's parameterisation; gamma = 1 / eps).
    Gaussian {
        /// The kernel width.
        eps: f64,
    },
}

/// The trained classifier: standardisation, support vectors and the Platt logistic.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JiangModel {
    /// [`MODEL_FORMAT`].
    pub format: String,
    /// [`MODEL_VERSION`].
    pub version: u32,
    /// Feature names, must equal [`FEATURE_NAMES`].
    pub feature_names: Vec<String>,
    /// Mean of each raw feature over the training samples.
    pub mean: Vec<f64>,
    /// Standard deviation of each raw feature (≥ 1e-9).
    pub std: Vec<f64>,
    /// The kernel.
    pub kernel: SvmKernel,
    /// Support vectors, standardised features (stored as f32).
    pub support_vectors: Vec<Vec<f32>>,
    /// Signed dual coefficient (α·y) of each support vector.
    pub coefficients: Vec<f64>,
    /// Offset: decision = Σ coefficientᵢ k(svᵢ, x) − rho.
    pub rho: f64,
    /// Platt logistic: P(stable) = 1 / (1 + exp(platt_a · decision + platt_b)).
    pub platt_a: f64,
    /// See `platt_a`.
    pub platt_b: f64,
    /// How it was trained (data, counts, seed, hyper-parameters, validation figures).
    pub training: serde_json::Value,
}

impl JiangModel {
    /// The standardised features.
    pub fn standardise(&self, raw: &[f64; NUM_FEATURES]) -> [f64; NUM_FEATURES] {
        let mut out = [0.0; NUM_FEATURES];
        for i in 0..NUM_FEATURES {
            out[i] = (raw[i] - self.mean[i]) / self.std[i];
        }
        out
    }

    /// The SVM decision value of raw features (positive: stable).
    pub fn decision(&self, raw: &[f64; NUM_FEATURES]) -> f64 {
        let x = self.standardise(raw);
        let SvmKernel::Gaussian { eps } = self.kernel;
        let sum: f64 = self
            .support_vectors
            .iter()
            .zip(&self.coefficients)
            .map(|(sv, c)| {
                let d2: f64 = sv.iter().zip(&x).map(|(a, b)| (*a as f64 - b).powi(2)).sum();
                c * (-d2 / eps).exp()
            })
            .sum();
        sum - self.rho
    }

    /// The Platt probability of a decision value.
    pub fn probability_of_decision(&self, decision: f64) -> f64 {
        let f = self.platt_a * decision + self.platt_b;
        if f >= 0.0 {
            (-f).exp() / (1.0 + (-f).exp())
        } else {
            1.0 / (1.0 + f.exp())
        }
    }

    /// The stable probability of raw features.
    pub fn probability(&self, raw: &[f64; NUM_FEATURES]) -> f64 {
        self.probability_of_decision(self.decision(raw))
    }

    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// Writes the model file.
    pub fn save(&self, path: &Path) -> Result<(), JiangError> {
        std::fs::write(path, self.to_json()).map_err(|source| JiangError::Io {
            action: "write",
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads and validates a model file.
    pub fn load(path: &Path) -> Result<JiangModel, JiangError> {
        let text = std::fs::read_to_string(path).map_err(|source| JiangError::Io {
            action: "read",
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, path)
    }

    /// Parses and validates model JSON (`path` names the file in errors).
    pub fn from_json(text: &str, path: &Path) -> Result<JiangModel, JiangError> {
        let m: JiangModel = serde_json::from_str(text).map_err(|source| JiangError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        m.validate(path)?;
        Ok(m)
    }

    fn validate(&self, path: &Path) -> Result<(), JiangError> {
        let bad = |field: String, found: String, expected: &str| {
            Err(JiangError::BadField {
                path: path.to_path_buf(),
                field,
                found,
                expected: expected.into(),
            })
        };
        if self.format != MODEL_FORMAT {
            return bad("format".into(), format!("`{}`", self.format), MODEL_FORMAT);
        }
        if self.version != MODEL_VERSION {
            return bad("version".into(), self.version.to_string(), "1");
        }
        if self.feature_names.len() != NUM_FEATURES || self.feature_names.iter().zip(FEATURE_NAMES).any(|(a, b)| a != b)
        {
            let first = (0..NUM_FEATURES.max(self.feature_names.len()))
                .find(|&i| self.feature_names.get(i).map(String::as_str) != FEATURE_NAMES.get(i).copied())
                .unwrap_or(0);
            return bad(
                format!("feature_names[{first}]"),
                format!("{:?}", self.feature_names.get(first)),
                FEATURE_NAMES
                    .get(first)
                    .copied()
                    .unwrap_or("no entry (too many features)"),
            );
        }
        for (name, v) in [("mean", &self.mean), ("std", &self.std)] {
            if v.len() != NUM_FEATURES {
                return bad(name.to_string(), format!("{} values", v.len()), "one per feature (33)");
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite() || (name == "std" && *x < 1e-9)) {
                return bad(format!("{name}[{i}]"), v[i].to_string(), "a finite number (std ≥ 1e-9)");
            }
        }
        let SvmKernel::Gaussian { eps } = self.kernel;
        if !(eps.is_finite() && eps > 0.0) {
            return bad("kernel.eps".into(), eps.to_string(), "a positive finite number");
        }
        if self.support_vectors.is_empty() {
            return bad("support_vectors".into(), "empty".into(), "at least one support vector");
        }
        if self.coefficients.len() != self.support_vectors.len() {
            return bad(
                "coefficients".into(),
                format!("{} values", self.coefficients.len()),
                "one per support vector",
            );
        }
        for (i, sv) in self.support_vectors.iter().enumerate() {
            if sv.len() != NUM_FEATURES {
                return bad(
                    format!("support_vectors[{i}]"),
                    format!("{} values", sv.len()),
                    "33 values",
                );
            }
            if let Some(j) = sv.iter().position(|x| !x.is_finite()) {
                return bad(
                    format!("support_vectors[{i}][{j}]"),
                    sv[j].to_string(),
                    "a finite number",
                );
            }
        }
        if let Some(i) = self.coefficients.iter().position(|x| !x.is_finite()) {
            return bad(
                format!("coefficients[{i}]"),
                self.coefficients[i].to_string(),
                "a finite number",
            );
        }
        for (name, v) in [("rho", self.rho), ("platt_a", self.platt_a), ("platt_b", self.platt_b)] {
            if !v.is_finite() {
                return bad(name.into(), v.to_string(), "a finite number");
            }
        }
        Ok(())
    }
}

/// One labelled training sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Raw features.
    pub features: [f64; NUM_FEATURES],
    /// The robust stability label.
    pub stable: bool,
}

/// Hyper-parameters of [`train`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TrainSettings {
    /// SVM box constraint C (both classes).
    pub c: f64,
    /// Gaussian kernel width `eps` (linfa: exp(−d²/eps)); `None`: the number of features.
    pub eps: Option<f64>,
    /// Solver tolerance.
    pub tolerance: f64,
}

impl Default for TrainSettings {
    fn default() -> Self {
        TrainSettings {
            c: 1.0,
            eps: None,
            tolerance: 1e-3,
        }
    }
}

/// Trains the SVM on `svm` samples and fits the Platt logistic on the separate `calibration`
/// samples (decision values of the stored, f32-rounded model). `training` is recorded as is.
pub fn train(
    svm: &[Sample],
    calibration: &[Sample],
    settings: &TrainSettings,
    training: serde_json::Value,
) -> Result<JiangModel, JiangError> {
    use linfa::prelude::*;
    let both = |s: &[Sample]| {
        (
            s.iter().filter(|x| x.stable).count(),
            s.iter().filter(|x| !x.stable).count(),
        )
    };
    for (what, set) in [("svm", svm), ("calibration", calibration)] {
        let (pos, neg) = both(set);
        if pos == 0 || neg == 0 {
            return Err(JiangError::TrainingData {
                what: format!("the {what} set has {pos} stable and {neg} unstable samples, expected both classes"),
            });
        }
    }
    if let Some(s) = svm
        .iter()
        .chain(calibration)
        .find(|s| s.features.iter().any(|v| !v.is_finite()))
    {
        return Err(JiangError::TrainingData {
            what: format!("a sample has a non-finite feature: {:?}", s.features),
        });
    }
    let n = svm.len() as f64;
    let mut mean = vec![0.0; NUM_FEATURES];
    let mut std = vec![0.0; NUM_FEATURES];
    for s in svm {
        for (m, f) in mean.iter_mut().zip(&s.features) {
            *m += f / n;
        }
    }
    for s in svm {
        for ((v, f), m) in std.iter_mut().zip(&s.features).zip(&mean) {
            *v += (f - m).powi(2) / n;
        }
    }
    let std: Vec<f64> = std.iter().map(|v| v.sqrt().max(1e-9)).collect();
    let eps = settings.eps.unwrap_or(NUM_FEATURES as f64);
    let mut records = ndarray::Array2::<f64>::zeros((svm.len(), NUM_FEATURES));
    for (r, s) in svm.iter().enumerate() {
        for (i, ((f, m), sd)) in s.features.iter().zip(&mean).zip(&std).enumerate() {
            records[(r, i)] = (f - m) / sd;
        }
    }
    let targets = ndarray::Array1::from_iter(svm.iter().map(|s| s.stable));
    let dataset = linfa::Dataset::new(records.clone(), targets);
    let fitted = linfa_svm::Svm::<f64, bool>::params()
        .pos_neg_weights(settings.c, settings.c)
        .gaussian_kernel(eps)
        .eps(settings.tolerance)
        .fit(&dataset)
        .map_err(|source| JiangError::Svm { source })?;
    let threshold = 100.0 * f64::EPSILON;
    let mut support_vectors = Vec::new();
    let mut coefficients = Vec::new();
    for (row, a) in records.outer_iter().zip(&fitted.alpha) {
        if a.abs() > threshold {
            support_vectors.push(row.iter().map(|v| *v as f32).collect::<Vec<f32>>());
            coefficients.push(*a);
        }
    }
    let mut model = JiangModel {
        format: MODEL_FORMAT.into(),
        version: MODEL_VERSION,
        feature_names: FEATURE_NAMES.iter().map(|s| s.to_string()).collect(),
        mean,
        std,
        kernel: SvmKernel::Gaussian { eps },
        support_vectors,
        coefficients,
        rho: fitted.rho,
        platt_a: 0.0,
        platt_b: 0.0,
        training,
    };
    // The reconstruction must agree with linfa's own decision function (up to the f32 rounding
    // of the stored support vectors).
    for (row, s) in records.outer_iter().zip(svm).take(20) {
        let theirs = fitted.weighted_sum(&row) - fitted.rho;
        let ours = model.decision(&s.features);
        if (theirs - ours).abs() > 1e-3 * (1.0 + theirs.abs()) {
            return Err(JiangError::TrainingData {
                what: format!("support-vector export disagrees with linfa: {ours} vs {theirs}"),
            });
        }
    }
    let decisions = ndarray::Array1::from_iter(calibration.iter().map(|s| model.decision(&s.features)));
    let labels = ndarray::Array1::from_iter(calibration.iter().map(|s| s.stable));
    let params = linfa::composing::platt_scaling::PlattParams::<f64, ()>::default()
        .check()
        .map_err(|e| JiangError::Platt { reason: e.to_string() })?;
    let (a, b) = linfa::composing::platt_scaling::platt_newton_method(decisions.view(), labels.view(), &params)
        .map_err(|e| JiangError::Platt { reason: e.to_string() })?;
    model.platt_a = a;
    model.platt_b = b;
    Ok(model)
}

/// Where the candidates scored by [`JiangPlacer`] come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CandidateSampler {
    /// The Random baseline's poses (`baselines::random_candidates`).
    Random,
    /// The paper's heuristic sampler (`baselines::heuristic_candidates`).
    Heuristic,
}

/// The Jiang et al. baseline: [`CANDIDATES`] candidates scored by the SVM; `place(n)` returns
/// the `n` best-scored (all of them, in sampling order, when `n ≥` [`CANDIDATES`]).
pub struct JiangPlacer {
    /// The classifier.
    pub model: JiangModel,
    /// The candidate sampler.
    pub candidates: CandidateSampler,
}

impl JiangPlacer {
    /// Scores given world-frame placements of the query's object.
    pub fn score(&self, query: &PlacementQuery, placements: &[Pose]) -> Result<Vec<ScoredPlacement>, PlacementError> {
        let scene = SceneFeatures::new(query)?;
        Ok(placements
            .iter()
            .map(|p| ScoredPlacement {
                placement: *p,
                score: self.model.probability(&scene.features(p)),
            })
            .collect())
    }
}

impl Placer for JiangPlacer {
    fn name(&self) -> &'static str {
        match self.candidates {
            CandidateSampler::Random => "jiang",
            CandidateSampler::Heuristic => "heuristic",
        }
    }

    fn place(&self, query: &PlacementQuery, n: usize, rng: &mut Rng) -> Result<Vec<ScoredPlacement>, PlacementError> {
        super::baselines::check_query(query)?;
        let m = n.max(CANDIDATES);
        let poses = match self.candidates {
            CandidateSampler::Random => super::baselines::random_candidates(query, m, rng),
            CandidateSampler::Heuristic => super::baselines::heuristic_candidates(query, m, rng),
        };
        let mut scored = self.score(query, &poses)?;
        if n < scored.len() {
            // Keep the n best (stable order among equal scores).
            let mut order: Vec<usize> = (0..scored.len()).collect();
            order.sort_by(|&a, &b| scored[b].score.total_cmp(&scored[a].score).then(a.cmp(&b)));
            order.truncate(n);
            order.sort_unstable();
            scored = order.into_iter().map(|i| scored[i].clone()).collect();
        }
        Ok(scored)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toy_samples(n: usize, seed: u64) -> Vec<Sample> {
        use rand::Rng as _;
        let mut rng = crate::seed::rng(seed, "toy", 0);
        (0..n)
            .map(|_| {
                let mut f = [0.0; NUM_FEATURES];
                for v in f.iter_mut() {
                    *v = rng.random_range(-1.0..1.0);
                }
                Sample {
                    stable: f[0] + 0.5 * f[1] > 0.0,
                    features: f,
                }
            })
            .collect()
    }

    #[test]
    fn trained_model_round_trips_and_classifies_a_separable_rule() {
        let train_set = toy_samples(300, 1);
        let cal = toy_samples(200, 2);
        let model = train(
            &train_set,
            &cal,
            &TrainSettings::default(),
            serde_json::json!({"toy": true}),
        )
        .unwrap();
        let test = toy_samples(200, 3);
        let correct = test
            .iter()
            .filter(|s| (model.probability(&s.features) > 0.5) == s.stable)
            .count();
        assert!(correct > 170, "{correct} / 200");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.json");
        model.save(&path).unwrap();
        let back = JiangModel::load(&path).unwrap();
        assert_eq!(
            back.probability(&test[0].features),
            model.probability(&test[0].features)
        );
        // A broken field is named.
        let mut v: serde_json::Value = serde_json::from_str(&model.to_json()).unwrap();
        v["std"][3] = serde_json::json!(0.0);
        let err = JiangModel::from_json(&v.to_string(), &path).unwrap_err().to_string();
        assert!(err.contains("std[3]") && err.contains("m.json"), "{err}");
        v["std"][3] = serde_json::json!(1.0);
        v["feature_names"][0] = serde_json::json!("other");
        let err = JiangModel::from_json(&v.to_string(), &path).unwrap_err().to_string();
        assert!(err.contains("feature_names[0]"), "{err}");
    }
}
