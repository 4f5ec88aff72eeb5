"""Frontier candidates: definitions, representatives, de-duplication, goal / P / K, labels."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from maps_handmade import corridor, twin_corridors

from vlmnav.candidates.frontier import frontier_clusters, frontier_mask
from vlmnav.candidates.view import build_planning_view
from vlmnav.errors import PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.planner.planner import Planner
from vlmnav.scoring.greedy import GreedyFrontierScorer
from vlmnav.settings import Settings

NO_DEDUP = Settings().updated(candidates={"dedup_distance_m": 0.0})


def test_frontier_cells_are_free_with_an_unknown_8_neighbour():
    s = np.full((7, 7), OCCUPIED, np.uint8)
    s[1:6, 1:6] = FREE
    s[5, 5] = UNKNOWN  # a single unknown corner cell
    f = frontier_mask(s)
    # its free 8-neighbours are (4,4), (4,5), (5,4)
    assert sorted(zip(*np.nonzero(f), strict=True)) == [(4, 4), (4, 5), (5, 4)]


def test_clusters_are_8_connected_and_short_ones_dropped():
    s = np.full((20, 20), OCCUPIED, np.uint8)
    s[1:19, 1:19] = FREE
    s[19, 2:12] = UNKNOWN  # a 1.0 m opening on the east side ...
    s[0, 15] = UNKNOWN  # ... and a one-cell hole in the west wall
    reach = np.ones((20, 20), bool)
    clusters = frontier_clusters(s, reach, min_length_cells=0)
    sizes = sorted(c.size for c in clusters)
    # east: the cells x = 18, y = 1..12 touch the opening (y 2..11 plus diagonals 1 and 12) = 12
    # west: x = 1, y = 14..16 = 3
    assert sizes == [3, 12]
    long_only = frontier_clusters(s, reach, min_length_cells=6)  # 0.6 m at 0.1 m cells
    assert [c.size for c in long_only] == [12]


def test_the_window_edge_is_no_frontier_where_the_map_goes_on():
    # All free but an unseen 10 x 10 m block at x 40..50, y 25..35 m. The robot-centred
    # window (cells 180..419, i.e. 18..42 m) holds the block's west face (x cell 399,
    # y cells 249..350: 102 cells) and 20 cells of its south and north faces each (x
    # cells 400..419): 142 frontier cells. The free cells just outside the window are
    # no frontier: the map goes on there.
    s = np.full((600, 600), FREE, np.uint8)
    s[400:500, 250:350] = UNKNOWN
    view = build_planning_view(Grid2D(s, 0.1), (30.0, 30.0), (55.0, 30.0), NO_DEDUP)
    assert view.window.cell0 == (180, 180)
    frontier = [c for c in view.candidates if c.kind == "frontier"]
    assert sum(c.cluster_size for c in frontier) == 142
    assert len(frontier) == 3  # the 6 m pieces: west face twice, the north corner
    assert all(frontier_mask(s)[c.cell] for c in frontier)


def test_representative_is_a_reachable_cell_of_its_cluster_nearest_the_centroid():
    s = np.full((20, 20), OCCUPIED, np.uint8)
    s[1:19, 1:19] = FREE
    s[19, 2:12] = UNKNOWN
    reach = np.ones((20, 20), bool)
    (c,) = frontier_clusters(s, reach, 0)
    assert tuple(c.representative) == (18, 6)  # centroid y = 6.5, ties to the lower index
    reach[18, 5:9] = False  # the middle is out of reach: the nearest reachable cell wins
    (c,) = frontier_clusters(s, reach, 0)
    assert tuple(c.representative) in {(18, 4), (18, 9)}
    assert any((cell == c.representative).all() for cell in c.cells)
    reach[:] = False
    (c,) = frontier_clusters(s, reach, 0)
    assert c.representative is None


def test_corridor_end_split_by_a_speck_is_one_candidate():
    g = corridor(speck=50)
    goal = (18.0, 4.45)  # east, in unknown space; the straight line passes beside the speck
    raw = build_planning_view(g, (3.0, 5.0), goal, NO_DEDUP)
    ends = [c for c in raw.candidates if c.kind == "frontier" and c.cell[0] == 149]
    assert len(ends) == 2
    a, b = ends
    assert math.dist(a.world, b.world) == pytest.approx(1.0, abs=0.15)
    merged = build_planning_view(g, (3.0, 5.0), goal)
    ends = [c for c in merged.candidates if c.kind == "frontier" and c.cell[0] == 149]
    assert len(ends) == 1


def test_candidates_on_either_side_of_a_wall_are_kept():
    g = twin_corridors()
    view = build_planning_view(g, (6.0, 4.5), (18.0, 4.5))
    # the lower corridor's end is the way straight on (P), the upper one's a frontier
    ends = sorted((c.cell[1], c.kind) for c in view.candidates if c.cell[0] == 149)
    assert [kind for _, kind in ends] == ["projection", "frontier"]
    assert ends[0][0] < 55 < 57 <= ends[1][0]


def test_goal_candidate_when_reachable_in_window():
    g = corridor(east_open=False)
    view = build_planning_view(g, (3.0, 5.0), (12.0, 5.0))
    assert view.goal_reachable
    (goal,) = [c for c in view.candidates if c.kind == "goal"]
    assert goal.label == "G" and goal.cell == (120, 50)
    assert goal.geodesic_m == pytest.approx(9.0)


def test_projection_p_on_the_window_border():
    s = np.full((600, 200), FREE, np.uint8)
    g = Grid2D(s, 0.1)
    view = build_planning_view(g, (10.0, 10.0), (50.0, 10.0))
    # window: 240 cells centred on cell 100 -> cells x -20 .. 219; the segment leaves at x = 22 m
    assert view.target.label == "P"
    assert view.target.cell == (219, 100)
    assert view.target.map_rc == (view.robot_rc[0], 59)
    (p,) = [c for c in view.candidates if c.kind == "projection"]
    assert p.label == "P" and p.cell == (219, 100)


def test_projection_k_stops_at_the_wall():
    s = np.full((600, 200), FREE, np.uint8)
    s[150:152, :] = OCCUPIED  # a wall at x = 15.0 .. 15.2 m
    g = Grid2D(s, 0.1)
    view = build_planning_view(g, (10.0, 10.05), (50.0, 10.05))
    assert view.target.label == "K"
    assert view.target.cell == (149, 100)  # the last cell before the wall
    (k,) = [c for c in view.candidates if c.kind == "projection"]
    # the candidate is the nearest cell the robot's centre can reach: 0.3 m + a cell from the wall
    assert k.label == "K" and k.cell == (146, 100)


def test_goal_in_view_but_not_reachable_gets_the_way_straight_on():
    # the corridor (known to x = 15 m, unknown beyond) and the goal 3 m past its end, in
    # the window: P is where the shortest way to the goal through space not seen
    # occupied leaves the known free space, the last free cell before x = 15.0 m, on
    # the robot's line y = 5.05 m
    g = corridor()
    view = build_planning_view(g, (8.0, 5.05), (18.0, 5.05))
    assert view.target.label == "G" and not view.goal_reachable
    (p,) = [c for c in view.candidates if c.kind == "projection"]
    assert p.label == "P" and p.cell == (149, 50)
    assert p.geodesic_m == pytest.approx(6.9)
    # a wall across the line (the corridor closed at x = 15 m) and a way on through a
    # 1.2 m side opening (x = 11.6 .. 12.7 m) into unknown space: straight on is that
    # opening, not the wall the straight line meets; the frontier there is the same place
    s = corridor(east_open=False).states.copy()
    s[151:, :] = UNKNOWN
    s[116:128, 60] = FREE
    view = build_planning_view(Grid2D(s, 0.1), (8.0, 5.05), (18.0, 5.05))
    assert view.target.label == "G" and not view.goal_reachable
    assert [(c.label, c.kind, c.cell) for c in view.candidates] == [("P", "projection", (122, 60))]
    # octile distance from cell (80, 50): 10 diagonal steps and 32 straight ones
    assert view.candidates[0].geodesic_m == pytest.approx((10 * math.sqrt(2) + 32) * 0.1)
    # ... and with no frontier at all (the side opening closed) there is no way on
    s[116:128, 60] = OCCUPIED
    sealed = build_planning_view(Grid2D(s, 0.1), (8.0, 5.05), (18.0, 5.05))
    assert sealed.candidates == ()


def test_straight_on_follows_a_way_that_leaves_the_window_back_along_a_corridor():
    # a corridor running north (x = 10 .. 12 m), seen to y = 25 m, closed at its south
    # end where the robot stands; the goal 9 m east, behind the corridor's seen east
    # wall; a door in the west wall opens onto unknown space that the map's edge and
    # the wall close off. Near the window every way to the goal is walled off: the way
    # on runs north up the corridor, past the window's top (y = 15.2 m), as DYNUS,
    # which searches its whole map, would go. Straight on is where that way leaves the
    # window: on the corridor, at its last cells in view, reached in a straight line
    s = np.full((400, 400), UNKNOWN, np.uint8)
    s[100:120, 1:250] = FREE
    s[99, :250] = s[120, :250] = OCCUPIED
    s[99:121, 0] = OCCUPIED
    s[99, 50:60] = FREE
    view = build_planning_view(Grid2D(s, 0.1), (11.0, 3.0), (20.0, 4.0))
    assert view.target.label == "G" and not view.goal_reachable
    assert view.window.world_bounds()[3] == pytest.approx(15.2)
    by_kind = {c.kind: c for c in view.candidates}
    assert set(by_kind) == {"frontier", "projection"}
    assert by_kind["frontier"].cell[0] == 99                      # the west door
    p = by_kind["projection"]
    assert p.label == "P" and 100 <= p.cell[0] < 120 and p.cell[1] in (150, 151)
    assert p.geodesic_m == pytest.approx(p.world[1] - 3.0, abs=0.2)


def test_labels_follow_reading_order_and_cap():
    g = twin_corridors()
    view = build_planning_view(g, (1.5, 5.5), (18.0, 5.5))
    frontier = [c for c in view.candidates if c.kind == "frontier"]
    assert [c.label for c in frontier] == [f"C{i}" for i in range(1, len(frontier) + 1)]
    assert [c.map_rc for c in frontier] == sorted(c.map_rc for c in frontier)
    capped = build_planning_view(
        g, (1.5, 5.5), (18.0, 5.5), Settings().updated(candidates={"max_candidates": 1})
    )
    assert len(capped.candidates) == 1


def test_robot_in_a_wall_or_off_the_map():
    g = corridor()
    with pytest.raises(PoseError, match="robot .* inside an obstacle"):
        build_planning_view(g, (3.05, 3.95), (10.0, 5.0))
    with pytest.raises(PoseError, match="robot .* outside the map"):
        build_planning_view(g, (-3.0, 5.0), (10.0, 5.0))
    with pytest.raises(PoseError, match="position must be finite"):
        build_planning_view(g, (float("nan"), 5.0), (10.0, 5.0))


def _growing_corridor():
    """A walled corridor (y 0.5 .. 3.5 m) seen from x = 3 to 11 m, open east, and a side wall
    at x = 6 m from y = 0.5 to 2.5: a SLAM map of 12 x 4 m that has grown no farther."""
    s = np.full((120, 40), UNKNOWN, np.uint8)
    s[30:110, 5:35] = FREE
    s[30:110, 4] = s[30:110, 35] = OCCUPIED
    s[60, 5:25] = OCCUPIED
    return s


def _summary(view):
    return (
        view.target.label, view.target.map_rc, view.goal_rc, view.goal_reachable,
        [(c.label, c.kind, c.map_rc, np.round(c.world, 9).tolist(), round(c.geodesic_m, 9))
         for c in view.candidates],
    )


@pytest.mark.parametrize("mode", ["robot", "fit"])
@pytest.mark.parametrize(
    "goal, pad",
    [
        ((15.0, 3.0), ((0, 60), (0, 0))),    # east, in the window
        ((60.0, 3.0), ((0, 500), (0, 0))),   # east, far beyond the window: P on its border
        ((-5.0, 3.0), ((60, 0), (0, 0))),    # west (padded on the low side by 15 blocks of 4)
        ((8.0, -6.0), ((0, 0), (80, 0))),    # south, past the corridor's wall
        ((30.0, 30.0), ((0, 200), (0, 300))),  # north-east, both axes
    ],
)
def test_a_goal_off_the_map_is_planned_for_as_on_the_map_padded_to_hold_it(mode, goal, pad):
    # the same observations in an array padded with unknown cells that covers the goal
    s = _growing_corridor()
    settings = Settings().updated(window={"mode": mode})
    padded = Grid2D(np.pad(s, pad), 0.1, (-pad[0][0] * 0.1, -pad[1][0] * 0.1))
    off = build_planning_view(Grid2D(s, 0.1), (6.0, 3.0), goal, settings)
    on = build_planning_view(padded, (6.0, 3.0), goal, settings)
    assert _summary(off) == _summary(on)
    assert off.candidates  # something to score, not a failure


def test_a_goal_beyond_a_growing_map_gives_straight_on_at_its_known_end():
    # the goal 3 m past the map's east edge (x = 12 m): nothing known reaches it; straight
    # on is where the robot's line (y = 3.0 m) leaves the known corridor, in its last free
    # column, x = 10.9 .. 11.0 m. The window (60 blocks of 0.4 m, centred on the robot and
    # on the lattice of 4 cells) has its corner at (-6.0, -8.8) m, so the goal's block is
    # column (15 + 6) / 0.4 = 52.5 -> 52, and (3 + 8.8) / 0.4 = 29.5 -> 29, row 59 - 29
    view = build_planning_view(Grid2D(_growing_corridor(), 0.1), (6.0, 3.0), (15.0, 3.0))
    assert view.target.label == "G" and not view.goal_reachable
    assert view.window.cell0 == (-60, -88)
    assert view.goal_cell == (150, 30) and view.goal_rc == (30, 52)
    p = view.candidate("P")
    assert p.kind == "projection" and p.world == pytest.approx((10.95, 3.05))
    assert {c.kind for c in view.candidates} == {"frontier", "projection"}


def test_bad_positions_are_pose_errors_naming_them():
    g = corridor()
    cases = [
        (dict(robot_xy=None), "robot position must be two numbers"),
        (dict(goal_xy="here"), "goal position must be two numbers"),
        (dict(goal_xy=(float("inf"), 5.0)), "goal position must be finite"),
        (dict(exclude_xy=[(9.0, 5.0, 1.5)]), r"exclude_xy\[0\] must be a point \(x, y\)"),
        (dict(exclude_xy=(9.0, 5.0)), r"exclude_xy\[0\] must be a point"),  # one point, not a list
        (dict(exclude_xy=5), "exclude_xy must be a sequence"),
    ]
    for change, message in cases:
        args = dict(robot_xy=(3.0, 5.0), goal_xy=(12.0, 5.0), exclude_xy=()) | change
        with pytest.raises(PoseError, match=message):
            build_planning_view(g, args["robot_xy"], args["goal_xy"], exclude_xy=args["exclude_xy"])


def test_exclude_xy_none_is_no_place_left_out():
    g = twin_corridors()
    none = build_planning_view(g, (6.0, 4.5), (18.0, 4.5), exclude_xy=None)
    empty = build_planning_view(g, (6.0, 4.5), (18.0, 4.5))
    assert none.excluded_xy == () and _summary(none) == _summary(empty)


SCRIPT = """
import json, numpy as np
from vlmnav.candidates.view import build_planning_view
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, VoxelGrid
d = np.load({path!r})
s = np.where(d["occupancy"], OCCUPIED, FREE).astype(np.uint8)
ix, iy = np.mgrid[0 : s.shape[0], 0 : s.shape[1]]
s[(ix - 306) ** 2 + (iy - 159) ** 2 > 100 ** 2] = UNKNOWN
view = build_planning_view(VoxelGrid(s, float(d["resolution"]), tuple(d["origin"])), (30, 10), (36, 42))
print(json.dumps([[c.label, list(c.cell), list(c.map_rc)] for c in view.candidates]))
"""


def test_identical_labels_and_order_across_processes(willow_npz):
    script = SCRIPT.format(path=str(willow_npz))
    outs = [
        subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                       env={"PYTHONHASHSEED": str(seed), "PATH": ""}).stdout
        for seed in (1, 2)
    ]
    assert outs[0] == outs[1]
    cands = json.loads(outs[0])
    assert len(cands) >= 4  # a 10 m disc in the office shows several openings
    assert [c[0] for c in cands if c[0].startswith("C")] == [f"C{i}" for i in range(1, len(cands))]


def test_long_frontier_arc_is_split_into_pieces():
    # an open hall 30 m wide seen up to x = 8 m: a 30 m straight frontier at the range limit
    s = np.full((200, 302), UNKNOWN, np.uint8)
    s[0:80, :] = OCCUPIED
    s[1:80, 1:301] = FREE  # walled on three sides, open to unknown at x = 80
    reach = np.ones(s.shape, bool)
    whole = frontier_clusters(s, reach, 6, max_length_cells=np.inf)
    assert [c.size for c in whole] == [300]
    pieces = frontier_clusters(s, reach, 6, max_length_cells=60)
    assert [c.size for c in pieces] == [60] * 5
    for c in pieces:
        assert any((cell == c.representative).all() for cell in c.cells)


def test_frontier_the_robot_stands_on_is_left_out():
    g = corridor()
    # the robot 0.4 m from the open end: that frontier is within candidates.min_distance_m
    # (nor the goal's projection onto the known free space there, at the same place)
    near = build_planning_view(g, (14.55, 5.0), (18.0, 4.45))
    assert not [c for c in near.candidates if c.cell[0] >= 148]
    keep = build_planning_view(g, (14.55, 5.0), (18.0, 4.45),
                               Settings().updated(candidates={"min_distance_m": 0.0}))
    assert [c for c in keep.candidates if c.cell[0] >= 148]


def test_candidates_near_a_place_the_robot_could_not_reach_are_left_out():
    # twin corridors, the goal beyond their open ends: the goal's projection P at the end
    # of the southern one (y 5.15 m), a frontier at the end of the northern one (6.45 m)
    g = twin_corridors()
    robot, goal = (3.0, 4.7), (19.0, 5.6)
    view = build_planning_view(g, robot, goal)
    assert [c.kind for c in view.candidates] == ["frontier", "projection"]
    dropped = view.candidates[0]
    # the local planner found no way to a subgoal 0.8 m from it: within the 1 m radius
    near = (dropped.world[0], dropped.world[1] + 0.8)
    view2 = build_planning_view(g, robot, goal, exclude_xy=[near])
    assert all(math.dist(c.world, dropped.world) > 1e-9 for c in view2.candidates)
    assert {c.world for c in view2.candidates} == {c.world for c in view.candidates} - {dropped.world}
    # a radius of 0 leaves everything in; an excluded place far away changes nothing
    none = Settings().updated(candidates={"exclude_radius_m": 0.0})
    assert len(build_planning_view(g, robot, goal, none, exclude_xy=[near]).candidates) == len(view.candidates)
    assert len(build_planning_view(g, robot, goal, exclude_xy=[(50.0, 50.0)]).candidates) == len(view.candidates)


def test_with_no_frontier_in_view_straight_on_is_the_known_way_out():
    # an explored room (x, y = 2 .. 10 m) with a door in its north wall onto a corridor
    # (x = 5 .. 6.5 m) seen up to y = 30 m, far beyond the window's top (y = 18 m); the
    # goal is 8 m east of the robot, behind the room's east wall. No frontier lies in
    # the window, but the way on does: out of the door and up the corridor, past the
    # window's edge, where straight on is offered as a place to drive to
    s = np.full((400, 400), UNKNOWN, np.uint8)
    s[19:102, 19:102] = OCCUPIED
    s[20:101, 20:101] = FREE                         # the room
    s[49:66, 100:301] = OCCUPIED
    s[50:65, 100:301] = FREE                         # the door and the corridor
    view = build_planning_view(Grid2D(s, 0.1), (6.0, 6.0), (14.0, 6.0))
    assert view.window.world_bounds()[3] == pytest.approx(18.0)
    (p,) = view.candidates
    assert (p.label, p.kind, p.known_way_out) == ("P", "projection", True)
    assert 5.0 <= p.world[0] <= 6.5 and 17.0 <= p.world[1] < 18.0
    # with a frontier in view, straight on is a direction again: the corridor seen only
    # up to y = 15 m
    s[50:65, 150:301] = UNKNOWN
    s[49, 150:301] = s[65, 150:301] = UNKNOWN
    view = build_planning_view(Grid2D(s, 0.1), (6.0, 6.0), (14.0, 6.0))
    assert [c.known_way_out for c in view.candidates] == [False] * len(view.candidates)
    assert any(c.kind == "projection" for c in view.candidates)


@pytest.mark.parametrize("res, beyond", [(0.1, FREE), (0.1, UNKNOWN), (0.2, UNKNOWN), (0.05, FREE)])
def test_a_goal_just_behind_a_wall_is_not_reachable_through_it(res, beyond):
    # 10 x 4 m, a one-cell wall across at x = 5 m and no door: the goal in the first cell
    # behind it lies within the robot radius + 2 cells of reachable cells, but only
    # through the wall. It is not reachable through known free space: no straight to it.
    n, m = round(10 / res), round(4 / res)
    w = n // 2
    s = np.full((n, m), FREE, np.uint8)
    s[w + 1 :, :] = beyond
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    s[w, :] = OCCUPIED
    grid = Grid2D(s, res)
    goal = grid.cell_to_world((w + 1, m // 2))
    view = build_planning_view(grid, (2.0, 2.0), goal)
    assert not view.goal_reachable
    assert Planner(scorer=GreedyFrontierScorer()).decide(grid, (2.0, 2.0), goal).source != "direct"
    # with a door in the wall it is, and the planner goes straight there
    s[w, m // 2 - round(0.5 / res) : m // 2 + round(0.5 / res)] = FREE
    s[w + 1 :, :] = FREE
    assert build_planning_view(Grid2D(s, res), (2.0, 2.0), goal).goal_reachable


def test_two_candidates_never_share_a_cell_of_the_vlm_map():
    # a 10 x 4 m room (0.1 m cells) with a 0.2 m unseen strip from the west wall ending
    # at a wall stub: the frontiers on either side of it are 5.9 m apart through known
    # space (not route-equivalent) but fall in one 0.4 m block of the picture, where the
    # VLM could not tell them apart. The one with the lower goal cost stays.
    s = np.full((100, 40), FREE, np.uint8)
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    s[1:40, 17:19] = UNKNOWN
    s[40:42, 17:19] = OCCUPIED
    view = build_planning_view(Grid2D(s, 0.1), (7.0, 1.0), (9.5, 3.5))
    cells = [c.map_rc for c in view.candidates]
    assert len(cells) == len(set(cells)), [(c.label, c.map_rc) for c in view.candidates]
