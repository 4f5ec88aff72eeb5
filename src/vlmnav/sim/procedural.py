"""A seeded generator of office floors, and start/goal pairs that make planners think.

:func:`procedural_layout` draws a floor plan with real dimensions:

* a grid of corridors 1.5-3 m wide with 7-15 m between them (two rows of
  offices back to back) and 3.4-8.2 m to the outer wall (one row), so
  corridors form loops; some corridor segments
  are removed (never disconnecting the network, always keeping a loop), some
  leaving a dead-end stub, and some corridors run on past the last crossing as
  dead ends;
* offices 3-7 m wide and 3-8 m deep along both sides of every corridor, each
  with a door 0.8-1.0 m wide onto it; most are dead ends, some get a second
  door onto another corridor or into the next office;
* walls 0.1-0.2 m thick between neighbours (thicker solid where nothing fits),
  and an outer wall around everything.

Everything is carved out of solid, so free space is walled in, and every room
hangs off the corridor network through its door, so free space is connected.
:func:`procedural_office` renders the layout as a :class:`~vlmnav.maps.grid.Grid2D`.

:func:`house_layout` draws a home instead, where most routes go through doors:
rooms 2.5-6 m tiled edge to edge, with or without a short hall 1.1-1.6 m wide,
joined mostly room to room through doors 0.8-1.0 m wide or, one in five, open-plan
passages 1.4-2.4 m wide (a random spanning tree of the rooms' shared walls, plus
some extra doors that make loops).
:func:`procedural_house` renders it.

>>> grid = procedural_office(7, 30.0, 20.0)
>>> grid.shape, grid.resolution
((300, 200), 0.1)
>>> bool((procedural_office(7, 30.0, 20.0).states == grid.states).all())
True
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from vlmnav.errors import ConfigError, MapError
from vlmnav.maps.grid import FREE, OCCUPIED, Grid2D
from vlmnav.perception.geodesic import GridGraph
from vlmnav.perception.projection import passable_cells
from vlmnav.settings import Settings
from vlmnav.sim.dynus import local_planner_reaches

if TYPE_CHECKING:
    from vlmnav.sim.worlds import World

# Dimensions in metres (docs/simulator.md, 'Worlds and sensing').
CORRIDOR_WIDTH_M = (1.5, 3.0)
BLOCK_DEPTH_M = (7.0, 15.0)  # two offices back to back
MARGIN_M = (3.4, 8.2)  # one office between the outermost corridor and the outer wall
ROOM_WIDTH_M = (3.0, 7.0)
ROOM_DEPTH_M = (3.0, 8.0)
DOOR_WIDTH_M = (0.8, 1.0)
WALL_M = (0.1, 0.2)
# the smallest floors: an office needs a corridor with offices on both sides
MIN_SIZE_M = {"office": 12.0, "house": 8.0}
# the largest side: 500 m at 0.1 m is 5000 cells, 25 M cells a floor (a large hospital's)
MAX_SIZE_M = 500.0
_DOOR_MARGIN_M = 0.2  # door jamb to room corner
_FOUR = ndimage.generate_binary_structure(2, 1)


@dataclass(frozen=True)
class Rect:
    """Cells ``[x0, x1) x [y0, y1)``."""

    x0: int
    x1: int
    y0: int
    y1: int

    @property
    def slices(self) -> tuple[slice, slice]:
        return slice(self.x0, self.x1), slice(self.y0, self.y1)

    def grown(self, d: int) -> Rect:
        return Rect(self.x0 - d, self.x1 + d, self.y0 - d, self.y1 + d)


@dataclass(frozen=True)
class Door:
    """A gap through a wall: ``rect`` (cells), from room ``room`` into ``into``
    (``-1``: a corridor, else another room's index)."""

    rect: Rect
    room: int
    into: int

    @property
    def width_cells(self) -> int:
        r = self.rect
        return max(r.x1 - r.x0, r.y1 - r.y0)


@dataclass(frozen=True)
class OfficeLayout:
    """The floor plan behind a procedural office or house (cells of ``resolution``
    metres); a house's hall, if any, is its one corridor."""

    seed: int
    resolution: float
    shape: tuple[int, int]
    wall_cells: int
    corridors: list[Rect] = field(default_factory=list)
    rooms: list[Rect] = field(default_factory=list)
    doors: list[Door] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)

    def grid(self) -> Grid2D:
        """Render: carved corridors, rooms and doors free, everything else occupied."""
        states = np.full(self.shape, OCCUPIED, np.uint8)
        for r in (*self.corridors, *self.rooms, *(d.rect for d in self.doors)):
            states[r.slices] = FREE
        return Grid2D(states, self.resolution, (0.0, 0.0))


def procedural_office(
    seed: int, width_m: float = 40.0, height_m: float = 30.0, resolution: float = 0.1
) -> Grid2D:
    """A procedural office floor as a 2D grid (origin at (0, 0)); see :func:`procedural_layout`."""
    return procedural_layout(seed, width_m, height_m, resolution).grid()


def procedural_layout(
    seed: int, width_m: float = 40.0, height_m: float = 30.0, resolution: float = 0.1
) -> OfficeLayout:
    """Draw a seeded office floor plan of ``width_m`` x ``height_m`` metres.

    Raises
    ------
    ConfigError
        For a floor smaller than 12 x 12 m (no room for a corridor with offices on
        both sides) or a resolution coarser than 0.2 m (a 0.8 m door would not stay open).
    """
    rng, res, cells, shape, wall, outer = _floor("office", seed, width_m, height_m, resolution)
    label = np.zeros(shape, np.int32)  # 0 solid, 1 corridor, 2 + i room i
    layout = OfficeLayout(int(seed), res, shape, wall)

    xs = _corridor_lines(rng, width_m, outer * res)
    ys = _corridor_lines(rng, height_m, outer * res)
    for rect in _corridor_network(rng, xs, ys, shape, outer, res):
        label[rect.slices] = 1
        layout.corridors.append(rect)

    interior = Rect(outer, shape[0] - outer, outer, shape[1] - outer)
    for corridor in list(layout.corridors):
        for side in ("-x", "+x", "-y", "+y"):
            _rooms_along(rng, label, layout, corridor, side, interior, cells)
    _second_doors(rng, label, layout, cells)
    return layout


def check_floor(kind: str, seed, width_m: float, height_m: float) -> None:
    """Raise :class:`ConfigError` unless a procedural ``kind`` (``"office"``, ``"house"``) can
    be generated with this seed and size (:data:`MIN_SIZE_M`, :data:`MAX_SIZE_M`).

    >>> check_floor("house", 3, 6.0, 20.0)
    Traceback (most recent call last):
    ...
    vlmnav.errors.ConfigError: a procedural house needs at least 8 x 8 m, got 6.0 x 20.0 m
    """
    if not (isinstance(seed, int | np.integer) and not isinstance(seed, bool)) or seed < 0:
        raise ConfigError(f"the seed must be >= 0 (an integer), got {seed!r}")
    least = MIN_SIZE_M[kind]
    if not (math.isfinite(width_m) and math.isfinite(height_m)) or min(width_m, height_m) < least:
        raise ConfigError(
            f"a procedural {kind} needs at least {least:g} x {least:g} m, got {width_m} x {height_m} m"
        )
    if max(width_m, height_m) > MAX_SIZE_M:
        raise ConfigError(
            f"a procedural {kind} is at most {MAX_SIZE_M:g} m on a side, got {width_m:g} x {height_m:g} m"
        )


def _floor(kind: str, seed, width_m: float, height_m: float, resolution: float):
    """Check a generator's arguments (:func:`check_floor`, the resolution); its random
    stream, cell size, metres-to-cells function, grid shape, wall and outer-wall
    thickness (cells)."""
    check_floor(kind, seed, width_m, height_m)
    if not (0 < resolution <= 0.2):
        raise ConfigError(f"procedural {kind} resolution must be in (0, 0.2] m, got {resolution}")
    rng = np.random.default_rng(int(seed))
    res = float(resolution)

    def cells(metres: float) -> int:
        return max(1, round(metres / res))

    shape = (cells(width_m), cells(height_m))
    wall = cells(rng.uniform(*WALL_M))
    return rng, res, cells, shape, wall, max(wall, cells(0.2))


def _corridor_lines(rng: np.random.Generator, length_m: float, outer_m: float) -> list[tuple[float, float]]:
    """Corridor (start, width) in metres across one axis, offices on both sides of each.

    ``n`` corridors leave ``n - 1`` blocks between them (two rows of offices back to back,
    ``BLOCK_DEPTH_M``) and a margin at each end (one row, ``MARGIN_M``); ``n`` is drawn
    among the counts for which these ranges can fill the length exactly.
    """
    inner = length_m - 2 * outer_m
    widths = rng.uniform(*CORRIDOR_WIDTH_M, size=64)
    feasible = []
    for n in range(1, 64):
        rest = inner - widths[:n].sum()
        lo = 2 * MARGIN_M[0] + (n - 1) * BLOCK_DEPTH_M[0]
        hi = 2 * MARGIN_M[1] + (n - 1) * BLOCK_DEPTH_M[1]
        if rest < lo:
            break
        if rest <= hi:
            feasible.append(n)
    if not feasible:  # too short for the ranges: one corridor in the middle
        w = float(widths[0])
        return [(outer_m + (inner - w) / 2, w)]
    n = int(rng.choice(feasible))
    w = widths[:n]
    lows = np.array([MARGIN_M[0]] + [BLOCK_DEPTH_M[0]] * (n - 1) + [MARGIN_M[0]])
    highs = np.array([MARGIN_M[1]] + [BLOCK_DEPTH_M[1]] * (n - 1) + [MARGIN_M[1]])
    gaps = _fill(rng, inner - w.sum(), lows, highs)
    starts = outer_m + np.cumsum(gaps[:-1]) + np.concatenate([[0.0], np.cumsum(w[:-1])])
    return [(float(a), float(b)) for a, b in zip(starts, w, strict=True)]


def _fill(rng, total: float, lows: np.ndarray, highs: np.ndarray) -> np.ndarray:
    """Random values within ``[lows, highs]`` summing to ``total`` (``sum(lows) <= total <= sum(highs)``)."""
    values = lows.astype(float).copy()
    excess = total - values.sum()
    while excess > 1e-9:
        room = highs - values
        open_ = room > 1e-9
        share = rng.dirichlet(np.ones(open_.sum())) * excess
        add = np.minimum(share, room[open_])
        values[open_] += add
        excess = total - values.sum()
    return values


def _corridor_network(rng, xs, ys, shape, outer, res) -> list[Rect]:
    """Corridor rectangles: the grid of segments between crossings, thinned, plus dead ends."""

    def span(line):
        a = round(line[0] / res)
        return a, a + max(1, round(line[1] / res))

    X, Y = [span(v) for v in xs], [span(h) for h in ys]
    nv, nh = len(X), len(Y)
    # Segments: ("h", i, j) joins crossing (i, j) to (i, j + 1) along horizontal corridor i;
    # ("v", i, j) joins (i, j) to (i + 1, j) along vertical corridor j.
    edges = [("h", i, j) for i in range(nh) for j in range(nv - 1)]
    edges += [("v", i, j) for i in range(nh - 1) for j in range(nv)]
    kept = set(edges)
    stubs: list[Rect] = []
    for e in [edges[k] for k in rng.permutation(len(edges))]:
        if rng.random() >= 0.3:
            continue
        trial = kept - {e}
        if len(trial) - (nh * nv - 1) < 1 or not _connected(trial, nh, nv):
            continue  # keep at least one loop and a connected network
        kept = trial
        if rng.random() < 0.5:
            stubs.append(_stub(rng, e, X, Y))

    rects = []
    for kind, i, j in sorted(kept):
        if kind == "h":
            rects.append(Rect(X[j][0], X[j + 1][1], Y[i][0], Y[i][1]))
        else:
            rects.append(Rect(X[j][0], X[j][1], Y[i][0], Y[i + 1][1]))
    rects += stubs
    # Corridors run on past the outermost crossing as dead ends (always when there is no
    # crossing to join, i.e. a single perpendicular corridor).
    margin = outer + round(3.5 / res)
    for y0, y1 in Y:
        lo, hi = X[0][0], X[-1][1]
        rects += _dead_ends(rng, "x", lo, hi, y0, y1, margin, shape[0], force=nv == 1, res=res)
    for x0, x1 in X:
        lo, hi = Y[0][0], Y[-1][1]
        rects += _dead_ends(rng, "y", lo, hi, x0, x1, margin, shape[1], force=nh == 1, res=res)
    if nv == 1 and nh == 1:
        rects.append(Rect(X[0][0], X[0][1], Y[0][0], Y[0][1]))
    return rects


def _connected(kept: set, nh: int, nv: int) -> bool:
    seen, todo = {(0, 0)}, [(0, 0)]
    while todo:
        i, j = todo.pop()
        for kind, a, b in (("h", i, j), ("h", i, j - 1), ("v", i, j), ("v", i - 1, j)):
            if (kind, a, b) not in kept:
                continue
            n = (a, b + 1) if kind == "h" else (a + 1, b)
            n = n if n != (i, j) else (a, b)
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return len(seen) == nh * nv


def _stub(rng, edge, X, Y) -> Rect:
    """A dead-end piece of a removed segment, 30-60 % of it, from one of its crossings."""
    kind, i, j = edge
    frac = rng.uniform(0.3, 0.6)
    from_start = rng.random() < 0.5
    if kind == "h":
        a, b = X[j][1], X[j + 1][0]
        cut = round(a + frac * (b - a)) if from_start else round(b - frac * (b - a))
        return Rect(X[j][0], cut, Y[i][0], Y[i][1]) if from_start else Rect(cut, X[j + 1][1], Y[i][0], Y[i][1])
    a, b = Y[i][1], Y[i + 1][0]
    cut = round(a + frac * (b - a)) if from_start else round(b - frac * (b - a))
    return Rect(X[j][0], X[j][1], Y[i][0], cut) if from_start else Rect(X[j][0], X[j][1], cut, Y[i + 1][1])


def _dead_ends(rng, axis, lo, hi, w0, w1, margin, n, force, res) -> list[Rect]:
    """Extensions of a corridor spanning [lo, hi) along ``axis`` beyond either end."""
    out = []
    for end in (0, 1):
        room = (lo - margin) if end == 0 else (n - margin - hi)
        # At least 3 m long, so that a dead end is longer than a corridor is wide.
        shortest = round(3.0 / res)
        if room < shortest or not (force or rng.random() < 0.4):
            continue
        length = int(rng.integers(shortest, room + 1))
        a, b = (lo - length, lo) if end == 0 else (hi, hi + length)
        out.append(Rect(a, b, w0, w1) if axis == "x" else Rect(w0, w1, a, b))
    return out


def _rooms_along(rng, label, layout: OfficeLayout, corridor: Rect, side: str, interior: Rect, cells) -> None:
    """Offices along one side of a corridor, each with a door onto it."""
    t = layout.wall_cells
    along_x = side in ("-y", "+y")
    lo, hi = (corridor.x0, corridor.x1) if along_x else (corridor.y0, corridor.y1)
    pos = lo + int(rng.integers(0, cells(1.0) + 1))
    while True:
        width = cells(rng.uniform(*ROOM_WIDTH_M))
        if pos + width > hi:
            width = hi - pos
            if width < cells(ROOM_WIDTH_M[0]):
                return
        placed = None
        for depth_m in np.arange(rng.uniform(*ROOM_DEPTH_M), ROOM_DEPTH_M[0] - 1e-9, -0.5):
            room = _room_rect(corridor, side, pos, width, cells(depth_m), t)
            if _fits(label, room, t, interior):
                placed = room
                break
        if placed is None:
            pos += cells(0.5)
            continue
        index = len(layout.rooms)
        label[placed.slices] = 2 + index
        layout.rooms.append(placed)
        door = _door(rng, placed, side, t, cells)
        label[door.slices] = 2 + index
        layout.doors.append(Door(door, index, -1))
        pos += width + t


def _room_rect(corridor: Rect, side: str, pos: int, width: int, depth: int, t: int) -> Rect:
    if side == "+y":
        return Rect(pos, pos + width, corridor.y1 + t, corridor.y1 + t + depth)
    if side == "-y":
        return Rect(pos, pos + width, corridor.y0 - t - depth, corridor.y0 - t)
    if side == "+x":
        return Rect(corridor.x1 + t, corridor.x1 + t + depth, pos, pos + width)
    return Rect(corridor.x0 - t - depth, corridor.x0 - t, pos, pos + width)


def _fits(label: np.ndarray, room: Rect, t: int, interior: Rect) -> bool:
    if room.x0 < interior.x0 or room.y0 < interior.y0 or room.x1 > interior.x1 or room.y1 > interior.y1:
        return False
    g = room.grown(t)
    return not label[max(g.x0, 0) : g.x1, max(g.y0, 0) : g.y1].any()


def _door(rng, room: Rect, side: str, t: int, cells) -> Rect:
    """A door through the wall of ``room`` on ``side`` (the side facing the corridor)."""
    w = cells(rng.uniform(*DOOR_WIDTH_M))
    m = cells(_DOOR_MARGIN_M)
    if side in ("+y", "-y"):
        a = int(rng.integers(room.x0 + m, max(room.x0 + m, room.x1 - m - w) + 1))
        y0, y1 = (room.y0 - t, room.y0) if side == "+y" else (room.y1, room.y1 + t)
        return Rect(a, a + w, y0, y1)
    a = int(rng.integers(room.y0 + m, max(room.y0 + m, room.y1 - m - w) + 1))
    x0, x1 = (room.x0 - t, room.x0) if side == "+x" else (room.x1, room.x1 + t)
    return Rect(x0, x1, a, a + w)


def _second_doors(rng, label, layout: OfficeLayout, cells) -> None:
    """Give some offices a second door: onto another corridor (a shortcut) or into a neighbour."""
    t = layout.wall_cells
    w_min = cells(DOOR_WIDTH_M[1]) + 2 * cells(_DOOR_MARGIN_M)
    joined: set[tuple[int, int]] = set()  # pairs of offices already joined by a door
    for index, room in enumerate(list(layout.rooms)):
        own = 2 + index
        for side in ("-x", "+x", "-y", "+y"):
            beyond, wall = _across(room, side, t)
            if beyond is None or not _inside(label, beyond):
                continue
            strip = label[beyond.slices].ravel()
            wall_cells = label[wall.slices]
            if wall_cells.any():
                continue  # this side already has a door
            for other in np.unique(strip[strip > 0]):
                other = int(other)
                into = -1 if other == 1 else other - 2
                key = (min(index, into), max(index, into))
                if other == own or (into >= 0 and key in joined):
                    continue
                p = 0.5 if into == -1 else 0.2
                run = _longest_run(strip == other)
                if run[1] - run[0] < w_min or rng.random() >= p:
                    continue
                w = cells(rng.uniform(*DOOR_WIDTH_M))
                m = cells(_DOOR_MARGIN_M)
                a = int(rng.integers(run[0] + m, max(run[0] + m, run[1] - m - w) + 1))
                door = _door_in_wall(wall, side, a, w)
                label[door.slices] = own
                layout.doors.append(Door(door, index, into))
                joined.add(key)
                break


def _across(room: Rect, side: str, t: int) -> tuple[Rect | None, Rect]:
    """The strip just beyond the wall on ``side`` of ``room``, and the wall itself."""
    if side == "+y":
        return Rect(room.x0, room.x1, room.y1 + t, room.y1 + t + 1), Rect(room.x0, room.x1, room.y1, room.y1 + t)
    if side == "-y":
        return Rect(room.x0, room.x1, room.y0 - t - 1, room.y0 - t), Rect(room.x0, room.x1, room.y0 - t, room.y0)
    if side == "+x":
        return Rect(room.x1 + t, room.x1 + t + 1, room.y0, room.y1), Rect(room.x1, room.x1 + t, room.y0, room.y1)
    return Rect(room.x0 - t - 1, room.x0 - t, room.y0, room.y1), Rect(room.x0 - t, room.x0, room.y0, room.y1)


def _inside(label: np.ndarray, r: Rect) -> bool:
    return r.x0 >= 0 and r.y0 >= 0 and r.x1 <= label.shape[0] and r.y1 <= label.shape[1]


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """``(start, stop)`` of the longest run of ``True`` (offsets along the strip)."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    starts, stops = edges[::2], edges[1::2]
    if not len(starts):
        return 0, 0
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


def _door_in_wall(wall: Rect, side: str, offset: int, width: int) -> Rect:
    if side in ("+y", "-y"):
        return Rect(wall.x0 + offset, wall.x0 + offset + width, wall.y0, wall.y1)
    return Rect(wall.x0, wall.x1, wall.y0 + offset, wall.y0 + offset + width)


HOUSE_ROOM_M = (2.5, 6.0)  # side of a house room
HALL_WIDTH_M = (1.1, 1.6)
HALL_LENGTH_FRACTION = (0.3, 0.7)  # of the house's long side
EXTRA_DOOR_P = 0.25  # a shared wall that the spanning tree left closed gets a door
OPENING_WIDTH_M = (1.4, 2.4)  # an open-plan passage instead of a door
OPENING_P = 0.2


def procedural_house(
    seed: int, width_m: float = 20.0, height_m: float = 15.0, resolution: float = 0.1
) -> Grid2D:
    """A procedural house as a 2D grid (origin at (0, 0)); see :func:`house_layout`.

    >>> grid = procedural_house(3, 16.0, 12.0)
    >>> grid.shape, bool((procedural_house(3, 16.0, 12.0).states == grid.states).all())
    ((160, 120), True)
    """
    return house_layout(seed, width_m, height_m, resolution).grid()


def house_layout(
    seed: int, width_m: float = 20.0, height_m: float = 15.0, resolution: float = 0.1
) -> OfficeLayout:
    """Draw a seeded house floor plan of ``width_m`` x ``height_m`` metres.

    The inside of the outer wall is cut recursively (walls 0.1-0.2 m thick) into
    rooms of :data:`HOUSE_ROOM_M`; with probability one half a hall of
    :data:`HALL_WIDTH_M` is cut first, along the long side from one of its ends for
    :data:`HALL_LENGTH_FRACTION` of it. Two rooms (or a room and the hall) whose
    shared wall is long enough for a door with its jambs are neighbours; a random
    spanning tree of the neighbours gets doors, so every room is reachable, and each
    other shared wall gets one with probability :data:`EXTRA_DOOR_P`. A door is, with
    probability :data:`OPENING_P` and where the wall is long enough, an open-plan
    passage of :data:`OPENING_WIDTH_M` instead of :data:`DOOR_WIDTH_M`. Doors are
    ``Door(rect, room, into)`` with ``into = -1`` for the hall.

    Raises
    ------
    ConfigError
        For a house smaller than 8 x 8 m or a resolution coarser than 0.2 m.

    Examples
    --------
    >>> layout = house_layout(3, 16.0, 12.0)
    >>> len(layout.rooms) >= 4, len(layout.doors) >= len(layout.rooms) + len(layout.corridors) - 1
    (True, True)
    """
    rng, res, cells, shape, wall, outer = _floor("house", seed, width_m, height_m, resolution)
    layout = OfficeLayout(int(seed), res, shape, wall)
    inside = Rect(outer, shape[0] - outer, outer, shape[1] - outer)
    pieces = [inside]
    if rng.random() < 0.5:
        hall, pieces = _cut_hall(rng, inside, wall, cells)
        layout.corridors.append(hall)
    lo, hi = cells(HOUSE_ROOM_M[0]), cells(HOUSE_ROOM_M[1])
    for piece in pieces:
        layout.rooms.extend(_split_rooms(rng, piece, wall, lo, hi))
    spaces = layout.rooms + layout.corridors  # index len(rooms): the hall
    door_w = (cells(DOOR_WIDTH_M[0]), cells(DOOR_WIDTH_M[1]))
    margin = cells(_DOOR_MARGIN_M)
    walls = _shared_walls(spaces, wall, door_w[1] + 2 * margin)
    parent = list(range(len(spaces)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for k in rng.permutation(len(walls)):
        a, b, strip = walls[k]
        joins = root(a) != root(b)
        if not joins and rng.random() >= EXTRA_DOOR_P:
            continue
        parent[root(a)] = root(b)
        w = int(rng.integers(door_w[0], door_w[1] + 1))
        wide = cells(rng.uniform(*OPENING_WIDTH_M))
        if rng.random() < OPENING_P and max(strip.x1 - strip.x0, strip.y1 - strip.y0) >= wide + 2 * margin:
            w = wide
        layout.doors.append(Door(_door_in_strip(rng, strip, w, margin), *_ends(a, b, layout)))
    return layout


def _cut_hall(rng, inside: Rect, t: int, cells) -> tuple[Rect, list[Rect]]:
    """A hall along the long side of ``inside`` from one end, and the pieces left."""
    along_x = inside.x1 - inside.x0 >= inside.y1 - inside.y0
    n_along = (inside.x1 - inside.x0) if along_x else (inside.y1 - inside.y0)
    n_across = (inside.y1 - inside.y0) if along_x else (inside.x1 - inside.x0)
    width = cells(rng.uniform(*HALL_WIDTH_M))
    length = round(n_along * rng.uniform(*HALL_LENGTH_FRACTION))
    room = cells(HOUSE_ROOM_M[0])
    # the hall leaves at least one room's depth on each side of it
    a = int(rng.integers(room + t, max(room + t, n_across - room - t - width) + 1))
    from_low = rng.random() < 0.5
    b0, b1 = (0, length) if from_low else (n_along - length, n_along)
    # hall, the two bands beside it, and the rest beyond its end (cut at the wall)
    rects = [
        (b0, b1, a, a + width),
        (b0, b1, 0, a - t),
        (b0, b1, a + width + t, n_across),
        (b1 + t, n_along, 0, n_across) if from_low else (0, b0 - t, 0, n_across),
    ]

    def place(r):
        u0, u1, v0, v1 = r
        if along_x:
            return Rect(inside.x0 + u0, inside.x0 + u1, inside.y0 + v0, inside.y0 + v1)
        return Rect(inside.x0 + v0, inside.x0 + v1, inside.y0 + u0, inside.y0 + u1)

    pieces = [place(r) for r in rects[1:] if r[1] - r[0] >= room and r[3] - r[2] >= room]
    return place(rects[0]), pieces


def _split_rooms(rng, r: Rect, t: int, lo: int, hi: int) -> list[Rect]:
    """Cut ``r`` recursively, along its longer side, into rooms with sides in ``[lo, hi]``
    where it can (a side shorter than ``2 lo + t`` is never cut), with walls ``t`` thick."""
    nx, ny = r.x1 - r.x0, r.y1 - r.y0
    along_x = nx >= ny
    n = nx if along_x else ny
    if n < 2 * lo + t or (n <= hi and rng.random() < 0.5):
        return [r]
    cut = int(rng.integers(lo, n - lo - t + 1))
    if along_x:
        a, b = Rect(r.x0, r.x0 + cut, r.y0, r.y1), Rect(r.x0 + cut + t, r.x1, r.y0, r.y1)
    else:
        a, b = Rect(r.x0, r.x1, r.y0, r.y0 + cut), Rect(r.x0, r.x1, r.y0 + cut + t, r.y1)
    return _split_rooms(rng, a, t, lo, hi) + _split_rooms(rng, b, t, lo, hi)


def _shared_walls(spaces: list[Rect], t: int, need: int) -> list[tuple[int, int, Rect]]:
    """``(i, j, wall)`` for every two spaces separated by one wall ``t`` thick over at
    least ``need`` cells: ``wall`` is the strip of wall cells between them."""
    out = []
    for i, a in enumerate(spaces):
        for j, b in enumerate(spaces):
            if j == i:
                continue
            if a.x1 + t == b.x0:  # b lies beyond a's +x wall
                y0, y1 = max(a.y0, b.y0), min(a.y1, b.y1)
                if y1 - y0 >= need:
                    out.append((i, j, Rect(a.x1, b.x0, y0, y1)))
            if a.y1 + t == b.y0:
                x0, x1 = max(a.x0, b.x0), min(a.x1, b.x1)
                if x1 - x0 >= need:
                    out.append((i, j, Rect(x0, x1, a.y1, b.y0)))
    return out


def _door_in_strip(rng, strip: Rect, width: int, margin: int) -> Rect:
    """A door ``width`` cells wide in a wall ``strip``, ``margin`` cells from its ends."""
    if strip.x1 - strip.x0 > strip.y1 - strip.y0:  # the wall runs along x
        a = int(rng.integers(strip.x0 + margin, strip.x1 - margin - width + 1))
        return Rect(a, a + width, strip.y0, strip.y1)
    a = int(rng.integers(strip.y0 + margin, strip.y1 - margin - width + 1))
    return Rect(strip.x0, strip.x1, a, a + width)


def _ends(a: int, b: int, layout: OfficeLayout) -> tuple[int, int]:
    """``(room, into)`` of a door between spaces ``a`` and ``b`` (the hall: ``into = -1``)."""
    n = len(layout.rooms)
    if a >= n:
        a, b = b, a
    return a, (-1 if b >= n else b)


def sample_start_goal(
    world: World,
    rng: np.random.Generator,
    min_geodesic_m: float = 10.0,
    min_detour_ratio: float = 1.3,
    radius_m: float | None = None,
    attempts: int = 20,
    settings: Settings | None = None,
) -> tuple[tuple[float, float], tuple[float, float]]:
    """A start and a goal whose straight line crosses walls, for benchmark suites.

    Both are cell centres where the robot fits (true 2D map inflated by ``radius_m``,
    default the world's robot radius) in one connected region; the geodesic between
    them is at least ``min_geodesic_m`` and at least ``min_detour_ratio`` times the
    straight line, and the straight line passes through an occupied cell. The geodesic
    is the grid's (8-connected, sqrt(2) diagonals), up to 8 % longer than the
    Euclidean optimum of :func:`~vlmnav.sim.worlds.optimal_path`. The local
    planner (with ``settings``, default the paper's) can reach the goal on the true map:
    a pair only the fine map's optimum passes would measure nothing
    (:func:`~vlmnav.sim.dynus.local_planner_reaches`).

    Raises
    ------
    MapError
        If no such pair is found in ``attempts`` starts.
    """
    settings = settings or Settings()
    grid = world.truth_2d
    radius = world.radius_m if radius_m is None else float(radius_m)
    same_body = math.isclose(radius, world.radius_m)
    passable = world.passable if same_body else passable_cells(grid, radius)
    labels, n = ndimage.label(passable, structure=_FOUR)
    if n == 0:
        raise MapError(f"world {world.name!r} has no cell where a robot of radius {radius:g} m fits")
    largest = 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    cells = np.argwhere(labels == largest)
    graph = world.graph if same_body else GridGraph(passable)  # the world caches its own
    occupied = grid.states == OCCUPIED
    res = grid.resolution
    for _ in range(attempts):
        start = cells[rng.integers(len(cells))]
        geo = graph.distances([start])[cells[:, 0], cells[:, 1]] * res
        straight = np.hypot(*(cells - start).T) * res
        ok = (geo >= min_geodesic_m) & (geo >= min_detour_ratio * np.maximum(straight, 1e-9))
        for k in rng.permutation(np.flatnonzero(ok))[:20]:
            goal = cells[k]
            if not _line_blocked(occupied, start, goal):
                continue
            pair = grid.cell_to_world(tuple(int(v) for v in start)), grid.cell_to_world(tuple(int(v) for v in goal))
            if local_planner_reaches(grid, *pair, settings):
                return pair
    raise MapError(
        f"no start/goal pair in world {world.name!r} with geodesic >= {min_geodesic_m:g} m and "
        f"detour ratio >= {min_detour_ratio:g} in {attempts} attempts"
    )


def _line_blocked(occupied: np.ndarray, a, b) -> bool:
    """Does the segment between the centres of cells ``a`` and ``b`` touch an occupied cell?"""
    n = int(np.ceil(4 * np.hypot(b[0] - a[0], b[1] - a[1]))) + 1
    f = np.linspace(0.0, 1.0, n)
    x = np.floor(a[0] + 0.5 + f * (b[0] - a[0])).astype(int)
    y = np.floor(a[1] + 0.5 + f * (b[1] - a[1])).astype(int)
    return bool(occupied[x, y].any())
