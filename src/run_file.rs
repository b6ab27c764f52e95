//! A run file: a scenario TOML (see `echoslam config --defaults`) plus optional `[[slam]]` tables, one
//! per SLAM run on the simulated dataset (`name = "..."` and any `SlamConfig` fields). Without `[[slam]]`
//! every sensor gets its seed's front-end: radar → RadarSLAM spectrogram and Takeuchi raw waveform,
//! sonar → BatSLAM cochleogram.

use anyhow::{bail, Context, Result};
use echoslam_sensors::config::SensorKind;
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
    /// A scenario file when `name` is a file, else a bundled scenario by name (a results folder named
    /// like a bundled scenario, as `run office --out office` makes, does not hide it).
    pub fn load(name: &str) -> Result<RunFile> {
        let path = Path::new(name);
        let (text, source, stem) = if path.is_file() {
            let text = echoslam_numerics::input::read_to_string(path).with_context(|| format!("reading {name}"))?;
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
        Self::from_toml_str(&text, &source, &stem, path.parent().filter(|_| path.is_file()))
    }

    /// Parses a run file; the `[[slam]]` tables are taken out and the rest is the scenario.
    pub fn from_toml_str(text: &str, source: &str, name: &str, base_dir: Option<&Path>) -> Result<RunFile> {
        let (scenario, slam_tables) = Scenario::from_run_file_str(text, source, base_dir)?;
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
    for i in 0..scenario.sensors.len() {
        let sensor = scenario.sensor_name(i);
        // The sensor as the simulator records it: preset or file, with the scenario's overrides.
        let preset = echoslam_sim::runner::sensor_config(scenario, i)?;
        // The front-end reads inside the recorded range window (1 cm margin: the last sample lies up to one sample spacing short of the window end).
        let window = &preset.range_window;
        let clip = |min_m: f64, max_m: f64| (min_m.max(window.min_m), max_m.min(window.max_m - 0.01));
        let frontends = match preset.kind {
            SensorKind::Radar => {
                let mut spectrogram = RadarSpectrogramConfig { sensor: sensor.clone(), ..Default::default() };
                (spectrogram.range_min_m, spectrogram.range_max_m) = clip(spectrogram.range_min_m, spectrogram.range_max_m);
                let mut waveform = RawWaveformConfig { sensor: sensor.clone(), ..Default::default() };
                // The raw waveform reads to the end of the recorded window: the far echoes (9–10 m) make its
                // templates more distinctive (final map ÷ odometry at a_t 0.45, L 10, seeds 1 / 2: 0.23 / 0.35
                // to 10 m against 0.33 / 0.47 to 9 m).
                (waveform.range_min_m, waveform.range_max_m) = clip(waveform.range_min_m, window.max_m);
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
            runs.push((format!("{sensor}-{label}"), SlamConfig::for_frontend(frontend)));
        }
    }
    Ok(runs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_default_gets_one_run_per_seed_front_end() {
        let run = RunFile::load("office").unwrap();
        let names: Vec<&str> = run.slam.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["radar-spectrogram", "radar-waveform", "sonar-cochleogram"]);
    }

    #[test]
    fn default_runs_read_inside_the_window_the_scenario_records() {
        let text = "world = \"arena\"\n[[sensors]]\nname = \"radar\"\npreset = \"x2-radar\"\noverrides = { range_window = { max_m = 6.0 } }\n";
        let run = RunFile::from_toml_str(text, "test.toml", "test", None).unwrap();
        for (name, config) in &run.slam {
            let max = match &config.frontend {
                FrontEndConfig::RadarSpectrogram(c) => c.range_max_m,
                FrontEndConfig::RawWaveform(c) => c.range_max_m,
                other => panic!("{name}: {other:?}"),
            };
            assert_eq!(max, 5.99, "{name}");
        }
    }

    #[test]
    fn slam_tables_are_taken_out_and_validated() {
        let text = "world = \"arena\"\n[[sensors]]\nname = \"sonar\"\npreset = \"batslam-sonar\"\n[[slam]]\nname = \"mine\"\n[slam.frontend]\nkind = \"sonar_cochleogram\"\nsensor = \"sonar\"\n";
        let run = RunFile::from_toml_str(text, "test.toml", "test", None).unwrap();
        assert_eq!(run.slam.len(), 1);
        assert_eq!(run.slam[0].0, "mine");
        let unnamed = text.replace("name = \"mine\"\n", "");
        let err = RunFile::from_toml_str(&unnamed, "test.toml", "test", None).err().unwrap().to_string();
        assert!(err.contains("slam[0].name"), "{err}");
        let typo = text.replace("kind = \"sonar_cochleogram\"", "kind = \"sonar_cochleogram\"\nchanels = 3");
        let err = format!("{:#}", RunFile::from_toml_str(&typo, "test.toml", "test", None).err().unwrap());
        assert!(err.contains("chanels"), "{err}");
    }

    #[test]
    fn the_readme_scenario_example_is_a_valid_run_file() {
        use echoslam_slam::experience_map::Relaxation;
        let readme = include_str!("../README.md");
        let start = readme.find("```toml\n").expect("README has a toml block") + "```toml\n".len();
        let text = &readme[start..start + readme[start..].find("```").expect("the block ends")];
        let run = RunFile::from_toml_str(text, "README.md", "readme", None).unwrap();
        let names: Vec<&str> = run.slam.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["radar-spectrogram", "radar-spectrogram-openratslam"]);
        assert_eq!(run.slam[0].1.experience_map.relaxation, Relaxation::LeastSquares);
        assert_eq!(run.slam[1].1.experience_map.relaxation, Relaxation::Passes);
        assert_eq!(run.slam[1].1.experience_map.relaxation_iterations, 100);
    }
}
