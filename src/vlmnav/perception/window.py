"""The map window the VLM sees, down-sampled by an integer factor (paper eq. 1).

With grid resolution ``r`` the factor is ``k = max(1, round(S_m / (S_cells r)))``
and the window spans ``k S_cells`` full-resolution cells per side. A ``k x k``
block is occupied if any of its cells is occupied (walls never vanish), else
free if at least ``free_fraction`` of it is free, else unknown. Cells outside
the map count as unknown.

The window's blocks sit on the lattice of multiples of ``k`` from the map's
corner, so consecutive windows of a moving robot share their blocks.

>>> import numpy as np
>>> from vlmnav.maps.grid import Grid2D, FREE
>>> g = Grid2D(np.full((100, 100), FREE, np.uint8), resolution=0.1)
>>> w = robot_window(g, robot_cell=(50, 50), size_cells=10, size_m=4.0)
>>> w.k, w.grid.shape, w.cell0          # 50 - 20 cells, rounded to the lattice of 4
(4, (10, 10), (32, 32))
>>> w.rc_of_cell((50, 50))             # block (4, 4): row 9 - 4, column 4
(5, 4)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vlmnav.errors import MapError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, stacked_states, to_image_order


def downsample_factor(size_m: float, size_cells: int, resolution: float) -> int:
    """The paper's ``k = max(1, round(S_m / (S_cells r)))``.

    >>> downsample_factor(24.0, 60, 0.1), downsample_factor(24.0, 60, 0.2), downsample_factor(5.0, 60, 0.1)
    (4, 2, 1)
    """
    return max(1, round(size_m / (size_cells * resolution)))


@dataclass(frozen=True, eq=False)
class MapWindow:
    """A down-sampled square window of a 2D map.

    ``grid`` is the coarse map (``size_cells x size_cells`` cells of ``k r`` metres,
    ``[ix, iy]`` order like every grid); ``cell0`` is the full-resolution cell at the
    window's lower-left corner (it may lie outside the map). VLM positions are
    ``(row, col)`` with row 0 at the top.
    """

    grid: Grid2D
    k: int
    cell0: tuple[int, int]

    @property
    def size_cells(self) -> int:
        return self.grid.shape[0]

    @property
    def size_m(self) -> float:
        return self.size_cells * self.grid.resolution

    def image(self) -> np.ndarray:
        """Coarse states in picture order ``[row, col]``, row 0 = max y."""
        return to_image_order(self.grid.states)

    def block_of_cell(self, cell) -> tuple[int, int]:
        """Coarse ``(bx, by)`` of a full-resolution cell (may be outside the window)."""
        return (cell[0] - self.cell0[0]) // self.k, (cell[1] - self.cell0[1]) // self.k

    def contains_cell(self, cell) -> bool:
        bx, by = self.block_of_cell(cell)
        return 0 <= bx < self.size_cells and 0 <= by < self.size_cells

    def rc_of_cell(self, cell) -> tuple[int, int]:
        """``(row, col)`` on the VLM map of a full-resolution cell, clipped to the window."""
        bx, by = self.block_of_cell(cell)
        n = self.size_cells
        bx, by = min(max(bx, 0), n - 1), min(max(by, 0), n - 1)
        return n - 1 - by, bx

    def rc_of_world(self, xy) -> tuple[int, int]:
        bx, by = self.grid.world_to_cell(xy)
        n = self.size_cells
        return n - 1 - min(max(by, 0), n - 1), min(max(bx, 0), n - 1)

    def world_of_rc(self, rc) -> tuple[float, float]:
        """World centre of the block at ``(row, col)``."""
        row, col = rc
        return self.grid.cell_to_world((col, self.size_cells - 1 - row))

    def world_bounds(self) -> tuple[float, float, float, float]:
        return self.grid.extent


def block_stack(cells: np.ndarray, k: int) -> np.ndarray:
    """The ``k x k`` blocks of a 2D array (each side a multiple of ``k``) as an array
    ``(k * k, nx // k, ny // k)``: the cells of block ``(i, j)`` are ``out[:, i, j]``.

    Reducing it over its first axis is many times faster than reducing the blocks over
    two inner axes, which is why it is a copy, in this order.

    >>> a = np.arange(16).reshape(4, 4)
    >>> block_stack(a, 2).max(axis=0).tolist()
    [[5, 7], [13, 15]]
    """
    nx, ny = cells.shape
    return np.ascontiguousarray(
        cells.reshape(nx // k, k, ny // k, k).transpose(1, 3, 0, 2)
    ).reshape(k * k, nx // k, ny // k)


def downsample(grid: Grid2D, cell0: tuple[int, int], k: int, size_cells: int,
               free_fraction: float = 0.5) -> MapWindow:
    """Cut the window with lower-left full-resolution cell ``cell0`` and down-sample it."""
    span = k * size_cells
    nx, ny = grid.shape
    # the part of the map inside the window; everything else stays unknown
    x0, y0 = cell0
    xs, xe = max(x0, 0), min(x0 + span, nx)
    ys, ye = max(y0, 0), min(y0 + span, ny)
    full = np.full((span, span), UNKNOWN, np.uint8)
    if xs < xe and ys < ye:
        full[xs - x0 : xe - x0, ys - y0 : ye - y0] = grid.states[xs:xe, ys:ye]
    occupied, free_count = stacked_states(block_stack(full, k))
    free = free_count >= free_fraction * k * k - 1e-9
    coarse = np.full((size_cells, size_cells), UNKNOWN, np.uint8)
    coarse[free] = FREE
    coarse[occupied] = OCCUPIED
    origin = (grid.origin[0] + x0 * grid.resolution, grid.origin[1] + y0 * grid.resolution)
    return MapWindow(Grid2D(coarse, grid.resolution * k, origin), k, (x0, y0))


def _aligned(start: float, k: int) -> int:
    return int(k * math.floor(start / k + 0.5))


def robot_window(grid: Grid2D, robot_cell, size_cells: int = 60, size_m: float = 24.0,
                 free_fraction: float = 0.5) -> MapWindow:
    """Window centred on the robot (the paper's choice)."""
    k = downsample_factor(size_m, size_cells, grid.resolution)
    half = k * size_cells / 2
    cell0 = (_aligned(robot_cell[0] - half, k), _aligned(robot_cell[1] - half, k))
    return downsample(grid, cell0, k, size_cells, free_fraction)


def fit_window(grid: Grid2D, cells, size_cells: int = 60, size_m: float = 24.0,
               free_fraction: float = 0.5) -> MapWindow:
    """Window that shows the given cells (robot, goal) and all known cells of the map.

    ``k`` is at least the paper's factor, larger when the content does not fit.
    """
    if size_cells < 2:  # a block of slack must fit beside the content
        raise MapError(f"a fitted window needs at least 2 cells a side, got {size_cells}")
    known = np.nonzero(grid.states != UNKNOWN)
    xs = [int(c[0]) for c in cells] + ([int(known[0].min()), int(known[0].max())] if known[0].size else [])
    ys = [int(c[1]) for c in cells] + ([int(known[1].min()), int(known[1].max())] if known[1].size else [])
    lo_x, hi_x, lo_y, hi_y = min(xs), max(xs), min(ys), max(ys)
    extent = max(hi_x - lo_x, hi_y - lo_y) + 1
    k = max(downsample_factor(size_m, size_cells, grid.resolution), math.ceil(extent / size_cells))
    # one block of slack, so alignment to the lattice never pushes content out
    while k * size_cells < extent + k:
        k += 1
    half = k * size_cells / 2
    cx, cy = (lo_x + hi_x + 1) / 2, (lo_y + hi_y + 1) / 2
    cell0 = (_aligned(cx - half, k), _aligned(cy - half, k))
    return downsample(grid, cell0, k, size_cells, free_fraction)
