//! The grasp simulation of the evaluation: the true object as a rapier body and the simulated
//! hand (a kinematic palm and coupling, two fingers on prismatic joints driven by force-limited
//! velocity motors) that approaches, closes, lifts and holds.
//!
//! **Owns:** [`ObjectBody`], [`simulate_grasp`] and the grasp world's integration parameters.
//! **Must not touch:** synthesis, rendering, the judge's protocol; the gripper's geometry comes
//! from [`Gripper::shapes`].
//!
//! **Main types:** [`ObjectBody`]; function [`simulate_grasp`].

use super::{GraspEvalError, GraspEvalOptions, GraspTrial};
use crate::geometry::Pose;
use crate::geometry::glam_adapter::{from_glam_point, to_glam_point, to_glam_pose, to_glam_vector};
use crate::grasp::Grasp;
use crate::robot::gripper::{Gripper, GripperPartKind};
use crate::robot::primitive::Primitive;
use crate::shapes::Shape;
use crate::sim::physics::{BodyModel, PhysicsError, combine_rule, integration_parameters};
use nalgebra::Vector3;
use rapier3d::prelude as rp;

/// The true object as a rapier body: the compound of its convex parts and their mass properties
/// (the same construction as the stability judge's body).
pub struct ObjectBody {
    compound: rp::SharedShape,
    mass: rp::MassProperties,
}

impl ObjectBody {
    /// Builds the body of `shape` (its convex parts at their densities).
    pub fn new(shape: &Shape) -> Result<ObjectBody, GraspEvalError> {
        let physics_err = |source| GraspEvalError::Physics {
            name: shape.name.clone(),
            source,
        };
        // Validates the parts exactly as the judge does.
        BodyModel::new(shape).map_err(physics_err)?;
        let mut hulls = Vec::with_capacity(shape.parts.len());
        let mut mass = rp::MassProperties::default();
        for (i, part) in shape.parts.iter().enumerate() {
            let points: Vec<rp::Vector> = part.vertices.iter().map(to_glam_point).collect();
            let hull = rp::SharedShape::convex_hull(&points).ok_or_else(|| {
                physics_err(PhysicsError::DegeneratePart {
                    shape: shape.name.clone(),
                    part: i,
                    points: part.vertices.len(),
                })
            })?;
            mass += hull.mass_properties(part.density as f32);
            hulls.push((rp::Pose::IDENTITY, hull));
        }
        Ok(ObjectBody {
            compound: rp::SharedShape::compound(hulls),
            mass,
        })
    }
}

/// The collider of a gripper primitive at `shape_in_body` (the body frame is the TCP frame at
/// the start opening).
fn primitive_collider(primitive: &Primitive, shape_in_body: &Pose) -> rp::ColliderBuilder {
    let (pose, shape) = primitive.to_parry(shape_in_body, 0.0);
    rp::ColliderBuilder::new(shape).position(pose)
}

/// Executes `grasp` (object frame) on the object resting at `object_in_world`: the open hand
/// (pads at the pre-grasp opening) comes in from the pre-grasp along the approach, the pads close
/// with at most `grip_force` each, the hand lifts `lift_height` and holds. Palm, fingers and pads
/// are the gripper's own parts ([`Gripper::shapes`]) and collide with the object and the table.
pub fn simulate_grasp(
    object: &ObjectBody,
    object_in_world: &Pose,
    grasp: &Grasp,
    options: &GraspEvalOptions,
) -> GraspTrial {
    let context = &options.context;
    let gripper: &Gripper = context.gripper();
    let failed = GraspTrial {
        grasp: *grasp,
        width: grasp.width(),
        held: false,
        rise: 0.0,
        closed_opening: 0.0,
        tilt: 0.0,
    };
    let Some(tcp_in_world) = grasp.tcp_in_world(object_in_world) else {
        return failed;
    };
    let raw = options.judge.raw();
    let combine = combine_rule(raw.friction_combine);
    let mut params = integration_parameters(&options.judge);
    let dt = 1.0 / options.steps_per_second as f64;
    params.dt = dt as f32;
    params.min_ccd_dt = params.dt / 100.0;
    params.num_solver_iterations = options.solver_iterations;
    let softness = rp::SpringCoefficients::new(options.contact_frequency as f32, options.contact_damping as f32);
    params.contact_softness = softness;
    params.static_contact_softness = softness;
    let mut world = rp::PhysicsWorld {
        gravity: rp::Vector::new(0.0, 0.0, -9.81),
        integration_parameters: params,
        ..Default::default()
    };
    world.insert(
        rp::RigidBodyBuilder::fixed().translation(rp::Vector::new(0.0, 0.0, -0.5)),
        rp::ColliderBuilder::cuboid(2.0, 2.0, 0.5)
            .friction(raw.friction_ground as f32)
            .friction_combine_rule(combine),
    );
    let (object_body, _) = world.insert(
        rp::RigidBodyBuilder::dynamic()
            .pose(to_glam_pose(object_in_world))
            .can_sleep(false)
            .linear_damping(raw.linear_damping as f32)
            .angular_damping(raw.angular_damping as f32),
        rp::ColliderBuilder::new(object.compound.clone())
            .mass_properties(object.mass)
            .friction(raw.friction_object as f32)
            .friction_combine_rule(combine),
    );
    let opening = context.pregrasp_opening(grasp.width());
    let pregrasp_in_world = context.pregrasp_of(&tcp_in_world);
    let hand = world.insert_body(
        rp::RigidBodyBuilder::kinematic_velocity_based()
            .pose(to_glam_pose(&pregrasp_in_world))
            .can_sleep(false),
    );
    let parts = gripper.shapes(opening);
    let mut pads = Vec::new();
    for part in parts.iter().filter(|p| p.kind == GripperPartKind::Palm) {
        world.colliders.insert_with_parent(
            primitive_collider(&part.primitive, &part.part_in_tcp)
                .friction(options.pad_friction as f32)
                .friction_combine_rule(combine),
            hand,
            &mut world.bodies,
        );
    }
    for side in [crate::robot::gripper::Side::Left, crate::robot::gripper::Side::Right] {
        let body = world.insert_body(
            rp::RigidBodyBuilder::dynamic()
                .pose(to_glam_pose(&pregrasp_in_world))
                .can_sleep(false),
        );
        let mine: Vec<_> = parts.iter().filter(|p| p.kind.side() == Some(side)).collect();
        let mass_each = options.finger_mass as f32 / mine.len().max(1) as f32;
        for part in mine {
            world.colliders.insert_with_parent(
                primitive_collider(&part.primitive, &part.part_in_tcp)
                    .mass(mass_each)
                    .friction(options.pad_friction as f32)
                    .friction_combine_rule(combine),
                body,
                &mut world.bodies,
            );
        }
        let closing = -side.sign() * options.closing_speed;
        let joint = rp::PrismaticJointBuilder::new(rp::Vector::Y)
            .local_anchor1(rp::Vector::ZERO)
            .local_anchor2(rp::Vector::ZERO)
            .contacts_enabled(false)
            .motor_velocity(0.0, 1.0e4)
            .motor_max_force(options.grip_force as f32);
        let handle = world.insert_impulse_joint(hand, body, joint);
        pads.push((handle, body, closing));
    }
    let steps = |seconds: f64| (seconds / dt).ceil() as usize;
    let set_hand_velocity = |world: &mut rp::PhysicsWorld, v: &Vector3<f64>| {
        world.bodies[hand].set_linvel(to_glam_vector(v), true);
    };
    // Approach from the pre-grasp.
    let approach_in_world = tcp_in_world.rotation * Vector3::z();
    let approach_time = context.settings.pregrasp_distance / options.approach_speed;
    set_hand_velocity(&mut world, &(approach_in_world * options.approach_speed));
    let n_approach = steps(approach_time);
    for k in 0..n_approach {
        if k + 1 == n_approach {
            // Land exactly at the grasp pose on the last step.
            let left = approach_time - (n_approach - 1) as f64 * dt;
            set_hand_velocity(&mut world, &(approach_in_world * (left / dt) * options.approach_speed));
        }
        world.step();
    }
    set_hand_velocity(&mut world, &Vector3::zeros());
    let com_before = from_glam_point(world.bodies[object_body].center_of_mass());
    // Close: each pad's motor drives it inwards at the closing speed with at most grip_force.
    for &(joint, _, closing) in &pads {
        if let Some(j) = world.impulse_joints.get_mut(joint, true) {
            j.data
                .set_motor_velocity(rp::JointAxis::LinX, closing as f32, 1.0e4)
                .set_motor_max_force(rp::JointAxis::LinX, options.grip_force as f32);
        }
    }
    let close_time = opening / 2.0 / options.closing_speed + 0.3;
    for _ in 0..steps(close_time) {
        world.step();
    }
    let pad_y = |world: &rp::PhysicsWorld, body: rp::RigidBodyHandle| {
        let p = from_glam_point(world.bodies[body].translation());
        let h = from_glam_point(world.bodies[hand].translation());
        (world.bodies[hand].rotation().inverse() * to_glam_vector(&(p - h))).y as f64
    };
    let closed_opening = opening + pad_y(&world, pads[0].1) - pad_y(&world, pads[1].1);
    // Lift and hold.
    set_hand_velocity(&mut world, &(Vector3::z() * options.lift_speed));
    for _ in 0..steps(options.lift_height / options.lift_speed) {
        world.step();
    }
    set_hand_velocity(&mut world, &Vector3::zeros());
    for _ in 0..steps(options.hold_time) {
        world.step();
    }
    let com_after = from_glam_point(world.bodies[object_body].center_of_mass());
    let rest = to_glam_pose(object_in_world).rotation;
    let tilt = f64::from(
        (*world.bodies[object_body].rotation() * rest.inverse())
            .to_axis_angle()
            .1,
    );
    let rise = com_after.z - com_before.z;
    let held = rise.is_finite() && rise >= options.held_fraction * options.lift_height;
    GraspTrial {
        grasp: *grasp,
        width: grasp.width(),
        held,
        rise,
        closed_opening,
        tilt,
    }
}
