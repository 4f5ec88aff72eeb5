"""``vlmnav sim``: one simulated episode with one planner.

    vlmnav sim --world willow --start 30 10 --goal 36 42 --planner dynus --json
    vlmnav sim --world procedural:7 --start 2 2 --goal 30 20 --planner vlm \\
        --model replay:runs/transcript.jsonl --out runs/ep1

``--json`` prints one JSON object (the episode's metrics); without it a short
table. ``--out DIR`` writes ``DIR/episode.json`` (the episode log: timed
trajectory with speeds, every decision with its candidates and beliefs) and
``DIR/path.png`` (the path coloured by speed on the true map).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vlmnav.settings import load_settings
from vlmnav.sim.planners import PLANNERS


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim",
        help="simulate one episode with one planner",
        description="Drive a simulated robot from START to GOAL in WORLD: the DYNUS-like baseline "
        "or a high-level planner (greedy frontier, offline scorer, VLM, oracle).",
    )
    p.add_argument(
        "--world",
        required=True,
        metavar="WORLD",
        help="bundled map name ('willow': the Willow Garage 3D office), map file (.yaml/.npz), "
        "procedural:SEED[:WxH] (an office) or procedural-house:SEED[:WxH]",
    )
    p.add_argument("--start", nargs=2, type=float, metavar=("X", "Y"), required=True)
    p.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"), required=True)
    p.add_argument("--planner", required=True, choices=list(PLANNERS), help="who chooses subgoals")
    p.add_argument("--model", metavar="SPEC", help="VLM for --planner vlm: openai:NAME, replay:PATH, ...")
    p.add_argument(
        "--seed", type=_seed, default=0, help="seeds start jitter and sensor noise (an integer >= 0; default 0)"
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="write episode.json and path.png here")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--config", type=Path, metavar="FILE", help="settings file (YAML or TOML)")
    p.set_defaults(func=run)


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"the seed must be an integer >= 0, got {text!r}")
    return value


def run(args: argparse.Namespace) -> int:
    from vlmnav.sim.episode import run_episode
    from vlmnav.sim.planners import make_sim_planner
    from vlmnav.sim.worlds import load_world

    settings = load_settings(args.config)
    world = load_world(args.world, settings)
    planner = make_sim_planner(args.planner, settings, world=world, model=args.model)
    result = run_episode(world, tuple(args.start), tuple(args.goal), planner, settings, seed=args.seed)
    summary = result.summary()
    if args.out is not None:
        from vlmnav.sim.figures import save_path_figure
        from vlmnav.sim.results import save_episode_log

        log = save_episode_log(result, args.out / "episode.json")
        figure = save_path_figure(world.truth_2d, [result], args.out / "path.png", optimal_xy=result.optimal_xy or None)
        summary["files"] = {"episode_log": str(log), "path_figure": str(figure)}
    if args.json:
        json.dump(summary, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        _print_table(summary)
    return 0  # a failed episode is a result, not an error: its reason is in the output


def _print_table(summary: dict) -> None:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3f}"
        return "-" if v is None else str(v)

    width = max(len(k) for k in summary)
    for key, value in summary.items():
        if key == "files":
            for name, path in value.items():
                print(f"{name:<{width}}  {path}")
        else:
            print(f"{key:<{width}}  {fmt(value)}")
