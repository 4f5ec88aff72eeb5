"""The offline structural scorer: the no-network default high-level planner.

It weighs what the paper's prompt asks the VLM to weigh, from the planning
view alone (what the robot has observed), in milliseconds:

* **progress** -- an estimate of the route to the goal through each candidate:
  the known geodesic from the robot, then the shortest way to the goal on a
  coarse map where unknown space is passable, known walls are not, and gaps
  between seen walls that no sensor ray has crossed are taken as wall
  (:func:`complete_walls`: walls continue behind shadows). Beyond the region
  searched, the straight line; when seen walls close the goal off inside the region,
  the way round leaves it (:func:`remaining_routes`).
* **enclosure** -- rays cast from the candidate (:func:`cast_rays`): how many
  sides are walled (:func:`walled_sides`: "room-like" when three or more), the
  narrowest cross-section (:func:`cross_section`: corridor vs room vs open).
* **dead-end risk** -- how much unknown space lies beyond the frontier without
  crossing a seen wall (:func:`unknown_beyond`): a frontier into a small pocket
  of unknown space bounded by seen walls is likely a dead end.
* **distance from the robot** -- the geodesic itself, and the angle between the
  ways to the candidate and to the goal.

The estimated cost of a candidate is its geodesic plus its estimated route on,
plus an expected detour: a weighted sum of its :func:`candidate_features`
(rooms, doors and pockets, fading as the candidate comes near the goal, where
the goal may lie in that very room). The weights are not set by hand: they were
fitted (``research/fit_offline.py``) on procedurally generated offices and
houses to minimise the expected extra metres of the choice against the true
routes there, and ship as :data:`BUNDLED_MODEL`. Beliefs are a softmax over the
costs, with a temperature fitted apart so that they are calibrated: a belief is the
chance that the candidate's way is the fastest.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator
from scipy import ndimage, optimize

from vlmnav.candidates.model import Candidate
from vlmnav.candidates.view import PlanningView
from vlmnav.errors import ConfigError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN
from vlmnav.perception.geodesic import GridGraph
from vlmnav.perception.projection import dilate_disk, disk_around, nearest_true
from vlmnav.perception.window import MapWindow, downsample
from vlmnav.scoring.base import CandidateScore, ScoreResult
from vlmnav.settings import OfflineScorerSettings, Settings

_FOUR = ndimage.generate_binary_structure(2, 1)
_SIDES = ("east", "north", "west", "south")


def route_region(view: PlanningView, span_m: float) -> MapWindow:
    """The coarse map on which routes are estimated.

    A square of about ``span_m`` metres (at least the VLM window), on the window's
    block lattice and with its down-sampling factor, that contains the window and
    reaches as far toward the goal as it can. A block is occupied if any of its
    cells is, else free if any is free, else unknown: an unknown block is one into
    which no sensor ray has gone.

    Examples
    --------
    >>> from vlmnav.maps.grid import Grid2D
    >>> from vlmnav.candidates.view import build_planning_view
    >>> s = np.full((600, 600), UNKNOWN, np.uint8); s[100:200, 100:200] = FREE
    >>> view = build_planning_view(Grid2D(s, 0.1), (15.0, 15.0), (55.0, 15.0))
    >>> region = route_region(view, 48.0)
    >>> region.k, region.size_cells, [round(b, 1) for b in region.world_bounds()]
    (4, 120, [3.2, 51.2, -9.2, 38.8])
    """
    w = view.window
    k, n_win = w.k, w.size_cells
    n = max(n_win, int(math.ceil(span_m / (k * view.map.resolution))))
    # block offset of the region's corner from the window's corner: the window sits
    # inside the region, shifted toward the goal as far as the region allows
    slack = n - n_win
    goal_block = w.block_of_cell(view.goal_cell)
    offset = []
    for axis in (0, 1):
        toward = goal_block[axis] - n_win // 2  # > 0: the goal lies on the high side
        shift = slack // 2 + int(np.clip(toward, -(slack // 2), slack - slack // 2))
        offset.append(slack - shift)
    cell0 = (w.cell0[0] - k * offset[0], w.cell0[1] - k * offset[1])
    return downsample(view.map, cell0, k, n, free_fraction=1.0 / (k * k))


_DIRECTIONS = ((1, 0), (0, 1), (1, 1), (1, -1))


def _shifted(mask: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """``out[x, y] = mask[x + dx, y + dy]``, ``False`` where that falls outside."""
    out = np.zeros_like(mask)
    nx, ny = mask.shape
    out[max(-dx, 0) : nx - max(dx, 0), max(-dy, 0) : ny - max(dy, 0)] = mask[
        max(dx, 0) : nx + min(dx, 0), max(dy, 0) : ny + min(dy, 0)
    ]
    return out


def line_dilate(mask: np.ndarray, direction: tuple[int, int], half: int) -> np.ndarray:
    """Dilation by a line of ``2 half + 1`` cells along ``direction`` (cells off the array
    count as ``False``).

    >>> m = np.zeros((5, 5), bool); m[2, 2] = True
    >>> line_dilate(m, (1, 1), 1).astype(int)[[1, 2, 3], [1, 2, 3]].tolist()
    [1, 1, 1]
    """
    out = mask.copy()
    for t in range(1, half + 1):
        for sign in (1, -1):
            out |= _shifted(mask, sign * t * direction[0], sign * t * direction[1])
    return out


def line_erode(mask: np.ndarray, direction: tuple[int, int], half: int) -> np.ndarray:
    """Erosion by a line of ``2 half + 1`` cells along ``direction`` (cells off the array
    count as ``True``, so nothing erodes from the border)."""
    return ~line_dilate(~mask, direction, half)


def complete_walls(states: np.ndarray, gap_cells: int, min_run_cells: int = 3) -> np.ndarray:
    """Unknown cells in a gap of at most ``gap_cells`` in a straight seen wall.

    Walls continue behind shadows: for each of four directions (x, y and the two
    diagonals), the wall pieces that run along it (at least ``min_run_cells``
    occupied cells in a row) are closed by a line of ``gap_cells + 1`` cells along
    it, and the closing is kept where the map is unknown (``min_run_cells`` is
    rounded up to an odd number and ``gap_cells`` down to an even one). Gaps *across*
    a corridor are never bridged, because the corridor's walls do not run across it;
    known free cells (a doorway a ray went through) stay open.

    Examples
    --------
    A corridor along x (walls at y = 0 and y = 6) with a 3-cell shadow in one wall,
    and an unseen stretch of floor between its two seen walls:

    >>> s = np.full((14, 7), FREE, np.uint8)
    >>> s[:, 0] = s[:, 6] = OCCUPIED
    >>> s[5:8, 6] = UNKNOWN                        # the shadow in the y = 6 wall
    >>> s[10:, 1:6] = UNKNOWN                      # floor no ray has reached
    >>> inferred = complete_walls(s, 4)
    >>> inferred[5:8, 6].tolist(), bool(inferred[10:, 1:6].any())
    ([True, True, True], False)
    """
    occupied = states == OCCUPIED
    unknown = states == UNKNOWN
    out = np.zeros(states.shape, bool)
    if gap_cells < 1:
        return out
    pad = gap_cells + 2
    padded = np.pad(occupied, pad)  # no walls are invented against the border
    # a closing by a line of 2 h + 1 cells bridges gaps of up to 2 h cells
    run_half, gap_half = min_run_cells // 2, gap_cells // 2
    for d in _DIRECTIONS:
        runs = line_dilate(line_erode(padded, d, run_half), d, run_half)
        closed = line_erode(line_dilate(runs, d, gap_half), d, gap_half)
        out |= closed[pad:-pad, pad:-pad]
    return out & unknown


def ray_offsets(n_rays: int, max_cells: int) -> np.ndarray:
    """Cell offsets along ``n_rays`` rays: array ``(n_rays, steps, 2)``.

    Ray ``j`` points at ``(j + 0.5) 360 / n_rays - 45`` degrees from +x
    (counter-clockwise), so that each of the four sides gets the ``n_rays / 4`` rays
    within 45 degrees of its axis: east (-45 to 45 degrees), north, west, south.
    Steps are half a cell long; step ``i`` lies ``(i + 1) / 2`` cells from the start.

    >>> ray_offsets(4, 2)[:, -1].tolist()      # east, north, west, south; 2 cells out
    [[2, 0], [0, 2], [-2, 0], [0, -2]]
    """
    angles = (np.arange(n_rays) + 0.5) * (2 * math.pi / n_rays) - math.pi / 4
    t = (np.arange(2 * max_cells) + 1) / 2.0
    dx = np.floor(0.5 + np.outer(np.cos(angles), t)).astype(int)
    dy = np.floor(0.5 + np.outer(np.sin(angles), t)).astype(int)
    return np.stack([dx, dy], axis=2)


def cast_rays(blocked: np.ndarray, cell, offsets: np.ndarray) -> np.ndarray:
    """Distance in cells along each ray from ``cell`` to the first ``blocked`` cell.

    ``offsets`` come from :func:`ray_offsets`; a ray that meets nothing (or leaves
    the array, beyond which nothing is known) gets its full length.

    >>> b = np.zeros((9, 9), bool); b[7, :] = True           # a wall at x = 7
    >>> cast_rays(b, (4, 4), ray_offsets(4, 5)).tolist()     # east: the wall's near edge
    [2.5, 5.0, 5.0, 5.0]
    """
    nx, ny = blocked.shape
    xs = offsets[:, :, 0] + int(cell[0])
    ys = offsets[:, :, 1] + int(cell[1])
    inside = (xs >= 0) & (xs < nx) & (ys >= 0) & (ys < ny)
    hit = np.zeros(xs.shape, bool)
    hit[inside] = blocked[xs[inside], ys[inside]]
    steps = offsets.shape[1]
    return np.where(hit.any(axis=1), (hit.argmax(axis=1) + 1) / 2.0, steps / 2.0)


def walled_sides(ray_cells: np.ndarray, reach_cells: float) -> int:
    """How many of the four sides (east, north, west, south) are walled.

    A side is *open* when at least one of its rays goes farther than
    ``reach_cells`` (through free or unknown space), so a room with a door is
    walled on three sides and a corridor on two. Rays are ordered as
    :func:`ray_offsets` makes them: consecutive quarters are east, north, west,
    south.

    >>> walled_sides(np.array([1, 1, 1, 1, 9, 1, 1, 1.0]), 3)   # a door to the west
    3
    """
    return 4 - len(open_sides(ray_cells, reach_cells))


def open_sides(ray_cells: np.ndarray, reach_cells: float) -> list[str]:
    """Names of the sides that are open (see :func:`walled_sides`).

    >>> open_sides(np.array([9, 1, 1, 1, 9, 1, 1, 1.0]), 3)
    ['east', 'west']
    """
    quarters = np.asarray(ray_cells).reshape(4, -1)
    is_open = (quarters > reach_cells).any(axis=1)
    return [name for name, o in zip(_SIDES, is_open, strict=True) if o]


def cross_section(ray_cells: np.ndarray) -> float:
    """The narrowest width through the ray origin: ``min_j d_j + d_(j + n/2)`` (cells).

    >>> cross_section(np.array([1, 5, 2, 5, 2, 5, 1, 5.0]))      # 3 wide, 10 long
    3.0
    """
    d = np.asarray(ray_cells, float)
    half = len(d) // 2
    return float((d[:half] + d[half:]).min())


def opening_widths(
    free: np.ndarray,
    occupied: np.ndarray,
    start,
    ends,
    widths: tuple[float, ...],
    cell_m: float,
) -> np.ndarray:
    """Width (metres) of the narrowest passage on the widest route from ``start`` to each end.

    The route runs through ``free`` cells. A passage is ``w`` wide (between wall-cell
    centres) when cells farther than ``w / 2 - cell_m / 4`` from every ``occupied``
    cell's centre connect through it. Cell centres sample the passage's centre line
    only when it holds an odd number of free cells: with an even number it reads one
    cell narrower (a 1.0 m door at 0.2 m cells, 4 free cells, reads 0.8 m). The answer
    is the largest of ``widths`` that connects, 0 when even the smallest does not. Ends
    (and the start) in a narrower spot themselves, e.g. next to a wall, join a route
    that passes within the route's half-width.

    >>> free = np.ones((30, 9), bool); free[:, 0] = free[:, 8] = False
    >>> free[15, :] = False; free[15, 3:6] = True                  # a 3-cell door
    >>> # widths between wall-cell centres: the corridor 0.8 m, the door 0.4 m
    >>> opening_widths(free, ~free, (5, 4), [(10, 4), (25, 4)], (0.4, 0.6, 0.8), 0.1).tolist()
    [0.8, 0.4]
    """
    ends = [tuple(int(v) for v in e) for e in ends]
    out = np.zeros(len(ends))
    alive = list(range(len(ends)))
    for width in sorted(widths):
        radius = width / (2 * cell_m)
        mask = free & ~dilate_disk(occupied, radius - 0.25)
        labels, _ = ndimage.label(mask, structure=_FOUR)
        at_start = _labels_near(labels, start, radius)
        connected = [i for i in alive if at_start & _labels_near(labels, ends[i], radius)]
        if not connected:
            break
        out[connected] = width
        alive = connected
    return out


def _labels_near(labels: np.ndarray, cell, radius_cells: float) -> set[int]:
    """Component labels within ``radius_cells`` of ``cell`` (0, the background, excluded)."""
    xs, ys, near = disk_around(labels.shape, cell, radius_cells)
    found = labels[xs, ys][near]
    return set(np.unique(found[found > 0]).tolist())


def unknown_beyond(traversable: np.ndarray, unknown: np.ndarray, cell, radius_cells: float) -> int:
    """Unknown cells within ``radius_cells`` of ``cell`` that it reaches without crossing
    a seen wall: the unknown part of its ``traversable`` (4-connected) component in the
    disk. A frontier onto open unknown space scores high, a pocket of unknown floor in a
    seen room low, and a point in known space with no unknown space nearby 0.

    >>> walls = np.zeros((11, 11), bool); walls[6:, 5] = True   # a seen wall from x = 6 on
    >>> walls[5, 5:] = True                                     # ... and one along x = 5
    >>> unknown = np.zeros((11, 11), bool); unknown[6:, :] = True
    >>> unknown_beyond(~walls, unknown & ~walls, (5, 2), 4)     # only the side y < 5
    16
    """
    xs, ys, near = disk_around(traversable.shape, cell, radius_cells)
    labels, _ = ndimage.label(traversable[xs, ys] & near, structure=_FOUR)
    own = labels[int(cell[0]) - xs.start, int(cell[1]) - ys.start]
    if own == 0:
        return 0
    return int(np.count_nonzero((labels == own) & unknown[xs, ys]))


def remaining_routes(graph: GridGraph, region: MapWindow, goal_xy, sources) -> np.ndarray:
    """Estimated metres from each source block to the goal over ``graph`` (the region).

    When the goal's block is in the region and reachable, the route ends there. When
    the goal is outside, the route leaves the region through a border block ``b`` on a
    side that faces the goal (so that the straight line does not cross the region
    again) and goes on in a straight line: ``min_b d(source, b) + |b - goal|``. When the
    goal is inside but walled off there from every source, the way round leaves the
    region through a border block ``b`` that the sources reach and comes back in through
    a border block ``b'`` from which the goal is reachable: ``min_b d(source, b) +
    min_b' (|b - b'| + d(b', goal))`` (when some sources reach the goal inside, the
    others are behind seen walls: ``inf``). The minimum over ``b`` is exact: one
    search from all border blocks at once, each starting its onward metres out
    (:meth:`~vlmnav.perception.geodesic.GridGraph.distances_offset`). ``inf``: no way found.

    >>> from vlmnav.maps.grid import Grid2D
    >>> g = Grid2D(np.full((10, 10), FREE, np.uint8), 1.0)
    >>> region = MapWindow(g, 1, (0, 0))
    >>> free = np.ones((10, 10), bool); free[5, 1:] = False         # a wall with a gap at y=0
    >>> routes = remaining_routes(GridGraph(free), region, (20.5, 5.5), [(2, 5)])
    >>> # by hand: through the gap to block (9, 0), 8 + 2 sqrt 2 = 10.83, then
    >>> # hypot(11, 5) = 12.08 on: 22.91 (through (9, 1): 11.24 + 11.70 = 22.94)
    >>> round(float(routes[0]), 2)
    22.91

    The same wall without its gap walls the goal (7.5, 5.5) off inside the region. By
    hand: of the border blocks the source (2, 5) reaches, (4, 9) is the nearest on: 2 m
    across the wall's end to (6, 9), then 3 + sqrt 2 to the goal, 6.41 m; and 2 + 2 sqrt 2
    from the source: 11.24 m.

    >>> free[5, 0] = False
    >>> round(float(remaining_routes(GridGraph(free), region, (7.5, 5.5), [(2, 5)])[0]), 2)
    11.24
    """
    sources = [tuple(int(v) for v in b) for b in sources]
    n = region.size_cells
    b = region.grid.resolution
    out = np.full(len(sources), np.inf)
    if not sources:
        return out
    src = tuple(np.array(sources).T)
    goal = region.grid.world_to_cell(goal_xy)
    if 0 <= goal[0] < n and 0 <= goal[1] < n:
        snapped = nearest_true(graph.passable, goal, 2.0)
        if snapped is None:
            return out
        from_goal = graph.distances([snapped]) * b
        out = from_goal[src]
        if np.isfinite(out).any():
            return out
        # out through the border blocks the sources reach, back in through those the goal does
        border = np.ones((n, n), bool)
        border[1:-1, 1:-1] = False
        from_sources = graph.distances(sources)
        ix, iy = np.nonzero(border & np.isfinite(from_sources))
        jx, jy = np.nonzero(border & np.isfinite(from_goal))
        if ix.size == 0 or jx.size == 0:
            return out
        across = np.hypot(ix[:, None] - jx, iy[:, None] - jy) * b
        onward = (across + from_goal[jx, jy]).min(axis=1)
    else:
        ix, iy = np.nonzero(_facing_border(n, goal) & graph.passable)
        onward = np.hypot(
            goal_xy[0] - (region.grid.origin[0] + (ix + 0.5) * b),
            goal_xy[1] - (region.grid.origin[1] + (iy + 0.5) * b),
        )
    if ix.size == 0:
        return out
    return graph.distances_offset(list(zip(ix, iy, strict=True)), onward / b)[src] * b


def _facing_border(n: int, goal_cell) -> np.ndarray:
    """Border cells of an ``n x n`` region on the sides that face ``goal_cell`` (outside)."""
    border = np.zeros((n, n), bool)
    gx, gy = goal_cell
    if gx < 0:
        border[0, :] = True
    if gx >= n:
        border[-1, :] = True
    if gy < 0:
        border[:, 0] = True
    if gy >= n:
        border[:, -1] = True
    return border


@dataclass(frozen=True)
class CandidateEvidence:
    """What the offline scorer measured around one candidate (metres, square metres).

    ``walled_sides`` of four, ``open_sides`` by name, ``width_m`` the narrowest
    cross-section through the candidate between seen walls, ``opening_m`` the narrowest passage on the
    widest known route from the robot (0: narrower than the smallest width tried),
    ``unknown_m2`` the unknown area beyond it within the scorer's radius,
    ``remaining_m`` the estimated route on from it to the goal (``inf``: seen walls
    block every way), ``to_goal_m`` the straight line to the goal.
    """

    walled_sides: int
    open_sides: tuple[str, ...]
    width_m: float
    opening_m: float
    unknown_m2: float
    remaining_m: float
    to_goal_m: float

    def to_dict(self) -> dict:
        d = asdict(self)
        d["open_sides"] = list(self.open_sides)
        d["remaining_m"] = self.remaining_m if math.isfinite(self.remaining_m) else None
        return d


def candidate_evidence(
    view: PlanningView, p: OfflineScorerSettings, route_costs: np.ndarray | None = None
) -> list[CandidateEvidence]:
    """Measure every candidate of ``view`` (see the module docstring).

    ``route_costs``, an array over the blocks of :func:`route_region` (every value >= 1),
    makes routes through a block that many times dearer (a :class:`GridGraph` costmap);
    by default every block costs its length.
    """
    region, blocked, blocks, remaining = _routes(view, p, route_costs)
    states = region.grid.states
    block_m = region.grid.resolution
    traversable = ~blocked
    unknown = (states == UNKNOWN) & traversable
    openings, gaps = _passages(view, p)

    reach = p.enclosure_reach_m / block_m
    offsets = ray_offsets(p.enclosure_rays, int(math.ceil(reach)) + 1)
    out = []
    rows = zip(view.candidates, blocks, remaining, openings, gaps, strict=True)
    for c, block, rest, opening, gap in rows:
        to_goal = math.hypot(view.goal_xy[0] - c.world[0], view.goal_xy[1] - c.world[1])
        if block is None:
            rays = np.full(p.enclosure_rays, np.inf)
            unknown_m2 = 0.0
        else:
            rays = cast_rays(blocked, block, offsets)
            cells = unknown_beyond(traversable, unknown, block, p.unknown_radius_m / block_m)
            unknown_m2 = cells * block_m**2
        out.append(
            CandidateEvidence(
                walled_sides=walled_sides(rays, reach),
                open_sides=tuple(open_sides(rays, reach)),
                width_m=float(gap),
                opening_m=float(opening),
                unknown_m2=float(unknown_m2),
                remaining_m=float(rest),
                to_goal_m=to_goal,
            )
        )
    return out


def estimated_routes(view: PlanningView, p: OfflineScorerSettings | None = None) -> np.ndarray:
    """Per candidate, the estimated route on to the goal (metres): the shortest way on
    :func:`route_region`'s coarse map through space not seen occupied, walls completed
    behind shadows (:func:`route_walls`), then on as :func:`remaining_routes` says; ``inf``
    where seen walls block every way. The ``remaining_m`` of :func:`candidate_evidence`.

    >>> from vlmnav.maps.grid import Grid2D
    >>> from vlmnav.candidates.view import build_planning_view
    >>> s = np.full((200, 40), UNKNOWN, np.uint8); s[:100, 5:35] = FREE
    >>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
    >>> routes = estimated_routes(view)        # C1, C2 on the long sides, P at the east end
    >>> straight = [math.dist(c.world, view.goal_xy) for c in view.candidates]
    >>> # through unknown space, no wall in the way: the straight line on 0.4 m blocks
    >>> all(s <= r <= 1.09 * s + 0.4 for s, r in zip(straight, routes, strict=True))
    True
    """
    return _routes(view, p or OfflineScorerSettings())[3]


def _routes(view: PlanningView, p: OfflineScorerSettings, route_costs: np.ndarray | None = None):
    """``(region, blocked, blocks, remaining)``: :func:`route_region`, its
    :func:`route_walls`, each candidate's block on it (``None``: none) and its route on."""
    region = route_region(view, p.region_m)
    blocked = route_walls(region, p)
    traversable = ~blocked
    blocks = [candidate_block(region, traversable, c.cell) for c in view.candidates]
    placed = [i for i, b in enumerate(blocks) if b is not None]
    remaining = np.full(len(blocks), np.inf)
    remaining[placed] = remaining_routes(
        GridGraph(traversable, route_costs), region, view.goal_xy, [blocks[i] for i in placed]
    )
    return region, blocked, blocks, remaining


def route_walls(region: MapWindow, p: OfflineScorerSettings) -> np.ndarray:
    """The blocks of ``region`` that routes may not cross: seen walls, and unknown gaps of
    up to ``p.wall_completion_m`` in straight seen walls (:func:`complete_walls`)."""
    states = region.grid.states
    gap_cells = int(round(p.wall_completion_m / region.grid.resolution))
    return (states == OCCUPIED) | complete_walls(states, gap_cells)


def _passages(view: PlanningView, p: OfflineScorerSettings) -> tuple[np.ndarray, np.ndarray]:
    """Per candidate: the :func:`opening_widths` from the robot, and the narrowest
    :func:`cross_section` through it (rays up to ``passage_reach_m``, stopped by
    occupied cells only), both in metres on a map of about ``clearance_cell_m``
    cells cut to the robot, the candidates and a margin."""
    r = view.map.resolution
    k = max(1, int(round(p.clearance_cell_m / r)))
    cells = np.array([view.robot_cell] + [c.cell for c in view.candidates])
    margin = int(math.ceil(max(max(p.opening_widths_m), p.passage_reach_m) / r)) + k
    lo = cells.min(axis=0) - margin
    n = int(math.ceil((cells.max(axis=0) + margin - lo).max() / k)) + 1
    grid = downsample(view.map, (int(lo[0]), int(lo[1])), k, n, free_fraction=1.0 / (k * k))
    states = grid.grid.states
    cell_m = grid.grid.resolution
    occupied = states == OCCUPIED
    ends = [grid.block_of_cell(c.cell) for c in view.candidates]
    openings = opening_widths(
        states == FREE, occupied, grid.block_of_cell(view.robot_cell), ends,
        tuple(p.opening_widths_m), cell_m,
    )
    offsets = ray_offsets(p.enclosure_rays, int(math.ceil(p.passage_reach_m / cell_m)))
    gaps = np.array([cross_section(cast_rays(occupied, e, offsets)) * cell_m for e in ends])
    return openings, gaps


def is_open_exit(ev: CandidateEvidence, p: OfflineScorerSettings) -> bool:
    """Is the candidate a corridor-like or open way on: walled on at most two sides,
    and neither behind a door nor standing in one (``door_width_m``)?

    >>> from vlmnav.settings import OfflineScorerSettings
    >>> ev = CandidateEvidence(2, ("east", "west"), 1.8, 1.6, 30.0, 12.0, 9.0)
    >>> is_open_exit(ev, OfflineScorerSettings()), is_open_exit(
    ...     CandidateEvidence(3, ("west",), 3.0, 0.9, 30.0, 12.0, 9.0), OfflineScorerSettings())
    (True, False)
    """
    return ev.walled_sides <= 2 and min(ev.opening_m, ev.width_m) >= p.door_width_m


def doors_only(candidates: list[Candidate], evidence: list[CandidateEvidence], p: OfflineScorerSettings) -> bool:
    """Do doors and rooms look like the only ways on: no candidate other than the goal
    is an :func:`is_open_exit`? In a home, where rooms open into rooms, this is the
    usual view; in an office a corridor is nearly always in view."""
    return not any(
        is_open_exit(ev, p) for c, ev in zip(candidates, evidence, strict=True) if c.kind != "goal"
    )


#: The features of a candidate the fitted detour model weighs (see :func:`candidate_features`).
FEATURE_NAMES: tuple[str, ...] = (
    "geodesic_m",
    "remaining_m",
    "to_goal_m",
    "extra_walled_sides",
    "room",
    "door",
    "opening_m",
    "width_m",
    "openness",
    "pocket",
    "fade",
    "room_x_fade",
    "door_x_fade",
    "pocket_x_fade",
    "projection",
    "frontier_length_m",
    "heading_cos",
    "door_x_only_doors",
)


def candidate_features(
    view: PlanningView, evidence: list[CandidateEvidence], p: OfflineScorerSettings
) -> np.ndarray:
    """The candidates' features, an array ``(n_candidates, len(FEATURE_NAMES))``.

    Distances in metres; ``room`` (walled on three sides or more), ``door`` (narrower
    than ``door_width_m`` on the way or where it stands) and ``projection`` (the P/K
    candidate) are 0/1; ``openness`` is the unknown area beyond as a fraction of
    ``unknown_reference_m2`` (at most 1) and ``pocket`` its complement; ``fade`` grows
    from 0 at the goal to 1 at ``goal_near_m`` from it; ``heading_cos`` is the cosine
    of the angle between the ways to the candidate and to the goal from the robot;
    ``door_x_only_doors`` is ``door`` when :func:`doors_only` holds (a home's view,
    where a door says little), else 0. An infinite ``remaining_m`` (seen walls block
    every way) is kept infinite.
    """
    rx, ry = view.robot_xy
    gx, gy = view.goal_xy
    to_goal_from_robot = math.hypot(gx - rx, gy - ry)
    only_doors = doors_only(list(view.candidates), evidence, p)
    rows = []
    for c, ev in zip(view.candidates, evidence, strict=True):
        fade = min(1.0, ev.to_goal_m / p.goal_near_m)
        openness = min(1.0, ev.unknown_m2 / p.unknown_reference_m2)
        room = float(ev.walled_sides >= 3)
        door = float(min(ev.opening_m, ev.width_m) < p.door_width_m)
        # a frontier's pocket (straight on stands at one too); the goal has none
        pocket = 1.0 - openness if c.cluster_size > 0 else 0.0
        dx, dy = c.world[0] - rx, c.world[1] - ry
        norm = math.hypot(dx, dy) * to_goal_from_robot
        heading = ((dx * (gx - rx) + dy * (gy - ry)) / norm) if norm > 0 else 1.0
        rows.append((
            c.geodesic_m,
            ev.remaining_m,
            ev.to_goal_m,
            max(0, ev.walled_sides - 2),
            room,
            door,
            min(ev.opening_m, max(p.opening_widths_m)),
            min(ev.width_m, 2 * p.passage_reach_m),
            openness,
            pocket,
            fade,
            room * fade,
            door * fade,
            pocket * fade,
            float(c.kind == "projection"),
            c.cluster_length_m,
            heading,
            door * only_doors,
        ))
    return np.asarray(rows, float).reshape(len(rows), len(FEATURE_NAMES))


def describe(c: Candidate, ev: CandidateEvidence, detour_m: float, view: PlanningView) -> str:
    """The justification: the evidence in words.

    For example ``"room-like: walls on 3 sides, open to the west; 0.9 m opening on
    the way; 2 m^2 of unknown beyond; 14.2 m from the goal projection; ...;
    expected detour +6.1 m"``.
    """
    opening = "open to the " + " and ".join(ev.open_sides) if ev.open_sides else "closed all round"
    if ev.walled_sides >= 3:
        place = f"room-like: walls on {ev.walled_sides} sides, {opening}"
    elif ev.width_m <= 3.0:
        place = f"corridor-like: {ev.width_m:.1f} m wide, {opening}"
    else:
        place = f"open space: walls on {ev.walled_sides} side{'s' if ev.walled_sides != 1 else ''}"
    passage = (
        f"{ev.opening_m:.1f} m opening on the way"
        if ev.opening_m > 0
        else "a very narrow opening on the way"
    )
    target = view.target
    to_target = math.hypot(target.world[0] - c.world[0], target.world[1] - c.world[1])
    target_name = {"G": "the goal", "P": "the goal projection", "K": "the goal projection (wall)"}
    route = (
        f"estimated route {c.geodesic_m + ev.remaining_m:.1f} m"
        if math.isfinite(ev.remaining_m)
        else "seen walls block every way on to the goal"
    )
    parts = [
        place,
        passage,
        f"{ev.unknown_m2:.0f} m^2 of unknown beyond",
        f"{to_target:.1f} m from {target_name[target.label]}",
        f"{c.geodesic_m:.1f} m from the robot",
        route,
    ]
    if abs(detour_m) >= 0.05:
        parts.append(f"expected detour {detour_m:+.1f} m")
    return "; ".join(parts)


def softmax_beliefs(costs: np.ndarray, temperature: float) -> np.ndarray:
    """Beliefs ``exp(-(cost - min) / temperature)``, normalised along the last axis (one
    row of candidates per decision); infinite costs get 0 (a row all infinite: uniform).

    >>> softmax_beliefs(np.array([10.0, 12.0, np.inf]), 2.0).round(3).tolist()
    [0.731, 0.269, 0.0]
    """
    costs = np.asarray(costs, float)
    finite = np.isfinite(costs)
    low = np.where(finite, costs, np.inf).min(axis=-1, keepdims=True)
    low = np.where(np.isfinite(low), low, 0.0)
    w = np.where(finite, np.exp(-(np.where(finite, costs, low) - low) / temperature), 0.0)
    total = w.sum(axis=-1, keepdims=True)
    return np.where(total > 0, w / np.where(total > 0, total, 1.0), 1.0 / costs.shape[-1])


def fit_belief_temperature(
    costs: np.ndarray, fastest: np.ndarray, bounds_m: tuple[float, float] = (0.05, 50.0)
) -> float:
    """The temperature (metres) of :func:`softmax_beliefs` that maximises the mean
    log-likelihood of the fastest candidates: per decision (a row of ``costs``), the log
    of the summed belief of the candidates marked in ``fastest``. Calibrated so, a belief
    is the chance that a candidate is the fastest. Rows in which no fastest candidate
    has a finite cost (no temperature gives them belief) are left out.

    Four decisions between the same two costs, the cheaper one the fastest in three:
    the belief of 0.75 that makes that likeliest needs ``2 / ln 3`` metres.

    >>> costs = np.array([[0.0, 2.0]] * 4)
    >>> fastest = np.array([[1, 0], [1, 0], [1, 0], [0, 1]], bool)
    >>> round(fit_belief_temperature(costs, fastest), 3), round(2 / math.log(3), 3)
    (1.82, 1.82)
    """
    costs = np.asarray(costs, float)
    fastest = np.asarray(fastest, bool) & np.isfinite(costs)
    keep = fastest.any(axis=-1)
    costs, fastest = costs[keep], fastest[keep]
    if not len(costs):
        raise ValueError("no decision has a fastest candidate with a finite cost")

    def nll(log_t: float) -> float:
        p = (softmax_beliefs(costs, math.exp(log_t)) * fastest).sum(axis=-1)
        return float(-np.log(np.maximum(p, 1e-300)).mean())

    lo, hi = (math.log(b) for b in bounds_m)
    return float(math.exp(optimize.minimize_scalar(nll, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6}).x))


def candidate_block(region: MapWindow, traversable: np.ndarray, cell) -> tuple[int, int] | None:
    """The block of ``region`` holding map ``cell`` (a candidate's), or the nearest
    ``traversable`` one within two blocks (a candidate next to a wall shares its block with
    the wall); ``None`` outside the region or with none near."""
    bx, by = region.block_of_cell(cell)
    n = region.size_cells
    if not (0 <= bx < n and 0 <= by < n):
        return None
    return nearest_true(traversable, (bx, by), 2.0)


class OfflineModel(BaseModel):
    """The fitted part of the offline scorer: the weights of its detour model and the
    temperature of its beliefs.

    A candidate's estimated cost is ``geodesic + remaining route + features . weights``
    (metres), its belief ``softmax(-cost / temperature_m)``. The weights are fitted to
    make the lowest-cost choice good; the temperature, apart, to make the beliefs
    calibrated: a candidate's belief is the chance that its way is (within half a metre)
    the fastest, as measured on the fitting buildings. ``fitted`` says how both were
    obtained (script, worlds, seeds, losses, the beliefs' reliability on held-out
    decisions).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    features: tuple[str, ...]
    weights: tuple[float, ...]
    temperature_m: float = Field(gt=0)
    fitted: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _same_features(self) -> OfflineModel:
        if self.features != FEATURE_NAMES:
            raise ValueError(
                f"the model's features {list(self.features)} are not this version's "
                f"{list(FEATURE_NAMES)}: fit it again (research/fit_offline.py)"
            )
        if len(self.weights) != len(self.features):
            raise ValueError(f"{len(self.weights)} weights for {len(self.features)} features")
        return self

    def detours(self, features: np.ndarray) -> np.ndarray:
        """The expected detour, metres, of each row of ``features``."""
        finite = np.where(np.isfinite(features), features, 0.0)
        return finite @ np.asarray(self.weights)


BUNDLED_MODEL = "offline_model.json"


def load_offline_model(path: str | Path | None = None) -> OfflineModel:
    """The offline scorer's fitted model from ``path``, or the one bundled with vlmnav.

    Raises :class:`~vlmnav.errors.ConfigError` naming the file when it cannot be read
    or does not fit this version.
    """
    if path is None:
        source = resources.files("vlmnav.data").joinpath(BUNDLED_MODEL)
        where = f"the bundled {BUNDLED_MODEL}"
    else:
        source = Path(path)
        where = str(path)
    try:
        return OfflineModel.model_validate_json(source.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read the offline model {where}: {exc}") from None
    except ValidationError as exc:
        raise ConfigError(f"the offline model {where} is not valid: {exc}") from None


class OfflineScorer:
    """Beliefs from the observed map's structure: rooms, corridors, dead ends, progress.

    The cost of a candidate is ``geodesic + estimated remaining route + expected
    detour`` (metres), the detour a weighted sum of its :func:`candidate_features`
    (:class:`OfflineModel`, fitted on procedural buildings by
    ``research/fit_offline.py``); beliefs are a softmax over the costs, its
    temperature calibrated so that a belief is the chance that the candidate is the
    fastest way on. It reads nothing but the planning view.

    Parameters
    ----------
    settings
        ``settings.offline`` holds the scorer's parameters (see
        :class:`~vlmnav.settings.OfflineScorerSettings`); ``settings.offline.model``
        a fitted model file to use instead of the bundled one.

    Examples
    --------
    A corridor running east with a room on its north side, seen through the room's
    door; the goal is far to the north-east, beyond the corridor's unseen end.

    >>> from vlmnav.maps.grid import Grid2D
    >>> from vlmnav.candidates.view import build_planning_view
    >>> s = np.full((500, 300), UNKNOWN, np.uint8)
    >>> s[20:220, 40:60] = FREE; s[20:220, 39] = s[20:220, 60] = OCCUPIED    # corridor
    >>> s[140:180, 61:100] = FREE                                            # room
    >>> s[139, 60:101] = s[180, 60:101] = s[139:181, 100] = OCCUPIED
    >>> s[155:165, 60] = FREE                                                # its door
    >>> s[165:180, 85:100] = UNKNOWN                                         # unseen corner
    >>> view = build_planning_view(Grid2D(s, 0.1), (12.0, 5.0), (45.0, 28.0))
    >>> result = OfflineScorer().score(view)
    >>> room = next(c.label for c in view.candidates if c.world[1] > 6.0)
    >>> end = next(c.label for c in view.candidates if c.world[0] > 21.0)
    >>> result.beliefs[room] < 0.05          # the room behind the door: a dead end, some 16 m dearer
    True
    >>> result.best_label(view) in {end, "K"}  # the corridor's end, or straight on (K)
    True
    >>> print(next(s for s in result.scores if s.label == room).justifications[0][:46])
    room-like: walls on 3 sides, open to the south
    """

    name = "offline"

    def __init__(self, settings: Settings | None = None, model: OfflineModel | None = None) -> None:
        self.settings = settings or Settings()
        self.model = model or load_offline_model(self.settings.offline.model)

    def evidence(self, view: PlanningView) -> list[CandidateEvidence]:
        """What the scorer measures around each candidate (:func:`candidate_evidence`)."""
        return candidate_evidence(view, self.settings.offline)

    def costs(self, view: PlanningView) -> tuple[np.ndarray, np.ndarray, list[CandidateEvidence]]:
        """Per candidate: estimated cost and expected detour (metres), and the evidence."""
        p = self.settings.offline
        evidence = self.evidence(view)
        features = candidate_features(view, evidence, p)
        detours = self.model.detours(features)
        geodesic = np.array([c.geodesic_m for c in view.candidates])
        remaining = np.array([ev.remaining_m for ev in evidence])
        return geodesic + remaining + detours, detours, evidence

    def score(self, view: PlanningView) -> ScoreResult:
        if not view.candidates:
            return ScoreResult(scores=[], source=self.name, fallback_reason="no candidates")
        costs, detours, evidence = self.costs(view)
        beliefs = softmax_beliefs(costs, self.model.temperature_m)
        scores = [
            CandidateScore(
                label=c.label,
                belief=float(b),
                median=float(b),
                justifications=[describe(c, ev, float(d), view)],
            )
            for c, b, d, ev in zip(view.candidates, beliefs, detours, evidence, strict=True)
        ]
        return ScoreResult(scores=scores, source=self.name)
