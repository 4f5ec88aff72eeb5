"""``vlmnav demo``: the paper's experiment in one command.

Runs the built-in ``paper`` suite (Willow Garage office, route (30, 10) -> (36, 42),
15 trials of DYNUS alone and 15 with the high-level planner), prints the table
beside the paper's Table I, and writes the HTML report. The high-level planner is
the VLM when a model is given (``--model`` or ``vlm.model`` in ``--config``), else
the offline structural scorer: no API key, no network. Re-running reuses the
finished episodes in ``--out`` (default ``./vlmnav-demo``, and ``./vlmnav-demo-MODEL``
with a VLM: a folder holds one configuration's episodes).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from vlmnav.bench.report import paper_reference_markdown, print_summary, write_report
from vlmnav.bench.runner import run_specs
from vlmnav.bench.suite import load_suite
from vlmnav.cli import plain_help
from vlmnav.cli.bench import (
    add_run_arguments,
    check_vlm_planners,
    expand_with_progress,
    print_run_summary,
    settings_overrides,
)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="run the paper's experiment (DYNUS vs DYNUS + high-level planner) and report it",
        description=plain_help(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="results folder (default: ./vlmnav-demo, or ./vlmnav-demo-MODEL with a VLM)")
    parser.add_argument("--trials", type=int, metavar="N",
                        help="trials per planner instead of the paper's 15 (a quicker look)")
    add_run_arguments(parser)
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    suite = load_suite("paper")
    overrides = settings_overrides(args.config, args.model)
    specs = expand_with_progress(suite, not args.quiet, overrides=overrides, trials=args.trials)
    high_level = next(s for s in specs if s.planner == "default")
    model = high_level.settings["vlm"]["model"] if high_level.planner_name == "vlm" else None
    if model is not None:
        print(f"high-level planner: the VLM {model}", file=sys.stderr)
    else:
        print("high-level planner: the offline structural scorer (no VLM model configured; "
              "pass --model PROVIDER:NAME to use one)", file=sys.stderr)
    check_vlm_planners(specs)
    out = args.out or default_out(model)
    summary = run_specs(specs, out, jobs=args.jobs, executor=args.executor, address=args.address,
                        retry_errors=args.retry_errors, progress=not args.quiet)
    print_run_summary(summary)
    files = write_report(out)
    print_summary(files.summary)
    print(paper_reference_markdown())
    print(f"HTML report: {files.html.resolve()}", file=sys.stderr)
    return 0


def default_out(model: str | None) -> Path:
    """The demo's folder: ``vlmnav-demo``, or ``vlmnav-demo-MODEL`` for a VLM (the offline
    run and each model's keep their own episodes, which one folder must not mix).

    >>> str(default_out(None)), str(default_out("openai:gpt-4.1-2025-04-14"))
    ('vlmnav-demo', 'vlmnav-demo-openai-gpt-4.1-2025-04-14')
    """
    if model is None:
        return Path("vlmnav-demo")
    return Path("vlmnav-demo-" + re.sub(r"[^A-Za-z0-9_.-]+", "-", model).strip("-"))
