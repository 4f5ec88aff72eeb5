"""The results file of a benchmark: JSON Lines, one row per episode, crash-safe.

Each row is written with one ``write`` of one complete line, then flushed to the
disk (``fsync``) before the next episode is counted as done. A kill can therefore
only leave a partial *last* line; :func:`read_rows` ignores it and
:func:`truncate_torn_tail` cuts it off before a resumed run appends, so earlier
rows are never touched. A run holds an exclusive lock on the file, so two benches
cannot interleave their rows in one folder.

>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "results.jsonl"
>>> with ResultsWriter(path) as out:
...     out.append({"id": "a", "path_length_m": 3.5})
...     out.append({"id": "b", "path_length_m": float("nan")})
>>> with open(path, "ab") as f:                     # a kill in the middle of a row
...     _ = f.write(b'{"id": "c", "pa')
>>> [r["id"] for r in read_rows(path)], read_rows(path)[1]["path_length_m"]
(['a', 'b'], None)
>>> truncate_torn_tail(path)
15
"""

from __future__ import annotations

import fcntl
import json
import math
import os
from pathlib import Path
from typing import Any

from vlmnav.errors import VlmnavError


class ResultsError(VlmnavError):
    """A results file is corrupt, another run is writing to it, or it holds other episodes."""


def finite_json(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by ``None`` (strict JSON has neither).

    >>> finite_json({"a": [1.0, float("inf")], "b": float("nan")})
    {'a': [1.0, None], 'b': None}
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v) for v in value]
    return value


def dumps_line(row: dict[str, Any]) -> bytes:
    """One row as a strict-JSON line ending in a newline."""
    return (json.dumps(finite_json(row), allow_nan=False, separators=(",", ":")) + "\n").encode()


def _valid_prefix(data: bytes, path: Path) -> tuple[list[dict[str, Any]], int]:
    """Rows of the newline-terminated lines and the byte length they span.

    A row is written as one line whose newline is its last byte, so a kill leaves at
    most an unterminated tail, which is skipped; a terminated line that does not
    parse is corruption no kill can cause, and an error.
    """
    rows: list[dict[str, Any]] = []
    end = 0
    for number, line in enumerate(data.split(b"\n")[:-1], start=1):
        try:
            row = json.loads(line)
            if not isinstance(row, dict):
                raise ValueError("not an object")
        except ValueError as exc:
            raise ResultsError(f"{path}: line {number} is not a JSON object ({exc}); the file is corrupt") from None
        rows.append(row)
        end += len(line) + 1
    return rows, end


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Every complete row of a results file, in file order (missing file: none).

    A partial last line, as a kill mid-write leaves, is ignored.
    """
    path = Path(path)
    if not path.exists():
        return []
    return _valid_prefix(path.read_bytes(), path)[0]


def truncate_torn_tail(path: str | Path) -> int:
    """Cut a partial last line off a results file; the number of bytes removed."""
    path = Path(path)
    if not path.exists():
        return 0
    data = path.read_bytes()
    _, end = _valid_prefix(data, path)
    if end < len(data):
        with open(path, "r+b") as f:
            f.truncate(end)
            f.flush()
            os.fsync(f.fileno())
    return len(data) - end


def latest_rows(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The last row of each episode id (a retried episode appends a newer row)."""
    return {row["id"]: row for row in rows if "id" in row}


class ResultsWriter:
    """Appends rows to a results file under an exclusive lock; use as a context manager.

    Entering cuts a torn last line (:func:`truncate_torn_tail`) once the lock is held.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._fd: int | None = None

    def __enter__(self) -> ResultsWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ResultsError(f"another run is writing to {self.path}; wait for it or use another --out") from None
        self._fd = fd
        truncate_torn_tail(self.path)
        return self

    def append(self, row: dict[str, Any]) -> None:
        """Write one row as one line and wait until it is on the disk."""
        if self._fd is None:
            raise ResultsError("ResultsWriter.append outside its 'with' block")
        data = memoryview(dumps_line(row))
        while data:
            written = os.write(self._fd, data)
            data = data[written:]
        os.fsync(self._fd)

    def __exit__(self, *exc_info) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing releases the lock
            self._fd = None

