//! Physics correctness of the stability judge: boxes on the table and on a tray-like slab, a
//! spoon in and on a mug, initial penetration, determinism, the robust trials and `regrasp judge`.
//!
//! **Owns:** the judge's behaviour tests and their procedural test shapes and poses. **Must not
//! touch:** the default settings (tests that need others build their own) or files outside a
//! temp dir.
//!
//! **Main types:** none; helpers `cuboid`, `cup_of`, `resting_at`, `spoon_and_mug`,
//! `spoon_handle_through_the_wall`, `cube_obj`.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use regrasp::geometry::Pose;
use regrasp::shapes::{ConvexPart, Shape};
use regrasp::sim::judge::Reason;
use regrasp::sim::{JudgeSettings, StabilityJudge, Trial};

/// A box of half extents (hx, hy, hz), centred on the z axis, bottom face on z = 0.
fn cuboid(name: &str, hx: f64, hy: f64, hz: f64) -> Shape {
    Shape::cuboid(name, Vector3::new(hx, hy, hz), 700.0).unwrap()
}

fn judge() -> StabilityJudge {
    StabilityJudge::new(JudgeSettings::default())
}

#[test]
fn a_box_flat_on_the_table_is_stable() {
    let j = judge();
    let cube = cuboid("cube", 0.03, 0.02, 0.015);
    let v = j.judge(None, &cube, &Pose::identity(), &Trial::nominal()).unwrap();
    assert!(v.stable, "{v:?}");
    assert_eq!(v.reason, Reason::Settled);
    // Released 1 cm up, it lands back where it was placed.
    let settled = v.settled_object_in_support;
    assert!(settled.translation.vector.norm() < 2e-3, "{settled:?}");
    assert!(v.object_motion.translation > 0.008 && v.object_motion.translation < 0.012);
    assert!(v.object_motion.rotation < 0.01);
    // Contacts on the table under the bottom face.
    assert!(v.contacts_in_support.len() >= 3, "{:?}", v.contacts_in_support);
    for p in &v.contacts_in_support {
        assert!(p.z.abs() < 2e-3 && p.x.abs() < 0.031 && p.y.abs() < 0.021, "{p:?}");
    }
    assert!(v.sim_time.as_secs_f64() < 1.5);
}

#[test]
fn a_tall_box_on_its_edge_falls() {
    let j = judge();
    let tall = cuboid("tall", 0.01, 0.01, 0.04);
    // Tilt 20° about x and lower it until the low edge touches the table.
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians());
    let lowest = [-0.01f64, 0.01]
        .iter()
        .flat_map(|&y| [0.0, 0.08].map(|z| (tilt * Vector3::new(0.0, y, z)).z))
        .fold(f64::INFINITY, f64::min);
    let pose = Pose::from_parts(nalgebra::Translation3::new(0.0, 0.0, -lowest), tilt);
    let v = j.judge(None, &tall, &pose, &Trial::nominal()).unwrap();
    assert!(!v.stable, "{v:?}");
    assert!(
        matches!(v.reason, Reason::ObjectRotated { .. } | Reason::ObjectMoved { .. }),
        "{v:?}"
    );
}

#[test]
fn a_box_in_mid_air_falls() {
    let v = judge()
        .judge(
            None,
            &cuboid("cube", 0.02, 0.02, 0.02),
            &Pose::translation(0.0, 0.0, 0.2),
            &Trial::nominal(),
        )
        .unwrap();
    assert!(matches!(v.reason, Reason::ObjectMoved { .. }), "{v:?}");
}

#[test]
fn a_penetrating_pose_is_rejected() {
    let j = judge();
    let cube = cuboid("cube", 0.02, 0.02, 0.02);
    let v = j
        .judge(None, &cube, &Pose::translation(0.0, 0.0, -0.02), &Trial::nominal())
        .unwrap();
    match v.reason {
        Reason::Penetration { depth, .. } => assert!((depth - 0.01).abs() < 1e-6, "{depth}"),
        other => panic!("expected penetration, got {other:?}"),
    }
    assert!(!v.stable);
    // Into the support: a cube sunk 2.5 cm into a slab.
    let slab = cuboid("slab", 0.1, 0.1, 0.01);
    let v = j
        .judge(
            Some(&slab),
            &cube,
            &Pose::translation(0.0, 0.0, -0.005),
            &Trial::nominal(),
        )
        .unwrap();
    assert!(matches!(v.reason, Reason::Penetration { .. }), "{v:?}");
}

#[test]
fn a_box_on_a_slab_support_is_stable_with_contacts_in_the_support_frame() {
    let j = judge();
    let slab = cuboid("slab", 0.1, 0.08, 0.01);
    let cube = cuboid("cube", 0.02, 0.03, 0.01);
    let pose = Pose::from_parts(
        nalgebra::Translation3::new(0.03, -0.02, 0.02),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4),
    );
    let v = j.judge(Some(&slab), &cube, &pose, &Trial::nominal()).unwrap();
    assert!(v.stable, "{v:?}");
    assert!(
        v.support_motion.translation < 2e-3 && v.support_motion.rotation < 0.01,
        "{v:?}"
    );
    let d = v.settled_object_in_support.translation.vector - pose.translation.vector;
    assert!(d.norm() < 3e-3, "{d:?}");
    assert!(!v.contacts_in_support.is_empty());
    for p in &v.contacts_in_support {
        assert!((p.z - 0.02).abs() < 2e-3, "contact {p:?} not on the slab's top face");
    }
    // Off the slab's edge it falls.
    let over = Pose::translation(0.115, 0.0, 0.02);
    let v = j.judge(Some(&slab), &cube, &over, &Trial::nominal()).unwrap();
    assert!(!v.stable, "{v:?}");
}

#[test]
fn verdicts_are_bitwise_deterministic() {
    let slab = cuboid("slab", 0.1, 0.08, 0.01);
    let cube = cuboid("cube", 0.02, 0.03, 0.01);
    let pose = Pose::from_parts(
        nalgebra::Translation3::new(0.095, 0.0, 0.02),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.1),
    );
    // Two judges (cold caches) and a warm second call must agree bit for bit.
    let a = judge().judge_robust(Some(&slab), &cube, &pose, 3, 7).unwrap();
    let j = judge();
    let _ = j.judge(
        Some(&slab),
        &cube,
        &Pose::translation(0.0, 0.0, 0.02),
        &Trial::nominal(),
    );
    let b = j.judge_robust(Some(&slab), &cube, &pose, 3, 7).unwrap();
    assert_eq!(serde_json::to_string(&a).unwrap(), serde_json::to_string(&b).unwrap());
    let bits = |p: &Pose| regrasp::geometry::pose_to_row_major(p).map(f64::to_bits);
    for (va, vb) in a.verdicts.iter().zip(&b.verdicts) {
        assert_eq!(bits(&va.settled_object_in_support), bits(&vb.settled_object_in_support));
        assert_eq!(
            va.object_motion.translation.to_bits(),
            vb.object_motion.translation.to_bits()
        );
    }
}

#[test]
fn robust_trials_perturb_and_keep_trial_zero_nominal() {
    let j = judge();
    let cube = cuboid("cube", 0.02, 0.02, 0.02);
    let r = j.judge_robust(None, &cube, &Pose::identity(), 3, 11).unwrap();
    assert!(r.stable, "{r:?}");
    assert_eq!(r.verdicts.len(), 3);
    let nominal = j.judge(None, &cube, &Pose::identity(), &Trial::nominal()).unwrap();
    assert_eq!(r.verdicts[0], nominal);
    // The pushed trials run longer: a second rest window after the push.
    assert!(r.verdicts[1].sim_time > nominal.sim_time);
    assert_ne!(
        r.verdicts[1].settled_object_in_support,
        r.verdicts[2].settled_object_in_support
    );
    // A verdict survives a JSON round trip.
    let json = serde_json::to_string(&r.verdicts[1]).unwrap();
    let back: regrasp::sim::Verdict = serde_json::from_str(&json).unwrap();
    assert_eq!(back.stable, r.verdicts[1].stable);
    assert!(json.contains("\"reason\":{\"kind\":\"settled\"}"), "{json}");
}

/// The cup's axis (x, y) of a procedural mug: the centre of its bottom disc (the only part
/// spanning the whole cup at z = 0), its rim height and its inner radius.
fn cup_of(mug: &Shape) -> (f64, f64, f64, f64) {
    let disc = mug
        .parts
        .iter()
        .max_by(|a, b| {
            let w = |p: &ConvexPart| {
                let bb = p.aabb().unwrap();
                (bb.max.x - bb.min.x) * (bb.max.y - bb.min.y)
            };
            w(a).total_cmp(&w(b))
        })
        .unwrap();
    let bb = disc.aabb().unwrap();
    let (cx, cy) = (0.5 * (bb.min.x + bb.max.x), 0.5 * (bb.min.y + bb.max.y));
    let radius = 0.5 * (bb.max.y - bb.min.y);
    (cx, cy, mug.aabb().max.z, radius)
}

fn spoon_and_mug() -> (Shape, Shape) {
    use regrasp::shapes::{Category, Split, build};
    (
        build(Category::Spoon, Split::Test, 0).unwrap(),
        build(Category::Mug, Split::Test, 0).unwrap(),
    )
}

#[test]
fn a_spoon_in_mid_air_above_the_mug_falls() {
    let (spoon, mug) = spoon_and_mug();
    let (cx, cy, rim, _) = cup_of(&mug);
    let pose = spoon.pose_with_lowest_point_at(&UnitQuaternion::identity(), cx, cy, rim + 0.1);
    let v = judge().judge(Some(&mug), &spoon, &pose, &Trial::nominal()).unwrap();
    assert!(matches!(v.reason, Reason::ObjectMoved { .. }), "{v:?}");
    assert!(v.sim_time.as_secs_f64() < 0.2, "a fall is cut short: {v:?}");
}

#[test]
fn a_spoon_resting_in_a_mug_leaning_on_the_rim_is_stable() {
    let (spoon, mug) = spoon_and_mug();
    let (cx, cy, rim, radius) = cup_of(&mug);
    // Drop the spoon, bowl first and tilted 70° (handle up), into the cup with the drift limits
    // lifted, and take the pose it comes to rest in.
    let free = regrasp::sim::RawJudgeSettings {
        object_max_translation: 1.0,
        object_max_rotation_deg: 180.0,
        horizon: 5.0,
        ..Default::default()
    }
    .validate(None)
    .unwrap();
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -70f64.to_radians());
    let drop = spoon.pose_with_lowest_point_at(&tilt, cx, cy, 0.015);
    let dropped = StabilityJudge::new(free)
        .judge(Some(&mug), &spoon, &drop, &Trial::nominal())
        .unwrap();
    assert!(dropped.stable, "the dropped spoon never came to rest: {dropped:?}");
    let rest = dropped.settled_object_in_support;
    // It rests with the bowl inside the cup and the handle sticking out above the rim.
    let world: Vec<_> = spoon
        .parts
        .iter()
        .flat_map(|p| p.vertices.iter())
        .map(|p| rest * p)
        .collect();
    let lowest = world.iter().min_by(|a, b| a.z.total_cmp(&b.z)).unwrap();
    let highest = world.iter().max_by(|a, b| a.z.total_cmp(&b.z)).unwrap();
    assert!(
        ((lowest.x - cx).hypot(lowest.y - cy)) < radius && lowest.z < rim * 0.5,
        "{lowest:?}"
    );
    assert!(highest.z > rim + 0.02, "{highest:?}");
    // Judged from that pose with the paper's protocol (1 cm drop), it is stable, robustly so,
    // and touches the mug in several places.
    let j = judge();
    let v = j.judge(Some(&mug), &spoon, &rest, &Trial::nominal()).unwrap();
    assert!(v.stable, "{v:?}");
    assert!(v.contacts_in_support.len() >= 2, "{v:?}");
    let r = j.judge_robust(Some(&mug), &spoon, &rest, 3, 5).unwrap();
    assert!(r.stable, "{r:?}");
}

#[test]
fn a_spoon_balanced_on_the_rim_on_its_handle_tip_falls() {
    let (spoon, mug) = spoon_and_mug();
    let (cx, cy, rim, radius) = cup_of(&mug);
    // Upright, handle end down, standing on the rim on the side away from the mug's handle.
    let upright = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 90f64.to_radians());
    let wall = mug.aabb().min.x; // outer wall on −x
    let x = 0.5 * (wall + (cx - radius));
    let pose = spoon.pose_with_lowest_point_at(&upright, x, cy, rim);
    let v = judge().judge(Some(&mug), &spoon, &pose, &Trial::nominal()).unwrap();
    assert!(!v.stable, "{v:?}");
    assert!(
        matches!(v.reason, Reason::ObjectRotated { .. } | Reason::ObjectMoved { .. }),
        "{v:?}"
    );
}

/// A closed cube of side `s` as OBJ text, bottom face on z = 0, centred on the z axis.
fn cube_obj(s: f64) -> String {
    let h = s / 2.0;
    let mut text = String::new();
    for (x, y, z) in [
        (-h, -h, 0.0),
        (h, -h, 0.0),
        (h, h, 0.0),
        (-h, h, 0.0),
        (-h, -h, s),
        (h, -h, s),
        (h, h, s),
        (-h, h, s),
    ] {
        text += &format!("v {x} {y} {z}\n");
    }
    for f in [
        [1, 3, 2],
        [1, 4, 3],
        [5, 6, 7],
        [5, 7, 8],
        [1, 2, 6],
        [1, 6, 5],
        [2, 3, 7],
        [2, 7, 6],
        [3, 4, 8],
        [3, 8, 7],
        [4, 1, 5],
        [4, 5, 8],
    ] {
        text += &format!("f {} {} {}\n", f[0], f[1], f[2]);
    }
    text
}

#[test]
fn the_cli_prints_one_verdict_per_pose_and_rejects_bad_poses() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("cube").join("mesh.obj");
    std::fs::create_dir_all(obj.parent().unwrap().join("parts")).unwrap();
    std::fs::write(&obj, cube_obj(0.04)).unwrap();
    std::fs::write(obj.parent().unwrap().join("parts").join("part_000.obj"), cube_obj(0.04)).unwrap();
    let poses = dir.path().join("poses.json");
    let flat = regrasp::geometry::pose_to_row_major(&Pose::identity());
    let high = regrasp::geometry::pose_to_row_major(&Pose::translation(0.0, 0.0, 0.3));
    std::fs::write(&poses, serde_json::to_string(&vec![flat, high]).unwrap()).unwrap();
    let run = |poses: &std::path::Path, extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_regrasp"))
            .args(["judge", "--support", "table", "--object"])
            .arg(&obj)
            .arg("--poses")
            .arg(poses)
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&poses, &["--trials", "2", "--seed", "3"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["stable"], true);
    assert_eq!(lines[0]["reason"]["kind"], "settled");
    assert_eq!(lines[0]["settled_object_in_support"].as_array().unwrap().len(), 16);
    assert_eq!(lines[1]["stable"], false);
    assert_eq!(lines[1]["reason"]["kind"], "object_moved");
    assert!(lines[1]["object_motion"]["translation"].as_f64().unwrap() > 0.03);
    // Each pose gets its own trial seed, so its randomized trials differ from the other poses'.
    let seeds: Vec<u64> = lines.iter().map(|l| l["seed"].as_u64().unwrap()).collect();
    assert_eq!(seeds, [0, 1].map(|i| regrasp::seed::derive(3, "judge-pose", i)));
    let draw = |s: u64| Trial::random(&JudgeSettings::default(), &mut regrasp::seed::rng(s, "judge-trial", 1));
    assert_ne!(draw(seeds[0]), draw(seeds[1]));

    // A non-rigid matrix (a scale) at index 1: exit 2, naming the file and the index.
    let mut scaled = flat;
    scaled[0] = 2.0;
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, serde_json::to_string(&vec![flat, scaled]).unwrap()).unwrap();
    let out = run(&bad, &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json: pose 1"), "{err}");
    // Wrong length.
    std::fs::write(&bad, "[[1, 0, 0]]").unwrap();
    let out = run(&bad, &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("pose 0: expected a list of 16 numbers, found 3 entries"));
    // Bad settings file: exit 2 naming the field.
    let settings = dir.path().join("judge.toml");
    std::fs::write(&settings, "horizon = -1\n").unwrap();
    let out = run(&poses, &["--settings", settings.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("horizon = -1"));
}

/// The spoon level, its handle pushed through the mug's −x wall into the cup, so that at the
/// raised release pose (the one the penetration test sees) the handle's top face is `below_rim`
/// under the rim. Returns the tested pose (in the mug frame) and the handle's sheet thickness.
fn spoon_handle_through_the_wall(spoon: &Shape, mug: &Shape, below_rim: f64, drop_height: f64) -> (Pose, f64) {
    let (cx, cy, rim, radius) = cup_of(mug);
    // The handle slab: the longest part; `slab` lists its 4 corners at one end, then the other 4.
    let extent = |p: &ConvexPart| {
        let bb = p.aabb().unwrap();
        bb.max.x - bb.min.x
    };
    let handle = spoon
        .parts
        .iter()
        .max_by(|a, b| extent(a).total_cmp(&extent(b)))
        .unwrap();
    assert_eq!(handle.vertices.len(), 8);
    let mean = |v: &[Point3<f64>]| v.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / v.len() as f64;
    let axis = mean(&handle.vertices[4..]) - mean(&handle.vertices[..4]);
    // Level the rising handle (+x towards −z about +y).
    let level = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), axis.z.atan2(axis.x));
    let rotated: Vec<Point3<f64>> = handle.vertices.iter().map(|p| level * p).collect();
    let top = rotated.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    let bottom = rotated.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    let end = rotated.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max);
    let mid_y = mean(&rotated).y;
    // Outer wall at the mug's min x; `radius` is the wall's mid-line, so the inner face is as far
    // inside it again. The handle's end goes 3 mm past the inner face.
    let outer = mug.aabb().min.x;
    let inner = 2.0 * (cx - radius) - outer;
    let t = nalgebra::Translation3::new(inner + 0.003 - end, cy - mid_y, rim - below_rim - top - drop_height);
    (Pose::from_parts(t, level), top - bottom)
}

/// The overlap of the handle with the wall at the raised pose, m (parry's depth, mug frame; the
/// mug settles upright, so its settled frame differs from its shape frame by far less than 0.1 mm).
fn handle_overlap(spoon: &Shape, mug: &Shape, pose: &Pose, drop_height: f64) -> f64 {
    use regrasp::sim::physics::BodyModel;
    let raised = nalgebra::Translation3::new(0.0, 0.0, drop_height) * pose;
    BodyModel::new(spoon)
        .unwrap()
        .penetration_with(&raised, &BodyModel::new(mug).unwrap(), &Pose::identity())
}

// Spoon Test 0's handle sheet is 2.04 mm thick. With its top face 0.5 mm under the rim at the
// raised release pose the overlap with the wall is 2.54 mm (sheet + gap: the cheapest way out is up
// over the rim), within the 3 mm `penetration_tolerance`, but deeper than the sheet is wide along
// the contact normal: the handle has gone through the wall, and the thin-piece limit rejects it.
#[test]
fn a_spoon_handle_through_the_mug_wall_just_below_the_rim_is_rejected() {
    let (spoon, mug) = spoon_and_mug();
    let settings = JudgeSettings::default();
    let drop = settings.raw().drop_height;
    let (pose, sheet) = spoon_handle_through_the_wall(&spoon, &mug, 0.0005, drop);
    let depth = handle_overlap(&spoon, &mug, &pose, drop);
    let v = StabilityJudge::new(settings)
        .judge(Some(&mug), &spoon, &pose, &Trial::nominal())
        .unwrap();
    assert!(
        matches!(v.reason, Reason::Penetration { .. }),
        "sheet {sheet} m, overlap {depth} m: {v:?}"
    );
}

#[test]
fn a_spoon_handle_through_the_mug_wall_is_rejected_once_the_overlap_exceeds_the_tolerance() {
    let (spoon, mug) = spoon_and_mug();
    let settings = JudgeSettings::default();
    let drop = settings.raw().drop_height;
    // 1.5 mm under the rim: the way out over the rim is sheet + 1.5 mm > 3 mm.
    let (pose, sheet) = spoon_handle_through_the_wall(&spoon, &mug, 0.0015, drop);
    let expected = sheet + 0.0015;
    assert!((handle_overlap(&spoon, &mug, &pose, drop) - expected).abs() < 2e-4);
    let j = StabilityJudge::new(settings);
    let v = j.judge(Some(&mug), &spoon, &pose, &Trial::nominal()).unwrap();
    match v.reason {
        Reason::Penetration { depth, tolerance } => {
            assert!((depth - expected).abs() < 2e-4 && depth > tolerance, "{v:?}")
        }
        other => panic!("expected penetration, got {other:?}"),
    }
    // 0.5 mm under the rim it overlaps less (sheet + 0.5 mm): within the tolerance, caught by the
    // thin-piece limit (the test above) and also by a tolerance under the sheet.
    let (pose, _) = spoon_handle_through_the_wall(&spoon, &mug, 0.0005, drop);
    let tight = regrasp::sim::RawJudgeSettings {
        penetration_tolerance: 0.5 * sheet,
        ..Default::default()
    }
    .validate(None)
    .unwrap();
    let v = StabilityJudge::new(tight)
        .judge(Some(&mug), &spoon, &pose, &Trial::nominal())
        .unwrap();
    match v.reason {
        Reason::Penetration { depth, .. } => assert!((depth - (sheet + 0.0005)).abs() < 2e-4, "{v:?}"),
        other => panic!("expected penetration, got {other:?}"),
    }
}

/// A fork in its own resting pose on the table rests on its 6 mm neck and its handle end; rapier
/// keeps it rocking a few degrees in place for the whole horizon. That is stable (`rocking`), and
/// only the rocking rule makes it so.
#[test]
fn a_fork_rocking_in_place_on_the_table_is_stable_only_by_the_rocking_rule() {
    use regrasp::shapes::{Category, Split, build};
    let fork = build(Category::Fork, Split::Train, 5).unwrap();
    let judge = StabilityJudge::new(JudgeSettings::default());
    let v = judge.judge(None, &fork, &Pose::identity(), &Trial::nominal()).unwrap();
    assert!(v.stable, "{:?}", v.reason);
    assert_eq!(v.reason, Reason::Rocking);
    let strict = JudgeSettings::from_toml("rocking_max_translation = 0.0", None).unwrap();
    let v = StabilityJudge::new(strict)
        .judge(None, &fork, &Pose::identity(), &Trial::nominal())
        .unwrap();
    assert_eq!(v.reason, Reason::NotSettled);
}
