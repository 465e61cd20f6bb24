//! UR5 kinematics: forward kinematics (placeholder until inverse kinematics lands).

use criterion::{Criterion, criterion_group, criterion_main};
use regrasp::robot::kinematics::Ur5Kinematics;
use std::hint::black_box;

fn kinematics(c: &mut Criterion) {
    let k = Ur5Kinematics::default();
    let q = [0.3, -1.2, 1.1, -0.4, 0.9, 2.0];
    c.bench_function("robot/fk", |b| b.iter(|| k.flange_in_base(black_box(&q))));
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
