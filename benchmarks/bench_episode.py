"""Wall time of one ``dynus`` episode of the paper route, and its path length beside the paper's.

    python benchmarks/bench_episode.py [--repeat N] [--trials N] [--planner NAME]

The paper route: the Willow Garage office as a 3D voxel grid (607 x 507 x 30 voxels of
0.1 m), sensed with the 3D LiDAR, the real 3D -> 2D step every cycle, from (30, 10) to
(36, 42). One core: BLAS/OpenMP threads are set to 1 before numpy loads. Prints the
median wall time of ``--repeat`` identical episodes (target: under 10 s), where the time
goes, and the path length beside the paper's DYNUS 42.0 +- 3.2 m (optimum 35.5 m).
``--trials N`` adds N seeded trials with sensor noise and start jitter (the way repeated
Gazebo runs differ) and prints their lengths.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import pstats  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

from vlmnav.settings import Settings  # noqa: E402
from vlmnav.sim.episode import run_episode  # noqa: E402
from vlmnav.sim.planners import make_sim_planner  # noqa: E402
from vlmnav.sim.worlds import load_world  # noqa: E402

START, GOAL = (30.0, 10.0), (36.0, 42.0)
PAPER_DYNUS_M, PAPER_DYNUS_SD_M, PAPER_OPTIMUM_M = 42.0, 3.2, 35.5
#: Where the time goes, by function (module path fragment, function name).
STAGES = {
    "sensor scan": ("vlmnav/sim/sensor.py", "scan"),
    "belief update": ("vlmnav/sim/sensor.py", "update"),
    "3D -> 2D": ("vlmnav/perception/projection.py", "flatten_band"),
    "local planner": ("vlmnav/sim/dynus.py", "plan_local"),
    "high-level decisions": ("vlmnav/sim/planners.py", "decide"),
    "time parameterization": ("vlmnav/sim/timing.py", "time_parameterize"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed identical episodes (median)")
    parser.add_argument("--trials", type=int, default=0, help="extra noisy trials for the length spread")
    parser.add_argument("--planner", default="dynus")
    args = parser.parse_args()

    settings = Settings()
    t0 = time.perf_counter()
    world = load_world("willow", settings)
    load_s = time.perf_counter() - t0
    planner = make_sim_planner(args.planner, settings, world=world)
    times, result = [], None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        result = run_episode(world, START, GOAL, planner, settings, seed=0)
        times.append(time.perf_counter() - t0)
    print(f"world: willow 3D {world.truth.shape}, loaded in {load_s:.2f} s")
    print(
        f"{args.planner} episode, paper route {START} -> {GOAL}: median {statistics.median(times):.2f} s wall "
        f"over {args.repeat} runs (min {min(times):.2f}, max {max(times):.2f}; target < 10 s on one core), "
        f"{result.steps} cycles"
    )
    print(
        f"  {result.reason}; path {result.path_length_m:.1f} m (paper DYNUS {PAPER_DYNUS_M} +- {PAPER_DYNUS_SD_M} m), "
        f"optimum {result.optimal_length_m:.1f} m (paper {PAPER_OPTIMUM_M} m), ratio {result.ratio or float('nan'):.3f}, "
        f"travel time {result.travel_time_s:.1f} s, decisions {result.decisions}"
    )

    profile = cProfile.Profile()
    profile.enable()
    run_episode(world, START, GOAL, planner, settings, seed=0)
    profile.disable()
    stats = pstats.Stats(profile).stats
    total = sum(v[2] for v in stats.values())  # total time of all functions' own time
    print("  where the time goes (one profiled run, cumulative):")
    for label, (path, name) in STAGES.items():
        cum = sum(v[3] for (file, _, fn), v in stats.items() if fn == name and file.endswith(path))
        if cum:
            print(f"    {label:<22s} {cum:6.2f} s  ({100 * cum / total:4.1f} %)")

    if args.trials:
        noisy = settings.updated(
            sensor={"range_noise_m": 0.02, "dropout": 0.05}, sim={"start_jitter_m": 0.3}
        )
        lengths = []
        for seed in range(args.trials):
            r = run_episode(world, START, GOAL, args.planner, noisy, seed=seed)
            lengths.append(r.path_length_m if r.success else float("nan"))
        ok = [v for v in lengths if v == v]
        spread = f"{statistics.mean(ok):.1f} +- {statistics.pstdev(ok):.1f} m" if ok else "none succeeded"
        print(
            f"  {args.trials} noisy trials (range noise 2 cm, 5 % dropout, 0.3 m start jitter): "
            f"{len(ok)}/{args.trials} reached the goal, {spread} "
            f"(paper DYNUS {PAPER_DYNUS_M} +- {PAPER_DYNUS_SD_M} m over 15 trials)"
        )


if __name__ == "__main__":
    main()
