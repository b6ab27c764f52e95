//! The Python package: `pip install ./python` into a fresh virtual environment (built with maturin from
//! PyPI), then its pytest suite, which checks the package's results against this binary's bit for bit.
//! Skips with a message when python3, venv or PyPI are unavailable, unless `ECHOSLAM_REQUIRE_PYTHON=1`.

mod common;

use common::{require_python as require, venv_python};
use std::path::Path;
use std::process::Command;

fn skip_or_fail(why: &str) {
    common::skip_or_fail("python_package_installs_and_passes_its_tests", why);
}

#[test]
fn python_package_installs_and_passes_its_tests() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let python = match venv_python("python-venv") {
        Ok(p) => p,
        Err(why) => return skip_or_fail(&why),
    };
    // Installs the package (a release build of the extension) with its test and example dependencies.
    let install = Command::new(&python)
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
        .arg(format!("{}[test,examples]", repo.join("python").display()))
        .output()
        .expect("pip runs");
    if !install.status.success() {
        let stderr = String::from_utf8_lossy(&install.stderr);
        let offline = stderr.contains("No matching distribution") || stderr.contains("Could not find a version");
        assert!(!offline || !require(), "ECHOSLAM_REQUIRE_PYTHON=1 but PyPI is unreachable: {stderr}");
        assert!(offline, "pip install ./python failed:\n{stderr}");
        return skip_or_fail(&format!("PyPI is unreachable: {}", stderr.lines().last().unwrap_or("")));
    }
    // Run from outside python/ so that the installed package, not the source folder, is imported.
    let tests = Command::new(&python)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(repo.join("python").join("tests"))
        .current_dir(scratch)
        .env("ECHOSLAM_BIN", env!("CARGO_BIN_EXE_echoslam"))
        .output()
        .expect("pytest runs");
    let stdout = String::from_utf8_lossy(&tests.stdout);
    println!("{stdout}");
    assert!(tests.status.success(), "pytest python/tests failed:\n{stdout}\n{}", String::from_utf8_lossy(&tests.stderr));
    assert!(!stdout.contains("skipped") || !require(), "tests were skipped: {stdout}");
}
