//! The inference engines behind the placement networks: tract (default) and ONNX Runtime (cargo
//! feature `ort`), behind one small [`Graph`] type that loads, plans and runs a contract graph.
//!
//! **Owns:** the back ends, their loading (input names and shapes checked against the
//! contract, tract's fixed or symbolic batch), running with row-major inputs, finiteness of
//! outputs. **Must not touch:** the manifest and model files (see [`super::manifest`]), the
//! networks' meaning (see [`super::models`]).
//!
//! **Main types:** [`Backend`], [`Graph`] (crate-internal).

use super::models::{ModelError, StabilityClassifier};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Environment variable naming the ONNX Runtime shared library for the `ort` back end.
pub const ORT_DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// Which inference engine runs the graphs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Backend {
    /// tract-onnx, pure Rust, no set-up (the default).
    #[default]
    Tract,
    /// ONNX Runtime, loaded at run time from [`ORT_DYLIB_ENV`]; needs the cargo feature `ort`.
    Ort,
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Backend::Tract => "tract",
            Backend::Ort => "ort",
        })
    }
}

impl std::str::FromStr for Backend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "tract" => Ok(Backend::Tract),
            "ort" => Ok(Backend::Ort),
            other => Err(format!("unknown back end `{other}`, expected tract or ort")),
        }
    }
}

/// A model planned by one back end.
pub(super) enum Engine {
    Tract(Arc<tract_onnx::prelude::TypedSimplePlan>),
    #[cfg(feature = "ort")]
    Ort(std::sync::Mutex<ort::session::Session>),
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Engine::Tract(_) => f.write_str("Engine::Tract"),
            #[cfg(feature = "ort")]
            Engine::Ort(_) => f.write_str("Engine::Ort"),
        }
    }
}

/// Row-major data of one input.
#[derive(Clone, Copy)]
pub(super) enum Data<'a> {
    F32(&'a [f32]),
    I64(&'a [i64]),
}

/// Element type of a contract input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Dtype {
    F32,
    I64,
}

/// One input of a run: name, shape, row-major data.
pub(super) struct Input<'a> {
    #[cfg_attr(not(feature = "ort"), allow(dead_code))]
    pub(super) name: &'static str,
    pub(super) shape: Vec<usize>,
    pub(super) data: Data<'a>,
}

/// One contract input: name, element type, shape (`None`: the dynamic batch dimension).
pub(super) type InputSpec<'a> = (&'static str, Dtype, &'a [Option<usize>]);

/// A loaded graph with its contract input names.
#[derive(Debug)]
pub(super) struct Graph {
    pub(super) path: PathBuf,
    pub(super) backend: Backend,
    pub(super) engine: Engine,
    /// The batch size the plan was specialised to, if any: every run must then pass exactly
    /// this many rows in the dynamic dimension (callers pad).
    pub(super) fixed_batch: Option<usize>,
}

pub(super) fn boxed(
    e: impl Into<Box<dyn std::error::Error + Send + Sync>>,
) -> Box<dyn std::error::Error + Send + Sync> {
    e.into()
}

impl Graph {
    /// Parses and plans `bytes`. `inputs`: the contract's input names and shapes, `None` for a
    /// dynamic (batch) dimension. `tract_batch`: with tract, plan for exactly this batch size
    /// instead of a symbolic one (tract then fixes every shape at load time and picks faster
    /// kernels: about a fifth off the classifier's time); ONNX Runtime stays dynamic.
    pub(super) fn load(
        path: PathBuf,
        bytes: &[u8],
        inputs: &[InputSpec<'_>],
        backend: Backend,
        threads: usize,
        tract_batch: Option<usize>,
    ) -> Result<Graph, ModelError> {
        let (engine, fixed_batch) = match backend {
            Backend::Tract => (
                Engine::Tract(load_tract(&path, bytes, inputs, tract_batch)?),
                tract_batch,
            ),
            Backend::Ort => (load_ort(&path, bytes, inputs, threads)?, None),
        };
        Ok(Graph {
            path,
            backend,
            engine,
            fixed_batch,
        })
    }

    /// Runs the graph on `inputs` (in contract order) and returns its first output's shape and data.
    pub(super) fn run(&self, inputs: &[Input<'_>]) -> Result<(Vec<usize>, Vec<f32>), ModelError> {
        let run_err = |source| ModelError::Run {
            path: self.path.clone(),
            backend: self.backend,
            source,
        };
        match &self.engine {
            Engine::Tract(plan) => {
                use tract_onnx::prelude::*;
                let mut values: TVec<TValue> = TVec::new();
                for input in inputs {
                    let t = match input.data {
                        Data::F32(d) => Tensor::from_shape(&input.shape, d),
                        Data::I64(d) => Tensor::from_shape(&input.shape, d),
                    }
                    .map_err(|e| run_err(boxed(e)))?;
                    values.push(t.into_tvalue());
                }
                let out = plan.run(values).map_err(|e| run_err(boxed(e)))?;
                let first = out
                    .first()
                    .ok_or_else(|| run_err(boxed("the model returned no output")))?;
                let data = first
                    .try_as_plain_ram()
                    .and_then(|v| v.as_slice::<f32>().map(<[f32]>::to_vec))
                    .map_err(|e| run_err(boxed(e)))?;
                Ok((first.shape().to_vec(), data))
            }
            #[cfg(feature = "ort")]
            Engine::Ort(session) => run_ort(session, inputs).map_err(run_err),
        }
    }
}

fn load_tract(
    path: &Path,
    bytes: &[u8],
    inputs: &[InputSpec<'_>],
    fixed_batch: Option<usize>,
) -> Result<Arc<tract_onnx::prelude::TypedSimplePlan>, ModelError> {
    use tract_onnx::prelude::*;
    let load_err = |e: TractError| ModelError::Load {
        path: path.to_path_buf(),
        backend: Backend::Tract,
        source: boxed(e),
    };
    let mut model = tract_onnx::onnx()
        .model_for_read(&mut std::io::Cursor::new(bytes))
        .map_err(load_err)?;
    let found: Vec<String> = model
        .input_outlets()
        .map_err(load_err)?
        .iter()
        .map(|o| model.node(o.node).name.clone())
        .collect();
    check_input_names(path, found, inputs)?;
    let batch = model.sym("batch");
    for (i, (_, dtype, shape)) in inputs.iter().enumerate() {
        let dims: TVec<TDim> = shape
            .iter()
            .map(|d| match (*d, fixed_batch) {
                (Some(n), _) | (None, Some(n)) => TDim::from(n),
                (None, None) => TDim::from(batch.clone()),
            })
            .collect();
        let dt = match dtype {
            Dtype::F32 => f32::datum_type(),
            Dtype::I64 => i64::datum_type(),
        };
        model
            .set_input_fact(i, InferenceFact::dt_shape(dt, dims))
            .map_err(load_err)?;
    }
    let plan = model
        .into_optimized()
        .and_then(|m| m.into_runnable())
        .map_err(load_err)?;
    Ok(plan)
}

/// Fails unless the graph's input names are the contract's, in order; a one-input `points` graph
/// where the v2 classifier is expected is named as a v1 classifier.
fn check_input_names(path: &Path, found: Vec<String>, inputs: &[InputSpec<'_>]) -> Result<(), ModelError> {
    let expected: Vec<&'static str> = inputs.iter().map(|(n, _, _)| *n).collect();
    if found.len() == expected.len() && found.iter().zip(&expected).all(|(f, e)| f == e) {
        return Ok(());
    }
    if expected == StabilityClassifier::INPUTS && found.len() == 1 && found[0] == StabilityClassifier::INPUTS[0] {
        return Err(ModelError::V1Classifier {
            path: path.to_path_buf(),
            found,
        });
    }
    Err(ModelError::BadInputs {
        path: path.to_path_buf(),
        found,
        expected,
    })
}

#[cfg(not(feature = "ort"))]
fn load_ort(_path: &Path, _bytes: &[u8], _inputs: &[InputSpec<'_>], _threads: usize) -> Result<Engine, ModelError> {
    Err(ModelError::OrtUnavailable {
        reason: "this build has no ONNX Runtime support (build with `--features ort`)".into(),
    })
}

/// The process-wide ONNX Runtime environment (ONNX Runtime allows one per process).
#[cfg(feature = "ort")]
fn ort_environment() -> Result<ort::environment::Environment, ModelError> {
    static ENV: std::sync::Mutex<Option<ort::environment::Environment>> = std::sync::Mutex::new(None);
    let mut guard = ENV.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(env) = guard.as_ref() {
        return Ok(env.clone());
    }
    let lib = match std::env::var_os(ORT_DYLIB_ENV) {
        Some(v) if !v.is_empty() => PathBuf::from(v),
        _ => {
            return Err(ModelError::OrtUnavailable {
                reason: format!("{ORT_DYLIB_ENV} is not set (point it at libonnxruntime.so of the onnxruntime wheel)"),
            });
        }
    };
    let env = ort::init_from(&lib)
        .map_err(|e| ModelError::OrtUnavailable { reason: e.to_string() })?
        .with_name("regrasp")
        .build()
        .map_err(|e| ModelError::OrtUnavailable {
            reason: format!("{}: {e}", lib.display()),
        })?;
    *guard = Some(env.clone());
    Ok(env)
}

#[cfg(feature = "ort")]
fn load_ort(path: &Path, bytes: &[u8], inputs: &[InputSpec<'_>], threads: usize) -> Result<Engine, ModelError> {
    let env = ort_environment()?;
    let load_err = |e: ort::Error| ModelError::Load {
        path: path.to_path_buf(),
        backend: Backend::Ort,
        source: boxed(e.to_string()),
    };
    let session = ort::session::Session::builder(&env)
        .map_err(load_err)?
        .with_intra_threads(threads.max(1))
        .map_err(|e| load_err(e.into()))?
        .commit_from_memory(bytes)
        .map_err(load_err)?;
    let found: Vec<String> = session.inputs().iter().map(|i| i.name().to_string()).collect();
    check_input_names(path, found, inputs)?;
    Ok(Engine::Ort(std::sync::Mutex::new(session)))
}

#[cfg(feature = "ort")]
fn run_ort(
    session: &std::sync::Mutex<ort::session::Session>,
    inputs: &[Input<'_>],
) -> Result<(Vec<usize>, Vec<f32>), Box<dyn std::error::Error + Send + Sync>> {
    let mut values: Vec<(std::borrow::Cow<'static, str>, ort::session::SessionInputValue<'_>)> = Vec::new();
    for input in inputs {
        let shape: Vec<i64> = input.shape.iter().map(|&d| d as i64).collect();
        let value: ort::session::SessionInputValue<'_> = match input.data {
            Data::F32(d) => ort::value::Tensor::from_array((shape, d.to_vec()))
                .map_err(|e| boxed(e.to_string()))?
                .into(),
            Data::I64(d) => ort::value::Tensor::from_array((shape, d.to_vec()))
                .map_err(|e| boxed(e.to_string()))?
                .into(),
        };
        values.push((input.name.into(), value));
    }
    let mut session = session.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let outputs = session.run(values).map_err(|e| boxed(e.to_string()))?;
    if outputs.len() == 0 {
        return Err(boxed("the model returned no output"));
    }
    let (shape, data) = outputs[0]
        .try_extract_tensor::<f32>()
        .map_err(|e| boxed(e.to_string()))?;
    let shape: Vec<usize> = shape.iter().map(|&d| usize::try_from(d).unwrap_or(0)).collect();
    Ok((shape, data.to_vec()))
}

/// Fails on the first non-finite entry of an output.
pub(super) fn check_finite(path: &Path, output: &'static str, data: &[f32]) -> Result<(), ModelError> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ModelError::NonFiniteOutput {
            path: path.to_path_buf(),
            output,
            index,
            value: data[index],
        }),
        None => Ok(()),
    }
}
