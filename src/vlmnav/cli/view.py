"""``vlmnav view DIR``: step through decisions on one self-contained HTML page.

``DIR`` is a decision-eval folder (``vlmnav decisions eval --out DIR``) or a benchmark
folder (``vlmnav bench --out DIR``; ``--episode ID`` picks the episode, default the first
that made high-level decisions, replayed from its seed). Writes ``DIR/viewer.html``
(or ``--out FILE``), which opens from the disk with no server: a slider and the arrow
keys move between decisions; each shows the annotated map, the candidates' beliefs and
MAD as bars, the model's justifications and the regret of each candidate, and, for an
episode, the path driven so far coloured by speed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vlmnav.bench.viewer import DEFAULT_LIMIT, ORDERS
from vlmnav.cli import plain_help
from vlmnav.errors import ConfigError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "view",
        help="an HTML page to step through the decisions of an eval or an episode",
        description=plain_help(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("dir", metavar="DIR", type=Path, help="a decision-eval folder or a benchmark folder")
    parser.add_argument("--episode", metavar="ID", help="benchmark folder: the episode (an id or a unique id prefix)")
    parser.add_argument("--limit", type=int, default=DEFAULT_LIMIT, metavar="K",
                        help=f"decision-eval folder: at most K decisions (default {DEFAULT_LIMIT}; 0: all)")
    parser.add_argument("--order", choices=ORDERS, default="run",
                        help="decision-eval folder: the set's order, or the worst choices first (default run)")
    parser.add_argument("--out", type=Path, metavar="FILE", help="the page to write (default DIR/viewer.html)")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from vlmnav.bench.viewer import write_viewer

    if args.limit < 0:
        raise ConfigError(f"--limit must be 0 (all) or more, got {args.limit}")
    page = write_viewer(args.dir, args.out, episode=args.episode, limit=args.limit or None, order=args.order)
    print(f"viewer: {page} ({page.stat().st_size / 1e6:.1f} MB; opens from the disk)", file=sys.stderr)
    return 0
