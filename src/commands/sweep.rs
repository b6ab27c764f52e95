//! Studies over independent runs, in parallel and reproducible:
//! - `sweep drift` ([`crate::commands::drift_sweep`]): one simulated dataset, drift re-applied at each
//!   level and replicate → error against drift with intervals, and breakdown levels;
//! - `sweep antenna`: the same route rendered with each sensor preset (antenna / ERTF) in one simulation,
//!   the same noise seed for all → template sharing, place recognition and SLAM error per pattern.
//! `--jobs DIR` also writes one scenario file per run, for a batch engine (`echoslam run JOBFILE`).

use crate::evaluation::{self, Metrics};
use crate::output;
use crate::report::plots;
use crate::run_file::{default_slam_runs, RunFile};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use crate::frame_feed::KeptEchoes;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum SweepCommand {
    /// SLAM and odometry error against the odometry bias factor b.
    Drift(crate::commands::drift_sweep::DriftSweepArgs),
    /// Template sharing, recognition and SLAM error against the sensor's antenna / pinna configuration.
    Antenna(AntennaSweepArgs),
}

#[derive(Args)]
pub struct AntennaSweepArgs {
    /// Bundled scenario name or scenario TOML file (its route, robot and seed are kept).
    #[arg(default_value = "office")]
    pub scenario: String,
    /// Sensor presets or sensor TOML files (`*.toml`, e.g. with a SOFA ear), comma-separated (see
    /// `echoslam config --presets`).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "x2-radar-isotropic,x2-radar,x2-radar-frequency-scanning,x2-radar-doughnut,batslam-sonar,batslam-sonar-isotropic-ears,batslam-sonar-monaural"
    )]
    pub patterns: Vec<String>,
    /// Replicates per pattern: seed s runs the scenario with seed + s (noise, drift), every pattern with the
    /// same noise. One run's ratio to odometry can move by 2× with the noise alone: compare patterns over
    /// several.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Results folder (default: results/sweep-antenna-NAME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write one scenario file per run into this folder.
    #[arg(long)]
    pub jobs: Option<PathBuf>,
    /// Echo rendering for the re-rendered runs: `cpu`, `gpu` (a build with `--features gpu`) or `auto`.
    #[arg(long, default_value = "cpu")]
    pub backend: echoslam_sensors::gpu::Backend,
}

pub fn run(command: SweepCommand) -> Result<()> {
    match command {
        SweepCommand::Drift(args) => crate::commands::drift_sweep::drift_sweep(args),
        SweepCommand::Antenna(args) => antenna_sweep(args),
    }
}

/// One row of a sweep table.
#[derive(Serialize)]
struct SweepRow {
    /// The swept value (bias factor, or the pattern preset).
    setting: String,
    seed: u64,
    odometry_mean_error_m: f64,
    slam: Vec<RunRow>,
}

/// One SLAM run of a sweep row.
#[derive(Serialize)]
struct RunRow {
    name: String,
    /// Final map's mean position error after alignment, metres.
    mean_error_m: f64,
    /// mean_error_m ÷ odometry's.
    ratio_to_odometry: Option<f64>,
    /// Place-recognition precision and recall against ground truth.
    precision: Option<f64>,
    recall: Option<f64>,
    /// Share of templates that belong to one experience only.
    single_experience_share: Option<f64>,
}

fn row(setting: String, seed: u64, metrics: &Metrics) -> SweepRow {
    SweepRow {
        setting,
        seed,
        odometry_mean_error_m: metrics.odometry.trajectory.mean_position_error_m,
        slam: metrics
            .slam
            .iter()
            .map(|(name, s)| RunRow {
                name: name.clone(),
                mean_error_m: s.trajectory.mean_position_error_m,
                ratio_to_odometry: s.error_ratio_to_odometry,
                precision: s.place_recognition.as_ref().and_then(|p| p.precision),
                recall: s.place_recognition.as_ref().and_then(|p| p.recall),
                single_experience_share: s.template_sharing.as_ref().and_then(|t| t.single_experience_share),
            })
            .collect(),
    }
}

/// Writes a job file: the run file's text with `edit` applied and its relative world, robot and replay
/// paths made absolute, so that the job runs from any folder.
pub(crate) fn write_job(dir: &Path, file: &str, run_file: &RunFile, edit: impl FnOnce(&mut toml::Table)) -> Result<()> {
    let mut table: toml::Table = toml::from_str(&run_file.scenario.text).unwrap_or_default();
    let scenario = &run_file.scenario;
    let absolute = |value: &mut toml::Value, bundled: &[&str]| {
        if let toml::Value::String(name) = value {
            if !bundled.contains(&name.trim()) && Path::new(name.as_str()).is_relative() {
                if let Ok(path) = std::fs::canonicalize(scenario.resolve_path(name)) {
                    *name = path.display().to_string();
                }
            }
        }
    };
    if let Some(world) = table.get_mut("world") {
        absolute(world, echoslam_worlds::bundled_names());
    }
    if let Some(robot) = table.get_mut("robot") {
        absolute(robot, echoslam_robots::bundled_names());
    }
    if let Some(replay) = table.get_mut("controller").and_then(|c| c.get_mut("replay")).and_then(|r| r.get_mut("file")) {
        absolute(replay, &[]);
    }
    edit(&mut table);
    output::create_dir(dir)?;
    output::write_atomic(&dir.join(file), toml::to_string(&table)?.as_bytes())
}

fn antenna_sweep(args: AntennaSweepArgs) -> Result<()> {
    let base = RunFile::load(&args.scenario)?;
    for (i, p) in args.patterns.iter().enumerate() {
        if echoslam_sensors::config::SensorConfig::preset(p).is_none() && !p.ends_with(".toml") {
            bail!(
                "--patterns: unknown preset {p} (known: {}; or a sensor TOML file, *.toml)",
                echoslam_sensors::config::SensorConfig::preset_names().join(", ")
            );
        }
        if args.patterns[..i].contains(p) {
            bail!("--patterns: {p} is listed twice");
        }
    }
    if args.seeds == 0 {
        bail!("--seeds: at least 1");
    }
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(format!("sweep-antenna-{}", base.name)));
    output::create_dir(&out)?;
    // Within a seed every pattern gets the same noise seed (common random numbers: the rows differ by the
    // pattern alone): the one a one-sensor run of the scenario derives, to 63 bits so that a scenario file
    // can state it.
    let scenario_seed = |s: u64| base.scenario.seed.wrapping_add(s);
    let overrides = |s: u64| {
        let noise_seed = echoslam_sim::runner::sensor_noise_seed(scenario_seed(s), 0) >> 1;
        toml::Table::from_iter([("seed".to_string(), toml::Value::Integer(noise_seed as i64))])
    };
    // A sensor file named on the command line is found from the working folder, wherever the scenario is.
    let preset_of = |p: &str| match p.ends_with(".toml") {
        true => std::path::absolute(p).map_or_else(|_| p.to_string(), |a| a.display().to_string()),
        false => p.to_string(),
    };
    let sensor_table = |p: &str, s: u64| {
        toml::Table::from_iter([
            ("preset".to_string(), toml::Value::String(preset_of(p))),
            ("overrides".to_string(), toml::Value::Table(overrides(s))),
        ])
    };
    let spec = |p: &str, s: u64| echoslam_sim::scenario::SensorSpec { preset: preset_of(p), overrides: overrides(s), ..Default::default() };
    if let Some(dir) = &args.jobs {
        for p in &args.patterns {
            for s in 0..args.seeds {
                let label = std::path::Path::new(p.trim_end_matches(".toml")).file_name().map_or_else(|| p.clone(), |n| n.to_string_lossy().into_owned());
                let file = if args.seeds == 1 { format!("antenna-{label}.toml") } else { format!("antenna-{label}-seed{s}.toml") };
                write_job(dir, &file, &base, |t| {
                    t.insert("sensors".into(), toml::Value::Array(vec![toml::Value::Table(sensor_table(p, s))]));
                    t.insert("seed".into(), toml::Value::Integer(scenario_seed(s) as i64));
                })?;
            }
        }
    }
    let world = echoslam_sim::runner::load_world(&base.scenario)?;
    let robot = echoslam_sim::runner::load_robot(&base.scenario)?;
    let mut rows: Vec<SweepRow> = Vec::new();
    for s in 0..args.seeds {
        // One simulation carries every pattern as a sensor of its own: the robot drives once, and the
        // patterns of one sensor (the same mounts and tracer settings) render each frame from one trace.
        // Each pattern's echoes are those of a run with that sensor alone, bit for bit.
        let mut scenario = base.scenario.clone();
        scenario.seed = scenario_seed(s);
        scenario.sensors = args.patterns.iter().map(|p| spec(p, s)).collect();
        // The patterns' SLAM runs read their own sensor, by name, alongside the simulation: a frame's
        // echoes (every pattern's) are let go once every run has read it.
        let slam: Vec<Vec<(String, echoslam_slam::SlamConfig)>> = args
            .patterns
            .iter()
            .map(|pattern| {
                let mut alone = scenario.clone();
                alone.sensors = vec![spec(pattern, s)];
                default_slam_runs(&alone)
            })
            .collect::<Result<_>>()?;
        let all: Vec<(String, echoslam_slam::SlamConfig)> = slam.iter().flatten().cloned().collect();
        let label = format!("{} with every pattern (seed {})", base.name, scenario.seed);
        let (_, dataset, runs) = crate::commands::run::simulate_alongside(
            (label.as_str(), &scenario),
            &all,
            &world,
            &robot,
            None,
            args.backend,
            KeptEchoes::None,
            || Ok(()),
        )?;
        let mut runs = runs.into_iter();
        let seed_rows: Vec<SweepRow> = args
            .patterns
            .iter()
            .zip(&slam)
            .map(|(pattern, configs)| -> Result<SweepRow> {
                let pattern_runs: Vec<_> = runs.by_ref().take(configs.len()).collect();
                let metrics = evaluation::evaluate(&dataset, &pattern_runs).with_context(|| format!("pattern {pattern}"))?;
                Ok(row(pattern.clone(), scenario.seed, &metrics))
            })
            .collect::<Result<_>>()?;
        rows.extend(seed_rows);
    }
    let seeds = args.seeds as usize;
    let mut md = format!(
        "# Antenna sweep: {}\n\nSame route and robot; echoes rendered with each sensor preset, the same noise for every preset within a seed. \
         Means over {seeds} seed{} (scenario seed {} on){}.\n\n",
        base.name,
        if seeds == 1 { "" } else { "s" },
        base.scenario.seed,
        if seeds == 1 { "; one noise realisation: a ratio to odometry can move by 2× with another, compare over several (--seeds)" } else { "" }
    );
    md.push_str("| pattern | front-end | SLAM mean error (m) | × odometry | × odometry, range over seeds | precision | recall | single-experience templates |\n|---|---|---:|---:|---:|---:|---:|---:|\n");
    let (mut labels, mut errors, mut shares) = (Vec::new(), Vec::new(), Vec::new());
    let fmt = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.3}"));
    // Mean over the seeds where the value exists (precision is undefined without recognitions).
    let mean = |v: Vec<Option<f64>>| {
        let known: Vec<f64> = v.into_iter().flatten().collect();
        (!known.is_empty()).then(|| known.iter().sum::<f64>() / known.len() as f64)
    };
    for (p, pattern) in args.patterns.iter().enumerate() {
        let replicates: Vec<&SweepRow> = (0..seeds).map(|s| &rows[s * args.patterns.len() + p]).collect();
        for (k, RunRow { name, .. }) in replicates[0].slam.iter().enumerate() {
            let pick = |f: &dyn Fn(&RunRow) -> Option<f64>| replicates.iter().map(|r| f(&r.slam[k])).collect::<Vec<_>>();
            let err = mean(pick(&|r| Some(r.mean_error_m))).unwrap_or(f64::NAN);
            let ratios: Vec<f64> = pick(&|r| r.ratio_to_odometry).into_iter().flatten().collect();
            let range = match ratios.iter().copied().reduce(f64::min).zip(ratios.iter().copied().reduce(f64::max)) {
                Some((lo, hi)) if seeds > 1 => format!("{lo:.3}–{hi:.3}"),
                _ => "—".to_string(),
            };
            let share = mean(pick(&|r| r.single_experience_share));
            let _ = writeln!(
                md,
                "| {pattern} | {name} | {err:.3} | {} | {range} | {} | {} | {} |",
                fmt(mean(pick(&|r| r.ratio_to_odometry))),
                fmt(mean(pick(&|r| r.precision))),
                fmt(mean(pick(&|r| r.recall))),
                fmt(share)
            );
            labels.push(name.clone());
            errors.push(err);
            shares.push(share.unwrap_or(f64::NAN));
        }
    }
    plots::bars(&out.join("antenna_error.png"), "SLAM mean position error per antenna / ERTF configuration", "run", "mean error (m)", &labels, &errors)?;
    plots::bars(&out.join("antenna_sharing.png"), "Share of single-experience templates per configuration", "run", "share", &labels, &shares)?;
    md.push_str("\n![error](antenna_error.png)\n\n![sharing](antenna_sharing.png)\n");
    output::write_atomic(&out.join("sweep.md"), md.as_bytes())?;
    output::write_json(&out.join("sweep.json"), &serde_json::json!({ "rows": rows }))?;
    println!("{md}");
    println!("results in {}", out.display());
    Ok(())
}
