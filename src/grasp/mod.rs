//! Analytic two-finger grasp synthesis on partial point clouds: antipodal contact pairs inside a
//! friction cone, the paper's 36 approach directions about each contact line, and the checks that
//! make a grasp executable (gripper collision, IK reachability of pre-grasp and grasp).
//!
//! **Owns:** the [`Grasp`] type (the paper's `(p, q, d)` in the object frame), its TCP pose, the
//! synthesis settings ([`GraspSettings`]), the pair search and its quality ranking
//! ([`antipodal`]), the footprint pinches of objects lying low on the table ([`edge`]), and the validity check of a grasp at an object pose ([`validity`]).
//! **Must not touch:** ground-truth meshes (it sees clouds only), physics, the robot's models
//! (it calls `robot::model`, `robot::ik` and `robot::collision`, never copies them), files.
//!
//! **Main types:** [`Grasp`], [`GraspSettings`], [`GraspError`], [`antipodal::ContactPair`],
//! [`validity::GraspContext`], [`validity::GraspRejection`], [`validity::ReachedGrasp`]; entry
//! points [`validity::synthesize`], [`validity::is_valid`], [`validity::check_grasp`],
//! [`antipodal::contact_pairs`].
//!
//! Frames: a grasp lives in the object frame (`_in_object`); the TCP frame follows the robot
//! contract (origin midway between the pads, z = approach, y = closing axis from `p` to `q`,
//! x = y × z). Quality and the order of approach directions are documented in `docs/grasp.md`.

pub mod antipodal;
pub mod edge;
pub mod validity;

use crate::geometry::Pose;
use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

pub use antipodal::{ContactPair, approach_directions, contact_pairs};
pub use validity::{
    GraspContext, GraspRejection, ReachedGrasp, Stage, Synthesis, TurnGrasps, check_grasp, is_valid, object_grasps,
    synthesize,
};

/// A two-finger grasp in the object frame: the two contact points `p` and `q` (m) and the unit
/// approach direction `approach` of the hand (perpendicular to `q − p`), the paper's
/// `(p, q, d)`, with the quality it was ranked by (higher is better, in [0, 1]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Grasp {
    /// First contact, object frame, m (the finger on the −y side of the TCP).
    pub p: Point3<f64>,
    /// Second contact, object frame, m (the finger on the +y side of the TCP).
    pub q: Point3<f64>,
    /// Unit approach direction of the hand, object frame, perpendicular to `q − p`.
    pub approach: Vector3<f64>,
    /// How far the TCP sits behind the contacts' midpoint along −approach, m (0: the pads are
    /// centred on the contacts; up to the pad depth minus a margin: the contacts lie nearer the
    /// pad tips, which lets the hand grasp objects low on the table).
    #[serde(default)]
    pub depth: f64,
    /// The ranking quality in [0, 1] (see `docs/grasp.md`).
    pub quality: f64,
}

impl Grasp {
    /// Distance between the contacts, m.
    pub fn width(&self) -> f64 {
        (self.q - self.p).norm()
    }

    /// The midpoint of the contacts, object frame, m (the TCP's origin).
    pub fn center(&self) -> Point3<f64> {
        nalgebra::center(&self.p, &self.q)
    }

    /// The TCP pose in the object frame: origin at `(p + q) / 2 − depth · z`, y along `q − p`,
    /// z along `approach` (re-orthogonalised against y), x = y × z. Degenerate grasps (coincident
    /// contacts, approach parallel to the contact line, non-finite values) give `None`.
    pub fn tcp_in_object(&self) -> Option<Pose> {
        let y = (self.q - self.p).try_normalize(1e-9)?;
        let z = (self.approach - y * self.approach.dot(&y)).try_normalize(1e-9)?;
        let x = y.cross(&z);
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        let c = self.center() - z * self.depth;
        if !c.coords.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(Pose::from_parts(
            Translation3::from(c.coords),
            UnitQuaternion::from_rotation_matrix(&r),
        ))
    }

    /// The TCP pose in the world for the object at `object_in_world`
    /// (`object_in_world * tcp_in_object`); `None` for a degenerate grasp.
    pub fn tcp_in_world(&self, object_in_world: &Pose) -> Option<Pose> {
        self.tcp_in_object()
            .map(|tcp_in_object| object_in_world * tcp_in_object)
    }

    /// The same grasp expressed in another frame: `object_in_frame` maps object coordinates into
    /// that frame (quality unchanged).
    pub fn transformed(&self, object_in_frame: &Pose) -> Grasp {
        Grasp {
            p: object_in_frame * self.p,
            q: object_in_frame * self.q,
            approach: object_in_frame.rotation * self.approach,
            depth: self.depth,
            quality: self.quality,
        }
    }
}

/// Parameters of grasp synthesis. Every length in metres, angles in radians.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraspSettings {
    /// Coulomb friction coefficient μ assumed between pad and object; both contact normals must
    /// lie within `atan(μ)` of the contact line. Default 0.4 (a conservative value for rubber
    /// pads on steel or ceramic, below the physics judge's 0.7); valid (0, 2].
    pub friction: f64,
    /// Neighbours used to estimate each normal (PCA). Default 12; valid 3..=64.
    pub normal_neighbours: usize,
    /// Edge of the voxels the cloud is first averaged over, m (0: none). Default 0.003; valid
    /// [0, 0.02].
    pub voxel: f64,
    /// Largest number of cloud points kept after the voxel filter (farthest-point sampled);
    /// contact partners are searched among them. Default 4096; valid ≥ 16.
    pub max_points: usize,
    /// Largest number of anchor points (farthest-point sampled among the kept points) whose best
    /// partner is searched. Default 1024; valid ≥ 1.
    pub anchors: usize,
    /// Approach directions tried per contact pair, evenly spaced about the contact line (the
    /// paper's 36). Default 36; valid 1..=360.
    pub approaches: usize,
    /// Free space left on each side of the contacts when the hand comes in: the pre-grasp
    /// opening is `width + 2 · clearance` (must fit the stroke). Default 0.008 m; valid [0, 0.03].
    pub clearance: f64,
    /// Smallest contact distance accepted, m (closer pairs are noise on one surface).
    /// Default 0.003; valid > 0.
    pub min_width: f64,
    /// Distance of the pre-grasp pose behind the grasp along −approach, m. Default 0.08; valid
    /// [0, 0.5].
    pub pregrasp_distance: f64,
    /// Radius within which cloud points count as support of a contact, m (see quality).
    /// Default 0.005; valid (0, 0.05].
    pub support_radius: f64,
    /// Most contact pairs checked for collision and reachability (best quality first).
    /// Default 4000; valid ≥ 1.
    pub max_pairs: usize,
    /// Most valid approach directions kept per contact pair (best first). Default 2; valid ≥ 1.
    pub grasps_per_pair: usize,
    /// Least distance between the contacts and the pad tips when the hand holds an object nearer
    /// its tips ([`Grasp::depth`] > 0), m. Default 0.005; valid [0, 0.1].
    pub pad_tip_margin: f64,
    /// Also search footprint pinches of objects lying low on the table ([`edge::edge_pairs`]):
    /// the pads come down beside the outline of the top face, tips at the scene's fingertip
    /// limit. Default true.
    pub edge_pairs: bool,
    /// Highest anchor above the fingertip limit a footprint pinch is searched from, m.
    /// Default 0.04; valid [0, 0.2].
    pub edge_max_height: f64,
}

impl Default for GraspSettings {
    fn default() -> Self {
        GraspSettings {
            friction: 0.4,
            normal_neighbours: 12,
            voxel: 0.003,
            max_points: 4096,
            anchors: 1024,
            approaches: 36,
            clearance: 0.008,
            min_width: 0.003,
            pregrasp_distance: 0.08,
            support_radius: 0.005,
            max_pairs: 4000,
            grasps_per_pair: 2,
            pad_tip_margin: 0.005,
            edge_pairs: true,
            edge_max_height: 0.04,
        }
    }
}

impl GraspSettings {
    /// Checks every field against its documented range; lists every bad field.
    pub fn validate(&self) -> Result<(), GraspError> {
        let mut bad = Vec::new();
        let mut check = |field: &'static str, value: f64, ok: bool, expected: &'static str| {
            if !ok {
                bad.push(BadSetting { field, value, expected });
            }
        };
        let f = self.friction;
        check("friction", f, f.is_finite() && f > 0.0 && f <= 2.0, "0 < value <= 2");
        let k = self.normal_neighbours;
        check("normal_neighbours", k as f64, (3..=64).contains(&k), "3..=64");
        let v = self.voxel;
        check("voxel", v, (0.0..=0.02).contains(&v), "0 <= value <= 0.02 m");
        check("max_points", self.max_points as f64, self.max_points >= 16, ">= 16");
        check("anchors", self.anchors as f64, self.anchors >= 1, ">= 1");
        let a = self.approaches;
        check("approaches", a as f64, (1..=360).contains(&a), "1..=360");
        let c = self.clearance;
        check("clearance", c, (0.0..=0.03).contains(&c), "0 <= value <= 0.03 m");
        let w = self.min_width;
        check("min_width", w, w.is_finite() && w > 0.0, "a finite value > 0 m");
        let d = self.pregrasp_distance;
        check("pregrasp_distance", d, (0.0..=0.5).contains(&d), "0 <= value <= 0.5 m");
        let r = self.support_radius;
        check("support_radius", r, r > 0.0 && r <= 0.05, "0 < value <= 0.05 m");
        check("max_pairs", self.max_pairs as f64, self.max_pairs >= 1, ">= 1");
        check(
            "grasps_per_pair",
            self.grasps_per_pair as f64,
            self.grasps_per_pair >= 1,
            ">= 1",
        );
        let t = self.pad_tip_margin;
        check("pad_tip_margin", t, (0.0..=0.1).contains(&t), "0 <= value <= 0.1 m");
        let e = self.edge_max_height;
        check("edge_max_height", e, (0.0..=0.2).contains(&e), "0 <= value <= 0.2 m");
        if bad.is_empty() {
            Ok(())
        } else {
            Err(GraspError::BadSettings { fields: bad })
        }
    }

    /// Half-angle of the friction cone, `atan(μ)`, rad.
    pub fn cone_half_angle(&self) -> f64 {
        self.friction.atan()
    }
}

/// One out-of-range field of [`GraspSettings`].
#[derive(Clone, Debug, PartialEq)]
pub struct BadSetting {
    /// The field's name.
    pub field: &'static str,
    /// The value found (counts as f64).
    pub value: f64,
    /// The accepted range.
    pub expected: &'static str,
}

impl std::fmt::Display for BadSetting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} = {}, expected {}", self.field, self.value, self.expected)
    }
}

/// Smallest number of cloud points grasp synthesis accepts.
pub const MIN_CLOUD_POINTS: usize = 16;

/// Errors of grasp synthesis (bad input; a grasp that cannot be executed is a
/// [`GraspRejection`], not an error).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GraspError {
    /// Settings out of range; every bad field is listed.
    #[error("grasp settings: {}", fields.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    BadSettings {
        /// The bad fields.
        fields: Vec<BadSetting>,
    },
    /// The object cloud has too few points.
    #[error("object cloud has {points} points, expected at least {expected}")]
    TooFewPoints {
        /// Points found.
        points: usize,
        /// The minimum.
        expected: usize,
    },
    /// A cloud point is NaN or infinite.
    #[error("object cloud point {index} is {value:?}, expected finite coordinates")]
    NonFinitePoint {
        /// Index of the point.
        index: usize,
        /// The point as found.
        value: [f32; 3],
    },
    /// A pose is NaN or infinite.
    #[error("{what} is not a finite pose")]
    NonFinitePose {
        /// Which pose (`object_in_world`).
        what: &'static str,
    },
    /// The cloud is in another frame than the function expects.
    #[error(transparent)]
    Frame(#[from] crate::geometry::GeometryError),
}

/// Whether every entry of a pose is finite.
pub fn is_finite_pose(pose: &Pose) -> bool {
    pose.translation.vector.iter().all(|v| v.is_finite()) && pose.rotation.coords.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grasp() -> Grasp {
        Grasp {
            p: Point3::new(0.0, -0.02, 0.05),
            q: Point3::new(0.0, 0.02, 0.05),
            approach: Vector3::new(0.0, 0.0, -1.0),
            depth: 0.0,
            quality: 0.5,
        }
    }

    #[test]
    fn tcp_frame_follows_the_contract() {
        let g = grasp();
        assert!((g.width() - 0.04).abs() < 1e-12);
        let tcp = g.tcp_in_object().unwrap();
        assert!((tcp.translation.vector - Vector3::new(0.0, 0.0, 0.05)).norm() < 1e-12);
        assert!((tcp.rotation * Vector3::y() - Vector3::y()).norm() < 1e-12);
        assert!((tcp.rotation * Vector3::z() + Vector3::z()).norm() < 1e-12);
        // The pad contacts sit at ∓width/2 along the TCP's y.
        let p_in_tcp = tcp.inverse() * g.p;
        assert!((p_in_tcp.coords - Vector3::new(0.0, -0.02, 0.0)).norm() < 1e-12);
        // A grasp held nearer the pad tips: the TCP moves back along −approach.
        let deep = Grasp { depth: 0.01, ..g };
        let p_in_tcp = deep.tcp_in_object().unwrap().inverse() * g.p;
        assert!((p_in_tcp.coords - Vector3::new(0.0, -0.02, 0.01)).norm() < 1e-12);
    }

    #[test]
    fn the_same_grasp_follows_its_object() {
        let g = grasp();
        let object_in_world = Pose::new(Vector3::new(0.3, -0.1, 0.02), Vector3::new(0.2, -0.4, 1.3));
        let tcp_in_world = g.tcp_in_world(&object_in_world).unwrap();
        let moved = g.transformed(&object_in_world);
        let direct = moved.tcp_in_object().unwrap();
        assert!((tcp_in_world.translation.vector - direct.translation.vector).norm() < 1e-12);
        assert!(tcp_in_world.rotation.angle_to(&direct.rotation) < 1e-9);
    }

    #[test]
    fn degenerate_grasps_have_no_pose() {
        let mut g = grasp();
        g.approach = Vector3::y();
        assert!(g.tcp_in_object().is_none());
        let mut g = grasp();
        g.q = g.p;
        assert!(g.tcp_in_object().is_none());
        let mut g = grasp();
        g.p.x = f64::NAN;
        assert!(g.tcp_in_object().is_none());
    }

    #[test]
    fn bad_settings_are_all_named() {
        let s = GraspSettings {
            friction: -1.0,
            approaches: 0,
            ..GraspSettings::default()
        };
        let err = s.validate().unwrap_err().to_string();
        assert!(err.contains("friction = -1") && err.contains("approaches = 0"), "{err}");
        assert!(GraspSettings::default().validate().is_ok());
    }
}
