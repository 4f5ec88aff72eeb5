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
from typing import Any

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
        with self._lock, self.path.open("a", encoding="utf-8") as f:
            f.write(line + "\n")
            f.flush()


def read_transcript(path: str | Path) -> list[dict]:
    """All records of a transcript, in order.

    A last line cut short by a crash is skipped; an unreadable line elsewhere is an
    error (the file is not a transcript).
    """
    path = Path(path)
    if not path.is_file():
        raise BackendError(f"transcript not found: {path}")
    lines = path.read_text(encoding="utf-8").splitlines()
    records = []
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            if n == len(lines):
                break
            raise BackendError(f"{path}:{n}: not a JSON transcript line") from None
        if not isinstance(record, dict):
            raise BackendError(f"{path}:{n}: transcript lines must be JSON objects")
        records.append(record)
    return records
