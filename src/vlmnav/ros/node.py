"""The vlmnav node: maps and poses in, the trajectory planner's goal out.

:class:`NavigationNode` is the node's logic, apart from any transport: hand it messages
(:meth:`~NavigationNode.on_occupancy_grid`, :meth:`~NavigationNode.on_cloud`,
:meth:`~NavigationNode.on_pose`, :meth:`~NavigationNode.on_goal`) and call
:meth:`~NavigationNode.spin_once` often. Each new map is one cycle of the
:class:`~vlmnav.navigation.Navigator`, the policy the simulator measures; decisions run
in a worker thread, so a VLM call never holds up the messages, and a map that arrives
meanwhile is the one the next decision sees. What it sends goes to an :class:`Outputs`:
DDS topics for ``vlmnav ros node`` (:mod:`vlmnav.ros.dds`), files for
``vlmnav ros replay`` (:mod:`vlmnav.ros.replay`).

A message that cannot be used (sizes that disagree, a NaN pose, another frame, a cloud
without x/y/z) is logged and skipped; nothing a message or a model does stops the node.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from vlmnav.candidates.view import to_2d
from vlmnav.errors import MapError, PoseError, VlmnavError
from vlmnav.maps.grid import Grid2D
from vlmnav.maps.ros import from_occupancy_grid
from vlmnav.navigation import DecisionRequest, Navigator
from vlmnav.planner.decision import Decision
from vlmnav.planner.planner import Planner
from vlmnav.ros.convert import cloud_points, pose_xy, stamp_seconds, voxel_grid_from_clouds
from vlmnav.settings import Settings

log = logging.getLogger("vlmnav.ros")

CLOUDS = ("occupied", "free", "unknown")

#: What a decision's ``navigation`` part holds (its record in the navigator's log).
NAVIGATION_FIELDS = ("trigger", "robot_xy", "asked_at_s", "latency_s", "applied_at_s", "superseded", "dropped")

#: Decision records a node's navigator keeps (each has gone out on the decision topic).
KEEP_DECISIONS = 100


class Outputs(Protocol):
    """Where the node's results go."""

    def term_goal(self, xyz: tuple[float, float, float], frame_id: str) -> None:
        """The trajectory planner's new goal."""

    def decision(self, decision: Decision, record: dict) -> None:
        """A decision has arrived (``record``: its entry in the navigator's log)."""

    def status(self, status: dict) -> None:
        """The state after a map update or a decision."""


@dataclass
class _InFlight:
    nav: Navigator
    request: DecisionRequest
    future: Future


class WorkerThread(Executor):
    """One daemon thread that runs the jobs in turn. Stopping the node does not wait for a
    decision in flight (a VLM's can take a minute); it is recorded as never applied."""

    def __init__(self, name: str = "vlmnav-decide") -> None:
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        self._jobs.put((future, fn, args, kwargs))
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._jobs.put(None)
        if wait:
            self._thread.join()

    def _run(self) -> None:
        while (job := self._jobs.get()) is not None:
            future, fn, args, kwargs = job
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(fn(*args, **kwargs))
            except BaseException as exc:  # handed to the node through the future
                future.set_exception(exc)


class InlineExecutor(Executor):
    """Runs each job as it is submitted (the replay decides in bag time, not in a thread)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # handed to the caller through the future
            future.set_exception(exc)
        return future


class NavigationNode:
    """The node's logic (see the module docstring).

    Parameters
    ----------
    goal_xy
        The goal, or ``None`` to wait for one (:meth:`on_goal`).
    settings
        All settings; ``settings.ros`` for the node's own.
    outputs
        Where the goals, decisions and status go.
    planner
        The planner; by default ``Planner(settings)``.
    clock
        Seconds, monotonic: the navigator's time. The replay passes the bag's.
    executor
        Where decisions run; by default one daemon worker thread (:class:`WorkerThread`).
    """

    def __init__(
        self,
        goal_xy,
        settings: Settings,
        outputs: Outputs,
        planner: Planner | None = None,
        clock: Callable[[], float] = time.monotonic,
        executor: Executor | None = None,
    ) -> None:
        self.settings = settings
        self.outputs = outputs
        self.planner = planner or Planner(settings)
        self.clock = clock
        self._t0 = clock()
        self.executor = executor or WorkerThread()
        self.nav: Navigator | None = self._navigator(goal_xy) if goal_xy is not None else None
        self.frame_id: str | None = settings.ros.frame_id
        self.map_2d: Grid2D | None = None
        self.map_stamp_s: float | None = None
        self._new_map = False
        self._clouds: dict[str, np.ndarray | None] = dict.fromkeys(CLOUDS)
        self.robot_xy: tuple[float, float] | None = None
        self.robot_z = 0.0
        self.in_flight: _InFlight | None = None
        self.sent: tuple[float, float] | None = None
        self.cycles = 0
        self.decisions = 0
        self.skipped = 0
        self._said: set[str] = set()

    # -- inputs ----------------------------------------------------------------

    def now(self) -> float:
        return self.clock() - self._t0

    def on_occupancy_grid(self, msg: Any) -> None:
        """A ``nav_msgs/OccupancyGrid``: the robot's map."""
        with self._skipping("map"):
            self._check_frame(msg.header, "map")
            self._set_map(from_occupancy_grid(msg), msg.header)

    def on_cloud(self, kind: str, msg: Any) -> None:
        """A ``sensor_msgs/PointCloud2`` of ``kind`` (``occupied``, ``free``, ``unknown``)
        voxel centres; the map is rebuilt when the occupied cloud arrives."""
        with self._skipping(f"{kind} voxel cloud"):
            if kind not in CLOUDS:
                raise MapError(f"unknown voxel cloud {kind!r}; expected one of {', '.join(CLOUDS)}")
            self._check_frame(msg.header, f"{kind} voxel cloud")
            self._clouds[kind] = cloud_points(msg)
            if kind != "occupied":
                return
            if self._clouds["free"] is None and self._clouds["unknown"] is None:
                self._say_once("clouds", "voxel map: waiting for the free or unknown voxel cloud")
                return
            voxels = voxel_grid_from_clouds(
                self._clouds["occupied"], self._clouds["free"], self._clouds["unknown"],
                voxel_size_m=self.settings.ros.voxel_size_m,
            )
            self._set_map(to_2d(voxels, self.settings), msg.header)

    def on_pose(self, msg: Any) -> None:
        """A ``nav_msgs/Odometry`` or ``geometry_msgs/PoseStamped``: where the robot is."""
        with self._skipping("pose"):
            self._check_frame(msg.header, "pose")
            xy = pose_xy(msg, "robot pose")
            pose = getattr(msg.pose, "pose", msg.pose)
            z = float(pose.position.z)
            self.robot_xy, self.robot_z = xy, z if math.isfinite(z) else self.robot_z

    def on_goal(self, msg: Any) -> None:
        """A ``geometry_msgs/PoseStamped``: the new goal, which replaces the current one."""
        with self._skipping("goal"):
            self._check_frame(msg.header, "goal")
            self.set_goal(pose_xy(msg, "goal"))

    def set_goal(self, goal_xy) -> None:
        """Navigate to ``goal_xy`` from now on (a decision in flight for the old goal is dropped)."""
        if self.nav is not None:
            self.nav.close()
        self.nav = self._navigator(goal_xy)
        self.sent = None
        self._new_map = self.map_2d is not None  # decide on the map there is
        log.info("goal (%.2f, %.2f)", *self.nav.goal_xy)

    # -- the loop ----------------------------------------------------------------

    def spin_once(self) -> bool:
        """Take in an arrived decision, run a cycle on a new map; ``True`` if anything happened."""
        did = self._collect()
        if self._new_map and self.nav is not None and self.robot_xy is not None and self.map_2d is not None:
            self._new_map = False
            self._cycle()
            did = True
        return did

    def close(self) -> None:
        """Stop: a decision in flight is recorded as never applied."""
        if self.nav is not None:
            self.nav.close()
        self.executor.shutdown(wait=False)

    # -- internals ---------------------------------------------------------------

    def _navigator(self, goal_xy) -> Navigator:
        # a node runs for hours: its navigator keeps the last decisions' records only
        return Navigator(goal_xy, self.settings, keep_log=KEEP_DECISIONS)

    def _set_map(self, grid_2d: Grid2D, header: Any) -> None:
        # the planner is given the 2D map too: it would flatten a voxel grid the same way
        self.map_2d = grid_2d
        self.map_stamp_s = stamp_seconds(header)
        self._new_map = True

    def _cycle(self) -> None:
        nav, now = self.nav, self.now()
        before = nav.applied
        try:
            trigger = nav.update(self.map_2d, self.robot_xy, now)
        except Exception as exc:  # nothing a map does may stop the node: skip the cycle, say why
            log.debug("cycle failed", exc_info=True)
            self.skip("map update", exc)
            return
        self.cycles += 1
        if nav.applied is not before:  # a direct drive to the goal, decided without the planner
            self._note_decision(nav.applied.decision, nav.applied.record)
            self.outputs.decision(nav.applied.decision, nav.applied.record)
        if trigger is not None and self.in_flight is None:
            request = nav.ask(trigger, now)
            future = self.executor.submit(
                self.planner.decide, self.map_2d, request.robot_xy, nav.goal_xy, request.exclude_xy
            )
            self.in_flight = _InFlight(nav, request, future)
            if self._collect(trigger):  # an inline executor (the replay) has decided already
                return
        self._send(trigger)

    def _collect(self, trigger: str | None = None) -> bool:
        job = self.in_flight
        if job is None or not job.future.done():
            return False
        self.in_flight = None
        # on the node's clock: the replay's, the bag's, stands still while it decides
        latency = self.now() - job.request.asked_at_s
        try:
            decision = job.future.result()
        except Exception as exc:  # planner.decide returns a decision for what a model does
            log.error("decision failed: %s: %s", type(exc).__name__, exc)
            decision = Decision(subgoal_xy=job.nav.goal_xy, label="", source="fallback",
                                fallback_reason=f"the planner raised {type(exc).__name__}: {exc}")
        job.nav.deliver(job.request, decision, latency)
        if job.nav.awaiting is job.request:
            job.nav.arrived(self.now())
        self._note_decision(decision, job.request.record)
        if job.nav is self.nav:
            self._send(trigger)  # the trajectory planner first: the rest can wait
        self.outputs.decision(decision, job.request.record)
        return True

    def _send(self, trigger: str | None) -> None:
        nav = self.nav
        if not nav.waiting and nav.target_xy != self.sent:
            self.sent = nav.target_xy
            z = self.settings.ros.goal_z_m
            self.outputs.term_goal((*nav.target_xy, self.robot_z if z is None else z), self.frame_id or "map")
        self.outputs.status({
            "map_stamp_s": self.map_stamp_s,
            "cycle": self.cycles,
            "robot_xy": list(self.robot_xy) if self.robot_xy else None,
            "goal_xy": list(nav.goal_xy),
            "target_xy": list(nav.target_xy),
            "trigger": trigger,
            "waiting": nav.waiting,
            "deciding": self.in_flight is not None,
            "heading_for_goal": nav.heading_for_goal,
            "decisions": self.decisions,
            "skipped": self.skipped,
        })

    def _note_decision(self, decision: Decision, record: dict) -> None:
        self.decisions += 1
        fallback = f", fallback: {decision.fallback_reason}" if decision.fallback_reason else ""
        fate = record.get("dropped") or ("superseded" if record["superseded"] else "applied")
        log.info(
            "decision %s %s -> (%.2f, %.2f), %.2f s (%s; %s)%s",
            decision.source, decision.label or "-", *decision.subgoal_xy, record["latency_s"],
            record["trigger"], fate, fallback,
        )

    def _check_frame(self, header: Any, what: str) -> None:
        frame = str(header.frame_id).lstrip("/")
        if self.frame_id is None:
            if what == "map" or what.endswith("voxel cloud"):
                self.frame_id = frame
            return
        if frame and frame != self.frame_id:
            raise MapError(f"{what} in frame {frame!r}, the map's is {self.frame_id!r} (vlmnav does no TF)")

    @contextmanager
    def _skipping(self, what: str) -> Iterator[None]:
        """Log and skip a message that cannot be used: the node never dies on input."""
        try:
            yield
        except (VlmnavError, AttributeError, TypeError, ValueError, IndexError, KeyError) as exc:
            self.skip(what, exc)

    def skip(self, what: str, exc: BaseException) -> None:
        """Log a message that could not be used, and count it."""
        self.skipped += 1
        reason = str(exc) if isinstance(exc, MapError | PoseError | VlmnavError) else f"{type(exc).__name__}: {exc}"
        log.warning("%s skipped: %s", what, reason)

    def _say_once(self, key: str, text: str) -> None:
        if key not in self._said:
            self._said.add(key)
            log.info(text)



def decision_json(decision: Decision, record: dict) -> dict:
    """A decision as the node publishes and the replay writes it: the ``vlmnav score --json``
    object, and under ``navigation`` why and when it was asked and what became of it."""
    d = decision.to_dict()
    d["navigation"] = {k: record.get(k) for k in NAVIGATION_FIELDS}
    return d
