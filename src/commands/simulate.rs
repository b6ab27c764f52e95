//! `echoslam simulate SCENARIO --out DIR`: the simulator alone, writing a dataset frame by frame.

use crate::run_file::RunFile;
use crate::commands::run::DatasetChoice;
use anyhow::{bail, Result};
use clap::Args;
use std::path::PathBuf;

#[derive(Args)]
pub struct SimulateArgs {
    /// Bundled scenario name or scenario TOML file.
    #[arg(default_value = "office")]
    pub scenario: String,
    /// Dataset directory to create (must not exist yet).
    #[arg(long)]
    pub out: PathBuf,
    /// Echo rendering: `cpu` (the reference engine), `gpu` (wgpu batch synthesis; a build with
    /// `--features gpu`), or `auto` (the GPU when there is one, else the CPU).
    #[arg(long, default_value = "cpu")]
    pub backend: echoslam_sensors::gpu::Backend,
    /// The dataset: `compact` (int16 ADC codes, zstd chunks; lossless) or `full` (float32,
    /// memory-mappable). Default: the scenario's `dataset.storage`.
    #[arg(long)]
    pub dataset: Option<DatasetChoice>,
}

pub fn run(args: SimulateArgs) -> Result<()> {
    let mut run_file = RunFile::load(&args.scenario)?;
    if !DatasetChoice::apply(args.dataset, &mut run_file) {
        bail!("--dataset none: `simulate` writes nothing but the dataset (`run --dataset none` keeps only the results)");
    }
    let summary = crate::commands::run::simulate(&run_file, &args.out, args.backend)?;
    println!(
        "{} frames, {:.1} m in {:.0} s simulated ({} physics steps), laps {:.2}, route completed: {}, minimum clearance {:.3} m",
        summary.frames,
        summary.distance_m,
        summary.duration_s,
        summary.physics_steps,
        summary.laps_done,
        summary.controller_done,
        summary.min_clearance_m
    );
    if let Some(notice) = summary.time_limit_notice(&run_file.scenario.stop, run_file.scenario.controller.kind) {
        eprintln!("note: {notice}");
    }
    println!("dataset in {}", args.out.display());
    Ok(())
}
