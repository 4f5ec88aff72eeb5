"""Rendering of the VLM window: image pixels, string characters, decision figure.

The small map is built so that every position can be worked out by hand. Grid of
30 x 30 cells of 0.2 m ([ix, iy]); the window has 30 cells of 0.2 m (k = 1) and is
centred on the robot's cell (8, 10), so its lower-left cell is (8 - 15, 10 - 15) =
(-7, -5) and a cell (ix, iy) lands at row 29 - (iy + 5), column ix + 7.

- free room ix 3..20, iy 3..25 -> columns 10..27, rows 1..21 (iy 24 -> row 0 at the top);
- west wall ix = 2 -> column 9; south wall iy = 2 -> row 22;
- unknown east of ix = 20 (columns 28, 29) and west of the wall (columns 0..8);
- robot (1.7, 2.1) m = cell (8, 10) -> (14, 15); goal (2.5, 4.5) m = cell (12, 22) -> (2, 19);
- the room's east edge ix = 20 is a frontier: its candidate sits in column 27.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from vlmnav.candidates.view import build_planning_view
from vlmnav.errors import ConfigError, VlmnavError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.maps.voxels import read_voxel_npz
from vlmnav.render.colors import CHARS, COLORS, LEGEND, map_markers, text_rgb_on
from vlmnav.render.figure import decision_figure
from vlmnav.render.image import map_layout, place_labels, render_window, render_window_png
from vlmnav.render.text import render_window_string, window_chars
from vlmnav.scoring.base import CandidateScore
from vlmnav.settings import Settings

STATE_KEY = {UNKNOWN: "unknown", FREE: "free", OCCUPIED: "occupied"}


def small_room() -> Grid2D:
    s = np.full((30, 30), UNKNOWN, np.uint8)
    s[3:21, 3:26] = FREE
    s[2, 2:27] = OCCUPIED  # west wall
    s[2:21, 2] = OCCUPIED  # south wall
    s[2:21, 26] = OCCUPIED  # north wall, outside the window (iy 26 > 24)
    return Grid2D(s, 0.2)


@pytest.fixture(scope="module")
def room_view():
    settings = Settings().updated(
        window={"size_cells": 30, "size_m": 6.0}, candidates={"dedup_distance_m": 0.0}
    )
    return build_planning_view(small_room(), (1.7, 2.1), (2.5, 4.5), settings)


@pytest.fixture(scope="module")
def willow_view(willow_npz):
    """The paper's route, (30, 10) -> (36, 42), with only a 10 m disc around the robot observed."""
    voxels = read_voxel_npz(willow_npz, add_floor=True)
    states = voxels.states.copy()
    nx, ny, _ = states.shape
    xs = voxels.origin[0] + (np.arange(nx) + 0.5) * voxels.resolution
    ys = voxels.origin[1] + (np.arange(ny) + 0.5) * voxels.resolution
    states[(xs[:, None] - 30.0) ** 2 + (ys[None, :] - 10.0) ** 2 > 10.0**2] = UNKNOWN
    observed = type(voxels)(states, voxels.resolution, voxels.origin)
    return build_planning_view(observed, (30.0, 10.0), (36.0, 42.0))


def pixel(img: Image.Image, layout, rc) -> tuple[int, int, int]:
    return img.getpixel(layout.cell_center(rc))


def test_hand_worked_positions(room_view):
    v = room_view
    assert v.window.k == 1 and v.window.cell0 == (-7, -5)
    assert v.robot_rc == (14, 15)
    assert v.goal_rc == (2, 19) and v.target.label == "G" and v.target.map_rc == (2, 19)
    frontier = [c for c in v.candidates if c.kind == "frontier"]
    assert len(frontier) == 1 and frontier[0].map_rc[1] == 27


def test_layout_constants():
    # 768 px, 60 cells: margin 768 / 32 = 24 px each side, (768 - 48) // 60 = 12 px per cell
    lay = map_layout(60, 768)
    assert (lay.cell_px, lay.x0, lay.y0, lay.tick_step) == (12, 24, 24, 5)
    assert lay.cell_box((59, 59)) == (24 + 59 * 12, 24 + 59 * 12, 24 + 60 * 12, 24 + 60 * 12)
    # the map is centred when cells do not divide the space evenly: (768 - 48) // 70 = 10,
    # 720 - 700 = 20 px left over, 10 on each side
    lay70 = map_layout(70, 768)
    assert (lay70.cell_px, lay70.x0) == (10, 34)


def test_marker_and_state_pixels(room_view):
    img = render_window(room_view, px=768)
    assert img.size == (768, 768) and img.mode == "RGB"
    lay = map_layout(30, 768)
    assert lay.cell_px == 24
    # markers, worked out by hand above
    assert pixel(img, lay, (14, 15)) == COLORS["robot"]
    assert pixel(img, lay, (2, 19)) == COLORS["goal"]
    c1 = room_view.candidate("C1")
    assert pixel(img, lay, c1.map_rc) == COLORS["candidate"]
    # map cells, hand-picked away from every label: wall, free, unknown inside and outside the map
    assert pixel(img, lay, (10, 9)) == COLORS["occupied"]  # west wall ix = 2
    assert pixel(img, lay, (22, 15)) == COLORS["occupied"]  # south wall iy = 2
    assert pixel(img, lay, (18, 20)) == COLORS["free"]
    assert pixel(img, lay, (18, 29)) == COLORS["unknown"]  # ix = 22, unknown in the map
    assert pixel(img, lay, (10, 3)) == COLORS["unknown"]  # ix = -4, outside the map
    assert pixel(img, lay, (26, 15)) == COLORS["unknown"]  # iy = -2, outside the map


def test_every_uncovered_cell_has_its_state_colour(room_view):
    """Away from markers and labels, each cell's centre shows the grid's state, looked up
    in the full-resolution grid through the hand-derived row/column formula."""
    grid = small_room()
    img = np.asarray(render_window(room_view, px=768))
    lay = map_layout(30, 768)
    covered = {m.rc for m in map_markers(room_view)}
    boxes = [lb.box for lb in place_labels(room_view, lay)]
    checked = 0
    for row in range(30):
        for col in range(30):
            x, y = lay.cell_center((row, col))
            if (row, col) in covered or any(b[0] <= x < b[2] and b[1] <= y < b[3] for b in boxes):
                continue
            ix, iy = col - 7, 29 - row - 5
            state = grid.states[ix, iy] if 0 <= ix < 30 and 0 <= iy < 30 else UNKNOWN
            assert tuple(img[y, x]) == COLORS[STATE_KEY[state]], (row, col)
            checked += 1
    assert checked > 850  # 900 cells, a handful under markers and labels


def test_labels_are_drawn_legibly(room_view):
    img = np.asarray(render_window(room_view, px=768))
    lay = map_layout(30, 768)
    boxes = place_labels(room_view, lay)
    # G's candidate sits on the target cell: one G label, not two
    assert sorted(lb.label for lb in boxes) == ["C1", "G", "R"]
    for lb in boxes:
        x0, y0, x1, y1 = lb.box
        inside = img[y0 + 1 : y1 - 1, x0 + 1 : x1 - 1].reshape(-1, 3)
        colours = {tuple(p) for p in inside}
        # the box is filled with the marker's colour and holds text in the contrasting colour
        assert COLORS[lb.key] in colours
        text = np.all(inside == text_rgb_on(COLORS[lb.key]), axis=1).sum()
        assert text >= 20, lb
        assert y1 - y0 >= 14  # at least 10 px letters plus padding


def test_ticks_label_rows_and_columns(room_view):
    img = np.asarray(render_window(room_view, px=768)).astype(int)
    lay = map_layout(30, 768)
    x0, y0, x1, y1 = lay.map_box
    dark = img.sum(axis=2) < 200
    for k in range(0, 30, lay.tick_step):
        cx, cy = lay.cell_center((k, k))
        half = lay.cell_px // 2
        assert dark[: y0 - 1, cx - half : cx + half].any(), f"no column number above column {k}"
        assert dark[y1 + 1 :, cx - half : cx + half].any(), f"no column number below column {k}"
        assert dark[cy - half : cy + half, : x0 - 1].any(), f"no row number left of row {k}"
        assert dark[cy - half : cy + half, x1 + 1 :].any(), f"no row number right of row {k}"
    # between two ticks the margin stays blank
    cx, _ = lay.cell_center((0, 2))
    assert not dark[: y0 - 1, cx - 2 : cx + 3].any()


def test_willow_view_pixels_and_labels(willow_view, tmp_path):
    v = willow_view
    img = render_window(v)
    assert img.size == (768, 768)  # settings.render.image_px
    lay = map_layout(60, 768)
    assert lay.cell_px == 12
    assert len(v.candidates) >= 3
    assert pixel(img, lay, v.robot_rc) == COLORS["robot"]
    target_key = {"G": "goal", "P": "projection", "K": "projection_wall"}[v.target.label]
    assert pixel(img, lay, v.target.map_rc) == COLORS[target_key]
    others = {v.robot_rc, v.target.map_rc}
    for c in v.candidates:
        if c.map_rc in others:
            continue
        key = "candidate" if c.kind == "frontier" else target_key
        assert pixel(img, lay, c.map_rc) == COLORS[key], c.label
    # every cell state occurs and shows its colour where nothing is drawn over it
    covered = {m.rc for m in map_markers(v)}
    boxes = [lb.box for lb in place_labels(v, lay)]
    states = v.window.image()
    for state in (UNKNOWN, FREE, OCCUPIED):
        rows, cols = np.nonzero(states == state)
        shown = 0
        for rc in zip(rows.tolist(), cols.tolist(), strict=True):
            x, y = lay.cell_center(rc)
            if rc in covered or any(b[0] <= x < b[2] and b[1] <= y < b[3] for b in boxes):
                continue
            assert pixel(img, lay, rc) == COLORS[STATE_KEY[state]], rc
            shown += 1
        assert shown > 50
    # labels neither overlap each other nor hide a marker, and stay inside the map
    mx0, my0, mx1, my1 = lay.map_box
    marker_boxes = {m.rc: lay.cell_box(m.rc) for m in map_markers(v)}
    for i, a in enumerate(boxes):
        assert mx0 <= a[0] and a[2] <= mx1 and my0 <= a[1] and a[3] <= my1
        for b in boxes[i + 1 :]:
            assert min(a[2], b[2]) <= max(a[0], b[0]) or min(a[3], b[3]) <= max(a[1], b[1])
        for mb in marker_boxes.values():
            assert min(a[2], mb[2]) <= max(a[0], mb[0]) or min(a[3], mb[3]) <= max(a[1], mb[1])
    img.save(tmp_path / "willow.png")


def test_png_is_deterministic_across_processes(willow_view, willow_npz):
    here = hashlib.sha256(render_window_png(willow_view)).hexdigest()
    assert hashlib.sha256(render_window_png(willow_view)).hexdigest() == here
    script = f"""
import hashlib, numpy as np
from vlmnav.candidates.view import build_planning_view
from vlmnav.maps.grid import UNKNOWN
from vlmnav.maps.voxels import read_voxel_npz
from vlmnav.render.image import render_window_png
v = read_voxel_npz({str(willow_npz)!r}, add_floor=True)
s = v.states.copy()
xs = v.origin[0] + (np.arange(s.shape[0]) + 0.5) * v.resolution
ys = v.origin[1] + (np.arange(s.shape[1]) + 0.5) * v.resolution
s[(xs[:, None] - 30.0) ** 2 + (ys[None, :] - 10.0) ** 2 > 100.0] = UNKNOWN
view = build_planning_view(type(v)(s, v.resolution, v.origin), (30.0, 10.0), (36.0, 42.0))
print(hashlib.sha256(render_window_png(view)).hexdigest())
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == here
    # and the bytes are a PNG of the rendered picture
    png = render_window_png(willow_view, px=600)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_image_too_small_is_an_error(room_view):
    with pytest.raises(ConfigError, match="too small"):
        render_window(room_view, px=40)


def test_string_characters_match_the_legend(room_view):
    text = render_window_string(room_view)
    lines = text.split("\n")
    # two header lines (tens, ones) then 30 map rows
    assert len(lines) == 32
    assert lines[0].split() == [str(c // 10) for c in range(30)]
    assert lines[1].split() == [str(c % 10) for c in range(30)]
    rows = [line.split() for line in lines[2:]]
    for r, fields in enumerate(rows):
        assert fields[0] == fields[-1] == str(r) and len(fields) == 32
    cells = [fields[1:-1] for fields in rows]
    assert cells[14][15] == CHARS["robot"] == "R"
    assert cells[2][19] == CHARS["goal"] == "G"
    c1 = room_view.candidate("C1")
    assert cells[c1.map_rc[0]][c1.map_rc[1]] == CHARS["candidate"] == "C"
    assert cells[10][9] == cells[22][15] == CHARS["occupied"] == "#"
    assert cells[18][20] == CHARS["free"] == "."
    assert cells[18][29] == cells[10][3] == CHARS["unknown"] == "?"
    # everywhere else the character is the state's, like the image's colours
    grid = small_room()
    markers = {m.rc for m in map_markers(room_view)}
    for row in range(30):
        for col in range(30):
            if (row, col) in markers:
                continue
            ix, iy = col - 7, 29 - row - 5
            state = grid.states[ix, iy] if 0 <= ix < 30 and 0 <= iy < 30 else UNKNOWN
            assert cells[row][col] == CHARS[STATE_KEY[state]]
    assert (window_chars(room_view) == np.array(cells)).all()


def test_string_map_of_willow_matches_the_image(willow_view):
    """Both renderers show the same thing at every cell: the colour of the image cell's
    centre belongs to the legend entry whose character the string shows (where no label
    box covers the cell)."""
    chars = window_chars(willow_view)
    img = render_window(willow_view)
    lay = map_layout(60, 768)
    boxes = [lb.box for lb in place_labels(willow_view, lay)]
    colour_of_char = {}
    for e in LEGEND:
        colour_of_char.setdefault(e.char, e.rgb)
    for row in range(60):
        for col in range(60):
            x, y = lay.cell_center((row, col))
            if any(b[0] <= x < b[2] and b[1] <= y < b[3] for b in boxes):
                continue
            assert img.getpixel((x, y)) == colour_of_char[chars[row, col]], (row, col)
    text = render_window_string(willow_view)
    assert text.count("R") == 1
    assert text.count("C") == sum(c.kind == "frontier" for c in willow_view.candidates)


def test_decision_figure(willow_view, tmp_path):
    v = willow_view
    labels = v.labels
    beliefs = np.linspace(1.0, 2.0, len(labels))
    beliefs /= beliefs.sum()
    scores = [CandidateScore(lab, belief=float(b), mad=0.05) for lab, b in zip(labels, beliefs, strict=True)]
    path = tmp_path / "decision.png"
    fig = decision_figure(v, list(reversed(scores)), path=path)
    assert [ax.get_title() for ax in fig.axes] == ["map", "belief", "MAD"]
    # squares follow the view's order; the highest belief (the last label) is framed red
    texts = [t.get_text().split("\n")[0] for t in fig.axes[1].texts]
    assert texts == labels
    frames = [p.get_edgecolor()[:3] for p in fig.axes[1].patches]
    assert frames[-1] == (1.0, 0.0, 0.0) and all(f == (0.0, 0.0, 0.0) for f in frames[:-1])
    assert fig.texts[0].get_text() == f"decision: {labels[-1]}"
    with Image.open(path) as saved:
        assert saved.format == "PNG" and saved.size == (1000, 750)


def test_decision_figure_tie_goes_to_the_nearer_candidate(room_view):
    # C1 and G tie; the nearer one (geodesic from the robot) is chosen, as the prompt asks
    near = min(room_view.candidates, key=lambda c: c.geodesic_m).label
    scores = [CandidateScore(lab, belief=0.5) for lab in room_view.labels]
    fig = decision_figure(room_view, scores)
    assert fig.texts[0].get_text() == f"decision: {near}"


def test_decision_figure_rejects_unknown_labels(room_view):
    with pytest.raises(VlmnavError, match="not a candidate"):
        decision_figure(room_view, [CandidateScore("C9", belief=1.0)])


def test_straight_on_next_to_an_unreachable_goal_keeps_its_label():
    # a walled corridor seen up to x = 5 m, unknown beyond; the goal 0.6 m past its end is
    # in the window but not reachable: G is drawn, and straight on (P) one block from it
    # is a move of its own, labelled on the map and explained in the prompt
    from vlmnav.scoring.prompt import build_prompt

    s = np.full((120, 40), UNKNOWN, np.uint8)
    s[0:50, 5:35] = FREE
    s[0:50, 4] = s[0:50, 35] = OCCUPIED
    s[0, 4:36] = OCCUPIED
    view = build_planning_view(Grid2D(s, 0.1), (1.0, 2.0), (5.55, 2.05))
    assert view.target.label == "G" and not view.goal_reachable
    p = next(c for c in view.candidates if c.label == "P")
    assert max(abs(a - b) for a, b in zip(p.map_rc, view.target.map_rc, strict=True)) <= 1
    drawn = [lb.label for lb in place_labels(view, map_layout(view.window.size_cells, 768))]
    assert "P" in drawn and "G" in drawn
    assert "**P** as a move is straight on" in build_prompt(view, "image").user_text
