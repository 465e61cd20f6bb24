//! The two placement networks (ONNX): the proposal network and the stability classifier, run by
//! tract (default) or ONNX Runtime (cargo feature `ort`).
//!
//! **Owns:** the input/output names and shapes of the placement contract (`docs/placement.md`),
//! the classifier's kNN inputs and mini-batching, loading both networks from a checked model
//! folder, [`ModelError`]. **Must not touch:** point preprocessing (that is
//! [`super::preprocess`]), randomness, search. The manifest lives in `manifest.rs`, the back ends
//! in `engine.rs`; their public items are re-exported here.
//!
//! **Main types:** [`PlacementModels`], [`ProposalNet`], [`StabilityClassifier`], [`Backend`],
//! [`Manifest`], [`ModelError`].
//!
//! The model folder is, in order of precedence: the caller's argument (`--models DIR` in the CLI),
//! the environment variable [`MODELS_ENV`] (`REGRASP_MODELS`), then [`DEFAULT_MODEL_DIR`] (the
//! crate's `models/`). The proposal graph is planned once with a symbolic batch, so one plan
//! serves any number of noise rows; with tract the classifier is planned for its fixed batch.

pub use super::engine::{Backend, ORT_DYLIB_ENV};
use super::engine::{Data, Dtype, Engine, Graph, Input, InputSpec, check_finite};
use super::grouping::{self, K, Neighbours, SA1_CENTROIDS, SA2_CENTROIDS};
use super::manifest::read_checked;
pub use super::manifest::{
    ARCHITECTURE, DEFAULT_MODEL_DIR, MANIFEST_FORMAT, MANIFEST_VERSION, MODELS_ENV, Manifest, ManifestFile,
    ManifestFiles, model_dir, sha256_hex,
};
use super::preprocess::{POINTS_PER_CLOUD, PreparedCloud};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Rows of one classifier candidate: the posed object's points then the support's.
pub const CLASSIFIER_ROWS: usize = 2 * POINTS_PER_CLOUD;

/// Default classifier mini-batch (candidates per call), as the paper's code.
pub const DEFAULT_CLASSIFIER_BATCH: usize = 64;

/// With a fixed tract batch larger than this, the classifier is also planned for this many
/// candidates, and calls with fewer than a full batch left go through that plan in chunks of this
/// size: a handful of candidates (a query's turned rests, a CEM remainder) then costs a few
/// small calls instead of one call padded to the full batch.
pub const SMALL_CLASSIFIER_BATCH: usize = 8;

/// Why a model could not be loaded or run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The manifest could not be read.
    #[error("cannot read the model manifest {path}")]
    ManifestRead {
        /// The manifest file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The manifest is not valid JSON of the expected shape.
    #[error("{path}: not a valid model manifest")]
    ManifestParse {
        /// The manifest file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// A manifest field has a value this code does not accept.
    #[error("{path}: {field} = {found}, expected {expected}")]
    BadManifest {
        /// The manifest file.
        path: PathBuf,
        /// Dotted field path (`files.proposal.sha256`).
        field: &'static str,
        /// The value found.
        found: String,
        /// What was expected.
        expected: &'static str,
    },
    /// A model file named by the manifest does not exist.
    #[error("model file {path} is missing (expected sha256 {expected_sha256})")]
    MissingFile {
        /// The model file.
        path: PathBuf,
        /// The sha256 the manifest records for it.
        expected_sha256: String,
    },
    /// A model file exists but cannot be read.
    #[error("cannot read model file {path} (expected sha256 {expected_sha256})")]
    ReadFile {
        /// The model file.
        path: PathBuf,
        /// The sha256 the manifest records for it.
        expected_sha256: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A model file's content differs from the manifest.
    #[error("model file {path} has sha256 {found}, expected {expected} (corrupt or replaced; re-export or restore it)")]
    Sha256Mismatch {
        /// The model file.
        path: PathBuf,
        /// The file's sha256.
        found: String,
        /// The manifest's sha256.
        expected: String,
    },
    /// The back end could not parse or plan a model file.
    #[error("cannot load model {path} with {backend}")]
    Load {
        /// The model file.
        path: PathBuf,
        /// The back end.
        backend: Backend,
        /// The back end's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A model's inputs are not those of the placement contract.
    #[error("model {path}: inputs {found:?}, expected {expected:?}")]
    BadInputs {
        /// The model file.
        path: PathBuf,
        /// The model's input names, in order.
        found: Vec<String>,
        /// The contract's input names.
        expected: Vec<&'static str>,
    },
    /// A classifier of the first architecture (`regrasp-small-v1`, one input `points`, kNN inside
    /// the graph) was given where a `regrasp-small-v2` classifier is needed.
    #[error(
        "model {path} is a regrasp-small-v1 classifier (inputs {found:?}); this build runs regrasp-small-v2 \
         classifiers (inputs points, neighbours1, neighbours2): re-export the models with tools/train/export.py"
    )]
    V1Classifier {
        /// The model file.
        path: PathBuf,
        /// The model's input names, in order.
        found: Vec<String>,
    },
    /// Running a model failed.
    #[error("running model {path} with {backend} failed")]
    Run {
        /// The model file.
        path: PathBuf,
        /// The back end.
        backend: Backend,
        /// The back end's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A model returned an output of the wrong shape.
    #[error("model {path}: output {output} has shape {found:?}, expected {expected:?}")]
    OutputShape {
        /// The model file.
        path: PathBuf,
        /// The output's name.
        output: &'static str,
        /// The shape found.
        found: Vec<usize>,
        /// The shape expected.
        expected: Vec<usize>,
    },
    /// A model returned NaN or an infinity.
    #[error("model {path}: output {output} entry {index} is {value}, expected a finite number")]
    NonFiniteOutput {
        /// The model file.
        path: PathBuf,
        /// The output's name.
        output: &'static str,
        /// Flat index of the entry.
        index: usize,
        /// The value.
        value: f32,
    },
    /// A caller passed inputs of the wrong size.
    #[error("model {path}: input {input} has {found} values, expected {expected}")]
    InputSize {
        /// The model file.
        path: PathBuf,
        /// The input's name.
        input: &'static str,
        /// Values given.
        found: usize,
        /// Values expected (or a multiple of it, for batched inputs).
        expected: usize,
    },
    /// The `ort` back end was asked for but is not available.
    #[error("the ort back end is unavailable: {reason}")]
    OrtUnavailable {
        /// Why (feature not compiled in, `ORT_DYLIB_PATH` unset, library not loadable).
        reason: String,
    },
}

/// Settings of model loading and running.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelSettings {
    /// The engine (default tract).
    pub backend: Backend,
    /// Candidates per classifier call (default [`DEFAULT_CLASSIFIER_BATCH`], ≥ 1).
    pub classifier_batch: usize,
    /// Threads for inference (default: the machine's available parallelism, at most 4). tract
    /// runs this many classifier mini-batches at once; ONNX Runtime gets it as its intra-op
    /// thread count.
    pub threads: usize,
    /// tract only: plan the classifier for exactly `classifier_batch` candidates per call
    /// (default true; short calls are padded). A symbolic batch accepts any size but runs about
    /// a fifth slower, because tract cannot pick its kernels for unknown shapes.
    pub tract_fixed_batch: bool,
}

impl Default for ModelSettings {
    fn default() -> Self {
        ModelSettings {
            backend: Backend::Tract,
            classifier_batch: DEFAULT_CLASSIFIER_BATCH,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get().min(4)),
            tract_fixed_batch: true,
        }
    }
}

/// The proposal network: centred object and support clouds plus noise rows → one centred
/// placement 6-vector per noise row.
#[derive(Debug)]
pub struct ProposalNet {
    graph: Graph,
}

impl ProposalNet {
    /// Input names of the graph, in order.
    pub const INPUTS: [&'static str; 3] = ["object_points", "support_points", "noise"];

    /// Loads the graph from `bytes` (already checked against the manifest), `path` naming it in
    /// errors.
    pub fn from_bytes(path: PathBuf, bytes: &[u8], settings: &ModelSettings) -> Result<ProposalNet, ModelError> {
        let n = Some(POINTS_PER_CLOUD);
        let inputs: [InputSpec<'_>; 3] = [
            (Self::INPUTS[0], Dtype::F32, &[Some(1), n, Some(3)]),
            (Self::INPUTS[1], Dtype::F32, &[Some(1), n, Some(3)]),
            (Self::INPUTS[2], Dtype::F32, &[None, Some(3)]),
        ];
        Ok(ProposalNet {
            graph: Graph::load(path, bytes, &inputs, settings.backend, settings.threads, None)?,
        })
    }

    /// The 6-vectors `[t (m), axis-angle (rad)]` of the centred placements `T_c` (object centred
    /// frame → support centred frame), one per row of `noise` (z ~ N(0, I); by convention the
    /// first row is zero). Both clouds must have [`POINTS_PER_CLOUD`] points. One call of the
    /// graph for all rows.
    pub fn propose(
        &self,
        object: &PreparedCloud,
        support: &PreparedCloud,
        noise: &[[f32; 3]],
    ) -> Result<Vec<[f32; 6]>, ModelError> {
        if noise.is_empty() {
            return Ok(Vec::new());
        }
        let path = &self.graph.path;
        for (name, cloud) in [(Self::INPUTS[0], object), (Self::INPUTS[1], support)] {
            if cloud.len() != POINTS_PER_CLOUD {
                return Err(ModelError::InputSize {
                    path: path.clone(),
                    input: name,
                    found: cloud.len() * 3,
                    expected: POINTS_PER_CLOUD * 3,
                });
            }
        }
        let (obj, sup) = (object.flat(), support.flat());
        let z: Vec<f32> = noise.iter().flatten().copied().collect();
        let (shape, data) = self.graph.run(&[
            Input {
                name: Self::INPUTS[0],
                shape: vec![1, POINTS_PER_CLOUD, 3],
                data: Data::F32(&obj),
            },
            Input {
                name: Self::INPUTS[1],
                shape: vec![1, POINTS_PER_CLOUD, 3],
                data: Data::F32(&sup),
            },
            Input {
                name: Self::INPUTS[2],
                shape: vec![noise.len(), 3],
                data: Data::F32(&z),
            },
        ])?;
        let expected = vec![noise.len(), 6];
        if shape != expected || data.len() != noise.len() * 6 {
            return Err(ModelError::OutputShape {
                path: path.clone(),
                output: "poses",
                found: shape,
                expected,
            });
        }
        check_finite(path, "poses", &data)?;
        Ok(data
            .chunks_exact(6)
            .map(|c| [c[0], c[1], c[2], c[3], c[4], c[5]])
            .collect())
    }
}

/// The stability classifier (`regrasp-small-v2`): candidates of 2048 rows `[x, y, z, mask]` (posed
/// centred object, mask 1, then centred support, mask 0) → one stable logit per candidate. The
/// graph's kNN inputs `neighbours1` and `neighbours2` are computed here ([`grouping`]) from the
/// rows exactly as fed to the graph.
#[derive(Debug)]
pub struct StabilityClassifier {
    graph: Graph,
    /// The plan for [`SMALL_CLASSIFIER_BATCH`] candidates (tract with a larger fixed batch only).
    small: Option<Graph>,
    batch: usize,
    threads: usize,
}

/// The kNN inputs of one classifier candidate ([`grouping::classifier_neighbours`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CandidateNeighbours {
    /// Per SA1 centroid, the rows (0..2048) of its [`K`] nearest rows.
    pub sa1: [Neighbours; SA1_CENTROIDS],
    /// Per SA2 centroid, the SA1 list entries (0..128) of its [`K`] nearest SA1 centroids.
    pub sa2: [Neighbours; SA2_CENTROIDS],
}

impl CandidateNeighbours {
    /// All zeros (to be filled).
    pub fn zeroed() -> CandidateNeighbours {
        CandidateNeighbours {
            sa1: [[0; K]; SA1_CENTROIDS],
            sa2: [[0; K]; SA2_CENTROIDS],
        }
    }
}

/// Computes the kNN inputs of `candidates` into `out` (same length), on up to `threads` threads.
pub fn candidate_neighbours(candidates: &[grouping::Candidate], out: &mut [CandidateNeighbours], threads: usize) {
    let fill = |cands: &[grouping::Candidate], out: &mut [CandidateNeighbours]| {
        let mut scratch = grouping::Scratch::new();
        for (c, o) in cands.iter().zip(out.iter_mut()) {
            grouping::classifier_neighbours_with(&mut scratch, c, &mut o.sa1, &mut o.sa2);
        }
    };
    let threads = threads.clamp(1, candidates.len().max(1));
    if threads == 1 {
        fill(candidates, out);
        return;
    }
    let per = candidates.len().div_ceil(threads);
    std::thread::scope(|s| {
        for (cands, out) in candidates.chunks(per).zip(out.chunks_mut(per)) {
            s.spawn(move || fill(cands, out));
        }
    });
}

impl StabilityClassifier {
    /// Input names of the graph, in order.
    pub const INPUTS: [&'static str; 3] = ["points", "neighbours1", "neighbours2"];

    /// Loads the graph from `bytes` (already checked against the manifest), `path` naming it in
    /// errors. A `regrasp-small-v1` graph (one input `points`) is refused with
    /// [`ModelError::V1Classifier`].
    pub fn from_bytes(
        path: PathBuf,
        bytes: &[u8],
        settings: &ModelSettings,
    ) -> Result<StabilityClassifier, ModelError> {
        let inputs: [InputSpec<'_>; 3] = [
            (Self::INPUTS[0], Dtype::F32, &[None, Some(CLASSIFIER_ROWS), Some(4)]),
            (Self::INPUTS[1], Dtype::I64, &[None, Some(SA1_CENTROIDS), Some(K)]),
            (Self::INPUTS[2], Dtype::I64, &[None, Some(SA2_CENTROIDS), Some(K)]),
        ];
        let batch = settings.classifier_batch.max(1);
        let fixed = settings.backend == Backend::Tract && settings.tract_fixed_batch;
        let small = if fixed && batch > SMALL_CLASSIFIER_BATCH {
            Some(Graph::load(
                path.clone(),
                bytes,
                &inputs,
                settings.backend,
                settings.threads,
                Some(SMALL_CLASSIFIER_BATCH),
            )?)
        } else {
            None
        };
        Ok(StabilityClassifier {
            graph: Graph::load(
                path,
                bytes,
                &inputs,
                settings.backend,
                settings.threads,
                settings.tract_fixed_batch.then_some(batch),
            )?,
            small,
            batch,
            threads: settings.threads.max(1),
        })
    }

    /// Candidates per graph call.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// The stable logits of `points.len() / 2048` candidates (each 2048 consecutive rows, see the
    /// type doc), computed in mini-batches of [`StabilityClassifier::batch`] candidates (tract:
    /// up to `threads` mini-batches at once, each computing its own kNN inputs; ort: the kNN of a
    /// mini-batch on `threads` threads, then one graph call). The stable probability is
    /// `sigmoid(logit)`.
    pub fn stable_logits(&self, points: &[[f32; 4]]) -> Result<Vec<f32>, ModelError> {
        self.stable_logits_timed(points).map(|(logits, _)| logits)
    }

    /// [`StabilityClassifier::stable_logits`] and the time spent computing the kNN inputs, summed
    /// over the threads that computed them (thread time, not wall time).
    pub fn stable_logits_timed(&self, points: &[[f32; 4]]) -> Result<(Vec<f32>, Duration), ModelError> {
        let candidates = self.candidates(points)?;
        let chunks = self.chunks(candidates);
        let tract = matches!(self.graph.engine, Engine::Tract(_));
        let knn_threads = if tract { 1 } else { self.threads };
        let run = |chunk: &[grouping::Candidate]| -> TimedBatch {
            let t = Instant::now();
            let mut nb = vec![CandidateNeighbours::zeroed(); chunk.len()];
            candidate_neighbours(chunk, &mut nb, knn_threads);
            let knn = t.elapsed() * knn_threads.min(chunk.len()) as u32;
            self.run_batch(chunk, &nb).map(|l| (l, knn))
        };
        let results: Vec<TimedBatch> = if tract && self.threads > 1 && chunks.len() > 1 {
            let next = std::sync::atomic::AtomicUsize::new(0);
            let slots: Vec<std::sync::Mutex<Option<TimedBatch>>> =
                chunks.iter().map(|_| std::sync::Mutex::new(None)).collect();
            std::thread::scope(|s| {
                for _ in 0..self.threads.min(chunks.len()) {
                    s.spawn(|| {
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(chunk) = chunks.get(i) else { break };
                            let r = run(chunk);
                            if let Some(slot) = slots.get(i) {
                                *slot.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(r);
                            }
                        }
                    });
                }
            });
            slots
                .into_iter()
                .map(|m| {
                    m.into_inner()
                        .unwrap_or_else(std::sync::PoisonError::into_inner)
                        .expect("every chunk index below chunks.len() is taken by a worker")
                })
                .collect()
        } else {
            chunks.iter().map(|c| run(c)).collect()
        };
        let mut logits = Vec::with_capacity(candidates.len());
        let mut knn = Duration::ZERO;
        for r in results {
            let (l, t) = r?;
            logits.extend(l);
            knn += t;
        }
        Ok((logits, knn))
    }

    /// The stable logits of the candidates of `points` with their kNN inputs given (one entry of
    /// `neighbours` per candidate, e.g. from [`candidate_neighbours`]), in mini-batches, one at a
    /// time. Indices out of range are an error of the back end, not a panic.
    pub fn stable_logits_with(
        &self,
        points: &[[f32; 4]],
        neighbours: &[CandidateNeighbours],
    ) -> Result<Vec<f32>, ModelError> {
        let candidates = self.candidates(points)?;
        if neighbours.len() != candidates.len() {
            return Err(ModelError::InputSize {
                path: self.graph.path.clone(),
                input: Self::INPUTS[1],
                found: neighbours.len() * SA1_CENTROIDS * K,
                expected: candidates.len() * SA1_CENTROIDS * K,
            });
        }
        let mut logits = Vec::with_capacity(candidates.len());
        let mut start = 0;
        for c in self.chunks(candidates) {
            logits.extend(self.run_batch(c, &neighbours[start..start + c.len()])?);
            start += c.len();
        }
        Ok(logits)
    }

    /// The graph calls of `candidates`, in order: full batches, then what is left in chunks of
    /// [`SMALL_CLASSIFIER_BATCH`] when there is a small plan.
    fn chunks<'c>(&self, candidates: &'c [grouping::Candidate]) -> Vec<&'c [grouping::Candidate]> {
        let full = candidates.len() / self.batch * self.batch;
        let (head, rest) = candidates.split_at(full);
        let mut out: Vec<&[grouping::Candidate]> = head.chunks(self.batch).collect();
        match self.small {
            Some(_) => out.extend(rest.chunks(SMALL_CLASSIFIER_BATCH)),
            None if !rest.is_empty() => out.push(rest),
            None => {}
        }
        out
    }

    /// `points` as whole candidates, or an error when it is not a multiple of 2048 rows.
    fn candidates<'p>(&self, points: &'p [[f32; 4]]) -> Result<&'p [grouping::Candidate], ModelError> {
        let (candidates, rest) = points.as_chunks::<CLASSIFIER_ROWS>();
        if !rest.is_empty() {
            return Err(ModelError::InputSize {
                path: self.graph.path.clone(),
                input: Self::INPUTS[0],
                found: points.len() * 4,
                expected: CLASSIFIER_ROWS * 4,
            });
        }
        Ok(candidates)
    }

    /// One graph call on at most [`StabilityClassifier::batch`] candidates. A plan fixed to the
    /// batch size gets a short batch padded with copies of its last candidate, whose logits are
    /// dropped.
    fn run_batch(&self, candidates: &[grouping::Candidate], nb: &[CandidateNeighbours]) -> BatchResult {
        let real = candidates.len();
        let graph = match &self.small {
            Some(small) if real <= SMALL_CLASSIFIER_BATCH => small,
            _ => &self.graph,
        };
        let b = graph.fixed_batch.map_or(real, |fixed| fixed.max(real));
        let padded: Vec<grouping::Candidate>;
        let padded_nb: Vec<CandidateNeighbours>;
        let (candidates, nb) = match (candidates.last(), nb.last()) {
            (Some(last), Some(last_nb)) if b > real => {
                padded = candidates
                    .iter()
                    .chain(std::iter::repeat_n(last, b - real))
                    .copied()
                    .collect();
                padded_nb = nb
                    .iter()
                    .chain(std::iter::repeat_n(last_nb, b - real))
                    .cloned()
                    .collect();
                (&padded[..], &padded_nb[..])
            }
            _ => (candidates, nb),
        };
        let flat = candidates.as_flattened().as_flattened();
        let n1: Vec<i64> = nb.iter().flat_map(|n| n.sa1.as_flattened()).copied().collect();
        let n2: Vec<i64> = nb.iter().flat_map(|n| n.sa2.as_flattened()).copied().collect();
        let (shape, data) = graph.run(&[
            Input {
                name: Self::INPUTS[0],
                shape: vec![b, CLASSIFIER_ROWS, 4],
                data: Data::F32(flat),
            },
            Input {
                name: Self::INPUTS[1],
                shape: vec![b, SA1_CENTROIDS, K],
                data: Data::I64(&n1),
            },
            Input {
                name: Self::INPUTS[2],
                shape: vec![b, SA2_CENTROIDS, K],
                data: Data::I64(&n2),
            },
        ])?;
        let expected = vec![b, 1];
        if shape != expected || data.len() != b {
            return Err(ModelError::OutputShape {
                path: graph.path.clone(),
                output: "stable_logit",
                found: shape,
                expected,
            });
        }
        let mut data = data;
        data.truncate(real);
        check_finite(&graph.path, "stable_logit", &data)?;
        Ok(data)
    }
}

/// The logits of one mini-batch.
type BatchResult = Result<Vec<f32>, ModelError>;

/// The logits of one mini-batch and the thread time of its kNN.
type TimedBatch = Result<(Vec<f32>, Duration), ModelError>;

/// Both placement networks, loaded from one model folder after the manifest check.
#[derive(Debug)]
pub struct PlacementModels {
    /// The folder they came from.
    pub dir: PathBuf,
    /// Its manifest.
    pub manifest: Manifest,
    /// The proposal network.
    pub proposal: ProposalNet,
    /// The stability classifier.
    pub classifier: StabilityClassifier,
}

impl PlacementModels {
    /// Loads `dir/manifest.json` and both graphs, checking each file's sha256 against the
    /// manifest before parsing it.
    pub fn load(dir: &Path, settings: &ModelSettings) -> Result<PlacementModels, ModelError> {
        let manifest = Manifest::load(dir)?;
        let (ppath, pbytes) = read_checked(dir, &manifest.files.proposal)?;
        let (cpath, cbytes) = read_checked(dir, &manifest.files.classifier)?;
        let proposal = ProposalNet::from_bytes(ppath, &pbytes, settings)?;
        let classifier = StabilityClassifier::from_bytes(cpath, &cbytes, settings)?;
        Ok(PlacementModels {
            dir: dir.to_path_buf(),
            manifest,
            proposal,
            classifier,
        })
    }
}

/// The logistic function, `1 / (1 + e^{−x})`.
pub fn sigmoid(x: f32) -> f64 {
    1.0 / (1.0 + (-f64::from(x)).exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `models/placement-fixture.json` (written by tools/train/export.py), from `$REGRASP_MODELS`
    /// when set.
    #[derive(serde::Deserialize)]
    struct Fixture {
        object_points: Vec<[f32; 3]>,
        support_points: Vec<[f32; 3]>,
        noise: Vec<[f32; 3]>,
        poses: Vec<[f32; 6]>,
        classifier_points: Vec<Vec<[f32; 4]>>,
        classifier_neighbours1: Vec<Vec<[i64; K]>>,
        classifier_neighbours2: Vec<Vec<[i64; K]>>,
        stable_logit: Vec<f32>,
    }

    fn fixture() -> Fixture {
        let path = model_dir(None).join("placement-fixture.json");
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
            panic!(
                "{}: {e}; the models and their fixture are written by tools/train/export.py",
                path.display()
            )
        });
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    }

    fn prepared(points: &[[f32; 3]]) -> PreparedCloud {
        // The fixture's clouds are already centred and in FPS order: use them as they are.
        PreparedCloud {
            centred: points.to_vec(),
            offset: nalgebra::Vector3::zeros(),
        }
    }

    /// Proposal and classifier outputs of `backend` on the fixture's inputs.
    fn outputs(models: &PlacementModels, f: &Fixture) -> (Vec<[f32; 6]>, Vec<f32>) {
        let poses = models
            .proposal
            .propose(&prepared(&f.object_points), &prepared(&f.support_points), &f.noise)
            .unwrap();
        let points: Vec<[f32; 4]> = f.classifier_points.iter().flatten().copied().collect();
        (poses, models.classifier.stable_logits(&points).unwrap())
    }

    fn max_diff(a: impl IntoIterator<Item = f32>, b: impl IntoIterator<Item = f32>) -> f32 {
        a.into_iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
    }

    fn load(settings: &ModelSettings) -> PlacementModels {
        PlacementModels::load(&model_dir(None), settings).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn rust_knn_equals_the_indices_torch_used() {
        let f = fixture();
        assert!(!f.classifier_points.is_empty());
        assert_eq!(f.classifier_neighbours1.len(), f.classifier_points.len());
        assert_eq!(f.classifier_neighbours2.len(), f.classifier_points.len());
        let candidates: Vec<grouping::Candidate> = f
            .classifier_points
            .iter()
            .map(|c| <grouping::Candidate>::try_from(c.as_slice()).expect("fixture candidates have 2048 rows"))
            .collect();
        let mut got = vec![CandidateNeighbours::zeroed(); candidates.len()];
        candidate_neighbours(&candidates, &mut got, 2);
        for (b, n) in got.iter().enumerate() {
            assert_eq!(
                n.sa1.as_slice(),
                f.classifier_neighbours1[b].as_slice(),
                "candidate {b}, neighbours1"
            );
            assert_eq!(
                n.sa2.as_slice(),
                f.classifier_neighbours2[b].as_slice(),
                "candidate {b}, neighbours2"
            );
        }
    }

    #[test]
    fn tract_reproduces_torch_on_the_fixture() {
        let f = fixture();
        // Batch 1 over the fixture's candidates exercises the threaded path.
        let settings = ModelSettings {
            classifier_batch: 1,
            threads: 2,
            ..ModelSettings::default()
        };
        let models = load(&settings);
        let (poses, logits) = outputs(&models, &f);
        assert_eq!(poses.len(), f.poses.len());
        let d = max_diff(poses.iter().flatten().copied(), f.poses.iter().flatten().copied());
        assert!(d <= 1e-4, "proposal differs from torch by {d}");
        assert_eq!(logits.len(), f.stable_logit.len());
        let d = max_diff(logits.iter().copied(), f.stable_logit.iter().copied());
        assert!(
            d <= 1e-4,
            "classifier differs from torch by {d}: {logits:?} vs {:?}",
            f.stable_logit
        );
        // One noise row gives the same pose as in the batch of 8 (one plan serves any N).
        let one = models
            .proposal
            .propose(
                &prepared(&f.object_points),
                &prepared(&f.support_points),
                &f.noise[1..2],
            )
            .unwrap();
        assert!(max_diff(one[0], poses[1]) <= 1e-5);
        // Neighbours given from outside, one mini-batch, give the same logits.
        let points: Vec<[f32; 4]> = f.classifier_points.iter().flatten().copied().collect();
        let (candidates, _) = points.as_chunks::<CLASSIFIER_ROWS>();
        let mut nb = vec![CandidateNeighbours::zeroed(); candidates.len()];
        candidate_neighbours(candidates, &mut nb, 1);
        let given = models.classifier.stable_logits_with(&points, &nb).unwrap();
        assert!(max_diff(given.iter().copied(), logits.iter().copied()) <= 1e-6);
        assert!(matches!(
            models.classifier.stable_logits_with(&points, &nb[1..]),
            Err(ModelError::InputSize { .. })
        ));
        assert!(matches!(
            models.classifier.stable_logits(&points[1..]),
            Err(ModelError::InputSize { .. })
        ));
    }

    #[test]
    fn fixed_batch_plans_pad_short_calls_and_match_the_symbolic_plan() {
        let f = fixture();
        let points: Vec<[f32; 4]> = f.classifier_points.iter().flatten().copied().collect();
        let symbolic = load(&ModelSettings {
            tract_fixed_batch: false,
            ..ModelSettings::default()
        });
        let reference = symbolic.classifier.stable_logits(&points).unwrap();
        // Batch 3 > the fixture's candidates: every call is short and padded; batch 1: none is.
        for batch in [1, 3] {
            let fixed = load(&ModelSettings {
                classifier_batch: batch,
                threads: 1,
                ..ModelSettings::default()
            });
            assert_eq!(fixed.classifier.graph.fixed_batch, Some(batch));
            let logits = fixed.classifier.stable_logits(&points).unwrap();
            assert_eq!(logits.len(), f.stable_logit.len(), "batch {batch}: padding rows leaked");
            let d = max_diff(logits.iter().copied(), reference.iter().copied());
            assert!(
                d <= 1e-5,
                "batch {batch}: fixed plan differs from the symbolic one by {d}"
            );
        }
        assert_eq!(symbolic.classifier.graph.fixed_batch, None);
        assert!(symbolic.classifier.small.is_none());
        // The default batch (64) also plans a small batch: fewer candidates go through it.
        let default = load(&ModelSettings::default());
        assert_eq!(
            default.classifier.small.as_ref().and_then(|g| g.fixed_batch),
            Some(SMALL_CLASSIFIER_BATCH)
        );
        let logits = default.classifier.stable_logits(&points).unwrap();
        let d = max_diff(logits.iter().copied(), reference.iter().copied());
        assert!(logits.len() == f.stable_logit.len() && d <= 1e-5, "small plan: {d}");
        // 64 + 19 candidates: one full call, then three small ones.
        let (one, _) = points.as_chunks::<CLASSIFIER_ROWS>();
        let many: Vec<grouping::Candidate> = (0..83).map(|i| one[i % one.len()]).collect();
        let sizes: Vec<usize> = default.classifier.chunks(&many).iter().map(|c| c.len()).collect();
        assert_eq!(sizes, vec![64, 8, 8, 3]);
    }

    #[cfg(feature = "ort")]
    #[test]
    fn ort_matches_tract_on_the_fixture() {
        if std::env::var_os(ORT_DYLIB_ENV).is_none_or(|v| v.is_empty()) {
            eprintln!("skipped: {ORT_DYLIB_ENV} is not set (the onnxruntime wheel's libonnxruntime.so)");
            return;
        }
        let f = fixture();
        let tract = outputs(&load(&ModelSettings::default()), &f);
        let ort = outputs(
            &load(&ModelSettings {
                backend: Backend::Ort,
                ..ModelSettings::default()
            }),
            &f,
        );
        let d = max_diff(tract.0.iter().flatten().copied(), ort.0.iter().flatten().copied());
        assert!(d <= 1e-4, "proposal: ort and tract differ by {d}");
        let d = max_diff(tract.1.iter().copied(), ort.1.iter().copied());
        assert!(d <= 1e-4, "classifier: ort and tract differ by {d}");
        let d = max_diff(ort.1.iter().copied(), f.stable_logit.iter().copied());
        assert!(d <= 1e-4, "classifier: ort and torch differ by {d}");
    }

    /// A model folder whose manifest lists `proposal` and `classifier` bytes (not valid ONNX).
    fn folder(proposal: &[u8], classifier: &[u8]) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("p.onnx"), proposal).unwrap();
        std::fs::write(dir.path().join("c.onnx"), classifier).unwrap();
        let entry = |name: &str, b: &[u8]| serde_json::json!({"path": name, "sha256": sha256_hex(b), "bytes": b.len()});
        let manifest = serde_json::json!({
            "format": MANIFEST_FORMAT, "version": 1, "architecture": ARCHITECTURE, "points_per_cloud": 1024,
            "files": {"proposal": entry("p.onnx", proposal), "classifier": entry("c.onnx", classifier)},
        });
        std::fs::write(dir.path().join("manifest.json"), manifest.to_string()).unwrap();
        dir
    }

    #[test]
    fn missing_corrupt_and_unparsable_files_are_named_with_their_sha256() {
        let settings = ModelSettings::default();
        let dir = folder(b"not onnx", b"neither");
        let expected = sha256_hex(b"not onnx");
        // Bytes that match the manifest get past the check and fail in the back end.
        let err = PlacementModels::load(dir.path(), &settings).unwrap_err();
        assert!(
            matches!(
                err,
                ModelError::Load {
                    backend: Backend::Tract,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("p.onnx"), "{err}");
        // A changed byte.
        std::fs::write(dir.path().join("p.onnx"), b"not onnX").unwrap();
        let err = PlacementModels::load(dir.path(), &settings).unwrap_err().to_string();
        assert!(
            err.contains("p.onnx") && err.contains(&expected) && err.contains(&sha256_hex(b"not onnX")),
            "{err}"
        );
        // A missing file.
        std::fs::remove_file(dir.path().join("p.onnx")).unwrap();
        let err = PlacementModels::load(dir.path(), &settings).unwrap_err();
        assert!(matches!(err, ModelError::MissingFile { .. }), "{err}");
        let err = err.to_string();
        assert!(
            err.contains("p.onnx") && err.contains("missing") && err.contains(&expected),
            "{err}"
        );
        // A missing manifest.
        let empty = tempfile::tempdir().unwrap();
        let err = PlacementModels::load(empty.path(), &settings).unwrap_err().to_string();
        assert!(err.contains("manifest.json"), "{err}");
    }

    #[test]
    fn bad_manifest_fields_are_named() {
        let dir = folder(b"a", b"b");
        let path = dir.path().join("manifest.json");
        let text = std::fs::read_to_string(&path).unwrap();
        for (from, to, field) in [
            ("\"version\":1", "\"version\":2", "version"),
            (
                "\"points_per_cloud\":1024",
                "\"points_per_cloud\":512",
                "points_per_cloud",
            ),
            ("\"path\":\"p.onnx\"", "\"path\":\"../p.onnx\"", "files.proposal.path"),
            ("regrasp-placement-models", "other", "format"),
            ("regrasp-small-v2", "regrasp-small-v1", "architecture"),
        ] {
            assert!(text.contains(from), "{text}");
            std::fs::write(&path, text.replace(from, to)).unwrap();
            let err = Manifest::load(dir.path()).unwrap_err();
            assert!(
                matches!(err, ModelError::BadManifest { field: f, .. } if f == field),
                "{err}"
            );
        }
        std::fs::write(&path, "{").unwrap();
        assert!(matches!(
            Manifest::load(dir.path()),
            Err(ModelError::ManifestParse { .. })
        ));
    }

    /// Protobuf encoding helpers for a minimal ONNX model (tests only).
    fn varint(mut v: u64, out: &mut Vec<u8>) {
        while v >= 0x80 {
            out.push((v as u8) | 0x80);
            v >>= 7;
        }
        out.push(v as u8);
    }

    fn field(tag: u64, bytes: &[u8], out: &mut Vec<u8>) {
        varint(tag << 3 | 2, out);
        varint(bytes.len() as u64, out);
        out.extend_from_slice(bytes);
    }

    /// An ONNX model (opset 17) whose inputs are `inputs` (f32), each passed through Identity to
    /// an output.
    fn identity_model(inputs: &[&str]) -> Vec<u8> {
        let mut graph = Vec::new();
        for (i, name) in inputs.iter().enumerate() {
            let out = format!("out{i}");
            let mut node = Vec::new();
            field(1, name.as_bytes(), &mut node);
            field(2, out.as_bytes(), &mut node);
            field(4, b"Identity", &mut node);
            field(1, &node, &mut graph);
        }
        field(2, b"g", &mut graph);
        // ValueInfoProto { name, type: TypeProto { tensor_type: { elem_type: FLOAT } } }
        let value_info = |name: &str| {
            let mut tensor = Vec::new();
            varint(1 << 3, &mut tensor);
            varint(1, &mut tensor);
            let mut ty = Vec::new();
            field(1, &tensor, &mut ty);
            let mut vi = Vec::new();
            field(1, name.as_bytes(), &mut vi);
            field(2, &ty, &mut vi);
            vi
        };
        for name in inputs {
            field(11, &value_info(name), &mut graph);
        }
        for i in 0..inputs.len() {
            field(12, &value_info(&format!("out{i}")), &mut graph);
        }
        let mut model = Vec::new();
        varint(1 << 3, &mut model);
        varint(8, &mut model);
        field(7, &graph, &mut model);
        let mut opset = Vec::new();
        varint(2 << 3, &mut opset);
        varint(17, &mut opset);
        field(8, &opset, &mut model);
        model
    }

    #[test]
    fn a_v1_classifier_is_refused_by_name() {
        let settings = ModelSettings::default();
        let path = PathBuf::from("/m/placement-classifier.onnx");
        let err = StabilityClassifier::from_bytes(path.clone(), &identity_model(&["points"]), &settings).unwrap_err();
        assert!(
            matches!(&err, ModelError::V1Classifier { path: p, .. } if *p == path),
            "{err}"
        );
        let text = err.to_string();
        assert!(
            text.contains("/m/placement-classifier.onnx") && text.contains("regrasp-small-v1"),
            "{text}"
        );
        // Other wrong inputs are named as such.
        let err =
            StabilityClassifier::from_bytes(path, &identity_model(&["points", "nb1", "nb2"]), &settings).unwrap_err();
        assert!(
            matches!(&err, ModelError::BadInputs { found, .. } if found[1] == "nb1"),
            "{err}"
        );
    }

    #[test]
    fn model_folder_precedence_and_backend_names() {
        assert_eq!(model_dir(Some(Path::new("/x"))), PathBuf::from("/x"));
        assert!(DEFAULT_MODEL_DIR.ends_with("/models"));
        assert_eq!("ort".parse::<Backend>(), Ok(Backend::Ort));
        assert!("onnx".parse::<Backend>().unwrap_err().contains("onnx"));
        assert!((sigmoid(0.0) - 0.5).abs() < 1e-12);
        #[cfg(not(feature = "ort"))]
        {
            let dir = folder(b"a", b"b");
            let settings = ModelSettings {
                backend: Backend::Ort,
                ..ModelSettings::default()
            };
            let err = PlacementModels::load(dir.path(), &settings).unwrap_err();
            assert!(matches!(err, ModelError::OrtUnavailable { .. }), "{err}");
        }
    }
}
