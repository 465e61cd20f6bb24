//! The obstacles of a scene file as the planner may know them: every object's partial cloud as
//! the scene's cameras render it ([`SceneObservation`]), turned into a conservative volume.
//!
//! **Owns:** the mapping from a scene file to a `CollisionScene` for the commands that take
//! `--scene`. **Must not touch:** meshes beyond rendering them; obstacles come from clouds only.

use regrasp::robot::obstacles::{CollisionScene, Obstacle, ObstacleSettings};
use regrasp::sim::camera::DepthCamera;
use regrasp::sim::observe::SceneObservation;
use regrasp::sim::scene::Scene;

/// The table and one obstacle per object the cameras of `scene` see, rendered with noise seeded
/// from `seed` and `tag` (camera `i`: `seed::rng(seed, tag, i)`). An object too poorly seen to
/// make an obstacle is skipped with a warning on stderr.
pub fn scene_obstacles(scene: &Scene, seed: u64, tag: &str) -> anyhow::Result<CollisionScene> {
    let seen = SceneObservation::render(scene, &DepthCamera::d435(), seed, tag).map_err(super::bad_input)?;
    let settings = ObstacleSettings {
        support_plane_z: seen.table_height,
        ..ObstacleSettings::default()
    };
    let mut obstacles = Vec::new();
    for (id, cloud) in &seen.objects {
        match Obstacle::from_cloud(id.clone(), cloud, &settings) {
            Ok(o) => obstacles.push(o),
            Err(e) => eprintln!("warning: object `{id}` is not an obstacle: {e}"),
        }
    }
    Ok(CollisionScene {
        table_height: seen.table_height.unwrap_or(f64::NEG_INFINITY),
        obstacles,
        ..CollisionScene::default()
    })
}
