"""ROS map_server maps: a YAML file plus a PGM/PNG image, read and written.

Reading follows Nav2's ``nav2_map_server`` (``map_io.cpp``, ``loadMapFromFile``) field
by field, so a map means here what it means to a ROS 2 robot:

* ``image``: the picture, relative to the YAML file's folder unless absolute. Row 0 is
  the top of the map (max y).
* ``resolution`` (m/pixel) and ``origin [x, y, yaw]``: the world position of the
  lower-left pixel's corner. A :class:`~vlmnav.maps.grid.Grid2D` is axis-aligned, so a
  non-zero yaw is rejected.
* Each pixel's *shade* is the mean of its R, G, B channels on ``[0, 1]`` (a grey pixel
  counts three times its grey); in ``trinary`` mode an alpha channel is averaged in as a
  fourth channel (opaque = 1). ``negate: 0`` gives ``p = 1 - shade`` (dark = occupied),
  ``negate: 1`` gives ``p = shade``.
* ``mode``:

  - ``trinary`` (default): ``p > occupied_thresh`` occupied (100), ``p < free_thresh``
    free (0), else unknown (-1);
  - ``scale``: a pixel that is not fully opaque is unknown; otherwise as trinary, but the
    pixels in between get ``rint(100 * (p - free_thresh) / (occupied_thresh - free_thresh))``;
  - ``raw``: the value is ``round(255 * shade)`` itself when it lies in ``[0, 100]``,
    else unknown (``negate`` and the thresholds are not used, as in Nav2).

That gives the ``nav_msgs/OccupancyGrid`` map_server would publish
(:func:`read_map_server_message`). :func:`read_map_yaml` turns those values into cell
states with the thresholds of :func:`vlmnav.maps.ros.occupancy_to_states`, so ``scale``
and ``raw`` maps are read exactly like an OccupancyGrid with values between 0 and 100.

Map_server itself requires ``negate``, ``occupied_thresh`` and ``free_thresh``; here
they default to 0, 0.65 and 0.196 (the values of the map_server documentation and of
ROS 1's ``map_saver``: with 0.196 the unknown grey 205, ``p = 50/255 = 0.19608``, stays
unknown; Nav2's ``map_saver`` writes 0.25, which reads that grey back as free).
:func:`write_map_yaml` writes trinary maps with every field given, free_thresh 0.196.

>>> import numpy as np, tempfile, pathlib
>>> from vlmnav.maps.grid import Grid2D
>>> g = Grid2D(np.array([[0, 1], [2, 1]], np.uint8), resolution=0.05, origin=(-1.0, 3.0))
>>> yaml_path = pathlib.Path(tempfile.mkdtemp()) / "room.yaml"
>>> write_map_yaml(g, yaml_path).name
'room.pgm'
>>> back = read_map_yaml(yaml_path)
>>> back.states.tolist(), back.resolution, back.origin
([[0, 1], [2, 1]], 0.05, (-1.0, 3.0))
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from PIL import Image

from vlmnav.errors import MapError, require_file, yaml_problem
from vlmnav.maps.grid import (
    FREE,
    MIN_RESOLUTION_M,
    OCCUPIED,
    UNKNOWN,
    Grid2D,
    from_image_order,
    to_image_order,
)
from vlmnav.maps.ros import (
    OCCUPANCY_FREE,
    OCCUPANCY_OCCUPIED,
    OCCUPANCY_UNKNOWN,
    Header,
    MapMetaData,
    OccupancyGridMessage,
    Point,
    Pose,
    Quaternion,
    occupancy_to_states,
)

MAP_MODES = ("trinary", "scale", "raw")
IMAGE_FORMATS = ("pgm", "png")

DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196

# Grey levels map_saver writes for trinary maps.
PIXEL_OCCUPIED, PIXEL_FREE, PIXEL_UNKNOWN = 0, 254, 205

# Origins whose yaw is below this (radians) count as unrotated: map_saver writes the yaw
# back from a quaternion, which can leave a rounding residue such as 1e-16.
_YAW_TOLERANCE = 1e-6


@dataclass(frozen=True)
class MapMetadata:
    """The fields of a map_server YAML file, checked, with ``image`` resolved to a path."""

    yaml_path: Path
    image: Path
    resolution: float
    origin: tuple[float, float]
    negate: bool = False
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH
    free_thresh: float = DEFAULT_FREE_THRESH
    mode: str = "trinary"


def read_map_metadata(yaml_path: str | Path) -> MapMetadata:
    """Parse and check a map_server YAML file (the image is not opened).

    Raises :class:`~vlmnav.errors.MapError` naming the file and the field for a missing
    file, invalid YAML, a missing ``image``, ``resolution`` or ``origin``, a value of the
    wrong type, a non-positive or non-finite resolution, thresholds outside
    ``0 <= free_thresh < occupied_thresh <= 1``, an unknown ``mode`` or a rotated origin.
    """
    path = Path(yaml_path)
    where = f"map YAML {str(path)!r}"
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise MapError(f"{where} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"cannot read {where}: {exc}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MapError(f"{where} is not valid YAML: {yaml_problem(exc)}") from None
    if not isinstance(doc, dict):
        raise MapError(f"{where} must be a mapping of map_server fields, got {type(doc).__name__}")
    missing = [k for k in ("image", "resolution", "origin") if k not in doc]
    if missing:
        raise MapError(f"{where} is missing required field(s): {', '.join(missing)}")

    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"{where}: 'image' must be a file name, got {image!r}")
    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = path.parent / image_path

    resolution = _number(doc["resolution"], "resolution", where)
    if not math.isfinite(resolution) or resolution <= 0:
        raise MapError(f"{where}: 'resolution' must be a finite positive number, got {doc['resolution']!r}")
    if resolution < MIN_RESOLUTION_M:
        raise MapError(f"{where}: 'resolution' {resolution:g} m is finer than {MIN_RESOLUTION_M:g} m; resample the map")

    origin = doc["origin"]
    if not isinstance(origin, list | tuple) or len(origin) != 3:
        raise MapError(f"{where}: 'origin' must be a list [x, y, yaw], got {origin!r}")
    x, y, yaw = (_number(v, "origin", where) for v in origin)
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise MapError(f"{where}: 'origin' must hold finite numbers, got {origin!r}")
    if abs(yaw) > _YAW_TOLERANCE:
        raise MapError(
            f"{where}: origin yaw is {yaw:g} rad; rotated maps are not supported "
            "(vlmnav grids are axis-aligned): rotate the image and set yaw to 0"
        )

    negate = doc.get("negate", 0)
    if isinstance(negate, bool):
        pass
    elif isinstance(negate, int) and negate in (0, 1):
        negate = bool(negate)
    else:
        raise MapError(f"{where}: 'negate' must be 0 or 1, got {negate!r}")

    occupied = _number(doc.get("occupied_thresh", DEFAULT_OCCUPIED_THRESH), "occupied_thresh", where)
    free = _number(doc.get("free_thresh", DEFAULT_FREE_THRESH), "free_thresh", where)
    if not (0.0 <= free < occupied <= 1.0):
        raise MapError(
            f"{where}: thresholds must satisfy 0 <= free_thresh < occupied_thresh <= 1, "
            f"got free_thresh {free!r}, occupied_thresh {occupied!r}"
        )

    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str) or mode.lower() not in MAP_MODES:
        raise MapError(f"{where}: 'mode' must be one of {', '.join(MAP_MODES)}, got {mode!r}")

    return MapMetadata(
        yaml_path=path,
        image=image_path,
        resolution=resolution,
        origin=(x, y),
        negate=negate,
        occupied_thresh=occupied,
        free_thresh=free,
        mode=mode.lower(),
    )


_ROWS_AT_ONCE = 512


def pixels_to_occupancy(
    pixels: np.ndarray,
    max_value: int = 255,
    mode: str = "trinary",
    negate: bool = False,
    occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
    free_thresh: float = DEFAULT_FREE_THRESH,
) -> np.ndarray:
    """OccupancyGrid values (``int8``, -1..100) of image pixels, as map_server computes them.

    Parameters
    ----------
    pixels : ndarray
        ``(rows, cols)`` grey or ``(rows, cols, C)`` with ``C`` = 1 (grey), 2 (grey, alpha),
        3 (RGB) or 4 (RGBA), integers in ``[0, max_value]``.
    max_value : int
        Full scale of the channels (255 for 8-bit images, 65535 for 16-bit).
    mode, negate, occupied_thresh, free_thresh
        The map_server fields (see the module docstring).

    Returns
    -------
    ndarray
        ``int8`` values in picture order ``[row, col]``.

    Examples
    --------
    The grey levels map_saver writes (0, 205, 254), and two in between: 100 gives
    ``p = 155/255 = 0.608`` (unknown), 50 gives ``p = 0.804`` (occupied).

    >>> grey = np.array([[0, 205, 254, 100, 50]])
    >>> pixels_to_occupancy(grey).tolist()
    [[100, -1, 0, -1, 100]]

    ``negate``: ``p = shade``, so 205 gives 0.804 (occupied) and 50 gives 0.19608, just
    above ``free_thresh`` (unknown).

    >>> pixels_to_occupancy(grey, negate=True).tolist()
    [[0, 100, 100, -1, -1]]

    ``scale``: 100 lies between the thresholds, ``(0.608 - 0.196) / (0.65 - 0.196) * 100 = 90.7``;
    the grey 205 (``p = 0.19608``) gives ``rint(0.017) = 0``: in scale mode only
    transparency means unknown.

    >>> pixels_to_occupancy(grey, mode="scale").tolist()
    [[100, 0, 0, 91, 100]]
    >>> pixels_to_occupancy(np.array([[[0, 255], [0, 254]]]), mode="scale").tolist()
    [[100, -1]]

    ``raw``: the grey level is the value; 205 and 254 are out of range.

    >>> pixels_to_occupancy(np.array([[0, 37, 100, 101, 205, 254]]), mode="raw").tolist()
    [[0, 37, 100, -1, -1, -1]]
    """
    if mode not in MAP_MODES:
        raise MapError(f"map mode must be one of {', '.join(MAP_MODES)}, got {mode!r}")
    px = np.asarray(pixels)
    if px.ndim == 2:
        px = px[:, :, None]
    if px.ndim != 3 or px.shape[2] not in (1, 2, 3, 4) or not np.issubdtype(px.dtype, np.integer):
        raise MapError(
            f"pixels must be an integer array (rows, cols[, 1..4 channels]), got "
            f"{px.dtype} array of shape {np.asarray(pixels).shape}"
        )
    if px.shape[0] > _ROWS_AT_ONCE:
        # a large image in bands of rows: the arithmetic below takes ~34 bytes a pixel
        return np.concatenate([
            pixels_to_occupancy(px[i : i + _ROWS_AT_ONCE], max_value, mode, negate, occupied_thresh, free_thresh)
            for i in range(0, px.shape[0], _ROWS_AT_ONCE)
        ])
    px = px.astype(np.int64)
    channels = px.shape[2]
    has_alpha = channels in (2, 4)
    colour = px[:, :, :1] if channels <= 2 else px[:, :, :3]
    # map_server sums R, G and B: a grey pixel is three equal channels.
    colour_sum = colour.sum(axis=2) * (3 if channels <= 2 else 1)
    if mode == "trinary" and has_alpha:
        shade = (colour_sum + px[:, :, -1]) / 4.0 / max_value
    else:
        shade = colour_sum / 3.0 / max_value

    if mode == "raw":
        # std::round: halves away from zero (shade >= 0)
        level = np.floor(shade * 255.0 + 0.5)
        inside = (level >= OCCUPANCY_FREE) & (level <= OCCUPANCY_OCCUPIED)
        return np.where(inside, level, OCCUPANCY_UNKNOWN).astype(np.int8)

    p = shade if negate else 1.0 - shade
    out = np.full(p.shape, OCCUPANCY_UNKNOWN, np.int8)
    if mode == "scale":
        between = np.rint((p - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
        out[:] = np.clip(between, OCCUPANCY_FREE, OCCUPANCY_OCCUPIED).astype(np.int8)
    out[p < free_thresh] = OCCUPANCY_FREE
    out[p > occupied_thresh] = OCCUPANCY_OCCUPIED
    if mode == "scale" and has_alpha:
        out[px[:, :, -1] != max_value] = OCCUPANCY_UNKNOWN
    return out


def read_map_server_message(yaml_path: str | Path, frame_id: str = "map") -> OccupancyGridMessage:
    """The ``nav_msgs/OccupancyGrid`` that map_server would publish for this map.

    Values are map_server's (-1, 0..100, see :func:`pixels_to_occupancy`); the stamps
    are zero.
    """
    meta = read_map_metadata(yaml_path)
    values = _occupancy_values(meta)
    rows, cols = values.shape
    info = MapMetaData(
        resolution=meta.resolution,
        width=cols,
        height=rows,
        origin=Pose(Point(meta.origin[0], meta.origin[1], 0.0), Quaternion()),
    )
    # picture row 0 is the top (max y); OccupancyGrid row 0 is the bottom
    return OccupancyGridMessage(Header(frame_id=frame_id), info, values[::-1].ravel())


def read_map_yaml(
    yaml_path: str | Path, occupied_threshold: int = 65, free_threshold: int = 25
) -> Grid2D:
    """Read a map_server map (YAML + PGM/PNG) into a :class:`Grid2D`.

    Parameters
    ----------
    yaml_path : str or Path
        The map's YAML file.
    occupied_threshold, free_threshold : int
        Applied to map_server's OccupancyGrid values (see
        :func:`vlmnav.maps.ros.occupancy_to_states`); they matter only for ``scale`` and
        ``raw`` maps, whose values lie between 0 and 100. A trinary map gives only
        -1, 0 and 100.

    Returns
    -------
    Grid2D
        ``states[ix, iy]``, with ``iy = 0`` the bottom row of the picture.

    Raises
    ------
    MapError
        For everything :func:`read_map_metadata` rejects, a missing image, and an image
        that cannot be decoded (corrupted, truncated, unsupported pixel format).
    """
    meta = read_map_metadata(yaml_path)
    states = occupancy_to_states(_occupancy_values(meta), occupied_threshold, free_threshold)
    return Grid2D(from_image_order(states), meta.resolution, meta.origin)


def write_map_yaml(grid: Grid2D, yaml_path: str | Path, image_format: str = "pgm") -> Path:
    """Write ``grid`` as a trinary map_server map: ``NAME.yaml`` beside ``NAME.pgm``/``.png``.

    Pixels are map_saver's: occupied 0, free 254, unknown 205; the YAML gives every field
    (``mode: trinary``, ``negate: 0``, ``occupied_thresh: 0.65``, ``free_thresh: 0.196``).
    Returns the path of the image written.
    """
    fmt = str(image_format).lower()
    if fmt not in IMAGE_FORMATS:
        raise MapError(f"image_format must be one of {', '.join(IMAGE_FORMATS)}, got {image_format!r}")
    if not isinstance(grid, Grid2D):
        raise MapError(f"write_map_yaml needs a Grid2D, got {type(grid).__name__}")
    path = Path(yaml_path)
    image_path = path.with_suffix(f".{fmt}")
    if image_path == path:
        raise MapError(f"the YAML path {str(path)!r} must not end in .{fmt}")
    lut = np.zeros(3, np.uint8)
    lut[UNKNOWN], lut[FREE], lut[OCCUPIED] = PIXEL_UNKNOWN, PIXEL_FREE, PIXEL_OCCUPIED
    picture = lut[to_image_order(grid.states)]
    text = (
        f"image: {json.dumps(image_path.name)}\n"  # quoted: '#', ': ' or '[' in a name is YAML
        "mode: trinary\n"
        f"resolution: {grid.resolution!r}\n"
        f"origin: [{grid.origin[0]!r}, {grid.origin[1]!r}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {DEFAULT_OCCUPIED_THRESH}\n"
        f"free_thresh: {DEFAULT_FREE_THRESH}\n"
    )
    try:
        Image.fromarray(picture, mode="L").save(image_path, format="PPM" if fmt == "pgm" else "PNG")
        path.write_text(text)
    except OSError as exc:
        raise MapError(f"cannot write map {str(path)!r}: {exc}") from None
    return image_path


def _number(value: Any, key: str, where: str) -> float:
    # PyYAML reads 5e-2 (no dot) as a string; yaml-cpp, which map_server uses, reads a number
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise MapError(f"{where}: {key!r} must be a number, got {value!r}")
    try:
        return float(value)
    except ValueError:
        raise MapError(f"{where}: {key!r} must be a number, got {value!r}") from None
    except OverflowError:  # an integer of hundreds of digits
        raise MapError(f"{where}: {key!r} must be a finite number, got {str(value)[:20]}...") from None


def _occupancy_values(meta: MapMetadata) -> np.ndarray:
    pixels, max_value = _read_pixels(meta.image, meta.yaml_path)
    return pixels_to_occupancy(
        pixels, max_value, meta.mode, meta.negate, meta.occupied_thresh, meta.free_thresh
    )


def _read_pixels(image_path: Path, yaml_path: Path) -> tuple[np.ndarray, int]:
    """Pixels ``(rows, cols, C)`` of a map image and their full-scale value."""
    where = f"map image {str(image_path)!r} (from {str(yaml_path)!r})"
    require_file(image_path, where)
    try:
        with Image.open(image_path) as im:
            im.load()
            mode = im.mode
            if mode == "1":
                im, mode = im.convert("L"), "L"
            elif mode == "P":
                mode = "RGBA" if "transparency" in im.info else "RGB"
                im = im.convert(mode)
            elif mode in ("L", "RGB") and "transparency" in im.info:
                # a PNG colour key (tRNS): pixels of that value are transparent
                mode = mode[0] + "A" if mode == "L" else "RGBA"
                im = im.convert(mode)
            elif mode in ("PA", "RGBa", "La", "RGBX", "CMYK", "YCbCr", "LAB", "HSV"):
                mode = {"PA": "RGBA", "RGBa": "RGBA", "La": "LA"}.get(mode, "RGB")
                im = im.convert(mode)
            pixels = np.asarray(im)
            key = im.info.get("transparency") if mode.startswith("I") else None
    except Exception as exc:  # PIL raises OSError, ValueError, SyntaxError, ... on bad files
        raise MapError(f"{where} cannot be decoded ({type(exc).__name__}: {exc})") from None
    if mode in ("L", "LA", "RGB", "RGBA"):
        return pixels, 255
    if mode.startswith("I") and pixels.ndim == 2 and pixels.size:
        # 16-bit PGM (Pillow mode I) and 16-bit PNG (I;16): full scale 65535
        if pixels.min() < 0 or pixels.max() > 65535:
            raise MapError(f"{where} has pixel values outside 0..65535")
        if isinstance(key, int):  # a 16-bit grey PNG's colour key (tRNS): transparent
            return np.stack([pixels, np.where(pixels == key, 0, 65535)], axis=-1), 65535
        return pixels, 65535
    raise MapError(f"{where} has an unsupported pixel format {mode!r}")
