//! Writing results: atomic file writes (temporary file + rename, so a crash leaves the previous file),
//! TUM trajectories, JSON, progress bars and the one-screen summary.

use crate::evaluation::{Metrics, SlamRun};
use anyhow::{Context, Result};
use echoslam_slam::eval::StampedPose2;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))
}

/// Writes `bytes` to `path` through a temporary sibling file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_file_name(format!(
        ".{}.partial",
        path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    ));
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

pub fn write_tum(path: &Path, poses: &[StampedPose2]) -> Result<()> {
    echoslam_slam::eval::write_tum(path, poses).with_context(|| format!("writing {}", path.display()))
}

/// A SLAM run's estimates (TUM), map (JSON nodes and edges) and events (JSON lines).
pub fn write_slam_run(dir: &Path, run: &SlamRun) -> Result<()> {
    write_tum(&dir.join(format!("slam_{}.tum", run.name)), &crate::evaluation::slam_trajectory(run))?;
    write_json(&dir.join(format!("map_{}.json", run.name)), &run.map)?;
    let mut events = String::new();
    for e in &run.estimates {
        for event in &e.events {
            events.push_str(&serde_json::to_string(&serde_json::json!({ "frame": e.frame_index, "time_s": e.time_s, "event": event }))?);
            events.push('\n');
        }
    }
    write_atomic(&dir.join(format!("events_{}.jsonl", run.name)), events.as_bytes())
}

/// A progress bar on stderr, hidden when stderr is not a terminal.
pub fn progress_bar(len: u64, label: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    log_when_not_a_terminal(&bar, label);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>18} [{bar:40}] {pos}/{len} {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    bar
}

/// Seconds between progress lines when standard error is not a terminal (a log file, CI, a pipe), where
/// the bar is not drawn.
const PROGRESS_LINE_EVERY_S: u64 = 5;

/// Where standard error is not a terminal, prints `label: position/length` every few seconds while the bar
/// lives and is not finished, so that a long run in a log says it is alive.
fn log_when_not_a_terminal(bar: &ProgressBar, label: &str) {
    use std::io::IsTerminal as _;
    if std::io::stderr().is_terminal() {
        return;
    }
    let (weak, label) = (bar.downgrade(), label.to_string());
    std::thread::spawn(move || loop {
        std::thread::sleep(std::time::Duration::from_secs(PROGRESS_LINE_EVERY_S));
        let Some(bar) = weak.upgrade() else { break };
        if bar.is_finished() {
            break;
        }
        let done = match bar.length() {
            Some(len) if len > 0 => format!("{}/{len} ({:.0} %)", bar.position(), 100.0 * bar.position() as f64 / len as f64),
            _ => format!("{}", bar.position()),
        };
        eprintln!("{label}: {done}, {:.0} s", bar.elapsed().as_secs_f64());
    });
}

/// A progress counter for a task of unknown length (SLAM alongside the simulation: frames stepped).
pub fn frame_counter(label: &str) -> ProgressBar {
    let bar = ProgressBar::no_length();
    log_when_not_a_terminal(&bar, label);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>18} {pos} frames {per_sec}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix(label.to_string());
    bar
}

/// The one-screen summary: RadarSLAM Table I style errors of odometry and every SLAM run.
pub fn summary_table(m: &Metrics) -> String {
    let mut s = format!(
        "{} frames, {:.1} m driven in {:.0} s\n{:<22} {:>9} {:>9} {:>9} {:>9} {:>7} {:>8} {:>8} {:>9}\n",
        m.frames, m.distance_m, m.duration_s, "trajectory", "mean (m)", "max (m)", "rmse (m)", "× odom", "r(xy)", "prec.", "recall", "ms/frame"
    );
    let fmt = |v: Option<f64>, digits: usize| v.map_or("—".to_string(), |v| format!("{v:.digits$}"));
    let mut row = |name: &str, r: &crate::evaluation::RunScores| {
        let t = &r.trajectory;
        let pr = r.place_recognition.as_ref();
        s.push_str(&format!(
            "{:<22} {:>9.3} {:>9.3} {:>9.3} {:>9} {:>7} {:>8} {:>8} {:>9}\n",
            name,
            t.mean_position_error_m,
            t.max_position_error_m,
            t.rmse_position_error_m,
            fmt(r.error_ratio_to_odometry, 3),
            fmt(t.pearson_r_xy, 4),
            fmt(pr.and_then(|p| p.precision), 3),
            fmt(pr.and_then(|p| p.recall), 3),
            fmt(r.ms_per_frame, 2),
        ));
    };
    row("odometry", &m.odometry);
    for (name, r) in &m.slam {
        row(name, r);
    }
    s
}
