//! `sweep drift`: SLAM and odometry error against odometry drift on one simulated dataset.
//!
//! The drift is re-applied at each level of the two axes (bias factor b × every systematic term, noise
//! factor × every random term) and each replicate, with no re-simulation; each front-end's templates
//! are made once for all jobs, as drift leaves the echoes alone. Replicates come in antithetic pairs
//! (a seed's noise and its mirror image), so that the mean over replicates grows with b from the
//! calibrated robot at b = 0 even where the noise dwarfs the bias. Reported per front-end: means with
//! their 10–90 % range over replicates, and breakdown levels in absolute terms.

use crate::commands::sweep::write_job;
use crate::evaluation::{self, Metrics};
use crate::output;
use crate::report::plots::{self, BandSeries};
use crate::run_file::RunFile;
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use echoslam_sim::drift::{antithetic_replicate, reapply_drift, DriftConfig};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Which terms the bias factor scales.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriftConvention {
    /// The scenario's drift model: every systematic term, wheel radius and track errors included, × b.
    Scenario,
    /// BatSLAM 2.0's: its heading bias (0.6°/m) and scale error (2 %) × b, its random walk, nothing at the
    /// wheels, so that its robustness table can be set beside ours on the same data.
    Batslam,
}

#[derive(Args)]
pub struct DriftSweepArgs {
    /// Bundled scenario name or scenario TOML file.
    #[arg(default_value = "office")]
    pub scenario: String,
    /// Bias factors b (× every systematic term; 0 is a calibrated robot), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0,0.25,0.5,1,2")]
    pub bias: Vec<f64>,
    /// Noise factors (× every random term: random walk σ, slip rate; 1 as configured), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub noise: Vec<f64>,
    /// Replicates per level: antithetic pairs, replicate 2k with the noise of seed + k, 2k + 1 with its
    /// mirror image (seed: the scenario's).
    #[arg(long, default_value_t = 6)]
    pub seeds: u64,
    /// Which terms b scales: the scenario's whole model, or BatSLAM 2.0's convention.
    #[arg(long, value_enum, default_value_t = DriftConvention::Scenario)]
    pub convention: DriftConvention,
    /// A run fails when its final map holds a wrong loop link or its absolute trajectory error (RMSE after
    /// alignment) passes this, metres. Default 2 m: BatSLAM 2.0's successful runs end at ≤ 1.91 m, its
    /// failed ones at ≥ 9.3 m.
    #[arg(long, default_value_t = 2.0)]
    pub fail_above_m: f64,
    /// Results folder (default: results/sweep-drift-NAME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write one scenario file per run into this folder.
    #[arg(long)]
    pub jobs: Option<PathBuf>,
}

/// One drifted dataset: a level of both axes and a replicate.
#[derive(Clone, Debug, Serialize)]
struct Job {
    bias_factor: f64,
    noise_factor: f64,
    replicate: u64,
    /// Drift seed and whether its noise is mirrored.
    seed: u64,
    mirror_noise: bool,
    #[serde(skip)]
    drift: DriftConfig,
}

/// One front-end's scores on one job.
#[derive(Clone, Debug, Serialize)]
struct FrontEndScore {
    name: String,
    /// Final map's mean position error after rigid alignment, metres.
    mean_error_m: f64,
    /// Final map's absolute trajectory error (RMSE after alignment), metres.
    ate_m: f64,
    /// mean_error_m ÷ odometry's; null without odometry error.
    ratio_to_odometry: Option<f64>,
    /// Loop links of the final map outside the ground-truth tolerances.
    wrong_links: usize,
    /// A wrong link, or an ATE above the failure threshold.
    failed: bool,
}

/// One job's scores.
#[derive(Clone, Debug, Serialize)]
struct JobScores {
    #[serde(flatten)]
    job: Job,
    odometry_mean_error_m: f64,
    odometry_ate_m: f64,
    slam: Vec<FrontEndScore>,
}

/// A value over replicates: mean and the 10–90 % range.
#[derive(Clone, Copy, Debug, Serialize)]
struct Spread {
    mean: f64,
    p10: f64,
    p90: f64,
}

/// Percentile `q` ∈ [0, 1] of sorted values, interpolated linearly between ranks (NumPy's default).
fn percentile(sorted: &[f64], q: f64) -> f64 {
    let position = q * (sorted.len() - 1) as f64;
    let (low, high) = (position.floor() as usize, position.ceil() as usize);
    sorted[low] + (sorted[high] - sorted[low]) * (position - low as f64)
}

fn spread(values: &[f64]) -> Spread {
    let mut sorted: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if sorted.is_empty() {
        return Spread { mean: f64::NAN, p10: f64::NAN, p90: f64::NAN };
    }
    sorted.sort_by(f64::total_cmp);
    Spread { mean: sorted.iter().sum::<f64>() / sorted.len() as f64, p10: percentile(&sorted, 0.1), p90: percentile(&sorted, 0.9) }
}

/// A breakdown level over replicates: each replicate's smallest b where the condition holds (none: not
/// within the swept levels), summarised by nearest rank so that it stays one of the swept levels.
#[derive(Clone, Debug, Serialize)]
struct Breakdown {
    per_replicate: Vec<Option<f64>>,
    median: Option<f64>,
    p10: Option<f64>,
    p90: Option<f64>,
}

fn breakdown(per_replicate: Vec<Option<f64>>) -> Breakdown {
    // None (not reached) sorts above every level.
    let mut sorted = per_replicate.clone();
    sorted.sort_by(|a, b| match (a, b) {
        (Some(x), Some(y)) => x.total_cmp(y),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    });
    let rank = |q: f64| sorted[((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1];
    Breakdown { median: rank(0.5), p10: rank(0.1), p90: rank(0.9), per_replicate }
}

fn check(args: &DriftSweepArgs) -> Result<()> {
    if args.bias.is_empty() || args.bias.iter().any(|b| !(b.is_finite() && *b >= 0.0)) {
        bail!("--bias: give finite, non-negative bias factors, e.g. 0,0.25,0.5,1,2");
    }
    if args.noise.is_empty() || args.noise.iter().any(|a| !(a.is_finite() && *a >= 0.0)) {
        bail!("--noise: give finite, non-negative noise factors, e.g. 0,1,2");
    }
    for (name, values) in [("--bias", &args.bias), ("--noise", &args.noise)] {
        if values.windows(2).any(|w| w[1] <= w[0]) {
            bail!("{name}: list the levels in increasing order, each once");
        }
    }
    if args.seeds == 0 {
        bail!("--seeds: at least 1");
    }
    if !(args.fail_above_m.is_finite() && args.fail_above_m > 0.0) {
        bail!("--fail-above-m: give a finite error above 0 m, got {}", args.fail_above_m);
    }
    Ok(())
}

fn jobs(args: &DriftSweepArgs, run_file: &RunFile) -> Result<Vec<Job>> {
    let base = &run_file.scenario.drift;
    let mut jobs = Vec::new();
    for &noise_factor in &args.noise {
        for &bias_factor in &args.bias {
            for replicate in 0..args.seeds {
                let level = match args.convention {
                    DriftConvention::Scenario => DriftConfig { bias_factor, noise_factor, ..base.clone() },
                    DriftConvention::Batslam => DriftConfig { noise_factor, ..base.batslam_convention(bias_factor) },
                };
                let (drift, seed) = antithetic_replicate(&level, run_file.scenario.seed, replicate);
                drift.validate().with_context(|| format!("drift at b = {bias_factor}, noise factor {noise_factor}"))?;
                jobs.push(Job { bias_factor, noise_factor, replicate, seed, mirror_noise: drift.mirror_noise, drift });
            }
        }
    }
    Ok(jobs)
}

fn scores(job: &Job, metrics: &Metrics, fail_above_m: f64) -> JobScores {
    JobScores {
        job: job.clone(),
        odometry_mean_error_m: metrics.odometry.trajectory.mean_position_error_m,
        odometry_ate_m: metrics.odometry.trajectory.rmse_position_error_m,
        slam: metrics
            .slam
            .iter()
            .map(|(name, s)| {
                let wrong_links = s.loop_closures.as_ref().map_or(0, |l| l.incorrect);
                let ate_m = s.trajectory.rmse_position_error_m;
                FrontEndScore {
                    name: name.clone(),
                    mean_error_m: s.trajectory.mean_position_error_m,
                    ate_m,
                    ratio_to_odometry: s.error_ratio_to_odometry,
                    wrong_links,
                    failed: wrong_links > 0 || !(ate_m <= fail_above_m),
                }
            })
            .collect(),
    }
}

pub fn drift_sweep(args: DriftSweepArgs) -> Result<()> {
    check(&args)?;
    let run_file = RunFile::load(&args.scenario)?;
    if run_file.slam.is_empty() {
        bail!("{}: no SLAM run to sweep (the scenario has no sensor and no [[slam]] table)", run_file.name);
    }
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(format!("sweep-drift-{}", run_file.name)));
    output::create_dir(&out)?;
    let jobs = jobs(&args, &run_file)?;
    if let Some(dir) = &args.jobs {
        for job in &jobs {
            let drift = toml::Value::try_from(&job.drift).context("writing a job's drift table")?;
            let file = format!("drift-b{}-a{}-r{}.toml", job.bias_factor, job.noise_factor, job.replicate);
            write_job(dir, &file, &run_file, |t| {
                t.insert("drift".into(), drift);
                t.insert("seed".into(), toml::Value::Integer(job.seed as i64));
            })?;
        }
    }
    let dataset_dir = out.join("dataset");
    if !dataset_dir.exists() {
        crate::commands::run::simulate(&run_file, &dataset_dir, echoslam_sensors::gpu::Backend::Cpu)?;
    } else {
        eprintln!("note: reusing the simulated dataset in {}", dataset_dir.display());
    }
    let reader = crate::commands::slam::open_reader(&dataset_dir)?;
    // Drift changes the odometry, not the echoes: every job's runs read the same templates, made once
    // (each front-end reading the frames as it goes), and the jobs then need the motion alone.
    // The first front-end also gathers the motion.
    let made: Vec<(evaluation::FrameTemplates, Vec<echoslam_slam::Frame>)> = run_file
        .slam
        .par_iter()
        .enumerate()
        .map(|(k, (name, config))| {
            let mut motion = Vec::new();
            let templates = evaluation::frame_templates_read(name, config, &reader, (k == 0).then_some(&mut motion))
                .with_context(|| format!("dataset {}", dataset_dir.display()))?;
            Ok((templates, motion))
        })
        .collect::<Result<_>>()?;
    let (templates, mut motions): (Vec<_>, Vec<_>) = made.into_iter().unzip();
    let motion = echoslam_slam::Dataset { header: reader.header().clone(), frames: motions.swap_remove(0) }; // one SLAM run at least (checked above)
    drop(reader);
    let drifted: Vec<echoslam_slam::Dataset> = jobs
        .par_iter()
        .map(|job| reapply_drift(&motion, &job.drift, job.seed).with_context(|| format!("drift b = {}", job.bias_factor)))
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
    let results: Vec<JobScores> = jobs
        .iter()
        .zip(&drifted)
        .map(|(job, drifted)| -> Result<JobScores> {
            let job_runs: Vec<_> = runs.by_ref().take(runs_per_job).collect();
            Ok(scores(job, &evaluation::evaluate(drifted, &job_runs)?, args.fail_above_m))
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    report(&args, &run_file, &out, &results)
}

/// The jobs of one level of both axes.
fn at(results: &[JobScores], b: f64, a: f64) -> Vec<&JobScores> {
    results.iter().filter(|r| r.job.bias_factor == b && r.job.noise_factor == a).collect()
}

/// Each replicate's smallest b where `condition` holds at noise factor `a`.
fn breakdown_of(results: &[JobScores], args: &DriftSweepArgs, a: f64, condition: &dyn Fn(&JobScores) -> bool) -> Breakdown {
    breakdown(
        (0..args.seeds)
            .map(|r| {
                args.bias.iter().copied().find(|&b| {
                    at(results, b, a).into_iter().filter(|j| j.job.replicate == r).any(|j| condition(j))
                })
            })
            .collect(),
    )
}

fn report(args: &DriftSweepArgs, run_file: &RunFile, out: &std::path::Path, results: &[JobScores]) -> Result<()> {
    let names: Vec<String> = results[0].slam.iter().map(|s| s.name.clone()).collect();
    let b_max = args.bias.iter().copied().fold(0.0, f64::max);
    let level = |v: Option<f64>| v.map_or(format!("> {b_max}"), |b| format!("{b}"));
    let fmt = |s: Spread| format!("{:.3} ({:.3}–{:.3})", s.mean, s.p10, s.p90);
    let mut md = format!(
        "# Drift sweep: {}\n\nConvention: {}. Each level has {} replicate{} (antithetic pairs from seed {}); a cell is the mean \
         over replicates with its 10–90 % range in brackets. Errors are mean position errors after rigid alignment (m); a run \
         fails when its final map holds a wrong loop link or its ATE (RMSE after alignment) passes {} m.\n",
        run_file.name,
        match args.convention {
            DriftConvention::Scenario => "the scenario's drift model, b × every systematic term (wheel radius and track errors included), the noise factor × every random term",
            DriftConvention::Batslam => "BatSLAM 2.0's, b × its heading bias (0.6°/m) and scale error (2 %), the noise factor × its random walk, no wheel-level errors",
        },
        args.seeds,
        if args.seeds == 1 { "" } else { "s" },
        run_file.scenario.seed,
        args.fail_above_m,
    );
    let mut summary = Vec::new();
    let mut bands: Vec<(String, Vec<[f64; 4]>)> = Vec::new();
    for &a in &args.noise {
        let mut odometry_band = Vec::new();
        for &b in &args.bias {
            let s = spread(&at(results, b, a).iter().map(|j| j.odometry_mean_error_m).collect::<Vec<_>>());
            odometry_band.push([b, s.mean, s.p10, s.p90]);
        }
        let suffix = if args.noise.len() > 1 { format!(", noise × {a}") } else { String::new() };
        bands.push((format!("odometry{suffix}"), odometry_band));
        for (k, name) in names.iter().enumerate() {
            let _ = write!(
                md,
                "\n## {name}{suffix}\n\n| b | odometry (m) | final map (m) | final map ÷ odometry | ATE (m) | runs with a wrong link | failed runs |\n|---:|---:|---:|---:|---:|---:|---:|\n"
            );
            let mut band = Vec::new();
            for &b in &args.bias {
                let jobs = at(results, b, a);
                let pick = |f: &dyn Fn(&JobScores) -> f64| spread(&jobs.iter().map(|j| f(j)).collect::<Vec<_>>());
                let slam = pick(&|j| j.slam[k].mean_error_m);
                band.push([b, slam.mean, slam.p10, slam.p90]);
                let wrong = jobs.iter().filter(|j| j.slam[k].wrong_links > 0).count();
                let failed = jobs.iter().filter(|j| j.slam[k].failed).count();
                let _ = writeln!(
                    md,
                    "| {b} | {} | {} | {} | {} | {wrong} / {n} | {failed} / {n} |",
                    fmt(pick(&|j| j.odometry_mean_error_m)),
                    fmt(slam),
                    fmt(pick(&|j| j.slam[k].ratio_to_odometry.unwrap_or(f64::NAN))),
                    fmt(pick(&|j| j.slam[k].ate_m)),
                    n = jobs.len()
                );
            }
            bands.push((format!("{name}{suffix}"), band));
            let no_better = breakdown_of(results, args, a, &|j| !(j.slam[k].ratio_to_odometry.unwrap_or(f64::INFINITY) < 1.0));
            let above = breakdown_of(results, args, a, &|j| !(j.slam[k].ate_m <= args.fail_above_m));
            let wrong = breakdown_of(results, args, a, &|j| j.slam[k].wrong_links > 0);
            let failed = breakdown_of(results, args, a, &|j| j.slam[k].failed);
            md.push_str("\nBreakdown: each replicate's smallest b where the condition first holds; median (10–90 % by nearest rank).\n\n");
            let describe = |bd: &Breakdown| {
                let reached = bd.per_replicate.iter().filter(|v| v.is_some()).count();
                match bd.median {
                    Some(median) => format!(
                        "b = {median} (10–90 %: {}–{}; reached in {reached} of {} replicates)",
                        level(bd.p10),
                        level(bd.p90),
                        bd.per_replicate.len()
                    ),
                    None => format!("not reached up to b = {b_max} in {} of {} replicates", bd.per_replicate.len() - reached, bd.per_replicate.len()),
                }
            };
            for (what, bd) in [
                ("final map no better than odometry", &no_better),
                (&*format!("ATE above {} m", args.fail_above_m), &above),
                ("a wrong link in the final map", &wrong),
                ("failed (either of the last two)", &failed),
            ] {
                let _ = writeln!(md, "- {what}: {}", describe(bd));
            }
            summary.push(serde_json::json!({
                "front_end": name,
                "noise_factor": a,
                "breakdown_no_better_than_odometry": no_better,
                "breakdown_ate_above_threshold": above,
                "breakdown_wrong_link": wrong,
                "breakdown_failed": failed,
            }));
        }
    }
    let series: Vec<BandSeries> = bands.iter().map(|(name, points)| BandSeries { name, points }).collect();
    plots::lines_with_error_bars(
        &out.join("drift_sweep.png"),
        "Mean position error against odometry bias factor b (bars: 10–90 % over replicates)",
        "bias factor b",
        "mean position error (m)",
        &series,
    )?;
    md.push_str("\n![error against drift](drift_sweep.png)\n");
    output::write_atomic(&out.join("sweep.md"), md.as_bytes())?;
    output::write_json(
        &out.join("sweep.json"),
        &serde_json::json!({
            "convention": args.convention,
            "fail_above_m": args.fail_above_m,
            "runs": results,
            "breakdown": summary,
        }),
    )?;
    println!("{md}");
    println!("results in {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_follow_numpy_linear_interpolation() {
        // numpy.percentile([1, 2, 3, 4, 10], [10, 50, 90]) = [1.4, 3.0, 7.6]
        let s = spread(&[3.0, 1.0, 10.0, 2.0, 4.0]);
        assert!((s.p10 - 1.4).abs() < 1e-12 && (s.p90 - 7.6).abs() < 1e-12, "{s:?}");
        assert!((s.mean - 4.0).abs() < 1e-12);
        assert!(spread(&[f64::NAN]).mean.is_nan());
    }

    #[test]
    fn breakdown_levels_sort_unreached_replicates_last() {
        let b = breakdown(vec![Some(1.0), None, Some(0.5), Some(2.0), None, Some(1.0)]);
        // Sorted: 0.5, 1, 1, 2, none, none; nearest rank 10 % → 1st, 50 % → 3rd, 90 % → 6th.
        assert_eq!((b.p10, b.median, b.p90), (Some(0.5), Some(1.0), None));
        let b = breakdown(vec![Some(0.25)]);
        assert_eq!((b.p10, b.median, b.p90), (Some(0.25), Some(0.25), Some(0.25)));
    }
}
