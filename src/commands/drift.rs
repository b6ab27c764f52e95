use anyhow::Result;
#[derive(clap::Args)]
pub struct DriftArgs {}
pub fn run(_args: DriftArgs) -> Result<()> { anyhow::bail!("in progress") }
