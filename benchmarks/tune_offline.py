"""Tune the offline scorer on procedural offices that no evaluation uses, and the paper route.

The offline scorer's defaults (``OfflineScorerSettings``) were chosen with this
script: each variant is the offline planner with some of its parameters replaced,
run beside ``dynus`` and ``oracle`` on procedural offices with seeds from 1000 on
(evaluation uses seeds 1..10 and the real maps, which tuning never sees) and on
the Willow Garage paper route, the paper's own example.

    python benchmarks/tune_offline.py --out runs/tune-offline [--offices 30] [--jobs 2]
    python benchmarks/tune_offline.py --variant door8 door_penalty_m=8 --variant ...

Prints per variant the success rate, the excess removed against ``dynus`` over the
pairs both solve, the mean ratio to the optimum, and the paper route's ratio.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from vlmnav.bench.runner import finished_rows, run_specs
from vlmnav.bench.suite import Suite, expand_suite
from vlmnav.bench.summary import excess_removed

FIRST_TUNING_SEED = 1000


def parse_variant(items: list[str]) -> tuple[str, dict[str, Any]]:
    label, *assignments = items
    values: dict[str, Any] = {}
    for a in assignments:
        key, _, text = a.partition("=")
        values[key] = float(text) if any(ch in text for ch in ".e") else int(text)
    return label, values


def tuning_suites(variants: dict[str, dict[str, Any]], offices: int) -> dict[str, Suite]:
    planners = [{"name": "dynus"}, {"name": "oracle"}] + [
        {"name": "offline", "label": label, "settings": {"offline": values} if values else {}}
        for label, values in variants.items()
    ]
    return {
        "tune-procedural": Suite.model_validate({
            "name": "tune-procedural",
            "budgets": {"max_sim_time_s": 900},
            "sample": {"count": 1, "seed": 0, "min_geodesic_m": 15.0, "min_detour_ratio": 1.3},
            "worlds": [{"procedural": {"seed": FIRST_TUNING_SEED + i}} for i in range(offices)],
            "planners": planners,
        }),
        "tune-paper": Suite.model_validate({
            "name": "tune-paper",
            "budgets": {"max_sim_time_s": 600},
            "worlds": [{"map": "willow", "pairs": [
                {"name": "paper-route", "start": [30.0, 10.0], "goal": [36.0, 42.0]}]}],
            "planners": planners,
        }),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/tune-offline")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--offices", type=int, default=30)
    parser.add_argument(
        "--variant", nargs="+", action="append", default=[],
        metavar=("LABEL", "KEY=VALUE"), help="an offline variant: label, then offline settings",
    )
    parser.add_argument("--no-paper", action="store_true", help="skip the Willow paper route")
    args = parser.parse_args()
    variants = {"offline": {}} | dict(parse_variant(v) for v in args.variant)
    rows = {}
    for group, suite in tuning_suites(variants, args.offices).items():
        if group == "tune-paper" and args.no_paper:
            continue
        run_specs(expand_suite(suite), Path(args.out) / group, jobs=args.jobs, progress=False)
        rows[group] = finished_rows(Path(args.out) / group)
    proc = rows["tune-procedural"]
    base = [r for r in proc if r["planner"] == "dynus"]
    print(f"procedural offices, seeds {FIRST_TUNING_SEED}..{FIRST_TUNING_SEED + args.offices - 1}")
    print(f"{'planner':<24} {'success':>8} {'excess removed':>15} {'mean ratio':>11} {'paper ratio':>12}")
    for label in ["dynus", "oracle", *variants]:
        mine = [r for r in proc if r["planner"] == label]
        ok = [r for r in mine if r.get("success")]
        removed = excess_removed(base, mine)[0] if label != "dynus" else None
        ratio = np.mean([r["path_length_m"] / r["optimal_length_m"] for r in ok]) if ok else float("nan")
        paper = [r for r in rows.get("tune-paper", []) if r["planner"] == label]
        paper_ratio = (
            f"{paper[0]['path_length_m'] / paper[0]['optimal_length_m']:.3f}"
            if paper and paper[0].get("success") else "-"
        )
        print(
            f"{label:<24} {len(ok):>3}/{len(mine):<4} "
            f"{'-' if removed is None else f'{removed:.3f}':>15} {ratio:>11.3f} {paper_ratio:>12}"
        )


if __name__ == "__main__":
    main()
