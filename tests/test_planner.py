"""The library entry point: one decision per call, whatever the scorer or the map does."""

import asyncio

import numpy as np
import pytest
from maps_handmade import corridor, twin_corridors

from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, VoxelGrid
from vlmnav.planner.planner import Planner
from vlmnav.scoring.base import CandidateScore, ScoreResult
from vlmnav.scoring.greedy import GreedyFrontierScorer
from vlmnav.settings import Settings


class FixedScorer:
    """Gives all belief to one label (or fails in a chosen way)."""

    name = "fixed"

    def __init__(self, label=None, error=None, empty=False):
        self.label, self.error, self.empty = label, error, empty
        self.calls = 0

    def score(self, view):
        self.calls += 1
        if self.error:
            raise self.error
        if self.empty:
            return ScoreResult(scores=[], source=self.name, fallback_reason="model said nothing",
                               samples_requested=3, samples_failed=3, input_tokens=100)
        return ScoreResult(
            scores=[CandidateScore(c.label, 1.0 if c.label == self.label else 0.0)
                    for c in view.candidates],
            source=self.name,
        )


def test_goal_reachable_goes_direct_without_asking():
    scorer = FixedScorer("C1")
    d = Planner(scorer=scorer).decide(corridor(east_open=False), (3.0, 5.0), (12.0, 5.0))
    assert d.source == "direct" and d.label == "G" and d.subgoal_xy == (12.0, 5.0)
    assert scorer.calls == 0


def test_the_scorer_decides():
    view_labels = Planner(scorer=GreedyFrontierScorer()).view(twin_corridors(), (6.0, 4.5), (18.0, 4.5)).labels
    for label in view_labels:
        d = Planner(scorer=FixedScorer(label)).decide(twin_corridors(), (6.0, 4.5), (18.0, 4.5))
        assert d.source == "fixed" and d.label == label
        assert d.subgoal is not None and d.subgoal_xy == d.subgoal.world


@pytest.mark.parametrize(
    "scorer, reason",
    [
        (FixedScorer(error=RuntimeError("socket closed")), "RuntimeError: socket closed"),
        (FixedScorer(empty=True), "model said nothing"),
        (FixedScorer(label="nonexistent"), "fixed returned no usable beliefs"),
    ],
)
def test_fallback_when_the_scorer_fails(scorer, reason):
    d = Planner(scorer=scorer, fallback=GreedyFrontierScorer()).decide(
        twin_corridors(), (6.0, 4.5), (18.0, 4.5)
    )
    assert d.source == "fallback" and d.scorer == "greedy" and reason in d.fallback_reason
    assert d.label in {c.label for c in d.candidates}
    if scorer.empty:  # the failed samples and their tokens are still accounted for
        assert d.samples_failed == 3 and d.input_tokens == 100


def test_fallback_failing_too_ends_with_greedy():
    d = Planner(scorer=FixedScorer(error=ValueError("a")), fallback=FixedScorer(error=ValueError("b"))).decide(
        twin_corridors(), (6.0, 4.5), (18.0, 4.5)
    )
    assert d.source == "fallback" and d.scorer == "greedy"
    assert d.fallback_reason == "ValueError: a; fixed failed too: ValueError: b"


def test_bad_map_or_pose_still_gives_a_decision():
    d = Planner(scorer=GreedyFrontierScorer()).decide(corridor(), (-5.0, 5.0), (12.0, 5.0))
    assert d.source == "fallback" and "outside the map" in d.fallback_reason
    assert d.subgoal_xy == (12.0, 5.0)
    d = Planner(scorer=GreedyFrontierScorer()).decide("not a map", (1.0, 1.0), (2.0, 2.0))
    assert d.source == "fallback" and "Grid2D" in d.fallback_reason


def test_no_frontier_at_all_heads_for_the_goal():
    s = corridor(east_open=False).states.copy()
    s[80:90, 40:60] = 2  # wall the corridor off between robot and goal
    d = Planner(scorer=FixedScorer("C1")).decide(Grid2D(s, 0.1), (3.0, 5.0), (12.0, 5.0))
    assert d.source == "fallback" and d.label == "" and "no reachable frontier" in d.fallback_reason
    assert d.subgoal_xy == (12.0, 5.0) and not d.beyond_view


def test_no_candidate_in_view_heads_for_the_frontier_beyond_it():
    # a walled corridor (y = 0.5 .. 3.5 m) seen from x = 0 to 50 m; the robot at its west
    # end, the goal 5 m past its seen east end. The window (24 m) holds the west end's
    # frontier and straight on; with both given up, the way on is the east end, 48 m off
    s = np.full((600, 40), UNKNOWN, np.uint8)
    s[:500, 5:35] = FREE
    s[:500, 4] = s[:500, 35] = OCCUPIED
    g, robot, goal = Grid2D(s, 0.1), (2.0, 2.0), (55.0, 2.0)
    planner = Planner(scorer=FixedScorer("C1"))
    first = planner.decide(g, robot, goal)
    given_up = [c.world for c in first.candidates]
    assert len(given_up) == 2
    d = planner.decide(g, robot, goal, exclude_xy=given_up)
    assert d.source == "fallback" and d.label == "" and "frontier beyond" in d.fallback_reason
    assert d.beyond_view and d.to_dict()["subgoal"]["kind"] == "frontier"
    # the east end's cell on the robot's line: 47.95 m of corridor + 5.05 m on to the goal
    assert d.subgoal_xy == pytest.approx((49.95, 2.05))


def test_async_decide_matches_sync():
    planner = Planner(scorer=GreedyFrontierScorer())
    a = planner.decide(twin_corridors(), (6.0, 4.5), (18.0, 4.5))
    b = asyncio.run(planner.adecide(twin_corridors(), (6.0, 4.5), (18.0, 4.5)))
    assert (a.label, a.subgoal_xy, a.source) == (b.label, b.subgoal_xy, b.source)
    assert b.timings["total_s"] >= b.timings["perception_s"] > 0


def test_decision_json_round_trip():
    import json

    d = Planner(scorer=GreedyFrontierScorer()).decide(twin_corridors(), (6.0, 4.5), (18.0, 4.5))
    data = json.loads(json.dumps(d.to_dict()))
    assert data["subgoal"]["label"] == d.label and data["source"] == "greedy"
    beliefs = [c["belief"] for c in data["candidates"]]
    assert np.isclose(sum(beliefs), 1.0)


def test_a_goal_given_back_as_unreachable_is_not_driven_to_again():
    # The goal is in reach on the map, but the robot's planner found no way to it (as
    # when its coarser map closes a gap): the decision looks for another way.
    g, robot, goal = twin_corridors(), (6.0, 4.5), (10.0, 4.5)
    planner = Planner(scorer=GreedyFrontierScorer())
    assert planner.decide(g, robot, goal).source == "direct"
    d = planner.decide(g, robot, goal, exclude_xy=[goal])
    assert d.source == "greedy" and d.subgoal.kind == "frontier"
    assert all(c.kind != "goal" for c in d.candidates)
    assert d.subgoal_xy[0] > 14.0  # the corridors' open ends, where unknown space begins


class NaNScorer:
    """One candidate NaN, another 1.0, in either order: a user's scorer gone wrong."""

    name = "custom"

    def __init__(self, nan_first):
        self.nan_first = nan_first

    def score(self, view):
        a, b = view.labels[0], view.labels[-1]
        pairs = [(a, float("nan")), (b, 1.0)] if self.nan_first else [(b, 1.0), (a, float("nan"))]
        return ScoreResult([CandidateScore(label, v) for label, v in pairs], source=self.name)


@pytest.mark.parametrize("nan_first", [True, False])
def test_a_nan_belief_sends_the_decision_to_the_fallback_whatever_its_place(nan_first):
    d = Planner(scorer=NaNScorer(nan_first), fallback=GreedyFrontierScorer()).decide(
        twin_corridors(), (6.0, 4.5), (18.0, 4.5)
    )
    greedy = Planner(scorer=GreedyFrontierScorer()).decide(twin_corridors(), (6.0, 4.5), (18.0, 4.5))
    assert d.source == "fallback" and d.scorer == "greedy" and "custom returned no usable beliefs" in d.fallback_reason
    assert d.label == greedy.label


def _corridor_free_to(ix):
    """A corridor (y 0.5 .. 3.5 m) walled north and south, seen free from x = 3 m to ix / 10 m."""
    s = np.full((120, 40), UNKNOWN, np.uint8)
    s[30:ix, 5:35] = FREE
    s[30:ix, 4] = s[30:ix, 35] = OCCUPIED
    return Grid2D(s, 0.1)


class Returns:
    """A scorer that returns whatever it is given, to check what the planner does with it."""

    name = "custom"

    def __init__(self, make):
        self.make = make

    def score(self, view):
        return self.make(view)


@pytest.mark.parametrize(
    "make, reason",
    [
        (lambda v: None, "custom returned NoneType, not a ScoreResult"),
        (lambda v: ScoreResult(None, source="custom"), "custom returned scores NoneType, not a list of CandidateScore"),
        (lambda v: ScoreResult([CandidateScore("P", None)], source="custom"),
         "custom gave 'P' the belief None (NoneType), not a number"),
        (lambda v: ScoreResult([CandidateScore("P", "0.9")], source="custom"),
         "custom gave 'P' the belief '0.9' (str), not a number"),
    ],
)
def test_a_scorer_answer_of_the_wrong_type_ends_in_the_fallback(make, reason):
    planner = Planner(scorer=Returns(make), fallback=GreedyFrontierScorer())
    g = corridor()  # open east, the goal beyond: one candidate, straight on (P)
    for d in (planner.decide(g, (3.0, 5.0), (18.0, 5.0)),
              asyncio.run(planner.adecide(g, (3.0, 5.0), (18.0, 5.0)))):
        assert [c.label for c in d.candidates] == ["P"]
        assert d.source == "fallback" and d.scorer == "greedy" and d.label == "P"
        assert d.fallback_reason == reason


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), None, "here"])
def test_a_goal_that_is_no_finite_point_holds_the_robot_still(bad):
    d = Planner(scorer=GreedyFrontierScorer()).decide(corridor(), (3.0, 5.0), (bad, 5.0) if bad != "here" else bad)
    assert d.source == "fallback" and d.label == ""
    assert d.subgoal_xy == (3.0, 5.0) and "holding still" in d.fallback_reason


def test_a_robot_position_that_is_no_finite_point_heads_for_the_goal():
    for bad in [None, (float("nan"), 5.0), "here"]:
        d = Planner(scorer=GreedyFrontierScorer()).decide(corridor(), bad, (12.0, 5.0))
        assert d.source == "fallback" and d.subgoal_xy == (12.0, 5.0)
        assert "robot position must be" in d.fallback_reason


def test_neither_robot_nor_goal_a_finite_point_is_a_pose_error():
    from vlmnav.errors import PoseError

    with pytest.raises(PoseError, match="no subgoal"):
        Planner().decide(corridor(), (float("nan"), 0.0), None)
    with pytest.raises(PoseError, match="no subgoal"):
        asyncio.run(Planner().adecide(corridor(), None, (float("inf"), 0.0)))


@pytest.mark.parametrize(
    "exclude, message",
    [([(9.0, 5.0, 1.5)], "exclude_xy[0] must be a point (x, y)"), ([(1.0, 2.0), "ab"], "exclude_xy[1]")],
)
def test_bad_exclude_xy_gives_a_fallback_decision(exclude, message):
    d = Planner(scorer=GreedyFrontierScorer()).decide(corridor(), (3.0, 5.0), (18.0, 5.0), exclude_xy=exclude)
    assert d.source == "fallback" and message in d.fallback_reason and d.subgoal_xy == (18.0, 5.0)


def test_exclude_xy_none_leaves_nothing_out():
    planner = Planner(scorer=GreedyFrontierScorer())
    a = planner.decide(twin_corridors(), (6.0, 4.5), (18.0, 4.5), exclude_xy=None)
    b = planner.decide(twin_corridors(), (6.0, 4.5), (18.0, 4.5))
    assert a.source == "greedy" and (a.label, a.subgoal_xy) == (b.label, b.subgoal_xy)


def test_a_goal_off_the_map_is_scored_not_refused():
    # the corridor is seen free to x = 11 m, the map ends at 12 m and the goal is at 15 m:
    # greedy picks straight on, the corridor's east end on the robot's line
    d = Planner(scorer=GreedyFrontierScorer()).decide(_corridor_free_to(110), (6.0, 2.0), (15.0, 2.0))
    assert d.source == "greedy" and d.label == "P"
    assert d.subgoal_xy == pytest.approx((10.95, 2.05))


@pytest.mark.parametrize("case", ["direct", "scored", "beyond view", "no view"])
def test_timings_have_the_same_keys_sync_and_async(case):
    planner = Planner(scorer=GreedyFrontierScorer())
    robot, goal = (3.0, 5.0), (18.0, 5.0)
    g, exclude = corridor(), ()
    if case == "direct":
        g, goal = corridor(east_open=False), (12.0, 5.0)
    elif case == "beyond view":
        s = np.full((600, 40), UNKNOWN, np.uint8)
        s[:500, 5:35] = FREE
        s[:500, 4] = s[:500, 35] = OCCUPIED
        g, robot, goal = Grid2D(s, 0.1), (2.0, 2.0), (55.0, 2.0)
        exclude = [c.world for c in planner.decide(g, robot, goal).candidates]
    elif case == "no view":
        robot = (-5.0, 5.0)
    a = planner.decide(g, robot, goal, exclude)
    b = asyncio.run(planner.adecide(g, robot, goal, exclude))
    assert a.source == b.source and a.beyond_view == b.beyond_view == (case == "beyond view")
    assert sorted(a.timings) == sorted(b.timings) == ["perception_s", "scoring_s", "total_s"]
    assert a.source == {"direct": "direct", "scored": "greedy"}.get(case, "fallback")


def test_the_same_voxel_observations_in_a_shorter_array_give_the_same_decision():
    # only the layer z 1.0-1.1 m of a 10 x 3 m area was observed free; the robot's band is
    # 1.0-2.0 m, of which 1 layer in 10 is no evidence of free space: nothing is known
    # free, so there is no frontier to go to, in an array to 3.0 m as in one to 1.1 m
    tall = np.full((100, 30, 30), UNKNOWN, np.uint8)
    tall[:, :, 10] = FREE
    planner = Planner(scorer=GreedyFrontierScorer())
    for top in (30, 11):
        d = planner.decide(VoxelGrid(tall[:, :, :top].copy(), 0.1), (1.0, 1.5), (9.0, 1.5))
        assert d.source == "fallback" and "no reachable frontier" in d.fallback_reason
    # observed free over 5 of the 10 layers (1.0-1.5 m, an array to 1.5 m): free, and the
    # goal 8 m along it is reachable
    short = np.full((100, 30, 15), UNKNOWN, np.uint8)
    short[:, :, 10:15] = FREE
    assert planner.decide(VoxelGrid(short, 0.1), (1.0, 1.5), (9.0, 1.5)).source == "direct"


@pytest.mark.parametrize(
    "section, values",
    [
        ("candidates", {"straight_on_cell_m": 1e6, "straight_on_far_cell_m": 1e6}),
        ("window", {"size_m": 200.0}),
        ("robot", {"radius_m": 10.0}),
    ],
)
def test_the_largest_settings_accepted_still_give_a_decision(section, values):
    # the goal in the window, 1 m past the corridor's seen end: straight on is searched. A
    # block of that search larger than the map is the whole map (not a block of 10^7 cells
    # a side); a 10 m robot fits nowhere in a 2 m corridor: no planning view, a fallback
    # toward the goal
    d = Planner(Settings().updated(**{section: values}), scorer=GreedyFrontierScorer()).decide(
        corridor(), (6.0, 5.0), (16.0, 5.0)
    )
    if section == "robot":
        assert d.source == "fallback" and "no room" in d.fallback_reason and d.subgoal_xy == (16.0, 5.0)
    else:
        assert d.source == "greedy" and d.label in {c.label for c in d.candidates}


# -- a goal given inside a seen obstacle ----------------------------------------------


def wall_room() -> Grid2D:
    """10 x 6 m, all seen free but for a wall 0.3 m thick at x 5.0-5.3 m (cells 50-52),
    unknown beyond x = 8 m."""
    s = np.full((100, 60), FREE, np.uint8)
    s[50:53, :] = OCCUPIED
    s[80:, :] = UNKNOWN
    return Grid2D(s, 0.1)


def test_a_goal_inside_a_seen_wall_is_planned_for_at_the_nearest_point_the_robot_fits():
    # goal cell (51, 30), in the wall. The robot (0.3 m) fits where no wall cell centre is
    # within 3 cells: x cells 46 and 56, both 5 cells off; the tie goes to the lower index
    decision = Planner().decide(wall_room(), robot_xy=(2.0, 3.0), goal_xy=(5.15, 3.05))
    assert decision.source == "direct" and decision.label == "G"
    assert decision.subgoal_xy == pytest.approx((4.65, 3.05))
    assert decision.goal_note == (
        "the goal (5.15, 3.05) lies in a seen obstacle: planning for (4.65, 3.05), the nearest point "
        "the robot fits, 0.50 m away"
    )
    assert decision.to_dict()["goal_note"] == decision.goal_note
    assert decision.to_dict()["view"]["goal"]["note"] == decision.goal_note


def test_a_goal_deep_inside_a_seen_obstacle_is_planned_for_as_given_and_noted():
    grid = wall_room()
    grid.states[30:70, :] = OCCUPIED  # 4 m thick: nothing fits within 1 m of x = 5.15
    decision = Planner().decide(grid, robot_xy=(1.0, 3.0), goal_xy=(5.15, 3.05))
    assert decision.goal_note == (
        "the goal (5.15, 3.05) lies in a seen obstacle, and the robot fits nowhere within 1 m of it: "
        "planned for as given"
    )
    assert decision.subgoal_xy is not None  # a decision all the same
    # with a wider snap, the nearest point the robot fits: x cell 73, 4 cells east of the
    # block's last cell 69 (cell 26, 4 west of its first, is 25 cells from the goal's 51)
    wide = Planner(Settings(candidates={"goal_snap_m": 3.0})).decide(grid, robot_xy=(1.0, 3.0), goal_xy=(5.15, 3.05))
    assert wide.goal_note.endswith("planning for (7.35, 3.05), the nearest point the robot fits, 2.20 m away")


def test_a_goal_in_free_or_unknown_space_is_taken_as_given():
    for goal in ((3.0, 3.0), (9.0, 3.0), (40.0, 3.0)):  # seen free, unknown, off the map
        decision = Planner().decide(wall_room(), robot_xy=(2.0, 3.0), goal_xy=goal)
        assert decision.goal_note is None and decision.view.goal_xy == goal


def test_a_robot_on_unknown_ground_is_named_in_the_reason():
    grid = wall_room()
    grid.states[14:26, 24:36] = UNKNOWN  # a 1.2 m square round the robot: a blind zone
    decision = Planner().decide(grid, robot_xy=(2.0, 3.0), goal_xy=(4.0, 3.0))
    assert decision.view.robot_on_unknown and decision.to_dict()["view"]["robot"]["on_unknown"]
    assert decision.fallback_reason == (
        "no reachable frontier (the robot's own cell is unknown in its map: a sensor's blind zone?): "
        "heading for the goal"
    )
    assert not Planner().decide(wall_room(), robot_xy=(2.0, 3.0), goal_xy=(4.0, 3.0)).view.robot_on_unknown
