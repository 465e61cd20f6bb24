//! UR5 kinematics: closed-form IK of one pose (all solutions; target ≤ 5 µs), the nearest
//! solution inside the limits, forward kinematics and the link poses of the collision model.
//! Inputs come from a fixed seed, outside the timed closures.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::Rng;
use regrasp::geometry::Pose;
use regrasp::robot::Joints;
use regrasp::robot::ik::ur5_ik;
use regrasp::robot::model::RobotModel;
use std::f64::consts::TAU;
use std::hint::black_box;

fn kinematics(c: &mut Criterion) {
    let model = RobotModel::ur5();
    let kin = model.kinematics;
    let mut rng = regrasp::seed::rng(4, "bench-kinematics", 0);
    let qs: Vec<Joints> = (0..1024)
        .map(|_| std::array::from_fn(|_| rng.random_range(-TAU..TAU)))
        .collect();
    let poses: Vec<Pose> = qs.iter().map(|q| kin.flange_in_base(q)).collect();

    // One pose per iteration, cycling through 1024 random reachable poses.
    let mut i = 0;
    c.bench_function("robot/ik/one_pose", |b| {
        b.iter(|| {
            i = (i + 1) % poses.len();
            ur5_ik(&kin, black_box(&poses[i]))
        })
    });
    let mut i = 0;
    c.bench_function("robot/ik_nearest/one_pose", |b| {
        b.iter(|| {
            i = (i + 1) % poses.len();
            model.ik_nearest(black_box(&poses[i]), black_box(&qs[(i + 1) % qs.len()]))
        })
    });
    let mut i = 0;
    c.bench_function("robot/fk/one_config", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            kin.flange_in_base(black_box(&qs[i]))
        })
    });
    let mut i = 0;
    c.bench_function("robot/link_poses/8_links", |b| {
        b.iter(|| {
            i = (i + 1) % qs.len();
            model.link_poses_in_base(black_box(&qs[i]))
        })
    });
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
