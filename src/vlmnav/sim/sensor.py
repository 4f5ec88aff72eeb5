"""The simulated range sensor and the map the robot builds from it.

:class:`RangeSensor` scans the ground truth from the robot's pose: a 360-degree
2D sensor on a 2D world, a spinning LiDAR on a 3D world (line of sight from
:mod:`vlmnav.maps.visibility`). Optional seeded noise makes repeated trials
differ the way repeated runs of a real robot do:

* *dropout*: a ray gives no return and tells nothing;
* *range noise*: a return's range gets Gaussian noise; a return measured short
  marks a free cell as the obstacle (walls look thicker), one measured long is
  kept on the wall -- the beam stopped there, so nothing behind a wall is ever
  reported; a return in the sensor's own cell is dropped (minimum range).

:class:`BeliefMap` accumulates scans into the robot's own map, with the
truth's geometry. Each cell counts the scans in which a ray passed through it
and those in which a ray returned from it; it is occupied when returns are at
least as many as passes, free when passes are more, unknown when never seen.
Without noise that is exactly the truth on every cell seen so far.

>>> import numpy as np
>>> from vlmnav.maps.grid import Grid2D, FREE, OCCUPIED
>>> s = np.full((40, 5), FREE, np.uint8); s[20, :] = OCCUPIED
>>> truth = Grid2D(s, 0.1)
>>> belief = BeliefMap(truth)
>>> belief.update(RangeSensor(seed=0).scan(truth, (0.5, 0.25)))
>>> belief.grid.states[:, 2].tolist()[15:25]
[1, 1, 1, 1, 1, 2, 0, 0, 0, 0]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from vlmnav.errors import MapError, PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, VoxelGrid
from vlmnav.maps.visibility import RayCast, lidar_scan_3d, range_scan_2d
from vlmnav.perception.projection import flatten_band
from vlmnav.settings import SensorSettings

_COUNT_MAX = np.iinfo(np.uint16).max


@dataclass(frozen=True, eq=False)
class Observation:
    """One scan's evidence, on the box of the grid the sensor could reach.

    ``free`` marks the cells a ray passed through, ``occupied`` the cells a ray
    returned from; both are shaped like the window ``grid[offset:offset + shape]``.
    """

    sensor: tuple[float, ...]
    offset: tuple[int, ...]
    free: np.ndarray
    occupied: np.ndarray
    grid_shape: tuple[int, ...]

    @property
    def window(self) -> tuple[slice, ...]:
        """Slices of the window in the full grid."""
        return tuple(slice(o, o + n) for o, n in zip(self.offset, self.free.shape, strict=True))

    def seen_mask(self) -> np.ndarray:
        """Grid-shaped mask of the cells this scan saw (free or occupied)."""
        out = np.zeros(self.grid_shape, bool)
        out[self.window] = self.free | self.occupied
        return out

    @classmethod
    def from_cast(cls, cast: RayCast, sensor: Sequence[float]) -> Observation:
        """Cells before each ray's last seen step are free; the last step of a hit ray is occupied."""
        return cls(
            tuple(float(v) for v in sensor),
            cast.offset,
            cast.passed_mask(),
            cast.returns_mask(),
            cast.grid_shape,
        )


def _window_to_grid(flat: np.ndarray, window_shape, offset, grid_shape) -> np.ndarray:
    """Flat indices in a window (C order) to flat indices in the grid it is cut from."""
    if len(grid_shape) == 3 and window_shape[2] == grid_shape[2] and offset[2] == 0:
        # A window spanning all layers: (y, z) together are one axis of the grid.
        window_shape = (window_shape[0], window_shape[1] * window_shape[2])
        offset = (offset[0], offset[1] * grid_shape[2])
        grid_shape = (grid_shape[0], grid_shape[1] * grid_shape[2])
    if len(grid_shape) != 2:
        cells = np.unravel_index(flat, window_shape)
        return np.ravel_multi_index(tuple(c + o for c, o in zip(cells, offset, strict=True)), grid_shape)
    row = flat // window_shape[1]
    return flat + row * (grid_shape[1] - window_shape[1]) + offset[0] * grid_shape[1] + offset[1]


class RangeSensor:
    """A 360-degree range sensor with optional seeded noise.

    Parameters
    ----------
    settings : SensorSettings, optional
        Range, rays, rings, field of view, LiDAR height, noise. Defaults: DYNUS's 10 m
        LiDAR, noise off.
    seed : int, optional
        Seed of the noise. The same seed and the same poses give the same scans.
    """

    def __init__(self, settings: SensorSettings | None = None, seed: int | None = None) -> None:
        self.settings = settings or SensorSettings()
        self._rng = np.random.default_rng(seed)

    def position(self, truth: Grid2D | VoxelGrid, pose: Sequence[float]) -> tuple[float, ...]:
        """The sensor's world position for a robot pose ``(x, y)`` or ``(x, y, z)``.

        In a 3D world a 2D pose puts the LiDAR at ``settings.height_m``; in a 2D world
        only ``x, y`` count.
        """
        try:
            values = tuple(float(v) for v in pose)
        except (TypeError, ValueError):
            raise PoseError(f"a pose must be (x, y) or (x, y, z), got {pose!r}") from None
        if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
            raise PoseError(f"a pose must be 2 or 3 finite numbers, got {pose!r}")
        if isinstance(truth, VoxelGrid):
            return values if len(values) == 3 else (*values, self.settings.height_m)
        return values[:2]

    def cast(self, truth: Grid2D | VoxelGrid, pose: Sequence[float]) -> RayCast:
        """Noise-free rays from ``pose`` through the ground truth."""
        s = self.settings
        where = self.position(truth, pose)
        if isinstance(truth, VoxelGrid):
            return lidar_scan_3d(truth, where, s.range_m, s.rays, s.rings, s.vertical_fov_deg)
        if isinstance(truth, Grid2D):
            return range_scan_2d(truth, where, s.range_m, s.rays)
        raise MapError(f"the ground truth must be a Grid2D or a VoxelGrid, got {type(truth).__name__}")

    def scan(self, truth: Grid2D | VoxelGrid, pose: Sequence[float]) -> Observation:
        """Scan the ground truth from ``pose``, with the configured noise."""
        cast = self._corrupt(self.cast(truth, pose), truth.resolution)
        return Observation.from_cast(cast, self.position(truth, pose))

    def _corrupt(self, cast: RayCast, resolution: float) -> RayCast:
        s = self.settings
        if s.dropout == 0 and s.range_noise_m == 0:
            return cast
        n_seen, hit = cast.n_seen.copy(), cast.hit.copy()
        if s.range_noise_m > 0:
            # Move each return to the cell at its measured range, never past the true return.
            rays = np.nonzero(hit)
            # a ray's row of distances: its own in 2D, its ring's in 3D
            row = rays[0] if cast.layers is None else rays[1]
            reached = n_seen[rays]
            true_range = cast.distance[row, reached - 1]
            noise = self._rng.normal(0.0, s.range_noise_m / resolution, true_range.shape)
            measured = np.minimum(true_range + noise, true_range)
            # Steps reached = those within the measured range; distances grow along a ray,
            # so step back from the true return while the step lies beyond it.
            back = np.arange(reached.size)
            while back.size:
                back = back[reached[back] > 0]
                back = back[cast.distance[row[back], reached[back] - 1] > measured[back]]
                reached[back] -= 1
            # A return inside the sensor's own cell is below a LiDAR's minimum range: none.
            reached[reached < 2] = 0
            n_seen[rays] = reached
            hit[rays] = reached > 0
        if s.dropout > 0:
            dropped = self._rng.random(n_seen.shape) < s.dropout
            n_seen[dropped] = 0
            hit[dropped] = False
        return replace(cast, n_seen=n_seen, hit=hit)


class BeliefMap:
    """The robot's own map, accumulated from :class:`Observation` s.

    Parameters
    ----------
    like : Grid2D or VoxelGrid
        The geometry (shape, resolution, origin) of the map; usually the ground truth.
        Its states are not read.
    """

    def __init__(self, like: Grid2D | VoxelGrid) -> None:
        if not isinstance(like, Grid2D | VoxelGrid):
            raise MapError(f"a belief map needs a Grid2D or VoxelGrid, got {type(like).__name__}")
        self._like = like
        self._passes = np.zeros(like.shape, np.uint16)
        self._returns = np.zeros(like.shape, np.uint16)
        self._states = np.zeros(like.shape, np.uint8)
        self.scans = 0
        # Band maps by (z_min, z_max, min_free_fraction), and per key the x-y box of the
        # columns changed since it was last brought up to date.
        self._bands: dict[tuple[float, float, float], np.ndarray] = {}
        self._stale: dict[tuple[float, float, float], list[int] | None] = {}

    def update(self, obs: Observation) -> None:
        """Add one scan's evidence."""
        if obs.grid_shape != self._states.shape:
            raise MapError(
                f"observation of a grid of shape {obs.grid_shape} does not fit this belief map "
                f"of shape {self._states.shape}"
            )
        # Only the cells this scan saw change: work on their flat indices, not the window.
        seen = np.flatnonzero(obs.free | obs.occupied)
        flat = _window_to_grid(seen, obs.free.shape, obs.offset, self._states.shape)
        passes, returns = self._passes.reshape(-1), self._returns.reshape(-1)
        p, r = passes[flat], returns[flat]
        p += obs.free.reshape(-1)[seen] & (p < _COUNT_MAX)
        r += obs.occupied.reshape(-1)[seen] & (r < _COUNT_MAX)
        passes[flat], returns[flat] = p, r
        self._states.reshape(-1)[flat] = np.where(r >= p, OCCUPIED, FREE)
        self.scans += 1
        x0, y0 = obs.offset[0], obs.offset[1]
        x1, y1 = x0 + obs.free.shape[0], y0 + obs.free.shape[1]
        for key, box in self._stale.items():
            self._stale[key] = (
                [x0, x1, y0, y1]
                if box is None
                else [min(box[0], x0), max(box[1], x1), min(box[2], y0), max(box[3], y1)]
            )

    def band_2d(self, z_min: float, z_max: float, min_free_fraction: float = 0.5) -> Grid2D:
        """The belief flattened over a height band (:func:`~vlmnav.perception.projection.flatten_band`).

        Kept up to date incrementally: only the columns scanned since the last call with
        the same band are flattened again, so asking after every scan costs a scan's
        window, not the whole grid. A 2D belief is returned as it is (a copy).
        """
        if isinstance(self._like, Grid2D):
            return self.grid
        key = (float(z_min), float(z_max), float(min_free_fraction))
        v = self._like
        if key not in self._bands:
            self._bands[key] = flatten_band(self.grid, *key).states
        elif self._stale[key] is not None:
            x0, x1, y0, y1 = self._stale[key]
            origin = (v.origin[0] + x0 * v.resolution, v.origin[1] + y0 * v.resolution, v.origin[2])
            block = VoxelGrid(self._states[x0:x1, y0:y1], v.resolution, origin)
            self._bands[key][x0:x1, y0:y1] = flatten_band(block, *key).states
        self._stale[key] = None
        return Grid2D(self._bands[key].copy(), v.resolution, v.origin[:2])

    @property
    def grid(self) -> Grid2D | VoxelGrid:
        """A copy of the current belief, with the truth's geometry."""
        if isinstance(self._like, VoxelGrid):
            return VoxelGrid(self._states.copy(), self._like.resolution, self._like.origin)
        return self._like.with_states(self._states.copy())

    @property
    def known(self) -> np.ndarray:
        """Cells seen at least once (a copy)."""
        return self._states != UNKNOWN
