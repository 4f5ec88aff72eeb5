"""The VLM map as text: one character per cell, with row and column numbers around it.

Characters come from the legend (:data:`vlmnav.render.colors.CHARS`): ``.`` free,
``?`` unknown, ``#`` wall, ``R`` robot, ``G`` goal, ``P`` / ``K`` goal projection
(onto the window border / onto a wall), ``C`` a frontier candidate (its label is
given separately, in the candidates dictionary of the prompt). Cells are
separated by one space so that each cell is its own token for most tokenizers
and columns stay aligned. Column numbers are written vertically above the map,
one line per digit (``0 0 ... 1 1`` over ``0 1 ... 0 1``); row numbers stand on
both sides of each row.

>>> import numpy as np
>>> from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D
>>> from vlmnav.candidates.view import build_planning_view
>>> from vlmnav.settings import Settings

A free corridor 4 m long, y in [1.2, 2.8) m, seen through a 12 x 12 window of
0.4 m cells (k = 4) whose lower-left corner is at (-1.2, -0.4) m: the corridor
fills rows 4-7 and columns 3-11, the robot at (1.0, 2.0) m is cell (5, 5), the
goal at (3.0, 2.0) m cell (5, 10).

>>> s = np.full((40, 40), UNKNOWN, np.uint8); s[:, 12:28] = FREE
>>> settings = Settings().updated(window={"size_cells": 12, "size_m": 4.8})
>>> view = build_planning_view(Grid2D(s, 0.1), (1.0, 2.0), (3.0, 2.0), settings)
>>> print(render_window_string(view))
   0 0 0 0 0 0 0 0 0 0 1 1
   0 1 2 3 4 5 6 7 8 9 0 1
 0 ? ? ? ? ? ? ? ? ? ? ? ?  0
 1 ? ? ? ? ? ? ? ? ? ? ? ?  1
 2 ? ? ? ? ? ? ? ? ? ? ? ?  2
 3 ? ? ? ? ? ? ? ? ? ? ? ?  3
 4 ? ? ? . . . . . . . . .  4
 5 ? ? ? . . R . . . . G .  5
 6 ? ? ? . . . . . . . . .  6
 7 ? ? ? . . . . . . . . .  7
 8 ? ? ? ? ? ? ? ? ? ? ? ?  8
 9 ? ? ? ? ? ? ? ? ? ? ? ?  9
10 ? ? ? ? ? ? ? ? ? ? ? ? 10
11 ? ? ? ? ? ? ? ? ? ? ? ? 11
"""

from __future__ import annotations

import numpy as np

from vlmnav.candidates.view import PlanningView
from vlmnav.render.colors import CHARS, map_markers, state_chars


def window_chars(view: PlanningView) -> np.ndarray:
    """``(n, n)`` array of one-character strings in picture order, markers included.

    Frontier candidates are ``C``; the goal, its projections and the robot carry
    their own letter. Markers overwrite each other in the order of
    :func:`~vlmnav.render.colors.map_markers` (the robot last).
    """
    chars = state_chars()[view.window.image()]
    for m in map_markers(view):
        chars[m.rc] = CHARS[m.key]
    return chars


def render_window_string(view: PlanningView) -> str:
    """The view's VLM window as text (see the module docstring for the format)."""
    chars = window_chars(view)
    n = chars.shape[0]
    digits = len(str(n - 1))
    pad = " " * (digits + 1)
    lines = []
    for d in range(digits):
        lines.append(pad + " ".join(str(col).zfill(digits)[d] for col in range(n)))
    for row in range(n):
        number = str(row).rjust(digits)
        lines.append(f"{number} {' '.join(chars[row])} {number}")
    return "\n".join(lines)
