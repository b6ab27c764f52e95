use anyhow::Result;
#[derive(clap::Args)]
pub struct SimulateArgs {}
pub fn run(_args: SimulateArgs) -> Result<()> { anyhow::bail!("in progress") }
