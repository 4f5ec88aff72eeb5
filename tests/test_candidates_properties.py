"""Property-based tests: on random maps every candidate is valid and nothing unexpected is raised."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from vlmnav.candidates.frontier import frontier_mask
from vlmnav.candidates.view import build_planning_view
from vlmnav.errors import PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.settings import Settings


@st.composite
def scenes(draw):
    nx = draw(st.integers(12, 70))
    ny = draw(st.integers(12, 70))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    # smooth random fields give blob-like rooms and walls rather than salt and pepper
    field = ndimage.gaussian_filter(rng.random((nx, ny)), draw(st.sampled_from([0.0, 1.0, 2.0])))
    lo, hi = np.quantile(field, [draw(st.floats(0.0, 0.4)), draw(st.floats(0.6, 1.0))])
    states = np.full((nx, ny), FREE, np.uint8)
    states[field < lo] = OCCUPIED
    states[field > hi] = UNKNOWN
    res = draw(st.sampled_from([0.05, 0.1, 0.2]))
    origin = (draw(st.floats(-50, 50)), draw(st.floats(-50, 50)))
    grid = Grid2D(states, res, origin)
    free = np.argwhere(states != OCCUPIED)
    if len(free) == 0:
        states[0, 0] = FREE
        free = np.array([[0, 0]])
    robot = grid.cell_to_world(free[draw(st.integers(0, len(free) - 1))])
    goal_cell = (draw(st.integers(0, nx - 1)), draw(st.integers(0, ny - 1)))
    goal = grid.cell_to_world(goal_cell)
    s = Settings().updated(
        window={
            "size_cells": draw(st.sampled_from([8, 16, 60])),
            "size_m": draw(st.sampled_from([2.0, 4.0, 24.0])),
            "mode": draw(st.sampled_from(["robot", "fit"])),
        },
        robot={"radius_m": draw(st.sampled_from([0.1, 0.2, 0.3]))},
        candidates={"max_candidates": draw(st.integers(1, 12))},
    )
    return grid, robot, goal, s


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_every_candidate_is_reachable_and_in_the_window(scene):
    grid, robot, goal, s = scene
    try:
        view = build_planning_view(grid, robot, goal, s)
    except PoseError as exc:
        assert "no room" in str(exc)  # the only pose problem a free start cell can have
        return
    frontier = frontier_mask(view.map.states)
    assert len(view.candidates) <= s.candidates.max_candidates
    assert len({c.label for c in view.candidates}) == len(view.candidates)
    for c in view.candidates:
        assert view.window.contains_cell(c.cell)
        assert view.passable[c.cell] and np.isfinite(view.distance_from_robot[c.cell])
        assert 0 <= c.map_rc[0] < s.window.size_cells and 0 <= c.map_rc[1] < s.window.size_cells
        if c.kind == "frontier":
            assert frontier[c.cell]
        assert abs(c.geodesic_m - view.distance_from_robot[c.cell]) < 1e-9
    # the same input gives the same candidates
    again = build_planning_view(grid, robot, goal, s)
    assert [(c.label, c.cell) for c in again.candidates] == [(c.label, c.cell) for c in view.candidates]
