//! Grasp synthesis: at least 50 valid grasps (antipodal pairs, 36 approaches, own-cloud sweep,
//! gripper collision, IK and arm collision at pre-grasp and grasp) on a 1024-point partial cloud
//! of a test mug resting on the table, rendered by the virtual D435 (target ≤ 100 ms); the same
//! without footprint pinches (`antipodal-only`) as the in-process baseline of their cost.

use criterion::{Criterion, criterion_group, criterion_main};
use regrasp::eval::grasp::{GraspEvalOptions, render_eval_object};
use regrasp::geometry::farthest_point_sample;
use regrasp::grasp::{GraspContext, antipodal, synthesize};
use regrasp::robot::obstacles::CollisionScene;
use regrasp::shapes::Category;
use std::hint::black_box;

fn grasp(c: &mut Criterion) {
    let options = GraspEvalOptions::default();
    let mut cases = Vec::new();
    for (category, seed) in [(Category::Mug, 1u64), (Category::Bowl, 2), (Category::Box, 3)] {
        let object = render_eval_object(category, 0, seed, &options).expect("test object renders");
        let idx = farthest_point_sample(&object.cloud_in_world.points, 1024);
        let cloud = object.cloud_in_world.select(&idx);
        cases.push((category, object.object_in_world, cloud));
    }
    let context = GraspContext::default_2f85();
    let scene = CollisionScene::default();
    for (category, object_in_world, cloud) in &cases {
        let found = synthesize(cloud, object_in_world, &context, &scene, None, 50).expect("synthesis runs");
        eprintln!(
            "{}: {} valid grasps from {} pairs ({} candidates checked)",
            category.name(),
            found.grasps.len(),
            found.pairs,
            found.candidates_checked
        );
        c.bench_function(&format!("grasp/synthesize50/{}-1024", category.name()), |b| {
            b.iter(|| synthesize(black_box(cloud), object_in_world, &context, &scene, None, 50))
        });
    }
    let (_, object_in_world, cloud) = &cases[0];
    let mut antipodal_only = GraspContext::default_2f85();
    antipodal_only.settings.edge_pairs = false;
    c.bench_function("grasp/synthesize50/mug-1024-antipodal-only", |b| {
        b.iter(|| synthesize(black_box(cloud), object_in_world, &antipodal_only, &scene, None, 50))
    });
    let in_object = cloud.transformed(&object_in_world.inverse(), regrasp::geometry::Frame::named("object"));
    c.bench_function("grasp/prepare_cloud/mug-1024", |b| {
        b.iter(|| antipodal::PreparedCloud::new(black_box(&in_object), &context.settings))
    });
}

criterion_group!(benches, grasp);
criterion_main!(benches);
