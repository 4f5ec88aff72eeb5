"""``vlmnav report DIR``: tables, path figures and an HTML page of a benchmark folder.

Writes ``DIR/report/summary.md``, ``summary.csv``, ``figures/``, a decision viewer and ``index.html``
(opens from the disk, offline) and prints the summary table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vlmnav.bench.report import print_summary, write_report
from vlmnav.cli import plain_help


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report",
        help="summary tables, path figures and an HTML report of a benchmark folder",
        description=plain_help(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("dir", metavar="DIR", type=Path, help="folder written by `vlmnav bench`")
    parser.add_argument("--episode", metavar="ID",
                        help="also draw every decision of this episode (an id or a unique id prefix)")
    parser.add_argument("--no-figures", action="store_true", help="tables only (no path figures)")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    files = write_report(args.dir, episode=args.episode, figures=not args.no_figures)
    print_summary(files.summary)
    for name, why in files.failed_figures:
        print(f"figure {name} not drawn: {why}", file=sys.stderr)
    print(f"report: {files.html} (also {files.markdown.name}, {files.csv.name})", file=sys.stderr)
    return 0
