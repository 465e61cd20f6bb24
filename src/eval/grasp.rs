//! The honest test of grasp synthesis: test objects resting on the table are rendered to partial
//! clouds by the virtual D435, grasps are synthesised on those clouds only, and the best ones are
//! executed in rapier on the objects' TRUE convex parts by simulated finger pads, which close
//! with a limited force and lift the object 0.1 m. Protocol: `docs/grasp.md`.
//!
//! **Owns:** the grasp-evaluation protocol ([`GraspEvalOptions`]), the simulated hand (a
//! kinematic palm, two pads on prismatic joints driven by force-limited velocity motors), the
//! outcome types and the report. **Must not touch:** how grasps are synthesised (it calls
//! [`crate::grasp::synthesize`] on the rendered cloud alone: the meshes go to physics and the
//! camera only), the gripper's geometry (it takes [`crate::robot::gripper::Gripper::shapes`]), files other than the
//! report.
//!
//! **Main types:** [`GraspEvalOptions`], [`GraspEvalReport`], [`ObjectOutcome`], [`GraspTrial`],
//! [`GraspEvalError`]; entry points [`evaluate_grasps`], [`simulate_grasp`].

pub mod sim;

pub use sim::{ObjectBody, simulate_grasp};

use crate::geometry::{Frame, PointCloud, Pose};
use crate::grasp::{Grasp, GraspContext, GraspError, synthesize};
use crate::robot::obstacles::CollisionScene;
use crate::seed;
use crate::shapes::{Category, Shape, ShapeError, Split};
use crate::sim::camera::{CameraError, DepthCamera, RenderScene, Table, camera_looking_at};
use crate::sim::noise::NoiseModel;
use crate::sim::physics::{BodyModel, Material, PhysicsError, TableWorld};
use crate::sim::settings::JudgeSettings;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::Rng as _;
use std::time::Instant;

/// Errors of the grasp evaluation.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GraspEvalError {
    /// A test object could not be built.
    #[error("cannot build test object {category} {index}")]
    Shape {
        /// Its category.
        category: Category,
        /// Its index in the test split.
        index: usize,
        /// The cause.
        #[source]
        source: ShapeError,
    },
    /// An object could not be turned into a rigid body.
    #[error("object `{name}`: no rigid body")]
    Physics {
        /// The object's name.
        name: String,
        /// The cause.
        #[source]
        source: PhysicsError,
    },
    /// An object could not be rendered.
    #[error("object `{name}`: cannot render")]
    Camera {
        /// The object's name.
        name: String,
        /// The cause.
        #[source]
        source: CameraError,
    },
    /// Synthesis refused the object's cloud (too few points, bad settings).
    #[error("object `{name}`: grasp synthesis failed")]
    Grasp {
        /// The object's name.
        name: String,
        /// The cause.
        #[source]
        source: GraspError,
    },
    /// An option is out of range.
    #[error("option `{field}` = {value}, expected {expected}")]
    BadOption {
        /// The option.
        field: &'static str,
        /// The value found.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
}

/// How the evaluation runs. Lengths in metres, forces in newtons, speeds in m/s.
#[derive(Clone, Debug)]
pub struct GraspEvalOptions {
    /// Categories evaluated, in order. Default: all nine.
    pub categories: Vec<Category>,
    /// The split the objects come from. Default [`Split::Test`]; settings are chosen on
    /// [`Split::Train`] objects, figures reported on the test split.
    pub split: Split,
    /// Instances per category (the test split has 3; indices wrap). Default 3.
    pub objects_per_category: usize,
    /// Base seed: object placement, camera noise. Default 0.
    pub seed: u64,
    /// Grasps executed per object, best quality first (the paper's protocol: top 10). Default 10.
    pub top_k: usize,
    /// Synthesis settings and the robot models the checks use.
    pub context: GraspContext,
    /// Physics settings (the judge's integration parameters, table and object friction).
    pub judge: JudgeSettings,
    /// Friction coefficient of the pads (combined with the object's by the judge's rule).
    /// Default 1.0 (rubber).
    pub pad_friction: f64,
    /// Most force each pad's motor applies, N (the 2F-85 grips with 20–235 N). Default 60.
    pub grip_force: f64,
    /// Mass of each finger (pad + finger link), kg. Default 0.08.
    pub finger_mass: f64,
    /// Closing speed of each pad, m/s (the 2F-85 closes at 20–150 mm/s). Default 0.05.
    pub closing_speed: f64,
    /// Approach speed from the pre-grasp, m/s. Default 0.2.
    pub approach_speed: f64,
    /// Lift height, m. Default 0.1.
    pub lift_height: f64,
    /// Lift speed, m/s. Default 0.1.
    pub lift_speed: f64,
    /// Hold time after the lift, s. Default 0.5.
    pub hold_time: f64,
    /// Fraction of the lift the object must follow to count as held. Default 0.8.
    pub held_fraction: f64,
    /// Physics steps per second of the grasp simulation (the judge's 240 Hz lets stiff pad
    /// contacts sink into thin walls). Default 1000.
    pub steps_per_second: u32,
    /// Natural frequency of the contacts in the grasp simulation, Hz (the judge uses 30 Hz,
    /// soft enough for resting bodies, far too soft for a squeezing gripper). Default 200.
    pub contact_frequency: f64,
    /// Damping ratio of those contacts. Default 1.
    pub contact_damping: f64,
    /// Solver iterations of the grasp simulation. Default 8.
    pub solver_iterations: usize,
    /// Clearance the gripper must keep above the table during synthesis, m. Default 0.005 (the
    /// collision scene's default).
    pub table_clearance: f64,
    /// Clearance the fingers and pads must keep above the table during synthesis, m. Default
    /// 0.002 (the collision scene's default).
    pub fingertip_clearance: f64,
    /// Whether the camera adds the D435 noise model. Default true.
    pub camera_noise: bool,
    /// Camera distance to the object's centre, m. Default 0.5.
    pub camera_distance: f64,
    /// Worker threads (results do not depend on it). Default 1.
    pub jobs: usize,
}

impl Default for GraspEvalOptions {
    fn default() -> Self {
        GraspEvalOptions {
            categories: Category::ALL.to_vec(),
            split: Split::Test,
            objects_per_category: 3,
            seed: 0,
            top_k: 10,
            context: GraspContext::default_2f85(),
            judge: JudgeSettings::default(),
            pad_friction: 1.0,
            grip_force: 60.0,
            finger_mass: 0.08,
            closing_speed: 0.05,
            approach_speed: 0.2,
            lift_height: 0.1,
            lift_speed: 0.1,
            hold_time: 0.5,
            held_fraction: 0.8,
            steps_per_second: 1000,
            contact_frequency: 200.0,
            contact_damping: 1.0,
            solver_iterations: 8,
            table_clearance: 0.005,
            fingertip_clearance: 0.002,
            camera_noise: true,
            camera_distance: 0.5,
            jobs: 1,
        }
    }
}

impl GraspEvalOptions {
    fn check(&self) -> Result<(), GraspEvalError> {
        let positive = [
            ("pad_friction", self.pad_friction),
            ("grip_force", self.grip_force),
            ("finger_mass", self.finger_mass),
            ("closing_speed", self.closing_speed),
            ("approach_speed", self.approach_speed),
            ("lift_height", self.lift_height),
            ("lift_speed", self.lift_speed),
            ("camera_distance", self.camera_distance),
            ("contact_frequency", self.contact_frequency),
            ("contact_damping", self.contact_damping),
            ("steps_per_second", self.steps_per_second as f64),
            ("solver_iterations", self.solver_iterations as f64),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(GraspEvalError::BadOption {
                    field,
                    value,
                    expected: "a finite value > 0",
                });
            }
        }
        if !(self.hold_time.is_finite() && self.hold_time >= 0.0) {
            return Err(GraspEvalError::BadOption {
                field: "hold_time",
                value: self.hold_time,
                expected: "a finite value >= 0 s",
            });
        }
        if !(self.held_fraction > 0.0 && self.held_fraction <= 1.0) {
            return Err(GraspEvalError::BadOption {
                field: "held_fraction",
                value: self.held_fraction,
                expected: "0 < value <= 1",
            });
        }
        Ok(())
    }
}

/// One grasp executed in physics.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GraspTrial {
    /// The grasp, object frame.
    pub grasp: Grasp,
    /// Its width, m.
    pub width: f64,
    /// Whether the object followed the lift (rise ≥ held_fraction · lift height).
    pub held: bool,
    /// How far the object's centre of mass rose, m.
    pub rise: f64,
    /// Distance between the pads after closing, m (0 means they closed on nothing).
    pub closed_opening: f64,
    /// How far the object turned from its resting pose by the end of the hold, rad: how far
    /// off a placement would be if the hand put it down as it holds it (a bowl or a box picked
    /// by its rim swings in the pads).
    pub tilt: f64,
}

/// Everything measured on one test object.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ObjectOutcome {
    /// The shape's name.
    pub name: String,
    /// Its category.
    pub category: String,
    /// Points in its fused partial cloud.
    pub cloud_points: usize,
    /// Antipodal pairs found on the cloud.
    pub pairs: usize,
    /// Valid grasps synthesised (at most `top_k`).
    pub grasps: usize,
    /// Candidates rejected by each check during synthesis.
    pub rejections: crate::grasp::validity::Rejections,
    /// Wall time of synthesis, s.
    pub synthesis_seconds: f64,
    /// The executed grasps, best first.
    pub trials: Vec<GraspTrial>,
}

impl ObjectOutcome {
    /// Number of executed grasps that held.
    pub fn held(&self) -> usize {
        self.trials.iter().filter(|t| t.held).count()
    }
}

/// Totals of one category (or of all).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct CategoryTotals {
    /// The category's name (`all` for the total).
    pub category: String,
    /// Objects evaluated.
    pub objects: usize,
    /// Objects with at least one valid grasp.
    pub objects_with_grasps: usize,
    /// Grasps executed.
    pub trials: usize,
    /// Grasps that held.
    pub held: usize,
}

impl CategoryTotals {
    /// Fraction of executed grasps that held (`None` when none was executed).
    pub fn held_fraction(&self) -> Option<f64> {
        (self.trials > 0).then(|| self.held as f64 / self.trials as f64)
    }

    fn add(&mut self, o: &ObjectOutcome) {
        self.objects += 1;
        self.objects_with_grasps += usize::from(!o.trials.is_empty());
        self.trials += o.trials.len();
        self.held += o.held();
    }
}

/// The evaluation's results.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GraspEvalReport {
    /// Base seed.
    pub seed: u64,
    /// Grasps executed per object.
    pub top_k: usize,
    /// Per-object outcomes, categories in option order, instances in index order.
    pub objects: Vec<ObjectOutcome>,
    /// Totals per category, in option order.
    pub categories: Vec<CategoryTotals>,
    /// Totals over all objects.
    pub overall: CategoryTotals,
    /// The protocol's parameters, for the record.
    pub protocol: serde_json::Value,
}

/// The pose at which a test object rests on the table: dropped in its canonical pose (lowest
/// point at z = 0) with a seeded yaw and a seeded offset of at most 5 cm from the world origin,
/// then left to settle for 1 s in the judge's physics.
pub fn resting_pose(shape: &Shape, judge: &JudgeSettings, seed: u64) -> Result<Pose, GraspEvalError> {
    let mut rng = seed::rng(seed, "grasp-eval/place", 0);
    let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let (x, y) = (rng.random_range(-0.05..0.05), rng.random_range(-0.05..0.05));
    settle_on_table(
        shape,
        judge,
        &UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        x,
        y,
        1.0,
    )
}

/// Where `shape` comes to rest on the table (plane z = 0) when let go 1 mm above it in
/// `rotation` with its lowest point over (x, y), world frame, after `seconds` in the judge's
/// physics.
pub fn settle_on_table(
    shape: &Shape,
    judge: &JudgeSettings,
    rotation: &UnitQuaternion<f64>,
    x: f64,
    y: f64,
    seconds: f64,
) -> Result<Pose, GraspEvalError> {
    let model = BodyModel::new(shape).map_err(|source| GraspEvalError::Physics {
        name: shape.name.clone(),
        source,
    })?;
    let start = shape.pose_with_lowest_point_at(rotation, x, y, 0.001);
    let mut world = TableWorld::new(judge, 1.0);
    let material = Material {
        friction: judge.raw().friction_object,
        mass_scale: 1.0,
    };
    let h = world.add_dynamic(&model, &start, material);
    let steps = (judge.steps_per_second() as f64 * seconds).round() as usize;
    for _ in 0..steps {
        world.step();
    }
    Ok(world.pose(h))
}

/// The camera poses around a point: three views `distance` from it, 45° above the table, 120°
/// apart in azimuth, starting at a seeded azimuth.
pub(crate) fn cameras_around(center: &Point3<f64>, distance: f64, seed: u64) -> Vec<Pose> {
    let mut rng = seed::rng(seed, "grasp-eval/cameras", 0);
    let start = rng.random_range(0.0..std::f64::consts::TAU);
    let elevation = std::f64::consts::FRAC_PI_4;
    (0..3)
        .filter_map(|k| {
            let az = start + std::f64::consts::TAU * k as f64 / 3.0;
            let offset =
                Vector3::new(elevation.cos() * az.cos(), elevation.cos() * az.sin(), elevation.sin()) * distance;
            camera_looking_at(&(center + offset), center, &Vector3::z()).ok()
        })
        .collect()
}

/// Runs the evaluation: for every (category, instance) the object is rested, rendered, grasped on
/// its cloud and the top `top_k` grasps are executed in physics. `progress` is called after each
/// object with (objects done, objects in all).
pub fn evaluate_grasps(
    options: &GraspEvalOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<GraspEvalReport, GraspEvalError> {
    options.check()?;
    let jobs: Vec<(Category, usize)> = options
        .categories
        .iter()
        .flat_map(|&c| (0..options.objects_per_category).map(move |i| (c, i)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<std::sync::Mutex<Option<Result<ObjectOutcome, GraspEvalError>>>> =
        jobs.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..options.jobs.max(1).min(jobs.len().max(1)) {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&(category, index)) = jobs.get(k) else {
                        break;
                    };
                    let outcome = evaluate_object(options, category, index, k as u64);
                    if let Ok(mut slot) = results[k].lock() {
                        *slot = Some(outcome);
                    }
                    let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                    progress(n, jobs.len());
                }
            });
        }
    });
    let mut objects = Vec::with_capacity(jobs.len());
    for slot in results {
        let outcome = slot.into_inner().ok().flatten();
        // Every slot is filled: the workers run until the job list is exhausted.
        objects.push(outcome.expect("every job was evaluated")?);
    }
    let mut categories: Vec<CategoryTotals> = options
        .categories
        .iter()
        .map(|c| CategoryTotals {
            category: c.name().to_string(),
            ..CategoryTotals::default()
        })
        .collect();
    let mut overall = CategoryTotals {
        category: "all".into(),
        ..CategoryTotals::default()
    };
    for o in &objects {
        if let Some(t) = categories.iter_mut().find(|t| t.category == o.category) {
            t.add(o);
        }
        overall.add(o);
    }
    let protocol = serde_json::json!({
        "objects_per_category": options.objects_per_category,
        "split": options.split.to_string(),
        "cameras": "3 D435 views, 45 deg elevation, 120 deg apart",
        "camera_distance_m": options.camera_distance,
        "camera_noise": options.camera_noise,
        "table_clearance_m": options.table_clearance,
        "fingertip_clearance_m": options.fingertip_clearance,
        "grasp_settings": options.context.settings,
        "pad_friction": options.pad_friction,
        "object_friction": options.judge.raw().friction_object,
        "friction_combine": format!("{:?}", options.judge.raw().friction_combine),
        "grip_force_n": options.grip_force,
        "finger_mass_kg": options.finger_mass,
        "closing_speed_m_s": options.closing_speed,
        "approach_speed_m_s": options.approach_speed,
        "lift_height_m": options.lift_height,
        "lift_speed_m_s": options.lift_speed,
        "hold_time_s": options.hold_time,
        "held_fraction": options.held_fraction,
        "steps_per_second": options.steps_per_second,
        "contact_frequency_hz": options.contact_frequency,
        "contact_damping_ratio": options.contact_damping,
        "solver_iterations": options.solver_iterations,
    });
    Ok(GraspEvalReport {
        seed: options.seed,
        top_k: options.top_k,
        objects,
        categories,
        overall,
        protocol,
    })
}

/// An evaluation object as the evaluation sees it: the shape (for physics only), its resting pose in the
/// world and its partial cloud fused from the three camera views (world frame), all seeded from
/// `object_seed`.
pub struct RenderedObject {
    /// The true shape.
    pub shape: Shape,
    /// Where it rests, world frame.
    pub object_in_world: Pose,
    /// Its fused partial cloud, world frame.
    pub cloud_in_world: PointCloud,
}

/// Rests instance `index` (wrapping over `options.split`) of `category` on the table and renders
/// it from the three evaluation cameras (see [`resting_pose`] and the protocol in
/// `docs/grasp.md`).
pub fn render_eval_object(
    category: Category,
    index: usize,
    object_seed: u64,
    options: &GraspEvalOptions,
) -> Result<RenderedObject, GraspEvalError> {
    let instance = index % crate::shapes::instance_count(category, options.split).max(1);
    let shape = crate::shapes::build(category, options.split, instance).map_err(|source| GraspEvalError::Shape {
        category,
        index: instance,
        source,
    })?;
    let object_in_world = resting_pose(&shape, &options.judge, object_seed)?;
    let camera_err = |source| GraspEvalError::Camera {
        name: shape.name.clone(),
        source,
    };
    let scene = RenderScene::new(&[(&shape, object_in_world)], Table::Plane { height: 0.0 }).map_err(camera_err)?;
    let noise = if options.camera_noise {
        NoiseModel::d435()
    } else {
        NoiseModel::none()
    };
    let camera = DepthCamera::d435().with_noise(noise).map_err(camera_err)?;
    let center = object_in_world * shape.aabb().center();
    let cameras = cameras_around(&center, options.camera_distance, object_seed);
    let mut rng = seed::rng(object_seed, "grasp-eval/render", 0);
    let cloud_in_world = camera
        .render_object_clouds(&scene, &cameras, &mut rng)
        .into_iter()
        .next()
        .unwrap_or_else(|| PointCloud::new(Frame::world(), Vec::new()));
    Ok(RenderedObject {
        shape,
        object_in_world,
        cloud_in_world,
    })
}

fn evaluate_object(
    options: &GraspEvalOptions,
    category: Category,
    index: usize,
    job: u64,
) -> Result<ObjectOutcome, GraspEvalError> {
    let object_seed = seed::derive(options.seed, "grasp-eval/object", job);
    let RenderedObject {
        shape,
        object_in_world,
        cloud_in_world: cloud,
    } = render_eval_object(category, index, object_seed, options)?;
    let started = Instant::now();
    let synthesis = synthesize(
        &cloud,
        &object_in_world,
        &options.context,
        &CollisionScene {
            table_clearance: options.table_clearance,
            fingertip_clearance: options.fingertip_clearance,
            ..CollisionScene::default()
        },
        None,
        options.top_k,
    )
    .map_err(|source| GraspEvalError::Grasp {
        name: shape.name.clone(),
        source,
    })?;
    let synthesis_seconds = started.elapsed().as_secs_f64();
    let model = ObjectBody::new(&shape)?;
    let trials = synthesis
        .grasps
        .iter()
        .take(options.top_k)
        .map(|g| simulate_grasp(&model, &object_in_world, g, options))
        .collect();
    Ok(ObjectOutcome {
        name: shape.name.clone(),
        category: category.name().to_string(),
        cloud_points: cloud.len(),
        pairs: synthesis.pairs,
        grasps: synthesis.grasps.len(),
        rejections: synthesis.rejections,
        synthesis_seconds,
        trials,
    })
}

impl GraspEvalReport {
    /// The report as Markdown: a table per category and overall, then per object.
    pub fn to_markdown(&self) -> String {
        let pct = |t: &CategoryTotals| {
            t.held_fraction()
                .map_or("–".to_string(), |f| format!("{:.1} %", 100.0 * f))
        };
        let mut s = String::new();
        s.push_str("# Grasp evaluation: top-k grasps on partial clouds, executed in physics\n\n");
        s.push_str(&format!(
            "Seed {}, top {} grasps per object; protocol in docs/grasp.md.\n\n",
            self.seed, self.top_k
        ));
        s.push_str("| category | objects | objects with grasps | grasps executed | held | held fraction |\n");
        s.push_str("|---|---:|---:|---:|---:|---:|\n");
        for t in self.categories.iter().chain(std::iter::once(&self.overall)) {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} |\n",
                t.category,
                t.objects,
                t.objects_with_grasps,
                t.trials,
                t.held,
                pct(t)
            ));
        }
        s.push_str("\n## Objects\n\n| object | cloud points | pairs | grasps | rejected (own cloud / gripper / reach / arm) | synthesis ms | held / executed | rises (mm) | median tilt held (°) |\n");
        s.push_str("|---|---:|---:|---:|---|---:|---:|---|---:|\n");
        for o in &self.objects {
            let rises: Vec<String> = o.trials.iter().map(|t| format!("{:.0}", 1000.0 * t.rise)).collect();
            let mut tilts: Vec<f64> = o
                .trials
                .iter()
                .filter(|t| t.held)
                .map(|t| t.tilt.to_degrees())
                .collect();
            tilts.sort_by(f64::total_cmp);
            let tilt = tilts
                .get(tilts.len() / 2)
                .map_or("–".to_string(), |t| format!("{t:.1}"));
            let r = &o.rejections;
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} / {} / {} / {} | {:.1} | {} / {} | {} | {} |\n",
                o.name,
                o.cloud_points,
                o.pairs,
                o.grasps,
                r.own_cloud,
                r.gripper,
                r.unreachable,
                r.arm,
                1000.0 * o.synthesis_seconds,
                o.held(),
                o.trials.len(),
                rises.join(" "),
                tilt
            ));
        }
        s.push_str("\n## Protocol\n\n```json\n");
        s.push_str(&serde_json::to_string_pretty(&self.protocol).unwrap_or_default());
        s.push_str("\n```\n");
        s
    }
}
