"""Build a scorer by name, so that settings, CLI and suites can name one."""

from __future__ import annotations

from typing import TYPE_CHECKING

from vlmnav.errors import ConfigError
from vlmnav.scoring.base import Scorer
from vlmnav.settings import Settings

if TYPE_CHECKING:
    from vlmnav.maps.grid import Grid2D

SCORERS = ("vlm", "offline", "learned", "structural", "greedy", "oracle")


def resolve_scorer_name(settings: Settings) -> str:
    """``settings.planner.scorer`` with ``auto`` resolved: the VLM when a model is set."""
    name = settings.planner.scorer
    if name == "auto":
        return "vlm" if settings.vlm.model else "offline"
    return name


def make_scorer(name: str, settings: Settings, truth: Grid2D | None = None) -> Scorer:
    """A scorer by name: ``vlm``, ``offline`` (the one ``settings.offline.method`` names),
    ``learned``, ``structural``, ``greedy`` or ``oracle`` (``oracle`` needs ``truth``, the
    ground-truth 2D map, and is for evaluation only)."""
    if name == "auto":
        name = resolve_scorer_name(settings)
    if name == "greedy":
        from vlmnav.scoring.greedy import GreedyFrontierScorer

        return GreedyFrontierScorer()
    if name == "offline":
        name = settings.offline.method
    if name == "structural":
        from vlmnav.scoring.offline import OfflineScorer

        return OfflineScorer(settings)
    if name == "learned":
        from vlmnav.scoring.learned.scorer import LearnedScorer

        return LearnedScorer(settings)
    if name == "vlm":
        if not settings.vlm.model:
            raise ConfigError("the vlm scorer needs a model: set vlm.model or pass --model SPEC")
        from vlmnav.scoring.vlm import VLMScorer

        return VLMScorer(settings)
    if name == "oracle":
        if truth is None:
            raise ConfigError("the oracle scorer needs the ground-truth map (simulation only)")
        from vlmnav.scoring.oracle import OracleScorer

        return OracleScorer(truth, settings)
    raise ConfigError(f"unknown scorer {name!r}; choose one of {', '.join(SCORERS)}")
