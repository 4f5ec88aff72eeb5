"""The oracle scorer: all belief to the candidate with the shortest true route to the goal."""

import math
from dataclasses import replace

import numpy as np
import pytest

from vlmnav.candidates.view import build_planning_view
from vlmnav.errors import MapError
from vlmnav.maps.grid import FREE, OCCUPIED, Grid2D
from vlmnav.maps.load import load_map
from vlmnav.perception.geodesic import shortest_path
from vlmnav.perception.projection import passable_cells
from vlmnav.scoring.base import Scorer
from vlmnav.scoring.oracle import OracleScorer
from vlmnav.settings import Settings
from vlmnav.sim.sensor import BeliefMap, RangeSensor


def two_way_corridor():
    """A corridor along x (y 2..4 m) from x = 1 to 39 m; from its west end a passage leads
    north to an upper corridor (y 14..16 m) that runs east to the goal at (30, 15). The east
    end of the lower corridor is closed. The robot at (20, 3) sees neither end (10 m range).
    """
    s = np.full((400, 200), OCCUPIED, np.uint8)
    s[10:390, 20:40] = FREE  # lower corridor
    s[10:30, 40:140] = FREE  # west passage north
    s[10:390, 140:160] = FREE  # upper corridor
    return Grid2D(s, 0.1)


def observe(truth, xy):
    belief = BeliefMap(truth)
    belief.update(RangeSensor().scan(truth, xy))
    return belief.grid


def test_oracle_sends_the_robot_the_way_that_really_leads_to_the_goal():
    truth = two_way_corridor()
    seen = observe(truth, (20.0, 3.0))
    view = build_planning_view(seen, (20.0, 3.0), (30.0, 15.0))
    # By hand: the straight line favours the east end (closer to x = 30), but the east end
    # is closed; the true route runs west: ~9 m to the west frontier, then ~9 m west, 12 m
    # north and 19 m east.
    east = max(view.candidates, key=lambda c: c.world[0])
    west = min(view.candidates, key=lambda c: c.world[0])
    assert east.world[0] > 25.0 and west.world[0] < 15.0
    result = OracleScorer(truth).score(view)
    assert isinstance(OracleScorer(truth), Scorer)
    assert result.source == "oracle"
    assert result.best_label(view) == west.label
    assert result.beliefs[west.label] == 1.0
    assert sum(result.beliefs.values()) == pytest.approx(1.0)
    assert [s.label for s in result.scores] == view.labels
    routes = OracleScorer(truth).true_route_m(view)
    # west frontier at x ~ 10: 10 - 1.3 (to the passage centre x = 2) + 12 + 28 = ~49 m
    # beyond it; the east frontier must come all the way back past the robot
    assert routes[west.label] == pytest.approx(west.geodesic_m + 47.5, abs=2.5)
    assert routes[east.label] > routes[west.label] + 15.0


def test_true_routes_match_an_independent_shortest_path_on_the_willow_office():
    truth = load_map("willow-2d")
    seen = observe(truth, (30.0, 10.0))
    view = build_planning_view(seen, (30.0, 10.0), (36.0, 42.0))
    assert len(view.candidates) >= 3
    oracle = OracleScorer(truth)
    routes = oracle.true_route_m(view)
    passable = passable_cells(truth, Settings().robot.radius_m)
    goal = truth.world_to_cell((36.0, 42.0))
    assert passable[goal]
    checked = 0
    for c in view.candidates:
        cell = truth.world_to_cell(c.world)
        if not passable[cell]:
            continue  # snapped by the oracle; the others are enough for the check
        found = shortest_path(passable, cell, goal)
        assert found is not None
        assert routes[c.label] == pytest.approx(c.geodesic_m + found[1] * truth.resolution, abs=1e-6)
        checked += 1
    assert checked >= 3
    result = oracle.score(view)
    best = min(routes, key=routes.get)
    assert result.best_label(view) == best
    # the start is 35.5-38 m from the goal (README; 37.5 m on this 2D map): no candidate's
    # true route can be shorter than the start's own true distance
    start_to_goal = oracle.distance_to_goal((36.0, 42.0))[truth.world_to_cell((30.0, 10.0))]
    assert min(routes.values()) >= start_to_goal - 1.0
    assert "true route" in result.scores[0].justifications[0]


def test_distance_field_is_cached_per_goal():
    truth = two_way_corridor()
    oracle = OracleScorer(truth)
    first = oracle.distance_to_goal((30.0, 15.0))
    assert oracle.distance_to_goal((30.02, 15.03)) is first  # same cell: cached
    other = oracle.distance_to_goal((5.0, 3.0))
    assert other is not first
    assert other[truth.world_to_cell((5.0, 3.0))] == 0.0


def test_truth_of_another_geometry_is_read_by_world_coordinates():
    truth = two_way_corridor()
    # the same world, cropped and shifted by 50 cells: the answer must not change
    cropped = Grid2D(truth.states[50:, :], 0.1, (5.0, 0.0))
    seen = observe(truth, (20.0, 3.0))
    view = build_planning_view(seen, (20.0, 3.0), (30.0, 15.0))
    a = OracleScorer(truth).true_route_m(view)
    b = OracleScorer(cropped).true_route_m(view)
    west = min(view.candidates, key=lambda c: c.world[0])
    # the west passage (x 1..3 m) is cut off in the crop: the west route is gone there
    assert math.isinf(b[west.label]) or b[west.label] > a[west.label]
    east = max(view.candidates, key=lambda c: c.world[0])
    assert math.isfinite(a[east.label])


def test_no_route_and_no_candidates_fall_back_with_a_reason():
    truth = two_way_corridor()
    walled = truth.states.copy()
    walled[100:300, 40:200] = OCCUPIED
    walled[:, 140:160] = OCCUPIED  # no way to the goal at all
    walled_truth = Grid2D(walled, 0.1)
    seen = observe(truth, (20.0, 3.0))
    view = build_planning_view(seen, (20.0, 3.0), (30.0, 15.0))
    result = OracleScorer(walled_truth).score(view)
    assert result.scores == [] and "no candidate has a true route" in result.fallback_reason
    empty = OracleScorer(truth).score(replace(view, candidates=()))
    assert empty.scores == [] and empty.fallback_reason == "no candidates"


def test_truth_must_be_a_2d_grid():
    with pytest.raises(MapError, match="Grid2D"):
        OracleScorer(np.zeros((4, 4), np.uint8))
