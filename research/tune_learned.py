"""Whole episodes of the learned scorer's variants on validation worlds, against DYNUS alone.

The validation worlds are those ``vlmnav train`` never trains on: HouseExpo plans of
the ``validation`` split (written out as map_server maps under ``OUT/maps``) and
procedural offices with seeds from 2000 on. Never the evaluation's worlds: the 17
development buildings, the Willow Garage office and the procedural seeds 1 to 10 are
measured, never tuned on. One sampled pair per world (detour ratio at least 1.3, 10 m
apart in houses, 6 m in those too small; 15 m in offices, or 10 m), every planner on
the same pairs and seeds.

    python research/tune_learned.py --out runs/tune-learned --houses 60 --offices 20 \\
        --variant margin3 learned.straight_on_margin_m=3 --variant mine learned.model=runs/train/subgoal_model.npz
    python research/tune_learned.py --out runs/tune-switch --scorer structural \
        --variant s0 --variant s15 planner.switch_margin=0.15

Prints per group success, excess removed against ``dynus`` (with its 95 % bootstrap
interval) and the mean ratio to the optimum. Results are kept in ``OUT/<group>``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from vlmnav.bench.runner import finished_rows, run_specs
from vlmnav.bench.suite import Suite, expand_suite
from vlmnav.bench.summary import excess_removed, excess_removed_interval
from vlmnav.errors import ConfigError
from vlmnav.maps.mapserver import write_map_yaml
from vlmnav.training.floorplans import choose_plans, load_plan, read_index
from vlmnav.training.pipeline import FIRST_VALIDATION_SEED, OFFICE_SIZES


def parse_variant(items: list[str]) -> tuple[str, dict[str, Any]]:
    """``["label", "section.key=value", ...]`` -> ``("label", {"section": {"key": value}})``."""
    label, *assignments = items
    values: dict[str, Any] = {}
    for a in assignments:
        key, _, text = a.partition("=")
        section, _, name = key.rpartition(".")
        value: Any = text
        for cast in (int, float):
            try:
                value = cast(text)
                break
            except ValueError:
                continue
        values.setdefault(section or "learned", {})[name] = value
    return label, values


def export_plans(floorplans: str, out: Path, count: int, seed: int) -> list[str]:
    """Write ``count`` validation plans as map_server maps; their YAML paths."""
    plans = choose_plans(read_index(floorplans), "validation", count, 50.0, seed)
    paths = []
    for plan in plans:
        path = out / plan.id / "map.yaml"
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            write_map_yaml(load_plan(floorplans, plan), path, "png")
        paths.append(str(path.resolve()))
    return paths


def group_specs(name: str, worlds: list[str], distances_m: tuple[float, ...], planners) -> list:
    """Every planner's episode on one sampled pair per world, at least the first of
    ``distances_m`` apart that the world has (detour ratio at least 1.3)."""
    specs = []
    for world in worlds:
        for d in distances_m:
            suite = Suite.model_validate({
                "name": name,
                "budgets": {"max_sim_time_s": 900},
                "sample": {"count": 1, "seed": 0, "min_geodesic_m": d, "min_detour_ratio": 1.3},
                "worlds": [{"map": world}],
                "planners": planners,
            })
            try:
                specs += expand_suite(suite)
                break
            except ConfigError:
                continue
    return specs


def groups(maps: list[str], offices: int, planners: list[dict[str, Any]]) -> dict[str, list]:
    out = {}
    if maps:
        out["val-houseexpo"] = group_specs("val-houseexpo", maps, (10.0, 6.0), planners)
    if offices:
        worlds = []
        for i in range(offices):
            w, h = OFFICE_SIZES[i % len(OFFICE_SIZES)]
            worlds.append(f"procedural:{FIRST_VALIDATION_SEED + i}:{w}x{h}")
        out["val-offices"] = group_specs("val-offices", worlds, (15.0, 10.0), planners)
    return out


def line(label: str, rows: list[dict[str, Any]]) -> str:
    mine = [r for r in rows if r["planner"] == label]
    ok = [r for r in mine if r.get("success")]
    base = [r for r in rows if r["planner"] == "dynus"]
    if label == "dynus":
        removed, interval = "-", ""
    else:
        value = excess_removed(base, mine)[0]
        ci = excess_removed_interval(base, mine)
        removed = "-" if value is None else f"{value:+.3f}"
        interval = "" if ci is None else f"[{ci[0]:+.2f}, {ci[1]:+.2f}]"
    ratio = np.mean([r["path_length_m"] / r["optimal_length_m"] for r in ok]) if ok else float("nan")
    return f"{len(ok):>3}/{len(mine):<3} {removed:>7} {interval:<16} {ratio:6.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/tune-learned"))
    parser.add_argument("--floorplans", default="../shared/floorplans/houseexpo")
    parser.add_argument("--houses", type=int, default=60, help="HouseExpo validation plans")
    parser.add_argument("--offices", type=int, default=20, help="procedural offices, seeds 2000..")
    parser.add_argument("--seed", type=int, default=0, help="which validation plans")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--variant", nargs="+", action="append", default=[], metavar=("LABEL", "KEY=VALUE"),
                        help="a learned variant: label, then settings (section.key=value; section defaults to learned)")
    parser.add_argument("--structural", action="store_true", help="also run the structural offline scorer")
    parser.add_argument("--scorer", choices=("learned", "structural"), default="learned",
                        help="the scorer the variants change (default learned)")
    args = parser.parse_args()
    variants = dict(parse_variant(v) for v in args.variant) or {"learned": {}}
    planners = [{"name": "dynus"}, {"name": "oracle"}]
    if args.structural:
        planners.append({"name": "structural"})
    planners += [{"name": args.scorer, "label": label, "settings": s} for label, s in variants.items()]
    maps = export_plans(args.floorplans, args.out / "maps", args.houses, args.seed) if args.houses else []
    rows = {}
    for group, specs in groups(maps, args.offices, planners).items():
        run_specs(specs, args.out / group, jobs=args.jobs, progress=False)
        rows[group] = finished_rows(args.out / group, specs)
    both = [dict(r, world=f"{g}/{r['world']}") for g, rs in rows.items() for r in rs]
    print("per group: success, excess removed vs dynus [95 % interval], mean ratio to optimal")
    labels = [p.get("label", p["name"]) for p in planners]
    print(f"{'planner':<20}" + "".join(f"{g:>42}" for g in [*rows, "all"]))
    for label in labels:
        cells = [line(label, rows[g]) for g in rows] + [line(label, both)]
        print(f"{label:<20}" + "".join(f"{c:>42}" for c in cells))


if __name__ == "__main__":
    main()
