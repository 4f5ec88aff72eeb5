"""``vlmnav decisions``: the labelled decision set.

``vlmnav decisions build --out DIR [--seed S] [--per-episode N] [--jobs N]`` builds it
(:mod:`vlmnav.bench.decisions`): snapshots where the structural scorer and greedy frontier
had to decide, in the bundled suites' buildings, each candidate labelled from the truth.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("decisions", help="the labelled decision set",
                              description="Decision snapshots with the true cost of every candidate.")
    sub = p.add_subparsers(dest="decisions_command", required=True, metavar="DECISIONS_COMMAND")
    build = sub.add_parser("build", help="build the decision set",
                           description="Run the structural scorer and greedy frontier on the bundled "
                           "suites (dev-maps, paper, procedural) and keep their decisions, labelled.")
    build.add_argument("--out", type=Path, required=True, metavar="DIR", help="where the set goes")
    build.add_argument("--seed", type=int, default=0, help="seeds the pairs and episodes (default 0)")
    build.add_argument("--per-episode", type=int, default=8, metavar="N",
                       help="at most N snapshots per episode, evenly spread (default 8)")
    build.add_argument("--jobs", type=int, default=2, metavar="N", help="worker processes (default 2)")
    build.set_defaults(func=run_build)


def run_build(args: argparse.Namespace) -> int:
    from vlmnav.bench.decisions import build_decision_set

    s = build_decision_set(args.out, seed=args.seed, per_episode=args.per_episode, jobs=args.jobs)
    print(f"{s['snapshots']} snapshots in {s['worlds']} buildings, {s['mean_candidates']:.1f} candidates "
          f"each on average; straight on is not the best in {s['straight_on_not_best']:.0%}; wrote {args.out}")
    return 0
