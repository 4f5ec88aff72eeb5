"""The library entry point: one call each time the robot's map updates.

>>> import numpy as np
>>> from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
>>> from vlmnav.scoring.greedy import GreedyFrontierScorer
>>> s = np.full((120, 40), UNKNOWN, np.uint8)          # a corridor open at both ends
>>> s[30:90, 5:35] = FREE; s[30:90, 4] = s[30:90, 35] = OCCUPIED
>>> planner = Planner(scorer=GreedyFrontierScorer())
>>> d = planner.decide(Grid2D(s, 0.1), robot_xy=(6.0, 2.0), goal_xy=(11.5, 2.0))
>>> d.source, d.label, d.subgoal_xy[0] > 6.0     # straight on: the corridor's east end
('greedy', 'P', True)
"""

from __future__ import annotations

import asyncio
import math
import time

from vlmnav.candidates.view import PlanningView, build_planning_view, frontier_beyond_view
from vlmnav.errors import VlmnavError
from vlmnav.maps.grid import Grid2D, VoxelGrid
from vlmnav.planner.decision import Decision
from vlmnav.scoring.base import Scorer, ScoreResult
from vlmnav.scoring.factory import make_scorer, resolve_scorer_name
from vlmnav.scoring.greedy import GreedyFrontierScorer
from vlmnav.settings import Settings


class Planner:
    """Chooses a subgoal from an occupancy map, the robot's position and the goal.

    Parameters
    ----------
    settings
        All parameters; defaults are the paper's.
    scorer
        Who gives the candidates their beliefs. Default: from ``settings.planner.scorer``
        (the VLM when ``settings.vlm.model`` is set, else the offline scorer).
    fallback
        Who decides when ``scorer`` returns nothing usable or raises. Default: the
        offline scorer behind a VLM, the greedy frontier choice behind anything else.

    ``decide`` never raises for what a map, a model or a network does: every problem
    ends in a :class:`Decision` whose ``source`` and ``fallback_reason`` say what
    happened.
    """

    def __init__(
        self,
        settings: Settings | None = None,
        scorer: Scorer | None = None,
        fallback: Scorer | None = None,
    ) -> None:
        self.settings = settings or Settings()
        self.scorer = scorer or make_scorer(resolve_scorer_name(self.settings), self.settings)
        if fallback is None:
            fallback = (
                make_scorer("offline", self.settings)
                if self.scorer.name == "vlm"
                else GreedyFrontierScorer()
            )
        self.fallback = fallback

    def view(
        self, occupancy: Grid2D | VoxelGrid, robot_xy, goal_xy, exclude_xy=()
    ) -> PlanningView:
        """Steps 1-3 only (raises :class:`VlmnavError` on bad input)."""
        return build_planning_view(occupancy, robot_xy, goal_xy, self.settings, exclude_xy)

    def decide(self, occupancy: Grid2D | VoxelGrid, robot_xy, goal_xy, exclude_xy=()) -> Decision:
        """One decision, blocking until the scorer answers (or its deadline passes).

        ``exclude_xy``: places the robot's local planner could not reach; candidates
        near them are left out (see :func:`~vlmnav.candidates.view.build_planning_view`).
        """
        t0 = time.perf_counter()
        view_or_decision = self._view_or_failure(occupancy, robot_xy, goal_xy, exclude_xy)
        if isinstance(view_or_decision, Decision):
            return view_or_decision
        t1 = time.perf_counter()
        decision = self.decide_view(view_or_decision)
        decision.timings["perception_s"] = t1 - t0
        decision.timings["total_s"] = time.perf_counter() - t0
        return decision

    async def adecide(
        self, occupancy: Grid2D | VoxelGrid, robot_xy, goal_xy, exclude_xy=()
    ) -> Decision:
        """Like :meth:`decide`, awaiting the scorer (for asyncio robot stacks)."""
        t0 = time.perf_counter()
        view_or_decision = self._view_or_failure(occupancy, robot_xy, goal_xy, exclude_xy)
        if isinstance(view_or_decision, Decision):
            return view_or_decision
        view = view_or_decision
        t1 = time.perf_counter()
        early = self._without_scorer(view)
        if early is not None:
            decision = early
        else:
            try:
                ascore = getattr(self.scorer, "ascore", None)
                if ascore is not None:
                    result = await ascore(view)
                else:
                    result = await asyncio.to_thread(self.scorer.score, view)
            except Exception as exc:  # a scorer must never take the robot down
                result = _failed(self.scorer, exc)
            decision = self._finish(view, result)
        decision.timings["perception_s"] = t1 - t0
        decision.timings["scoring_s"] = time.perf_counter() - t1
        decision.timings["total_s"] = time.perf_counter() - t0
        return decision

    def decide_view(self, view: PlanningView) -> Decision:
        """Decide on an already built planning view."""
        t0 = time.perf_counter()
        early = self._without_scorer(view)
        if early is not None:
            return early
        try:
            result = self.scorer.score(view)
        except Exception as exc:  # a scorer must never take the robot down
            result = _failed(self.scorer, exc)
        decision = self._finish(view, result)
        decision.timings["scoring_s"] = time.perf_counter() - t0
        return decision

    # -- internals -------------------------------------------------------------

    def _view_or_failure(self, occupancy, robot_xy, goal_xy, exclude_xy) -> PlanningView | Decision:
        try:
            return self.view(occupancy, robot_xy, goal_xy, exclude_xy)
        except VlmnavError as exc:
            return Decision(
                subgoal_xy=(float(goal_xy[0]), float(goal_xy[1])),
                label="",
                source="fallback",
                fallback_reason=f"no planning view: {exc}",
            )

    def _without_scorer(self, view: PlanningView) -> Decision | None:
        # an excluded goal is one the robot's own planner found no way to, though the
        # map shows one (a gap its coarser map closes): look for another way instead
        if view.goal_reachable and not view.excludes(view.goal_xy):
            return Decision(
                subgoal_xy=view.goal_xy,
                label="G",
                source="direct",
                subgoal=next((c for c in view.candidates if c.kind == "goal"), None),
                candidates=list(view.candidates),
                view=view,
            )
        if not view.candidates:
            beyond = frontier_beyond_view(view)
            if beyond is not None:
                return Decision(
                    subgoal_xy=beyond,
                    label="",
                    source="fallback",
                    beyond_view=True,
                    fallback_reason="no candidate in view: the frontier beyond it nearest the goal",
                    view=view,
                )
            return Decision(
                subgoal_xy=view.goal_xy,
                label="",
                source="fallback",
                fallback_reason="no reachable frontier: heading for the goal",
                view=view,
            )
        return None

    def _finish(self, view: PlanningView, result: ScoreResult) -> Decision:
        if _usable(result, view):
            return Decision.from_scores(view, result, result.source)
        reason = result.fallback_reason or f"{self.scorer.name} returned no usable beliefs"
        try:
            backup = self.fallback.score(view)
        except Exception as exc:
            backup = _failed(self.fallback, exc)
        if not _usable(backup, view):
            why = backup.fallback_reason or "no usable beliefs"
            reason = f"{reason}; {self.fallback.name} failed too: {why}"
            backup = GreedyFrontierScorer().score(view)
        decision = Decision.from_scores(view, backup, "fallback", reason)
        # keep the primary's accounting: its tokens were spent even though it failed
        decision.samples_requested = result.samples_requested
        decision.samples_ok = result.samples_ok
        decision.samples_failed = result.samples_failed
        decision.failures = list(result.failures)
        decision.input_tokens = result.input_tokens
        decision.output_tokens = result.output_tokens
        decision.cost_usd = result.cost_usd
        decision.model_latency_s = result.model_latency_s
        return decision


def _usable(result: ScoreResult, view: PlanningView) -> bool:
    """Beliefs a choice can be made from: for candidates of the view only, each a finite
    number >= 0 (a NaN compares neither way, and would win or lose by its place), some > 0."""
    labels = set(view.labels)
    beliefs = [s.belief for s in result.scores]
    return (
        bool(beliefs)
        and {s.label for s in result.scores} <= labels
        and all(math.isfinite(b) and b >= 0 for b in beliefs)
        and any(b > 0 for b in beliefs)
    )


def _failed(scorer: Scorer, exc: BaseException) -> ScoreResult:
    return ScoreResult(
        scores=[],
        source=getattr(scorer, "name", type(scorer).__name__),
        fallback_reason=f"{type(exc).__name__}: {exc}",
    )
