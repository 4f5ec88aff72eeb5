"""When to decide and what to hand the trajectory planner: one policy for the simulator and a robot.

A :class:`Navigator` holds the high-level state of one navigation to one goal: the
subgoal it committed to, the places found unreachable, the decision it is waiting
for. It knows no clock and no transport: its driver -- the simulator's episode loop
(:mod:`vlmnav.sim.episode`), the Gymnasium environment or a robot's node -- feeds it
the robot's 2D map, its position and the time once per *cycle* (a map update: the
simulator's 0.5 m step), asks the planner for a decision when it says why one is
needed, and hands the decision back when it has arrived. What the simulator measures
is what this object does on a robot.

The rules (docs/robot.md, 'When to decide again'):

* decide at the start, and again when the subgoal is reached, no longer a frontier,
  no longer reachable (the trajectory planner found no way, :meth:`Navigator.target_unreachable`)
  or stalled on (``sim.stall_steps`` cycles within ``sim.stuck_radius_m``); a
  frontier reached that is still a frontier, and a place stalled on or found
  unreachable, are left out of later decisions (``exclude_xy``);
* straight on (``P``/``K``) hands the trajectory planner the goal itself, as DYNUS
  alone does, and holds for one cycle; a known way out of a window without frontiers,
  and a frontier beyond the window, are places to drive to;
* once the goal is reachable through known free space, drive straight to it with no
  scorer (a ``"direct"`` decision), superseding any decision in flight;
* optionally decide again every ``planner.redecide_period_s``;
* a decision that arrives when the robot has moved more than ``planner.stale_after_m``
  from where it was asked is dropped (recorded with the reason under ``"dropped"``);
  the next cycle asks again if its reason still holds.

Decisions are asynchronous: while one is in flight the robot keeps its current
target, and has none (waits) only when it has nothing to drive to
(:attr:`Navigator.waiting`).

The robot at (30, 10) in the Willow Garage office, having seen 8 m around it, bound
for (36, 42):

>>> import numpy as np
>>> from vlmnav.maps.grid import UNKNOWN
>>> from vlmnav.maps.load import load_map
>>> from vlmnav.planner import Planner
>>> full = load_map("willow-2d")
>>> ix, iy = full.world_to_cell((30.0, 10.0))
>>> r = round(8 / full.resolution)
>>> seen = np.full_like(full.states, UNKNOWN)
>>> seen[ix - r : ix + r, iy - r : iy + r] = full.states[ix - r : ix + r, iy - r : iy + r]
>>> grid = full.with_states(seen)
>>> nav = Navigator(goal_xy=(36.0, 42.0))
>>> nav.update(grid, (30.0, 10.0), now_s=0.0)
'start'
>>> request = nav.ask("start", now_s=0.0)
>>> decision = Planner().decide(grid, request.robot_xy, nav.goal_xy, request.exclude_xy)
>>> nav.deliver(request, decision, latency_s=0.0)
>>> decision.label, nav.subgoal_kind, nav.target_xy
('K', 'projection', (36.0, 42.0))

Straight on hands the trajectory planner the goal, and holds for one cycle:

>>> nav.update(grid, (30.5, 10.0), now_s=1.0)
"heading for the goal's projection"
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

from vlmnav.candidates.frontier import frontier_mask
from vlmnav.errors import VlmnavError
from vlmnav.maps.grid import FREE, Grid2D, finite_xy
from vlmnav.perception.projection import nearest_true, reachable_map
from vlmnav.planner.decision import Decision
from vlmnav.settings import Settings

#: Subgoal kinds for which the trajectory planner is handed the goal itself.
_HEADING_FOR_GOAL = (None, "projection")


@dataclass(eq=False)
class DecisionRequest:
    """A decision the navigator asked for: why, from where, when, and which places to leave out.

    The driver passes ``robot_xy`` and ``exclude_xy`` to
    :meth:`vlmnav.planner.Planner.decide` with the robot's map of that moment, and the
    result to :meth:`Navigator.deliver`. ``record`` is its entry in :attr:`Navigator.log`.
    """

    trigger: str
    robot_xy: tuple[float, float]
    asked_at_s: float
    exclude_xy: tuple[tuple[float, float], ...]
    record: dict = field(repr=False)
    decision: Decision | None = field(default=None, repr=False)
    latency_s: float | None = None

    @property
    def arrives_s(self) -> float | None:
        """When the decision reaches the robot (``None`` until it is delivered)."""
        return None if self.latency_s is None else self.asked_at_s + self.latency_s


class Navigator:
    """The high-level policy of one navigation to ``goal_xy`` (see the module docstring).

    The contract, per cycle (a new map):

    1. :meth:`update` with the robot's 2D map, its position and the time. It applies
       the decision awaited if it has arrived, and returns why a new decision is needed,
       or ``None`` (always ``None`` while one is awaited).
    2. On a reason: :meth:`ask`, have the planner decide with the request's
       ``robot_xy`` and ``exclude_xy``, and :meth:`deliver` the decision with the time it
       took. A decision that took no time applies at once; a later one at the first
       :meth:`update` at or after its arrival, or at :meth:`arrived` when the driver
       waited for it (:attr:`waiting`: the robot has nothing to drive to meanwhile).
    3. Hand the trajectory planner :attr:`target_xy`; when it finds no way there,
       :meth:`target_unreachable`.

    At the end, :meth:`close` records a decision still in flight as never applied.

    Attributes
    ----------
    goal_xy
        The goal, world coordinates.
    subgoal_xy, subgoal_kind
        The subgoal committed to (``None`` before the first decision) and what it is:
        a candidate's kind (``"frontier"``, ``"projection"``, ``"goal"``, ...),
        ``"way out"``, or ``None`` when the decision chose no candidate.
    awaiting
        The decision asked for and not yet applied, or ``None``.
    applied
        The request whose decision set the current subgoal (its ``decision``), or ``None``.
    excluded
        Places left out of later decisions: found unreachable, stalled on, or frontiers
        reached that stayed frontiers.
    log
        One record per decision asked or made (the last ``keep_log`` of them, when it is
        set: a robot's node runs for hours), in the order asked: the decision's
        fields and ``trigger``, ``robot_xy``, ``asked_at_s``, ``latency_s``,
        ``applied_at_s`` (``None`` when it never was) and ``superseded``; a stale
        decision dropped also has ``dropped``, the reason.
    """

    def __init__(
        self, goal_xy: Sequence[float], settings: Settings | None = None, *, keep_log: int | None = None
    ) -> None:
        self.goal_xy = finite_xy(goal_xy, "goal")
        self.settings = settings or Settings()
        self.keep_log = keep_log
        self.subgoal_xy: tuple[float, float] | None = None
        self.subgoal_kind: str | None = None
        self.subgoal_done = False  # reached or unreachable: nothing to drive to
        self.awaiting: DecisionRequest | None = None
        self.applied: DecisionRequest | None = None
        self.last_asked_s = -math.inf
        self.excluded: list[tuple[float, float]] = []
        self.log: list[dict] = []
        # the robot at the last cycles, as many as the stall rule looks back on
        self._poses: deque[tuple[float, float]] = deque(maxlen=(self.settings.sim.stall_steps or 0) + 1)
        self._cycles = 0
        self._now_s = -math.inf  # the time of the last update
        self._stall_from = 0  # the cycle of the last stall reported or new subgoal applied

    # -- what the driver reads -------------------------------------------------

    @property
    def target_xy(self) -> tuple[float, float]:
        """Where the trajectory planner heads now: the subgoal, or the goal itself before
        the first decision and for straight on (``P``/``K`` is where the way to the goal
        enters unknown space: heading there is heading for the goal, as DYNUS does)."""
        if self.subgoal_xy is None or self.subgoal_kind == "projection":
            return self.goal_xy
        return self.subgoal_xy

    @property
    def waiting(self) -> bool:
        """Nothing to drive to (no subgoal yet, or it was reached or found unreachable)
        while a decision is awaited: the robot waits for it."""
        return (self.subgoal_xy is None or self.subgoal_done) and self.awaiting is not None

    @property
    def heading_for_goal(self) -> bool:
        """Is the robot driving straight to the goal through known free space?"""
        return self.subgoal_kind == "goal"

    @property
    def cycles(self) -> int:
        """The number of cycles seen (calls to :meth:`update`)."""
        return self._cycles

    # -- what the driver tells it ----------------------------------------------

    def update(self, grid: Grid2D, robot_xy: Sequence[float], now_s: float, *, decide: bool = True) -> str | None:
        """One cycle: the robot is at ``robot_xy`` on ``grid`` at ``now_s``. Why a new
        decision is needed now, or ``None``.

        Applies the decision awaited when it has arrived by ``now_s``; switches to a
        direct drive when the goal has become reachable through known free space (a
        decision in flight is then superseded). ``decide=False`` only counts the cycle
        (for the stall rule) and applies what has arrived: the driver holds the current
        target for it, as the Gymnasium environment does on the first cycle of an
        agent's choice.
        """
        self._poses.append(finite_xy(robot_xy, "robot"))
        self._cycles += 1
        self._now_s = now_s
        request = self.awaiting
        if request is not None and request.arrives_s is not None and now_s >= request.arrives_s:
            self._apply(request, now_s)
        if not decide:
            return None
        if self.subgoal_kind != "goal" and self.goal_known_reachable(grid):
            self._head_for_goal(now_s)
        if self.heading_for_goal:
            return None
        trigger = self._trigger(grid, now_s)
        return trigger if self.awaiting is None else None

    def ask(self, trigger: str, now_s: float) -> DecisionRequest:
        """Start a decision (the driver asks the planner for it now); returns the request."""
        if not self._poses:
            raise VlmnavError("Navigator.ask() before the first update(): the robot's position is not known yet")
        robot = self._poses[-1]
        record = {
            "trigger": trigger,
            "robot_xy": list(robot),
            "asked_at_s": now_s,
            "latency_s": None,
            "applied_at_s": None,
            "superseded": False,
        }
        request = DecisionRequest(trigger, robot, now_s, tuple(self.excluded), record)
        self.log.append(record)
        if self.keep_log is not None and len(self.log) > self.keep_log:
            del self.log[: len(self.log) - self.keep_log]
        self.awaiting = request
        self.last_asked_s = now_s
        return request

    def deliver(self, request: DecisionRequest, decision: Decision, latency_s: float) -> None:
        """The planner's ``decision`` for ``request``, which took ``latency_s`` to come.

        Applied at once when it took no time since the last update; otherwise when it
        arrives (:meth:`update`, :meth:`arrived`). A request no longer awaited (a direct
        drive to the goal replaced it) is recorded as superseded and never applied.
        """
        request.decision, request.latency_s = decision, float(latency_s)
        context = dict(request.record)
        # the decision's fields first, then why and when it was asked, as the results files list them
        request.record.clear()
        request.record.update(decision_record(decision))
        request.record.update(context, latency_s=request.latency_s)
        if request is not self.awaiting:
            request.record["superseded"] = True
        elif request.arrives_s <= self._now_s:
            self._apply(request, self._now_s)

    def arrived(self, now_s: float) -> None:
        """The driver waited for the decision awaited, delivered, and it is here at ``now_s``:
        apply it."""
        request = self.awaiting
        if request is None or request.decision is None:
            raise VlmnavError("Navigator.arrived(): no delivered decision is awaited")
        self._apply(request, now_s)

    def target_unreachable(self) -> None:
        """The trajectory planner found no way to the current target: decide again,
        leaving it out."""
        self.subgoal_done = True
        self.excluded.append(self.target_xy)

    def close(self) -> None:
        """The navigation has ended: a decision still awaited is recorded as never applied."""
        if self.awaiting is not None:
            self.awaiting.record["superseded"] = True
            self.awaiting = None

    # -- the rules ---------------------------------------------------------------

    def _apply(self, request: DecisionRequest, now_s: float) -> None:
        """Make an arrived decision's subgoal the current one, unless it is stale."""
        self.awaiting = None
        stale_m = self.settings.planner.stale_after_m
        moved = math.dist(self._poses[-1], request.robot_xy)
        if stale_m is not None and moved > stale_m:
            request.record["superseded"] = True
            request.record["dropped"] = (
                f"stale: the robot moved {moved:.1f} m while it was decided "
                f"(planner.stale_after_m {stale_m:g})"
            )
            return
        request.record["applied_at_s"] = now_s
        self.applied = request
        d = request.decision
        was_straight_on = self.subgoal_xy is not None and self.subgoal_kind in _HEADING_FOR_GOAL
        self.subgoal_xy = (float(d.subgoal_xy[0]), float(d.subgoal_xy[1]))
        self.subgoal_kind = d.subgoal.kind if d.subgoal is not None else None
        if d.subgoal is not None and d.subgoal.known_way_out:
            # straight on out of a window without frontiers: a place to drive to
            self.subgoal_kind = "way out"
        elif d.beyond_view:
            # no candidate in the window: the frontier beyond it, driven to like any
            # frontier. Asking again each cycle on the way would let straight on, back in
            # view as the robot swings, pull it back to where it stalled.
            self.subgoal_kind = "frontier"
        if not (was_straight_on and self.subgoal_kind in _HEADING_FOR_GOAL):
            # a new subgoal (straight on again is the same way on): the robot has not
            # stalled on it yet, whatever it did before
            self._stall_from = self.cycles - 1
        self.subgoal_done = False

    def _trigger(self, grid: Grid2D, now_s: float) -> str | None:
        """Why the high-level planner must decide again now (docs/robot.md), or ``None``."""
        p = self.settings.planner
        if self.subgoal_xy is None:
            return "start"
        if self.subgoal_kind is None:
            # no candidate and no frontier beyond the window (or no view could be built):
            # heading for the goal, asking again each cycle, for the map grows
            return "no candidate in view"
        if self.subgoal_done:
            return "subgoal reached or unreachable"
        if self._stalled():
            # the local planner oscillates (DYNUS can, between two ways round a wall): the
            # place counts as unreachable, as when its search fails
            self.excluded.append(self.subgoal_xy)
            self.subgoal_done = True
            self._stall_from = self.cycles - 1
            return "no progress toward the subgoal"
        if self.subgoal_kind == "projection":
            # the goal's projection moves with the robot: each decision holds for one cycle
            return "heading for the goal's projection"
        robot = self._poses[-1]
        if math.dist(robot, self.subgoal_xy) <= p.subgoal_reached_m:
            self.subgoal_done = True
            if self.subgoal_kind == "frontier" and near_frontier(grid, self.subgoal_xy):
                # standing on it showed nothing beyond (a 3D LiDAR's blind zone; in 2D,
                # unknown cells behind a staircase wall that no ray reaches): choosing it
                # again would only swing the robot back to it
                self.excluded.append(self.subgoal_xy)
                return "frontier reached and still unseen beyond"
            return "subgoal reached"
        if self.subgoal_kind == "frontier" and not near_frontier(grid, self.subgoal_xy):
            return "subgoal no longer a frontier"
        if p.redecide_period_s is not None and now_s - self.last_asked_s >= p.redecide_period_s:
            return "period"
        return None

    def _stalled(self) -> bool:
        """Has the robot stayed within ``sim.stuck_radius_m`` for ``sim.stall_steps`` cycles,
        all since the last stall reported and since its subgoal was set?"""
        n = self.settings.sim.stall_steps
        if n is None or self.cycles - 1 - self._stall_from < n or self.cycles <= n:
            return False
        r = self.settings.sim.stuck_radius_m
        here = self._poses[-1]
        return all(math.dist(p, here) <= r for p in self._poses)  # the last n + 1

    def goal_known_reachable(self, grid: Grid2D) -> bool:
        """As the planning view judges it: a passable cell near the goal is connected to the
        robot through known free space. Checked only once known free space nears the goal."""
        r = self.settings.robot.radius_m
        goal_cell = grid.world_to_cell(self.goal_xy)
        if not grid.contains_cell(goal_cell):
            return False  # a goal beyond the map's edge: nothing is known there
        # cheap test first: no known free cell near the goal, no need for the whole map
        if nearest_true(grid.states == FREE, goal_cell, r / grid.resolution + 2) is None:
            return False
        try:
            reach = reachable_map(grid, self._poses[-1], r)
        except VlmnavError:
            return False
        return reach.reachable_near(goal_cell) is not None

    def _head_for_goal(self, now_s: float) -> None:
        """The goal is reachable through known free space: go straight to it, no scorer."""
        self.close()  # a decision in flight is superseded
        request = self.ask("goal reachable through known free space", now_s)
        self.deliver(request, Decision(subgoal_xy=self.goal_xy, label="G", source="direct"), 0.0)
        self.subgoal_kind = "goal"


def near_frontier(grid: Grid2D, xy, radius_cells: int = 2) -> bool:
    """Is there a frontier cell (free, with an unknown 8-neighbour) within ``radius_cells``
    of ``xy``? The frontier moves a little as the map grows; a cell or two of slack keeps
    a subgoal valid until the unknown space beyond it is really seen."""
    ix, iy = grid.world_to_cell(xy)
    lo = (max(ix - radius_cells - 1, 0), max(iy - radius_cells - 1, 0))
    hi = (min(ix + radius_cells + 2, grid.shape[0]), min(iy + radius_cells + 2, grid.shape[1]))
    window = grid.states[lo[0] : hi[0], lo[1] : hi[1]]
    mask = frontier_mask(window)
    # the window's rim stands in for the map beyond it: judge the inner cells only
    ix0, iy0 = max(ix - radius_cells, 0) - lo[0], max(iy - radius_cells, 0) - lo[1]
    ix1 = min(ix + radius_cells + 1, grid.shape[0]) - lo[0]
    iy1 = min(iy + radius_cells + 1, grid.shape[1]) - lo[1]
    return bool(mask[ix0:ix1, iy0:iy1].any())


def decision_record(decision: Decision) -> dict:
    """``Decision.to_dict()`` without the heavy parts (the view keeps its target and window)."""
    d = decision.to_dict()
    view = d.pop("view", None)
    if view is not None:
        d["target"] = view.get("target")
        d["window"] = view.get("window")
    return d
