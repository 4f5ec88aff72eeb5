"""Time-parameterize a path under velocity, acceleration and jerk limits (with ``ruckig``).

The robot follows the polyline; its motion is parameterized by arc length ``s``
and timed by 1-DoF jerk-limited profiles from `ruckig <https://ruckig.com>`_.
The free version of ruckig has no intermediate waypoints, so the path is cut
into pieces at its *corners* and each piece gets one profile from its entry
speed to its exit speed:

1. corners: the polyline is simplified (Ramer-Douglas-Peucker, tolerance
   ``corner_deviation_m``) so that the staircase of a grid path counts as the
   straight line it approximates; the simplified vertices are the corners;
2. corner speed: the robot rounds a corner of turn angle ``theta`` with the
   largest arc that stays within ``corner_deviation_m`` of the vertex and fits
   in half of each adjacent side, and may take it at the speed whose centripetal
   acceleration is ``max_acceleration``: ``v = sqrt(a r)``. A U-turn (``theta = pi``)
   is a stop; corners whose speed is at least ``max_velocity`` are not corners;
3. feasibility: a forward and a backward pass lower corner speeds until every
   piece is long enough to change speed within the limits (rest acceleration at
   both ends), so that every profile moves forward only;
4. one ruckig profile per piece, from ``(0, v_in, 0)`` to ``(L, v_out, 0)``,
   sampled every ``dt`` seconds.

>>> timed = time_parameterize([(0.0, 0.0), (10.0, 0.0)], 1.0, 3.0, 4.0)
>>> round(timed.duration_s, 6), timed.length_m
(11.0, 10.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from vlmnav.errors import ConfigError, PoseError


@dataclass(frozen=True, eq=False)
class TimedPath:
    """A path with its timing: samples ``t`` (s), positions ``xy`` (m), ``speed`` (m/s) and
    arc length ``s`` (m) along the path, all of the same length."""

    t: np.ndarray
    xy: np.ndarray
    speed: np.ndarray
    s: np.ndarray
    duration_s: float
    length_m: float

    def position_at(self, time_s: float) -> tuple[float, float]:
        """Position at time ``time_s`` (clamped to ``[0, duration_s]``), linear between samples."""
        t = min(max(float(time_s), 0.0), self.duration_s)
        return (float(np.interp(t, self.t, self.xy[:, 0])), float(np.interp(t, self.t, self.xy[:, 1])))

    def to_dict(self) -> dict:
        """JSON-ready samples."""
        return {
            "duration_s": self.duration_s,
            "length_m": self.length_m,
            "t": self.t.tolist(),
            "xy": self.xy.tolist(),
            "speed": self.speed.tolist(),
        }


def time_parameterize(
    path_xy,
    max_velocity: float,
    max_acceleration: float,
    max_jerk: float,
    *,
    corner_deviation_m: float = 0.1,
    dt: float = 0.05,
    stops=(),
) -> TimedPath:
    """Time a polyline from rest to rest under the limits (see the module docstring).

    Parameters
    ----------
    path_xy : array_like, shape (N, 2)
        Vertices in metres. Repeated vertices are dropped.
    max_velocity, max_acceleration, max_jerk : float
        Limits along the path (m/s, m/s^2, m/s^3).
    corner_deviation_m : float
        How far the robot may cut a corner; sets corner speeds.
    dt : float
        Sampling period of the result, seconds; the end of every piece is a sample too.
    stops : sequence of int
        Indices of vertices of ``path_xy`` where the robot comes to rest (where it stood
        waiting, say), besides the two ends: the path is timed from rest to rest between them.

    Returns
    -------
    TimedPath

    Examples
    --------
    A U-turn is a stop: 5 m out and 5 m back take twice a 5 m trip, each 0.5 m
    to reach 1 m/s in 1 s, 4 m cruising and 0.5 m to stop: 2 x 6 s.

    >>> timed = time_parameterize([(0, 0), (5, 0), (0, 0)], 1.0, 3.0, 4.0)
    >>> round(timed.duration_s, 6), round(float(timed.speed.min()), 6)
    (12.0, 0.0)

    A stop on a straight line costs as much: 10 m in one go take 11 s, with a stop
    half way 12 s.

    >>> line = [(0, 0), (5, 0), (10, 0)]
    >>> [round(time_parameterize(line, 1.0, 3.0, 4.0, stops=s).duration_s, 6) for s in ((), (1,))]
    [11.0, 12.0]
    """
    stops = [] if stops is None else list(stops)
    path = _clean_path(path_xy, drop_repeats=False) if stops else None
    cuts = _stop_indices(stops, path) if stops else []
    if cuts:
        bounds = [0, *cuts, len(path) - 1]
        pieces = [
            time_parameterize(path[a : b + 1], max_velocity, max_acceleration, max_jerk,
                              corner_deviation_m=corner_deviation_m, dt=dt)
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        ]
        return _joined(pieces)
    v_max, a_max, j_max = (_limit(v, n) for v, n in ((max_velocity, "max_velocity"),
                           (max_acceleration, "max_acceleration"), (max_jerk, "max_jerk")))
    corner_deviation_m = _limit(corner_deviation_m, "corner_deviation_m")
    dt = _limit(dt, "dt")
    xy = _clean_path(path_xy)
    if len(xy) < 2:
        return TimedPath(np.zeros(1), xy[:1].copy(), np.zeros(1), np.zeros(1), 0.0, 0.0)
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s_vertex = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(s_vertex[-1])

    corners = _simplify(xy, corner_deviation_m)  # indices into xy, first and last included
    cap = _corner_speeds(xy[corners], corner_deviation_m, a_max)
    slow = np.flatnonzero(cap < v_max * (1 - 1e-9))
    knots = np.concatenate([[0], corners[1:-1][slow], [len(xy) - 1]])
    s_knot = s_vertex[knots]
    v_knot = np.concatenate([[0.0], cap[slow], [0.0]])
    v_knot = _feasible_speeds(np.diff(s_knot), v_knot, a_max, j_max)

    times, speeds, arcs = [np.zeros(1)], [np.zeros(1)], [np.zeros(1)]
    t0 = 0.0
    for i in range(len(knots) - 1):
        t_piece, s_piece, v_piece, duration = _piece(
            s_knot[i + 1] - s_knot[i], v_knot[i], v_knot[i + 1], v_max, a_max, j_max, dt
        )
        times.append(t0 + t_piece)
        arcs.append(s_knot[i] + s_piece)
        speeds.append(v_piece)
        t0 += duration
    t = np.concatenate(times)
    s = np.minimum(np.maximum.accumulate(np.concatenate(arcs)), length)
    positions = np.stack([np.interp(s, s_vertex, xy[:, 0]), np.interp(s, s_vertex, xy[:, 1])], axis=1)
    return TimedPath(t, positions, np.maximum(np.concatenate(speeds), 0.0), s, float(t0), length)


def _stop_indices(stops, path_xy) -> list[int]:
    """The interior vertices of ``stops``, sorted and checked (the ends are stops anyway)."""
    n = len(path_xy)
    out = set()
    for i in stops:
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or not 0 <= i < n:
            raise PoseError(f"a stop must be the index of one of the path's {n} vertices, got {i!r}")
        if 0 < i < n - 1:
            out.add(int(i))
    return sorted(out)


def _joined(pieces: list[TimedPath]) -> TimedPath:
    """Timed pieces, each from rest to rest, one after the other."""
    t, xy, speed, s = [pieces[0].t], [pieces[0].xy], [pieces[0].speed], [pieces[0].s]
    t0, s0 = pieces[0].duration_s, pieces[0].length_m
    for p in pieces[1:]:
        # a piece's first sample is the last one's end
        t.append(t0 + p.t[1:])
        xy.append(p.xy[1:])
        speed.append(p.speed[1:])
        s.append(s0 + p.s[1:])
        t0, s0 = t0 + p.duration_s, s0 + p.length_m
    return TimedPath(np.concatenate(t), np.concatenate(xy), np.concatenate(speed), np.concatenate(s), t0, s0)


def _limit(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be positive and finite, got {value!r}")
    return v


def _clean_path(path_xy, drop_repeats: bool = True) -> np.ndarray:
    try:
        xy = np.asarray(path_xy, float)
    except (TypeError, ValueError):
        raise PoseError("a path must be an (N, 2) array of numbers") from None
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) == 0:
        raise PoseError(f"a path must be an (N, 2) array with N >= 1, got shape {xy.shape}")
    if not np.isfinite(xy).all():
        raise PoseError("a path must hold finite coordinates")
    if not drop_repeats:
        return xy
    keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-9])
    return xy[keep]


def _simplify(xy: np.ndarray, tolerance: float) -> np.ndarray:
    """Ramer-Douglas-Peucker: indices of the vertices kept, first and last included.

    A vertex where the path turns back (by more than 90 degrees) is always kept: the
    path may double back along the chord, which then passes through the vertex, and
    the robot must still slow down there (a U-turn is a stop).

    >>> _simplify(np.array([[0, 0], [3, 0], [1, 0], [5, 0.0]]), 0.1).tolist()
    [0, 1, 2, 3]
    """
    keep = np.zeros(len(xy), bool)
    keep[[0, -1]] = True
    d_in, d_out = np.diff(xy, axis=0)[:-1], np.diff(xy, axis=0)[1:]
    keep[1:-1] = np.einsum("ij,ij->i", d_in, d_out) < 0
    kept = np.flatnonzero(keep)
    stack = list(zip(kept[:-1].tolist(), kept[1:].tolist(), strict=True))
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, ab = xy[i], xy[j] - xy[i]
        p = xy[i + 1 : j] - a
        # Distance to the chord as a segment (a closed loop's chord is a point).
        along = np.clip(p @ ab / max(float(ab @ ab), 1e-300), 0.0, 1.0)
        q = p - along[:, None] * ab
        d = np.einsum("ij,ij->i", q, q)
        k = int(np.argmax(d))
        if d[k] > tolerance * tolerance:
            keep[i + 1 + k] = True
            stack += [(i, i + 1 + k), (i + 1 + k, j)]
    return np.flatnonzero(keep)


def _corner_speeds(corner_xy: np.ndarray, deviation: float, a_max: float) -> np.ndarray:
    """Highest speed at each interior corner of a polyline (one value per interior vertex)."""
    if len(corner_xy) < 3:
        return np.zeros(0)
    d_in = corner_xy[1:-1] - corner_xy[:-2]
    d_out = corner_xy[2:] - corner_xy[1:-1]
    len_in, len_out = np.hypot(*d_in.T), np.hypot(*d_out.T)
    cos_turn = np.einsum("ij,ij->i", d_in, d_out) / (len_in * len_out)
    turn = np.arccos(np.clip(cos_turn, -1.0, 1.0))
    half = turn / 2
    with np.errstate(divide="ignore"):
        # An arc of radius r tangent to both sides passes r (1 / cos(theta/2) - 1) from the vertex
        # and touches the sides r tan(theta/2) from it.
        r_deviation = deviation / (1 / np.cos(half) - 1)
        r_sides = 0.5 * np.minimum(len_in, len_out) / np.tan(half)
    radius = np.where(turn < 1e-9, np.inf, np.minimum(r_deviation, r_sides))
    radius = np.where(np.pi - turn < 1e-6, 0.0, radius)
    return np.sqrt(a_max * radius)


def _speed_change_distance(v0: float, v1: float, a_max: float, j_max: float) -> float:
    """Shortest distance to change speed from ``v0`` to ``v1`` with zero acceleration at both ends.

    The fastest change is symmetric in time, so its mean speed is ``(v0 + v1) / 2``; it lasts
    ``2 sqrt(dv / j)`` when the acceleration never reaches ``a_max`` (``dv < a^2 / j``), else
    ``dv / a + a / j``.
    """
    dv = abs(v1 - v0)
    duration = 2 * math.sqrt(dv / j_max) if dv < a_max**2 / j_max else dv / a_max + a_max / j_max
    return 0.5 * (v0 + v1) * duration


def _feasible_speeds(lengths: np.ndarray, v: np.ndarray, a_max: float, j_max: float) -> np.ndarray:
    """Lower knot speeds until each piece can go from its entry to its exit speed."""
    v = [float(x) for x in v]

    def reachable(v_from: float, length: float, v_cap: float) -> float:
        # Highest speed reachable from v_from within `length` (bisection: distance grows with v).
        budget = 0.999 * length
        if _speed_change_distance(v_from, v_cap, a_max, j_max) <= budget:
            return v_cap
        lo, hi = v_from, v_cap
        while hi - lo > 1e-9 * (1 + hi):
            mid = 0.5 * (lo + hi)
            if _speed_change_distance(v_from, mid, a_max, j_max) <= budget:
                lo = mid
            else:
                hi = mid
        return lo

    for i in range(1, len(v)):  # forward: can we speed up to it?
        if v[i] > v[i - 1]:
            v[i] = reachable(v[i - 1], float(lengths[i - 1]), v[i])
    for i in range(len(v) - 2, -1, -1):  # backward: can we slow down from it?
        if v[i] > v[i + 1]:
            v[i] = reachable(v[i + 1], float(lengths[i]), v[i])
    return np.array(v)


def _piece(length, v_in, v_out, v_max, a_max, j_max, dt):
    """Sample one ruckig profile over a piece: times, arc lengths, speeds (first sample left out)."""
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [v_in], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [length], [v_out], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_max], [a_max], [j_max]
    inp.min_velocity = [0.0]
    trajectory = Trajectory(1)
    result = Ruckig(1).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise ConfigError(
            f"ruckig cannot time a {length:.3f} m piece from {v_in:.3f} to {v_out:.3f} m/s "
            f"under v {v_max}, a {a_max}, j {j_max}: {result}"
        )
    duration = float(trajectory.duration)
    n = max(1, math.ceil(duration / dt - 1e-9))
    t = duration * np.arange(1, n + 1) / n
    s = np.empty(n)
    v = np.empty(n)
    for k, tk in enumerate(t):
        p, vel, _ = trajectory.at_time(float(tk))
        s[k], v[k] = p[0], vel[0]
    return t, s, v, duration
