"""``vlmnav`` command line: one sub-command per module of :mod:`vlmnav.cli`.

Each sub-command module exposes ``register(subparsers)``, which adds its parser
and sets ``func`` to a callable taking the parsed arguments and returning an
exit code. Errors vlmnav raises on purpose are printed as one line, exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from vlmnav.errors import VlmnavError

# Sub-command modules, in the order ``vlmnav --help`` lists them.
COMMANDS = ["candidates", "score", "sim", "bench", "report", "view", "demo", "train", "ros", "decisions"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vlmnav",
        description="Goal-directed navigation in unknown buildings with a VLM as high-level planner.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"vlmnav.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except VlmnavError as exc:
        print(f"vlmnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError as exc:  # numpy names the size it could not allocate
        print(
            f"vlmnav {args.command}: error: out of memory ({exc or 'MemoryError'}): the map, or the "
            "area planned on, is too large at its resolution",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt as exc:
        if str(exc):  # what was kept, and how to go on
            print(f"vlmnav {args.command}: {exc}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into a pager or `head` that closed early
        sys.stderr.close()
        return 0
    except OSError as exc:  # an output path that is a folder, a file where a folder goes, ...
        where = f" {exc.filename!r}" if exc.filename else ""
        print(f"vlmnav {args.command}: error: cannot use{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
