"""The node's DDS types put on the wire the bytes ROS 2 does: compared with rosbags' CDR."""

import numpy as np
import pytest

pytest.importorskip("cyclonedds")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

from vlmnav.ros import messages as m  # noqa: E402

TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_HUMBLE)
R = TS.types


def r_header(sec, nanosec, frame):
    return R["std_msgs/msg/Header"](R["builtin_interfaces/msg/Time"](sec, nanosec), frame)


def r_pose(x, y, z, qz=0.0, qw=1.0):
    return R["geometry_msgs/msg/Pose"](
        R["geometry_msgs/msg/Point"](x, y, z), R["geometry_msgs/msg/Quaternion"](0.0, 0.0, qz, qw)
    )


def d_pose(x, y, z, qz=0.0, qw=1.0):
    return m.Pose(m.Point(x, y, z), m.Quaternion(0.0, 0.0, qz, qw))


def same_bytes(ours, theirs, ros_type):
    wire = ours.serialize()
    bag = bytes(TS.serialize_cdr(theirs, ros_type))
    assert wire == bag, f"{ros_type}: {len(wire)} bytes against rosbags' {len(bag)}"
    assert m.ros_type_name(type(ours)) == ros_type
    # and back: our reader takes what a ROS 2 node sends, losing nothing
    assert type(ours).deserialize(bag).serialize() == bag


def test_pose_stamped():
    same_bytes(
        m.PoseStamped(m.Header(m.Time(12, 345), "map"), d_pose(36.0, 42.0, 1.5, 0.3826834, 0.9238795)),
        R["geometry_msgs/msg/PoseStamped"](r_header(12, 345, "map"), r_pose(36.0, 42.0, 1.5, 0.3826834, 0.9238795)),
        "geometry_msgs/msg/PoseStamped",
    )


def test_string():
    text = '{"source": "offline", "label": "C2", "note": "ünïcode"}'
    same_bytes(m.String(text), R["std_msgs/msg/String"](text), "std_msgs/msg/String")


def test_odometry():
    cov = [float(i) / 7 for i in range(36)]
    twist = R["geometry_msgs/msg/Twist"](
        R["geometry_msgs/msg/Vector3"](0.5, -0.25, 0.0), R["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.1)
    )
    theirs = R["nav_msgs/msg/Odometry"](
        r_header(3, 7, "odom"),
        "NX01/base_link",
        R["geometry_msgs/msg/PoseWithCovariance"](r_pose(30.0, 10.0, 1.0), np.array(cov)),
        R["geometry_msgs/msg/TwistWithCovariance"](twist, np.array(cov[::-1])),
    )
    ours = m.Odometry(
        m.Header(m.Time(3, 7), "odom"),
        "NX01/base_link",
        m.PoseWithCovariance(d_pose(30.0, 10.0, 1.0), cov),
        m.TwistWithCovariance(m.Twist(m.Vector3(0.5, -0.25, 0.0), m.Vector3(0.0, 0.0, 0.1)), cov[::-1]),
    )
    same_bytes(ours, theirs, "nav_msgs/msg/Odometry")


def test_occupancy_grid():
    # odd sizes, so that the data's length is not a multiple of 4 and padding would show
    data = np.random.default_rng(0).choice(np.array([-1, 0, 100, 37], np.int8), 7 * 5)
    info = R["nav_msgs/msg/MapMetaData"](R["builtin_interfaces/msg/Time"](1, 2), 0.05, 7, 5, r_pose(-3.0, 4.5, 0.0))
    theirs = R["nav_msgs/msg/OccupancyGrid"](r_header(1, 2, "map"), info, data)
    ours = m.OccupancyGrid(
        m.Header(m.Time(1, 2), "map"),
        m.MapMetaData(m.Time(1, 2), 0.05, 7, 5, d_pose(-3.0, 4.5, 0.0)),
        data.tobytes(),
    )
    same_bytes(ours, theirs, "nav_msgs/msg/OccupancyGrid")


def test_point_cloud2():
    pts = np.array([[1.1, 2.2, 0.3], [4.0, 5.0, 1.0], [-1.0, 0.5, 2.5]], np.float32)
    fields = [("x", 0), ("y", 4), ("z", 8)]
    theirs = R["sensor_msgs/msg/PointCloud2"](
        r_header(5, 0, "map"), 1, 3,
        [R["sensor_msgs/msg/PointField"](n, o, 7, 1) for n, o in fields],
        False, 12, 36, np.frombuffer(pts.tobytes(), np.uint8), True,
    )
    ours = m.PointCloud2(
        m.Header(m.Time(5, 0), "map"), 1, 3, [m.PointField(n, o, 7, 1) for n, o in fields],
        False, 12, 36, pts.tobytes(), True,
    )
    same_bytes(ours, theirs, "sensor_msgs/msg/PointCloud2")


def test_image():
    rgb = np.random.default_rng(1).integers(0, 256, (3, 5, 3), np.uint8)
    theirs = R["sensor_msgs/msg/Image"](r_header(9, 9, "map"), 3, 5, "rgb8", 0, 15, rgb.reshape(-1))
    ours = m.Image(m.Header(m.Time(9, 9), "map"), 3, 5, "rgb8", 0, 15, rgb.tobytes())
    same_bytes(ours, theirs, "sensor_msgs/msg/Image")


def test_topic_and_type_names_follow_ros2():
    assert m.ros_topic("/NX01/term_goal") == "rt/NX01/term_goal"
    assert m.PoseStamped.__idl_typename__ == "geometry_msgs::msg::dds_::PoseStamped_"
    assert m.Header.__idl_typename__ == "std_msgs::msg::dds_::Header_"
    assert m.Time.__idl_typename__ == "builtin_interfaces::msg::dds_::Time_"
