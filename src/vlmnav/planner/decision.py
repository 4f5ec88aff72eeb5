"""The planner's answer at one decision, with everything needed to explain it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vlmnav.candidates.model import Candidate
from vlmnav.scoring.base import CandidateScore, ScoreResult

if TYPE_CHECKING:
    from vlmnav.candidates.view import PlanningView


@dataclass
class Decision:
    """Where to go next and why.

    ``source`` says how the subgoal was chosen: ``"direct"`` (the goal is reachable
    through known free space: no scorer asked), the name of the scorer whose beliefs
    chose it (``"vlm"``, ``"offline"``, ``"greedy"``, ``"oracle"``), or ``"fallback"``
    when the configured scorer produced nothing usable and another one (``scorer``)
    decided; ``fallback_reason`` then says why. With no candidate in the window,
    ``label`` is empty and the subgoal is the reachable frontier beyond it nearest the
    goal (:func:`~vlmnav.candidates.view.frontier_beyond_view`; ``beyond_view`` is then
    true: a frontier to drive to, and to give up if the robot cannot get there), or,
    with none, the goal itself (what DYNUS alone would do; ask again as the map grows).
    ``subgoal_xy`` is always a finite point; ``subgoal`` is the chosen candidate, ``None``
    when none was (a direct drive to a goal outside the window, the two cases above, no
    planning view: then the subgoal is the goal, or the robot's own position when the
    goal is no finite point).
    ``model_latency_s`` is the model's share of the latency as a simulated clock counts
    it (see :class:`~vlmnav.scoring.base.ScoreResult`); ``timings`` the wall times;
    ``cost_usd`` ``None`` when the model has no price (tokens spent, cost unknown).
    """

    subgoal_xy: tuple[float, float]
    label: str
    source: str
    scorer: str | None = None
    fallback_reason: str | None = None
    subgoal: Candidate | None = None
    beyond_view: bool = False
    candidates: list[Candidate] = field(default_factory=list)
    scores: list[CandidateScore] = field(default_factory=list)
    analysis: str = ""
    samples_requested: int = 0
    samples_ok: int = 0
    samples_failed: int = 0
    failures: list[str] = field(default_factory=list)
    input_tokens: int = 0
    output_tokens: int = 0
    cost_usd: float | None = 0.0
    model_latency_s: float | None = None
    timings: dict[str, float] = field(default_factory=dict)
    view: PlanningView | None = field(default=None, repr=False, compare=False)

    @property
    def goal_note(self) -> str | None:
        """What the planner made of a goal given inside a seen obstacle
        (:attr:`~vlmnav.candidates.view.PlanningView.goal_note`), ``None`` for a goal it took as given."""
        return self.view.goal_note if self.view is not None else None

    @classmethod
    def from_scores(
        cls, view: PlanningView, result: ScoreResult, source: str, reason: str | None = None
    ) -> Decision:
        label = result.best_label(view)
        chosen = view.candidate(label)
        return cls(
            subgoal_xy=chosen.world,
            label=label,
            source=source,
            scorer=result.source,
            fallback_reason=reason,
            subgoal=chosen,
            candidates=list(view.candidates),
            scores=result.scores,
            analysis=result.analysis,
            samples_requested=result.samples_requested,
            samples_ok=result.samples_ok,
            samples_failed=result.samples_failed,
            failures=list(result.failures),
            input_tokens=result.input_tokens,
            output_tokens=result.output_tokens,
            cost_usd=result.cost_usd,
            model_latency_s=result.model_latency_s,
            view=view,
        )

    def to_dict(self) -> dict:
        """JSON-ready form: the subgoal, every candidate with its belief, MAD and reasons."""
        by_label = {s.label: s for s in self.scores}
        candidates = []
        for c in self.candidates:
            d = c.to_dict()
            s = by_label.get(c.label)
            d["belief"] = s.belief if s else None
            d["mad"] = s.mad if s else None
            d["median"] = s.median if s else None
            d["sample_beliefs"] = list(s.samples) if s else []
            d["justifications"] = list(s.justifications) if s else []
            candidates.append(d)
        return {
            "subgoal": {
                "label": self.label,
                "world": list(self.subgoal_xy),
                "kind": self.subgoal.kind if self.subgoal else ("frontier" if self.beyond_view else None),
                "map_rc": list(self.subgoal.map_rc) if self.subgoal else None,
                "beyond_view": self.beyond_view,
            },
            "source": self.source,
            "scorer": self.scorer,
            "fallback_reason": self.fallback_reason,
            "goal_note": self.goal_note,
            "candidates": candidates,
            "analysis": self.analysis,
            "samples": {
                "requested": self.samples_requested,
                "ok": self.samples_ok,
                "failed": self.samples_failed,
                "failures": list(self.failures),
            },
            "tokens": {"input": self.input_tokens, "output": self.output_tokens},
            "cost_usd": self.cost_usd,
            "latency_s": self.timings.get("total_s"),
            "model_latency_s": self.model_latency_s,
            "timings": dict(self.timings),
            "view": self.view.to_dict() if self.view is not None else None,
        }
