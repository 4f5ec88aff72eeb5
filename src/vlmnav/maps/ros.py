"""``nav_msgs/OccupancyGrid`` messages to and from :class:`~vlmnav.maps.grid.Grid2D`.

An OccupancyGrid stores one ``int8`` per cell, row-major with ``index = x + y * width``
(``x`` along the map frame's x axis), cell ``(0, 0)`` at ``info.origin``: ``-1`` is
unknown, ``0`` free, ``100`` occupied. Many mappers also emit values in between
(occupancy probability in percent), so reading takes two thresholds, inclusive like
Nav2's ``map_saver`` (``free_thresh`` 0.25 and ``occupied_thresh`` 0.65 by default):
``value >= occupied_threshold`` is occupied, ``0 <= value <= free_threshold`` is free,
everything else (``-1``, values in between, values outside ``[-1, 100]``) unknown.

Reading is duck-typed: anything with ``.info.width``, ``.info.height``,
``.info.resolution``, ``.info.origin.position.x/.y``, ``.info.origin.orientation`` and
``.data`` works -- an ``rclpy`` message, a ``rosbags`` message, or the plain
:class:`OccupancyGridMessage` that :func:`to_occupancy_grid` returns. ``rosbags`` (the
optional extra ``ros``) is needed only to build real ``rosbags`` messages and to read bags.

>>> import numpy as np
>>> from vlmnav.maps.grid import Grid2D
>>> g = Grid2D(np.array([[1, 2], [0, 1], [1, 1]], np.uint8), resolution=0.5, origin=(-1.0, 2.0))
>>> msg = to_occupancy_grid(g)
>>> msg.info.width, msg.info.height, msg.data.tolist()
(3, 2, [0, -1, 0, 100, 0, 0])
>>> back = from_occupancy_grid(msg)
>>> bool((back.states == g.states).all()), back.origin
(True, (-1.0, 2.0))
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from dataclasses import fields as dataclass_fields
from pathlib import Path
from typing import Any

import numpy as np

from vlmnav.errors import MapError, missing_extra
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D

OCCUPANCY_UNKNOWN = -1
OCCUPANCY_FREE = 0
OCCUPANCY_OCCUPIED = 100

OCCUPANCY_GRID_TYPE = "nav_msgs/msg/OccupancyGrid"

# A unit quaternion whose x, y, z stay below this is taken as "no rotation" (|yaw| < 2e-6 rad).
_ROTATION_TOLERANCE = 1e-6


@dataclass
class Time:
    """``builtin_interfaces/Time``."""

    sec: int = 0
    nanosec: int = 0


@dataclass
class Header:
    """``std_msgs/Header``."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = "map"


@dataclass
class Point:
    """``geometry_msgs/Point``."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


@dataclass
class Quaternion:
    """``geometry_msgs/Quaternion`` (identity by default)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0


@dataclass
class Pose:
    """``geometry_msgs/Pose``."""

    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class MapMetaData:
    """``nav_msgs/MapMetaData``."""

    map_load_time: Time = field(default_factory=Time)
    resolution: float = 0.0
    width: int = 0
    height: int = 0
    origin: Pose = field(default_factory=Pose)


@dataclass
class OccupancyGridMessage:
    """A ``nav_msgs/OccupancyGrid`` with the same attribute names, without ROS.

    ``data`` is an ``int8`` array of ``width * height`` values, ``index = x + y * width``.
    """

    header: Header = field(default_factory=Header)
    info: MapMetaData = field(default_factory=MapMetaData)
    data: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serializable dictionary (``data`` as a list of ints)."""
        out = asdict(self)
        out["data"] = np.asarray(self.data).tolist()
        return out


def occupancy_to_states(
    values: np.ndarray, occupied_threshold: int = 65, free_threshold: int = 25
) -> np.ndarray:
    """Cell states of OccupancyGrid values (``-1`` unknown, ``0..100`` occupancy in percent).

    ``values >= occupied_threshold`` is occupied, ``0 <= values <= free_threshold`` free,
    everything else unknown (``-1``, values in between, values outside ``[-1, 100]``).

    >>> occupancy_to_states(np.array([-1, 0, 25, 26, 64, 65, 100, 101])).tolist()
    [0, 1, 1, 0, 0, 2, 2, 0]
    >>> occupancy_to_states(np.array([0, 50, 51]), occupied_threshold=51, free_threshold=50).tolist()
    [1, 1, 2]
    """
    occupied_threshold, free_threshold = _check_thresholds(occupied_threshold, free_threshold)
    v = np.asarray(values)
    if not (np.issubdtype(v.dtype, np.integer) or v.dtype == bool):
        raise MapError(f"occupancy values must be integers, got dtype {v.dtype}")
    v = v.astype(np.int64)  # int16 would wrap 65536 to 0, a free cell
    states = np.full(v.shape, UNKNOWN, np.uint8)
    states[(v >= 0) & (v <= free_threshold)] = FREE
    states[(v >= occupied_threshold) & (v <= OCCUPANCY_OCCUPIED)] = OCCUPIED
    return states


def states_to_occupancy(states: np.ndarray) -> np.ndarray:
    """OccupancyGrid values (``int8``) of cell states: unknown -1, free 0, occupied 100.

    >>> states_to_occupancy(np.array([0, 1, 2], np.uint8)).tolist()
    [-1, 0, 100]
    """
    lut = np.array([OCCUPANCY_UNKNOWN, OCCUPANCY_FREE, OCCUPANCY_OCCUPIED], np.int8)
    return lut[np.asarray(states)]


def from_occupancy_grid(
    msg: Any, occupied_threshold: int = 65, free_threshold: int = 25
) -> Grid2D:
    """A :class:`Grid2D` from any ``nav_msgs/OccupancyGrid``-shaped message.

    Parameters
    ----------
    msg : object
        Anything with ``info.width``, ``info.height``, ``info.resolution``,
        ``info.origin.position.x/.y``, ``info.origin.orientation.x/.y/.z/.w`` and ``data``
        (a sequence of ints, a numpy array, an ``array.array('b')`` or ``bytes``).
    occupied_threshold, free_threshold : int
        Values ``>= occupied_threshold`` are occupied, ``0..free_threshold`` free, the rest
        unknown (see :func:`occupancy_to_states`).

    Returns
    -------
    Grid2D
        ``states[ix, iy]`` is cell ``ix + iy * width`` of ``data``; ``origin`` is
        ``info.origin.position``. A rotated origin is rejected (a :class:`Grid2D` is
        axis-aligned); ``position.z`` is ignored.

    Examples
    --------
    Two columns, three rows: ``data[x + 2 * y]``; 50 lies between the default thresholds.

    >>> msg = OccupancyGridMessage()
    >>> msg.info.width, msg.info.height, msg.info.resolution = 2, 3, 0.25
    >>> msg.data = np.array([0, 100, -1, 50, 0, 0], np.int8)
    >>> from_occupancy_grid(msg).states.tolist()
    [[1, 0, 1], [2, 0, 1]]
    """
    width = _int_field(msg, "info.width")
    height = _int_field(msg, "info.height")
    if width <= 0 or height <= 0:
        raise MapError(f"OccupancyGrid has an empty grid: width {width}, height {height}")
    resolution = _float32_decimal(_float_field(msg, "info.resolution"))
    if not math.isfinite(resolution) or resolution <= 0:
        raise MapError(f"OccupancyGrid info.resolution must be a finite positive number, got {resolution!r}")
    origin = (_float_field(msg, "info.origin.position.x"), _float_field(msg, "info.origin.position.y"))
    _check_unrotated(
        tuple(_float_field(msg, f"info.origin.orientation.{c}") for c in "xyzw")  # type: ignore[arg-type]
    )
    data = _data_array(_field(msg, "data"))
    if data.size != width * height:
        raise MapError(
            f"OccupancyGrid data has {data.size} values, expected width * height = "
            f"{width} * {height} = {width * height}"
        )
    states = occupancy_to_states(data.reshape(height, width), occupied_threshold, free_threshold)
    return Grid2D(np.ascontiguousarray(states.T), resolution, origin)


def to_occupancy_grid(grid: Grid2D, frame_id: str = "map", stamp_ns: int = 0) -> OccupancyGridMessage:
    """The :class:`OccupancyGridMessage` of ``grid`` (-1 unknown, 0 free, 100 occupied).

    ``stamp_ns`` (nanoseconds) goes to ``header.stamp`` and ``info.map_load_time``.

    >>> import numpy as np
    >>> g = Grid2D(np.array([[2], [1]], np.uint8), resolution=0.1, origin=(3.0, 4.0))
    >>> m = to_occupancy_grid(g, frame_id="odom", stamp_ns=1_500_000_000)
    >>> m.header.frame_id, m.header.stamp, m.info.origin.position.x, m.data.tolist()
    ('odom', Time(sec=1, nanosec=500000000), 3.0, [100, 0])
    """
    nx, ny = grid.shape
    stamp = Time(*divmod(int(stamp_ns), 1_000_000_000))
    info = MapMetaData(
        map_load_time=Time(stamp.sec, stamp.nanosec),
        resolution=grid.resolution,
        width=nx,
        height=ny,
        origin=Pose(Point(grid.origin[0], grid.origin[1], 0.0), Quaternion()),
    )
    # states[ix, iy] -> data[ix + iy * nx] is the row-major flattening of states.T
    data = states_to_occupancy(grid.states.T).ravel()
    return OccupancyGridMessage(Header(stamp, str(frame_id)), info, data)


def to_rosbags_occupancy_grid(
    grid: Grid2D, frame_id: str = "map", stamp_ns: int = 0, typestore: Any = None
) -> Any:
    """A real ``rosbags`` ``nav_msgs/msg/OccupancyGrid`` of ``grid`` (needs the ``ros`` extra).

    ``typestore`` defaults to rosbags' latest ROS 2 type store; a ROS 1 store (e.g.
    ``Stores.ROS1_NOETIC``) gives a ROS 1 message. Serialize it with
    ``typestore.serialize_cdr(msg, msg.__msgtype__)`` (ROS 2) or ``serialize_ros1`` (ROS 1)
    to write it to a bag.
    """
    if typestore is None:
        typestore = _rosbags_typestore()
    t = typestore.types
    plain = to_occupancy_grid(grid, frame_id, stamp_ns)
    time = t["builtin_interfaces/msg/Time"]
    info = plain.info
    header_type = t["std_msgs/msg/Header"]
    # ROS 1's Header also carries a sequence number
    seq = {"seq": 0} if "seq" in {f.name for f in dataclass_fields(header_type)} else {}
    return t[OCCUPANCY_GRID_TYPE](
        header=header_type(
            **seq,
            stamp=time(sec=plain.header.stamp.sec, nanosec=plain.header.stamp.nanosec),
            frame_id=plain.header.frame_id,
        ),
        info=t["nav_msgs/msg/MapMetaData"](
            map_load_time=time(sec=info.map_load_time.sec, nanosec=info.map_load_time.nanosec),
            resolution=info.resolution,
            width=info.width,
            height=info.height,
            origin=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](
                    x=info.origin.position.x, y=info.origin.position.y, z=0.0
                ),
                orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        ),
        data=plain.data,
    )


def read_bag_occupancy_grids(
    bag_path: str | Path,
    topic: str | None = None,
    occupied_threshold: int = 65,
    free_threshold: int = 25,
) -> Iterator[tuple[int, Grid2D]]:
    """``(timestamp_ns, Grid2D)`` for each OccupancyGrid message in a bag, in time order.

    Reads ROS 2 bags (sqlite3 or MCAP storage, the bag directory with its
    ``metadata.yaml``) and ROS 1 ``.bag`` files through ``rosbags`` (the optional extra
    ``ros``). ``timestamp_ns`` is the time the bag recorded the message at. ROS 2 bags
    without stored message definitions (what ``ros2 bag record`` writes on Humble and
    older) are decoded with the Humble message types.

    Parameters
    ----------
    bag_path : str or Path
        The bag.
    topic : str, optional
        Read only this topic; by default every ``nav_msgs/msg/OccupancyGrid`` topic.
    occupied_threshold, free_threshold : int
        As in :func:`from_occupancy_grid`.

    Raises
    ------
    MapError
        A missing or unreadable bag, or no OccupancyGrid topic (``topic``) in it; the
        message lists the bag's topics. Checked at the call, before iterating.
    BackendError
        ``rosbags`` is not installed.
    """
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise missing_extra("rosbags", "ros") from None
    path = Path(bag_path)
    if not path.exists():
        raise MapError(f"bag {str(path)!r} does not exist")
    _check_thresholds(occupied_threshold, free_threshold)
    # rosbag2 bags recorded on Humble and older store no message definitions (metadata
    # version < 8, no message_definitions table); rosbags then needs a typestore to
    # decode them. OccupancyGrid is the same in every ROS 2 distribution. Bags that do
    # store their definitions (and ROS 1 bags, which always do) use their own.
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    with _bag_errors(path), AnyReader([path], default_typestore=typestore) as reader:
        topics = {c.topic for c in reader.connections if c.msgtype == OCCUPANCY_GRID_TYPE}
        if topic is not None:
            topics &= {topic}
        if not topics:
            found = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections}))
            wanted = f"topic {topic!r} of type" if topic is not None else "topic of type"
            raise MapError(
                f"bag {str(path)!r} has no {wanted} {OCCUPANCY_GRID_TYPE}; its topics: {found or 'none'}"
            )
    return _bag_grids(AnyReader, typestore, path, topics, occupied_threshold, free_threshold)


def _bag_grids(
    reader_type: Any,
    typestore: Any,
    path: Path,
    topics: set[str],
    occupied_threshold: int,
    free_threshold: int,
) -> Iterator[tuple[int, Grid2D]]:
    with _bag_errors(path), reader_type([path], default_typestore=typestore) as reader:
        connections = [
            c for c in reader.connections if c.msgtype == OCCUPANCY_GRID_TYPE and c.topic in topics
        ]
        for connection, timestamp, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            try:
                grid = from_occupancy_grid(msg, occupied_threshold, free_threshold)
            except MapError as exc:
                raise MapError(
                    f"bag {str(path)!r}, topic {connection.topic!r} at {timestamp} ns: {exc}"
                ) from None
            yield int(timestamp), grid


@contextmanager
def _bag_errors(path: Path) -> Iterator[None]:
    """Turn rosbags' own reader errors (and OSError on broken files) into MapError."""
    try:
        yield
    except MapError:
        raise
    except Exception as exc:
        raise MapError(f"cannot read bag {str(path)!r}: {type(exc).__name__}: {exc}") from exc


def _rosbags_typestore() -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise missing_extra("rosbags", "ros") from None
    return get_typestore(Stores.LATEST)


def _check_thresholds(occupied_threshold: object, free_threshold: object) -> tuple[int, int]:
    """The thresholds as whole percentages; a fraction (0.65, as map_server's YAML writes it)
    or any other non-integer is refused rather than truncated."""

    def whole(value: object) -> int | None:
        if isinstance(value, bool):
            return None
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            return None
        return int(number) if number.is_integer() else None

    occ, free = whole(occupied_threshold), whole(free_threshold)
    if occ is None or free is None:
        raise MapError(
            f"occupancy thresholds are whole percentages 0..100 (OccupancyGrid values), got "
            f"occupied {occupied_threshold!r}, free {free_threshold!r}"
        )
    if not 0 <= free < occ <= OCCUPANCY_OCCUPIED:
        raise MapError(
            f"occupancy thresholds must satisfy 0 <= free < occupied <= 100, got free {free}, "
            f"occupied {occ}"
        )
    return occ, free


def _field(msg: Any, dotted: str) -> Any:
    obj = msg
    for name in dotted.split("."):
        try:
            obj = getattr(obj, name)
        except AttributeError:
            raise MapError(
                f"not an OccupancyGrid message: {type(msg).__name__} has no {dotted}"
            ) from None
    return obj


def _int_field(msg: Any, dotted: str) -> int:
    value = _field(msg, dotted)
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise MapError(f"OccupancyGrid {dotted} must be an integer, got {value!r}")
    return int(value)


def _float_field(msg: Any, dotted: str) -> float:
    value = _field(msg, dotted)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise MapError(f"OccupancyGrid {dotted} must be a number, got {value!r}") from None


def _float32_decimal(value: float) -> float:
    """The shortest decimal of a value that came through a float32 field.

    ``info.resolution`` is a float32 on the wire, so 0.05 arrives as 0.05000000074505806;
    cell arithmetic is cleaner with 0.05. A value that is not exactly a float32 is kept.
    """
    f32 = np.float32(value)
    if math.isfinite(value) and float(f32) == value:
        return float(str(f32))
    return value


def _check_unrotated(q: tuple[float, float, float, float]) -> None:
    x, y, z, w = q
    if not all(math.isfinite(c) for c in q):
        raise MapError(f"OccupancyGrid info.origin.orientation must be finite, got {q}")
    if x == y == z == w == 0.0:
        return  # ROS 1's default-constructed quaternion: publishers that never set it
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if max(abs(x), abs(y), abs(z)) / norm > _ROTATION_TOLERANCE:
        yaw = math.degrees(2.0 * math.atan2(z, w))
        raise MapError(
            f"OccupancyGrid origin is rotated (orientation x={x:g}, y={y:g}, z={z:g}, w={w:g}, "
            f"yaw {yaw:.3g} deg); only axis-aligned maps are supported"
        )


def _data_array(data: Any) -> np.ndarray:
    if isinstance(data, bytes | bytearray | memoryview):
        return np.frombuffer(data, np.int8)
    arr = np.asarray(data)
    if arr.size == 0:
        return np.zeros(0, np.int8)
    if arr.ndim == 1 and arr.dtype == np.uint8:
        return arr.view(np.int8)  # raw wire bytes: 255 is -1
    if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
        raise MapError(
            f"OccupancyGrid data must be a flat sequence of integers, got "
            f"{arr.dtype} array of shape {arr.shape}"
        )
    return arr
