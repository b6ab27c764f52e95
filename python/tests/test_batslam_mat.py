"""BatSLAM 2.0's .mat layout: what `echoslam convert` writes reads with BatSLAM 2.0's own loader calls
(`scipy.io.loadmat`), round trips bit for bit, and a file written by scipy converts and runs."""

import numpy as np
import pytest

import echoslam

scipy_io = pytest.importorskip("scipy.io")


def test_export_reads_like_batslam_loads_it(cli, tmp_path, scenario_file):
    cli("simulate", scenario_file, "--out", "dataset", cwd=tmp_path)
    cli("convert", "dataset", "run.mat", cwd=tmp_path)
    dataset = echoslam.Dataset.open(tmp_path / "dataset")
    # BatSLAM 2.0's load_dataset: loadmat(squeeze_me=True, struct_as_record=False), then these fields.
    m = scipy_io.loadmat(str(tmp_path / "run.mat"), squeeze_me=True, struct_as_record=False)
    meta, r = m["meta"], m["reflectors"]
    n = len(dataset)
    assert np.atleast_2d(m["gt_pose"]).shape == (n, 3)
    assert np.array_equal(m["gt_pose"], dataset.ground_truth)
    assert np.atleast_2d(m["gt_delta"]).shape == (n - 1, 3)
    assert np.array_equal(m["odom_delta"], dataset.odometry[1:])
    assert np.array_equal(m["t"], dataset.time_s) and np.atleast_1d(m["lap"]).shape == (n,)
    sonar = dataset.echoes("sonar")
    for ear, k in (("echo_left", 0), ("echo_right", 1)):
        assert m[ear].dtype == np.int16 and m[ear].shape == sonar[:, k].shape
        # sample = code × echo_scale, exactly for the 12-bit ADC's codes.
        assert np.array_equal((m[ear] * m["echo_scale"][:, None]).astype(np.float32), sonar[:, k])
    assert float(meta.fs) == dataset.header["sensors"][0]["fs_hz"]
    assert 330.0 < float(meta.speed_of_sound) < 350.0 and float(meta.max_range) > 5.0
    assert np.asarray(meta.call, dtype=float).ravel().size > 100
    assert np.asarray(meta.odom_sigma).shape == (3,)
    for field in ("odom_bias_rot", "odom_bias_scale", "lap_names"):
        assert hasattr(meta, field), field
    for field in ("position", "type", "radius", "endpoint1", "endpoint2", "has_signature"):
        assert hasattr(r, field), field
    # And back: our dataset again, bit for bit.
    cli("convert", "run.mat", "back", cwd=tmp_path)
    assert (tmp_path / "back" / "frames.bin").read_bytes() == (tmp_path / "dataset" / "frames.bin").read_bytes()


def test_a_batslam_file_converts_and_runs(cli, tmp_path):
    # A BatSLAM 2.0 file as its generator writes it (MATLAB v7, compressed), here from scipy: a straight
    # drive of 40 pulses, 15 cm apart, with two ears of 25 000 samples (10.7 m of range at 400 kHz).
    rng = np.random.default_rng(3)
    n, length = 40, 25000
    x = 0.15 * np.arange(n)
    gt = np.column_stack([x, np.zeros(n), np.zeros(n)])
    delta = np.column_stack([np.full(n - 1, 0.15), np.zeros(n - 1), np.zeros(n - 1)])
    echo_l = rng.integers(-3000, 3000, size=(n, length)).astype(np.int16)
    echo_r = rng.integers(-3000, 3000, size=(n, length)).astype(np.int16)
    scale = np.full(n, 1e-4)
    meta = {"fs": 400e3, "speed_of_sound": 343.0, "max_range": 10.0, "call": np.sin(np.arange(200) * 0.3),
            "odom_sigma": np.array([0.03, 0.01, 0.017]), "odom_bias_rot": 0.0, "odom_bias_scale": 0.0,
            "lap_names": np.array(["loop"]), "seed": 1.0}
    reflectors = {"position": np.zeros((0, 3)), "type": "", "radius": np.zeros(0), "endpoint1": np.zeros((0, 3)),
                  "endpoint2": np.zeros((0, 3)), "has_signature": np.zeros(0)}
    scipy_io.savemat(str(tmp_path / "hall.mat"), {
        "gt_pose": gt, "gt_delta": delta, "odom_delta": delta * 1.01, "t": 0.375 * np.arange(n),
        "lap": np.ones(n), "echo_left": echo_l, "echo_right": echo_r, "echo_scale": scale,
        "reflectors": reflectors, "meta": meta}, do_compression=True)
    cli("convert", "hall.mat", "dataset", cwd=tmp_path)
    dataset = echoslam.Dataset.open(tmp_path / "dataset")
    assert len(dataset) == n and dataset.header["sensors"][0]["fs_hz"] == 400e3
    assert np.array_equal(dataset.ground_truth, gt)
    assert np.array_equal(dataset.odometry[1:], delta * 1.01) and np.array_equal(dataset.odometry[0], np.zeros(3))
    sonar = dataset.echoes("sonar")
    assert np.array_equal(sonar[:, 0], (echo_l * 1e-4).astype(np.float32))
    assert np.array_equal(sonar[:, 1], (echo_r * 1e-4).astype(np.float32))
    cli("slam", "dataset", "--out", "slam", cwd=tmp_path)
    assert (tmp_path / "slam" / "metrics.json").is_file()
