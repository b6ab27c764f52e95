"""Antenna-pattern comparison over a grid of poses: how distinct are the echoes of nearby places?

For each sensor preset, renders the echoes on a grid of poses in a world, takes each pose's echo
envelope, and plots the correlation of every pair of poses against their distance. A pattern that
helps place recognition keeps correlation high only for nearby poses.

    python antenna_grid.py --world office --presets x2-radar,x2-radar-isotropic --step 0.5 --out grid.png
"""

import argparse
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import echoslam


def grid_poses(world, centre, half_width_m, step_m):
    """Free poses on a square grid around `centre`, heading +x."""
    xs = np.arange(centre[0] - half_width_m, centre[0] + half_width_m + 1e-9, step_m)
    ys = np.arange(centre[1] - half_width_m, centre[1] + half_width_m + 1e-9, step_m)
    poses = [(x, y, 0.0) for x in xs for y in ys if world.clearance_at(x, y) > 0.3]
    return np.array(poses)


def envelope_correlations(echoes):
    """Pearson correlation between the channel-stacked echo envelopes of every pair of poses."""
    envelopes = np.abs(echoes).reshape(len(echoes), -1).astype(np.float64)
    envelopes -= envelopes.mean(axis=1, keepdims=True)
    envelopes /= np.linalg.norm(envelopes, axis=1, keepdims=True) + 1e-30
    return envelopes @ envelopes.T


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="office")
    parser.add_argument("--centre", default="5,3", help="grid centre x,y in metres")
    parser.add_argument("--half-width", type=float, default=1.0, help="metres")
    parser.add_argument("--step", type=float, default=0.25, help="grid step, metres")
    parser.add_argument("--presets", default="x2-radar,x2-radar-isotropic,x2-radar-frequency-scanning")
    parser.add_argument("--out", default="antenna_grid.png")
    args = parser.parse_args()

    world = echoslam.World.load(args.world)
    centre = [float(v) for v in args.centre.split(",")]
    poses = grid_poses(world, centre, args.half_width, args.step)
    distances = np.hypot(poses[:, None, 0] - poses[None, :, 0], poses[:, None, 1] - poses[None, :, 1])
    upper = np.triu_indices(len(poses), k=1)
    fig, ax = plt.subplots(figsize=(8, 5))
    print("%d poses on a %.2f m grid in %s" % (len(poses), args.step, world.name))
    for preset in args.presets.split(","):
        engine = echoslam.EchoEngine(world, echoslam.Sensor.preset(preset))
        start = time.perf_counter()
        echoes = engine.render(poses)
        elapsed = time.perf_counter() - start
        corr = envelope_correlations(echoes)[upper]
        d = distances[upper]
        bins = np.arange(0.0, d.max() + args.step, args.step)
        which = np.digitize(d, bins)
        centres = [bins[k - 1] + args.step / 2 for k in np.unique(which)]
        means = [corr[which == k].mean() for k in np.unique(which)]
        ax.plot(centres, means, marker="o", label=preset)
        near = corr[d <= args.step + 1e-9].mean()
        far = corr[d >= 1.0].mean() if np.any(d >= 1.0) else float("nan")
        print("%-28s render %.1f ms/pose  correlation: neighbours %.3f, ≥ 1 m apart %.3f"
              % (preset, 1e3 * elapsed / len(poses), near, far))
    ax.set_xlabel("distance between poses (m)")
    ax.set_ylabel("echo envelope correlation")
    ax.set_title("Place distinctiveness per antenna pattern (%s)" % world.name)
    ax.legend()
    fig.savefig(args.out, dpi=100)
    print("plot in %s" % args.out)


if __name__ == "__main__":
    main()
