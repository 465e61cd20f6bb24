//! Collision queries: one arm configuration (arm + gripper + self-collision) against a 3-object
//! scene built from rendered partial clouds, the gripper alone, and obstacle construction, for
//! both obstacle representations. Before timing, prints how conservative each representation is
//! on the scenes of `config/scenes` (the figures quoted in `robot::obstacles`' module doc).
//!
//! Scene: the mug and spoon of `spoon-in-mug.toml` and the bowl of `fork-on-bowl.toml` moved
//! 0.2 m along +y, each rendered by its scene's cameras (D435 noise, fixed seed).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Point3, Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use regrasp::geometry::{Frame, PointCloud, Pose, glam_adapter};
use regrasp::robot::Joints;
use regrasp::robot::collision::{CollisionModel, CollisionSettings};
use regrasp::robot::gripper::Gripper;
use regrasp::robot::model::{RobotModel, default_base_in_world};
use regrasp::robot::obstacles::{CollisionScene, Obstacle, ObstacleSettings, Representation};
use regrasp::shapes::Shape;
use regrasp::sim::{DepthCamera, Scene};
use std::hint::black_box;
use std::path::Path;

/// One rendered object: its id, ground-truth shape and pose (for the conservativeness figures
/// only), and its fused partial cloud in the world.
struct Rendered {
    id: String,
    shape: Shape,
    object_in_world: Pose,
    cloud_in_world: PointCloud,
}

fn render_scene(file: &str, shift: [f64; 3], seed: u64) -> Vec<Rendered> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenes").join(file);
    let scene = Scene::load(&path).expect("scene file loads");
    let shapes = scene.build_shapes().expect("scene shapes build");
    let poses: Vec<Pose> = scene.objects.iter().map(|o| o.object_in_world).collect();
    let objects: Vec<(&Shape, Pose)> = shapes.iter().zip(poses.iter().copied()).collect();
    let cameras: Vec<Pose> = scene.cameras.iter().map(|c| c.camera_in_world).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let clouds = regrasp::sim::render_object_clouds(&objects, scene.table, &cameras, &DepthCamera::d435(), &mut rng)
        .expect("renders");
    let shift_in_world = Pose::from_parts(
        Translation3::new(shift[0], shift[1], shift[2]),
        UnitQuaternion::identity(),
    );
    scene
        .objects
        .iter()
        .zip(shapes)
        .zip(clouds)
        .map(|((o, shape), cloud)| Rendered {
            id: o.id.clone(),
            shape,
            object_in_world: shift_in_world * o.object_in_world,
            cloud_in_world: cloud.transformed(&shift_in_world, Frame::world()),
        })
        .collect()
}

fn three_objects() -> Vec<Rendered> {
    let mut objects = render_scene("spoon-in-mug.toml", [0.0; 3], 1);
    let bowl = render_scene("fork-on-bowl.toml", [0.0, 0.2, 0.0], 2)
        .into_iter()
        .find(|r| r.id == "bowl")
        .expect("fork-on-bowl has a bowl");
    objects.push(bowl);
    objects
}

fn settings(representation: Representation) -> ObstacleSettings {
    ObstacleSettings {
        representation,
        ..ObstacleSettings::default()
    }
}

/// Prints, per scene object and representation: the fraction of ground-truth mesh vertices inside
/// the volume (must be 1), and the fraction of the volume that lies farther than the margin from
/// the true solid (wrongly occupied space), with the volume itself.
fn print_conservativeness() {
    let scenes: Vec<Vec<Rendered>> = [
        ("spoon-in-mug.toml", 11),
        ("fork-on-bowl.toml", 12),
        ("hammer-on-box.toml", 13),
    ]
    .into_iter()
    .map(|(file, seed)| render_scene(file, [0.0; 3], seed))
    .collect();
    for representation in [Representation::HeightColumns, Representation::ConvexHull] {
        let s = settings(representation);
        for objects in &scenes {
            let obstacles: Vec<Obstacle> = objects
                .iter()
                .map(|r| Obstacle::from_cloud(r.id.as_str(), &r.cloud_in_world, &s).expect("obstacle builds"))
                .collect();
            for (r, o) in objects.iter().zip(&obstacles) {
                print_object(representation, r, o, &obstacles, s.margin);
            }
        }
    }
}

fn print_object(representation: Representation, r: &Rendered, o: &Obstacle, all: &[Obstacle], margin: f64) {
    let verts: Vec<Point3<f64>> = r.shape.mesh.vertices.iter().map(|v| r.object_in_world * v).collect();
    let covered = verts.iter().filter(|v| o.contains_point(v)).count();
    let by_any = verts.iter().filter(|v| all.iter().any(|a| a.contains_point(v))).count();
    // The true solid as parry hulls of its convex parts.
    let parts: Vec<parry3d::shape::SharedShape> = r
        .shape
        .parts
        .iter()
        .filter_map(|p| {
            let pts: Vec<_> = p
                .vertices
                .iter()
                .map(|v| glam_adapter::to_glam_point(&(r.object_in_world * v)))
                .collect();
            parry3d::shape::SharedShape::convex_hull(&pts)
        })
        .collect();
    let (lo, hi) = o.bounds();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (mut inside, mut excess) = (0usize, 0usize);
    let samples = 20_000;
    for _ in 0..samples {
        let p = Point3::new(
            rng.random_range(lo.x..hi.x),
            rng.random_range(lo.y..hi.y),
            rng.random_range(lo.z..hi.z),
        );
        if !o.contains_point(&p) {
            continue;
        }
        inside += 1;
        let gp = glam_adapter::to_glam_point(&p);
        let near_truth = parts
            .iter()
            .any(|sh| sh.distance_to_point(&parry3d::math::Pose3::IDENTITY, gp, true) as f64 <= margin + 1e-9);
        if !near_truth {
            excess += 1;
        }
    }
    let volume = (hi - lo).iter().product::<f64>() * inside as f64 / samples as f64;
    println!(
        "conservativeness {representation:?} {:>7}: {} points, {:>3} parts, mesh vertices inside its volume \
         {covered}/{n} ({:.3}), inside any obstacle {by_any}/{n} ({:.3}); volume {:.3} l, of it farther than \
         the margin from the true solid {:.3}",
        r.id,
        r.cloud_in_world.len(),
        o.part_count(),
        covered as f64 / verts.len() as f64,
        by_any as f64 / verts.len() as f64,
        volume * 1000.0,
        excess as f64 / inside.max(1) as f64,
        n = verts.len(),
    );
}

/// Collision-free configurations over and around the scene, from a fixed seed: the TCP pointing
/// down with random wrist turns, or random joint vectors, kept when free.
fn free_configurations(model: &CollisionModel, scene: &CollisionScene, n: usize) -> Vec<Joints> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut out = Vec::new();
    while out.len() < n {
        let q: Joints = std::array::from_fn(|_| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI));
        if model.check(&q, 0.085, None, scene).is_ok() {
            out.push(q);
        }
    }
    out
}

fn collision(c: &mut Criterion) {
    print_conservativeness();
    let objects = three_objects();
    let model = CollisionModel::new(
        RobotModel::ur5(),
        Gripper::robotiq_2f85(),
        default_base_in_world(),
        CollisionSettings::default(),
    );
    println!(
        "self-collision pairs tested {}, disabled {:?}",
        model.self_pair_count(),
        model.disabled_pairs()
    );
    // TCP pointing down 0.26 m over the table between the mug and the bowl.
    let (pi, half_pi) = (std::f64::consts::PI, std::f64::consts::FRAC_PI_2);
    let above: Joints = [pi, -1.9, 1.9, -half_pi, -half_pi, 0.0];
    for (name, representation) in [
        ("columns", Representation::HeightColumns),
        ("hull", Representation::ConvexHull),
    ] {
        let s = settings(representation);
        let scene = CollisionScene::from_clouds(objects.iter().map(|r| (r.id.as_str(), &r.cloud_in_world)), &s)
            .expect("obstacles build");
        assert!(
            model.check(&above, 0.085, None, &scene).is_ok(),
            "the benchmark pose must be free"
        );
        c.bench_function(&format!("collision/check_free_above/3-objects-{name}"), |b| {
            b.iter(|| model.check(black_box(&above), 0.085, None, black_box(&scene)))
        });
        let qs = free_configurations(&model, &scene, 64);
        let mut k = 0;
        c.bench_function(&format!("collision/check_free_random/3-objects-{name}"), |b| {
            b.iter(|| {
                k = (k + 1) % qs.len();
                model.check(black_box(&qs[k]), 0.085, None, black_box(&scene))
            })
        });
        // The gripper alone around the mug (ignored) next to the spoon and bowl.
        let tcp_in_world = Pose::from_parts(
            Translation3::new(0.0, 0.0, 0.12),
            UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), pi),
        );
        c.bench_function(&format!("collision/gripper/3-objects-{name}"), |b| {
            b.iter(|| model.gripper_collision(black_box(&tcp_in_world), 0.085, black_box(&scene), Some("mug")))
        });
        let mug = &objects[0].cloud_in_world;
        c.bench_function(&format!("collision/obstacle_build/{name}/{}pts", mug.len()), |b| {
            b.iter(|| Obstacle::from_cloud("mug", black_box(mug), &s))
        });
    }
    c.bench_function("collision/model_build/ur5-2f85", |b| {
        b.iter(|| {
            CollisionModel::new(
                RobotModel::ur5(),
                Gripper::robotiq_2f85(),
                default_base_in_world(),
                CollisionSettings::default(),
            )
        })
    });
}

criterion_group!(benches, collision);
criterion_main!(benches);
