"""The map legend of the paper, in one place: a colour and a character per thing shown.

The paper (Fig. 2 and its developer prompt) draws the robot red ``R``, the goal
green ``G``, candidate subgoals yellow ``C``, the goal's projection on the window
border light green ``P``, the projection stopped by a wall light green ``K``, free
space light grey / white, unknown space dark grey and occupied space black. The
image renderer uses :data:`COLORS`, the string renderer :data:`CHARS`, and the
prompt's legend is written from :data:`LEGEND`, so the three cannot disagree.

>>> COLORS["robot"], CHARS["robot"]
((230, 0, 0), 'R')
>>> tuple(state_colors()[1]) == COLORS["free"]    # indexed by CellState
True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vlmnav.maps.grid import CellState

if TYPE_CHECKING:
    from vlmnav.candidates.view import PlanningView


@dataclass(frozen=True)
class LegendEntry:
    """One thing the map shows: its colour (RGB), its character and what it means.

    ``colour_name`` is how the prompt names the colour; ``meaning`` is the paper's
    wording of the legend line.
    """

    key: str
    rgb: tuple[int, int, int]
    char: str
    colour_name: str
    meaning: str


#: The legend, in the order the paper's prompt lists it.
LEGEND: tuple[LegendEntry, ...] = (
    LegendEntry("unknown", (110, 110, 110), "?", "Dark gray", "Unknown (unexplored)"),
    LegendEntry("free", (242, 242, 242), ".", "Light gray / white", "Free space (navigable)"),
    LegendEntry("occupied", (0, 0, 0), "#", "Black", "Wall (obstacle)"),
    LegendEntry("goal", (0, 170, 0), "G", "Green", "Goal"),
    LegendEntry("robot", (230, 0, 0), "R", "Red", "Robot"),
    LegendEntry(
        "candidate", (255, 210, 0), "C", "Yellow",
        "Frontier (boundary between explored/unexplored)",
    ),
    LegendEntry(
        "projection", (150, 240, 150), "P", "Light green", "Goal projection (estimated direction)"
    ),
    LegendEntry("projection_wall", (150, 240, 150), "K", "Light green", "Goal projection onto wall"),
)

_BY_KEY = {e.key: e for e in LEGEND}

#: RGB colour of each legend entry.
COLORS: dict[str, tuple[int, int, int]] = {e.key: e.rgb for e in LEGEND}
#: Character of each legend entry in the string map.
CHARS: dict[str, str] = {e.key: e.char for e in LEGEND}

#: Legend key of the target letters of :class:`~vlmnav.candidates.view.Target`.
TARGET_KEYS: dict[str, str] = {"G": "goal", "P": "projection", "K": "projection_wall"}

#: Thin lines every few cells that help read (row, col) off the picture; a colour
#: the legend does not use, so they cannot be mistaken for walls.
GRID_LINE_RGB: tuple[int, int, int] = (70, 130, 230)
#: Colour of the margin around the map and of its tick labels.
MARGIN_RGB: tuple[int, int, int] = (255, 255, 255)
TICK_RGB: tuple[int, int, int] = (0, 0, 0)


def entry(key: str) -> LegendEntry:
    """The legend entry ``key`` (``"robot"``, ``"goal"``, ...)."""
    return _BY_KEY[key]


def target_key(label: str) -> str:
    """Legend key of a goal-like label: ``G`` goal, ``P`` projection, ``K`` projection onto wall.

    >>> target_key("K")
    'projection_wall'
    """
    return TARGET_KEYS[label]


def state_colors() -> np.ndarray:
    """``(3, 3)`` uint8 lookup table: row ``s`` is the RGB colour of :class:`CellState` ``s``."""
    lut = np.zeros((len(CellState), 3), np.uint8)
    lut[CellState.UNKNOWN] = COLORS["unknown"]
    lut[CellState.FREE] = COLORS["free"]
    lut[CellState.OCCUPIED] = COLORS["occupied"]
    return lut


def state_chars() -> np.ndarray:
    """Lookup table of one-character strings: element ``s`` is the character of state ``s``."""
    return np.array([CHARS["unknown"], CHARS["free"], CHARS["occupied"]], dtype="<U1")


def text_rgb_on(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    """Black or white, whichever reads better on background ``rgb`` (relative luminance).

    >>> text_rgb_on(COLORS["candidate"]), text_rgb_on(COLORS["robot"])
    ((0, 0, 0), (255, 255, 255))
    """
    r, g, b = rgb
    luminance = 0.2126 * r + 0.7152 * g + 0.0722 * b
    return (0, 0, 0) if luminance >= 100 else (255, 255, 255)


@dataclass(frozen=True)
class Marker:
    """One annotated cell of the VLM map: where, which legend entry, and its label.

    ``show_label`` is False for a goal-like candidate drawn right next to the
    target of the same letter, whose label is already there.
    """

    rc: tuple[int, int]
    key: str
    label: str
    show_label: bool = True


def beside_target(view: PlanningView, candidate) -> bool:
    """Does ``candidate`` stand for the view's target: the same letter (G, P or K) within
    one cell of it on the map?

    A goal-like candidate beside its target is the target itself (its label would only
    repeat the letter); one farther away, or another letter (straight on, P, next to an
    unreachable goal G), is a move of its own, where the way toward the target enters
    unknown space.
    """
    (r, c), (tr, tc) = candidate.map_rc, view.target.map_rc
    return candidate.label == view.target.label and max(abs(r - tr), abs(c - tc)) <= 1


def map_markers(view: PlanningView) -> list[Marker]:
    """The annotations of a planning view's map, in drawing order (later on top).

    Candidates first (frontiers yellow ``C<i>``, the goal or its projection in its
    own colour), then the target (``G``, ``P`` or ``K`` at ``view.target.map_rc``),
    then the robot, so that the robot is never hidden. A goal-like candidate is
    snapped to passable space and can sit a cell or two from the target it stands
    for; both cells are coloured, and its label is shown only when it is farther
    than one cell from the target's.
    """
    target = view.target
    out: list[Marker] = []
    for c in view.candidates:
        if c.kind == "frontier":
            out.append(Marker(c.map_rc, "candidate", c.label))
        else:
            out.append(Marker(c.map_rc, target_key(c.label), c.label, show_label=not beside_target(view, c)))
    out.append(Marker(target.map_rc, target_key(target.label), target.label))
    out.append(Marker(view.robot_rc, "robot", "R"))
    return out
