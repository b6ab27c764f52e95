"""A drift sweep with Ray as the engine: one simulated dataset, odometry re-drifted at each bias
factor and replicate, the SLAM run on each as a Ray task. `ray.init()` starts a local cluster here;
point it at a cluster (`ray.init(address=...)`) to scale the same script out.

    python drift_sweep_ray.py --scenario arena --bias 0,0.5,1,2 --replicates 4
"""

import argparse
import tempfile

import numpy as np
import ray

import echoslam


@ray.remote
def slam_error(dataset_dir, bias, replicate, seed, config):
    """The final map's and odometry's mean error on the dataset re-drifted at (bias, replicate)."""
    dataset = echoslam.Dataset.open(dataset_dir)
    drift = dict(echoslam.Scenario.from_toml(dataset.header["provenance"]["scenario_toml"]).drift)
    # Replicates come in antithetic pairs: the noise of seed + k and its mirror image.
    drift.update(bias_factor=bias, mirror_noise=bool(replicate % 2))
    ticks = dataset.wheel_ticks
    odometry = echoslam.drift_odometry(dataset.odometry, drift, seed + replicate // 2, dataset.header,
                                       wheel_ticks=None if ticks is None else np.asarray(ticks))
    slam = echoslam.Slam(dataset.header, config)
    for k, frame in enumerate(dataset.frames()):
        frame["odometry"] = odometry[k]
        slam.step_frame(frame)
    stamps = np.asarray(dataset.time_s)
    reference = np.column_stack([stamps, dataset.ground_truth])
    dead_reckoning = np.column_stack([stamps, echoslam.dead_reckoning(odometry)])
    slam_errors = echoslam.evaluate(np.column_stack([stamps, slam.map_trajectory()]), reference)
    odometry_errors = echoslam.evaluate(dead_reckoning, reference)
    return bias, replicate, odometry_errors["mean_position_error_m"], slam_errors["mean_position_error_m"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="arena")
    parser.add_argument("--bias", default="0,0.5,1,2")
    parser.add_argument("--replicates", type=int, default=4)
    parser.add_argument("--config", default="", help="SLAM configuration TOML file")
    parser.add_argument("--dataset", default=None, help="simulate into this folder (default: a temporary one)")
    args = parser.parse_args()

    scenario = echoslam.Scenario.load(args.scenario)
    config = open(args.config).read() if args.config else ""
    folder = args.dataset or tempfile.mkdtemp(prefix="echoslam-sweep-") + "/dataset"
    frames = sum(1 for _ in echoslam.simulate(scenario, out=folder))
    print("%d frames simulated into %s" % (frames, folder))
    ray.init(num_cpus=None, include_dashboard=False, log_to_driver=False)
    levels = [float(b) for b in args.bias.split(",")]
    tasks = [slam_error.remote(folder, b, r, scenario.seed, config) for b in levels for r in range(args.replicates)]
    results = ray.get(tasks)
    print("| b | odometry (m) | final map (m) | final map ÷ odometry |\n|---:|---:|---:|---:|")
    for b in levels:
        rows = [r for r in results if r[0] == b]
        odometry = np.mean([r[2] for r in rows])
        slam = np.mean([r[3] for r in rows])
        print("| %g | %.3f | %.3f | %.3f |" % (b, odometry, slam, slam / odometry))
    ray.shutdown()


if __name__ == "__main__":
    main()
