"""What the two OpenAI backends (Chat Completions, Responses) share: the client,
the endpoint's dialect, reasoning models, and turning SDK errors into
:class:`~vlmnav.scoring.backends.base.RequestFailed`."""

from __future__ import annotations

import os
import re
from typing import Any
from urllib.parse import urlparse

from vlmnav.errors import BackendError
from vlmnav.scoring.backends.base import (
    RequestFailed,
    connection_failure,
    server_message,
    status_failure,
)

# o1, o3, o4-mini, gpt-5, gpt-5-mini, ... : models that reason before answering.
_REASONING = re.compile(r"^(o\d+|gpt-5)([-.].*)?$")


def is_reasoning_model(model: str) -> bool:
    """True for OpenAI reasoning models, which accept only the default temperature (1).

    >>> [is_reasoning_model(m) for m in ("o3", "o4-mini", "gpt-5", "gpt-5-mini", "gpt-4.1", "gpt-4o")]
    [True, True, True, True, False, False]
    """
    return bool(_REASONING.match(model))


def effective_base_url(base_url: str | None) -> str:
    """The endpoint the SDK will call: the setting, else ``OPENAI_BASE_URL``, else OpenAI's."""
    return base_url or os.environ.get("OPENAI_BASE_URL") or "https://api.openai.com/v1"


def is_openai_platform(base_url: str) -> bool:
    """True when ``base_url`` is OpenAI's own API (or Azure OpenAI), which speaks the
    current dialect (``developer`` role, ``max_completion_tokens``); vLLM, Ollama,
    llama.cpp's server and most gateways expect ``system`` and ``max_tokens``.

    >>> is_openai_platform("https://api.openai.com/v1"), is_openai_platform("http://localhost:11434/v1")
    (True, False)
    """
    host = (urlparse(base_url).hostname or "").lower()
    return host == "openai.com" or host.endswith((".openai.com", ".openai.azure.com"))


def openai_client(base_url: str | None):
    """An ``AsyncOpenAI`` without SDK retries (the scorer retries, counted and bounded).

    The SDK reads ``OPENAI_API_KEY`` and ``OPENAI_BASE_URL`` itself; ``base_url`` is
    passed only when the settings override it.
    """
    import openai

    kwargs: dict[str, Any] = {"max_retries": 0}
    if base_url:
        kwargs["base_url"] = base_url
    return openai.AsyncOpenAI(**kwargs)


def warm_up(base_url: str | None, api: str) -> None:
    """Build one client and touch its ``api`` resource (``chat`` or ``responses``) now.

    The SDK imports its HTTP stack and resource modules lazily, on the first client
    and the first call: over a second that must not count against the first
    decision's deadline. The client holds no connection and is dropped.
    """
    getattr(openai_client(base_url), api)


def check_credentials() -> None:
    """Fail at construction, not at every decision, when no key is configured."""
    if not os.environ.get("OPENAI_API_KEY"):
        raise BackendError(
            "OPENAI_API_KEY is not set; export it (any non-empty value for a local "
            "OpenAI-compatible server that needs no key)"
        )


def sampling_temperature(model: str, temperature: float | None) -> float | None:
    """The temperature to send: reasoning models reject anything but their default
    of 1, so for them it is left out (``None``) whatever was configured."""
    return None if is_reasoning_model(model) else temperature


def failure_from_openai(exc: Exception, timeout_s: float) -> RequestFailed:
    """Classify an exception raised by the ``openai`` SDK."""
    import openai

    if isinstance(exc, openai.APITimeoutError):
        return RequestFailed(f"timeout after {timeout_s:g} s", retryable=True)
    if isinstance(exc, openai.APIConnectionError):
        return connection_failure(exc)
    if isinstance(exc, openai.APIStatusError):
        return status_failure(exc.status_code, error_message(exc.body, exc), exc.response.headers)
    return RequestFailed(f"{type(exc).__name__}: {exc}", retryable=False)


def error_message(body: object, exc: Exception) -> str:
    """The server's own error message out of an error body, short and redacted."""
    if isinstance(body, dict):
        inner = body.get("error", body)
        if isinstance(inner, dict) and inner.get("message"):
            return server_message(inner["message"])
        if isinstance(inner, str):
            return server_message(inner)
    return server_message(exc)
