"""map_server YAML + image: every field and mode on tiny hand-made maps.

Expected values are worked out by hand from Nav2's rules (map_io.cpp): shade = mean of
R, G, B (grey counts three times; in trinary mode alpha joins as a fourth channel),
p = 1 - shade (negate 0) or shade (negate 1); trinary: p > occ occupied, p < free free.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from PIL import Image

from vlmnav.errors import MapError, VlmnavError
from vlmnav.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    Grid2D,
    read_map_metadata,
    read_map_server_message,
    read_map_yaml,
    write_map_yaml,
)

F, X, U = int(FREE), int(OCCUPIED), int(UNKNOWN)  # free, occupied (X), unknown


def pgm(path, rows, maxval=255):
    """Write a binary PGM (P5) from a list of pixel rows, row 0 = top of the picture."""
    a = np.asarray(rows)
    dtype = ">u2" if maxval > 255 else np.uint8
    path.write_bytes(f"P5\n{a.shape[1]} {a.shape[0]}\n{maxval}\n".encode() + a.astype(dtype).tobytes())
    return path


def map_yaml(path, image, **fields):
    doc = {
        "image": image,
        "resolution": 0.5,
        "origin": [1.0, -2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    doc.update(fields)
    path.write_text(yaml.safe_dump({k: v for k, v in doc.items() if v is not None}))
    return path


def test_trinary_pgm_rows_flipped_and_geometry(tmp_path):
    # picture (row 0 = max y):   0 254 205      ->  iy = 1
    #                          254 254   0      ->  iy = 0
    pgm(tmp_path / "m.pgm", [[0, 254, 205], [254, 254, 0]])
    g = read_map_yaml(map_yaml(tmp_path / "m.yaml", "m.pgm"))
    # states[ix] = [bottom row pixel, top row pixel]
    assert g.states.tolist() == [[F, X], [F, F], [X, U]]
    assert g.resolution == 0.5 and g.origin == (1.0, -2.0)
    # the top-right pixel (unknown) is cell (2, 1): centre (1 + 2.5 * 0.5, -2 + 1.5 * 0.5)
    assert g.cell_to_world((2, 1)) == (2.25, -1.25)
    assert g.states[g.world_to_cell((2.2, -1.3))] == U


def test_image_path_relative_to_yaml_not_cwd(tmp_path, monkeypatch):
    (tmp_path / "maps" / "img").mkdir(parents=True)
    pgm(tmp_path / "maps" / "img" / "m.pgm", [[0, 254]])
    y = map_yaml(tmp_path / "maps" / "m.yaml", "img/m.pgm")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert read_map_yaml(y).states.tolist() == [[X], [F]]
    # an absolute image path is used as it is
    y2 = map_yaml(tmp_path / "abs.yaml", str(tmp_path / "maps" / "img" / "m.pgm"))
    assert read_map_yaml(y2).states.tolist() == [[X], [F]]


def test_negate(tmp_path):
    # negate 1: p = shade. 0 -> 0 free; 254 -> 0.996 occupied; 100 -> 0.392 unknown
    pgm(tmp_path / "m.pgm", [[0, 254, 100]])
    assert read_map_yaml(map_yaml(tmp_path / "a.yaml", "m.pgm", negate=1)).states.ravel().tolist() == [F, X, U]
    assert read_map_yaml(map_yaml(tmp_path / "b.yaml", "m.pgm", negate=True)).states.ravel().tolist() == [F, X, U]
    # negate 0: 0 -> p = 1 occupied, 254 -> 0.004 free, 100 -> 0.608 unknown
    assert read_map_yaml(map_yaml(tmp_path / "c.yaml", "m.pgm", negate=0)).states.ravel().tolist() == [X, F, U]


def test_thresholds_and_their_strictness(tmp_path):
    # 120 -> p = 135/255 = 0.529; 190 -> p = 65/255 = 0.255; 150 -> p = 0.412
    pgm(tmp_path / "m.pgm", [[120, 190, 150]])
    default = read_map_yaml(map_yaml(tmp_path / "d.yaml", "m.pgm")).states.ravel().tolist()
    assert default == [U, U, U]
    custom = map_yaml(tmp_path / "c.yaml", "m.pgm", occupied_thresh=0.5, free_thresh=0.3)
    assert read_map_yaml(custom).states.ravel().tolist() == [X, F, U]
    # comparisons are strict: 102 -> p = 153/255 = 0.6 exactly is not "> 0.6"; 153 -> p = 0.4
    pgm(tmp_path / "e.pgm", [[102, 153]])
    edge = map_yaml(tmp_path / "e.yaml", "e.pgm", occupied_thresh=0.6, free_thresh=0.4)
    assert read_map_yaml(edge).states.ravel().tolist() == [U, U]


def test_optional_fields_default_like_map_server(tmp_path):
    pgm(tmp_path / "m.pgm", [[0, 254, 205]])
    y = map_yaml(tmp_path / "m.yaml", "m.pgm", negate=None, occupied_thresh=None, free_thresh=None)
    meta = read_map_metadata(y)
    assert (meta.negate, meta.occupied_thresh, meta.free_thresh, meta.mode) == (False, 0.65, 0.196, "trinary")
    # 205 gives p = 50/255 = 0.19608 > 0.196: unknown, as map_saver intends
    assert read_map_yaml(y).states.ravel().tolist() == [X, F, U]


def test_trinary_averages_alpha_in(tmp_path):
    # grey+alpha: shade = (3 * grey + alpha) / 4 / 255
    # (254, 255) -> 0.997 -> p 0.003 free;  (254, 0) -> 762/1020 = 0.747 -> p 0.253 unknown
    # (0, 255)   -> 0.25  -> p 0.75 occupied; (0, 0) -> 0 -> p 1 occupied
    a = np.array([[[254, 255], [254, 0], [0, 255], [0, 0]]], np.uint8)
    Image.fromarray(a, "LA").save(tmp_path / "m.png")
    g = read_map_yaml(map_yaml(tmp_path / "m.yaml", "m.png", mode="trinary"))
    assert g.states.ravel().tolist() == [F, U, X, X]


def test_rgb_mean_of_channels(tmp_path):
    # red: shade 255/765 = 1/3 -> p 0.667 occupied; yellow: 2/3 -> p 0.333 unknown; near white free
    a = np.array([[[255, 0, 0], [255, 255, 0], [254, 254, 254]]], np.uint8)
    Image.fromarray(a, "RGB").save(tmp_path / "m.png")
    assert read_map_yaml(map_yaml(tmp_path / "m.yaml", "m.png")).states.ravel().tolist() == [X, U, F]
    # RGBA in trinary: (255, 255, 255, 0) -> shade 765/1020 = 0.75 -> p 0.25 unknown
    b = np.array([[[255, 255, 255, 0], [255, 255, 255, 255]]], np.uint8)
    Image.fromarray(b, "RGBA").save(tmp_path / "n.png")
    assert read_map_yaml(map_yaml(tmp_path / "n.yaml", "n.png")).states.ravel().tolist() == [U, F]


def test_scale_mode_values_alpha_and_thresholds(tmp_path):
    # grey+alpha, scale mode: alpha is not averaged in, any transparency -> unknown (-1)
    # 0 -> p 1 -> 100; 254 -> p 0.004 -> 0
    # 100 -> p 0.60784 -> rint((0.60784 - 0.196) / 0.454 * 100) = rint(90.71) = 91
    # 160 -> p 0.37255 -> rint(38.89) = 39
    # (254, 0) and (254, 128): not opaque -> -1
    a = np.array([[[0, 255], [254, 255], [100, 255], [160, 255], [254, 0], [254, 128]]], np.uint8)
    Image.fromarray(a, "LA").save(tmp_path / "m.png")
    y = map_yaml(tmp_path / "m.yaml", "m.png", mode="scale")
    msg = read_map_server_message(y)
    assert msg.data.tolist() == [100, 0, 91, 39, -1, -1]
    # states with the OccupancyGrid thresholds (>= 65 occupied, <= 25 free)
    assert read_map_yaml(y).states.ravel().tolist() == [X, F, X, U, U, U]
    assert read_map_yaml(y, occupied_threshold=95, free_threshold=40).states.ravel().tolist() == [X, F, U, F, U, U]


def test_scale_mode_without_alpha_is_opaque(tmp_path):
    # 205 (map_saver's unknown grey) -> p 0.19608 -> rint(0.017) = 0: free in scale mode
    pgm(tmp_path / "m.pgm", [[205, 0]])
    y = map_yaml(tmp_path / "m.yaml", "m.pgm", mode="Scale")  # mode is case-insensitive
    assert read_map_server_message(y).data.tolist() == [0, 100]


def test_raw_mode(tmp_path):
    # raw: value = round(255 * shade) = the grey level, kept if in 0..100, else -1
    pgm(tmp_path / "m.pgm", [[0, 37, 100, 101, 255]])
    y = map_yaml(tmp_path / "m.yaml", "m.pgm", mode="raw")
    assert read_map_server_message(y).data.tolist() == [0, 37, 100, -1, -1]
    assert read_map_yaml(y).states.ravel().tolist() == [F, U, X, U, U]
    assert read_map_yaml(y, free_threshold=40).states.ravel().tolist() == [F, F, X, U, U]
    # negate does not apply in raw mode (Nav2)
    y2 = map_yaml(tmp_path / "n.yaml", "m.pgm", mode="raw", negate=1)
    assert read_map_server_message(y2).data.tolist() == [0, 37, 100, -1, -1]


def test_message_layout_matches_occupancy_grid(tmp_path):
    # picture rows top->bottom [0, 254], [254, 205]: OccupancyGrid row 0 is the bottom row
    pgm(tmp_path / "m.pgm", [[0, 254], [254, 205]])
    msg = read_map_server_message(map_yaml(tmp_path / "m.yaml", "m.pgm"))
    assert (msg.info.width, msg.info.height, msg.info.resolution) == (2, 2, 0.5)
    assert (msg.info.origin.position.x, msg.info.origin.position.y) == (1.0, -2.0)
    assert msg.data.tolist() == [0, -1, 100, 0]


def test_sixteen_bit_pgm(tmp_path):
    # 16-bit: full scale 65535; 254 * 257 and 205 * 257 are the 8-bit levels scaled
    pgm(tmp_path / "m.pgm", [[0, 254 * 257, 205 * 257]], maxval=65535)
    assert read_map_yaml(map_yaml(tmp_path / "m.yaml", "m.pgm")).states.ravel().tolist() == [X, F, U]


def test_number_written_as_pyyaml_string(tmp_path):
    # PyYAML reads 5e-2 as a string; map_server (yaml-cpp) reads it as 0.05
    pgm(tmp_path / "m.pgm", [[0]])
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 5e-2\norigin: [0, 0, 0]\n")
    assert read_map_yaml(tmp_path / "m.yaml").resolution == 0.05


def test_tiny_yaw_accepted_real_yaw_rejected(tmp_path):
    pgm(tmp_path / "m.pgm", [[0]])
    assert read_map_yaml(map_yaml(tmp_path / "a.yaml", "m.pgm", origin=[0, 0, 1e-12])).origin == (0.0, 0.0)
    with pytest.raises(MapError, match=r"yaw is 0\.5 rad"):
        read_map_yaml(map_yaml(tmp_path / "b.yaml", "m.pgm", origin=[0, 0, 0.5]))


@pytest.mark.parametrize("fmt", ["pgm", "png"])
def test_write_then_read_round_trip(tmp_path, fmt):
    states = np.array([[X, F, U], [F, F, X]], np.uint8)  # nx = 2, ny = 3
    g = Grid2D(states, resolution=0.05, origin=(-12.35, 4.1))
    image = write_map_yaml(g, tmp_path / "saved.yaml", image_format=fmt)
    assert image == tmp_path / f"saved.{fmt}"
    # the picture: row 0 is iy = 2 (max y): [U, X]; row 2 is iy = 0: [X, F]
    pic = np.asarray(Image.open(image))
    assert pic.tolist() == [[205, 0], [254, 254], [0, 254]]
    if fmt == "pgm":
        assert image.read_bytes()[:2] == b"P5"
    doc = yaml.safe_load((tmp_path / "saved.yaml").read_text())
    assert doc == {
        "image": f"saved.{fmt}",
        "mode": "trinary",
        "resolution": 0.05,
        "origin": [-12.35, 4.1, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    back = read_map_yaml(tmp_path / "saved.yaml")
    assert np.array_equal(back.states, states) and back.origin == g.origin and back.resolution == 0.05


# --- bad input: one VlmnavError (MapError) whose message names the problem -------------


def _bad(tmp_path, text, image_rows=((0, 254),)):
    pgm(tmp_path / "m.pgm", [list(r) for r in image_rows])
    (tmp_path / "m.yaml").write_text(text)
    return tmp_path / "m.yaml"


BASE = "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n"


@pytest.mark.parametrize(
    "text, message",
    [
        ("resolution: 0.1\norigin: [0, 0, 0]\n", r"missing required field\(s\): image"),
        ("image: m.pgm\norigin: [0, 0, 0]\n", r"missing required field\(s\): resolution"),
        ("image: m.pgm\n", r"missing required field\(s\): resolution, origin"),
        ("image: m.pgm\nresolution: [0.1\n", "not valid YAML"),
        ("- image\n- m.pgm\n", "must be a mapping"),
        ("image: ''\nresolution: 0.1\norigin: [0, 0, 0]\n", "'image' must be a file name"),
        ("image: m.pgm\nresolution: abc\norigin: [0, 0, 0]\n", "'resolution' must be a number"),
        ("image: m.pgm\nresolution: true\norigin: [0, 0, 0]\n", "'resolution' must be a number"),
        ("image: m.pgm\nresolution: 0\norigin: [0, 0, 0]\n", "'resolution' must be a finite positive"),
        ("image: m.pgm\nresolution: 1e-6\norigin: [0, 0, 0]\n", "'resolution' 1e-06 m is finer than 0.001 m"),
        ("image: m.pgm\nresolution: -0.1\norigin: [0, 0, 0]\n", "'resolution' must be a finite positive"),
        ("image: m.pgm\nresolution: .nan\norigin: [0, 0, 0]\n", "'resolution' must be a finite positive"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0]\n", r"'origin' must be a list \[x, y, yaw\]"),
        ("image: m.pgm\nresolution: 0.1\norigin: 3\n", r"'origin' must be a list \[x, y, yaw\]"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, a, 0]\n", "'origin' must be a number"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, .inf, 0]\n", "'origin' must hold finite numbers"),
        (BASE + "negate: 2\n", "'negate' must be 0 or 1"),
        (BASE + "mode: fuzzy\n", "'mode' must be one of trinary, scale, raw"),
        (BASE + "free_thresh: 0.7\noccupied_thresh: 0.6\n", "0 <= free_thresh < occupied_thresh <= 1"),
        (BASE + "occupied_thresh: 1.5\n", "0 <= free_thresh < occupied_thresh <= 1"),
        (BASE + "free_thresh: x\n", "'free_thresh' must be a number"),
    ],
)
def test_bad_yaml(tmp_path, text, message):
    with pytest.raises(VlmnavError, match=message) as info:
        read_map_yaml(_bad(tmp_path, text))
    assert isinstance(info.value, MapError)
    assert "m.yaml" in str(info.value)


def test_missing_yaml_file(tmp_path):
    with pytest.raises(MapError, match="map YAML .*nope.yaml.* does not exist"):
        read_map_yaml(tmp_path / "nope.yaml")


def test_missing_image_file(tmp_path):
    (tmp_path / "m.yaml").write_text("image: gone.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match=r"map image .*gone\.pgm.*m\.yaml.* does not exist"):
        read_map_yaml(tmp_path / "m.yaml")
    (tmp_path / "m.yaml").write_text("image: .\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match=r"map image '.*' \(from .*m\.yaml'\) is a folder, not a file"):
        read_map_yaml(tmp_path / "m.yaml")


@pytest.mark.parametrize(
    "content",
    [
        b"P5\n4 4\n255\n\x00\x10",  # truncated pixel data
        b"P5\n4 4\n",  # header only
        b"P2\n2 2\n255\n0 16 3",  # plain PGM with too few values
        b"this is not an image",
        b"",
    ],
)
def test_corrupted_pgm(tmp_path, content):
    (tmp_path / "m.pgm").write_bytes(content)
    (tmp_path / "m.yaml").write_text(BASE)
    with pytest.raises(MapError, match=r"map image .*m\.pgm.* cannot be decoded"):
        read_map_yaml(tmp_path / "m.yaml")


def test_write_rejects_bad_format_and_non_grid(tmp_path):
    g = Grid2D(np.ones((2, 2), np.uint8), 0.1)
    with pytest.raises(MapError, match="image_format must be one of pgm, png"):
        write_map_yaml(g, tmp_path / "m.yaml", image_format="jpg")
    with pytest.raises(MapError, match="needs a Grid2D"):
        write_map_yaml(np.ones((2, 2)), tmp_path / "m.yaml")
    with pytest.raises(MapError, match="cannot write map"):
        write_map_yaml(g, tmp_path / "no" / "such" / "dir" / "m.yaml")


@pytest.mark.parametrize("name", ["my #map", "[x]", "@lab: 2", "'quoted'", "- dash"])
def test_map_files_with_yaml_characters_in_their_names_round_trip(tmp_path, name):
    g = Grid2D(np.array([[U, F], [X, F]], np.uint8), 0.1)
    path = tmp_path / f"{name}.yaml"
    write_map_yaml(g, path)
    assert np.array_equal(read_map_yaml(path).states, g.states)


def test_a_colour_key_transparency_is_unknown_like_an_alpha_channel(tmp_path):
    # black, grey 128 and white 254, the white made transparent by a PNG colour key (tRNS)
    # in a greyscale and an RGB picture, and by an alpha channel: all three read the same
    Image.fromarray(np.array([[0, 128, 254]], np.uint8)).save(tmp_path / "grey.png", transparency=254)
    rgb = np.array([[[0, 0, 0], [128] * 3, [254] * 3]], np.uint8)
    Image.fromarray(rgb).save(tmp_path / "rgb.png", transparency=(254, 254, 254))
    Image.fromarray(np.array([[[0, 255], [128, 255], [254, 0]]], np.uint8), "LA").save(tmp_path / "la.png")
    # scale: p = (255 - v) / 255, black 1.0 -> 100, grey 0.498 -> 1 + 99 (0.498 - 0.196) /
    # (0.65 - 0.196) = 67, and a pixel not fully opaque is unknown (-1); trinary averages the
    # alpha in: (3 * 254 + 0) / 4 / 255 = 0.747, p = 0.253, between the thresholds: unknown
    expected = {"scale": [100, 67, -1], "trinary": [100, -1, -1]}
    for mode, values in expected.items():
        for image in ("grey.png", "rgb.png", "la.png"):
            y = map_yaml(tmp_path / f"{mode}_{image}.yaml", image, mode=mode)
            assert read_map_server_message(y).data.tolist() == values, (mode, image)


def test_numbers_too_large_for_a_float_and_names_too_long_are_map_errors(tmp_path):
    huge = "9" * 400
    for field in (f"resolution: {huge}\norigin: [0, 0, 0]\n", f"resolution: 0.1\norigin: [{huge}, 0, 0]\n"):
        with pytest.raises(MapError, match="m.yaml"):
            read_map_yaml(_bad(tmp_path, "image: m.pgm\n" + field))
    with pytest.raises(MapError, match="cannot read map YAML"):
        read_map_yaml(tmp_path / ("x" * 300 + ".yaml"))
    (tmp_path / "m.yaml").write_text(f"image: {'y' * 300}.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match="map image .* cannot be opened: File name too long"):
        read_map_yaml(tmp_path / "m.yaml")


def test_a_sixteen_bit_grey_png_colour_key_is_transparent(tmp_path):
    # 16-bit grey: 0 (black), 65535 (white), and 40000 made transparent by a tRNS key
    Image.fromarray(np.array([[0, 65535, 40000]], np.uint16)).save(tmp_path / "g16.png", transparency=40000)
    assert Image.open(tmp_path / "g16.png").info.get("transparency") == 40000
    y = map_yaml(tmp_path / "g16.yaml", "g16.png", mode="scale")
    assert read_map_server_message(y).data.tolist() == [100, 0, -1]


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("channels", [1, 2, 4])
def test_a_large_image_is_converted_in_bands_of_rows_to_the_same_values(mode, channels, monkeypatch):
    from vlmnav.maps import mapserver

    pixels = np.random.default_rng(channels).integers(0, 256, (23, 7, channels))
    whole = mapserver.pixels_to_occupancy(pixels, mode=mode, negate=channels == 2)
    monkeypatch.setattr(mapserver, "_ROWS_AT_ONCE", 5)
    banded = mapserver.pixels_to_occupancy(pixels, mode=mode, negate=channels == 2)
    assert banded.dtype == whole.dtype == np.int8 and banded.shape == (23, 7)
    assert np.array_equal(banded, whole)
