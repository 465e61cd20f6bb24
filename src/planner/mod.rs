//! The regrasp planner (paper Sec. 4.1): a graph whose nodes are arrangements of all objects and
//! whose edges move one object with one grasp valid at both ends onto a placement the learned
//! model finds stable, searched for an arrangement where the target grasp is valid.
//!
//! **Owns:** the problem types ([`problem`]), the lazily built graph and its checks
//! ([`graph`]), the searches ([`search`]), the [`Plan`] ([`plan`]) and task files
//! ([`task_file`]). **Must not touch:**
//! meshes or physics (it sees partial clouds only; plans are verified elsewhere), sockets, the
//! placement networks' internals (it calls a [`crate::placement::Placer`]).
//!
//! **Main types:** [`Problem`], [`Task`], [`Observation`], [`Planner`], [`PlannerSettings`],
//! [`Plan`], [`PlanError`], [`NoPlan`].
//!
//! Search model: a node is an arrangement (plus, at the start only, the target in the hand with
//! its start grasp). Its successors move one object `k` (the target first, then the others): `k`
//! is placed on the table (a patch at each of [`PlannerSettings::table_regions`]) or on another
//! object, at every placement the placer scores above the threshold; the edge exists when one of
//! `k`'s grasps is valid at its pose in the node (pick) and at the placement (place), checked by
//! IK and collision against the other objects' clouds. A node is a goal when the target rests
//! and the target grasp is valid there. Nodes and edges are built only when the search reaches
//! them; placements are cached per (object, support, support pose).

pub mod graph;
pub mod plan;
pub mod problem;
pub mod search;
pub mod task_file;

/// CEM generations of the planner's placement queries: none. On the train split's suite
/// (`regrasp eval plan --split train --problems 12`) one generation verified the same problems
/// as none (6 / 12) at 3–4 times the query time (1.6 s against 0.45 s), so the planner takes the classifier's scores of
/// the proposals as they are. `regrasp place` and the placement benchmark keep the paper's one.
pub const PLANNING_CEM_ITERATIONS: usize = 0;

pub use graph::{Planner, PlannerSettings};
pub use plan::{PickPlace, Plan};
pub use problem::{Arrangement, Observation, ObservedObject, Problem, Start, Task};
pub use search::{NoPlan, SearchKind, SearchStats};
pub use task_file::{TaskFileError, load_task};

/// Why a problem could not be planned (bad input; "no plan" is [`NoPlan`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The observation holds no object.
    #[error("the observation holds no object; expected at least the target")]
    EmptyObservation,
    /// An observed object cannot be planned with.
    #[error("observed object `{object}`: {reason}")]
    BadObservation {
        /// Its id (`table` for the table).
        object: String,
        /// What is wrong.
        reason: String,
    },
    /// The task names an object that was not observed.
    #[error("the task's target `{id}` is not among the observed objects ({})", known.join(", "))]
    UnknownObject {
        /// The id asked for.
        id: String,
        /// The ids observed.
        known: Vec<String>,
    },
    /// A grasp of the task cannot be executed by the gripper at all.
    #[error("the task's {what}: {reason}")]
    BadGrasp {
        /// `target grasp` or `start grasp`.
        what: &'static str,
        /// Why.
        reason: String,
    },
    /// A setting is out of range.
    #[error("planner setting {field} = {value}, expected {expected}")]
    BadSetting {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
    /// An object's cloud cannot become an obstacle.
    #[error("object `{object}`: cannot build its collision volume")]
    Obstacle {
        /// Its id.
        object: String,
        /// Why.
        #[source]
        source: Box<crate::robot::obstacles::ObstacleError>,
    },
    /// Grasp synthesis failed on an object's cloud.
    #[error("object `{object}`: grasp synthesis failed")]
    Grasp {
        /// Its id.
        object: String,
        /// Why.
        #[source]
        source: Box<crate::grasp::GraspError>,
    },
    /// A placement query failed.
    #[error("placing `{object}` on `{support}`")]
    Placement {
        /// The placed object.
        object: String,
        /// The support (`table` or an object id).
        support: String,
        /// Why.
        #[source]
        source: Box<crate::placement::PlacementError>,
    },
}

#[cfg(test)]
mod tests;
