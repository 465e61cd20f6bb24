//! The plan handed to execution and to verification: the pick-and-place steps with their arm
//! configurations, the arrangement after each, and the final target grasp.
//!
//! **Owns:** [`Plan`], [`PickPlace`], their JSON form and [`plan`] (problem → plan).
//! **Must not touch:** the search internals, physics.

use super::PlanError;
use super::graph::{Planner, Support};
use super::search::{NoPlan, SearchKind, SearchStats, search};
use crate::geometry::{Pose, pose_to_row_major};
use crate::grasp::Grasp;
use crate::robot::Joints;

/// One step: pick `object` with `grasp` where it is (`from`) and place it at `to` on `support`.
#[derive(Clone, Debug, PartialEq)]
pub struct PickPlace {
    /// The moved object's id.
    pub object: String,
    /// The grasp, in the object's frame.
    pub grasp: Grasp,
    /// Its pose before the step, world frame.
    pub from: Pose,
    /// Its pose after the step, world frame.
    pub to: Pose,
    /// What it is placed on: `table` or an object id.
    pub support: String,
    /// Whether it is left leaning on `support`, its lower end on the table
    /// ([`crate::placement::lean`]).
    pub leaning: bool,
    /// The placement's stability score.
    pub score: f64,
    /// Arm configuration at the pick (`None`: the object starts in the hand), rad.
    pub pick_joints: Option<Joints>,
    /// Arm configuration at the pre-grasp of the pick, rad.
    pub pick_pregrasp_joints: Option<Joints>,
    /// Arm configuration at the place, rad.
    pub place_joints: Joints,
    /// Arm configuration above the place (the pre-grasp distance back), rad.
    pub place_pregrasp_joints: Joints,
    /// Every object's pose after the step, in observation order.
    pub arrangement: Vec<Pose>,
}

/// A regrasp plan.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The search that found it.
    pub search: SearchKind,
    /// The steps, in order.
    pub steps: Vec<PickPlace>,
    /// The target object's id.
    pub target: String,
    /// The target grasp (object frame), valid at the last arrangement.
    pub target_grasp: Grasp,
    /// Arm configuration at the final grasp, rad.
    pub final_joints: Joints,
    /// Arm configuration at its pre-grasp, rad.
    pub final_pregrasp_joints: Joints,
    /// Summed joint-space distance of the arm over the plan, rad.
    pub motion_cost: f64,
}

impl Plan {
    /// The plan as JSON: poses as row-major 4×4, joints in rad.
    pub fn to_json(&self, stats: &SearchStats) -> serde_json::Value {
        let pose = |p: &Pose| serde_json::json!(pose_to_row_major(p));
        let steps: Vec<_> = self
            .steps
            .iter()
            .map(|s| {
                serde_json::json!({
                    "object": s.object,
                    "grasp": s.grasp,
                    "from": pose(&s.from),
                    "to": pose(&s.to),
                    "support": s.support,
                    "leaning": s.leaning,
                    "score": s.score,
                    "pick_pregrasp_joints": s.pick_pregrasp_joints,
                    "pick_joints": s.pick_joints,
                    "place_pregrasp_joints": s.place_pregrasp_joints,
                    "place_joints": s.place_joints,
                    "arrangement": s.arrangement.iter().map(pose).collect::<Vec<_>>(),
                })
            })
            .collect();
        serde_json::json!({
            "search": self.search,
            "target": self.target,
            "steps": steps,
            "target_grasp": self.target_grasp,
            "final_pregrasp_joints": self.final_pregrasp_joints,
            "final_joints": self.final_joints,
            "motion_cost_rad": self.motion_cost,
            "stats": stats,
        })
    }
}

/// Plans with `planner` using `kind`: the plan or why there is none, and the search's record.
pub fn plan(planner: &Planner<'_>, kind: SearchKind) -> Result<(Result<Plan, NoPlan>, SearchStats), PlanError> {
    let (found, stats) = search(planner, kind)?;
    let found = match found {
        Ok(f) => f,
        Err(no) => return Ok((Err(no), stats)),
    };
    let problem = &planner.problem;
    let mut poses: Vec<Pose> = problem.initial.poses.clone();
    let mut steps = Vec::with_capacity(found.edges.len());
    for (edge, node) in found.edges.iter().zip(&found.nodes) {
        let k = edge.object;
        let from = poses[k];
        let to = planner.pose(k, edge.to);
        poses = node
            .poses
            .iter()
            .enumerate()
            .map(|(j, &id)| planner.pose(j, id))
            .collect();
        steps.push(PickPlace {
            object: problem.objects[k].id.clone(),
            grasp: edge.grasp,
            from,
            to,
            support: match edge.support {
                Support::Object(j) => problem.objects[j].id.clone(),
                _ => "table".to_string(),
            },
            leaning: planner.is_lean(k, edge.to),
            score: edge.score,
            pick_joints: edge.pick.map(|p| p.grasp_joints),
            pick_pregrasp_joints: edge.pick.map(|p| p.pregrasp_joints),
            place_joints: edge.place.grasp_joints,
            place_pregrasp_joints: edge.place.pregrasp_joints,
            arrangement: poses.clone(),
        });
    }
    let plan = Plan {
        search: kind,
        steps,
        target: problem.objects[problem.target].id.clone(),
        target_grasp: problem.target_grasp,
        final_joints: found.target.grasp_joints,
        final_pregrasp_joints: found.target.pregrasp_joints,
        motion_cost: found.motion_cost,
    };
    Ok((Ok(plan), stats))
}
