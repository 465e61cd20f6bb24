//! Placeholder: `regrasp train`, being written.

/// Arguments of `regrasp train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {}

/// Runs the command.
pub fn run(_args: TrainArgs) -> anyhow::Result<()> {
    anyhow::bail!("regrasp train is not built yet")
}
