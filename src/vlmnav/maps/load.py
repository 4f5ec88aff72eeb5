"""Load a map from a file or by the name of a map bundled with vlmnav.

Bundled maps (``src/vlmnav/data/maps``, listed with licenses in ``data/README.md``):

* ``willow``: the Willow Garage office, the paper's simulation world, as a 3D voxel grid
  (607 x 507 x 30 voxels of 0.1 m) with a floor layer added;
* ``willow-2d`` and ``willow-2d-z1.5``: its 2D map_server maps (height band 1.0-2.0 m,
  and the slice at 1.5 m that keeps interior window openings open);
* 17 real buildings by folder name (``aws_hospital``, ``kth_50052748``, ...), map_server
  maps from ``data/maps/dev``.

>>> grid = load_map("aws_small_house")
>>> grid.shape, grid.resolution
((387, 236), 0.05)
>>> [m.name for m in list_bundled_maps()][:3]
['willow', 'willow-2d', 'willow-2d-z1.5']
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from vlmnav.errors import MapError
from vlmnav.maps.grid import Grid2D, VoxelGrid
from vlmnav.maps.mapserver import read_map_metadata, read_map_yaml
from vlmnav.maps.voxels import read_voxel_npz

_WILLOW_DIR = "willow_garage_office3d"
_WILLOW_LICENSE = "CC BY 3.0 (Creative Commons Attribution 3.0 Unported)"
_WILLOW_ATTRIBUTION = (
    '"The offices of Willow Garage" by Nate Koenig, osrf/gazebo_models '
    "willowgarage/meshes/willowgarage_collision.dae (commit 8163eb4b5e7e), CC BY 3.0; "
    "placed at the pose of DYNUS worlds/office.world and voxelized at 0.1 m"
)


@dataclass(frozen=True)
class BundledMap:
    """A map shipped inside the package.

    ``path`` is relative to the package's ``data/maps`` folder; ``format`` is ``"npz"``
    (voxel grid) or ``"map_server"`` (YAML + image).
    """

    name: str
    kind: str
    format: str
    path: str
    license: str
    attribution: str
    description: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def list_bundled_maps() -> list[BundledMap]:
    """Every bundled map, the Willow Garage office first, then the dev buildings in index order."""
    return list(_catalogue().values())


def bundled_map_path(name: str) -> Path:
    """Path of a bundled map's file (the ``.npz`` or the map_server YAML)."""
    entry = _entry(name)
    return Path(str(_maps_dir().joinpath(*entry.path.split("/"))))


def map_files(spec: str | Path) -> list[Path]:
    """The files :func:`load_map` reads for ``spec``: a map_server YAML and its image, a
    voxel ``.npz``, or a bundled map's; none for anything else (a generated world's spec).

    Raises :class:`~vlmnav.errors.MapError` for a map_server YAML that cannot be read.

    >>> [p.name for p in map_files("willow-2d")]
    ['office_2d.yaml', 'office_2d.png']
    >>> map_files("procedural:3")
    []
    """
    text = str(spec)
    path = Path(text)
    if path.suffix.lower() not in (".yaml", ".yml", ".npz"):
        if text not in _catalogue():
            return []
        path = bundled_map_path(text)
    if path.suffix.lower() == ".npz":
        return [path]
    return [path, read_map_metadata(path).image]


def map_sha256(spec: str | Path) -> str | None:
    """SHA-256 of the files of a map (:func:`map_files`), ``None`` when it has none: what
    tells a map edited since a benchmark ran from the map it ran on.

    Raises :class:`~vlmnav.errors.MapError` when a file cannot be read.
    """
    files = map_files(spec)
    if not files:
        return None
    digest = hashlib.sha256()
    for file in files:
        try:
            with open(file, "rb") as f:
                digest.update(hashlib.file_digest(f, "sha256").digest())
        except OSError as exc:
            raise MapError(f"cannot read map file {str(file)!r}: {exc}") from None
    return digest.hexdigest()


def load_map(
    spec: str | Path,
    add_floor: bool | None = None,
    occupied_threshold: int = 65,
    free_threshold: int = 25,
) -> Grid2D | VoxelGrid:
    """Load a map: a map_server ``.yaml``/``.yml``, a voxel ``.npz`` or a bundled map's name.

    Parameters
    ----------
    spec : str or Path
        A file, or the name of a bundled map (:func:`list_bundled_maps`).
    add_floor : bool, optional
        For voxel grids: mark the bottom layer occupied (see
        :func:`~vlmnav.maps.voxels.read_voxel_npz`). By default ``True`` for the bundled
        ``willow`` grid, whose mesh has no floor (its README says to add one so that it looks
        like a sensor-built grid: a range sensor's downward rays end on the floor), and
        ``False`` for files. The floor layer is z 0-0.1 m, below any height band that starts
        at 0.1 m or higher, so it changes sensing, never the 2D map of such a band.
    occupied_threshold, free_threshold : int
        For map_server maps, see :func:`~vlmnav.maps.mapserver.read_map_yaml`.

    Raises
    ------
    MapError
        An unknown name (the message lists the valid ones), a missing file, an unsupported
        file type, or anything the readers reject.
    """
    text = str(spec)
    path = Path(text)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        if add_floor:
            raise MapError(f"add_floor applies to voxel grids, not to the 2D map {text!r}")
        return read_map_yaml(path, occupied_threshold, free_threshold)
    if suffix == ".npz":
        return read_voxel_npz(path, add_floor=bool(add_floor))
    if text not in _catalogue() and path.exists():
        raise MapError(f"cannot load {text!r}: expected a map_server .yaml/.yml or a voxel .npz file")
    entry = _entry(text)
    file = bundled_map_path(text)
    if entry.format == "npz":
        return read_voxel_npz(file, add_floor=True if add_floor is None else add_floor)
    if add_floor:
        raise MapError(f"add_floor applies to voxel grids; bundled map {text!r} is 2D")
    return read_map_yaml(file, occupied_threshold, free_threshold)


def _maps_dir() -> Any:
    return resources.files("vlmnav").joinpath("data", "maps")


def _entry(name: str) -> BundledMap:
    catalogue = _catalogue()
    if name not in catalogue:
        raise MapError(
            f"no map file or bundled map named {name!r}; bundled maps: {', '.join(catalogue)}"
        )
    return catalogue[name]


@cache
def _catalogue() -> dict[str, BundledMap]:
    entries = [
        BundledMap(
            "willow",
            "office",
            "npz",
            f"{_WILLOW_DIR}/office_occupancy_3d_0.1m.npz",
            _WILLOW_LICENSE,
            _WILLOW_ATTRIBUTION,
            "Willow Garage office, the paper's simulation world: 3D voxel grid, 0.1 m, with a floor layer",
        ),
        BundledMap(
            "willow-2d",
            "office",
            "map_server",
            f"{_WILLOW_DIR}/office_2d.yaml",
            _WILLOW_LICENSE,
            _WILLOW_ATTRIBUTION,
            "Willow Garage office, 2D: occupied if any voxel centred in z 1.0-2.0 m is",
        ),
        BundledMap(
            "willow-2d-z1.5",
            "office",
            "map_server",
            f"{_WILLOW_DIR}/office_2d_slice_z1.5.yaml",
            _WILLOW_LICENSE,
            _WILLOW_ATTRIBUTION,
            "Willow Garage office, 2D slice at z = 1.5 m (interior window openings open)",
        ),
    ]
    index = json.loads(_maps_dir().joinpath("dev", "index.json").read_text())
    for item in index:
        entries.append(
            BundledMap(
                item["name"],
                item["kind"],
                "map_server",
                f"dev/{item['name']}/map.yaml",
                item["license"],
                f"{item['repo']}, {item['path']} (commit {item['commit'][:12]})",
                f"{item['notes']}; {item['width_m']} x {item['height_m']} m at {item['resolution']} m/px",
            )
        )
    return {e.name: e for e in entries}
