"""Line of sight on occupancy grids: what a range sensor at a point sees.

A 2D sensor casts rays in every direction and walks each one **exactly**
through the cells it crosses: the ray's crossings with the grid lines, taken
in order, so no sampling step can jump over the corner of a wall. A ray ends
on the first blocking cell it enters (that cell is seen: it is the return),
at the sensor's range, or at the edge of the grid. A cell counts as within
range when its centre is within range.

A 3D LiDAR casts ``rings`` rays per azimuth, evenly spread over a vertical
field of view. Horizontally each ray visits every column it crosses (steps of a
voxel, and between two steps the column beside the corner it passes, when it
moves diagonally); in height a step's layer is where the ray is at the step
(half a voxel of horizontal travel apart). All
rings of an azimuth visit the same columns, and each column's voxels are
packed into one 32- or 64-bit word (grids of up to 64 layers; taller ones look each
voxel up, more slowly), so a ray's step is a bit test. All rays of a scan are processed at
once with numpy.

Positions are in **cell units** in the ``*_cells`` functions: cell ``(i, j)``
covers ``[i, i + 1) x [j, j + 1)``, so its centre is ``(i + 0.5, j + 0.5)``.
The ``observe_*`` and ``*_scan_*`` functions take world coordinates and a
:class:`~vlmnav.maps.grid.Grid2D` / :class:`~vlmnav.maps.grid.VoxelGrid`.

>>> import numpy as np
>>> wall = np.zeros((9, 3), bool); wall[5, :] = True     # a wall across x = 5
>>> seen = visible_cells_2d(wall, (1.5, 1.5), 20)
>>> seen[:, 1].astype(int).tolist()                       # behind the wall: not seen
[1, 1, 1, 1, 1, 1, 0, 0, 0]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from vlmnav.errors import MapError, PoseError
from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D, VoxelGrid

#: Horizontal marching step of 3D rays, in voxels. At most one voxel, so that a step moves
#: a ray into a neighbouring column at most, whose corner column it crossed is added.
MARCH_STEP_CELLS = 1.0


@dataclass(frozen=True, eq=False)
class RayCast:
    """The cells each ray of one scan passes, in order from the sensor.

    The scan is computed on a *window* of the grid (the box the range can reach),
    ``grid[offset[0]:offset[0] + window_shape[0], ...]``; cells are flat indices
    into that window (C order). Rays are arranged in ``ray_shape``: ``(n_rays,)``
    in 2D, ``(rays, rings)`` (azimuth, elevation) in 3D.

    In 3D all rings of an azimuth visit the same columns, so the cells are stored
    factored: ``cells = columns[:, None, :] + layers[None, :, :]``.

    Attributes
    ----------
    columns : ndarray of int
        2D: ``(n_rays, n_steps)`` window cell of each step. 3D: ``(rays, n_steps)`` flat
        window index of layer 0 of the column of each step.
    layers : ndarray of int or None
        3D: ``(rings, n_steps)`` layer of each step. ``None`` in 2D.
    distance : ndarray of float
        Distance in cells from the sensor at which a ray reaches each step:
        ``(n_rays, n_steps)`` in 2D, ``(rings, n_steps)`` in 3D.
    n_seen : ndarray of int, shape ray_shape
        Number of leading steps the ray sees: up to and including the first blocking cell,
        within range and inside the grid. Steps beyond are meaningless.
    hit : ndarray of bool, shape ray_shape
        The ray's last seen step is a blocking cell (a return). ``False``: it ran out of
        range or left the grid.
    offset : tuple of int
        Grid index of the window's first cell.
    window_shape, grid_shape : tuple of int
    """

    columns: np.ndarray
    layers: np.ndarray | None
    distance: np.ndarray
    n_seen: np.ndarray
    hit: np.ndarray
    offset: tuple[int, ...]
    window_shape: tuple[int, ...]
    grid_shape: tuple[int, ...]

    @property
    def ray_shape(self) -> tuple[int, ...]:
        return self.n_seen.shape

    @property
    def n_steps(self) -> int:
        return int(self.columns.shape[-1])

    @property
    def cells(self) -> np.ndarray:
        """Window cell of each step, shape ``ray_shape + (n_steps,)``."""
        if self.layers is None:
            return self.columns
        return self.columns[:, None, :] + self.layers[None, :, :]

    def step_distance(self) -> np.ndarray:
        """:attr:`distance` broadcast to the shape of :attr:`cells` (a read-only view)."""
        d = self.distance if self.layers is None else self.distance[None, :, :]
        return np.broadcast_to(d, (*self.ray_shape, self.n_steps))

    @property
    def window(self) -> tuple[slice, ...]:
        """Slices of the window in the full grid."""
        return tuple(slice(o, o + n) for o, n in zip(self.offset, self.window_shape, strict=True))

    def seen_steps(self) -> np.ndarray:
        """Boolean, shaped like ``cells``: the step is seen."""
        return np.arange(self.n_steps) < self.n_seen[..., None]

    def return_steps(self) -> np.ndarray:
        """Boolean, shaped like ``cells``: the step is a ray's return (its blocking cell)."""
        out = np.zeros((*self.ray_shape, self.n_steps), bool)
        rays = np.nonzero(self.hit)
        out[(*rays, self.n_seen[rays] - 1)] = True
        return out

    def window_mask(self, steps: np.ndarray) -> np.ndarray:
        """Window-shaped mask of the cells of the selected ``steps``."""
        mask = np.zeros(math.prod(self.window_shape), bool)
        mask[self.cells[steps]] = True
        return mask.reshape(self.window_shape)

    def passed_mask(self) -> np.ndarray:
        """Window-shaped mask of the cells some ray passed through (seen, not its return)."""
        n_pass = self.n_seen - self.hit
        if self.layers is None or self.window_shape[2] > 64:
            return self.window_mask(np.arange(self.n_steps) < n_pass[..., None])
        # 3D: OR the layers each ring passes into one bit mask per (azimuth, step), then
        # OR those into the columns they belong to, then unpack the bits.
        nx, ny, nz = self.window_shape
        word = _word(nz)
        layer_bits = np.left_shift(word(1), self.layers.astype(word))
        steps = np.arange(self.n_steps)
        bits = np.zeros(self.columns.shape, word)
        for r in range(self.layers.shape[0]):
            end = int(n_pass[:, r].max())  # no ray of this ring passes a step beyond
            if end:
                bits[:, :end] |= layer_bits[r, :end] * (steps[:end] < n_pass[:, r, None])
        column_bits = np.zeros(nx * ny, word)
        np.bitwise_or.at(column_bits, (self.columns // nz).ravel(), bits.ravel())
        return _unpack_columns(column_bits, nz).reshape(self.window_shape)

    def returns_mask(self) -> np.ndarray:
        """Window-shaped mask of the cells rays returned from."""
        rays = np.nonzero(self.hit)
        last = self.n_seen[rays] - 1
        if self.layers is None:
            cells = self.columns[rays[0], last]
        else:
            cells = self.columns[rays[0], last] + self.layers[rays[1], last]
        mask = np.zeros(math.prod(self.window_shape), bool)
        mask[cells] = True
        return mask.reshape(self.window_shape)

    def seen_mask(self) -> np.ndarray:
        """Grid-shaped mask of every cell some ray sees."""
        out = np.zeros(self.grid_shape, bool)
        out[self.window] = self.passed_mask() | self.returns_mask()
        return out


def _word(nz: int) -> type:
    """The unsigned integer type that holds one bit per layer of a column."""
    return np.uint32 if nz <= 32 else np.uint64


def _pack_columns(mask: np.ndarray) -> np.ndarray:
    """Bool ``(nx, ny, nz <= 64)`` to one word per column (:func:`_word`), bit ``iz`` = layer ``iz``."""
    nx, ny, nz = mask.shape
    word = _word(nz)
    size = 8 * np.dtype(word).itemsize
    full = np.zeros((nx * ny, size), bool)  # packing whole contiguous rows is the fast path
    full[:, :nz] = mask.reshape(nx * ny, nz)
    little = "<u4" if size == 32 else "<u8"
    return np.packbits(full, axis=1, bitorder="little").view(little).ravel().astype(word)


def _unpack_columns(bits: np.ndarray, nz: int) -> np.ndarray:
    """Inverse of :func:`_pack_columns`: ``(n,)`` words to bool ``(n, nz)``."""
    size = bits.dtype.itemsize
    as_bytes = bits.astype(f"<u{size}").view(np.uint8).reshape(-1, size)
    return np.unpackbits(as_bytes, axis=1, bitorder="little")[:, :nz].astype(bool)


def dense_ray_count(max_range_cells: float) -> int:
    """Rays per revolution spaced half a cell apart at ``max_range_cells``.

    A cell at distance ``d`` spans at least about ``1 / d`` radians, so with this
    spacing every cell within range lies under some ray.

    >>> dense_ray_count(100)
    1257
    """
    return max(16, math.ceil(4 * math.pi * max_range_cells))


def cast_rays_2d(
    blocking: np.ndarray,
    origin: Sequence[float],
    max_range_cells: float,
    n_rays: int | None = None,
) -> RayCast:
    """Walk ``n_rays`` rays spread over 360 degrees exactly through a 2D grid.

    Parameters
    ----------
    blocking : ndarray of bool, shape (nx, ny)
        Cells rays cannot pass (walls; also unknown cells when sensing a map).
    origin : (float, float)
        Sensor position in cell units (the centre of cell ``(i, j)`` is ``(i + .5, j + .5)``).
    max_range_cells : float
        Sensor range in cells.
    n_rays : int, optional
        Rays per revolution, the first at half a step past the +x axis (so that no ray
        runs along a grid line from a cell centre). Default :func:`dense_ray_count`.

    Returns
    -------
    RayCast
    """
    blocking, o, R = _check_cast(blocking, origin, max_range_cells, 2)
    n = dense_ray_count(R) if n_rays is None else _positive_int(n_rays, "n_rays")
    lo, shape = _window(o, R, blocking.shape)
    local = o - lo
    theta = 2 * np.pi * (np.arange(n) + 0.5) / n
    d = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    ix, iy, distance = _traverse_2d(local, d, R)
    inside = (ix >= 0) & (ix < shape[0]) & (iy >= 0) & (iy < shape[1])
    centre2 = (ix + 0.5 - local[0]) ** 2 + (iy + 0.5 - local[1]) ** 2
    valid = inside & (distance <= R) & (centre2 <= R * R + 1e-9)
    cells = np.where(valid, ix * shape[1] + iy, 0)
    window = blocking[lo[0] : lo[0] + shape[0], lo[1] : lo[1] + shape[1]]
    return _finish(window.ravel(), cells, distance, valid, lo, shape, blocking.shape)


def _traverse_2d(origin: np.ndarray, d: np.ndarray, t_max: float):
    """Cells ``(ix, iy)`` that the rays ``origin + t d`` cross for ``0 <= t <= t_max``, in order,
    and the ``t`` at which each is entered; shape ``(n_rays, n_steps)``, cut to the longest ray.

    The crossings with the grid lines ``x = k`` and ``y = k`` are merged in order of ``t``;
    each moves the ray one cell along its axis.
    """
    n = len(d)
    c0 = np.floor(origin)
    k = np.arange(math.ceil(t_max * np.abs(d).max()) + 1)
    crossings = []
    for axis in (0, 1):
        da = d[:, axis : axis + 1]
        line = np.where(da > 0, c0[axis] + 1 + k, c0[axis] - k)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (line - origin[axis]) / da
        t[np.abs(da[:, 0]) < 1e-12] = np.inf
        crossings.append(t)
    t = np.concatenate(crossings, axis=1)
    order = np.argsort(t, axis=1, kind="stable")
    t = np.take_along_axis(t, order, axis=1)
    keep = int(np.count_nonzero(t <= t_max, axis=1).max())
    t, crosses_x = t[:, :keep], order[:, :keep] < len(k)
    sign = np.sign(d).astype(np.int64)
    ix = c0[0] + np.cumsum(np.where(crosses_x, sign[:, :1], 0), axis=1)
    iy = c0[1] + np.cumsum(np.where(crosses_x, 0, sign[:, 1:]), axis=1)
    ix = np.concatenate([np.full((n, 1), c0[0]), ix], axis=1).astype(np.int64)
    iy = np.concatenate([np.full((n, 1), c0[1]), iy], axis=1).astype(np.int64)
    return ix, iy, np.concatenate([np.zeros((n, 1)), t], axis=1)


def segments_clear(
    passable: np.ndarray, origin: Sequence[float], targets: np.ndarray
) -> np.ndarray:
    """Which straight segments from ``origin`` to each of ``targets`` cross only passable cells.

    Exact: every cell a segment touches is checked (cell units, as in
    :func:`cast_rays_2d`). Returns bool ``(M,)``.

    >>> import numpy as np
    >>> ok = np.ones((5, 5), bool); ok[2, 1:4] = False
    >>> segments_clear(ok, (0.5, 2.5), np.array([[4.5, 2.5], [0.5, 4.5], [4.5, 4.8]])).tolist()
    [False, True, False]
    """
    passable = np.asarray(passable, bool)
    o = np.asarray(origin, float)
    targets = np.asarray(targets, float).reshape(-1, 2)
    if not len(targets):
        return np.zeros(0, bool)
    ix, iy, t = _traverse_2d(o, targets - o, 1.0)
    # Where a segment runs exactly through a cell corner, the traversal steps along x
    # first and so visits only one of the two cells beside the corner; a diagonal move
    # of the grid needs both (no corner cutting), so the other is checked too.
    corner = np.zeros(t.shape, bool)
    with np.errstate(invalid="ignore"):  # inf - inf past a ray's end: no corner
        corner[:, 1:-1] = np.abs(t[:, 2:] - t[:, 1:-1]) < 1e-12
    side_x = np.where(corner, np.roll(ix, 1, axis=1), ix)
    side_y = np.where(corner, np.roll(iy, -1, axis=1), iy)
    on_segment = t <= 1.0
    blocked = np.zeros(t.shape, bool)
    for cx, cy in ((ix, iy), (side_x, side_y)):
        inside = (cx >= 0) & (cx < passable.shape[0]) & (cy >= 0) & (cy < passable.shape[1])
        ok = passable[np.clip(cx, 0, passable.shape[0] - 1), np.clip(cy, 0, passable.shape[1] - 1)]
        blocked |= on_segment & ~(inside & ok)
    return ~blocked.any(axis=1)


def shortcut_path(passable: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Shorten a grid path by straight shortcuts through passable cells (string pulling).

    From each kept cell, jump to the farthest later cell of the path that a straight
    segment between cell centres reaches through passable cells only
    (:func:`segments_clear`). The result is a subsequence of ``cells``, never longer.

    >>> import numpy as np
    >>> free = np.ones((6, 3), bool)
    >>> path = np.array([[0, 0], [1, 1], [2, 1], [3, 1], [4, 1], [5, 2]])
    >>> shortcut_path(free, path).tolist()
    [[0, 0], [5, 2]]
    """
    cells = np.asarray(cells)
    if len(cells) < 3:
        return cells.copy()
    centres = cells + 0.5
    keep, i = [0], 0
    while i < len(cells) - 1:
        clear = segments_clear(passable, centres[i], centres[i + 1 :])
        clear[0] = True  # neighbours on the path are connected by definition
        i = i + 1 + int(np.flatnonzero(clear)[-1])
        keep.append(i)
    return cells[keep]


def cast_rays_3d(
    blocking: np.ndarray,
    origin: Sequence[float],
    max_range_cells: float,
    rays: int,
    rings: int,
    vertical_fov_deg: tuple[float, float],
) -> RayCast:
    """March a spinning LiDAR's rays through a 3D grid.

    ``rays`` azimuths (as in :func:`cast_rays_2d`) times ``rings`` elevations spread
    evenly over ``vertical_fov_deg`` (both ends included; one ring: the middle).
    The result's rays are arranged ``(rays, rings)``. Rays advance
    :data:`MARCH_STEP_CELLS` horizontally per march point, with a step between two
    points for the column crossed between them (:func:`_march_columns`), so all
    rings of one azimuth visit the same columns, every column a ray crosses (no ray
    slips through a diagonal wall of corner-touching voxels), and end at
    ``max_range_cells`` of 3D distance. A step's layer is the ray's height at the
    step: a ray that changes layer within a column may skip a voxel it grazes by
    less than half a voxel's horizontal travel.

    The blocking voxels of each column are packed into one 32- or 64-bit word, so a ray's
    step is a bit test (a window of more than 64 layers looks each voxel up instead), and a
    scan is one pass per ring over all azimuths.

    Parameters
    ----------
    blocking : ndarray of bool, shape (nx, ny, nz)
    origin : (float, float, float)
        Sensor position in voxel units.
    max_range_cells : float
    rays, rings : int
    vertical_fov_deg : (float, float)
        Lowest and highest elevation in degrees, within (-90, 90).
    """
    blocking, o, R = _check_cast(blocking, origin, max_range_cells, 3)
    rays, rings = _positive_int(rays, "rays"), _positive_int(rings, "rings")
    lo_deg, hi_deg = _check_fov(vertical_fov_deg)
    lo, shape = _window(o, R, blocking.shape)
    local = o - lo
    theta = 2 * np.pi * (np.arange(rays) + 0.5) / rays
    elevation = np.radians(
        np.linspace(lo_deg, hi_deg, rings) if rings > 1 else [(lo_deg + hi_deg) / 2]
    )
    march = np.arange(math.floor(R / MARCH_STEP_CELLS) + 1) * MARCH_STEP_CELLS
    ix, iy = _march_columns(local[:2], theta, march)
    # step 2k is march point k, step 2k + 1 the column between it and the next
    h = np.repeat(march, 2)[:-1]
    h[1::2] += MARCH_STEP_CELLS / 2
    n_steps = len(h)
    # Per (azimuth, step): the column. Per (ring, step): the layer and the 3D distance.
    # Leaving the window box, the layers or the range is for good, so each ray's valid
    # steps are a prefix: as many as the shorter of its column and layer prefixes.
    xy_ok = (ix >= 0) & (ix < shape[0]) & (iy >= 0) & (iy < shape[1])
    column = np.where(xy_ok, ix * shape[1] + iy, 0)
    iz = np.floor(local[2] + np.tan(elevation)[:, None] * h).astype(np.int64)
    distance = h / np.cos(elevation)[:, None]
    z_ok = (iz >= 0) & (iz < shape[2]) & (distance <= R)
    layer = np.where(z_ok, iz, 0)
    n_valid = np.minimum(
        np.logical_and.accumulate(xy_ok, axis=1).sum(axis=1)[:, None],
        np.logical_and.accumulate(z_ok, axis=1).sum(axis=1)[None, :],
    )  # (rays, rings)

    window = blocking[lo[0] : lo[0] + shape[0], lo[1] : lo[1] + shape[1], :]
    if shape[2] <= 64:
        word = _word(shape[2])
        column_bits = _pack_columns(window)[column]  # (rays, steps): blocking layers of each column
        layer_bits = np.left_shift(word(1), layer.astype(word))  # (rings, steps)

        def blocked_steps(r: int, end: int) -> np.ndarray:
            return (column_bits[:, :end] & layer_bits[r, :end]).astype(bool)
    else:
        # more layers than a word holds: each step's voxel is looked up itself (slower)
        flat, first_voxel = window.reshape(-1), column * shape[2]

        def blocked_steps(r: int, end: int) -> np.ndarray:
            return flat[first_voxel[:, :end] + layer[r, :end]]

    first_block = np.full((rays, rings), n_steps, np.int64)
    azimuths = np.arange(rays)
    for r in range(rings):  # one pass per ring, each over all azimuths and steps at once
        end = int(n_valid[:, r].max())  # no ray of this ring is valid beyond
        if end:
            blocked = blocked_steps(r, end)
            first = np.argmax(blocked, axis=1)
            first_block[:, r] = np.where(blocked[azimuths, first], first, n_steps)
    hit = first_block < n_valid
    n_seen = np.where(hit, first_block + 1, n_valid)
    return RayCast(
        column * shape[2],
        layer,
        distance,
        n_seen,
        hit,
        tuple(int(v) for v in lo),
        shape,
        blocking.shape,
    )


def _march_columns(origin: np.ndarray, theta: np.ndarray, march: np.ndarray):
    """Columns ``(ix, iy)`` of rays from ``origin`` at azimuths ``theta``, shape
    ``(rays, 2 len(march) - 1)``: at even steps the column of each march point, at odd
    steps the column the ray crosses between two points.

    A step of at most a cell moves a ray into a neighbouring column; when it moves
    diagonally, the ray passed through one of the two columns beside the corner (which
    one: whichever grid line it crossed first), and the odd step is that column, so that
    no column the ray crosses is skipped (otherwise the odd step repeats the next point's).
    """
    d = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    cx = np.floor(origin[0] + d[:, :1] * march).astype(np.int64)
    cy = np.floor(origin[1] + d[:, 1:] * march).astype(np.int64)
    nx, ny = cx[:, 1:], cy[:, 1:]
    diagonal = (nx != cx[:, :-1]) & (ny != cy[:, :-1])
    # the grid lines between the two points, and where the ray crosses each
    line_x = np.maximum(cx[:, :-1], nx)
    line_y = np.maximum(cy[:, :-1], ny)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_x = (line_x - origin[0]) / d[:, :1]
        t_y = (line_y - origin[1]) / d[:, 1:]
    x_first = t_x <= t_y
    side_x = np.where(diagonal & ~x_first, cx[:, :-1], nx)
    side_y = np.where(diagonal & x_first, cy[:, :-1], ny)
    n = march.size
    ix = np.empty((len(theta), 2 * n - 1), np.int64)
    iy = np.empty_like(ix)
    ix[:, ::2], iy[:, ::2] = cx, cy
    ix[:, 1::2], iy[:, 1::2] = side_x, side_y
    return ix, iy


def _finish(window_flat, cells, distance, valid, lo, shape, grid_shape) -> RayCast:
    """Cut every 2D ray at its first invalid step and after its first blocking cell."""
    valid = np.logical_and.accumulate(valid, axis=1)
    cells = np.where(valid, cells, 0)
    blocked = window_flat[cells] & valid
    hit = blocked.any(axis=1)
    n_seen = np.where(hit, np.argmax(blocked, axis=1) + 1, valid.sum(axis=1))
    return RayCast(
        cells, None, distance, n_seen, hit, tuple(int(v) for v in lo), shape, tuple(grid_shape)
    )


def visible_cells_2d(
    occupied: np.ndarray,
    origin: Sequence[float],
    max_range_cells: float,
    n_rays: int | None = None,
) -> np.ndarray:
    """Cells a 360-degree range sensor at ``origin`` sees.

    Line of sight: walls block; the first occupied cell hit on a ray is seen, the
    cells behind it are not. See :func:`cast_rays_2d` for the parameters.

    Returns
    -------
    ndarray of bool, shape (nx, ny)

    Examples
    --------
    In a closed box the sensor sees the inside and the walls, nothing beyond. The
    four corner cells are hidden too: a ray can reach them only through a wall cell.

    >>> import numpy as np
    >>> occ = np.zeros((7, 7), bool)
    >>> occ[1, 1:6] = occ[5, 1:6] = occ[1:6, 1] = occ[1:6, 5] = True
    >>> visible_cells_2d(occ, (3.5, 3.5), 50).astype(int)
    array([[0, 0, 0, 0, 0, 0, 0],
           [0, 0, 1, 1, 1, 0, 0],
           [0, 1, 1, 1, 1, 1, 0],
           [0, 1, 1, 1, 1, 1, 0],
           [0, 1, 1, 1, 1, 1, 0],
           [0, 0, 1, 1, 1, 0, 0],
           [0, 0, 0, 0, 0, 0, 0]])
    """
    return cast_rays_2d(occupied, origin, max_range_cells, n_rays).seen_mask()


def range_scan_2d(
    truth: Grid2D, robot_xy: Sequence[float], range_m: float, n_rays: int | None = None
) -> RayCast:
    """Rays of a 360-degree sensor at world point ``robot_xy`` on a 2D map.

    Every cell that is not free blocks rays (walls, and unknown space, through
    which nothing can be seen).
    """
    origin, R = _cell_units(truth, robot_xy, "sensor"), _range_cells(truth, range_m)
    lo, window = _window_slices(origin, R, truth.shape)
    cast = cast_rays_2d(truth.states[window] != FREE, origin - lo, R, n_rays)
    return replace(cast, offset=tuple(int(v) for v in lo), grid_shape=truth.shape)


def observe_2d(
    truth: Grid2D, robot_xy: Sequence[float], range_m: float, n_rays: int | None = None
) -> Grid2D:
    """What a 360-degree sensor at ``robot_xy`` observes: seen cells keep their true state.

    Examples
    --------
    >>> import numpy as np
    >>> from vlmnav.maps.grid import OCCUPIED
    >>> s = np.full((20, 5), FREE, np.uint8); s[10, :] = OCCUPIED
    >>> obs = observe_2d(Grid2D(s, 0.1), (0.25, 0.25), 5.0)
    >>> obs.states[:, 2].tolist()
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    """
    seen = range_scan_2d(truth, robot_xy, range_m, n_rays).seen_mask()
    return truth.with_states(np.where(seen, truth.states, UNKNOWN).astype(np.uint8))


def lidar_scan_3d(
    truth: VoxelGrid,
    sensor_xyz: Sequence[float],
    range_m: float,
    rays: int,
    rings: int,
    vertical_fov_deg: tuple[float, float],
) -> RayCast:
    """Rays of a spinning LiDAR at world point ``sensor_xyz`` in a voxel grid.

    Every voxel that is not free blocks rays. See :func:`cast_rays_3d`.
    """
    origin, R = _cell_units(truth, sensor_xyz, "sensor"), _range_cells(truth, range_m)
    lo, window = _window_slices(origin, R, truth.shape)
    cast = cast_rays_3d(truth.states[window] != FREE, origin - lo, R, rays, rings, vertical_fov_deg)
    return replace(cast, offset=tuple(int(v) for v in lo), grid_shape=truth.shape)


def observe_3d(
    truth: VoxelGrid,
    sensor_xyz: Sequence[float],
    range_m: float,
    rays: int,
    rings: int,
    vertical_fov_deg: tuple[float, float],
) -> VoxelGrid:
    """What a spinning LiDAR at ``sensor_xyz`` observes: seen voxels keep their true state.

    Examples
    --------
    A 4 m tall room, walls 2 m from the sensor: a +-15 degree LiDAR at 1.5 m sees
    the walls from 0.96 m to 2.04 m high (1.5 +- 2 tan 15 degrees), not the ceiling.

    >>> import numpy as np
    >>> from vlmnav.maps.grid import OCCUPIED
    >>> s = np.full((41, 41, 40), FREE, np.uint8)
    >>> s[0], s[-1], s[:, 0], s[:, -1], s[:, :, -1] = (OCCUPIED,) * 5
    >>> obs = observe_3d(VoxelGrid(s, 0.1), (2.05, 2.05, 1.5), 10.0, 360, 31, (-15.0, 15.0))
    >>> seen_wall_layers = np.flatnonzero(obs.states[-1, 20] == OCCUPIED)
    >>> int(seen_wall_layers.min()), int(seen_wall_layers.max())
    (9, 20)
    >>> bool((obs.states[:, :, -1] == UNKNOWN).all())
    True
    """
    seen = lidar_scan_3d(truth, sensor_xyz, range_m, rays, rings, vertical_fov_deg).seen_mask()
    return VoxelGrid(
        np.where(seen, truth.states, UNKNOWN).astype(np.uint8), truth.resolution, truth.origin
    )


def _check_cast(blocking, origin, max_range_cells, ndim):
    blocking = np.asarray(blocking)
    if blocking.ndim != ndim:
        raise MapError(f"blocking mask must be {ndim}D, got shape {blocking.shape}")
    if blocking.dtype != bool:
        blocking = blocking != 0
    try:
        o = np.array([float(v) for v in origin], float)
    except (TypeError, ValueError):
        raise MapError(f"sensor origin must be {ndim} numbers, got {origin!r}") from None
    if o.shape != (ndim,) or not np.isfinite(o).all():
        raise MapError(f"sensor origin must be {ndim} finite numbers, got {origin!r}")
    if ((o < 0) | (o >= blocking.shape)).any():
        raise PoseError(f"sensor origin {tuple(o)} (cell units) is outside the grid {blocking.shape}")
    try:
        R = float(max_range_cells)
    except (TypeError, ValueError):
        raise MapError(f"sensor range must be a number, got {max_range_cells!r}") from None
    if not (math.isfinite(R) and R > 0):
        raise MapError(f"sensor range must be positive and finite, got {max_range_cells!r}")
    return blocking, o, R


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise MapError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _check_fov(fov) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in fov)
    except (TypeError, ValueError):
        raise MapError(f"vertical field of view must be two angles in degrees, got {fov!r}") from None
    if not (-90 < lo <= hi < 90):
        raise MapError(f"vertical field of view must satisfy -90 < low <= high < 90, got {fov!r}")
    return lo, hi


def _window(o: np.ndarray, R: float, shape) -> tuple[np.ndarray, tuple[int, ...]]:
    """The box of cells within ``R`` of ``o`` in x and y (all layers in z), clipped to the grid."""
    lo = np.zeros(len(shape), np.int64)
    hi = np.array(shape, np.int64)
    lo[:2] = np.maximum(np.floor(o[:2] - R).astype(np.int64) - 1, 0)
    hi[:2] = np.minimum(np.floor(o[:2] + R).astype(np.int64) + 2, hi[:2])
    return lo, tuple(int(v) for v in hi - lo)


def _window_slices(o: np.ndarray, R: float, shape) -> tuple[np.ndarray, tuple[slice, ...]]:
    lo, size = _window(o, R, shape)
    return lo, tuple(slice(int(a), int(a) + n) for a, n in zip(lo, size, strict=True))


def _cell_units(grid: Grid2D | VoxelGrid, point: Sequence[float], what: str) -> np.ndarray:
    n = len(grid.origin)
    try:
        p = np.array([float(v) for v in point], float)
    except (TypeError, ValueError):
        raise MapError(f"{what} position must be {n} numbers, got {point!r}") from None
    if p.shape != (n,) or not np.isfinite(p).all():
        raise MapError(f"{what} position must be {n} finite numbers, got {point!r}")
    units = (p - np.asarray(grid.origin)) / grid.resolution
    if ((units < 0) | (units >= grid.shape)).any():
        lo = np.asarray(grid.origin)
        hi = lo + np.asarray(grid.shape) * grid.resolution
        raise PoseError(
            f"{what} position {tuple(float(v) for v in p)} is outside the map "
            f"(from {tuple(float(v) for v in lo)} to {tuple(float(v) for v in hi)})"
        )
    return units


def _range_cells(grid: Grid2D | VoxelGrid, range_m: float) -> float:
    try:
        r = float(range_m)
    except (TypeError, ValueError):
        raise MapError(f"sensor range must be a number of metres, got {range_m!r}") from None
    if not (math.isfinite(r) and r > 0):
        raise MapError(f"sensor range must be positive and finite, got {range_m!r}")
    return r / grid.resolution
