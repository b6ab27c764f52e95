"""What rendering costs from Python: 1000 poses along the office's main loop, rendered in one call,
against the same work in Rust (`sensors/examples/render_poses.rs`, run on the poses written here).

    python render_cost.py --preset batslam-sonar --poses 1000 --write poses.csv
    cargo run --release -p echoslam-sensors --example render_poses -- batslam-sonar poses.csv
"""

import argparse
import time

import numpy as np

import echoslam


def route_poses(world, route, count):
    """`count` poses evenly spaced along a route, heading along it."""
    points = world.routes()[route]["points"]
    if world.routes()[route]["closed"]:
        points = np.vstack([points, points[:1]])
    steps = np.diff(points, axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    at = np.linspace(0.0, lengths.sum(), count, endpoint=False)
    segment = np.searchsorted(np.cumsum(lengths), at, side="right")
    start = np.concatenate([[0.0], np.cumsum(lengths)])[segment]
    fraction = (at - start) / lengths[segment]
    xy = points[segment] + fraction[:, None] * steps[segment]
    yaw = np.arctan2(steps[segment, 1], steps[segment, 0])
    return np.column_stack([xy, yaw])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="batslam-sonar")
    parser.add_argument("--poses", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--write", default=None, help="also write the poses as x,y,yaw lines")
    args = parser.parse_args()
    world = echoslam.World.load("office")
    poses = route_poses(world, "main_loop", args.poses)
    if args.write:
        np.savetxt(args.write, poses, delimiter=",", fmt="%.17g")
    engine = echoslam.EchoEngine(world, echoslam.Sensor.preset(args.preset))
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        echoes = engine.render(poses)
        times.append(time.perf_counter() - start)
    best = min(times)
    print("%s: %d poses in %.3f s (%.2f ms a pose; best of %d), echoes %s"
          % (args.preset, len(poses), best, 1e3 * best / len(poses), args.repeats, echoes.shape))


if __name__ == "__main__":
    main()
