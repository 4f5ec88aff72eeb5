"""The decision viewer: one self-contained HTML page to step through decisions.

:func:`write_viewer` reads a folder and writes ``viewer.html`` in it (or where asked):

* a **decision-eval folder** (``vlmnav decisions eval --out DIR``): one step per
  snapshot decided, with the map the model saw, every candidate's belief and MAD as
  bars, its true route and regret from the set's labels, the model's justifications
  and analysis, latency, tokens and cost;
* a **benchmark folder** (``vlmnav bench --out DIR``) and one of its episodes: the
  episode is replayed from its seed (:func:`vlmnav.bench.report.replay_decisions`) to
  recover the maps it decided on, each candidate is labelled from the true map as the
  decision set's are (:func:`vlmnav.bench.decisions.label_candidates`), and beside each
  decision the path driven so far is drawn on the true map, coloured by speed.

The page opens from the disk with no server and no network: the pictures are embedded
as data URIs, the steps as JSON; a slider, the arrow keys and Home/End move between
steps, and the address's ``#N`` names the step shown (a link to one decision).
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from vlmnav.errors import VlmnavError

#: Decisions a page shows at most by default: about 12 kB each.
DEFAULT_LIMIT = 300
ORDERS = ("run", "regret")
#: The true map around the driven path, in metres.
PATH_MARGIN_M = 3.0
#: The true map behind the path is enlarged (by whole pixels, up to four) to about this side.
PATH_PX = 540


@dataclass
class ViewerCandidate:
    """One candidate of one step: what the model believed, and the truth where known."""

    label: str
    kind: str
    belief: float | None = None
    mad: float | None = None
    justifications: list[str] = field(default_factory=list)
    true_route_m: float | None = None
    regret_m: float | None = None


@dataclass
class ViewerStep:
    """One decision as the page shows it."""

    title: str
    image: str  # data URI of the annotated map the model saw
    choice: str | None
    best: str | None
    source: str
    candidates: list[ViewerCandidate]
    facts: list[tuple[str, str]] = field(default_factory=list)
    fallback_reason: str | None = None
    analysis: str = ""
    regret_m: float | None = None
    #: Points of :attr:`ViewerPage.path` driven when this decision was asked.
    path_points: int | None = None
    #: The map as the model read it, when it was sent as a string (``render.format``).
    map_text: str | None = None


@dataclass
class ViewerPath:
    """An episode's driven path on its true map: pixel coordinates and colours by speed."""

    image: str
    width: int
    height: int
    points: list[tuple[float, float]]
    colors: list[str]
    max_speed: float
    goal: tuple[float, float]


@dataclass
class ViewerPage:
    """What :func:`page_html` renders."""

    title: str
    subtitle: str
    steps: list[ViewerStep]
    path: ViewerPath | None = None

    def to_json(self) -> str:
        return json.dumps(asdict(self), allow_nan=False, separators=(",", ":"))


def image_data_uri(image: Image.Image) -> str:
    """``image`` as a palette PNG data URI (a map has few colours: about 12 kB at 768 px).

    >>> image_data_uri(Image.new("RGB", (4, 4), (255, 255, 255))).startswith("data:image/png;base64,")
    True
    """
    buffer = io.BytesIO()
    image.convert("RGB").quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
        buffer, format="PNG", optimize=True
    )
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _finite(value: Any) -> float | None:
    return float(value) if value is not None and math.isfinite(float(value)) else None


def _number(value: Any, unit: str = "", digits: int = 2) -> str:
    return "–" if value is None else f"{float(value):.{digits}f}{unit}"


# -- a decision-eval folder ----------------------------------------------------------


def eval_page(folder: str | Path, limit: int | None = DEFAULT_LIMIT, order: str = "run") -> ViewerPage:
    """The steps of a decision-eval folder: its results against the set it ran on.

    ``order``: ``"run"`` (the set's order) or ``"regret"`` (the worst choices first);
    ``limit``: at most that many steps (``None``: all).
    """
    from vlmnav.bench.decisions import (
        BUNDLED_SET,
        load_decision_set,
        read_results,
        read_run,
        summarize_results,
    )
    from vlmnav.render.image import render_window
    from vlmnav.render.text import render_window_string
    from vlmnav.settings import Settings

    if order not in ORDERS:
        raise VlmnavError(f"unknown order {order!r}; choose one of {', '.join(ORDERS)}")
    folder = Path(folder)
    run = read_run(folder)
    settings = Settings.model_validate(run["settings"])
    snapshots = {s.id: s for s in load_decision_set(run.get("set") or BUNDLED_SET)}
    results = read_results(folder)
    rows = [r for r in results if r["id"] in snapshots]
    if len(rows) < len(results):
        raise VlmnavError(f"{len(results) - len(rows)} results in {folder} name snapshots that are not in the set "
                          f"{run.get('set') or 'shipped with vlmnav'}")
    if not rows:
        raise VlmnavError(f"{folder / 'results.jsonl'} holds no decisions yet")
    order_of = {sid: k for k, sid in enumerate(snapshots)}
    rows.sort(key=(lambda r: -r["regret_m"]) if order == "regret" else (lambda r: order_of[r["id"]]))
    summary = summarize_results(rows)
    shown = rows if limit is None else rows[:limit]
    sent_as_text = run["scorer"] == "vlm" and settings.render.format == "string"
    steps = []
    for k, row in enumerate(shown, start=1):
        snap = snapshots[row["id"]]
        view = snap.view(settings)
        mad, why = row.get("mad", {}), row.get("justifications", {})
        candidates = [
            ViewerCandidate(
                label=c["label"], kind=c["kind"], belief=_finite(row["beliefs"].get(c["label"])),
                mad=_finite(mad.get(c["label"])), justifications=list(why.get(c["label"], [])),
                true_route_m=c["true_route_m"], regret_m=c["regret_m"],
            )
            for c in snap.candidates
        ]
        facts = [("world", snap.world), ("snapshot", snap.id), ("made by", snap.behaviour),
                 ("latency", _number(row.get("latency_s"), " s", 3)),
                 ("tokens in / out", f"{row.get('input_tokens') or 0} / {row.get('output_tokens') or 0}"),
                 ("cost", "–" if row.get("cost_usd") is None else f"{row['cost_usd']:.4f} USD")]
        steps.append(ViewerStep(
            title=f"{k}/{len(shown)}: {snap.world}, chose {row['choice'] or 'nothing'}, "
                  f"best {row['best']}, regret {row['regret_m']:.2f} m",
            image=image_data_uri(render_window(view)), choice=row["choice"], best=row["best"],
            source=row.get("source", run["scorer"]), candidates=candidates, facts=facts,
            fallback_reason=row.get("fallback_reason"), analysis=row.get("analysis", ""),
            regret_m=row["regret_m"],
            map_text=render_window_string(view) if sent_as_text else None,
        ))
    model = settings.vlm.model if run["scorer"] == "vlm" else None
    subtitle = (
        f"{len(rows)} decisions, top-1 {summary['top1']:.1%}, mean regret {summary['mean_regret_m']:.2f} m, "
        f"over 5 m {summary['over_5m']:.1%}, log-loss {summary['log_loss']:.3f}"
        + (f"; showing {len(shown)}, {'worst first' if order == 'regret' else 'in the set’s order'}"
           if len(shown) < len(rows) or order == "regret" else "")
    )
    title = f"{run['scorer']}" + (f" ({model}, {settings.render.format})" if model else "") + " on the decision set"
    return ViewerPage(title=title, subtitle=subtitle, steps=steps)


# -- an episode of a benchmark folder --------------------------------------------------


def _speed_colors(speed: np.ndarray, top: float) -> list[str]:
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    rgba = colormaps["viridis"](np.clip(speed / top, 0.0, 1.0) if top > 0 else np.zeros_like(speed))
    return [to_hex(c) for c in rgba]


def episode_path(truth, trajectory: dict, goal_xy, max_speed: float) -> ViewerPath:
    """The timed path of an episode on the true map ``truth`` (a
    :class:`~vlmnav.maps.grid.Grid2D`), cropped to the path and goal plus
    :data:`PATH_MARGIN_M`, north up."""
    from vlmnav.render.colors import state_colors

    xy = np.asarray(trajectory.get("xy", []), float).reshape(-1, 2)
    speed = np.asarray(trajectory.get("speed", []), float)
    if len(xy) == 0 or len(xy) != len(speed):
        raise VlmnavError("the episode has no timed path to draw (trajectory xy and speed)")
    r = truth.resolution
    points = np.vstack([xy, [goal_xy]])
    lo = np.floor((points.min(axis=0) - PATH_MARGIN_M - truth.origin) / r).astype(int)
    hi = np.ceil((points.max(axis=0) + PATH_MARGIN_M - truth.origin) / r).astype(int)
    lo, hi = np.maximum(lo, 0), np.minimum(hi, truth.shape)
    states = truth.states[lo[0]:hi[0], lo[1]:hi[1]]
    rgb = state_colors()[states].transpose(1, 0, 2)[::-1]  # rows from north to south
    image = Image.fromarray(np.ascontiguousarray(rgb))
    scale = int(np.clip(PATH_PX // max(image.size), 1, 4))
    image = image.resize((image.width * scale, image.height * scale), Image.Resampling.NEAREST)
    origin = np.asarray(truth.origin) + lo * r

    def pixel(p) -> tuple[float, float]:
        cx, cy = (np.asarray(p, float) - origin) / r
        return (round(float(cx) * scale, 1), round(float(states.shape[1] - cy) * scale, 1))

    return ViewerPath(
        image=image_data_uri(image), width=image.width, height=image.height,
        points=[pixel(p) for p in xy], colors=_speed_colors(speed, max_speed),
        max_speed=float(max_speed), goal=pixel(goal_xy),
    )


def _path_points_at(trajectory_xy: np.ndarray, poses: np.ndarray, t_s: float) -> int:
    """How many points of the timed path were driven at loop time ``t_s``: the length
    driven by then (the poses, on the loop's clock) measured along the timed path."""
    def arc(xy: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]) if len(xy) else np.zeros(0)

    before = poses[poses[:, 0] <= t_s + 1e-9]
    driven = arc(before[:, 1:3])[-1] if len(before) else 0.0
    return int(np.searchsorted(arc(trajectory_xy), driven + 1e-6, side="right"))


def _with_records(decisions: list, log: list[dict]) -> list[tuple[Any, dict | None]]:
    """Each decision with the record the navigator kept when it was asked for: the next
    one in the log made where the robot stood for it (the log also holds the navigator's
    own direct drives, which asked no planner)."""
    out, k = [], 0
    for d in decisions:
        found = next((j for j in range(k, len(log))
                      if np.allclose(log[j]["robot_xy"], d.view.robot_xy, rtol=0.0, atol=1e-6)), None)
        out.append((d, None if found is None else log[found]))
        k = k if found is None else found + 1
    return out


def episode_page(row: dict[str, Any], decisions: list, replay) -> ViewerPage:
    """The steps of one benchmark episode (its result row), from its replayed ``decisions``
    (with their views) and the replay's :class:`~vlmnav.sim.results.EpisodeResult`."""
    from vlmnav.bench.decisions import label_candidates
    from vlmnav.render.image import render_window
    from vlmnav.scoring.oracle import OracleScorer
    from vlmnav.settings import Settings
    from vlmnav.sim.worlds import load_world

    settings = Settings.model_validate(row["settings"])
    world = load_world(row["world_spec"], settings)
    oracle = OracleScorer(world.truth_2d, settings)
    path = episode_path(world.truth_2d, replay.trajectory, row["goal"], settings.motion.max_velocity)
    trajectory_xy = np.asarray(replay.trajectory["xy"], float).reshape(-1, 2)
    poses = np.asarray(replay.poses, float).reshape(-1, 3)
    scored = _with_records([d for d in decisions if d.view is not None], replay.decision_log)
    steps = []
    for k, (d, record) in enumerate(scored, start=1):
        labels = label_candidates(d.view, oracle) or []
        truth = {c["label"]: c for c in labels}
        scores = {s.label: s for s in d.scores}
        candidates = [
            ViewerCandidate(
                label=c.label, kind=c.kind,
                belief=_finite(scores[c.label].belief) if c.label in scores else None,
                mad=_finite(scores[c.label].mad) if c.label in scores else None,
                justifications=list(scores[c.label].justifications) if c.label in scores else [],
                true_route_m=_finite(truth.get(c.label, {}).get("true_route_m")),
                regret_m=_finite(truth.get(c.label, {}).get("regret_m")),
            )
            for c in d.view.candidates
        ]
        best = min(labels, key=lambda c: c["true_route_m"])["label"] if labels else None
        regret = truth[d.label]["regret_m"] if d.label in truth else None
        facts = [("trigger", record["trigger"] if record else "–"),
                 ("asked at", _number(record["asked_at_s"] if record else None, " s", 1)),
                 ("latency", _number(record.get("latency_s") if record else None, " s", 3)),
                 ("tokens in / out", f"{d.input_tokens} / {d.output_tokens}"),
                 ("cost", "–" if d.cost_usd is None else f"{d.cost_usd:.4f} USD")]
        steps.append(ViewerStep(
            title=f"{k}/{len(scored)}: chose {d.label or 'nothing'} ({d.source})"
                  + (f", best {best}, regret {regret:.2f} m" if best is not None and regret is not None else ""),
            image=image_data_uri(render_window(d.view)), choice=d.label or None, best=best, source=d.source,
            candidates=candidates, facts=facts, fallback_reason=d.fallback_reason, analysis=d.analysis,
            regret_m=_finite(regret),
            path_points=_path_points_at(trajectory_xy, poses, record["asked_at_s"]) if record else None,
        ))
    if not steps:
        raise VlmnavError(f"episode {row['id']} made no scored decision: nothing to view")
    outcome = "reached the goal" if replay.success else f"did not reach the goal ({replay.reason})"
    return ViewerPage(
        title=f"{row['planner']} on {row.get('world', row['world_spec'])}, pair {row.get('pair_name', row.get('pair'))}",
        subtitle=f"episode {row['id']}, seed {row['seed']}: {len(steps)} decisions; {outcome} after "
                 f"{replay.path_length_m:.1f} m (shortest {_number(replay.optimal_length_m, ' m', 1)})",
        steps=steps, path=path,
    )


# -- the page --------------------------------------------------------------------------


def page_html(page: ViewerPage) -> str:
    """The self-contained page of ``page`` (no external resource)."""
    e = html.escape
    data = page.to_json().replace("</", "<\\/")  # no "</script>" inside the script
    return (
        _TEMPLATE.replace("{{title}}", e(page.title)).replace("{{subtitle}}", e(page.subtitle))
        .replace("{{n}}", str(len(page.steps))).replace("{{data}}", data)
    )


def write_viewer(
    folder: str | Path,
    out: str | Path | None = None,
    episode: str | None = None,
    limit: int | None = DEFAULT_LIMIT,
    order: str = "run",
) -> Path:
    """Write the viewer page of ``folder`` (a decision-eval or a benchmark folder) to
    ``out`` (default ``folder/viewer.html``); its path.

    Parameters
    ----------
    folder : path
        Written by ``vlmnav decisions eval --out`` (it has ``run.json``) or by
        ``vlmnav bench --out``.
    out : path, optional
        The page to write.
    episode : str, optional
        For a benchmark folder: the id (or a unique id prefix) of the episode to show;
        default: the first one that made high-level decisions and replays without asking a
        model (:func:`~vlmnav.bench.report.replayable_episode`).
    limit, order
        For a decision-eval folder: see :func:`eval_page`.

    Raises
    ------
    VlmnavError
        ``folder`` is neither kind, or holds nothing to show.
    """
    folder = Path(folder)
    if (folder / "run.json").is_file():
        if episode is not None:
            raise VlmnavError(f"{folder} is a decision-eval folder: it has no episodes (drop --episode)")
        page = eval_page(folder, limit, order)
    elif (folder / "results.jsonl").is_file():
        from vlmnav.bench.report import find_episode, replay_decisions, replayable_episode
        from vlmnav.bench.runner import finished_rows

        rows = finished_rows(folder)
        row = find_episode(rows, episode) if episode is not None else replayable_episode(rows)
        if row is None:
            raise VlmnavError(f"no episode in {folder} made high-level decisions that replay without asking a "
                              "model again (a VLM's need vlm.cache_dir): pass --episode ID")
        decisions, replay = replay_decisions(row)
        page = episode_page(row, decisions, replay)
    else:
        raise VlmnavError(
            f"{folder} is neither a decision-eval folder (run.json) nor a benchmark folder (results.jsonl)"
        )
    out = folder / "viewer.html" if out is None else Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page_html(page), encoding="utf-8")
    return out


_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{{title}} — vlmnav viewer</title>
<style>
body { font-family: system-ui, sans-serif; margin: 1em 2em; color: #222; }
h1 { font-size: 1.3em; margin: 0.2em 0; } .sub { color: #555; margin: 0 0 0.8em; }
#nav { display: flex; align-items: center; gap: 0.8em; margin: 0.5em 0; }
#slider { flex: 1; } #counter { min-width: 6em; text-align: right; font-variant-numeric: tabular-nums; }
#title { font-weight: 600; margin: 0.4em 0; }
#main { display: flex; flex-wrap: wrap; gap: 1.5em; align-items: flex-start; margin-bottom: 1em; }
#map { width: 540px; max-width: 100%; border: 1px solid #bbb; image-rendering: pixelated; }
#path { border: 1px solid #bbb; image-rendering: pixelated; }
#maptext { font-size: 7px; line-height: 1; margin: 0.5em 0; }
#details { flex: 1 1 480px; min-width: 0; }
table { border-collapse: collapse; font-size: 0.9em; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr.chosen { background: #e8f0fe; } tr.best td.label::after { content: " ★"; color: #b8860b; }
.bar { position: relative; width: 160px; height: 14px; background: #f0f0f0; }
.bar .fill { position: absolute; left: 0; top: 0; bottom: 0; background: #3b6fb6; }
.bar .mad { position: absolute; top: 4px; height: 6px; background: rgba(230, 120, 0, 0.7); }
.why { color: #444; font-size: 0.85em; max-width: 28em; } .why li { margin: 0.1em 0; }
.fallback { color: #a00; } .facts td:first-child { color: #666; }
.legend { font-size: 0.8em; color: #555; display: flex; align-items: center; gap: 0.4em; }
.ramp { width: 120px; height: 10px;
  background: linear-gradient(to right, #440154, #3b528b, #21918c, #5ec962, #fde725); }
</style></head><body>
<h1>{{title}}</h1>
<p class="sub">{{subtitle}}</p>
<div id="nav">
  <button id="prev" title="previous decision (←)">◀</button>
  <input id="slider" type="range" min="1" max="{{n}}" value="1" aria-label="decision">
  <button id="next" title="next decision (→)">▶</button>
  <span id="counter"></span>
</div>
<div id="title"></div>
<div id="main">
  <div><img id="map" alt="the annotated map the model saw"><pre id="maptext" hidden></pre></div>
  <div id="pathbox" hidden>
    <canvas id="path"></canvas>
    <div class="legend">path so far, speed: 0 <span class="ramp"></span> <span id="vmax"></span> m/s;
      the robot in black, the goal in red</div>
  </div>
  <div id="details">
    <table id="candidates"><thead><tr><th>candidate</th><th>kind</th><th>belief (bar) and MAD (orange)</th>
      <th>belief</th><th>MAD</th><th>true route</th><th>regret</th></tr></thead><tbody></tbody></table>
    <p id="fallback" class="fallback"></p>
    <p id="analysis" class="why"></p>
    <table class="facts"><tbody id="facts"></tbody></table>
  </div>
</div>
<p class="sub">← → or the slider: previous and next decision; Home, End: the first and the last.</p>
<script id="data" type="application/json">{{data}}</script>
<script>
"use strict";
const page = JSON.parse(document.getElementById("data").textContent);
const steps = page.steps;
const slider = document.getElementById("slider");
const fmt = (v, unit, digits) => v === null || v === undefined ? "–" : v.toFixed(digits) + unit;
let current = 0;
let pathImage = null;

function text(tag, value, cls) {
  const el = document.createElement(tag);
  el.textContent = value;
  if (cls) el.className = cls;
  return el;
}

function drawPath(step) {
  const p = page.path;
  if (!p || !pathImage || !pathImage.complete) return;
  const canvas = document.getElementById("path");
  canvas.width = p.width; canvas.height = p.height;
  const shown = 540 / Math.max(p.width, p.height);  // as large as the map beside it
  canvas.style.width = (p.width * shown) + "px"; canvas.style.height = (p.height * shown) + "px";
  const ctx = canvas.getContext("2d");
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(pathImage, 0, 0);
  const n = step.path_points === null ? 0 : Math.min(step.path_points, p.points.length);
  ctx.lineWidth = 3; ctx.lineCap = "round";
  for (let i = 1; i < n; i++) {
    ctx.strokeStyle = p.colors[i];
    ctx.beginPath(); ctx.moveTo(p.points[i - 1][0], p.points[i - 1][1]);
    ctx.lineTo(p.points[i][0], p.points[i][1]); ctx.stroke();
  }
  ctx.fillStyle = "#d00";
  ctx.beginPath(); ctx.arc(p.goal[0], p.goal[1], 5, 0, 2 * Math.PI); ctx.fill();
  if (n > 0) {
    const r = p.points[n - 1];
    ctx.fillStyle = "#000"; ctx.beginPath(); ctx.arc(r[0], r[1], 4, 0, 2 * Math.PI); ctx.fill();
  }
}

function show(k) {
  current = Math.max(0, Math.min(steps.length - 1, k));
  const s = steps[current];
  slider.value = String(current + 1);
  document.getElementById("counter").textContent = (current + 1) + " / " + steps.length;
  document.getElementById("title").textContent = s.title;
  document.getElementById("map").src = s.image;
  const maptext = document.getElementById("maptext");
  maptext.hidden = !s.map_text;
  maptext.textContent = s.map_text || "";
  const body = document.querySelector("#candidates tbody");
  body.replaceChildren();
  for (const c of s.candidates) {
    const tr = document.createElement("tr");
    tr.dataset.label = c.label;
    if (c.label === s.choice) tr.classList.add("chosen");
    if (c.label === s.best) tr.classList.add("best");
    tr.append(text("td", c.label, "label"), text("td", c.kind));
    const cell = document.createElement("td");
    const bar = text("div", "", "bar");
    const fill = text("div", "", "fill");
    fill.style.width = (100 * (c.belief || 0)) + "%";
    bar.append(fill);
    if (c.belief !== null && c.mad !== null && c.mad > 0) {
      const mad = text("div", "", "mad");
      const lo = Math.max(0, c.belief - c.mad), hi = Math.min(1, c.belief + c.mad);
      mad.style.left = (100 * lo) + "%"; mad.style.width = (100 * (hi - lo)) + "%";
      bar.append(mad);
    }
    cell.append(bar);
    if (c.justifications.length) {
      const list = text("ul", "", "why");
      for (const j of c.justifications) list.append(text("li", j));
      cell.append(list);
    }
    tr.append(cell, text("td", fmt(c.belief, "", 3), "num"), text("td", fmt(c.mad, "", 3), "num"),
              text("td", fmt(c.true_route_m, " m", 1), "num"), text("td", fmt(c.regret_m, " m", 2), "num"));
    body.append(tr);
  }
  document.getElementById("fallback").textContent = s.fallback_reason ? "fallback: " + s.fallback_reason : "";
  document.getElementById("analysis").textContent = s.analysis ? "analysis: " + s.analysis : "";
  const facts = document.getElementById("facts");
  facts.replaceChildren();
  for (const [name, value] of [["decided by", s.source], ...s.facts]) {
    const tr = document.createElement("tr");
    tr.append(text("td", name), text("td", value));
    facts.append(tr);
  }
  drawPath(s);
  history.replaceState(null, "", "#" + (current + 1));
}

slider.addEventListener("input", () => show(Number(slider.value) - 1));
document.getElementById("prev").addEventListener("click", () => show(current - 1));
document.getElementById("next").addEventListener("click", () => show(current + 1));
document.addEventListener("keydown", (ev) => {
  if (ev.target === slider) return;  // the slider moves itself, and says so by "input"
  const to = {ArrowLeft: current - 1, ArrowRight: current + 1, Home: 0, End: steps.length - 1}[ev.key];
  if (to === undefined) return;
  ev.preventDefault();
  show(to);
});
if (page.path) {
  document.getElementById("pathbox").hidden = false;
  document.getElementById("vmax").textContent = page.path.max_speed.toFixed(1);
  pathImage = new Image();
  pathImage.onload = () => drawPath(steps[current]);
  pathImage.src = page.path.image;
}
const start = parseInt(location.hash.slice(1), 10);
show(Number.isFinite(start) ? start - 1 : 0);
</script>
</body></html>
"""
