"""The navigation policy: when to decide, what the trajectory planner gets, decisions in flight."""

import math

import numpy as np
import pytest

from vlmnav.candidates.model import Candidate
from vlmnav.errors import PoseError, VlmnavError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.navigation import Navigator
from vlmnav.planner.decision import Decision
from vlmnav.settings import Settings

S = Settings()
GOAL = (18.0, 8.0)
HERE = (3.0, 2.0)
N = S.sim.stall_steps


def office(known_up_to_cell: int | None = 120) -> Grid2D:
    """20 x 10 m at 0.1 m: an L of corridors 2 m wide (x 1..19, y 1..3; x 17..19, y 3..9),
    walled; the robot's map of it knows x < 12 m (cells below 120) only, unless
    ``known_up_to_cell`` is ``None``. Its frontier is then the column of cells 119,
    centred at x = 11.95 m."""
    s = np.full((200, 100), OCCUPIED, np.uint8)
    s[10:190, 10:30] = FREE
    s[170:190, 30:90] = FREE
    if known_up_to_cell is not None:
        s[known_up_to_cell:, :] = UNKNOWN
    return Grid2D(s, 0.1)


def chosen(kind: str, label: str, world=(10.05, 2.05)) -> Decision:
    cell = (round(world[0] / 0.1 - 0.5), round(world[1] / 0.1 - 0.5))
    c = Candidate(label, kind, cell, world, (0, 0), 7.0, 16.0)
    return Decision(subgoal_xy=c.world, label=label, source="offline", subgoal=c, candidates=[c])


NO_VIEW = Decision(subgoal_xy=GOAL, label="", source="fallback", fallback_reason="no planning view: no room")
FRONTIER = (11.95, 2.05)


def decide(nav: Navigator, trigger: str, decision: Decision, now_s: float, latency_s: float = 0.0):
    request = nav.ask(trigger, now_s)
    nav.deliver(request, decision, latency_s)
    return request


def test_straight_on_again_keeps_counting_the_stall_and_a_new_subgoal_restarts_it():
    # the robot stays put heading straight on (re-decided each cycle, as the projection
    # moves with it): sim.stall_steps cycles after the first decision the stall is
    # reported; a frontier chosen then gets its own sim.stall_steps cycles
    grid, nav = office(), Navigator(GOAL, S)
    trigger = nav.update(grid, HERE, 0.0)
    assert trigger == "start"
    triggers = []
    for cycle in range(1, N + 1):
        decide(nav, trigger, chosen("projection", "P"), cycle - 1.0)
        trigger = nav.update(grid, HERE, float(cycle))
        triggers.append(trigger)
    assert triggers == ["heading for the goal's projection"] * (N - 1) + ["no progress toward the subgoal"]
    assert nav.excluded == [(10.05, 2.05)]
    decide(nav, trigger, chosen("frontier", "C1", FRONTIER), float(N))
    assert nav.target_xy == FRONTIER
    after = [nav.update(grid, HERE, N + 1.0 + i) for i in range(N)]
    assert after == [None] * (N - 1) + ["no progress toward the subgoal"]
    assert nav.excluded == [(10.05, 2.05), FRONTIER]


def test_heading_for_the_goal_without_a_view_is_the_same_way_on_as_straight_on():
    # a robot in a passage narrower than its radius allows gets no planning view: the
    # decision then heads for the goal itself, as straight on does, and alternating the
    # two is one way on whose stall goes on counting (kth_50010535_PLAN1, dev-maps' first
    # pair, swung between them until stuck)
    grid, nav = office(), Navigator(GOAL, S)
    trigger = nav.update(grid, HERE, 0.0)
    triggers = []
    for cycle in range(1, N + 3):
        decide(nav, trigger, chosen("projection", "P") if cycle % 2 else NO_VIEW, cycle - 1.0)
        assert nav.target_xy == GOAL
        trigger = nav.update(grid, HERE, float(cycle))
        triggers.append(trigger)
    # P is asked about again each cycle, the goal without a view too; the stall is
    # reported on the first cycle after stall_steps that straight on holds
    assert triggers[: N - 1] == ["heading for the goal's projection", "no candidate in view"] * ((N - 1) // 2) + [
        "heading for the goal's projection"
    ] * ((N - 1) % 2)
    first = triggers.index("no progress toward the subgoal")
    assert first in (N - 1, N)


def test_the_frontier_beyond_the_window_is_driven_to_and_given_up_like_any_frontier():
    # with no candidate in its window the planner names the reachable frontier beyond it
    # (label ""). Asked again each cycle on the way there, it would hand the robot back to
    # straight on whenever straight on swung back into view: on kth_50010535_PLAN1
    # (dev-maps, first pair) the robot swung in place until the stuck detector ended it.
    grid, nav = office(), Navigator(GOAL, S)
    nav.update(grid, HERE, 0.0)
    beyond = Decision(subgoal_xy=FRONTIER, label="", source="fallback", beyond_view=True,
                      fallback_reason="no candidate in view: the frontier beyond it nearest the goal")
    decide(nav, "start", beyond, 0.0)
    assert nav.target_xy == FRONTIER and nav.subgoal_kind == "frontier"
    triggers = [nav.update(grid, HERE, float(c)) for c in range(1, N + 1)]
    assert triggers == [None] * (N - 1) + ["no progress toward the subgoal"]
    assert nav.excluded == [FRONTIER]
    # with no frontier beyond the window either, it heads for the goal, which is asked
    # about again each cycle and never given up
    to_goal = Decision(subgoal_xy=GOAL, label="", source="fallback", fallback_reason="no reachable frontier")
    decide(nav, "no progress toward the subgoal", to_goal, float(N))
    for c in range(N + 1, 2 * N + 2):
        assert nav.update(grid, HERE, float(c)) == "no candidate in view"
        request = decide(nav, "no candidate in view", to_goal, float(c))
        assert request.exclude_xy == (FRONTIER,)
    assert nav.target_xy == GOAL and nav.excluded == [FRONTIER]


def test_a_frontier_reached_that_stays_a_frontier_is_left_out_of_later_decisions():
    grid, nav = office(), Navigator(GOAL, S)
    nav.update(grid, HERE, 0.0)
    decide(nav, "start", chosen("frontier", "C1", FRONTIER), 0.0)
    assert nav.update(grid, (6.0, 2.0), 1.0) is None
    # within planner.subgoal_reached_m of it, and the map beyond still unknown
    assert nav.update(grid, (11.7, 2.05), 2.0) == "frontier reached and still unseen beyond"
    assert nav.excluded == [FRONTIER]
    assert nav.ask("frontier reached and still unseen beyond", 2.0).exclude_xy == (FRONTIER,)


def test_a_frontier_seen_beyond_is_decided_again_and_not_left_out():
    nav = Navigator(GOAL, S)
    nav.update(office(), HERE, 0.0)
    decide(nav, "start", chosen("frontier", "C1", FRONTIER), 0.0)
    # the map grew past it: it is no longer a frontier
    assert nav.update(office(150), (6.0, 2.0), 1.0) == "subgoal no longer a frontier"
    assert nav.excluded == []


def test_a_target_the_trajectory_planner_cannot_reach_is_left_out():
    grid, nav = office(), Navigator(GOAL, S)
    nav.update(grid, HERE, 0.0)
    decide(nav, "start", chosen("frontier", "C1", FRONTIER), 0.0)
    nav.target_unreachable()
    assert nav.excluded == [FRONTIER]
    assert nav.update(grid, HERE, 1.0) == "subgoal reached or unreachable"


def test_a_decision_in_flight_applies_when_it_arrives_and_the_robot_keeps_its_target_meanwhile():
    grid, nav = office(), Navigator(GOAL, S)
    nav.update(grid, HERE, 0.0)
    decide(nav, "start", chosen("frontier", "C1", FRONTIER), 0.0)
    # at (6, 2) the map has grown past the frontier: a new decision, 2.5 s away
    grid = office(150)
    assert nav.update(grid, (6.0, 2.0), 1.0) == "subgoal no longer a frontier"
    request = decide(nav, "subgoal no longer a frontier", chosen("frontier", "C2", (14.95, 2.05)), 1.0, 2.5)
    assert nav.awaiting is request and request.arrives_s == 3.5
    assert nav.target_xy == FRONTIER and not nav.waiting  # it drives on meanwhile
    # the trigger still holds, but one decision is in flight at a time
    assert nav.update(grid, (6.5, 2.0), 2.0) is None
    assert nav.target_xy == FRONTIER
    nav.update(grid, (7.0, 2.0), 3.5)
    assert nav.awaiting is None and nav.target_xy == (14.95, 2.05)
    record = nav.log[-1]
    assert record["subgoal"]["label"] == "C2" and record["latency_s"] == 2.5 and record["applied_at_s"] == 3.5
    assert record["robot_xy"] == [6.0, 2.0] and record["asked_at_s"] == 1.0 and not record["superseded"]


def test_with_nothing_to_drive_to_the_robot_waits_for_the_decision():
    grid, nav = office(), Navigator(GOAL, S)
    nav.update(grid, HERE, 0.0)
    decide(nav, "start", chosen("projection", "P"), 0.0, latency_s=4.0)
    assert nav.waiting and nav.target_xy == GOAL
    with pytest.raises(VlmnavError, match="no delivered decision"):
        Navigator(GOAL, S).arrived(0.0)
    nav.arrived(4.0)
    assert not nav.waiting and nav.subgoal_kind == "projection" and nav.log[0]["applied_at_s"] == 4.0


def test_a_goal_reachable_through_known_space_is_driven_to_directly_superseding_the_decision_in_flight():
    nav = Navigator(GOAL, S)
    assert nav.update(office(), HERE, 0.0) == "start"
    in_flight = decide(nav, "start", chosen("projection", "P"), 0.0, latency_s=3.0)
    # the whole office is now known: the goal is reachable, no scorer needed
    assert nav.update(office(None), (4.0, 2.0), 1.0) is None
    assert nav.heading_for_goal and nav.target_xy == GOAL and nav.awaiting is None
    assert in_flight.record["superseded"] and in_flight.record["applied_at_s"] is None
    direct = nav.log[-1]
    assert direct["source"] == "direct" and direct["subgoal"]["label"] == "G" and direct["applied_at_s"] == 1.0
    assert direct["trigger"] == "goal reachable through known free space"
    # its arrival time passes: it stays superseded, and the robot never decides again
    assert nav.update(office(None), (4.5, 2.0), 3.0) is None
    assert nav.heading_for_goal and in_flight.record["applied_at_s"] is None
    assert nav.update(office(None), (5.0, 2.0), 3.0) is None  # never decides again


def test_a_decision_delivered_after_the_request_was_replaced_is_recorded_as_superseded():
    grid, nav = office(), Navigator(GOAL, S)
    nav.update(grid, HERE, 0.0)
    request = nav.ask("start", 0.0)
    nav.update(office(None), HERE, 0.5)  # the direct drive replaces it before it comes
    nav.deliver(request, chosen("frontier", "C1", FRONTIER), 0.7)
    assert request.record["superseded"] and request.record["subgoal"]["label"] == "C1"
    assert request.record["applied_at_s"] is None and nav.target_xy == GOAL


def test_a_decision_that_arrives_after_the_robot_left_its_view_is_dropped_and_asked_again():
    grid, nav = office(None), Navigator((18.0, 30.0), S)  # a goal beyond the map
    nav.update(grid, HERE, 0.0)
    request = decide(nav, "start", chosen("frontier", "C1", FRONTIER), 0.0, latency_s=14.0)
    far = (3.0 + S.planner.stale_after_m + 0.5, 2.0)
    # it arrives as the robot gets there: dropped, and the reason to decide holds still
    assert nav.update(grid, far, 14.0) == "start"
    assert request.record["superseded"] and request.record["applied_at_s"] is None
    assert "stale: the robot moved 12.5 m" in request.record["dropped"]
    assert nav.subgoal_xy is None and nav.awaiting is None
    # with the rule off, the same decision applies
    nav = Navigator((18.0, 30.0), S.updated(planner={"stale_after_m": None}))
    nav.update(grid, HERE, 0.0)
    decide(nav, "start", chosen("frontier", "C1", FRONTIER), 0.0, latency_s=14.0)
    nav.update(grid, far, 14.0)
    assert nav.target_xy == FRONTIER and "dropped" not in nav.log[0]


def test_closing_records_the_decision_in_flight_as_never_applied():
    grid, nav = office(), Navigator(GOAL, S)
    nav.update(grid, HERE, 0.0)
    request = decide(nav, "start", chosen("projection", "P"), 0.0, latency_s=9.0)
    nav.close()
    assert nav.awaiting is None and request.record["superseded"] and request.record["applied_at_s"] is None


def test_a_redecide_period_asks_again_on_time():
    settings = S.updated(planner={"redecide_period_s": 5.0})
    grid, nav = office(), Navigator(GOAL, settings)
    nav.update(grid, HERE, 0.0)
    decide(nav, "start", chosen("frontier", "C1", FRONTIER), 0.0)
    assert nav.update(grid, (4.0, 2.0), 4.9) is None
    assert nav.update(grid, (5.0, 2.0), 5.0) == "period"


def test_the_records_list_the_decisions_fields_then_why_and_when():
    grid, nav = office(), Navigator(GOAL, S)
    nav.update(grid, HERE, 0.0)
    decide(nav, "start", chosen("frontier", "C1", FRONTIER), 0.0)
    keys = list(nav.log[0])
    assert keys[0] == "subgoal" and "view" not in keys
    context = ["trigger", "robot_xy", "asked_at_s", "applied_at_s", "superseded"]
    assert keys[-5:] == context and keys.index("latency_s") < keys.index("trigger")


def test_bad_input_is_named():
    with pytest.raises(PoseError, match="goal"):
        Navigator((math.nan, 1.0), S)
    nav = Navigator(GOAL, S)
    with pytest.raises(VlmnavError, match="before the first update"):
        nav.ask("start", 0.0)
    with pytest.raises(PoseError, match="robot"):
        nav.update(office(), (math.inf, 2.0), 0.0)
