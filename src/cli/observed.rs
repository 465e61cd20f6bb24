//! The obstacles of a scene file as the planner may know them: every object's partial cloud as
//! the scene's cameras render it ([`SceneObservation`]), turned into a conservative volume.
//!
//! **Owns:** the mapping from a scene file to a `CollisionScene` for the commands that take
//! `--scene`, and the re-rendering of a scene's objects at new poses (plan verification). **Must not touch:** meshes beyond rendering them; obstacles come from clouds only.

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

/// What the cameras of `scene` see with its shapes at `poses` (world frame): each object's fused
/// partial cloud, in scene order, camera `i`'s noise from `seed::rng(noise_seed, tag, i)`. The
/// re-perception of plan verification; an object the renderer cannot place leaves every cloud
/// empty (registration then keeps the plan's pose).
pub fn render_objects(
    scene: &Scene,
    shapes: &[regrasp::shapes::Shape],
    poses: &[regrasp::geometry::Pose],
    noise_seed: u64,
    tag: &str,
) -> Vec<regrasp::geometry::PointCloud> {
    use regrasp::geometry::{Frame, PointCloud};
    let mut clouds = vec![PointCloud::new(Frame::world(), Vec::new()); shapes.len()];
    let posed: Vec<_> = shapes.iter().zip(poses).map(|(s, p)| (s, *p)).collect();
    let Ok(render_scene) = regrasp::sim::camera::RenderScene::new(&posed, scene.table) else {
        return clouds;
    };
    let camera = DepthCamera::d435();
    for (i, cam) in scene.cameras.iter().enumerate() {
        let mut rng = regrasp::seed::rng(noise_seed, tag, i as u64);
        let view = camera.render(&render_scene, &cam.camera_in_world, &mut rng);
        for (label, cloud) in clouds.iter_mut().enumerate() {
            cloud.points.extend_from_slice(&view.cloud_of(label as i32).points);
        }
    }
    clouds
}
