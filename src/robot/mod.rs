//! The UR5 arm as the planner and the executor need it: its kinematic model, closed-form inverse
//! kinematics, the Robotiq 2F-85 gripper, the collision model of arm, gripper and held object
//! against obstacles known only as partial clouds, and collision-free timed motions.
//!
//! **Owns:** joint vectors and their limits, the DH model and forward kinematics, inverse
//! kinematics and solution choice, `config/ur5.urdf` and `config/gripper.toml` (embedded as
//! defaults), obstacle models built from clouds, collision queries, waypoints, joint-space paths
//! and their time parameterization.
//!
//! **Must not touch:** ground-truth meshes of scene objects (obstacles come from clouds), physics,
//! learned models, hardware and its protocols.
//!
//! **Main types:** [`Joints`], [`kinematics::Ur5Kinematics`], [`kinematics::DhParameters`],
//! [`model::RobotModel`], [`model::JointLimits`], [`model::LinkGeometry`], [`ik::IkSolutions`], [`ik::IkBranch`],
//! [`gripper::Gripper`], [`obstacles::Obstacle`], [`obstacles::CollisionScene`], [`obstacles::HeldObject`],
//! [`collision::CollisionModel`].
//!
//! Frames: the robot's `base` frame is the UR base frame (z up, along joint 1); `flange` is the
//! tool flange (tool0: z out of the flange). The world frame of scenes is the table frame (table
//! top at z = 0); where the base sits in it is the robot's mount, `base_in_world`.

pub mod collision;
pub mod gripper;
pub mod ik;
pub mod kinematics;
pub mod model;
pub mod motion;
pub mod obstacles;
pub mod path;
pub mod primitive;
pub mod timing;

/// Positions of the six UR5 joints in radians: base, shoulder, elbow, wrist 1, wrist 2, wrist 3.
pub type Joints = [f64; 6];

/// Number of arm joints.
pub const JOINTS: usize = 6;
