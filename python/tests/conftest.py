"""Shared fixtures: the command-line tool the results are compared with, and a short scenario."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# A short arena run (sonar only, a few metres), as the command-line tests use; full storage, so that its
# frames.bin memory-maps and its bytes can be compared and edited (test_dataset.py reads a compact one too).
SHORT_SCENARIO = """
world = "arena"
robot = "pioneer-p3dx"
seed = 3

[controller]
kind = "meander"

[stop]
distance_m = 6.0
duration_s = 120.0

[sampling]
every_m = 0.15

[[sensors]]
name = "sonar"
preset = "batslam-sonar"

[dataset]
storage = "full"
"""


def _find_cli():
    named = os.environ.get("ECHOSLAM_BIN")
    if named:
        return Path(named)
    for profile in ("release", "debug"):
        candidate = REPO / "target" / profile / "echoslam"
        if candidate.is_file():
            return candidate
    found = shutil.which("echoslam")
    return Path(found) if found else None


@pytest.fixture(scope="session")
def cli():
    """Runs the `echoslam` binary (ECHOSLAM_BIN, else target/release or target/debug): the reference."""
    binary = _find_cli()
    if binary is None or not binary.is_file():
        pytest.fail("no echoslam binary to compare with: build it (cargo build) or set ECHOSLAM_BIN")

    def run(*args, cwd, stdin=None):
        done = subprocess.run([str(binary), *map(str, args)], cwd=cwd, input=stdin, capture_output=True)
        assert done.returncode == 0, "echoslam %s failed: %s" % (" ".join(map(str, args)), done.stderr.decode())
        return done.stdout

    return run


@pytest.fixture()
def scenario_file(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(SHORT_SCENARIO)
    return path
