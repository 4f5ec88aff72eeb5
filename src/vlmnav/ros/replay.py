"""``vlmnav ros replay``: the node's policy over a recorded ROS 2 bag.

The bag's maps and poses go, in the order recorded, to the same
:class:`~vlmnav.ros.node.NavigationNode` the robot runs, on the bag's clock; each decision
is taken at once (the robot in the bag did not wait for this model), so a flight can be
re-decided offline with another model or scorer. Written to ``out``, each as it happens,
so that a stopped replay keeps what it did:

* ``decisions.jsonl``: every decision (the ``vlmnav score --json`` form) with its
  ``navigation`` record (trigger, robot, times, fate);
* ``figures/decision-NNN.png``: the map the scorer saw, the beliefs and MADs;
* ``timeline.csv``: per map update, the bag time, the robot, the target and why;
* ``summary.json``: the counts, at the end.
"""

from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path

from vlmnav.errors import MapError, missing_extra
from vlmnav.maps.ros import _bag_errors
from vlmnav.planner.decision import Decision
from vlmnav.ros.convert import resolve_topic
from vlmnav.ros.node import InlineExecutor, NavigationNode, decision_json
from vlmnav.settings import Settings


class FileOutputs:
    """The node's outputs as files in ``out`` (see the module docstring)."""

    def __init__(self, out: Path, clock) -> None:
        self.out = out
        self.clock = clock
        (out / "figures").mkdir(parents=True, exist_ok=True)
        self.decisions = 0
        self._decisions = (out / "decisions.jsonl").open("w", encoding="utf-8")
        self._timeline_file = (out / "timeline.csv").open("w", encoding="utf-8", newline="")
        self._timeline = csv.writer(self._timeline_file)
        self._timeline.writerow(["bag_time_s", "robot_x", "robot_y", "target_x", "target_y", "trigger",
                                 "waiting", "heading_for_goal", "decisions"])
        self.goals: list[tuple[float, tuple[float, float, float]]] = []

    def term_goal(self, xyz, frame_id: str) -> None:
        self.goals.append((self.clock(), tuple(xyz)))

    def decision(self, decision: Decision, record: dict) -> None:
        self.decisions += 1
        self._decisions.write(json.dumps(decision_json(decision, record)) + "\n")
        self._decisions.flush()
        if decision.view is not None:
            from vlmnav.render.figure import decision_figure

            decision_figure(decision.view, decision.scores, self.out / "figures" / f"decision-{self.decisions:03d}.png")

    def status(self, status: dict) -> None:
        robot, target = status["robot_xy"] or [None, None], status["target_xy"]
        self._timeline.writerow([f"{self.clock():.3f}", *robot, *target, status["trigger"] or "",
                                 int(status["waiting"]), int(status["heading_for_goal"]), status["decisions"]])
        self._timeline_file.flush()

    def close(self) -> None:
        self._decisions.close()
        self._timeline_file.close()


def replay_bag(bag: str | Path, goal_xy, settings: Settings, out: str | Path) -> dict:
    """Run the node's policy over ``bag`` toward ``goal_xy``; writes ``out`` (module docstring).

    Raises :class:`~vlmnav.errors.MapError` for a missing or unreadable bag, or one without
    the map or pose topic (the message lists its topics).
    """
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise missing_extra("rosbags", "ros") from None
    path, out = Path(bag), Path(out)
    if not path.exists():
        raise MapError(f"bag {str(path)!r} does not exist")
    ros = settings.ros
    wanted: dict[str, str] = {}
    if ros.map_source == "occupancy":
        wanted[resolve_topic(ros.namespace, ros.map_topic)] = "map"
    else:
        for kind, name in (("occupied", ros.occupied_topic), ("free", ros.free_topic), ("unknown", ros.unknown_topic)):
            wanted[resolve_topic(ros.namespace, name)] = kind
    wanted[resolve_topic(ros.namespace, ros.pose_topic)] = "pose"
    wanted[resolve_topic(ros.namespace, ros.goal_topic)] = "goal"
    now = [0.0]
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    with _bag_errors(path), AnyReader([path], default_typestore=typestore) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        have = {wanted[c.topic] for c in connections}
        need = {"pose", "map" if ros.map_source == "occupancy" else "occupied"}
        if not need <= have:
            found = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})) or "none"
            missing = ", ".join(t for t, k in wanted.items() if k in need - have)
            raise MapError(f"bag {str(path)!r} has no {missing}; its topics: {found}")
        messages = reader.messages(connections=connections)
        first = next(messages, None)
        if first is None:
            raise MapError(f"bag {str(path)!r} holds no message on {', '.join(sorted(wanted))}")
        t0 = first[1]
        outputs = FileOutputs(out, lambda: now[0])
        node = NavigationNode(goal_xy, settings, outputs, clock=lambda: now[0], executor=InlineExecutor())
        try:
            for connection, timestamp, raw in itertools.chain([first], messages):
                now[0] = (timestamp - t0) * 1e-9
                try:
                    msg = reader.deserialize(raw, connection.msgtype)
                except Exception as exc:  # a damaged message: skipped, as the node does
                    node.skip(connection.topic, exc)
                    continue
                kind = wanted[connection.topic]
                if kind == "map":
                    node.on_occupancy_grid(msg)
                elif kind == "pose":
                    node.on_pose(msg)
                elif kind == "goal":
                    node.on_goal(msg)
                else:
                    node.on_cloud(kind, msg)
                node.spin_once()
        finally:
            node.close()
            outputs.close()
    summary = {
        "bag": str(path),
        "goal_xy": list(goal_xy),
        "map_updates": node.cycles,
        "decisions": outputs.decisions,
        "goals_sent": len(outputs.goals),
        "messages_skipped": node.skipped,
        "duration_s": now[0],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary

