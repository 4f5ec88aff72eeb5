"""Token counts to US dollars, per decision (an episode's cost is the sum of its decisions';
unknown, ``None``, when a model spent tokens at no price in the table).

Prices come from ``settings.vlm.prices_per_mtok``: model name -> (input, output)
USD per million tokens. A model matches its own entry, or the entry of the name
it is a dated snapshot of (``gpt-4.1-2025-04-14`` -> ``gpt-4.1``,
``claude-sonnet-4-5-20250929`` -> ``claude-sonnet-4-5``), never a mere prefix:
``gpt-4o-mini`` is not priced as ``gpt-4o``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

# -YYYY-MM-DD (OpenAI), -YYYYMMDD (Anthropic), -latest, -preview(-MM-DD), -NNN (Gemini)
_SNAPSHOT = re.compile(r"^-(\d{4}-\d{2}-\d{2}|\d{8}|latest|preview(-\d{2}-\d{2})?|\d{3})$")


def price_per_mtok(
    model: str, table: Mapping[str, tuple[float, float]]
) -> tuple[float, float] | None:
    """``(input, output)`` USD per million tokens for ``model``, or ``None`` if unpriced.

    >>> table = {"gpt-4.1": (2.0, 8.0), "gpt-4o": (2.5, 10.0)}
    >>> price_per_mtok("gpt-4.1-2025-04-14", table), price_per_mtok("gpt-4o-mini", table)
    ((2.0, 8.0), None)
    """
    if model in table:
        return tuple(table[model])
    best = None
    for name, price in table.items():
        if model.startswith(name) and _SNAPSHOT.match(model[len(name) :]):
            if best is None or len(name) > len(best[0]):
                best = (name, tuple(price))
    return best[1] if best else None


def cost_usd(
    model: str, input_tokens: int, output_tokens: int, table: Mapping[str, tuple[float, float]]
) -> float | None:
    """Estimated cost of the tokens, ``None`` when the model has no price.

    >>> cost_usd("gpt-4.1", 1_000_000, 250_000, {"gpt-4.1": (2.0, 8.0)})
    4.0
    """
    price = price_per_mtok(model, table)
    if price is None:
        return None
    return (input_tokens * price[0] + output_tokens * price[1]) / 1e6
