"""Simulated episodes: the paper route, real buildings, sensing, cadence, budgets, bad input."""

import math

import numpy as np
import pytest

from vlmnav.candidates.model import Candidate
from vlmnav.errors import PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, VoxelGrid
from vlmnav.maps.load import list_bundled_maps
from vlmnav.planner.decision import Decision
from vlmnav.planner.planner import Planner
from vlmnav.scoring.greedy import GreedyFrontierScorer
from vlmnav.settings import Settings
from vlmnav.sim.episode import EpisodeRun, run_episode
from vlmnav.sim.planners import SubgoalPlanner, make_sim_planner
from vlmnav.sim.procedural import sample_start_goal
from vlmnav.sim.results import EpisodeResult, load_episode_log, save_episode_log
from vlmnav.sim.worlds import load_world, world_from_map

S = Settings()


def crossed_occupied(grid: Grid2D, path_xy, step=0.002) -> int:
    """How many points, sampled every 2 mm along the path, lie in an occupied cell."""
    xy = np.asarray(path_xy, float)
    bad = 0
    for p0, p1 in zip(xy[:-1], xy[1:], strict=True):
        n = max(int(math.dist(p0, p1) / step), 1)
        pts = p0 + np.linspace(0, 1, n + 1)[:, None] * (p1 - p0)
        cells = np.floor((pts - np.asarray(grid.origin)) / grid.resolution).astype(int)
        bad += int(np.count_nonzero(grid.states[cells[:, 0], cells[:, 1]] == OCCUPIED))
    return bad


def office_with_sealed_room() -> Grid2D:
    """20 x 10 m at 0.1 m: an L of corridors 2 m wide, walled, and a sealed 3 x 3 m room
    (free inside, no door) beside the corridor.

    corridor A: x 1..19, y 1..3 (cells 10..190, 10..30); corridor B: x 17..19, y 3..9.
    sealed room: x 5..8, y 5..8 (cells 50..80, 50..80), walls one cell thick around it.
    """
    s = np.full((200, 100), OCCUPIED, np.uint8)
    s[10:190, 10:30] = FREE
    s[170:190, 30:90] = FREE
    s[50:80, 50:80] = FREE
    return Grid2D(s, 0.1)


@pytest.fixture(scope="module")
def office():
    return world_from_map("office", office_with_sealed_room(), S)


@pytest.fixture(scope="module")
def willow():
    return load_world("willow", S)


# -- the paper route ----------------------------------------------------------


def test_paper_route_optimal_dynus_and_oracle(willow):
    """Willow Garage 3D, (30, 10) -> (36, 42): the optimum is 35.5 +- 1 m (README of the map),
    DYNUS alone reaches the goal, the oracle needs at most 1.05 x the optimum."""
    assert willow.is_3d and isinstance(willow.truth, VoxelGrid)
    dynus = run_episode(willow, (30, 10), (36, 42), "dynus", S, seed=0)
    assert dynus.optimal_length_m == pytest.approx(35.5, abs=1.0)
    assert dynus.success, dynus.reason
    # at least the optimum (minus the taut optimum's slack); DYNUS's paper value is 42 +- 3.2 m
    assert 0.98 * dynus.optimal_length_m < dynus.path_length_m < 48.0
    assert crossed_occupied(willow.truth_2d, dynus.path_xy) == 0
    oracle = run_episode(willow, (30, 10), (36, 42), make_sim_planner("oracle", S, willow), S, seed=0)
    assert oracle.success, oracle.reason
    assert oracle.path_length_m <= 1.05 * oracle.optimal_length_m
    assert oracle.decisions >= 1 and oracle.vlm_calls == 0
    assert crossed_occupied(willow.truth_2d, oracle.path_xy) == 0
    # timing: at 1 m/s the travel time is at least the length, and speeds respect the limit
    assert dynus.travel_time_s >= dynus.path_length_m
    assert max(dynus.trajectory["speed"]) <= S.motion.max_velocity + 1e-6


# -- real buildings -----------------------------------------------------------


DEV_MAPS = [m.name for m in list_bundled_maps() if m.path.startswith("dev/")]


def test_dev_maps_executed_paths_never_cross_walls():
    """Every bundled real building: one sampled route, dynus and greedy-frontier, each
    executed segment sampled every 2 mm against the ground truth. Episodes are capped at
    80 cycles (40 m) to bound the test's time; the check covers whatever was driven."""
    settings = S.updated(sim={"max_steps": 80})
    assert len(DEV_MAPS) == 17
    driven = 0.0
    for name in DEV_MAPS:
        world = load_world(name, settings)
        start, goal = sample_start_goal(world, np.random.default_rng(7), min_geodesic_m=6.0)
        for planner in ("dynus", "greedy-frontier"):
            r = run_episode(world, start, goal, planner, settings, seed=1)
            assert r.reason, (name, planner)
            assert crossed_occupied(world.truth_2d, r.path_xy) == 0, (name, planner, r.reason)
            driven += r.path_length_m
    assert driven > 17 * 2 * 5.0  # the robots did drive


# -- sensing: the planner's map holds only what the sensor saw ------------------


class SpyPlanner(SubgoalPlanner):
    """Greedy frontier planner that keeps a copy of every map it is given."""

    def __init__(self, settings):
        super().__init__("spy", Planner(settings, scorer=GreedyFrontierScorer()))
        self.maps = []

    def decide(self, belief, robot_xy, goal_xy, exclude_xy=()):
        self.maps.append(belief.states.copy())
        return super().decide(belief, robot_xy, goal_xy, exclude_xy)


def test_planner_map_holds_only_what_the_sensor_saw(office):
    spy = SpyPlanner(S)
    r = run_episode(office, (2.0, 2.0), (18.0, 8.0), spy, S, seed=0)
    assert r.success, r.reason
    assert spy.maps, "the planner was asked at least once"
    poses = np.array([[p[1], p[2]] for p in r.poses])
    g = office.truth_2d
    for states in spy.maps:
        # the sealed room's inside is never seen: no ray reaches it
        assert np.all(states[51:79, 51:79] == UNKNOWN)
        # every known cell is within the sensor's range of a pose the robot sensed from
        known = np.argwhere(states != UNKNOWN)
        centres = np.asarray(g.origin) + (known + 0.5) * g.resolution
        nearest = np.min(np.linalg.norm(centres[:, None, :] - poses[None, ::4, :], axis=2), axis=1)
        assert nearest.max() <= S.sensor.range_m + 2.0 + 1e-9  # poses thinned: 4 cycles = 2 m
        # and what is known agrees with the truth (no noise configured)
        assert np.array_equal(states[states != UNKNOWN], g.states[states != UNKNOWN])


# -- reproducibility ------------------------------------------------------------


def test_same_seed_same_episode_other_seed_other_episode(office):
    noisy = S.updated(sensor={"range_noise_m": 0.05, "dropout": 0.2}, sim={"start_jitter_m": 0.4})
    a = run_episode(office, (2.0, 2.0), (18.0, 8.0), "greedy-frontier", noisy, seed=11)
    b = run_episode(office, (2.0, 2.0), (18.0, 8.0), "greedy-frontier", noisy, seed=11)
    c = run_episode(office, (2.0, 2.0), (18.0, 8.0), "greedy-frontier", noisy, seed=12)
    assert a.success and b.success and c.success
    assert a.path_xy == b.path_xy and a.start_actual == b.start_actual
    assert [d["subgoal"] for d in a.decision_log] == [d["subgoal"] for d in b.decision_log]
    assert a.start_actual != c.start_actual and a.path_xy != c.path_xy
    assert math.dist(a.start_actual, (2.0, 2.0)) <= 0.4


# -- decisions: direct drive, blocking and non-blocking -------------------------


class SlowGreedy(GreedyFrontierScorer):
    """The greedy scorer reporting a model latency of 50 ms, as a VLM reports its own."""

    def __init__(self):
        super().__init__()
        self.calls = 0

    def score(self, view):
        self.calls += 1
        result = super().score(view)
        result.model_latency_s = 0.05
        return result


def test_goal_in_sight_is_driven_to_directly_without_scoring():
    s = np.full((120, 80), OCCUPIED, np.uint8)
    s[5:115, 5:75] = FREE  # one open hall: the goal is seen from the start
    world = world_from_map("hall", Grid2D(s, 0.1), S)
    scorer = SlowGreedy()
    # the goal is 8.06 m away, within the sensor's 10 m
    r = run_episode(world, (1.0, 1.0), (8.0, 5.0), SubgoalPlanner("slow", Planner(S, scorer=scorer)), S)
    assert r.success
    assert scorer.calls == 0 and r.vlm_calls == 0
    assert [d["source"] for d in r.decision_log] == ["direct"]
    assert r.wait_time_s == 0.0
    # straight across the hall: the length is the distance, hypot(7, 4) = 8.06 m
    assert r.path_length_m == pytest.approx(math.hypot(7.0, 4.0), abs=0.05)


def test_blocking_waits_for_every_decision_non_blocking_drives_on(office):
    runs = {}
    for blocking in (True, False):
        settings = S.updated(planner={"blocking": blocking})
        scorer = SlowGreedy()
        planner = SubgoalPlanner("slow", Planner(settings, scorer=scorer))
        r = run_episode(office, (2.0, 2.0), (18.0, 8.0), planner, settings, seed=0)
        assert r.success, r.reason
        asked = [d for d in r.decision_log if d["source"] != "direct"]
        assert len(asked) == scorer.calls >= 2
        assert all(d["latency_s"] >= 0.05 for d in asked)
        runs[blocking] = (r, asked)
    blocked, asked = runs[True]
    # blocking: the robot waited exactly the decisions' latencies, each applied when asked + latency
    assert blocked.wait_time_s == pytest.approx(sum(d["latency_s"] for d in asked))
    for d in asked:
        assert d["applied_at_s"] == pytest.approx(d["asked_at_s"] + d["latency_s"])
    free, asked = runs[False]
    # non-blocking: decisions arrive no earlier than their latency, and the robot waits
    # less than all of them (it only waits when it has no subgoal to drive to)
    for d in asked:
        if d["applied_at_s"] is not None:
            assert d["applied_at_s"] >= d["asked_at_s"] + d["latency_s"] - 1e-9
    assert free.wait_time_s < sum(d["latency_s"] for d in asked)
    # the simulated time is the timed path's and the waiting (and any cycle that stood still)
    for r in (blocked, free):
        assert r.wait_time_s + r.travel_time_s <= r.sim_time_s <= r.wait_time_s + r.travel_time_s + 1.0


def test_the_robot_stops_where_it_waits_and_the_budget_counts_the_timed_path():
    # a straight 10 m run along a 6 m wide box: 11 s under the limits (1 s to reach
    # 1 m/s over 0.5 m, 9 s at it, 1 s to stop)
    s = np.full((200, 60), FREE, np.uint8)
    s[[0, -1], :] = s[:, [0, -1]] = OCCUPIED
    box = world_from_map("box", Grid2D(s, 0.1))
    r = run_episode(box, (2.0, 3.0), (12.0, 3.0), "dynus", S, seed=0)
    assert r.success and r.path_length_m == pytest.approx(10.0, abs=0.01)
    assert r.travel_time_s == pytest.approx(11.0, abs=0.01) and r.sim_time_s == pytest.approx(r.travel_time_s)
    # ... so a 10.5 s budget is not enough, though 10.5 s at full speed would be; nor is
    # a 5 s budget, which ends the run before 5 m
    late = run_episode(box, (2.0, 3.0), (12.0, 3.0), "dynus", S.updated(sim={"max_sim_time_s": 10.5}), seed=0)
    assert not late.success and late.reason.startswith("time budget: 10.5 s")
    short = run_episode(box, (2.0, 3.0), (12.0, 3.0), "dynus", S.updated(sim={"max_sim_time_s": 5.0}), seed=0)
    assert short.reason.startswith("time budget") and short.path_length_m < 5.0 - 0.3
    # waiting 5 s for each decision, the robot stands still: its trajectory comes to rest
    # where it waited, and each stop costs time (about 1 s to stop and start again)
    waits = S.updated(planner={"blocking": True}, sim={"decision_latency_s": 5.0})
    house = load_world("procedural:3:24x16", waits)
    greedy = SubgoalPlanner("greedy", Planner(waits, scorer=GreedyFrontierScorer()))
    r = run_episode(house, (0.55, 4.45), (19.95, 9.95), greedy, waits, seed=7)
    asked = [d for d in r.decision_log if d["latency_s"] > 0]
    assert r.success and asked and r.wait_time_s == pytest.approx(5.0 * len(asked))
    t, xy, speed = (np.asarray(r.trajectory[k]) for k in ("t", "xy", "speed"))
    for d in asked:
        at = np.flatnonzero(np.hypot(*(xy - d["robot_xy"]).T) < 1e-6)
        assert at.size and speed[at].min() == 0.0
    assert r.sim_time_s == pytest.approx(r.travel_time_s + r.wait_time_s, abs=1e-6)
    # by hand: under these limits a run from rest to rest takes 1 s more than its length
    # at 1 m/s (when it is over 1 m long), so each stop on the way costs 1 s, less where
    # the robot slowed for a corner anyway; the corners cost a little more
    stops_on_the_way = len({tuple(d["robot_xy"]) for d in asked} - {(0.55, 4.45)})
    assert stops_on_the_way >= 5
    extra = r.travel_time_s - r.path_length_m - 1.0
    assert 0.8 * stops_on_the_way <= extra <= 1.0 * stops_on_the_way + 2.0


# -- budgets and bad input --------------------------------------------------------


@pytest.mark.parametrize(
    "sim, start_of_reason",
    [
        ({"max_steps": 5}, "step budget"),
        ({"max_sim_time_s": 2.0}, "time budget"),
        ({"stuck_steps": 3, "stuck_radius_m": 50.0}, "stuck"),
    ],
)
def test_budgets_end_episodes_with_their_reason(office, sim, start_of_reason):
    r = run_episode(office, (2.0, 2.0), (18.0, 8.0), "dynus", S.updated(sim=sim), seed=0)
    assert not r.success and r.reason.startswith(start_of_reason)
    assert r.spl == 0.0 and r.ratio is None


def test_bad_poses_raise_and_unreachable_goal_fails_with_reason(office):
    with pytest.raises(PoseError, match="inside a wall"):
        run_episode(office, (0.5, 0.5), (18.0, 8.0), "dynus", S)
    with pytest.raises(PoseError, match="outside the map"):
        run_episode(office, (2.0, 2.0), (25.0, 8.0), "dynus", S)
    with pytest.raises(PoseError, match="robot radius"):
        run_episode(office, (2.0, 1.1), (18.0, 8.0), "dynus", S)
    r = run_episode(office, (2.0, 2.0), (6.5, 6.5), "dynus", S)  # inside the sealed room
    assert not r.success and r.reason.startswith("goal unreachable")
    assert r.steps == 0 and r.path_length_m == 0.0 and r.optimal_length_m is None


def test_a_5_cm_map_extruded_to_3d_takes_off_seeing_its_own_column():
    # houseexpo_5c4be780 (5 cm) with 2.5 m walls and the 3D LiDAR: take-off scans every
    # 20 cm left every other pair of voxel layers near the robot unseen, so its own column
    # stayed unknown in the 2D map and no planner moved at all (stuck after 0 m)
    s3 = S.updated(sim={"extrude_height_m": 2.5})
    world = load_world("houseexpo_5c4be780", s3)
    assert world.is_3d and world.truth.resolution == 0.05
    r = run_episode(world, (18.275, 10.825), (8.025, 5.775), "dynus", s3, seed=901914641)
    # this pair's last metres run through the LiDAR's vertical blind zone: 2.4 m short of
    # the goal the way on entered cells beside the robot that no scan from farther off had
    # seen, and the robot, which drives known-free cells only, stood there until "stuck".
    # It now looks around (motion.look_around_m) and sees them.
    assert r.success, r.reason
    assert r.path_length_m < 1.15 * r.optimal_length_m
    assert crossed_occupied(world.truth_2d, r.path_xy) == 0
    stands = s3.updated(motion={"look_around_m": None})
    r = run_episode(world, (18.275, 10.825), (8.025, 5.775), "dynus", stands, seed=901914641)
    assert r.reason.startswith("stuck") and math.dist(r.path_xy[-1], (8.025, 5.775)) > 2.0


def test_a_frontier_reached_and_still_unseen_beyond_is_not_chosen_again():
    # houseexpo_20ec9ec7 extruded to 3D: greedy-frontier reached a frontier 0.6 m from
    # where it then turned for the goal, whose cells beyond lay in the LiDAR's blind zone;
    # each cycle it chose that frontier again and swung back to it, until "stuck" (31.5 m
    # for an optimum of 9.6 m). A frontier reached that is still a frontier is left out.
    s3 = S.updated(sim={"extrude_height_m": 2.5})
    world = load_world("houseexpo_20ec9ec7", s3)
    r = run_episode(world, (22.425, 8.075), (26.825, 2.125), "greedy-frontier", s3, seed=2856642192)
    assert r.success, r.reason
    assert r.path_length_m < 1.5 * r.optimal_length_m
    triggers = [d["trigger"] for d in r.decision_log]
    assert "frontier reached and still unseen beyond" in triggers


def test_a_goal_only_the_fine_optimum_reaches_fails_at_once_with_its_reason():
    # willow_garage (2D, 5 cm): this pair's only way passes a gap a robot of radius
    # 0.3 m fits through on the fine map (the optimum, 31 m) but a 0.2 m local map (DYNUS's;
    # the default local map is the robot's own, which passes every gap the optimum does)
    # closes. Driven, every planner, the oracle too, stopped after 7-13 m with "the target
    # is walled off in the robot's map", which blamed the wrong map.
    coarse = S.updated(motion={"local_resolution_m": 0.2})
    world = load_world("willow_garage", coarse)
    start, goal = (45.575, 29.375), (42.575, 11.625)
    assert run_episode(world, start, goal, "dynus", S, seed=0).success
    for planner in ("dynus", "offline"):
        r = run_episode(world, start, goal, planner, coarse, seed=0)
        assert not r.success and r.reason.startswith("goal unreachable for the local planner")
        assert r.steps == 0 and r.path_length_m == 0.0
        assert r.optimal_length_m == pytest.approx(31.0, abs=0.5)


# -- results and logs ---------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".json", ".jsonl"])
def test_episode_log_round_trips(office, tmp_path, suffix):
    r = run_episode(office, (2.0, 2.0), (18.0, 8.0), "greedy-frontier", S, seed=0)
    path = save_episode_log(r, tmp_path / f"episode{suffix}")
    back = load_episode_log(path)
    assert back == EpisodeResult.from_dict(r.to_dict())
    assert back.summary() == r.summary()
    assert back.decision_log and "candidates" in back.decision_log[0]
    assert len(back.trajectory["t"]) == len(back.trajectory["speed"]) == len(back.trajectory["xy"])
    # SPL by hand: success * optimal / max(actual, optimal)
    assert back.spl == pytest.approx(r.optimal_length_m / max(r.path_length_m, r.optimal_length_m))
    # the optimum's vertices, from the start to the goal, as long as its length
    best = np.asarray(back.optimal_xy)
    assert best[0] == pytest.approx(r.start_actual) and best[-1] == pytest.approx(r.goal)
    assert np.linalg.norm(np.diff(best, axis=0), axis=1).sum() == pytest.approx(r.optimal_length_m)


def test_fixed_simulated_latency_applies_to_every_decision(office):
    settings = S.updated(sim={"decision_latency_s": 0.2})
    r = run_episode(office, (2.0, 2.0), (18.0, 8.0), "greedy-frontier", settings, seed=0)
    asked = [d for d in r.decision_log if d["source"] != "direct"]
    assert asked and all(d["latency_s"] == 0.2 for d in asked)
    assert r.decision_latency_mean_s == pytest.approx(0.2)


def test_a_stalled_subgoal_is_given_up_instead_of_oscillating_until_stuck():
    # procedural office 2029 (a tuning seed): heading straight on, the DYNUS-like local
    # planner swings between two ways round a wall near (25.1, 16.5); DYNUS alone and a
    # high-level planner that never gives up stay there until the stuck detector ends it
    start, goal, seed = (17.15, 6.85), (33.15, 11.45), 3063525791
    runs = {}
    for stall in (None, 12):
        s = S.updated(sim={"stall_steps": stall})
        runs[stall] = run_episode(load_world("procedural:2029", s), start, goal, "greedy-frontier", s, seed=seed)
    assert runs[None].reason.startswith("stuck: the robot stayed within 1 m of (")
    stuck_at = [float(v) for v in runs[None].reason.split("(")[1].split(")")[0].split(",")]
    assert math.dist(stuck_at, (25.1, 16.5)) < 0.5
    log = runs[12].decision_log
    stalls = [i for i, d in enumerate(log) if d["trigger"] == "no progress toward the subgoal"]
    assert runs[12].success and len(stalls) == 1
    # the decision taken then leaves out the place given up (candidates.exclude_radius_m)
    given_up = log[stalls[0] - 1]["subgoal"]["world"]
    assert all(math.dist(c["world"], given_up) > 1.0 for c in log[stalls[0]]["candidates"])


def chosen(kind: str, label: str, known_way_out: bool = False) -> Decision:
    """A decision for one candidate at (10.05, 2.05), in the office's first corridor."""
    c = Candidate(label, kind, (100, 20), (10.05, 2.05), (0, 0), 7.0, 16.0, known_way_out=known_way_out)
    return Decision(subgoal_xy=c.world, label=label, source="offline", subgoal=c, candidates=[c])


class Scripted(SubgoalPlanner):
    """The greedy frontier planner, but its first decisions are given."""

    def __init__(self, first: list):
        super().__init__("scripted", Planner(S, scorer=GreedyFrontierScorer()))
        self.first, self.calls = list(first), 0

    def decide(self, belief, robot_xy, goal_xy, exclude_xy=()):
        self.calls += 1
        return self.first.pop(0) if self.first else super().decide(belief, robot_xy, goal_xy, exclude_xy)


def test_heading_for_the_goal_without_a_candidate_asks_again_each_cycle(office):
    # a planner that offers no candidate hands the local planner the goal (what DYNUS
    # alone does), but the map grows: it is asked again each cycle, not never again
    none = Decision(subgoal_xy=(18.0, 8.0), label="", source="fallback", fallback_reason="no candidate")
    planner = Scripted([none] * 3)
    r = run_episode(office, (3.0, 2.0), (18.0, 8.0), planner, S)
    triggers = [d["trigger"] for d in r.decision_log]
    assert triggers[:4] == ["start"] + ["no candidate in view"] * 3
    assert planner.calls >= 4 and r.success


def test_a_known_way_out_is_driven_to_not_headed_past(office):
    # straight on out of a window without frontiers is a place on a known way: the
    # local planner is sent there, and the planner asked again once it is reached;
    # straight on at a frontier is a direction: the local planner heads for the goal and
    # the planner is asked again each cycle
    out = run_episode(office, (3.0, 2.0), (18.0, 8.0), Scripted([chosen("projection", "P", True)]), S)
    reached = out.decision_log[1]
    assert reached["trigger"] == "subgoal reached"
    assert math.dist(reached["robot_xy"], (10.05, 2.05)) <= S.planner.subgoal_reached_m
    assert out.success
    on = run_episode(office, (3.0, 2.0), (18.0, 8.0), Scripted([chosen("projection", "P")]), S)
    assert on.decision_log[1]["trigger"] == "heading for the goal's projection"
    assert math.dist(on.decision_log[1]["robot_xy"], (3.0, 2.0)) < 1.0


def test_corner_deviation_setting_reaches_the_time_parameterization(office):
    # the same path, driven through its corners on tighter or wider arcs: the tighter
    # the arc, the slower the corner, the longer the travel
    tight = run_episode(office, (2.0, 2.0), (18.0, 8.0), "dynus", S.updated(motion={"corner_deviation_m": 0.01}))
    wide = run_episode(office, (2.0, 2.0), (18.0, 8.0), "dynus", S.updated(motion={"corner_deviation_m": 0.5}))
    assert tight.path_length_m == pytest.approx(wide.path_length_m)
    assert tight.travel_time_s > wide.travel_time_s + 0.1


def test_a_decision_that_takes_no_time_is_applied_when_asked_in_non_blocking_mode():
    # local scorers answer at once (no simulated latency): nobody waits, so blocking and
    # non-blocking runs are the same episode, every decision applied when it was asked
    s = Settings()
    world = load_world("procedural:3:24x16", s)
    start, goal = sample_start_goal(world, np.random.default_rng(0), settings=s)[:2]
    runs = {
        blocking: run_episode(world, start, goal, "greedy-frontier", s.updated(planner={"blocking": blocking}), seed=0)
        for blocking in (True, False)
    }
    assert runs[True].path_length_m == pytest.approx(runs[False].path_length_m)
    assert runs[True].decisions == runs[False].decisions
    applied = [d for d in runs[False].decision_log if d["applied_at_s"] is not None]
    assert applied and all(d["applied_at_s"] == pytest.approx(d["asked_at_s"]) for d in applied)


def test_stuck_means_the_robot_stayed_within_the_radius_from_the_first_cycle_on():
    # an empty 20 x 4 m hall: 3 cycles of 0.5 m cover 1.5 m, more than a 1 m radius, so a
    # robot driving straight on is never stuck (the ends of the 3 cycles alone span 1.0 m)
    s = np.full((200, 40), FREE, np.uint8)
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    world = world_from_map("hall", Grid2D(s, 0.1))
    settings = Settings().updated(sim={"stuck_steps": 3, "stuck_radius_m": 1.0})
    r = run_episode(world, (1.0, 2.0), (18.0, 2.0), "dynus", settings, seed=0)
    assert r.success and r.path_length_m == pytest.approx(17.0, abs=0.01)


def test_a_goal_walled_off_by_a_noisy_scan_is_scanned_again_before_the_robot_gives_up():
    """willow-routes' benchmark-route-1 with the offline scorer: at (26.79, 24.64), a noisy
    return closes the robot's map round the goal for a scan. Scanning again from where it
    stands opens it; told to give up at once (walled_off_scans 1), it stops there."""
    from vlmnav.bench.suite import expand_suite, load_suite

    spec = next(
        s for s in expand_suite(load_suite("willow-routes"), planners=["default"], trials=1)
        if s.pair_name == "benchmark-route-1"
    )
    settings = spec.settings_model()
    world = load_world(spec.world_spec, settings)
    at_once = settings.updated(sim={"walled_off_scans": 1})
    gave_up = run_episode(world, spec.start, spec.goal, make_sim_planner("offline", at_once), at_once, spec.seed)
    assert not gave_up.success and gave_up.reason.startswith("stopped: no path from (26.79, 24.64)")
    assert "walled off" in gave_up.reason and gave_up.reason.endswith("(1 scan)")
    result = run_episode(world, spec.start, spec.goal, make_sim_planner("offline", settings), settings, spec.seed)
    assert result.success and result.path_length_m >= result.optimal_length_m


def test_the_budget_bounds_hold_every_cycle(monkeypatch):
    # the clock from below and at_most_s from above bound the timed time at every check,
    # with a stop before nearly every short cycle (1 s decisions, blocking) and without
    checked = []
    ended = EpisodeRun.ended

    def checking(run, grid):
        elapsed = run.elapsed_s()
        checked.append((run.clock - 1e-9 <= elapsed, elapsed <= run.at_most_s + 1e-9))
        return ended(run, grid)

    monkeypatch.setattr(EpisodeRun, "ended", checking)
    house = load_world("procedural:3:24x16", S)
    for settings in (S, S.updated(planner={"blocking": True}, sim={"decision_latency_s": 1.0})):
        greedy = SubgoalPlanner("greedy", Planner(settings, scorer=GreedyFrontierScorer()))
        r = run_episode(house, (0.55, 4.45), (19.95, 9.95), greedy, settings, seed=7)
        assert r.success
    assert len(checked) > 50 and all(low and high for low, high in checked)
    # and a budget just under the timed time ends the run it would have passed
    blocking = S.updated(planner={"blocking": True}, sim={"decision_latency_s": 1.0})
    greedy = SubgoalPlanner("greedy", Planner(blocking, scorer=GreedyFrontierScorer()))
    full = run_episode(house, (0.55, 4.45), (19.95, 9.95), greedy, blocking, seed=7)
    short = blocking.updated(sim={"max_sim_time_s": full.sim_time_s - 0.01})
    cut = run_episode(house, (0.55, 4.45), (19.95, 9.95), greedy, short, seed=7)
    assert not cut.success and cut.reason.startswith("time budget")
    assert cut.sim_time_s >= short.sim.max_sim_time_s
