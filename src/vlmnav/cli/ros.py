"""``vlmnav ros``: vlmnav in a ROS 2 stack.

``vlmnav ros node --namespace NX01 --goal 36 42 [--model SPEC] [--config FILE]`` runs the
node on DDS (:mod:`vlmnav.ros.dds`) until Ctrl-C: maps and odometry in, the trajectory
planner's goal out on ``/<ns>/term_goal``, one log line per decision.

``vlmnav ros replay BAG --goal X Y [--map-topic T] [--pose-topic T] --out DIR`` runs the
same policy over a recorded ROS 2 bag (:mod:`vlmnav.ros.replay`).

Both need ``pip install 'vlmnav[ros]'``.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path

from vlmnav.errors import ConfigError
from vlmnav.settings import Settings, load_settings


def register(subparsers) -> None:
    p = subparsers.add_parser("ros", help="the ROS 2 node, and the replay of bags",
                              description="vlmnav in a ROS 2 stack, over DDS with no ROS installed.")
    sub = p.add_subparsers(dest="ros_command", required=True, metavar="ROS_COMMAND")

    node = sub.add_parser("node", help="run the node: maps and poses in, term_goal out",
                          description="Run the vlmnav node on DDS until Ctrl-C.")
    node.add_argument("--namespace", metavar="NS", help="the robot's namespace, e.g. NX01")
    node.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"),
                      help="the goal in the map's frame (or send a PoseStamped on <ns>/vlmnav/goal)")
    _common(node)
    node.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    node.set_defaults(func=run_node)

    replay = sub.add_parser("replay", help="re-decide a recorded bag offline",
                            description="Run the node's policy over a ROS 2 bag (sqlite3 or MCAP) "
                            "and write every decision, their figures and a timeline.")
    replay.add_argument("bag", type=Path, metavar="BAG", help="the bag's folder or file")
    replay.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"), required=True)
    replay.add_argument("--namespace", metavar="NS", help="the robot's namespace in the bag's topics")
    _common(replay)
    replay.add_argument("--out", type=Path, metavar="DIR", required=True, help="results folder")
    replay.set_defaults(func=run_replay)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", metavar="SPEC", help="the VLM, e.g. openai:gpt-4.1-2025-04-14 (default: offline)")
    p.add_argument("--config", type=Path, metavar="FILE", help="settings file (YAML or TOML)")
    p.add_argument("--map-topic", metavar="TOPIC", help="the OccupancyGrid topic (default: map)")
    p.add_argument("--pose-topic", metavar="TOPIC", help="the pose topic (default: odom)")
    p.add_argument("--pose-type", choices=("odometry", "pose_stamped"), help="what the pose topic carries")
    p.add_argument("--map-source", choices=("occupancy", "voxels"),
                   help="an OccupancyGrid on the map topic, or DYNUS's voxel clouds")
    p.add_argument("--voxel-size", type=float, metavar="M", help="the voxel clouds' voxel size (default 0.2)")


def node_settings(args: argparse.Namespace) -> Settings:
    """The settings file with the command line's choices on top."""
    settings = load_settings(args.config)
    ros: dict = {}
    for option, field in (("namespace", "namespace"), ("map_topic", "map_topic"),
                          ("pose_topic", "pose_topic"), ("pose_type", "pose_type"),
                          ("map_source", "map_source"), ("voxel_size", "voxel_size_m")):
        value = getattr(args, option, None)
        if value is not None:
            ros[field] = value
    vlm = {"model": args.model} if args.model else {}
    return settings.updated(ros=ros, vlm=vlm)


def _logging() -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s vlmnav %(levelname)s %(message)s", "%H:%M:%S"))
    logger = logging.getLogger("vlmnav.ros")
    logger.handlers[:] = [handler]
    logger.setLevel(logging.INFO)
    logger.propagate = False


def run_node(args: argparse.Namespace) -> int:
    settings = node_settings(args)
    if args.duration is not None and args.duration <= 0:
        raise ConfigError(f"--duration must be positive, got {args.duration:g}")
    from vlmnav.ros.dds import DdsNode, domain_id

    _logging()
    log = logging.getLogger("vlmnav.ros")
    node = DdsNode(tuple(args.goal) if args.goal else None, settings)
    scorer = node.node.planner.scorer.name
    log.info("node up: scorer %s, ROS_DOMAIN_ID %d", scorer, domain_id())
    for topic, kind, way in node.topics():
        log.info("  %-3s %s [%s]", way, topic, kind)
    if args.goal is None:
        log.info("no --goal: waiting for a PoseStamped on %s", node.inputs[-1].reader.topic.name)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if args.duration is not None:
        threading.Timer(args.duration, stop.set).start()
    try:
        node.spin(stop)
    finally:
        node.close()
        log.info("stopped after %d map updates, %d decisions, %d messages skipped",
                 node.node.cycles, node.node.decisions, node.node.skipped)
    return 0


def run_replay(args: argparse.Namespace) -> int:
    settings = node_settings(args)
    from vlmnav.ros.replay import replay_bag

    _logging()
    summary = replay_bag(args.bag, tuple(args.goal), settings, args.out)
    print(f"{summary['map_updates']} map updates, {summary['decisions']} decisions; wrote {args.out}")
    return 0
