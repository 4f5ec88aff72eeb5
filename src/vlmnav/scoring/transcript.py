"""Append-only JSONL transcript of every VLM request and what came back.

One line per attempt: the model, the parameters sent, the prompt and image
hashes, the raw answer text, the parsed beliefs or the reason it failed,
latency and tokens. Each line is written and flushed on its own, so a crash
loses nothing that had finished. Records are built from named fields only
(never from request headers), and any value of a credential environment
variable that still slips into a text (say, an error body echoing it) is
redacted before writing.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, BinaryIO

from vlmnav.errors import BackendError

SECRET_VARIABLES = (
    "OPENAI_API_KEY",
    "ANTHROPIC_API_KEY",
    "ANTHROPIC_AUTH_TOKEN",
    "GEMINI_API_KEY",
    "GOOGLE_API_KEY",
)
_SECRET_FIELDS = {"authorization", "api_key", "api-key", "x-api-key", "headers"}
REDACTED = "[redacted]"


def redact(value: Any, secrets: tuple[str, ...] | None = None) -> Any:
    """``value`` with credential-looking fields dropped and secret strings replaced.

    ``secrets`` defaults to the current values of :data:`SECRET_VARIABLES` (at least
    8 characters long, so that a placeholder like ``x`` does not blank out text).

    >>> redact({"text": "key sk-abcdef123 leaked", "Authorization": "Bearer x"}, ("sk-abcdef123",))
    {'text': 'key [redacted] leaked'}
    """
    if secrets is None:
        secrets = tuple(v for k in SECRET_VARIABLES if len(v := os.environ.get(k, "")) >= 8)
    if isinstance(value, str):
        for s in secrets:
            value = value.replace(s, REDACTED)
        return value
    if isinstance(value, Mapping):
        return {
            k: redact(v, secrets) for k, v in value.items() if str(k).lower() not in _SECRET_FIELDS
        }
    if isinstance(value, list | tuple):
        return [redact(v, secrets) for v in value]
    return value


def utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


class Transcript:
    """A JSONL file that records are appended to, one flushed line each.

    Safe to share between threads (a lock orders the lines).

    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "t.jsonl"
    >>> t = Transcript(path)
    >>> t.append({"event": "answer", "text": "{}"})
    >>> [r["event"] for r in read_transcript(path)]
    ['answer']
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()

    def append(self, record: Mapping[str, Any]) -> None:
        line = json.dumps({"ts": utc_now(), **redact(dict(record))}, default=str, ensure_ascii=False)
        with self._lock, self.path.open("a+b") as f:
            # after a crash that cut the last line short, start a line of our own: merged
            # into the cut one, this record would be lost with it
            if _ends_mid_line(f):
                line = "\n" + line
            f.write((line + "\n").encode("utf-8"))
            f.flush()


def _ends_mid_line(f: BinaryIO) -> bool:
    """True when the file ``f`` (opened for reading too) is not empty and its last byte
    is no newline."""
    end = f.seek(0, os.SEEK_END)
    if end == 0:
        return False
    f.seek(end - 1)
    return f.read(1) != b"\n"


def read_transcript(path: str | Path) -> list[dict]:
    """All records of a transcript, in order.

    A record cut short by a crash is skipped: the last line whatever it holds, and
    elsewhere an unreadable line that starts like a record (``{``), since the recording
    may have resumed after the crash. Any other unreadable line is an error (the file
    is not a transcript).
    """
    path = Path(path)
    if not path.is_file():
        raise BackendError(f"transcript not found: {path}")
    # split on newlines only: str.splitlines() would also split at U+2028, U+2029 and
    # U+0085, which json.dumps(ensure_ascii=False) leaves in a model's text as they are
    lines = path.read_bytes().split(b"\n")
    while lines and not lines[-1].strip():
        lines.pop()
    records = []
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            # a crash can also cut a line inside the UTF-8 of a character
            record = json.loads(line.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            if n == len(lines) or line.startswith(b"{"):
                continue
            raise BackendError(f"{path}:{n}: not a JSON transcript line") from None
        if not isinstance(record, dict):
            raise BackendError(f"{path}:{n}: transcript lines must be JSON objects")
        records.append(record)
    return records
