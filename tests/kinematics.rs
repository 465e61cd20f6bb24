//! UR5 kinematics end to end: the URDF against `k`'s forward kinematics, the closed-form IK
//! round trip on random poses, singular and unreachable poses, solution choice, branch keeping
//! along paths, and bad URDF files.

use rand::Rng;
use regrasp::geometry::Pose;
use regrasp::robot::Joints;
use regrasp::robot::ik::{IkBranch, IkError, REACH_TOLERANCE, Unreachable, WRIST_SINGULAR_EPS, ur5_ik, wrap_to_pi};
use regrasp::robot::kinematics::Ur5Kinematics;
use regrasp::robot::model::{ChainDefect, ModelError, RobotModel, UR5_URDF};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// Translation error (m) and rotation error (rad) between two poses.
fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

/// Largest joint difference modulo 2π (rad).
fn joint_gap(a: &Joints, b: &Joints) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| wrap_to_pi(x - y).abs())
        .fold(0.0, f64::max)
}

fn random_q(rng: &mut impl Rng) -> Joints {
    std::array::from_fn(|_| rng.random_range(-TAU..TAU))
}

/// The one adapter between k's nalgebra 0.30 and the crate's nalgebra 0.35.
fn from_k(p: &k::Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion().coords;
    Pose::from_parts(
        nalgebra::Translation3::new(t.x, t.y, t.z),
        nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

#[test]
fn our_fk_and_link_poses_agree_with_k_on_the_urdf() {
    let robot = urdf_rs::read_from_string(UR5_URDF).unwrap();
    let chain: k::Chain<f64> = k::Chain::from(&robot);
    assert_eq!(chain.dof(), 6);
    let model = RobotModel::ur5();
    let mut rng = regrasp::seed::rng(4, "kinematics-k", 0);
    for _ in 0..1000 {
        let q = random_q(&mut rng);
        chain.set_joint_positions(&q).unwrap();
        chain.update_transforms();
        let ours = model.link_poses_in_base(&q);
        for (link, pose) in model.links.iter().zip(&ours) {
            let node = chain
                .find_link(&link.name)
                .unwrap_or_else(|| panic!("k has no link {}", link.name));
            let theirs = from_k(&node.world_transform().unwrap());
            let (dp, dr) = pose_error(pose, &theirs);
            assert!(dp < 1e-12 && dr < 1e-12, "{} at {q:?}: {dp:e} m, {dr:e} rad", link.name);
        }
        let tool0 = from_k(&chain.find_link("tool0").unwrap().world_transform().unwrap());
        let (dp, dr) = pose_error(&model.flange_in_base(&q), &tool0);
        assert!(dp < 1e-12 && dr < 1e-12, "flange at {q:?}: {dp:e} m, {dr:e} rad");
    }
}

#[test]
fn fk_of_every_ik_solution_is_the_pose_on_100000_random_poses() {
    let kin = Ur5Kinematics::default();
    let mut rng = regrasp::seed::rng(4, "kinematics-ik", 0);
    let (mut worst_p, mut worst_r, mut worst_q, mut solutions) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for _ in 0..100_000 {
        let q = random_q(&mut rng);
        let x = kin.flange_in_base(&q);
        let sols = ur5_ik(&kin, &x).unwrap_or_else(|e| panic!("{q:?}: {e}"));
        solutions += sols.len();
        for (s, label) in sols.as_slice().iter().zip(sols.branches()) {
            assert!(s.iter().all(|v| *v > -PI && *v <= PI), "{s:?} not wrapped");
            // Branch labels are intrinsic: they can be read back off the joint vector.
            assert_eq!(IkBranch::of(&kin, s), *label, "{s:?}");
            let (dp, dr) = pose_error(&kin.flange_in_base(s), &x);
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
            assert!(
                dp <= 1e-9 && dr <= 1e-9,
                "q = {q:?}: solution {s:?} misses by {dp:e} m, {dr:e} rad"
            );
        }
        // The sampled configuration itself is one of the solutions (mod 2π), on its own branch.
        let own = sols
            .on_branch(IkBranch::of(&kin, &q))
            .unwrap_or_else(|| panic!("{q:?}: no solution on its branch"));
        let gap = joint_gap(&own, &q);
        worst_q = worst_q.max(gap);
        assert!(
            gap < 1e-6,
            "q = {q:?}: own-branch solution {own:?} differs by {gap:e} rad"
        );
    }
    // A random pose is reachable on its own branch and usually on a few others (the elbow pair
    // of each shoulder/wrist branch exists together), so there are between 2 and 8 solutions.
    assert!(solutions >= 200_000, "{solutions} solutions");
    eprintln!("worst: {worst_p:e} m, {worst_r:e} rad, joint gap {worst_q:e} rad, {solutions} solutions");
}

#[test]
fn wrist_singular_poses_keep_the_current_wrist_angle() {
    let model = RobotModel::ur5();
    for q5 in [0.0, PI, 1e-13, -PI + 1e-14] {
        let q = [0.4, -1.3, 1.2, -0.9, q5, 0.7];
        let x = model.flange_in_base(&q);
        let sols = ur5_ik(&model.kinematics, &x).unwrap();
        for s in sols.as_slice() {
            let (dp, dr) = pose_error(&model.flange_in_base(s), &x);
            assert!(dp < 1e-9 && dr < 1e-9, "q5 = {q5}: {s:?}: {dp:e} m {dr:e} rad");
        }
        // On q's shoulder branch θ5 ≈ 0 or π, the two wrist branches coincide and θ6 = 0 for the
        // plain solver: one solution per elbow branch.
        let singular: Vec<&Joints> = sols.as_slice().iter().filter(|s| s[4].sin().abs() < 1e-9).collect();
        assert!(!singular.is_empty() && singular.len() <= 2, "q5 = {q5}: {singular:?}");
        assert!(singular.iter().all(|s| s[5] == 0.0), "{singular:?}");
        // ... and the current θ6 when choosing the nearest solution, which is then q itself.
        let near = model.ik_nearest(&x, &q).unwrap();
        assert!(joint_gap(&near, &q) < 1e-6, "q5 = {q5}: {near:?} vs {q:?}");
    }
    const { assert!(WRIST_SINGULAR_EPS < 1e-9) };
}

#[test]
fn shoulder_and_elbow_singular_poses_are_solved() {
    let model = RobotModel::ur5();
    // Shoulder: θ2 = −π/2, θ3 = 0, θ2 + θ3 + θ4 = 0 puts the wrist-3 centre right above the
    // shoulder, d4 from the base axis, where the two θ1 branches meet.
    let shoulder = [0.3, -FRAC_PI_2, 0.0, FRAC_PI_2, 1.0, 0.5];
    // Elbow: θ3 = 0 (stretched) and θ3 = π (folded).
    let stretched = [-1.0, -0.3, 0.0, 0.5, -1.2, 2.0];
    let folded = [-1.0, -0.3, PI, 0.5, -1.2, 2.0];
    for q in [shoulder, stretched, folded] {
        let x = model.flange_in_base(&q);
        let sols = ur5_ik(&model.kinematics, &x).unwrap_or_else(|e| panic!("{q:?}: {e}"));
        assert!(sols.len() < 8, "{q:?}: branches merge, {} solutions", sols.len());
        for s in sols.as_slice() {
            let (dp, dr) = pose_error(&model.flange_in_base(s), &x);
            assert!(dp < 1e-9 && dr < 1e-9, "{q:?}: {s:?}: {dp:e} m {dr:e} rad");
        }
        let near = model.ik_nearest(&x, &q).unwrap();
        assert!(joint_gap(&near, &q) < 1e-6, "{near:?} vs {q:?}");
    }
}

#[test]
fn near_singular_poses_are_still_met_to_1e_9() {
    let model = RobotModel::ur5();
    let base = [0.7, -2.0, 1.4, 0.3, 0.8, -2.5];
    let mut cases = Vec::new();
    for eps in [1e-5, 1e-8, 1e-11, 1e-14] {
        let mut q = base;
        q[4] = eps; // wrist
        cases.push(q);
        q = base;
        q[2] = eps; // elbow stretched
        cases.push(q);
        q[2] = PI - eps; // elbow folded
        cases.push(q);
        q = [0.3, -FRAC_PI_2, 0.0, FRAC_PI_2 + eps, 1.0, 0.5]; // shoulder
        cases.push(q);
    }
    for q in cases {
        let x = model.flange_in_base(&q);
        let sols = ur5_ik(&model.kinematics, &x).unwrap_or_else(|e| panic!("{q:?}: {e}"));
        for s in sols.as_slice() {
            let (dp, dr) = pose_error(&model.flange_in_base(s), &x);
            assert!(dp <= 1e-9 && dr <= 1e-9, "{q:?}: {s:?}: {dp:e} m {dr:e} rad");
        }
        let near = model.ik_nearest(&x, &q).unwrap();
        assert!(joint_gap(&near, &q) < 1e-4, "{near:?} vs {q:?}");
    }
}

#[test]
fn unreachable_and_non_finite_poses_are_typed_errors() {
    let kin = Ur5Kinematics::default();
    let far = Pose::translation(1.5, 0.2, 0.3);
    match ur5_ik(&kin, &far) {
        Err(IkError::Unreachable {
            reason: Unreachable::OutOfReach { distance, maximum, .. },
        }) => assert!(distance > maximum, "{distance} vs {maximum}"),
        other => panic!("{other:?}"),
    }
    // Flange z up at 0.5 m on the base axis: the wrist centre is on the axis, inside d4.
    let on_axis = Pose::translation(0.0, 0.0, 0.5);
    let e = ur5_ik(&kin, &on_axis).unwrap_err();
    assert!(
        matches!(
            e,
            IkError::Unreachable {
                reason: Unreachable::WristNearBaseAxis { .. }
            }
        ),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "pose unreachable: wrist centre is 0.0000 m from the base axis, expected at least d4 = 0.1091 m"
    );
    let mut nan = Pose::translation(0.3, 0.2, 0.1);
    nan.translation.vector.y = f64::NAN;
    let e = ur5_ik(&kin, &nan).unwrap_err();
    assert_eq!(
        e.to_string(),
        "flange_in_base translation[1] = NaN, expected a finite number"
    );
    let model = RobotModel::ur5();
    let x = model.flange_in_base(&[0.1, -1.0, 1.0, 0.0, 1.0, 0.0]);
    let e = model
        .ik_nearest(&x, &[0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(
        matches!(
            e,
            IkError::NotFinite {
                field: "current joints",
                index: 1,
                ..
            }
        ),
        "{e:?}"
    );
    const { assert!(REACH_TOLERANCE <= 1e-9) };
}

#[test]
fn nearest_solution_uses_two_pi_equivalents_inside_the_limits() {
    let model = RobotModel::ur5();
    // A configuration beyond ±π on three joints, still inside ±2π.
    let q = [4.0, -1.1, 1.3, -4.5, 1.0, 5.5];
    model.check_limits(&q).unwrap();
    let x = model.flange_in_base(&q);
    let near = model.ik_nearest(&x, &q).unwrap();
    assert!(
        near.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-6),
        "{near:?} vs {q:?}"
    );
    // Slightly off q, still the same representative.
    let current = q.map(|v| v + 0.05);
    let near = model.ik_nearest(&x, &current).unwrap();
    assert!(near.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-6), "{near:?}");
    // `ik` lists each solution once, inside the limits, and the nearest is among them mod 2π.
    let all = model.ik(&x).unwrap();
    assert_eq!(all.len(), 8);
    assert!(all.iter().all(|s| model.check_limits(s).is_ok()));
    assert!(all.iter().any(|s| joint_gap(s, &q) < 1e-6));

    // Narrow limits on the wrist: solutions whose θ5 has no equivalent inside are dropped.
    let mut narrow = model.clone();
    narrow.limits.lower[4] = q[4] - 0.01;
    narrow.limits.upper[4] = q[4] + 0.01;
    let kept = narrow.ik(&x).unwrap();
    assert!(!kept.is_empty() && kept.len() < 8, "{kept:?}");
    assert!(kept.iter().all(|s| narrow.check_limits(s).is_ok()));
    assert!(kept.iter().any(|s| joint_gap(s, &q) < 1e-6));
    narrow.limits.lower[4] = 1e-4;
    narrow.limits.upper[4] = 2e-4;
    assert!(matches!(narrow.ik(&x), Err(IkError::OutsideLimits { solutions: 8 })));
    let e = narrow.ik_nearest(&x, &q).unwrap_err();
    assert_eq!(e.to_string(), "all 8 ik solutions lie outside the joint limits");
}

#[test]
fn a_path_stays_on_the_start_branch_and_moves_continuously() {
    let model = RobotModel::ur5();
    let start = [0.2, -1.4, 1.6, -1.8, -1.57, 0.3];
    let from = model.flange_in_base(&start);
    let to = Pose::from_parts(
        (from.translation.vector + nalgebra::Vector3::new(0.15, -0.25, 0.1)).into(),
        from.rotation * nalgebra::UnitQuaternion::from_euler_angles(0.3, -0.2, 0.8),
    );
    let poses: Vec<Pose> = (0..=50).map(|i| from.lerp_slerp(&to, i as f64 / 50.0)).collect();
    let path = model.ik_path(&poses, &start).unwrap();
    let branch = IkBranch::of(&model.kinematics, &start);
    let mut previous = start;
    for (q, x) in path.iter().zip(&poses) {
        assert_eq!(IkBranch::of(&model.kinematics, q), branch);
        let (dp, dr) = pose_error(&model.flange_in_base(q), x);
        assert!(dp < 1e-9 && dr < 1e-9);
        let step = q.iter().zip(&previous).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(step < 0.1, "jump of {step} rad at {q:?}");
        previous = *q;
    }
    // The other elbow branch exists at every pose but is never taken.
    let mut other = branch;
    other.elbow = match branch.elbow {
        regrasp::robot::ik::BranchSign::Plus => regrasp::robot::ik::BranchSign::Minus,
        _ => regrasp::robot::ik::BranchSign::Plus,
    };
    assert!(model.ik_on_branch(&to, other, &start).is_ok());
    // A pose out of reach names its index in the path.
    let mut bad = poses.clone();
    bad[7] = Pose::translation(2.0, 0.0, 0.0);
    let e = model.ik_path(&bad, &start).unwrap_err();
    assert!(matches!(e, IkError::PathPoint { index: 7, .. }), "{e:?}");
}

/// The embedded URDF with one substring replaced (which must exist).
fn edited(from: &str, to: &str) -> String {
    assert!(UR5_URDF.contains(from), "{from}");
    UR5_URDF.replacen(from, to, 1)
}

#[test]
fn bad_urdfs_are_named_errors() {
    let check = |text: &str| RobotModel::from_urdf_str(text, "bad.urdf").unwrap_err();

    // A missing joint leaves a second root link.
    let start = UR5_URDF.find("<joint name=\"elbow_joint\"").unwrap();
    let end = start + UR5_URDF[start..].find("</joint>").unwrap() + "</joint>".len();
    let missing = format!("{}{}", &UR5_URDF[..start], &UR5_URDF[end..]);
    let e = check(&missing);
    assert!(
        matches!(&e, ModelError::NotAChain { link, defect: ChainDefect::SecondRoot, .. } if link == "forearm_link"),
        "{e:?}"
    );
    assert!(e.to_string().starts_with("bad.urdf: link `forearm_link`"), "{e}");

    let e = check(&edited(
        "<joint name=\"wrist_1_joint\" type=\"revolute\">",
        "<joint name=\"wrist_1_joint\" type=\"prismatic\">",
    ));
    assert!(
        matches!(&e, ModelError::JointType { joint, .. } if joint == "wrist_1_joint"),
        "{e:?}"
    );

    let e = check(&edited("<origin xyz=\"-0.39225 0 0\"", "<origin xyz=\"NaN 0 0\""));
    assert!(
        matches!(&e, ModelError::NotFinite { element, field: "origin xyz", .. } if element == "wrist_1_joint"),
        "{e:?}"
    );

    // A wrong link length moves the forearm off the DH chain.
    let e = check(&edited("<origin xyz=\"-0.425 0 0\"", "<origin xyz=\"-0.5 0 0\""));
    assert!(
        matches!(&e, ModelError::ChainMismatch { joint, link, .. } if joint == "elbow_joint" && link == "forearm_link"),
        "{e:?}"
    );

    let e = check(&edited(
        "<geometry><capsule radius=\"0.05\" length=\"0.39225\"/></geometry>",
        "<geometry><mesh filename=\"forearm.stl\"/></geometry>",
    ));
    assert!(
        matches!(&e, ModelError::BadGeometry { link, index: 0, .. } if link == "forearm_link"),
        "{e:?}"
    );

    let e = check(&edited(
        "effort=\"28\" velocity=\"3.141592653589793\"",
        "effort=\"28\" velocity=\"0\"",
    ));
    assert!(
        matches!(&e, ModelError::BadLimit { joint, field: "limit velocity", .. } if joint == "wrist_1_joint"),
        "{e:?}"
    );

    assert!(matches!(check("<robot name=\"x\"><link"), ModelError::Parse { .. }));
    let e = RobotModel::from_urdf_file("/nonexistent/ur5.urdf").unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }), "{e:?}");
    let from_file = RobotModel::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/config/ur5.urdf")).unwrap();
    assert_eq!(from_file, RobotModel::ur5());
}
