//! Studies over independent runs, in parallel and reproducible:
//! - `sweep drift`: one simulated dataset, drift re-applied at each bias level and seed (no
//!   re-simulation), SLAM on each from templates made once (drift leaves the echoes as they are) → error
//!   against drift and the level where SLAM stops beating odometry by 2×;
//! - `sweep antenna`: the same route rendered with each sensor preset (antenna / ERTF) in one simulation,
//!   the same noise seed for all → template sharing, place recognition and SLAM error per pattern.
//! `--jobs DIR` also writes one scenario file per run, for a batch engine (`echoslam run JOBFILE`).

use crate::evaluation::{self, Metrics};
use crate::output;
use crate::report::plots::{self, Series};
use crate::run_file::{default_slam_runs, RunFile};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use echoslam_sim::drift::reapply_drift;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum SweepCommand {
    /// SLAM and odometry error against the odometry bias factor b.
    Drift(DriftSweepArgs),
    /// Template sharing, recognition and SLAM error against the sensor's antenna / pinna configuration.
    Antenna(AntennaSweepArgs),
}

#[derive(Args)]
pub struct DriftSweepArgs {
    /// Bundled scenario name or scenario TOML file.
    #[arg(default_value = "office")]
    pub scenario: String,
    /// Bias factors b, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0,0.25,0.5,1,2")]
    pub bias: Vec<f64>,
    /// Drift seeds per level.
    #[arg(long, default_value_t = 2)]
    pub seeds: u64,
    /// Results folder (default: results/sweep-drift-NAME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write one scenario file per run into this folder.
    #[arg(long)]
    pub jobs: Option<PathBuf>,
}

#[derive(Args)]
pub struct AntennaSweepArgs {
    /// Bundled scenario name or scenario TOML file (its route, robot and seed are kept).
    #[arg(default_value = "office")]
    pub scenario: String,
    /// Sensor presets, comma-separated (see `echoslam config --presets`).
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
        SweepCommand::Drift(args) => drift_sweep(args),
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
    /// (run name, mean error m, ratio to odometry, precision, recall, single-experience template share).
    slam: Vec<(String, f64, Option<f64>, Option<f64>, Option<f64>, Option<f64>)>,
}

fn row(setting: String, seed: u64, metrics: &Metrics) -> SweepRow {
    SweepRow {
        setting,
        seed,
        odometry_mean_error_m: metrics.odometry.trajectory.mean_position_error_m,
        slam: metrics
            .slam
            .iter()
            .map(|(name, s)| {
                (
                    name.clone(),
                    s.trajectory.mean_position_error_m,
                    s.error_ratio_to_odometry,
                    s.place_recognition.as_ref().and_then(|p| p.precision),
                    s.place_recognition.as_ref().and_then(|p| p.recall),
                    s.template_sharing.as_ref().and_then(|t| t.single_experience_share),
                )
            })
            .collect(),
    }
}

fn write_job(dir: &Path, file: &str, run_file: &RunFile, edit: impl FnOnce(&mut toml::Table)) -> Result<()> {
    let mut table: toml::Table = toml::from_str(&run_file.scenario.text).unwrap_or_default();
    edit(&mut table);
    output::create_dir(dir)?;
    output::write_atomic(&dir.join(file), toml::to_string(&table)?.as_bytes())
}

fn drift_sweep(args: DriftSweepArgs) -> Result<()> {
    if args.bias.is_empty() || args.bias.iter().any(|b| !(b.is_finite() && *b >= 0.0)) {
        bail!("--bias: give finite, non-negative bias factors, e.g. 0,0.25,0.5,1,2");
    }
    if args.seeds == 0 {
        bail!("--seeds: at least 1");
    }
    let run_file = RunFile::load(&args.scenario)?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(format!("sweep-drift-{}", run_file.name)));
    output::create_dir(&out)?;
    let dataset_dir = out.join("dataset");
    if !dataset_dir.exists() {
        crate::commands::run::simulate(&run_file, &dataset_dir, echoslam_sensors::gpu::Backend::Cpu)?;
    } else {
        eprintln!("note: reusing the simulated dataset in {}", dataset_dir.display());
    }
    let dataset = crate::commands::slam::open_dataset(&dataset_dir)?;
    let jobs: Vec<(f64, u64)> = args.bias.iter().flat_map(|&b| (0..args.seeds).map(move |s| (b, s))).collect();
    if let Some(dir) = &args.jobs {
        for &(b, s) in &jobs {
            write_job(dir, &format!("drift-b{b}-seed{s}.toml"), &run_file, |t| {
                let drift = t.entry("drift").or_insert(toml::Value::Table(Default::default()));
                if let toml::Value::Table(d) = drift {
                    d.insert("bias_factor".into(), toml::Value::Float(b));
                }
                t.insert("seed".into(), toml::Value::Integer((run_file.scenario.seed + s) as i64));
            })?;
        }
    }
    // Drift changes the odometry, not the echoes: every job's runs read the same templates, made once, and
    // the jobs then need the motion alone (no copy of the echoes per job).
    let templates: Vec<evaluation::FrameTemplates> = run_file
        .slam
        .par_iter()
        .map(|(name, config)| evaluation::frame_templates(name, config, &dataset))
        .collect::<Result<_>>()?;
    let motion = echoslam_slam::Dataset {
        header: dataset.header.clone(),
        frames: dataset
            .frames
            .iter()
            .map(|f| echoslam_slam::Frame {
                index: f.index,
                time_s: f.time_s,
                odometry: f.odometry,
                wheel_ticks: f.wheel_ticks,
                ground_truth: f.ground_truth,
                mount_poses: f.mount_poses.clone(),
                echoes: Vec::new(),
            })
            .collect(),
    };
    drop(dataset);
    let drifted: Vec<echoslam_slam::Dataset> = jobs
        .par_iter()
        .map(|&(b, s)| {
            let mut drift = run_file.scenario.drift.clone();
            drift.bias_factor = b;
            reapply_drift(&motion, &drift, run_file.scenario.seed + s).with_context(|| format!("drift b = {b}"))
        })
        .collect::<Result<_>>()?;
    // Every (job, front-end) run on its own: more, smaller units keep both cores busy to the end.
    let runs_per_job = run_file.slam.len();
    let bar = output::progress_bar((jobs.len() * runs_per_job) as u64, "drift sweep");
    let mut runs = (0..jobs.len() * runs_per_job)
        .into_par_iter()
        .map(|u| {
            let ((name, config), t) = (&run_file.slam[u % runs_per_job], &templates[u % runs_per_job]);
            let run = evaluation::run_slam_on_templates(name, config, &drifted[u / runs_per_job], t, &mut |_| {});
            bar.inc(1);
            run
        })
        .collect::<Result<Vec<_>>>()?
        .into_iter();
    let rows: Vec<SweepRow> = jobs
        .iter()
        .zip(&drifted)
        .map(|(&(b, s), drifted)| -> Result<SweepRow> {
            let job_runs: Vec<_> = runs.by_ref().take(runs_per_job).collect();
            let metrics = evaluation::evaluate(drifted, &job_runs)?;
            Ok(row(format!("{b}"), s, &metrics))
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();

    // Mean over seeds per level, per run.
    let names: Vec<String> = rows[0].slam.iter().map(|r| r.0.clone()).collect();
    let mean_at = |b: f64, pick: &dyn Fn(&SweepRow) -> f64| {
        let v: Vec<f64> = rows.iter().filter(|r| r.setting == format!("{b}")).map(pick).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let mut md = format!("# Drift sweep: {}\n\nMean position error after rigid alignment, averaged over {} seeds per level.\n\n| b | odometry (m) |", run_file.name, args.seeds);
    for n in &names {
        let _ = write!(md, " {n} (m) | {n} × odom |");
    }
    md.push_str("\n|---:|---:|");
    md.push_str(&"---:|---:|".repeat(names.len()));
    md.push('\n');
    let mut odometry_series = Vec::new();
    let mut slam_series: Vec<Vec<[f64; 2]>> = vec![Vec::new(); names.len()];
    let mut breakdown: Vec<Option<f64>> = vec![None; names.len()];
    for &b in &args.bias {
        let odo = mean_at(b, &|r| r.odometry_mean_error_m);
        odometry_series.push([b, odo]);
        let _ = write!(md, "| {b} | {odo:.3} |");
        for (k, _) in names.iter().enumerate() {
            let e = mean_at(b, &|r| r.slam[k].1);
            slam_series[k].push([b, e]);
            let ratio = e / odo.max(1e-12);
            if ratio > 0.5 && breakdown[k].is_none() {
                breakdown[k] = Some(b);
            }
            let _ = write!(md, " {e:.3} | {ratio:.3} |");
        }
        md.push('\n');
    }
    md.push_str("\nBreakdown level (the smallest b at which SLAM's mean error exceeds half of odometry's):\n\n");
    for (k, n) in names.iter().enumerate() {
        let _ = writeln!(md, "- {n}: {}", breakdown[k].map_or(format!("not reached up to b = {}", args.bias.iter().cloned().fold(0.0, f64::max)), |b| format!("b = {b}")));
    }
    let mut series = vec![Series { name: "odometry", points: &odometry_series }];
    for (k, n) in names.iter().enumerate() {
        series.push(Series { name: n, points: &slam_series[k] });
    }
    plots::lines(&out.join("drift_sweep.png"), "Mean position error against odometry bias factor b", "bias factor b", "mean position error (m)", &series, false)?;
    md.push_str("\n![error against drift](drift_sweep.png)\n");
    output::write_atomic(&out.join("sweep.md"), md.as_bytes())?;
    output::write_json(&out.join("sweep.json"), &serde_json::json!({ "rows": rows, "breakdown_bias": names.iter().zip(&breakdown).collect::<Vec<_>>() }))?;
    println!("{md}");
    println!("results in {}", out.display());
    Ok(())
}

fn antenna_sweep(args: AntennaSweepArgs) -> Result<()> {
    let base = RunFile::load(&args.scenario)?;
    for (i, p) in args.patterns.iter().enumerate() {
        if echoslam_sensors::config::SensorConfig::preset(p).is_none() {
            bail!("--patterns: unknown preset {p} (known: {})", echoslam_sensors::config::SensorConfig::preset_names().join(", "));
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
    let sensor_table = |p: &str, s: u64| {
        toml::Table::from_iter([
            ("preset".to_string(), toml::Value::String(p.to_string())),
            ("overrides".to_string(), toml::Value::Table(overrides(s))),
        ])
    };
    let spec = |p: &str, s: u64| echoslam_sim::scenario::SensorSpec { preset: p.to_string(), overrides: overrides(s), ..Default::default() };
    if let Some(dir) = &args.jobs {
        for p in &args.patterns {
            for s in 0..args.seeds {
                let file = if args.seeds == 1 { format!("antenna-{p}.toml") } else { format!("antenna-{p}-seed{s}.toml") };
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
        let bar = output::progress_bar(1000, &format!("simulate seed {s}"));
        let summary = echoslam_sim::runner::run_scenario_on(&scenario, &world, &robot, None, args.backend, &mut |p| {
            bar.set_position((p.fraction * 1000.0) as u64);
        })
        .with_context(|| format!("simulating {} with every pattern (seed {})", base.name, scenario.seed))?;
        bar.finish_and_clear();
        let dataset = summary.dataset.context("the simulator kept no in-memory dataset")?;
        // The patterns' SLAM runs read their own sensor, by name; every (pattern, front-end) run is one
        // parallel unit, which keeps both cores busy to the end.
        let slam: Vec<Vec<(String, echoslam_slam::SlamConfig)>> = args
            .patterns
            .iter()
            .map(|pattern| {
                let mut alone = scenario.clone();
                alone.sensors = vec![spec(pattern, s)];
                default_slam_runs(&alone)
            })
            .collect::<Result<_>>()?;
        let units: Vec<(usize, usize)> = slam.iter().enumerate().flat_map(|(p, runs)| (0..runs.len()).map(move |k| (p, k))).collect();
        let bar = output::progress_bar(units.len() as u64, &format!("SLAM seed {s}"));
        let mut runs = units
            .par_iter()
            .map(|&(p, k)| {
                let (name, config) = &slam[p][k];
                let run = evaluation::run_slam(name, config, &dataset, &mut |_| {});
                bar.inc(1);
                run
            })
            .collect::<Result<Vec<_>>>()?
            .into_iter();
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
        bar.finish_and_clear();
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
        for (k, (name, ..)) in replicates[0].slam.iter().enumerate() {
            let pick = |f: &dyn Fn(&(String, f64, Option<f64>, Option<f64>, Option<f64>, Option<f64>)) -> Option<f64>| {
                replicates.iter().map(|r| f(&r.slam[k])).collect::<Vec<_>>()
            };
            let err = mean(pick(&|r| Some(r.1))).unwrap_or(f64::NAN);
            let ratios: Vec<f64> = pick(&|r| r.2).into_iter().flatten().collect();
            let range = match ratios.iter().copied().reduce(f64::min).zip(ratios.iter().copied().reduce(f64::max)) {
                Some((lo, hi)) if seeds > 1 => format!("{lo:.3}–{hi:.3}"),
                _ => "—".to_string(),
            };
            let share = mean(pick(&|r| r.5));
            let _ = writeln!(
                md,
                "| {pattern} | {name} | {err:.3} | {} | {range} | {} | {} | {} |",
                fmt(mean(pick(&|r| r.2))),
                fmt(mean(pick(&|r| r.3))),
                fmt(mean(pick(&|r| r.4))),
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
