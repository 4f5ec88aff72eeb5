"""ROS 2 message types for Cyclone DDS, laid out as ROS 2 puts them on the wire.

Each class is a Cyclone DDS ``IdlStruct`` named as ROS 2's rmw layers name it
(``geometry_msgs/msg/PoseStamped`` is the DDS type ``geometry_msgs::msg::dds_::PoseStamped_``),
with the fields of the ROS message in order, so that its CDR bytes are those a ROS 2 node
sends and a ROS 2 bag stores (tests compare them with ``rosbags``). The ``uint8[]`` and
``int8[]`` fields (a map's cells, a cloud's points, an image's pixels) are declared as
the sequences they are, for the type information DDS exchanges, and read and written as
``bytes``: the same length and raw bytes on the wire, with no Python object per element.

Needs the ``ros`` extra (``pip install 'vlmnav[ros]'``), which brings ``cyclonedds``.

>>> msg = PoseStamped(Header(Time(1, 5), "map"), Pose(Point(36.0, 42.0, 1.0), Quaternion()))
>>> data = msg.serialize()
>>> data[:4].hex(), PoseStamped.deserialize(data).pose.position.x
('00010000', 36.0)
>>> ros_topic("/NX01/term_goal"), ros_topic("NX01/map")
('rt/NX01/term_goal', 'rt/NX01/map')
"""


from dataclasses import dataclass, field

from vlmnav.errors import missing_extra

try:
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl._machinery import BytesMachine, StructMachine
    from cyclonedds.idl.types import array, float32, float64, int8, int32, sequence, uint8, uint32
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise missing_extra("cyclonedds", "ros") from exc


def ros_topic(name: str) -> str:
    """The DDS topic of a ROS 2 topic: ``/NX01/map`` -> ``rt/NX01/map``."""
    return "rt/" + name.strip("/")


def ros_type_name(dds_type: type) -> str:
    """The ROS 2 name of one of these types: ``geometry_msgs/msg/PoseStamped``."""
    pkg, _msg, _dds, name = dds_type.__idl_typename__.split("::")
    return f"{pkg}/msg/{name.rstrip('_')}"


def _name(ros_name: str) -> str:
    pkg, name = ros_name.split("/")
    return f"{pkg}::msg::dds_::{name}_"


@dataclass
class Time(IdlStruct, typename=_name("builtin_interfaces/Time")):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename=_name("std_msgs/Header")):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class String(IdlStruct, typename=_name("std_msgs/String")):
    data: str = ""


@dataclass
class Point(IdlStruct, typename=_name("geometry_msgs/Point")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Vector3(IdlStruct, typename=_name("geometry_msgs/Vector3")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename=_name("geometry_msgs/Quaternion")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename=_name("geometry_msgs/Pose")):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename=_name("geometry_msgs/PoseStamped")):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class PoseWithCovariance(IdlStruct, typename=_name("geometry_msgs/PoseWithCovariance")):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Twist(IdlStruct, typename=_name("geometry_msgs/Twist")):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename=_name("geometry_msgs/TwistWithCovariance")):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename=_name("nav_msgs/Odometry")):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class MapMetaData(IdlStruct, typename=_name("nav_msgs/MapMetaData")):
    map_load_time: Time = field(default_factory=Time)
    resolution: float32 = 0.0
    width: uint32 = 0
    height: uint32 = 0
    origin: Pose = field(default_factory=Pose)


@dataclass
class OccupancyGrid(IdlStruct, typename=_name("nav_msgs/OccupancyGrid")):
    header: Header = field(default_factory=Header)
    info: MapMetaData = field(default_factory=MapMetaData)
    data: sequence[int8] = b""  # -1 unknown, 0..100 occupancy


@dataclass
class PointField(IdlStruct, typename=_name("sensor_msgs/PointField")):
    name: str = ""
    offset: uint32 = 0
    datatype: uint8 = 0
    count: uint32 = 0


@dataclass
class PointCloud2(IdlStruct, typename=_name("sensor_msgs/PointCloud2")):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    fields: sequence[PointField] = field(default_factory=list)
    is_bigendian: bool = False
    point_step: uint32 = 0
    row_step: uint32 = 0
    data: sequence[uint8] = b""
    is_dense: bool = False


@dataclass
class Image(IdlStruct, typename=_name("sensor_msgs/Image")):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    data: sequence[uint8] = b""


def _octets_as_bytes(kind: type, member: str = "data") -> None:
    """Read and write ``kind``'s octet sequence ``member`` as ``bytes``.

    Cyclone DDS's Python binding turns a ``sequence[uint8]`` into a list of ints, a
    second per million; its ``bytes`` machine puts the same CDR on the wire (a 4-byte
    length, then the octets) at memory speed. The declared type stays a sequence, so the
    type information the binding sends in discovery is ROS 2's.
    """
    idl = kind.__idl__
    idl.populate()
    for machine in (idl.v1_machine, idl.v2_machine):
        if not isinstance(machine, StructMachine) or member not in machine.members_machines:
            raise TypeError(f"cyclonedds laid out {kind.__name__} in an unexpected way: cannot read {member} as bytes")
        machine.members_machines[member] = BytesMachine()


for _kind in (OccupancyGrid, PointCloud2, Image):
    _octets_as_bytes(_kind)


# -- building messages ---------------------------------------------------------


def time_of(seconds: float) -> Time:
    """``builtin_interfaces/Time`` of a time in seconds."""
    sec, nsec = divmod(round(float(seconds) * 1e9), 1_000_000_000)
    return Time(int(sec), int(nsec))


def occupancy_grid(grid, frame_id: str = "map", stamp_s: float = 0.0) -> OccupancyGrid:
    """The ``nav_msgs/OccupancyGrid`` of a :class:`~vlmnav.maps.grid.Grid2D`
    (:func:`vlmnav.maps.ros.to_occupancy_grid`, as this DDS type)."""
    from vlmnav.maps.ros import to_occupancy_grid

    plain = to_occupancy_grid(grid, frame_id, round(float(stamp_s) * 1e9))
    info, stamp = plain.info, time_of(stamp_s)
    p = info.origin.position
    origin = Pose(Point(float(p.x), float(p.y), 0.0), Quaternion())
    meta = MapMetaData(stamp, float(info.resolution), info.width, info.height, origin)
    return OccupancyGrid(Header(stamp, frame_id), meta, plain.data.tobytes())


def odometry(xyz, frame_id: str = "map", stamp_s: float = 0.0, child_frame_id: str = "base_link") -> Odometry:
    """A ``nav_msgs/Odometry`` at ``xyz`` (no rotation, no motion)."""
    pose = Pose(Point(*(float(v) for v in xyz)), Quaternion())
    return Odometry(Header(time_of(stamp_s), frame_id), child_frame_id, PoseWithCovariance(pose))


def pose_stamped(xyz, frame_id: str = "map", stamp_s: float = 0.0) -> PoseStamped:
    """A ``geometry_msgs/PoseStamped`` at ``xyz``, no rotation."""
    return PoseStamped(Header(time_of(stamp_s), frame_id), Pose(Point(*(float(v) for v in xyz)), Quaternion()))


def point_cloud(points, frame_id: str = "map", stamp_s: float = 0.0) -> PointCloud2:
    """A ``sensor_msgs/PointCloud2`` of ``(N, 3)`` points, float32 x, y, z."""
    import numpy as np

    xyz = np.ascontiguousarray(np.asarray(points, np.float32).reshape(-1, 3))
    fields = [PointField(c, 4 * i, 7, 1) for i, c in enumerate("xyz")]
    return PointCloud2(Header(time_of(stamp_s), frame_id), 1, len(xyz), fields, False, 12, 12 * len(xyz),
                       xyz.tobytes(), True)
