"""Anthropic's Messages API through the ``anthropic`` SDK (optional extra ``anthropic``).

The map goes as a base64 image block, the answer schema as the native
structured output ``output_config.format`` (type ``json_schema``), after the
SDK's own ``transform_schema`` has moved the constraints the API does not
enforce (numeric bounds) into descriptions. The API version the SDK 2.x sends
(2026-10-21) rejects sampling parameters, so no temperature is sent: Claude
samples at its default.
"""

from __future__ import annotations

import base64
import os
import time
from dataclasses import replace

from vlmnav.errors import BackendError, missing_extra
from vlmnav.scoring.backends._openai import error_message
from vlmnav.scoring.backends.base import (
    RequestFailed,
    VLMRequest,
    VLMResponse,
    connection_failure,
    public_url,
    status_failure,
)

_CREDENTIAL_VARIABLES = ("ANTHROPIC_API_KEY", "ANTHROPIC_AUTH_TOKEN", "ANTHROPIC_PROFILE")


def _sdk():
    try:
        import anthropic
    except ImportError:
        raise missing_extra("anthropic", "anthropic") from None
    return anthropic


class AnthropicBackend:
    """``anthropic:NAME``: one Messages call per sample."""

    def __init__(self, model: str, base_url: str | None = None) -> None:
        self._anthropic = _sdk()
        if not any(os.environ.get(v) for v in _CREDENTIAL_VARIABLES):
            raise BackendError(f"no Anthropic credentials: set one of {', '.join(_CREDENTIAL_VARIABLES)}")
        self.model = model
        self.spec = f"anthropic:{model}"
        self.base_url = base_url
        # The SDK imports its HTTP stack and resources on the first client and call:
        # pay that (about a second) now, not inside the first decision's deadline.
        _ = self.client().messages

    def client(self):
        kwargs: dict = {"max_retries": 0}
        if self.base_url:
            kwargs["base_url"] = self.base_url
        return self._anthropic.AsyncAnthropic(**kwargs)

    def fingerprint(self) -> dict:
        # the endpoint the SDK will call: the setting, else its variable, else Anthropic's
        endpoint = self.base_url or os.environ.get("ANTHROPIC_BASE_URL") or "https://api.anthropic.com"
        return {"endpoint": public_url(endpoint)}

    def parameters(self, request: VLMRequest) -> dict:
        return {"max_tokens": request.max_output_tokens}

    def body(self, request: VLMRequest) -> dict:
        """The keyword arguments of ``messages.create`` (without the timeout)."""
        content: list[dict] = []
        if request.image_png is not None:
            data = base64.b64encode(request.image_png).decode("ascii")
            # Anthropic recommends the image before the text that refers to it.
            content.append(
                {"type": "image", "source": {"type": "base64", "media_type": "image/png", "data": data}}
            )
        content.append({"type": "text", "text": request.user_text})
        return {
            "model": self.model,
            "system": request.developer,
            "messages": [{"role": "user", "content": content}],
            "output_config": {
                "format": {
                    "type": "json_schema",
                    "schema": self._anthropic.transform_schema(request.schema),
                }
            },
            **self.parameters(request),
        }

    async def complete(self, client, request: VLMRequest) -> VLMResponse:
        sdk = self._anthropic
        t0 = time.perf_counter()
        try:
            resp = await client.messages.create(**self.body(request), timeout=request.timeout_s)
        except sdk.APITimeoutError as exc:
            raise RequestFailed(f"timeout after {request.timeout_s:g} s", retryable=True) from exc
        except sdk.APIConnectionError as exc:
            raise connection_failure(exc) from exc
        except sdk.APIStatusError as exc:
            raise status_failure(
                exc.status_code, error_message(exc.body, exc), exc.response.headers
            ) from exc
        except Exception as exc:  # every SDK failure becomes a counted RequestFailed
            raise RequestFailed(f"{type(exc).__name__}: {exc}", retryable=False) from exc
        # what the call was billed, whether or not an answer came with it
        usage = resp.usage
        billed = VLMResponse.billed(
            resp, usage and usage.input_tokens, usage and usage.output_tokens, t0, self.model, resp.stop_reason
        )
        if resp.stop_reason == "refusal":
            raise RequestFailed("model refused", retryable=False, response=billed)
        text = "".join(b.text for b in resp.content or [] if getattr(b, "type", None) == "text")
        return replace(billed, text=text)
