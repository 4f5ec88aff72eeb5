"""Content-addressed cache of VLM answers on disk.

The key hashes everything that determines an answer: the backend spec, the
parameters sent, the content hash of the request (developer prompt, user
text, image, schema) and the sample index, so that sample j of a prompt is
reused only for sample j of the same prompt. Files are written to a temporary
name and renamed, so a reader never sees half an entry. Credentials never
enter a key or an entry.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

from vlmnav.scoring.backends.base import VLMResponse


def cache_key(spec: str, parameters: Mapping, prompt_hash: str, sample_index: int) -> str:
    """Hex SHA-256 of the canonical JSON of the inputs.

    >>> k = cache_key("openai:gpt-4.1", {"temperature": 1.0}, "abc", 0)
    >>> len(k), k == cache_key("openai:gpt-4.1", {"temperature": 1.0}, "abc", 1)
    (64, False)
    """
    blob = json.dumps(
        {"spec": spec, "parameters": dict(parameters), "prompt": prompt_hash, "sample": sample_index},
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


class AnswerCache:
    """``directory/ab/abcdef....json`` holds the :class:`VLMResponse` of key ``abcdef...``.

    >>> import tempfile
    >>> cache = AnswerCache(tempfile.mkdtemp())
    >>> key = cache_key("replay:x", {}, "h", 0)
    >>> cache.get(key) is None
    True
    >>> cache.put(key, VLMResponse(text='{"analysis": ""}', input_tokens=10))
    >>> cache.get(key).input_tokens
    10
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)

    def _path(self, key: str) -> Path:
        return self.directory / key[:2] / f"{key}.json"

    def get(self, key: str) -> VLMResponse | None:
        """The cached response, or ``None`` (also for an unreadable entry, which is
        treated as a miss and overwritten later)."""
        try:
            data = json.loads(self._path(key).read_text(encoding="utf-8"))
            return VLMResponse.from_dict(data)
        except (OSError, ValueError, TypeError):
            return None

    def put(self, key: str, response: VLMResponse) -> None:
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        # what a replay knew of its recorded run (cached then, done when) is no part of the answer
        entry = replace(response, cached=False, elapsed_s=None).to_dict()
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(entry, f)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
