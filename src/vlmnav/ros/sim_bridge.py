"""The simulator on DDS: a node decides, the simulated robot drives to its ``term_goal``.

:func:`run_episode_over_dds` runs one simulated episode whose high-level targets come
from a vlmnav node in another process (``vlmnav ros node``): each cycle the simulator
publishes the robot's odometry and its sensed 2D map, waits until the node has taken that
map in (its status names the map's stamp, with no decision in flight), and drives toward
the last ``term_goal`` the node sent. The cycles go in lock step, so the episode is the
one the simulator runs in-process with the same planner, up to what DDS cannot carry
(the simulated trajectory planner's "no way there", which a robot's does not send).
"""

from __future__ import annotations

import json
import time
from functools import partial

from vlmnav.errors import VlmnavError
from vlmnav.maps.grid import Grid2D
from vlmnav.ros import messages as m
from vlmnav.ros.dds import QOS_MAP, QOS_OUT, QOS_POSE, QOS_TERM_GOAL, ros_dds_topic
from vlmnav.settings import Settings
from vlmnav.sim.episode import EpisodeRun, run_episode
from vlmnav.sim.results import EpisodeResult

try:
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
except ImportError as exc:  # pragma: no cover - exercised without the extra
    from vlmnav.errors import missing_extra

    raise missing_extra("cyclonedds", "ros") from exc


class _Remote:
    """Stands for the node in the episode: a high-level planner that decides elsewhere."""

    high_level = True

    def __init__(self, name: str) -> None:
        self.name = name


class _Bridge:
    def __init__(self, participant: DomainParticipant, settings: Settings, timeout_s: float) -> None:
        ros = settings.ros

        def topic(name, kind):
            return ros_dds_topic(participant, ros, name, kind)

        self.map = DataWriter(participant, topic(ros.map_topic, m.OccupancyGrid), QOS_MAP)
        self.odom = DataWriter(participant, topic(ros.pose_topic, m.Odometry), QOS_POSE)
        self.term_goal = DataReader(participant, topic(ros.term_goal_topic, m.PoseStamped), QOS_TERM_GOAL)
        self.status = DataReader(participant, topic(ros.status_topic, m.String), QOS_OUT)
        self.timeout_s = timeout_s
        self.z = settings.sensor.height_m
        self.target: tuple[float, float] | None = None

    def wait_until_matched(self) -> None:
        end = time.monotonic() + self.timeout_s
        while time.monotonic() < end:
            if self.map.get_matched_subscriptions() and self.status.get_matched_publications():
                return
            time.sleep(0.02)
        raise VlmnavError(f"no vlmnav node on {self.map.topic.name} within {self.timeout_s:g} s")

    def cycle(self, grid: Grid2D, robot_xy, stamp_s: float) -> tuple[float, float]:
        self.odom.write(m.odometry((*robot_xy, self.z), stamp_s=stamp_s))
        time.sleep(0.002)  # the pose before the map: the node's cycle uses the pose it has
        self.map.write(m.occupancy_grid(grid, stamp_s=stamp_s))
        end = time.monotonic() + self.timeout_s
        status = None
        while status is None:
            for msg in self.status.take(N=64):
                s = json.loads(msg.data)
                if s["map_stamp_s"] == stamp_s and not s["deciding"]:
                    status = s
            if time.monotonic() > end:
                raise VlmnavError(f"the node did not take map {stamp_s:g} in {self.timeout_s:g} s")
            if status is None:
                time.sleep(0.001)
        if status["robot_xy"] != [float(v) for v in robot_xy]:
            raise VlmnavError(f"the node decided at {status['robot_xy']}, not where the robot is, {list(robot_xy)}")
        wanted = tuple(status["target_xy"])
        while True:  # the term_goal of that state (it may come just after the status)
            for goal in self.term_goal.take(N=64):
                self.target = (goal.pose.position.x, goal.pose.position.y)
            if self.target == wanted or status["waiting"] or time.monotonic() > end:
                return self.target if self.target is not None else robot_xy
            time.sleep(0.001)


class DdsEpisodeRun(EpisodeRun):
    """An episode whose high-level target is the node's ``term_goal`` (module docstring)."""

    def __init__(self, *args, bridge: _Bridge, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.bridge = bridge

    def _high_level_target(self, grid: Grid2D) -> tuple[float, float]:
        return self.bridge.cycle(grid, self.pos, float(self.steps + 1))


def run_episode_over_dds(
    world,
    start,
    goal,
    settings: Settings | None = None,
    seed: int | None = None,
    participant: DomainParticipant | None = None,
    timeout_s: float = 30.0,
) -> EpisodeResult:
    """One episode in ``world`` decided by the node on DDS (see the module docstring).

    The node must run with the same goal, namespace and settings; ``participant`` is on
    its domain (by default ``ROS_DOMAIN_ID``'s).
    """
    from vlmnav.ros.dds import domain_id

    settings = settings or Settings()
    bridge = _Bridge(participant or DomainParticipant(domain_id()), settings, timeout_s)
    bridge.wait_until_matched()
    return run_episode(world, start, goal, _Remote("node over DDS"), settings, seed,
                       run_type=partial(DdsEpisodeRun, bridge=bridge))
