//! `echoslam config --defaults`: every scenario parameter with its default, unit and doc line, plus the
//! SLAM parameters of a `[[slam]]` run.

use anyhow::{bail, Result};
use clap::Args;

#[derive(Args)]
pub struct ConfigArgs {
    /// Print every parameter with its default, unit and doc line (commented TOML).
    #[arg(long)]
    pub defaults: bool,
    /// Print the sensor presets a scenario's `sensors[].preset` accepts.
    #[arg(long)]
    pub presets: bool,
}

pub fn run(args: ConfigArgs) -> Result<()> {
    if args.presets {
        for name in echoslam_sensors::config::SensorConfig::preset_names() {
            println!("{name}");
        }
        return Ok(());
    }
    if !args.defaults {
        bail!("say what to print: --defaults or --presets");
    }
    print!("{}", echoslam_sim::scenario::defaults_documented());
    println!("\n# ---- SLAM runs: zero or more [[slam]] tables (name = \"...\" plus these fields; defaults shown).");
    println!("# Without [[slam]], each radar gets a spectrogram and a raw-waveform run, each sonar a cochleogram run.");
    let slam = toml::to_string(&echoslam_slam::pipeline::SlamConfig::default())?;
    for line in slam.lines() {
        println!("# {line}");
        if line == "kind = \"euclidean\"" {
            println!("# adaptive_threshold: unset = the front-end's own a_t: {}", front_end_thresholds());
        }
    }
    Ok(())
}

/// Each front-end's default a_t, as `radar_spectrogram 0.6, ...`.
fn front_end_thresholds() -> String {
    use echoslam_slam::frontend::{FrontEndConfig, RadarSpectrogramConfig, RawWaveformConfig, SonarCochleogramConfig};
    [
        ("radar_spectrogram", FrontEndConfig::RadarSpectrogram(RadarSpectrogramConfig::default())),
        ("raw_waveform", FrontEndConfig::RawWaveform(RawWaveformConfig::default())),
        ("sonar_cochleogram", FrontEndConfig::SonarCochleogram(SonarCochleogramConfig::default())),
    ]
    .iter()
    .map(|(name, f)| format!("{name} {}", f.default_adaptive_threshold()))
    .collect::<Vec<_>>()
    .join(", ")
}
