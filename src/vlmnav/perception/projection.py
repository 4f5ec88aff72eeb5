"""3D occupancy to the 2D map the planner reasons on (docs/how-it-works.md, stage 1).

Two steps, each a plain function:

1. :func:`flatten_band` -- a 2D cell is *occupied* if any voxel of the robot's
   height band is occupied, *free* if none is and at least ``min_free_fraction``
   of the band was observed free, else *unknown*. Layers of the band above or
   below the voxel array count as unobserved.
2. :func:`reachable_map` -- the robot's centre may stand on *passable* cells:
   known free and farther than the robot radius from every occupied cell. The
   passable cells connected to the robot form its reachable region (4-connected,
   which equals 8-connected without corner cutting). Known-free cells the robot's
   body can cover from there stay free; every other free cell becomes unknown.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage

from vlmnav.errors import ConfigError, PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, VoxelGrid, stacked_states
from vlmnav.maps.visibility import segments_clear

_FOUR = ndimage.generate_binary_structure(2, 1)


def flatten_band(
    voxels: VoxelGrid, z_min: float, z_max: float, min_free_fraction: float = 0.5
) -> Grid2D:
    """Collapse the voxels whose centres lie in ``[z_min, z_max]`` to a 2D map.

    The fraction ``min_free_fraction`` is of the whole band: its layers above or below
    the array are unobserved, as they would be in the same grid made taller with
    unknown voxels. :class:`~vlmnav.errors.MapError` when no layer of the array lies
    in the band.

    Examples
    --------
    A table top at 0.8 m: a ground robot sweeping 0.0-0.5 m fits under it,
    a robot sweeping 0.0-1.2 m does not.

    >>> import numpy as np
    >>> s = np.full((1, 1, 12), FREE, np.uint8)
    >>> s[0, 0, 8] = OCCUPIED
    >>> v = VoxelGrid(s, 0.1)
    >>> int(flatten_band(v, 0.0, 0.5).states[0, 0]) == FREE
    True
    >>> int(flatten_band(v, 0.0, 1.2).states[0, 0]) == OCCUPIED
    True

    The grid is 1.2 m tall: of a 0.0-2.0 m band (20 layers) it holds 12, more than
    half, observed free in a column without the table; of a 0.0-3.0 m band (30)
    too few:

    >>> s[0, 0, 8] = FREE
    >>> [int(flatten_band(v, 0.0, z).states[0, 0]) == FREE for z in (2.0, 3.0)]
    [True, False]
    """
    if not 0 < min_free_fraction <= 1:
        # 0 or less would show never-seen columns as free
        raise ConfigError(f"min_free_fraction must be in (0, 1], got {min_free_fraction!r}")
    # z first and contiguous: numpy reduces over a leading axis many times faster. Two
    # copies (the band's bytes of each column, then their transpose) beat one strided one.
    nx, ny = voxels.shape[:2]
    columns = np.ascontiguousarray(voxels.states[:, :, voxels.layers_in_band(z_min, z_max)])
    band = np.ascontiguousarray(columns.reshape(nx * ny, -1).T).reshape(-1, nx, ny)
    occupied, free_count = stacked_states(band)
    lo, hi = voxels.band_layers(z_min, z_max)  # the whole band, the array's part or not
    free_enough = free_count >= min_free_fraction * (hi - lo) - 1e-9
    states = np.full(occupied.shape, UNKNOWN, np.uint8)
    states[free_enough] = FREE
    states[occupied] = OCCUPIED
    return Grid2D(states, voxels.resolution, voxels.origin[:2])


def disk(radius_cells: float) -> np.ndarray:
    """Boolean disk of cells whose centres lie within ``radius_cells`` of the centre."""
    # the same tolerance as the membership test: 0.3 / 0.05 is 5.999999999999999
    r = int(np.floor(radius_cells + 1e-9))
    y, x = np.mgrid[-r : r + 1, -r : r + 1]
    return x * x + y * y <= radius_cells * radius_cells + 1e-9


def dilate_disk(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """Cells whose centre lies within ``radius_cells`` of a ``True`` cell's centre.

    The same result as ``ndimage.binary_dilation(mask, structure=disk(radius_cells))``,
    about ten times faster: the disk is a stack of horizontal segments, each a 1D
    maximum filter, ORed together with shifts.

    >>> m = np.zeros((5, 5), bool); m[2, 2] = True
    >>> dilate_disk(m, 2.0).astype(int)
    array([[0, 0, 1, 0, 0],
           [0, 1, 1, 1, 0],
           [1, 1, 1, 1, 1],
           [0, 1, 1, 1, 0],
           [0, 0, 1, 0, 0]])
    """
    R = int(np.floor(radius_cells + 1e-9))
    if R == 0:
        return mask.astype(bool, copy=True)
    u = mask.view(np.uint8) if mask.dtype == bool else (mask != 0).view(np.uint8)
    nx = mask.shape[0]
    out = np.zeros(mask.shape, bool)
    segments: dict[int, np.ndarray] = {}
    for dx in range(-R, R + 1):
        if abs(dx) >= nx:  # a shift past the whole mask adds nothing
            continue
        a = int(np.floor(np.sqrt(max(radius_cells * radius_cells - dx * dx, 0.0)) + 1e-9))
        if a not in segments:
            segments[a] = ndimage.maximum_filter1d(u, 2 * a + 1, axis=1, mode="constant").view(bool)
        seg = segments[a]
        # out[x] |= seg[x - dx]
        if dx >= 0:
            out[dx:] |= seg[: nx - dx]
        else:
            out[: nx + dx] |= seg[-dx:]
    return out


def passable_cells(grid: Grid2D, radius_m: float) -> np.ndarray:
    """Known-free cells whose centre is more than ``radius_m`` from every occupied cell's centre."""
    near = dilate_disk(grid.states == OCCUPIED, radius_m / grid.resolution)
    return (grid.states == FREE) & ~near


@dataclass(frozen=True, eq=False)
class ReachableMap:
    """The planner's 2D map and the robot's reachable region on it.

    ``grid`` shows reachable free space as free, everything unreachable as unknown,
    walls as occupied. ``passable`` marks where the robot's centre can go (connected
    to ``robot_cell``).
    """

    grid: Grid2D
    passable: np.ndarray
    robot_cell: tuple[int, int]
    radius_m: float

    def reachable_near(self, cell) -> tuple[int, int] | None:
        """The reachable cell nearest ``cell`` within the robot radius plus two cells from
        which the straight line to ``cell`` crosses no wall, or ``None``: where the robot
        can get to a point that lies too close to a wall for its centre (a goal by a wall,
        the projection K on one) -- not to one behind the wall."""
        radius = self.radius_m / self.grid.resolution + 2
        xs, ys, near = disk_around(self.passable.shape, cell, radius)
        found = np.argwhere(self.passable[xs, ys] & near)
        if not len(found):
            return None
        # the lines are checked on the disk's whole box: ``cell`` may lie off the map
        # (a goal beyond a growing map's edge), where nothing is a wall
        half = _cached_disk(float(radius)).shape[0] // 2
        box = tuple(slice(int(c) - half, int(c) + half + 1) for c in cell[:2])
        found = found + (xs.start - box[0].start, ys.start - box[1].start)
        local = np.array([half, half])
        d2 = ((found - local) ** 2).sum(axis=1)
        found = found[np.lexsort((found[:, 1], found[:, 0], d2))]
        open_ = crop_padded(self.grid.states != OCCUPIED, box, True)
        clear = np.flatnonzero(segments_clear(open_, local + 0.5, found + 0.5))
        if not len(clear):
            return None
        x, y = found[clear[0]]
        return int(x + box[0].start), int(y + box[1].start)


def reachable_map(
    grid: Grid2D, robot_xy: tuple[float, float], radius_m: float, snap_m: float | None = None
) -> ReachableMap:
    """Restrict a 2D map to what the robot can reach from ``robot_xy``.

    The robot's own footprint is known free (the robot stands there), so unknown
    cells within its radius are treated as free. A robot whose centre is closer than
    its radius to a wall is moved to the nearest passable cell within ``snap_m``
    (default: the radius plus one cell) so that a noisy map does not strand it.

    Raises
    ------
    PoseError
        If the robot is outside the map, on an occupied cell, or has no passable
        cell within ``snap_m``.
    """
    robot_cell = grid.cell_of(robot_xy, "robot")
    if grid.states[robot_cell] == OCCUPIED:
        raise PoseError(
            f"robot ({robot_xy[0]:g}, {robot_xy[1]:g}) is inside an obstacle (cell {robot_cell})"
        )
    r_cells = radius_m / grid.resolution
    # Everything outside the known cells' bounding box (plus the robot and a margin of the
    # radius) is unknown and stays so: work on that crop only. Growing maps of a large
    # building are mostly unknown, and this keeps the cost proportional to what is known.
    crop = _known_box(grid.states, robot_cell, int(np.ceil(r_cells)) + 2)
    off = (crop[0].start, crop[1].start)
    states = grid.states[crop].copy()
    local = (robot_cell[0] - off[0], robot_cell[1] - off[1])
    # the robot's own footprint is free
    xs, ys, body_disk = disk_around(states.shape, local, r_cells)
    states[xs, ys][body_disk & (states[xs, ys] == UNKNOWN)] = FREE
    passable = passable_cells(Grid2D(states, grid.resolution), radius_m)
    if not passable[local]:
        snap_cells = (snap_m if snap_m is not None else radius_m + grid.resolution) / grid.resolution
        snapped = nearest_true(passable, local, snap_cells)
        if snapped is None:
            raise PoseError(
                f"robot ({robot_xy[0]:g}, {robot_xy[1]:g}) has no room: no cell within "
                f"{snap_cells * grid.resolution:g} m of it is farther than the robot radius "
                "from the walls"
            )
        local = snapped
    labels, _ = ndimage.label(passable, structure=_FOUR)
    reach_crop = labels == labels[local]
    body = dilate_disk(reach_crop, r_cells) & (states == FREE)
    out = np.full(grid.shape, UNKNOWN, np.uint8)
    out[crop] = np.where(states == OCCUPIED, OCCUPIED, np.where(body, FREE, UNKNOWN))
    reach = np.zeros(grid.shape, bool)
    reach[crop] = reach_crop
    robot_cell = (int(local[0] + off[0]), int(local[1] + off[1]))
    return ReachableMap(grid.with_states(out), reach, robot_cell, radius_m)


def bounding_box(mask: np.ndarray, margin: int = 0) -> tuple[slice, slice] | None:
    """Slices of the smallest box holding every ``True`` cell of a 2D ``mask``, grown by
    ``margin`` cells and cut to the array; ``None`` when no cell is ``True``.

    >>> m = np.zeros((6, 5), bool); m[2, 1] = m[3, 3] = True
    >>> bounding_box(m), bounding_box(m, margin=2)
    ((slice(2, 4, None), slice(1, 4, None)), (slice(0, 6, None), slice(0, 5, None)))
    """
    xs = np.flatnonzero(mask.any(axis=1))
    if not xs.size:
        return None
    ys = np.flatnonzero(mask.any(axis=0))
    return (
        slice(max(int(xs[0]) - margin, 0), min(int(xs[-1]) + margin + 1, mask.shape[0])),
        slice(max(int(ys[0]) - margin, 0), min(int(ys[-1]) + margin + 1, mask.shape[1])),
    )


def _known_box(states: np.ndarray, cell, margin: int) -> tuple[slice, slice]:
    """Bounding box of the known cells and ``cell``, grown by ``margin``, cut to the grid."""
    known = bounding_box(states != UNKNOWN)
    lo = [int(cell[0]), int(cell[1])]
    hi = [int(cell[0]) + 1, int(cell[1]) + 1]
    if known is not None:
        lo = [min(lo[i], known[i].start) for i in (0, 1)]
        hi = [max(hi[i], known[i].stop) for i in (0, 1)]
    return (
        slice(max(lo[0] - margin, 0), min(hi[0] + margin, states.shape[0])),
        slice(max(lo[1] - margin, 0), min(hi[1] + margin, states.shape[1])),
    )


def disk_around(shape, cell, radius_cells: float) -> tuple[slice, slice, np.ndarray]:
    """The part of a grid of ``shape`` near ``cell``: slices, and the disk of
    ``radius_cells`` around ``cell`` cut to them.

    >>> xs, ys, near = disk_around((10, 10), (0, 5), 1.0)
    >>> (xs, ys, near.astype(int).tolist())
    (slice(0, 2, None), slice(4, 7, None), [[1, 1, 1], [0, 1, 0]])
    """
    d = _cached_disk(float(radius_cells))
    r = d.shape[0] // 2
    x0, y0 = int(cell[0]) - r, int(cell[1]) - r
    # ``cell`` may lie off the grid: the slices are then cut to it, empty if need be
    xs = _cut(x0, x0 + 2 * r + 1, shape[0])
    ys = _cut(y0, y0 + 2 * r + 1, shape[1])
    return xs, ys, d[xs.start - x0 : xs.stop - x0, ys.start - y0 : ys.stop - y0]


def _cut(start: int, stop: int, n: int) -> slice:
    start = min(max(start, 0), n)
    return slice(start, min(max(stop, start), n))


def crop_padded(array: np.ndarray, part: tuple[slice, slice], fill) -> np.ndarray:
    """``array[part]`` of a 2D array for slices that may run past its edges (negative
    starts count from 0, not from the end): ``fill`` where they do.

    >>> crop_padded(np.arange(6).reshape(2, 3), (slice(-1, 2), slice(1, 5)), -1).tolist()
    [[-1, -1, -1, -1], [1, 2, -1, -1], [4, 5, -1, -1]]
    """
    (x0, x1), (y0, y1) = (part[0].start, part[0].stop), (part[1].start, part[1].stop)
    out = np.full((max(x1 - x0, 0), max(y1 - y0, 0)), fill, array.dtype)
    xs, ys = _cut(x0, x1, array.shape[0]), _cut(y0, y1, array.shape[1])
    out[xs.start - x0 : xs.stop - x0, ys.start - y0 : ys.stop - y0] = array[xs, ys]
    return out


@lru_cache(maxsize=64)
def _cached_disk(radius_cells: float) -> np.ndarray:
    d = disk(radius_cells)
    d.setflags(write=False)
    return d


def nearest_true(mask: np.ndarray, cell, max_cells: float) -> tuple[int, int] | None:
    """Nearest ``True`` cell of ``mask`` to ``cell`` within ``max_cells`` cells (ties: lowest index)."""
    r = int(np.ceil(max_cells)) + 1
    xs, ys = _cut(cell[0] - r, cell[0] + r + 1, mask.shape[0]), _cut(cell[1] - r, cell[1] + r + 1, mask.shape[1])
    x0, y0 = xs.start, ys.start
    sub = mask[xs, ys]
    xs, ys = np.nonzero(sub)
    if len(xs) == 0:
        return None
    d2 = (xs + x0 - cell[0]) ** 2 + (ys + y0 - cell[1]) ** 2
    order = np.lexsort((ys, xs, d2))
    i = order[0]
    if d2[i] > max_cells**2 + 1e-9:
        return None
    return int(xs[i] + x0), int(ys[i] + y0)
