"""What the learned subgoal model sees of one candidate: two map crops and a few numbers.

Each candidate of a planning view is shown to the network in *its own frame*: the
crops are centred on the candidate and turned so that their first axis points from
the candidate toward the goal (the second axis points to the left of it). Turned so,
"the goal lies ahead" is the same picture wherever the goal is, and the network
learns layouts once rather than once per heading.

* the **local crop**, ``local_px x local_px`` pixels of ``px_m`` metres (48 x 0.4 m:
  19.2 m a side, the VLM window's blocks), and
* the **wide crop**, ``wide_px x wide_px`` pixels of ``wide_factor x px_m`` metres
  (24 x 1.6 m: 38.4 m a side), both with three channels: the fraction of the pixel
  seen free, the fraction seen occupied (the rest is unknown), and the geodesic
  distance from the robot through known free space (0 where the robot cannot go);
* the **scalars** (:data:`SCALAR_NAMES`): the candidate's known geodesic, the route
  estimated on through unknown space (:func:`~vlmnav.scoring.offline.estimated_routes`),
  straight lines, its kind, the robot's place in the candidate's frame.

Everything comes from the planning view, nothing else: the map the robot has
observed. The crops are kept as ``uint8`` (fractions times 255, distances in quarter
metres) so that the inputs recorded for training are exactly those the network sees
when it runs (:func:`network_input` turns both into floats the same way).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from vlmnav.candidates.view import PlanningView
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN
from vlmnav.perception.projection import bounding_box, crop_padded
from vlmnav.perception.window import block_stack

#: The per-candidate numbers, in this order (metres unless said otherwise).
SCALAR_NAMES: tuple[str, ...] = (
    "geodesic_m",
    "route_m",
    "to_goal_m",
    "robot_to_goal_m",
    "projection",
    "known_way_out",
    "goal",
    "frontier_length_m",
    "robot_ahead_m",
    "robot_left_m",
    "candidates",
    "route_blocked",
)

#: Distance codes: 0 is "the robot cannot go there", code ``c`` >= 1 is ``(c - 1) / 4`` metres.
DISTANCE_STEP_M = 0.25


@dataclass(frozen=True)
class InputSpec:
    """The shape of the model's input: crop sizes and scales.

    >>> InputSpec().local_span_m, InputSpec().wide_span_m
    (19.2, 38.4)
    """

    local_px: int = 48
    px_m: float = 0.4
    wide_px: int = 24
    wide_factor: int = 4
    distance_scale_m: float = 25.0

    @property
    def local_span_m(self) -> float:
        return round(self.local_px * self.px_m, 6)

    @property
    def wide_span_m(self) -> float:
        return round(self.wide_px * self.px_m * self.wide_factor, 6)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class SubgoalInputs:
    """The encoded candidates of one view (``n`` candidates).

    ``local`` ``(n, 3, P, P)`` and ``wide`` ``(n, 3, Q, Q)`` are ``uint8``: free fraction x
    255, occupied fraction x 255, distance code (:data:`DISTANCE_STEP_M`); axis 2 points
    toward the goal, axis 3 to its left. ``scalars`` ``(n, len(SCALAR_NAMES))`` are raw
    ``float32`` values (an unknown route is ``nan``).
    """

    local: np.ndarray
    wide: np.ndarray
    scalars: np.ndarray

    def __len__(self) -> int:
        return len(self.scalars)


def goal_frame(view: PlanningView) -> np.ndarray:
    """Per candidate, the angle (radians, counter-clockwise from +x) from it to the goal.

    >>> import numpy as np
    >>> from vlmnav.maps.grid import FREE, Grid2D
    >>> from vlmnav.candidates.view import build_planning_view
    >>> s = np.full((200, 40), UNKNOWN, np.uint8); s[:100, 5:35] = FREE
    >>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
    >>> [c.label for c in view.candidates], [round(v, 2) for v in view.candidate("P").world]
    (['C1', 'C2', 'P'], [9.95, 2.05])
    >>> round(float(goal_frame(view)[2]), 3)     # the goal (12, 2) lies east, a little south
    -0.024
    """
    gx, gy = view.goal_xy
    return np.array([math.atan2(gy - c.world[1], gx - c.world[0]) for c in view.candidates])


def _block_grid(view: PlanningView, spec: InputSpec, reach_m: float):
    """Block fractions and block distances around the candidates: ``(free, occupied,
    distance, origin, block_m)``, the first three arrays over blocks of ``k`` cells,
    ``k = round(px_m / resolution)``, from a corner on the lattice of ``k wide_factor``
    cells from the map's; blocks outside the map are unknown."""
    grid = view.map
    r = grid.resolution
    k = max(1, int(round(spec.px_m / r)))
    block_m = k * r
    pts = np.array([c.world for c in view.candidates], float)
    lo = grid.world_to_cell(pts.min(axis=0) - reach_m)
    hi = grid.world_to_cell(pts.max(axis=0) + reach_m)
    # blocks on the lattice of multiples of k from the map's corner, starting on one of
    # the wide crop's blocks (f x f blocks), so that both lattices are the map's own
    f = spec.wide_factor
    bx0, by0 = (lo[0] // (k * f)) * f, (lo[1] // (k * f)) * f
    bx1, by1 = hi[0] // k + 1, hi[1] // k + 1
    nbx, nby = bx1 - bx0, by1 - by0
    x0, y0 = bx0 * k, by0 * k
    # only the part of the map that is known holds anything but unknown blocks
    nx, ny = grid.shape
    xs, xe = max(x0, 0), min(x0 + nbx * k, nx)
    ys, ye = max(y0, 0), min(y0 + nby * k, ny)
    known = bounding_box(grid.states[xs:xe, ys:ye] != UNKNOWN) if xs < xe and ys < ye else None
    free = np.zeros((nbx, nby))
    occupied = np.zeros((nbx, nby))
    distance = np.full((nbx, nby), np.inf)
    if known is not None:
        # the known box, grown to whole blocks
        bxs, bxe = (xs + known[0].start - x0) // k, -(-(xs + known[0].stop - x0) // k)
        bys, bye = (ys + known[1].start - y0) // k, -(-(ys + known[1].stop - y0) // k)
        part = (slice(x0 + bxs * k, x0 + bxe * k), slice(y0 + bys * k, y0 + bye * k))
        states = block_stack(crop_padded(grid.states, part, UNKNOWN), k)
        area = float(k * k)
        free[bxs:bxe, bys:bye] = np.count_nonzero(states == FREE, axis=0) / area
        occupied[bxs:bxe, bys:bye] = np.count_nonzero(states == OCCUPIED, axis=0) / area
        distance[bxs:bxe, bys:bye] = block_stack(crop_padded(view.distance_from_robot, part, np.inf), k).min(axis=0)
    origin = (grid.origin[0] + x0 * r, grid.origin[1] + y0 * r)
    return free, occupied, distance, origin, block_m


def _pool(a: np.ndarray, f: int, how: str) -> tuple[np.ndarray, int, int]:
    """``a`` pooled over ``f x f`` blocks from its corner (padded at the high ends)."""
    nbx, nby = -(-a.shape[0] // f), -(-a.shape[1] // f)
    fill = np.inf if how == "min" else 0.0
    padded = np.full((nbx * f, nby * f), fill)
    padded[: a.shape[0], : a.shape[1]] = a
    blocks = padded.reshape(nbx, f, nby, f)
    return (blocks.min(axis=(1, 3)) if how == "min" else blocks.mean(axis=(1, 3))), nbx, nby


def _sample(free, occupied, distance, origin, block_m, centres, angles, px: int, px_m: float):
    """Nearest-block samples of the three layers on each candidate's turned pixel grid:
    ``uint8`` array ``(n, 3, px, px)``."""
    t = (np.arange(px) + 0.5 - px / 2) * px_m
    ahead, left = np.meshgrid(t, t, indexing="ij")  # [i, j]: i toward the goal, j to its left
    c, s = np.cos(angles)[:, None, None], np.sin(angles)[:, None, None]
    wx = centres[:, 0, None, None] + ahead * c - left * s
    wy = centres[:, 1, None, None] + ahead * s + left * c
    bx = np.floor((wx - origin[0]) / block_m).astype(np.int64)
    by = np.floor((wy - origin[1]) / block_m).astype(np.int64)
    inside = (bx >= 0) & (bx < free.shape[0]) & (by >= 0) & (by < free.shape[1])
    bx, by = np.clip(bx, 0, free.shape[0] - 1), np.clip(by, 0, free.shape[1] - 1)
    out = np.zeros((len(angles), 3, px, px), np.uint8)
    out[:, 0] = np.where(inside, np.rint(free[bx, by] * 255), 0)
    out[:, 1] = np.where(inside, np.rint(occupied[bx, by] * 255), 0)
    d = np.where(inside, distance[bx, by], np.inf)
    code = np.where(np.isfinite(d), 1 + np.minimum(np.rint(np.where(np.isfinite(d), d, 0) / DISTANCE_STEP_M), 254), 0)
    out[:, 2] = code
    return out


def encode_view(view: PlanningView, routes_m: np.ndarray, spec: InputSpec | None = None) -> SubgoalInputs:
    """Encode every candidate of ``view`` (see the module docstring).

    ``routes_m`` is the estimated route on from each candidate to the goal through space
    not seen occupied (:func:`~vlmnav.scoring.offline.estimated_routes`; ``inf`` where
    seen walls block every way).

    Examples
    --------
    A corridor along x, closed at its west end; the goal is straight ahead beyond its
    unseen east end, so straight on (P, at x = 13.95 m) is the one candidate.

    >>> from vlmnav.maps.grid import Grid2D
    >>> from vlmnav.candidates.view import build_planning_view
    >>> s = np.full((300, 60), UNKNOWN, np.uint8)
    >>> s[:150, 20:40] = FREE; s[:150, 19] = s[:150, 40] = OCCUPIED; s[0, 19:41] = OCCUPIED
    >>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 3.0), (28.0, 3.0))
    >>> [c.label for c in view.candidates]
    ['P']
    >>> x = encode_view(view, np.array([13.0]))
    >>> x.local.shape, x.wide.shape, x.scalars.shape
    ((1, 3, 48, 48), (1, 3, 24, 24), (1, 12))

    Along the first axis (toward the goal) the corridor is seen free up to x = 15 m:
    pixel 25 is 0.6 m ahead of P, pixel 26 1.0 m, on a 0.4 m block half seen. Across it
    (second axis, to the left of the goal) its walls, one 0.1 m cell in a 0.4 m block,
    fill a quarter of their blocks, 1.4 m to the right and 1.0 m to the left:

    >>> x.local[0, 0, 24:28, 24].tolist()
    [255, 255, 128, 0]
    >>> x.local[0, 1, 16, 19:28].tolist()
    [0, 64, 0, 0, 0, 0, 0, 64, 0]

    The robot stands 11.95 m behind (the third layer is a quarter-metre code of the
    distance from it: 12 m at P's pixel), nearly on the axis:

    >>> int(x.local[0, 2, 24, 24]), [round(float(v), 2) for v in x.scalars[0, 8:10]]
    (49, [-11.95, -0.09])
    """
    spec = spec or InputSpec()
    n = len(view.candidates)
    if n == 0:
        return SubgoalInputs(
            np.zeros((0, 3, spec.local_px, spec.local_px), np.uint8),
            np.zeros((0, 3, spec.wide_px, spec.wide_px), np.uint8),
            np.zeros((0, len(SCALAR_NAMES)), np.float32),
        )
    angles = goal_frame(view)
    centres = np.array([c.world for c in view.candidates], float)
    reach = spec.wide_span_m / 2 * math.sqrt(2) + spec.px_m * spec.wide_factor
    free, occupied, distance, origin, block_m = _block_grid(view, spec, reach)
    local = _sample(free, occupied, distance, origin, block_m, centres, angles, spec.local_px, spec.px_m)
    f = spec.wide_factor
    wfree, _, _ = _pool(free, f, "mean")
    wocc, _, _ = _pool(occupied, f, "mean")
    wdist, _, _ = _pool(distance, f, "min")
    wide = _sample(wfree, wocc, wdist, origin, block_m * f, centres, angles, spec.wide_px, spec.px_m * f)
    scalars = candidate_scalars(view, routes_m, angles)
    return SubgoalInputs(local, wide, scalars)


def candidate_scalars(view: PlanningView, routes_m: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """The :data:`SCALAR_NAMES` of every candidate, ``float32`` ``(n, 12)``."""
    rx, ry = view.robot_xy
    gx, gy = view.goal_xy
    robot_to_goal = math.hypot(gx - rx, gy - ry)
    rows = []
    for c, route, a in zip(view.candidates, np.asarray(routes_m, float), angles, strict=True):
        dx, dy = rx - c.world[0], ry - c.world[1]
        ca, sa = math.cos(a), math.sin(a)
        rows.append((
            c.geodesic_m,
            route if math.isfinite(route) else math.nan,
            math.hypot(gx - c.world[0], gy - c.world[1]),
            robot_to_goal,
            float(c.kind == "projection"),
            float(c.known_way_out),
            float(c.kind == "goal"),
            c.cluster_length_m,
            dx * ca + dy * sa,
            -dx * sa + dy * ca,
            float(len(view.candidates)),
            float(not math.isfinite(route)),
        ))
    return np.asarray(rows, np.float32).reshape(len(rows), len(SCALAR_NAMES))


def network_input(
    local: np.ndarray, wide: np.ndarray, scalars: np.ndarray, spec: InputSpec
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The network's float inputs from encoded ones (any leading batch shape).

    Crops: fractions in [0, 1]; the distance layer ``1 - d / distance_scale_m`` (at
    least 0) where the robot can go, 0 elsewhere. Scalars: distances over 20 m (the
    unknown route as 0 with ``route_blocked`` set), the rest as they are.

    >>> spec = InputSpec(local_px=2, wide_px=2)
    >>> local = np.zeros((1, 3, 2, 2), np.uint8); local[0, 2, 0, 0] = 1 + 20   # 5 m away
    >>> l, w, s = network_input(local, local, np.zeros((1, 12), np.float32), spec)
    >>> round(float(l[0, 2, 0, 0]), 6), float(l[0, 2, 1, 1])
    (0.8, 0.0)
    """
    def crops(a: np.ndarray) -> np.ndarray:
        out = np.empty(a.shape, np.float32)
        out[..., :2, :, :] = a[..., :2, :, :] * np.float32(1 / 255)
        code = a[..., 2, :, :].astype(np.float32)
        d = (code - 1) * DISTANCE_STEP_M
        out[..., 2, :, :] = np.where(code > 0, np.maximum(0.0, 1.0 - d / spec.distance_scale_m), 0.0)
        return out

    s = np.array(scalars, np.float32, copy=True)
    for name in ("geodesic_m", "route_m", "to_goal_m", "robot_to_goal_m", "frontier_length_m",
                 "robot_ahead_m", "robot_left_m"):
        i = SCALAR_NAMES.index(name)
        s[..., i] = np.clip(np.nan_to_num(s[..., i], nan=0.0) / 20.0, -10.0, 10.0)
    i = SCALAR_NAMES.index("candidates")
    s[..., i] = s[..., i] / 8.0
    return crops(local), crops(wide), s
