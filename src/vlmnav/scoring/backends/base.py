"""The one interface every VLM backend implements, and the data crossing it.

A backend turns a :class:`VLMRequest` (developer prompt, user text, optional
PNG, answer schema, sampling parameters) into one provider call and returns a
:class:`VLMResponse`. It never retries and never sleeps: the scorer does that,
so that every attempt is counted, logged and bounded by the decision deadline.
Whatever goes wrong with a call is raised as :class:`RequestFailed`, which says
whether trying again can help, how long the server asked us to wait and what
the provider billed for the call anyway (a refusal). Its reason never holds a
credential: :func:`server_message` redacts what a server echoes before it cuts.

One SDK client serves one decision: :meth:`Backend.client` opens it (an async
context manager) and every sample of that decision shares it. SDK clients are
bound to the event loop that created them, and building one costs tens of
milliseconds, so neither one client per request nor one per process fits.
"""

from __future__ import annotations

import base64
import hashlib
import math
import time
from contextlib import AbstractAsyncContextManager
from dataclasses import asdict, dataclass
from datetime import UTC
from typing import Any, Protocol, runtime_checkable
from urllib.parse import urlsplit, urlunsplit

from vlmnav.scoring.transcript import redact

#: How many characters of a server's error message a failure keeps.
MESSAGE_CHARS = 300


@dataclass(frozen=True)
class VLMRequest:
    """One sample's request, independent of the provider.

    ``temperature`` is ``None`` when the model must use its default (reasoning
    models accept only 1). ``prompt_hash`` identifies the prompt's content and
    ``sample_index`` the sample, which together key the cache and the replay.
    """

    model: str
    developer: str
    user_text: str
    image_png: bytes | None
    schema: dict
    schema_name: str
    temperature: float | None
    max_output_tokens: int
    timeout_s: float
    prompt_hash: str
    sample_index: int = 0

    @property
    def image_sha256(self) -> str | None:
        return hashlib.sha256(self.image_png).hexdigest() if self.image_png is not None else None

    def image_data_url(self) -> str:
        """The PNG as a ``data:image/png;base64,...`` URL (OpenAI's image input form).

        >>> VLMRequest("m", "", "", b"abc", {}, "s", None, 64, 1.0, "h").image_data_url()
        'data:image/png;base64,YWJj'
        """
        if self.image_png is None:
            raise ValueError("this request carries no image")
        return "data:image/png;base64," + base64.b64encode(self.image_png).decode("ascii")


@dataclass(frozen=True)
class VLMResponse:
    """What one call returned: the raw text and its accounting.

    ``model`` is the model name the server reported (it may be a dated snapshot
    of the requested name), ``request_id`` the provider's id of the call.

    Only a replay sets the last two, from the transcript: ``cached`` when the
    recorded answer came from the answer cache (it cost nothing, then and now),
    ``elapsed_s`` when the recorded sample was done, in seconds from the start of
    its decision (retries, waits and the deadline included).
    """

    text: str
    input_tokens: int = 0
    output_tokens: int = 0
    latency_s: float = 0.0
    model: str = ""
    request_id: str | None = None
    finish_reason: str | None = None
    cached: bool = False
    elapsed_s: float | None = None

    def __post_init__(self) -> None:
        # a server's usage fields are not to be trusted: a string or a negative count
        # would make the decision's accounting raise, or its cost negative
        for name in ("input_tokens", "output_tokens"):
            object.__setattr__(self, name, _token_count(getattr(self, name)))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def billed(cls, reply: Any, input_tokens, output_tokens, started: float, model: str, finish_reason) -> VLMResponse:
        """The accounting of an SDK's ``reply``, its text still empty: what the call was
        billed, whether or not an answer came with it (a refusal is billed too).
        ``started`` is the ``time.perf_counter()`` of the call; ``model`` the name asked
        for, kept when the reply names none."""
        return cls(
            text="",
            input_tokens=input_tokens or 0,
            output_tokens=output_tokens or 0,
            latency_s=time.perf_counter() - started,
            model=getattr(reply, "model", None) or model,
            request_id=getattr(reply, "_request_id", None) or getattr(reply, "id", None),
            finish_reason=finish_reason,
        )

    @classmethod
    def from_dict(cls, d: dict) -> VLMResponse:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


def _token_count(value: Any) -> int:
    """A token count as reported, or 0 when it is none (missing, negative, not a number).

    >>> [_token_count(v) for v in (12, "34", 5.0, -3, "abc", None, True, float("nan"))]
    [12, 34, 5, 0, 0, 0, 0, 0]
    """
    if isinstance(value, bool):
        return 0
    try:
        count = float(value)
    except (TypeError, ValueError):
        return 0
    return int(count) if math.isfinite(count) and count >= 0 else 0


class RequestFailed(Exception):
    """A call produced no answer text.

    ``retryable`` is true for rate limits, server errors, timeouts and lost
    connections; ``retry_after_s`` is the wait the server asked for, if any.
    ``response`` is what came back with the failure when the provider billed it
    (a refusal: no answer text, but tokens), or in a replay the recorded accounting
    of a failed sample. The reason is redacted of credentials (an exception's text
    may quote a server that echoes them).
    """

    def __init__(
        self,
        reason: str,
        *,
        retryable: bool,
        retry_after_s: float | None = None,
        response: VLMResponse | None = None,
    ):
        reason = redact(reason)
        super().__init__(reason)
        self.reason = reason
        self.retryable = retryable
        self.retry_after_s = retry_after_s
        self.response = response


@runtime_checkable
class Backend(Protocol):
    """A provider: ``spec`` is the model spec that selected it (``openai:gpt-4.1``),
    ``model`` the provider's model name."""

    spec: str
    model: str

    def client(self) -> AbstractAsyncContextManager[Any]:
        """An SDK client for the samples of one decision."""
        ...

    async def complete(self, client: Any, request: VLMRequest) -> VLMResponse:
        """Send one request, raise :class:`RequestFailed` if no answer text came back."""
        ...

    def parameters(self, request: VLMRequest) -> dict:
        """The sampling parameters actually sent, for the transcript and the cache key."""
        ...

    def fingerprint(self) -> dict:
        """What else decides the answer, for the cache key: the endpoint (through
        :func:`public_url`, so without credentials) and how requests are shaped (the
        developer prompt's role, the image detail), where the backend has them."""
        ...


def server_message(text: object, secrets: tuple[str, ...] | None = None) -> str:
    """A server's error message as a failure quotes it: credentials redacted, then cut
    to :data:`MESSAGE_CHARS`. In this order: a key cut in two is no longer recognised,
    and its first part would be kept. ``secrets`` as for
    :func:`~vlmnav.scoring.transcript.redact` (default: the credential variables).

    >>> server_message("x" * 290 + " got sk-0123456789abcdef", ("sk-0123456789abcdef",))[-20:]
    'xxxxxxxxxx got [reda'
    """
    return redact(str(text), secrets)[:MESSAGE_CHARS]


def public_url(url: str | None) -> str | None:
    """``url`` without the parts that may hold credentials: user info, query, fragment.

    >>> public_url("https://user:secret@gw.example:8443/v1?api-key=sk-x#top")
    'https://gw.example:8443/v1'
    """
    if url is None:
        return None
    parts = urlsplit(url)
    host = parts.netloc.rpartition("@")[2]
    return urlunsplit((parts.scheme, host, parts.path, "", ""))


def connection_failure(exc: Exception) -> RequestFailed:
    """A connection error of an SDK (``openai``, ``anthropic``: the request it failed on is
    ``exc.request``), naming the server it tried (without credentials) and the cause."""
    cause = exc.__cause__ or exc.__context__
    detail = f"{type(cause).__name__}: {cause}" if cause else str(exc)
    request = getattr(exc, "request", None)
    url = public_url(str(request.url)) if getattr(request, "url", None) is not None else None
    where = f" to {url}" if url else ""
    return RequestFailed(f"connection error{where} ({server_message(detail)})", retryable=True)


def retry_after_seconds(headers: Any) -> float | None:
    """The wait a response's headers ask for, in seconds, or ``None``.

    Honours ``retry-after-ms`` (OpenAI's, more precise) before ``retry-after``,
    which is either seconds or an HTTP date.

    >>> retry_after_seconds({"retry-after": "2"})
    2.0
    >>> retry_after_seconds({"retry-after-ms": "250", "retry-after": "1"})
    0.25
    >>> retry_after_seconds({}) is None
    True
    """
    if headers is None:
        return None
    get = headers.get
    ms = get("retry-after-ms")
    if ms is not None:
        try:
            value = float(ms) / 1000.0
            if math.isfinite(value) and value >= 0:
                return value
        except ValueError:
            pass
    raw = get("retry-after")
    if raw is None:
        return None
    try:
        value = float(raw)
        return value if math.isfinite(value) and value >= 0 else None
    except ValueError:
        pass
    from datetime import datetime
    from email.utils import parsedate_to_datetime

    try:
        when = parsedate_to_datetime(raw)
    except (TypeError, ValueError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return max((when - datetime.now(UTC)).total_seconds(), 0.0)


def status_failure(status: int, message: str, headers: Any = None) -> RequestFailed:
    """The :class:`RequestFailed` for an HTTP error status: 408, 409, 429 and 5xx are
    worth retrying, other 4xx (bad request, auth, not found) are not.

    >>> f = status_failure(429, "slow down", {"retry-after": "3"})
    >>> f.retryable, f.retry_after_s, f.reason
    (True, 3.0, 'HTTP 429: slow down')
    >>> status_failure(400, "bad schema").retryable
    False
    """
    retryable = status in (408, 409, 429) or status >= 500
    return RequestFailed(
        f"HTTP {status}: {message}",
        retryable=retryable,
        retry_after_s=retry_after_seconds(headers) if retryable else None,
    )
