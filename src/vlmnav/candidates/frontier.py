"""Frontier cells, their clusters and one representative cell per cluster.

* A *frontier cell* is a free cell with at least one unknown 8-neighbour
  (cells outside the map count as unknown).
* *Clusters* are the 8-connected groups of frontier cells.
* A cluster longer than ``max_length_cells`` (the arc at a range sensor's limit in
  an open hall, say) is cut into pieces of about that length along the cluster,
  so that each direction it opens onto gets a candidate of its own.
* A cluster's *representative* is its cell nearest to the cluster centroid among
  the cells the robot's centre can reach; never the raw centroid, which can fall
  in a wall or in unknown space. A cluster with no reachable cell has none.

>>> import numpy as np
>>> from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN
>>> s = np.full((7, 3), OCCUPIED, np.uint8)
>>> s[1:5, 1] = FREE; s[5, 1] = UNKNOWN     # a walled corridor, unknown at x = 5
>>> frontier_mask(s)[:, 1].tolist()
[False, False, False, False, True, False, False]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from vlmnav.maps.grid import FREE, UNKNOWN

_EIGHT = np.ones((3, 3), bool)


def frontier_mask(states: np.ndarray) -> np.ndarray:
    """Free cells with at least one unknown (or off-map) 8-neighbour."""
    unknown = np.pad(states == UNKNOWN, 1, constant_values=True)
    near_unknown = ndimage.binary_dilation(unknown, structure=_EIGHT)[1:-1, 1:-1]
    return (states == FREE) & near_unknown


@dataclass(frozen=True)
class FrontierCluster:
    """One 8-connected frontier cluster: its cells, size, length and representative."""

    cells: np.ndarray  # (N, 2) int, (ix, iy)
    representative: tuple[int, int] | None
    length_cells: float

    @property
    def size(self) -> int:
        return len(self.cells)


def frontier_clusters(
    states: np.ndarray,
    reachable: np.ndarray,
    min_length_cells: float = 0.0,
    max_length_cells: float = np.inf,
    *,
    frontier: np.ndarray | None = None,
) -> list[FrontierCluster]:
    """Cluster the frontier of ``states`` and pick each cluster's representative.

    ``reachable`` marks the cells the robot's centre can reach; clusters shorter than
    ``min_length_cells`` (the diagonal of their bounding box, in cells) are dropped,
    and so are clusters with no reachable cell. Clusters longer than
    ``max_length_cells`` are split (:func:`split_cluster`). The order is
    deterministic (by the clusters' first cell in ``[ix, iy]`` scan order).
    ``frontier`` gives the frontier cells when they are not :func:`frontier_mask` of
    ``states`` (a piece of a larger map, whose edge cells have neighbours beyond it).
    """
    if frontier is None:
        frontier = frontier_mask(states)
    labels, n = ndimage.label(frontier, structure=_EIGHT)
    if n == 0:
        return []
    out = []
    for i, sl in enumerate(ndimage.find_objects(labels), start=1):
        # the bounding box gives the length without touching the cells: most clusters
        # on a real map are specks next to unobserved pockets and stop here
        length = float(np.hypot(sl[0].stop - sl[0].start, sl[1].stop - sl[1].start))
        if length < min_length_cells:
            continue
        xs, ys = np.nonzero(labels[sl] == i)
        xs = xs + sl[0].start
        ys = ys + sl[1].start
        pieces = [(xs, ys)]
        # a cluster the robot cannot reach anywhere has no representative: not worth cutting
        if length > max_length_cells and reachable[xs, ys].any():
            pieces = split_cluster(xs, ys, max_length_cells)
        for px, py in pieces:
            piece_length = float(np.hypot(np.ptp(px) + 1, np.ptp(py) + 1))
            out.append(
                FrontierCluster(
                    np.stack([px, py], axis=1), _representative(px, py, reachable), piece_length
                )
            )
    return out


def _representative(xs: np.ndarray, ys: np.ndarray, reachable: np.ndarray):
    ok = reachable[xs, ys]
    if not ok.any():
        return None
    cx, cy = xs.mean(), ys.mean()
    rx, ry = xs[ok], ys[ok]
    d2 = (rx - cx) ** 2 + (ry - cy) ** 2
    j = np.lexsort((ry, rx, d2))[0]
    return (int(rx[j]), int(ry[j]))


def split_cluster(
    xs: np.ndarray, ys: np.ndarray, max_length_cells: float
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Cut one 8-connected cluster into connected pieces about ``max_length_cells`` long.

    Cells are ordered by their distance along the cluster (8-connected path length)
    from its cell farthest from the centroid, cut into bands of ``max_length_cells``,
    and each band is split into its connected parts (a ring's band has two).

    Examples
    --------
    A straight frontier of 25 cells cut into pieces of at most 10 cells:

    >>> xs, ys = np.arange(25), np.zeros(25, int)
    >>> [len(px) for px, _ in split_cluster(xs, ys, 10)]
    [10, 10, 5]
    """
    from vlmnav.perception.geodesic import GridGraph

    x0, y0 = xs.min(), ys.min()
    mask = np.zeros((np.ptp(xs) + 1, np.ptp(ys) + 1), bool)
    mask[xs - x0, ys - y0] = True
    # GridGraph forbids diagonal steps past a blocked corner, which would cut a diagonal
    # line of frontier cells apart; walking on the cluster grown by one cell keeps it
    # connected, at the price of shortcuts of at most a cell.
    d2c = (xs - xs.mean()) ** 2 + (ys - ys.mean()) ** 2
    start = int(np.lexsort((ys, xs, -d2c))[0])
    graph = GridGraph(ndimage.binary_dilation(mask, structure=_EIGHT) | mask)
    along = graph.distances([(xs[start] - x0, ys[start] - y0)])[xs - x0, ys - y0]
    band = np.floor(along / max_length_cells).astype(int)
    pieces = []
    for b in np.unique(band):
        sel = band == b
        sub = np.zeros_like(mask)
        sub[xs[sel] - x0, ys[sel] - y0] = True
        labels, n = ndimage.label(sub, structure=_EIGHT)
        for k in range(1, n + 1):
            px, py = np.nonzero(labels == k)
            pieces.append((px + x0, py + y0))
    pieces.sort(key=lambda p: (int(p[0].min()), int(p[1][p[0] == p[0].min()].min())))
    return pieces
