"""What a subgoal really leads to: the labels of Learning over Subgoals Planning.

At one decision the robot knows a region of free space; everything else of the true
building lies *beyond* its frontiers. For a candidate ``c`` (Stein, Bradley, Roy, CoRL
2018, as their reference implementation labels frontiers, adapted to these maps):

* the space beyond ``c`` is the part of the true building the robot's centre fits
  in (the truth inflated by the robot radius) and does not yet reach through known
  free space, entered from the cells of it within ``entry_m`` of ``c``;
* ``success``: the goal lies in that space, reachable from ``c`` without coming back
  into known space;
* ``success_m``: the true shortest way from ``c`` to the goal through it;
* ``explore_m`` (when it does not lead to the goal): twice the farthest the space
  beyond reaches from ``c``, the cost of exploring it and coming back; 0 when no cell
  beyond is passable (a frontier onto a wall the sensor has not seen yet).

Also recorded: ``true_route_m``, the oracle's number (the known geodesic to ``c`` plus
the true shortest way on from it, through any space): the candidate with the least is
the fastest way on, which calibrates the beliefs and measures the regret of a choice.

Labels need the truth, so they belong to training and evaluation only; nothing in
:mod:`vlmnav.scoring` imports this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vlmnav.candidates.view import PlanningView
from vlmnav.errors import MapError
from vlmnav.maps.grid import Grid2D
from vlmnav.perception.geodesic import GridGraph
from vlmnav.perception.projection import disk_around, nearest_true


@dataclass
class SubgoalLabels:
    """Per candidate of one view (metres; ``inf`` where there is no such way)."""

    success: np.ndarray
    success_m: np.ndarray
    explore_m: np.ndarray
    true_route_m: np.ndarray


def subgoal_labels(
    view: PlanningView,
    truth: Grid2D,
    truth_passable: np.ndarray,
    true_to_goal_m: np.ndarray,
    entry_m: float = 0.5,
) -> SubgoalLabels | None:
    """The labels of every candidate of ``view`` (see the module docstring).

    Parameters
    ----------
    view
        The planning view, on a map of the truth's geometry (the simulator's belief).
    truth, truth_passable
        The true 2D map and where the robot's centre fits in it.
    true_to_goal_m
        True shortest-path metres from every cell to the goal (the oracle's field).
    entry_m
        Cells beyond within this distance of a candidate are where it leads in.

    Returns
    -------
    SubgoalLabels or None
        ``None`` when the goal lies in the robot's known space or nowhere the robot
        fits: there is nothing beyond to label.

    Examples
    --------
    A corridor west-east with a dead-end room to the north; the robot has seen the
    corridor's west half, the room's door and the corridor's east end are frontiers.

    >>> from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN
    >>> from vlmnav.perception.projection import passable_cells
    >>> from vlmnav.candidates.view import build_planning_view
    >>> t = np.full((200, 60), OCCUPIED, np.uint8)
    >>> t[1:199, 5:15] = FREE                       # the corridor, y 0.5..1.5 m
    >>> t[60:100, 16:55] = FREE; t[60:70, 15] = FREE   # the room north, its door at x 6..7
    >>> seen = t.copy(); seen[100:] = UNKNOWN; seen[:, 16:] = UNKNOWN; seen[60:70, 15] = UNKNOWN
    >>> truth = Grid2D(t, 0.1); passable = passable_cells(truth, 0.3)
    >>> view = build_planning_view(Grid2D(seen, 0.1), (2.0, 1.0), (19.0, 1.0))
    >>> field = GridGraph(passable).distances([truth.world_to_cell((19.0, 1.0))]) * 0.1
    >>> labels = subgoal_labels(view, truth, passable, field)
    >>> [(c.label, round(c.world[0], 1), round(c.world[1], 1)) for c in view.candidates]
    [('C1', 6.5, 1.5), ('P', 10.0, 1.1)]

    The room leads nowhere: exploring it means going in some 4 m (its far corner) and
    coming back. Straight on leads to the goal along the corridor: from P's cell centre
    (9.95, 1.05) 0.1 m to the first cell beyond, then 9 m to the goal's, (19.05, 1.05).

    >>> labels.success.tolist(), [round(float(v), 1) for v in labels.success_m]
    ([False, True], [inf, 9.1])
    >>> 7.0 < float(labels.explore_m[0]) < 10.0, float(labels.explore_m[1])
    (True, 0.0)
    """
    if truth.shape != view.map.shape or truth.resolution != view.map.resolution:
        raise MapError(
            f"labels need the view's map on the truth's geometry: {view.map.shape} at "
            f"{view.map.resolution} m against {truth.shape} at {truth.resolution} m"
        )
    r = truth.resolution
    n = len(view.candidates)
    beyond = truth_passable & ~view.passable
    goal_cell = truth.world_to_cell(view.goal_xy)
    if not truth.contains_cell(goal_cell):
        return None
    radius_cells = view.settings.robot.radius_m / r + 2
    if view.passable[goal_cell]:
        return None
    goal = nearest_true(beyond, goal_cell, radius_cells)
    if goal is None:
        return None
    graph = GridGraph(beyond)
    from_goal = graph.distances([goal]) * r
    success = np.zeros(n, bool)
    success_m = np.full(n, np.inf)
    explore_m = np.zeros(n)
    true_route = np.full(n, np.inf)
    entries = []
    for i, c in enumerate(view.candidates):
        xs, ys, near = disk_around(beyond.shape, c.cell, entry_m / r)
        found = np.argwhere(beyond[xs, ys] & near) + (xs.start, ys.start)
        offsets = np.hypot(*(found - np.asarray(c.cell)).T) * r if len(found) else np.zeros(0)
        entries.append((found, offsets))
        if len(found):
            success_m[i] = float((offsets + from_goal[found[:, 0], found[:, 1]]).min())
        success[i] = math.isfinite(success_m[i])
        rest = true_to_goal_m[c.cell] if truth_passable[c.cell] else _nearest_value(true_to_goal_m, truth_passable, c.cell, radius_cells)
        true_route[i] = c.geodesic_m + rest
    for i in np.flatnonzero(~success):
        found, offsets = entries[i]
        if len(found):
            d = graph.distances_offset(found.tolist(), offsets / r) * r
            explore_m[i] = 2.0 * float(d[np.isfinite(d)].max())
    return SubgoalLabels(success, success_m, explore_m, true_route)


def _nearest_value(field: np.ndarray, mask: np.ndarray, cell, radius_cells: float) -> float:
    """``field`` at the ``mask`` cell nearest ``cell`` within ``radius_cells`` (``inf``: none):
    a candidate by an unseen wall stands where the truth has no room for the robot."""
    near = nearest_true(mask, cell, radius_cells)
    return math.inf if near is None else float(field[near])
