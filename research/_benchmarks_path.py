"""Puts ``benchmarks/`` on the import path.

The research scripts reuse the evaluation suite of ``benchmarks/eval_offline.py``
(its pairs, budgets and reported groups); import this module before ``eval_offline``.
"""

import sys
from pathlib import Path

BENCHMARKS = str(Path(__file__).resolve().parents[1] / "benchmarks")
if BENCHMARKS not in sys.path:
    sys.path.insert(1, BENCHMARKS)
