"""The planning view: everything a scorer may know at one decision.

:func:`build_planning_view` runs the first three stages of docs/how-it-works.md -- 3D to 2D, window,
candidates -- on what the robot has observed and returns a
:class:`PlanningView`. Scorers receive nothing else.

The goal-like candidate (docs/how-it-works.md, stage 3): the goal ``G`` when it lies in the
window and is reachable through known free space; outside the window its
projection ``P`` on the window border, or ``K`` where a wall stops the straight
line first. Where the paper leaves it open -- the goal in the window but not yet
reachable, or its projection not reachable -- the candidate is "straight on": where
the shortest way to the goal (or its projection) through space not seen occupied
leaves the known free space (labelled ``P``, or the projection's letter). That is
where a local planner that takes unknown space as free heads, as DYNUS alone does,
so straight on is among the choices whenever there is a frontier at all. The way is
searched near the window; when seen walls block every way there, on the seen part
of the map, and where it leaves the window still in known space, straight on is its
last cell in view (back along a corridor, say).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from vlmnav.candidates.frontier import frontier_clusters, frontier_mask
from vlmnav.candidates.model import Candidate
from vlmnav.errors import MapError, PoseError
from vlmnav.maps.grid import OCCUPIED, UNKNOWN, Grid2D, VoxelGrid, finite_xy
from vlmnav.perception.geodesic import GridGraph
from vlmnav.perception.projection import (
    bounding_box,
    crop_padded,
    dilate_disk,
    flatten_band,
    nearest_true,
    reachable_map,
)
from vlmnav.perception.window import MapWindow, block_stack, fit_window, robot_window
from vlmnav.settings import Settings


@dataclass(frozen=True)
class Target:
    """What the map shows as the goal: ``G`` (in the window), ``P`` (projection on the
    window border) or ``K`` (projection stopped by a wall)."""

    label: str
    world: tuple[float, float]
    cell: tuple[int, int]
    map_rc: tuple[int, int]


@dataclass(frozen=True, eq=False)
class PlanningView:
    """One decision's input: the robot's reachable 2D map, the VLM window and the candidates.

    ``distance_from_robot`` holds geodesic metres through known free space from the
    robot (``inf`` where unreachable or outside the searched region, which covers
    the window with a margin). ``goal_cell`` may lie outside ``map`` (a map that has
    not grown as far as the goal yet): cells outside the map are unknown. A goal given
    inside a seen obstacle is planned for at the nearest point the robot fits
    (``candidates.goal_snap_m``): ``goal_xy`` is that point, and ``goal_note`` says so.
    ``robot_on_unknown``: the map shows the robot's own cell unknown (a sensor's blind
    zone round it, say), and only its footprint was taken as free.
    """

    map: Grid2D
    passable: np.ndarray
    window: MapWindow
    robot_xy: tuple[float, float]
    robot_cell: tuple[int, int]
    robot_rc: tuple[int, int]
    goal_xy: tuple[float, float]
    goal_cell: tuple[int, int]
    goal_rc: tuple[int, int] | None
    goal_reachable: bool
    target: Target
    candidates: tuple[Candidate, ...]
    distance_from_robot: np.ndarray
    settings: Settings
    excluded_xy: tuple[tuple[float, float], ...] = ()
    goal_note: str | None = None
    robot_on_unknown: bool = False

    def candidate(self, label: str) -> Candidate:
        for c in self.candidates:
            if c.label == label:
                return c
        raise KeyError(label)

    @property
    def labels(self) -> list[str]:
        return [c.label for c in self.candidates]

    def excludes(self, xy) -> bool:
        """Is ``xy`` within ``candidates.exclude_radius_m`` of an excluded place?"""
        return _near_any(xy, self.excluded_xy, self.settings.candidates.exclude_radius_m)

    def best_label(self, beliefs: dict[str, float]) -> str:
        """The label with the highest belief; ties go to the candidate nearer the robot
        (geodesic), as the paper's prompt asks, then to the label."""
        return min(
            beliefs,
            key=lambda lb: (-round(beliefs[lb], 9), self.candidate(lb).geodesic_m, lb),
        )

    def to_dict(self) -> dict:
        """JSON-ready summary (no arrays)."""
        return {
            "robot": {
                "world": list(self.robot_xy),
                "cell": list(self.robot_cell),
                "map_rc": list(self.robot_rc),
                "on_unknown": self.robot_on_unknown,
            },
            "goal": {
                "world": list(self.goal_xy),
                "cell": list(self.goal_cell),
                "map_rc": list(self.goal_rc) if self.goal_rc else None,
                "reachable": self.goal_reachable,
                "note": self.goal_note,
            },
            "target": {
                "label": self.target.label,
                "world": list(self.target.world),
                "map_rc": list(self.target.map_rc),
            },
            "window": {
                "k": self.window.k,
                "size_cells": self.window.size_cells,
                "size_m": self.window.size_m,
                "bounds": list(self.window.world_bounds()),
            },
            "candidates": [c.to_dict() for c in self.candidates],
        }


class ViewRepeats:
    """Tells a view that repeats the last one noted: the same candidate labels, the robot
    within ``within_m`` of where it was (straight on is decided again every cycle, half a
    metre on, with the same candidates). For recorders that keep one snapshot of each.
    """

    def __init__(self, within_m: float = 1.0) -> None:
        self.within_m = within_m
        self._last: tuple[tuple[float, float], tuple[str, ...]] | None = None

    def repeats(self, view: PlanningView) -> bool:
        if self._last is None:
            return False
        xy, labels = self._last
        return labels == tuple(view.labels) and math.dist(xy, view.robot_xy) < self.within_m

    def note(self, view: PlanningView) -> None:
        self._last = (view.robot_xy, tuple(view.labels))


def to_2d(occupancy: Grid2D | VoxelGrid, settings: Settings) -> Grid2D:
    """The 2D map of an occupancy input: a voxel grid is flattened over the robot's band."""
    if isinstance(occupancy, Grid2D):
        return occupancy
    if isinstance(occupancy, VoxelGrid):
        r = settings.robot
        return flatten_band(occupancy, r.z_min_m, r.z_max_m, r.min_free_fraction)
    raise MapError(
        f"occupancy must be a vlmnav Grid2D or VoxelGrid, got {type(occupancy).__name__}"
    )


def _near_any(xy, places, radius_m: float) -> bool:
    return any(math.dist(xy, p) <= radius_m for p in places)


def build_planning_view(
    occupancy: Grid2D | VoxelGrid,
    robot_xy: tuple[float, float],
    goal_xy: tuple[float, float],
    settings: Settings | None = None,
    exclude_xy: Sequence[Sequence[float]] = (),
) -> PlanningView:
    """Steps 1-3 of the pipeline: 3D to 2D, window, candidates.

    ``exclude_xy`` are places the robot's own stack has found it cannot reach (its
    local planner found no way to a subgoal there): candidates within
    ``candidates.exclude_radius_m`` of one are left out, so that the same
    unreachable subgoal is not chosen again and again.

    The goal may lie outside the map (a growing SLAM map that does not reach it yet):
    the view is then the one of the same map padded with unknown cells just far enough
    to hold the goal (on the low sides by a multiple of the window's down-sampling
    factor, which keeps its block lattice).

    Raises :class:`~vlmnav.errors.PoseError` when the robot is outside the map or in a
    wall, when ``robot_xy`` or ``goal_xy`` is not a finite point ``(x, y)``, or when
    ``exclude_xy`` is not a sequence of finite points ``(x, y)`` (``None``: none).

    Examples
    --------
    >>> import numpy as np
    >>> from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D
    >>> s = np.full((200, 40), UNKNOWN, np.uint8); s[:100, 5:35] = FREE
    >>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
    >>> [(c.label, c.kind) for c in view.candidates], view.target.label
    ([('C1', 'frontier'), ('C2', 'frontier'), ('P', 'projection')], 'G')

    The frontiers run along the free strip's long sides; ``P``, straight on, is its
    east end, where the way to the goal enters unknown space:

    >>> [round(v, 2) for v in view.candidate("P").world]
    [9.95, 2.05]
    """
    settings = settings or Settings()
    robot_xy = finite_xy(robot_xy, "robot position")
    goal_xy = finite_xy(goal_xy, "goal position")
    excluded = _points(exclude_xy, "exclude_xy")
    grid = to_2d(occupancy, settings)
    goal_cell = grid.world_to_cell(goal_xy)  # may lie outside the map: unknown there
    goal_xy, goal_cell, goal_note = _goal_the_robot_fits(
        grid, goal_xy, goal_cell, settings.robot.radius_m, settings.candidates.goal_snap_m
    )
    rm = reachable_map(grid, robot_xy, settings.robot.radius_m)
    robot_on_unknown = bool(grid.states[grid.world_to_cell(robot_xy)] == UNKNOWN)  # on the map: reachable_map checked
    observed = grid  # as sensed (rm.grid shows free only what the robot's body can cover)
    grid, passable, robot_cell = rm.grid, rm.passable, rm.robot_cell
    r = grid.resolution
    ws = settings.window
    if ws.mode == "robot":
        window = robot_window(grid, robot_cell, ws.size_cells, ws.size_m, ws.free_fraction)
    else:
        window = fit_window(grid, [robot_cell, goal_cell], ws.size_cells, ws.size_m, ws.free_fraction)

    # Geodesic search region: the window with a margin of an eighth of its span, cut to
    # the map. Paths that leave it are rare and only make a candidate look farther.
    span = window.k * window.size_cells
    x0, y0 = window.cell0
    margin = span // 8
    region = (
        slice(max(x0 - margin, 0), min(x0 + span + margin, grid.shape[0])),
        slice(max(y0 - margin, 0), min(y0 + span + margin, grid.shape[1])),
    )
    # A goal off the map is planned for as on the map padded with unknown cells just far
    # enough to hold it (cells [pad_lo, pad_hi)): the searches for straight on, through
    # space not seen occupied, run on that. Known space, and so the rest, lies in the map.
    pad_lo = np.minimum(goal_cell, 0)
    pad_hi = np.maximum(np.add(goal_cell, 1), grid.shape)
    around = (
        slice(max(x0 - margin, int(pad_lo[0])), min(x0 + span + margin, int(pad_hi[0]))),
        slice(max(y0 - margin, int(pad_lo[1])), min(y0 + span + margin, int(pad_hi[1]))),
    )
    # The graph needs only the box of the robot's reachable cells in the region (its cost
    # grows with its area, and a growing map is mostly unknown): paths never leave it.
    inner = bounding_box(passable[region])
    box = region if inner is None else tuple(
        slice(part.start + i.start, part.start + i.stop) for part, i in zip(region, inner, strict=True)
    )
    off = (box[0].start, box[1].start)
    graph = GridGraph(passable[box])
    local_robot = (robot_cell[0] - off[0], robot_cell[1] - off[1])
    dist_local = graph.distances([local_robot]) * r
    distance = np.full(grid.shape, np.inf)
    distance[box] = dist_local

    goal_near = rm.reachable_near(goal_cell)
    goal_reachable = goal_near is not None
    goal_in_window = window.contains_cell(goal_cell)
    goal_rc = window.rc_of_cell(goal_cell) if goal_in_window else None

    def make(label, kind, cell, cluster_size=0, length=0.0) -> Candidate | None:
        d = float(distance[cell])
        if not math.isfinite(d):
            return None
        wx, wy = grid.cell_to_world(cell)
        return Candidate(
            label=label,
            kind=kind,
            cell=(int(cell[0]), int(cell[1])),
            world=(wx, wy),
            map_rc=window.rc_of_cell(cell),
            geodesic_m=d,
            goal_cost_m=d + math.hypot(goal_xy[0] - wx, goal_xy[1] - wy),
            cluster_size=cluster_size,
            cluster_length_m=length * r,
        )

    special: list[Candidate] = []
    if goal_in_window:
        target = Target("G", goal_xy, goal_cell, goal_rc)
        if goal_reachable and window.contains_cell(goal_near):
            c = make("G", "goal", goal_near)
            if c is not None:
                special.append(c)
    else:
        target = _projection(grid, window, robot_xy, goal_xy)
        near = rm.reachable_near(target.cell)
        if near is not None and window.contains_cell(near):
            c = make(target.label, "projection", near)
            if c is not None:
                special.append(c)
    straight_on_cell: tuple[int, int] | None = None
    if not goal_reachable and not special:
        # Neither the goal nor its projection can be reached through known free space:
        # "straight on" is where the shortest way to it through space not seen occupied
        # leaves the known free space -- where a local planner that takes unknown space
        # as free, as DYNUS does, heads. In a sealed place there is no such way.
        radius_cells = settings.robot.radius_m / r

        def way_on(part: tuple[slice, slice], toward, cell_m: float) -> tuple[int, int] | None:
            """:func:`_way_on` on the map cut to ``part`` (unknown where ``part`` runs past the
            map's edge, toward a goal off it), ending at the window's edge."""
            lo = (part[0].start, part[1].start)
            inside = np.zeros((part[0].stop - lo[0], part[1].stop - lo[1]), bool)
            inside[max(x0 - lo[0], 0) : max(x0 + span - lo[0], 0),
                   max(y0 - lo[1], 0) : max(y0 + span - lo[1], 0)] = True
            cell = _way_on(
                crop_padded(observed.states, part, UNKNOWN), crop_padded(passable, part, False),
                (robot_cell[0] - lo[0], robot_cell[1] - lo[1]),
                (toward[0] - lo[0], toward[1] - lo[1]), radius_cells, max(1, round(cell_m / r)), inside,
            )
            return None if cell is None else (cell[0] + lo[0], cell[1] + lo[1])

        toward = goal_cell if goal_in_window else target.cell
        straight_on_cell = way_on(around, toward, settings.candidates.straight_on_cell_m)
        if straight_on_cell is None:
            # seen walls block every way in the region: the way on leaves it (back along a
            # corridor, say), which DYNUS, searching its whole map, follows. Search the seen
            # part of the map with the goal and a margin (beyond it all is unknown, so the way
            # can go round), coarser, and stop where the way leaves the window if it is still
            # known there.
            ends = np.array([goal_cell, robot_cell])
            seen = np.concatenate([np.argwhere(observed.states != UNKNOWN), ends])
            lo = np.maximum(seen.min(axis=0) - margin, pad_lo)
            hi = np.minimum(seen.max(axis=0) + margin + 1, pad_hi)
            part = (slice(int(lo[0]), int(hi[0])), slice(int(lo[1]), int(hi[1])))
            straight_on_cell = way_on(part, goal_cell, settings.candidates.straight_on_far_cell_m)

    # Frontier clusters of the window's full-resolution area. A one-cell rim lets the
    # neighbour test at the window's edge see the map beyond; the rim's own cells are
    # not the window's and take no part (as frontier_mask would make every free one).
    wx0, wy0 = max(x0 - 1, 0), max(y0 - 1, 0)
    wx1, wy1 = min(x0 + span + 1, grid.shape[0]), min(y0 + span + 1, grid.shape[1])
    frontiers: list[Candidate] = []
    straight_on_cluster = (0, 0.0)  # size and length of the frontier straight on leads into
    if wx0 < wx1 and wy0 < wy1:
        sub_states = grid.states[wx0:wx1, wy0:wy1]
        sub_reach = passable[wx0:wx1, wy0:wy1] & np.isfinite(distance[wx0:wx1, wy0:wy1])
        sub_frontier = np.zeros(sub_states.shape, bool)
        inner = (
            slice(max(x0, 0) - wx0, min(x0 + span, grid.shape[0]) - wx0),
            slice(max(y0, 0) - wy0, min(y0 + span, grid.shape[1]) - wy0),
        )
        sub_frontier[inner] = frontier_mask(sub_states)[inner]
        min_len = settings.candidates.min_cluster_length_m / r
        max_len = settings.candidates.max_cluster_length_m / r
        for cl in frontier_clusters(sub_states, sub_reach, min_len, max_len, frontier=sub_frontier):
            if straight_on_cell is not None and _touches(cl.cells, straight_on_cell, (wx0, wy0)):
                straight_on_cluster = (cl.size, cl.length_cells)
            if cl.representative is None:
                continue
            cell = (cl.representative[0] + wx0, cl.representative[1] + wy0)
            if not window.contains_cell(cell):
                continue
            c = make("", "frontier", cell, cl.size, cl.length_cells)
            if c is not None and math.dist(c.world, robot_xy) > settings.candidates.min_distance_m:
                frontiers.append(c)

    if straight_on_cell is not None:
        label = "P" if goal_in_window else target.label
        straight_on = make(label, "projection", straight_on_cell, *straight_on_cluster)
        # With no frontier in the window, straight on is where a known way leaves it (out
        # of an explored room, say): a place to drive to, so, like a frontier, not where
        # the robot already stands.
        if straight_on is not None and not frontiers:
            straight_on = replace(straight_on, known_way_out=True)
            if math.dist(straight_on.world, robot_xy) <= settings.candidates.min_distance_m:
                straight_on = None
        if straight_on is not None:
            special.append(straight_on)
    if excluded:
        radius = settings.candidates.exclude_radius_m

        def allowed(c: Candidate) -> bool:
            return not _near_any(c.world, excluded, radius)

        special = [c for c in special if allowed(c)]
        frontiers = [c for c in frontiers if allowed(c)]
    kept = _deduplicate(special, frontiers, graph, off, r, settings)
    kept = _cap(kept, settings.candidates.max_candidates)
    candidates = _label(kept)
    return PlanningView(
        map=grid,
        passable=passable,
        window=window,
        robot_xy=robot_xy,
        robot_cell=robot_cell,
        robot_rc=window.rc_of_cell(robot_cell),
        goal_xy=goal_xy,
        goal_cell=goal_cell,
        goal_rc=goal_rc,
        goal_reachable=goal_reachable,
        target=target,
        candidates=tuple(candidates),
        distance_from_robot=distance,
        settings=settings,
        excluded_xy=excluded,
        goal_note=goal_note,
        robot_on_unknown=robot_on_unknown,
    )


def _goal_the_robot_fits(grid: Grid2D, goal_xy, goal_cell, radius_m: float, snap_m: float):
    """``(goal_xy, goal_cell, None)``, or for a goal inside a seen obstacle, the nearest
    point within ``snap_m`` that the robot fits (no seen obstacle within its radius;
    unknown space counts as free), its cell, and a note saying so.

    A goal given on a wall, or on a table a map shows as occupied, has no way to it;
    planned for as given, it leaves the planner no straight on, only frontiers that lead
    nowhere near it. The point may lie in unknown space (on the wall's unseen side).
    """
    if not grid.contains_cell(goal_cell) or grid.states[goal_cell] != OCCUPIED:
        return goal_xy, goal_cell, None
    r = grid.resolution
    reach = int(math.ceil((snap_m + radius_m) / r)) + 1
    part = (slice(goal_cell[0] - reach, goal_cell[0] + reach + 1), slice(goal_cell[1] - reach, goal_cell[1] + reach + 1))
    fits = ~dilate_disk(crop_padded(grid.states, part, UNKNOWN) == OCCUPIED, radius_m / r)
    near = nearest_true(fits, (reach, reach), snap_m / r)
    where = f"the goal ({goal_xy[0]:g}, {goal_xy[1]:g}) lies in a seen obstacle"
    if near is None:
        return goal_xy, goal_cell, f"{where}, and the robot fits nowhere within {snap_m:g} m of it: planned for as given"
    cell = (int(near[0] + goal_cell[0] - reach), int(near[1] + goal_cell[1] - reach))
    xy = grid.cell_to_world(cell)
    away = math.dist(xy, goal_xy)
    return xy, cell, f"{where}: planning for ({xy[0]:.2f}, {xy[1]:.2f}), the nearest point the robot fits, {away:.2f} m away"


def _points(points, what: str) -> tuple[tuple[float, float], ...]:
    """Finite ``(x, y)`` points of a sequence of them (``None``: none); :class:`PoseError`
    naming ``what`` otherwise (a 3D point too: its z would be dropped unseen)."""
    if points is None:
        return ()
    if isinstance(points, (str, bytes)) or not hasattr(points, "__iter__"):
        raise PoseError(f"{what} must be a sequence of (x, y) points, got {points!r}")
    out = []
    for i, p in enumerate(points):
        if isinstance(p, (str, bytes)) or not hasattr(p, "__len__") or len(p) != 2:
            raise PoseError(f"{what}[{i}] must be a point (x, y), got {p!r}")
        out.append(finite_xy(p, f"{what}[{i}]"))
    return tuple(out)


def frontier_beyond_view(view: PlanningView) -> tuple[float, float] | None:
    """Where to go when the window offers no candidate: the frontier cell of the whole
    map, reachable through known free space and not near a place left out
    (``view.excluded_xy``) nor where the robot stands, with the lowest geodesic from the
    robot plus straight line on to the goal (the greedy frontier rule). ``None`` when
    there is none.

    A walled corridor seen from x = 0 to 50 m, the robot at its west end and the goal
    beyond its east end: with the window's candidates (the west end, straight on) left
    out, the way on is the east end, 48 m off.

    >>> from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
    >>> s = np.full((600, 40), UNKNOWN, np.uint8)         # a corridor seen to x = 50 m
    >>> s[:500, 5:35] = FREE; s[:500, 4] = s[:500, 35] = OCCUPIED
    >>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (55.0, 2.0))
    >>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (55.0, 2.0),
    ...                            exclude_xy=[c.world for c in view.candidates])
    >>> view.candidates, [round(v, 2) for v in frontier_beyond_view(view)]
    ((), [49.95, 2.05])
    """
    grid, r = view.map, view.map.resolution
    # beyond the seen part of the map nothing is reachable; one cell of margin keeps its
    # edge from looking like the map's
    part = bounding_box(grid.states != UNKNOWN, margin=1)
    if part is None:
        return None
    lo = np.array([part[0].start, part[1].start])
    robot = (view.robot_cell[0] - int(lo[0]), view.robot_cell[1] - int(lo[1]))
    distance = GridGraph(view.passable[part]).distances([robot]) * r
    frontier = frontier_mask(grid.states[part]) & view.passable[part] & np.isfinite(distance)
    frontier &= distance > view.settings.candidates.min_distance_m
    cells = np.argwhere(frontier)
    if not len(cells):
        return None
    xy = (cells + lo + 0.5) * r + np.asarray(grid.origin)
    keep = np.ones(len(cells), bool)
    for ex in view.excluded_xy:
        keep &= np.hypot(xy[:, 0] - ex[0], xy[:, 1] - ex[1]) > view.settings.candidates.exclude_radius_m
    if not keep.any():
        return None
    cost = distance[frontier] + np.hypot(xy[:, 0] - view.goal_xy[0], xy[:, 1] - view.goal_xy[1])
    best = int(np.argmin(np.where(keep, cost, np.inf)))
    return (float(xy[best, 0]), float(xy[best, 1]))


def _projection(grid: Grid2D, window: MapWindow, robot_xy, goal_xy) -> Target:
    """Where the segment robot -> goal leaves the window (P), or the last non-occupied
    cell before the first wall on the way (K)."""
    x_lo, x_hi, y_lo, y_hi = window.world_bounds()
    (rx, ry), (gx, gy) = robot_xy, goal_xy
    dx, dy = gx - rx, gy - ry
    t_exit = 1.0
    for d, p, lo, hi in ((dx, rx, x_lo, x_hi), (dy, ry, y_lo, y_hi)):
        if d > 0:
            t_exit = min(t_exit, (hi - p) / d)
        elif d < 0:
            t_exit = min(t_exit, (lo - p) / d)
    t_exit = max(t_exit, 0.0)
    length = t_exit * math.hypot(dx, dy)
    # walk the segment in steps of a quarter cell; stop just inside the window
    n = max(int(length / (grid.resolution / 4)), 1)
    ts = np.linspace(0.0, t_exit, n + 1)
    ts[-1] = max(t_exit - 1e-6 / max(math.hypot(dx, dy), 1e-12), 0.0)
    xs = np.floor((rx + ts * dx - grid.origin[0]) / grid.resolution).astype(int)
    ys = np.floor((ry + ts * dy - grid.origin[1]) / grid.resolution).astype(int)
    inside = (xs >= 0) & (xs < grid.shape[0]) & (ys >= 0) & (ys < grid.shape[1])
    hit = np.zeros(len(xs), bool)
    hit[inside] = grid.states[xs[inside], ys[inside]] == OCCUPIED
    if hit.any():
        first = int(np.argmax(hit))
        # the last sample before the wall that lies in another cell than the wall
        before = np.nonzero((xs[:first] != xs[first]) | (ys[:first] != ys[first]))[0]
        j = int(before[-1]) if before.size else 0
        last = (int(xs[j]), int(ys[j]))
        return Target("K", grid.cell_to_world(last), last, window.rc_of_cell(last))
    last = (int(xs[-1]), int(ys[-1]))
    world = (rx + ts[-1] * dx, ry + ts[-1] * dy)
    return Target("P", world, last, window.rc_of_cell(last))


def _way_on(
    states: np.ndarray, known: np.ndarray, start, target, radius_cells: float, k: int = 1,
    inside: np.ndarray | None = None,
):
    """The last ``known`` cell on the shortest way from ``start`` to ``target`` through
    cells not within ``radius_cells`` of a seen wall (unknown space counts as free), or
    ``None`` when no such way exists or it runs through ``known`` cells only.

    The search runs on blocks of ``k x k`` cells (occupied if any cell is, known if
    any is); the answer is the block's known cell nearest the next block on the way.
    With ``inside`` (a mask), the way also ends where it first leaves it: the answer
    is then the last known block wholly inside before that.

    A seen room (x < 10) with an unseen doorway (y = 3..6) in its east wall:

    >>> from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN
    >>> s = np.full((30, 10), UNKNOWN, np.uint8); s[:10, :] = FREE
    >>> s[10, :3] = s[10, 7:] = OCCUPIED
    >>> _way_on(s, s == FREE, (2, 5), (25, 5), 1.0)     # in front of the doorway
    (9, 5)
    >>> _way_on(s, s == FREE, (2, 5), (25, 5), 1.0, k=2)  # block (4, 2), tied with (9, 5)
    (9, 4)
    """
    if not known[start]:
        return None
    k = max(1, min(k, max(states.shape)))  # a block larger than the map is the whole map
    occupied, known_blocks = _pool(states == OCCUPIED, k), _pool(known, k)
    optimistic = ~dilate_disk(occupied, radius_cells / k) | known_blocks
    end = nearest_true(optimistic, (target[0] // k, target[1] // k), radius_cells / k + 2)
    if end is None:
        return None
    found = GridGraph(optimistic).path((start[0] // k, start[1] // k), end)
    if found is None:
        return None
    blocks = found[0]
    on_known = known_blocks[blocks[:, 0], blocks[:, 1]]
    if inside is not None:
        on_known &= ~_pool(~inside, k)[blocks[:, 0], blocks[:, 1]]
    if on_known.all():
        return None
    first = int(np.argmin(on_known))
    if first == 0:
        return None
    (bx, by), toward = blocks[first - 1], (blocks[first] + 0.5) * k
    xs, ys = np.nonzero(known[bx * k : (bx + 1) * k, by * k : (by + 1) * k])
    i = int(np.argmin((xs + bx * k + 0.5 - toward[0]) ** 2 + (ys + by * k + 0.5 - toward[1]) ** 2))
    return int(xs[i] + bx * k), int(ys[i] + by * k)


def _pool(mask: np.ndarray, k: int) -> np.ndarray:
    """``True`` for each ``k x k`` block (the last ones cut by the border) with a ``True`` cell."""
    if k == 1:
        return mask
    nx, ny = mask.shape
    padded = np.pad(mask, ((0, -nx % k), (0, -ny % k)))
    return block_stack(padded, k).any(axis=0)


def _touches(cells: np.ndarray, cell, offset) -> bool:
    """Is ``cell`` (map indices) one of ``cells`` (indices from ``offset``) or next to one?"""
    d = np.abs(cells + np.asarray(offset) - np.asarray(cell)).max(axis=1)
    return bool((d <= 1).any())


def _deduplicate(special, frontiers, graph: GridGraph, off, r, settings) -> list[Candidate]:
    """Drop frontier candidates route-equivalent to a better one (docs/how-it-works.md, stage 3), or in the
    same cell of the VLM's map as one: the picture and the prompt could not tell them apart."""
    cs = settings.candidates
    ordered = sorted(frontiers, key=lambda c: (c.goal_cost_m, c.cell))
    kept: list[Candidate] = list(special)
    if not ordered or cs.dedup_distance_m <= 0:
        return kept + ordered
    everything = kept + ordered
    local = [(c.cell[0] - off[0], c.cell[1] - off[1]) for c in everything]
    dist = graph.distances_each(local, limit=cs.dedup_distance_m / r)

    def equivalent(i: int, j: int) -> bool:
        a, b = everything[i], everything[j]
        if a.map_rc == b.map_rc:
            return True
        g = dist[i][local[j]] * r
        if not math.isfinite(g) or g >= cs.dedup_distance_m:
            return False
        return g <= cs.dedup_detour_ratio * math.hypot(a.world[0] - b.world[0], a.world[1] - b.world[1]) + r

    kept_idx = list(range(len(kept)))
    for j in range(len(kept), len(everything)):
        if not any(equivalent(i, j) for i in kept_idx):
            kept_idx.append(j)
    return [everything[i] for i in kept_idx]


def _cap(cands: list[Candidate], max_candidates: int) -> list[Candidate]:
    special = [c for c in cands if c.kind != "frontier"]
    frontier = sorted((c for c in cands if c.kind == "frontier"), key=lambda c: (c.goal_cost_m, c.cell))
    return special + frontier[: max(max_candidates - len(special), 0)]


def _label(cands: list[Candidate]) -> list[Candidate]:
    """``C1..Cn`` in reading order of the VLM map, then the goal or its projection."""
    frontier = sorted((c for c in cands if c.kind == "frontier"), key=lambda c: (c.map_rc, c.cell))
    out = [replace(c, label=f"C{i}") for i, c in enumerate(frontier, start=1)]
    return out + [c for c in cands if c.kind != "frontier"]


__all__ = ["PlanningView", "Target", "build_planning_view", "to_2d"]
