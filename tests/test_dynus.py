"""The DYNUS-like local planner on hand-made maps (0.1 m cells unless said otherwise)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st
from scipy import ndimage
from scipy.spatial import cKDTree

from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.perception.geodesic import polyline_length
from vlmnav.perception.projection import passable_cells
from vlmnav.settings import Settings
from vlmnav.sim.dynus import (
    coarse_factor,
    downsample,
    known_free_prefix,
    local_region,
    plan_local,
    project_subgoal,
)

S = Settings()


def sample_cells(grid, xy, step=0.002):
    """Every fine cell a polyline passes through, by sampling it every 2 mm (independent of
    the exact traversal under test)."""
    cells = []
    for p0, p1 in zip(xy[:-1], xy[1:], strict=True):
        n = max(int(math.hypot(*(p1 - p0)) / step), 1)
        t = np.linspace(0, 1, n + 1)[:, None]
        pts = p0 + t * (p1 - p0)
        cells.append(np.floor((pts - np.asarray(grid.origin)) / grid.resolution).astype(int))
    return np.concatenate(cells) if cells else np.zeros((0, 2), int)


def densify(xy, step=0.005):
    """Points every ``step`` metres along a polyline."""
    xy = np.asarray(xy, float)
    if len(xy) < 2:
        return xy
    return np.concatenate(
        [np.linspace(a, b, max(int(math.hypot(*(b - a)) / step), 2)) for a, b in zip(xy[:-1], xy[1:], strict=True)]
    )


def centre_clearance(grid, xy):
    """Smallest distance (m) from points to the centre of an occupied cell (the rule by
    which the optimum's map admits a cell centre: more than the robot's radius)."""
    occ = np.argwhere(grid.states == OCCUPIED)
    centres = np.asarray(grid.origin) + (occ + 0.5) * grid.resolution
    return float(cKDTree(centres).query(np.asarray(xy, float).reshape(-1, 2))[0].min())


def assert_keeps_the_optimum_clearance(grid, xy, skip_first_cell=False):
    """Every cell a polyline passes (but the first, the robot's own, if asked) is one the
    optimum's map admits, and no point of it is nearer a wall-cell centre than the robot's
    radius less half a cell's diagonal."""
    ok = passable_cells(grid, S.robot.radius_m)
    cells = sample_cells(grid, xy)
    if skip_first_cell:
        cells = cells[np.any(cells != cells[0], axis=1)]
    assert np.all(ok[cells[:, 0], cells[:, 1]])
    pts = densify(xy)
    if skip_first_cell:
        pts = away_from(pts, xy[0], grid.resolution)
    if len(pts):
        assert centre_clearance(grid, pts) >= S.robot.radius_m - grid.resolution * math.sqrt(2) / 2 - 1e-9


def away_from(xy, point, half_m):
    """The points of ``xy`` outside the square of half-size ``half_m`` around ``point``."""
    xy = np.asarray(xy, float)
    return xy[np.max(np.abs(xy - np.asarray(point, float)), axis=1) > half_m]


def test_projection_is_eight_metres_toward_the_target_or_the_target():
    # (0,0) -> (16, 12): distance 20 m, unit (0.8, 0.6), 8 m along it is (6.4, 4.8)
    assert project_subgoal((0, 0), (16, 12), 8.0) == pytest.approx((6.4, 4.8))
    # exactly 8 m away: the target itself
    assert project_subgoal((1, 1), (9, 1), 8.0) == (9.0, 1.0)


def test_local_region_follows_dynus_extent_rule():
    # A (0,0), subgoal (8,0), last path up to y = 10, |v| = 1, margin 3:
    # x: extent 8 + 2 * 4 = 16 > 15; y: extent 10 + 8 = 18. Centred on the box (4, 5).
    pts = np.array([[0, 0], [8, 0], [2, 10]], float)
    assert local_region(pts, 1.0, 3.0, 15.0) == pytest.approx((-4.0, 12.0, -4.0, 14.0))
    # a short hop at rest: both axes at the 15 m minimum
    x0, x1, y0, y1 = local_region(np.array([[0, 0], [1, 1]], float), 0.0, 3.0, 15.0)
    assert (x1 - x0, y1 - y0) == pytest.approx((15.0, 15.0))


def test_downsample_any_occupied_all_free_and_map_edge_is_wall():
    s = np.full((5, 4), FREE, np.uint8)
    s[1, 1] = OCCUPIED  # block (0, 0) occupied
    s[2, 3] = UNKNOWN  # block (1, 1) neither occupied nor known free
    c = downsample(Grid2D(s, 0.1), 2)
    # 5 x 4 fine cells -> 3 x 2 blocks; the last row of blocks is half outside the map
    assert c.occupied.tolist() == [[True, False], [False, False], [True, True]]
    assert c.known_free.tolist() == [[False, True], [True, False], [False, False]]
    assert c.resolution == pytest.approx(0.2)


def test_coarse_factor_targets_the_local_resolution():
    assert [coarse_factor(r, 0.2) for r in (0.1, 0.05, 0.03, 0.2, 0.5)] == [2, 4, 7, 1, 1]


def test_known_free_prefix_cuts_at_a_touched_corner():
    s = np.full((4, 4), FREE, np.uint8)
    s[2, 1] = UNKNOWN  # square x in [2, 3], y in [1, 2]
    g = Grid2D(s, 1.0)
    # the diagonal from (0.5, 0.5) to (3.5, 3.5) only touches the corner (2, 2) of that cell:
    # cut just before the corner point
    prefix, cut = known_free_prefix(g, np.array([[0.5, 0.5], [3.5, 3.5]]))
    assert cut and prefix[-1] == pytest.approx([2.0, 2.0], abs=1e-5)
    assert np.all(prefix[-1] < 2.0)
    # a segment that stays clear of it runs to its end
    prefix, cut = known_free_prefix(g, np.array([[0.5, 0.5], [0.5, 3.5], [3.5, 3.5]]))
    assert not cut and len(prefix) == 3


def test_known_free_prefix_stops_at_the_map_edge_and_off_map_start():
    g = Grid2D(np.full((3, 3), FREE, np.uint8), 1.0)
    prefix, cut = known_free_prefix(g, np.array([[0.5, 0.5], [5.5, 0.5]]))
    assert cut and prefix[-1, 0] == pytest.approx(3.0, abs=1e-5)
    prefix, cut = known_free_prefix(g, np.array([[-1.0, 0.5], [2.5, 0.5]]))
    assert cut and len(prefix) == 1


def _room_with_door(door_m, resolution=0.1):
    """10 x 6 m, a wall at x = 5 m with a door of ``door_m`` centred at y = 3 m."""
    n = round(1 / resolution)
    s = np.full((10 * n, 6 * n), FREE, np.uint8)
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    s[5 * n, :] = OCCUPIED
    half = round(door_m / 2 / resolution)
    s[5 * n, 3 * n - half : 3 * n + half] = FREE
    return Grid2D(s, resolution)


@pytest.mark.parametrize("resolution", [0.1, 0.05])
def test_a_09_m_door_stays_open_and_the_path_keeps_clearance(resolution):
    g = _room_with_door(0.9, resolution)
    plan = plan_local(g, (2.0, 1.5), (8.0, 1.5), S)
    assert plan.ok and plan.reached_target
    # the path must pass the door (0.8 m at 0.1 m cells, round(4.5) = 4 cells a side;
    # 0.9 m at 0.05 m): y within it where it crosses the wall x = 5.0..5.05 / 5.1
    pts = densify(plan.executed_xy)
    at_door = pts[np.abs(pts[:, 0] - (5.0 + resolution / 2)) <= resolution / 2]
    assert len(at_door) and np.all(np.abs(at_door[:, 1] - 3.0) < 0.4)
    # clearance, by the optimum's rule: every cell the path passes has its centre more than
    # the robot's radius from every wall-cell centre, and between centres the path comes at
    # most half a cell's diagonal nearer
    assert_keeps_the_optimum_clearance(g, plan.executed_xy)
    # the robot's centre crosses the wall's centre line x_w at least the radius above the
    # door's lower wall cell: no way is shorter than the two straight legs through that
    # point, and the taut path through 0.1 / 0.05 m cells is within 2 % of it
    x_w = 5.0 + resolution / 2
    y_min = 3.0 - round(0.45 / resolution) * resolution - resolution / 2 + S.robot.radius_m
    bound = math.hypot(x_w - 2.0, y_min - 1.5) + math.hypot(8.0 - x_w, y_min - 1.5)
    assert bound <= plan.length_m < 1.02 * bound


def test_a_05_m_gap_is_closed_and_the_failure_says_why():
    g = _room_with_door(0.5)
    plan = plan_local(g, (2.0, 1.5), (8.0, 1.5), S)
    assert not plan.ok and plan.whole_map
    assert "walled off" in plan.failure
    assert len(plan.executed_xy) == 1


def test_unknown_is_free_for_the_search_but_not_for_execution():
    # A corridor known up to x = 10 m and unknown beyond; target 12 m ahead.
    s = np.full((300, 30), OCCUPIED, np.uint8)
    s[:100, 5:25] = FREE
    s[100:290, 5:25] = UNKNOWN
    g = Grid2D(s, 0.1)
    plan = plan_local(g, (4.0, 1.5), (20.0, 1.5), S)
    # the subgoal is 8 m ahead, in unknown space; the path reaches it through unknown cells
    assert plan.subgoal_xy == pytest.approx((12.0, 1.5))
    assert plan.path_xy[-1, 0] == pytest.approx(12.05)  # the centre of the subgoal's 0.1 m cell
    # ... and the executed part ends a hair before the first unknown cell (x = 10 m)
    assert plan.executed_xy[-1, 0] == pytest.approx(10.0, abs=1e-5)
    assert plan.executed_xy[-1, 0] < 10.0
    assert not plan.reached_target


def test_subgoal_projected_into_a_wall_is_not_planned_through():
    # A 0.1 m wall at x = 9.0 m with a 1 m gap at y = 4.5-5.5 m. From (1, 1) toward (20, 1)
    # the 8 m subgoal (9.0, 1.0) lies in the wall: no path to it, so the search runs on the
    # whole map toward the target itself, round through the gap.
    s = np.full((220, 60), FREE, np.uint8)
    s[:, 0] = s[:, -1] = OCCUPIED
    s[90, :] = OCCUPIED
    s[90, 45:55] = FREE
    g = Grid2D(s, 0.1)
    plan = plan_local(g, (1.0, 1.0), (20.0, 1.0), S)
    assert plan.ok and plan.whole_map and plan.subgoal_xy == (20.0, 1.0)
    pts = densify(plan.path_xy)
    crossing = pts[np.abs(pts[:, 0] - 9.05) < 0.05]
    assert len(crossing) and np.all((4.5 < crossing[:, 1]) & (crossing[:, 1] < 5.5))  # in the gap
    cells = sample_cells(g, plan.executed_xy)
    assert np.all(g.states[cells[:, 0], cells[:, 1]] == FREE)
    assert_keeps_the_optimum_clearance(g, plan.executed_xy)


def test_target_inside_a_wall_is_a_failure_with_a_reason():
    s = np.full((120, 40), FREE, np.uint8)
    s[60:65, :] = OCCUPIED
    plan = plan_local(Grid2D(s, 0.1), (1.0, 2.0), (6.2, 2.0), S)
    assert not plan.ok and "walled off" in plan.failure


def test_speed_enlarges_the_local_map():
    # A wall 9 m wide at x = 7; its ends at y = 1.5 and y = 10.5 (robot at y = 6). At rest the
    # local map spans y in [6 -/+ 7.5] = [-1.5, 13.5]: both ends inside. A 3 m/s robot's local
    # map is bigger; both plans go around, with the same length.
    s = np.full((150, 120), FREE, np.uint8)
    s[70, 15:105] = OCCUPIED
    g = Grid2D(s, 0.1)
    slow = plan_local(g, (2.0, 6.0), (12.0, 6.0), S, speed=0.0)
    fast = plan_local(g, (2.0, 6.0), (12.0, 6.0), S, speed=3.0)
    assert slow.ok and fast.ok and not slow.whole_map
    assert slow.length_m == pytest.approx(fast.length_m)


@hsettings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    unknown_frac=st.floats(0.0, 0.4),
)
def test_executed_path_touches_only_known_free_cells(seed, unknown_frac):
    """Random blob worlds: whatever the search does, the executed part runs through FREE
    cells only and, out of the robot's own cell, keeps the whole robot off every wall."""
    rng = np.random.default_rng(seed)
    n = 120
    occ = ndimage.binary_dilation(rng.random((n, n)) < 0.004, iterations=3)
    unknown = ndimage.binary_dilation(rng.random((n, n)) < unknown_frac * 0.01, iterations=4)
    s = np.where(occ, OCCUPIED, np.where(unknown, UNKNOWN, FREE)).astype(np.uint8)
    s[:8, :8] = FREE  # the robot's corner
    s[100:120, 105:120] = FREE  # the target's surroundings: the forced-free box holds no wall
    g = Grid2D(s, 0.1)
    plan = plan_local(g, (0.4, 0.4), (11.0, 11.5), S)
    cells = sample_cells(g, plan.executed_xy)
    assert np.all(g.states[cells[:, 0], cells[:, 1]] == FREE)
    # (a robot walled in by its own inflation backs out closer to a wall: tested below)
    if occ.any() and len(plan.executed_xy) > 1 and not plan.backed_out:
        assert_keeps_the_optimum_clearance(g, plan.executed_xy, skip_first_cell=True)
    assert plan.length_m == pytest.approx(polyline_length(plan.executed_xy))


def test_a_robot_walled_in_by_its_own_inflation_backs_out():
    """A 0.5 m niche (walls at x = 2.0-2.1 and 2.6-2.7 m, closed at y = 5.0 m), with the
    robot 0.3 m from either wall's cell centres: no cell around it is farther than the
    robot's radius from both, so the plain search finds no way out; the recovery search
    opens the obstacle-free cells within that radius of the robot, and the robot drives
    out through the niche's mouth (y = 4.0 m) on known free cells only."""
    s = np.full((60, 60), FREE, np.uint8)
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    s[20, 40:51] = OCCUPIED
    s[26, 40:51] = OCCUPIED
    s[20:27, 50] = OCCUPIED
    g = Grid2D(s, 0.1)
    robot = (2.35, 4.3)
    plan = plan_local(g, robot, (1.0, 1.0), S)
    assert plan.ok and plan.whole_map and plan.backed_out
    assert plan.executed_xy[-1][1] < robot[1]
    cells = sample_cells(g, plan.executed_xy)
    assert np.all(g.states[cells[:, 0], cells[:, 1]] == FREE)
    # deeper in the niche (0.6 m from its mouth) the recovery is not enough: a failure
    # that says why, not a path through the inflation of the whole niche
    deep = plan_local(g, (2.35, 4.5), (1.0, 1.0), S)
    assert not deep.ok and "walled off" in deep.failure


def test_a_robot_beside_unknown_cells_on_its_way_looks_around():
    """A 6 x 6 m room seen but for a 1.9 x 4 m patch (x 2.1-4.0, y 1.0-5.0 m) between the
    robot and the target: driving east, the robot stops a hair before the patch, and the
    way on enters it at once. It then drives 1 m (look_around_m) through known free space
    along the patch (1 m there, about 3.8 m on through the patch: cheaper than 1 m back
    west and 4.4 m on, or some 6 m round the patch), where a sensor blind near the robot
    sees the patch from farther off."""
    s = np.full((60, 60), FREE, np.uint8)
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    s[21:40, 10:50] = UNKNOWN
    g = Grid2D(s, 0.1)
    target = (5.5, 3.05)
    first = plan_local(g, (1.0, 3.05), target, S)
    robot = tuple(first.executed_xy[-1])
    assert robot[0] == pytest.approx(2.1, abs=1e-5) and not first.looked_around
    plan = plan_local(g, robot, target, S)
    assert plan.ok and plan.looked_around and not plan.reached_target
    end = plan.executed_xy[-1]
    assert 0.9 < plan.length_m < 1.2
    assert end[0] > 1.7 and abs(end[1] - 3.05) > 0.7
    cells = sample_cells(g, plan.executed_xy)
    assert np.all(g.states[cells[:, 0], cells[:, 1]] == FREE)
    assert_keeps_the_optimum_clearance(g, plan.executed_xy)
    # the searched way on is still the optimistic one, through the patch
    assert plan.path_xy[-1][0] > 5.0
    # without it, the robot stands
    stands = plan_local(g, robot, target, S.updated(motion={"look_around_m": None}))
    assert stands.ok and not stands.looked_around and stands.length_m < 1e-6


def test_a_look_around_cut_at_once_is_no_look_around():
    """On a 0.2 m local map of a 0.05 m belief, the robot's own block counts as known
    free though some of its cells are unknown, so the look-around's way out of it is cut
    a hair from the robot: the plan says it stands, not that it looked around."""
    s = np.full((60, 60), FREE, np.uint8)
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    for x0, y0, w, h, v in [(45, 21, 24, 3, UNKNOWN), (16, 9, 5, 24, OCCUPIED), (38, 30, 12, 5, UNKNOWN), (33, 41, 5, 5, UNKNOWN)]:
        s[x0 : x0 + w, y0 : y0 + h] = v
    g = Grid2D(s, 0.05)
    target = (1.325, 2.075)
    coarse = S.updated(motion={"look_around_m": 1.0, "local_resolution_m": 0.2})
    robot = tuple(float(v) for v in plan_local(g, (2.225, 2.575), target, coarse).executed_xy[-1])
    plan = plan_local(g, robot, target, coarse)
    assert plan.ok and plan.length_m < 1e-6 and not plan.looked_around
