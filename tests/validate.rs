//! `echoslam validate` against pyroomacoustics: pip installs it into a fresh virtual environment, then the
//! command must pass every check with the peer's rows run. Skips with a message when python3, venv or PyPI
//! are unavailable, unless `ECHOSLAM_REQUIRE_PYTHON=1`.

mod common;

use common::venv_python;
use std::path::Path;
use std::process::Command;

fn skip_or_fail(why: &str) {
    common::skip_or_fail("validate_passes_against_pyroomacoustics", why);
}

#[test]
fn validate_passes_against_pyroomacoustics() {
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let python = match venv_python("validate-venv") {
        Ok(p) => p,
        Err(why) => return skip_or_fail(&why),
    };
    let install = Command::new(&python)
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "pyroomacoustics"])
        .output()
        .expect("pip runs");
    if !install.status.success() {
        let stderr = String::from_utf8_lossy(&install.stderr);
        return skip_or_fail(&format!("pip install pyroomacoustics failed: {}", stderr.lines().last().unwrap_or("")));
    }
    let json = scratch.join("validate.json");
    let out = Command::new(env!("CARGO_BIN_EXE_echoslam"))
        .args(["validate", "--require-pyroomacoustics", "--python"])
        .arg(&python)
        .arg("--json")
        .arg(&json)
        .output()
        .expect("the binary starts");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "validate failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains(" 0 failed, 0 not run"), "{stdout}");
    let rows: Vec<serde_json::Value> = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let peer_rows = rows.iter().filter(|r| r["quantity"].as_str().unwrap().contains("(pyroomacoustics)")).count();
    // Count, delay and amplitude for each of the four shoebox poses.
    assert_eq!(peer_rows, 12, "{stdout}");
    assert!(rows.iter().all(|r| r["pass"] == serde_json::Value::Bool(true)), "{stdout}");
}

#[test]
fn validate_without_pyroomacoustics_says_so_and_fails_only_when_required() {
    let missing = "/nonexistent/python3";
    let out = Command::new(env!("CARGO_BIN_EXE_echoslam")).args(["validate", "--python", missing]).output().expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("not run: cannot start /nonexistent/python3"), "{stdout}");
    assert!(stdout.contains(" 0 failed, 4 not run"), "{stdout}");
    let out = Command::new(env!("CARGO_BIN_EXE_echoslam"))
        .args(["validate", "--require-pyroomacoustics", "--python", missing])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--require-pyroomacoustics: cannot start"));
}
