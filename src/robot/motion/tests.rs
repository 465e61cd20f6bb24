//! Tests of `robot::motion`.

use super::*;
use crate::geometry::{Frame, PointCloud};
use crate::robot::collision::CollisionSettings;
use crate::robot::gripper::Gripper;
use crate::robot::model::{RobotModel, default_base_in_world};
use crate::robot::obstacles::{OBJECT_FRAME, Obstacle, ObstacleSettings};
use nalgebra::{Point3, UnitQuaternion};

/// Points on the surface of an axis-aligned box, `step` apart.
fn box_points(centre: [f32; 3], half: [f32; 3], step: f32) -> Vec<Point3<f32>> {
    let mut pts = Vec::new();
    let n = |h: f32| ((2.0 * h / step).ceil() as i32).max(1);
    let (nx, ny, nz) = (n(half[0]), n(half[1]), n(half[2]));
    for i in 0..=nx {
        for j in 0..=ny {
            for k in 0..=nz {
                let on_face = i == 0 || i == nx || j == 0 || j == ny || k == 0 || k == nz;
                if on_face {
                    pts.push(Point3::new(
                        centre[0] - half[0] + 2.0 * half[0] * i as f32 / nx as f32,
                        centre[1] - half[1] + 2.0 * half[1] * j as f32 / ny as f32,
                        centre[2] - half[2] + 2.0 * half[2] * k as f32 / nz as f32,
                    ));
                }
            }
        }
    }
    pts
}

fn model() -> CollisionModel {
    CollisionModel::new(
        RobotModel::ur5(),
        Gripper::robotiq_2f85(),
        default_base_in_world(),
        CollisionSettings::default(),
    )
}

/// A top-down TCP pose at `xyz` (z of the TCP pointing down, fingers closing along world y).
fn top_down(xyz: [f64; 3]) -> Pose {
    Pose::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// A 3 × 3 × 6 cm block at the origin (the object) and a 10 cm tall box wall between it and
/// its place pose.
fn scene_and_held(settings: &ObstacleSettings) -> (CollisionScene, HeldObject, Pose, Pose) {
    let block = PointCloud::new(
        Frame::world(),
        box_points([0.05, -0.1, 0.03], [0.015, 0.015, 0.03], 0.005),
    );
    let wall = PointCloud::new(Frame::world(), box_points([0.05, 0.0, 0.05], [0.06, 0.01, 0.05], 0.01));
    let scene = CollisionScene::new(vec![
        Obstacle::from_cloud("block", &block, settings).unwrap(),
        Obstacle::from_cloud("wall", &wall, settings).unwrap(),
    ]);
    let pick = top_down([0.05, -0.1, 0.045]);
    let place = top_down([0.05, 0.12, 0.045]);
    // The object frame: the block's centre at the table; the TCP 4.5 cm above its base.
    let object_in_world = Pose::translation(0.05, -0.1, 0.0);
    let in_object = PointCloud::new(
        Frame::named(OBJECT_FRAME),
        box_points([0.0, 0.0, 0.03], [0.015, 0.015, 0.03], 0.005),
    );
    let object_in_tcp = pick.inverse() * object_in_world;
    let held = HeldObject::from_cloud("block", &in_object, object_in_tcp, settings).unwrap();
    (scene, held, pick, place)
}

#[test]
fn a_pick_and_place_over_a_wall_has_eight_checked_timed_stages() {
    let model = model();
    let settings = ObstacleSettings::default();
    let (scene, held, pick, place) = scene_and_held(&settings);
    let request = PickPlaceRequest {
        object_id: "block",
        held: &held,
        tcp_pick_in_world: pick,
        tcp_place_in_world: place,
        pre_grasp_opening: 0.06,
        grasp_opening: 0.03,
        pick_support: Support::Table,
        place_support: Support::Table,
    };
    let start = [0.0, -1.9, 1.6, -1.3, -1.57, 0.0];
    model.check(&start, 0.06, None, &scene).expect("the start is free");
    let motion_settings = MotionSettings::default();
    let mut rng = crate::seed::rng(5, "motion", 0);
    let segments = plan_pick_place(&model, &scene, &start, &request, &motion_settings, &mut rng).unwrap();
    let stages: Vec<Stage> = segments.iter().map(|s| s.stage).collect();
    use Stage::*;
    assert_eq!(
        stages,
        vec![Transit, Approach, Close, Lift, Transfer, Descend, Open, Retreat]
    );
    let carrying: Vec<bool> = segments.iter().map(|s| s.carrying).collect();
    assert_eq!(carrying, vec![false, false, true, true, true, true, false, false]);
    for s in &segments {
        s.trajectory.check(&motion_settings.limits).unwrap();
    }
    // Continuity: each stage starts where the previous ended.
    assert_eq!(segments[0].trajectory.positions.first(), Some(&start));
    for pair in segments.windows(2) {
        assert_eq!(
            pair[0].trajectory.positions.last(),
            pair[1].trajectory.positions.first()
        );
    }
    let at = |stage: usize| model.tcp_in_world(segments[stage].trajectory.positions.last().unwrap());
    assert!(
        (at(1).translation.vector - pick.translation.vector).norm() < 1e-6,
        "approach ends at the grasp"
    );
    assert!(
        (at(5).translation.vector - place.translation.vector).norm() < 1e-6,
        "descend ends at the place"
    );
    // The carried block clears the wall: while carrying, the object never passes through it.
    for q in segments[3..6].iter().flat_map(|s| &s.trajectory.positions).step_by(10) {
        let object_in_world = model.tcp_in_world(q) * held.object_in_tcp();
        let c = object_in_world * Point3::new(0.0, 0.0, 0.03);
        let inside_wall = (c.x - 0.05).abs() < 0.06 && c.y.abs() < 0.025 && c.z < 0.13;
        assert!(!inside_wall, "carried block centre {c:?} inside the wall");
    }
}

#[test]
fn unreachable_and_blocked_places_are_named() {
    let model = model();
    let settings = ObstacleSettings::default();
    let (scene, held, pick, _) = scene_and_held(&settings);
    let mut request = PickPlaceRequest {
        object_id: "block",
        held: &held,
        tcp_pick_in_world: pick,
        tcp_place_in_world: top_down([1.6, 0.0, 0.05]),
        pre_grasp_opening: 0.06,
        grasp_opening: 0.03,
        pick_support: Support::Table,
        place_support: Support::Table,
    };
    let start = [0.0, -1.9, 1.6, -1.3, -1.57, 0.0];
    let mut rng = crate::seed::rng(5, "motion", 0);
    let err = plan_pick_place(&model, &scene, &start, &request, &MotionSettings::default(), &mut rng).unwrap_err();
    assert!(
        matches!(
            err,
            MotionError::Unreachable {
                stage: Stage::Transfer,
                what: "pre-place",
                ..
            }
        ),
        "{err}"
    );
    // Placing the block inside the wall: every configuration there collides.
    request.tcp_place_in_world = top_down([0.05, 0.0, 0.045]);
    let err = plan_pick_place(&model, &scene, &start, &request, &MotionSettings::default(), &mut rng).unwrap_err();
    // The pre-place pose above it already collides (wall and block margins overlap), or
    // else the descent does.
    let blocked = matches!(
        err,
        MotionError::InCollision {
            stage: Stage::Transfer,
            what: "pre-place",
            ..
        } | MotionError::StraightMove {
            stage: Stage::Descend,
            ..
        }
    );
    assert!(blocked, "{err}");
}
