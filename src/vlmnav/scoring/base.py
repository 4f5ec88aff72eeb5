"""The contract every scorer keeps: planning view in, one belief per candidate out.

A scorer sees only a :class:`~vlmnav.candidates.view.PlanningView`, which is
built from what the robot has observed. Scorers that need more (the oracle
needs the true map) receive it at construction, never through the view.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    from vlmnav.candidates.view import PlanningView


@dataclass
class CandidateScore:
    """Aggregated belief about one candidate.

    ``belief`` is normalised over the candidates (the paper's b-hat), ``median``
    the raw median over samples (b), ``mad`` the median absolute deviation, and
    ``samples`` the per-sample (renormalised) beliefs that went into it.
    """

    label: str
    belief: float
    mad: float = 0.0
    median: float = 0.0
    samples: list[float] = field(default_factory=list)
    justifications: list[str] = field(default_factory=list)


@dataclass
class ScoreResult:
    """What a scorer returns for one planning view.

    ``source`` names who produced the beliefs (``"vlm"``, ``"offline"``,
    ``"greedy"``, ``"oracle"``); ``fallback_reason`` is set when a scorer could
    not do its job and another one's answer is returned instead. ``latency_s`` is
    the wall time of the call; ``model_latency_s`` how long the model took to answer
    as far as a simulated clock is concerned: the measured wall time for a live call,
    the recorded latencies for answers served from a transcript or a cache, and
    ``None`` for local scorers, whose milliseconds a simulation ignores (which keeps
    its episodes reproducible from their seed). ``cost_usd`` is ``None`` when tokens
    were spent on a model that ``vlm.prices_per_mtok`` gives no price (unknown, not free).
    """

    scores: list[CandidateScore]
    source: str
    fallback_reason: str | None = None
    analysis: str = ""
    samples_requested: int = 0
    samples_ok: int = 0
    samples_failed: int = 0
    failures: list[str] = field(default_factory=list)
    latency_s: float = 0.0
    model_latency_s: float | None = None
    input_tokens: int = 0
    output_tokens: int = 0
    cost_usd: float | None = 0.0

    @property
    def beliefs(self) -> dict[str, float]:
        return {s.label: s.belief for s in self.scores}

    def best_label(self, view: PlanningView) -> str:
        """Highest belief; ties go to the candidate nearer the robot (geodesic), then the label."""
        return view.best_label(self.beliefs)

    def to_dict(self) -> dict:
        d = asdict(self)
        for s in d["scores"]:
            for k in ("belief", "mad", "median"):
                if not math.isfinite(s[k]):
                    s[k] = None
        return d


@runtime_checkable
class Scorer(Protocol):
    """Anything that gives each candidate of a planning view a belief."""

    name: str

    def score(self, view: PlanningView) -> ScoreResult: ...
