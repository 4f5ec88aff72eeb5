"""The VLM map as a picture (docs/how-it-works.md, stage 4).

Each window cell becomes a ``cell_px x cell_px`` square in the legend's colour
(:mod:`vlmnav.render.colors`). A margin around the map carries row and column
numbers every few cells on all four sides, and thin blue lines continue those
ticks across the map, so that a model can read ``(row, col)`` positions off the
picture. Markers fill their cell (robot red, goal green, candidates yellow, goal
projection light green); each label sits in a box of the marker's colour beside
its cell, placed where it hides no other marker and as little known map as
possible.

The same view always gives the same pixels and the same PNG bytes.

>>> import numpy as np
>>> from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D
>>> from vlmnav.candidates.view import build_planning_view
>>> s = np.full((200, 40), UNKNOWN, np.uint8); s[:100, 5:35] = FREE
>>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
>>> img = render_window(view, px=480)
>>> img.size, img.mode
((480, 480), 'RGB')
>>> lay = map_layout(view.window.size_cells, 480)
>>> img.getpixel(lay.cell_center(view.robot_rc)) == COLORS["robot"]
True
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from vlmnav.candidates.view import PlanningView
from vlmnav.errors import ConfigError
from vlmnav.maps.grid import UNKNOWN
from vlmnav.render.colors import (
    COLORS,
    GRID_LINE_RGB,
    MARGIN_RGB,
    TICK_RGB,
    Marker,
    map_markers,
    state_colors,
    text_rgb_on,
)

#: Tick spacings tried, smallest first; the first one whose labels do not crowd is used.
TICK_STEPS = (5, 10, 20, 25, 50, 100)
#: Smallest cell side in pixels at which a map is still drawn.
MIN_CELL_PX = 2


@lru_cache(maxsize=16)
def _font(size: int) -> ImageFont.FreeTypeFont:
    # DejaVu Sans Bold ships inside matplotlib's package data (a core dependency), so
    # the picture never depends on the fonts of the machine it is drawn on.
    import matplotlib

    path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans-Bold.ttf"
    return ImageFont.truetype(str(path), size)


@dataclass(frozen=True)
class MapLayout:
    """Where the cells of an ``n x n`` window land in a ``px x px`` picture.

    Cell ``(row, col)`` covers pixels ``x0 + col * cell_px <= x < x0 + (col + 1) * cell_px``
    and likewise in y from ``y0`` (row 0 at the top).
    """

    px: int
    n: int
    cell_px: int
    x0: int
    y0: int
    tick_font_px: int
    label_font_px: int
    tick_step: int

    def cell_box(self, rc: tuple[int, int]) -> tuple[int, int, int, int]:
        """Pixel box ``(left, top, right, bottom)`` of a cell, right and bottom exclusive."""
        row, col = rc
        left, top = self.x0 + col * self.cell_px, self.y0 + row * self.cell_px
        return left, top, left + self.cell_px, top + self.cell_px

    def cell_center(self, rc: tuple[int, int]) -> tuple[int, int]:
        """Pixel ``(x, y)`` at the centre of a cell."""
        left, top, _, _ = self.cell_box(rc)
        return left + self.cell_px // 2, top + self.cell_px // 2

    @property
    def map_box(self) -> tuple[int, int, int, int]:
        """Pixel box of the whole map, right and bottom exclusive."""
        side = self.n * self.cell_px
        return self.x0, self.y0, self.x0 + side, self.y0 + side


def map_layout(n: int, px: int) -> MapLayout:
    """The layout of an ``n x n`` window drawn on ``px x px`` pixels.

    The margin holds the tick numbers (about ``px / 32``); cells are square with an
    integer side, and the map is centred in what the margin leaves.

    >>> lay = map_layout(60, 768)
    >>> lay.cell_px, lay.x0, lay.tick_step
    (12, 24, 5)
    >>> lay.cell_box((0, 1))
    (36, 24, 48, 36)
    """
    if n < 1:
        raise ConfigError(f"a map window needs at least one cell, got {n}")
    tick_font_px = max(9, round(px / 64))
    digits = len(str(n - 1))
    tick_font = _font(tick_font_px)
    number_w = math.ceil(tick_font.getlength("8" * digits))
    margin = max(round(px / 32), number_w + 6, tick_font_px + 6)
    cell_px = (px - 2 * margin) // n
    if cell_px < MIN_CELL_PX:
        raise ConfigError(
            f"a {px} px image is too small for a {n} x {n} cell map "
            f"(needs at least {n * MIN_CELL_PX + 2 * margin} px)"
        )
    offset = margin + (px - 2 * margin - n * cell_px) // 2
    step = next((s for s in TICK_STEPS if s * cell_px >= number_w + tick_font_px), TICK_STEPS[-1])
    label_font_px = max(9, round(1.1 * cell_px), tick_font_px)
    return MapLayout(px, n, cell_px, offset, offset, tick_font_px, label_font_px, step)


@dataclass(frozen=True)
class LabelBox:
    """A marker's label and the pixel box ``(left, top, right, bottom)`` it is drawn in."""

    label: str
    key: str
    box: tuple[int, int, int, int]


@lru_cache(maxsize=256)
def _label_size(text: str, layout: MapLayout) -> tuple[int, int]:
    font = _font(layout.label_font_px)
    pad = max(2, layout.label_font_px // 6)
    return math.ceil(font.getlength(text)) + 2 * pad, layout.label_font_px + 2 * pad


def _overlaps(boxes: np.ndarray, others: np.ndarray) -> np.ndarray:
    """Overlap areas (pixels) of each of ``boxes`` (k, 4) with each of ``others`` (m, 4)."""
    if len(others) == 0:
        return np.zeros((len(boxes), 0), np.int64)
    a, b = boxes[:, None, :], others[None, :, :]
    w = np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0])
    h = np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1])
    return np.maximum(w, 0) * np.maximum(h, 0)


def _covered_cells(box, layout: MapLayout) -> tuple[slice, slice]:
    """Row and column slices of the cells a pixel box touches."""
    c = layout.cell_px
    cols = slice(max((box[0] - layout.x0) // c, 0), min((box[2] - 1 - layout.x0) // c + 1, layout.n))
    rows = slice(max((box[1] - layout.y0) // c, 0), min((box[3] - 1 - layout.y0) // c + 1, layout.n))
    return rows, cols


def place_labels(view: PlanningView, layout: MapLayout) -> list[LabelBox]:
    """Boxes for the labels of :func:`~vlmnav.render.colors.map_markers`, in its order.

    Each label goes into one of eight positions around its cell (right, left, above,
    below, then the diagonals), inside the map. The position chosen overlaps no
    earlier label and no marker cell if it can, and then covers the fewest known
    (non-unknown) cells, so that the walls and frontiers the model must read stay
    visible. Ties keep the first position, so placement is deterministic.
    """
    markers = map_markers(view)
    marker_boxes = np.array([layout.cell_box(m.rc) for m in markers], np.int64).reshape(-1, 4)
    known = view.window.image() != UNKNOWN
    mx0, my0, mx1, my1 = layout.map_box
    placed: list[LabelBox] = []
    gap = 1
    order = [("r", "c"), ("l", "c"), ("c", "t"), ("c", "b"),
             ("r", "t"), ("l", "t"), ("r", "b"), ("l", "b")]
    for marker in markers:
        if not marker.show_label:
            continue
        w, h = _label_size(marker.label, layout)
        left, top, right, bottom = layout.cell_box(marker.rc)
        cx, cy = (left + right) // 2, (top + bottom) // 2
        xs = {"r": right + gap, "l": left - gap - w, "c": cx - w // 2}
        ys = {"b": bottom + gap, "t": top - gap - h, "c": cy - h // 2}
        # keep each box inside the map, shifting it along the border if need be
        boxes = []
        for hx, vy in order:
            x = min(max(xs[hx], mx0), mx1 - w)
            y = min(max(ys[vy], my0), my1 - h)
            boxes.append((x, y, x + w, y + h))
        boxes_a = np.array(boxes, np.int64)
        clash = _overlaps(boxes_a, np.array([p.box for p in placed], np.int64).reshape(-1, 4)).sum(axis=1)
        # every marker's cell counts, its own too: the label should not hide its marker
        hides = _overlaps(boxes_a, marker_boxes).sum(axis=1)
        best, best_cost = None, None
        for j, box in enumerate(boxes):
            rows, cols = _covered_cells(box, layout)
            cost = (int(clash[j]), int(hides[j]), int(known[rows, cols].sum()))
            if best_cost is None or cost < best_cost:
                best, best_cost = box, cost
        placed.append(LabelBox(marker.label, marker.key, best))
    return placed


def _map_picture(view: PlanningView, layout: MapLayout, markers: list[Marker]) -> Image.Image:
    """The picture before the labels: margin with ticks, cells with their markers, grid
    lines, frame."""
    cells = state_colors()[view.window.image()]
    x0, y0, x1, y1 = layout.map_box
    image = _margin(layout).copy()
    image.paste(Image.fromarray(cells, "RGB").resize((x1 - x0, y1 - y0), Image.Resampling.NEAREST), (x0, y0))
    draw = ImageDraw.Draw(image)
    # grid lines on the tick boundaries (first pixel row / column of the cell after
    # them, so that no cell centre changes colour) and a frame just outside the map
    c = layout.cell_px
    for k in range(layout.tick_step, layout.n, layout.tick_step):
        draw.line([(x0 + k * c, y0), (x0 + k * c, y1 - 1)], fill=GRID_LINE_RGB)
        draw.line([(x0, y0 + k * c), (x1 - 1, y0 + k * c)], fill=GRID_LINE_RGB)
    draw.rectangle([x0 - 1, y0 - 1, x1, y1], outline=GRID_LINE_RGB)
    # markers on top of the grid lines, so that they stay solid squares
    for m in markers:
        left, top, right, bottom = layout.cell_box(m.rc)
        draw.rectangle([left, top, right - 1, bottom - 1], fill=COLORS[m.key])
    return image


@lru_cache(maxsize=8)
def _margin(layout: MapLayout) -> Image.Image:
    """The margin with its ticks and numbers, the same for every view of a layout (drawn
    once: the text is most of a picture's drawing time). Nothing drawn later reaches it."""
    image = Image.new("RGB", (layout.px, layout.px), MARGIN_RGB)
    _draw_ticks(ImageDraw.Draw(image), layout)
    return image


def _draw_ticks(draw: ImageDraw.ImageDraw, layout: MapLayout) -> None:
    font = _font(layout.tick_font_px)
    x0, y0, x1, y1 = layout.map_box
    tick = max(2, layout.tick_font_px // 4)
    for k in range(0, layout.n, layout.tick_step):
        centre = k * layout.cell_px + layout.cell_px // 2
        text = str(k)
        # columns: above and below the map
        x = x0 + centre
        draw.line([(x, y0 - 1 - tick), (x, y0 - 2)], fill=TICK_RGB)
        draw.line([(x, y1 + 1), (x, y1 + tick)], fill=TICK_RGB)
        draw.text((x, y0 - tick - 2), text, fill=TICK_RGB, font=font, anchor="ms")
        draw.text((x, y1 + tick + 1), text, fill=TICK_RGB, font=font, anchor="mt")
        # rows: left and right of the map
        y = y0 + centre
        draw.line([(x0 - 1 - tick, y), (x0 - 2, y)], fill=TICK_RGB)
        draw.line([(x1 + 1, y), (x1 + tick, y)], fill=TICK_RGB)
        draw.text((x0 - tick - 2, y), text, fill=TICK_RGB, font=font, anchor="rm")
        draw.text((x1 + tick + 2, y), text, fill=TICK_RGB, font=font, anchor="lm")


def render_window(view: PlanningView, px: int | None = None) -> Image.Image:
    """Draw the view's VLM window as a ``px x px`` RGB picture with the paper's legend.

    ``px`` defaults to ``view.settings.render.image_px`` (768: 12 pixels per cell
    for the paper's 60 x 60 window). Raises :class:`~vlmnav.errors.ConfigError`
    when ``px`` leaves fewer than two pixels per cell.
    """
    px = view.settings.render.image_px if px is None else int(px)
    layout = map_layout(view.window.size_cells, px)
    markers = map_markers(view)
    image = _map_picture(view, layout, markers)
    draw = ImageDraw.Draw(image)
    font = _font(layout.label_font_px)
    for lb in place_labels(view, layout):
        fill = COLORS[lb.key]
        draw.rectangle([lb.box[0], lb.box[1], lb.box[2] - 1, lb.box[3] - 1], fill=fill, outline=(0, 0, 0))
        centre = ((lb.box[0] + lb.box[2]) / 2, (lb.box[1] + lb.box[3]) / 2)
        draw.text(centre, lb.label, fill=text_rgb_on(fill), font=font, anchor="mm")
    return image


def png_bytes(image: Image.Image) -> bytes:
    """PNG encoding without metadata, so equal pixels give equal bytes."""
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=False, compress_level=1)
    return buf.getvalue()


def render_window_png(view: PlanningView, px: int | None = None) -> bytes:
    """:func:`render_window` encoded as PNG bytes (deterministic: same view, same bytes)."""
    return png_bytes(render_window(view, px))
