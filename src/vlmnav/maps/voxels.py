"""Voxel grids in ``.npz`` files, as in ``willow_garage_office3d``.

Keys:

* ``occupancy``: bool ``[nx, ny, nz]``, indexed ``[ix, iy, iz]`` (0/1 integers accepted);
* ``resolution``: the voxel edge in metres (a scalar);
* ``origin``: world ``(x, y, z)`` of the corner of voxel ``(0, 0, 0)``;
* ``known`` (optional): bool ``[nx, ny, nz]``, the voxels a sensor has observed. Without
  it every voxel that is not occupied is free (a ground-truth map). An occupied voxel is
  known whatever ``known`` says.

>>> import numpy as np, tempfile, pathlib
>>> from vlmnav.maps.grid import VoxelGrid
>>> s = np.zeros((2, 1, 3), np.uint8); s[0, 0, 1] = 2; s[1, 0, :] = 1
>>> path = pathlib.Path(tempfile.mkdtemp()) / "v.npz"
>>> write_voxel_npz(VoxelGrid(s, 0.2, (1.0, 2.0, 0.0)), path)
>>> v = read_voxel_npz(path)
>>> v.states[:, 0, :].tolist(), v.resolution, v.origin
([[0, 2, 0], [1, 1, 1]], 0.2, (1.0, 2.0, 0.0))
"""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np

from vlmnav.errors import MapError, require_file
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, VoxelGrid


def read_voxel_npz(path: str | Path, add_floor: bool = False) -> VoxelGrid:
    """Read a voxel grid from an ``.npz`` file.

    Parameters
    ----------
    path : str or Path
        The ``.npz`` file (keys in the module docstring).
    add_floor : bool
        Mark the bottom layer ``iz = 0`` occupied. Meshes voxelized without their floor
        (the Willow Garage grid) need it to look like a sensor-built grid: a downward ray
        then ends on the floor instead of leaving the grid. A height band whose bottom is
        above the first layer (``z_min >= origin_z + resolution``) never sees it.

    Returns
    -------
    VoxelGrid
        ``meta`` records ``source`` (the path) and ``floor_added``.

    Raises
    ------
    MapError
        Missing file, not an ``.npz`` archive, missing key, wrong shape or dtype, a
        non-finite or non-positive resolution, an origin that is not three finite numbers,
        a ``known`` mask of another shape.
    """
    p = Path(path)
    where = f"voxel file {str(p)!r}"
    require_file(p, where)
    try:
        with p.open("rb") as f:
            magic = f.read(6)
        if not magic.startswith((b"PK", b"\x93NUMPY")):
            # np.load would take it for a pickle and suggest loading it unsafely
            raise ValueError("it is neither a zip archive of arrays nor a .npy array")
        loaded = np.load(p, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):  # a plain .npy under an .npz name
            raise ValueError("it holds a single array, not named arrays")
        with loaded as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
        raise MapError(f"{where} is not a readable .npz archive ({type(exc).__name__}: {exc})") from None
    missing = [k for k in ("occupancy", "resolution", "origin") if k not in arrays]
    if missing:
        raise MapError(
            f"{where} is missing key(s) {', '.join(missing)} (has: {', '.join(sorted(arrays)) or 'none'})"
        )

    occupied = _bool_volume(arrays["occupancy"], "occupancy", where)
    known = None
    if "known" in arrays:
        known = _bool_volume(arrays["known"], "known", where)
        if known.shape != occupied.shape:
            raise MapError(
                f"{where}: 'known' has shape {known.shape}, 'occupancy' has {occupied.shape}"
            )

    resolution = np.asarray(arrays["resolution"])
    if resolution.size != 1 or not np.issubdtype(resolution.dtype, np.number):
        raise MapError(f"{where}: 'resolution' must be one number, got {resolution!r}")
    origin = np.asarray(arrays["origin"])
    if origin.shape != (3,) or not np.issubdtype(origin.dtype, np.number):
        raise MapError(f"{where}: 'origin' must be three numbers (x, y, z), got {origin!r}")

    states = np.full(occupied.shape, FREE if known is None else UNKNOWN, np.uint8)
    if known is not None:
        states[known] = FREE
    states[occupied] = OCCUPIED
    if add_floor:
        states[:, :, 0] = OCCUPIED
    try:
        return VoxelGrid(
            states,
            float(resolution.ravel()[0]),
            tuple(float(v) for v in origin),
            meta={"source": str(p), "floor_added": bool(add_floor)},
        )
    except MapError as exc:
        raise MapError(f"{where}: {exc}") from None


def write_voxel_npz(grid: VoxelGrid, path: str | Path) -> None:
    """Write ``grid`` to a compressed ``.npz`` with ``occupancy``, ``known``, ``resolution``, ``origin``.

    ``known`` is always written, so unknown voxels survive the round trip.
    """
    if not isinstance(grid, VoxelGrid):
        raise MapError(f"write_voxel_npz needs a VoxelGrid, got {type(grid).__name__}")
    try:
        # through a file object: given a path, numpy would append ".npz" to other names
        with open(path, "wb") as f:
            np.savez_compressed(
                f,
                occupancy=grid.states == OCCUPIED,
                known=grid.states != UNKNOWN,
                resolution=np.float64(grid.resolution),
                origin=np.asarray(grid.origin, np.float64),
            )
    except OSError as exc:
        raise MapError(f"cannot write voxel file {str(path)!r}: {exc}") from None


def _bool_volume(array: np.ndarray, key: str, where: str) -> np.ndarray:
    if array.ndim != 3 or min(array.shape) == 0:
        raise MapError(f"{where}: {key!r} must be a non-empty 3D array [nx, ny, nz], got shape {array.shape}")
    if array.dtype == bool:
        return array
    if np.issubdtype(array.dtype, np.integer) and np.isin(array, (0, 1)).all():
        return array.astype(bool)
    raise MapError(f"{where}: {key!r} must be boolean (or 0/1 integers), got dtype {array.dtype}")
