"""The decision figure, after the paper's grid-world view (supplementary Fig. S1).

Left, the map exactly as the model saw it (:func:`~vlmnav.render.image.render_window`);
middle, one coloured square per candidate with its normalized median belief;
right, the same with the median absolute deviation of the belief. The chosen
candidate (highest belief, ties to the one nearer the robot) is framed in red.
Labels are drawn as plain text (a ``$`` in one is not mathtext).

The figure is a plain :class:`matplotlib.figure.Figure` on the Agg canvas: no
pyplot, no window, no global state.

>>> import numpy as np
>>> from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D
>>> from vlmnav.candidates.view import build_planning_view
>>> from vlmnav.scoring.base import CandidateScore
>>> s = np.full((200, 40), UNKNOWN, np.uint8); s[:100, 5:35] = FREE
>>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
>>> fig = decision_figure(view, [CandidateScore("C1", belief=1.0, mad=0.0)])
>>> [ax.get_title() for ax in fig.axes]
['map', 'belief', 'MAD']
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from vlmnav.candidates.view import PlanningView
from vlmnav.errors import VlmnavError
from vlmnav.render.image import render_window

if TYPE_CHECKING:
    from vlmnav.scoring.base import CandidateScore

#: Colour maps of the two square columns and the value each saturates at.
BELIEF_CMAP, BELIEF_MAX = "viridis", 1.0
MAD_CMAP, MAD_MAX = "magma_r", 0.5
MIN_SLOTS = 8


def _ordered(view: PlanningView, scores: list[CandidateScore]) -> list[CandidateScore]:
    """Scores in the view's candidate order; an unknown or repeated label is an error."""
    by_label: dict[str, CandidateScore] = {}
    for s in scores:
        if s.label not in view.labels:
            raise VlmnavError(f"score for {s.label!r}, which is not a candidate of the view {view.labels}")
        if s.label in by_label:
            raise VlmnavError(f"two scores for candidate {s.label!r}")
        by_label[s.label] = s
    return [by_label[label] for label in view.labels if label in by_label]


def _squares(ax, scores, values, cmap_name: str, vmax: float, chosen: str | None, title: str) -> None:
    cmap = colormaps[cmap_name]
    norm = Normalize(0.0, vmax, clip=True)
    ax.set_title(title, parse_math=False)
    # at least MIN_SLOTS rows, so that a few candidates do not give giant squares
    ax.set_xlim(-0.05, 1.05)
    ax.set_ylim(max(len(scores), MIN_SLOTS) - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.axis("off")
    for i, (s, v) in enumerate(zip(scores, values, strict=True)):
        finite = v is not None and math.isfinite(v)
        face = cmap(norm(v)) if finite else (0.8, 0.8, 0.8, 1.0)
        edge, width = ("red", 3.0) if s.label == chosen else ("black", 0.8)
        ax.add_patch(Rectangle((0.0, i - 0.45), 1.0, 0.9, facecolor=face, edgecolor=edge, linewidth=width))
        r, g, b = face[:3]
        text_colour = "black" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.45 else "white"
        ax.text(0.5, i, f"{s.label}\n{v:.2f}" if finite else f"{s.label}\n–",
                ha="center", va="center", fontsize=10, color=text_colour, fontweight="bold",
                parse_math=False)


def decision_figure(view: PlanningView, scores: list[CandidateScore],
                    path: str | Path | None = None) -> Figure:
    """The map, then each candidate's normalized median belief, then its MAD.

    ``scores`` may cover a subset of the view's candidates (they are shown in the
    view's order); a label that is not a candidate raises
    :class:`~vlmnav.errors.VlmnavError`. With ``path`` the figure is also written
    there as PNG.
    """
    ordered = _ordered(view, scores)
    chosen = view.best_label({s.label: s.belief for s in ordered}) if ordered else None
    fig = Figure(figsize=(10.0, 7.5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(1, 3, width_ratios=[7.5, 1.2, 1.2])
    ax_map = fig.add_subplot(grid[0, 0])
    ax_map.imshow(np.asarray(render_window(view)), interpolation="nearest")
    ax_map.set_title("map")
    ax_map.axis("off")
    ax_belief = fig.add_subplot(grid[0, 1])
    ax_mad = fig.add_subplot(grid[0, 2])
    if ordered:
        _squares(ax_belief, ordered, [s.belief for s in ordered], BELIEF_CMAP, BELIEF_MAX, chosen, "belief")
        _squares(ax_mad, ordered, [s.mad for s in ordered], MAD_CMAP, MAD_MAX, chosen, "MAD")
    else:
        for ax, title in ((ax_belief, "belief"), (ax_mad, "MAD")):
            ax.set_title(title)
            ax.axis("off")
            ax.text(0.5, 0.5, "no scores", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(f"decision: {chosen}" if chosen else "no decision", fontsize=13, parse_math=False)
    if path is not None:
        fig.savefig(Path(path), format="png")
    return fig
