"""The oracle scorer: knows the true map, for evaluation only (docs/simulator.md).

It gives all belief to the candidate with the shortest *true* route to the goal:
the robot's geodesic to the candidate through known free space (the path the
robot can actually take now, ``Candidate.geodesic_m``) plus the true shortest
path from the candidate to the goal on the ground-truth map, inflated by the
robot radius like every map the planner uses. It bounds what any scorer can
reach with the same candidates; it must never drive a real robot.

The true distance field from the goal is computed once per goal and kept on
the instance (keyed by the goal cell), so an episode pays for it once.
"""

from __future__ import annotations

import math

import numpy as np

from vlmnav.candidates.view import PlanningView
from vlmnav.errors import MapError
from vlmnav.maps.grid import Grid2D
from vlmnav.perception.geodesic import GridGraph
from vlmnav.perception.projection import nearest_true, passable_cells
from vlmnav.scoring.base import CandidateScore, ScoreResult
from vlmnav.settings import Settings


def snap_to_passable(passable: np.ndarray, cell: tuple[int, int], radius_cells: float):
    """``cell`` itself when passable, else the nearest passable cell within ``radius_cells``.

    ``None`` when there is none. Cells on a map are snapped this way because the
    robot's map and the truth disagree near walls the robot has not seen yet: a
    cell the robot may stand on by its own map can lie within the robot radius of
    an unseen wall.

    Examples
    --------
    >>> m = np.zeros((5, 5), bool); m[4, 4] = True
    >>> snap_to_passable(m, (3, 4), 1.5), snap_to_passable(m, (0, 0), 1.5)
    ((4, 4), None)
    """
    if passable[cell[0], cell[1]]:
        return (int(cell[0]), int(cell[1]))
    return nearest_true(passable, cell, radius_cells)


class OracleScorer:
    """All belief to the candidate with the shortest true route to the goal.

    Parameters
    ----------
    truth_2d
        The ground-truth 2D map (the world the simulator senses), any geometry:
        candidates and the goal are located on it by their world coordinates.
    settings
        Read for the robot radius (obstacle inflation).

    Examples
    --------
    A corridor with two open ends; the goal lies beyond a wall at the east end that
    the robot has not seen, so the true route leaves by the west end.

    >>> from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN
    >>> from vlmnav.candidates.view import build_planning_view
    >>> truth = np.full((100, 40), OCCUPIED, np.uint8)
    >>> truth[2:98, 2:10] = FREE                       # the corridor, y in [0.2, 1.0]
    >>> truth[2:10, 10:38] = FREE                      # west: a way up
    >>> truth[10:98, 30:38] = FREE                     # north: back east to the goal
    >>> truth[90:98, 10:30] = OCCUPIED                 # east end: no way up
    >>> seen = truth.copy(); seen[:30] = UNKNOWN; seen[70:] = UNKNOWN; seen[:, 11:] = UNKNOWN
    >>> g_truth, g_seen = Grid2D(truth, 0.1), Grid2D(seen, 0.1)
    >>> view = build_planning_view(g_seen, (5.0, 0.6), (9.0, 3.4))
    >>> result = OracleScorer(g_truth).score(view)
    >>> view.candidate(result.best_label(view)).world[0] < 5.0    # the west end
    True
    """

    name = "oracle"

    def __init__(self, truth_2d: Grid2D, settings: Settings | None = None) -> None:
        if not isinstance(truth_2d, Grid2D):
            raise MapError(
                f"the oracle needs the ground-truth map as a Grid2D, got {type(truth_2d).__name__}"
            )
        self.truth = truth_2d
        self.settings = settings or Settings()
        self._radius_cells = self.settings.robot.radius_m / truth_2d.resolution
        self._passable = passable_cells(truth_2d, self.settings.robot.radius_m)
        self._graph: GridGraph | None = None
        self._goal_cell: tuple[int, int] | None = None
        self._to_goal: np.ndarray | None = None

    def distance_to_goal(self, goal_xy) -> np.ndarray:
        """True shortest-path metres from every cell of the truth to the goal (cached per goal)."""
        goal_cell = self.truth.cell_of(goal_xy, "goal")
        if goal_cell != self._goal_cell:
            if self._graph is None:
                self._graph = GridGraph(self._passable)
            snapped = snap_to_passable(self._passable, goal_cell, self._radius_cells + 2)
            if snapped is None:
                field = np.full(self.truth.shape, np.inf)
            else:
                field = self._graph.distances([snapped]) * self.truth.resolution
            self._goal_cell, self._to_goal = goal_cell, field
        return self._to_goal

    def true_route_m(self, view: PlanningView) -> dict[str, float]:
        """Per candidate label: known geodesic to it plus its true distance to the goal."""
        field = self.distance_to_goal(view.goal_xy)
        out = {}
        for c in view.candidates:
            cell = self.truth.world_to_cell(c.world)
            rest = math.inf
            if self.truth.contains_cell(cell):
                snapped = snap_to_passable(self._passable, cell, self._radius_cells + 2)
                if snapped is not None:
                    rest = float(field[snapped])
            out[c.label] = c.geodesic_m + rest
        return out

    def score(self, view: PlanningView) -> ScoreResult:
        if not view.candidates:
            return ScoreResult(scores=[], source=self.name, fallback_reason="no candidates")
        routes = self.true_route_m(view)
        finite = {k: v for k, v in routes.items() if math.isfinite(v)}
        if not finite:
            return ScoreResult(
                scores=[],
                source=self.name,
                fallback_reason="no candidate has a true route to the goal",
            )
        by_label = {c.label: c for c in view.candidates}
        best = min(finite, key=lambda k: (finite[k], by_label[k].geodesic_m, k))
        scores = []
        for c in view.candidates:
            route = routes[c.label]
            belief = 1.0 if c.label == best else 0.0
            why = (
                f"true route {route:.1f} m ({c.geodesic_m:.1f} m known + "
                f"{route - c.geodesic_m:.1f} m true to the goal)"
                if math.isfinite(route)
                else "no true route to the goal"
            )
            scores.append(
                CandidateScore(label=c.label, belief=belief, median=belief, justifications=[why])
            )
        return ScoreResult(scores=scores, source=self.name)
