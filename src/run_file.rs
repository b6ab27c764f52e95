//! A run file: a scenario TOML (see `echoslam config --defaults`) plus optional `[[slam]]` tables, one
//! per SLAM run on the simulated dataset (`name = "..."` and any `SlamConfig` fields). Without `[[slam]]`
//! every sensor gets its seed's front-end: radar → RadarSLAM spectrogram and Takeuchi raw waveform,
//! sonar → BatSLAM cochleogram.

use anyhow::{bail, Context, Result};
use echoslam_sensors::config::{SensorConfig, SensorKind};
use echoslam_sim::scenario::Scenario;
use echoslam_slam::frontend::{FrontEndConfig, RadarSpectrogramConfig, RawWaveformConfig, SonarCochleogramConfig};
use echoslam_slam::pipeline::SlamConfig;
use std::path::Path;

/// A scenario and the SLAM runs to make on its dataset.
pub struct RunFile {
    /// Short name of the run (the bundled name or the file stem), used for the results folder.
    pub name: String,
    pub scenario: Scenario,
    pub slam: Vec<(String, SlamConfig)>,
}

impl RunFile {
    /// A bundled scenario by name, or a scenario file when `name` is a path that exists.
    pub fn load(name: &str) -> Result<RunFile> {
        let path = Path::new(name);
        let (text, source, stem) = if path.exists() {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {name}"))?;
            let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
            (text, name.to_string(), stem)
        } else if let Some(text) = Scenario::bundled_text(name) {
            (text.to_string(), format!("bundled:{name}"), name.to_string())
        } else {
            bail!(
                "'{name}' is neither a file nor a bundled scenario ({})",
                echoslam_sim::scenario::bundled_names().join(", ")
            );
        };
        Self::from_toml_str(&text, &source, &stem, path.parent().filter(|_| path.exists()))
    }

    /// Parses a run file; the `[[slam]]` tables are taken out and the rest is the scenario.
    pub fn from_toml_str(text: &str, source: &str, name: &str, base_dir: Option<&Path>) -> Result<RunFile> {
        let mut table: toml::Table = toml::from_str(text).with_context(|| source.to_string())?;
        let slam_tables = table.remove("slam");
        let scenario_text = toml::to_string(&table)?;
        let mut scenario = Scenario::from_toml_str(&scenario_text, source)?;
        scenario.text = text.to_string();
        if let Some(dir) = base_dir {
            scenario.base_dir = Some(dir.to_path_buf());
        }
        let slam = match slam_tables {
            None => default_slam_runs(&scenario)?,
            Some(toml::Value::Array(runs)) => {
                let mut out = Vec::new();
                for (i, run) in runs.into_iter().enumerate() {
                    let toml::Value::Table(mut run) = run else { bail!("{source}: slam[{i}]: expected a table") };
                    let name = match run.remove("name") {
                        Some(toml::Value::String(n)) if !n.trim().is_empty() => n,
                        _ => bail!("{source}: slam[{i}].name: every [[slam]] run needs a non-empty name"),
                    };
                    let config: SlamConfig = toml::Value::Table(run)
                        .try_into()
                        .with_context(|| format!("{source}: slam[{i}] ({name})"))?;
                    config.validate().with_context(|| format!("{source}: slam[{i}] ({name})"))?;
                    out.push((name, config));
                }
                out
            }
            Some(_) => bail!("{source}: slam: expected [[slam]] tables"),
        };
        if slam.is_empty() {
            bail!("{source}: no SLAM run: the scenario has no sensor and no [[slam]] table");
        }
        Ok(RunFile { name: name.to_string(), scenario, slam })
    }
}

/// The seeds' front-end for every sensor of the scenario.
pub fn default_slam_runs(scenario: &Scenario) -> Result<Vec<(String, SlamConfig)>> {
    let mut runs = Vec::new();
    for (i, spec) in scenario.sensors.iter().enumerate() {
        let sensor = scenario.sensor_name(i);
        let preset = SensorConfig::preset(&spec.preset)
            .with_context(|| format!("sensors[{i}].preset: unknown preset {}", spec.preset))?;
        // The front-end reads inside the recorded range window (1 cm margin: the last sample lies up to one sample spacing short of the window end).
        let window = &preset.range_window;
        let clip = |min_m: f64, max_m: f64| (min_m.max(window.min_m), max_m.min(window.max_m - 0.01));
        let frontends = match preset.kind {
            SensorKind::Radar => {
                let mut spectrogram = RadarSpectrogramConfig { sensor: sensor.clone(), ..Default::default() };
                (spectrogram.range_min_m, spectrogram.range_max_m) = clip(spectrogram.range_min_m, spectrogram.range_max_m);
                let mut waveform = RawWaveformConfig { sensor: sensor.clone(), ..Default::default() };
                (waveform.range_min_m, waveform.range_max_m) = clip(waveform.range_min_m, waveform.range_max_m);
                vec![
                    ("spectrogram", FrontEndConfig::RadarSpectrogram(spectrogram)),
                    ("waveform", FrontEndConfig::RawWaveform(waveform)),
                ]
            }
            SensorKind::Sonar => {
                let mut cochleogram = SonarCochleogramConfig { sensor: sensor.clone(), ..Default::default() };
                (cochleogram.range_min_m, cochleogram.range_max_m) = clip(cochleogram.range_min_m, cochleogram.range_max_m);
                vec![("cochleogram", FrontEndConfig::SonarCochleogram(cochleogram))]
            }
        };
        for (label, frontend) in frontends {
            runs.push((format!("{sensor}-{label}"), SlamConfig { frontend, ..Default::default() }));
        }
    }
    Ok(runs)
}
