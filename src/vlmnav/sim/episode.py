"""One simulated episode: sense, update the map, decide, plan locally, drive.

Each cycle of :func:`run_episode`:

1. **sense** -- the range sensor scans the ground truth from the robot's pose and
   the robot's belief map accumulates it (a 3D world is sensed with the 3D LiDAR
   and the 2D map is the real 3D -> 2D step, :func:`~vlmnav.perception.projection.flatten_band`);
2. **decide** (high-level planners only): the :class:`~vlmnav.navigation.Navigator`,
   the policy a robot runs too, says when a decision is needed and which target the
   local planner gets (docs/robot.md, 'When to decide again'); the loop asks the planner,
   and hands the decision back when it arrives on the simulated clock;
3. **plan** -- the DYNUS-like local planner (:func:`~vlmnav.sim.dynus.plan_local`)
   toward the current subgoal (``dynus``: always the terminal goal);
4. **drive** ``sim.step_m`` along the executed (known-free) part of the local plan
   (a look-around, :func:`~vlmnav.sim.dynus.plan_local`, whole).

Decisions and time. In non-blocking mode (the default) a decision is computed on
the map of the moment it is asked, and *arrives* its latency later on the
simulated clock (:func:`simulated_latency`: a live VLM's measured time, a replayed
one's recorded time, zero for local scorers unless ``sim.decision_latency_s`` sets
one for all); until then the robot keeps driving to
its current subgoal, and only waits when it has none (at the start, or when the
subgoal was reached or became unreachable). In blocking mode the robot waits for
every decision. The loop's clock advances by driving at ``motion.max_velocity``,
by standing still (a cycle that cannot move) and by waiting: a lower bound of the
time that has passed. The time itself comes from timing the whole executed path
under the velocity, acceleration and jerk limits, from rest to rest between the
places where the robot stood still
(:func:`~vlmnav.sim.timing.time_parameterize`): the episode's travel time and
speeds, and, with the standing and the waiting, its simulated time, which the
time budget checks.

A 3D world's episode begins with a take-off: the LiDAR scans while the robot
climbs from the bottom of its height band to the LiDAR's height, as a drone does
before it flies, so that the cells next to the robot, under and over the LiDAR's
vertical field of view, are seen.

Budgets end every episode: ``sim.max_steps`` cycles, ``sim.max_sim_time_s`` of
simulated time, and a stuck detector (the robot stayed within ``sim.stuck_radius_m``
for ``sim.stuck_steps`` cycles). The result says why an episode ended. Everything
random (start jitter, sensor noise) is drawn from ``seed``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from vlmnav.candidates.view import to_2d
from vlmnav.errors import PoseError
from vlmnav.maps.grid import Grid2D, VoxelGrid, finite_xy
from vlmnav.navigation import Navigator
from vlmnav.perception.geodesic import polyline_length
from vlmnav.planner.decision import Decision
from vlmnav.settings import Settings
from vlmnav.sim.dynus import (
    LocalPlan,
    clearance_needed_m,
    known_free_prefix,
    local_planner_reaches,
    plan_local,
)
from vlmnav.sim.planners import DynusPlanner, SubgoalPlanner, make_sim_planner
from vlmnav.sim.results import EpisodeResult
from vlmnav.sim.sensor import BeliefMap, RangeSensor
from vlmnav.sim.timing import TimedPath, time_parameterize
from vlmnav.sim.worlds import World, optimal_path, validate_pose

#: Attempts at drawing a jittered start where the robot fits before keeping the given one.
_JITTER_ATTEMPTS = 20


def run_episode(
    world: World,
    start: Sequence[float],
    goal: Sequence[float],
    planner: DynusPlanner | SubgoalPlanner | str,
    settings: Settings | None = None,
    seed: int | None = None,
    *,
    run_type: Callable[..., EpisodeRun] | None = None,
) -> EpisodeResult:
    """Drive from ``start`` to ``goal`` in ``world`` with ``planner``; the episode's metrics and log.

    Parameters
    ----------
    world
        The ground truth (see :func:`vlmnav.sim.worlds.load_world`).
    start, goal
        World coordinates ``(x, y)``.
    planner
        A simulated planner (:func:`vlmnav.sim.planners.make_sim_planner`) or its name.
    settings
        All parameters; defaults are the paper's.
    seed
        Seeds the start jitter and the sensor noise; the same seed gives the same episode.
    run_type
        Builds the :class:`EpisodeRun` (its arguments); a subclass that takes the
        high-level targets from elsewhere (:mod:`vlmnav.ros.sim_bridge`: a node over DDS).

    Returns
    -------
    EpisodeResult
        ``success`` and ``reason`` say how it ended: ``"goal reached"``, ``"goal
        unreachable: ..."`` (no path in the ground truth; nothing is driven), or the
        budget or failure that stopped it. Nothing is driven either when the pair is
        beyond the local planner on the ground truth itself (``"goal unreachable for
        the local planner: ..."``, :func:`~vlmnav.sim.dynus.local_planner_reaches`): no
        planner could reach that goal, so the episode would measure nothing.

    Raises
    ------
    PoseError
        If the start or the goal is outside the map, in a wall, or too close to one
        for the robot.
    """
    settings = settings or Settings()
    if isinstance(planner, str):
        planner = make_sim_planner(planner, settings, world=world)
    wall0 = time.perf_counter()
    start = finite_xy(start, "start")
    goal = finite_xy(goal, "goal")
    validate_pose(world, start, "start")
    validate_pose(world, goal, "goal")
    rng = np.random.default_rng(seed)
    start_actual = jittered_start(world, start, settings.sim.start_jitter_m, rng)
    sensor = RangeSensor(settings.sensor, seed=int(rng.integers(2**63)))
    result = EpisodeResult(
        planner=planner.name, world=world.name, start=start, goal=goal, seed=seed,
        success=False, reason="", start_actual=start_actual,
    )
    best, unreachable = why_unreachable(world, start_actual, goal, settings)
    if best is not None:
        result.optimal_xy, result.optimal_length_m = best[0].tolist(), best[1]
    if unreachable is not None:
        result.reason = unreachable
        result.wall_time_s = time.perf_counter() - wall0
        return result
    (run_type or EpisodeRun)(world, goal, planner, settings, sensor, start_actual, result).run()
    result.wall_time_s = time.perf_counter() - wall0
    return result


def why_unreachable(
    world: World, start: tuple[float, float], goal: tuple[float, float], settings: Settings
) -> tuple[tuple[np.ndarray, float] | None, str | None]:
    """The optimum from ``start`` to ``goal`` (:func:`~vlmnav.sim.worlds.optimal_path`) and
    why no episode can measure anything there: no path on the ground truth, or none the
    local planner's map leaves open (``None`` when an episode can run)."""
    best = optimal_path(world, start, goal)
    if best is None:
        return None, (
            f"goal unreachable: no path from ({start[0]:g}, {start[1]:g}) to "
            f"({goal[0]:g}, {goal[1]:g}) in the ground truth for a robot of radius {world.radius_m:g} m"
        )
    if not local_planner_reaches(world.truth_2d, start, goal, settings):
        m = settings.motion
        return best, (
            f"goal unreachable for the local planner: every way from ({start[0]:g}, "
            f"{start[1]:g}) to ({goal[0]:g}, {goal[1]:g}) passes a gap in which its "
            f"{m.local_resolution_m or world.truth_2d.resolution:g} m map has no cell wholly "
            f"{clearance_needed_m(settings):g} m from the walls, "
            f"though the optimum ({best[1]:.1f} m) fits a robot of radius {world.radius_m:g} m"
        )
    return best, None


def jittered_start(world: World, start, jitter_m: float, rng: np.random.Generator):
    """A start drawn uniformly within ``jitter_m`` of ``start`` where the robot fits."""
    if jitter_m <= 0:
        return start
    for _ in range(_JITTER_ATTEMPTS):
        r = jitter_m * math.sqrt(rng.random())
        a = 2 * math.pi * rng.random()
        xy = (start[0] + r * math.cos(a), start[1] + r * math.sin(a))
        try:
            validate_pose(world, xy, "start")
        except PoseError:
            continue
        return xy
    return start


class EpisodeRun:
    """The state of one running episode and its cycle's steps.

    :func:`run_episode` drives it from start to end; the Gymnasium environment
    (:mod:`vlmnav.sim.gym_env`) drives it one agent decision at a time. ``result``
    fills in as it runs; :meth:`finish` completes it.
    """

    def __init__(self, world, goal, planner, settings: Settings, sensor, start, result) -> None:
        self.world, self.goal, self.planner, self.settings = world, goal, planner, settings
        self.sensor, self.result = sensor, result
        self.belief = BeliefMap(world.truth)
        self._map_2d = to_2d(self.belief.grid, settings)
        self.pos = start
        self.clock = 0.0  # the lower bound of the time passed (see the module docstring)
        self.wait = 0.0  # waiting for decisions
        self.standing = 0.0  # standing still in cycles that could not move
        self.at_most_s = 0.0  # an upper bound of the time passed (over_time_budget)
        self.speed = 0.0
        self.steps = 0
        self.driven = [start]
        self.stops: list[int] = []  # indices into driven where the robot stood still
        self.last_path: np.ndarray | None = None
        self.recent: list[tuple[float, float]] = [start]  # where each cycle ended, after the start
        # high-level state: the policy a robot runs too
        self.nav = Navigator(goal, settings)
        self.result.decision_log = self.nav.log
        self.latencies: list[float] = []
        self.walled_off = 0  # cycles in a row the robot's map has walled the goal off

    # -- the loop --------------------------------------------------------------

    def run(self) -> None:
        """From take-off to the end: the whole episode."""
        self.takeoff()
        while True:
            grid = self.map_2d()
            reason = self.ended(grid)
            if reason is not None:
                break
            target = self._high_level_target(grid) if self.planner.high_level else self.goal
            reason = self.cycle(grid, target)
            if reason is not None:
                break
        self.finish(reason)

    def map_2d(self) -> Grid2D:
        """The robot's current 2D map (a copy)."""
        return self._map_2d.with_states(self._map_2d.states.copy())

    def cycle(self, grid: Grid2D, target) -> str | None:
        """One cycle toward ``target``: local plan, drive, sense. A reason if it ends the episode."""
        self.steps += 1
        self.result.poses.append([self.clock, self.pos[0], self.pos[1]])
        plan = plan_local(grid, self.pos, target, self.settings, self.speed, self.last_path)
        if not plan.ok:
            if self.planner.high_level and target != self.goal:
                # no longer reachable: decide again, without candidates near it
                self.nav.target_unreachable()
                self._idle()
                return None
            # the goal walled off: stand and scan again, as a noisy return may have closed
            # a door that the next scans open
            self.walled_off += 1
            if self.walled_off < self.settings.sim.walled_off_scans:
                self._idle()
                self.sense(self.pos)
                return None
            scans = "1 scan" if self.walled_off == 1 else f"{self.walled_off} scans in a row"
            return f"stopped: {plan.failure} ({scans})"
        self.walled_off = 0
        step = self.settings.sim.step_m
        if plan.looked_around:
            # the whole look-around before the next scan: half of it, driven back the next
            # cycle, would leave the robot as near the cells it cannot see as before
            step = max(step, self.settings.motion.look_around_m)
        self._drive(plan, step)
        self.sense(self.pos)
        return None

    def ended(self, grid: Grid2D) -> str | None:
        """Why the episode ends now (goal reached, a budget), or ``None``."""
        s = self.settings.sim
        steps = self.steps
        if math.dist(self.pos, self.goal) <= s.goal_tolerance_m:
            # within tolerance: cover the last bit when it is known free, so that the path
            # length compares with the optimum, which ends at the goal itself
            _, cut = known_free_prefix(grid, np.asarray([self.pos, self.goal]))
            if not cut and self.pos != self.goal:
                self.clock += math.dist(self.pos, self.goal) / self.settings.motion.max_velocity
                self._could_take([self.pos, self.goal])
                self.pos = self.goal
                self.driven.append(self.goal)
            if self.over_time_budget():
                return self._time_budget()
            return "goal reached"
        if steps >= s.max_steps:
            return f"step budget: {s.max_steps} cycles without reaching the goal"
        if self.over_time_budget():
            return self._time_budget()
        if self.stayed(s.stuck_steps):
            return (
                f"stuck: the robot stayed within {s.stuck_radius_m:g} m of "
                f"({self.pos[0]:.2f}, {self.pos[1]:.2f}) for {s.stuck_steps} cycles"
            )
        return None

    def over_time_budget(self) -> bool:
        """Has the simulated time (:meth:`elapsed_s`) passed ``sim.max_sim_time_s``?

        Timing the whole path takes up to a fraction of a second on long episodes, so it
        is done only when the bounds kept each cycle cannot tell: the loop's clock from
        below, and from above the last timing plus, for every stretch driven since, the
        time to drive that stretch alone from rest to rest, and the standing and waiting."""
        budget = self.settings.sim.max_sim_time_s
        if self.clock >= budget:
            return True
        if self.at_most_s < budget:
            return False
        self.at_most_s = self.elapsed_s()
        return self.at_most_s >= budget

    def _time_budget(self) -> str:
        return f"time budget: {self.settings.sim.max_sim_time_s:g} s of simulated time without reaching the goal"

    # -- sensing and driving ---------------------------------------------------

    def sense(self, xy) -> None:
        """Scan from ``xy`` and update the belief and its 2D map."""
        obs = self.sensor.scan(self.world.truth, xy)
        self.belief.update(obs)
        belief = self.belief.grid
        if isinstance(belief, VoxelGrid):
            # a scan changes only the columns of its window: flatten those again
            wx, wy = obs.window[0], obs.window[1]
            r = belief.resolution
            origin = (belief.origin[0] + wx.start * r, belief.origin[1] + wy.start * r, belief.origin[2])
            part = to_2d(VoxelGrid(belief.states[wx, wy, :], r, origin), self.settings)
            self._map_2d.states[wx, wy] = part.states
        else:
            self._map_2d = belief

    def takeoff(self) -> None:
        """The first scans (a 3D world: while climbing to the LiDAR's height, one scan per
        voxel layer, as a 10 Hz LiDAR on a drone climbing at 0.5 m/s scans every 5 cm).
        Coarser steps leave layers near the robot unseen, and on a 5 cm grid its own column
        then stays unknown in the 2D map, where it cannot drive."""
        if isinstance(self.world.truth, VoxelGrid):
            z_top = self.settings.sensor.height_m
            z = self.settings.robot.z_min_m
            while z < z_top - 1e-9:
                self.sense((*self.pos, z))
                z += self.world.truth.resolution
        self.sense(self.pos)

    def _drive(self, plan: LocalPlan, distance: float) -> None:
        """Advance ``distance`` along the executed part of ``plan``."""
        first = len(self.driven)  # the first vertex this cycle adds
        xy = plan.executed_xy
        travelled = 0.0
        for p0, p1 in zip(xy[:-1], xy[1:], strict=True):
            seg = float(math.dist(p0, p1))
            if travelled + seg >= distance:
                f = (distance - travelled) / seg
                end = (float(p0[0] + f * (p1[0] - p0[0])), float(p0[1] + f * (p1[1] - p0[1])))
                self.driven.append(end)
                travelled = distance
                break
            self.driven.append((float(p1[0]), float(p1[1])))
            travelled += seg
        self.pos = self.driven[-1]
        self.last_path = plan.path_xy
        if travelled == 0:
            self._idle()
            return
        v_max = self.settings.motion.max_velocity
        self.speed = v_max
        self.recent.append(self.pos)
        self.clock += travelled / v_max
        self._could_take(self.driven[first - 1 :])

    def _idle(self) -> None:
        """A cycle that cannot move: the robot stands for one replanning period."""
        self.speed = 0.0
        self.recent.append(self.pos)
        self._stand()
        period = self.settings.sim.step_m / self.settings.motion.max_velocity
        self.clock += period
        self.standing += period
        self.at_most_s += period

    def _stand(self) -> None:
        """The robot stands still where it is: its motion stops here."""
        if not self.stops or self.stops[-1] != len(self.driven) - 1:
            self.stops.append(len(self.driven) - 1)

    def _wait(self, seconds: float) -> None:
        """Stand ``seconds`` waiting for a decision."""
        if seconds > 0:
            self._stand()
            self.wait += seconds
            self.clock += seconds
            self.at_most_s += seconds

    def _could_take(self, stretch_xy) -> None:
        """Raise the upper bound of the time passed by the time to drive ``stretch_xy`` (just
        driven) from rest to rest: the timed path is no slower than one that stops where
        the stretch begins (and it ended at rest when it was last timed)."""
        m = self.settings.motion
        self.at_most_s += time_parameterize(
            stretch_xy, m.max_velocity, m.max_acceleration, m.max_jerk, corner_deviation_m=m.corner_deviation_m
        ).duration_s

    def timed_path(self) -> TimedPath:
        """The path driven so far, timed under the motion limits, stopping where it stood."""
        m = self.settings.motion
        return time_parameterize(
            np.asarray(self.driven, float), m.max_velocity, m.max_acceleration, m.max_jerk,
            corner_deviation_m=m.corner_deviation_m, stops=self.stops,
        )

    def elapsed_s(self, timed: TimedPath | None = None) -> float:
        """The simulated time passed: the timed path, the standing and the waiting."""
        timed = self.timed_path() if timed is None else timed
        return timed.duration_s + self.standing + self.wait

    # -- decisions -------------------------------------------------------------

    def _high_level_target(self, grid: Grid2D) -> tuple[float, float]:
        """The subgoal to drive to now: the navigator's, after asking for and waiting for
        the decisions it needs."""
        nav = self.nav
        trigger = nav.update(grid, self.pos, self.clock)
        if trigger is not None:
            self._ask(trigger)
        if nav.waiting:
            # nothing to drive to: wait for the decision
            self._wait(nav.awaiting.arrives_s - self.clock)
            nav.arrived(self.clock)
        return nav.target_xy

    def stayed(self, steps: int) -> bool:
        """Has the robot stayed within ``sim.stuck_radius_m`` for the last ``steps`` steps:
        from where the first of them began (the end of the one before) to now?"""
        r = self.settings.sim.stuck_radius_m
        return len(self.recent) > steps and all(math.dist(p, self.pos) <= r for p in self.recent[-(steps + 1):])

    def _ask(self, trigger: str) -> None:
        request = self.nav.ask(trigger, self.clock)
        decision = self.planner.decide(self.belief.grid, self.pos, self.goal, request.exclude_xy)
        latency = simulated_latency(decision, self.settings)
        self.latencies.append(latency)
        self._count(decision)
        # a decision that takes no time applies at once: nothing to drive on the old subgoal meanwhile
        self.nav.deliver(request, decision, latency)
        if self.settings.planner.blocking and self.nav.awaiting is request:
            self._wait(latency)
            self.nav.arrived(self.clock)

    def _count(self, d: Decision) -> None:
        r = self.result
        if d.samples_requested > 0:
            r.vlm_calls += 1
        r.input_tokens += d.input_tokens
        r.output_tokens += d.output_tokens
        # one decision at no known price makes the episode's cost unknown, not lower
        r.cost_usd = None if r.cost_usd is None or d.cost_usd is None else r.cost_usd + d.cost_usd

    # -- the end ---------------------------------------------------------------

    def finish(self, reason: str) -> None:
        """Fill in the result's metrics and log."""
        r = self.result
        steps = self.steps
        self.nav.close()
        r.decisions = len(r.decision_log)
        r.success = reason == "goal reached"
        r.reason = reason
        r.steps = steps
        r.poses.append([self.clock, self.pos[0], self.pos[1]])
        driven = np.asarray(self.driven, float)
        r.path_length_m = polyline_length(driven)
        r.path_xy = driven.tolist()
        timed = self.timed_path()
        r.travel_time_s = timed.duration_s
        r.trajectory = {"t": timed.t.tolist(), "xy": timed.xy.tolist(), "speed": timed.speed.tolist()}
        r.sim_time_s = self.elapsed_s(timed)
        r.wait_time_s = self.wait
        if self.latencies:
            r.decision_latency_mean_s = float(np.mean(self.latencies))
            r.decision_latency_max_s = float(np.max(self.latencies))


def simulated_latency(decision: Decision, settings: Settings) -> float:
    """How long a decision takes on the simulated clock.

    ``sim.decision_latency_s`` when set; else the model's latency the decision reports
    (measured for a live VLM, recorded for a replay), and 0 for local scorers: their
    milliseconds of wall time would make episodes depend on the machine's load.
    """
    fixed = settings.sim.decision_latency_s
    if fixed is not None:
        return float(fixed)
    return float(decision.model_latency_s or 0.0)
