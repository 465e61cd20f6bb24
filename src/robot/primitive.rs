//! Convex collision primitives in a named local frame, shared by the arm's links, the gripper and
//! obstacles.
//!
//! **Owns:** [`Primitive`] and its conversion to a parry3d shape (through the glam adapter).
//! **Must not touch:** poses of links or objects (the caller places a primitive).

use crate::geometry::{Pose, glam_adapter};
use nalgebra::Vector3;
use parry3d::math::Pose3;
use parry3d::shape::SharedShape;

/// A convex solid in its own frame, lengths in metres. Capsules and cylinders lie along local z
/// and are centred on the origin, as URDF's `<capsule>` and `<cylinder>`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Primitive {
    /// A ball.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A cylinder with hemispherical caps: the segment from z = −half_length to + half_length,
    /// swept by a ball of `radius`.
    Capsule {
        /// Half the length of the inner segment (caps excluded).
        half_length: f64,
        /// Radius.
        radius: f64,
    },
    /// A cylinder from z = −half_length to + half_length.
    Cylinder {
        /// Half its length.
        half_length: f64,
        /// Radius.
        radius: f64,
    },
    /// A box.
    Cuboid {
        /// Half its size along x, y, z.
        half_extents: Vector3<f64>,
    },
}

impl Primitive {
    /// The parry3d shape (f32) of this primitive placed at `shape_in_frame`, grown by `margin`
    /// metres on every side (0: the exact shape), and its parry pose in that frame. parry's
    /// cylinders lie along y, so a cylinder's pose carries the quarter turn that puts it on z.
    pub fn to_parry(&self, shape_in_frame: &Pose, margin: f64) -> (Pose3, SharedShape) {
        let m = margin.max(0.0);
        let pose = glam_adapter::to_glam_pose(shape_in_frame);
        let f = |v: f64| v as f32;
        match *self {
            Primitive::Sphere { radius } => (pose, SharedShape::ball(f(radius + m))),
            Primitive::Capsule { half_length, radius } => (pose, SharedShape::capsule_z(f(half_length), f(radius + m))),
            Primitive::Cylinder { half_length, radius } => {
                let y_to_z = Pose::from_parts(
                    nalgebra::Translation3::identity(),
                    nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
                );
                let pose = glam_adapter::to_glam_pose(&(shape_in_frame * y_to_z));
                let shape = if m > 0.0 {
                    SharedShape::round_cylinder(f(half_length), f(radius), f(m))
                } else {
                    SharedShape::cylinder(f(half_length), f(radius))
                };
                (pose, shape)
            }
            Primitive::Cuboid { half_extents: h } => {
                let shape = if m > 0.0 {
                    SharedShape::round_cuboid(f(h.x), f(h.y), f(h.z), f(m))
                } else {
                    SharedShape::cuboid(f(h.x), f(h.y), f(h.z))
                };
                (pose, shape)
            }
        }
    }

    /// Whether every length is finite and positive (half lengths of capsules and cylinders may be 0).
    pub fn is_valid(&self) -> bool {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        match *self {
            Primitive::Sphere { radius } => ok(radius),
            Primitive::Capsule { half_length, radius } | Primitive::Cylinder { half_length, radius } => {
                ok(radius) && half_length.is_finite() && half_length >= 0.0
            }
            Primitive::Cuboid { half_extents } => half_extents.iter().all(|&v| ok(v)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinders_and_capsules_lie_along_local_z() {
        let tip = parry3d::math::Vec3::new(0.0, 0.0, 0.095);
        let side = parry3d::math::Vec3::new(0.0, 0.095, 0.0);
        for p in [
            Primitive::Cylinder {
                half_length: 0.1,
                radius: 0.02,
            },
            Primitive::Capsule {
                half_length: 0.08,
                radius: 0.02,
            },
        ] {
            let (pose, shape) = p.to_parry(&Pose::identity(), 0.0);
            assert!(shape.contains_point(&pose, tip), "{p:?} must reach z = 0.095");
            assert!(!shape.contains_point(&pose, side), "{p:?} must not reach y = 0.095");
        }
    }

    #[test]
    fn margins_grow_shapes_and_bad_lengths_are_invalid() {
        let b = Primitive::Cuboid {
            half_extents: Vector3::new(0.01, 0.02, 0.03),
        };
        let out = parry3d::math::Vec3::new(0.014, 0.0, 0.0);
        let (pose, exact) = b.to_parry(&Pose::identity(), 0.0);
        let (_, grown) = b.to_parry(&Pose::identity(), 0.005);
        assert!(!exact.contains_point(&pose, out));
        assert!(grown.contains_point(&pose, out));
        assert!(b.is_valid());
        assert!(!Primitive::Sphere { radius: f64::NAN }.is_valid());
        assert!(
            !Primitive::Capsule {
                half_length: -0.1,
                radius: 0.01
            }
            .is_valid()
        );
    }
}
