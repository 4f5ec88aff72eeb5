"""The offline structural scorer: rooms, corridors, dead ends and progress, from the view alone."""

import dataclasses
import inspect
import math
from dataclasses import replace

import numpy as np
import pytest

from vlmnav.candidates.view import build_planning_view
from vlmnav.errors import ConfigError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.maps.load import load_map
from vlmnav.perception.geodesic import GridGraph
from vlmnav.scoring.base import Scorer
from vlmnav.scoring.greedy import GreedyFrontierScorer
from vlmnav.scoring.offline import (
    FEATURE_NAMES,
    OfflineModel,
    OfflineScorer,
    candidate_evidence,
    candidate_features,
    complete_walls,
    doors_only,
    fit_belief_temperature,
    load_offline_model,
    opening_widths,
    remaining_routes,
    route_region,
    softmax_beliefs,
    unknown_beyond,
    walled_sides,
)
from vlmnav.scoring.oracle import OracleScorer
from vlmnav.settings import Settings, validate_settings
from vlmnav.sim.sensor import BeliefMap, RangeSensor


def seen_room_and_corridor():
    """What a robot at (8, 3) has observed (0.1 m cells, 30 x 20 m):

    * a corridor, y 2..4 m, known from its closed west end (x = 1) to x = 20 m and
      unknown beyond (it goes on east);
    * on its north side a room, x 9..14 m, y 4.1..8.9 m, behind a 1 m door at x 11..12:
      its walls are seen all round except a 1.4 m shadow in the north wall
      (x 11.5..12.9) and the corner behind it is unknown floor.

    The goal is at (20, 14), north-east: the room faces it.
    """
    s = np.full((300, 200), UNKNOWN, np.uint8)
    s[10:200, 20:40] = FREE  # corridor
    s[9:201, 19] = OCCUPIED  # south wall
    s[9:201, 40] = OCCUPIED  # north wall (the room's south wall)
    s[9, 19:41] = OCCUPIED  # west end
    s[110:120, 40] = FREE  # the door
    s[90:140, 41:89] = FREE  # the room
    s[89, 40:90] = s[140, 40:90] = OCCUPIED  # its west and east walls
    s[89:141, 89] = OCCUPIED  # its north wall
    s[115:129, 89] = UNKNOWN  # a shadow in the north wall
    s[115:140, 75:89] = UNKNOWN  # unseen floor behind it
    return Grid2D(s, 0.1)


ROBOT, GOAL = (8.0, 3.0), (20.0, 14.0)


def by_position(view):
    room = [c for c in view.candidates if c.world[1] > 4.2]
    east = [c for c in view.candidates if c.world[0] > 18.0 and c.world[1] < 4.2]
    return room, east


def test_the_corridor_beats_a_dead_end_room_that_faces_the_goal():
    view = build_planning_view(seen_room_and_corridor(), ROBOT, GOAL)
    room, east = by_position(view)
    assert room and len(east) == 1
    # By hand: the room's frontier is ~8 m from the robot and ~9 m in a straight line from
    # the goal (17 m), the corridor's end 12 m + 11 m (23 m): the greedy frontier cost
    # prefers the room, or K on the corridor's wall below it
    assert room[0].goal_cost_m == pytest.approx(17.8, abs=0.5)
    assert east[0].goal_cost_m == pytest.approx(23.0, abs=0.5)
    greedy = GreedyFrontierScorer().score(view)
    assert greedy.best_label(view) in {room[0].label, "K"}
    # ... but the room is closed once its shadow is taken as wall: out through the door
    # and east again, more than 30 m. The room gets little belief (its cost is some 17 m
    # above straight on's; at the beliefs' 4 m temperature, about e^-4: 2 %); the
    # corridor's end beats it.
    result = OfflineScorer().score(view)
    assert result.source == "offline"
    assert result.beliefs[room[0].label] < 0.03
    assert result.beliefs[east[0].label] > result.beliefs[room[0].label]
    # (the goal is in the window and the straight line to it meets the corridor's wall
    # first: K, straight on, whose estimated route also runs east through the corridor,
    # takes the rest: the bundled model adds 5 m to every other choice's cost)
    assert result.best_label(view) in {east[0].label, "K"}
    assert sum(result.beliefs.values()) == pytest.approx(1.0)
    assert [s.label for s in result.scores] == view.labels
    why_room = next(s for s in result.scores if s.label == room[0].label).justifications[0]
    assert why_room.startswith("room-like: walls on 3 sides")
    assert "m opening on the way" in why_room and "estimated route" in why_room
    why_east = next(s for s in result.scores if s.label == east[0].label).justifications[0]
    assert why_east.startswith("corridor-like: 2.")
    assert "from the goal" in why_east and "estimated route" in why_east
    # K's estimated route is the corridor's: it runs east through the corridor too
    ev = dict(zip(view.labels, candidate_evidence(view, Settings().offline), strict=True))
    k = view.candidate("K")
    assert k.geodesic_m + ev["K"].remaining_m == pytest.approx(
        east[0].geodesic_m + ev[east[0].label].remaining_m, abs=1.0
    )


def test_evidence_of_the_room_and_the_corridor():
    view = build_planning_view(seen_room_and_corridor(), ROBOT, GOAL)
    room, east = by_position(view)
    evidence = dict(zip(view.labels, candidate_evidence(view, Settings().offline), strict=True))
    r, e = evidence[room[0].label], evidence[east[0].label]
    # the room: reached through the 1 m door (1.1 m between wall-cell centres; on 0.2 m
    # cells 1.2 m, which passes 1.1 but not 1.3), three walls, almost no unknown left
    # beyond (the 1.4 m corner)
    assert r.opening_m == 1.1 and r.walled_sides == 3
    assert r.unknown_m2 < 3.0
    # the corridor's end: 2 m wide, nothing narrower on the way, unknown ahead (its walls
    # end where it does, so rays slip past them into the unknown: no more than 2 walled)
    assert e.opening_m >= 1.8 and e.walled_sides <= 2
    assert 1.6 <= e.width_m <= 2.8
    assert e.unknown_m2 > 20.0
    # routes: from the corridor's end on to the goal at least the straight 11 m; the room
    # must go back out through its door (~4 m) then ~15 m on
    assert e.remaining_m == pytest.approx(math.hypot(20.0 - 20.0, 14.0 - 3.0), abs=2.5)
    assert r.remaining_m > e.remaining_m + 4.0
    assert e.to_goal_m == pytest.approx(math.dist(east[0].world, GOAL))


def test_goal_in_the_room_lifts_the_room_penalty():
    # the same map, the goal now in the room's unseen corner: the room is where to go
    # (or straight on toward it, K, the corridor's wall below the room, 1.2 m away)
    view = build_planning_view(seen_room_and_corridor(), ROBOT, (13.0, 8.0))
    room, east = by_position(view)
    result = OfflineScorer().score(view)
    assert result.best_label(view) in {c.label for c in room} | {"K"}
    assert result.beliefs[room[0].label] > result.beliefs[east[0].label]


def seen_rooms():
    """What a robot at (4, 4) in a home has observed (0.1 m cells, 20 x 20 m): its own
    room, x 2..6, y 2..6 m, walled all round, with a 0.9 m door in the east wall (y
    3.5..4.4) and one in the north wall (x 3.5..4.4), and 1.4 m of floor seen through
    each into the next rooms. No corridor anywhere: the doors are the only ways on."""
    s = np.full((200, 200), UNKNOWN, np.uint8)
    s[20:60, 20:60] = FREE
    s[19, 19:61] = s[60, 19:61] = OCCUPIED
    s[19:61, 19] = s[19:61, 60] = OCCUPIED
    s[60, 35:44] = FREE
    s[61:75, 30:50] = FREE
    s[35:44, 60] = FREE
    s[30:50, 61:75] = FREE
    return Grid2D(s, 0.1)


def test_doors_only_is_seen_in_a_home_not_in_an_office():
    p = Settings().offline
    home = build_planning_view(seen_rooms(), (4.0, 4.0), (15.0, 15.0))
    evidence = candidate_evidence(home, p)
    # beyond each door one candidate, both reached through the 0.9 m door (1.0 m between
    # wall-cell centres: the 0.6 m width passes, 1.1 m does not): a frontier, and
    # straight on (P), where the way to the goal enters unknown space
    beyond = list(range(len(home.candidates)))
    assert sorted(c.kind for c in home.candidates) == ["frontier", "projection"]
    assert all(evidence[i].opening_m == 0.6 for i in beyond)
    assert home.candidate("P").kind == "projection"
    assert doors_only(home.candidates, evidence, p)
    office = build_planning_view(seen_room_and_corridor(), ROBOT, GOAL)
    assert not doors_only(office.candidates, candidate_evidence(office, p), p)
    # the door feature counts apart when doors are the only way on (a home's view)
    col = FEATURE_NAMES.index("door_x_only_doors")
    home_features = candidate_features(home, evidence, p)
    assert home_features[beyond, col].tolist() == [1.0, 1.0]
    office_features = candidate_features(office, candidate_evidence(office, p), p)
    assert not office_features[:, col].any()


def test_features_of_the_room_by_hand():
    view = build_planning_view(seen_room_and_corridor(), ROBOT, GOAL)
    room, east = by_position(view)
    p = Settings().offline
    evidence = candidate_evidence(view, p)
    features = candidate_features(view, evidence, p)
    i = view.labels.index(room[0].label)
    f, e = dict(zip(FEATURE_NAMES, features[i], strict=True)), evidence[i]
    # walled on 3 sides: a room, one side more than a corridor's two; reached through the
    # 1.1 m door (narrower than door_width_m 1.3); under 3 m^2 of unknown beyond, of the
    # 50 m^2 reference: nearly all pocket; 9 m from the goal, beyond goal_near_m (6 m)
    assert (f["room"], f["extra_walled_sides"], f["door"], f["opening_m"]) == (1.0, 1.0, 1.0, 1.1)
    assert f["openness"] == pytest.approx(e.unknown_m2 / 50.0) and f["openness"] < 0.06
    assert f["pocket"] == pytest.approx(1.0 - f["openness"])
    assert f["fade"] == 1.0 and f["room_x_fade"] == 1.0 and f["pocket_x_fade"] == f["pocket"]
    assert f["geodesic_m"] == room[0].geodesic_m and f["remaining_m"] == e.remaining_m
    # the robot at (8, 3), the goal at (20, 14): the room's frontier lies up and to the
    # right, the same general way
    rx, ry = room[0].world
    expected_cos = ((rx - 8) * 12 + (ry - 3) * 11) / (math.hypot(rx - 8, ry - 3) * math.hypot(12, 11))
    assert f["heading_cos"] == pytest.approx(expected_cos)
    assert f["projection"] == 0.0
    j = view.labels.index(east[0].label)
    assert features[j, FEATURE_NAMES.index("room")] == 0.0


def test_the_model_weighs_the_features_and_comes_from_settings(tmp_path):
    view = build_planning_view(seen_room_and_corridor(), ROBOT, GOAL)
    room, east = by_position(view)
    zero = OfflineModel(features=FEATURE_NAMES, weights=(0.0,) * len(FEATURE_NAMES), temperature_m=1.0)
    # a model that prices a room at 100 m: every room-like candidate's cost is its route + 100
    weights = [0.0] * len(FEATURE_NAMES)
    weights[FEATURE_NAMES.index("room")] = 100.0
    rooms_cost = zero.model_copy(update={"weights": tuple(weights)})
    base, _, evidence = OfflineScorer(model=zero).costs(view)
    priced, detours, _ = OfflineScorer(model=rooms_cost).costs(view)
    is_room = np.array([e.walled_sides >= 3 for e in evidence])
    assert np.allclose(detours, 100.0 * is_room) and np.allclose(priced - base, detours)
    # the model file named in the settings is the one used
    path = tmp_path / "rooms.json"
    path.write_text(rooms_cost.model_dump_json())
    scorer = OfflineScorer(Settings().updated(offline={"model": str(path)}))
    assert scorer.model == rooms_cost
    assert "expected detour +100.0 m" in next(
        s for s in scorer.score(view).scores if s.label == room[0].label
    ).justifications[0]


def test_a_broken_or_outdated_model_file_is_a_clear_error(tmp_path):
    missing = tmp_path / "none.json"
    with pytest.raises(ConfigError, match="cannot read the offline model .*none.json"):
        load_offline_model(missing)
    old = tmp_path / "old.json"
    old.write_text('{"features": ["geodesic_m"], "weights": [1.0], "temperature_m": 1.0}')
    with pytest.raises(ConfigError, match="(?s)old.json is not valid.*fit it again"):
        load_offline_model(old)
    assert load_offline_model().features == FEATURE_NAMES  # the bundled one fits this version


def observe(truth, xy):
    belief = BeliefMap(truth)
    belief.update(RangeSensor().scan(truth, xy))
    return belief


def test_willow_paper_start_agrees_with_the_oracle():
    truth = load_map("willow-2d")
    seen = observe(truth, (30.0, 10.0)).grid
    view = build_planning_view(seen, (30.0, 10.0), (36.0, 42.0))
    assert view.window.size_cells == 60 and len(view.candidates) >= 4
    result = OfflineScorer().score(view)
    routes = OracleScorer(truth).true_route_m(view)
    best = result.best_label(view)
    # the oracle's answer comes from the true map; the offline scorer's choice must be the
    # true best or within 2 m of it
    assert routes[best] <= min(routes.values()) + 2.0
    assert sum(result.beliefs.values()) == pytest.approx(1.0)
    for s in result.scores:
        assert s.belief >= 0.0
        assert "m from the robot" in s.justifications[0]


def test_belief_temperature_recovers_the_one_that_drew_the_outcomes():
    # 20 000 decisions among 2-5 candidates with random costs (some with no route: inf);
    # which one is the fastest is drawn from softmax(-cost / 3 m): the fit must find 3 m
    rng = np.random.default_rng(7)
    d, n = 20_000, 5
    costs = rng.uniform(0.0, 15.0, (d, n))
    costs[rng.random((d, n)) < 0.2] = np.inf
    costs[:, 0] = np.minimum(costs[:, 0], 20.0)  # every decision has a finite candidate
    p = softmax_beliefs(costs, 3.0)
    drawn = (rng.random((d, 1)) > np.cumsum(p, axis=1)).sum(axis=1)
    fastest = np.zeros((d, n), bool)
    fastest[np.arange(d), drawn] = True
    assert fit_belief_temperature(costs, fastest) == pytest.approx(3.0, rel=0.05)
    # rows are decisions: the 2-D softmax is the 1-D one per row
    assert np.allclose(p[17], softmax_beliefs(costs[17], 3.0))
    assert np.allclose(softmax_beliefs(np.full((2, 3), np.inf), 1.0), 1 / 3)
    with pytest.raises(ValueError, match="no decision has a fastest candidate"):
        fit_belief_temperature(np.array([[np.inf, 1.0]]), np.array([[True, False]]))


def test_the_bundled_beliefs_are_calibrated_not_one_hot():
    # the shipped temperature comes from calibrate_temperature (research/fit_offline.py):
    # on held-out decisions, top beliefs of 0.4-0.6 were right about half the time
    model = load_offline_model()
    assert model.temperature_m > 0.5  # the regret fit alone ran it to its 0.05 m floor
    held = model.fitted["beliefs"]["held_out"]
    assert held["nll_per_decision"] < held["nll_at_floor"]
    # expected calibration error of the top belief over the held-out decisions
    rows = held["reliability"]
    n = sum(r["decisions"] for r in rows)
    assert n == held["decisions"] > 1000
    ece = sum(r["decisions"] * abs(r["mean_top_belief"] - r["top_is_fastest"]) for r in rows) / n
    assert ece < 0.08


@pytest.mark.parametrize("which", ["structural", "learned"])
def test_the_ground_truth_cannot_reach_the_scorer(which):
    # The scorer is built from settings only and scores a planning view only.
    # (the models are weights only: an OfflineModel or a SubgoalModel holds numbers, no map)
    from vlmnav.scoring.learned.network import SubgoalModel
    from vlmnav.scoring.learned.scorer import LearnedScorer

    cls = OfflineScorer if which == "structural" else LearnedScorer
    assert list(inspect.signature(cls).parameters) == ["settings", "model"]
    assert set(OfflineModel.model_fields) == {"features", "weights", "temperature_m", "fitted"}
    assert [f.name for f in dataclasses.fields(SubgoalModel)] == ["spec", "layers", "weights", "temperature_m", "meta"]
    assert list(inspect.signature(cls.score).parameters) == ["self", "view"]
    scorer = cls()
    assert isinstance(scorer, Scorer) and scorer.name == {"structural": "offline", "learned": "learned"}[which]
    # Two different worlds that look the same from where the robot stands: the second is
    # the Willow office with every cell the sensor did not see turned into open floor.
    truth = load_map("willow-2d")
    belief = observe(truth, (30.0, 10.0))
    other = truth.states.copy()
    other[~belief.known] = FREE
    other_belief = observe(Grid2D(other, truth.resolution, truth.origin), (30.0, 10.0))
    assert not np.array_equal(other, truth.states)
    assert np.array_equal(belief.grid.states, other_belief.grid.states)
    a = scorer.score(build_planning_view(belief.grid, (30.0, 10.0), (36.0, 42.0)))
    b = scorer.score(build_planning_view(other_belief.grid, (30.0, 10.0), (36.0, 42.0)))
    assert [(s.label, s.belief, s.justifications) for s in a.scores] == [
        (s.label, s.belief, s.justifications) for s in b.scores
    ]
    # ... while the oracle, which holds the truth, tells the two worlds apart
    view = build_planning_view(belief.grid, (30.0, 10.0), (36.0, 42.0))
    true_a = OracleScorer(truth).true_route_m(view)
    true_b = OracleScorer(Grid2D(other, truth.resolution, truth.origin)).true_route_m(view)
    assert true_a != true_b


def test_no_candidates_is_a_fallback_not_an_error():
    view = build_planning_view(seen_room_and_corridor(), ROBOT, GOAL)
    result = OfflineScorer().score(replace(view, candidates=()))
    assert result.scores == [] and result.fallback_reason == "no candidates"


def test_settings_are_validated():
    with pytest.raises(ConfigError, match="multiple of 4"):
        validate_settings({"offline": {"enclosure_rays": 30}})
    # without the detour model the scorer is a route estimate: still better than greedy
    # on the closed room, which seen walls already rule out
    zero = OfflineModel(features=FEATURE_NAMES, weights=(0.0,) * len(FEATURE_NAMES), temperature_m=2.0)
    view = build_planning_view(seen_room_and_corridor(), ROBOT, GOAL)
    room, east = by_position(view)
    assert OfflineScorer(model=zero).score(view).best_label(view) not in {c.label for c in room}


# -- the features on small arrays, expected values by hand ----------------------------


def test_wall_completion_closes_shadows_in_walls_not_corridors():
    s = np.full((30, 12), FREE, np.uint8)
    s[:, 0] = s[:, 11] = OCCUPIED  # a corridor along x, 10 cells wide
    s[10:14, 11] = UNKNOWN  # a 4-cell shadow in its north wall
    s[20:, 1:11] = UNKNOWN  # floor not seen yet between seen walls
    inferred = complete_walls(s, 5)
    assert inferred[10:14, 11].all()
    assert not inferred[20:, 1:11].any()
    wide = s.copy()
    wide[5:16, 11] = UNKNOWN  # an 11-cell gap is more than 5: a passage, kept open
    assert not complete_walls(wide, 5)[5:16, 11].any()


def test_walled_sides_and_unknown_beyond():
    # 8 rays, 2 per side (east, north, west, south)
    assert walled_sides(np.array([2, 2, 2, 2, 2, 2, 2, 2.0]), 3) == 4
    assert walled_sides(np.array([9, 2, 2, 2, 2, 9, 2, 2.0]), 3) == 2  # open east and west
    walls = np.zeros((20, 20), bool)
    walls[10:, 8] = True  # a seen wall through the unknown, from x = 10 on
    unknown = np.zeros((20, 20), bool)
    unknown[10:, :] = True
    unknown &= ~walls
    # from (9, 4) every unknown cell within 5 is reachable (around the wall's end at x = 9)
    expected = sum(
        1 for x in range(10, 15) for y in range(20) if y != 8 and (x - 9) ** 2 + (y - 4) ** 2 <= 25
    )
    assert unknown_beyond(~walls, unknown, (9, 4), 5) == expected
    walls[9, 5:] = True  # close the way round: only the side y < 8 is left
    expected = sum(
        1 for x in range(10, 15) for y in range(8) if (x - 9) ** 2 + (y - 4) ** 2 <= 25
    )
    assert unknown_beyond(~walls, unknown, (9, 4), 5) == expected
    assert unknown_beyond(~walls, unknown, (2, 2), 5) == 0  # known space, no unknown near


def test_opening_widths_find_the_door():
    # 0.05 m cells: a 2 m corridor (wall centres 2.05 m apart) and a 0.9 m door off it
    free = np.ones((200, 120), bool)
    free[:, 0] = free[:, 41] = False
    free[:, 41:] = False
    free[100:118, 41] = True  # 18 cells = 0.9 m
    free[90:130, 42:100] = True  # the room behind it
    widths = opening_widths(free, ~free, (20, 20), [(180, 20), (110, 70)], (0.6, 0.9, 1.2, 1.8), 0.05)
    assert widths.tolist() == [1.8, 0.9]


def test_route_costs_make_unknown_space_dearer():
    # Unknown blocks charged three times their length. The corridor's end leads on through
    # unknown space only (by hand, the straight 11 m north): its remaining route triples. The
    # room's goes back out through known space to the same place, then the same way on, so it
    # grows by the same twice-11 m. Unit costs change nothing.
    view = build_planning_view(seen_room_and_corridor(), ROBOT, GOAL)
    room, east = by_position(view)
    p = Settings().offline
    unknown = route_region(view, p.region_m).grid.states == UNKNOWN
    plain = dict(zip(view.labels, candidate_evidence(view, p), strict=True))
    ones = dict(zip(view.labels, candidate_evidence(view, p, np.ones(unknown.shape)), strict=True))
    dear = dict(zip(view.labels, candidate_evidence(view, p, np.where(unknown, 3.0, 1.0)), strict=True))
    assert ones == plain
    e, r = east[0].label, room[0].label
    assert plain[e].remaining_m == pytest.approx(11.0, abs=1.0)
    assert dear[e].remaining_m == pytest.approx(3 * plain[e].remaining_m, rel=0.05)
    growth = dear[e].remaining_m - plain[e].remaining_m
    assert dear[r].remaining_m - plain[r].remaining_m == pytest.approx(growth, abs=1.5)


def test_a_goal_walled_off_inside_the_region_is_reached_the_way_round():
    # The goal (12, 35) lies 7 m east of the robot (5, 40), behind a seen wall (x = 7.1 m)
    # that runs from y = 5 to 75 m, past both ends of the square the routes are estimated
    # on (y 16.8..52.8 m): no way to the goal inside it. The robot's corridor (x 3..7 m,
    # seen y 32..50 m) goes on north into unknown space; a door in its west wall at
    # y = 40 m leads into a room seen walled all round. Both ways leave the region.
    s = np.full((400, 800), UNKNOWN, np.uint8)
    s[30:70, 320:500] = FREE  # the corridor
    s[29, 319:500] = OCCUPIED  # its west wall
    s[71, 50:750] = OCCUPIED  # the east wall, y 5..75 m
    s[29:72, 319] = OCCUPIED  # the corridor's south end
    s[4:29, 379] = s[4:29, 421] = OCCUPIED  # the room's walls (x 0.4..2.9, y 37.9..42.1)
    s[4, 379:422] = OCCUPIED
    s[5:29, 380:421] = UNKNOWN
    s[20:29, 385:415] = FREE  # the part of its floor seen through the door
    s[29, 395:405] = FREE  # the door
    view = build_planning_view(Grid2D(s, 0.1), (5.0, 40.0), (12.0, 35.0))
    p = Settings().offline
    assert route_region(view, p.region_m).world_bounds()[2:] == pytest.approx([16.8, 52.8])
    evidence = dict(zip(view.labels, candidate_evidence(view, p), strict=True))
    end = next(c.label for c in view.candidates if c.world[1] > 49.0)
    room = next(c.label for c in view.candidates if c.world[0] < 3.0)
    # By hand, on the region's 0.4 m blocks (8-connected steps): from the corridor's end
    # (block (29, 82)) out through the top row at (33, 89), 7 + 4 (sqrt 2 - 1) blocks =
    # 3.46 m; across the wall's end to (35, 89), 0.8 m; back in and down through the
    # unknown space east of the wall to the goal's block (47, 45), 44 + 12 (sqrt 2 - 1)
    # blocks = 19.59 m: 23.85 m.
    assert evidence[end].remaining_m == pytest.approx(23.85, abs=0.01)
    # The room's way round goes back out of its door to the corridor's end, about
    # hypot(3, 10) = 10.4 m further.
    assert evidence[room].remaining_m - evidence[end].remaining_m == pytest.approx(10.4, abs=1.5)
    result = OfflineScorer().score(view)
    assert result.best_label(view) == end and result.beliefs[end] > 0.9
    assert "estimated route" in next(s for s in result.scores if s.label == room).justifications[0]


@pytest.mark.parametrize("door", ["east", "north", "west", "south"])
def test_sides_are_named_by_their_compass_direction(door):
    from vlmnav.scoring.offline import cast_rays, open_sides, ray_offsets

    offsets, reach = ray_offsets(32, 14), 12.5
    # a corridor along x (walls at y = 10 and 16), then one along y: open at both ends
    b = np.zeros((60, 30), bool)
    b[:, 10] = b[:, 16] = True
    assert open_sides(cast_rays(b, (30, 13), offsets), reach) == ["east", "west"]
    assert open_sides(cast_rays(b.T.copy(), (13, 30), offsets), reach) == ["north", "south"]
    # a 14 x 14 room (walls x = 20, 33 and y = 20, 33) with a door in one wall
    b = np.zeros((60, 60), bool)
    b[20, 20:34] = b[33, 20:34] = b[20:34, 20] = b[20:34, 33] = True
    wall = {"west": (20, slice(25, 29)), "east": (33, slice(25, 29)),
            "south": (slice(25, 29), 20), "north": (slice(25, 29), 33)}[door]
    b[wall] = False
    rays = cast_rays(b, (26, 26), offsets)
    assert open_sides(rays, reach) == [door] and walled_sides(rays, reach) == 3


def test_route_estimates_are_the_best_exit_over_the_border():
    # expected by enumeration: min over facing border blocks of d(source, b) + |b - goal|
    from vlmnav.perception.window import MapWindow

    rng = np.random.default_rng(7)
    for _ in range(60):
        n = int(rng.integers(6, 16))
        free = rng.random((n, n)) < 0.75
        region = MapWindow(Grid2D(np.full((n, n), FREE, np.uint8), 1.0), 1, (0, 0))
        graph = GridGraph(free)
        sources = [tuple(int(v) for v in c) for c in np.argwhere(free)[:3]]
        goal = (n + 4.3, float(rng.uniform(0, n)))  # east of the region: its east side faces it
        got = remaining_routes(graph, region, goal, sources)
        for s, value in zip(sources, got, strict=True):
            d = graph.distances([s])[-1]  # the east border column
            ys = np.flatnonzero(free[-1])
            best = min((d[y] + math.hypot(goal[0] - (n - 0.5), goal[1] - (y + 0.5)) for y in ys), default=np.inf)
            assert value == pytest.approx(best) if math.isfinite(best) else math.isinf(value)


def test_wall_completion_bridges_gaps_up_to_its_length_and_no_more():
    for gap_cells, longest in ((2, 2), (4, 4), (5, 4), (8, 8)):
        bridged = []
        for g in range(1, 12):
            s = np.full((40, 7), FREE, np.uint8)
            s[:, 0] = s[:, 6] = OCCUPIED
            s[10 : 10 + g, 6] = UNKNOWN
            if complete_walls(s, gap_cells)[10 : 10 + g, 6].all():
                bridged.append(g)
        assert bridged == list(range(1, longest + 1))
