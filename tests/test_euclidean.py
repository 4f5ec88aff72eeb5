"""The exact Euclidean shortest path among blocked cells (the simulator's optimum)."""

import itertools
import math

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from vlmnav.errors import MapError
from vlmnav.maps.visibility import shortcut_path
from vlmnav.perception.euclidean import convex_corners, shortest_path_euclidean
from vlmnav.perception.geodesic import GridGraph, polyline_length


def test_a_pillar_is_passed_at_one_corner():
    # a 2 x 2 pillar (cells x 4-5, y 4-5) in a 10 x 10 room; from (1.5, 2) to (8.5, 7.5)
    # the straight line crosses it; by its corner (6, 4) the way is 4.92 + 4.30 m, by
    # (4, 6) 4.72 + 4.74 m
    free = np.ones((10, 10), bool)
    free[4:6, 4:6] = False
    length, points = shortest_path_euclidean(free, (1.5, 2.0), (8.5, 7.5))
    assert points.tolist() == [[1.5, 2.0], [6.0, 4.0], [8.5, 7.5]]
    assert length == pytest.approx(math.hypot(4.5, 2.0) + math.hypot(2.5, 3.5))


def test_two_cells_meeting_at_a_corner_are_a_wall():
    # a diagonal wall of cells touching only at their corners: no way between them
    free = np.ones((6, 6), bool)
    for i in range(6):
        free[i, 5 - i] = False
    assert shortest_path_euclidean(free, (0.5, 0.5), (5.5, 5.5)) is None
    # one cell of it gone, (2, 3): the straight line passes the gap, touching the corner
    # (3, 3) of the cell (3, 2) beside it, where two blocked cells met before
    free[2, 3] = True
    length, points = shortest_path_euclidean(free, (0.5, 0.5), (5.5, 5.5))
    assert points.tolist() == [[0.5, 0.5], [5.5, 5.5]] and length == pytest.approx(5 * math.sqrt(2))


def test_a_corridor_along_the_map_edge_is_run_along_its_walls():
    # a 1-cell corridor bent once (an L): the path hugs the inner corner (1, 1)
    free = np.zeros((6, 6), bool)
    free[0, :] = True
    free[:, 0] = True
    length, points = shortest_path_euclidean(free, (0.5, 5.5), (5.5, 0.5))
    assert points.tolist() == [[0.5, 5.5], [1.0, 1.0], [5.5, 0.5]]
    assert length == pytest.approx(2 * math.hypot(0.5, 4.5))


def test_unreachable_and_bad_ends():
    free = np.ones((5, 5), bool)
    free[2, :] = False
    assert shortest_path_euclidean(free, (0.5, 0.5), (4.5, 0.5)) is None
    with pytest.raises(MapError, match="free cells"):
        shortest_path_euclidean(free, (2.5, 0.5), (4.5, 0.5))
    with pytest.raises(MapError, match="finite"):
        shortest_path_euclidean(free, (np.nan, 0.5), (4.5, 0.5))
    # a bound no path meets
    assert shortest_path_euclidean(np.ones((5, 5), bool), (0.5, 0.5), (4.5, 4.5), upper=5.0) is None


def _free(free: np.ndarray, cells: np.ndarray) -> np.ndarray:
    ok = (cells >= 0).all(axis=1) & (cells[:, 0] < free.shape[0]) & (cells[:, 1] < free.shape[1])
    return ok & free[np.clip(cells[:, 0], 0, free.shape[0] - 1), np.clip(cells[:, 1], 0, free.shape[1] - 1)]


def _brute_force(free: np.ndarray, start, goal) -> float:
    """Dijkstra over every pair of convex corners and ends whose segment, sampled every
    1/4000 of its length, never lies inside a blocked cell nor on an edge between two,
    and passes no pinch vertex."""
    corners, _, pinch = convex_corners(free)
    nodes = np.vstack([start, corners.astype(float), goal])
    pinches = np.argwhere(pinch)
    n = len(nodes)
    weights = np.zeros((n, n))
    t = np.linspace(0, 1, 4001)[1:-1, None]
    for i, j in itertools.combinations(range(n), 2):
        a, b = nodes[i], nodes[j]
        points = a + t * (b - a)
        cells = np.floor(points).astype(int)
        on_line = (points - cells) <= 1e-9  # per coordinate: on a grid line
        ok = _free(free, cells)
        for axis in (0, 1):  # on an edge: free if the cell on either side is
            edge = on_line[:, axis] & ~on_line[:, 1 - axis]
            other = cells[edge].copy()
            other[:, axis] -= 1
            ok[edge] |= _free(free, other)
        if not ok[~on_line.all(axis=1)].all():
            continue
        # exactly through a pinch vertex (strictly between the ends)
        d, w = b - a, pinches - a
        on_line = np.abs(d[0] * w[:, 1] - d[1] * w[:, 0]) < 1e-9
        along = (w @ d) / (d @ d)
        if (on_line & (along > 1e-9) & (along < 1 - 1e-9)).any():
            continue
        weights[i, j] = weights[j, i] = math.dist(a, b)
    return float(dijkstra(weights, indices=0)[n - 1])


@pytest.mark.parametrize("seed", range(16))
def test_equals_a_brute_force_visibility_graph_and_beats_the_taut_grid_path(seed):
    rng = np.random.default_rng(seed)
    free = rng.random((9, 9)) > 0.3
    cells = np.argwhere(free)
    s, g = cells[0], cells[-1]
    start, goal = s + rng.uniform(0.1, 0.9, 2), g + rng.uniform(0.1, 0.9, 2)
    found = shortest_path_euclidean(free, start, goal)
    expected = _brute_force(free, start, goal)
    if not np.isfinite(expected):
        assert found is None
        return
    assert found is not None and found[0] == pytest.approx(expected, abs=1e-9)
    assert found[0] == pytest.approx(polyline_length(found[1]))
    grid = GridGraph(free).path(tuple(s), tuple(g))
    if grid is not None:  # corner-safe grid moves may miss a way the plane allows
        taut = shortcut_path(free, grid[0]) + 0.5
        taut[0], taut[-1] = start, goal
        assert found[0] <= polyline_length(taut) + 1e-9
