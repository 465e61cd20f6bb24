//! Placeholder: `regrasp eval`, being written.

/// Arguments of `regrasp eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {}

/// Runs the command.
pub fn run(_args: EvalArgs) -> anyhow::Result<()> {
    anyhow::bail!("regrasp eval is not built yet")
}
