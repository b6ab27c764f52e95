//! What the integration tests that need Python share: a virtual environment of their own, and skipping
//! with a visible message where Python or PyPI is missing (a failure with `ECHOSLAM_REQUIRE_PYTHON=1`).

use std::path::{Path, PathBuf};
use std::process::Command;

/// True when Python must really run (CI): a missing interpreter, venv or PyPI is then a failure.
pub fn require_python() -> bool {
    std::env::var("ECHOSLAM_REQUIRE_PYTHON").is_ok_and(|v| v == "1")
}

/// Says the test `test` was skipped and why, or fails when Python is required.
pub fn skip_or_fail(test: &str, why: &str) {
    assert!(!require_python(), "ECHOSLAM_REQUIRE_PYTHON=1 but {why}");
    println!("SKIPPED {test}: {why}");
}

/// The interpreter of the virtual environment `name` in the test scratch folder, made when missing.
pub fn venv_python(name: &str) -> Result<PathBuf, String> {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let python = venv.join("bin").join("python");
    if !python.exists() {
        let made = Command::new("python3").args(["-m", "venv"]).arg(&venv).output();
        if !made.as_ref().is_ok_and(|o| o.status.success()) {
            return Err(format!("python3 -m venv failed: {made:?}"));
        }
    }
    Ok(python)
}
