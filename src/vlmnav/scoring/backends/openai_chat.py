"""OpenAI Chat Completions through the official ``openai`` SDK.

Reaches OpenAI and any OpenAI-compatible server (vLLM, llama.cpp's server,
Ollama's ``/v1``, gateways) through ``base_url`` or ``OPENAI_BASE_URL``. The map
image goes as a base64 data URL, the answer schema as a strict
``response_format`` of type ``json_schema``.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Literal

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

DeveloperRole = Literal["auto", "developer", "system"]


class OpenAIChatBackend:
    """``openai:NAME``: one Chat Completions call per sample.

    Parameters
    ----------
    model
        The model name, e.g. ``gpt-4.1-2025-04-14``.
    base_url
        Endpoint override; ``None`` lets the SDK use ``OPENAI_BASE_URL`` or OpenAI's.
    developer_role
        Role of the developer prompt. ``auto``: ``developer`` on OpenAI's API (what it
        asks for since the o-series), ``system`` elsewhere, because the chat templates
        of vLLM / llama.cpp models and Ollama know only ``system``.
    image_detail
        OpenAI's ``detail`` of the image input; ``high`` keeps a 60 x 60 map's cells
        and labels legible.
    """

    def __init__(
        self,
        model: str,
        base_url: str | None = None,
        developer_role: DeveloperRole = "auto",
        image_detail: str = "high",
    ) -> None:
        check_credentials()
        self.model = model
        self.spec = f"openai:{model}"
        self.base_url = base_url
        warm_up(base_url, "chat")
        platform = is_openai_platform(effective_base_url(base_url))
        self.role = developer_role if developer_role != "auto" else ("developer" if platform else "system")
        # OpenAI deprecated max_tokens for max_completion_tokens (reasoning models reject
        # max_tokens); compatible servers all accept max_tokens.
        self.max_tokens_field = "max_completion_tokens" if platform else "max_tokens"
        self.image_detail = image_detail

    def client(self):
        return openai_client(self.base_url)

    def fingerprint(self) -> dict:
        return {
            "endpoint": public_url(effective_base_url(self.base_url)),
            "developer_role": self.role,
            "image_detail": self.image_detail,
        }

    def parameters(self, request: VLMRequest) -> dict:
        params: dict[str, Any] = {self.max_tokens_field: request.max_output_tokens}
        temperature = sampling_temperature(self.model, request.temperature)
        if temperature is not None:
            params["temperature"] = temperature
        return params

    def body(self, request: VLMRequest) -> dict:
        """The keyword arguments of ``chat.completions.create`` (without the timeout)."""
        if request.image_png is not None:
            user: Any = [
                {"type": "text", "text": request.user_text},
                {
                    "type": "image_url",
                    "image_url": {"url": request.image_data_url(), "detail": self.image_detail},
                },
            ]
        else:
            user = request.user_text
        return {
            "model": self.model,
            "messages": [
                {"role": self.role, "content": request.developer},
                {"role": "user", "content": user},
            ],
            "response_format": {
                "type": "json_schema",
                "json_schema": {"name": request.schema_name, "schema": request.schema, "strict": True},
            },
            **self.parameters(request),
        }

    async def complete(self, client, request: VLMRequest) -> VLMResponse:
        t0 = time.perf_counter()
        try:
            resp = await client.chat.completions.create(**self.body(request), timeout=request.timeout_s)
        except Exception as exc:  # every SDK failure becomes a counted RequestFailed
            raise failure_from_openai(exc, request.timeout_s) from exc
        # what the call was billed, whether or not an answer came with it
        usage = resp.usage
        billed = VLMResponse.billed(
            resp, usage and usage.prompt_tokens, usage and usage.completion_tokens, t0, self.model,
            resp.choices[0].finish_reason if resp.choices else None,
        )
        if not resp.choices:
            raise RequestFailed("response has no choices", retryable=False, response=billed)
        message = resp.choices[0].message
        if getattr(message, "refusal", None):
            raise RequestFailed(f"model refused: {message.refusal}", retryable=False, response=billed)
        text = message_text(message.content)
        if text is None:
            raise RequestFailed(
                f"message content is a {type(message.content).__name__}, not text",
                retryable=False,
                response=billed,
            )
        return replace(billed, text=text)


def message_text(content: object) -> str | None:
    """The text of a message's ``content``: the string; the text parts of a list of
    parts, joined (some OpenAI-compatible servers send content so); ``""`` for none;
    ``None`` when ``content`` is neither.

    >>> message_text([{"type": "text", "text": '{"C1": '}, {"type": "text", "text": "1}"}])
    '{"C1": 1}'
    >>> message_text(None), message_text({"C1": 1})
    ('', None)
    """
    if content is None or isinstance(content, str):
        return content or ""
    if not isinstance(content, list):
        return None
    # the SDK leaves parts it has no type for as dicts, others are its models
    texts = (p.get("text") if isinstance(p, dict) else getattr(p, "text", None) for p in content)
    return "".join(t for t in texts if isinstance(t, str))
