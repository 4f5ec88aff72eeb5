"""Ground-truth worlds for the simulator.

A :class:`World` holds the truth the robot senses (a 2D map or a 3D voxel grid),
the 2D map of the robot's height band on which optimal paths and collisions are
judged, and where it came from (source and license, which travel with every
result). :func:`load_world` accepts

* a bundled map's name (``willow``: the Willow Garage 3D office, the paper's
  world; ``willow-2d``; the 17 dev buildings, see :func:`vlmnav.maps.load.list_bundled_maps`),
* a map file: a map_server ``.yaml`` (2D) or a voxel ``.npz`` (3D),
* ``procedural:SEED`` or ``procedural:SEED:WxH`` (metres) for a generated office,
  ``procedural-house:SEED[:WxH]`` for a generated house (default 20 x 15 m).

2D maps are sensed in 2D unless ``settings.sim.extrude_height_m`` is set, in
which case they are extruded to walls of that height (:func:`extrude_2d`) and
sensed with the 3D LiDAR.

>>> from vlmnav.settings import Settings
>>> world = load_world("procedural:3:24x16", Settings())
>>> world.name, world.truth.shape, world.truth_2d is world.truth
('procedural:3:24x16', (240, 160), True)
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from vlmnav.errors import ConfigError, MapError, PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, Grid2D, VoxelGrid
from vlmnav.maps.visibility import shortcut_path
from vlmnav.perception.euclidean import shortest_path_euclidean
from vlmnav.perception.geodesic import GridGraph, polyline_length
from vlmnav.perception.projection import flatten_band, passable_cells
from vlmnav.settings import Settings
from vlmnav.sim.procedural import check_floor, procedural_house, procedural_office

_PROCEDURAL = re.compile(
    r"^procedural(-house)?:(-?\d+)(?::(\d+(?:\.\d+)?)x(\d+(?:\.\d+)?))?$"
)
#: What names a generated world rather than a map file (``procedural_office.yaml`` is a file).
_PROCEDURAL_PREFIX = re.compile(r"^procedural(-house)?(:|$)")
_GENERATORS = {"office": procedural_office, "house": procedural_house}
_DEFAULT_SIZES_M = {"office": (40.0, 30.0), "house": (20.0, 15.0)}


def is_procedural(spec: str) -> bool:
    """Does ``spec`` name a generated world (``procedural:...``, ``procedural-house:...``),
    rather than a map (a file such as ``procedural_office.yaml``, or a bundled name)?

    >>> is_procedural("procedural-house:3"), is_procedural("procedural"), is_procedural("procedural_a.yaml")
    (True, True, False)
    """
    return bool(_PROCEDURAL_PREFIX.match(str(spec)))


def parse_procedural(text: str) -> tuple[str, int, tuple[float, float]]:
    """``procedural:SEED[:WxH]`` (an office) or ``procedural-house:SEED[:WxH]``: the kind,
    the seed and the size in metres (default 40 x 30 m for an office, 20 x 15 m for a house).

    >>> parse_procedural("procedural-house:3:24x16"), parse_procedural("procedural:7")
    (('house', 3, (24.0, 16.0)), ('office', 7, (40.0, 30.0)))

    Raises
    ------
    MapError
        If ``text`` is not such a spec, its seed is negative or its size too small for
        the generator.
    """
    m = _PROCEDURAL.match(text)
    if not m:
        raise MapError(
            f"bad procedural world {text!r}: expected 'procedural:SEED', 'procedural:SEED:WxH', "
            "'procedural-house:SEED' or 'procedural-house:SEED:WxH' "
            "(W and H in metres, e.g. 'procedural:7:40x30')"
        )
    kind = "house" if m.group(1) else "office"
    size = (float(m.group(3)), float(m.group(4))) if m.group(3) else _DEFAULT_SIZES_M[kind]
    seed = int(m.group(2))
    try:
        check_floor(kind, seed, *size)
    except ConfigError as exc:
        raise MapError(f"bad procedural world {text!r}: {exc}") from None
    return kind, seed, size


@dataclass(frozen=True, eq=False)
class World:
    """A ground-truth world.

    Attributes
    ----------
    name : str
        How it was asked for (a bundled name, a path, ``procedural:SEED[:WxH]``).
    truth : Grid2D or VoxelGrid
        What the sensor sees.
    truth_2d : Grid2D
        The truth in the robot's height band (the truth itself for 2D worlds): optimal
        paths, start/goal checks and collision checks use it.
    radius_m : float
        The robot radius obstacles are inflated by for those checks.
    source, license : str
        Where the map comes from and under which terms (keep them with results).
    """

    name: str
    truth: Grid2D | VoxelGrid
    truth_2d: Grid2D
    radius_m: float
    source: str
    license: str

    @property
    def is_3d(self) -> bool:
        return isinstance(self.truth, VoxelGrid)

    @cached_property
    def _optima(self) -> dict[tuple[float, ...], tuple[np.ndarray, float] | None]:
        # optimal_path's results by (start, goal): a benchmark worker runs every planner
        # of a pair on the same world, and the exact search can take seconds
        return {}

    @cached_property
    def passable(self) -> np.ndarray:
        """Cells of ``truth_2d`` where the robot's centre fits (inflated by ``radius_m``)."""
        return passable_cells(self.truth_2d, self.radius_m)

    @cached_property
    def graph(self) -> GridGraph:
        """Shortest-path graph of :attr:`passable`, built once per world."""
        return GridGraph(self.passable)

    def describe(self) -> dict:
        """JSON-ready summary (no arrays)."""
        g = self.truth_2d
        return {
            "name": self.name,
            "kind": "3d" if self.is_3d else "2d",
            "shape": list(self.truth.shape),
            "resolution": g.resolution,
            "origin": list(self.truth.origin),
            "extent_xy": list(g.extent),
            "radius_m": self.radius_m,
            "source": self.source,
            "license": self.license,
        }


def load_world(spec: str | Path, settings: Settings | None = None) -> World:
    """Load a world by bundled name, map file, ``procedural:SEED[:WxH]`` or
    ``procedural-house:SEED[:WxH]``.

    Raises
    ------
    MapError
        For an unknown name, a missing or malformed file, or a bad procedural spec.
    """
    settings = settings or Settings()
    text = str(spec)
    if is_procedural(text):
        kind, seed, size = parse_procedural(text)
        generate = _GENERATORS[kind]
        try:
            grid = generate(seed, *size)
        except ConfigError as exc:
            raise MapError(f"bad procedural world {text!r}: {exc}") from None
        return world_from_map(
            text,
            grid,
            settings,
            source=f"vlmnav procedural {kind} generator, seed {seed}, {size[0]:g} x {size[1]:g} m",
            license="generated by vlmnav (MIT)",
        )
    from vlmnav.maps.load import list_bundled_maps, load_map

    grid = load_map(text)
    bundled = {m.name: m for m in list_bundled_maps()}
    if text in bundled:
        entry = bundled[text]
        source, license = f"bundled map {entry.name}: {entry.attribution}", entry.license
    else:
        source, license = f"map file {Path(text).resolve()}", "as given by the map's owner"
    return world_from_map(text, grid, settings, source, license)


def world_from_map(
    name: str,
    grid: Grid2D | VoxelGrid,
    settings: Settings | None = None,
    source: str = "",
    license: str = "",
) -> World:
    """Make a world of a loaded map: the band map of a 3D grid, the extrusion of a 2D map
    when ``settings.sim.extrude_height_m`` is set."""
    settings = settings or Settings()
    robot = settings.robot
    if isinstance(grid, VoxelGrid):
        truth_2d = flatten_band(grid, robot.z_min_m, robot.z_max_m, robot.min_free_fraction)
        return World(name, grid, truth_2d, robot.radius_m, source, license)
    if not isinstance(grid, Grid2D):
        raise MapError(f"a world needs a Grid2D or VoxelGrid, got {type(grid).__name__}")
    height = settings.sim.extrude_height_m
    if height is None:
        return World(name, grid, grid, robot.radius_m, source, license)
    truth = extrude_2d(grid, height)
    truth_2d = flatten_band(truth, robot.z_min_m, robot.z_max_m, robot.min_free_fraction)
    return World(name, truth, truth_2d, robot.radius_m, source + f" (extruded to {height:g} m)", license)


def extrude_2d(grid: Grid2D, height_m: float) -> VoxelGrid:
    """Extrude a 2D map to a voxel grid ``height_m`` tall (``ceil(height / resolution)`` layers).

    Every column takes its cell's state: walls become walls floor to top, free cells
    free columns, unknown cells unknown columns. No floor or ceiling is added: the
    robot's band is what matters, and rays that leave the grid simply end.

    >>> import numpy as np
    >>> g = Grid2D(np.array([[FREE, OCCUPIED]], np.uint8), 0.1, (1.0, 2.0))
    >>> v = extrude_2d(g, 0.25)
    >>> v.shape, v.origin, v.states[0, 1].tolist()
    ((1, 2, 3), (1.0, 2.0, 0.0), [2, 2, 2])
    """
    try:
        h = float(height_m)
    except (TypeError, ValueError):
        raise MapError(f"extrusion height must be a number of metres, got {height_m!r}") from None
    if not (math.isfinite(h) and h > 0):
        raise MapError(f"extrusion height must be positive, got {height_m!r}")
    nz = max(1, math.ceil(h / grid.resolution - 1e-9))
    states = np.repeat(grid.states[:, :, None], nz, axis=2)
    return VoxelGrid(states, grid.resolution, (*grid.origin, 0.0))


def validate_pose(world: World, xy: Sequence[float], what: str = "position") -> tuple[int, int]:
    """Check that the robot fits at ``xy``; return its cell on ``truth_2d``.

    Raises
    ------
    PoseError
        ``xy`` is outside the map, on a wall or unknown cell, or closer than the
        robot radius to a wall.
    """
    grid = world.truth_2d
    cell = grid.cell_of(xy, what)
    state = int(grid.states[cell])
    if state != FREE:
        kind = "inside a wall" if state == OCCUPIED else "on an unknown (unmapped) cell"
        raise PoseError(f"{what} ({xy[0]:g}, {xy[1]:g}) is {kind} of world {world.name!r}")
    if not world.passable[cell]:
        raise PoseError(
            f"{what} ({xy[0]:g}, {xy[1]:g}) is closer than the robot radius "
            f"({world.radius_m:g} m) to a wall of world {world.name!r}"
        )
    return cell


def _end_cells(world: World, start, goal) -> tuple[tuple[int, int], tuple[int, int]]:
    """The cells of ``start`` and ``goal`` (:func:`validate_pose` of each)."""
    return validate_pose(world, start, "start"), validate_pose(world, goal, "goal")


def optimal_path(
    world: World,
    start: Sequence[float],
    goal: Sequence[float],
    radius_m: float | None = None,
) -> tuple[np.ndarray, float] | None:
    """Shortest path on the true 2D map inflated by ``radius_m`` (default: the world's).

    The exact Euclidean shortest path from ``start`` to ``goal`` that enters no cell
    nearer a wall than the radius (:func:`~vlmnav.perception.euclidean.shortest_path_euclidean`,
    bending at those cells' corners), so no path the simulated robot drives is
    shorter. The grid's shortest path (8-connected: :mod:`vlmnav.perception.geodesic`)
    pulled taut through passable cells (:func:`~vlmnav.maps.visibility.shortcut_path`)
    bounds its search; that path, a few per cent longer, is the optimum only where
    the search would take too long (walls so ragged that millions of segments
    between their corners would be tested; the bundled suites' pairs test at most
    about 460 000).

    Returns
    -------
    (path_xy, length_m) or None
        ``path_xy`` of shape (N, 2) in metres and its length; ``None`` when the goal
        cannot be reached.

    Raises
    ------
    PoseError
        If the start or the goal is outside the map or the robot does not fit there.
    """
    if radius_m is not None and not math.isclose(radius_m, world.radius_m):
        world = World(world.name, world.truth, world.truth_2d, float(radius_m), world.source, world.license)
    s, g = _end_cells(world, start, goal)
    key = (float(start[0]), float(start[1]), float(goal[0]), float(goal[1]))
    if key not in world._optima:
        world._optima[key] = _optimal_path(world, s, g, start, goal)
    best = world._optima[key]
    return None if best is None else (best[0].copy(), best[1])


def _optimal_path(world: World, s, g, start, goal) -> tuple[np.ndarray, float] | None:
    taut = _taut_path(world, s, g, start, goal)
    if taut is None:
        return None
    grid = world.truth_2d
    ends = np.array([start, goal], float)
    in_cells = (ends - grid.origin) / grid.resolution
    exact = shortest_path_euclidean(world.passable, in_cells[0], in_cells[1], upper=taut[1] / grid.resolution)
    if exact is None:  # a search too long for the map's ragged walls (or a rounding)
        return taut
    xy = grid.origin + exact[1] * grid.resolution
    xy[0], xy[-1] = ends  # exactly, not through cell units and back
    return xy, polyline_length(xy)


def taut_path(world: World, start: Sequence[float], goal: Sequence[float]) -> tuple[np.ndarray, float] | None:
    """The grid's shortest path pulled taut through passable cells' centres, from ``start``
    to ``goal`` exactly: ``(path_xy, length_m)``, or ``None`` when the goal cannot be
    reached. A few per cent longer than :func:`optimal_path`, which it bounds.

    Raises
    ------
    PoseError
        As :func:`validate_pose`.
    """
    s, g = _end_cells(world, start, goal)
    return _taut_path(world, s, g, start, goal)


def _taut_path(world: World, s, g, start, goal) -> tuple[np.ndarray, float] | None:
    found = world.graph.path(s, g)
    if found is None:
        return None
    grid = world.truth_2d
    xy = grid.origin + (shortcut_path(world.passable, found[0]) + 0.5) * grid.resolution
    xy = np.vstack([np.asarray(start, float), xy[1:-1], np.asarray(goal, float)])
    return xy, polyline_length(xy)


def reachable(world: World, start: Sequence[float], goal: Sequence[float]) -> bool:
    """Whether a robot of the world's radius can go from ``start`` to ``goal`` on the truth.

    Raises
    ------
    PoseError
        As :func:`validate_pose`.
    """
    s, g = _end_cells(world, start, goal)
    return bool(np.isfinite(world.graph.distances([s])[g]))

