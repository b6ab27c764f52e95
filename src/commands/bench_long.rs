//! `echoslam bench long`: how a whole run's cost grows with its length. The office scenario's main loop
//! is driven 1, 2, 5 and 10 km (its laps split in thirds: forward, reverse, then closing laps the first
//! way), each as `echoslam run` in a child process of its own, so its peak resident memory is its own.
//! Reports wall time, peak RSS, each SLAM run's CPU per frame, templates and experiences, and final map
//! ÷ odometry, as a Markdown table, a JSON file and a plot.

use crate::commands::run::DatasetChoice;
use crate::output;
use crate::report::plots::{self, Series};
use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct LongBenchArgs {
    /// Distances to drive, in kilometres, comma-separated (each 0.1–100).
    #[arg(long, value_delimiter = ',', default_value = "1,2,5,10")]
    pub km: Vec<f64>,
    /// Results folder (default: results/bench-long).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Each run's dataset: `compact` or `full` (written to disk, frames streamed from it) or `none`.
    #[arg(long, default_value = "compact")]
    pub dataset: DatasetChoice,
    /// Keep each run's dataset (by default deleted once the run is scored: 10 km compact is ~6 GB).
    #[arg(long)]
    pub keep_datasets: bool,
}

/// The office's main loop, metres a lap.
const LAP_M: f64 = 100.1;

/// One run of the benchmark.
#[derive(Debug, Serialize)]
struct LongRun {
    km: f64,
    laps: [u32; 3],
    distance_m: f64,
    frames: u64,
    wall_s: f64,
    peak_rss_mb: f64,
    /// Per SLAM run: name, CPU ms per frame, templates, experiences, final map ÷ odometry.
    slam: Vec<LongSlam>,
}

#[derive(Debug, Serialize)]
struct LongSlam {
    name: String,
    ms_per_frame: f64,
    templates: u64,
    experiences: u64,
    error_ratio_to_odometry: Option<f64>,
}

/// Forward, reverse and closing laps for `km`: thirds, the remainder forward.
fn laps_for(km: f64) -> [u32; 3] {
    let total = ((km * 1000.0 / LAP_M).round() as u32).max(1);
    let third = total / 3;
    [total - 2 * third, third, third]
}

/// The bundled office scenario with `laps` and a time limit that the route cannot reach.
fn scenario_text(laps: [u32; 3]) -> Result<String> {
    let text = echoslam_sim::scenario::Scenario::bundled_text("office").context("the bundled office scenario")?;
    let mut table: toml::Table = toml::from_str(text).context("the bundled office scenario")?;
    let route = table
        .get_mut("controller")
        .and_then(|c| c.get_mut("route"))
        .and_then(|r| r.as_table_mut())
        .context("the office scenario has no [controller.route]")?;
    for (key, n) in ["laps", "reverse_laps", "closing_laps"].into_iter().zip(laps) {
        route.insert(key.into(), toml::Value::Integer(n.into()));
    }
    let speed = route.get("speed_m_s").and_then(toml::Value::as_float).unwrap_or(0.4);
    let laps_total: u32 = laps.iter().sum();
    let stop = table.get_mut("stop").and_then(|s| s.as_table_mut()).context("the office scenario has no [stop]")?;
    // Three times the driving time: the turns and the slow starts stay well inside it.
    stop.insert("duration_s".into(), toml::Value::Float((3.0 * laps_total as f64 * LAP_M / speed).round()));
    toml::to_string(&table).context("writing the scenario")
}

/// Runs `command` to its end; returns its wall time (s) and peak resident memory (bytes).
#[cfg(unix)]
fn run_measured(command: &mut std::process::Command) -> Result<(f64, f64, std::process::ExitStatus)> {
    use std::os::unix::process::ExitStatusExt as _;
    let started = std::time::Instant::now();
    let child = command.spawn().context("starting the run")?;
    let mut status = 0;
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `child` is ours and not yet waited for; `status` and `usage` outlive the call.
    let pid = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    if pid < 0 {
        bail!("waiting for the run: {}", std::io::Error::last_os_error());
    }
    // ru_maxrss is in kilobytes on Linux.
    Ok((started.elapsed().as_secs_f64(), usage.ru_maxrss as f64 * 1024.0, std::process::ExitStatus::from_raw(status)))
}

#[cfg(not(unix))]
fn run_measured(_command: &mut std::process::Command) -> Result<(f64, f64, std::process::ExitStatus)> {
    bail!("bench long measures peak memory with wait4, which only Unix systems have")
}

fn read_run(km: f64, laps: [u32; 3], dir: &Path, wall_s: f64, peak_rss: f64) -> Result<LongRun> {
    let path = dir.join("metrics.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let json: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}", path.display()))?;
    let metrics = &json["metrics"];
    let slam = metrics["slam"]
        .as_array()
        .with_context(|| format!("{}: no metrics.slam", path.display()))?
        .iter()
        .map(|r| LongSlam {
            name: r["name"].as_str().unwrap_or("?").to_string(),
            ms_per_frame: r["ms_per_frame"].as_f64().unwrap_or(f64::NAN),
            templates: r["templates"].as_u64().unwrap_or(0),
            experiences: r["experiences"].as_u64().unwrap_or(0),
            error_ratio_to_odometry: r["error_ratio_to_odometry"].as_f64(),
        })
        .collect();
    Ok(LongRun {
        km,
        laps,
        distance_m: metrics["distance_m"].as_f64().unwrap_or(f64::NAN),
        frames: metrics["frames"].as_u64().unwrap_or(0),
        wall_s,
        peak_rss_mb: peak_rss / 1e6,
        slam,
    })
}

fn markdown(runs: &[LongRun]) -> String {
    let mut md = String::from(
        "| Run | Frames | Wall time | Peak RSS | SLAM ms/frame | Templates | Experiences | Final map ÷ odometry |\n|---|---:|---:|---:|---|---|---|---|\n",
    );
    let join = |f: &dyn Fn(&LongSlam) -> String, r: &LongRun| r.slam.iter().map(f).collect::<Vec<_>>().join(" / ");
    for r in runs {
        let _ = writeln!(
            md,
            "| {:.1} km (laps {}+{}+{}) | {} | {:.1} s | {:.2} GB | {} | {} | {} | {} |",
            r.distance_m / 1e3,
            r.laps[0],
            r.laps[1],
            r.laps[2],
            r.frames,
            r.wall_s,
            r.peak_rss_mb / 1e3,
            join(&|s| format!("{:.2}", s.ms_per_frame), r),
            join(&|s| s.templates.to_string(), r),
            join(&|s| s.experiences.to_string(), r),
            join(&|s| s.error_ratio_to_odometry.map_or("—".into(), |x| format!("{x:.3}")), r),
        );
    }
    if let Some(first) = runs.first() {
        let names: Vec<&str> = first.slam.iter().map(|s| s.name.as_str()).collect();
        let _ = writeln!(md, "\nSLAM columns: {}.", names.join(" / "));
    }
    md
}

fn plot(path: &Path, runs: &[LongRun]) -> Result<()> {
    let Some(first) = runs.first() else { return Ok(()) };
    let mut series: Vec<(String, Vec<[f64; 2]>)> = first
        .slam
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let points = runs.iter().filter_map(|r| r.slam.get(i).map(|s| [r.distance_m / 1e3, s.ms_per_frame])).collect();
            (format!("{} ms/frame", s.name), points)
        })
        .collect();
    series.push(("peak RSS (GB)".into(), runs.iter().map(|r| [r.distance_m / 1e3, r.peak_rss_mb / 1e3]).collect()));
    series.push(("wall time (min)".into(), runs.iter().map(|r| [r.distance_m / 1e3, r.wall_s / 60.0]).collect()));
    let series: Vec<Series> = series.iter().map(|(name, points)| Series { name, points }).collect();
    plots::lines(path, "Long runs: cost against distance", "distance driven (km)", "ms / frame, GB, minutes", &series, false)
}

pub fn run(args: LongBenchArgs) -> Result<()> {
    if args.km.is_empty() {
        bail!("--km: give at least one distance");
    }
    if let Some(km) = args.km.iter().find(|km| !(km.is_finite() && (0.1..=100.0).contains(*km))) {
        bail!("--km {km}: each distance must be between 0.1 and 100 km");
    }
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results/bench-long"));
    output::create_dir(&out)?;
    let exe = std::env::current_exe().context("finding the echoslam executable")?;
    let dataset = match args.dataset {
        DatasetChoice::Full => "full",
        DatasetChoice::Compact => "compact",
        DatasetChoice::None => "none",
    };
    let mut runs = Vec::new();
    for &km in &args.km {
        let laps = laps_for(km);
        let name = format!("office-{km}km");
        let scenario = out.join(format!("{name}.toml"));
        output::write_atomic(&scenario, scenario_text(laps)?.as_bytes())?;
        let dir = out.join(&name);
        eprintln!("bench long: {name} ({} laps)", laps.iter().sum::<u32>());
        let mut command = std::process::Command::new(&exe);
        command.arg("run").arg(&scenario).arg("--no-rrd").arg("--force").args(["--dataset", dataset]).arg("--out").arg(&dir);
        let (wall_s, peak_rss, status) = run_measured(&mut command)?;
        if !status.success() {
            bail!("{name}: the run failed ({status}); its status is in {}", dir.join("run-status.json").display());
        }
        let run = read_run(km, laps, &dir, wall_s, peak_rss)?;
        if !args.keep_datasets {
            let _ = std::fs::remove_dir_all(dir.join("dataset"));
        }
        eprintln!("bench long: {name}: {:.1} s, peak RSS {:.2} GB", run.wall_s, run.peak_rss_mb / 1e3);
        runs.push(run);
        // Written after every run, so a long bench that is stopped keeps what it measured.
        output::write_json(&out.join("long.json"), &runs)?;
        output::write_atomic(&out.join("long.md"), markdown(&runs).as_bytes())?;
        plot(&out.join("long.png"), &runs)?;
    }
    println!("{}", markdown(&runs));
    println!("results in {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laps_split_in_thirds_and_reach_the_distance() {
        assert_eq!(laps_for(1.0), [4, 3, 3]);
        assert_eq!(laps_for(10.0), [34, 33, 33]);
        assert_eq!(laps_for(0.1), [1, 0, 0]);
    }

    #[test]
    fn the_scenario_is_the_office_with_the_laps_and_a_long_enough_limit() {
        let text = scenario_text([34, 33, 33]).expect("scenario");
        let run_file = crate::run_file::RunFile::from_toml_str(&text, "test", "office-10km", None).expect("valid scenario");
        let route = &run_file.scenario.controller.route;
        assert_eq!((route.laps, route.reverse_laps, route.closing_laps), (34, 33, 33));
        let limit = run_file.scenario.stop.duration_s.expect("a time limit");
        assert!(limit > 100.0 * LAP_M / route.speed_m_s * 2.0, "limit {limit} s");
    }

    #[test]
    fn bad_distances_are_refused_before_any_run() {
        for km in [vec![], vec![0.0], vec![f64::NAN], vec![1.0, 1e9]] {
            let args = LongBenchArgs { km, out: Some(std::env::temp_dir().join("echoslam-never")), dataset: DatasetChoice::None, keep_datasets: false };
            let err = run(args).expect_err("refused").to_string();
            assert!(err.starts_with("--km"), "{err}");
        }
    }
}
