"""The numbers of a benchmark: one summary row per suite and planner, and the excess removed.

Path length, the optimal length, travel time and ratio to the optimum are
averaged over the *successful* episodes, as the paper's Table I reports lengths
of trials that reached the goal (so the optimal column is comparable with the
path column); success and SPL over all episodes (an error counts as a
failure). Standard deviations are sample standard deviations (``ddof=1``).

The excess removal ratio of a planner ``p`` against the DYNUS-like baseline is

    (sum L_dynus - sum L_p) / (sum L_dynus - sum L_opt)

over the episodes both solve, matched by world (its ``world_id``, kept when the
world is renamed), start, goal and trial (the same seed, so the same jittered
start and sensor noise): 1 when ``p`` is optimal, 0 when it
does no better than the baseline, negative when it does worse. Beside it, a 95 %
bootstrap interval over their pairs, each with all its trials (:func:`excess_removed_interval`).

>>> rows = [
...     {"suite": "s", "world": "w", "pair": 0, "trial": 0, "planner": p, "planner_name": p,
...      "success": True, "path_length_m": L, "optimal_length_m": 10.0, "spl": 10.0 / L}
...     for p, L in [("dynus", 14.0), ("offline", 11.0)]
... ]
>>> [(r.planner, r.excess_removed) for r in summarize(rows)]     # (14 - 11) / (14 - 10)
[('dynus', None), ('offline', 0.75)]
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: The paper's Table I (Willow Garage office, 15 trials each): path length mean and std, metres.
PAPER_TABLE_I = {"DYNUS": (42.0, 3.2), "DYNUS + GPT-4.1": (37.9, 3.8)}
#: The shortest path of the paper's route with 0.3 m inflation (maps/willow_garage_office3d/README.md).
PAPER_OPTIMAL_M = 35.5

BASELINE = "dynus"


@dataclass
class SummaryRow:
    """One planner of one suite (see the module docstring for what averages over what)."""

    suite: str
    planner: str
    planner_name: str
    episodes: int
    successes: int
    errors: int
    success_rate: float
    path_mean_m: float | None
    path_std_m: float | None
    optimal_mean_m: float | None
    ratio_mean: float | None
    spl_mean: float
    travel_time_mean_s: float | None
    decisions_mean: float
    vlm_calls_mean: float
    latency_mean_s: float | None
    wait_time_mean_s: float
    tokens_total: int
    cost_total_usd: float | None
    excess_removed: float | None
    excess_pairs: int
    excess_removed_low: float | None = None
    excess_removed_high: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _values(rows: Iterable[dict[str, Any]], key: str) -> list[float]:
    out = []
    for r in rows:
        v = r.get(key)
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
            out.append(float(v))
    return out


def _total_cost(rows: list[dict[str, Any]]) -> float | None:
    """The rows' summed cost, ``None`` when one of them spent tokens at no known price."""
    if any(r.get("cost_usd") is None and (r.get("input_tokens") or r.get("output_tokens")) for r in rows):
        return None
    return float(sum(_values(rows, "cost_usd")))


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _std(values: list[float]) -> float | None:
    """The sample standard deviation; ``None`` for fewer than two values (undefined)."""
    return float(np.std(values, ddof=1)) if len(values) > 1 else None


def mean_std_text(mean: float | None, std: float | None, unit: str = "") -> str:
    """``"12.3 ± 1.2"``, ``"12.3"`` with no spread (one value), ``"–"`` with no mean.

    >>> mean_std_text(12.34, 1.23, " m"), mean_std_text(12.34, None), mean_std_text(None, None)
    ('12.3 ± 1.2 m', '12.3', '–')
    """
    if mean is None:
        return "–"
    return f"{mean:.1f}{unit}" if std is None else f"{mean:.1f} ± {std:.1f}{unit}"


def by_world_id(rows: Iterable[dict[str, Any]]) -> bool:
    """Whether rows can tell their worlds by ``world_id`` (a renamed world keeps it): only when
    every row has one; rows written before there was one have only the world's name."""
    return all("world_id" in r for r in rows)


def pair_key(row: dict[str, Any], by_id: bool) -> tuple:
    """The suite, world, start and goal of a row: its start/goal pair, whatever its index.

    The world is its ``world_id`` (``by_id``, see :func:`by_world_id`) or its name. The pair
    is its start and goal, not its index: a run resumed after pairs were added or reordered
    keeps the rows of the first with their old indices. A row with neither (made by hand,
    say) is known by its pair index.
    """
    world = row.get("world_id" if by_id else "world")
    if row.get("start") is None and row.get("goal") is None:
        return (row.get("suite"), world, "pair", row.get("pair"))
    start, goal = row.get("start") or (), row.get("goal") or ()
    return (row.get("suite"), world, tuple(start), tuple(goal))


def _episode_key(row: dict[str, Any], by_id: bool) -> tuple:
    return (*pair_key(row, by_id), row.get("trial"))


def _matched(baseline: list[dict[str, Any]], other: list[dict[str, Any]]) -> list[tuple[tuple, dict, dict]]:
    """``(episode key, baseline row, other row)`` of the episodes both solve, in key order."""
    by_id = by_world_id(baseline + other)
    solved = {_episode_key(r, by_id): r for r in baseline if r.get("success") and r.get("optimal_length_m")}
    both = [(k, solved[k], r) for r in other if r.get("success") and (k := _episode_key(r, by_id)) in solved]
    both.sort(key=lambda item: tuple(str(v) for v in item[0]))
    return both


def solved_by_both(baseline: list[dict[str, Any]], other: list[dict[str, Any]]) -> np.ndarray:
    """Path lengths of the episodes both solve, matched by suite, world, start, goal and trial
    (:func:`pair_key`): an array ``(3, n)`` of the baseline's, the other's and the optimal
    lengths (metres), in the order of the episodes' keys, whatever the order of the rows
    (results arrive as episodes finish), so that a seeded resampling of them does not depend on it."""
    both = _matched(baseline, other)
    return np.array(
        [[b["path_length_m"] for _, b, _ in both], [o["path_length_m"] for _, _, o in both],
         [b["optimal_length_m"] for _, b, _ in both]],
        float,
    ).reshape(3, len(both))


def _removal_ratio(l_base, l_other, l_opt, axis=-1):
    """``(sum L_base - sum L_other) / (sum L_base - sum L_opt)`` along ``axis`` (NaN where the
    baseline has no excess)."""
    excess = np.sum(l_base, axis=axis) - np.sum(l_opt, axis=axis)
    gain = np.sum(l_base, axis=axis) - np.sum(l_other, axis=axis)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(excess > 1e-9, gain / np.where(excess > 1e-9, excess, 1.0), np.nan)


def excess_removed(
    baseline: list[dict[str, Any]], other: list[dict[str, Any]]
) -> tuple[float | None, int]:
    """Excess removal ratio of ``other`` against ``baseline`` rows, and the number of
    episodes it is computed over (see the module docstring). ``None`` when no episode
    is solved by both or the baseline has no excess.

    >>> b = [{"world": "w", "pair": 0, "trial": 0, "success": True, "path_length_m": 12.0, "optimal_length_m": 10.0}]
    >>> o = [{"world": "w", "pair": 0, "trial": 0, "success": True, "path_length_m": 11.5, "optimal_length_m": 10.0}]
    >>> excess_removed(b, o)
    (0.25, 1)
    """
    lengths = solved_by_both(baseline, other)
    n = lengths.shape[1]
    if n == 0:
        return None, 0
    ratio = float(_removal_ratio(*lengths))
    return (None if math.isnan(ratio) else ratio), n


#: Fewest pairs with an episode solved by both for which :func:`excess_removed_interval`
#: gives an interval.
MIN_INTERVAL_PAIRS = 10


def excess_removed_interval(
    baseline: list[dict[str, Any]],
    other: list[dict[str, Any]],
    level: float = 0.95,
    resamples: int = 2000,
    seed: int = 0,
) -> tuple[float, float] | None:
    """Bootstrap confidence interval of :func:`excess_removed`: the pairs with episodes
    both solve are resampled with replacement, each with all those episodes (its trials
    share its start and goal, so they are not independent draws), and the percentile
    interval of the ratio is taken, seeded, so the same rows give the same interval, in
    any order. Resamples in which the baseline has no excess have no ratio and are left
    out. ``None`` for fewer than :data:`MIN_INTERVAL_PAIRS` pairs, when the baseline has
    no excess, or when most resamples have no ratio.

    It says how much of a difference between two planners the choice of pairs alone can
    make: on a few dozen pairs a handful of long detours dominate both sums.

    >>> rows = lambda lengths: [
    ...     {"world": "w", "pair": i, "trial": 0, "success": True, "path_length_m": L,
    ...      "optimal_length_m": 10.0} for i, L in enumerate(lengths)]
    >>> base = rows([12.0] * 12)
    >>> excess_removed_interval(base, rows([11.0] * 12))       # every pair removes half
    (0.5, 0.5)
    >>> low, high = excess_removed_interval(base, rows([10.0] * 6 + [12.0] * 6))
    >>> bool(low < 0.5 < high), bool(0.0 <= low and high <= 1.0)
    (True, True)
    """
    pairs: dict[tuple, np.ndarray] = {}
    for key, b, o in _matched(baseline, other):  # per pair: the sums of its episodes' lengths
        lengths = np.array([b["path_length_m"], o["path_length_m"], b["optimal_length_m"]], float)
        pairs[key[:-1]] = pairs.get(key[:-1], 0.0) + lengths  # the episode's key less its trial
    if len(pairs) < MIN_INTERVAL_PAIRS:
        return None
    sums = np.stack(list(pairs.values()), axis=1)  # (3, pairs), in the key order of _matched
    if math.isnan(float(_removal_ratio(*sums))):
        return None
    picks = np.random.default_rng(seed).integers(0, sums.shape[1], size=(resamples, sums.shape[1]))
    ratios = _removal_ratio(*sums[:, picks], axis=-1)  # one per resample
    ratios = ratios[np.isfinite(ratios)]
    if len(ratios) < resamples / 2:
        return None
    tail = 50.0 * (1.0 - level)
    low, high = np.percentile(ratios, [tail, 100.0 - tail])
    return float(low), float(high)


def mean_length_reduction(baseline: list[dict[str, Any]], other: list[dict[str, Any]]) -> float | None:
    """``1 - mean L_other / mean L_baseline`` over the episodes both solve (``None``: none).

    >>> b = [{"world": "w", "pair": 0, "trial": 0, "success": True, "path_length_m": 40.0, "optimal_length_m": 30.0}]
    >>> o = [{"world": "w", "pair": 0, "trial": 0, "success": True, "path_length_m": 30.0, "optimal_length_m": 30.0}]
    >>> mean_length_reduction(b, o)
    0.25
    """
    lengths = solved_by_both(baseline, other)
    if lengths.shape[1] == 0:
        return None
    return float(1.0 - lengths[1].mean() / lengths[0].mean())


def summarize(rows: list[dict[str, Any]]) -> list[SummaryRow]:
    """One :class:`SummaryRow` per suite and planner label, in the order they first appear."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r.get("suite", ""), r.get("planner", ""))].append(r)
    out = []
    for (suite, planner), group in groups.items():
        ok = [r for r in group if r.get("success")]
        baseline = _baseline_rows(groups, suite)
        removed, n_pairs, interval = None, 0, None
        if baseline is not None and baseline is not group:
            removed, n_pairs = excess_removed(baseline, group)
            interval = excess_removed_interval(baseline, group)
        latencies = _values(group, "decision_latency_mean_s")
        out.append(
            SummaryRow(
                suite=suite,
                planner=planner,
                planner_name=group[0].get("planner_name", planner),
                episodes=len(group),
                successes=len(ok),
                errors=sum(1 for r in group if r.get("error")),
                success_rate=len(ok) / len(group),
                path_mean_m=_mean(_values(ok, "path_length_m")),
                path_std_m=_std(_values(ok, "path_length_m")),
                optimal_mean_m=_mean(_values(ok, "optimal_length_m")),
                ratio_mean=_mean(_values(ok, "ratio")),
                spl_mean=float(np.mean([r.get("spl") or 0.0 for r in group])),
                travel_time_mean_s=_mean(_values(ok, "travel_time_s")),
                decisions_mean=float(np.mean([r.get("decisions") or 0 for r in group])),
                vlm_calls_mean=float(np.mean([r.get("vlm_calls") or 0 for r in group])),
                latency_mean_s=_mean(latencies),
                wait_time_mean_s=float(np.mean([r.get("wait_time_s") or 0.0 for r in group])),
                tokens_total=int(sum(_values(group, "input_tokens")) + sum(_values(group, "output_tokens"))),
                cost_total_usd=_total_cost(group),
                excess_removed=removed,
                excess_pairs=n_pairs,
                excess_removed_low=None if interval is None else interval[0],
                excess_removed_high=None if interval is None else interval[1],
            )
        )
    return out


def _baseline_rows(groups, suite: str) -> list[dict[str, Any]] | None:
    """The suite's DYNUS-like baseline: the planner labelled ``dynus``, else the first
    whose simulator planner is ``dynus``."""
    if (suite, BASELINE) in groups:
        return groups[(suite, BASELINE)]
    for (s, _), group in groups.items():
        if s == suite and group[0].get("planner_name") == BASELINE:
            return group
    return None


def _fmt(value: float | None, digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _percent(fraction: float) -> str:
    """A fraction as whole per cent, with no "-0" for a small negative one.

    >>> _percent(-0.001), _percent(0.126)
    ('0', '13')
    """
    return f"{round(100 * fraction) + 0:d}"


def _fmt_excess(r: SummaryRow) -> str:
    """``"-7 % [-30, 12] (39)"``: the ratio, its 95 % interval when there is one, the episodes."""
    if r.excess_removed is None:
        return "–"
    interval = (
        f" [{_percent(r.excess_removed_low)}, {_percent(r.excess_removed_high)}]"
        if r.excess_removed_low is not None and r.excess_removed_high is not None
        else ""
    )
    return f"{_percent(r.excess_removed)} %{interval} ({r.excess_pairs})"


#: Columns of the printed tables: header and how to format a SummaryRow.
TABLE_COLUMNS = (
    ("suite", lambda r: r.suite),
    ("planner", lambda r: r.planner if r.planner == r.planner_name else f"{r.planner} ({r.planner_name})"),
    ("success", lambda r: f"{r.successes}/{r.episodes}" + (f" ({r.errors} err)" if r.errors else "")),
    ("path length (m)", lambda r: mean_std_text(r.path_mean_m, r.path_std_m)),
    ("optimal (m)", lambda r: _fmt(r.optimal_mean_m)),
    ("ratio", lambda r: _fmt(r.ratio_mean, 3)),
    ("SPL", lambda r: _fmt(r.spl_mean, 3)),
    ("travel time (s)", lambda r: _fmt(r.travel_time_mean_s)),
    ("decisions", lambda r: _fmt(r.decisions_mean)),
    ("VLM calls", lambda r: _fmt(r.vlm_calls_mean)),
    ("latency (s)", lambda r: _fmt(r.latency_mean_s, 3)),
    ("cost (USD)", lambda r: "unpriced" if r.cost_total_usd is None else f"{r.cost_total_usd:.2f}"),
    ("excess removed", _fmt_excess),
)


def table_cells(summary: list[SummaryRow]) -> tuple[list[str], list[list[str]]]:
    """Header and formatted cells of the summary table."""
    return [h for h, _ in TABLE_COLUMNS], [[f(r) for _, f in TABLE_COLUMNS] for r in summary]


#: Characters of a label that Markdown (GitHub's, with its ``$`` math) would read as markup.
_MARKDOWN_SPECIAL = re.compile(r"([\\`*_\[\]<>&~$|])")


def markdown_text(text: str) -> str:
    """``text`` as literal Markdown table-cell text: markup characters backslash-escaped
    (HTML too, so a label cannot inject a tag), line breaks (which would end the table
    row) turned into spaces.

    >>> print(markdown_text("vlm <b>*gpt*</b> | $2\\nin"))
    vlm \\<b\\>\\*gpt\\*\\</b\\> \\| \\$2 in
    """
    return _MARKDOWN_SPECIAL.sub(r"\\\1", " ".join(text.splitlines()))


def markdown_table(summary: list[SummaryRow]) -> str:
    """The summary as a GitHub Markdown table; the suite and planner labels are literal text
    (:func:`markdown_text`).

    >>> row = SummaryRow("paper", "dynus", "dynus", 15, 15, 0, 1.0, 41.2, 2.0, 35.5, 1.16, 0.86,
    ...                  50.0, 1.0, 0.0, None, 0.0, 0, 0.0, None, 0)
    >>> print(markdown_table([row]).splitlines()[2])
    | paper | dynus | 15/15 | 41.2 ± 2.0 | 35.5 | 1.160 | 0.860 | 50.0 | 1.0 | 0.0 | – | 0.00 | – |
    """
    header, cells = table_cells(summary)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    # the text columns (suite, planner) come from the user; the others are numbers we format
    lines += ["| " + " | ".join(markdown_text(c) if i < 2 else c.replace("|", "\\|") for i, c in enumerate(row)) + " |"
              for row in cells]
    return "\n".join(lines) + "\n"


def csv_text(summary: list[SummaryRow]) -> str:
    """The summary as CSV with unformatted numbers (empty where undefined)."""
    buffer = io.StringIO()
    names = list(SummaryRow.__dataclass_fields__)
    writer = csv.DictWriter(buffer, fieldnames=names, lineterminator="\n")
    writer.writeheader()
    for r in summary:
        writer.writerow({k: ("" if v is None else v) for k, v in r.to_dict().items()})
    return buffer.getvalue()
