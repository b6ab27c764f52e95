//! `echoslam convert IN OUT`: datasets to and from other tools' formats. Today: BatSLAM 2.0's `.mat`
//! layout (MATLAB v7), both ways, for the binaural sonar (see [`crate::batslam_mat`]).

use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct ConvertArgs {
    /// Input: a dataset folder (header.json + frames.bin) or a BatSLAM 2.0 `.mat` file.
    pub input: PathBuf,
    /// Output: a `.mat` file (from a dataset), or a new dataset folder (from a `.mat` file).
    pub output: PathBuf,
    /// The sonar to export to `.mat` (default: the first sonar with two channels).
    #[arg(long)]
    pub sensor: Option<String>,
}

fn is_mat(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mat"))
}

pub fn run(args: ConvertArgs) -> Result<()> {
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
            "{} → {}: one side must be a BatSLAM 2.0 .mat file (the formats known: dataset folder ↔ .mat)",
            args.input.display(),
            args.output.display()
        ),
    }
    Ok(())
}
