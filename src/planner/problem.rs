//! What the planner is asked: the observed objects, the task, and the arrangements it searches.
//!
//! **Owns:** [`Observation`], [`ObservedObject`], [`Task`], [`Start`], [`Arrangement`],
//! [`Problem`] and the validation of a task against an observation. **Must not touch:** meshes,
//! physics, the search.
//!
//! Frames: every cloud of an [`Observation`] is in the world frame (the table frame). Each
//! object has its own frame, placed in the world by its `pose_estimate` at the time of the
//! observation; grasps (the task's and the planner's) live in the object frames, so one grasp
//! serves every pose of its object. An [`Arrangement`] gives each object's pose
//! (`object_in_world`), index-aligned with [`Problem::objects`].

use super::PlanError;
use crate::geometry::{Frame, PointCloud, Pose};
use crate::grasp::Grasp;

/// Fewest cloud points an object needs to be planned with.
pub const MIN_OBJECT_POINTS: usize = 16;

/// One segmented object as perception hands it over.
#[derive(Clone, Debug)]
pub struct ObservedObject {
    /// Its id (scene object id, e.g. `spoon`).
    pub id: String,
    /// Its partial cloud, world frame.
    pub cloud: PointCloud,
    /// The pose of its frame in the world when it was observed.
    pub pose_estimate: Pose,
}

/// The table and the objects on it (and in the hand), world frame.
#[derive(Clone, Debug)]
pub struct Observation {
    /// Height of the table top, m.
    pub table_height: f64,
    /// The objects, in a fixed order (the planner's object indices).
    pub objects: Vec<ObservedObject>,
}

/// Where the target object is when the task starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    /// Held in the gripper with this grasp (object frame): Figure 1 of the paper. Its observed
    /// pose is where the hand holds it.
    InHand {
        /// The grasp it is held with.
        grasp: Grasp,
    },
    /// Resting in the scene at its observed pose.
    Resting,
}

/// What the operator asks: hold `target` with `target_grasp`.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    /// The id of the target object.
    pub target: String,
    /// The desired grasp, in the target's frame.
    pub target_grasp: Grasp,
    /// Where the target starts.
    pub start: Start,
}

/// The pose of every object: a node of the regrasp graph.
#[derive(Clone, Debug, PartialEq)]
pub struct Arrangement {
    /// `object_in_world` per object, index-aligned with [`Problem::objects`].
    pub poses: Vec<Pose>,
}

impl Arrangement {
    /// This arrangement with object `k` moved to `pose`.
    pub fn with(&self, k: usize, pose: Pose) -> Arrangement {
        let mut poses = self.poses.clone();
        poses[k] = pose;
        Arrangement { poses }
    }
}

/// One object as the planner knows it: its cloud in its own frame.
#[derive(Clone, Debug)]
pub struct PlannedObject {
    /// Its id.
    pub id: String,
    /// Its partial cloud in its own frame (`Frame::named("object")`).
    pub cloud_in_object: PointCloud,
}

impl PlannedObject {
    /// Its cloud in the world with the object at `object_in_world`.
    pub fn cloud_at(&self, object_in_world: &Pose) -> PointCloud {
        self.cloud_in_object.transformed(object_in_world, Frame::world())
    }
}

/// A validated planning problem.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The objects, in observation order.
    pub objects: Vec<PlannedObject>,
    /// Index of the target object.
    pub target: usize,
    /// The desired grasp of the target (its frame).
    pub target_grasp: Grasp,
    /// Where the target starts.
    pub start: Start,
    /// The start arrangement (the observed poses).
    pub initial: Arrangement,
    /// Height of the table top, m.
    pub table_height: f64,
}

impl Problem {
    /// Checks `task` against `observation`: the target must be one of the observed objects,
    /// every object needs [`MIN_OBJECT_POINTS`] finite world-frame points and a finite pose, the
    /// grasps must be finite and no wider than `max_width` (the gripper's stroke less its
    /// clearance), and ids must be unique.
    pub fn new(observation: &Observation, task: &Task, max_width: f64) -> Result<Problem, PlanError> {
        if observation.objects.is_empty() {
            return Err(PlanError::EmptyObservation);
        }
        if !observation.table_height.is_finite() {
            return Err(PlanError::BadObservation {
                object: "table".into(),
                reason: format!("table height {} is not finite", observation.table_height),
            });
        }
        let mut objects = Vec::with_capacity(observation.objects.len());
        let mut poses = Vec::with_capacity(observation.objects.len());
        for (k, o) in observation.objects.iter().enumerate() {
            let bad = |reason: String| PlanError::BadObservation {
                object: o.id.clone(),
                reason,
            };
            if observation.objects[..k].iter().any(|p| p.id == o.id) {
                return Err(bad("the id appears twice".into()));
            }
            if o.cloud.frame != Frame::world() {
                return Err(bad(format!(
                    "its cloud is in frame `{}`, expected world",
                    o.cloud.frame
                )));
            }
            if o.cloud.len() < MIN_OBJECT_POINTS {
                return Err(bad(format!(
                    "its cloud has {} points, expected at least {MIN_OBJECT_POINTS}",
                    o.cloud.len()
                )));
            }
            if let Some(i) = o
                .cloud
                .points
                .iter()
                .position(|p| !p.coords.iter().all(|v| v.is_finite()))
            {
                return Err(bad(format!("cloud point {i} is not finite")));
            }
            if !crate::grasp::is_finite_pose(&o.pose_estimate) {
                return Err(bad("its pose estimate is not finite".into()));
            }
            objects.push(PlannedObject {
                id: o.id.clone(),
                cloud_in_object: o.cloud.transformed(
                    &o.pose_estimate.inverse(),
                    Frame::named(crate::robot::obstacles::OBJECT_FRAME),
                ),
            });
            poses.push(o.pose_estimate);
        }
        let target = objects
            .iter()
            .position(|o| o.id == task.target)
            .ok_or_else(|| PlanError::UnknownObject {
                id: task.target.clone(),
                known: objects.iter().map(|o| o.id.clone()).collect(),
            })?;
        let check = |what: &'static str, g: &Grasp| -> Result<(), PlanError> {
            let finite =
                g.p.coords
                    .iter()
                    .chain(g.q.coords.iter())
                    .chain(g.approach.iter())
                    .all(|v| v.is_finite())
                    && g.depth.is_finite();
            if !finite || g.tcp_in_object().is_none() {
                return Err(PlanError::BadGrasp {
                    what,
                    reason: "not finite, coincident contacts or an approach along the contact line".into(),
                });
            }
            if g.width() > max_width {
                return Err(PlanError::BadGrasp {
                    what,
                    reason: format!(
                        "its width {:.4} m exceeds the gripper's {:.4} m (stroke less clearance)",
                        g.width(),
                        max_width
                    ),
                });
            }
            Ok(())
        };
        check("target grasp", &task.target_grasp)?;
        if let Start::InHand { grasp } = &task.start {
            check("start grasp", grasp)?;
        }
        Ok(Problem {
            objects,
            target,
            target_grasp: task.target_grasp,
            start: task.start,
            initial: Arrangement { poses },
            table_height: observation.table_height,
        })
    }

    /// Index of the object with this id.
    pub fn index_of(&self, id: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.id == id)
    }
}
