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
import numbers
import time

from vlmnav.candidates.view import PlanningView, build_planning_view, frontier_beyond_view
from vlmnav.errors import PoseError, VlmnavError
from vlmnav.maps.grid import Grid2D, VoxelGrid, finite_xy
from vlmnav.planner.decision import Decision
from vlmnav.scoring.base import Scorer, ScoreResult
from vlmnav.scoring.factory import make_scorer, resolve_scorer_name
from vlmnav.scoring.greedy import GreedyFrontierScorer
from vlmnav.settings import Settings


class Planner:
    """Chooses a subgoal from an occupancy map, the robot's position and the goal.

    ``decide`` never raises for what a map, a model or a network does: every problem
    ends in a :class:`Decision` whose ``source`` and ``fallback_reason`` say what
    happened. With no planning view (the robot off the map or in a wall, a bad
    position) the subgoal is the goal, or, when the goal is not a finite point, the
    robot's own position (hold still). The one exception: when neither ``robot_xy``
    nor ``goal_xy`` is a finite point there is no subgoal to give, and ``decide``
    raises :class:`~vlmnav.errors.PoseError`. Every decision's ``timings`` hold
    ``perception_s``, ``scoring_s`` and ``total_s``.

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
        t1 = time.perf_counter()
        if isinstance(view_or_decision, Decision):
            decision = view_or_decision
            decision.timings["scoring_s"] = 0.0
        else:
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
        t1 = time.perf_counter()
        if isinstance(view_or_decision, Decision):
            decision = view_or_decision
            decision.timings.update(perception_s=t1 - t0, scoring_s=0.0, total_s=t1 - t0)
            return decision
        view = view_or_decision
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
        decision = self._without_scorer(view)
        if decision is None:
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
        except (VlmnavError, MemoryError) as exc:
            reason = f"no planning view: {exc}" if isinstance(exc, VlmnavError) else (
                f"no planning view: {type(exc).__name__}: {exc}"
            )
            try:
                subgoal = finite_xy(goal_xy, "goal position")  # what DYNUS alone would do
            except PoseError as bad_goal:
                try:
                    subgoal = finite_xy(robot_xy, "robot position")
                except PoseError as bad_robot:
                    raise PoseError(f"no subgoal: {bad_goal}, and {bad_robot}") from None
                reason += "; holding still at the robot's position"
            return Decision(subgoal_xy=subgoal, label="", source="fallback", fallback_reason=reason)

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
            # a robot its own map shows on unknown ground sees no frontier beyond its footprint
            blind = " (the robot's own cell is unknown in its map: a sensor's blind zone?)" if view.robot_on_unknown else ""
            beyond = frontier_beyond_view(view)
            if beyond is not None:
                return Decision(
                    subgoal_xy=beyond,
                    label="",
                    source="fallback",
                    beyond_view=True,
                    fallback_reason=f"no candidate in view{blind}: the frontier beyond it nearest the goal",
                    view=view,
                )
            return Decision(
                subgoal_xy=view.goal_xy,
                label="",
                source="fallback",
                fallback_reason=f"no reachable frontier{blind}: heading for the goal",
                view=view,
            )
        return None

    def _finish(self, view: PlanningView, result: ScoreResult) -> Decision:
        result, problem = _checked(self.scorer, result, view)
        if problem is None:
            return Decision.from_scores(view, result, result.source)
        reason = result.fallback_reason or f"{self.scorer.name} {problem}"
        try:
            backup = self.fallback.score(view)
        except Exception as exc:
            backup = _failed(self.fallback, exc)
        backup, problem = _checked(self.fallback, backup, view)
        if problem is not None:
            why = backup.fallback_reason or problem
            reason = f"{reason}; {self.fallback.name} failed too: {why}"
            backup = GreedyFrontierScorer().score(view)
        decision = Decision.from_scores(view, backup, "fallback", reason)
        # keep the primary's accounting: its tokens were spent even though it failed
        decision.samples_requested = result.samples_requested
        decision.samples_ok = result.samples_ok
        decision.samples_failed = result.samples_failed
        decision.failures = list(result.failures or [])
        decision.input_tokens = result.input_tokens
        decision.output_tokens = result.output_tokens
        decision.cost_usd = result.cost_usd
        decision.model_latency_s = result.model_latency_s
        return decision


def _checked(scorer: Scorer, result: object, view: PlanningView) -> tuple[ScoreResult, str | None]:
    """``result`` as a :class:`ScoreResult` (an empty one, saying why, when it is something
    else) and what makes it unusable (:func:`_problem`), ``None`` when nothing does."""
    problem = _problem(result, view)
    if isinstance(result, ScoreResult):
        if not isinstance(result.fallback_reason, str):
            result.fallback_reason = None
        return result, problem
    name = getattr(scorer, "name", type(scorer).__name__)
    return ScoreResult(scores=[], source=name, fallback_reason=f"{name} {problem}"), problem


def _problem(result: object, view: PlanningView) -> str | None:
    """What keeps a choice from being made from ``result``'s beliefs, ``None`` when nothing
    does. Usable beliefs are for candidates of the view only, each a finite number >= 0 (a
    NaN compares neither way, and would win or lose by its place), some > 0."""
    if not isinstance(result, ScoreResult):
        return f"returned {type(result).__name__}, not a ScoreResult"
    if not isinstance(result.scores, (list, tuple)):
        return f"returned scores {type(result.scores).__name__}, not a list of CandidateScore"
    for s in result.scores:
        if not (hasattr(s, "label") and hasattr(s, "belief")):
            return f"returned a score {type(s).__name__}, not a CandidateScore"
        b = s.belief
        if not isinstance(b, numbers.Real) or isinstance(b, bool):
            return f"gave {s.label!r} the belief {b!r} ({type(b).__name__}), not a number"
    labels = set(view.labels)
    beliefs = [float(s.belief) for s in result.scores]
    usable = (
        bool(beliefs)
        and all(isinstance(s.label, str) and s.label in labels for s in result.scores)
        and all(math.isfinite(b) and b >= 0 for b in beliefs)
        and any(b > 0 for b in beliefs)
    )
    return None if usable else "returned no usable beliefs"


def _failed(scorer: Scorer, exc: BaseException) -> ScoreResult:
    return ScoreResult(
        scores=[],
        source=getattr(scorer, "name", type(scorer).__name__),
        fallback_reason=f"{type(exc).__name__}: {exc}",
    )
