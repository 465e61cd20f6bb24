//! Tests of `robot::collision`.

use super::*;
use crate::geometry::{Frame, PointCloud};
use crate::robot::model::default_base_in_world;
use crate::robot::obstacles::ObstacleSettings;
use nalgebra::{Point3, Vector3};

fn model() -> CollisionModel {
    CollisionModel::new(
        RobotModel::ur5(),
        Gripper::robotiq_2f85(),
        default_base_in_world(),
        CollisionSettings::default(),
    )
}

/// A block of points (a filled box) in the world, as a partial cloud would show it.
fn block(centre: [f32; 3], half: [f32; 3]) -> PointCloud {
    let mut pts = Vec::new();
    for i in 0..=6 {
        for j in 0..=6 {
            for k in 0..=6 {
                let t = |n: usize, h: f32| -h + 2.0 * h * n as f32 / 6.0;
                pts.push(Point3::new(
                    centre[0] + t(i, half[0]),
                    centre[1] + t(j, half[1]),
                    centre[2] + t(k, half[2]),
                ));
            }
        }
    }
    PointCloud::new(Frame::world(), pts)
}

/// A joint vector holding the TCP pointing straight down 0.26 m over the table, at
/// (−0.10, 0.11) in the world (the base turned to face the scene).
const Q_DOWN: Joints = [
    std::f64::consts::PI,
    -1.9,
    1.9,
    -std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    0.0,
];

#[test]
fn a_free_configuration_passes_and_obstacles_are_named() {
    let m = model();
    let tcp = m.tcp_in_world(&Q_DOWN);
    let scene = CollisionScene::default();
    assert_eq!(m.check(&Q_DOWN, 0.085, None, &scene), Ok(()), "tcp at {tcp:?}");
    assert!((tcp.rotation * Vector3::z() + Vector3::z()).norm() < 1e-6, "{tcp:?}");
    // A 2 cm block 3 cm under the TCP fits between the open pads but not the closed ones.
    let t = tcp.translation.vector;
    let under = block([t.x as f32, t.y as f32, (t.z - 0.03) as f32], [0.01, 0.01, 0.01]);
    let scene = CollisionScene::new(vec![
        Obstacle::from_cloud(
            "mug",
            &under,
            &ObstacleSettings {
                support_plane_z: None,
                ..ObstacleSettings::default()
            },
        )
        .expect("valid"),
    ]);
    assert_eq!(m.check(&Q_DOWN, 0.085, None, &scene), Ok(()));
    let err = m.check(&Q_DOWN, 0.0, None, &scene).unwrap_err();
    assert_eq!(err.b, Body::Obstacle("mug".into()));
    assert!(err.to_string().ends_with("vs obstacle mug"), "{err}");
    // Ignoring it passes.
    let opts = CheckOptions {
        ignore_obstacles: &["mug"],
        ..CheckOptions::default()
    };
    assert_eq!(m.check_with(&Q_DOWN, 0.0, None, &scene, &opts), Ok(()));
}

#[test]
fn the_table_stops_the_arm_but_not_the_base_standing_on_it() {
    let m = model();
    let mut scene = CollisionScene::default();
    // q = 0 stretches the arm along the base's −x with the wrist hanging to z ≈ 0: it hits.
    let err = m.check(&[0.0; 6], 0.0, None, &scene).unwrap_err();
    assert_eq!(err.b, Body::Table);
    // TCP pointing down at z = 0.045 (pad tips at 0.026): free over a table raised to
    // 0.015 m, although the base link reaches 0.086 m (it stands on the table).
    let (pi, half_pi) = (std::f64::consts::PI, std::f64::consts::FRAC_PI_2);
    let low = [pi, -1.3, 1.9, half_pi - pi + 1.3 - 1.9, -half_pi, 0.0];
    assert!((m.tcp_in_world(&low).translation.z - 0.0449).abs() < 1e-3);
    scene.table_height = 0.015;
    assert_eq!(m.check(&low, 0.0, None, &scene), Ok(()));
    // 6 cm lower the fingers go through the table.
    let through = [pi, -1.5, 2.3, half_pi - pi + 1.5 - 2.3, -half_pi, 0.0];
    scene.table_height = 0.0;
    let err = m.check(&through, 0.0, None, &scene).unwrap_err();
    assert_eq!(err.b, Body::Table);
    assert!(matches!(err.a, Body::Gripper(_)), "{err}");
}

#[test]
fn folding_the_arm_onto_itself_is_a_self_collision() {
    let m = model();
    // Elbow folded fully back (forearm onto the upper arm).
    let q = [0.0, -1.0, 3.1, 0.0, 0.0, 0.0];
    let err = m.check(&q, 0.0, None, &CollisionScene::default()).unwrap_err();
    assert!(
        matches!((&err.a, &err.b), (Body::Link(_) | Body::Gripper(_), Body::Link(_))),
        "{err}"
    );
    assert!(m.self_pair_count() > 0);
    // Adjacent links never appear in the disabled list (they are not candidates).
    for (a, b) in m.disabled_pairs() {
        assert_ne!(a, b);
    }
}

#[test]
fn a_near_miss_is_not_a_collision() {
    // The upper arm's capsule passes 0.93 mm from the base cylinder here; parry's GJK
    // intersection test alone called it a contact (found on a motion helper's approach path).
    let m = model();
    let a = [
        2.7284668917124524,
        -1.48766619178852,
        1.840081774418875,
        -1.9232119094252518,
    ];
    let b = [
        2.7284668917124524,
        -1.3705974868783661,
        1.9920374305471982,
        -2.192236270463729,
    ];
    let mut q = [0.0, 0.0, 0.0, 0.0, -std::f64::consts::FRAC_PI_2, -1.9839220886722375];
    for (qj, (aj, bj)) in q.iter_mut().zip(a.iter().zip(&b)) {
        *qj = aj + 0.3 * (bj - aj);
    }
    assert_eq!(m.check(&q, 0.06, None, &CollisionScene::default()), Ok(()));
}

#[test]
fn gripper_check_ignores_the_grasped_object_only() {
    let m = model();
    // TCP pointing down (z = −world z) at 5 cm over the table, around a 4 cm block.
    let tcp_in_world = Pose::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 0.05),
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let settings = ObstacleSettings::default();
    let object = Obstacle::from_cloud("cup", &block([0.0, 0.0, 0.03], [0.01, 0.01, 0.03]), &settings).expect("valid");
    let neighbour =
        Obstacle::from_cloud("box", &block([0.0, 0.2, 0.03], [0.05, 0.05, 0.03]), &settings).expect("valid");
    let scene = CollisionScene::new(vec![object, neighbour]);
    // Open, the pads clear the 4 cm wide (margin included) cup; closed, they hit it.
    assert_eq!(m.gripper_collision(&tcp_in_world, 0.085, &scene, None), None);
    let c = m
        .gripper_collision(&tcp_in_world, 0.02, &scene, None)
        .expect("pads touch the cup");
    assert_eq!(c.b, Body::Obstacle("cup".into()));
    assert_eq!(m.gripper_collision(&tcp_in_world, 0.02, &scene, Some("cup")), None);
    // Lowered into the table they hit it.
    let low = tcp_in_world * Pose::translation(0.0, 0.0, 0.04);
    let c = m.gripper_collision(&low, 0.085, &scene, Some("cup")).expect("table");
    assert_eq!(c.b, Body::Table);
    // Moved onto the neighbour it hits it.
    let over_box = Pose::translation(0.0, 0.2, 0.0) * tcp_in_world;
    let c = m.gripper_collision(&over_box, 0.085, &scene, Some("cup")).expect("box");
    assert_eq!(c.b, Body::Obstacle("box".into()));
    let nan = Pose::translation(f64::NAN, 0.0, 0.0);
    assert_eq!(
        m.gripper_collision(&nan, 0.0, &scene, None).map(|c| c.cause),
        Some(Cause::NotFinite)
    );
}

#[test]
fn held_object_support_contact_is_allowed_only_when_asked() {
    let m = model();
    let tcp = m.tcp_in_world(&Q_DOWN);
    // A 6 cm tall object held with the TCP at its middle; its bottom 1 cm above a box top.
    let t = tcp.translation.vector;
    let settings = ObstacleSettings::default();
    let support_top = t.z - 0.04;
    let support = block(
        [t.x as f32, t.y as f32, (support_top / 2.0) as f32],
        [0.05, 0.05, (support_top / 2.0) as f32],
    );
    let scene = CollisionScene::new(vec![Obstacle::from_cloud("box", &support, &settings).expect("valid")]);
    let object_in_tcp = Pose::identity();
    let cloud_in_object = PointCloud::new(
        Frame::named("object"),
        block([0.0, 0.0, 0.0], [0.015, 0.015, 0.03]).points,
    );
    let held = HeldObject::from_cloud("bottle", &cloud_in_object, object_in_tcp, &settings).expect("valid");
    let err = m.check(&Q_DOWN, 0.03, Some(&held), &scene).unwrap_err();
    assert_eq!(
        (err.a.clone(), err.b.clone()),
        (Body::Held("bottle".into()), Body::Obstacle("box".into()))
    );
    let opts = CheckOptions {
        held_support: Some(Support::Obstacle("box")),
        ..CheckOptions::default()
    };
    assert_eq!(m.check_with(&Q_DOWN, 0.03, Some(&held), &scene, &opts), Ok(()));
    let nan = [f64::NAN; 6];
    assert_eq!(
        m.check(&nan, 0.0, None, &scene).map_err(|c| c.cause),
        Err(Cause::NotFinite)
    );
}

#[test]
fn fingertips_may_come_closer_to_the_table_than_the_rest_of_the_robot() {
    let m = model();
    let pad_depth = m.gripper().pad_depth();
    // Pointing down with the pad tips 3 mm above the table.
    let tcp_in_world = Pose::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, pad_depth + 0.003),
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let scene = CollisionScene::default();
    assert!(scene.fingertip_clearance < 0.003 && scene.table_clearance > 0.003);
    assert_eq!(m.gripper_collision(&tcp_in_world, 0.03, &scene, None), None);
    // With the fingertip limit raised to the rest's 5 mm, a finger or pad touches the table.
    let strict = CollisionScene {
        fingertip_clearance: scene.table_clearance,
        ..CollisionScene::default()
    };
    let c = m
        .gripper_collision(&tcp_in_world, 0.03, &strict, None)
        .expect("fingertips below 5 mm");
    assert_eq!(c.b, Body::Table);
    assert!(
        matches!(c.a, Body::Gripper(name) if name.contains("pad") || name.contains("finger")),
        "{c:?}"
    );
}
