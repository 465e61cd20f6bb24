//! What the cameras of a scene file see: each object's partial cloud, rendered by the virtual
//! D435 from every camera of the scene and merged, with perfect segmentation by object label.
//! This stands in for perception when a command plans against a simulated scene: what comes out
//! is all the planner may know of the objects (never their meshes).
//!
//! **Owns:** [`SceneObservation`] and the seeding of its renderings. **Must not touch:** the
//! planner, the robot; it hands out clouds only.
//!
//! **Main types:** [`SceneObservation`], [`ObserveError`].

use super::camera::{CameraError, DepthCamera, RenderScene, Table};
use super::scene::{Scene, SceneError};
use crate::geometry::{Frame, PointCloud};

/// Why a scene could not be observed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ObserveError {
    /// An object's shape could not be built.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The scene could not be prepared for rendering.
    #[error("{path}: cannot render the scene")]
    Render {
        /// The scene file.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: CameraError,
    },
}

/// The partial clouds of a scene's objects as its cameras see them, world frame.
#[derive(Clone, Debug)]
pub struct SceneObservation {
    /// `(object id, cloud in the world)` in scene order; a cloud is empty when no camera sees the
    /// object.
    pub objects: Vec<(String, PointCloud)>,
    /// Height of the table top in the world, m (`None`: the scene has no table).
    pub table_height: Option<f64>,
}

impl SceneObservation {
    /// Renders every camera of `scene` with `camera`; camera `i` draws its noise from
    /// `seed::rng(seed, tag, i)`.
    pub fn render(scene: &Scene, camera: &DepthCamera, seed: u64, tag: &str) -> Result<SceneObservation, ObserveError> {
        let shapes = scene.build_shapes()?;
        let posed: Vec<_> = shapes
            .iter()
            .zip(&scene.objects)
            .map(|(s, o)| (s, o.object_in_world))
            .collect();
        let render_scene = RenderScene::new(&posed, scene.table).map_err(|source| ObserveError::Render {
            path: scene.path.clone(),
            source,
        })?;
        let cameras: Vec<_> = scene.cameras.iter().map(|c| c.camera_in_world).collect();
        let mut clouds = vec![PointCloud::new(Frame::world(), Vec::new()); scene.objects.len()];
        for (i, camera_in_world) in cameras.iter().enumerate() {
            let mut rng = crate::seed::rng(seed, tag, i as u64);
            let view = camera.render(&render_scene, camera_in_world, &mut rng);
            for (p, &label) in view.cloud_in_world.points.iter().zip(&view.point_labels) {
                if let Some(cloud) = usize::try_from(label).ok().and_then(|l| clouds.get_mut(l)) {
                    cloud.points.push(*p);
                }
            }
        }
        Ok(SceneObservation {
            objects: scene.objects.iter().map(|o| o.id.clone()).zip(clouds).collect(),
            table_height: table_height(scene.table),
        })
    }

    /// The cloud of the object with this id.
    pub fn cloud(&self, id: &str) -> Option<&PointCloud> {
        self.objects.iter().find(|(i, _)| i == id).map(|(_, c)| c)
    }
}

/// The height of a table's top, m; `None` for no table.
pub fn table_height(table: Table) -> Option<f64> {
    match table {
        Table::None => None,
        Table::Plane { height } => Some(height),
        Table::Box { max, .. } => Some(max.z),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spoon_in_mug_scene_shows_both_objects_above_the_table() {
        let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenes/spoon-in-mug.toml"));
        let scene = Scene::load(path).unwrap();
        let seen = SceneObservation::render(&scene, &DepthCamera::d435(), 0, "observe-test").unwrap();
        assert_eq!(seen.table_height, Some(0.0));
        let ids: Vec<&str> = seen.objects.iter().map(|(id, _)| id.as_str()).collect();
        assert_eq!(ids, ["mug", "spoon"]);
        for (id, cloud) in &seen.objects {
            assert!(cloud.len() > 200, "{id}: {} points", cloud.len());
            assert!(
                cloud.points.iter().all(|p| p.z > -0.01 && p.z < 0.25),
                "{id} leaves the scene"
            );
        }
        // The same seed gives the same clouds.
        let again = SceneObservation::render(&scene, &DepthCamera::d435(), 0, "observe-test").unwrap();
        assert_eq!(
            seen.cloud("spoon").unwrap().points,
            again.cloud("spoon").unwrap().points
        );
    }
}
