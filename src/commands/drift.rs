//! `echoslam drift DATASET --bias B --noise A --out DIR`: re-applies an odometry drift model to a
//! recorded dataset without re-simulating: odometry recomputed from the raw wheel ticks and drifted, or,
//! for a recording with odometry increments only, the recorded increments drifted on the same two axes.

use anyhow::{Context, Result};
use clap::Args;
use echoslam_sim::drift::{reapply_drift, DriftConfig};
use std::path::PathBuf;

#[derive(Args)]
pub struct DriftArgs {
    /// Dataset directory (wheel ticks or odometry increments).
    pub dataset: PathBuf,
    /// Output dataset directory (must not exist yet).
    #[arg(long)]
    pub out: PathBuf,
    /// Bias factor b × every systematic term: heading bias, scale error, wheel radius and track errors
    /// (0 calibrated, 0.25 residual, 1 uncalibrated, 2).
    #[arg(long, default_value_t = 0.25)]
    pub bias: f64,
    /// Noise factor × every random term: random walk σ and slip rate (0 none, 1 as configured).
    #[arg(long, default_value_t = 1.0)]
    pub noise: f64,
    /// Seed of the random part.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Drift configuration TOML (all DriftConfig fields); `--bias` and `--noise` override its factors.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn run(args: DriftArgs) -> Result<()> {
    let mut config = match &args.config {
        Some(path) => {
            let text = echoslam_numerics::input::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            toml::from_str::<DriftConfig>(&text).with_context(|| format!("{}", path.display()))?
        }
        None => DriftConfig::default(),
    };
    config.bias_factor = args.bias;
    config.noise_factor = args.noise;
    let dataset = crate::commands::slam::open_dataset(&args.dataset)?;
    let drifted = reapply_drift(&dataset, &config, args.seed)?;
    drifted.save(&args.out).with_context(|| format!("writing {}", args.out.display()))?;
    let from = if dataset.frames.iter().any(|f| f.wheel_ticks.is_some()) { "wheel ticks" } else { "recorded increments" };
    println!(
        "{} frames drifted from their {from} at b = {}, noise × {} (seed {}) written to {}",
        drifted.frames.len(),
        args.bias,
        args.noise,
        args.seed,
        args.out.display()
    );
    Ok(())
}
