//! `echoslam drift DATASET --bias B --out DIR`: re-applies an odometry drift model to a recorded dataset
//! (odometry recomputed from the raw wheel ticks, then drifted), without re-simulating.

use anyhow::{Context, Result};
use clap::Args;
use echoslam_sim::drift::{reapply_drift, DriftConfig};
use std::path::PathBuf;

#[derive(Args)]
pub struct DriftArgs {
    /// Dataset directory with wheel ticks.
    pub dataset: PathBuf,
    /// Output dataset directory (must not exist yet).
    #[arg(long)]
    pub out: PathBuf,
    /// Bias factor b scaling the systematic heading bias and scale error (0 calibrated, 0.25, 1, 2).
    #[arg(long, default_value_t = 0.25)]
    pub bias: f64,
    /// Seed of the random part.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Drift configuration TOML (all DriftConfig fields); `--bias` overrides its bias factor.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn run(args: DriftArgs) -> Result<()> {
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            toml::from_str::<DriftConfig>(&text).with_context(|| format!("{}", path.display()))?
        }
        None => DriftConfig::default(),
    };
    config.bias_factor = args.bias;
    let dataset = crate::commands::slam::open_dataset(&args.dataset)?;
    let drifted = reapply_drift(&dataset, &config, args.seed)?;
    drifted.save(&args.out).with_context(|| format!("writing {}", args.out.display()))?;
    println!("{} frames with drift b = {} (seed {}) written to {}", drifted.frames.len(), args.bias, args.seed, args.out.display());
    Ok(())
}
