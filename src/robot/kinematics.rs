//! UR5 forward kinematics from its published Denavit–Hartenberg parameters.
//!
//! **Owns:** [`DhParameters`] and [`Ur5Kinematics`]: the flange pose and every link frame of a
//! joint vector, in the base frame. **Must not touch:** inverse kinematics (see `ik`), limits and
//! collision geometry (see `model`).
//!
//! Convention (standard DH, as Universal Robots publish it): frame `i` follows from frame `i − 1`
//! by `Rz(θ_i) · Tz(d_i) · Tx(a_i) · Rx(α_i)`, with frame 0 the base and frame 6 the flange.

use super::{JOINTS, Joints};
use crate::geometry::Pose;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Standard Denavit–Hartenberg parameters of a six-joint arm: lengths in metres, angles in
/// radians, index `i` for joint `i + 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DhParameters {
    /// Link offsets along the previous z axis.
    pub d: [f64; JOINTS],
    /// Link lengths along the new x axis.
    pub a: [f64; JOINTS],
    /// Link twists about the new x axis.
    pub alpha: [f64; JOINTS],
}

impl DhParameters {
    /// The UR5 (CB3 and e-Series share these figures): d1 = 0.089159, a2 = −0.425,
    /// a3 = −0.39225, d4 = 0.10915, d5 = 0.09465, d6 = 0.0823 m.
    pub const UR5: DhParameters = DhParameters {
        d: [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823],
        a: [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0],
        alpha: [
            std::f64::consts::FRAC_PI_2,
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            -std::f64::consts::FRAC_PI_2,
            0.0,
        ],
    };

    /// The transform of frame `i + 1` in frame `i` at joint angle `theta`.
    pub fn link_transform(&self, i: usize, theta: f64) -> Pose {
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta);
        let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.alpha[i]);
        // Rz(θ) Tz(d) Tx(a) Rx(α) = Trans(Rz(θ)·(a, 0, d)) · Rot(Rz(θ)·Rx(α)).
        let t = rz * Vector3::new(self.a[i], 0.0, self.d[i]);
        Isometry3::from_parts(Translation3::from(t), rz * rx)
    }
}

/// Forward kinematics of a UR5-type arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ur5Kinematics {
    /// Its DH parameters.
    pub dh: DhParameters,
}

impl Default for Ur5Kinematics {
    fn default() -> Self {
        Ur5Kinematics { dh: DhParameters::UR5 }
    }
}

impl Ur5Kinematics {
    /// The flange pose in the base frame at `q`.
    pub fn flange_in_base(&self, q: &Joints) -> Pose {
        (0..JOINTS).fold(Pose::identity(), |acc, i| acc * self.dh.link_transform(i, q[i]))
    }

    /// The DH frames 0..=6 in the base frame at `q`: index 0 is the base (identity), index `i`
    /// the frame carried by joint `i` (it moves with link `i`), index 6 the flange.
    pub fn frames_in_base(&self, q: &Joints) -> [Pose; JOINTS + 1] {
        let mut frames = [Pose::identity(); JOINTS + 1];
        for i in 0..JOINTS {
            frames[i + 1] = frames[i] * self.dh.link_transform(i, q[i]);
        }
        frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn assert_near(a: Vector3<f64>, b: Vector3<f64>, eps: f64) {
        assert!((a - b).norm() <= eps, "{a:?} differs from {b:?} by more than {eps}");
    }

    #[test]
    fn zero_configuration_is_the_published_stretched_arm() {
        // At q = 0 the UR5 lies stretched along −x of the base: the flange sits at
        // (a2 + a3, −(d4 + d6), d1 − d5) and points along −y.
        let k = Ur5Kinematics::default();
        let f = k.flange_in_base(&[0.0; 6]);
        assert_near(f.translation.vector, Vector3::new(-0.81725, -0.19145, -0.005491), 1e-12);
        assert_near(f.rotation * Vector3::z(), -Vector3::y(), 1e-12);
    }

    #[test]
    fn base_joint_turns_the_flange_about_z() {
        let k = Ur5Kinematics::default();
        let q = [0.3, -1.2, 1.1, -0.4, 0.9, 2.0];
        let mut turned = q;
        turned[0] += FRAC_PI_2;
        let (a, b) = (k.flange_in_base(&q), k.flange_in_base(&turned));
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2);
        assert_near(rz * a.translation.vector, b.translation.vector, 1e-12);
        let frames = k.frames_in_base(&q);
        assert_near(frames[6].translation.vector, a.translation.vector, 1e-15);
        assert_eq!(frames[0], Pose::identity());
    }
}
