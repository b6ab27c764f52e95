//! `echoslam slam DATASET --config FILE --out DIR`: the SLAM core on any dataset in our format.

use crate::evaluation::{self, SlamRun};
use crate::output;
use anyhow::{Context, Result};
use clap::Args;
use echoslam_slam::pipeline::SlamConfig;
use echoslam_slam::{DatasetReader, Frame};
use std::path::PathBuf;

#[derive(Args)]
pub struct SlamArgs {
    /// Dataset directory (header.json + frames.bin, or frames.zst for a compact one).
    pub dataset: PathBuf,
    /// SLAM configuration TOML (see `echoslam config --defaults`); several files give several runs.
    #[arg(long = "config")]
    pub configs: Vec<PathBuf>,
    /// Output directory for trajectories, map, events and metrics (default results/slam; not with
    /// `--stream`, which prints its estimates).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Treat DATASET as a live frame stream (our stream format: magic, header JSON, records; `-` for
    /// standard input, or a FIFO / file) and print one JSON estimate per frame on standard output as it
    /// arrives. This is how a ROS node, MATLAB or Python script feeds the SLAM core live.
    #[arg(long)]
    pub stream: bool,
}

/// Online SLAM on a frame stream: one JSON line per frame, flushed, so a caller can read estimates live;
/// at the stream's end one `{"finish": …}` line with the finish's events and the finished map.
fn run_stream(args: &SlamArgs) -> Result<()> {
    use std::io::Write as _;
    if let Some(out) = &args.out {
        anyhow::bail!("--out {}: with --stream the estimates go to standard output, nothing is written", out.display());
    }
    if args.configs.len() > 1 {
        anyhow::bail!("--config: --stream runs one configuration, {} were given", args.configs.len());
    }
    let reader: Box<dyn std::io::Read> = if args.dataset.as_os_str() == "-" {
        Box::new(std::io::stdin().lock())
    } else {
        Box::new(std::fs::File::open(&args.dataset).with_context(|| format!("opening stream {}", args.dataset.display()))?)
    };
    let mut decoder = echoslam_slam::FrameDecoder::new(std::io::BufReader::new(reader)).context("reading the stream header")?;
    let config = match args.configs.first() {
        Some(path) => load_slam_config(path)?,
        None => SlamConfig::default(),
    };
    let mut slam = echoslam_slam::Slam::new(&config, decoder.header())?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    while let Some(frame) = decoder.next_frame()? {
        let estimate = slam.step(&frame)?;
        serde_json::to_writer(&mut out, &estimate)?;
        out.write_all(b"\n")?;
        out.flush()?;
    }
    // The stream's end is the run's: the closures nothing confirmed are reverted, and the finished map
    // (what `slam` writes as the final map) follows as one last line.
    let events = slam.finish();
    let finished = serde_json::json!({ "finish": { "events": events, "map_trajectory": slam.map_trajectory() } });
    serde_json::to_writer(&mut out, &finished)?;
    out.write_all(b"\n")?;
    out.flush()?;
    Ok(())
}

/// Reads a SLAM configuration file; errors name the file and the field.
pub fn load_slam_config(path: &std::path::Path) -> Result<SlamConfig> {
    let text = echoslam_numerics::input::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let config: SlamConfig = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
    config.validate().with_context(|| format!("{}", path.display()))?;
    Ok(config)
}

/// Opens a dataset, warning when its writer never closed it and saying so when its last frame was cut
/// short by an interrupted write; the records are checked against the closing record's checksums.
pub fn open_dataset(path: &std::path::Path) -> Result<echoslam_slam::Dataset> {
    let reader = open_reader(path)?;
    reader.read_all().with_context(|| format!("reading dataset {}", path.display()))
}

/// [`open_dataset`]'s checks and notices, leaving the frames unread.
pub(crate) fn open_reader(path: &std::path::Path) -> Result<DatasetReader> {
    let reader = DatasetReader::open(path).with_context(|| format!("opening dataset {}", path.display()))?;
    if let Some(notice) = reader.unfinished_notice() {
        eprintln!("warning: {}: {notice}", path.display());
    }
    if let Some(notice) = reader.truncation_notice() {
        eprintln!("note: {notice}");
    }
    Ok(reader)
}

/// One SLAM run over the frames of the dataset at `path` as they are read: memory holds the run's
/// templates and map, not the dataset's echoes. A thread of its own reads and checks the frames, so the
/// run's CPU time per frame is the SLAM's alone; with `keep_motion` it also returns every frame without
/// its echoes, what scoring the runs needs (time, odometry, ground truth).
fn run_streamed(name: &str, config: &SlamConfig, path: &std::path::Path, keep_motion: bool) -> Result<(SlamRun, Vec<Frame>)> {
    let reader = DatasetReader::open(path).with_context(|| format!("opening dataset {}", path.display()))?;
    let header = reader.header().clone();
    std::thread::scope(|scope| {
        let (send, frames) = std::sync::mpsc::sync_channel::<Box<Frame>>(64);
        let reading = scope.spawn(move || -> Result<Vec<Frame>> {
            let mut motion = Vec::new();
            for frame in reader.frames() {
                let frame = frame.with_context(|| format!("reading dataset {}", path.display()))?;
                if keep_motion {
                    motion.push(frame.motion());
                }
                if send.send(Box::new(frame)).is_err() {
                    break; // the run stopped on an error of its own
                }
            }
            Ok(motion)
        });
        let run = evaluation::run_slam_streamed(name, config, &header, frames.iter(), &mut |_| {});
        drop(frames);
        let motion = reading.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
        Ok((run?, motion))
    })
}

/// Every configuration over the dataset at `path`, side by side, each reading the frames as it goes
/// (each run is deterministic alone); returns the runs in input order and the dataset's frames without
/// their echoes (what scoring needs), gathered by the first run's reader.
pub(crate) fn run_all_streamed(configs: &[(String, SlamConfig)], path: &std::path::Path) -> Result<(Vec<SlamRun>, echoslam_slam::Dataset)> {
    let header = open_reader(path)?.header().clone();
    let finished: Vec<(SlamRun, Vec<Frame>)> = std::thread::scope(|scope| {
        let workers: Vec<_> = configs
            .iter()
            .enumerate()
            .map(|(k, (name, config))| scope.spawn(move || run_streamed(name, config, path, k == 0)))
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
            .collect::<Result<Vec<_>>>()
    })?;
    let (runs, mut motion): (Vec<SlamRun>, Vec<Vec<Frame>>) = finished.into_iter().unzip();
    let frames = motion.first_mut().map(std::mem::take).unwrap_or_default();
    Ok((runs, echoslam_slam::Dataset { header, frames }))
}

pub fn run(args: SlamArgs) -> Result<()> {
    if args.stream {
        return run_stream(&args);
    }
    let reader = open_reader(&args.dataset)?;
    if reader.is_empty() {
        anyhow::bail!("dataset {}: no frames (a header only): nothing to run SLAM on", args.dataset.display());
    }
    let configs: Vec<(String, SlamConfig)> = if args.configs.is_empty() {
        vec![("slam".to_string(), SlamConfig::default())]
    } else {
        args.configs
            .iter()
            .map(|p| Ok((p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "slam".into()), load_slam_config(p)?)))
            .collect::<Result<_>>()?
    };
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("results/slam"));
    output::create_dir(&out)?;
    // The configurations are checked against the header before any frame is read.
    for (name, config) in &configs {
        echoslam_slam::Slam::new(config, reader.header()).with_context(|| format!("SLAM run '{name}'"))?;
    }
    let (runs, dataset) = run_all_streamed(&configs, &args.dataset)?;
    for run in &runs {
        output::write_slam_run(&out, run)?;
        output::write_tum(&out.join(format!("slam_{}_map.tum", run.name)), &evaluation::map_trajectory(run))?;
    }
    output::write_tum(&out.join("odometry.tum"), &evaluation::odometry_trajectory(&dataset))?;
    if dataset.frames.iter().all(|f| f.ground_truth.is_some()) && dataset.frames.len() >= 2 {
        output::write_tum(&out.join("ground_truth.tum"), &evaluation::ground_truth(&dataset)?)?;
        let metrics = evaluation::evaluate(&dataset, &runs)?;
        output::write_json(&out.join("metrics.json"), &metrics)?;
        println!("{}", output::summary_table(&metrics));
    } else if dataset.frames.len() < 2 {
        println!("the dataset has 1 frame: trajectories written, no metrics (evaluation needs at least 2)");
    } else {
        let missing = dataset.frames.iter().filter(|f| f.ground_truth.is_none()).count();
        println!("{missing} of {} frames have no ground truth: trajectories written, no metrics", dataset.frames.len());
    }
    println!("results in {}", out.display());
    Ok(())
}
