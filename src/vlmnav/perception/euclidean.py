"""The exact Euclidean shortest path among the blocked cells of a grid.

The simulator's optimum: the shortest path from a point to a point that never
enters a blocked cell, measured in the plane rather than along grid moves. Such a
path bends only at the *convex corners* of the blocked cells (grid vertices with
exactly one blocked cell among the four around them), so it is the shortest path
over the graph whose nodes are the two ends and those corners and whose edges are
the straight segments between them that cross no blocked cell
(:func:`segments_in_free_closure`): a visibility graph, searched with A* (the
straight-line distance to the goal as heuristic) and built lazily, edge by edge,
from the nodes the search expands. Edges that no shortest path can use are never
tested: a segment that would cut into the blocked cell at either of its corners
(not tangent there), a bend that turns away from the corner it wraps, and any node
or edge that cannot lie on a path shorter than a known upper bound (the grid path
pulled taut).

A path may run along a blocked cell's edge and touch its corner, never cross its
inside, nor pass between two blocked cells that meet only at a corner. So the
length is a lower bound of every path that keeps off the blocked cells, as the
simulated robot's do, which the taut grid path is not (it bends at cell centres,
and runs up to a few per cent longer).

Coordinates are in cells: cell ``(i, j)`` is the square ``[i, i + 1] x [j, j + 1]``.

>>> import numpy as np
>>> free = np.ones((5, 5), bool)
>>> free[2, 0:3] = False                       # a wall from the bottom edge to y = 3
>>> length, points = shortest_path_euclidean(free, (0.5, 0.5), (4.5, 0.5))
>>> points.tolist()                            # over the wall's top corners
[[0.5, 0.5], [2.0, 3.0], [3.0, 3.0], [4.5, 0.5]]
>>> bool(np.isclose(length, 2 * np.hypot(1.5, 2.5) + 1))
True
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence

import numpy as np

from vlmnav.errors import MapError

# Segments tested at once are cut into batches of at most this many crossing points,
# to bound the memory of one test.
_BATCH_POINTS = 2_000_000


def convex_corners(passable: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid vertices a shortest path can bend at, and the vertices it cannot pass.

    Cells off the grid count as blocked. Returns ``corners`` (K, 2), the vertices
    (integer coordinates) with exactly one blocked cell among their four; ``toward``
    (K, 2), the signs ``(+-1, +-1)`` of the direction from each corner into its blocked
    cell; and ``pinch``, a ``(nx + 1, ny + 1)`` mask of the vertices where two blocked
    cells meet only at that corner.

    >>> free = np.ones((3, 3), bool); free[1, 1] = False
    >>> corners, toward, pinch = convex_corners(free)
    >>> corners.tolist(), toward.tolist()
    ([[1, 1], [1, 2], [2, 1], [2, 2]], [[1, 1], [1, -1], [-1, 1], [-1, -1]])
    """
    p = np.pad(np.asarray(passable, bool), 1)
    # the cells around vertex (i, j): (i - 1, j - 1), (i - 1, j), (i, j - 1), (i, j)
    low_low, low_high, high_low, high_high = p[:-1, :-1], p[:-1, 1:], p[1:, :-1], p[1:, 1:]
    blocked = 4 - (low_low.astype(np.int8) + low_high + high_low + high_high)
    ii, jj = np.nonzero(blocked == 1)
    sx = np.where(~high_low[ii, jj] | ~high_high[ii, jj], 1, -1)
    sy = np.where(~low_high[ii, jj] | ~high_high[ii, jj], 1, -1)
    pinch = (blocked == 2) & (low_low == high_high)
    return np.stack([ii, jj], axis=1), np.stack([sx, sy], axis=1), pinch


def segments_in_free_closure(
    passable: np.ndarray, pinch: np.ndarray, origin: Sequence[float], targets: np.ndarray
) -> np.ndarray:
    """Which segments from ``origin`` to each of ``targets`` cross no blocked cell.

    A segment may run along a blocked cell's edge (when the cell on the edge's other
    side is free) and through a convex corner, not through the inside of a blocked
    cell nor through a ``pinch`` vertex (:func:`convex_corners`). Returns bool ``(M,)``.

    >>> free = np.ones((3, 3), bool); free[1, 1] = False
    >>> _, _, pinch = convex_corners(free)
    >>> # through the blocked cell; beside it; along the grid's edge; through its corner
    >>> ends = np.array([[3.0, 2.5], [1.0, 3.0], [2.0, 0.0], [3.0, 1.5]])
    >>> segments_in_free_closure(free, pinch, (0.0, 0.0), ends).tolist()
    [False, True, True, True]
    """
    passable = np.asarray(passable, bool)
    o = np.asarray(origin, float)
    targets = np.asarray(targets, float).reshape(-1, 2)
    out = np.zeros(len(targets), bool)
    if not len(targets):
        return out
    span = np.abs(targets - o).sum(axis=1)
    order = np.argsort(-span)
    start = 0
    while start < len(order):
        # a batch of segments of similar length, padded to the longest, its first
        longest = span[order[start]]
        size = max(1, int(_BATCH_POINTS // (2 * longest + 4)))
        batch = order[start : start + size]
        out[batch] = _clear(passable, pinch, o, targets[batch])
        start += size
    return out


def _cells_ok(mask: np.ndarray, cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    """``mask`` at cells ``(cx, cy)``, ``False`` off the array."""
    nx, ny = mask.shape
    inside = (cx >= 0) & (cx < nx) & (cy >= 0) & (cy < ny)
    return inside & mask[np.clip(cx, 0, nx - 1), np.clip(cy, 0, ny - 1)]


def _crossings(o: float, d: np.ndarray) -> np.ndarray:
    """``t`` in (0, 1) at which ``o + t d`` crosses an integer, per segment (``inf`` padded)."""
    lo, hi = np.minimum(o, o + d), np.maximum(o, o + d)
    first, last = np.floor(lo) + 1, np.ceil(hi) - 1
    count = np.maximum(last - first + 1, 0).astype(int)
    steps = np.arange(int(count.max()) if len(count) else 0)
    k = np.where(d[:, None] > 0, first[:, None] + steps, last[:, None] - steps)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (k - o) / d[:, None]
    t[steps >= count[:, None]] = np.inf
    return t


def _clear(passable: np.ndarray, pinch: np.ndarray, o: np.ndarray, targets: np.ndarray) -> np.ndarray:
    d = targets - o
    # quick rejection: a point along the segment strictly inside a blocked cell
    n = int(math.ceil(2 * np.abs(d).max())) + 1
    ts = (np.arange(n) + 0.5) / n
    px, py = o[0] + ts * d[:, :1], o[1] + ts * d[:, 1:]
    fx, fy = np.floor(px), np.floor(py)
    interior = (px - fx > 1e-9) & (py - fy > 1e-9)
    hit = interior & ~_cells_ok(passable, fx.astype(int), fy.astype(int))
    out = ~hit.any(axis=1)
    rest = np.flatnonzero(out)
    if not rest.size:
        return out
    d = d[rest]
    # exact: the segment between consecutive grid-line crossings lies in one cell (or
    # on a grid line), tested at its midpoint
    t = np.concatenate(
        [np.zeros((len(rest), 1)), _crossings(o[0], d[:, 0]), _crossings(o[1], d[:, 1]), np.ones((len(rest), 1))],
        axis=1,
    )
    t.sort(axis=1)
    a, b = t[:, :-1], t[:, 1:]
    piece = np.isfinite(b) & (b > a)
    mid = np.where(piece, 0.5 * (a + b), 0.0)
    cx = np.floor(o[0] + mid * d[:, :1]).astype(int)
    cy = np.floor(o[1] + mid * d[:, 1:]).astype(int)
    good = _cells_ok(passable, cx, cy)
    # along a grid line: free if the cell on either side is
    along_x = (d[:, 1] == 0) & (o[1] == math.floor(o[1]))
    along_y = (d[:, 0] == 0) & (o[0] == math.floor(o[0]))
    good[along_x] |= _cells_ok(passable, cx[along_x], cy[along_x] - 1)
    good[along_y] |= _cells_ok(passable, cx[along_y] - 1, cy[along_y])
    ok = ~(piece & ~good).any(axis=1)
    # through a vertex (an x and a y crossing at the same t, or any crossing of a segment
    # along a grid line): not a pinch
    inner = np.isfinite(a) & (a > 0) & (a < 1)
    at = np.where(inner, a, 0.0)
    vx, vy = o[0] + at * d[:, :1], o[1] + at * d[:, 1:]
    at_vertex = inner & (np.abs(vx - np.rint(vx)) < 1e-9) & (np.abs(vy - np.rint(vy)) < 1e-9)
    if at_vertex.any():
        r, c = np.nonzero(at_vertex)
        pinched = _cells_ok(pinch, np.rint(vx[r, c]).astype(int), np.rint(vy[r, c]).astype(int))
        ok[r[pinched]] = False
    out[rest] = ok
    return out


def shortest_path_euclidean(
    passable: np.ndarray,
    start: Sequence[float],
    goal: Sequence[float],
    upper: float | None = None,
    max_tests: int | None = 4_000_000,
) -> tuple[float, np.ndarray] | None:
    """Exact shortest path from ``start`` to ``goal`` (cell units) that crosses no blocked cell.

    ``upper``, the length of some path between them (cells), prunes the search.
    Returns ``(length, points)``, the polyline from ``start`` to ``goal`` through the
    corners it bends at; ``None`` when the goal cannot be reached (with ``upper``: by
    no path at most that long), or when the search would test more than ``max_tests``
    segments (a map of very ragged walls; about a second per 200 000), so that it
    always ends in bounded time. Both ends must lie in free cells.

    Raises
    ------
    MapError
        If ``passable`` is not a 2D mask, or an end is not a finite point in a free cell.
    """
    passable = np.asarray(passable, bool)
    if passable.ndim != 2:
        raise MapError(f"passable mask must be 2D, got shape {passable.shape}")
    ends = np.array([start, goal], float)
    if ends.shape != (2, 2) or not np.isfinite(ends).all():
        raise MapError(f"start and goal must be finite points (x, y), got {start!r} and {goal!r}")
    cells = np.floor(ends).astype(int)
    if not _cells_ok(passable, cells[:, 0], cells[:, 1]).all():
        raise MapError(f"start {tuple(start)} and goal {tuple(goal)} must both lie in free cells")
    bound = math.inf if upper is None else float(upper) * (1 + 1e-9) + 1e-9
    s, g = ends
    corners, toward, pinch = convex_corners(passable)
    corners = corners.astype(float)
    near = np.hypot(*(corners - s).T) + np.hypot(*(corners - g).T) <= bound
    nodes = np.vstack([s, corners[near], g])
    toward = np.vstack([[0, 0], toward[near], [0, 0]]).astype(float)
    tangent_sign = toward[:, 0] * toward[:, 1]  # 0 at the ends: no tangent rule there
    last = len(nodes) - 1
    to_goal = np.hypot(*(nodes - g).T)
    dist = np.full(len(nodes), np.inf)
    dist[0] = 0.0
    parent = np.full(len(nodes), -1)
    done = np.zeros(len(nodes), bool)
    heap = [(to_goal[0], 0)]
    tests = 0
    while heap:
        _, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == last:
            break
        cand = np.flatnonzero(~done)
        d = nodes[cand] - nodes[u]
        length = np.hypot(d[:, 0], d[:, 1])
        keep = (dist[u] + length + to_goal[cand] <= bound) & (dist[u] + length < dist[cand])
        # tangent at both ends: the segment's line does not cut into either corner's cell
        slope = d[:, 0] * d[:, 1]
        keep &= slope * tangent_sign[u] <= 0
        keep &= slope * tangent_sign[cand] <= 0
        if u:
            # a bend wraps its corner: it turns toward the corner's blocked cell
            came = nodes[u] - nodes[parent[u]]
            side = came[0] * toward[u, 1] - came[1] * toward[u, 0]
            turn = came[0] * d[:, 1] - came[1] * d[:, 0]
            keep &= turn * side >= -1e-9 * abs(side) * (np.abs(d).sum(axis=1) + 1)
        cand, length = cand[keep], length[keep]
        if not len(cand):
            continue
        tests += len(cand)
        if max_tests is not None and tests > max_tests:
            return None
        seen = segments_in_free_closure(passable, pinch, nodes[u], nodes[cand])
        for v, step in zip(cand[seen].tolist(), length[seen].tolist(), strict=True):
            if dist[u] + step < dist[v]:
                dist[v] = dist[u] + step
                parent[v] = u
                heapq.heappush(heap, (dist[v] + to_goal[v], v))
    if not done[last]:
        return None
    chain = [last]
    while chain[-1] != 0:
        chain.append(int(parent[chain[-1]]))
    return float(dist[last]), nodes[chain[::-1]]
