"""Shortest paths on a grid with exact geometry.

Moves go to the 8 neighbours: orthogonal steps cost 1 cell, diagonal steps
cost sqrt(2) cells, and a diagonal step is allowed only when **both**
orthogonal cells it passes are passable, so a path never cuts the corner
of an obstacle nor slips between two diagonally adjacent occupied cells.
A consequence used elsewhere: two cells are connected under these moves
exactly when they are 4-connected.

The graph is built once per passable mask (:class:`GridGraph`) and queried
with scipy's compiled Dijkstra.

>>> import numpy as np
>>> free = np.ones((3, 3), bool)
>>> round(float(distance_field(free, [(0, 0)])[2, 2]), 4)
2.8284
>>> free[1, 0] = free[0, 1] = False            # walls on both sides of the diagonal
>>> bool(np.isinf(distance_field(free, [(0, 0)])[1, 1]))
True
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from vlmnav.errors import MapError

SQRT2 = math.sqrt(2.0)


class GridGraph:
    """The 8-connected, corner-safe graph of the ``True`` cells of a 2D mask.

    Distances are in cells; multiply by the resolution for metres. With ``cell_costs``
    (an array of the mask's shape, every value >= 1), a step costs its length times the
    mean of its two cells' costs: a costmap, e.g. to make space believed risky dearer.

    >>> free = np.ones((1, 5), bool)
    >>> costs = np.array([[1.0, 1.0, 3.0, 1.0, 1.0]])     # one dear cell in a corridor
    >>> GridGraph(free, costs).distances([(0, 0)])[0].tolist()
    [0.0, 1.0, 3.0, 5.0, 6.0]
    """

    def __init__(self, passable: np.ndarray, cell_costs: np.ndarray | None = None) -> None:
        passable = np.asarray(passable)
        if passable.ndim != 2:
            raise MapError(f"passable mask must be 2D, got shape {passable.shape}")
        if cell_costs is not None:
            cell_costs = np.asarray(cell_costs, float)
            if cell_costs.shape != passable.shape:
                raise MapError(
                    f"cell costs of shape {cell_costs.shape} for a mask of shape {passable.shape}"
                )
            if not (cell_costs >= 1.0).all():  # also refuses NaN
                raise MapError("cell costs must all be >= 1 (a step never costs less than its length)")
        self.passable = passable.astype(bool, copy=False)
        self.shape = self.passable.shape
        nx, ny = self.shape
        p = np.pad(self.passable, 1)  # a frame of impassable cells: no bounds checks below
        centre = p[1:-1, 1:-1]
        # Each row of the CSR matrix lists a cell's neighbours in this fixed order, so the
        # matrix is assembled already sorted, without scipy's coo -> csr conversion.
        steps = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]
        allowed = []
        for dx, dy in steps:
            ok = centre & p[1 + dx : nx + 1 + dx, 1 + dy : ny + 1 + dy]
            if dx and dy:  # diagonal: both orthogonal cells must be passable too
                ok = ok & p[1 + dx : nx + 1 + dx, 1:-1] & p[1:-1, 1 + dy : ny + 1 + dy]
            allowed.append(ok.ravel())
        allowed = np.stack(allowed, axis=1)  # (n, 8)
        flat = np.arange(nx * ny, dtype=np.int32).reshape(nx * ny, 1)
        offsets = np.array([dx * ny + dy for dx, dy in steps], dtype=np.int32)
        weights = np.array([SQRT2 if dx and dy else 1.0 for dx, dy in steps])
        indices = (flat + offsets)[allowed]
        data = np.broadcast_to(weights, allowed.shape)[allowed]
        if cell_costs is not None:
            rows = np.broadcast_to(flat, allowed.shape)[allowed]
            costs = cell_costs.ravel()
            data = data * 0.5 * (costs[rows] + costs[indices])
        indptr = np.zeros(nx * ny + 1, np.int32)
        np.cumsum(np.count_nonzero(allowed, axis=1), out=indptr[1:])
        self._matrix = csr_matrix((data, indices, indptr), shape=(nx * ny, nx * ny))

    def _flat(self, cells: Iterable[Sequence[int]]) -> list[int]:
        out = []
        for cell in cells:
            ix, iy = int(cell[0]), int(cell[1])
            if not (0 <= ix < self.shape[0] and 0 <= iy < self.shape[1]):
                raise MapError(f"cell {(ix, iy)} is outside the grid of shape {self.shape}")
            out.append(ix * self.shape[1] + iy)
        return out

    def distances(
        self, sources: Iterable[Sequence[int]], limit: float = np.inf
    ) -> np.ndarray:
        """Distance in cells from the nearest source to every cell (``inf``: unreachable).

        Sources on impassable cells reach nothing but themselves (distance 0).
        """
        flat = self._flat(sources)
        if not flat:
            return np.full(self.shape, np.inf)
        d = dijkstra(self._matrix, directed=True, indices=flat, min_only=True, limit=limit)
        return d.reshape(self.shape)

    def distances_offset(self, sources: Sequence[Sequence[int]], offsets: Sequence[float]) -> np.ndarray:
        """``min_s (offsets[s] + d(s, cell))`` for every cell (cells; ``inf``: unreachable).

        The distance from the nearest source when each source starts ``offsets[s]``
        cells out: one search from a virtual node joined to every source by an edge of
        its offset (the graph is symmetric, so distances from the sources are distances
        to them).

        >>> free = np.ones((1, 5), bool)
        >>> GridGraph(free).distances_offset([(0, 0), (0, 4)], [3.0, 0.5]).tolist()
        [[3.0, 3.5, 2.5, 1.5, 0.5]]
        """
        flat = self._flat(sources)
        offsets = np.asarray(offsets, float)
        if len(offsets) != len(flat) or not (offsets >= 0).all():
            raise MapError("distances_offset needs one offset >= 0 per source")
        if not flat:
            return np.full(self.shape, np.inf)
        # one edge per source: a cell named twice starts at the smaller offset
        cells, first = np.unique(flat, return_inverse=True)
        least = np.full(len(cells), np.inf)
        np.minimum.at(least, first, offsets)
        n, m = self.shape[0] * self.shape[1], self._matrix
        # the virtual node n, last row: an edge to each source (shifted by 1, as scipy
        # drops explicit zeros of sparse input)
        indptr = np.concatenate([m.indptr, [m.indptr[-1] + len(cells)]])
        indices = np.concatenate([m.indices, cells.astype(m.indices.dtype)])
        data = np.concatenate([m.data, least + 1.0])
        augmented = csr_matrix((data, indices, indptr), shape=(n + 1, n + 1))
        d = dijkstra(augmented, directed=True, indices=n)[:n] - 1.0
        return d.reshape(self.shape)

    def distances_each(
        self, sources: Sequence[Sequence[int]], limit: float = np.inf
    ) -> np.ndarray:
        """Distances from each source separately: array ``(len(sources), nx, ny)``."""
        flat = self._flat(sources)
        if not flat:
            return np.full((0, *self.shape), np.inf)
        d = dijkstra(self._matrix, directed=True, indices=flat, limit=limit)
        return d.reshape((len(flat), *self.shape))

    def path(
        self, start: Sequence[int], goal: Sequence[int]
    ) -> tuple[np.ndarray, float] | None:
        """Shortest path from ``start`` to ``goal``: ``(cells (N, 2), length in cells)``.

        ``None`` when the goal cannot be reached.
        """
        s, g = self._flat([start, goal])
        dist, pred = dijkstra(
            self._matrix, directed=True, indices=s, return_predecessors=True
        )
        if not np.isfinite(dist[g]):
            return None
        chain = [g]
        while chain[-1] != s:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        flat = np.asarray(chain)
        cells = np.stack(np.unravel_index(flat, self.shape), axis=1)
        return cells, float(dist[g])


def distance_field(
    passable: np.ndarray, sources: Iterable[Sequence[int]], limit: float = np.inf
) -> np.ndarray:
    """Geodesic distance in cells from the nearest of ``sources`` over ``passable``.

    See the module docstring for the move rules.
    """
    return GridGraph(passable).distances(sources, limit)


def shortest_path(
    passable: np.ndarray, start: Sequence[int], goal: Sequence[int]
) -> tuple[np.ndarray, float] | None:
    """Shortest corner-safe path between two cells, or ``None``.

    >>> import numpy as np
    >>> free = np.ones((5, 1), bool)
    >>> cells, length = shortest_path(free, (0, 0), (4, 0))
    >>> cells[:, 0].tolist(), length
    ([0, 1, 2, 3, 4], 4.0)
    """
    return GridGraph(passable).path(start, goal)


def polyline_length(points: np.ndarray) -> float:
    """Length of a polyline of points ``(N, 2)``, in their units (cells or metres).

    >>> polyline_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]]))
    6.0
    """
    points = np.asarray(points, float)
    if len(points) < 2:
        return 0.0
    return float(np.hypot(*np.diff(points, axis=0).T).sum())
