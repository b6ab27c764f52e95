//! `echoslam run [SCENARIO]` (and `cargo run --release` without arguments): simulate → SLAM with every
//! configured front-end on the same dataset (alongside the simulation, reading its frames as they are
//! written) → evaluate against ground truth → results folder with the dataset, TUM trajectories,
//! `metrics.json`, `report.md` with PNG plots and `recording.rrd`.

use crate::evaluation::{self, SlamRun};
use crate::frame_feed::{FrameFeed, KeptEchoes};
use crate::run_echoes::RunEchoes;
use crate::output;
use crate::report;
use crate::run_file::RunFile;
use echoslam_sensors::gpu::Backend;
use anyhow::{bail, Context, Result};
use clap::Args;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Default)]
pub struct RunArgs {
    /// Bundled scenario name or scenario TOML file (default: the office).
    pub scenario: Option<String>,
    /// Results folder (default: results/NAME).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where to save the rerun recording (default: OUT/recording.rrd).
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Also stream the recording to a rerun viewer started from PATH, when one is installed.
    #[arg(long)]
    pub spawn: bool,
    /// Do not write a rerun recording.
    #[arg(long)]
    pub no_rrd: bool,
    /// Write into OUT even when it holds files that are not an earlier run's results (they are kept,
    /// unless a result of the same name replaces them).
    #[arg(long)]
    pub force: bool,
    /// Echo rendering: `cpu` (the reference engine), `gpu` (wgpu batch synthesis; needs a build with
    /// `--features gpu` and a GPU or Mesa's software Vulkan), or `auto` (the GPU when there is one).
    #[arg(long, default_value = "cpu")]
    pub backend: Backend,
    /// The dataset: `compact` (int16 ADC codes, zstd chunks; lossless), `full` (float32, memory-mappable)
    /// or `none` (trajectories, templates and metrics only). Default: the scenario's `dataset.storage`.
    #[arg(long)]
    pub dataset: Option<DatasetChoice>,
}

/// What `--dataset` asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DatasetChoice {
    Full,
    Compact,
    None,
}

impl DatasetChoice {
    /// Applies the choice to `run_file`; returns whether a dataset is written.
    pub fn apply(choice: Option<DatasetChoice>, run_file: &mut RunFile) -> bool {
        use echoslam_sim::scenario::DatasetStorage;
        match choice {
            Some(DatasetChoice::Full) => run_file.scenario.dataset.storage = DatasetStorage::Full,
            Some(DatasetChoice::Compact) => run_file.scenario.dataset.storage = DatasetStorage::Compact,
            Some(DatasetChoice::None) => return false,
            None => {}
        }
        true
    }
}

/// `run-status.json`: lets a rerun tell a finished results folder from an interrupted or failed one.
#[derive(Serialize, Deserialize)]
struct RunStatus {
    /// "simulating", "slam", "complete" or "failed".
    state: String,
    /// Why a failed run failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    error: Option<String>,
    /// The files the finished run wrote, relative to the folder: what a rerun replaces, and nothing else.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    files: Vec<String>,
}

/// Every file under `dir` (relative paths), the aside folders of earlier runs left out.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(dir.join(&rel)) else { continue };
        for entry in entries.flatten() {
            let name = entry.file_name();
            let text = name.to_string_lossy();
            if rel.as_os_str().is_empty() && (text.starts_with("interrupted-") || text.starts_with("failed-")) {
                continue;
            }
            let path = rel.join(&name);
            match entry.file_type() {
                Ok(t) if t.is_dir() => stack.push(path),
                Ok(_) => files.push(path),
                Err(_) => {}
            }
        }
    }
    files.sort();
    files
}

/// Refuses a results folder that holds files but no run status (someone else's files), unless forced.
fn check_folder_is_ours(out: &Path, force: bool) -> Result<()> {
    if force || out.join(STATUS_FILE).exists() {
        return Ok(());
    }
    let foreign = files_under(out);
    if let Some(first) = foreign.first() {
        bail!(
            "--out {}: the folder holds {} file(s) that are not an echoslam run's results (e.g. {}); choose another \
             folder, or pass --force to write beside them",
            out.display(),
            foreign.len(),
            first.display()
        );
    }
    Ok(())
}

const STATUS_FILE: &str = "run-status.json";

/// Makes room for a run in `out`: a finished run's dataset is replaced (the scenario reproduces it bit for
/// bit), and an interrupted or failed run's folder contents are moved aside (never deleted), to
/// `interrupted-K` or `failed-K`; either is said.
fn make_room(out: &Path) -> Result<()> {
    let status_path = out.join(STATUS_FILE);
    let Ok(text) = std::fs::read_to_string(&status_path) else { return Ok(()) };
    let status = serde_json::from_str::<RunStatus>(&text).ok();
    let state = status.as_ref().map_or_else(|| "unreadable".to_string(), |s| s.state.clone());
    if state == "complete" {
        // Only what the finished run wrote goes (its dataset is reproduced bit for bit by the scenario).
        let mut written = status.map(|s| s.files).unwrap_or_default();
        if written.is_empty() {
            // A status without its file list: the dataset's files are the run's for sure.
            use echoslam_slam::dataset::{CLOSED_FILE, COMPRESSED_FRAMES_FILE, FRAMES_FILE, HEADER_FILE};
            written = [HEADER_FILE, FRAMES_FILE, COMPRESSED_FRAMES_FILE, CLOSED_FILE]
                .iter()
                .map(|f| format!("dataset/{f}"))
                .collect();
        }
        eprintln!("note: replacing the finished run in {}", out.display());
        for file in &written {
            let path = out.join(file);
            if Path::new(file).components().any(|c| !matches!(c, std::path::Component::Normal(_))) {
                continue;
            }
            if let Err(e) = std::fs::remove_file(&path) {
                if e.kind() != std::io::ErrorKind::NotFound {
                    return Err(anyhow::Error::new(e).context(format!("removing {}", path.display())));
                }
            }
        }
        let _ = std::fs::remove_dir(out.join("dataset"));
        return Ok(());
    }
    let failed = state == "failed";
    let kind = if failed { "failed" } else { "interrupted" };
    let mut k = 1;
    let aside = loop {
        let candidate = out.join(format!("{kind}-{k}"));
        if !candidate.exists() {
            break candidate;
        }
        k += 1;
    };
    output::create_dir(&aside)?;
    for entry in std::fs::read_dir(out)? {
        let entry = entry?;
        let name = entry.file_name();
        let name_text = name.to_string_lossy();
        if name_text.starts_with("interrupted-") || name_text.starts_with("failed-") {
            continue;
        }
        std::fs::rename(entry.path(), aside.join(&name))?;
    }
    let frames = echoslam_slam::DatasetReader::open(aside.join("dataset")).map(|r| r.len()).ok();
    let (what, dataset) = match status.and_then(|s| s.error) {
        Some(error) if failed => (format!("failed ({error})"), "dataset"),
        _ => (format!("was interrupted ({state})"), "dataset prefix"),
    };
    eprintln!(
        "note: the previous run in {} {what}; its files, including a readable {dataset}{}, \
         were moved to {}. `echoslam slam {}` runs SLAM on it.",
        out.display(),
        frames.map_or(String::new(), |n| format!(" of {n} whole frames")),
        aside.display(),
        aside.join("dataset").display()
    );
    Ok(())
}

fn write_status(out: &Path, state: &str) -> Result<()> {
    output::write_json(&out.join(STATUS_FILE), &RunStatus { state: state.into(), error: None, files: Vec::new() })
}

/// Timings of the stages, seconds (wall clock).
#[derive(Serialize, Default, Clone)]
pub struct Timings {
    /// The simulation, from the start of the run.
    pub simulate_s: f64,
    /// SLAM after the simulation ended (all of it, unless it ran alongside).
    pub slam_s: f64,
    /// Whether the SLAM runs read the frames as the simulation wrote them.
    pub slam_alongside: bool,
    pub evaluate_and_report_s: f64,
    pub total_s: f64,
}

pub fn run(args: RunArgs) -> Result<()> {
    let started = Instant::now();
    let name = args.scenario.clone().unwrap_or_else(|| echoslam_sim::scenario::bundled_names()[0].to_string());
    let mut run_file = RunFile::load(&name)?;
    let keep_dataset = DatasetChoice::apply(args.dataset, &mut run_file);
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results").join(&run_file.name));
    // Bad input is reported before a finished run's dataset makes room for this one.
    let (world, robot) = load_world_and_robot(&run_file)?;
    output::create_dir(&out)?;
    check_folder_is_ours(&out, args.force)?;
    make_room(&out)?;
    let before = files_under(&out);
    write_status(&out, "simulating")?;
    let result = run_in(&args, &run_file, &world, &robot, &out, keep_dataset, started);
    if result.is_ok() {
        // The finished run's own files, for a rerun to replace (files that were there before are not).
        let files: Vec<String> = files_under(&out)
            .into_iter()
            .filter(|f| !before.contains(f) && f.as_os_str() != STATUS_FILE)
            .map(|f| f.display().to_string())
            .collect();
        output::write_json(&out.join(STATUS_FILE), &RunStatus { state: "complete".into(), error: None, files })?;
    }
    if let Err(e) = &result {
        // A failed run says so, so that a rerun does not take it for an interrupted one.
        let status = RunStatus { state: "failed".into(), error: Some(format!("{e:#}")), files: Vec::new() };
        let _ = output::write_json(&out.join(STATUS_FILE), &status);
    }
    result
}

/// The run behind [`run`], once its results folder is ready.
fn run_in(
    args: &RunArgs,
    run_file: &RunFile,
    world: &echoslam_worlds::World,
    robot: &echoslam_robots::RobotModel,
    out: &Path,
    keep_dataset: bool,
    started: Instant,
) -> Result<()> {
    let mut timings = Timings::default();
    let dataset_dir = out.join("dataset");
    let dataset_dir = keep_dataset.then_some(dataset_dir.as_path());
    let (summary, dataset, echoes, runs) = if shares_a_front_end(&run_file.slam) {
        // Runs that share a front-end read one set of templates, made over the whole dataset: SLAM
        // follows the simulation.
        let mut summary = simulate_loaded(&run_file, &world, &robot, dataset_dir, args.backend)?;
        timings.simulate_s = started.elapsed().as_secs_f64();
        write_status(&out, "slam")?;
        let dataset = match dataset_dir {
            Some(dir) => crate::commands::slam::open_dataset(dir)?,
            None => summary.dataset.take().context("the simulation kept no dataset in memory")?,
        };
        let t = Instant::now();
        let runs = run_all_slam(&run_file.slam, &dataset)?;
        timings.slam_s = t.elapsed().as_secs_f64();
        (summary, dataset, RunEchoes::InMemory, runs)
    } else {
        timings.slam_alongside = true;
        let (summary, dataset, runs) = simulate_with_slam(&run_file, &world, &robot, dataset_dir, args.backend, &out, started, &mut timings)?;
        (summary, dataset, RunEchoes::open(dataset_dir)?, runs)
    };

    let t = Instant::now();
    let metrics = evaluation::evaluate(&dataset, &runs)?;
    output::write_tum(&out.join("ground_truth.tum"), &evaluation::ground_truth(&dataset)?)?;
    output::write_tum(&out.join("odometry.tum"), &evaluation::odometry_trajectory(&dataset))?;
    for run in &runs {
        output::write_slam_run(&out, run)?;
        output::write_tum(&out.join(format!("slam_{}_map.tum", run.name)), &evaluation::map_trajectory(run))?;
    }
    let provenance = serde_json::json!({
        "scenario": run_file.name,
        "source": run_file.scenario.source,
        "seed": run_file.scenario.seed,
        "world": run_file.scenario.world,
        "robot": run_file.scenario.robot,
        "software_version": env!("CARGO_PKG_VERSION"),
        "simulation": summary.figures(),
    });
    report::write_run_report(&out, &run_file.name, &world, &dataset, &echoes, &runs, &metrics)?;
    timings.evaluate_and_report_s = t.elapsed().as_secs_f64();
    if !args.no_rrd {
        let rrd = args.rrd.clone().unwrap_or_else(|| out.join("recording.rrd"));
        record(&rrd, args.spawn, &world, &dataset, &echoes, &runs)?;
    }
    timings.total_s = started.elapsed().as_secs_f64();
    output::write_json(
        &out.join("metrics.json"),
        &serde_json::json!({ "provenance": provenance, "timings": timings, "metrics": metrics }),
    )?;
    write_status(&out, "complete")?;
    println!("{}", output::summary_table(&metrics));
    if let Some(notice) = summary.time_limit_notice(&run_file.scenario.stop, run_file.scenario.controller.kind) {
        eprintln!("note: {notice}");
    }
    let slam = if timings.slam_alongside { "SLAM alongside, done" } else { "SLAM" };
    println!(
        "simulated {:.0} s ({:.1} m) in {:.1} s; {slam} {:.1} s after; total {:.1} s. Results in {}",
        summary.duration_s,
        summary.distance_m,
        timings.simulate_s,
        timings.slam_s,
        timings.total_s,
        out.display()
    );
    Ok(())
}

/// Simulates the scenario into `dataset_dir` with a progress bar, rendering echoes on `backend`.
pub fn simulate(run_file: &RunFile, dataset_dir: &Path, backend: Backend) -> Result<echoslam_sim::runner::RunSummary> {
    let (world, robot) = load_world_and_robot(run_file)?;
    simulate_loaded(run_file, &world, &robot, Some(dataset_dir), backend)
}

/// The scenario's world and robot, checked and loaded (errors name the run).
fn load_world_and_robot(run_file: &RunFile) -> Result<(echoslam_worlds::World, echoslam_robots::RobotModel)> {
    use echoslam_sim::runner;
    let context = || format!("simulating {}", run_file.name);
    let scenario = &run_file.scenario;
    scenario.validate().with_context(context)?;
    Ok((runner::load_world(scenario).with_context(context)?, runner::load_robot(scenario).with_context(context)?))
}

/// [`simulate`] with the world and robot already loaded (no `dataset_dir`: the dataset stays in memory,
/// in the summary).
fn simulate_loaded(
    run_file: &RunFile,
    world: &echoslam_worlds::World,
    robot: &echoslam_robots::RobotModel,
    dataset_dir: Option<&Path>,
    backend: Backend,
) -> Result<echoslam_sim::runner::RunSummary> {
    let context = || format!("simulating {}", run_file.name);
    let bar = output::progress_bar(1000, "simulate");
    let mut progress = |p: echoslam_sim::Progress| bar.set_position((p.fraction * 1000.0) as u64);
    let mut run = echoslam_sim::ScenarioRun::new(&run_file.scenario).world(world).robot(robot).backend(backend);
    if let Some(dir) = dataset_dir {
        run = run.out_dir(dir);
    }
    let summary = run.progress(&mut progress).run().with_context(context)?;
    bar.finish_and_clear();
    if let Some(note) = &summary.render_backend.note {
        eprintln!("echo rendering: {note}");
    }
    Ok(summary)
}

/// Whether two runs use the same front-end (they then share its templates; see [`run_all_slam`]).
fn shares_a_front_end(configs: &[(String, echoslam_slam::pipeline::SlamConfig)]) -> bool {
    configs.iter().enumerate().any(|(i, (_, a))| configs[..i].iter().any(|(_, b)| a.frontend == b.frontend))
}

/// Frames whose echoes a run without a dataset on disk keeps for its report and recording: 512 frames
/// (about 130 MB of the default run's sensors) spread evenly over the run, whatever its length.
const KEPT_ECHO_FRAMES: usize = 512;

/// Frames the simulation may be ahead of the slowest SLAM run (about 130 MB of the default run's
/// echoes); beyond, it waits.
const MAX_FRAMES_WAITING: usize = 512;

/// Simulates `run_file` into `dataset_dir` with every SLAM run alongside, one thread each, reading the
/// frames as they are written (from memory: [`FrameFeed`], which lets go of a frame's echoes once every
/// run has passed it, so memory does not grow with the echoes of the whole run). The cores the rendering leaves idle between
/// its batches go to SLAM, and SLAM is nearly done when the simulation ends. Each run is bit for bit the
/// run on the finished dataset. Returns the simulation's summary, the dataset and the runs in input order.
#[allow(clippy::too_many_arguments)]
fn simulate_with_slam(
    run_file: &RunFile,
    world: &echoslam_worlds::World,
    robot: &echoslam_robots::RobotModel,
    dataset_dir: Option<&Path>,
    backend: Backend,
    out: &Path,
    started: Instant,
    timings: &mut Timings,
) -> Result<(echoslam_sim::runner::RunSummary, echoslam_slam::Dataset, Vec<SlamRun>)> {
    // With a dataset on disk the report and recording read the echoes back from it; without, the feed
    // keeps a sample of them.
    let kept = if dataset_dir.is_some() { KeptEchoes::None } else { KeptEchoes::Sample { max_frames: KEPT_ECHO_FRAMES } };
    let mut slam_started = None;
    let scenario = (run_file.name.as_str(), &run_file.scenario);
    let (summary, dataset, runs) = simulate_alongside(scenario, &run_file.slam, world, robot, dataset_dir, backend, kept, || {
        timings.simulate_s = started.elapsed().as_secs_f64();
        slam_started = Some(Instant::now());
        write_status(out, "slam")
    })?;
    timings.slam_s = slam_started.map_or(0.0, |t| t.elapsed().as_secs_f64());
    Ok((summary, dataset, runs))
}

/// Simulates `scenario` with every run of `slam` reading the frames as they are made, each on a thread
/// of its own; a frame's echoes are let go once every run has read it (`kept` says what the returned
/// dataset keeps of them). `simulated` is called when the simulation ends, before the runs are awaited.
/// The scenario comes with the name its errors give.
#[allow(clippy::too_many_arguments)]
pub(crate) fn simulate_alongside(
    (name, scenario): (&str, &echoslam_sim::scenario::Scenario),
    slam: &[(String, echoslam_slam::pipeline::SlamConfig)],
    world: &echoslam_worlds::World,
    robot: &echoslam_robots::RobotModel,
    dataset_dir: Option<&Path>,
    backend: Backend,
    kept: KeptEchoes,
    simulated: impl FnOnce() -> Result<()>,
) -> Result<(echoslam_sim::runner::RunSummary, echoslam_slam::Dataset, Vec<SlamRun>)> {
    use echoslam_sim::runner::{self, Feed};
    let feed = FrameFeed::new(kept, MAX_FRAMES_WAITING);
    let readers: Vec<_> = slam.iter().map(|_| feed.reader()).collect();
    let bars = indicatif::MultiProgress::new();
    let sim_bar = bars.add(output::progress_bar(1000, "simulate"));
    let (summary, runs) = std::thread::scope(|scope| {
        let workers: Vec<_> = slam
            .iter()
            .zip(readers)
            .map(|((name, config), frames)| {
                let bar = bars.add(output::frame_counter(name));
                let feed = &feed;
                scope.spawn(move || -> Result<SlamRun> {
                    let header = feed.header().context("the simulation ended before its dataset header")?;
                    let progress = &mut |k: usize| bar.set_position(k as u64);
                    // Each run has a thread of its own and the rendering has the pool: a run's searches stay
                    // on its thread (same results on any thread count), so its CPU per frame is all counted.
                    let mut config = config.clone();
                    config.views.parallel_min_templates = usize::MAX;
                    let run = evaluation::run_slam_streamed(name, &config, &header, frames, progress);
                    bar.finish_and_clear();
                    run
                })
            })
            .collect();
        let mut progress = |p: echoslam_sim::Progress| sim_bar.set_position((p.fraction * 1000.0) as u64);
        let mut hand_over = |fed: Feed| {
            match fed {
                Feed::Header(header) => feed.set_header(header),
                Feed::Frame(frame) => feed.push(frame),
            }
            std::ops::ControlFlow::Continue(())
        };
        let mut run = runner::ScenarioRun::new(scenario).world(world).robot(robot).backend(backend);
        if let Some(dir) = dataset_dir {
            run = run.out_dir(dir);
        }
        let summary = run.progress(&mut progress).feed(&mut hand_over).run();
        // Also on failure: the runs then end after the frames there are.
        feed.close();
        sim_bar.finish_and_clear();
        let summary = summary.map_err(anyhow::Error::from).and_then(|s| simulated().map(|()| s));
        let runs: Vec<Result<SlamRun>> = workers.into_iter().map(join).collect();
        (summary, runs)
    });
    let summary = summary.with_context(|| format!("simulating {name}"))?;
    if let Some(note) = &summary.render_backend.note {
        eprintln!("echo rendering: {note}");
    }
    let runs = runs.into_iter().collect::<Result<Vec<_>>>()?;
    let dataset = feed.into_dataset().context("the simulation handed over no dataset header")?;
    Ok((summary, dataset, runs))
}

/// Every SLAM run on the same dataset, in parallel (each run is itself deterministic), in input order.
/// One thread per run rather than a pool of one per core: the operating system then shares the cores
/// between all runs to the end, where a pool would leave a core idle while its last run finishes
/// (three runs on two cores: 19.5 s instead of 24.5 s for the default job). Runs with the same front-end
/// (a study of SLAM parameters) read one set of templates, made first, bit for bit what each would make.
pub fn run_all_slam(configs: &[(String, echoslam_slam::pipeline::SlamConfig)], dataset: &echoslam_slam::Dataset) -> Result<Vec<SlamRun>> {
    // The first run of every front-end that more than one run uses makes its templates for all of them.
    let makers: Vec<usize> = (0..configs.len())
        .filter(|&i| {
            let same: Vec<usize> = (0..configs.len()).filter(|&j| configs[j].1.frontend == configs[i].1.frontend).collect();
            same.len() > 1 && same[0] == i
        })
        .collect();
    let templates: Vec<evaluation::FrameTemplates> = std::thread::scope(|scope| {
        let workers: Vec<_> =
            makers.iter().map(|&i| scope.spawn(move || evaluation::frame_templates(&configs[i].0, &configs[i].1, dataset))).collect();
        workers.into_iter().map(join).collect::<Result<Vec<_>>>()
    })?;
    let bars = indicatif::MultiProgress::new();
    std::thread::scope(|scope| {
        let workers: Vec<_> = configs
            .iter()
            .map(|(name, config)| {
                let bar = bars.add(output::progress_bar(dataset.frames.len() as u64, name));
                let from = makers.iter().position(|&i| configs[i].1.frontend == config.frontend).map(|k| &templates[k]);
                scope.spawn(move || {
                    let progress = &mut |k: usize| bar.set_position(k as u64);
                    let run = match from {
                        Some(t) => evaluation::run_slam_on_templates(name, config, dataset, t, progress),
                        None => evaluation::run_slam(name, config, dataset, progress),
                    };
                    bar.finish_and_clear();
                    run
                })
            })
            .collect();
        workers.into_iter().map(join).collect()
    })
}

/// A scoped thread's result; its panic goes on in the caller.
fn join<T>(worker: std::thread::ScopedJoinHandle<'_, T>) -> T {
    worker.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
}

#[cfg(feature = "rerun")]
fn record(path: &Path, spawn: bool, world: &echoslam_worlds::World, dataset: &echoslam_slam::Dataset, echoes: &RunEchoes, runs: &[SlamRun]) -> Result<()> {
    crate::viz::record_run(path, spawn, world, dataset, echoes, runs)
}

#[cfg(not(feature = "rerun"))]
fn record(_path: &Path, _spawn: bool, _world: &echoslam_worlds::World, _dataset: &echoslam_slam::Dataset, _echoes: &RunEchoes, _runs: &[SlamRun]) -> Result<()> {
    eprintln!("note: built without the `rerun` feature: no recording written");
    Ok(())
}
