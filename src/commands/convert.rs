//! `echoslam convert IN OUT`: datasets to and from other tools' formats: BatSLAM 2.0's `.mat` layout
//! (MATLAB v7) for the binaural sonar ([`crate::batslam_mat`]), and ROS 2 bags in MCAP
//! ([`crate::ros_bag`]), both ways.

use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct ConvertArgs {
    /// Input: a dataset folder (header.json + frames.bin or frames.zst), a BatSLAM 2.0 `.mat` file or a
    /// ROS 2 bag (`.mcap`).
    pub input: PathBuf,
    /// Output: a `.mat` or `.mcap` file (from a dataset), or a new dataset folder (from either).
    pub output: PathBuf,
    /// The sonar to export to `.mat` (default: the first sonar with two channels).
    #[arg(long)]
    pub sensor: Option<String>,
    /// For a bag not written by echoslam: a TOML file naming its odometry, ground-truth and echo topics
    /// (`odometry`, `ground_truth`, `max_skew_s`, `[[sensors]]` with name, topic or topics (one per channel
    /// group), kind, fs_hz, t0_s, unit, channels, code_scale). Echo topics: std_msgs Float32/Int16/Float64
    /// MultiArray or audio_common_msgs AudioData (S16LE).
    #[arg(long)]
    pub topics: Option<PathBuf>,
}

fn has_extension(path: &Path, extension: &str) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case(extension))
}

fn is_mat(path: &Path) -> bool {
    has_extension(path, "mat")
}

pub fn run(args: ConvertArgs) -> Result<()> {
    let (bag_in, bag_out) = (has_extension(&args.input, "mcap"), has_extension(&args.output, "mcap"));
    if args.topics.is_some() && !bag_in {
        bail!("--topics: only for reading a ROS 2 bag (.mcap)");
    }
    if bag_in || bag_out {
        if args.sensor.is_some() {
            bail!("--sensor: only for export to .mat (a bag holds every sensor)");
        }
        if bag_in && bag_out || (bag_in && is_mat(&args.output)) || (bag_out && is_mat(&args.input)) {
            bail!("{} → {}: one side must be a dataset folder", args.input.display(), args.output.display());
        }
        if bag_out {
            let reader = crate::commands::slam::open_reader(&args.input)?;
            if args.output.exists() {
                bail!("{}: already exists (choose a new file)", args.output.display());
            }
            let report = crate::ros_bag::export(&reader, &args.output)?;
            println!("{} frames written to {} (topics {})", report.frames, args.output.display(), report.topics.join(", "));
        } else {
            let map = args.topics.as_deref().map(crate::ros_bag::TopicMap::load).transpose()?;
            if args.output.exists() {
                bail!("{}: already exists (choose a new folder)", args.output.display());
            }
            // A bag that fails part-way leaves nothing behind: the folder was this conversion's own.
            let report = crate::ros_bag::import(&args.input, map.as_ref(), &args.output).inspect_err(|_| {
                let _ = std::fs::remove_dir_all(&args.output);
            })?;
            let how = if report.exact { "exactly (a bag of ours)".to_string() } else { format!("{} messages of the first sensor made no frame", report.skipped) };
            println!("{} frames of {} written to {}; {how}", report.frames, args.input.display(), args.output.display());
        }
        return Ok(());
    }
    match (is_mat(&args.input), is_mat(&args.output)) {
        (false, true) => {
            let dataset = crate::commands::slam::open_dataset(&args.input)?;
            let report = crate::batslam_mat::export(&dataset, args.sensor.as_deref(), &args.output)?;
            let loss = if report.max_abs_error == 0.0 {
                "echoes stored exactly".to_string()
            } else {
                format!("echoes rounded to int16 codes, largest error {:.3e} (the samples are not on a power-of-two grid)", report.max_abs_error)
            };
            println!("{} frames of sensor {} written to {} in BatSLAM 2.0's layout; {loss}", report.frames, report.sensor, args.output.display());
        }
        (true, false) => {
            if args.sensor.is_some() {
                bail!("--sensor: only for export to .mat (a BatSLAM 2.0 file holds one sonar)");
            }
            let dataset = crate::batslam_mat::import(&args.input)?;
            dataset.save(&args.output).with_context(|| format!("writing {}", args.output.display()))?;
            println!("{} frames of {} written to {}", dataset.frames.len(), args.input.display(), args.output.display());
        }
        (true, true) => bail!("{} → {}: one side must be a dataset folder", args.input.display(), args.output.display()),
        (false, false) => bail!(
            "{} → {}: one side must be a BatSLAM 2.0 .mat file or a ROS 2 bag .mcap (the formats known: dataset folder ↔ .mat, dataset folder ↔ .mcap)",
            args.input.display(),
            args.output.display()
        ),
    }
    Ok(())
}
