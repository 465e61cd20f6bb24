//! Conservative collision volumes built from partial point clouds: the scene's obstacles, the
//! table, and the object held in the gripper.
//!
//! **Owns:** [`Obstacle`] (a parry shape grown by a safety margin around a cloud's points),
//! [`ObstacleSettings`], [`CollisionScene`] (table plane and obstacles), [`HeldObject`] (a volume
//! in the object frame plus where the object sits in the TCP frame). **Must not touch:**
//! ground-truth meshes (the planner only sees clouds), the arm and gripper (see `collision`),
//! physics, files.
//!
//! **Main types:** [`Obstacle`], [`ObstacleSettings`], [`Representation`], [`CollisionScene`],
//! [`HeldObject`], [`ObstacleError`].
//!
//! # Choice of representation (measured; `cargo bench --bench collision` prints the figures)
//!
//! A partial cloud only shows the surfaces the cameras saw. Two representations are offered; both
//! take the table (the settings' `support_plane_z`) as the floor the unseen underside of a
//! table-top object stands on, and both grow every face by `margin`:
//!
//! - [`Representation::ConvexHull`] (the default): the convex hull of the points and of their
//!   projections onto the support plane, rounded by the margin (a parry `RoundShape` of a
//!   `ConvexPolyhedron`): one GJK query per pair. It fills cavities (a mug or bowl is solid up to
//!   its rim) and the space under overhangs.
//! - [`Representation::HeightColumns`]: a 2.5-D height map. The cloud is cut into vertical
//!   columns `voxel_size` wide; each column is a box from the support plane up to the highest
//!   point seen in it, plus the margin; neighbouring columns of a row whose tops agree within one
//!   voxel are merged. It keeps the inside of a container open above the highest point seen in
//!   each column, so a held object can be placed into it.
//!
//! Measured on the three scenes of `config/scenes` rendered by their own cameras (D435 noise),
//! margin 0.01 m, voxels 0.01 m (2-core machine shared with another job):
//!
//! | | hull | columns |
//! |---|---|---|
//! | mesh vertices inside some obstacle, spoon-in-mug scene | 100 % | spoon 88 % (its part hidden inside the mug is in no volume) |
//! | mesh vertices inside some obstacle, the other 5 objects | 100 % | 100 % |
//! | volume, mug / bowl / box / hammer (l) | 1.27 / 1.95 / 6.75 / 3.98 | 1.58 / 2.17 / 5.17 / 3.96 |
//! | share of that volume farther than the margin from the true solid, mug / bowl / box | 0.34 / 0.63 / 0.50 | 0.47 / 0.67 / 0.34 |
//! | one free arm configuration (TCP over the scene) vs mug + spoon + bowl, median | 5.2–5.6 µs | 5.2–5.9 µs |
//! | 64 random free configurations vs the same scene, median | 8.2 µs | 9.6 µs |
//! | gripper alone vs the same scene, median | 0.73 µs | 0.76–1.04 µs |
//! | build from a 10 k-point cloud, median | 2.9 ms | 0.28 ms |
//!
//! The hull is the default: it was conservative everywhere (in particular it covers what is
//! hidden inside a container, which the height map cannot know is there), it is no slower to
//! query, and it is smaller for the mug and bowl (the columns' cell rounding adds up to a voxel on
//! each side), larger for the open box. Its price is filled cavities: placing into a container relies on
//! skipping the held-object-vs-support pair (see `collision`), and grasps reaching inside a
//! container are rejected. The height map is kept for callers that need open containers and can
//! accept the risk of unseen contents.
//!
//! Held objects: the cloud is in the object frame and there is no floor under it, so the hull
//! takes the points only and columns run from the lowest to the highest point seen in each
//! (along the object frame's z).

use crate::config_error::FieldError;
use crate::geometry::{Frame, PointCloud, Pose, glam_adapter};
use nalgebra::Point3;
use parry3d::bounding_volume::Aabb;
use parry3d::math::{Pose3, Vec3};
use parry3d::shape::SharedShape;
use std::collections::BTreeMap;

/// The frame a held object's cloud must be in (see [`HeldObject::from_cloud`]).
pub const OBJECT_FRAME: &str = "object";

/// Errors of obstacle construction.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ObstacleError {
    /// The cloud has fewer points than [`ObstacleSettings::min_points`].
    #[error("obstacle `{id}`: cloud has {found} points, expected at least {expected}")]
    TooFewPoints {
        /// The obstacle's id.
        id: String,
        /// Points in the cloud.
        found: usize,
        /// The minimum.
        expected: usize,
    },
    /// A point has a NaN or infinite coordinate.
    #[error("obstacle `{id}`: point {index} is {point:?}, expected finite coordinates")]
    NotFinite {
        /// The obstacle's id.
        id: String,
        /// Index of the point in the cloud.
        index: usize,
        /// The point as found, m.
        point: [f32; 3],
    },
    /// The cloud is not in the frame the constructor expects.
    #[error("obstacle `{id}`: cloud is in frame `{found}`, expected frame `{expected}`")]
    WrongFrame {
        /// The obstacle's id.
        id: String,
        /// The expected frame.
        expected: String,
        /// The cloud's frame.
        found: String,
    },
    /// A setting is out of range.
    #[error("obstacle settings: {0}")]
    BadSetting(FieldError),
}

/// How a cloud becomes a volume (see the module doc for the measured trade-off).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Representation {
    /// One rounded convex hull of the points and their projections on the support plane (the
    /// default).
    #[default]
    ConvexHull,
    /// Vertical boxes from the support plane to the highest point of each column.
    HeightColumns,
}

/// How obstacles are built from clouds. Lengths in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObstacleSettings {
    /// The volume kind. Default [`Representation::ConvexHull`].
    pub representation: Representation,
    /// Safety margin added on every side, m: covers depth noise, the cloud's sampling gaps and
    /// the robot's tracking error. Default 0.01; valid 0..=0.1.
    pub margin: f64,
    /// Column width of the height map, m. Default 0.01; valid 0.002..=0.1.
    pub voxel_size: f64,
    /// Fewest points a cloud may have. Default 10; at least 4.
    pub min_points: usize,
    /// Height of the plane world-frame obstacles stand on (the table top), m: the volume reaches
    /// down to it. `None`: no floor, the volume spans the points only. Default `Some(0.0)`.
    pub support_plane_z: Option<f64>,
}

impl Default for ObstacleSettings {
    fn default() -> Self {
        ObstacleSettings {
            representation: Representation::ConvexHull,
            margin: 0.01,
            voxel_size: 0.01,
            min_points: 10,
            support_plane_z: Some(0.0),
        }
    }
}

impl ObstacleSettings {
    /// Fails on the first out-of-range field.
    pub fn validate(&self) -> Result<(), ObstacleError> {
        let bad = |field: &str, value: f64, expected: &str| {
            Err(ObstacleError::BadSetting(FieldError::new(field, value, expected)))
        };
        if !(self.margin.is_finite() && (0.0..=0.1).contains(&self.margin)) {
            return bad("margin", self.margin, "0 <= value <= 0.1 m");
        }
        if !(self.voxel_size.is_finite() && (0.002..=0.1).contains(&self.voxel_size)) {
            return bad("voxel_size", self.voxel_size, "0.002 <= value <= 0.1 m");
        }
        if self.min_points < 4 {
            return bad("min_points", self.min_points as f64, "at least 4");
        }
        if let Some(z) = self.support_plane_z
            && !z.is_finite()
        {
            return bad("support_plane_z", z, "a finite height in m");
        }
        Ok(())
    }
}

/// A conservative volume around a cloud, in the cloud's frame (the world for scene obstacles, the
/// object frame for a held object).
#[derive(Clone)]
pub struct Obstacle {
    id: String,
    frame: Frame,
    representation: Representation,
    shape: SharedShape,
    aabb: Aabb,
    parts: usize,
}

impl std::fmt::Debug for Obstacle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Obstacle")
            .field("id", &self.id)
            .field("frame", &self.frame)
            .field("representation", &self.representation)
            .field("parts", &self.parts)
            .field("aabb", &(self.aabb.mins, self.aabb.maxs))
            .finish()
    }
}

impl Obstacle {
    /// The volume of a segmented object's partial cloud, which must be in the world frame
    /// (`Frame::world()`), standing on `settings.support_plane_z`.
    pub fn from_cloud(
        id: impl Into<String>,
        cloud_in_world: &PointCloud,
        settings: &ObstacleSettings,
    ) -> Result<Obstacle, ObstacleError> {
        let id = id.into();
        check_frame(&id, cloud_in_world, &Frame::world())?;
        Self::build(id, cloud_in_world, settings, settings.support_plane_z)
    }

    fn build(
        id: String,
        cloud: &PointCloud,
        settings: &ObstacleSettings,
        floor: Option<f64>,
    ) -> Result<Obstacle, ObstacleError> {
        settings.validate()?;
        if let Some(index) = cloud
            .points
            .iter()
            .position(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            let p = cloud.points[index];
            return Err(ObstacleError::NotFinite {
                id,
                index,
                point: [p.x, p.y, p.z],
            });
        }
        if cloud.len() < settings.min_points {
            return Err(ObstacleError::TooFewPoints {
                id,
                found: cloud.len(),
                expected: settings.min_points,
            });
        }
        let (shape, parts) = match settings.representation {
            Representation::HeightColumns => height_columns(&cloud.points, settings, floor),
            Representation::ConvexHull => (convex_hull(&cloud.points, settings.margin, floor), 1),
        };
        let aabb = shape.compute_local_aabb();
        Ok(Obstacle {
            id,
            frame: cloud.frame.clone(),
            representation: settings.representation,
            shape,
            aabb,
            parts,
        })
    }

    /// Its id (the scene object's id), used in collision reports and to ignore it.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The frame its volume is expressed in.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// How it was built.
    pub fn representation(&self) -> Representation {
        self.representation
    }

    /// Number of convex pieces in its volume (1 for a hull).
    pub fn part_count(&self) -> usize {
        self.parts
    }

    /// Its axis-aligned bounds `(min, max)` in its frame, m (margin included).
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        (
            glam_adapter::from_glam_point(self.aabb.mins),
            glam_adapter::from_glam_point(self.aabb.maxs),
        )
    }

    /// Whether `point` (in the obstacle's frame, m) lies inside the volume.
    pub fn contains_point(&self, point: &Point3<f64>) -> bool {
        self.shape
            .contains_point(&Pose3::IDENTITY, glam_adapter::to_glam_point(point))
    }

    /// The parry shape, in the obstacle's frame.
    pub(crate) fn shape(&self) -> &SharedShape {
        &self.shape
    }

    /// The parry bounds in the obstacle's frame.
    pub(crate) fn local_aabb(&self) -> &Aabb {
        &self.aabb
    }
}

fn check_frame(id: &str, cloud: &PointCloud, expected: &Frame) -> Result<(), ObstacleError> {
    if &cloud.frame == expected {
        Ok(())
    } else {
        Err(ObstacleError::WrongFrame {
            id: id.to_string(),
            expected: expected.to_string(),
            found: cloud.frame.to_string(),
        })
    }
}

/// The height-map volume: returns the compound and its number of boxes.
fn height_columns(points: &[Point3<f32>], s: &ObstacleSettings, floor: Option<f64>) -> (SharedShape, usize) {
    let v = s.voxel_size;
    // (row j, column i) -> (lowest z, highest z) of the points in that column.
    let mut columns: BTreeMap<(i64, i64), (f64, f64)> = BTreeMap::new();
    for p in points {
        let (x, y, z) = (p.x as f64, p.y as f64, p.z as f64);
        let key = ((y / v).floor() as i64, (x / v).floor() as i64);
        let c = columns.entry(key).or_insert((z, z));
        c.0 = c.0.min(z);
        c.1 = c.1.max(z);
    }
    // Merge runs along x within a row whose tops (and bottoms) agree to one voxel.
    let mut boxes: Vec<(i64, i64, i64, f64, f64)> = Vec::new(); // (row, first col, last col, bottom, top)
    for (&(j, i), &(lo, hi)) in &columns {
        let bottom = floor.map_or(lo, |f| f.min(lo));
        if let Some(last) = boxes.last_mut()
            && last.0 == j
            && last.2 + 1 == i
            && (last.4 - hi).abs() <= v
            && (last.3 - bottom).abs() <= v
        {
            last.2 = i;
            last.3 = last.3.min(bottom);
            last.4 = last.4.max(hi);
            continue;
        }
        boxes.push((j, i, i, bottom, hi));
    }
    let m = s.margin;
    let parts: Vec<(Pose3, SharedShape)> = boxes
        .iter()
        .map(|&(j, i0, i1, bottom, top)| {
            let (x0, x1) = (i0 as f64 * v, (i1 + 1) as f64 * v);
            let (y0, y1) = (j as f64 * v, (j + 1) as f64 * v);
            let centre = Vec3::new(
                ((x0 + x1) / 2.0) as f32,
                ((y0 + y1) / 2.0) as f32,
                ((bottom + top) / 2.0) as f32,
            );
            let half = |a: f64, b: f64| ((b - a) / 2.0 + m) as f32;
            (
                Pose3::from_translation(centre),
                SharedShape::cuboid(half(x0, x1), half(y0, y1), half(bottom, top)),
            )
        })
        .collect();
    let n = parts.len();
    (SharedShape::compound(parts), n)
}

/// The rounded hull of the points (and their shadows on the floor); a box around them when the
/// points are flat or collinear (no 3-D hull exists).
fn convex_hull(points: &[Point3<f32>], margin: f64, floor: Option<f64>) -> SharedShape {
    let mut pts: Vec<Vec3> = points.iter().map(glam_adapter::to_glam_point_f32).collect();
    if let Some(f) = floor {
        let shadows: Vec<Vec3> = pts.iter().map(|p| Vec3::new(p.x, p.y, p.z.min(f as f32))).collect();
        pts.extend(shadows);
    }
    let m = margin as f32;
    if let Some(hull) = SharedShape::round_convex_hull(&pts, m) {
        return hull;
    }
    let aabb = Aabb::from_points(pts.iter().copied());
    let half = aabb.half_extents();
    SharedShape::compound(vec![(
        Pose3::from_translation(aabb.center()),
        SharedShape::cuboid(half.x + m, half.y + m, half.z + m),
    )])
}

/// The object in the gripper: its volume in the object frame and the object's pose in the TCP
/// frame (fixed while held).
#[derive(Clone, Debug)]
pub struct HeldObject {
    volume: Obstacle,
    object_in_tcp: Pose,
}

impl HeldObject {
    /// The held object from its partial cloud in its own frame (`Frame::named("object")`, see
    /// [`OBJECT_FRAME`]) and `object_in_tcp` (from the grasp: the inverse of `tcp_in_object`).
    /// The settings' support plane is not used (no floor under a held object).
    pub fn from_cloud(
        id: impl Into<String>,
        cloud_in_object: &PointCloud,
        object_in_tcp: Pose,
        settings: &ObstacleSettings,
    ) -> Result<HeldObject, ObstacleError> {
        let id = id.into();
        check_frame(&id, cloud_in_object, &Frame::named(OBJECT_FRAME))?;
        let volume = Obstacle::build(id, cloud_in_object, settings, None)?;
        Ok(HeldObject { volume, object_in_tcp })
    }

    /// The same object held another way: its volume (built once) with a new `object_in_tcp`.
    pub fn regrasped(&self, object_in_tcp: Pose) -> HeldObject {
        HeldObject {
            volume: self.volume.clone(),
            object_in_tcp,
        }
    }

    /// Its id.
    pub fn id(&self) -> &str {
        self.volume.id()
    }

    /// The object's pose in the TCP frame.
    pub fn object_in_tcp(&self) -> Pose {
        self.object_in_tcp
    }

    /// Its volume, in the object frame.
    pub fn volume(&self) -> &Obstacle {
        &self.volume
    }
}

/// The table and the obstacles the robot must avoid, in the world frame.
#[derive(Clone, Debug)]
pub struct CollisionScene {
    /// Height of the table top, m (the plane z = table_height, taken as unbounded; everything
    /// below it is solid). Default 0. `f64::NEG_INFINITY`: no table.
    pub table_height: f64,
    /// Clearance every robot part (except the base link, which stands on the table, and the
    /// fingers) and the held object must keep above the table, m. Default 0.005.
    pub table_clearance: f64,
    /// Clearance the fingers and their pads keep above the table, m. Default 0.002: they are the
    /// parts meant to come close, to pinch objects that lie flat (a spoon stands 2–10 mm tall),
    /// and the table height is calibrated well within it.
    pub fingertip_clearance: f64,
    /// The obstacles, world frame.
    pub obstacles: Vec<Obstacle>,
}

impl Default for CollisionScene {
    fn default() -> Self {
        CollisionScene {
            table_height: 0.0,
            table_clearance: 0.005,
            fingertip_clearance: 0.002,
            obstacles: Vec::new(),
        }
    }
}

impl CollisionScene {
    /// A scene with the default table and these obstacles.
    pub fn new(obstacles: Vec<Obstacle>) -> CollisionScene {
        CollisionScene {
            obstacles,
            ..CollisionScene::default()
        }
    }

    /// Builds one obstacle per `(id, cloud_in_world)` with `settings`, in order.
    pub fn from_clouds<'a>(
        clouds: impl IntoIterator<Item = (&'a str, &'a PointCloud)>,
        settings: &ObstacleSettings,
    ) -> Result<CollisionScene, ObstacleError> {
        let obstacles = clouds
            .into_iter()
            .map(|(id, cloud)| Obstacle::from_cloud(id, cloud, settings))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(CollisionScene::new(obstacles))
    }

    /// The first obstacle with this id.
    pub fn obstacle(&self, id: &str) -> Option<&Obstacle> {
        self.obstacles.iter().find(|o| o.id() == id)
    }

    /// The height below which a robot part collides with the table, m.
    pub fn table_limit(&self) -> f64 {
        self.table_height + self.table_clearance
    }

    /// The height below which a finger or pad collides with the table, m.
    pub fn fingertip_limit(&self) -> f64 {
        self.table_height + self.fingertip_clearance
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on the five faces of a box a camera above and in front can see, `n` per edge.
    fn box_cloud(centre: [f32; 3], half: [f32; 3], n: usize) -> PointCloud {
        let mut pts = Vec::new();
        let t = |k: usize| -1.0 + 2.0 * k as f32 / (n - 1) as f32;
        for a in 0..n {
            for b in 0..n {
                let (u, w) = (t(a), t(b));
                // top (+z), front (+x), left (+y): the faces seen; back and right unseen.
                pts.push([u * half[0], w * half[1], half[2]]);
                pts.push([half[0], u * half[1], w * half[2]]);
                pts.push([u * half[0], half[1], w * half[2]]);
            }
        }
        let points = pts
            .into_iter()
            .map(|p| Point3::new(p[0] + centre[0], p[1] + centre[1], p[2] + centre[2]))
            .collect();
        PointCloud::new(Frame::world(), points)
    }

    #[test]
    fn both_representations_cover_the_unseen_sides_of_a_box_on_the_table() {
        let cloud = box_cloud([0.1, 0.0, 0.04], [0.03, 0.05, 0.04], 12);
        for representation in [Representation::HeightColumns, Representation::ConvexHull] {
            let s = ObstacleSettings {
                representation,
                ..ObstacleSettings::default()
            };
            let o = Obstacle::from_cloud("box", &cloud, &s).expect("valid cloud");
            // Unseen back, right and bottom faces, and the inside.
            for p in [[0.07, 0.0, 0.04], [0.1, -0.05, 0.04], [0.1, 0.0, 0.0], [0.1, 0.0, 0.04]] {
                let p = Point3::new(p[0], p[1], p[2]);
                assert!(o.contains_point(&p), "{representation:?} misses {p:?}");
            }
            // The margin: 5 mm off the top is inside, 2 cm off is not.
            assert!(o.contains_point(&Point3::new(0.1, 0.0, 0.085)));
            assert!(!o.contains_point(&Point3::new(0.1, 0.0, 0.1)), "{representation:?}");
            assert!(!o.contains_point(&Point3::new(0.1, 0.08, 0.04)), "{representation:?}");
        }
    }

    #[test]
    fn height_map_keeps_a_cup_open_where_the_hull_fills_it() {
        // A cup: a ring of wall points (r = 4 cm, 10 cm high) and a bottom disc at z = 0.01.
        let mut points = Vec::new();
        for k in 0..72 {
            let a = k as f32 * std::f32::consts::TAU / 72.0;
            for h in 0..20 {
                points.push(Point3::new(0.04 * a.cos(), 0.04 * a.sin(), 0.005 * h as f32));
            }
            for r in 0..6 {
                let r = 0.005 * r as f32;
                points.push(Point3::new(r * a.cos(), r * a.sin(), 0.01));
            }
        }
        let cloud = PointCloud::new(Frame::world(), points);
        let inside = Point3::new(0.0, 0.0, 0.06);
        let columns = ObstacleSettings {
            representation: Representation::HeightColumns,
            ..ObstacleSettings::default()
        };
        let columns = Obstacle::from_cloud("cup", &cloud, &columns).expect("valid");
        assert!(!columns.contains_point(&inside));
        assert!(columns.contains_point(&Point3::new(0.04, 0.0, 0.06)));
        assert!(columns.part_count() > 1);
        let hull = ObstacleSettings {
            representation: Representation::ConvexHull,
            ..ObstacleSettings::default()
        };
        let hull = Obstacle::from_cloud("cup", &cloud, &hull).expect("valid");
        assert!(hull.contains_point(&inside));
        assert_eq!(hull.part_count(), 1);
    }

    #[test]
    fn bad_clouds_and_settings_are_named_errors() {
        let s = ObstacleSettings::default();
        let mut cloud = box_cloud([0.0, 0.0, 0.02], [0.02; 3], 4);
        let few = PointCloud::new(Frame::world(), cloud.points[..3].to_vec());
        let err = Obstacle::from_cloud("mug", &few, &s).unwrap_err();
        assert_eq!(
            err.to_string(),
            "obstacle `mug`: cloud has 3 points, expected at least 10"
        );
        cloud.points[5].y = f32::NAN;
        let err = Obstacle::from_cloud("mug", &cloud, &s).unwrap_err();
        assert!(matches!(err, ObstacleError::NotFinite { index: 5, .. }), "{err}");
        let camera = PointCloud::new(Frame::named("camera"), vec![Point3::origin(); 20]);
        let err = Obstacle::from_cloud("mug", &camera, &s).unwrap_err();
        assert!(
            err.to_string().contains("frame `camera`, expected frame `world`"),
            "{err}"
        );
        let err = HeldObject::from_cloud("mug", &camera, Pose::identity(), &s).unwrap_err();
        assert!(err.to_string().contains("expected frame `object`"), "{err}");
        let bad = ObstacleSettings { margin: -0.01, ..s };
        let ok = box_cloud([0.0, 0.0, 0.02], [0.02; 3], 4);
        let err = Obstacle::from_cloud("mug", &ok, &bad).unwrap_err();
        assert!(
            err.to_string().contains("margin = -0.01, expected 0 <= value <= 0.1 m"),
            "{err}"
        );
    }

    #[test]
    fn flat_clouds_without_floor_still_give_a_volume() {
        let pts = (0..50)
            .map(|k| Point3::new(0.001 * k as f32, 0.002 * (k % 7) as f32, 0.0))
            .collect();
        let cloud = PointCloud::new(Frame::named(OBJECT_FRAME), pts);
        for representation in [Representation::HeightColumns, Representation::ConvexHull] {
            let s = ObstacleSettings {
                representation,
                ..ObstacleSettings::default()
            };
            let held = HeldObject::from_cloud("card", &cloud, Pose::identity(), &s).expect("valid");
            assert!(
                held.volume().contains_point(&Point3::new(0.02, 0.005, 0.005)),
                "{representation:?}"
            );
            assert!(!held.volume().contains_point(&Point3::new(0.02, 0.005, 0.02)));
            let (lo, hi) = held.volume().bounds();
            assert!(lo.z < -0.009 && hi.z > 0.009);
        }
    }
}
