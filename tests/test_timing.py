"""Time parameterization under velocity, acceleration and jerk limits (ruckig)."""

import math

import numpy as np
import pytest

from vlmnav.errors import ConfigError, PoseError
from vlmnav.sim.timing import time_parameterize

V, A, J = 1.0, 3.0, 4.0  # the paper's limits


def _speed_change(dv, a=A, j=J):
    """Time of a jerk-limited speed change by dv from and to zero acceleration."""
    return 2 * math.sqrt(dv / j) if dv < a * a / j else dv / a + a / j


def test_straight_10_m_takes_11_s():
    # 0 -> 1 m/s: dv = 1 < a^2 / j = 2.25, so the acceleration peaks below 3 m/s^2 and
    # the change takes 2 sqrt(dv / j) = 1 s at a mean speed of 0.5 m/s: 0.5 m. Same to
    # stop. Cruise 9 m at 1 m/s: 9 s. Total 11 s.
    timed = time_parameterize([(0.0, 0.0), (10.0, 0.0)], V, A, J)
    assert timed.duration_s == pytest.approx(11.0, abs=1e-6)
    assert timed.length_m == pytest.approx(10.0)
    assert timed.speed.max() == pytest.approx(1.0, abs=1e-9)
    assert timed.t[0] == 0 and timed.t[-1] == pytest.approx(timed.duration_s)
    assert tuple(timed.xy[0]) == (0.0, 0.0) and timed.xy[-1] == pytest.approx([10.0, 0.0])
    assert timed.position_at(5.5) == pytest.approx((5.0, 0.0))  # halfway by symmetry


def test_short_path_never_reaches_full_speed():
    # 0.5 m: the fastest rest-to-rest motion is four jerk phases of tau (+j, -j, -j, +j),
    # covering 2 j tau^3, so tau = (L / 2j)^(1/3) = (1/16)^(1/3) and T = 4 tau = 1.587 s,
    # peak speed j tau^2 = 0.63 m/s, peak acceleration j tau = 1.59 m/s^2 (both within limits).
    timed = time_parameterize([(0.0, 0.0), (0.0, 0.5)], V, A, J)
    tau = (0.5 / (2 * J)) ** (1 / 3)
    assert timed.duration_s == pytest.approx(4 * tau, abs=1e-6)
    assert timed.speed.max() == pytest.approx(J * tau * tau, abs=0.01)


def test_acceleration_limited_profile():
    # v 2, a 1, j 4: dv = 2 >= a^2 / j = 0.25, so speeding up takes dv/a + a/j = 2.25 s
    # over 2.25 m (mean speed 1 m/s); the same to stop; 20 - 4.5 = 15.5 m at 2 m/s = 7.75 s.
    timed = time_parameterize([(0.0, 0.0), (12.0, 16.0)], 2.0, 1.0, 4.0)
    assert timed.duration_s == pytest.approx(2 * 2.25 + 7.75, abs=1e-6)


def test_u_turn_is_a_stop():
    # 5 m out and back: two rest-to-rest trips of 0.5 + 4 + 0.5 m, 1 + 4 + 1 s each.
    timed = time_parameterize([(0.0, 0.0), (5.0, 0.0), (0.0, 0.0)], V, A, J)
    assert timed.duration_s == pytest.approx(12.0, abs=1e-6)
    turn = np.argmin(np.abs(timed.s - 5.0))
    assert timed.speed[turn] == pytest.approx(0.0, abs=1e-9)


def test_right_angle_corner_is_taken_at_the_arc_speed():
    # A 90 degree corner between 5 m sides, 0.1 m corner deviation: the arc radius is
    # 0.1 / (1/cos 45 - 1) = 0.2414 m (the sides allow 2.5 m), so v = sqrt(3 * 0.2414)
    # = 0.851 m/s. Each side: 1 s to reach 1 m/s (0.5 m), then slow to 0.851 m/s in
    # 2 sqrt(0.149 / 4) s over (1 + 0.851) / 2 times that, cruising the rest at 1 m/s.
    timed = time_parameterize([(0.0, 0.0), (5.0, 0.0), (5.0, 5.0)], V, A, J, corner_deviation_m=0.1)
    v_c = math.sqrt(A * 0.1 / (1 / math.cos(math.pi / 4) - 1))
    t_slow = _speed_change(1 - v_c)
    d_slow = (1 + v_c) / 2 * t_slow
    side = 1.0 + (5.0 - 0.5 - d_slow) / 1.0 + t_slow
    assert timed.duration_s == pytest.approx(2 * side, abs=1e-6)
    corner = np.argmin(np.abs(timed.s - 5.0))
    assert timed.speed[corner] == pytest.approx(v_c, abs=1e-6)


def test_grid_staircase_is_driven_like_the_straight_line_it_approximates():
    # 45-degree zigzags of one cell (a grid path at 26.6 degrees) are within 0.1 m of a
    # straight line: no slow-down, so the time is length / v + 1 s (start and stop).
    pts = [(0.0, 0.0)]
    for _ in range(100):
        x, y = pts[-1]
        pts += [(x + 0.1, y), (x + 0.2, y + 0.1)]
    timed = time_parameterize(pts, V, A, J)
    assert timed.duration_s == pytest.approx(timed.length_m / V + 1.0, abs=1e-6)


def test_limits_hold_along_random_paths():
    rng = np.random.default_rng(0)
    for _ in range(20):
        path = np.cumsum(rng.normal(size=(30, 2)), axis=0)
        timed = time_parameterize(path, V, A, J, dt=0.02)
        assert (np.diff(timed.t) > 0).all()
        assert (np.diff(timed.s) >= -1e-9).all()  # never backwards along the path
        assert timed.speed.max() <= V + 1e-9 and timed.speed.min() >= 0
        accel = np.diff(timed.speed) / np.diff(timed.t)
        assert np.abs(accel).max() <= A + 1e-6
        assert timed.s[-1] == pytest.approx(timed.length_m)
        assert timed.xy[-1] == pytest.approx(path[-1])


def test_degenerate_and_bad_input():
    still = time_parameterize([(1.0, 2.0), (1.0, 2.0)], V, A, J)
    assert still.duration_s == 0.0 and still.length_m == 0.0 and still.xy.tolist() == [[1.0, 2.0]]
    with pytest.raises(PoseError, match="finite"):
        time_parameterize([(0.0, 0.0), (math.nan, 1.0)], V, A, J)
    with pytest.raises(PoseError, match=r"\(N, 2\)"):
        time_parameterize([0.0, 1.0, 2.0], V, A, J)
    with pytest.raises(ConfigError, match="max_jerk"):
        time_parameterize([(0.0, 0.0), (1.0, 0.0)], V, A, 0.0)
    assert time_parameterize([(0.0, 0.0), (1.0, 0.0)], V, A, J).to_dict()["length_m"] == 1.0
    for bad in (3, -1, 1.0, True):
        with pytest.raises(PoseError, match="stop must be the index"):
            time_parameterize([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], V, A, J, stops=[bad])


def test_stops_are_rests_between_pieces_timed_on_their_own():
    # 4 m, a stop, 6 m (the stop given twice, on a repeated vertex; the ends count anyway):
    # two runs from rest to rest, 5 s and 7 s, one after the other
    path = [(0.0, 0.0), (4.0, 0.0), (4.0, 0.0), (10.0, 0.0)]
    timed = time_parameterize(path, V, A, J, stops=[0, 1, 2, 3])
    assert timed.duration_s == pytest.approx(12.0)
    assert timed.length_m == pytest.approx(10.0) and timed.s[-1] == pytest.approx(10.0)
    assert np.all(np.diff(timed.t) > 0) and np.all(np.diff(timed.s) >= 0)
    at_stop = np.flatnonzero(np.isclose(timed.t, 5.0))
    assert at_stop.size == 1 and timed.speed[at_stop[0]] == 0.0 and timed.xy[at_stop[0]] == pytest.approx((4.0, 0.0))
    assert time_parameterize(path, V, A, J).duration_s == pytest.approx(11.0)


@pytest.mark.parametrize(
    "path, expected_s",
    [
        # each rest-to-rest piece of L >= 1 m takes L + 1 s (0 -> 1 m/s in 1 s over 0.5 m:
        # dv = 1 < a^2 / j = 2.25); a path that doubles back stops where it turns
        ([(0, 0), (3, 0), (1, 0), (5, 0)], 4.0 + 3.0 + 5.0),
        ([(0, 0), (2, 0), (0, 0), (2, 0)], 3.0 * 3.0),
    ],
)
def test_a_path_that_doubles_back_stops_at_each_turn(path, expected_s):
    timed = time_parameterize(path, 1.0, 3.0, 4.0)
    assert timed.duration_s == pytest.approx(expected_s, abs=0.02)


def test_a_path_that_nearly_doubles_back_slows_nearly_to_a_stop():
    # the same out 3, back 2, on 4 with the turning point 2 cm aside: turns of 179.4 degrees,
    # taken at a crawl, not at full speed (10 s, as if the path ran straight on)
    timed = time_parameterize([(0, 0), (3, 0), (1, 0.02), (5, 0)], 1.0, 3.0, 4.0)
    assert 11.5 < timed.duration_s <= 12.0
