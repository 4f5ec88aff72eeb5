"""Median time of one 2D and one 3D scan on the Willow Garage office, and of a belief update.

    python benchmarks/bench_sensor.py [--repeat N]

2D: the 2D band map (607 x 507 cells of 0.1 m), 720 rays, 10 m. 3D: the voxel grid
(607 x 507 x 30), the default LiDAR (720 rays x 32 rings, -15..15 degrees, at 1.5 m), 10 m.
Poses: the paper route's start (30, 10), a corridor, and an open hall.
"""

from __future__ import annotations

import argparse
import statistics
import time

from vlmnav.maps.load import load_map
from vlmnav.settings import SensorSettings
from vlmnav.sim.sensor import BeliefMap, RangeSensor

POSES = [(30.0, 10.0), (30.0, 20.0), (20.0, 30.0)]


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    sensor = RangeSensor(SensorSettings(), seed=0)
    for name in ("willow-2d", "willow"):
        truth = load_map(name)
        belief = BeliefMap(truth)
        kind = "3D" if truth.states.ndim == 3 else "2D"
        for pose in POSES:
            scan_ms = _median_ms(lambda t=truth, p=pose: sensor.scan(t, p), args.repeat)
            obs = sensor.scan(truth, pose)
            update_ms = _median_ms(lambda b=belief, o=obs: b.update(o), args.repeat)
            print(
                f"{kind} {name:10s} pose {pose}: scan {scan_ms:6.1f} ms, belief update "
                f"{update_ms:5.1f} ms, cells seen {int(obs.seen_mask().sum())}"
            )


if __name__ == "__main__":
    main()
