"""Occupancy grids in 2D and 3D, and the conventions every module keeps.

Conventions (the only place they are written down):

* Cell states are small unsigned integers: ``UNKNOWN = 0``, ``FREE = 1``,
  ``OCCUPIED = 2`` (:class:`CellState`), stored as ``uint8``.
* Arrays are indexed **x first**: a 2D grid is ``states[ix, iy]`` with shape
  ``(nx, ny)``, a 3D grid ``states[ix, iy, iz]`` with shape ``(nx, ny, nz)``,
  exactly like the voxel ``.npz`` files. ``ix`` grows with world x, ``iy``
  with world y, ``iz`` with world z.
* ``origin`` is the world position of the **corner** of cell ``(0, 0[, 0])``,
  so the centre of cell ``i`` along an axis is ``origin + (i + 0.5) * resolution``.
* Pictures (PGM maps, rendered VLM maps) have **row 0 at the top = max y**:
  ``row = ny - 1 - iy`` and ``col = ix``. Conversion happens only when an image is
  read, written or drawn (:func:`to_image_order`, :func:`from_image_order`).

>>> import numpy as np
>>> g = Grid2D(np.full((4, 3), CellState.FREE, np.uint8), resolution=0.5, origin=(1.0, 2.0))
>>> g.world_to_cell((1.6, 2.1))
(1, 0)
>>> g.cell_to_world((1, 0))
(1.75, 2.25)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from vlmnav.errors import MapError, PoseError


class CellState(IntEnum):
    """State of one grid cell or voxel."""

    UNKNOWN = 0
    FREE = 1
    OCCUPIED = 2


UNKNOWN, FREE, OCCUPIED = CellState.UNKNOWN, CellState.FREE, CellState.OCCUPIED


def stacked_states(stack: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Over the first axis of a stack of cell states (a voxel column's band, the cells of a
    block): where any is occupied, and how many are free where none is.

    States are ordered, UNKNOWN 0 < FREE 1 < OCCUPIED 2, so a maximum and a sum do it, which
    numpy reduces much faster than compares. Where a stack holds an occupied cell its free
    count is not defined.

    >>> s = np.array([[FREE, FREE, UNKNOWN], [FREE, OCCUPIED, UNKNOWN]], np.uint8)
    >>> occupied, free = stacked_states(s)
    >>> occupied.tolist(), free[~occupied].tolist()
    ([False, True, False], [2, 0])
    """
    occupied = stack.max(axis=0, initial=UNKNOWN) == OCCUPIED
    free = stack.sum(axis=0, dtype=np.uint16 if stack.shape[0] > 255 else np.uint8)
    return occupied, free


def _check_states(states: object, ndim: int) -> np.ndarray:
    if not isinstance(states, np.ndarray):
        raise MapError(f"grid states must be a numpy array, got {type(states).__name__}")
    if states.ndim != ndim:
        raise MapError(f"grid states must have {ndim} dimensions, got shape {states.shape}")
    if min(states.shape) == 0:
        raise MapError(f"grid states must not be empty, got shape {states.shape}")
    if states.dtype != np.uint8 and not np.issubdtype(states.dtype, np.integer):
        raise MapError(
            f"grid states must be integers 0 (unknown), 1 (free), 2 (occupied), got dtype {states.dtype}"
        )
    # checked before the cast to uint8, which would wrap 258 to 2 and -1 to 255
    lowest, highest = (0, int(states.max())) if states.dtype == np.uint8 else (int(states.min()), int(states.max()))
    if lowest < 0 or highest > OCCUPIED:
        raise MapError(
            "grid states must be 0 (unknown), 1 (free) or 2 (occupied), "
            f"found {lowest if lowest < 0 else highest}"
        )
    return states if states.dtype == np.uint8 else states.astype(np.uint8)


#: The finest resolution a grid may have, in metres (occupancy maps come at 0.01-0.2 m).
MIN_RESOLUTION_M = 1e-3


def _check_resolution(resolution: object) -> float:
    try:
        r = float(resolution)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise MapError(f"resolution must be a number, got {resolution!r}") from None
    if not math.isfinite(r) or r <= 0:
        raise MapError(f"resolution must be a finite positive number of metres, got {resolution!r}")
    if r < MIN_RESOLUTION_M:
        raise MapError(
            f"resolution {r:g} m is finer than {MIN_RESOLUTION_M:g} m: the planner works on the map's own "
            "cells, millions of them per square metre at that resolution; resample the map"
        )
    return r


def _check_origin(origin: object, n: int) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in origin)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise MapError(f"origin must be {n} numbers, got {origin!r}") from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise MapError(f"origin must be {n} finite numbers, got {origin!r}")
    return values


@dataclass(frozen=True, eq=False)
class Grid2D:
    """A 2D occupancy grid: ``states[ix, iy]``, ``resolution`` metres per cell, ``origin`` (x, y)."""

    states: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "states", _check_states(self.states, 2))
        object.__setattr__(self, "resolution", _check_resolution(self.resolution))
        object.__setattr__(self, "origin", _check_origin(self.origin, 2))

    @property
    def shape(self) -> tuple[int, int]:
        return self.states.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """World bounds ``(x_min, x_max, y_min, y_max)``."""
        nx, ny = self.shape
        x0, y0 = self.origin
        return (x0, x0 + nx * self.resolution, y0, y0 + ny * self.resolution)

    def world_to_cell(self, xy: Sequence[float]) -> tuple[int, int]:
        """Cell ``(ix, iy)`` containing world point ``xy`` (may lie outside the grid)."""
        x, y = finite_xy(xy)
        return (
            math.floor((x - self.origin[0]) / self.resolution),
            math.floor((y - self.origin[1]) / self.resolution),
        )

    def cell_to_world(self, cell: Sequence[int]) -> tuple[float, float]:
        """World coordinates of the centre of cell ``(ix, iy)``."""
        return (
            self.origin[0] + (cell[0] + 0.5) * self.resolution,
            self.origin[1] + (cell[1] + 0.5) * self.resolution,
        )

    def contains_cell(self, cell: Sequence[int]) -> bool:
        return 0 <= cell[0] < self.shape[0] and 0 <= cell[1] < self.shape[1]

    def cell_of(self, xy: Sequence[float], what: str = "point") -> tuple[int, int]:
        """Like :meth:`world_to_cell` but raises :class:`PoseError` outside the grid."""
        cell = self.world_to_cell(xy)
        if not self.contains_cell(cell):
            x0, x1, y0, y1 = self.extent
            raise PoseError(
                f"{what} ({xy[0]:g}, {xy[1]:g}) is outside the map "
                f"(x in [{x0:g}, {x1:g}), y in [{y0:g}, {y1:g}))"
            )
        return cell

    def with_states(self, states: np.ndarray) -> Grid2D:
        """Same geometry, other states."""
        return Grid2D(states, self.resolution, self.origin)


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """A 3D occupancy grid: ``states[ix, iy, iz]``, cubic voxels, ``origin`` (x, y, z)."""

    states: np.ndarray
    resolution: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "states", _check_states(self.states, 3))
        object.__setattr__(self, "resolution", _check_resolution(self.resolution))
        object.__setattr__(self, "origin", _check_origin(self.origin, 3))

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.states.shape  # type: ignore[return-value]

    def footprint(self) -> Grid2D:
        """An all-unknown 2D grid with this grid's x-y geometry."""
        return Grid2D(
            np.zeros(self.shape[:2], np.uint8), self.resolution, (self.origin[0], self.origin[1])
        )

    def z_of_layer(self, iz: int) -> float:
        """World z of the centre of layer ``iz``."""
        return self.origin[2] + (iz + 0.5) * self.resolution

    def band_layers(self, z_min: float, z_max: float) -> tuple[int, int]:
        """Layers ``(lo, hi)``, ``lo <= iz < hi``, of this grid's lattice whose centres lie
        in ``[z_min, z_max]``, not cut to the array: layers below 0 or from ``nz`` on are
        part of the band the grid holds nothing of (unobserved).

        >>> import numpy as np
        >>> VoxelGrid(np.zeros((1, 1, 11), np.uint8), 0.1).band_layers(1.0, 2.0)
        (10, 20)
        """
        _check_band(z_min, z_max)
        lo = math.ceil((z_min - self.origin[2]) / self.resolution - 0.5 - 1e-9)
        hi = math.floor((z_max - self.origin[2]) / self.resolution - 0.5 + 1e-9)
        return lo, max(hi + 1, lo)

    def layers_in_band(self, z_min: float, z_max: float) -> slice:
        """Layers of the array whose centres lie in ``[z_min, z_max]`` (the part of
        :meth:`band_layers` the array holds); :class:`MapError` when there is none."""
        nz = self.shape[2]
        lo, hi = self.band_layers(z_min, z_max)
        lo, hi = max(lo, 0), min(hi, nz) - 1
        if hi < lo:
            top = self.origin[2] + nz * self.resolution
            inside = z_min < top and z_max > self.origin[2]
            why = (
                f"it lies between two layers' centres, {self.resolution:g} m apart: widen it"
                if inside else f"the grid spans z in [{self.origin[2]:g}, {top:g}] m"
            )
            raise MapError(f"height band [{z_min:g}, {z_max:g}] m holds no voxel layer of this grid ({why})")
        return slice(lo, hi + 1)


def _check_band(z_min: float, z_max: float) -> None:
    if not (math.isfinite(z_min) and math.isfinite(z_max)):
        raise MapError(f"a height band must be finite, got [{z_min:g}, {z_max:g}] m")


def finite_xy(xy: Sequence[float], what: str = "a position") -> tuple[float, float]:
    """``(x, y)`` of a point given as a sequence of numbers (more entries, a z, are ignored),
    as floats; :class:`PoseError`, naming ``what``, when it is not one or not finite.

    >>> finite_xy((1, 2.5))
    (1.0, 2.5)
    >>> finite_xy(None, "robot_xy")
    Traceback (most recent call last):
    ...
    vlmnav.errors.PoseError: robot_xy must be two numbers (x, y), got None
    """
    try:
        if isinstance(xy, (str, bytes)):  # "12" would give (1.0, 2.0)
            raise TypeError
        x, y = float(xy[0]), float(xy[1])
    except (TypeError, ValueError, IndexError, KeyError):
        raise PoseError(f"{what} must be two numbers (x, y), got {xy!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PoseError(f"{what} must be finite, got {xy!r}")
    return x, y


def to_image_order(states: np.ndarray) -> np.ndarray:
    """``[ix, iy]`` array to picture order ``[row, col]`` with row 0 = max y."""
    return np.ascontiguousarray(states.T[::-1])


def from_image_order(image: np.ndarray) -> np.ndarray:
    """Picture order ``[row, col]`` (row 0 = max y) to ``[ix, iy]``."""
    return np.ascontiguousarray(image[::-1].T)
