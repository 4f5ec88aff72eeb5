"""The ROS 2 node over this machine's loopback: real DDS between processes, no ROS installed."""

import json
import math
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from ros_helpers import NodeProcess, Publisher, free_domain, seen_from, wait_for  # noqa: E402

from vlmnav.maps.grid import FREE, OCCUPIED  # noqa: E402
from vlmnav.navigation import Navigator  # noqa: E402
from vlmnav.planner import Planner  # noqa: E402
from vlmnav.ros import messages as m  # noqa: E402
from vlmnav.ros.convert import voxel_centres  # noqa: E402
from vlmnav.ros.dds import QOS_CLOUD, QOS_GOAL, QOS_IMAGE, QOS_MAP, QOS_OUT, QOS_POSE, QOS_TERM_GOAL  # noqa: E402
from vlmnav.settings import Settings  # noqa: E402

GOAL = (36.0, 42.0)
ROBOT = (30.0, 10.0)


@pytest.fixture
def domain():
    dp = DomainParticipant(d := free_domain())
    yield d, dp


def reader(dp, name, kind, qos):
    return DataReader(dp, Topic(dp, f"rt/NX01/{name}", kind), qos)


def writer(dp, name, kind, qos):
    return DataWriter(dp, Topic(dp, f"rt/NX01/{name}", kind), qos)


def statuses(reader_):
    return [json.loads(s.data) for s in reader_.take(N=256)]


def test_the_node_sends_the_decision_the_planner_makes_in_process(domain):
    d, dp = domain
    goals = reader(dp, "term_goal", m.PoseStamped, QOS_TERM_GOAL)
    decisions = reader(dp, "vlmnav/decision", m.String, QOS_OUT)
    images = reader(dp, "vlmnav/image", m.Image, QOS_IMAGE)
    node = NodeProcess(d, "--namespace", "NX01", "--goal", *map(str, GOAL))
    try:
        node.wait_for_line("node up")
        seen = seen_from(ROBOT)
        maps = writer(dp, "map", m.OccupancyGrid, QOS_MAP)
        odom = writer(dp, "odom", m.Odometry, QOS_POSE)
        t0 = time.monotonic()
        maps.write(m.occupancy_grid(seen, stamp_s=1.0))
        goal = None
        while goal is None and time.monotonic() - t0 < 5.0:
            odom.write(m.odometry((*ROBOT, 1.2), stamp_s=1.0))
            goal = wait_for(goals, 0.1)
        assert goal is not None, f"no term_goal within 5 s:\n{node.log}"
        # what the planner decides in-process, and what the policy hands the trajectory planner
        expected = Planner().decide(seen, ROBOT, GOAL)
        nav = Navigator(GOAL)
        nav.update(seen, ROBOT, 0.0)
        nav.deliver(nav.ask("start", 0.0), expected, 0.0)
        p = goal.pose.position
        assert (p.x, p.y) == pytest.approx(nav.target_xy, abs=1e-9)
        assert p.z == pytest.approx(1.2) and goal.header.frame_id == "map"
        sent = wait_for(decisions, 5.0)
        assert sent is not None
        sent = json.loads(sent.data)
        assert sent["subgoal"]["label"] == expected.label
        assert sent["subgoal"]["world"] == pytest.approx(list(expected.subgoal_xy))
        assert sent["navigation"]["trigger"] == "start"
        assert [c["label"] for c in sent["candidates"]] == [c.label for c in expected.candidates]
        picture = wait_for(images, 5.0)  # the map the scorer saw, drawn for a subscriber
        assert picture is not None and picture.encoding == "rgb8"
        px = Settings().render.image_px
        assert (picture.height, picture.width, picture.step, len(picture.data)) == (px, px, 3 * px, 3 * px * px)
    finally:
        code = node.stop()
    assert code == 0, node.log
    assert "stopped after" in node.log and "Traceback" not in node.log
    assert "decision offline" in node.log  # one line per decision


def test_without_a_goal_the_node_waits_for_one_on_its_goal_topic(domain):
    d, dp = domain
    goals = reader(dp, "term_goal", m.PoseStamped, QOS_TERM_GOAL)
    node = NodeProcess(d, "--namespace", "NX01")
    try:
        node.wait_for_line("waiting for a PoseStamped on rt/NX01/vlmnav/goal")
        writer(dp, "map", m.OccupancyGrid, QOS_MAP).write(m.occupancy_grid(seen_from(ROBOT)))
        odom = writer(dp, "odom", m.Odometry, QOS_POSE)
        for _ in range(10):
            odom.write(m.odometry((*ROBOT, 1.0)))
            time.sleep(0.1)
        assert wait_for(goals, 0.5) is None  # no goal, nothing to send
        time.sleep(0.5)  # discovery of the goal writer
        writer(dp, "vlmnav/goal", m.PoseStamped, QOS_GOAL).write(m.pose_stamped((*GOAL, 0.0)))
        goal = wait_for(goals, 5.0)
        assert goal is not None, node.log
        assert (goal.pose.position.x, goal.pose.position.y) == GOAL  # straight on: the goal itself
        assert "goal (36.00, 42.00)" in node.log
    finally:
        code = node.stop()
    assert code == 0, node.log


def test_the_node_outlives_its_publisher_and_garbage_and_decides_again(domain):
    d, dp = domain
    status = reader(dp, "vlmnav/status", m.String, QOS_OUT)
    node = NodeProcess(d, "--namespace", "NX01", "--goal", *map(str, GOAL))
    publisher = None
    try:
        node.wait_for_line("node up")
        publisher = Publisher(d, ROBOT)
        first = wait_for(status, 20.0, lambda s: json.loads(s.data)["decisions"] >= 1)
        assert first is not None, node.log
        publisher.kill()
        # garbage on every input: sizes that disagree, NaN and infinite poses, other frames
        maps = writer(dp, "map", m.OccupancyGrid, QOS_MAP)
        odom = writer(dp, "odom", m.Odometry, QOS_POSE)
        goal = writer(dp, "vlmnav/goal", m.PoseStamped, QOS_GOAL)
        bad_map = m.occupancy_grid(seen_from(ROBOT))
        bad_map.data = bad_map.data[:-7]
        rotated = m.occupancy_grid(seen_from(ROBOT))
        rotated.info.origin.orientation = m.Quaternion(0.0, 0.0, 0.38, 0.92)
        elsewhere = m.occupancy_grid(seen_from(ROBOT), frame_id="odom")
        for msg in (bad_map, rotated, elsewhere):
            maps.write(msg)
            time.sleep(0.2)
        # the pose reader keeps the latest pose only: one at a time
        for msg in (m.odometry((math.nan, 10.0, 1.0)), m.odometry((30.0, math.inf, 1.0)),
                    m.odometry((30.0, 10.0, 1.0), frame_id="odom")):
            odom.write(msg)
            time.sleep(0.2)
        goal.write(m.pose_stamped((math.nan, 3.0, 0.0)))
        goal.write(m.pose_stamped((36.0, 42.0, 0.0), frame_id="world"))
        node.wait_for_line("goal skipped", 10.0)
        time.sleep(0.5)
        assert node.proc.poll() is None, node.log
        for what in ("map skipped", "pose skipped", "goal skipped"):
            assert what in node.log
        assert "data has" in node.log and "must be finite" in node.log and "frame 'odom'" in node.log
        statuses(status)  # what came before
        before = json.loads(first.data)["decisions"]
        # the publisher comes back, a little further on: the node decides again
        publisher = Publisher(d, (30.5, 10.0))
        again = wait_for(status, 20.0, lambda s: json.loads(s.data)["robot_xy"] == [30.5, 10.0]
                         and json.loads(s.data)["decisions"] > before)
        assert again is not None, node.log
        assert json.loads(again.data)["skipped"] >= 8
    finally:
        if publisher is not None:
            publisher.kill()
        code = node.stop()
    assert code == 0, node.log
    assert "Traceback" not in node.log


def test_a_node_on_voxel_clouds_decides_and_skips_bad_clouds(domain):
    from vlmnav.maps import load_map
    from vlmnav.maps.visibility import observe_3d

    d, dp = domain
    status = reader(dp, "vlmnav/status", m.String, QOS_OUT)
    goals = reader(dp, "term_goal", m.PoseStamped, QOS_TERM_GOAL)
    node = NodeProcess(d, "--namespace", "NX01", "--goal", *map(str, GOAL), "--map-source", "voxels",
                       "--voxel-size", "0.1")
    try:
        node.wait_for_line("node up")
        s = Settings().sensor
        seen = observe_3d(load_map("willow"), (*ROBOT, s.height_m), s.range_m, s.rays, s.rings, s.vertical_fov_deg)
        occupied = writer(dp, "occupied_grid", m.PointCloud2, QOS_CLOUD)
        free = writer(dp, "free_grid", m.PointCloud2, QOS_CLOUD)
        odom = writer(dp, "odom", m.Odometry, QOS_POSE)
        no_y = m.point_cloud(np.zeros((3, 3)))
        no_y.fields = [f for f in no_y.fields if f.name != "y"]
        short = m.point_cloud(np.zeros((3, 3)))
        short.data = short.data[:20]
        time.sleep(1.0)  # discovery
        for msg in (no_y, short):
            occupied.write(msg)
            time.sleep(0.2)
        free.write(m.point_cloud(voxel_centres(seen, FREE)))
        time.sleep(0.2)
        goal = None
        t0 = time.monotonic()
        while goal is None and time.monotonic() - t0 < 10:
            odom.write(m.odometry((*ROBOT, 1.5)))
            occupied.write(m.point_cloud(voxel_centres(seen, OCCUPIED)))
            goal = wait_for(goals, 0.5)
        assert goal is not None, node.log
        assert "no y field" in node.log and "sizes disagree" in node.log
        assert wait_for(status, 5.0, lambda s: json.loads(s.data)["decisions"] >= 1) is not None
    finally:
        code = node.stop()
    assert code == 0, node.log


def test_the_simulator_driven_by_the_node_over_dds_drives_the_in_process_path(domain):
    from vlmnav.ros.sim_bridge import run_episode_over_dds
    from vlmnav.sim.episode import run_episode
    from vlmnav.sim.worlds import load_world

    d, dp = domain
    settings = Settings().updated(ros={"namespace": "NX01"})
    world = load_world("willow", settings)
    node = NodeProcess(d, "--namespace", "NX01", "--goal", *map(str, GOAL))
    try:
        node.wait_for_line("node up")
        over = run_episode_over_dds(world, ROBOT, GOAL, settings, seed=0, participant=dp)
    finally:
        code = node.stop()
    assert code == 0, node.log
    here = run_episode(world, ROBOT, GOAL, "offline", settings, seed=0)
    assert over.success and here.success
    assert over.path_length_m == pytest.approx(here.path_length_m, rel=0.02)
    assert f"stopped after {over.steps} map updates" in node.log


def test_bad_set_up_is_named_before_the_node_starts(tmp_path):
    import os
    import subprocess
    import sys

    env = dict(os.environ, ROS_DOMAIN_ID="lots")
    r = subprocess.run([sys.executable, "-m", "vlmnav", "ros", "node", "--goal", "1", "2"], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "ROS_DOMAIN_ID must be a whole number from 0 to 232, got 'lots'" in r.stderr
    r = subprocess.run([sys.executable, "-m", "vlmnav", "ros", "node", "--goal", "1", "nan"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "goal" in r.stderr and "finite" in r.stderr
    r = subprocess.run([sys.executable, "-m", "vlmnav", "ros", "node", "--duration", "0"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--duration must be positive" in r.stderr
