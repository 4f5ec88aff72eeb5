"""The docstrings' examples are tests too: an example that no longer holds fails here."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import vlmnav

# __main__ runs the CLI when imported
MODULES = sorted(
    m.name for m in pkgutil.walk_packages(vlmnav.__path__, "vlmnav.") if m.name != "vlmnav.__main__"
)


@pytest.mark.parametrize("name", MODULES)
def test_examples_hold(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples in {name} fail"
