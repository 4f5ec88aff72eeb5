"""OpenAI's Responses API through the official ``openai`` SDK.

The developer prompt goes as ``instructions``, the map as an ``input_image`` data
URL, the answer schema as ``text.format`` of type ``json_schema``, strict.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

from vlmnav.scoring.backends._openai import (
    check_credentials,
    effective_base_url,
    failure_from_openai,
    is_openai_platform,
    openai_client,
    sampling_temperature,
    warm_up,
)
from vlmnav.scoring.backends.base import RequestFailed, VLMRequest, VLMResponse, public_url


class OpenAIResponsesBackend:
    """``openai-responses:NAME``: one Responses call per sample (see
    :class:`~vlmnav.scoring.backends.openai_chat.OpenAIChatBackend` for the parameters)."""

    def __init__(self, model: str, base_url: str | None = None, image_detail: str = "high") -> None:
        check_credentials()
        self.model = model
        self.spec = f"openai-responses:{model}"
        self.base_url = base_url
        warm_up(base_url, "responses")
        # Do not leave answers stored on OpenAI's side; other servers may not know `store`.
        self.send_store = is_openai_platform(effective_base_url(base_url))
        self.image_detail = image_detail

    def client(self):
        return openai_client(self.base_url)

    def fingerprint(self) -> dict:
        return {"endpoint": public_url(effective_base_url(self.base_url)), "image_detail": self.image_detail}

    def parameters(self, request: VLMRequest) -> dict:
        params: dict[str, Any] = {"max_output_tokens": request.max_output_tokens}
        temperature = sampling_temperature(self.model, request.temperature)
        if temperature is not None:
            params["temperature"] = temperature
        return params

    def body(self, request: VLMRequest) -> dict:
        """The keyword arguments of ``responses.create`` (without the timeout)."""
        content: list[dict] = [{"type": "input_text", "text": request.user_text}]
        if request.image_png is not None:
            content.append(
                {"type": "input_image", "image_url": request.image_data_url(), "detail": self.image_detail}
            )
        body = {
            "model": self.model,
            "instructions": request.developer,
            "input": [{"role": "user", "content": content}],
            "text": {
                "format": {
                    "type": "json_schema",
                    "name": request.schema_name,
                    "schema": request.schema,
                    "strict": True,
                }
            },
            **self.parameters(request),
        }
        if self.send_store:
            body["store"] = False
        return body

    async def complete(self, client, request: VLMRequest) -> VLMResponse:
        t0 = time.perf_counter()
        try:
            resp = await client.responses.create(**self.body(request), timeout=request.timeout_s)
        except Exception as exc:  # every SDK failure becomes a counted RequestFailed
            raise failure_from_openai(exc, request.timeout_s) from exc
        # what the call was billed, whether or not an answer came with it
        usage = resp.usage
        billed = VLMResponse.billed(
            resp, usage and usage.input_tokens, usage and usage.output_tokens, t0, self.model, resp.status
        )
        text = resp.output_text
        if not text:
            refusals = [
                part.refusal
                for item in resp.output or []
                for part in getattr(item, "content", None) or []
                if getattr(part, "type", None) == "refusal"
            ]
            if refusals:
                raise RequestFailed(f"model refused: {refusals[0]}", retryable=False, response=billed)
        return replace(billed, text=text or "")
