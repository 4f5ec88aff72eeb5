"""Frontier cells, their clusters and one representative cell per cluster.

* A *frontier cell* is a free cell with at least one unknown 8-neighbour
  (cells outside the map count as unknown).
* *Clusters* are the 8-connected groups of frontier cells.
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
    states: np.ndarray, reachable: np.ndarray, min_length_cells: float = 0.0
) -> list[FrontierCluster]:
    """Cluster the frontier of ``states`` and pick each cluster's representative.

    ``reachable`` marks the cells the robot's centre can reach; clusters shorter than
    ``min_length_cells`` (the diagonal of their bounding box, in cells) are dropped,
    and so are clusters with no reachable cell. The order is deterministic
    (by the clusters' first cell in ``[ix, iy]`` scan order).
    """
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
        ok = reachable[xs, ys]
        rep = None
        if ok.any():
            cx, cy = xs.mean(), ys.mean()
            rx, ry = xs[ok], ys[ok]
            d2 = (rx - cx) ** 2 + (ry - cy) ** 2
            j = np.lexsort((ry, rx, d2))[0]
            rep = (int(rx[j]), int(ry[j]))
        out.append(FrontierCluster(np.stack([xs, ys], axis=1), rep, length))
    return out
