"""Time the first three stages of a decision (3D -> 2D, window, candidates) on the Willow Garage 3D grid,
and the whole decision but for the model's answer: steps 1-3, the picture a VLM is sent
(rendered and PNG-encoded) and the offline scorer's beliefs.

Two cases: the fully known building, and only a 10 m disc around the robot observed
(line of sight ignored: the disc is the worst case for the number of frontiers). A
third times the rare case in which seen walls block every way on near the window, so
that straight on is searched beyond it, on the seen part of the map: a corridor the
robot has followed to its closed end, on a 2D map as large as the largest bundled one
(kth_50010535_PLAN1, 207 x 61 m at 0.1 m). Prints the median of repeated runs in
milliseconds. Run it on one core:

    taskset -c 0 python benchmarks/bench_candidates.py
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

from vlmnav.candidates.view import build_planning_view
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, VoxelGrid
from vlmnav.maps.load import load_map
from vlmnav.planner import Planner
from vlmnav.render.image import render_window_png
from vlmnav.settings import Settings

ROBOT, GOAL = (30.0, 10.0), (36.0, 42.0)


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def _count(items, noun: str) -> str:
    return f"{len(items)} {noun}{'' if len(items) == 1 else 's'}"


def walled_in_corridor() -> tuple[Grid2D, tuple[float, float], tuple[float, float]]:
    """A corridor (x = 10 .. 12 m) seen 25 m north of its closed south end, where the
    robot stands; the goal 9 m east behind its seen wall; a 2067 x 606 cell map."""
    s = np.full((2067, 606), UNKNOWN, np.uint8)
    s[100:120, 1:250] = FREE
    s[99, :250] = s[120, :250] = OCCUPIED
    s[99:121, 0] = OCCUPIED
    s[99, 50:60] = FREE  # a door west, so that a frontier is in view
    return Grid2D(s, 0.1), (11.0, 3.0), (20.0, 4.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    settings = Settings()
    full = load_map("willow")
    assert isinstance(full, VoxelGrid)
    ix, iy = np.mgrid[0 : full.shape[0], 0 : full.shape[1]]
    cx, cy = full.footprint().world_to_cell(ROBOT)
    outside = (ix - cx) ** 2 + (iy - cy) ** 2 > (10.0 / full.resolution) ** 2
    states = full.states.copy()
    states[outside] = UNKNOWN
    partial = VoxelGrid(states, full.resolution, full.origin)
    print(f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print(f"Willow Garage grid {full.shape[0]} x {full.shape[1]} x {full.shape[2]} voxels of "
          f"{full.resolution} m, robot {ROBOT}, goal {GOAL}, {args.repeats} repeats")
    for name, grid in (("fully known", full), ("10 m disc observed", partial)):
        view = build_planning_view(grid, ROBOT, GOAL, settings)
        ms = median_ms(lambda g=grid: build_planning_view(g, ROBOT, GOAL, settings), args.repeats)
        print(f"{name:>20}: median {ms:6.1f} ms  ({_count(view.candidates, 'candidate')}; "
              f"{ms / 50:.2f} x the 50 ms budget)")
        planner = Planner(settings)  # the offline scorer: no model configured
        decided = median_ms(lambda g=grid, planner=planner: planner.decide(g, ROBOT, GOAL), args.repeats)
        how = planner.decide(grid, ROBOT, GOAL).source
        if how == "direct":
            print(f"{'':>20}  the whole decision: median {decided:6.1f} ms  (the goal is reachable: "
                  "no scorer asked, no picture)")
            continue

        def with_picture(g=grid, planner=planner) -> None:
            render_window_png(planner.decide(g, ROBOT, GOAL).view)

        pictured = median_ms(with_picture, args.repeats)
        print(f"{'':>20}  the whole decision: median {decided:6.1f} ms  (offline scorer); "
              f"with the picture a VLM is sent (rendered, PNG): {pictured:6.1f} ms")
    grid, robot, goal = walled_in_corridor()
    view = build_planning_view(grid, robot, goal, settings)
    assert any(c.kind == "projection" for c in view.candidates), "straight on was not found"
    ms = median_ms(lambda: build_planning_view(grid, robot, goal, settings), args.repeats)
    print(f"{'walled-in corridor':>20}: median {ms:6.1f} ms  ({_count(view.candidates, 'candidate')}; "
          f"a 2D map of {grid.shape[0]} x {grid.shape[1]} cells; straight on searched beyond the window)")


if __name__ == "__main__":
    main()
