use anyhow::Result;
#[derive(clap::Args)]
pub struct ConfigArgs {}
pub fn run(_args: ConfigArgs) -> Result<()> { anyhow::bail!("in progress") }
