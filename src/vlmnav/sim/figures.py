"""The path figure: trajectories coloured by speed on the true map (the paper's Fig. 3).

>>> import numpy as np
>>> from vlmnav.maps.grid import FREE, Grid2D
>>> from vlmnav.sim.results import EpisodeResult
>>> grid = Grid2D(np.full((50, 30), FREE, np.uint8), 0.1)
>>> r = EpisodeResult("dynus", "demo", (0.5, 0.5), (4.5, 2.5), 0, True, "goal reached",
...                   trajectory={"t": [0, 1, 2], "xy": [[0.5, 0.5], [2, 1.5], [4.5, 2.5]],
...                               "speed": [0.0, 1.0, 0.0]})
>>> fig = path_figure(grid, [r], title="demo")
>>> len(fig.axes)                                   # the map and its colorbar
2
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vlmnav.errors import VlmnavError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, to_image_order
from vlmnav.sim.results import EpisodeResult

#: Map shades (grey levels): free light, unknown mid grey, walls black.
_SHADE = {UNKNOWN: 0.55, FREE: 0.94, OCCUPIED: 0.0}
#: Warm colours are fast.
SPEED_CMAP = "turbo"


def path_figure(
    grid: Grid2D,
    episodes: Sequence[EpisodeResult],
    title: str | None = None,
    max_speed: float | None = None,
    optimal_xy: np.ndarray | None = None,
    crop_margin_m: float | None = 3.0,
    optimal_label: str = "shortest path",
):
    """Draw ``episodes``' timed trajectories on ``grid``, coloured by speed.

    Parameters
    ----------
    grid
        The map to draw under the paths (the world's true 2D map).
    episodes
        One or more results with a ``trajectory`` (``xy`` and ``speed``); several are
        overlaid on one colour scale (trials of one route).
    title
        Figure title; default: planner and world of the first episode. Drawn as plain
        text: a ``$`` (a price in a planner's label, say) is not mathtext.
    max_speed
        Top of the colour scale (m/s); default: the fastest sample.
    optimal_xy
        The true shortest path, drawn as a thin dashed line when given.
    crop_margin_m
        Show only the paths' bounding box plus this margin (``None``: the whole map).
    optimal_label
        The legend's name of ``optimal_xy``.

    Returns
    -------
    matplotlib.figure.Figure
        Drawn with the Agg backend (no display needed); save it with ``savefig``.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    if not episodes:
        raise VlmnavError("a path figure needs at least one episode")
    tracks = []
    for e in episodes:
        xy = np.asarray(e.trajectory.get("xy", []), float).reshape(-1, 2)
        speed = np.asarray(e.trajectory.get("speed", []), float)
        if len(xy) != len(speed):
            raise VlmnavError(f"episode {e.planner}/{e.world}: trajectory xy and speed differ in length")
        tracks.append((xy, speed))
    top = max_speed or max((float(s.max()) for _, s in tracks if len(s)), default=1.0) or 1.0
    norm = Normalize(0.0, top)

    fig = Figure(figsize=(7.5, 6.0), dpi=120)
    ax = fig.add_subplot(1, 1, 1)
    shade = np.vectorize(_SHADE.get, otypes=[float])(to_image_order(grid.states))
    x0, x1, y0, y1 = grid.extent
    ax.imshow(shade, cmap="gray", vmin=0, vmax=1, extent=(x0, x1, y0, y1), origin="upper",
              interpolation="nearest")
    if optimal_xy is not None and len(optimal_xy) > 1:
        o = np.asarray(optimal_xy, float)
        ax.plot(o[:, 0], o[:, 1], "--", color="0.25", lw=0.9, label=optimal_label)
    line = None
    for xy, speed in tracks:
        if len(xy) < 2:
            continue
        segments = np.stack([xy[:-1], xy[1:]], axis=1)
        line = LineCollection(segments, cmap=SPEED_CMAP, norm=norm, linewidths=2.2)
        line.set_array((speed[:-1] + speed[1:]) / 2)
        ax.add_collection(line)
    starts = np.array([e.start_actual or e.start for e in episodes], float)
    goals = np.array([e.goal for e in episodes], float)
    ax.scatter(starts[:, 0], starts[:, 1], s=70, marker="o", facecolor="white", edgecolor="black",
               zorder=5, label="start")
    ax.scatter(goals[:, 0], goals[:, 1], s=150, marker="*", color="limegreen", edgecolor="black",
               zorder=5, label="goal")
    mappable = line
    if mappable is None:
        from matplotlib.cm import ScalarMappable

        mappable = ScalarMappable(norm=norm, cmap=SPEED_CMAP)
    fig.colorbar(mappable, ax=ax, label="speed (m/s)", shrink=0.85)
    if crop_margin_m is not None:
        drawn = [xy for xy, _ in tracks if len(xy)]
        if optimal_xy is not None and len(optimal_xy):
            drawn.append(np.asarray(optimal_xy, float).reshape(-1, 2))  # the dashed way in view too
        pts = np.vstack([starts, goals, *drawn])
        lo, hi = pts.min(axis=0) - crop_margin_m, pts.max(axis=0) + crop_margin_m
        ax.set_xlim(max(lo[0], x0), min(hi[0], x1))
        ax.set_ylim(max(lo[1], y0), min(hi[1], y1))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    first = episodes[0]
    if title is None:
        lengths = ", ".join(f"{e.path_length_m:.1f}" for e in episodes)
        title = f"{first.planner} on {first.world}: {lengths} m"
    ax.set_title(title, parse_math=False)
    # below the map, where it hides no part of a path
    legend = ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=8, frameon=False)
    for text in legend.get_texts():
        text.set_parse_math(False)
    return fig


def save_path_figure(grid: Grid2D, episodes: Sequence[EpisodeResult], path: str | Path, **kwargs) -> Path:
    """:func:`path_figure` written to ``path`` (PNG, SVG or PDF by the suffix)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path_figure(grid, episodes, **kwargs).savefig(path, bbox_inches="tight")
    return path
