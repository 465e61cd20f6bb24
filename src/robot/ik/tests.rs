//! Tests of `robot::ik`.

use super::*;

fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[test]
fn known_configuration_is_among_eight_solutions() {
    let k = Ur5Kinematics::default();
    let q = [0.3, -1.2, 1.1, -0.4, 0.9, 2.0];
    let x = k.flange_in_base(&q);
    let sols = ur5_ik(&k, &x).expect("reachable");
    assert_eq!(sols.len(), 8);
    for s in sols.as_slice() {
        let (dp, dr) = pose_error(&k.flange_in_base(s), &x);
        assert!(dp < 1e-12 && dr < 1e-12, "{s:?}: {dp} m {dr} rad");
    }
    let branch = IkBranch::of(&k, &q);
    let on = sols.on_branch(branch).expect("own branch");
    assert!(on.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-12), "{on:?}");
    let distinct: std::collections::HashSet<IkBranch> = sols.branches().iter().copied().collect();
    assert_eq!(distinct.len(), 8);
}

#[test]
fn equivalents_stay_inside_limits() {
    assert_eq!(nearest_equivalent(3.0, -3.0, -TAU, TAU), Some(3.0 - TAU));
    assert_eq!(nearest_equivalent(3.0, 2.0, -TAU, TAU), Some(3.0));
    assert_eq!(nearest_equivalent(3.0, 0.0, -1.0, 1.0), None);
    assert_eq!(nearest_equivalent(0.5, 100.0, -TAU, TAU), Some(0.5));
    assert_eq!(nearest_equivalent(-0.5, 100.0, -TAU, TAU), Some(-0.5 + TAU));
    assert!((wrap_to_pi(-PI) - PI).abs() < 1e-15);
    assert!((wrap_to_pi(3.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
}
