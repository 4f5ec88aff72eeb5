"""The benchmark runner: results store, parallel runs, resume after a kill, errors, Ray."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vlmnav.bench.runner import RESULTS_FILE, finished_rows, pending_specs, run_specs
from vlmnav.bench.store import ResultsError, ResultsWriter, latest_rows, read_rows, truncate_torn_tail
from vlmnav.bench.suite import expand_suite, parse_suite

# ---------------------------------------------------------------- results store


def test_rows_round_trip_as_strict_json(tmp_path: Path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path) as out:
        out.append({"id": "a", "x": 1.5, "bad": float("nan"), "inf": [float("inf")]})
        out.append({"id": "b", "x": 2})
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert [json.loads(line) for line in text.splitlines()] == [
        {"id": "a", "x": 1.5, "bad": None, "inf": [None]},
        {"id": "b", "x": 2},
    ]
    assert read_rows(path) == [json.loads(line) for line in text.splitlines()]


def test_torn_last_line_is_ignored_then_cut_before_appending(tmp_path: Path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path) as out:
        out.append({"id": "a"})
    whole = path.read_bytes()
    path.write_bytes(whole + b'{"id": "b", "succ')  # killed mid-write
    assert [r["id"] for r in read_rows(path)] == ["a"]
    with ResultsWriter(path) as out:  # a resumed run
        out.append({"id": "c"})
    assert path.read_bytes() == whole + b'{"id":"c"}\n'
    assert truncate_torn_tail(path) == 0


def test_corrupt_middle_line_is_an_error(tmp_path: Path):
    path = tmp_path / "r.jsonl"
    path.write_bytes(b'{"id": "a"}\nnot json\n{"id": "c"}\n')
    with pytest.raises(ResultsError, match="line 2 is not a JSON object"):
        read_rows(path)
    with pytest.raises(ResultsError, match="line 2"):
        with ResultsWriter(path):
            pass
    assert path.read_bytes() == b'{"id": "a"}\nnot json\n{"id": "c"}\n'  # left as it was


def test_one_writer_at_a_time(tmp_path: Path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path):
        with pytest.raises(ResultsError, match="another run is writing"):
            with ResultsWriter(path):
                pass
    with ResultsWriter(path) as out:  # released on exit
        out.append({"id": "a"})


def test_latest_row_of_each_id_wins():
    rows = [{"id": "a", "v": 1}, {"id": "b", "v": 2}, {"id": "a", "v": 3}]
    assert latest_rows(rows) == {"a": {"id": "a", "v": 3}, "b": {"id": "b", "v": 2}}
