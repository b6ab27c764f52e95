"""The simulator and the SLAM core from Python equal the command's results bit for bit."""

import json
import struct

import numpy as np

import echoslam


def _stream(dataset_dir):
    """The dataset as a frame stream: magic, header length, header JSON, the records of frames.bin."""
    header = (dataset_dir / "header.json").read_bytes()
    return b"ECHOSLM1" + struct.pack("<Q", len(header)) + header + (dataset_dir / "frames.bin").read_bytes()


def test_simulated_frames_equal_the_simulate_command(cli, tmp_path, scenario_file):
    cli("simulate", scenario_file, "--out", "cli", cwd=tmp_path)
    sim = echoslam.simulate(echoslam.Scenario.load(str(scenario_file)), out=tmp_path / "py")
    frames = list(sim)
    assert sim.summary["frames"] == len(frames) >= 30
    # The dataset written alongside is the command's, byte for byte, and the frames handed over are its.
    assert (tmp_path / "py" / "frames.bin").read_bytes() == (tmp_path / "cli" / "frames.bin").read_bytes()
    dataset = echoslam.Dataset.open(tmp_path / "cli")
    assert len(dataset) == len(frames)
    for frame, stored in zip(frames, dataset.frames()):
        assert frame["index"] == stored["index"] and frame["time_s"] == stored["time_s"]
        assert np.array_equal(frame["odometry"], stored["odometry"])
        assert np.array_equal(frame["ground_truth"], stored["ground_truth"])
        assert np.array_equal(frame["wheel_ticks"], stored["wheel_ticks"])
        assert all(np.array_equal(a, b) for a, b in zip(frame["echoes"], stored["echoes"]))


def test_slam_estimates_equal_the_slam_command(cli, tmp_path, scenario_file):
    cli("simulate", scenario_file, "--out", "dataset", cwd=tmp_path)
    config = "[loop_closure]\nsequence_length = 3\n"
    (tmp_path / "slam.toml").write_text(config)
    lines = cli("slam", "-", "--stream", "--config", "slam.toml", cwd=tmp_path, stdin=_stream(tmp_path / "dataset"))
    *expected, finished = [json.loads(line) for line in lines.decode().splitlines()]
    dataset = echoslam.Dataset.open(tmp_path / "dataset")
    slam = echoslam.Slam(dataset.header, config)
    estimates = [slam.step_frame(frame) for frame in dataset.frames()]
    assert estimates == expected
    # The stream's last line is the finish: its events and the finished map, as finish() gives them.
    assert slam.finish() == finished["finish"]["events"]
    streamed_map = [[p["x_m"], p["y_m"], p["yaw_rad"]] for p in finished["finish"]["map_trajectory"]]
    assert np.array_equal(slam.map_trajectory(), np.array(streamed_map))
    # step() with the parts of a frame gives the same; the state saved and loaded goes on the same way.
    again = echoslam.Slam(dataset.header, config)
    half = len(dataset) // 2
    for i in range(half):
        frame = dataset.frame(i)
        assert again.step(frame["odometry"], frame["echoes"], time_s=frame["time_s"]) == expected[i]
    again.save(tmp_path / "state.json")
    restored = echoslam.Slam.load(tmp_path / "state.json")
    assert [restored.step_frame(dataset.frame(i)) for i in range(half, len(dataset))] == expected[half:]
    assert restored.map_trajectory().shape == (len(dataset), 3)
    # The finish reverts the provisional closures nothing confirmed, as events; a second has none left.
    undone = restored.finish()
    assert all("LoopClosureUndone" in event for event in undone)
    assert restored.finish() == []
    assert restored.map_trajectory().shape == (len(dataset), 3)


def test_evaluate_gives_the_metrics_of_the_command(cli, tmp_path, scenario_file):
    cli("run", scenario_file, "--out", "run", "--no-rrd", cwd=tmp_path)
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())["metrics"]
    tum = lambda name: np.loadtxt(tmp_path / "run" / name, comments="#")
    # TUM rows: t x y z qx qy qz qw; a planar pose's yaw is 2·atan2(qz, qw).
    planar = lambda rows: np.column_stack([rows[:, 0], rows[:, 1], rows[:, 2], 2.0 * np.arctan2(rows[:, 6], rows[:, 7])])
    errors = echoslam.evaluate(planar(tum("odometry.tum")), planar(tum("ground_truth.tum")))
    reference = metrics["odometry"]["trajectory"]
    assert set(errors) == set(reference)
    for key in ("mean_position_error_m", "rmse_position_error_m", "max_position_error_m"):
        # The TUM files round poses to their printed digits.
        assert abs(errors[key] - reference[key]) < 1e-6, key
    assert errors["matched_poses"] == reference["matched_poses"]
    # Dead reckoning of the dataset's odometry gives the command's odometry errors exactly.
    dataset = echoslam.Dataset.open(tmp_path / "run" / "dataset")
    stamps = np.asarray(dataset.time_s)
    odometry = np.column_stack([stamps, echoslam.dead_reckoning(dataset.odometry)])
    truth = np.column_stack([stamps, dataset.ground_truth])
    assert echoslam.evaluate(odometry, truth) == reference


def test_evaluate_against_closed_forms():
    t = np.linspace(0.0, 10.0, 200)
    reference = np.column_stack([t, 3.0 * np.cos(t), 2.0 * np.sin(t), t])
    # A rigid motion of the whole trajectory is undone by the alignment: no error.
    a, dx, dy = 0.4, 5.0, -2.0
    moved = np.column_stack([t, np.cos(a) * reference[:, 1] - np.sin(a) * reference[:, 2] + dx,
                             np.sin(a) * reference[:, 1] + np.cos(a) * reference[:, 2] + dy, t + a])
    errors = echoslam.evaluate(moved, reference)
    assert errors["rmse_position_error_m"] < 1e-9 and errors["matched_poses"] == 200
    # Every pose 1 m off along its own heading's normal, alternating sides: the alignment cannot remove
    # it, and each position error stays 1 m (to the small rotation the fit finds).
    side = np.where(np.arange(200) % 2 == 0, 1.0, -1.0)
    offset = reference.copy()
    offset[:, 1] += side * 1.0
    errors = echoslam.evaluate(offset, reference)
    assert abs(errors["mean_position_error_m"] - 1.0) < 1e-3
