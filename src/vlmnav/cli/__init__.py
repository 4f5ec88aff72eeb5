"""The ``vlmnav`` command line: one module per subcommand (see :mod:`vlmnav.cli.main`)."""

import re


def plain_help(doc: str | None) -> str:
    """A module docstring as ``--help`` shows it: reST literals and roles as plain text.

    >>> plain_help("Run ``vlmnav bench`` (:func:`~vlmnav.bench.runner.run_specs`).")
    'Run vlmnav bench (run_specs).'
    """
    text = re.sub(r"``([^`]*)``", r"\1", doc or "")
    return re.sub(r":[a-z]+:`~?(?:[\w.]*\.)?([^`]+)`", r"\1", text)
