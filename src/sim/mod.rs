//! The simulated world: the physics stability judge (rapier3d) and the virtual RealSense D435.
//!
//! **Owns:** physics settings, the judging protocol and its verdicts; the pinhole camera, its
//! noise model and scene files. It is, with the mock cell, the only module that reads ground-truth
//! meshes of objects in a scene. **Must not touch:** learned models, planning, hardware.

pub mod camera;
mod camera_raycast;
pub mod judge;
pub mod noise;
pub mod observe;
pub mod physics;
pub mod scene;
pub mod settings;
pub mod verdict;

pub use camera::{DepthCamera, Intrinsics, Rendering, render_object_clouds};
pub use judge::{Motion, Reason, RobustVerdict, StabilityJudge, Trial, Verdict};
pub use noise::NoiseModel;
pub use scene::{Scene, SceneError};
pub use settings::{JudgeSettings, RawJudgeSettings};
