"""Bad input raises EchoslamError (a ValueError) with the command's message, naming what is wrong."""

import numpy as np
import pytest

import echoslam


def test_unknown_names_list_the_known_ones():
    with pytest.raises(echoslam.EchoslamError, match="neither a file nor a bundled world.*office"):
        echoslam.World.load("atlantis")
    with pytest.raises(echoslam.EchoslamError, match="neither a file nor a sensor preset.*batslam-sonar"):
        echoslam.Sensor.preset("sonar-9000")
    with pytest.raises(echoslam.EchoslamError, match="neither a file nor a bundled scenario"):
        echoslam.Scenario.load("atlantis")


def test_bad_poses_name_the_row():
    engine = echoslam.EchoEngine(echoslam.World.load("office"), echoslam.Sensor.preset("batslam-sonar"))
    with pytest.raises(echoslam.EchoslamError, match=r"poses\[1\]: .* is outside world office"):
        engine.render(np.array([[5.0, 3.0, 0.0], [500.0, 3.0, 0.0]]))
    with pytest.raises(echoslam.EchoslamError, match=r"poses\[0\]: expected finite"):
        engine.render(np.array([[np.nan, 3.0, 0.0]]))
    with pytest.raises(echoslam.EchoslamError, match=r"poses\[0\]: expected finite x_m, y_m, yaw_rad"):
        engine.render(np.zeros((1, 2)))


def test_bad_configs_name_the_field():
    with pytest.raises(echoslam.EchoslamError, match="fs_hz"):
        echoslam.Sensor.from_toml('preset = "batslam-sonar"\nfs_hz = -1.0\n')
    with pytest.raises(echoslam.EchoslamError, match="drift.bias_factor"):
        echoslam.Scenario.from_toml('world = "arena"\n[drift]\nbias_factor = -1.0\n')
    header = {"format_version": 1, "sensors": [], "mounts": [], "ticks_per_revolution": 0,
              "wheel_radius_m": 0.0, "track_m": 0.0, "provenance": None}
    with pytest.raises(echoslam.EchoslamError, match="(?s)config: .*no_such_field"):
        echoslam.Slam(header, "no_such_field = 1\n")


def test_frames_that_do_not_fit_the_header_are_refused(scenario_file):
    sim = echoslam.simulate(echoslam.Scenario.load(str(scenario_file)))
    slam = echoslam.Slam(sim.header)
    frame = next(iter(sim))
    with pytest.raises(echoslam.EchoslamError, match="frame 0"):
        slam.step(frame["odometry"], [np.zeros((2, 5), dtype=np.float32)], time_s=0.0)
    with pytest.raises(echoslam.EchoslamError, match="odometry: expected 3 numbers"):
        slam.step([0.0, 0.0], frame["echoes"])
