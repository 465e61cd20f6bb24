//! Benchmarks of placement methods on a held-out dataset: the paper's Tables 1–2 protocol (§10)
//! with the fixes of §13 (unrounded scores, explicit coverage, settled-pose diversity, seeded
//! rounds), judged by the physics judge. Protocol and choices: `docs/evaluation.md`.
//!
//! **Owns:** reading the dataset's items for evaluation ([`data`]), the metrics ([`metrics`]), the
//! evaluation loop over rounds, pairs and methods ([`protocol`]) and the report ([`report`]); the
//! grasp hold benchmark ([`grasp`]); the physics verification of regrasp plans ([`verify`]); and
//! the regrasp benchmark's problems ([`plan_suite`]) and report ([`plan_report`]); what a scene
//! file's cameras give the planner ([`scene_input`]).
//! **Must not touch:** how a method places (it calls [`crate::placement::Placer`]), the judge's
//! physics (it calls [`crate::sim::StabilityJudge::judge`] with the judge's settings), the
//! dataset's byte format (it calls `dataset::npz`). The methods only ever see point clouds; the
//! meshes built from the items' instance names go to the judge alone.
//! **Main types:** [`EvalOptions`], [`EvalResults`], [`MethodReport`], [`EvalError`];
//! [`evaluate`], [`metrics::PairOutcome`], [`data::Dataset`].

pub mod data;
pub mod grasp;
pub mod metrics;
pub mod plan_report;
pub mod plan_suite;
pub mod protocol;
pub mod report;
pub mod scene_input;
pub mod verify;

pub use protocol::{EntryResult, EvalOptions, EvalResults, MethodReport, RoundSummary, UnitDone, evaluate};

use std::path::PathBuf;

/// Why an evaluation (or reading its data) failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// A file or folder could not be read or written.
    #[error("cannot {action} {}", path.display())]
    Io {
        /// `read`, `write`, `create folder`.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A JSON file is not valid or lacks a field.
    #[error("{}: invalid JSON or missing field", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// A manifest field has a value this reader does not accept.
    #[error("{}: field `{field}` is `{found}`, expected `{expected}`", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// The value found.
        found: String,
        /// The accepted value.
        expected: String,
    },
    /// An `.npz` archive is corrupt.
    #[error("{}: unreadable archive", path.display())]
    Archive {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: Box<crate::dataset::DatasetError>,
    },
    /// An array is missing from an archive.
    #[error("{}: no array `{name}`", path.display())]
    MissingArray {
        /// The archive.
        path: PathBuf,
        /// The array's name.
        name: String,
    },
    /// An array has another dtype.
    #[error("{}: array `{name}` has dtype {found}, expected {expected}", path.display())]
    ArrayType {
        /// The archive.
        path: PathBuf,
        /// The array's name.
        name: String,
        /// dtype found.
        found: &'static str,
        /// dtype expected.
        expected: &'static str,
    },
    /// An array has another shape.
    #[error("{}: array `{name}` has shape {found:?}, expected {expected}", path.display())]
    ArrayShape {
        /// The archive.
        path: PathBuf,
        /// The array's name.
        name: String,
        /// Shape found.
        found: Vec<usize>,
        /// Shape expected.
        expected: String,
    },
    /// An array holds a NaN or infinite value where a finite one is needed.
    #[error("{}: array `{name}` element {index} is not finite", path.display())]
    NonFinite {
        /// The archive.
        path: PathBuf,
        /// The array's name.
        name: String,
        /// Flat element index.
        index: usize,
    },
    /// A stored pose is not a rigid transform.
    #[error("{}: array `{name}` pose {index} is not rigid", path.display())]
    BadPose {
        /// The archive.
        path: PathBuf,
        /// The array's name.
        name: String,
        /// Pose index.
        index: usize,
        /// The defect.
        #[source]
        source: Box<crate::geometry::GeometryError>,
    },
    /// A query asked for a view the item does not have.
    #[error("the {which} has {views} views, view {view} was asked for")]
    MissingView {
        /// `object` or `support`.
        which: &'static str,
        /// The view asked for.
        view: usize,
        /// Views available.
        views: usize,
    },
    /// An item of the manifest is not complete on disk (no `meta.json`).
    #[error("item {} is incomplete (no meta.json); finish the dataset with the same generate command", path.display())]
    IncompleteItem {
        /// The item's folder.
        path: PathBuf,
    },
    /// No item to evaluate.
    #[error("{}: no item to evaluate ({what})", path.display())]
    NoItems {
        /// The dataset folder.
        path: PathBuf,
        /// What was selected.
        what: String,
    },
    /// An instance name that is not `<category>-<split>-<index>`.
    #[error("instance name `{name}` is not <category>-<train|test>-<index>")]
    InstanceName {
        /// The name.
        name: String,
    },
    /// A catalogue shape could not be built.
    #[error("cannot build shape {name}")]
    Shape {
        /// The instance's name.
        name: String,
        /// The cause.
        #[source]
        source: Box<crate::shapes::ShapeError>,
    },
    /// A placement method failed on an item.
    #[error("method {method} failed on item {item}")]
    Placement {
        /// The method.
        method: String,
        /// The item's name.
        item: String,
        /// The cause.
        #[source]
        source: Box<crate::placement::PlacementError>,
    },
    /// The judge failed on a placement.
    #[error("the judge failed on item {item}, method {method}, placement {index}")]
    Judge {
        /// The item's name.
        item: String,
        /// The method.
        method: String,
        /// Index of the placement in the method's list.
        index: usize,
        /// The cause.
        #[source]
        source: Box<crate::sim::judge::JudgeError>,
    },
    /// An evaluation option out of range.
    #[error("option {field} = {value}, expected {expected}")]
    BadOption {
        /// The option (as the CLI flag).
        field: &'static str,
        /// The value given.
        value: String,
        /// The accepted range.
        expected: &'static str,
    },
}
