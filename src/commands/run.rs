use anyhow::Result;
#[derive(clap::Args, Default)]
pub struct RunArgs {}
pub fn run(_args: RunArgs) -> Result<()> { anyhow::bail!("in progress") }
