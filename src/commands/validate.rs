//! `echoslam validate`: the physics checks a reviewer asks for, as one table (quantity, reference, ours,
//! tolerance, pass): image sources of shoebox rooms against Allen–Berkley and pyroomacoustics, spreading,
//! ISO 9613-1 absorption, the radar equation, piston and beam patterns, Fresnel coefficients,
//! fractional-delay synthesis and the Butterworth receiver filter. Exits non-zero when a check fails.

use crate::output;
use crate::validation::{self, Check};
use anyhow::{bail, Context, Result};
use clap::Args;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::{Command, Stdio};

#[derive(Args)]
pub struct ValidateArgs {
    /// Python interpreter that runs the pyroomacoustics comparison (`pip install pyroomacoustics`).
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// Fail when the pyroomacoustics comparison cannot run, instead of marking its rows "not run".
    #[arg(long)]
    pub require_pyroomacoustics: bool,
    /// Also write the table as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// The peer's image sources per shoebox case, or why they could not be had.
fn pyroomacoustics_images(python: &str) -> Result<Vec<Vec<(f64, i64, f64)>>, String> {
    let mut child = Command::new(python)
        .args(["-c", validation::PYROOMACOUSTICS_SCRIPT])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start {python}: {e}"))?;
    let input = validation::pyroomacoustics_input().to_string();
    if let Some(mut stdin) = child.stdin.take() {
        stdin.write_all(input.as_bytes()).map_err(|e| format!("writing to {python}: {e}"))?;
    }
    let out = child.wait_with_output().map_err(|e| format!("{python}: {e}"))?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let last = stderr.lines().last().unwrap_or("no message").to_string();
        return Err(if last.contains("No module named") {
            format!("{python} cannot import pyroomacoustics (pip install pyroomacoustics): {last}")
        } else {
            format!("{python} failed: {last}")
        });
    }
    serde_json::from_slice(&out.stdout).map_err(|e| format!("unreadable output of the pyroomacoustics script: {e}"))
}

/// The table as Markdown.
pub fn markdown(checks: &[Check]) -> String {
    let mut out = String::from("| Quantity | Reference | Ours | Tolerance | Pass |\n|---|---|---|---|---|\n");
    for c in checks {
        let pass = match c.pass {
            Some(true) => "yes",
            Some(false) => "**NO**",
            None => "not run",
        };
        let cell = |text: &str| text.replace('|', "\\|");
        out.push_str(&format!(
            "| {} | {} | {} | {} | {pass} |\n",
            cell(&c.quantity),
            cell(&c.reference),
            cell(&c.ours),
            cell(&c.tolerance)
        ));
    }
    out
}

pub fn run(args: ValidateArgs) -> Result<()> {
    let peer = pyroomacoustics_images(&args.python);
    if let (true, Err(why)) = (args.require_pyroomacoustics, &peer) {
        bail!("--require-pyroomacoustics: {why}");
    }
    let checks = validation::run_all(peer);
    print!("{}", markdown(&checks));
    let count = |p: Option<bool>| checks.iter().filter(|c| c.pass == p).count();
    let (passed, failed, not_run) = (count(Some(true)), count(Some(false)), count(None));
    println!("\n{passed} passed, {failed} failed, {not_run} not run");
    if let Some(path) = &args.json {
        output::write_json(path, &checks).with_context(|| format!("writing {}", path.display()))?;
    }
    if failed > 0 {
        bail!("{failed} physics check(s) failed");
    }
    Ok(())
}
