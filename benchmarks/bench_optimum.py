"""Wall time of the simulator's optimum (the exact Euclidean shortest path) per start/goal pair.

For every pair of ``vlmnav bench dev-maps`` (17 real buildings, 3 pairs each) and the
paper route, the time of :func:`vlmnav.sim.worlds.optimal_path` (the exact search,
bounded by the grid path pulled taut) beside the time of that taut path alone, and how
much shorter the exact path is. Prints the median, the slowest pair, and the ratio of the
medians.

    taskset -c 0 python benchmarks/bench_optimum.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from vlmnav.bench.suite import expand_suite, load_suite
from vlmnav.settings import Settings
from vlmnav.sim.worlds import load_world, optimal_path, taut_path


def main() -> None:
    settings = Settings()
    pairs = {(s.world_spec, tuple(s.start), tuple(s.goal)) for s in expand_suite(load_suite("dev-maps"))}
    pairs = sorted(pairs) + [("willow", (30.0, 10.0), (36.0, 42.0))]
    worlds = {}
    exact_s, taut_s, rows = [], [], []
    for name, start, goal in pairs:
        if name not in worlds:
            worlds[name] = load_world(name, settings)
        world = worlds[name]
        t = time.perf_counter()
        _, taut = taut_path(world, start, goal)
        taut_s.append(time.perf_counter() - t)
        world._optima.clear()  # time the search, not the cache
        t = time.perf_counter()
        _, length = optimal_path(world, start, goal)
        exact_s.append(time.perf_counter() - t)
        rows.append((exact_s[-1], name, start, goal, length, taut))
    shorter = [100 * (1 - length / taut) for *_, length, taut in rows]
    slowest = max(rows)
    print(f"{len(rows)} pairs (dev-maps and the paper route)")
    print(f"  exact optimum: median {statistics.median(exact_s) * 1e3:.0f} ms, "
          f"slowest {slowest[0]:.1f} s ({slowest[1]} {slowest[2]} -> {slowest[3]})")
    print(f"  taut grid path alone: median {statistics.median(taut_s) * 1e3:.0f} ms; "
          f"ratio of the medians {statistics.median(exact_s) / statistics.median(taut_s):.2f}")
    print(f"  exact shorter than taut by {np.mean(shorter):.2f} % on average "
          f"({min(shorter):.2f} to {max(shorter):.2f} %)")


if __name__ == "__main__":
    main()
