"""Echoes from Python equal the command's bit for bit, and obey the geometry of their paths."""

import math

import numpy as np
import pytest

import echoslam


@pytest.mark.parametrize("preset", ["batslam-sonar", "x2-radar"])
def test_render_equals_the_echo_command(cli, tmp_path, preset):
    world = echoslam.World.load("office")
    engine = echoslam.EchoEngine(world, echoslam.Sensor.preset(preset))
    cli("echo", "--world", "office", "--pose", "5,3,30", "--sensor", preset, "--out", "echo", cwd=tmp_path)
    # The command takes degrees and turns them into radians as x · (π / 180).
    echoes = engine.render(np.array([[5.0, 3.0, 30.0 * (math.pi / 180.0)]]))
    channels, samples = engine.shape
    assert echoes.shape == (1, channels, samples) and echoes.dtype == np.float32
    for k, label in enumerate(engine.channel_labels):
        safe = "".join(c if c.isalnum() or c == "-" else "_" for c in label)
        reference = np.load(tmp_path / "echo" / ("channel%d_%s.npy" % (k, safe)))
        assert np.array_equal(reference, echoes[0, k]), "channel %s differs" % label


def test_a_batch_renders_each_pose_as_alone():
    world = echoslam.World.load("office")
    engine = echoslam.EchoEngine(world, echoslam.Sensor.preset("batslam-sonar"))
    poses = np.array([[5.0, 3.0, 0.0, 0.5], [8.0, 3.0, 1.0, 0.5], [5.0, 3.0, 0.0, 0.7]])
    batch = engine.render(poses, first_pulse=10)
    for i, pose in enumerate(poses):
        alone = engine.render(pose[np.newaxis, :], first_pulse=10 + i)
        assert np.array_equal(batch[i], alone[0]), "pose %d" % i
    # z 0.5 m is the sonar's default height; another height is another echo.
    assert np.array_equal(engine.render(poses[:1, :3], first_pulse=10)[0], batch[0])
    assert not np.array_equal(batch[0], batch[2])


def test_path_delays_follow_their_lengths():
    world = echoslam.World.load("office")
    for preset, speed in [("batslam-sonar", None), ("x2-radar", 299_792_458.0)]:
        engine = echoslam.EchoEngine(world, echoslam.Sensor.preset(preset))
        paths = engine.paths(np.array([5.0, 3.0, 0.0]))
        assert len(paths["delay_s"]) > 10
        c = paths["length_m"] / paths["delay_s"]
        # One propagation speed for every path (sound: the medium's; light: c), to 1e-12.
        assert np.all(np.abs(c / c[0] - 1.0) < 1e-12)
        if speed is not None:
            assert abs(c[0] / speed - 1.0) < 1e-9
        assert np.allclose(np.linalg.norm(paths["departure"], axis=1), 1.0, atol=1e-9)
        assert np.all(paths["order"] <= paths["interactions"])
