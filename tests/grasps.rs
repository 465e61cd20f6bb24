//! Grasp synthesis end to end: grasps found on rendered partial clouds hold when executed on the
//! true meshes in physics; a grasp stored in the object frame stays valid when the object moves;
//! reach, obstacles and bad input are reported as typed rejections and errors; the CLI.

use regrasp::eval::grasp::{GraspEvalOptions, evaluate_grasps, render_eval_object};
use regrasp::geometry::{Frame, PointCloud, Pose};
use regrasp::grasp::{GraspContext, GraspError, GraspRejection, is_valid, synthesize};
use regrasp::robot::obstacles::{CollisionScene, Obstacle, ObstacleSettings};
use regrasp::shapes::Category;

fn mug() -> regrasp::eval::grasp::RenderedObject {
    render_eval_object(Category::Mug, 0, 11, &GraspEvalOptions::default()).unwrap()
}

#[test]
fn grasps_on_rendered_clouds_hold_when_closed_on_the_true_mesh_and_lifted() {
    // Small on purpose (two objects, three grasps each); `regrasp eval grasps` runs the full set.
    let options = GraspEvalOptions {
        categories: vec![Category::Mug, Category::Bowl],
        objects_per_category: 1,
        top_k: 3,
        jobs: 2,
        ..GraspEvalOptions::default()
    };
    let report = evaluate_grasps(&options, &|_, _| {}).unwrap();
    assert_eq!(report.objects.len(), 2);
    for o in &report.objects {
        assert_eq!(o.trials.len(), 3, "{}: {:?}", o.name, o.rejections);
        for t in &o.trials {
            // The pads closed on the object, not through it.
            assert!(t.closed_opening > 0.002, "{}: {t:?}", o.name);
            // A held mug or bowl may swing in the pads, but not over onto its side.
            assert!(t.tilt.is_finite() && t.tilt >= 0.0, "{}: {t:?}", o.name);
            if t.held {
                assert!(t.tilt < 0.6, "{}: held but turned {:.0}°", o.name, t.tilt.to_degrees());
            }
        }
    }
    let held = report.overall.held_fraction().unwrap();
    assert!(held >= 0.9, "held {held}: {:#?}", report.categories);
    let md = report.to_markdown();
    assert!(md.contains("| mug |") && md.contains("| all |"), "{md}");
    assert!(md.contains("median tilt held (°)"), "{md}");
}

#[test]
fn a_spoon_lying_flat_is_pinched_with_the_fingertips_above_the_table_and_lifted() {
    // Spoons lie 2-25 mm tall and the cameras hardly see their sides: the footprint pinches of
    // grasp::edge are what grasps them. Train split, so the test set stays out of the tuning.
    let options = GraspEvalOptions {
        categories: vec![Category::Spoon],
        split: regrasp::shapes::Split::Train,
        objects_per_category: 1,
        top_k: 3,
        ..GraspEvalOptions::default()
    };
    let report = evaluate_grasps(&options, &|_, _| {}).unwrap();
    let spoon = &report.objects[0];
    assert_eq!(spoon.trials.len(), 3, "{}: {:?}", spoon.name, spoon.rejections);
    let held = spoon.trials.iter().filter(|t| t.held).count();
    assert!(held >= 2, "{}: {:#?}", spoon.name, spoon.trials);
    // Without footprint pinches the same spoon gets no grasp at all.
    let mut antipodal_only = options.clone();
    antipodal_only.context.settings.edge_pairs = false;
    let report = evaluate_grasps(&antipodal_only, &|_, _| {}).unwrap();
    assert!(report.objects[0].trials.is_empty(), "{:#?}", report.objects[0].trials);
}

#[test]
fn a_grasp_in_the_object_frame_follows_the_object_to_another_placement() {
    let object = mug();
    let context = GraspContext::default_2f85();
    let table = CollisionScene::default();
    let found = synthesize(
        &object.cloud_in_world,
        &object.object_in_world,
        &context,
        &table,
        None,
        5,
    )
    .unwrap();
    assert!(!found.grasps.is_empty(), "{:?}", found.rejections);
    // Turn the object 0.4 rad about the vertical and move it 5 cm: the same grasps, re-posed
    // (a turned grasp may leave the arm's reach, so at least one of five must stay valid).
    let moved =
        Pose::new(nalgebra::Vector3::new(0.05, 0.03, 0.0), nalgebra::Vector3::z() * 0.4) * object.object_in_world;
    let results: Vec<_> = found
        .grasps
        .iter()
        .map(|g| (g, is_valid(g, &moved, &table, &context, None)))
        .collect();
    let Some((grasp, Ok(q))) = results.iter().find(|(_, r)| r.is_ok()) else {
        panic!("no grasp valid after the move: {results:?}");
    };
    let (grasp, q) = (*grasp, *q);
    let flange_in_world = context.collision.base_in_world() * context.collision.robot().flange_in_base(&q);
    let tcp_in_world = flange_in_world * context.gripper().tcp_in_flange();
    let expected = grasp.tcp_in_world(&moved).unwrap();
    assert!((tcp_in_world.translation.vector - expected.translation.vector).norm() < 1e-9);
    assert!(tcp_in_world.rotation.angle_to(&expected.rotation) < 1e-9);
}

#[test]
fn out_of_reach_and_blocked_grasps_are_typed_rejections() {
    let object = mug();
    let context = GraspContext::default_2f85();
    let table = CollisionScene::default();
    let found = synthesize(
        &object.cloud_in_world,
        &object.object_in_world,
        &context,
        &table,
        None,
        3,
    )
    .unwrap();
    let grasp = found.grasps[0];
    // 2 m beyond the base: no IK solution.
    let far = Pose::translation(2.0, 0.0, 0.0) * object.object_in_world;
    let err = is_valid(&grasp, &far, &table, &context, None).unwrap_err();
    assert!(matches!(err, GraspRejection::Unreachable { .. }), "{err}");
    // A slab of points right where the hand comes in: the gripper meets it.
    let tcp = grasp.tcp_in_world(&object.object_in_world).unwrap();
    let pre = context.pregrasp_of(&tcp);
    let slab: Vec<_> = (0..20)
        .flat_map(|i| (0..20).map(move |j| (i, j)))
        .map(|(i, j)| {
            let local = nalgebra::Point3::new(-0.05 + 0.005 * i as f64, -0.05 + 0.005 * j as f64, 0.0);
            let p = pre * local;
            nalgebra::Point3::new(p.x as f32, p.y as f32, p.z as f32)
        })
        .collect();
    let settings = ObstacleSettings {
        support_plane_z: None,
        ..ObstacleSettings::default()
    };
    let lid = Obstacle::from_cloud("lid", &PointCloud::new(Frame::world(), slab), &settings).unwrap();
    let blocked = CollisionScene::new(vec![lid]);
    let err = is_valid(&grasp, &object.object_in_world, &blocked, &context, None).unwrap_err();
    assert!(
        matches!(err, GraspRejection::Gripper { .. } | GraspRejection::Arm { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("lid"), "{err}");
    // The same obstacle is skipped when it is the grasped object itself.
    assert!(is_valid(&grasp, &object.object_in_world, &blocked, &context, Some("lid")).is_ok());
}

#[test]
fn bad_clouds_and_poses_are_named_errors() {
    let context = GraspContext::default_2f85();
    let table = CollisionScene::default();
    let few = PointCloud::new(Frame::world(), vec![nalgebra::Point3::origin(); 4]);
    let err = synthesize(&few, &Pose::identity(), &context, &table, None, 5).unwrap_err();
    assert!(matches!(err, GraspError::TooFewPoints { points: 4, .. }), "{err}");
    assert!(err.to_string().contains("4 points"), "{err}");
    let object = mug();
    let camera_frame = PointCloud::new(Frame::named("camera"), object.cloud_in_world.points.clone());
    assert!(synthesize(&camera_frame, &object.object_in_world, &context, &table, None, 5).is_err());
}

#[test]
fn cli_writes_grasps_and_rejects_bad_input_with_exit_code_2() {
    use regrasp::geometry::ply::{CloudAttributes, write_cloud_ply};
    let dir = tempfile::tempdir().unwrap();
    let object = mug();
    let scene = dir.path().join("scene.toml");
    let t = object.object_in_world.translation.vector;
    let (roll, pitch, yaw) = object.object_in_world.rotation.euler_angles();
    std::fs::write(
        &scene,
        format!(
            "[[objects]]\nid = \"mug\"\ncategory = \"mug\"\nsplit = \"test\"\nindex = 0\n\
             pose = {{ xyz = [{}, {}, {}], rpy_deg = [{}, {}, {}] }}\n\n\
             [[cameras]]\nname = \"front\"\nposition = [0.45, -0.3, 0.35]\nlook_at = [0.0, 0.0, 0.05]\n",
            t.x,
            t.y,
            t.z,
            roll.to_degrees(),
            pitch.to_degrees(),
            yaw.to_degrees()
        ),
    )
    .unwrap();
    let cloud = dir.path().join("mug.ply");
    write_cloud_ply(&cloud, &object.cloud_in_world.points, CloudAttributes::default()).unwrap();
    let out = dir.path().join("grasps.json");
    let bin = env!("CARGO_BIN_EXE_regrasp");
    let status = std::process::Command::new(bin)
        .args(["grasps", "--cloud"])
        .arg(&cloud)
        .arg("--scene")
        .arg(&scene)
        .args(["--object", "mug", "--n", "5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let grasps = json["grasps"].as_array().unwrap();
    assert!(!grasps.is_empty() && grasps.len() <= 5, "{json}");
    assert_eq!(grasps[0]["tcp_in_world"].as_array().unwrap().len(), 16);
    // Too few points: bad input.
    let tiny = dir.path().join("tiny.ply");
    write_cloud_ply(&tiny, &object.cloud_in_world.points[..5], CloudAttributes::default()).unwrap();
    let status = std::process::Command::new(bin)
        .args(["grasps", "--cloud"])
        .arg(&tiny)
        .arg("--scene")
        .arg(&scene)
        .args(["--out"])
        .arg(dir.path().join("none.json"))
        .output()
        .unwrap();
    assert_eq!(status.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(stderr.contains("5 points"), "{stderr}");
}
