"""``vlmnav bench SUITE --out DIR``: run a benchmark suite, resumably.

SUITE is a built-in suite (``paper``, ``willow-routes``, ``dev-maps``,
``procedural``) or a suite YAML file. Results go to ``DIR/results.jsonl``; run the
same command again to finish an interrupted run, then ``vlmnav report DIR``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vlmnav.bench.runner import RunSummary, run_specs
from vlmnav.bench.suite import EpisodeSpec, Suite, builtin_suites, expand_suite, load_suite
from vlmnav.cli import plain_help
from vlmnav.settings import load_settings


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "bench",
        help="run a benchmark suite (resumable) into a results folder",
        description=plain_help(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("suite", metavar="SUITE", help=f"suite file or built-in suite: {', '.join(builtin_suites())}")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="results folder")
    add_run_arguments(parser)
    parser.add_argument("--planners", nargs="+", metavar="LABEL", help="run only these planners of the suite")
    parser.add_argument("--trials", type=int, metavar="N", help="trials per pair instead of the suite's")
    parser.set_defaults(func=main)


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """--jobs, --executor, --address, --model, --quiet (shared with ``vlmnav demo``)."""
    parser.add_argument("--jobs", type=int, metavar="N", help="parallel episodes (default: the cores)")
    parser.add_argument("--executor", choices=("process", "ray"), default="process",
                        help="local process pool (default) or Ray tasks (pip install 'vlmnav[ray]')")
    parser.add_argument("--address", metavar="ADDR", help="Ray cluster address (with --executor ray)")
    parser.add_argument("--model", metavar="SPEC",
                        help="VLM for the 'default' and 'vlm' planners, e.g. openai:gpt-4.1-2025-04-14")
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="settings file (YAML or TOML) applied over the suite's settings")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--retry-errors", action="store_true", help="run again the episodes that raised")


def check_vlm_planners(specs) -> None:
    """Build each VLM planner of ``specs`` once, so that what stops every one of its
    episodes (no API key, an SDK extra not installed) stops the run before it starts.

    Raises
    ------
    BackendError, ConfigError
        As :func:`vlmnav.sim.planners.make_sim_planner`.
    """
    from vlmnav.sim.planners import make_sim_planner

    built = set()
    for spec in specs:
        settings = spec.settings_model()
        if spec.planner_name != "vlm" or settings.vlm.model in built:
            continue
        make_sim_planner("vlm", settings)
        built.add(settings.vlm.model)


def settings_overrides(config: Path | None, model: str | None) -> dict:
    """The fields a --config file sets (only those: the suite keeps the rest), then --model."""
    overrides = load_settings(config).model_dump(mode="json", exclude_unset=True) if config else {}
    if model:
        overrides.setdefault("vlm", {})["model"] = model
    return overrides


def print_run_summary(summary: RunSummary, stream=sys.stderr) -> None:
    print(
        f"{summary.ran} episodes run ({summary.succeeded} reached the goal, {summary.errors} errors), "
        f"{summary.skipped} already done, {summary.wall_time_s:.1f} s; results in "
        f"{summary.out_dir / 'results.jsonl'}",
        file=stream,
    )
    for reason in summary.error_reasons[:10]:
        print(f"  error {reason}", file=stream)
    if len(summary.error_reasons) > 10:
        print(f"  ... and {len(summary.error_reasons) - 10} more errors", file=stream)


def expand_with_progress(suite: Suite, progress: bool, **kwargs) -> list[EpisodeSpec]:
    """:func:`~vlmnav.bench.suite.expand_suite`, with a bar of the worlds whose pairs are
    checked and sampled (seconds each for big buildings, before the first episode)."""
    if not progress:
        return expand_suite(suite, **kwargs)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn("[bold]pairs"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"))
    # on stderr, as the episodes' bar: stdout keeps only the results
    with Progress(*columns, TimeElapsedColumn(), transient=True, console=Console(stderr=True)) as bar:
        task = bar.add_task("", total=len(suite.worlds))

        def on_world(index: int, world) -> None:
            bar.update(task, completed=index, description=world.label)

        return expand_suite(suite, on_world=on_world, **kwargs)


def main(args: argparse.Namespace) -> int:
    suite = load_suite(args.suite)
    overrides = settings_overrides(args.config, args.model)
    specs = expand_with_progress(
        suite, not args.quiet, overrides=overrides, planners=args.planners, trials=args.trials
    )
    check_vlm_planners(specs)
    summary = run_specs(
        specs,
        args.out,
        jobs=args.jobs,
        executor=args.executor,
        address=args.address,
        retry_errors=args.retry_errors,
        progress=not args.quiet,
    )
    print_run_summary(summary)
    return 0
