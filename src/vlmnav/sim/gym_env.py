"""A Gymnasium environment: the agent is the high-level planner (``vlmnav/SubgoalNav-v0``).

Each step the agent picks one of the planning view's candidate subgoals (the
VLM's choice in vlmnav); the simulator drives the DYNUS-like local planner to it
until the next re-decision trigger (docs/robot.md, 'When to decide again': subgoal
reached, no longer a frontier, no longer reachable or stalled on; straight on ``P``/``K``
holds for one cycle). When the goal becomes reachable through known free space
the robot drives straight to it, ending the episode.

* **action** ``Discrete(max_candidates)``: a candidate's index in the view's order
  (``C1 .. Cn``, then ``G``/``P``/``K``). ``action_mask`` (in the observation and in
  ``info``) marks the valid ones; an invalid index drives one cycle toward the goal,
  as the planner does when it has no candidate.
* **observation** ``Dict``: ``map`` the down-sampled window (``size_cells x size_cells``,
  ``uint8`` 0 unknown / 1 free / 2 occupied, row 0 at the top), ``robot`` and ``goal``
  (``(row, col)``; the goal's projection when it is outside the window),
  ``candidates`` (``(max_candidates, 2)`` ``(row, col)``, ``-1`` where there is none),
  ``action_mask`` (``int8``).
* **reward** minus the metres driven in the step, plus ``success_bonus`` when the
  goal is reached. ``terminated``: goal reached, or the robot cannot go on
  (the goal walled off in its map); ``truncated``: a budget ran out (steps,
  simulated time, stuck) or ``max_decisions`` decisions were made.
* Stepping an episode that has ended (``terminated`` or ``truncated``) raises
  :class:`ResetNeededError` (as stepping before the first ``reset()`` does): call
  ``reset()`` to start the next one.
* **render** ``render_mode="rgb_array"``: the rendered VLM map (legend colours,
  labels) as an ``(H, W, 3)`` ``uint8`` array.

Gymnasium is an optional extra (``pip install 'vlmnav[gym]'``). Importing this
module registers the environment::

    import gymnasium as gym
    import vlmnav.sim.gym_env  # noqa: F401  (registers vlmnav/SubgoalNav-v0)
    env = gym.make("vlmnav/SubgoalNav-v0", world="procedural:3:24x16")
"""

from __future__ import annotations

import math

import numpy as np

from vlmnav.errors import missing_extra

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:  # pragma: no cover - exercised only without the extra
    raise missing_extra("gymnasium", "gym") from None

from vlmnav.candidates.view import PlanningView, build_planning_view
from vlmnav.errors import ConfigError, PoseError
from vlmnav.maps.grid import finite_xy
from vlmnav.perception.geodesic import polyline_length
from vlmnav.planner.decision import Decision
from vlmnav.settings import Settings
from vlmnav.sim.episode import EpisodeRun, jittered_start, why_unreachable
from vlmnav.sim.procedural import sample_start_goal
from vlmnav.sim.results import EpisodeResult
from vlmnav.sim.sensor import RangeSensor
from vlmnav.sim.worlds import World, load_world, validate_pose

ENV_ID = "vlmnav/SubgoalNav-v0"


class ResetNeededError(ConfigError, gymnasium.error.ResetNeeded):
    """``step()`` before the first ``reset()`` or after the episode ended: call ``reset()``.

    Both a :class:`~vlmnav.errors.ConfigError` and Gymnasium's ``ResetNeeded`` (what its
    order-enforcing wrapper raises for a step before the first reset).
    """


class _Agent:
    """Stands for the learning agent in :class:`~vlmnav.sim.episode.EpisodeRun`."""

    name = "agent"
    high_level = True


class SubgoalNavEnv(gymnasium.Env):
    """Choose subgoals among frontier candidates; the simulator drives to them.

    Parameters
    ----------
    world
        A :class:`~vlmnav.sim.worlds.World` or a spec for :func:`~vlmnav.sim.worlds.load_world`
        (a bundled map name, a map file, ``procedural:SEED[:WxH]`` or ``procedural-house:SEED[:WxH]``).
    start, goal
        Fixed start and goal; when ``None`` (default) each reset samples a pair from the
        reset's seed (:func:`~vlmnav.sim.procedural.sample_start_goal`). ``reset``'s
        ``options={"start": ..., "goal": ...}`` override both.
    settings
        All parameters (window size, candidates, motion, sensor, budgets).
    render_mode
        ``None`` or ``"rgb_array"``.
    success_bonus
        Reward added when the goal is reached (metres of path it is worth).
    max_decisions
        Truncate the episode after this many agent decisions.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        world: World | str = "procedural:0:24x16",
        start=None,
        goal=None,
        settings: Settings | None = None,
        render_mode: str | None = None,
        success_bonus: float = 10.0,
        max_decisions: int = 200,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.settings = settings or Settings()
        self.world = world if isinstance(world, World) else load_world(world, self.settings)
        self.render_mode = render_mode
        self.success_bonus = float(success_bonus)
        self.max_decisions = int(max_decisions)
        self._fixed = (start, goal)
        n = self.settings.window.size_cells
        k = self.settings.candidates.max_candidates
        self.action_space = spaces.Discrete(k)
        self.observation_space = spaces.Dict(
            {
                "map": spaces.Box(0, 2, (n, n), np.uint8),
                "robot": spaces.Box(0, n - 1, (2,), np.int64),
                "goal": spaces.Box(0, n - 1, (2,), np.int64),
                "candidates": spaces.Box(-1, n - 1, (k, 2), np.int64),
                "action_mask": spaces.Box(0, 1, (k,), np.int8),
            }
        )
        self._run: EpisodeRun | None = None
        self._view: PlanningView | None = None
        self._trigger = "start"
        self._ended = False  # the episode returned terminated or truncated

    # -- Gymnasium API ---------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        start = options.get("start", self._fixed[0])
        goal = options.get("goal", self._fixed[1])
        if start is None or goal is None:
            sampled = sample_start_goal(self.world, self.np_random, settings=self.settings)
            start = sampled[0] if start is None else start
            goal = sampled[1] if goal is None else goal
        start, goal = finite_xy(start, "start"), finite_xy(goal, "goal")
        validate_pose(self.world, start, "start")
        validate_pose(self.world, goal, "goal")
        # as run_episode does: the start jittered, then the sensor's noise, from the seed
        jittered = jittered_start(self.world, start, self.settings.sim.start_jitter_m, self.np_random)
        # a jitter into a pocket the goal cannot be reached from falls back to the start asked for
        for actual in dict.fromkeys([jittered, start]):
            best, unreachable = why_unreachable(self.world, actual, goal, self.settings)
            if unreachable is None:
                break
        else:
            raise PoseError(f"world {self.world.name!r}: {unreachable}")
        sensor = RangeSensor(self.settings.sensor, seed=int(self.np_random.integers(2**63)))
        result = EpisodeResult(
            "agent", self.world.name, start, goal, seed, False, "", optimal_length_m=best[1],
            start_actual=actual,
        )
        result.optimal_xy = best[0].tolist()
        self._run = EpisodeRun(self.world, goal, _Agent(), self.settings, sensor, actual, result)
        self._run.takeoff()
        # the first cycle: the navigator sees the robot where the first choice is made
        self._run.nav.update(self._run.map_2d(), self._run.pos, self._run.clock, decide=False)
        self._ended = False
        self._trigger = "start"
        self._view = self._planning_view()
        return self._observation(), self._info(None)

    def step(self, action):
        run = self._require_run()
        if self._ended:
            # stepping on would pay the success bonus again and finish the result twice
            raise ResetNeededError(
                f"the episode has ended ({run.result.reason}); call reset() before step()"
            )
        view = self._view
        before = polyline_length(np.asarray(run.driven))
        action = int(action)
        valid = 0 <= action < len(view.candidates)
        if valid:
            c = view.candidates[action]
            decision = Decision(
                subgoal_xy=c.world, label=c.label, source="agent", subgoal=c, candidates=list(view.candidates)
            )
            reason = self._drive_until_trigger(decision)
        else:
            grid = run.map_2d()
            reason = run.ended(grid) or run.cycle(grid, run.goal)
            reason = reason or run.ended(run.map_2d())
            if reason is None:
                # the next cycle begins where the next choice is made
                run.nav.update(run.map_2d(), run.pos, run.clock, decide=False)
        reward = -(polyline_length(np.asarray(run.driven)) - before)
        decisions = len(run.result.decision_log)
        truncated = False
        terminated = False
        if reason == "goal reached":
            terminated = True
            reward += self.success_bonus
        elif reason is not None and reason.startswith("stopped"):
            terminated = True
        elif reason is not None:
            truncated = True
        elif decisions >= self.max_decisions:
            truncated = True
            reason = f"decision budget: {self.max_decisions} decisions"
        if terminated or truncated:
            run.finish(reason)
            self._ended = True
        # the observation of the state the step led to, the last one too (a truncated
        # episode's value is bootstrapped from it)
        self._view = self._planning_view()
        info = self._info(reason)
        info["action_valid"] = valid
        return self._observation(), float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from vlmnav.render.image import render_window

        self._require_run("render()")
        view = self._view if self._view is not None else self._planning_view()
        return np.asarray(render_window(view).convert("RGB"))

    # -- internals ---------------------------------------------------------------

    def _require_run(self, call: str = "step()") -> EpisodeRun:
        if self._run is None:
            raise ResetNeededError(f"call reset() before {call}")
        return self._run

    def _drive_until_trigger(self, decision: Decision) -> str | None:
        """Cycles toward the agent's ``decision`` until an end (its reason) or a re-decision trigger.

        The first cycle always runs, as in the simulator's own loop: straight on (P / K)
        triggers a new decision every cycle, and holds for that one cycle. The navigator
        has seen that cycle already (at the reset, or when it asked for this choice).
        """
        run = self._require_run()
        nav = run.nav
        nav.deliver(nav.ask(self._trigger, run.clock), decision, 0.0)
        first = True
        while True:
            grid = run.map_2d()
            reason = run.ended(grid)
            if reason is not None:
                return reason
            if not first:
                trigger = nav.update(grid, run.pos, run.clock)
                if trigger is not None:
                    self._trigger = trigger
                    return None
            first = False
            reason = run.cycle(grid, nav.target_xy)
            if reason is not None:
                return reason

    def _planning_view(self) -> PlanningView:
        run = self._require_run()
        return build_planning_view(run.belief.grid, run.pos, run.goal, self.settings)

    def _mask(self) -> np.ndarray:
        mask = np.zeros(self.action_space.n, np.int8)
        mask[: len(self._view.candidates)] = 1
        return mask

    def _observation(self) -> dict:
        view = self._view
        k = self.action_space.n
        cands = np.full((k, 2), -1, np.int64)
        for i, c in enumerate(view.candidates[:k]):
            cands[i] = c.map_rc
        return {
            "map": view.window.image().astype(np.uint8),
            "robot": np.asarray(view.robot_rc, np.int64),
            "goal": np.asarray(view.target.map_rc, np.int64),
            "candidates": cands,
            "action_mask": self._mask(),
        }

    def _info(self, reason: str | None) -> dict:
        run = self._require_run()
        view = self._view
        return {
            "action_mask": self._mask(),
            "labels": [c.label for c in view.candidates],
            "candidates_xy": [list(c.world) for c in view.candidates],
            "robot_xy": list(run.pos),
            "goal_xy": list(run.goal),
            "path_length_m": polyline_length(np.asarray(run.driven)),
            "sim_time_s": run.elapsed_s(),
            "distance_to_goal_m": math.dist(run.pos, run.goal),
            "reason": reason,
        }

    @property
    def episode(self) -> EpisodeResult | None:
        """The current episode's result (complete once the episode has ended)."""
        return None if self._run is None else self._run.result


def register_env() -> None:
    """Register ``vlmnav/SubgoalNav-v0`` with Gymnasium (done on import; idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=SubgoalNavEnv)


register_env()
