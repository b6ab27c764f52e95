"""echoslam from Python: worlds and sensors, the echo engine, the simulator, odometry drift, the SLAM
core and its evaluation, over the same Rust crates as the ``echoslam`` command, with numpy arrays in
and out. Results equal the command's bit for bit for the same inputs.

    import numpy as np, echoslam
    world = echoslam.World.load("office")
    engine = echoslam.EchoEngine(world, echoslam.Sensor.preset("batslam-sonar"))
    echoes = engine.render(np.array([[5.0, 3.0, 0.0], [6.0, 3.0, np.pi / 2]]))   # (2, 2, samples)

    sim = echoslam.simulate(echoslam.Scenario.load("arena"))
    slam = echoslam.Slam(sim.header)
    for frame in sim:
        estimate = slam.step_frame(frame)

Datasets written by ``echoslam simulate`` open as memory-mapped arrays with :class:`Dataset` (numpy
only); :func:`write_dataset` writes one.
"""

from ._native import (
    EchoEngine,
    EchoslamError,
    Scenario,
    Sensor,
    Simulation,
    Slam,
    World,
    __version__,
    dead_reckoning,
    drift_odometry,
    evaluate,
    simulate,
    write_dataset,
)
from .dataset import Dataset, load_dataset, read_stream

__all__ = [
    "Dataset",
    "EchoEngine",
    "EchoslamError",
    "Scenario",
    "Sensor",
    "Simulation",
    "Slam",
    "World",
    "__version__",
    "dead_reckoning",
    "drift_odometry",
    "evaluate",
    "load_dataset",
    "read_stream",
    "simulate",
    "write_dataset",
]
