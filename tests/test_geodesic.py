"""Geodesic distances: exact sqrt(2) diagonals, no corner cutting, paths that stay on free cells."""

import math

import numpy as np
import pytest

from vlmnav.errors import MapError
from vlmnav.maps.grid import FREE
from vlmnav.maps.load import load_map
from vlmnav.perception.geodesic import GridGraph, distance_field, polyline_length, shortest_path


def test_open_grid_octile_distance():
    free = np.ones((6, 4), bool)
    d = distance_field(free, [(0, 0)])
    # octile distance: max(dx, dy) - min(dx, dy) + sqrt2 * min(dx, dy)
    for ix in range(6):
        for iy in range(4):
            lo, hi = sorted((ix, iy))
            assert d[ix, iy] == pytest.approx(hi - lo + math.sqrt(2) * lo)


def test_no_slipping_between_diagonal_walls():
    # a diagonal wall drawn with 1-px steps: (1,0),(0,1) occupied -> (0,0) is sealed off from (1,1)
    free = np.ones((3, 3), bool)
    free[1, 0] = free[0, 1] = False
    assert np.isinf(distance_field(free, [(0, 0)])[1, 1])


def test_no_corner_cutting_around_a_single_block():
    # going from (0,0) to (1,1) past a block at (1,0): the diagonal is forbidden, the detour is 2
    free = np.ones((3, 3), bool)
    free[1, 0] = False
    assert distance_field(free, [(0, 0)])[1, 1] == pytest.approx(2.0)


def test_path_stays_on_free_cells_and_matches_distance():
    rng = np.random.default_rng(3)
    free = rng.random((40, 30)) > 0.25
    free[0, 0] = free[39, 29] = True
    g = GridGraph(free)
    d = g.distances([(0, 0)])
    res = g.path((0, 0), (39, 29))
    if np.isfinite(d[39, 29]):
        cells, length = res
        assert free[cells[:, 0], cells[:, 1]].all()
        assert length == pytest.approx(d[39, 29])
        assert polyline_length(cells) == pytest.approx(length)
        steps = np.abs(np.diff(cells, axis=0))
        assert steps.max() <= 1
        # every diagonal step has both orthogonal cells free
        for (a, b), s in zip(zip(cells[:-1], cells[1:], strict=True), steps, strict=True):
            if s.sum() == 2:
                assert free[b[0], a[1]] and free[a[0], b[1]]
    else:
        assert res is None


def test_unreachable_goal_gives_none():
    free = np.ones((5, 5), bool)
    free[2, :] = False
    assert shortest_path(free, (0, 0), (4, 4)) is None


def test_bad_inputs():
    with pytest.raises(MapError, match="2D"):
        GridGraph(np.ones((2, 2, 2), bool))
    with pytest.raises(MapError, match="outside"):
        distance_field(np.ones((3, 3), bool), [(5, 0)])


def test_cell_costs_make_steps_dearer():
    # by hand, on a 2 x 2 square with one dear cell (cost 3) at (0, 1): a step costs its
    # length times the mean of its two cells' costs
    free = np.ones((2, 2), bool)
    costs = np.array([[1.0, 3.0], [1.0, 1.0]])
    d = GridGraph(free, costs).distances([(0, 0)])
    assert d[1, 1] == pytest.approx(math.sqrt(2))  # the diagonal, both ends cost 1
    assert d[0, 1] == pytest.approx(2.0)  # straight in: 1 x (1 + 3) / 2
    assert d[1, 0] == pytest.approx(1.0)


def test_unit_cell_costs_change_nothing_on_a_real_map():
    office = load_map("willow-2d")
    passable = office.states == FREE
    start = tuple(int(v) for v in np.argwhere(passable)[len(np.argwhere(passable)) // 2])
    plain = GridGraph(passable).distances([start])
    ones = GridGraph(passable, np.ones(passable.shape)).distances([start])
    np.testing.assert_array_equal(plain, ones)
    doubled = GridGraph(passable, np.full(passable.shape, 2.0)).distances([start])
    reached = np.isfinite(plain)
    np.testing.assert_allclose(doubled[reached], 2 * plain[reached])


def test_bad_cell_costs():
    free = np.ones((3, 3), bool)
    with pytest.raises(MapError, match="shape"):
        GridGraph(free, np.ones((2, 3)))
    with pytest.raises(MapError, match=">= 1"):
        GridGraph(free, np.full((3, 3), 0.5))
    with pytest.raises(MapError, match=">= 1"):
        GridGraph(free, np.full((3, 3), np.nan))


def test_distances_with_offsets_are_the_best_start_plus_its_way():
    rng = np.random.default_rng(3)
    for _ in range(50):
        free = rng.random((12, 9)) < 0.7
        cells = [tuple(int(v) for v in c) for c in np.argwhere(free)[rng.permutation(int(free.sum()))[:4]]]
        offsets = rng.uniform(0, 6, len(cells))
        graph = GridGraph(free)
        expected = np.min([o + graph.distances([c]) for c, o in zip(cells, offsets, strict=True)], axis=0)
        assert np.allclose(graph.distances_offset(cells, offsets), expected)
    # a cell named twice starts at the smaller offset
    assert GridGraph(np.ones((1, 3), bool)).distances_offset([(0, 0), (0, 0)], [5.0, 1.0]).tolist() == [[1.0, 2.0, 3.0]]
