"""The paper's prompt (supplementary material, "Prompt") and the per-decision user message.

The developer prompt is the paper's, in markdown as the authors sent it, with
its legend written from :mod:`vlmnav.render.colors` for the map format in use
(colours for the image, characters for the string) and one added line for what
the paper leaves implicit: how ``(row, col)`` is counted on the map. The user
message carries the map, the robot's ``(row, col)``, the goal's or its
projection's ``(row, col)`` (saying which), and the candidates as a dictionary
``label -> (row, col)`` in the view's order.

Everything is built from the view alone and never iterates a set, so the same
view gives the same prompt byte for byte, in any process.

>>> import numpy as np
>>> from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D
>>> from vlmnav.candidates.view import build_planning_view
>>> s = np.full((200, 40), UNKNOWN, np.uint8); s[:100, 5:35] = FREE
>>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))

The 60 x 60 window of 0.4 m cells starts at cell -100 in x and y, so the robot
(cell (20, 20)) is block (30, 30), row 59 - 30 = 29; the goal 10 m east is 25
blocks further, still inside the window.

>>> p = build_prompt(view, "string")
>>> p.labels, p.image_png is None, p.map_string in p.user_text
(['C1', 'C2', 'P'], True, True)

C1 and C2 are frontiers along the free strip's long sides; P is straight on, at its
east end (cell (99, 20), block (49, 30)), where the way to the goal enters unknown space.

>>> print(p.user_text.split("\\n\\n")[-2])
- **Robot position**: (29, 30)
- **Goal position** (G): (29, 55)
- **Candidate moves**: {"C1": (26, 40), "C2": (33, 29), "P": (29, 49)}
- **P** as a move is straight on: (29, 49) is where the way toward the goal enters unknown space; choosing it heads for the goal
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Literal

from vlmnav.candidates.view import PlanningView
from vlmnav.errors import ConfigError, VlmnavError
from vlmnav.render.colors import beside_target, entry
from vlmnav.render.image import render_window_png
from vlmnav.render.text import render_window_string

MapFormat = Literal["image", "string"]

_PROMPT_HEAD = """\
# Identity

You are an expert in robotic navigation. Your job is to guide a mobile robot through an unfamiliar indoor environment, helping it reach a specified goal location using as few steps as possible.

# Task

For every step, given the context, you must:
- **Assign a belief value** (between 0 and 1) to each candidate move. This value reflects your confidence that this move is **strictly better**—meaning, more likely to reach the goal in fewer steps—compared to the other options.
- **Briefly justify** your belief value for each move.

# Workflow

## High-Level Problem-Solving Strategy

1. **Carefully evaluate each candidate move:**
   - Does it bring the robot closer to the goal without leading to a dead end (which would require backtracking)?
   - Is there any risk that this move leads to a dead end or gets trapped in a room?
   - Are there any visible or likely obstacles blocking progress in the direction of the goal?
2. **Compare all candidate moves:**
   - Explicitly compare the most promising candidates, focusing on enclosure risk, progress toward the goal, and likelihood of being blocked by walls or room boundaries.
   - If two candidates seem equally promising, prefer the one closer to the robot.
3. **Assign a belief value** to each candidate move, ensuring that the values **sum to exactly 1**.

---

## 1. Candidate Move Evaluation

For each candidate move, do the following:

- **Explicit Wall Tracing:**
  - Describe all the visible walls adjacent to each candidate and their immediate surroundings.
- **Path Feasibility Check:**
  - Is there a continuous open path from the candidate to the goal, or are there known walls that likely block it?
- **Enclosure Check:**
  - Does the candidate appear to be in an enclosed area or room (i.e., surrounded on 3 or more sides by walls or boundaries)?
- **Corridor/Room/Door Classification:**
  - For each candidate, classify whether it is in a likely corridor, open space, or a room, and briefly explain your reasoning.
- **Progress Toward Goal:**
  - Does this move reduce the distance to the goal or its projection?
- **Uncertainty/Risk Reporting:**
  - Explicitly note if there is ambiguity in the environment or if the candidate may risk getting trapped.

---

## 2. Candidate Move Comparison

- **Explicitly compare** the most promising candidates in terms of enclosure risk, progress toward the goal, and likelihood of being blocked.
- If several candidates are similarly promising, prefer the one closer to the robot's current position.

---

## 3. Belief Assignment

- For each candidate, **assign a belief value** (between 0 and 1) reflecting your confidence, grounded in your reasoning above.
- All belief values **must sum to exactly 1**.

# Provided Context

You will be provided, at each step:

- A **partially revealed grid map** (see legend below).
- **Robot position**: (row, col)
- **Goal (or goal projection) position**: (row, col)
- **Candidate moves**: Dictionary of candidate next-step coordinates.

Positions are (row, col) on the map: row 0 is the top row, column 0 the left column, as numbered along the map's edges.

"""

_PROMPT_TAIL = """
**Tip:**
If any aspect of the candidate's local geometry is ambiguous, or if there is uncertainty about potential passages, say so explicitly and adjust your confidence accordingly.
"""

# Legend lines in the paper's order: the map's three cell states, then the markers.
_LEGEND_KEYS = ("unknown", "free", "occupied", "goal", "robot", "candidate", "projection",
                "projection_wall")


def _check_format(map_format: str) -> None:
    if map_format not in ("image", "string"):
        raise ConfigError(f"map format must be 'image' or 'string', got {map_format!r}")


def _legend(map_format: MapFormat) -> str:
    lines = ["**Grid map legend**:"]
    for key in _LEGEND_KEYS:
        e = entry(key)
        if map_format == "image":
            # the paper writes colour and letter, e.g. 'Green / "G"'; cell states have no letter
            name = e.colour_name if key in ("unknown", "free", "occupied") else f'{e.colour_name} / "{e.char}"'
        else:
            name = f'"{e.char}"'
        lines.append(f"- **{name}**: {e.meaning}")
    if map_format == "image":
        lines.append(
            "- **Thin blue lines**: coordinate grid (not walls), along the top edge of every "
            "numbered row and the left edge of every numbered column"
        )
        lines.append(
            "- A marker fills its cell; its label (R, G, P, K or the candidate's name) "
            "is written in a box of the same colour next to it."
        )
    else:
        lines.append(
            '- Every frontier candidate is shown as "C"; the candidates dictionary gives '
            "its name and position."
        )
        lines.append(
            "- Column numbers are written vertically above the map (one line per digit); "
            "row numbers stand at both ends of each row."
        )
    return "\n".join(lines) + "\n"


def developer_prompt(map_format: MapFormat = "image") -> str:
    """The paper's developer prompt as markdown, with the legend of ``map_format``.

    >>> text = developer_prompt("string")
    >>> '- **"#"**: Wall (obstacle)' in text, "**sum to exactly 1**" in text
    (True, True)
    """
    _check_format(map_format)
    return _PROMPT_HEAD + _legend(map_format) + _PROMPT_TAIL


#: The developer prompt for the image map, the paper's setting.
DEVELOPER_PROMPT = developer_prompt("image")

_TARGET_TEXT = {
    "G": "**Goal position** (G)",
    "P": "**Goal projection position** (P, where the straight line from the robot to the goal "
    "leaves the map)",
    "K": "**Goal projection onto wall position** (K, where the straight line from the robot "
    "to the goal first meets a wall)",
}


@dataclass(frozen=True)
class Prompt:
    """One decision's prompt: what is sent to the model, and nothing else.

    ``user_text`` is the whole user message text; with the string format it
    contains ``map_string``, with the image format ``image_png`` goes with it as a
    separate image part. ``labels`` are the candidate labels, in the view's order.
    """

    developer: str
    user_text: str
    image_png: bytes | None
    map_string: str | None
    labels: list[str]
    map_format: MapFormat = "image"

    @property
    def content_hash(self) -> str:
        """SHA-256 (hex) over the developer prompt, the user text and the map.

        Every part is length-prefixed, so no two different prompts share a hash by
        moving bytes from one part to the next.
        """
        h = hashlib.sha256()
        parts = [
            self.developer.encode(),
            self.user_text.encode(),
            self.image_png if self.image_png is not None else b"",
            (self.map_string or "").encode(),
        ]
        for part in parts:
            h.update(len(part).to_bytes(8, "big"))
            h.update(part)
        return h.hexdigest()

    @property
    def image_sha256(self) -> str | None:
        """SHA-256 (hex) of the PNG, or ``None`` without an image."""
        return hashlib.sha256(self.image_png).hexdigest() if self.image_png is not None else None

    def to_dict(self) -> dict:
        """JSON-ready record for transcripts: the texts and hashes, not the image bytes."""
        return {
            "map_format": self.map_format,
            "developer": self.developer,
            "user_text": self.user_text,
            "map_string": self.map_string,
            "labels": list(self.labels),
            "image_sha256": self.image_sha256,
            "content_hash": self.content_hash,
        }


def _rc(rc) -> str:
    return f"({int(rc[0])}, {int(rc[1])})"


def user_message(view: PlanningView, map_format: MapFormat, map_string: str | None = None) -> str:
    """The user message text: map introduction, positions and the candidates dictionary."""
    _check_format(map_format)
    w = view.window
    cell_m = w.grid.resolution
    intro = (
        f"The attached image is the current map: {w.size_cells} x {w.size_cells} cells of "
        f"{cell_m:g} m, about {w.size_m:g} x {w.size_m:g} m."
        if map_format == "image"
        else f"The current map, {w.size_cells} x {w.size_cells} cells of {cell_m:g} m, "
        f"about {w.size_m:g} x {w.size_m:g} m:\n\n```\n{map_string}\n```"
    )
    candidates = ", ".join(f'"{c.label}": {_rc(c.map_rc)}' for c in view.candidates)
    lines = [
        f"- **Robot position**: {_rc(view.robot_rc)}",
        f"- {_TARGET_TEXT[view.target.label]}: {_rc(view.target.map_rc)}",
        f"- **Candidate moves**: {{{candidates}}}",
    ]
    # A goal-like candidate away from the target is straight on; said in words, for the
    # map then shows its letter twice (the candidate and the target)
    for c in view.candidates:
        if c.kind == "projection" and not beside_target(view, c):
            toward = "goal" if view.target.label == "G" else "goal projection"
            lines.append(
                f"- **{c.label}** as a move is straight on: {_rc(c.map_rc)} is where the way toward "
                f"the {toward} enters unknown space; choosing it heads for the {toward}"
            )
    ask = (
        "Assign a belief value to each candidate move ("
        + ", ".join(view.labels)
        + "); the values must sum to exactly 1. Answer in the requested JSON format: "
        "your analysis first, then each candidate's justification and belief."
    )
    return intro + "\n\n" + "\n".join(lines) + "\n\n" + ask


def build_prompt(view: PlanningView, map_format: MapFormat = "image",
                 image_px: int | None = None) -> Prompt:
    """The prompt of one decision, with the map as an image (PNG) or as a string.

    ``image_px`` is the image side (default ``view.settings.render.image_px``).
    Raises :class:`~vlmnav.errors.VlmnavError` when the view has no candidate:
    there is nothing to ask.
    """
    _check_format(map_format)
    if not view.candidates:
        raise VlmnavError("the planning view has no candidates: there is nothing to ask the VLM")
    image_png = render_window_png(view, image_px) if map_format == "image" else None
    map_string = render_window_string(view) if map_format == "string" else None
    return Prompt(
        developer=developer_prompt(map_format),
        user_text=user_message(view, map_format, map_string),
        image_png=image_png,
        map_string=map_string,
        labels=view.labels,
        map_format=map_format,
    )
