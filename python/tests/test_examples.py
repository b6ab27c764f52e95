"""The examples run end to end on small cases and print what they promise."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
REQUIRE = os.environ.get("ECHOSLAM_REQUIRE_PYTHON") == "1"


def _needs(module):
    if importlib.util.find_spec(module) is None:
        if REQUIRE:
            pytest.fail("ECHOSLAM_REQUIRE_PYTHON=1 but %s is not installed" % module)
        pytest.skip("%s is not installed (pip install ./python[examples])" % module)


def _run(script, *args, cwd):
    done = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=cwd, capture_output=True, text=True)
    assert done.returncode == 0, "%s failed:\n%s\n%s" % (script, done.stdout, done.stderr)
    return done.stdout


def test_antenna_grid(tmp_path):
    _needs("matplotlib")
    out = _run("antenna_grid.py", "--half-width", "0.5", "--step", "0.5", "--presets", "x2-radar,x2-radar-isotropic",
               "--out", "grid.png", cwd=tmp_path)
    assert "x2-radar-isotropic" in out and (tmp_path / "grid.png").read_bytes()[1:4] == b"PNG"


def test_online_slam(tmp_path):
    out = _run("online_slam.py", "--scenario", "arena", "--distance", "8", cwd=tmp_path)
    assert "final map mean error" in out


def test_drift_sweep_with_ray(tmp_path):
    _needs("ray")
    out = _run("drift_sweep_ray.py", "--scenario", "arena", "--bias", "0,2", "--replicates", "2",
               "--dataset", str(tmp_path / "dataset"), cwd=tmp_path)
    rows = [line for line in out.splitlines() if line.startswith("| 0 ") or line.startswith("| 2 ")]
    assert len(rows) == 2, out
    # Odometry error at b = 2 is above that at b = 0.
    odometry = [float(r.split("|")[2]) for r in rows]
    assert odometry[1] > odometry[0], out
