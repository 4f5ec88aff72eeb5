"""Google Gemini through the ``google-genai`` SDK (optional extra ``gemini``).

The map goes as an inline PNG part, the answer schema as
``response_json_schema`` with ``response_mime_type`` ``application/json``. The
SDK is imported only when a client is opened, so the request can be built (and
tested) without it.
"""

from __future__ import annotations

import os
import time
from contextlib import asynccontextmanager

from vlmnav.errors import BackendError, missing_extra
from vlmnav.scoring.backends.base import (
    RequestFailed,
    VLMRequest,
    VLMResponse,
    public_url,
    server_message,
    status_failure,
)

_CREDENTIAL_VARIABLES = ("GEMINI_API_KEY", "GOOGLE_API_KEY", "GOOGLE_GENAI_USE_VERTEXAI")


def _sdk():
    try:
        from google import genai
    except ImportError:
        raise missing_extra("google-genai", "gemini") from None
    return genai


class GeminiBackend:
    """``gemini:NAME``: one ``generate_content`` call per sample.

    ``require_sdk=False`` builds a backend whose requests can be inspected without the
    SDK installed (opening a client still needs it).
    """

    def __init__(self, model: str, base_url: str | None = None, require_sdk: bool = True) -> None:
        if require_sdk:
            _sdk()
            if not any(os.environ.get(v) for v in _CREDENTIAL_VARIABLES):
                raise BackendError(f"no Gemini credentials: set one of {', '.join(_CREDENTIAL_VARIABLES)}")
        self.model = model
        self.spec = f"gemini:{model}"
        self.base_url = base_url

    @asynccontextmanager
    async def client(self):
        genai = _sdk()
        # Retries are the scorer's; the SDK's own retry options are left unset (none).
        http_options = {"base_url": self.base_url} if self.base_url else None
        sdk_client = genai.Client(http_options=http_options)
        try:
            yield sdk_client.aio
        finally:
            close = getattr(sdk_client.aio, "aclose", None)
            if close is not None:
                await close()

    def fingerprint(self) -> dict:
        # None: the SDK's own endpoint (Gemini API or Vertex AI, as its variables say)
        return {"endpoint": public_url(self.base_url)}

    def parameters(self, request: VLMRequest) -> dict:
        params: dict = {"max_output_tokens": request.max_output_tokens}
        if request.temperature is not None:
            params["temperature"] = request.temperature
        return params

    def body(self, request: VLMRequest) -> dict:
        """The keyword arguments of ``aio.models.generate_content``, as plain dicts
        (the SDK converts them to its pydantic types)."""
        parts: list[dict] = []
        if request.image_png is not None:
            parts.append({"inline_data": {"mime_type": "image/png", "data": request.image_png}})
        parts.append({"text": request.user_text})
        return {
            "model": self.model,
            "contents": [{"role": "user", "parts": parts}],
            "config": {
                "system_instruction": request.developer,
                "response_mime_type": "application/json",
                "response_json_schema": request.schema,
                # the SDK's timeout is in milliseconds
                "http_options": {"timeout": int(request.timeout_s * 1000)},
                **self.parameters(request),
            },
        }

    async def complete(self, client, request: VLMRequest) -> VLMResponse:
        t0 = time.perf_counter()
        try:
            resp = await client.models.generate_content(**self.body(request))
        except Exception as exc:  # every SDK failure becomes a counted RequestFailed
            raise _failure(exc, request.timeout_s) from exc
        latency = time.perf_counter() - t0
        usage = getattr(resp, "usage_metadata", None)
        output = 0
        if usage is not None:
            # thinking tokens are billed as output
            output = (usage.candidates_token_count or 0) + (getattr(usage, "thoughts_token_count", 0) or 0)
        return VLMResponse(
            text=resp.text or "",
            input_tokens=(usage.prompt_token_count or 0) if usage else 0,
            output_tokens=output,
            latency_s=latency,
            model=getattr(resp, "model_version", None) or self.model,
            request_id=getattr(resp, "response_id", None),
        )


def _failure(exc: Exception, timeout_s: float) -> RequestFailed:
    code = getattr(exc, "code", None)
    if isinstance(code, int) and 400 <= code < 600:
        response = getattr(exc, "response", None)
        headers = getattr(response, "headers", None)
        return status_failure(code, server_message(getattr(exc, "message", None) or exc), headers)
    name = type(exc).__name__.lower()
    if "timeout" in name:
        return RequestFailed(f"timeout after {timeout_s:g} s", retryable=True)
    if "connect" in name or isinstance(exc, OSError):
        return RequestFailed(f"connection error ({type(exc).__name__}: {exc})", retryable=True)
    return RequestFailed(f"{type(exc).__name__}: {exc}", retryable=False)
