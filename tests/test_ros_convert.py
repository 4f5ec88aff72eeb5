"""Messages to maps and poses, and the node's logic without a transport."""

import math
import threading
import time

import numpy as np
import pytest

from vlmnav.candidates.view import to_2d
from vlmnav.errors import MapError, PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, VoxelGrid
from vlmnav.planner import Planner
from vlmnav.ros.convert import (
    cloud_points,
    pose_xy,
    resolve_topic,
    voxel_centres,
    voxel_grid_from_clouds,
)
from vlmnav.ros.node import NavigationNode
from vlmnav.settings import Settings

pytest.importorskip("cyclonedds")
from vlmnav.ros import messages as m  # noqa: E402


def test_clouds_of_voxel_centres_give_back_the_voxel_grid():
    from vlmnav.maps import load_map

    willow = load_map("willow")
    part = VoxelGrid(willow.states[250:330, 80:160, :], willow.resolution,
                     (willow.origin[0] + 25.0, willow.origin[1] + 8.0, willow.origin[2]))
    occupied, free = voxel_centres(part, OCCUPIED), voxel_centres(part, FREE)
    back = voxel_grid_from_clouds(cloud_points(m.point_cloud(occupied)), cloud_points(m.point_cloud(free)),
                                  voxel_size_m=part.resolution)
    # the same voxels, on a lattice cut to the clouds and one unknown voxel around
    ox, oy, oz = (round((b - a) / part.resolution) for a, b in zip(part.origin, back.origin, strict=True))
    nx, ny, nz = back.shape
    inner = back.states[max(0, -ox):, max(0, -oy):, max(0, -oz):]
    x0, y0, z0 = max(0, ox), max(0, oy), max(0, oz)
    window = part.states[x0:x0 + inner.shape[0], y0:y0 + inner.shape[1], z0:z0 + inner.shape[2]]
    assert np.array_equal(inner[: window.shape[0], : window.shape[1], : window.shape[2]], window)
    assert np.count_nonzero(back.states == OCCUPIED) == len(occupied)
    assert np.count_nonzero(back.states == FREE) == len(free)
    # and so the same 2D map where both hold something
    s = Settings()
    assert np.count_nonzero(to_2d(back, s).states == FREE) == np.count_nonzero(to_2d(part, s).states == FREE)


def test_only_an_unknown_cloud_makes_the_rest_of_its_bounds_free():
    v = voxel_grid_from_clouds(np.array([[0.05, 0.05, 0.05]]), unknown=np.array([[0.25, 0.05, 0.05]]),
                               voxel_size_m=0.1)
    # x: the margin, occupied, free between, the unknown voxel, the margin
    assert v.states[:, 1, 1].tolist() == [UNKNOWN, OCCUPIED, FREE, UNKNOWN, UNKNOWN]
    assert v.origin == pytest.approx((-0.1, -0.1, -0.1))
    with pytest.raises(MapError, match="needs the free or the unknown voxel cloud"):
        voxel_grid_from_clouds(np.zeros((1, 3)), voxel_size_m=0.1)
    with pytest.raises(MapError, match="hold no point"):
        voxel_grid_from_clouds(np.zeros((0, 3)), np.zeros((0, 3)), voxel_size_m=0.1)
    with pytest.raises(MapError, match="voxel size"):
        voxel_grid_from_clouds(np.zeros((1, 3)), np.zeros((1, 3)), voxel_size_m=0.0)


def test_clouds_in_other_layouts_are_read():
    pts = np.array([[1.0, 2.0, 3.0], [4.0, np.nan, 6.0], [7.0, 8.0, 9.0]])
    # float64, big endian, with an intensity between y and z, two rows padded to 4 bytes more
    rec = np.zeros(3, dtype=[("x", ">f8"), ("y", ">f8"), ("i", ">f4"), ("z", ">f8")])
    rec["x"], rec["y"], rec["z"] = pts.T
    fields = [m.PointField("x", 0, 8, 1), m.PointField("y", 8, 8, 1), m.PointField("i", 16, 7, 1),
              m.PointField("z", 20, 8, 1)]
    msg = m.PointCloud2(m.Header(), 1, 3, fields, True, 28, 84, rec.tobytes(), False)
    assert cloud_points(msg).tolist() == [[1.0, 2.0, 3.0], [7.0, 8.0, 9.0]]  # the NaN point dropped
    rows = np.zeros((3, 32), np.uint8)
    rows[:, :28] = np.frombuffer(rec.tobytes(), np.uint8).reshape(3, 28)
    msg = m.PointCloud2(m.Header(), 3, 1, fields, True, 28, 32, rows.tobytes(), False)
    assert cloud_points(msg).tolist() == [[1.0, 2.0, 3.0], [7.0, 8.0, 9.0]]
    bad = m.PointCloud2(m.Header(), 1, 3, [m.PointField("x", 0, 2, 1), m.PointField("y", 4, 7, 1),
                                           m.PointField("z", 8, 7, 1)], False, 12, 36, bytes(36), True)
    with pytest.raises(MapError, match="field 'x' has datatype 2"):
        cloud_points(bad)
    beyond = m.PointCloud2(m.Header(), 1, 1, [m.PointField(c, o, 7, 1) for c, o in zip("xyz", (0, 4, 12), strict=True)],
                           False, 12, 12, bytes(12), True)
    with pytest.raises(MapError, match="beyond the point step"):
        cloud_points(beyond)


def test_poses_and_topic_names():
    assert pose_xy(m.pose_stamped((1.0, 2.0, 3.0))) == (1.0, 2.0)
    assert pose_xy(m.odometry((4.0, 5.0, 0.0))) == (4.0, 5.0)
    with pytest.raises(PoseError, match="robot pose must be finite"):
        pose_xy(m.odometry((math.nan, 5.0, 0.0)), "robot pose")
    with pytest.raises(PoseError, match="has no pose.position"):
        pose_xy(m.String("x"))
    assert resolve_topic("/NX01/", "vlmnav/goal") == "/NX01/vlmnav/goal"


class Collected:
    def __init__(self):
        self.goals, self.decisions, self.statuses = [], [], []

    def term_goal(self, xyz, frame_id):
        self.goals.append((xyz, frame_id))

    def decision(self, decision, record):
        self.decisions.append((decision, dict(record)))

    def status(self, status):
        self.statuses.append(status)


class Slow(Planner):
    def __init__(self, release: threading.Event):
        super().__init__()
        self.release = release

    def decide(self, *args, **kwargs):
        self.release.wait(30)
        return super().decide(*args, **kwargs)


def seen():
    from vlmnav.maps import load_map
    from vlmnav.maps.visibility import observe_2d

    return m.occupancy_grid(observe_2d(load_map("willow-2d"), (30.0, 10.0), range_m=10))


def test_a_slow_decision_holds_up_neither_messages_nor_stopping():
    out, release = Collected(), threading.Event()
    node = NavigationNode((36.0, 42.0), Settings(), out, planner=Slow(release))
    node.on_pose(m.odometry((30.0, 10.0, 1.0)))
    node.on_occupancy_grid(seen())
    assert node.spin_once() and node.in_flight is not None
    assert out.goals == [] and out.statuses[-1]["waiting"]  # nothing to drive to yet: DYNUS gets nothing
    # maps and poses keep coming while it decides; the newest is the next cycle's
    for y in (10.2, 10.4):
        node.on_pose(m.odometry((30.0, y, 1.0)))
        node.on_occupancy_grid(seen())
        node.spin_once()
    assert node.cycles == 3 and node.in_flight is not None
    release.set()
    t0 = time.monotonic()
    while node.in_flight is not None and time.monotonic() - t0 < 10:
        node.spin_once()
        time.sleep(0.01)
    assert out.goals == [((36.0, 42.0, 1.0), "map")]  # straight on: the goal
    decision, record = out.decisions[0]
    assert record["trigger"] == "start" and record["robot_xy"] == [30.0, 10.0] and record["applied_at_s"]
    # a decision in flight does not keep the node from stopping
    node.set_goal((20.0, 40.0))
    release.clear()
    node.on_occupancy_grid(seen())
    node.spin_once()
    assert node.in_flight is not None
    t0 = time.monotonic()
    node.close()
    assert time.monotonic() - t0 < 1.0 and node.nav.log[-1]["superseded"]
    release.set()


def test_a_new_goal_mid_decision_leaves_the_old_decision_unapplied():
    out, release = Collected(), threading.Event()
    node = NavigationNode((36.0, 42.0), Settings(), out, planner=Slow(release))
    node.on_pose(m.odometry((30.0, 10.0, 1.0)))
    node.on_occupancy_grid(seen())
    node.spin_once()
    node.on_goal(m.pose_stamped((31.0, 11.0, 0.0)))  # within sight: a direct drive
    release.set()
    t0 = time.monotonic()
    while len(out.decisions) < 2 and time.monotonic() - t0 < 10:
        node.spin_once()
        time.sleep(0.01)
    sources = {d.source: r for d, r in out.decisions}
    assert sources["direct"]["applied_at_s"] is not None
    assert sources["offline"]["superseded"] and sources["offline"]["applied_at_s"] is None
    assert out.goals[-1][0][:2] == (31.0, 11.0)
    node.close()
