"""``vlmnav demo``: the paper's experiment in one command.

Runs the built-in ``paper`` suite (Willow Garage office, route (30, 10) -> (36, 42),
15 trials of DYNUS alone and 15 with the high-level planner), prints the table
beside the paper's Table I, and writes the HTML report. The high-level planner is
the VLM when a model is given (``--model`` or ``vlm.model`` in ``--config``), else
the offline structural scorer: no API key, no network. Re-running reuses the
finished episodes in ``--out``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vlmnav.bench.report import paper_reference_markdown, print_summary, write_report
from vlmnav.bench.runner import run_specs
from vlmnav.bench.suite import expand_suite, load_suite
from vlmnav.cli.bench import add_run_arguments, print_run_summary, settings_overrides


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="run the paper's experiment (DYNUS vs DYNUS + high-level planner) and report it",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--out", type=Path, default=Path("vlmnav-demo"), metavar="DIR",
                        help="results folder (default: ./vlmnav-demo)")
    parser.add_argument("--trials", type=int, metavar="N",
                        help="trials per planner instead of the paper's 15 (a quicker look)")
    add_run_arguments(parser)
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    suite = load_suite("paper")
    specs = expand_suite(suite, overrides=settings_overrides(args.config, args.model), trials=args.trials)
    high_level = next(s for s in specs if s.planner == "default")
    if high_level.planner_name == "vlm":
        print(f"high-level planner: the VLM {high_level.settings['vlm']['model']}", file=sys.stderr)
    else:
        print("high-level planner: the offline structural scorer (no VLM model configured; "
              "pass --model PROVIDER:NAME to use one)", file=sys.stderr)
    summary = run_specs(specs, args.out, jobs=args.jobs, executor=args.executor, address=args.address,
                        progress=not args.quiet)
    print_run_summary(summary)
    files = write_report(args.out)
    print_summary(files.summary)
    print(paper_reference_markdown())
    print(f"HTML report: {files.html.resolve()}", file=sys.stderr)
    return 0
