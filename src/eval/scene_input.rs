//! What a simulated scene file gives the planner: the [`Observation`] its cameras make, the
//! stand-in for perception that `regrasp plan`, `regrasp eval plan` and the suite's premise
//! check share, so that all three see exactly the same clouds. It lives in `eval`, which plays
//! the world: it renders the scene's true meshes, and hands the planner only the clouds (and
//! the scene poses as pose estimates).
//!
//! **Owns:** [`observe_scene`], [`SceneInputError`]. **Must not touch:** the planner's search.

use crate::planner::{Observation, ObservedObject};
use crate::sim::camera::DepthCamera;
use crate::sim::observe::{ObserveError, SceneObservation};
use crate::sim::scene::Scene;

/// Why a scene file gives the planner no observation.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneInputError {
    /// The scene could not be rendered.
    #[error(transparent)]
    Observe(#[from] ObserveError),
    /// The scene has no table, and the planner plans on one.
    #[error("{}: table.kind = \"none\", expected a table (\"plane\" or \"box\"): the planner plans on one", path.display())]
    NoTable {
        /// The scene file.
        path: std::path::PathBuf,
    },
}

/// The observation of `scene`: each object's fused partial cloud from every camera of the scene
/// (the virtual D435, noise from `seed::rng(seed, "plan/observe", camera)`), with its scene pose
/// as its pose estimate.
pub fn observe_scene(scene: &Scene, seed: u64) -> Result<Observation, SceneInputError> {
    let seen = SceneObservation::render(scene, &DepthCamera::d435(), seed, "plan/observe")?;
    let table_height = seen.table_height.ok_or_else(|| SceneInputError::NoTable {
        path: scene.path.clone(),
    })?;
    let objects = scene
        .objects
        .iter()
        .zip(seen.objects)
        .map(|(o, (id, cloud))| ObservedObject {
            id,
            cloud,
            pose_estimate: o.object_in_world,
        })
        .collect();
    Ok(Observation { table_height, objects })
}
