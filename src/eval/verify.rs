//! Executing a regrasp plan in physics on the true meshes: each placement is released and
//! settles, each pick and the final grasp are closed and lifted, and the grasp reached is
//! compared with the target grasp. The planner saw rendered clouds only; this is where its
//! predictions meet the objects as they are.
//!
//! **Owns:** [`VerifyOptions`], [`verify_plan`], [`execute_with_replanning`], the report types
//! [`Verification`], [`StepOutcome`], [`ClosedLoop`]. **Must not touch:** the planner (it reads
//! a [`Plan`]; planning again is the caller's closure), the judge's and the grasp simulation's
//! internals.
//!
//! The robot executes the plan's joint configurations, so every TCP comes from forward
//! kinematics of the planned joints, applied to the objects where physics left them:
//! - a pick closes the hand at the pick TCP on the object at its true pose (the grasp
//!   simulation of `regrasp eval grasps`: the table and that object); while held, the object
//!   keeps the pose relative to the TCP the pick gave it;
//! - a place lets the object go at the place TCP (`release_height` above the prediction) and the
//!   stability judge drops and settles it on its true support; the settled pose is where it is
//!   from then on;
//! - the final grasp closes at the plan's final TCP. Success: every placement stable, every
//!   pick and the final grasp held, and the final grasp within `grasp_tolerance` of the target
//!   grasp (TCP in the object frame).
//!
//! Limits: the grasp simulation holds only the table and the grasped object, so a pick of an
//! object resting on another object is not simulated (reported as such), and the judge settles
//! a placement on its support alone (no third object).

use crate::geometry::icp::{IcpSettings, register};
use crate::geometry::{PointCloud, Pose, pose_delta};
use crate::grasp::{Grasp, GraspContext, check_grasp};
use crate::planner::Plan;
use crate::seed;
use crate::shapes::Shape;
use crate::sim::judge::Trial;
use crate::sim::{JudgeSettings, StabilityJudge};

use super::grasp::GraspEvalOptions;
use super::grasp::sim::{ObjectBody, simulate_grasp};

/// An object whose lowest point is this close to the table rests on it, m.
const ON_TABLE_M: f64 = 0.01;

/// Simulated time a failed placement gets to come to rest, s.
const COME_TO_REST_HORIZON_S: f64 = 10.0;

/// How a plan is verified.
#[derive(Clone, Debug)]
pub struct VerifyOptions {
    /// Robust trials of each placement (trial 0 unperturbed). Default 3.
    pub trials: usize,
    /// Base seed of the trials.
    pub seed: u64,
    /// The grasp simulation's settings (gripper, force, lift).
    pub grasp: GraspEvalOptions,
    /// The judge's settings for a release; default the judge's with `drop_height` 0: the hand
    /// lets go at the planned release height, and physics drops the object from there.
    pub judge: JudgeSettings,
    /// Largest distance between the reached and the target TCP in the object frame, m. Default
    /// 0.015.
    pub grasp_tolerance_m: f64,
    /// Largest angle between them, rad. Default 15°.
    pub grasp_tolerance_rad: f64,
    /// Re-perceive before every pick and the final grasp (the daemon's behaviour): render the
    /// scene, register the object's new cloud to its first one by ICP from the planned pose, and
    /// aim the grasp at the estimated pose. `false`: open loop, the plan's joints as they are.
    /// Default true.
    pub reperceive: bool,
    /// The registration's settings.
    pub icp: IcpSettings,
    /// With re-perception, the target grasp may be executed with the TCP raised by up to this,
    /// m. Default the planner's goal tolerance, [`crate::planner::PlannerSettings::goal_lift`] (4 mm).
    pub goal_lift: f64,
}

impl Default for VerifyOptions {
    fn default() -> Self {
        VerifyOptions {
            trials: 3,
            seed: 0,
            grasp: GraspEvalOptions::default(),
            judge: release_settings(),
            grasp_tolerance_m: 0.015,
            grasp_tolerance_rad: 15f64.to_radians(),
            reperceive: true,
            icp: IcpSettings::default(),
            goal_lift: crate::planner::PlannerSettings::default().goal_lift,
        }
    }
}

/// The judge's default settings with no extra drop.
fn release_settings() -> JudgeSettings {
    JudgeSettings::default().without_drop()
}

/// What happened at one step.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StepOutcome {
    /// The moved object.
    pub object: String,
    /// What it was placed on.
    pub support: String,
    /// The pick: `Some(held)` when simulated, `None` for an in-hand start or an object resting on
    /// another object (not simulated).
    pub pick_held: Option<bool>,
    /// Whether the placement settled stably.
    pub placed_stable: bool,
    /// The judge's reason when it did not.
    pub placement_failure: Option<String>,
    /// Distance between the predicted and the settled pose, m.
    pub settle_offset_m: f64,
    /// Angle between them, deg.
    pub settle_angle_deg: f64,
    /// With re-perception: distance between the estimated and the true pose at the pick, m.
    pub pick_estimate_error_m: Option<f64>,
}

/// Renders the true objects at these world poses with the scene's cameras (noise seeded by the
/// `u64`) and returns each object's partial cloud, world frame, in scene order: what the cell's
/// cameras would see after a step.
pub type Observe<'a> = &'a dyn Fn(&[Pose], u64) -> Vec<PointCloud>;

/// What went wrong first in a run, for counting failures by cause (the words are in
/// [`Verification::first_failure`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunFailure {
    /// A pick did not hold the object.
    PickSlipped,
    /// A placement failed the judge (moved, turned or rocked too far).
    PlacementUnstable,
    /// The target settled where the target grasp is no longer executable.
    TargetGraspNotExecutable,
    /// The final grasp did not hold the target.
    FinalGraspSlipped,
    /// The final grasp held, outside the tolerance of the target grasp.
    FinalGraspOff,
    /// The target grasp has no TCP frame.
    TargetGraspDegenerate,
}

impl RunFailure {
    /// A short label, for reports.
    pub fn label(self) -> &'static str {
        match self {
            RunFailure::PickSlipped => "a pick slipped",
            RunFailure::PlacementUnstable => "a placement was not stable",
            RunFailure::TargetGraspNotExecutable => "the target settled where its grasp is not executable",
            RunFailure::FinalGraspSlipped => "the final grasp slipped",
            RunFailure::FinalGraspOff => "the final grasp was outside the tolerance",
            RunFailure::TargetGraspDegenerate => "the target grasp is degenerate",
        }
    }
}

/// The verification of a plan.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Verification {
    /// Whether the plan worked: see the module doc.
    pub success: bool,
    /// The first step that failed and why (`None` on success).
    pub first_failure: Option<String>,
    /// The kind of that failure.
    pub failure_kind: Option<RunFailure>,
    /// The steps executed (up to the first failure).
    pub steps: Vec<StepOutcome>,
    /// Whether the final grasp held (`None` when not reached).
    pub final_held: Option<bool>,
    /// Distance between the reached and the target TCP in the object frame, m.
    pub final_offset_m: Option<f64>,
    /// Angle between them, deg.
    pub final_angle_deg: Option<f64>,
    /// With re-perception: distance between the estimated and the true target pose, m.
    pub final_estimate_error_m: Option<f64>,
    /// Where every object truly is after a failure the cell can plan again from (scene order),
    /// `None` otherwise: a placement that moved or turned too far but came to rest (on the table,
    /// or on a support that stayed put), or a target grasp no longer executable where the target
    /// settled. Not after a pick or the final grasp slipped: planning again from the same scene
    /// would choose the same grasp.
    #[serde(skip)]
    pub world_after: Option<Vec<Pose>>,
}

/// Why verification could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VerifyError {
    /// The plan names an object the scene does not have.
    #[error("the plan moves `{0}`, which is not among the scene's objects")]
    UnknownObject(String),
    /// A shape cannot be simulated.
    #[error(transparent)]
    Grasp(#[from] super::grasp::GraspEvalError),
    /// The judge refused a placement.
    #[error("judging step {step}'s placement")]
    Judge {
        /// The step (from 1).
        step: usize,
        /// Why.
        #[source]
        source: crate::sim::judge::JudgeError,
    },
}

/// Executes `plan` on the scene's true objects: `ids[i]` is the id of `shapes[i]`, resting (or
/// held, for the target of an in-hand start) at `poses[i]`; `models[i]` is the cloud the
/// planner knew it by (its frame), and `observe` renders the scene for re-perception.
#[allow(clippy::too_many_arguments)]
pub fn verify_plan(
    plan: &Plan,
    ids: &[String],
    shapes: &[Shape],
    poses: &[Pose],
    models: &[PointCloud],
    observe: Observe<'_>,
    context: &GraspContext,
    options: &VerifyOptions,
) -> Result<Verification, VerifyError> {
    let index = |id: &str| ids.iter().position(|i| i == id);
    let mut poses = poses.to_vec();
    let judge = StabilityJudge::new(options.judge.clone());
    let model = &context.collision;
    let mut out = Verification {
        success: false,
        first_failure: None,
        failure_kind: None,
        steps: Vec::new(),
        final_held: None,
        final_offset_m: None,
        final_angle_deg: None,
        final_estimate_error_m: None,
        world_after: None,
    };
    // Where the executor believes object `k` is before grasping it, planned at `planned`.
    let estimate = |k: usize, planned: &Pose, poses: &[Pose], tag: u64| -> (Pose, Option<f64>) {
        if !options.reperceive {
            return (*planned, None);
        }
        let clouds = observe(poses, seed::derive(options.seed, "verify/observe", tag));
        let found = clouds
            .get(k)
            .and_then(|c| register(&models[k].points, &c.points, planned, &options.icp));
        let estimated = found.map_or(*planned, |r| r.model_in_scene);
        let error = pose_delta(&estimated, &poses[k]);
        let before = pose_delta(planned, &poses[k]);
        // The verifier plays the world, so it can say how far the executor's belief is off.
        tracing::debug!(
            object = k,
            planned_mm = before.translation * 1e3,
            planned_deg = before.rotation.to_degrees(),
            estimate_mm = error.translation * 1e3,
            estimate_deg = error.rotation.to_degrees(),
            "re-perceived"
        );
        (estimated, Some(error.translation))
    };
    // Whether each object rests on the table (else on another object, or in the hand): its
    // lowest point at the table. After planning again an object may start on another.
    let mut on_table: Vec<bool> = shapes
        .iter()
        .zip(&poses)
        .map(|(shape, pose)| {
            let lowest = shape
                .mesh
                .vertices
                .iter()
                .map(|v| (pose * v).z)
                .fold(f64::INFINITY, f64::min);
            lowest < ON_TABLE_M
        })
        .collect();
    for (i, step) in plan.steps.iter().enumerate() {
        let k = index(&step.object).ok_or_else(|| VerifyError::UnknownObject(step.object.clone()))?;
        // The pick: where the hand takes the object fixes the object's pose in the hand.
        let mut pick_error = None;
        let (tcp_pick, pick_held) = match step.pick_joints {
            Some(q) => {
                // Aim at the estimated pose (open loop: the planned joints' TCP).
                let (aim, error) = estimate(k, &step.from, &poses, i as u64);
                pick_error = error;
                let tcp = if options.reperceive {
                    aim * step.grasp.tcp_in_object().unwrap_or_else(Pose::identity)
                } else {
                    model.tcp_in_world(&q)
                };
                let held = if on_table[k] {
                    let executed = executed_grasp(&step.grasp, &aim, &poses[k]);
                    let body = ObjectBody::new(&shapes[k])?;
                    Some(simulate_grasp(&body, &poses[k], &executed, &options.grasp).held)
                } else {
                    None
                };
                (tcp, held)
            }
            // In the hand from the start: held as the start grasp says.
            None => (
                step.from * step.grasp.tcp_in_object().unwrap_or_else(Pose::identity),
                None,
            ),
        };
        let object_in_tcp = tcp_pick.inverse() * poses[k];
        let mut outcome = StepOutcome {
            object: step.object.clone(),
            support: step.support.clone(),
            pick_held,
            placed_stable: false,
            placement_failure: None,
            settle_offset_m: 0.0,
            settle_angle_deg: 0.0,
            pick_estimate_error_m: pick_error,
        };
        if pick_held == Some(false) {
            out.first_failure = Some(format!("step {}: the pick of the {} did not hold", i + 1, step.object));
            out.failure_kind = Some(RunFailure::PickSlipped);
            out.steps.push(outcome);
            return Ok(out);
        }
        // The place: released at the place TCP, settled on the true support.
        let released = model.tcp_in_world(&step.place_joints) * object_in_tcp;
        let (support_shape, support_in_world) = match index(&step.support) {
            Some(j) => (Some(&shapes[j]), poses[j]),
            None => (None, Pose::identity()),
        };
        let verdict = judge
            .judge_robust(
                support_shape,
                &shapes[k],
                &(support_in_world.inverse() * released),
                options.trials,
                seed::derive(options.seed, "verify/place", i as u64),
            )
            .map_err(|source| VerifyError::Judge { step: i + 1, source })?;
        let settled = verdict
            .nominal()
            .map_or(released, |v| support_in_world * v.settled_object_in_support);
        let delta = pose_delta(&settled, &step.to);
        outcome.placed_stable = verdict.stable;
        outcome.settle_offset_m = delta.translation;
        outcome.settle_angle_deg = delta.rotation.to_degrees();
        if !verdict.stable {
            let reason = verdict
                .deciding()
                .map_or_else(|| "not judged".to_string(), |(_, v)| format!("{:?}", v.reason));
            outcome.placement_failure = Some(reason.clone());
            out.failure_kind = Some(RunFailure::PlacementUnstable);
            out.first_failure = Some(format!(
                "step {}: the {} on the {} is not stable in physics ({reason})",
                i + 1,
                step.object,
                step.support
            ));
            out.steps.push(outcome);
            let released_in_support = support_in_world.inverse() * released;
            if let Some(rest) = come_to_rest(&options.judge, support_shape, &shapes[k], &released_in_support)
                .map_err(|source| VerifyError::Judge { step: i + 1, source })?
            {
                poses[k] = support_in_world * rest;
                out.world_after = Some(poses);
            }
            return Ok(out);
        }
        poses[k] = settled;
        on_table[k] = index(&step.support).is_none();
        out.steps.push(outcome);
    }
    // The final grasp, at the plan's final configuration, on the target where it settled.
    let t = index(&plan.target).ok_or_else(|| VerifyError::UnknownObject(plan.target.clone()))?;
    let tcp = model.tcp_in_world(&plan.final_joints);
    let Some(target_tcp_in_object) = plan.target_grasp.tcp_in_object() else {
        out.first_failure = Some("the target grasp is degenerate".into());
        out.failure_kind = Some(RunFailure::TargetGraspDegenerate);
        return Ok(out);
    };
    let planned_object = tcp * target_tcp_in_object.inverse();
    // With re-perception the hand aims at the estimated pose, keeping the plan's lift of the TCP
    // above the target grasp (the goal tolerance).
    let (estimated, error) = estimate(t, &planned_object, &poses, plan.steps.len() as u64);
    out.final_estimate_error_m = error;
    let mut aim = estimated;
    if options.reperceive {
        // The executor re-checks the target grasp where it now sees the target (the table only:
        // the other objects have not moved since the plan), within the planner's tolerance.
        let table = crate::robot::obstacles::CollisionScene::default();
        let valid =
            crate::planner::graph::goal_raises(&plan.target_grasp, &estimated, &table, context, options.goal_lift)
                .into_iter()
                .find(|p| check_grasp(&plan.target_grasp, p, &table, context, None).is_ok());
        match valid {
            Some(p) => aim = p,
            None => {
                out.failure_kind = Some(RunFailure::TargetGraspNotExecutable);
                out.first_failure = Some(match out.steps.last() {
                    Some(last) => format!(
                        "the {} settled where the target grasp is not executable (it settled {:.1} mm / {:.1}° from the prediction): a re-plan is needed",
                        plan.target,
                        last.settle_offset_m * 1e3,
                        last.settle_angle_deg
                    ),
                    None => format!(
                        "the target grasp is not executable where the {} is seen (pose estimate {:.1} mm off): a re-plan is needed",
                        plan.target,
                        error.unwrap_or(0.0) * 1e3
                    ),
                });
                out.world_after = Some(poses);
                return Ok(out);
            }
        }
    }
    let executed = executed_grasp(&plan.target_grasp, &aim, &poses[t]);
    let body = ObjectBody::new(&shapes[t])?;
    let held = simulate_grasp(&body, &poses[t], &executed, &options.grasp).held;
    let reached = poses[t].inverse() * aim * target_tcp_in_object;
    let delta = pose_delta(&reached, &target_tcp_in_object);
    out.final_held = Some(held);
    out.final_offset_m = Some(delta.translation);
    out.final_angle_deg = Some(delta.rotation.to_degrees());
    let close = delta.translation <= options.grasp_tolerance_m && delta.rotation <= options.grasp_tolerance_rad;
    out.success = held && close;
    if !held {
        out.first_failure = Some(format!("the final grasp of the {} did not hold", plan.target));
        out.failure_kind = Some(RunFailure::FinalGraspSlipped);
    } else if !close {
        out.failure_kind = Some(RunFailure::FinalGraspOff);
        out.first_failure = Some(format!(
            "the final grasp is {:.1} mm / {:.1}° from the target grasp (tolerance {:.0} mm / {:.0}°)",
            delta.translation * 1e3,
            delta.rotation.to_degrees(),
            options.grasp_tolerance_m * 1e3,
            options.grasp_tolerance_rad.to_degrees()
        ));
    }
    Ok(out)
}

/// Plans again from where the objects truly are (scene order) for attempt `n` (from 1): the
/// plan, or why there is none.
pub type Replan<'a> = &'a mut dyn FnMut(&[Pose], usize) -> Result<Plan, String>;

/// A plan executed with planning again: the first plan's verification, then that of each plan
/// made from where the objects truly were after a run failed in a way the cell can plan again
/// from ([`Verification::world_after`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ClosedLoop {
    /// Whether a run ended with the target grasp held.
    pub success: bool,
    /// The runs in order: the first plan's, then each re-plan's.
    pub runs: Vec<Verification>,
    /// Why planning again gave no plan, when it did not.
    pub no_replan: Option<String>,
}

impl ClosedLoop {
    /// Plans made again (runs after the first).
    pub fn replans(&self) -> usize {
        self.runs.len().saturating_sub(1)
    }
}

/// Executes `plan` as [`verify_plan`] does and, up to `max_replans` times, plans again from where
/// a failed run left the objects (`replan(true poses, attempt)`: a plan from a new observation
/// of them, or why there is none) and executes that. The cell's daemon does the same after
/// every step; here the world between plans is physics'.
#[allow(clippy::too_many_arguments)]
pub fn execute_with_replanning(
    plan: &Plan,
    ids: &[String],
    shapes: &[Shape],
    poses: &[Pose],
    models: &[PointCloud],
    observe: Observe<'_>,
    context: &GraspContext,
    options: &VerifyOptions,
    max_replans: usize,
    replan: Replan<'_>,
) -> Result<ClosedLoop, VerifyError> {
    let mut run = verify_plan(plan, ids, shapes, poses, models, observe, context, options)?;
    let mut out = ClosedLoop {
        success: run.success,
        runs: Vec::new(),
        no_replan: None,
    };
    for attempt in 1..=max_replans {
        let Some(world) = run.world_after.take() else {
            break;
        };
        out.runs.push(run);
        let next = match replan(&world, attempt) {
            Ok(p) => p,
            Err(why) => {
                out.no_replan = Some(why);
                return Ok(out);
            }
        };
        let seeded = VerifyOptions {
            seed: seed::derive(options.seed, "verify/replan", attempt as u64),
            ..options.clone()
        };
        run = verify_plan(&next, ids, shapes, &world, models, observe, context, &seeded)?;
        out.success = run.success;
    }
    out.runs.push(run);
    Ok(out)
}

/// Where a placement that failed the judge comes to rest (object in the support's frame): the
/// unperturbed release simulated on with no drift limits until it is quiet (at most
/// [`COME_TO_REST_HORIZON_S`]). `None` when it never comes to rest, or when the support moved
/// beyond the judge's own limit (the support's new pose is not known).
fn come_to_rest(
    judge: &JudgeSettings,
    support: Option<&Shape>,
    object: &Shape,
    released_in_support: &Pose,
) -> Result<Option<Pose>, crate::sim::judge::JudgeError> {
    let mut raw = judge.raw().clone();
    raw.object_max_translation = 1.0;
    raw.object_max_rotation_deg = 180.0;
    let (support_translation, support_rotation) = (raw.support_max_translation, raw.support_max_rotation_deg);
    raw.support_max_translation = 1.0;
    raw.support_max_rotation_deg = 180.0;
    // A bowl that fell back onto its round bottom rocks for seconds.
    raw.horizon = raw.horizon.max(COME_TO_REST_HORIZON_S);
    // Only limits change, each within its valid range.
    let Ok(unlimited) = raw.validate(None) else {
        return Ok(None);
    };
    let v = StabilityJudge::new(unlimited).judge(support, object, released_in_support, &Trial::nominal())?;
    let support_stayed = v.support_motion.translation <= support_translation
        && v.support_motion.rotation <= support_rotation.to_radians();
    tracing::debug!(reason = ?v.reason, support_stayed, "a failed placement simulated on to rest");
    Ok((v.stable && support_stayed).then_some(v.settled_object_in_support))
}

/// The grasp the hand executes on the object at `actual` when it was planned (object frame) for
/// the object at `planned`: the same world contacts, in the actual object's frame.
fn executed_grasp(grasp: &Grasp, planned: &Pose, actual: &Pose) -> Grasp {
    grasp.transformed(&(actual.inverse() * planned))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{Category, Split};
    use nalgebra::{Point3, UnitQuaternion, Vector3};

    /// A train bowl and its release pose at `x` on the table: tilted 40° about x, its lowest
    /// vertex 2 mm above the table (resting on its rim, which the judge does not call stable).
    fn bowl_on_its_rim(x: f64) -> (Shape, Pose) {
        let bowl = crate::shapes::build(Category::Bowl, Split::Train, 0).unwrap();
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 40f64.to_radians());
        let lowest = bowl
            .mesh
            .vertices
            .iter()
            .map(|v| (tilt * v).z)
            .fold(f64::INFINITY, f64::min);
        let released = Pose::from_parts(nalgebra::Translation3::new(x, 0.0, 0.002 - lowest), tilt);
        (bowl, released)
    }

    /// A one-step plan that takes the bowl from the hand and lets it go at `released` (world),
    /// with the arm at the context's home: the grasp is built so that home's TCP holds the
    /// object there.
    fn release_from_hand(context: &GraspContext, released: &Pose) -> Plan {
        let q = context.home;
        let tcp_in_object = released.inverse() * context.collision.tcp_in_world(&q);
        let y = tcp_in_object.rotation * Vector3::y();
        let c = Point3::from(tcp_in_object.translation.vector);
        let grasp = Grasp {
            p: c - y * 0.01,
            q: c + y * 0.01,
            approach: tcp_in_object.rotation * Vector3::z(),
            depth: 0.0,
            quality: 1.0,
        };
        Plan {
            search: crate::planner::SearchKind::BestFirst,
            steps: vec![crate::planner::PickPlace {
                object: "bowl".into(),
                grasp,
                from: *released,
                to: *released,
                support: "table".into(),
                leaning: false,
                score: 0.9,
                pick_joints: None,
                pick_pregrasp_joints: None,
                place_joints: q,
                place_pregrasp_joints: q,
                arrangement: vec![*released],
            }],
            target: "bowl".into(),
            target_grasp: grasp,
            final_joints: q,
            final_pregrasp_joints: q,
            motion_cost: 0.0,
        }
    }

    #[test]
    fn a_run_that_left_the_bowl_off_the_plan_is_planned_again_from_where_it_lies() {
        let (bowl, released) = bowl_on_its_rim(0.4);
        let context = GraspContext::default_2f85();
        let plan = release_from_hand(&context, &released);
        let ids = vec!["bowl".to_string()];
        let shapes = vec![bowl];
        let models = vec![PointCloud::new(crate::geometry::Frame::world(), Vec::new())];
        let observe = |_: &[Pose], _: u64| Vec::new();
        let options = VerifyOptions {
            trials: 1,
            ..VerifyOptions::default()
        };
        let mut seen = Vec::new();
        let mut replan = |world: &[Pose], attempt: usize| -> Result<Plan, String> {
            seen.push((world.to_vec(), attempt));
            Err("no plan from there".into())
        };
        let run = execute_with_replanning(
            &plan,
            &ids,
            &shapes,
            &[released],
            &models,
            &observe,
            &context,
            &options,
            2,
            &mut replan,
        )
        .unwrap();
        // The release failed the judge; planning again was asked once, from the bowl upright
        // where it came to rest, and its answer is the run's end.
        assert!(!run.success);
        assert_eq!(run.runs.len(), 1);
        assert!(
            run.runs[0]
                .first_failure
                .as_deref()
                .is_some_and(|f| f.contains("not stable"))
        );
        assert_eq!(run.runs[0].failure_kind, Some(RunFailure::PlacementUnstable));
        assert_eq!(run.no_replan.as_deref(), Some("no plan from there"));
        assert_eq!(seen.len(), 1);
        let (world, attempt) = &seen[0];
        assert_eq!(*attempt, 1);
        assert!(
            (world[0].rotation * Vector3::z()).z > 5f64.to_radians().cos(),
            "{:?}",
            world[0]
        );
        // With no re-plans allowed, the plan as found is all there is.
        let mut never = |_: &[Pose], _: usize| -> Result<Plan, String> { panic!("not asked") };
        let once = execute_with_replanning(
            &plan,
            &ids,
            &shapes,
            &[released],
            &models,
            &observe,
            &context,
            &options,
            0,
            &mut never,
        )
        .unwrap();
        assert_eq!((once.runs.len(), once.success, once.no_replan), (1, false, None));
    }

    #[test]
    fn a_bowl_released_on_its_rim_fails_the_judge_and_comes_to_rest_upright() {
        let (bowl, released) = bowl_on_its_rim(0.0);
        let settings = release_settings();
        let strict = StabilityJudge::new(settings.clone())
            .judge(None, &bowl, &released, &Trial::nominal())
            .unwrap();
        assert!(!strict.stable, "{:?}", strict.reason);
        let rest = come_to_rest(&settings, None, &bowl, &released)
            .unwrap()
            .expect("the bowl comes to rest");
        let up = rest.rotation * Vector3::z();
        assert!(up.z > 5f64.to_radians().cos(), "rests with its axis at {up:?}");
        assert!(rest.translation.z.abs() < 0.02, "on the table: {rest:?}");
    }
}
