"""Evaluate the offline structural scorer against DYNUS alone, greedy frontier and the oracle.

Three groups of episodes, each planner on the same pairs with the same seeds:

* ``paper`` -- the paper's route in the Willow Garage office (3D world), (30, 10) -> (36, 42);
* ``dev`` -- the 17 real buildings of data/maps/dev, ``--pairs`` start/goal pairs each;
* ``procedural`` -- procedural offices with seeds 1..``--offices`` (never used for tuning:
  ``research/tune_offline.py`` tunes on seeds from 1000 on), one pair each;
* ``house`` -- procedural houses (20 x 15 m) with seeds 1..``--houses``, one pair each
  (10 m apart), reported on their own table, outside the issue's suite.

Pairs are sampled by a seeded rule (:func:`vlmnav.sim.procedural.sample_start_goal`):
at least 15 m apart through free space (10 or 6 m in the buildings too small for
that) and a detour ratio of at least 1.3, so the straight line between them crosses
walls. The suite ``dev + procedural`` (44 pairs
by default) is the one of the issue's target; the paper route is reported beside it.

    python benchmarks/eval_offline.py --out runs/eval-offline [--jobs 2]

Results are kept in ``OUT/<group>/results.jsonl``: a second run with the same
arguments only prints the table (delete the folder to run again); the tables count
only this run's episodes, whatever else the folder holds. The table gives,
per planner, success rate, mean +- std path length of successful episodes, ratio to
the optimum, SPL, the excess-removal ratio against ``dynus``
``(sum L_dynus - sum L_p) / (sum L_dynus - sum L_opt)`` over the pairs both solve
with its 95 % bootstrap interval over those pairs, and the reduction of the mean path
length over them.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from vlmnav.bench.runner import finished_rows, run_specs
from vlmnav.bench.suite import EpisodeSpec, Suite, expand_suite
from vlmnav.bench.summary import (
    PAPER_OPTIMAL_M,
    PAPER_TABLE_I,
    excess_removed,
    excess_removed_interval,
    mean_length_reduction,
    mean_std_text,
)
from vlmnav.errors import ConfigError

PLANNERS = ["dynus", "greedy-frontier", "offline", "oracle"]
DEV_MAPS = [
    "kth_50010535_PLAN1", "kth_50052748", "kth_50052751", "willow_garage", "aws_hospital",
    "aws_small_house", "braincorp_vw_ground_truth", "rmf_clinic_L1", "rmf_hotel_L1",
    "houseexpo_1eb932a2", "houseexpo_20ec9ec7", "houseexpo_2b2708ca", "houseexpo_4244ce90",
    "houseexpo_4e7034e3", "houseexpo_5c4be780", "houseexpo_68a29567", "houseexpo_76d71987",
]
SAMPLE = {"seed": 0, "min_detour_ratio": 1.3}
MIN_GEODESIC_M = (15.0, 10.0, 6.0)
BUDGETS = {"max_sim_time_s": 900}


def paper_suite(trials: int) -> Suite:
    return Suite.model_validate({
        "name": "paper",
        "trials": trials,
        "budgets": {"max_sim_time_s": 600},
        "worlds": [{"map": "willow", "pairs": [
            {"name": "paper-route", "start": [30.0, 10.0], "goal": [36.0, 42.0]}]}],
        "planners": [{"name": p} for p in PLANNERS],
    })


def sampled_specs(
    group: str, worlds: list[dict[str, Any]], count: int, distances_m: tuple[float, ...] = MIN_GEODESIC_M
) -> list[EpisodeSpec]:
    """Episodes of every world with ``count`` sampled pairs at least ``distances_m[0]``
    apart; a building too small for that gets the largest of the others that it has
    (said on stdout)."""
    specs: list[EpisodeSpec] = []
    for world in worlds:
        for min_geodesic_m in distances_m:
            suite = Suite.model_validate({
                "name": group,
                "budgets": BUDGETS,
                "worlds": [{**world, "sample": {"count": count, **SAMPLE, "min_geodesic_m": min_geodesic_m}}],
                "planners": [{"name": p} for p in PLANNERS],
            })
            try:
                specs += expand_suite(suite)
            except ConfigError as exc:
                print(f"{group}: {exc}")
                continue
            if min_geodesic_m != distances_m[0]:
                print(f"{group}: {suite.worlds[0].label} sampled with min_geodesic_m = {min_geodesic_m:g}")
            break
    return specs


def sampled_groups(pairs: int = 2, offices: int = 10, houses: int = 10) -> dict[str, list[EpisodeSpec]]:
    """The sampled groups' episodes: ``dev`` (``pairs`` per real building), ``procedural``
    (offices, seeds 1..``offices``) and ``house`` (seeds 1..``houses``), one pair each."""
    return {
        "dev": sampled_specs("dev", [{"map": m} for m in DEV_MAPS], pairs),
        "procedural": sampled_specs(
            "procedural", [{"procedural": {"seed": s}} for s in range(1, offices + 1)], 1
        ),
        "house": sampled_specs(
            "house", [{"map": f"procedural-house:{s}"} for s in range(1, houses + 1)], 1,
            distances_m=(10.0, 6.0),
        ),
    }


def eval_rows(out: Path, jobs: int) -> tuple[dict[str, list[dict]], dict[str, list[dict]]]:
    """``dynus`` and shipped ``offline`` rows on this script's sampled pairs (its defaults:
    2 pairs per dev map, 10 offices, 10 houses; run and kept in ``out`` as :func:`main`
    does), by group, and the pairs' specs: what a probe compares a scorer variant with."""
    rows, pairs = {}, {}
    for group, expanded in sampled_groups().items():
        mine = [s for s in expanded if s.planner in ("dynus", "offline")]
        run_specs(mine, out / group, jobs=jobs, progress=False)
        rows[group] = finished_rows(out / group, mine)
        pairs[group] = [s.model_dump() for s in mine if s.planner == "dynus"]
    return rows, pairs


#: The groups the tables report: title and the sampled groups it pools.
REPORTED_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("dev maps + procedural offices (the issue's suite)", ("dev", "procedural")),
    ("dev maps (17 real buildings)", ("dev",)),
    ("procedural offices", ("procedural",)),
    ("procedural houses (outside the suite)", ("house",)),
)


def planner_rows(rows: list[dict[str, Any]], planner: str) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("planner") == planner]


def table(rows: list[dict[str, Any]], title: str) -> str:
    """The issue's table for one group of rows (pairs keyed by world, pair and trial)."""
    base = planner_rows(rows, "dynus")
    lines = [
        f"### {title}: {len(base)} episodes per planner",
        "",
        "| planner | success | path length (m) | ratio to optimal | SPL | excess removed | "
        "95 % interval | mean length reduction | pairs both solve |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for planner in PLANNERS:
        mine = planner_rows(rows, planner)
        if not mine:
            continue
        ok = [r for r in mine if r.get("success")]
        lengths = [r["path_length_m"] for r in ok]
        ratios = [r["path_length_m"] / r["optimal_length_m"] for r in ok if r.get("optimal_length_m")]
        spl = np.mean([r.get("spl") or 0.0 for r in mine])
        std = float(np.std(lengths, ddof=1)) if len(lengths) > 1 else None
        path = mean_std_text(float(np.mean(lengths)) if ok else None, std).replace("±", "+-").replace("–", "-")
        ratio = f"{np.mean(ratios):.3f}" if ratios else "-"
        removed, both = (None, 0) if planner == "dynus" else excess_removed(base, mine)
        interval = None if planner == "dynus" else excess_removed_interval(base, mine)
        reduction = mean_length_reduction(base, mine) if planner != "dynus" else None
        lines.append(
            f"| {planner} | {len(ok)}/{len(mine)} ({len(ok) / len(mine):.0%}) | {path} | {ratio} | "
            f"{spl:.3f} | {'-' if removed is None else f'{removed:.2f}'} | "
            f"{'-' if interval is None else f'{interval[0]:.2f} to {interval[1]:.2f}'} | "
            f"{'-' if reduction is None else f'{reduction:.1%}'} | {both if planner != 'dynus' else '-'} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/eval-offline", help="results folder")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--pairs", type=int, default=2, help="sampled pairs per dev map")
    parser.add_argument("--offices", type=int, default=10, help="procedural offices (seeds 1..N)")
    parser.add_argument("--houses", type=int, default=10, help="procedural houses (seeds 1..N)")
    parser.add_argument("--paper-trials", type=int, default=1, help="trials of the paper route")
    parser.add_argument("--progress", action="store_true", help="show a progress bar")
    args = parser.parse_args()

    out = Path(args.out)
    rows: dict[str, list[dict[str, Any]]] = {}
    groups = {"paper": expand_suite(paper_suite(args.paper_trials))}
    groups |= sampled_groups(args.pairs, args.offices, args.houses)
    for group, specs in groups.items():
        summary = run_specs(specs, out / group, jobs=args.jobs, progress=args.progress)
        if summary.errors:
            print(f"{group}: {summary.errors} episodes raised:", *summary.error_reasons[:5], sep="\n  ")
        rows[group] = finished_rows(out / group, specs)

    for title, pooled in REPORTED_GROUPS:
        # the world named with its group, so that pairs never collide across groups
        mine = [dict(r, world=f"{g}/{r['world']}") for g in pooled for r in rows[g]]
        if mine:
            print(table(mine, title))
            print()
    print(table(rows["paper"], f"paper route, Willow Garage 3D (30, 10) -> (36, 42), the paper's optimum {PAPER_OPTIMAL_M} m"))
    paper = {p: planner_rows(rows["paper"], p) for p in PLANNERS}
    for p, rs in paper.items():
        for r in rs:
            opt = r.get("optimal_length_m")
            if r.get("success") and opt:
                print(f"  {p}: {r['path_length_m']:.1f} m = {r['path_length_m'] / opt:.3f} x optimal {opt:.1f} m")
            else:
                print(f"  {p}: failed ({r.get('reason')})")
    print("  paper (Gazebo, 15 trials): " + ", ".join(f"{k} {m} +- {s} m" for k, (m, s) in PAPER_TABLE_I.items()))


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:  # finished episodes are kept: run the command again to go on
        raise SystemExit(130) from None
