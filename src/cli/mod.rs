//! Subcommands. Each lives in its own file and is a thin layer over library calls.
//!
//! **Owns:** the command tree and the mapping of errors to exit codes (bad input → 2).
//! **Must not touch:** library internals; every subcommand calls public library functions.
//! **Main types:** `Cli`, `BadInput`.

mod dataset;
mod demo;
mod eval;
mod eval_plan;
mod grasps;
mod judge;
mod learned_flags;
mod motion;
mod observed;
mod place;
mod plan;
mod plan_flags;
mod render;
mod shapes;
mod train;
mod viewer;

use clap::{Parser, Subcommand};

/// regrasp: regrasping by learning to place.
#[derive(Parser, Debug)]
#[command(name = "regrasp", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the end-to-end demonstration on the embedded simulated cell (no hardware, no set-up).
    Demo(demo::DemoArgs),
    /// Export or list the procedural shape library.
    #[command(subcommand)]
    Shapes(shapes::ShapesCommand),
    /// Judge the stability of object poses on a support in physics; one JSON verdict per pose.
    Judge(judge::JudgeArgs),
    /// Render a scene file with the virtual depth camera.
    Render(render::RenderArgs),
    /// Generate the placement dataset.
    #[command(subcommand)]
    Dataset(dataset::DatasetCommand),
    /// Predict stable placements of an object cloud on a support cloud.
    Place(place::PlaceArgs),
    /// Evaluate placement methods on a held-out dataset (the paper's Tables 1–2).
    Eval(eval::EvalArgs),
    /// Synthesise grasps on an object's partial cloud in a scene.
    Grasps(grasps::GraspsArgs),
    /// Plan a regrasp (pick-and-place steps to a target grasp) in a scene for a task.
    Plan(plan::PlanArgs),
    /// Plan a collision-free timed joint motion to a TCP pose in a scene, for inspection.
    Motion(motion::MotionArgs),
    /// Train the classical baselines' models (the Jiang et al. SVM).
    Train(train::TrainArgs),
}

/// Marks an error as caused by bad input (arguments, files), which exits with code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// Wraps any error as bad input, keeping its message chain.
pub fn bad_input(err: impl Into<anyhow::Error>) -> anyhow::Error {
    let err: anyhow::Error = err.into();
    anyhow::Error::new(BadInput(format!("{err:#}")))
}

/// Whether an error chain was marked as bad input.
pub fn is_bad_input(err: &anyhow::Error) -> bool {
    err.chain().any(|e| e.is::<BadInput>())
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Demo(args) => demo::run(args),
        Command::Shapes(cmd) => shapes::run(cmd),
        Command::Judge(args) => judge::run(args),
        Command::Render(args) => render::run(args),
        Command::Dataset(cmd) => dataset::run(cmd),
        Command::Place(args) => place::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Grasps(args) => grasps::run(args),
        Command::Plan(args) => plan::run(args),
        Command::Motion(args) => motion::run(args),
        Command::Train(args) => train::run(args),
    }
}
