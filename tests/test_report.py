"""Reports: the summary numbers (worked by hand), tables, figures and the HTML page."""

from __future__ import annotations

import csv
import io
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from vlmnav.bench.report import find_episode, write_report
from vlmnav.bench.runner import finished_rows, run_specs
from vlmnav.bench.suite import expand_suite, parse_suite
from vlmnav.bench.summary import (
    csv_text,
    excess_removed,
    excess_removed_interval,
    markdown_table,
    mean_length_reduction,
    summarize,
    table_cells,
)
from vlmnav.errors import VlmnavError


def _row(planner, trial, length, success=True, optimal=35.5, **extra):
    spl = optimal / max(length, optimal) if success else 0.0
    return {
        "suite": "paper", "world": "willow", "pair": 0, "trial": trial, "planner": planner,
        "planner_name": planner, "success": success, "path_length_m": length,
        "optimal_length_m": optimal, "ratio": length / optimal if success else None, "spl": spl,
        "travel_time_s": length + 2.0, "decisions": extra.pop("decisions", 0), "vlm_calls": 0,
        "cost_usd": 0.0, **extra,
    }


def test_a_model_without_a_price_makes_the_cost_unpriced_not_zero():
    rows = [
        _row("vlm", 0, 38.0, cost_usd=0.0108, input_tokens=3000, output_tokens=600),
        _row("vlm", 1, 37.0, cost_usd=0.0120, input_tokens=3100, output_tokens=700),
        _row("vlm-o3", 0, 38.0, cost_usd=None, input_tokens=3000, output_tokens=600),
        _row("vlm-o3", 1, 37.0, cost_usd=0.0, input_tokens=0, output_tokens=0),  # asked nothing
    ]
    priced, unpriced = summarize(rows)
    assert priced.cost_total_usd == pytest.approx(0.0228) and unpriced.cost_total_usd is None
    header, cells = table_cells([priced, unpriced])
    col = header.index("cost (USD)")
    assert [c[col] for c in cells] == ["0.02", "unpriced"]


ROWS = [
    _row("dynus", 0, 42.0), _row("dynus", 1, 44.0), _row("dynus", 2, 40.0),
    _row("offline", 0, 38.0, decisions=4, decision_latency_mean_s=0.02),
    _row("offline", 1, 36.0, decisions=6, decision_latency_mean_s=0.04),
    _row("offline", 2, 60.0, success=False, decisions=9, decision_latency_mean_s=0.03),
]


def test_summary_numbers_worked_by_hand():
    dyn, off = summarize(ROWS)
    # dynus: 42, 44, 40 -> mean 42, sample std sqrt((0 + 4 + 4) / 2) = 2
    assert (dyn.successes, dyn.episodes, dyn.path_mean_m, dyn.path_std_m) == (3, 3, 42.0, 2.0)
    assert dyn.excess_removed is None  # the baseline itself
    # offline: the failure is left out of lengths: 38, 36 -> 37 +- sqrt(2)
    assert (off.successes, off.success_rate) == (2, pytest.approx(2 / 3))
    assert off.path_mean_m == 37.0 and off.path_std_m == pytest.approx(math.sqrt(2))
    assert off.ratio_mean == pytest.approx((38 / 35.5 + 36 / 35.5) / 2)
    # SPL over all three: 35.5/38, 35.5/36, 0
    assert off.spl_mean == pytest.approx((35.5 / 38 + 35.5 / 36 + 0) / 3)
    assert off.decisions_mean == pytest.approx(19 / 3)
    assert off.latency_mean_s == pytest.approx(0.03)
    # excess removed over trials 0 and 1 (both solve):
    # dynus 42 + 44 = 86, offline 38 + 36 = 74, optimal 71 -> (86 - 74) / (86 - 71) = 0.8
    assert off.excess_removed == pytest.approx(0.8) and off.excess_pairs == 2


def test_excess_removed_matches_episodes_by_world_pair_and_trial():
    base = [_row("dynus", 0, 40.0), _row("dynus", 1, 50.0)]
    other = [_row("p", 1, 40.0)]  # only trial 1: (50 - 40) / (50 - 35.5)
    assert excess_removed(base, other) == (pytest.approx(10 / 14.5), 1)
    assert excess_removed(base, [_row("p", 5, 36.0)]) == (None, 0)
    worse = [_row("p", 0, 45.0)]
    assert excess_removed(base, worse)[0] == pytest.approx((40 - 45) / (40 - 35.5))


def test_excess_removed_matches_pairs_by_their_places_not_their_indices():
    # a run resumed after a pair was put before the first: the first run's baseline row
    # keeps index 0 for pair A, the second run writes pair B with index 0 and A with 1
    a = {"start": [1.0, 2.0], "goal": [30.0, 2.0]}
    b = {"start": [5.0, 5.0], "goal": [5.0, 40.0]}
    base = [_row("dynus", 0, 40.0, **a), _row("dynus", 0, 50.0, **b)]
    other = [_row("p", 0, 45.0, **b), {**_row("p", 0, 36.0, **a), "pair": 1}]
    # A: 40 against 36, B: 50 against 45; optimum 35.5 each: (90 - 81) / (90 - 71)
    assert excess_removed(base, other) == (pytest.approx(9 / 19), 2)


def test_excess_removed_matches_rows_without_a_world_id_by_the_worlds_name():
    # rows written before there was a world_id: the baseline's, beside new rows of another planner
    base = [_row("dynus", 0, 40.0), _row("dynus", 1, 50.0)]
    other = [_row("p", t, 38.0, world_id="willow") for t in (0, 1)]
    # (90 - 76) / (90 - 71)
    assert excess_removed(base, other) == (pytest.approx(14 / 19), 2)
    # with a world_id everywhere it is what counts, not the name
    renamed = [{**r, "world": "office", "world_id": "willow"} for r in base]
    assert excess_removed(renamed, other) == (pytest.approx(14 / 19), 2)
    assert excess_removed(renamed, [{**r, "world_id": "willow@1234abcd"} for r in other]) == (None, 0)


def _pair(planner, pair, length, trial=0, optimal=10.0):
    """A row of pair ``pair`` (its own start and goal) of world w."""
    return _row(planner, trial, length, optimal=optimal, world="w", pair=pair, start=[pair, 0.0], goal=[pair, 9.0])


def test_excess_removed_interval_resamples_the_pairs():
    # ten pairs, each 12 m for the baseline against a 10 m optimum (2 m excess each); the
    # other planner matches the baseline on nine and is optimal on pair 0, removing 2 of
    # the 20 m: 0.1. A resample holding pair 0 k times removes k / 10, k ~ Binomial(10, 0.1):
    # P(k = 0) = 0.35 > 2.5 %, so the low end is 0; P(k <= 2) = 0.93 < 97.5 % <= P(k <= 3)
    # = 0.987, so the high end is 0.3
    base = [_pair("dynus", p, 12.0) for p in range(10)]
    other = [_pair("p", 0, 10.0)] + [_pair("p", p, 12.0) for p in range(1, 10)]
    assert excess_removed(base, other) == (pytest.approx(0.1), 10)
    low, high = excess_removed_interval(base, other)
    assert (low, high) == (pytest.approx(0.0), pytest.approx(0.3))
    assert excess_removed_interval(base, other) == (low, high)  # seeded: the same rows, the same interval
    # fewer than ten pairs both solve: no interval
    assert excess_removed_interval(base[:9], other) is None
    # mean length: (12 * 10) against (10 + 12 * 9): 1 - 11.8 / 12
    assert mean_length_reduction(base, other) == pytest.approx(1 - 11.8 / 12)


def test_excess_removed_interval_does_not_depend_on_the_order_of_the_rows():
    # results arrive as episodes finish: the same rows in another order, the same interval
    lengths = [14.0, 11.0, 12.5, 10.5, 13.0, 11.5, 12.0, 15.0, 10.0, 11.0, 12.0, 16.0]
    base = [_pair("dynus", p, 13.0) for p in range(12)]
    other = [_pair("p", p, length) for p, length in enumerate(lengths)]
    interval = excess_removed_interval(base, other)
    assert interval is not None and interval[0] < interval[1]
    shuffled = [other[i] for i in np.random.default_rng(1).permutation(len(other))]
    assert excess_removed_interval(base[::-1], shuffled) == interval


def test_excess_removed_interval_resamples_a_pairs_trials_together():
    # five trials of each of twelve pairs: the ratio and its interval are those of one
    # episode per pair whose lengths are the sums of its five
    rng = np.random.default_rng(3)
    base_lengths, other_lengths = rng.uniform(11, 16, (12, 5)), rng.uniform(10, 15, (12, 5))
    base = [_pair("dynus", p, float(base_lengths[p, t]), trial=t) for p in range(12) for t in range(5)]
    other = [_pair("p", p, float(other_lengths[p, t]), trial=t) for p in range(12) for t in range(5)]
    summed_base = [_pair("dynus", p, float(base_lengths[p].sum()), optimal=50.0) for p in range(12)]
    summed_other = [_pair("p", p, float(other_lengths[p].sum()), optimal=50.0) for p in range(12)]
    assert excess_removed(base, other)[0] == pytest.approx(excess_removed(summed_base, summed_other)[0])
    assert excess_removed_interval(base, other) == pytest.approx(excess_removed_interval(summed_base, summed_other))
    # fifteen trials of two pairs are two pairs: too few for an interval
    two = [(p, t) for p in range(2) for t in range(15)]
    assert excess_removed_interval(
        [_pair("dynus", p, 12.0, trial=t) for p, t in two],
        [_pair("p", p, 10.5 if p == 0 else 12.5, trial=t) for p, t in two],
    ) is None


def test_an_interval_leaves_out_resamples_without_a_baseline_excess():
    # the baseline has excess on 4 of 12 pairs, the other halves it: a resample that draws
    # none of the 4 (P = (8/12)^12 = 0.8 %) has no ratio; the rest all give 0.5
    base = [_pair("dynus", p, 12.0 if p < 4 else 10.0) for p in range(12)]
    other = [_pair("p", p, 11.0 if p < 4 else 10.0) for p in range(12)]
    assert excess_removed(base, other) == (pytest.approx(0.5), 12)
    assert excess_removed_interval(base, other) == (pytest.approx(0.5), pytest.approx(0.5))


def test_rows_without_start_and_goal_are_matched_by_their_pair_index():
    def rows(lengths):
        return [{"world": "w", "pair": i, "trial": 0, "success": True, "path_length_m": length,
                 "optimal_length_m": 10.0} for i, length in enumerate(lengths)]

    # identical planners remove nothing (matched on one key, every row would meet the last)
    assert excess_removed(rows([20.0, 12.0]), rows([20.0, 12.0])) == (pytest.approx(0.0), 2)


def test_summary_table_shows_the_interval():
    base = [_pair("dynus", p, 12.0) for p in range(10)]
    other = [_pair("p", 0, 10.0)] + [_pair("p", p, 12.0) for p in range(1, 10)]
    dyn, mine = summarize(base + other)
    assert (mine.excess_removed_low, mine.excess_removed_high) == (pytest.approx(0.0), pytest.approx(0.3))
    assert dyn.excess_removed_low is None
    assert markdown_table([dyn, mine]).splitlines()[3].endswith("| 10 % [0, 30] (10) |")


def test_markdown_and_csv_tables():
    summary = summarize(ROWS)
    lines = markdown_table(summary).splitlines()
    assert lines[0].startswith("| suite | planner | success | path length (m) |")
    assert lines[2].startswith("| paper | dynus | 3/3 | 42.0 ± 2.0 | 35.5 |")
    assert lines[3].startswith("| paper | offline | 2/3 | 37.0 ± 1.4 | 35.5 |")
    assert lines[3].endswith("| 80 % (2) |")
    table = list(csv.DictReader(io.StringIO(csv_text(summary))))
    assert [r["planner"] for r in table] == ["dynus", "offline"]
    assert float(table[1]["excess_removed"]) == pytest.approx(0.8)
    assert table[0]["excess_removed"] == ""


def test_errors_count_as_failures():
    rows = ROWS[:3] + [{"suite": "paper", "world": "willow", "pair": 0, "trial": 0, "planner": "x",
                        "planner_name": "offline", "success": False, "reason": "error: boom", "error": "tb"}]
    x = summarize(rows)[1]
    assert (x.episodes, x.successes, x.errors, x.spl_mean, x.path_mean_m) == (1, 0, 1, 0.0, None)
    assert "0/1 (1 err)" in markdown_table([x])


# ---------------------------------------------------------------- a real run

SMALL = """
name: small
trials: 1
settings: {sim: {start_jitter_m: 0.3}, planner: {blocking: true}}
worlds:
  - procedural: {seed: 3, width_m: 24, height_m: 16}
    sample: {count: 1, seed: 0, min_geodesic_m: 10, min_detour_ratio: 1.3}
planners: [dynus, offline]
"""


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("small")
    run_specs(expand_suite(parse_suite(SMALL)), out, jobs=2, progress=False)
    return out


def test_report_files_figures_and_replayed_decisions(small_run: Path):
    rows = finished_rows(small_run)
    offline = next(r for r in rows if r["planner"] == "offline")
    files = write_report(small_run, episode=offline["id"][:6])
    assert files.markdown.read_text().count("\n") == 4  # header, rule, two planners
    # readable, and made unique by a hash of the pair and the planner
    assert [re.sub("-[0-9a-f]{8}[.]png$", ".png", name) for name, _ in files.path_figures] == [
        "figures/paths-small-procedural-3-24x16-0-dynus.png",
        "figures/paths-small-procedural-3-24x16-0-offline.png",
    ]
    for name, _ in files.path_figures + files.decision_figures:
        assert (files.folder / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # one figure per scored decision (a "direct" drive to the goal asks no scorer)
    from vlmnav.sim.results import load_episode_log

    log = load_episode_log(small_run / offline["log"])
    scored = sum(1 for d in log.decision_log if d["source"] != "direct")
    assert len(files.decision_figures) == scored >= 1
    assert "same path as the logged run" in files.decision_figures[0][1]
    # and the page to step through them, linked
    assert files.viewer is not None and (files.folder / files.viewer).read_text().count('"path_points"') == scored
    page = files.html.read_text()
    assert f'<a href="{files.viewer}">' in page
    # without --episode, the viewer of the first episode that decided; none for tables only
    plain = write_report(small_run)
    assert plain.decision_figures == [] and plain.viewer == files.viewer and offline["id"] in plain.viewer_caption
    assert f'<a href="{plain.viewer}">' in plain.html.read_text()
    assert write_report(small_run, figures=False).viewer is None
    assert page.count("<img ") == 2 + scored
    # offline: no script, no external resource
    assert "<script" not in page and not re.search(r"""(src|href)=["']?(https?:)?//""", page)


def test_report_errors(small_run: Path, tmp_path: Path):
    rows = finished_rows(small_run)
    dynus = next(r for r in rows if r["planner"] == "dynus")
    with pytest.raises(VlmnavError, match="dynus alone: it makes no high-level decisions"):
        write_report(small_run, episode=dynus["id"], figures=False)
    with pytest.raises(VlmnavError, match="no episode with an id starting with 'zz'"):
        find_episode(rows, "zz")
    with pytest.raises(VlmnavError, match="no results in"):
        write_report(tmp_path)


def test_cli_report_and_bench_errors(small_run: Path, tmp_path: Path, capsys):
    from vlmnav.cli.main import main

    assert main(["report", str(small_run), "--no-figures"]) == 0
    captured = capsys.readouterr()
    assert "small" in captured.out and "offline" in captured.out and "index.html" in captured.err
    assert main(["report", str(tmp_path)]) == 2
    assert "no results in" in capsys.readouterr().err
    assert main(["bench", "nonexistent-suite", "--out", str(tmp_path)]) == 2
    assert "built-in suites: dev-maps, paper, procedural, willow-routes" in capsys.readouterr().err


def test_printed_summary_keeps_brackets_in_labels():
    from rich.console import Console

    from vlmnav.bench.report import print_summary

    rows = ROWS[:3] + [
        {**r, "planner": label} for label in ("vlm [gpt-4.1]", "offline[bold]") for r in ROWS[3:]
    ]
    buffer = io.StringIO()
    print_summary(summarize(rows), console=Console(file=buffer, width=250))
    cells = [line.split("│")[2].strip() for line in buffer.getvalue().splitlines() if line.startswith("│")]
    assert cells == ["dynus", "vlm [gpt-4.1] (offline)", "offline[bold] (offline)"]


# ---------------------------------------------------------------- runs that change between calls

# three routes through procedural:3:24x16 and their shortest paths for the default 0.3 m robot,
# worked out with vlmnav.sim.worlds.optimal_path: A 7.57 m, B 10.56 m, C 16.88 m; for a 0.5 m
# robot A is 7.84 m (it has to keep further from the corners)
ROUTES = {
    "A": "{name: A, start: [9.95, 8.15], goal: [5.05, 4.25]}",
    "B": "{name: B, start: [13.25, 8.05], goal: [5.65, 4.45]}",
    "C": "{name: C, start: [4.95, 4.95], goal: [18.65, 5.75]}",
}
def routes_suite(worlds: dict[str, str], planners: str = "[dynus]") -> str:
    """A suite of worlds on procedural:3:24x16, by name and the letters of their routes."""
    lines = [
        f"  - {{procedural: {{seed: 3, width_m: 24, height_m: 16}}, name: '{name}', "
        f"pairs: [{', '.join(ROUTES[r] for r in routes)}]}}\n"
        for name, routes in worlds.items()
    ]
    return "name: routes\nsettings: {planner: {blocking: true}}\nworlds:\n" + "".join(lines) + f"planners: {planners}\n"


def run_suite(text: str, out: Path) -> None:
    run_specs(expand_suite(parse_suite(text)), out, jobs=2, progress=False)


def test_path_figures_keep_a_pair_apart_from_one_inserted_before_it(tmp_path: Path):
    run_suite(routes_suite({"office": "AB"}), tmp_path)
    run_suite(routes_suite({"office": "CAB"}), tmp_path)  # C takes index 0, A's index in the first run
    assert sorted((r["pair_name"], r["pair"]) for r in finished_rows(tmp_path)) == [("A", 0), ("B", 1), ("C", 0)]
    files = write_report(tmp_path)
    captions = sorted(caption for _, caption in files.path_figures)
    assert len(captions) == 3 and len({name for name, _ in files.path_figures}) == 3
    shortest = {r["pair_name"]: f"{r['optimal_length_m']:.1f}" for r in finished_rows(tmp_path)}
    assert len(set(shortest.values())) == 3  # each figure's own pair shows
    for caption, pair in zip(captions, "ABC", strict=True):
        assert caption.startswith(f"routes / office / {pair} — dynus: 1/1 reached")
        assert caption.endswith(f"(shortest {shortest[pair]} m)")


def test_figure_files_differ_for_names_that_only_differ_outside_ascii_letters(tmp_path: Path):
    labels = "[{name: dynus, label: 'my planner'}, {name: dynus, label: 'my-planner'}]"
    run_suite(routes_suite({"办公室": "A", "实验室": "B"}, labels), tmp_path)
    files = write_report(tmp_path)
    assert len(files.path_figures) == 4
    drawn = sorted(p.name for p in (files.folder / "figures").glob("paths-*.png"))
    assert len(drawn) == 4 and sorted(Path(name).name for name, _ in files.path_figures) == drawn
    assert len({caption for _, caption in files.path_figures}) == 4


def test_excess_removed_matches_the_episodes_of_a_renamed_world(tmp_path: Path):
    run_suite(SMALL.replace("[dynus, offline]", "[dynus]"), tmp_path)
    renamed = SMALL.replace("  - procedural:", "  - name: office\n    procedural:")
    run_specs(expand_suite(parse_suite(renamed)), tmp_path, jobs=2, progress=False)
    rows = finished_rows(tmp_path)
    # the same episode ids for dynus: the world's name is not part of them
    assert sorted((r["planner"], r["world"]) for r in rows) == [("dynus", "procedural:3:24x16"), ("offline", "office")]
    base = next(r for r in rows if r["planner"] == "dynus")
    other = next(r for r in rows if r["planner"] == "offline")
    assert (base["seed"], base["start"], base["goal"]) == (other["seed"], other["start"], other["goal"])
    offline = {s.planner: s for s in summarize(rows)}["offline"]
    assert offline.excess_pairs == 1
    excess = base["path_length_m"] - base["optimal_length_m"]
    if excess > 1e-9:
        assert offline.excess_removed == pytest.approx((base["path_length_m"] - other["path_length_m"]) / excess)
    else:  # the baseline drove the optimum: no excess to remove
        assert offline.excess_removed is None


TWO_ROBOTS = routes_suite({"thin": "A", "wide": "A"}, "[dynus, offline]").replace(
    "name: 'wide', ", "name: 'wide', settings: {robot: {radius_m: 0.5}}, "
)


@pytest.fixture(scope="module")
def two_robots_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robots")
    run_suite(TWO_ROBOTS, out)
    return out


def test_two_worlds_on_one_map_with_other_robots_are_matched_apart(two_robots_run: Path):
    rows = finished_rows(two_robots_run)
    radius = {r["world"]: r["settings"]["robot"]["radius_m"] for r in rows}
    assert radius == {"thin": 0.3, "wide": 0.5}
    # each world's offline episode against its own dynus episode
    length = {(r["world"], r["planner"]): r["path_length_m"] for r in rows}
    optimal = {r["world"]: r["optimal_length_m"] for r in rows}
    base = length["thin", "dynus"] + length["wide", "dynus"]
    expected = (base - length["thin", "offline"] - length["wide", "offline"]) / (base - optimal["thin"] - optimal["wide"])
    offline = {s.planner: s for s in summarize(rows)}["offline"]
    assert (offline.excess_removed, offline.excess_pairs) == (pytest.approx(expected), 2)


def test_path_figures_draw_the_shortest_path_of_each_worlds_robot(two_robots_run: Path):
    files = write_report(two_robots_run)
    shortest = {caption.split(" / ")[1]: caption.rsplit("(shortest ", 1)[1] for _, caption in files.path_figures}
    optimal = {r["world"]: r["optimal_length_m"] for r in finished_rows(two_robots_run)}
    assert shortest == {world: f"{length:.1f} m)" for world, length in optimal.items()}
    # the wider robot keeps farther from the walls: 7.5 and 7.7 m
    assert optimal == {"thin": pytest.approx(7.50, abs=0.02), "wide": pytest.approx(7.74, abs=0.02)}


def test_path_figures_draw_the_logged_optimum_without_searching_again(two_robots_run, tmp_path, monkeypatch):
    import vlmnav.sim.figures
    import vlmnav.sim.worlds
    from vlmnav.sim.results import load_episode_log

    def no_search(*args, **kwargs):
        raise AssertionError("the report searched for an optimum its logs hold")

    drawn = []
    save = vlmnav.sim.figures.save_path_figure
    monkeypatch.setattr(vlmnav.sim.worlds, "optimal_path", no_search)
    monkeypatch.setattr(
        vlmnav.sim.figures, "save_path_figure", lambda *a, **k: drawn.append(k["optimal_xy"]) or save(*a, **k)
    )
    out = tmp_path / "run"
    shutil.copytree(two_robots_run, out)  # no start jitter: each log's optimum is the pair's
    files = write_report(out)
    assert not files.failed_figures and len(files.path_figures) == len(drawn) == 4
    logged = {(r["world"], r["planner"]): load_episode_log(out / r["log"]).optimal_xy for r in finished_rows(out)}
    assert sorted(map(str, drawn)) == sorted(map(str, logged.values()))
    assert logged["thin", "dynus"] != logged["wide", "dynus"] and len(logged["thin", "dynus"]) >= 2



# ---------------------------------------------------------------- labels, failures, jittered starts


def test_markdown_summary_keeps_labels_with_markup_line_breaks_or_html_literal():
    label = "vlm <b>gpt</b>\n*$2* | [x]"
    rows = [{**r, "planner": label} for r in ROWS[3:]]
    lines = markdown_table(summarize(rows)).splitlines()
    assert len(lines) == 3  # header, rule, one row: the line break did not end the row
    cells = re.split(r"(?<!\\)\|", lines[2])[1:-1]  # the table's own, unescaped, pipes
    assert len(cells) == len(lines[0].split("|")) - 2
    assert cells[1].strip() == r"vlm \<b\>gpt\</b\> \*\$2\* \| \[x\] (offline)"
    assert "<" not in lines[2].replace(r"\<", "")  # no raw tag


def test_titles_with_dollars_are_drawn_as_text_not_mathtext():
    import io as _io

    from vlmnav.candidates.view import build_planning_view
    from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D
    from vlmnav.render.figure import decision_figure
    from vlmnav.scoring.base import CandidateScore
    from vlmnav.sim.figures import path_figure
    from vlmnav.sim.results import EpisodeResult

    grid = Grid2D(np.full((50, 30), FREE, np.uint8), 0.1)
    r = EpisodeResult("dynus", "demo", (0.5, 0.5), (4.5, 2.5), 0, True, "goal reached",
                      trajectory={"t": [0, 1, 2], "xy": [[0.5, 0.5], [2, 1.5], [4.5, 2.5]], "speed": [0.0, 1.0, 0.0]})
    # "cost_$x^$" is malformed mathtext: savefig raised ValueError on it
    for title in ("vlm gpt-4.1 ($2 in, $8 out)", "price $1.5_$2", "cost_$x^$"):
        fig = path_figure(grid, [r], title=title, optimal_xy=np.array([[0.5, 0.5], [4.5, 2.5]]))
        fig.savefig(_io.BytesIO(), format="png")
        ax = fig.axes[0]
        assert ax.get_title() == title and not ax.title.get_parse_math()
    # the legend too, with the dashed line's name given
    fig = path_figure(grid, [r], optimal_xy=np.array([[0.5, 0.5], [4.5, 2.5]]), optimal_label="from $a_$")
    fig.savefig(_io.BytesIO(), format="png")
    legend = fig.axes[0].get_legend().get_texts()
    assert [t.get_text() for t in legend] == ["from $a_$", "start", "goal"]
    assert not any(t.get_parse_math() for t in legend)
    s = np.full((200, 40), UNKNOWN, np.uint8)
    s[:100, 5:35] = FREE
    view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
    fig = decision_figure(view, [CandidateScore(view.labels[0], belief=1.0, mad=0.0)])
    drawn = [t for ax in fig.axes for t in ax.texts] + [fig._suptitle]
    assert drawn and not any(t.get_parse_math() for t in drawn)


def test_a_figure_that_fails_is_named_in_the_report_and_the_rest_is_written(small_run: Path, tmp_path: Path, capsys):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(small_run, out, ignore=shutil.ignore_patterns("report"))
    rows = finished_rows(out)
    broken = next(r for r in rows if r["planner"] == "dynus")
    (out / broken["log"]).write_text("{not json")  # a torn episode log
    files = write_report(out)
    assert [c.split(" — ")[1].split(":")[0] for _, c in files.path_figures] == ["offline"]
    [(name, why)] = files.failed_figures
    assert re.fullmatch(r"figures/paths-small-procedural-3-24x16-0-dynus-[0-9a-f]{8}[.]png", name)
    assert why.startswith(f"small / {broken['world']} / {broken['pair_name']} — dynus: VlmnavError: episode log")
    assert why.endswith("is not valid JSON: Expecting property name enclosed in double quotes: line 1 column 2 (char 1)")
    assert not (files.folder / name).exists()
    page = files.html.read_text()
    assert "Figures that could not be drawn" in page and name in page and page.count("<img ") == 1
    assert files.markdown.read_text().count("\n") == 4  # the tables are all there
    from vlmnav.cli.main import main

    assert main(["report", str(out)]) == 0
    assert f"figure {name} not drawn: small / " in capsys.readouterr().err


def test_a_decision_figure_that_fails_is_named_and_the_others_are_drawn(small_run: Path, tmp_path: Path, monkeypatch):
    import shutil

    from vlmnav.render import figure

    out = tmp_path / "run"
    shutil.copytree(small_run, out, ignore=shutil.ignore_patterns("report"))
    offline = next(r for r in finished_rows(out) if r["planner"] == "offline")
    draw, calls = figure.decision_figure, []

    def first_fails(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise ValueError("cannot draw this one")
        return draw(*args, **kwargs)

    monkeypatch.setattr(figure, "decision_figure", first_fails)
    files = write_report(out, episode=offline["id"], figures=False)
    [(name, why)] = files.failed_figures
    assert name == f"figures/decision-{offline['id']}-001.png" and not (files.folder / name).exists()
    assert why == f"episode {offline['id']}, decision 1/{len(calls)}: ValueError: cannot draw this one"
    assert [n for n, _ in files.decision_figures] == [
        f"figures/decision-{offline['id']}-{k:03d}.png" for k in range(2, len(calls) + 1)
    ]
    assert len(calls) >= 2  # the replay's check goes with the first figure drawn
    assert "same path as the logged run" in files.decision_figures[0][1]
    assert name in files.html.read_text()


JITTERED = """
name: jit
trials: 4
settings: {sim: {start_jitter_m: 0.5}, planner: {blocking: true}}
worlds:
  - procedural: {seed: 3, width_m: 24, height_m: 16}
    pairs: [{name: B, start: [13.25, 8.05], goal: [5.65, 4.45]}]
planners: [dynus]
"""


def test_path_caption_states_the_summary_over_every_trial_of_jittered_starts(tmp_path: Path):
    import statistics

    from vlmnav.bench.runner import error_row
    from vlmnav.bench.store import dumps_line
    from vlmnav.sim.worlds import load_world, optimal_path

    specs = expand_suite(parse_suite(JITTERED))
    run_specs(specs[:3], tmp_path, jobs=1, progress=False)
    # the fourth trial raised: the row the runner writes for it
    with open(tmp_path / "results.jsonl", "ab") as f:
        f.write(dumps_line(error_row(specs[3], RuntimeError("boom"), 0.5)))
    rows = finished_rows(tmp_path)
    assert [r.get("error") is not None for r in rows] == [False, False, False, True]
    ok = rows[:3]
    assert all(r["success"] for r in ok)
    world = load_world("procedural:3:24x16")
    # each trial's shortest path from where its robot really began
    optima = [optimal_path(world, r["start_actual"], r["goal"])[1] for r in ok]
    nominal = optimal_path(world, [13.25, 8.05], [5.65, 4.45])[1]
    assert f"{statistics.mean(optima):.1f}" != f"{nominal:.1f}"  # the jitter shows at 0.1 m
    lengths = [r["path_length_m"] for r in ok]
    files = write_report(tmp_path)
    [(_, caption)] = files.path_figures
    assert caption == (
        f"jit / procedural:3:24x16 / B — dynus: 3/4 reached (1 err), "
        f"{statistics.mean(lengths):.1f} ± {statistics.stdev(lengths):.1f} m "
        f"(shortest {statistics.mean(optima):.1f} m)"
    )
    # the summary's row says the same
    cells = dict(zip(*(lambda h, c: (h, c[0]))(*table_cells(files.summary)), strict=True))
    assert cells["success"] == "3/4 (1 err)" and caption.endswith(f"(shortest {cells['optimal (m)']} m)")


def test_a_path_figure_keeps_the_optimum_in_view():
    from vlmnav.maps.grid import FREE, Grid2D
    from vlmnav.sim.figures import path_figure
    from vlmnav.sim.results import EpisodeResult

    grid = Grid2D(np.full((400, 400), FREE, np.uint8), 0.1)  # 40 x 40 m
    # a robot that stopped after 4 m of a way whose optimum swings out to x = 30
    episode = EpisodeResult(
        planner="dynus", world="w", start=(5.0, 5.0), goal=(10.0, 5.0), seed=0, success=False, reason="stuck",
        trajectory={"t": [0.0, 4.0], "xy": [[5.0, 5.0], [9.0, 5.0]], "speed": [0.0, 1.0]},
    )
    figure = path_figure(grid, [episode], optimal_xy=[[5.0, 5.0], [30.0, 20.0], [10.0, 5.0]], crop_margin_m=2.0)
    ax = figure.axes[0]
    assert ax.get_xlim() == pytest.approx((3.0, 32.0)) and ax.get_ylim() == pytest.approx((3.0, 22.0))


def test_the_report_views_an_episode_it_can_replay_without_asking_a_model():
    from vlmnav.bench.report import replayable_episode
    from vlmnav.settings import Settings

    plain = Settings().model_dump(mode="json")
    cached = Settings().updated(vlm={"cache_dir": "answers"}).model_dump(mode="json")
    rows = [
        {"id": "a", "planner_name": "dynus", "decisions": 0, "settings": plain},
        {"id": "b", "planner_name": "vlm", "decisions": 4, "settings": plain},  # would ask the model again
        {"id": "c", "planner_name": "offline", "decisions": 3, "settings": plain, "error": "boom"},
        {"id": "d", "planner_name": "vlm", "decisions": 4, "settings": cached},
        {"id": "e", "planner_name": "offline", "decisions": 3, "settings": plain},
    ]
    assert replayable_episode(rows)["id"] == "d"
    assert replayable_episode(rows[:3]) is None


def test_a_viewer_that_cannot_be_made_is_named_and_the_report_stands(small_run: Path, tmp_path: Path):
    import json
    import shutil

    out = tmp_path / "run"
    shutil.copytree(small_run, out, ignore=shutil.ignore_patterns("report"))
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    for r in rows:
        if r["planner"] == "offline":
            r["world_spec"] = "no-such-map"  # its replay cannot load the world
    (out / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    files = write_report(out)
    assert files.viewer is None and files.html.is_file()
    assert any(name.startswith("viewer-") and "no-such-map" in why for name, why in files.failed_figures)
