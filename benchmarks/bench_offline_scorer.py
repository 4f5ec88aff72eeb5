"""Time one offline scoring call on a Willow Garage view: 60 x 60 window, 8 candidates.

Both offline scorers: the learned subgoal model (``learned``) and the structural one
(``structural``), each the whole call (for the learned one: route estimates, crops,
network, known distances between the candidates, the ordering search).

The view: the Willow Garage office (bundled 2D map, 0.1 m cells), the robot's map after
one 360-degree, 10 m scan, robot and goal as on the paper's route's side of the building.
The first pose of a fixed list whose view has exactly 8 candidates is used.

    taskset -c 0 python benchmarks/bench_offline_scorer.py [--repeat 200]

Prints per scorer the median (and 10th / 90th percentiles) of the scoring call alone, in
milliseconds, and the learned one's over the structural one's; the target is under
20 ms on one core.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from vlmnav.candidates.view import build_planning_view
from vlmnav.maps.load import load_map
from vlmnav.scoring.factory import make_scorer
from vlmnav.settings import Settings
from vlmnav.sim.sensor import BeliefMap, RangeSensor

GOAL = (36.0, 42.0)
POSES = [(30.0, 10.0), (20.0, 10.0), (40.0, 20.0), (15.0, 25.0), (25.0, 30.0), (45.0, 35.0),
         (10.0, 5.0), (35.0, 25.0), (50.0, 10.0), (20.0, 38.0)]


def willow_view(settings: Settings, candidates: int = 8):
    truth = load_map("willow-2d")
    for pose in POSES:
        belief = BeliefMap(truth)
        belief.update(RangeSensor(settings.sensor).scan(truth, pose))
        view = build_planning_view(belief.grid, pose, GOAL, settings)
        if len(view.candidates) == candidates and not view.goal_reachable:
            return view
    raise SystemExit(f"no pose of the list gives {candidates} candidates")


def time_scorer(scorer, view, repeat: int) -> np.ndarray:
    """Milliseconds of ``repeat`` scoring calls (after one to warm up)."""
    scorer.score(view)  # warm-up: imports, caches
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        scorer.score(view)
        times.append((time.perf_counter() - t0) * 1000)
    return np.asarray(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200)
    args = parser.parse_args()
    settings = Settings()
    view = willow_view(settings)
    print(
        f"Willow view at {view.robot_xy}, window {view.window.size_cells} x "
        f"{view.window.size_cells} cells (k = {view.window.k}), {len(view.candidates)} candidates, "
        f"{args.repeat} calls each"
    )
    medians = {}
    for name in ("learned", "structural"):
        times = time_scorer(make_scorer(name, settings), view, args.repeat)
        p10, p50, p90 = np.percentile(times, [10, 50, 90])
        medians[name] = p50
        print(f"  {name:<10} median {p50:.2f} ms (p10 {p10:.2f}, p90 {p90:.2f}); target < 20 ms")
    print(f"  learned / structural: {medians['learned'] / medians['structural']:.2f}")


if __name__ == "__main__":
    main()
