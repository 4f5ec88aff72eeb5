"""VLM backends behind one interface, selected by a model spec ``provider:name``.

==========================  ==================================================
``openai:NAME``             Chat Completions (OpenAI or any compatible server)
``openai-responses:NAME``   OpenAI's Responses API
``anthropic:NAME``          Anthropic Messages (extra ``anthropic``)
``gemini:NAME``             Google Gemini (extra ``gemini``)
``replay:PATH``             answers served from a recorded JSONL transcript
==========================  ==================================================

>>> parse_model_spec("openai:gpt-4.1-2025-04-14")
('openai', 'gpt-4.1-2025-04-14')
>>> parse_model_spec("gpt-4.1")
Traceback (most recent call last):
...
vlmnav.errors.BackendError: model spec 'gpt-4.1' must be 'provider:name' with provider one of openai, openai-responses, anthropic, gemini, replay (e.g. 'openai:gpt-4.1-2025-04-14')
"""

from __future__ import annotations

from vlmnav.errors import BackendError
from vlmnav.scoring.backends.base import Backend, RequestFailed, VLMRequest, VLMResponse
from vlmnav.settings import VLMSettings

PROVIDERS = ("openai", "openai-responses", "anthropic", "gemini", "replay")


def parse_model_spec(spec: str) -> tuple[str, str]:
    """Split ``provider:name`` (the name may itself contain colons, as Ollama tags do)."""
    provider, sep, name = (spec or "").partition(":")
    provider = provider.strip().lower()
    name = name.strip()
    if not sep or provider not in PROVIDERS or not name:
        raise BackendError(
            f"model spec {spec!r} must be 'provider:name' with provider one of "
            f"{', '.join(PROVIDERS)} (e.g. 'openai:gpt-4.1-2025-04-14')"
        )
    return provider, name


def make_backend(vlm: VLMSettings, spec: str | None = None) -> Backend:
    """The backend for ``spec`` (default ``vlm.model``), configured from ``vlm``."""
    spec = spec or vlm.model
    if not spec:
        raise BackendError("no VLM model configured: set vlm.model or pass --model SPEC")
    provider, name = parse_model_spec(spec)
    if provider == "openai":
        from vlmnav.scoring.backends.openai_chat import OpenAIChatBackend

        return OpenAIChatBackend(name, vlm.base_url, vlm.developer_role)
    if provider == "openai-responses":
        from vlmnav.scoring.backends.openai_responses import OpenAIResponsesBackend

        return OpenAIResponsesBackend(name, vlm.base_url)
    if provider == "anthropic":
        from vlmnav.scoring.backends.anthropic import AnthropicBackend

        return AnthropicBackend(name, vlm.base_url)
    if provider == "gemini":
        from vlmnav.scoring.backends.gemini import GeminiBackend

        return GeminiBackend(name, vlm.base_url)
    from vlmnav.scoring.backends.replay import ReplayBackend

    return ReplayBackend(name)


__all__ = [
    "PROVIDERS",
    "Backend",
    "RequestFailed",
    "VLMRequest",
    "VLMResponse",
    "make_backend",
    "parse_model_spec",
]
