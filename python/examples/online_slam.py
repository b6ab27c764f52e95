"""Online SLAM fed frame by frame: the simulator's frames go into the SLAM core as they are made, the
way a robot's driver would feed its own; the final map is scored against ground truth.

    python online_slam.py --scenario arena --distance 40
"""

import argparse

import numpy as np

import echoslam


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="arena", help="bundled scenario or scenario file")
    parser.add_argument("--distance", type=float, default=None, help="stop after this many metres")
    parser.add_argument("--config", default="", help="SLAM configuration TOML file (default: the defaults)")
    args = parser.parse_args()

    scenario = echoslam.Scenario.load(args.scenario)
    if args.distance is not None:
        scenario = echoslam.Scenario.from_toml(_with_stop(scenario.text.splitlines(), args.distance))
    config = open(args.config).read() if args.config else ""
    sim = echoslam.simulate(scenario)
    slam = echoslam.Slam(sim.header, config)
    truth, stamps = [], []
    for frame in sim:
        estimate = slam.step_frame(frame)
        truth.append(frame["ground_truth"])
        stamps.append(frame["time_s"])
        if frame["index"] % 50 == 0:
            p = estimate["pose"]
            events = sorted({next(iter(e)) if isinstance(e, dict) else e for e in estimate["events"]})
            print("frame %4d  t %6.1f s  estimate (%6.2f, %6.2f) m  experience %d  %s"
                  % (frame["index"], frame["time_s"], p["x_m"], p["y_m"], estimate["experience_id"], ", ".join(events)))
    stamps = np.array(stamps)
    reference = np.column_stack([stamps, np.array(truth)])
    final_map = np.column_stack([stamps, slam.map_trajectory()])
    errors = echoslam.evaluate(final_map, reference)
    print("%d frames, %.1f m: final map mean error %.3f m, ATE %.3f m"
          % (len(stamps), sim.summary["distance_m"], errors["mean_position_error_m"], errors["rmse_position_error_m"]))


def _with_stop(lines, distance_m):
    """The scenario's lines with its [stop] table replaced by a distance limit."""
    out, skipping = [], False
    for line in lines:
        stripped = line.strip()
        if stripped.startswith("["):
            skipping = stripped == "[stop]"
        if not skipping:
            out.append(line)
    out += ["", "[stop]", "distance_m = %r" % distance_m, "duration_s = 3600.0"]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
