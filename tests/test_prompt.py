"""The paper's developer prompt and the user message of one decision."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from vlmnav.candidates.view import build_planning_view
from vlmnav.errors import ConfigError, VlmnavError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.maps.voxels import read_voxel_npz
from vlmnav.render.colors import LEGEND
from vlmnav.render.image import render_window_png
from vlmnav.render.text import render_window_string
from vlmnav.scoring.prompt import DEVELOPER_PROMPT, build_prompt, developer_prompt
from vlmnav.scoring.schema import answer_schema
from vlmnav.settings import Settings

WILLOW_SCRIPT = """
import hashlib, json, sys
import numpy as np
from vlmnav.candidates.view import build_planning_view
from vlmnav.maps.grid import UNKNOWN
from vlmnav.maps.voxels import read_voxel_npz
from vlmnav.scoring.prompt import build_prompt
v = read_voxel_npz(sys.argv[1], add_floor=True)
s = v.states.copy()
xs = v.origin[0] + (np.arange(s.shape[0]) + 0.5) * v.resolution
ys = v.origin[1] + (np.arange(s.shape[1]) + 0.5) * v.resolution
s[(xs[:, None] - 30.0) ** 2 + (ys[None, :] - 10.0) ** 2 > 100.0] = UNKNOWN
view = build_planning_view(type(v)(s, v.resolution, v.origin), (30.0, 10.0), (36.0, 42.0))
out = {}
for fmt in ("image", "string"):
    p = build_prompt(view, fmt)
    out[fmt] = [p.content_hash, hashlib.sha256(p.user_text.encode()).hexdigest(), p.labels]
print(json.dumps(out))
"""


def observed_willow(willow_npz):
    voxels = read_voxel_npz(willow_npz, add_floor=True)
    s = voxels.states.copy()
    xs = voxels.origin[0] + (np.arange(s.shape[0]) + 0.5) * voxels.resolution
    ys = voxels.origin[1] + (np.arange(s.shape[1]) + 0.5) * voxels.resolution
    s[(xs[:, None] - 30.0) ** 2 + (ys[None, :] - 10.0) ** 2 > 100.0] = UNKNOWN
    return type(voxels)(s, voxels.resolution, voxels.origin)


@pytest.fixture(scope="module")
def willow_view(willow_npz):
    return build_planning_view(observed_willow(willow_npz), (30.0, 10.0), (36.0, 42.0))


def corridor(length_cells: int = 400) -> Grid2D:
    """A 3 m wide corridor along x, free for x < 10 m, unknown beyond, at 0.1 m."""
    s = np.full((length_cells, 40), UNKNOWN, np.uint8)
    s[:100, 5:35] = FREE
    s[:100, 4] = OCCUPIED
    s[:100, 35] = OCCUPIED
    return Grid2D(s, 0.1)


def test_same_view_same_prompt_across_processes(willow_view, willow_npz):
    here = {
        fmt: [build_prompt(willow_view, fmt).content_hash, build_prompt(willow_view, fmt).labels]
        for fmt in ("image", "string")
    }
    runs = []
    for seed in ("1", "2"):  # different hash seeds would reorder any set or str-keyed hashing
        env = {**os.environ, "PYTHONHASHSEED": seed}
        out = subprocess.run(
            [sys.executable, "-c", WILLOW_SCRIPT, str(willow_npz)],
            capture_output=True, text=True, check=True, env=env,
        )
        runs.append(json.loads(out.stdout))
    assert runs[0] == runs[1]
    for fmt in ("image", "string"):
        assert runs[0][fmt][0] == here[fmt][0]
        assert runs[0][fmt][2] == here[fmt][1]
    assert here["image"][0] != here["string"][0]


def test_user_message_carries_positions_and_candidates(willow_view):
    v = willow_view
    p = build_prompt(v, "image")
    assert p.labels == v.labels and len(p.labels) >= 3
    assert f"**Robot position**: ({v.robot_rc[0]}, {v.robot_rc[1]})" in p.user_text
    # the paper's route: the goal lies 32 m north, beyond the 24 m window, and the line to it
    # meets a wall first, so the target is K
    assert v.target.label == "K"
    assert (
        f"**Goal projection onto wall position** (K, where the straight line from the robot to "
        f"the goal first meets a wall): ({v.target.map_rc[0]}, {v.target.map_rc[1]})" in p.user_text
    )
    # the candidates dictionary, in the view's order, with each candidate's map (row, col)
    line = next(ln for ln in p.user_text.splitlines() if ln.startswith("- **Candidate moves**"))
    pairs = re.findall(r'"(\w+)": \((\d+), (\d+)\)', line)
    assert [lab for lab, _, _ in pairs] == v.labels
    for (lab, r, c), cand in zip(pairs, v.candidates, strict=True):
        assert (int(r), int(c)) == cand.map_rc, lab
    # every label is required by the schema built for this prompt
    required = answer_schema(p.labels)["required"]
    assert required == ["analysis", *v.labels]


def test_image_and_string_formats(willow_view):
    image = build_prompt(willow_view, "image", image_px=600)
    assert image.map_format == "image" and image.map_string is None
    assert image.image_png == render_window_png(willow_view, 600)
    assert "attached image" in image.user_text
    text = build_prompt(willow_view, "string")
    assert text.map_format == "string" and text.image_png is None
    assert text.map_string == render_window_string(willow_view)
    assert f"```\n{text.map_string}\n```" in text.user_text
    # the record for transcripts is plain JSON and names the image by its hash
    record = json.loads(json.dumps(image.to_dict()))
    assert record["image_sha256"] == image.image_sha256 and len(record["content_hash"]) == 64
    assert json.loads(json.dumps(text.to_dict()))["image_sha256"] is None


def test_goal_and_projection_targets():
    settings = Settings()
    # goal 10 m east of the robot, inside the 24 m window: G
    view_g = build_planning_view(corridor(), (2.0, 2.0), (12.0, 2.0), settings)
    assert view_g.target.label == "G"
    p = build_prompt(view_g, "string")
    assert f"**Goal position** (G): ({view_g.goal_rc[0]}, {view_g.goal_rc[1]})" in p.user_text
    # goal 33 m east: the segment leaves the window (x up to 2 + 12 m) through unknown space: P
    view_p = build_planning_view(corridor(), (2.0, 2.0), (35.0, 2.0), settings)
    assert view_p.target.label == "P"
    p = build_prompt(view_p, "string")
    rc = view_p.target.map_rc
    assert rc[1] == 59  # on the window's east border
    assert f"leaves the map): ({rc[0]}, {rc[1]})" in p.user_text
    assert "P" in p.map_string


def test_developer_prompt_has_the_papers_instructions():
    text = DEVELOPER_PROMPT
    assert text == developer_prompt("image")
    for heading in ("# Identity", "# Task", "# Workflow", "## High-Level Problem-Solving Strategy",
                    "## 1. Candidate Move Evaluation", "## 2. Candidate Move Comparison",
                    "## 3. Belief Assignment", "# Provided Context"):
        assert f"\n{heading}\n" in f"\n{text}", heading
    for phrase in (
        "You are an expert in robotic navigation.",
        "using as few steps as possible",
        "**Assign a belief value** (between 0 and 1) to each candidate move",
        "**strictly better**—meaning, more likely to reach the goal in fewer steps",
        "**Briefly justify**",
        "without leading to a dead end (which would require backtracking)",
        "gets trapped in a room",
        "If two candidates seem equally promising, prefer the one closer to the robot.",
        "ensuring that the values **sum to exactly 1**",
        "**Explicit Wall Tracing:**",
        "**Path Feasibility Check:**",
        "**Enclosure Check:**",
        "surrounded on 3 or more sides by walls or boundaries",
        "**Corridor/Room/Door Classification:**",
        "**Progress Toward Goal:**",
        "**Uncertainty/Risk Reporting:**",
        "**Explicitly compare** the most promising candidates",
        "prefer the one closer to the robot's current position",
        "All belief values **must sum to exactly 1**.",
        "A **partially revealed grid map** (see legend below).",
        "**Candidate moves**: Dictionary of candidate next-step coordinates.",
        "**Tip:**",
        "say so explicitly and adjust your confidence accordingly",
    ):
        assert phrase in text, phrase


def test_legend_follows_the_map_format(willow_view):
    image = developer_prompt("image")
    string = developer_prompt("string")
    for e in LEGEND:
        assert f"{e.meaning}" in image and f"{e.meaning}" in string
        assert f'- **"{e.char}"**: {e.meaning}' in string
        assert e.colour_name in image
    assert '- **Black**: Wall (obstacle)' in image and '- **Red / "R"**: Robot' in image
    assert "blue lines" in image and "blue" not in string
    # the characters the string prompt explains are the ones the string map uses
    map_chars = set(render_window_string(willow_view).split("\n", 2)[2].replace(" ", "")) - set(
        "0123456789\n"
    )
    explained = {e.char for e in LEGEND}
    assert map_chars <= explained and {"#", ".", "?", "R", "C"} <= map_chars


def test_bad_requests_are_errors(willow_view):
    with pytest.raises(ConfigError, match="map format"):
        build_prompt(willow_view, "ascii")
    # a robot in a sealed, fully known room has no frontier and no reachable target: no candidate
    s = np.full((60, 60), OCCUPIED, np.uint8)
    s[20:40, 20:40] = FREE
    view = build_planning_view(Grid2D(s, 0.1), (3.0, 3.0), (5.5, 5.5))
    assert view.candidates == ()
    with pytest.raises(VlmnavError, match="no candidates"):
        build_prompt(view)


def test_straight_on_away_from_the_target_is_said_in_words():
    # a free strip seen up to x = 10 m, the goal at x = 12 m in unknown space: P, straight
    # on, is at the strip's east end, and the goal's G marker five blocks beyond it
    s = np.full((400, 40), UNKNOWN, np.uint8)
    s[:100, 5:35] = FREE
    s[:100, 4] = s[:100, 35] = OCCUPIED
    view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
    (p,) = [c for c in view.candidates if c.kind == "projection"]
    assert view.target.label == "G" and p.label == "P" and p.map_rc != view.target.map_rc
    text = build_prompt(view, "string").user_text
    assert f"- **P** as a move is straight on: ({p.map_rc[0]}, {p.map_rc[1]}) is where the way" in text
    assert text.count("as a move is straight on") == 1
    # the goal in reach: G is the target itself, no note
    near = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (8.0, 2.0))
    assert "straight on" not in build_prompt(near, "string").user_text
