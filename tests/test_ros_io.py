"""nav_msgs/OccupancyGrid both ways, duck-typed messages, rosbags messages and ROS 2 bags."""

from __future__ import annotations

import array
import math
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from vlmnav.errors import BackendError, MapError
from vlmnav.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    Grid2D,
    from_occupancy_grid,
    occupancy_to_states,
    read_bag_occupancy_grids,
    to_occupancy_grid,
    to_rosbags_occupancy_grid,
)

F, X, U = int(FREE), int(OCCUPIED), int(UNKNOWN)  # free, occupied (X), unknown


def duck(width, height, data, resolution=0.5, x=2.0, y=-1.0, q=(0.0, 0.0, 0.0, 1.0)):
    """A message with only the attributes an OccupancyGrid has (no vlmnav or ROS types)."""
    qx, qy, qz, qw = q
    origin = SimpleNamespace(
        position=SimpleNamespace(x=x, y=y, z=0.7),
        orientation=SimpleNamespace(x=qx, y=qy, z=qz, w=qw),
    )
    info = SimpleNamespace(width=width, height=height, resolution=resolution, origin=origin)
    return SimpleNamespace(info=info, data=data)


def test_index_order_and_origin():
    # width 3, height 2: data[x + 3 * y]
    #   y = 0: [0, 100, -1]    y = 1: [100, 0, 0]
    msg = duck(3, 2, [0, 100, -1, 100, 0, 0])
    g = from_occupancy_grid(msg)
    assert g.shape == (3, 2)
    assert g.states.tolist() == [[F, X], [X, F], [U, F]]
    assert g.origin == (2.0, -1.0) and g.resolution == 0.5  # position.z is ignored
    # world (3.1, -0.6) is 1.1 m right of and 0.4 m above the origin: cell (2, 0) = data[2]
    assert g.world_to_cell((3.1, -0.6)) == (2, 0)
    assert g.states[2, 0] == U


def test_thresholds_inclusive_and_configurable():
    values = [-1, 0, 25, 26, 64, 65, 100, 101, -128, 127]
    assert occupancy_to_states(np.array(values)).tolist() == [U, F, F, U, U, X, X, U, U, U]
    g = from_occupancy_grid(duck(10, 1, values), occupied_threshold=50, free_threshold=10)
    assert g.states.ravel().tolist() == [U, F, U, U, X, X, X, U, U, U]
    # a mapper emitting probabilities: with free <= 49 and occupied >= 50 nothing stays unknown but -1
    g = from_occupancy_grid(duck(4, 1, [-1, 49, 50, 100]), occupied_threshold=50, free_threshold=49)
    assert g.states.ravel().tolist() == [U, F, X, X]


@pytest.mark.parametrize(
    "occ, free", [(25, 25), (30, 40), (101, 10), (65, -1), ("a", 3), (65.9, 25), (0.65, 0.25), (True, 0)]
)
def test_bad_thresholds(occ, free):
    # a fraction is refused, not truncated: int(65.9) would count 65 as occupied
    with pytest.raises(MapError, match="thresholds"):
        from_occupancy_grid(duck(1, 1, [0]), occupied_threshold=occ, free_threshold=free)


def test_whole_thresholds_given_as_floats_are_taken():
    g = from_occupancy_grid(duck(3, 1, [25, 26, 65]), occupied_threshold=65.0, free_threshold=25.0)
    assert g.states.ravel().tolist() == [F, U, X]


@pytest.mark.parametrize(
    "data",
    [
        [0, 100, -1, 50],
        np.array([0, 100, -1, 50], np.int8),
        array.array("b", [0, 100, -1, 50]),  # what rclpy gives
        bytes([0, 100, 255, 50]),  # raw int8 bytes: 255 is -1
        (0, 100, -1, 50),  # what rospy gives
    ],
)
def test_data_containers(data):
    g = from_occupancy_grid(duck(2, 2, data))
    assert g.states.tolist() == [[F, U], [X, U]]


def test_round_trip_random_grid():
    rng = np.random.default_rng(7)
    states = rng.integers(0, 3, size=(7, 5)).astype(np.uint8)
    g = Grid2D(states, resolution=0.1, origin=(-3.5, 12.25))
    msg = to_occupancy_grid(g, frame_id="map", stamp_ns=12_000_000_001)
    assert (msg.info.width, msg.info.height) == (7, 5)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 1)
    assert msg.header.frame_id == "map"
    assert msg.data.dtype == np.int8 and msg.data.size == 35
    value = {U: -1, F: 0, X: 100}
    for ix in range(7):
        for iy in range(5):
            assert msg.data[ix + iy * 7] == value[int(states[ix, iy])]
    back = from_occupancy_grid(msg)
    assert np.array_equal(back.states, states) and back.origin == g.origin and back.resolution == 0.1
    assert msg.to_dict()["data"][:3] == msg.data[:3].tolist()


def test_float32_resolution_reads_as_its_decimal():
    # info.resolution is a float32 on the wire: 0.05 arrives as 0.05000000074505806
    res32 = float(np.float32(0.05))
    assert res32 != 0.05
    assert from_occupancy_grid(duck(1, 1, [0], resolution=res32)).resolution == 0.05
    # a double that is not a float32 value is kept as it is
    assert from_occupancy_grid(duck(1, 1, [0], resolution=0.123456789)).resolution == 0.123456789


def test_orientation():
    # the all-zero quaternion (ROS 1 default) and w = -1 mean no rotation
    assert from_occupancy_grid(duck(1, 1, [0], q=(0, 0, 0, 0))).shape == (1, 1)
    assert from_occupancy_grid(duck(1, 1, [0], q=(0, 0, 0, -1))).shape == (1, 1)
    s = math.sin(math.radians(45))
    with pytest.raises(MapError, match=r"origin is rotated .*yaw 90 deg"):
        from_occupancy_grid(duck(1, 1, [0], q=(0, 0, s, s)))
    with pytest.raises(MapError, match="origin is rotated"):
        from_occupancy_grid(duck(1, 1, [0], q=(s, 0, 0, s)))  # tilted about x


def test_bad_messages():
    with pytest.raises(MapError, match="has no info.width"):
        from_occupancy_grid(SimpleNamespace(info=SimpleNamespace(height=1), data=[0]))
    with pytest.raises(MapError, match="has no data"):
        m = duck(1, 1, [0])
        del m.data
        from_occupancy_grid(m)
    with pytest.raises(MapError, match=r"data has 3 values, expected width \* height = 2 \* 2 = 4"):
        from_occupancy_grid(duck(2, 2, [0, 0, 0]))
    with pytest.raises(MapError, match="empty grid"):
        from_occupancy_grid(duck(0, 2, []))
    with pytest.raises(MapError, match="info.width must be an integer"):
        from_occupancy_grid(duck(2.5, 2, [0] * 5))
    with pytest.raises(MapError, match="resolution must be a finite positive"):
        from_occupancy_grid(duck(1, 1, [0], resolution=float("nan")))
    with pytest.raises(MapError, match="resolution must be a finite positive"):
        from_occupancy_grid(duck(1, 1, [0], resolution=0.0))
    with pytest.raises(MapError, match="resolution 0.0001 m is finer than 0.001 m"):
        from_occupancy_grid(duck(1, 1, [0], resolution=1e-4))
    with pytest.raises(MapError, match="position.x must be a number"):
        from_occupancy_grid(duck(1, 1, [0], x="left"))
    with pytest.raises(MapError, match="flat sequence of integers"):
        from_occupancy_grid(duck(2, 1, [0.5, 1.0]))


# --- rosbags -----------------------------------------------------------------------


def test_rosbags_message_serializes_and_reads_back():
    pytest.importorskip("rosbags")
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    g = Grid2D(np.array([[X, F, U], [F, F, X]], np.uint8), resolution=0.05, origin=(1.5, -2.0))
    msg = to_rosbags_occupancy_grid(g, frame_id="map", stamp_ns=3_000_000_007, typestore=ts)
    raw = ts.serialize_cdr(msg, msg.__msgtype__)
    decoded = ts.deserialize_cdr(raw, "nav_msgs/msg/OccupancyGrid")
    assert decoded.header.stamp.nanosec == 7 and decoded.info.width == 2
    back = from_occupancy_grid(decoded)  # resolution came back through a float32
    assert np.array_equal(back.states, g.states) and back.resolution == 0.05 and back.origin == g.origin


def _write_bag(path, storage, grids):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    with Writer(path, version=8, storage_plugin=plugin) as writer:
        grid_conn = writer.add_connection("/map", "nav_msgs/msg/OccupancyGrid", typestore=ts)
        other_conn = writer.add_connection("/map_local", "nav_msgs/msg/OccupancyGrid", typestore=ts)
        text_conn = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        for i, (t, g) in enumerate(grids):
            msg = to_rosbags_occupancy_grid(g, stamp_ns=t, typestore=ts)
            writer.write(grid_conn, t, ts.serialize_cdr(msg, msg.__msgtype__))
            text = ts.types["std_msgs/msg/String"](data=f"hello {i}")
            writer.write(text_conn, t + 1, ts.serialize_cdr(text, text.__msgtype__))
        local = to_rosbags_occupancy_grid(grids[0][1], stamp_ns=5, typestore=ts)
        writer.write(other_conn, 5, ts.serialize_cdr(local, local.__msgtype__))


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bag_round_trip(tmp_path, storage):
    pytest.importorskip("rosbags")
    a = Grid2D(np.array([[X, F], [U, F]], np.uint8), 0.05, (0.0, 0.0))
    b = Grid2D(np.array([[F, F, F], [X, U, X]], np.uint8), 0.1, (-4.0, 2.5))
    bag = tmp_path / f"bag_{storage}"
    _write_bag(bag, storage, [(1_000, a), (2_000_000_000, b)])

    on_map = list(read_bag_occupancy_grids(bag, topic="/map"))
    assert [t for t, _ in on_map] == [1_000, 2_000_000_000]
    for (_, got), want in zip(on_map, (a, b), strict=True):
        assert np.array_equal(got.states, want.states)
        assert got.origin == want.origin and got.resolution == want.resolution
    # without a topic: every OccupancyGrid topic, in time order (/map_local's grid at 5 ns first)
    assert [t for t, _ in read_bag_occupancy_grids(bag)] == [5, 1_000, 2_000_000_000]


def _strip_to_humble_format(bag):
    """Rewrite a rosbags-written sqlite3 bag into what ``ros2 bag record`` writes on Humble:
    metadata version 5, db schema 3, no ``message_definitions`` table, no type hashes."""
    import sqlite3

    import yaml

    [db] = bag.glob("*.db3")
    con = sqlite3.connect(db)
    con.execute("DROP TABLE message_definitions")
    con.execute("UPDATE schema SET schema_version = 3")
    con.commit()
    con.close()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["version"] = 5
    info.pop("ros_distro", None)
    for topic in info["topics_with_message_count"]:
        topic["topic_metadata"].pop("type_description_hash", None)
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))


def test_humble_bag_without_message_definitions(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    a = Grid2D(np.array([[X, F], [U, F]], np.uint8), 0.05, (0.0, 0.0))
    b = Grid2D(np.array([[F, F, F], [X, U, X]], np.uint8), 0.1, (-4.0, 2.5))
    bag = tmp_path / "humble"
    _write_bag(bag, "sqlite3", [(1_000, a), (2_000_000_000, b)])
    _strip_to_humble_format(bag)
    # the bag really has no definitions left: rosbags alone cannot open it
    with pytest.raises(Exception, match="no type definitions"), AnyReader([bag]):
        pass

    got = list(read_bag_occupancy_grids(bag, topic="/map"))
    assert [t for t, _ in got] == [1_000, 2_000_000_000]
    for (_, g), want in zip(got, (a, b), strict=True):
        assert g.states.tolist() == want.states.tolist()
        assert g.origin == want.origin and g.resolution == want.resolution
    assert [t for t, _ in read_bag_occupancy_grids(bag)] == [5, 1_000, 2_000_000_000]


def test_ros1_bag(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    g = Grid2D(np.array([[X, F], [U, F], [F, F]], np.uint8), 0.05, (-1.0, 0.5))
    msg = to_rosbags_occupancy_grid(g, stamp_ns=42, typestore=ts)
    with Writer(tmp_path / "maps.bag") as writer:
        conn = writer.add_connection("/map", "nav_msgs/msg/OccupancyGrid", typestore=ts, latching=1)
        writer.write(conn, 42, ts.serialize_ros1(msg, msg.__msgtype__))
    [(t, got)] = list(read_bag_occupancy_grids(tmp_path / "maps.bag"))
    assert t == 42 and np.array_equal(got.states, g.states) and got.origin == g.origin


def test_bag_errors(tmp_path):
    pytest.importorskip("rosbags")
    bag = tmp_path / "bag"
    _write_bag(bag, "sqlite3", [(10, Grid2D(np.ones((1, 1), np.uint8), 0.1))])
    with pytest.raises(MapError, match=r"no topic '/scan' of type nav_msgs/msg/OccupancyGrid; its topics: /chatter \(std_msgs/msg/String\)"):
        read_bag_occupancy_grids(bag, topic="/scan")
    with pytest.raises(MapError, match="no topic '/chatter' of type"):
        read_bag_occupancy_grids(bag, topic="/chatter")
    with pytest.raises(MapError, match="does not exist"):
        read_bag_occupancy_grids(tmp_path / "missing_bag")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "metadata.yaml").write_text("not: a bag\n")
    with pytest.raises(MapError, match="cannot read bag"):
        read_bag_occupancy_grids(broken)


def test_missing_rosbags_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # import fails
    monkeypatch.setitem(sys.modules, "rosbags.typesys", None)
    with pytest.raises(BackendError, match=r"pip install 'vlmnav\[ros\]'"):
        read_bag_occupancy_grids(tmp_path)
    with pytest.raises(BackendError, match=r"pip install 'vlmnav\[ros\]'"):
        to_rosbags_occupancy_grid(Grid2D(np.ones((1, 1), np.uint8), 0.1))


def test_occupancy_values_past_int16_are_unknown_not_wrapped():
    # 65536 would wrap to 0 (free) and 65636 to 100 (occupied) in 16 bits
    assert occupancy_to_states(np.array([65536, 65636, 101, -2, 2**40])).tolist() == [U] * 5
