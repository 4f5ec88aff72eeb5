"""The node on DDS: ROS 2 topics through Cyclone DDS, with no ROS installed.

Topic names, type names, CDR and ``ROS_DOMAIN_ID`` follow ROS 2's conventions, so the node
talks to ROS 2 nodes on Fast DDS or Cyclone DDS (docs: "Use it from a robot").
The readers' QoS match the usual publishers: the map reliable and transient local (or
volatile, ``ros.map_durability``), voxel clouds reliable, poses best effort (which matches
any publisher), goals reliable. ``term_goal`` is reliable, volatile, depth 10, as DYNUS
subscribes.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from vlmnav.errors import ConfigError
from vlmnav.planner.decision import Decision
from vlmnav.ros import messages as m
from vlmnav.ros.convert import resolve_topic
from vlmnav.ros.node import NavigationNode, decision_json
from vlmnav.settings import RosSettings, Settings

try:
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
except ImportError as exc:  # pragma: no cover - exercised without the extra
    from vlmnav.errors import missing_extra

    raise missing_extra("cyclonedds", "ros") from exc

log = logging.getLogger("vlmnav.ros")

_RELIABLE = Policy.Reliability.Reliable(duration(seconds=1))
QOS_MAP = Qos(_RELIABLE, Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
QOS_MAP_VOLATILE = Qos(_RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(1))
QOS_CLOUD = Qos(_RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(1))
QOS_POSE = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(1))
QOS_GOAL = Qos(_RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(10))
QOS_TERM_GOAL = Qos(_RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(10))
QOS_OUT = Qos(_RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(10))
QOS_IMAGE = Qos(_RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(1))


def domain_id() -> int:
    """``ROS_DOMAIN_ID`` (default 0); :class:`ConfigError` when it is not a domain id."""
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError:
        value = -1
    if not 0 <= value <= 232:
        raise ConfigError(f"ROS_DOMAIN_ID must be a whole number from 0 to 232, got {raw!r}")
    return value


def stamp_now() -> m.Time:
    sec, nsec = divmod(time.time_ns(), 1_000_000_000)
    return m.Time(sec, nsec)


def ros_dds_topic(participant: DomainParticipant, ros: RosSettings, name: str, kind: type) -> Topic:
    """The DDS topic of a topic setting: under the namespace, ``rt/`` in front, as ROS 2 names it."""
    return Topic(participant, m.ros_topic(resolve_topic(ros.namespace, name)), kind)


@dataclass
class _Input:
    reader: DataReader
    kind: type
    handle: Any  # a callable taking one message
    what: str


class DdsOutputs:
    """The node's outputs as ROS 2 topics."""

    def __init__(self, participant: DomainParticipant, ros: RosSettings) -> None:
        def writer(name: str, kind: type, qos: Qos) -> DataWriter:
            return DataWriter(participant, ros_dds_topic(participant, ros, name, kind), qos)

        self.goal_writer = writer(ros.term_goal_topic, m.PoseStamped, QOS_TERM_GOAL)
        self.decision_writer = writer(ros.decision_topic, m.String, QOS_OUT)
        self.status_writer = writer(ros.status_topic, m.String, QOS_OUT)
        self.image_writer = writer(ros.image_topic, m.Image, QOS_IMAGE)
        self.frame_id = "map"

    def term_goal(self, xyz, frame_id: str) -> None:
        self.frame_id = frame_id
        pose = m.Pose(m.Point(*map(float, xyz)), m.Quaternion())
        self.goal_writer.write(m.PoseStamped(m.Header(stamp_now(), frame_id), pose))

    def decision(self, decision: Decision, record: dict) -> None:
        self.decision_writer.write(m.String(json.dumps(decision_json(decision, record))))
        # drawn only for a subscriber: a picture costs tens of milliseconds of the loop
        if decision.view is not None and self.image_writer.get_matched_subscriptions():
            from vlmnav.render.image import render_window

            rgb = np.asarray(render_window(decision.view).convert("RGB"))
            h, w = rgb.shape[:2]
            header = m.Header(stamp_now(), self.frame_id)
            self.image_writer.write(m.Image(header, h, w, "rgb8", 0, 3 * w, rgb.tobytes()))

    def status(self, status: dict) -> None:
        self.status_writer.write(m.String(json.dumps(status, separators=(",", ":"))))


class DdsNode:
    """:class:`~vlmnav.ros.node.NavigationNode` on DDS: readers in, writers out.

    :meth:`spin` runs until ``stop`` is set (Ctrl-C in ``vlmnav ros node``).
    """

    def __init__(self, goal_xy, settings: Settings, planner=None, participant: DomainParticipant | None = None):
        self.participant = participant or DomainParticipant(domain_id())
        ros = settings.ros
        self.outputs = DdsOutputs(self.participant, ros)
        self.node = NavigationNode(goal_xy, settings, self.outputs, planner=planner)
        self.inputs: list[_Input] = []
        # the pose before the maps: a map update cycles with the freshest pose taken with it
        pose_type = m.Odometry if ros.pose_type == "odometry" else m.PoseStamped
        self._input(ros.pose_topic, pose_type, QOS_POSE, self.node.on_pose, "pose")
        if ros.map_source == "occupancy":
            qos = QOS_MAP if ros.map_durability == "transient_local" else QOS_MAP_VOLATILE
            self._input(ros.map_topic, m.OccupancyGrid, qos, self.node.on_occupancy_grid, "map")
        else:
            # the free and unknown clouds first: an occupied cloud rebuilds the map at once
            for kind, topic in (("free", ros.free_topic), ("unknown", ros.unknown_topic),
                                ("occupied", ros.occupied_topic)):
                self._input(topic, m.PointCloud2, QOS_CLOUD,
                            lambda msg, kind=kind: self.node.on_cloud(kind, msg), f"{kind} voxel cloud")
        self._input(ros.goal_topic, m.PoseStamped, QOS_GOAL, self.node.on_goal, "goal")

    def topics(self) -> list[tuple[str, str, str]]:
        """``(ROS topic, ROS type, direction)`` of every topic, for the log and the docs."""
        out = [(r.reader.topic.name, m.ros_type_name(r.reader.topic.data_type), "in") for r in self.inputs]
        for w in (self.outputs.goal_writer, self.outputs.decision_writer, self.outputs.status_writer,
                  self.outputs.image_writer):
            out.append((w.topic.name, m.ros_type_name(w.topic.data_type), "out"))
        return [("/" + name.removeprefix("rt/"), kind, way) for name, kind, way in out]

    def _input(self, name: str, kind: type, qos: Qos, handle, what: str) -> None:
        topic = ros_dds_topic(self.participant, self.node.settings.ros, name, kind)
        self.inputs.append(_Input(DataReader(self.participant, topic, qos), kind, handle, what))

    def poll(self) -> bool:
        """Hand every arrived message to the node; ``True`` if there was one."""
        got = False
        for inp in self.inputs:
            while True:
                try:
                    samples = inp.reader.take(N=1)
                except Exception as exc:  # bytes that are not this type: skipped, the rest next time
                    self.node.skip(inp.what, exc)
                    got = True
                    break
                if not samples:
                    break
                got = True
                if isinstance(samples[0], inp.kind):  # not a disposal or other invalid sample
                    inp.handle(samples[0])
        return got

    def spin(self, stop: threading.Event, period_s: float = 0.005) -> None:
        """Poll and cycle until ``stop`` is set."""
        while not stop.is_set():
            got = self.poll()
            did = self.node.spin_once()
            if not got and not did:
                stop.wait(period_s)

    def close(self) -> None:
        self.node.close()
