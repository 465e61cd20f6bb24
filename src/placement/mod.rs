//! Stable-placement prediction from partial point clouds: the learned proposal network and
//! stability classifier (ONNX), CEM refinement, and the paper's baselines.
//!
//! **Owns:** turning an object cloud and a support cloud into scored rigid placements of the object.
//! **Must not touch:** ground-truth meshes of the scene (only clouds come in), physics (the judge is
//! `sim`), the robot.
//! **Main types:** [`PlacementQuery`], [`ScoredPlacement`], [`Placer`], [`PlacementError`].
//!
//! Frames: both clouds of a query are in one frame (the world). A placement is the rigid motion `T`
//! in that frame that takes the object from where it was observed to where it is placed
//! (placed point = `T` · observed point). When both clouds were rendered with their shapes at the
//! identity (as `regrasp dataset` and `regrasp shapes export` do), `T` is the object's pose in the
//! support's frame, which is what `regrasp judge` reads. The preprocessing shared with the Python
//! training code (FPS order, centring, the 6-vector of a pose) is in [`preprocess`] and
//! `docs/placement.md`.

pub mod baselines;
pub mod cem;
mod engine;
pub mod grouping;
pub mod jiang;
pub mod lean;
pub mod learned;
mod manifest;
pub mod models;
pub mod overlap;
pub mod preprocess;
pub mod rests;

use crate::geometry::{PointCloud, Pose};
use crate::seed::Rng;

/// One placement question: where can this object rest on this support?
#[derive(Debug, Clone)]
pub struct PlacementQuery {
    /// The object's partial cloud, world frame.
    pub object: PointCloud,
    /// The support's partial cloud (a mug, a bowl, a box, or a patch of table), world frame.
    pub support: PointCloud,
}

/// A proposed placement with the method's confidence that it is stable.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoredPlacement {
    /// World-frame rigid motion taking the observed object to its placed pose.
    pub placement: Pose,
    /// Stability score in [0, 1] (the classifier's stable probability; 1 for methods without one).
    pub score: f64,
}

/// A placement method: the learned predictor or one of the paper's baselines.
pub trait Placer {
    /// The method's name as the CLI spells it (`learned`, `random`, `jiang`, `heuristic`).
    fn name(&self) -> &'static str;

    /// Proposes `n` placements for the query, best first is not required; every random choice
    /// comes from `rng`.
    fn place(&self, query: &PlacementQuery, n: usize, rng: &mut Rng) -> Result<Vec<ScoredPlacement>, PlacementError>;

    /// The method's stability scores of `placements` of the query (world-frame rigid motions,
    /// as in [`ScoredPlacement::placement`]), in order; `None` for a method that cannot judge a
    /// placement it did not propose itself (the baselines).
    fn score(&self, query: &PlacementQuery, placements: &[Pose]) -> Option<Result<Vec<f64>, PlacementError>> {
        let _ = (query, placements);
        None
    }
}

/// A placer that proposes nothing and scores nothing: for a planner that only runs its goal
/// test, or that should use its own placements alone (observed, turned and held rests, leans).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoPlacements;

impl Placer for NoPlacements {
    fn name(&self) -> &'static str {
        "none"
    }

    fn place(
        &self,
        _query: &PlacementQuery,
        _n: usize,
        _rng: &mut Rng,
    ) -> Result<Vec<ScoredPlacement>, PlacementError> {
        Ok(Vec::new())
    }
}

/// Why a placement query failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlacementError {
    /// A cloud of the query has no points.
    #[error("the {which} cloud is empty; a placement needs at least one observed point of each")]
    EmptyCloud {
        /// `object` or `support`.
        which: &'static str,
    },
    /// The object and support clouds are in different frames.
    #[error("the object cloud is in frame `{object}` and the support cloud in `{support}`, expected one frame")]
    FrameMismatch {
        /// The object cloud's frame.
        object: String,
        /// The support cloud's frame.
        support: String,
    },
    /// A search or sampling setting is out of range.
    #[error("{field} = {value}, expected {expected}")]
    BadSetting {
        /// Dotted name of the setting (`cem.elites`).
        field: &'static str,
        /// The value given.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
    /// A value function returned the wrong number of values (an internal contract).
    #[error("the value function returned {found} values, expected {expected}")]
    ValueCount {
        /// Values returned.
        found: usize,
        /// Candidates given.
        expected: usize,
    },
    /// A model file is missing, corrupt or does not run.
    #[error(transparent)]
    Model(#[from] models::ModelError),
    /// The Jiang et al. baseline's classifier failed.
    #[error(transparent)]
    Jiang(#[from] jiang::JiangError),
}
