//! `regrasp motion`: a collision-free, timed joint motion from a joint configuration to a TCP
//! pose in a scene, for inspection.
//!
//! **Owns:** the command's arguments (UR-style vectors), their validation as bad input and the
//! trajectory file. **Must not touch:** planning internals; it calls `regrasp::robot`.
//! **Main types:** `MotionArgs`.

use super::bad_input;
use anyhow::Context as _;
use regrasp::geometry::{Pose, axis_angle_to_rotation};
use regrasp::robot::Joints;
use regrasp::robot::collision::{CollisionModel, CollisionSettings};
use regrasp::robot::gripper::Gripper;
use regrasp::robot::model::{RobotModel, default_base_in_world};
use regrasp::robot::motion::{MotionSettings, plan_transit};
use regrasp::robot::timing::{CB3_PERIOD, E_SERIES_PERIOD};
use regrasp::sim::scene::Scene;
use std::path::PathBuf;

/// Arguments of `regrasp motion`.
#[derive(clap::Args, Debug)]
pub struct MotionArgs {
    /// Start joint configuration: six comma-separated angles, rad (base, shoulder, elbow,
    /// wrist 1–3), e.g. `3.0,-1.6,1.6,-1.6,-1.57,0`.
    #[arg(long, allow_hyphen_values = true)]
    from: String,
    /// Goal TCP pose in the world (table) frame as URScript writes poses: `x,y,z,rx,ry,rz`,
    /// position in m and rotation vector (axis × angle) in rad.
    #[arg(long, allow_hyphen_values = true)]
    to: String,
    /// The scene (TOML): its objects are obstacles, each known only as the partial cloud its
    /// cameras render.
    #[arg(long)]
    scene: PathBuf,
    /// Gripper opening during the motion, m (clamped to the stroke).
    #[arg(long, default_value_t = 0.085)]
    opening: f64,
    /// Controller generation: `e-series` (2 ms period) or `cb3` (8 ms).
    #[arg(long, default_value = "e-series")]
    controller: String,
    /// Seed of the obstacle renderings and of the path search.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output JSON file.
    #[arg(long)]
    out: PathBuf,
}

/// Parses `n` comma-separated finite numbers for the option `flag`.
fn numbers<const N: usize>(flag: &str, text: &str) -> anyhow::Result<[f64; N]> {
    let values: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("--{flag} `{text}`: {e}; expected {N} comma-separated numbers"))?;
    let array: [f64; N] = values
        .as_slice()
        .try_into()
        .map_err(|_| anyhow::anyhow!("--{flag} `{text}`: {} numbers, expected {N}", values.len()))?;
    if let Some(v) = array.iter().find(|v| !v.is_finite()) {
        anyhow::bail!("--{flag} `{text}`: {v} is not a finite number");
    }
    Ok(array)
}

/// Runs `regrasp motion`.
pub fn run(args: MotionArgs) -> anyhow::Result<()> {
    let from: Joints = numbers("from", &args.from).map_err(bad_input)?;
    let [x, y, z, rx, ry, rz] = numbers::<6>("to", &args.to).map_err(bad_input)?;
    let rotation = axis_angle_to_rotation(&nalgebra::Vector3::new(rx, ry, rz));
    let tcp_goal_in_world = Pose::from_parts(nalgebra::Translation3::new(x, y, z), rotation);
    let period = match args.controller.as_str() {
        "e-series" => E_SERIES_PERIOD,
        "cb3" => CB3_PERIOD,
        other => {
            return Err(bad_input(anyhow::anyhow!(
                "--controller `{other}`: expected e-series or cb3"
            )));
        }
    };
    let robot = RobotModel::ur5();
    robot
        .check_limits(&from)
        .map_err(|e| bad_input(anyhow::anyhow!("--from: {e}")))?;
    let scene = Scene::load(&args.scene).map_err(bad_input)?;
    let collision_scene = super::observed::scene_obstacles(&scene, args.seed, "motion/obstacles")?;
    let model = CollisionModel::new(
        robot,
        Gripper::robotiq_2f85(),
        default_base_in_world(),
        CollisionSettings::default(),
    );
    let settings = MotionSettings {
        period,
        ..MotionSettings::default()
    };
    let mut rng = regrasp::seed::rng(args.seed, "motion/path", 0);
    let segment = plan_transit(
        &model,
        &collision_scene,
        &from,
        &tcp_goal_in_world,
        args.opening,
        &settings,
        &mut rng,
    )
    .with_context(|| format!("motion from {} to p[{}]", args.from, args.to))?;
    let t = &segment.trajectory;
    let out = serde_json::json!({
        "format": "regrasp-trajectory",
        "version": 1,
        "scene": args.scene.display().to_string(),
        "seed": args.seed,
        "from": from,
        "tcp_goal_in_world": regrasp::geometry::pose_to_row_major(&tcp_goal_in_world),
        "base_in_world": regrasp::geometry::pose_to_row_major(&model.base_in_world()),
        "opening_m": args.opening,
        "waypoints": segment.waypoints,
        "period_s": t.period.as_secs_f64(),
        "duration_s": t.duration().as_secs_f64(),
        "positions": t.positions,
        "velocities": t.velocities,
    });
    std::fs::write(&args.out, serde_json::to_string(&out)?)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    println!(
        "motion: {} waypoints, {:.2} s, {} samples at {} ms -> {}",
        segment.waypoints.len(),
        t.duration().as_secs_f64(),
        t.positions.len(),
        t.period.as_millis(),
        args.out.display()
    );
    Ok(())
}
