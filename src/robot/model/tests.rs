//! Tests of `robot::model`.

use super::*;

#[test]
fn embedded_urdf_parses_and_follows_the_dh_model() {
    let m = RobotModel::from_urdf_str(UR5_URDF, "ur5.urdf").expect("embedded urdf is valid");
    assert_eq!(m.name, "ur5");
    let names: Vec<&str> = m.links.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "base_link",
            "shoulder_link",
            "upper_arm_link",
            "forearm_link",
            "wrist_1_link",
            "wrist_2_link",
            "wrist_3_link",
            "tool0"
        ]
    );
    assert_eq!(m.joint_names[2], "elbow_joint");
    assert!(m.links.iter().take(7).all(|l| !l.shapes.is_empty()));
    // tool0 is the DH flange itself.
    let tool0 = m.links.last().expect("tool0");
    assert_eq!(tool0.dh_frame, 6);
    assert!(pose_deviation(&tool0.link_in_dh_frame, &Pose::identity()) < 1e-12);
    let q = [0.4, -1.0, 2.0, 0.5, -1.5, 3.0];
    let poses = m.link_poses_in_base(&q);
    assert!(pose_deviation(&poses[7], &m.flange_in_base(&q)) < 1e-12);
    assert_eq!(RobotModel::ur5(), m);
    for l in 0..JOINTS {
        assert!((m.limits.upper[l] - 2.0 * std::f64::consts::PI).abs() < 1e-12);
        assert!((m.limits.max_velocity[l] - std::f64::consts::PI).abs() < 1e-12);
    }
}

#[test]
fn limits_name_the_joint_and_reject_nan() {
    let m = RobotModel::ur5();
    assert!(m.check_limits(&[0.0, -1.0, 1.0, 0.0, 6.0, -6.0]).is_ok());
    let e = m.check_limits(&[0.0, 0.0, 7.0, 0.0, 0.0, 0.0]).unwrap_err();
    assert!(matches!(e, LimitError::OutOfRange { joint: 2, .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        "joint 3 (elbow_joint): 7.0000 rad outside [-6.2832, 6.2832]"
    );
    let e = m.check_limits(&[0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0]).unwrap_err();
    assert!(matches!(e, LimitError::NotFinite { joint: 4, .. }), "{e:?}");
}

#[test]
fn default_mount_is_behind_the_scene_origin() {
    let b = default_base_in_world();
    assert_eq!(b.translation.vector, Vector3::new(-0.45, 0.0, 0.0));
    assert_eq!(b.rotation, UnitQuaternion::identity());
}
