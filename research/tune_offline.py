"""Validate offline scorer variants on procedural offices and houses that no evaluation uses.

Each variant is the offline planner with some of its settings replaced (for example
another fitted model: ``model=PATH``; a key of another section names it:
``sim.stall_steps=30``), run beside ``dynus`` and ``oracle`` on
procedural offices (``procedural:SEED``, 40 x 30 m, pairs at least 15 m apart) and
procedural houses (``procedural-house:SEED:WxH``, 20 x 15, 16 x 12 or 24 x 16 m, pairs
at least 10 m apart), seeds from ``--first-seed`` on (at least 1000: evaluation uses
office and house seeds 1..10 and the real maps, which tuning never sees;
``research/fit_offline.py`` fits on seeds 1000.., so validate on others, e.g.
2000..). ``--paper`` adds the Willow Garage paper route, the paper's own example, as
a check of a variant only: it is also the evaluation's route, so no choice may be made
on it.

    python research/tune_offline.py --out runs/tune-offline --first-seed 2000 \
        [--offices 30] [--houses 30] [--jobs 2] --variant mine model=runs/fit/model.json

Prints per variant and group (offices, houses, both) the success rate, the excess
removed against ``dynus`` over the pairs both solve, the mean ratio to the optimum,
and, with ``--paper``, the paper route's ratio. Results are kept in ``OUT/<group>``: an episode already
run (same settings) is not run again.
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
HOUSE_SIZES_M = ("20x15", "16x12", "24x16")  # cycled over the house seeds


def parse_variant(items: list[str]) -> tuple[str, dict[str, Any]]:
    label, *assignments = items
    values: dict[str, Any] = {}
    for a in assignments:
        key, _, text = a.partition("=")
        try:
            values[key] = int(text)
        except ValueError:
            try:
                values[key] = float(text)
            except ValueError:
                values[key] = text  # e.g. model=PATH
    return label, values


def _nested(values: dict[str, Any]) -> dict[str, Any]:
    """``{"model": x, "sim.stall_steps": 30}`` -> ``{"offline": {"model": x}, "sim": {"stall_steps": 30}}``."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        section, _, name = key.rpartition(".")
        out.setdefault(section or "offline", {})[name] = value
    return out


def sampled_suite(name: str, worlds: list[dict[str, Any]], min_geodesic_m: float, planners) -> Suite:
    """One sampled start/goal pair per world, at least ``min_geodesic_m`` apart, detour ratio 1.3."""
    return Suite.model_validate({
        "name": name,
        "budgets": {"max_sim_time_s": 900},
        "sample": {"count": 1, "seed": 0, "min_geodesic_m": min_geodesic_m, "min_detour_ratio": 1.3},
        "worlds": worlds,
        "planners": planners,
    })


def procedural_worlds(
    offices: int, houses: int, first_seed: int = FIRST_TUNING_SEED
) -> dict[str, tuple[list[dict[str, Any]], float]]:
    """The procedural offices and houses from ``first_seed`` on, with their pairs' minimum
    distance: ``{"tune-procedural": (worlds, 15.0), "tune-house": (worlds, 10.0)}``."""
    seeds = range(first_seed, first_seed + max(offices, houses))
    return {
        "tune-procedural": ([{"procedural": {"seed": s}} for s in seeds[:offices]], 15.0),
        "tune-house": (
            [{"map": f"procedural-house:{s}:{HOUSE_SIZES_M[s % 3]}"} for s in seeds[:houses]], 10.0
        ),
    }


def tuning_suites(
    variants: dict[str, dict[str, Any]], offices: int, houses: int, first_seed: int = FIRST_TUNING_SEED
) -> dict[str, Suite]:
    planners = [{"name": "dynus"}, {"name": "oracle"}] + [
        {"name": "structural", "label": label, "settings": _nested(values)}
        for label, values in variants.items()
    ]
    worlds = procedural_worlds(offices, houses, first_seed)
    suites = {
        name: sampled_suite(name, group, min_geodesic_m, planners)
        for name, (group, min_geodesic_m) in worlds.items()
        if group
    }
    suites["tune-paper"] = Suite.model_validate({
        "name": "tune-paper",
        "budgets": {"max_sim_time_s": 600},
        "worlds": [{"map": "willow", "pairs": [
            {"name": "paper-route", "start": [30.0, 10.0], "goal": [36.0, 42.0]}]}],
        "planners": planners,
    })
    return suites


def _line(label: str, rows: list[dict[str, Any]]) -> str:
    """Success, excess removed against ``dynus`` and mean ratio to optimal of one planner."""
    mine = [r for r in rows if r["planner"] == label]
    ok = [r for r in mine if r.get("success")]
    base = [r for r in rows if r["planner"] == "dynus"]
    removed = excess_removed(base, mine)[0] if label != "dynus" else None
    ratio = np.mean([r["path_length_m"] / r["optimal_length_m"] for r in ok]) if ok else float("nan")
    return f"{len(ok):>3}/{len(mine):<3} {'-' if removed is None else f'{removed:.3f}':>7} {ratio:>6.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/tune-offline")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--offices", type=int, default=20)
    parser.add_argument("--houses", type=int, default=20)
    parser.add_argument(
        "--variant", nargs="+", action="append", default=[],
        metavar=("LABEL", "KEY=VALUE"), help="an offline variant: label, then offline settings",
    )
    parser.add_argument(
        "--first-seed", type=int, default=FIRST_TUNING_SEED,
        help=f"first procedural seed (at least {FIRST_TUNING_SEED}: lower ones are evaluation's)",
    )
    parser.add_argument("--no-baseline", action="store_true", help="leave out the default 'offline'")
    parser.add_argument(
        "--paper", action="store_true",
        help="also run the Willow paper route (the evaluation's: a check, never a choice)",
    )
    args = parser.parse_args()
    variants = ({} if args.no_baseline else {"offline": {}}) | dict(parse_variant(v) for v in args.variant)
    rows = {}
    if args.first_seed < FIRST_TUNING_SEED:
        parser.error(f"--first-seed must be at least {FIRST_TUNING_SEED}")
    for group, suite in tuning_suites(variants, args.offices, args.houses, args.first_seed).items():
        if group == "tune-paper" and not args.paper:
            continue
        specs = expand_suite(suite)
        run_specs(specs, Path(args.out) / group, jobs=args.jobs, progress=False)
        rows[group] = finished_rows(Path(args.out) / group, specs)
    # the two procedural groups pooled, episodes keyed apart by world
    both = [r for g in ("tune-procedural", "tune-house") for r in rows.get(g, [])]
    last = args.first_seed + max(args.offices, args.houses) - 1
    print(f"procedural offices ({args.offices}) and houses ({args.houses}), seeds {args.first_seed}..{last}")
    print("columns per group: success, excess removed vs dynus, mean ratio to optimal")
    print(f"{'planner':<24} {'offices':>22} {'houses':>22} {'both':>22} {'paper ratio':>12}")
    for label in ["dynus", "oracle", *variants]:
        paper = [r for r in rows.get("tune-paper", []) if r["planner"] == label]
        paper_ratio = (
            f"{paper[0]['path_length_m'] / paper[0]['optimal_length_m']:.3f}"
            if paper and paper[0].get("success") else "-"
        )
        groups = [_line(label, rows.get(g, [])) for g in ("tune-procedural", "tune-house")]
        print(f"{label:<24} {groups[0]:>22} {groups[1]:>22} {_line(label, both):>22} {paper_ratio:>12}")


if __name__ == "__main__":
    main()
