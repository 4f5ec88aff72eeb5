"""The classic frontier baseline: go where the optimistic cost to the goal is lowest.

A candidate's cost is its geodesic distance from the robot through known free
space plus the straight line from it to the goal (``Candidate.goal_cost_m``).
All belief goes to the cheapest candidate (ties: nearer the robot, then label).
"""

from __future__ import annotations

from vlmnav.candidates.view import PlanningView
from vlmnav.scoring.base import CandidateScore, ScoreResult


class GreedyFrontierScorer:
    """Belief 1 for the candidate with the lowest ``geodesic + straight line to goal``.

    Examples
    --------
    >>> import numpy as np
    >>> from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
    >>> from vlmnav.candidates.view import build_planning_view
    >>> s = np.full((120, 40), UNKNOWN, np.uint8)      # a corridor open at both ends
    >>> s[30:90, 5:35] = FREE; s[30:90, 4] = s[30:90, 35] = OCCUPIED
    >>> view = build_planning_view(Grid2D(s, 0.1), (6.0, 2.0), (11.5, 2.0))
    >>> result = GreedyFrontierScorer().score(view)
    >>> view.candidate(result.best_label(view)).world[0] > 6.0   # the frontier toward the goal
    True
    """

    name = "greedy"

    def score(self, view: PlanningView) -> ScoreResult:
        if not view.candidates:
            return ScoreResult(scores=[], source=self.name, fallback_reason="no candidates")
        best = min(view.candidates, key=lambda c: (c.goal_cost_m, c.geodesic_m, c.label))
        scores = [
            CandidateScore(
                label=c.label,
                belief=1.0 if c is best else 0.0,
                median=1.0 if c is best else 0.0,
                justifications=[
                    f"{c.geodesic_m:.1f} m from the robot, optimistic cost to the goal "
                    f"{c.goal_cost_m:.1f} m"
                ],
            )
            for c in view.candidates
        ]
        return ScoreResult(scores=scores, source=self.name)
