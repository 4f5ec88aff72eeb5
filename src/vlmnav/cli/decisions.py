"""``vlmnav decisions``: the labelled decision set.

``vlmnav decisions build --out DIR [--seed S] [--per-episode N] [--jobs N]`` builds it
(:mod:`vlmnav.bench.decisions`): snapshots where the structural scorer and greedy frontier
had to decide, in the bundled suites' buildings, each candidate labelled from the truth.

``vlmnav decisions eval --scorer NAME [--set DIR] [--model SPEC] [--samples N] [--format
image|string] [--limit K] [--parallel N] [--out DIR] [--json]`` decides every snapshot of a
set (default: the one shipped with the package) with one scorer and scores the choices
against the labels.

``vlmnav decisions compare A B [--json]`` sets two such runs (their ``--out`` folders) side
by side on the snapshots both decided: top-1 and regret of each, and the difference in mean
regret with its 95 % bootstrap interval over buildings.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vlmnav.bench.decisions import EVAL_SCORERS
from vlmnav.errors import ConfigError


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

    ev = sub.add_parser("eval", help="score a scorer's decisions on the set",
                        description="Decide every snapshot of a decision set with one scorer; top-1, "
                        "regret, log-loss and Brier score of its beliefs against the best candidate.")
    ev.add_argument("--set", type=Path, metavar="DIR", dest="decision_set",
                    help="a folder vlmnav decisions build wrote (default: the set shipped with vlmnav)")
    ev.add_argument("--scorer", required=True, choices=EVAL_SCORERS, help="who decides")
    ev.add_argument("--model", metavar="SPEC", help="the VLM for --scorer vlm: openai:NAME, replay:PATH, ...")
    ev.add_argument("--samples", type=int, metavar="N", help="VLM samples per decision (default 3)")
    ev.add_argument("--format", choices=("image", "string"), help="the map format sent to the VLM")
    ev.add_argument("--limit", type=int, metavar="K", help="the first K snapshots only")
    ev.add_argument("--parallel", type=int, metavar="N",
                    help="snapshots decided at once (default: vlm.max_concurrency // samples for a VLM, else 1)")
    ev.add_argument("--out", type=Path, metavar="DIR", help="results.jsonl (resumable) and summary.json here")
    ev.add_argument("--json", action="store_true", help="print the summary as JSON")
    ev.add_argument("--config", type=Path, metavar="FILE", help="settings file (YAML or TOML)")
    ev.set_defaults(func=run_eval)

    cmp = sub.add_parser("compare", help="two eval runs side by side",
                         description="Two runs of vlmnav decisions eval --out on the snapshots both decided: "
                         "top-1 and regret of each, and B's mean regret minus A's with its 95 % bootstrap "
                         "interval over buildings.")
    cmp.add_argument("a", type=Path, metavar="A", help="a folder vlmnav decisions eval --out wrote")
    cmp.add_argument("b", type=Path, metavar="B", help="another")
    cmp.add_argument("--json", action="store_true", help="print the comparison as JSON")
    cmp.set_defaults(func=run_compare)


def run_eval(args: argparse.Namespace) -> int:
    from vlmnav.bench.decisions import BUNDLED_SET, evaluate_decision_set, load_decision_set
    from vlmnav.bench.runner import progress_on_stderr
    from vlmnav.settings import load_settings

    settings = load_settings(args.config)
    vlm: dict = {"model": args.model} if args.model else {}
    if args.samples is not None:
        if args.samples < 1:
            raise ConfigError(f"--samples must be at least 1, got {args.samples}")
        vlm["samples"] = args.samples
    if args.out is not None and args.scorer == "vlm" and settings.vlm.transcript is None:
        vlm["transcript"] = str(args.out / "transcript.jsonl")
    settings = settings.updated(vlm=vlm, render={"format": args.format} if args.format else {})
    if args.scorer == "vlm" and not settings.vlm.model:
        raise ConfigError("--scorer vlm needs a model: pass --model SPEC (e.g. openai:gpt-4.1-2025-04-14)")
    if args.limit is not None and args.limit < 1:
        raise ConfigError(f"--limit must be at least 1, got {args.limit}")
    if args.parallel is not None and args.parallel < 1:
        raise ConfigError(f"--parallel must be at least 1, got {args.parallel}")
    snapshots = load_decision_set(args.decision_set or BUNDLED_SET)[: args.limit]
    with progress_on_stderr(disable=args.json or not sys.stderr.isatty()) as bar:
        task = bar.add_task(f"{args.scorer} decisions", total=len(snapshots))
        _, summary = evaluate_decision_set(snapshots, args.scorer, settings, args.out,
                                           progress=lambda: bar.advance(task), parallel=args.parallel,
                                           set_folder=None if args.decision_set is None else str(args.decision_set.resolve()))
    summary["scorer"] = args.scorer
    if args.out is not None:
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    cost = "-" if summary["cost_usd"] is None else f"{summary['cost_usd']:.2f}"
    print(f"{args.scorer}: {summary['snapshots']} decisions, top-1 {summary['top1']:.1%}, regret mean "
          f"{summary['mean_regret_m']:.2f} m, median {summary['median_regret_m']:.2f} m, over 5 m "
          f"{summary['over_5m']:.1%}; log-loss {summary['log_loss']:.3f}, Brier {summary['brier']:.3f}; "
          f"{summary['vlm_calls']} VLM calls, cost {cost} USD")
    return 0


def _run_name(folder: Path) -> str:
    from vlmnav.bench.decisions import read_run

    run = read_run(folder)
    if run["scorer"] != "vlm":
        return run["scorer"]
    vlm, render = run["settings"]["vlm"], run["settings"]["render"]
    return f"vlm {vlm['model']}, {render['format']}, n={vlm['samples']}"


def run_compare(args: argparse.Namespace) -> int:
    from vlmnav.bench.decisions import compare_results, read_results

    runs = []
    for folder in (args.a, args.b):
        name = _run_name(folder)
        rows = read_results(folder)
        if not rows:
            raise ConfigError(f"{folder / 'results.jsonl'} holds no decisions yet")
        runs.append((name, rows))
    c = compare_results(runs[0][1], runs[1][1])
    c["a"]["run"], c["b"]["run"] = str(args.a), str(args.b)
    c["a"]["name"], c["b"]["name"] = runs[0][0], runs[1][0]
    if args.json:
        print(json.dumps(c, indent=2))
        return 0
    print(f"{c['snapshots']} snapshots in {c['worlds']} buildings decided by both")
    width = max(len(args.a.name), len(args.b.name), 3)
    for key, folder in (("a", args.a), ("b", args.b)):
        r = c[key]
        print(f"  {key.upper()} {folder.name:<{width}}  top-1 {r['top1']:6.1%}  mean regret {r['mean_regret_m']:5.2f} m  "
              f"over 5 m {r['over_5m']:5.1%}  ({r['name']})")
    lo, hi = c["interval_m"]
    print(f"B's mean regret minus A's: {c['regret_difference_m']:+.2f} m [{lo:+.2f}, {hi:+.2f}] "
          f"(95 % bootstrap over buildings); A better by more than 0.5 m in {c['a_better']}, B in {c['b_better']}")
    return 0


def run_build(args: argparse.Namespace) -> int:
    from vlmnav.bench.decisions import build_decision_set

    s = build_decision_set(args.out, seed=args.seed, per_episode=args.per_episode, jobs=args.jobs)
    print(f"{s['snapshots']} snapshots in {s['worlds']} buildings, {s['mean_candidates']:.1f} candidates "
          f"each on average; straight on is not the best in {s['straight_on_not_best']:.0%}; wrote {args.out}")
    return 0
