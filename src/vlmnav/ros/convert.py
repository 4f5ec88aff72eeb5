"""ROS 2 messages to vlmnav's maps and poses, and topic names.

Reading is duck-typed, like :func:`vlmnav.maps.ros.from_occupancy_grid`: the node's DDS
types (:mod:`vlmnav.ros.messages`), ``rosbags`` messages and ``rclpy`` messages all work.
Every reader raises :class:`~vlmnav.errors.MapError` or :class:`~vlmnav.errors.PoseError`
naming what is wrong with a message; the node logs it and skips the message.

A voxel map arrives as clouds of voxel centres (DYNUS: ``occupied_grid``, and where
published ``free_grid`` or ``unknown_grid``). :func:`voxel_grid_from_clouds` puts them on
one lattice of the given voxel size:

>>> import numpy as np
>>> occupied = np.array([[1.1, 0.1, 1.1]])
>>> free = np.array([[0.1, 0.1, 1.1], [0.3, 0.1, 1.1]])
>>> v = voxel_grid_from_clouds(occupied, free, voxel_size_m=0.2)
>>> v.shape, v.origin, v.states[:, 1, 1].tolist()
((8, 3, 3), (-0.2, -0.2, 0.8), [0, 1, 1, 0, 0, 0, 2, 0])
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vlmnav.errors import MapError, PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, VoxelGrid, finite_xy

#: ``sensor_msgs/PointField`` datatypes of coordinates: FLOAT32 and FLOAT64.
_FLOAT_TYPES = {7: "f4", 8: "f8"}

#: A voxel map larger than this is refused (about 1 GB of voxels).
MAX_VOXELS = 1_000_000_000


def resolve_topic(namespace: str, name: str) -> str:
    """The full ROS name of a topic: a relative one goes under the namespace.

    >>> resolve_topic("NX01", "term_goal"), resolve_topic("NX01", "/map"), resolve_topic("", "odom")
    ('/NX01/term_goal', '/map', '/odom')
    """
    if name.startswith("/"):
        return name
    ns = namespace.strip("/")
    return f"/{ns}/{name}" if ns else f"/{name}"


def stamp_seconds(header: Any) -> float:
    """``header.stamp`` in seconds."""
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def pose_xy(msg: Any, what: str = "pose") -> tuple[float, float]:
    """The position of a ``nav_msgs/Odometry`` or ``geometry_msgs/PoseStamped`` (or ``Pose``),
    x and y; :class:`PoseError` when it has none or it is not finite.

    >>> from vlmnav.ros import messages as m
    >>> pose_xy(m.Odometry(pose=m.PoseWithCovariance(m.Pose(m.Point(30.0, 10.0, 1.0)))))
    (30.0, 10.0)
    """
    pose = getattr(msg, "pose", msg)
    pose = getattr(pose, "pose", pose)  # Odometry: pose.pose; PoseStamped: pose
    try:
        p = pose.position
        xy = (p.x, p.y)
    except AttributeError:
        raise PoseError(f"{what}: a {type(msg).__name__} has no pose.position") from None
    return finite_xy(xy, what)


def cloud_points(msg: Any) -> np.ndarray:
    """The ``(N, 3)`` float64 x, y, z of a ``sensor_msgs/PointCloud2`` (NaN points dropped).

    :class:`MapError` when it has no float x, y and z fields, or its sizes disagree.
    """
    names = {f.name: f for f in msg.fields}
    missing = [c for c in "xyz" if c not in names]
    if missing:
        have = ", ".join(sorted(names)) or "none"
        raise MapError(f"PointCloud2 has no {'/'.join(missing)} field (fields: {have})")
    n = int(msg.height) * int(msg.width)
    step = int(msg.point_step)
    data = msg.data if isinstance(msg.data, bytes | bytearray | memoryview) else np.asarray(msg.data, np.uint8).tobytes()
    if n == 0:
        return np.zeros((0, 3))
    if step <= 0 or len(data) < n * step:
        raise MapError(
            f"PointCloud2 sizes disagree: {msg.height} x {msg.width} points of {step} bytes "
            f"need {n * step} bytes, data has {len(data)}"
        )
    order = ">" if msg.is_bigendian else "<"
    fields = []
    for c in "xyz":
        f = names[c]
        kind = _FLOAT_TYPES.get(int(f.datatype))
        if kind is None:
            raise MapError(f"PointCloud2 field {c!r} has datatype {f.datatype}; expected FLOAT32 (7) or FLOAT64 (8)")
        if int(f.offset) + np.dtype(kind).itemsize > step:
            raise MapError(f"PointCloud2 field {c!r} at offset {f.offset} lies beyond the point step {step}")
        fields.append((c, order + kind, int(f.offset)))
    if msg.height > 1 and int(msg.row_step) != int(msg.width) * step:
        rows = np.frombuffer(data, np.uint8)[: int(msg.height) * int(msg.row_step)]
        rows = rows.reshape(int(msg.height), int(msg.row_step))[:, : int(msg.width) * step]
        data = np.ascontiguousarray(rows).tobytes()
    kinds = {k for _, k, _ in fields}
    offsets = [o for _, _, o in fields]
    size = np.dtype(fields[0][1]).itemsize
    if len(kinds) == 1 and offsets == [0, size, 2 * size] and step % size == 0:
        # x, y, z side by side at the start of each point (DYNUS, PCL): one strided view
        flat = np.frombuffer(data, fields[0][1], count=n * step // size)
        xyz = flat.reshape(n, step // size)[:, :3].astype(np.float64)
    else:
        dtype = np.dtype({"names": [c for c, _, _ in fields], "formats": [k for _, k, _ in fields],
                          "offsets": offsets, "itemsize": step})
        rec = np.frombuffer(data, dtype, count=n)
        xyz = np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float64)
    return xyz[np.isfinite(xyz).all(axis=1)]


def voxel_grid_from_clouds(
    occupied: np.ndarray,
    free: np.ndarray | None = None,
    unknown: np.ndarray | None = None,
    *,
    voxel_size_m: float,
) -> VoxelGrid:
    """A :class:`VoxelGrid` from clouds of voxel centres, one voxel of unknown around.

    With a ``free`` cloud, voxels in neither cloud are unknown. With only an ``unknown``
    cloud, the voxels within the clouds' bounds in neither cloud are free. Occupied wins
    where clouds overlap. The lattice is the one of ``voxel_size_m`` through the centres:
    a centre ``c`` lies in voxel ``round(c / voxel_size_m - 0.5)``.
    """
    if not (isinstance(voxel_size_m, int | float) and math.isfinite(voxel_size_m) and voxel_size_m > 0):
        raise MapError(f"voxel size must be a positive number of metres, got {voxel_size_m!r}")
    if free is None and unknown is None:
        raise MapError("a voxel map needs the free or the unknown voxel cloud beside the occupied one")
    r = float(voxel_size_m)
    idx = [None if c is None else np.rint(np.asarray(c, float).reshape(-1, 3) / r - 0.5).astype(np.int64)
           for c in (occupied, free, unknown)]
    present = [i for i in idx if i is not None and len(i)]
    if not present:
        raise MapError("the voxel clouds hold no point")
    lo = np.min([i.min(axis=0) for i in present], axis=0) - 1
    hi = np.max([i.max(axis=0) for i in present], axis=0) + 2
    shape = tuple(int(n) for n in hi - lo)
    if math.prod(shape) > MAX_VOXELS:
        raise MapError(f"the voxel clouds span {shape} voxels of {r:g} m, more than {MAX_VOXELS:,}")
    occ_i, free_i, unk_i = idx
    if free_i is not None:
        states = np.full(shape, UNKNOWN, np.uint8)
        states[tuple((free_i - lo).T)] = FREE
    else:
        states = np.full(shape, UNKNOWN, np.uint8)
        states[tuple(slice(1, n - 1) for n in shape)] = FREE
        states[tuple((unk_i - lo).T)] = UNKNOWN
    states[tuple((occ_i - lo).T)] = OCCUPIED
    origin = tuple(float(v) for v in lo * r)
    return VoxelGrid(states, r, origin)


def voxel_centres(grid: VoxelGrid, state: int) -> np.ndarray:
    """The ``(N, 3)`` centres of the voxels of ``grid`` in ``state`` (to publish them as a cloud)."""
    ijk = np.argwhere(grid.states == state)
    return np.asarray(grid.origin) + (ijk + 0.5) * grid.resolution
