"""The DYNUS-like local planner (docs/simulator.md, 'The baseline: DYNUS alone').

What DYNUS does in goal mode, and what this module reproduces on a 2D map:

1. **Projection.** Each replan the local subgoal is ``A + horizon * unit(target - A)``
   (``A``: the robot's position, ``horizon``: 8 m), or the target itself when it is
   nearer (:func:`project_subgoal`). It is not snapped to free space: DYNUS forces a
   box of ``subgoal_free_box_m`` (0.4 m) half-size around it free before the search;
   here the search heads for the passable cell of that box nearest the subgoal on its
   side of any wall, so that neither a wall the box straddles nor the robot's
   clearance is given up.
2. **Local map.** Per axis the local map spans
   ``max(extent of A, subgoal and last path + 2 (margin + |v|), min_extent)``
   (3 m, 15 m) (:func:`local_region`), at the belief's own resolution unless
   ``local_resolution_m`` asks for a coarser one (DYNUS: 0.2 m): the belief is then
   down-sampled by the integer factor ``k = round(local_resolution_m / r)``, a coarse
   cell occupied if any of its fine cells is, known free if all are.
3. **Search** on the local cells in which the robot keeps clear of every believed
   wall (below), with **unknown treated as free**, with
   :mod:`vlmnav.perception.geodesic` (exact sqrt 2 diagonals, no corner cutting); the
   grid path is then pulled taut through those cells
   (:func:`~vlmnav.maps.visibility.shortcut_path`), as DYNUS turns its search path
   into a smooth trajectory, so that its length is not the 8-connected staircase's.
4. **Execution.** Only the prefix of the path that runs through known-free cells of
   the fine belief map is executed: the path is cut where it first touches a cell
   that is not known free (:func:`known_free_prefix`, exact cell traversal). When that
   leaves nothing to drive (the way on enters unknown cells right beside the robot, as
   in a 3D LiDAR's vertical blind zone), the robot drives ``look_around_m`` through
   known free space instead, the way that costs least on to the target, so that its
   sensor sees those cells from farther off (DYNUS itself plans into unknown space).

Clearance. A local cell is passable when every fine cell centre in it lies more than
``robot.radius_m + local_inflation_m`` (0.3 m) from every believed-occupied cell
centre, measured on the fine map (:meth:`CoarseMap.clear`, by a Euclidean
distance transform): at the belief's resolution that is the rule by which the
optimum's map admits a cell (:func:`~vlmnav.perception.projection.passable_cells`),
so the local planner passes every gap the optimum passes and keeps the robot as far
from the walls as the optimum's own path does (between two cell centres a segment may
come half a cell's diagonal nearer). DYNUS's 0.2 m map, whose walls the "any fine
cell" rule moves outwards by up to a cell, cannot both keep a 0.3 m robot off the
walls and pass a 0.9 m door, which is why it is not the default. Only the robot's own
cell is exempt (it may stand nearer a wall it has just seen), and in the rare escape
of :func:`plan_local` the cells around it. The known-free cut admits only cells
observed free, so the executed path never touches an occupied cell of the belief,
nor -- with a sensor that marks free only what its rays crossed -- one of the ground
truth.

>>> import numpy as np
>>> from vlmnav.maps.grid import FREE, OCCUPIED, Grid2D
>>> from vlmnav.settings import Settings
>>> s = np.full((100, 60), FREE, np.uint8)
>>> s[50, :40] = OCCUPIED                        # a wall x = 5.0-5.1 m, y < 4 m
>>> plan = plan_local(Grid2D(s, 0.1), (2.0, 2.0), (8.0, 2.0), Settings())
>>> plan.ok, plan.reached_target, round(float(plan.executed_xy[:, 1].max()), 2)
(True, True, 4.35)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from vlmnav.errors import MapError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, stacked_states
from vlmnav.maps.visibility import segments_clear, shortcut_path
from vlmnav.perception.geodesic import GridGraph, polyline_length
from vlmnav.perception.projection import crop_padded, disk_around
from vlmnav.perception.window import block_stack
from vlmnav.settings import Settings

#: A path stops this many cells (of the fine map) before the first cell it may not touch.
_STOP_BEFORE_CELLS = 1e-6


@dataclass(frozen=True, eq=False)
class LocalPlan:
    """One replan of the local planner.

    ``path_xy`` is the whole searched path from the robot to ``subgoal_xy`` (unknown
    treated as free), ``executed_xy`` its known-free prefix, the part the robot may
    drive (it starts at the robot). ``reached_target`` is true when the executed part
    ends at ``target_xy`` itself. When the search fails, ``path_xy`` and
    ``executed_xy`` hold the robot's position only and ``failure`` says why.
    ``whole_map``: the search ran on the whole belief map; ``backed_out``: it also
    opened the inflation around the robot (see :func:`plan_local`), so near the
    robot the path keeps less than the usual clearance (it still touches known-free
    cells only); ``looked_around``: the known-free prefix of ``path_xy`` was empty, and
    ``executed_xy`` is the way through known free space of :func:`plan_local`'s
    ``look_around_m`` instead.
    """

    target_xy: tuple[float, float]
    subgoal_xy: tuple[float, float]
    path_xy: np.ndarray
    executed_xy: np.ndarray
    reached_target: bool
    failure: str | None = None
    whole_map: bool = False
    backed_out: bool = False
    looked_around: bool = False

    @property
    def ok(self) -> bool:
        return self.failure is None

    @property
    def length_m(self) -> float:
        """Length of the executed part."""
        return polyline_length(self.executed_xy)


def project_subgoal(
    a_xy: Sequence[float], target_xy: Sequence[float], horizon_m: float
) -> tuple[float, float]:
    """DYNUS's local subgoal: ``A + horizon * unit(target - A)``, or the target if nearer.

    >>> project_subgoal((0.0, 0.0), (30.0, 40.0), 8.0)
    (4.8, 6.4)
    >>> project_subgoal((0.0, 0.0), (3.0, 4.0), 8.0)
    (3.0, 4.0)
    """
    ax, ay = float(a_xy[0]), float(a_xy[1])
    tx, ty = float(target_xy[0]), float(target_xy[1])
    d = math.hypot(tx - ax, ty - ay)
    if d <= horizon_m:
        return (tx, ty)
    f = horizon_m / d
    return (ax + f * (tx - ax), ay + f * (ty - ay))


def local_region(
    points: np.ndarray, speed: float, margin_m: float, min_extent_m: float
) -> tuple[float, float, float, float]:
    """World bounds ``(x_min, x_max, y_min, y_max)`` of DYNUS's local map.

    Per axis the size is ``max(extent of points + 2 (margin + |speed|), min_extent)``,
    centred on the points' bounding box.

    >>> local_region(np.array([[0.0, 0.0], [8.0, 0.0]]), 1.0, 3.0, 15.0)
    (-4.0, 12.0, -7.5, 7.5)
    """
    pts = np.asarray(points, float).reshape(-1, 2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    size = np.maximum(hi - lo + 2.0 * (margin_m + abs(speed)), min_extent_m)
    centre = (lo + hi) / 2.0
    x0, y0 = centre - size / 2.0
    x1, y1 = centre + size / 2.0
    return (float(x0), float(x1), float(y0), float(y1))


def coarse_factor(resolution: float, local_resolution_m: float | None) -> int:
    """Integer down-sampling factor from the belief's resolution to the local one
    (``None``: the belief's own, 1).

    >>> coarse_factor(0.1, 0.2), coarse_factor(0.05, 0.2), coarse_factor(0.03, 0.2), coarse_factor(0.25, 0.2)
    (2, 4, 7, 1)
    >>> coarse_factor(0.05, None)
    1
    """
    if local_resolution_m is None:
        return 1
    return max(1, round(local_resolution_m / resolution))


@dataclass(frozen=True, eq=False)
class CoarseMap:
    """A block of the belief down-sampled by ``k``: ``occupied`` if any fine cell is,
    ``known_free`` if all are. ``wall_distance2`` is, for each coarse cell, the smallest
    squared distance, in fine cells, from one of its fine cell centres to the nearest
    believed-occupied fine cell centre (walls up to the ``reach_m`` that
    :func:`downsample` was given beyond the block count; beyond the map's edge there
    are none): an integer, so that :meth:`clear` draws the line exactly where
    :func:`~vlmnav.perception.projection.passable_cells` does.
    ``block0`` is the coarse index (on the lattice of multiples of ``k`` from the map's
    corner) of ``occupied[0, 0]``."""

    occupied: np.ndarray
    known_free: np.ndarray
    wall_distance2: np.ndarray
    k: int
    block0: tuple[int, int]
    resolution: float
    map_origin: tuple[float, float]

    def cell_of(self, xy: Sequence[float]) -> tuple[int, int]:
        """Coarse cell (local indices) containing ``xy``, clipped to the block."""
        ix = math.floor((xy[0] - self.map_origin[0]) / self.resolution) - self.block0[0]
        iy = math.floor((xy[1] - self.map_origin[1]) / self.resolution) - self.block0[1]
        nx, ny = self.occupied.shape
        return (min(max(ix, 0), nx - 1), min(max(iy, 0), ny - 1))

    def clear(self, clearance_m: float) -> np.ndarray:
        """The coarse cells all of whose fine cell centres lie more than ``clearance_m``
        from every believed-occupied fine cell centre (the tolerance of
        :func:`~vlmnav.perception.projection.disk`)."""
        need = clearance_m / (self.resolution / self.k)
        return (self.wall_distance2 > need * need + 1e-9) & ~self.occupied

    def centres(self, cells: np.ndarray) -> np.ndarray:
        """World centres of local coarse cells ``(N, 2)``."""
        cells = np.asarray(cells, float)
        origin = np.asarray(self.map_origin) + np.asarray(self.block0) * self.resolution
        return origin + (cells + 0.5) * self.resolution


def downsample(
    grid: Grid2D,
    k: int,
    bounds: tuple[float, float, float, float] | None = None,
    reach_m: float = 0.0,
) -> CoarseMap:
    """Down-sample ``grid`` by ``k`` over ``bounds`` (world, clipped to the map; default all).

    Blocks that stick out of the map are completed with occupied cells: the robot
    cannot leave the map. Clearances are measured on the fine map, counting walls up
    to ``reach_m`` outside the block, so that a cell at the block's edge is not taken
    for clear of a wall just beyond it.

    >>> from vlmnav.maps.grid import UNKNOWN
    >>> s = np.full((4, 4), FREE, np.uint8); s[0, 0] = OCCUPIED; s[3, 3] = UNKNOWN
    >>> c = downsample(Grid2D(s, 0.1), 2)
    >>> c.occupied.astype(int).tolist(), c.known_free.astype(int).tolist()
    ([[1, 0], [0, 0]], [[0, 1], [1, 0]])
    >>> c.wall_distance2.tolist()  # squared, in fine cells, from the wall at (0, 0)
    [[0.0, 4.0], [4.0, 8.0]]
    """
    nx, ny = grid.shape
    r = grid.resolution
    nbx, nby = -(-nx // k), -(-ny // k)
    if bounds is None:
        bx0, bx1, by0, by1 = 0, nbx, 0, nby
    else:
        x0, x1, y0, y1 = bounds
        ox, oy = grid.origin
        bx0 = max(math.floor((x0 - ox) / (r * k)), 0)
        bx1 = min(math.ceil((x1 - ox) / (r * k)), nbx)
        by0 = max(math.floor((y0 - oy) / (r * k)), 0)
        by1 = min(math.ceil((y1 - oy) / (r * k)), nby)
        if bx1 <= bx0 or by1 <= by0:
            raise MapError(f"local map bounds {bounds} do not overlap the map {grid.extent}")
    # the block, grown by a margin of fine cells for the clearance; where it leaves the
    # map it is occupied (the robot cannot leave the map), but the clearance counts the
    # map's own walls only, as the optimum's map does
    m = math.ceil(reach_m / r) + 1
    box = (slice(bx0 * k - m, bx1 * k + m), slice(by0 * k - m, by1 * k + m))
    fine = crop_padded(grid.states, box, OCCUPIED)
    walls = crop_padded(grid.states, box, UNKNOWN) == OCCUPIED
    # a block with no wall within its margin is clear to any distance that matters; the
    # squared distances between cell centres are integers, rounded off the float sqrt
    if walls.any():
        distance2 = np.rint(ndimage.distance_transform_edt(~walls) ** 2)
    else:
        distance2 = np.full(walls.shape, np.inf)
    inner = (slice(m, -m), slice(m, -m))
    occupied, free_count = stacked_states(block_stack(fine[inner], k))
    known_free = ~occupied & (free_count == k * k)
    nearest2 = block_stack(distance2[inner], k).min(axis=0)
    return CoarseMap(occupied, known_free, nearest2, k, (bx0, by0), r * k, grid.origin)


def clearance_needed_m(settings: Settings) -> float:
    """How far every fine cell centre of a passable local cell lies from believed walls'
    cell centres, at least.

    >>> clearance_needed_m(Settings())
    0.3
    """
    return settings.robot.radius_m + settings.motion.local_inflation_m


def known_free_prefix(grid: Grid2D, polyline: np.ndarray) -> tuple[np.ndarray, bool]:
    """The longest prefix of ``polyline`` that touches only known-free cells of ``grid``.

    A segment *touches* every cell whose closed square it meets, corners included,
    so a path that grazes the corner of an unknown or occupied cell is cut there.
    The prefix stops a hair (a millionth of a cell) before the first such cell.
    Returns ``(prefix (M, 2), cut)`` where ``cut`` says whether the polyline was
    shortened; a prefix of one point means the robot cannot move at all.

    >>> from vlmnav.maps.grid import UNKNOWN
    >>> s = np.full((10, 1), FREE, np.uint8); s[6] = UNKNOWN
    >>> prefix, cut = known_free_prefix(Grid2D(s, 1.0), np.array([[0.5, 0.5], [9.5, 0.5]]))
    >>> prefix.round(3).tolist(), cut
    ([[0.5, 0.5], [6.0, 0.5]], True)
    """
    pts = np.asarray(polyline, float).reshape(-1, 2)
    origin = np.asarray(grid.origin)
    r = grid.resolution
    states = grid.states
    nx, ny = states.shape
    if len(pts) == 1:
        u = (pts[0] - origin) / r
        return pts.copy(), _first_bad_crossing(states, nx, ny, u, u) is not None
    out = [pts[0]]
    for p0, p1 in zip(pts[:-1], pts[1:], strict=True):
        u0, u1 = (p0 - origin) / r, (p1 - origin) / r
        t_bad = _first_bad_crossing(states, nx, ny, u0, u1)
        if t_bad is None:
            out.append(p1)
            continue
        seg = np.hypot(*(u1 - u0))
        t_stop = max(t_bad - _STOP_BEFORE_CELLS / max(seg, 1e-12), 0.0)
        if t_stop > 0.0:
            out.append(p0 + t_stop * (p1 - p0))
        return np.asarray(out), True
    return np.asarray(out), False


def _first_bad_crossing(states, nx, ny, u0, u1) -> float | None:
    """Segment parameter at which the segment ``u0 -> u1`` (cell units) first touches a
    cell that is not FREE or is off the map; ``None`` if it never does."""
    d = u1 - u0
    ts = [np.array([0.0, 1.0])]
    for ax in (0, 1):
        if d[ax] != 0.0:
            lo, hi = sorted((u0[ax], u1[ax]))
            lines = np.arange(math.ceil(lo), math.floor(hi) + 1, dtype=float)
            ts.append((lines - u0[ax]) / d[ax])
    t = np.unique(np.clip(np.concatenate(ts), 0.0, 1.0))
    at = u0 + t[:, None] * d  # break points: on cell boundaries (or the end points)
    mid = u0 + ((t[:-1] + t[1:]) / 2.0)[:, None] * d  # inside one cell each
    eps = 1e-9
    times, ix, iy = [], [], []
    # cells whose closed square contains a break point: floor(u -/+ eps) on each axis
    for sx in (-eps, eps):
        for sy in (-eps, eps):
            times.append(t)
            ix.append(np.floor(at[:, 0] + sx))
            iy.append(np.floor(at[:, 1] + sy))
    times.append(t[:-1])
    ix.append(np.floor(mid[:, 0]))
    iy.append(np.floor(mid[:, 1]))
    times = np.concatenate(times)
    ix = np.concatenate(ix).astype(np.int64)
    iy = np.concatenate(iy).astype(np.int64)
    inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    bad = ~inside
    bad[inside] = states[ix[inside], iy[inside]] != FREE
    if not bad.any():
        return None
    return float(times[bad].min())


def plan_local(
    belief: Grid2D,
    robot_xy: Sequence[float],
    target_xy: Sequence[float],
    settings: Settings,
    speed: float = 0.0,
    last_path: np.ndarray | None = None,
) -> LocalPlan:
    """One DYNUS-like replan on the robot's 2D belief map toward ``target_xy``.

    The local subgoal can land where the local map gives no way to it: inside a wall
    (it is not snapped) or in an enclosed pocket (the unobserved inside of a thick
    wall). DYNUS's local map then grows with its last path; here the search is run
    on the whole belief map toward the target itself, so that the robot follows the
    optimistic route instead of spinning in place. If that fails too, the robot may
    stand inside the inflation (it drove there before a wall beside it was seen): the
    search is run once more with the obstacle-free cells within the inflation radius
    of the robot opened, so that it backs away from the wall. Only when the target
    cannot be reached even so is the plan a failure: the target is walled off in the
    belief.

    Examples
    --------
    A corridor whose far end is unknown: the search runs through the unknown part,
    the robot may drive only to where the known free space ends.

    >>> from vlmnav.maps.grid import UNKNOWN
    >>> s = np.full((200, 30), OCCUPIED, np.uint8)
    >>> s[:100, 5:25] = FREE; s[100:190, 5:25] = UNKNOWN
    >>> plan = plan_local(Grid2D(s, 0.1), (4.0, 1.5), (18.0, 1.5), Settings())
    >>> plan.ok, plan.subgoal_xy, round(float(plan.executed_xy[-1, 0]), 2), plan.reached_target
    (True, (12.0, 1.5), 10.0, False)
    """
    m = settings.motion
    a = (float(robot_xy[0]), float(robot_xy[1]))
    target = (float(target_xy[0]), float(target_xy[1]))
    subgoal = project_subgoal(a, target, m.horizon_m)
    points = [np.asarray([a, subgoal])]
    if last_path is not None and len(last_path):
        points.append(np.asarray(last_path, float).reshape(-1, 2))
    bounds = local_region(np.concatenate(points), speed, m.local_margin_m, m.local_min_extent_m)
    k = coarse_factor(belief.resolution, m.local_resolution_m)
    reach = clearance_needed_m(settings) + k * belief.resolution
    plan = _search(belief, downsample(belief, k, bounds, reach), a, target, subgoal, settings)
    if plan is None:
        whole = downsample(belief, k, reach_m=reach)
        plan = _search(belief, whole, a, target, target, settings, whole_map=True)
        if plan is None:
            plan = _search(belief, whole, a, target, target, settings, whole_map=True, escape=True)
    if plan is None:
        here = np.asarray([a])
        return LocalPlan(
            target, subgoal, here, here.copy(), False,
            failure=(
                f"no path from ({a[0]:.2f}, {a[1]:.2f}) to ({target[0]:.2f}, {target[1]:.2f}) "
                "even with unknown space as free: the target is walled off in the robot's map"
            ),
            whole_map=True,
        )
    return plan


def local_planner_reaches(grid: Grid2D, start_xy: Sequence[float], goal_xy: Sequence[float], settings: Settings) -> bool:
    """Can :func:`plan_local`, searching the whole of ``grid`` as its last resort does,
    find a way from ``start_xy`` to ``goal_xy``?

    On the ground truth this says whether a start/goal pair is feasible for the
    simulated robot at all. The optimum (:func:`~vlmnav.sim.worlds.optimal_path`) is
    searched on the fine map with the robot's radius; with its default local map (the
    belief's own resolution, no inflation beyond the radius) the local planner passes
    the same gaps, but a coarser ``local_resolution_m`` or an inflation closes gaps a
    little wider than the robot.

    A corridor 1 m wide passes; so does a gap of 0.65 m across it (wall-cell centres
    0.7 m apart: a robot of radius 0.3 m fits on the 5 cm map), but not on DYNUS's
    0.2 m local map:

    >>> from vlmnav.maps.grid import OCCUPIED
    >>> s = np.full((200, 40), OCCUPIED, np.uint8)
    >>> s[10:190, 10:30] = FREE                       # 9 x 1 m
    >>> local_planner_reaches(Grid2D(s, 0.05), (1.0, 1.0), (9.0, 1.0), Settings())
    True
    >>> s[100:102, 10:30] = OCCUPIED; s[100:102, 14:27] = FREE  # a 0.65 m gap across it
    >>> local_planner_reaches(Grid2D(s, 0.05), (1.0, 1.0), (9.0, 1.0), Settings())
    True
    >>> dynus_map = Settings().updated(motion={"local_resolution_m": 0.2})
    >>> local_planner_reaches(Grid2D(s, 0.05), (1.0, 1.0), (9.0, 1.0), dynus_map)
    False
    """
    a = (float(start_xy[0]), float(start_xy[1]))
    g = (float(goal_xy[0]), float(goal_xy[1]))
    k = coarse_factor(grid.resolution, settings.motion.local_resolution_m)
    whole = downsample(grid, k, reach_m=clearance_needed_m(settings) + k * grid.resolution)
    return any(
        _search(grid, whole, a, g, g, settings, whole_map=True, escape=escape) is not None
        for escape in (False, True)
    )


def _search(belief, coarse: CoarseMap, a, target, subgoal, settings, whole_map=False, escape=False):
    """Search ``a -> subgoal`` on ``coarse``; ``None`` when the subgoal cannot be reached."""
    need = clearance_needed_m(settings)
    clear = coarse.clear(need)
    passable = clear.copy()
    start = coarse.cell_of(a)
    if escape:
        # the robot stands nearer a wall than its clearance (it drove there before the
        # wall was seen): the cells around it that hold no obstacle are opened, so that
        # it backs away instead of being walled in by its own safety margin
        xs, ys, near = disk_around(passable.shape, start, need / coarse.resolution + 1)
        passable[xs, ys] |= near & ~coarse.occupied[xs, ys]
    # the search starts where the robot is, even when that is nearer a wall than the
    # clearance; it never ends there
    passable[start] = True
    goal = coarse.cell_of(subgoal)
    # DYNUS forces a box round its unsnapped subgoal free; here the search heads for the
    # clear cell of that box nearest the subgoal, and ends at the target itself only
    # when the target's own cell is clear
    exact = subgoal == target and goal == coarse.cell_of(target) and bool(clear[goal])
    if not clear[goal]:
        goal = _nearest_clear_in_box(clear, coarse, subgoal, settings.motion.subgoal_free_box_m)
        if goal is None:
            return None
    searched = GridGraph(passable)
    found = searched.path(start, goal)
    if found is None:
        return None
    polyline = _pull_taut(passable, coarse, found[0], a, target if exact else None)
    executed, cut = known_free_prefix(belief, polyline)
    looked_around = False
    # a cut a hair from the robot leaves it standing as surely as no prefix at all
    if cut and polyline_length(executed) < 1e-3 * belief.resolution and settings.motion.look_around_m is not None:
        aside = _look_around(belief, coarse, searched, start, goal, a, settings.motion.look_around_m)
        if aside is not None:
            executed, looked_around = aside, True
    reached = (not cut) and exact
    return LocalPlan(
        target, subgoal, polyline, executed, reached,
        whole_map=whole_map, backed_out=escape, looked_around=looked_around,
    )


def _look_around(belief, coarse: CoarseMap, searched: GridGraph, start, goal, a, distance_m: float) -> np.ndarray | None:
    """Where the robot drives when the way to ``goal`` enters unknown cells right beside
    it: a path through known-free passable cells to the cell at least ``distance_m``
    (geodesic) away that costs least, driven there and then on to ``goal`` with unknown
    space as free; ``None`` when there is no such cell. ``searched`` is the graph of the
    passable cells the search ran on.

    A sensor that sees nothing close by (a 3D LiDAR's blind zone) never reveals those
    cells while the robot stands beside them; from farther off it does. DYNUS itself
    plans into unknown space; this simulator drives known-free cells only.
    """
    known = searched.passable & coarse.known_free
    known[start] = True
    graph = GridGraph(known)
    from_robot = graph.distances([start])
    cost = from_robot + searched.distances([goal])
    cost[from_robot * coarse.resolution < distance_m] = np.inf
    if not np.isfinite(cost).any():
        return None
    best = np.unravel_index(int(np.argmin(cost)), cost.shape)
    cells, _ = graph.path(start, best)
    executed, _ = known_free_prefix(belief, _pull_taut(known, coarse, cells, a, None))
    # on a local map coarser than the belief, the robot's own block counts as known free
    # even when some of its cells are not, and the way out of it may be cut at once
    return executed if polyline_length(executed) >= 1e-3 * belief.resolution else None


def _nearest_clear_in_box(clear: np.ndarray, coarse: CoarseMap, xy, half_m: float) -> tuple[int, int] | None:
    """The ``clear`` cell of the box of half-size ``half_m`` around ``xy`` nearest ``xy``
    that a straight line from ``xy`` reaches without crossing a believed wall; ``None``
    if there is none, or ``xy`` lies in a wall."""
    if coarse.occupied[coarse.cell_of(xy)]:
        return None
    x0, y0 = coarse.cell_of((xy[0] - half_m, xy[1] - half_m))
    x1, y1 = coarse.cell_of((xy[0] + half_m, xy[1] + half_m))
    cells = np.argwhere(clear[x0 : x1 + 1, y0 : y1 + 1]) + (x0, y0)
    if not len(cells):
        return None
    origin = np.asarray(coarse.map_origin) + np.asarray(coarse.block0) * coarse.resolution
    at = (np.asarray(xy, float) - origin) / coarse.resolution
    cells = cells[segments_clear(~coarse.occupied, at, cells + 0.5)]
    if not len(cells):
        return None
    best = cells[int(np.argmin(np.hypot(*(cells + 0.5 - at).T)))]
    return (int(best[0]), int(best[1]))


def _pull_taut(passable, coarse: CoarseMap, cells: np.ndarray, a, end) -> np.ndarray:
    """The grid path as the robot drives it: from ``a`` itself, pulled taut through
    passable cells (DYNUS smooths its search path into a trajectory), ending at ``end``
    (the exact target) when given, else at the last cell's centre.

    ``a`` lies inside the first cell and ``end`` inside the last, so the first and
    last hops are checked from and to those exact points: the robot never drives back
    to a cell centre it has already passed.
    """
    origin = np.asarray(coarse.map_origin) + np.asarray(coarse.block0) * coarse.resolution
    a_cells = (np.asarray(a) - origin) / coarse.resolution
    centres = cells + 0.5
    if len(cells) > 1:
        clear = segments_clear(passable, a_cells, centres[1:])
        clear[0] = True  # a and the second cell are joined through the first cell
        first = 1 + int(np.flatnonzero(clear)[-1])
        kept = shortcut_path(passable, cells[first:]) + 0.5
    else:
        kept = centres
    points = [a_cells[None, :], kept]
    if end is not None:
        end_cells = (np.asarray(end) - origin) / coarse.resolution
        before = kept[-2] if len(kept) > 1 else a_cells
        if segments_clear(passable, before, end_cells[None, :])[0]:
            points[-1] = kept[:-1]  # the last cell's centre is not needed on the way to ``end``
        points.append(end_cells[None, :])
    return _drop_repeats(origin + np.vstack(points) * coarse.resolution)


def _drop_repeats(xy: np.ndarray) -> np.ndarray:
    keep = np.ones(len(xy), bool)
    keep[1:] = np.any(np.abs(np.diff(xy, axis=0)) > 1e-12, axis=1)
    return xy[keep]
