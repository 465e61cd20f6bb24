//! Placeholder: `regrasp place`, being written.

/// Arguments of `regrasp place`.
#[derive(clap::Args, Debug)]
pub struct PlaceArgs {}

/// Runs the command.
pub fn run(_args: PlaceArgs) -> anyhow::Result<()> {
    anyhow::bail!("regrasp place is not built yet")
}
