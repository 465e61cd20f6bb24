//! The UR5 as a robot model: its kinematics, joint limits and per-link collision primitives, read
//! from a URDF and checked against the DH model.
//!
//! **Owns:** [`RobotModel`], [`JointLimits`], [`LinkGeometry`], the embedded `config/ur5.urdf`,
//! the default mount [`default_base_in_world`], URDF validation ([`ModelError`]) and joint-limit
//! checks ([`LimitError`]).
//! **Must not touch:** inverse kinematics (see `ik`), collision queries (see `collision`), the
//! gripper, scenes and files other than the URDF it is asked to read.
//!
//! **Main types:** [`RobotModel`], [`JointLimits`], [`LinkGeometry`], [`ModelError`],
//! [`LimitError`].
//!
//! Link poses at run time come from the DH frames of [`Ur5Kinematics`], not from a URDF tree
//! walk: when a URDF is read, every link's pose is written as a fixed offset from one DH frame
//! (`link_in_dh_frame`), found at q = 0 and checked at several other configurations, so a URDF
//! whose chain does not move like the DH model is rejected with the joint named.

use super::kinematics::Ur5Kinematics;
use super::primitive::Primitive;
use super::{JOINTS, Joints};
use crate::geometry::Pose;
use nalgebra::{Translation3, Unit, UnitQuaternion, Vector3};
use std::path::Path;
use std::sync::OnceLock;

/// The embedded UR5 description (`config/ur5.urdf`).
pub const UR5_URDF: &str = include_str!("../../config/ur5.urdf");

/// Where the default robot mount puts the base origin in the world (table) frame, metres: 0.45 m
/// behind the scene origin along −x, on the table top, base axes parallel to the world's.
pub const DEFAULT_BASE_XYZ_IN_WORLD: [f64; 3] = [-0.45, 0.0, 0.0];

/// The default mount `base_in_world`: translation [`DEFAULT_BASE_XYZ_IN_WORLD`], identity rotation
/// (the scenes in `config/scenes` put objects near the origin, 0.45 m in front of the base).
pub fn default_base_in_world() -> Pose {
    let [x, y, z] = DEFAULT_BASE_XYZ_IN_WORLD;
    Pose::translation(x, y, z)
}

/// Largest deviation (metres + radians) a URDF link pose may have from its DH-derived pose at the
/// check configurations before [`ModelError::ChainMismatch`] is raised.
pub const CHAIN_TOLERANCE: f64 = 1e-9;

/// Configurations (radians) at which a URDF chain is compared with the DH model.
const CHECK_CONFIGURATIONS: [Joints; 3] = [
    [0.3, -1.2, 1.1, -0.4, 0.9, 2.0],
    [-2.1, 0.7, -2.5, 1.9, -0.6, -3.0],
    [1.0, 2.0, 3.0, -1.0, -2.0, 5.0],
];

/// Per-joint limits, radians and radians per second, index `i` for joint `i + 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lowest allowed position (rad).
    pub lower: Joints,
    /// Highest allowed position (rad).
    pub upper: Joints,
    /// Largest allowed speed (rad/s, > 0).
    pub max_velocity: Joints,
}

impl JointLimits {
    /// Whether `value` (rad) lies inside joint `joint`'s range (bounds included); false for NaN.
    pub fn contains(&self, joint: usize, value: f64) -> bool {
        joint < JOINTS && value >= self.lower[joint] && value <= self.upper[joint]
    }
}

/// The collision primitives of one link, in the link's URDF frame, and where that frame sits on
/// the DH chain.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkGeometry {
    /// The URDF link name (e.g. `forearm_link`).
    pub name: String,
    /// Each primitive with its pose in the link frame (`shape_in_link`).
    pub shapes: Vec<(Pose, Primitive)>,
    /// Index (0..=6) of the DH frame the link moves with: 0 for links fixed to the base, `i` for
    /// links moved by joint `i` (and those fixed to them), 6 for the flange side.
    pub dh_frame: usize,
    /// The link frame in that DH frame (constant).
    pub link_in_dh_frame: Pose,
}

/// A six-joint UR-type arm: its DH kinematics, joint limits, joint names and collision links.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotModel {
    /// The URDF robot name.
    pub name: String,
    /// The DH forward kinematics the URDF was checked against.
    pub kinematics: Ur5Kinematics,
    /// Joint limits from the URDF.
    pub limits: JointLimits,
    /// The six movable joints' URDF names, base to wrist 3.
    pub joint_names: [String; JOINTS],
    /// Every link of the chain from the root to the tip, in chain order (links without collision
    /// geometry, such as `tool0`, have no shapes).
    pub links: Vec<LinkGeometry>,
}

/// Why a URDF could not be used as the robot model. `path` is the file (or the name given for
/// text read from memory).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The file could not be read.
    #[error("{path}: cannot read file")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The text is not a URDF that urdf-rs can parse.
    #[error("{path}: not a valid URDF document")]
    Parse {
        /// The file.
        path: String,
        /// The parser's error (boxed to keep this error small).
        #[source]
        source: Box<urdf_rs::UrdfError>,
    },
    /// A joint names a link that the file does not declare.
    #[error("{path}: joint `{joint}` names {role} link `{link}`, which is not declared")]
    MissingLink {
        /// The file.
        path: String,
        /// The joint.
        joint: String,
        /// `parent` or `child`.
        role: &'static str,
        /// The missing link.
        link: String,
    },
    /// The links do not form one serial chain.
    #[error("{path}: link `{link}`: {defect}, expected one serial chain from a single root link")]
    NotAChain {
        /// The file.
        path: String,
        /// The offending link (empty when no root exists).
        link: String,
        /// What breaks the chain.
        defect: ChainDefect,
    },
    /// The chain has the wrong number of movable joints.
    #[error("{path}: the chain has {found} movable joints, expected {expected}")]
    JointCount {
        /// The file.
        path: String,
        /// Movable joints found on the chain.
        found: usize,
        /// Movable joints required.
        expected: usize,
    },
    /// A joint has a type the model does not support.
    #[error("{path}: joint `{joint}` has type {found}, expected revolute or fixed")]
    JointType {
        /// The file.
        path: String,
        /// The joint.
        joint: String,
        /// Its type as parsed (e.g. `Prismatic`).
        found: String,
    },
    /// A number is NaN or infinite.
    #[error("{path}: {element}: {field} = {value}, expected a finite number")]
    NotFinite {
        /// The file.
        path: String,
        /// The joint or link holding it.
        element: String,
        /// The field (e.g. `origin xyz`, `limit lower`).
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// A joint limit is out of its valid range.
    #[error("{path}: joint `{joint}`: {field} = {value}, expected {expected}")]
    BadLimit {
        /// The file.
        path: String,
        /// The joint.
        joint: String,
        /// `limit lower`, `limit upper` or `limit velocity`.
        field: &'static str,
        /// The value found.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A revolute joint's axis is zero.
    #[error("{path}: joint `{joint}`: axis is {axis:?}, expected a non-zero vector")]
    ZeroAxis {
        /// The file.
        path: String,
        /// The joint.
        joint: String,
        /// The axis found.
        axis: [f64; 3],
    },
    /// A collision element is a mesh, or has non-positive or non-finite sizes.
    #[error(
        "{path}: link `{link}`: collision {index}: {found}, expected a box, cylinder, capsule or sphere with finite positive sizes"
    )]
    BadGeometry {
        /// The file.
        path: String,
        /// The link.
        link: String,
        /// 0-based index of the `<collision>` element in the link.
        index: usize,
        /// What was found (e.g. `mesh`, `cylinder radius -0.1 length 0.2`).
        found: String,
    },
    /// The chain does not move like the UR5 DH model.
    #[error(
        "{path}: joint `{joint}` (moving link `{link}`): link pose deviates {deviation:.3e} m+rad from the DH model, expected at most {tolerance:e}"
    )]
    ChainMismatch {
        /// The file.
        path: String,
        /// The joint whose child link does not follow the DH chain.
        joint: String,
        /// That link.
        link: String,
        /// Largest deviation found (translation metres + rotation radians).
        deviation: f64,
        /// The tolerance, [`CHAIN_TOLERANCE`].
        tolerance: f64,
    },
}

/// What keeps a URDF's links from being one serial chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ChainDefect {
    /// No link is free of a parent joint (a cycle).
    #[error("no root link")]
    NoRoot,
    /// More than one link has no parent joint.
    #[error("a second root link")]
    SecondRoot,
    /// A link is the child of more than one joint.
    #[error("child of {0} joints")]
    SeveralParents(usize),
    /// A link is the parent of more than one joint (a tree, not a chain).
    #[error("parent of {0} joints")]
    SeveralChildren(usize),
    /// A link is not reachable from the root.
    #[error("not connected to the root")]
    Disconnected,
}

/// A joint vector that breaks the joint limits. `joint` is the 0-based index; messages number
/// joints from 1, as Universal Robots do.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LimitError {
    /// A joint value is NaN or infinite.
    #[error("joint {} ({name}): {value} rad, expected a finite number", joint + 1)]
    NotFinite {
        /// 0-based joint index.
        joint: usize,
        /// The joint's URDF name.
        name: String,
        /// The value found.
        value: f64,
    },
    /// A joint value lies outside its range.
    #[error("joint {} ({name}): {value:.4} rad outside [{lower:.4}, {upper:.4}]", joint + 1)]
    OutOfRange {
        /// 0-based joint index.
        joint: usize,
        /// The joint's URDF name.
        name: String,
        /// The value found (rad).
        value: f64,
        /// Lowest allowed (rad).
        lower: f64,
        /// Highest allowed (rad).
        upper: f64,
    },
}

impl RobotModel {
    /// The UR5 of the embedded `config/ur5.urdf` (parsed once, then cloned). The embedded file is
    /// validated by a unit test, so this cannot fail in a built crate.
    pub fn ur5() -> RobotModel {
        static UR5: OnceLock<RobotModel> = OnceLock::new();
        UR5.get_or_init(|| {
            RobotModel::from_urdf_str(UR5_URDF, "config/ur5.urdf (embedded)")
                .expect("the embedded config/ur5.urdf is valid (tested in robot::model::tests)")
        })
        .clone()
    }

    /// Reads a URDF file; see [`RobotModel::from_urdf_str`].
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<RobotModel, ModelError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: shown.clone(),
            source,
        })?;
        RobotModel::from_urdf_str(&text, &shown)
    }

    /// Builds the model from URDF text (`path_for_errors` names it in errors). The file must hold
    /// one serial chain of revolute and fixed joints with exactly six revolute joints, finite
    /// origins, limits `lower < upper` and `velocity > 0`, collision elements that are boxes,
    /// cylinders, capsules or spheres, and it must move like the UR5 DH model: every link pose
    /// must be a constant offset from one DH frame (checked to [`CHAIN_TOLERANCE`]).
    pub fn from_urdf_str(text: &str, path_for_errors: &str) -> Result<RobotModel, ModelError> {
        let path = path_for_errors.to_string();
        let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Parse {
            path: path.clone(),
            source: Box::new(e),
        })?;
        let chain = ordered_chain(&robot, &path)?;
        let kinematics = Ur5Kinematics::default();

        // Joint data along the chain.
        let mut limits = JointLimits {
            lower: [0.0; JOINTS],
            upper: [0.0; JOINTS],
            max_velocity: [0.0; JOINTS],
        };
        let mut joint_names: [String; JOINTS] = Default::default();
        let mut steps = Vec::with_capacity(chain.joints.len());
        let mut movable = 0usize;
        for &ji in &chain.joints {
            let j = &robot.joints[ji];
            let origin = urdf_origin(&j.origin, &j.name, &path)?;
            let axis = match j.joint_type {
                urdf_rs::JointType::Fixed => None,
                urdf_rs::JointType::Revolute => {
                    let a = *j.axis.xyz;
                    check_finite(&a, &j.name, "axis xyz", &path)?;
                    let v = Vector3::from(a);
                    if v.norm() < 1e-12 {
                        return Err(ModelError::ZeroAxis {
                            path,
                            joint: j.name.clone(),
                            axis: a,
                        });
                    }
                    if movable < JOINTS {
                        let l = &j.limit;
                        for (field, value) in [
                            ("limit lower", l.lower),
                            ("limit upper", l.upper),
                            ("limit velocity", l.velocity),
                        ] {
                            check_finite(&[value], &j.name, field, &path)?;
                        }
                        if l.upper <= l.lower {
                            return Err(ModelError::BadLimit {
                                path,
                                joint: j.name.clone(),
                                field: "limit upper",
                                value: l.upper,
                                expected: "a value above limit lower",
                            });
                        }
                        if l.velocity <= 0.0 {
                            return Err(ModelError::BadLimit {
                                path,
                                joint: j.name.clone(),
                                field: "limit velocity",
                                value: l.velocity,
                                expected: "a speed above 0 rad/s",
                            });
                        }
                        limits.lower[movable] = l.lower;
                        limits.upper[movable] = l.upper;
                        limits.max_velocity[movable] = l.velocity;
                        joint_names[movable] = j.name.clone();
                    }
                    movable += 1;
                    Some(Unit::new_normalize(v))
                }
                ref other => {
                    return Err(ModelError::JointType {
                        path,
                        joint: j.name.clone(),
                        found: format!("{other:?}"),
                    });
                }
            };
            steps.push((origin, axis));
        }
        if movable != JOINTS {
            return Err(ModelError::JointCount {
                path,
                found: movable,
                expected: JOINTS,
            });
        }

        // Each link's pose as a fixed offset from the DH frame of the last movable joint before
        // it, found at q = 0 and checked at the other configurations.
        let urdf_poses = |q: &Joints| -> Vec<Pose> {
            let mut poses = Vec::with_capacity(chain.links.len());
            let mut pose = Pose::identity();
            poses.push(pose);
            let mut m = 0;
            for (origin, axis) in &steps {
                pose *= origin;
                if let Some(axis) = axis {
                    pose *= UnitQuaternion::from_axis_angle(axis, q[m]);
                    m += 1;
                }
                poses.push(pose);
            }
            poses
        };
        let mut dh_frame_of_link = Vec::with_capacity(chain.links.len());
        dh_frame_of_link.push(0usize);
        let mut m = 0;
        for (_, axis) in &steps {
            if axis.is_some() {
                m += 1;
            }
            dh_frame_of_link.push(m);
        }
        let zero = [0.0; JOINTS];
        let frames0 = kinematics.frames_in_base(&zero);
        let offsets: Vec<Pose> = urdf_poses(&zero)
            .iter()
            .zip(&dh_frame_of_link)
            .map(|(p, &f)| frames0[f].inverse() * p)
            .collect();
        for q in &CHECK_CONFIGURATIONS {
            let frames = kinematics.frames_in_base(q);
            for (k, urdf_pose) in urdf_poses(q).iter().enumerate() {
                let dh_pose = frames[dh_frame_of_link[k]] * offsets[k];
                let deviation = pose_deviation(urdf_pose, &dh_pose);
                if deviation.is_nan() || deviation > CHAIN_TOLERANCE {
                    // Link k > 0 is the child of chain joint k − 1 (link 0, the root, always matches).
                    let joint = k
                        .checked_sub(1)
                        .and_then(|i| chain.joints.get(i))
                        .map(|&ji| robot.joints[ji].name.clone())
                        .unwrap_or_default();
                    return Err(ModelError::ChainMismatch {
                        path,
                        joint,
                        link: robot.links[chain.links[k]].name.clone(),
                        deviation,
                        tolerance: CHAIN_TOLERANCE,
                    });
                }
            }
        }

        let mut links = Vec::with_capacity(chain.links.len());
        for (k, &li) in chain.links.iter().enumerate() {
            let link = &robot.links[li];
            let mut shapes = Vec::with_capacity(link.collision.len());
            for (index, c) in link.collision.iter().enumerate() {
                let shape_in_link = urdf_origin(&c.origin, &link.name, &path)?;
                let primitive = primitive_of(&c.geometry).ok_or_else(|| ModelError::BadGeometry {
                    path: path.clone(),
                    link: link.name.clone(),
                    index,
                    found: describe_geometry(&c.geometry),
                })?;
                shapes.push((shape_in_link, primitive));
            }
            links.push(LinkGeometry {
                name: link.name.clone(),
                shapes,
                dh_frame: dh_frame_of_link[k],
                link_in_dh_frame: offsets[k],
            });
        }
        Ok(RobotModel {
            name: robot.name.clone(),
            kinematics,
            limits,
            joint_names,
            links,
        })
    }

    /// The pose of every link frame in the base frame at `q` (radians), in the order of
    /// [`RobotModel::links`]: each is its DH frame times its constant `link_in_dh_frame`.
    pub fn link_poses_in_base(&self, q: &Joints) -> Vec<Pose> {
        let frames = self.kinematics.frames_in_base(q);
        self.links
            .iter()
            .map(|l| frames[l.dh_frame.min(JOINTS)] * l.link_in_dh_frame)
            .collect()
    }

    /// The flange (tool0) pose in the base frame at `q` (radians).
    pub fn flange_in_base(&self, q: &Joints) -> Pose {
        self.kinematics.flange_in_base(q)
    }

    /// Checks that every joint value is finite and inside its limits; the error names the first
    /// joint that is not, its value and its range.
    pub fn check_limits(&self, q: &Joints) -> Result<(), LimitError> {
        for (joint, &value) in q.iter().enumerate() {
            let name = || self.joint_names[joint].clone();
            if !value.is_finite() {
                return Err(LimitError::NotFinite {
                    joint,
                    name: name(),
                    value,
                });
            }
            if !self.limits.contains(joint, value) {
                return Err(LimitError::OutOfRange {
                    joint,
                    name: name(),
                    value,
                    lower: self.limits.lower[joint],
                    upper: self.limits.upper[joint],
                });
            }
        }
        Ok(())
    }
}

/// The chain as indices into the URDF's links (root first) and joints (joint `k` connects link
/// `k` to link `k + 1`).
struct Chain {
    links: Vec<usize>,
    joints: Vec<usize>,
}

fn ordered_chain(robot: &urdf_rs::Robot, path: &str) -> Result<Chain, ModelError> {
    let link_index = |name: &str| robot.links.iter().position(|l| l.name == name);
    let mut parent_of = vec![None::<usize>; robot.links.len()];
    let mut children_of = vec![Vec::<usize>::new(); robot.links.len()];
    for (ji, j) in robot.joints.iter().enumerate() {
        let missing = |role, link: &str| ModelError::MissingLink {
            path: path.to_string(),
            joint: j.name.clone(),
            role,
            link: link.to_string(),
        };
        let p = link_index(&j.parent.link).ok_or_else(|| missing("parent", &j.parent.link))?;
        let c = link_index(&j.child.link).ok_or_else(|| missing("child", &j.child.link))?;
        if parent_of[c].is_some() {
            let n = robot.joints.iter().filter(|k| k.child.link == j.child.link).count();
            return Err(not_a_chain(path, &j.child.link, ChainDefect::SeveralParents(n)));
        }
        parent_of[c] = Some(ji);
        children_of[p].push(ji);
    }
    let mut roots = (0..robot.links.len()).filter(|&l| parent_of[l].is_none());
    let root = roots.next().ok_or_else(|| not_a_chain(path, "", ChainDefect::NoRoot))?;
    if let Some(second) = roots.next() {
        return Err(not_a_chain(path, &robot.links[second].name, ChainDefect::SecondRoot));
    }
    let mut chain = Chain {
        links: vec![root],
        joints: Vec::new(),
    };
    let mut link = root;
    while let Some(&ji) = children_of[link].first() {
        if children_of[link].len() > 1 {
            return Err(not_a_chain(
                path,
                &robot.links[link].name,
                ChainDefect::SeveralChildren(children_of[link].len()),
            ));
        }
        let Some(next) = link_index(&robot.joints[ji].child.link) else {
            break;
        };
        if chain.links.contains(&next) {
            return Err(not_a_chain(path, &robot.links[next].name, ChainDefect::Disconnected));
        }
        chain.joints.push(ji);
        chain.links.push(next);
        link = next;
    }
    if let Some(l) = (0..robot.links.len()).find(|l| !chain.links.contains(l)) {
        return Err(not_a_chain(path, &robot.links[l].name, ChainDefect::Disconnected));
    }
    Ok(chain)
}

fn not_a_chain(path: &str, link: &str, defect: ChainDefect) -> ModelError {
    ModelError::NotAChain {
        path: path.to_string(),
        link: link.to_string(),
        defect,
    }
}

fn check_finite(values: &[f64], element: &str, field: &'static str, path: &str) -> Result<(), ModelError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(&value) => Err(ModelError::NotFinite {
            path: path.to_string(),
            element: element.to_string(),
            field,
            value,
        }),
        None => Ok(()),
    }
}

/// A URDF `<origin>`: translation `xyz`, then rotation `rpy` = Rz(yaw) Ry(pitch) Rx(roll).
fn urdf_origin(origin: &urdf_rs::Pose, element: &str, path: &str) -> Result<Pose, ModelError> {
    check_finite(&*origin.xyz, element, "origin xyz", path)?;
    check_finite(&*origin.rpy, element, "origin rpy", path)?;
    let [x, y, z] = *origin.xyz;
    let [r, p, w] = *origin.rpy;
    Ok(Pose::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, w),
    ))
}

fn primitive_of(g: &urdf_rs::Geometry) -> Option<Primitive> {
    let p = match *g {
        urdf_rs::Geometry::Box { size } => Primitive::Cuboid {
            half_extents: Vector3::from(*size) / 2.0,
        },
        urdf_rs::Geometry::Cylinder { radius, length } => Primitive::Cylinder {
            half_length: length / 2.0,
            radius,
        },
        urdf_rs::Geometry::Capsule { radius, length } => Primitive::Capsule {
            half_length: length / 2.0,
            radius,
        },
        urdf_rs::Geometry::Sphere { radius } => Primitive::Sphere { radius },
        urdf_rs::Geometry::Mesh { .. } => return None,
    };
    p.is_valid().then_some(p)
}

fn describe_geometry(g: &urdf_rs::Geometry) -> String {
    match g {
        urdf_rs::Geometry::Box { size } => format!("box size {:?}", size.0),
        urdf_rs::Geometry::Cylinder { radius, length } => format!("cylinder radius {radius} length {length}"),
        urdf_rs::Geometry::Capsule { radius, length } => format!("capsule radius {radius} length {length}"),
        urdf_rs::Geometry::Sphere { radius } => format!("sphere radius {radius}"),
        urdf_rs::Geometry::Mesh { filename, .. } => format!("mesh `{filename}`"),
    }
}

/// Translation distance (m) plus rotation angle (rad) between two poses.
fn pose_deviation(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm() + a.rotation.angle_to(&b.rotation)
}

#[cfg(test)]
mod tests;
