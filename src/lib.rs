//! `regrasp` gets a UR5 with a two-finger gripper from the grasp it holds an object in to the grasp a
//! task needs, by a sequence of pick-and-place operations ("Learning to Regrasp by Learning to
//! Place", CoRL 2021).
//!
//! Data flows camera → perception → observation → planner (learned placement, grasp synthesis,
//! robot model) → plan → motion → executor, re-perceiving after every step. This crate currently
//! holds the foundation of that flow: the geometry core, the procedural shape library, the
//! simulated world (the physics stability judge and the virtual depth camera) and the generator of
//! the placement dataset. See `docs/ARCHITECTURE.md` for the module map.
//!
//! Judging a placement of a spoon lying on the bare table, in physics:
//!
//! ```
//! use regrasp::geometry::Pose;
//! use regrasp::shapes::{Category, Split, build};
//! use regrasp::sim::{JudgeSettings, StabilityJudge};
//!
//! let spoon = build(Category::Spoon, Split::Test, 0)?;
//! let judge = StabilityJudge::new(JudgeSettings::default());
//! // The spoon in its canonical resting pose on the table (`None` = no support object),
//! // with 3 robust trials seeded from 7.
//! let verdict = judge.judge_robust(None, &spoon, &Pose::identity(), 3, 7)?;
//! assert!(verdict.stable);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod config_error;
pub mod dataset;
pub mod eval;
pub mod geometry;
pub mod grasp;
pub mod placement;
pub mod planner;
pub mod robot;
pub mod seed;
pub mod shapes;
pub mod sim;
