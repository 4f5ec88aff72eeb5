"""The report of a benchmark folder: tables, the paper's Fig. 3, decision figures, an HTML page.

:func:`write_report` reads ``DIR/results.jsonl`` and the episode logs and writes
``DIR/report/``:

* ``summary.md`` and ``summary.csv``: one row per suite and planner
  (:mod:`vlmnav.bench.summary`);
* ``figures/paths-*.png``: for every start/goal pair, the paths of all trials of
  each planner on the true map, coloured by speed (the paper's Fig. 3); a figure
  that cannot be drawn is named, with its error, on the page instead
  (:attr:`ReportFiles.failed_figures`), and the rest of the report is still written;
* ``figures/decision-<id>-<k>.png`` for a chosen episode: each decision's map,
  beliefs and MAD (the grid-world view); the episode is replayed from its seed to
  recover the maps it saw, and the replay is checked against the logged decisions (a
  figure that cannot be drawn is named on the page, as above);
* ``viewer-<id>.html`` for that episode (else the first that made decisions and replays
  without asking a model): its decisions to step through (:mod:`vlmnav.bench.viewer`),
  linked from the page;
* ``index.html``: all of it on one page that opens from the disk, offline (the
  figures are files next to it, no script, no external resource).
"""

from __future__ import annotations

import datetime
import hashlib
import html
import json
import math
import platform
import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vlmnav.bench.runner import finished_rows
from vlmnav.bench.suite import world_fields
from vlmnav.bench.summary import (
    PAPER_OPTIMAL_M,
    PAPER_TABLE_I,
    SummaryRow,
    by_world_id,
    csv_text,
    markdown_table,
    mean_std_text,
    pair_key,
    summarize,
    table_cells,
)
from vlmnav.errors import VlmnavError
from vlmnav.settings import Settings

REPORT_DIR = "report"
FIGURES_DIR = "figures"


@dataclass
class ReportFiles:
    """What :func:`write_report` wrote (paths relative to the report folder where noted)."""

    folder: Path
    summary: list[SummaryRow]
    markdown: Path
    csv: Path
    html: Path
    path_figures: list[tuple[str, str]] = field(default_factory=list)
    decision_figures: list[tuple[str, str]] = field(default_factory=list)
    #: Path figures that raised while drawing: file name (not written) and what went wrong.
    failed_figures: list[tuple[str, str]] = field(default_factory=list)
    #: The decision viewer of one episode (file name), when one was written, and which episode.
    viewer: str | None = None
    viewer_caption: str = ""


def _slug(text: str, identity: Any = None) -> str:
    """A file-name-safe form of a label, made unique by a short hash of ``identity`` (default:
    the text itself): two labels that differ only where the name leaves characters out, in
    punctuation or in letters beyond ASCII, still get two names.

    >>> _slug("procedural:3:24x16 / pair#1")
    'procedural-3-24x16-pair-1-8017be6c'
    >>> _slug("my planner") == _slug("my-planner")
    False
    """
    digest = hashlib.sha256(json.dumps(text if identity is None else identity).encode()).hexdigest()[:8]
    readable = re.sub(r"[^A-Za-z0-9_.]+", "-", text).strip("-")
    return f"{readable}-{digest}" if readable else digest


def pair_groups(rows: list[dict[str, Any]]) -> dict[tuple, list[dict[str, Any]]]:
    """Rows grouped by suite, world, start and goal (:func:`~vlmnav.bench.summary.pair_key`),
    in the order they first appear."""
    by_id = by_world_id(rows)
    groups: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[pair_key(r, by_id)].append(r)
    return dict(groups)


def paper_reference_markdown() -> str:
    """The paper's Table I, to read beside the ``paper`` suite's rows."""
    lines = [
        "The paper's Table I (Gazebo, Willow Garage office, 15 trials each; "
        f"shortest path {PAPER_OPTIMAL_M} m):",
        "",
        "| planner | path length (m) |",
        "|---|---|",
    ]
    lines += [f"| {name} | {m:.1f} ± {s:.1f} |" for name, (m, s) in PAPER_TABLE_I.items()]
    return "\n".join(lines) + "\n"


def print_summary(summary: list[SummaryRow], console=None) -> None:
    """The summary as a rich table on the terminal."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    if console is None:
        console = Console()
        if not console.is_terminal:  # a pipe or a file: do not squeeze the table into 80 columns
            console = Console(width=200)
    header, cells = table_cells(summary)
    table = Table(title="vlmnav benchmark", show_lines=False)
    for i, h in enumerate(header):
        table.add_column(h, justify="left" if i < 2 else "right")
    for row in cells:
        table.add_row(*(escape(cell) for cell in row))  # a label's "[...]" is text, not rich markup
    console.print(table)


def write_report(
    out_dir: str | Path,
    episode: str | None = None,
    figures: bool = True,
) -> ReportFiles:
    """Write the report of a benchmark folder into ``out_dir/report``.

    Parameters
    ----------
    out_dir : path
        A folder written by :func:`vlmnav.bench.runner.run_specs`.
    episode : str, optional
        Id (or unique id prefix) of an episode whose decisions get a figure each.
    figures : bool
        Draw the path figures (off: tables only, much faster for big folders).

    Raises
    ------
    VlmnavError
        The folder has no results, or ``episode`` matches no episode or several.
    """
    out = Path(out_dir)
    rows = finished_rows(out)
    if not rows:
        raise VlmnavError(f"no results in {out / 'results.jsonl'}; run `vlmnav bench SUITE --out {out}` first")
    folder = out / REPORT_DIR
    (folder / FIGURES_DIR).mkdir(parents=True, exist_ok=True)
    summary = summarize(rows)
    files = ReportFiles(folder, summary, folder / "summary.md", folder / "summary.csv", folder / "index.html")

    markdown = markdown_table(summary)
    if any(r.suite == "paper" for r in summary):
        markdown += "\n" + paper_reference_markdown()
    files.markdown.write_text(markdown, encoding="utf-8")
    files.csv.write_text(csv_text(summary), encoding="utf-8")

    if figures:
        worlds = _WorldCache()
        for key, group in pair_groups(rows).items():
            by_planner: dict[str, list[dict[str, Any]]] = defaultdict(list)
            for r in group:
                by_planner[r.get("planner", "")].append(r)
            for planner, trials in by_planner.items():
                first = trials[0]
                # the pair's index only reads well: pairs inserted by a later run share them
                readable = f"{first.get('suite', '')}-{first.get('world', '')}-{first.get('pair', 0)}-{planner}"
                name = f"{FIGURES_DIR}/paths-{_slug(readable, [*key, planner])}.png"
                try:
                    caption = draw_trials(out, trials, worlds, folder / name)
                except Exception as exc:  # one bad figure (a broken log, say) loses only itself
                    (folder / name).unlink(missing_ok=True)  # no half-written or stale file
                    files.failed_figures.append((name, f"{_pair_title(first)} — {planner}: {_one_line(exc)}"))
                    continue
                if caption is not None:
                    files.path_figures.append((name, caption))
    # the decision viewer: of the episode asked for (with its figures), or else of the first
    # one that can be replayed without asking a model again
    row = find_episode(rows, episode) if episode is not None else (replayable_episode(rows) if figures else None)
    if row is not None:
        from vlmnav.bench.viewer import episode_page, page_html

        viewer = f"viewer-{_slug(str(row['id']))}.html"
        if episode is not None:  # asked for: a replay that fails says so
            decisions, replay = replay_decisions(row)
            files.decision_figures, failed = draw_decisions(
                row, decisions, replay, folder, f"{FIGURES_DIR}/decision-{row['id']}"
            )
            files.failed_figures += failed
        try:
            if episode is None:
                decisions, replay = replay_decisions(row)
            (folder / viewer).write_text(page_html(episode_page(row, decisions, replay)), encoding="utf-8")
            files.viewer, files.viewer_caption = viewer, _pair_title(row) + f" — {row['planner']}, episode {row['id']}"
        except Exception as exc:  # the viewer is one more view of the episode: the report stands without it
            files.failed_figures.append((viewer, f"episode {row['id']}: {_one_line(exc)}"))
    files.html.write_text(render_html(rows, files), encoding="utf-8")
    return files


class _WorldCache:
    """Worlds loaded once per report (a suite's pairs share their world), by map and by the
    settings the world depends on (the robot's radius, say: two worlds of a suite may share
    a map and differ in their robot)."""

    def __init__(self) -> None:
        self._worlds: dict[tuple[str, str], Any] = {}

    def get(self, row: dict[str, Any]):
        from vlmnav.sim.worlds import load_world

        settings = Settings.model_validate(row["settings"])
        key = (row["world_spec"], world_fields(settings))
        if key not in self._worlds:
            self._worlds[key] = load_world(row["world_spec"], settings)
        return self._worlds[key]


def _pair_title(row: dict[str, Any]) -> str:
    return f"{row.get('suite', '')} / {row.get('world', '')} / {row.get('pair_name', row.get('pair', ''))}"


def _one_line(exc: BaseException) -> str:
    """``"ValueError: first line of the message"``."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__


def draw_trials(out: Path, rows: list[dict[str, Any]], worlds: _WorldCache, file: Path) -> str | None:
    """The paths of ``rows`` (trials of one planner on one pair) on the true map, coloured by
    speed, with the shortest path dashed; the caption, or ``None`` when no trial has a log.

    The caption's numbers are the summary's (:func:`~vlmnav.bench.summary.summarize`), over
    the pair's trials: ``k/m reached`` counts every trial, errored ones included (``e err``);
    the length is the mean ± sample std over the trials that reached the goal; ``shortest``
    is the mean of those trials' own optima (``optimal_length_m``, from each trial's jittered
    start; over every trial that has one when none reached). The dashed line is the shortest
    path from the pair's nominal start, so named in the legend when the starts were jittered.
    """
    from vlmnav.sim.figures import save_path_figure
    from vlmnav.sim.results import load_episode_log
    from vlmnav.sim.worlds import optimal_path

    logged = [r for r in rows if r.get("log") and (out / r["log"]).is_file()]
    if not logged:
        return None
    episodes = [load_episode_log(out / r["log"]) for r in logged]
    first = logged[0]
    world = worlds.get(first)
    ok = [r for r in rows if r.get("success")]
    lengths = [float(r["path_length_m"]) for r in ok]
    errors = sum(1 for r in rows if r.get("error"))
    spread = mean_std_text(
        float(np.mean(lengths)) if lengths else None,
        float(np.std(lengths, ddof=1)) if len(lengths) > 1 else None,
        " m",
    )
    title = f"{first['planner']}: {len(ok)}/{len(rows)} reached" + (f" ({errors} err)" if errors else "") + f", {spread}"
    optima = [float(r["optimal_length_m"]) for r in (ok or rows) if r.get("optimal_length_m") is not None]
    if optima:
        title += f" (shortest {np.mean(optima):.1f} m)"
    jittered = any(
        e.start_actual is not None and not np.allclose(e.start_actual, e.start, rtol=0.0, atol=1e-9) for e in episodes
    )
    if episodes[0].optimal_xy and not jittered:
        best_xy = episodes[0].optimal_xy
    else:  # from the nominal start, or a log written before episodes kept their optimum
        best = optimal_path(world, first["start"], first["goal"])
        best_xy = None if best is None else best[0]
    save_path_figure(
        world.truth_2d,
        episodes,
        file,
        title=title,
        max_speed=Settings.model_validate(first["settings"]).motion.max_velocity,
        optimal_xy=best_xy,
        optimal_label="shortest path from the nominal start" if jittered else "shortest path",
    )
    return f"{_pair_title(first)} — {title}"


class _DecisionRecorder:
    """A simulated high-level planner that keeps every :class:`Decision` it returns
    (with its planning view, which episode logs leave out)."""

    high_level = True

    def __init__(self, planner) -> None:
        self.planner = planner
        self.name = planner.name
        self.scorer_name = planner.scorer_name
        self.decisions: list = []

    def decide(self, belief, robot_xy, goal_xy, exclude_xy=()):
        decision = self.planner.decide(belief, robot_xy, goal_xy, exclude_xy)
        self.decisions.append(decision)
        return decision


def replay_decisions(row: dict[str, Any]) -> tuple[list, Any]:
    """Run an episode again from its spec and seed; its decisions (with their views) and result.

    A VLM episode is replayed only when its settings name an answer cache
    (``vlm.cache_dir``): otherwise the model would be asked, and paid, again, and
    could answer differently.
    """
    from vlmnav.sim.episode import run_episode
    from vlmnav.sim.planners import make_sim_planner
    from vlmnav.sim.worlds import load_world

    settings = Settings.model_validate(row["settings"])
    if row.get("planner_name") == "vlm" and settings.vlm.cache_dir is None:
        raise VlmnavError(
            f"episode {row['id']} asked a VLM and its settings have no vlm.cache_dir: replaying it to "
            "draw its decisions would query the model again; benchmark with vlm.cache_dir set"
        )
    world = load_world(row["world_spec"], settings)
    planner = make_sim_planner(row["planner_name"], settings, world=world)
    if not planner.high_level:
        raise VlmnavError(f"episode {row['id']} is {row['planner']} alone: it makes no high-level decisions")
    recorder = _DecisionRecorder(planner)
    result = run_episode(world, row["start"], row["goal"], recorder, settings, row["seed"])
    return recorder.decisions, result


def draw_decisions(
    row: dict[str, Any], decisions: list, replay, folder: Path, stem: str
) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """One grid-world figure (map, beliefs, MAD) per scored decision of the episode of ``row``,
    replayed (``decisions`` and ``replay`` from :func:`replay_decisions`): file names and
    captions of those drawn, and file names and errors of those that could not be. The
    first caption says whether the replay matched the logged run."""
    from vlmnav.render.figure import decision_figure

    scored = [d for d in decisions if d.view is not None]
    same = math.isclose(replay.path_length_m, row.get("path_length_m") or 0.0, abs_tol=1e-6)
    out, failed = [], []
    for k, d in enumerate(scored, start=1):
        name = f"{stem}-{k:03d}.png"
        try:
            decision_figure(d.view, d.scores, folder / name)
        except Exception as exc:  # one figure that cannot be drawn loses only itself
            (folder / name).unlink(missing_ok=True)
            failed.append((name, f"episode {row['id']}, decision {k}/{len(scored)}: {_one_line(exc)}"))
            continue
        caption = f"decision {k}/{len(scored)}: {d.label or 'goal'} ({d.source})"
        if d.fallback_reason:
            caption += f", fallback: {d.fallback_reason}"
        if not out:  # the first figure drawn
            caption += (
                f" — episode {row['id']} replayed from seed {row['seed']}: "
                + ("same path as the logged run" if same else
                   f"path {replay.path_length_m:.1f} m vs {row.get('path_length_m') or 0:.1f} m logged "
                   "(decision latencies are measured, so a replay may drift)")
            )
        out.append((name, caption))
    return out, failed


def replayable_episode(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The first episode that made high-level decisions and can be replayed without asking a
    model again (a VLM's only with an answer cache); ``None`` when there is none."""
    for r in rows:
        if r.get("error") or not r.get("decisions") or r.get("planner_name") in (None, "dynus"):
            continue
        if r["planner_name"] == "vlm" and Settings.model_validate(r["settings"]).vlm.cache_dir is None:
            continue
        return r
    return None


def find_episode(rows: list[dict[str, Any]], prefix: str) -> dict[str, Any]:
    """The row whose id starts with ``prefix`` (exactly one)."""
    found = [r for r in rows if str(r.get("id", "")).startswith(prefix)]
    if len(found) != 1:
        what = "no episode" if not found else f"{len(found)} episodes"
        raise VlmnavError(f"{what} with an id starting with {prefix!r} (ids are in results.jsonl)")
    return found[0]


_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: right; }
th { background: #eee; } td.text, th.text { text-align: left; }
figure { display: inline-block; width: 47%; margin: 0.5em; vertical-align: top; }
figure img { width: 100%; border: 1px solid #ccc; }
figcaption { font-size: 0.85em; color: #555; }
.failed { color: #a00; }
"""

#: Columns of the per-episode table: header, row key, digits (None: text).
_EPISODE_COLUMNS = (
    ("id", "id", None), ("suite", "suite", None), ("world", "world", None), ("pair", "pair_name", None),
    ("trial", "trial", None), ("planner", "planner", None), ("success", "success", None),
    ("reason", "reason", None), ("path (m)", "path_length_m", 1), ("optimal (m)", "optimal_length_m", 1),
    ("ratio", "ratio", 3), ("travel (s)", "travel_time_s", 1), ("decisions", "decisions", 0),
    ("VLM calls", "vlm_calls", 0), ("wall (s)", "wall_time_s", 1),
)


def _html_table(header: list[str], cells: list[list[str]], table_id: str, text_columns: int,
                row_classes: list[str] | None = None) -> str:
    e = html.escape
    head = "".join(f'<th class="text">{e(h)}</th>' if i < text_columns else f"<th>{e(h)}</th>"
                   for i, h in enumerate(header))
    classes = row_classes or [""] * len(cells)
    body = "\n".join(
        (f'<tr class="{c}">' if c else "<tr>")
        + "".join(f'<td class="text">{e(x)}</td>' if i < text_columns else f"<td>{e(x)}</td>"
                  for i, x in enumerate(row)) + "</tr>"
        for row, c in zip(cells, classes, strict=True)
    )
    return f'<table id="{table_id}">\n<thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody>\n</table>'


def _episode_cells(rows: list[dict[str, Any]]) -> list[list[str]]:
    out = []
    for r in rows:
        line = []
        for _, key, digits in _EPISODE_COLUMNS:
            v = r.get(key)
            if v is None:
                line.append("–")
            elif digits is None:
                line.append(str(v))
            else:
                line.append(f"{float(v):.{digits}f}")
        out.append(line)
    return out


def _maps_used(rows: list[dict[str, Any]]) -> list[str]:
    """Attribution lines of the bundled maps the results use (their licenses ask for it)."""
    from vlmnav.maps.load import list_bundled_maps

    used = {r.get("world_spec") for r in rows}
    return [f"{m.name}: {m.attribution} — {m.license}" for m in list_bundled_maps() if m.name in used]


def render_html(rows: list[dict[str, Any]], files: ReportFiles) -> str:
    """The report page: summary, the paper's reference, path figures, decisions, episodes, maps."""
    e = html.escape
    header, cells = table_cells(files.summary)
    now = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    from vlmnav.bench.runner import default_jobs

    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8"><title>vlmnav benchmark report</title>',
        f"<style>{_CSS}</style></head><body>",
        "<h1>vlmnav benchmark report</h1>",
        f"<p>{len(rows)} episodes; report written {e(now)} on {e(platform.node())} "
        f"({e(platform.platform())}, {default_jobs()} cores, Python {e(platform.python_version())}).</p>",
        "<h2>Summary</h2>",
        "<p>Path length, travel time and ratio over the successful episodes (mean ± sample std); "
        "success and SPL over all. Excess removed: (Σ L<sub>dynus</sub> − Σ L) / "
        "(Σ L<sub>dynus</sub> − Σ L<sub>opt</sub>) over the episodes both solve, with its 95 % "
        "bootstrap interval over their pairs in square brackets (from 10 pairs) and their count in "
        "parentheses.</p>",
        _html_table(header, cells, "summary", 2),
    ]
    if any(r.suite == "paper" for r in files.summary):
        ref = [[name, f"{m:.1f} ± {s:.1f}"] for name, (m, s) in PAPER_TABLE_I.items()]
        parts += [
            f"<p>The paper's Table I (Gazebo, 15 trials each; shortest path {PAPER_OPTIMAL_M} m):</p>",
            _html_table(["planner", "path length (m)"], ref, "paper-reference", 1),
        ]
    if files.path_figures:
        parts.append("<h2>Paths of every trial, coloured by speed (the paper's Fig. 3)</h2>")
        parts += [
            f'<figure><img src="{e(name)}" alt="{e(caption)}"><figcaption>{e(caption)}</figcaption></figure>'
            for name, caption in files.path_figures
        ]
    if files.decision_figures:
        parts.append("<h2>Decisions of one episode</h2>")
        parts += [
            f'<figure><img src="{e(name)}" alt="{e(caption)}"><figcaption>{e(caption)}</figcaption></figure>'
            for name, caption in files.decision_figures
        ]
    if files.viewer:
        parts += [
            "<h2>Step through the decisions</h2>",
            f'<p><a href="{e(files.viewer)}">The decisions of {e(files.viewer_caption)}</a>, one at a time: the '
            "map each was made on, the candidates' beliefs, MAD and justifications, their regret on the true "
            "map, the path so far (<code>vlmnav view DIR --episode ID</code> for another episode).</p>",
        ]
    if files.failed_figures:
        parts.append('<h2 class="failed">Figures that could not be drawn</h2>')
        parts += ["<ul>", *(f'<li class="failed">{e(name)}: {e(why)}</li>' for name, why in files.failed_figures),
                  "</ul>"]
    episode_header = [h for h, _, _ in _EPISODE_COLUMNS]
    parts += [
        "<h2>Episodes</h2>",
        "<p>To draw one episode's decisions and step through them: <code>vlmnav report DIR --episode ID</code> "
        "or <code>vlmnav view DIR --episode ID</code>.</p>",
        _html_table(episode_header, _episode_cells(rows), "episodes", 8,
                    ["" if r.get("success") else "failed" for r in rows]),
    ]
    maps = _maps_used(rows)
    if maps:
        parts += ["<h2>Maps</h2>", "<ul>", *(f"<li>{e(m)}</li>" for m in maps), "</ul>"]
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
