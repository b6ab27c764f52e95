use anyhow::Result;
#[derive(clap::Subcommand)]
pub enum SweepCommand { Drift }
pub fn run(_c: SweepCommand) -> Result<()> { anyhow::bail!("in progress") }
