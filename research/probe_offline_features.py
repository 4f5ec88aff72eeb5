"""Would more evidence, a non-linear model, or more of the map make the offline scorer's choices better?

A probe at the level of single decisions, before anything is built into the scorer.
Episodes on the fitting worlds (procedural offices and houses, seeds from 1000 on;
every third driven by the oracle, the others by the bundled model) record at every
decision each candidate's :func:`~vlmnav.scoring.offline.candidate_features`, more
evidence from the observed map around it (:data:`CONTEXT_NAMES`: how far walls and
known free space reach around it and toward the goal, what the straight line to the
goal crosses, how much of the map is known), its route estimate on maps where the
truth is revealed up to ``R`` metres beyond what the robot has seen (:data:`REVEAL_M`;
a bound on what predicting unseen layout could give, not evidence a scorer has), and
its true route (the oracle's). Five-fold cross-validation by world then gives the
held-out regret per decision (metres: true route of the lowest-cost candidate minus
the best one's) of

* the route estimate alone (``geodesic + remaining``);
* the linear detour model of ``research/fit_offline.py`` (same loss) on the scorer's
  features, and on those plus the context;
* with scikit-learn installed (``pip install scikit-learn``; nothing in vlmnav needs
  it), gradient-boosted trees on both: a regression of each candidate's true route
  beyond the estimate, and a classifier of "within 0.5 m of the best";
* the route estimate alone and the linear model when the remaining route is estimated
  on the map revealed ``R`` metres further.

With ``--episodes``, the same bound on whole episodes: the offline scorer, unchanged,
given the map revealed ``--episode-reveal-m`` further (:class:`RevealedScorer`; and the
same with its detour model's weights 0, the route estimate alone), on
``research/tune_offline.py``'s validation pairs (``--first-seed``, 30 offices and 30
houses), beside ``dynus``, the shipped ``offline`` and the ``oracle``: success and the
excess removed against ``dynus`` with its 95 % interval; with ``--eval-out`` (the
results folder of ``benchmarks/eval_offline.py``) also on the evaluation's pairs, by
its groups: a measurement after the fact, which chooses nothing.

    python research/probe_offline_features.py --out runs/probe-offline [--offices 60] \\
        [--houses 60] [--jobs 2] [--episodes [--episode-reveal-m 2 4 8] [--eval-out runs/eval-offline]]

The decisions are kept in ``OUT/decisions.jsonl`` (one episode a line; a second run
only evaluates). A feature set that does not lower the held-out regret here is not
worth a validation run on whole episodes (``research/tune_offline.py``); one that
does must still win there, since one decision's regret misses what a change of
direction costs later.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import multiprocessing
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import _benchmarks_path  # noqa: F401  (benchmarks/ on sys.path, for eval_offline)
import numpy as np
from eval_offline import REPORTED_GROUPS, eval_rows
from fit_offline import collect, decisions, fit_weights, pick_regret, specs
from scipy import ndimage
from tune_offline import tuning_suites

from vlmnav.bench.runner import finished_rows, run_specs
from vlmnav.bench.suite import expand_suite
from vlmnav.bench.summary import excess_removed, excess_removed_interval
from vlmnav.candidates.view import PlanningView
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.planner.planner import Planner
from vlmnav.scoring.offline import (
    FEATURE_NAMES,
    OfflineScorer,
    candidate_block,
    candidate_evidence,
    cast_rays,
    load_offline_model,
    ray_offsets,
    route_region,
    route_walls,
)
from vlmnav.settings import Settings
from vlmnav.sim.episode import run_episode
from vlmnav.sim.planners import SubgoalPlanner
from vlmnav.sim.worlds import load_world

#: The extra evidence recorded per candidate (metres, fractions, counts).
CONTEXT_NAMES: tuple[str, ...] = (
    "wall_ray_mean_m",
    "wall_ray_min_m",
    "wall_ray_max_m",
    "walled_ray_fraction",
    "known_ray_mean_m",
    "known_ray_max_m",
    "goalward_wall_ray_mean_m",
    "goalward_wall_ray_min_m",
    "goalward_known_ray_mean_m",
    "line_occupied_fraction",
    "line_unknown_fraction",
    "line_wall_crossings",
    "line_inside_fraction",
    "line_first_wall_fraction",
    "region_known_fraction",
    "candidates",
)
#: How far beyond the seen map the truth is revealed for the bounds, metres.
REVEAL_M: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)
RAY_REACH_M = 10.0
RAYS = 32


def line_evidence(states: np.ndarray, start, end) -> tuple[float, float, float, float, float]:
    """What the straight line from block ``start`` to block ``end`` crosses on ``states``:
    fractions occupied and unknown (of its part inside), seen walls crossed, the fraction
    of it inside the array, and where the first wall is (fraction of the way, 1: none).

    A line along x through a wall at x = 4 into unknown space from x = 7 on, sampled
    every half cell (19 samples: 3 on the wall, 5 unknown, the first wall sample 7th):

    >>> s = np.full((10, 3), FREE, np.uint8); s[4, :] = OCCUPIED; s[7:, :] = UNKNOWN
    >>> [round(v, 2) for v in line_evidence(s, (0, 1), (9, 1))]
    [0.16, 0.26, 1.0, 1.0, 0.37]
    """
    n = 2 * int(max(abs(end[0] - start[0]), abs(end[1] - start[1]))) + 1
    xs = np.round(np.linspace(start[0], end[0], n)).astype(int)
    ys = np.round(np.linspace(start[1], end[1], n)).astype(int)
    inside = (xs >= 0) & (ys >= 0) & (xs < states.shape[0]) & (ys < states.shape[1])
    if not inside.any():
        return 0.0, 1.0, 0.0, 0.0, 1.0
    s = states[xs[inside], ys[inside]]
    wall = s == OCCUPIED
    crossings = int(np.count_nonzero(wall[1:] & ~wall[:-1])) + int(wall[0])
    first = float(np.argmax(wall)) / len(s) if wall.any() else 1.0
    return float(wall.mean()), float((s == UNKNOWN).mean()), float(crossings), float(inside.mean()), first


def context_features(view: PlanningView, settings: Settings) -> np.ndarray:
    """The :data:`CONTEXT_NAMES` of each candidate of ``view``, on the scorer's route
    region (NaN for a candidate outside it): an array ``(n_candidates, 16)``."""
    p = settings.offline
    region = route_region(view, p.region_m)
    states = region.grid.states
    block_m = region.grid.resolution
    blocked = route_walls(region, p)
    offsets = ray_offsets(RAYS, int(math.ceil(RAY_REACH_M / block_m)))
    angles = (np.arange(RAYS) + 0.5) * (2 * math.pi / RAYS)
    goal_block = region.grid.world_to_cell(view.goal_xy)
    known = float((states != UNKNOWN).mean())
    rows = []
    for c in view.candidates:
        block = candidate_block(region, ~blocked, c.cell)
        if block is None:
            rows.append([math.nan] * len(CONTEXT_NAMES))
            continue
        to_wall = cast_rays(blocked, block, offsets) * block_m
        to_unknown = cast_rays(states != FREE, block, offsets) * block_m
        heading = math.atan2(view.goal_xy[1] - c.world[1], view.goal_xy[0] - c.world[0])
        goalward = np.cos(angles - heading) > math.cos(math.pi / 4)
        rows.append([
            to_wall.mean(), to_wall.min(), to_wall.max(), float((to_wall < p.enclosure_reach_m).mean()),
            to_unknown.mean(), to_unknown.max(),
            to_wall[goalward].mean(), to_wall[goalward].min(), to_unknown[goalward].mean(),
            *line_evidence(states, block, goal_block), known, float(len(view.candidates)),
        ])
    return np.asarray(rows, float).reshape(len(rows), len(CONTEXT_NAMES))


def revealed_view(view: PlanningView, truth: Grid2D, reveal_m: float) -> PlanningView:
    """``view`` with every unknown cell of its map within ``reveal_m`` of a seen one
    replaced by the truth (the candidates stay as they are). ``truth`` must share the
    map's grid."""
    seen = view.map
    if truth.states.shape != seen.states.shape or truth.resolution != seen.resolution or not np.allclose(
        truth.origin, seen.origin
    ):
        raise ValueError("the true map and the robot's map are on different grids")
    unknown = seen.states == UNKNOWN
    shown = unknown & (ndimage.distance_transform_edt(unknown) * seen.resolution <= reveal_m)
    states = seen.states.copy()
    states[shown] = truth.states[shown]
    return dataclasses.replace(view, map=Grid2D(states, seen.resolution, seen.origin))


def revealed_routes(view: PlanningView, settings: Settings, truth: Grid2D) -> np.ndarray:
    """Each candidate's remaining route estimated on :func:`revealed_view` for each ``R``
    of :data:`REVEAL_M`: an array ``(n_candidates, len(REVEAL_M))``."""
    columns = [
        [ev.remaining_m for ev in candidate_evidence(revealed_view(view, truth, r), settings.offline)]
        for r in REVEAL_M
    ]
    return np.array(columns, float).T.reshape(len(view.candidates), len(REVEAL_M))


class RevealedScorer:
    """The offline scorer given :func:`revealed_view` instead of the view: a bound on
    what a prediction of unseen layout could give, for evaluation only (it reads the
    truth). ``route_alone``: with every weight of its detour model 0 (the straight-on
    preference too), so that it picks the lowest ``geodesic + remaining`` route."""

    name = "offline"

    def __init__(self, truth: Grid2D, reveal_m: float, settings: Settings, route_alone: bool = False) -> None:
        self.truth, self.reveal_m = truth, reveal_m
        model = load_offline_model(settings.offline.model)
        if route_alone:
            model = model.model_copy(update={"weights": (0.0,) * len(model.weights)})
        self.scorer = OfflineScorer(settings, model)

    def score(self, view: PlanningView):
        return self.scorer.score(revealed_view(view, self.truth, self.reveal_m))


def probe_episode(job: tuple[dict, str, Callable[[Any, Settings], Any]]) -> dict:
    """One episode of ``spec`` (an expanded suite spec, with its settings) driven by the
    offline planner with the scorer ``make_scorer(world, settings)``: its result row,
    under planner ``label``. ``make_scorer`` must pickle (a module-level callable)."""
    spec, label, make_scorer = job
    settings = Settings.model_validate(spec["settings"])
    world = load_world(spec["world_spec"], settings)
    planner = SubgoalPlanner("offline", Planner(settings, scorer=make_scorer(world, settings)))
    result = run_episode(world, tuple(spec["start"]), tuple(spec["goal"]), planner, settings, seed=spec["seed"])
    return {
        # the pair's suite, start and goal too: rows are matched with the baseline's by them
        **{k: spec[k] for k in ("suite", "world", "world_spec", "pair", "start", "goal", "trial")},
        "planner": label,
        "success": result.success,
        "path_length_m": result.path_length_m,
        "optimal_length_m": result.optimal_length_m,
    }


def probe_episodes(cache: Path, jobs: list[tuple[dict, str, Any]], workers: int) -> list[dict]:
    """The rows of :func:`probe_episode` ``jobs``: those in ``cache`` (JSON lines keyed by
    world, pair, trial and label), and the others run and appended as each finishes."""
    done = [json.loads(line) for line in cache.open()] if cache.exists() else []
    have = {(r["world"], r["pair"], r["trial"], r["planner"]) for r in done}
    todo = [j for j in jobs if (j[0]["world"], j[0]["pair"], j[0]["trial"], j[1]) not in have]
    if todo:
        with multiprocessing.get_context("spawn").Pool(workers) as pool, cache.open("a") as f:
            for row in pool.imap_unordered(probe_episode, todo):
                f.write(json.dumps(row) + "\n")
                f.flush()
                done.append(row)
    return done


def validation_rows(out: Path, first_seed: int, jobs: int) -> tuple[list[dict], list[dict]]:
    """``dynus``, shipped ``offline`` and ``oracle`` rows on the validation pairs of
    ``research/tune_offline.py`` (30 offices, 30 houses from ``first_seed``; cached in
    ``out``), and the pairs' specs."""
    rows, pair_specs = [], []
    for group, suite in tuning_suites({"offline": {}}, 30, 30, first_seed).items():
        if group == "tune-paper":
            continue
        expanded = expand_suite(suite)
        run_specs(expanded, out / group, jobs=jobs, progress=False)
        rows += finished_rows(out / group, expanded)
        pair_specs += [s.model_dump() for s in expanded if s.planner == "dynus"]
    return rows, pair_specs


def print_removal(rows: list[dict], labels: list[str]) -> None:
    """Per planner label: success and the excess removed against the ``dynus`` rows, with
    its 95 % interval."""
    base = [r for r in rows if r["planner"] == "dynus"]
    for label in labels:
        mine = [r for r in rows if r["planner"] == label]
        ok = sum(bool(r.get("success")) for r in mine)
        removed, n = excess_removed(base, mine) if label != "dynus" else (None, 0)
        interval = excess_removed_interval(base, mine) if label != "dynus" else None
        text = "-" if removed is None else f"{removed:+.2f}"
        if interval:
            text += f" [{interval[0]:+.2f}, {interval[1]:+.2f}] over {n} pairs"
        print(f"  {label:40s} {ok:>3}/{len(mine):<3} {text}")


def print_eval_removal(
    by_group: dict[str, list[dict]], pairs: dict[str, list[dict]], done: list[dict], labels: list[str]
) -> None:
    """:func:`print_removal` per reported group of ``benchmarks/eval_offline.py``: its
    rows ``by_group`` (:func:`eval_offline.eval_rows`) with the rows ``done`` of its
    ``pairs``."""
    keys = {g: {(s["world"], s["pair"], s["trial"]) for s in ss} for g, ss in pairs.items()}
    for title, groups in REPORTED_GROUPS:
        mine = [r for g in groups for r in by_group[g]]
        mine += [r for r in done if any((r["world"], r["pair"], r["trial"]) in keys[g] for g in groups)]
        print(f"{title}: success, excess removed vs dynus [95 %]")
        print_removal(mine, labels)


def revealed_scorer(reveal_m: float, route_alone: bool, world, settings: Settings) -> RevealedScorer:
    return RevealedScorer(world.truth_2d, reveal_m, settings, route_alone)


def episode_bounds(out: Path, reveal_m: list[float], first_seed: int, jobs: int, eval_out: Path | None) -> None:
    """Run and print the episode-level bound (see the module docstring)."""
    rows, pair_specs = validation_rows(out, first_seed, jobs)
    variants = [(r, alone) for alone in (False, True) for r in reveal_m]
    labels = [f"{'route estimate alone' if alone else 'offline'}, map revealed {r:g} m" for r, alone in variants]
    scorers = [functools.partial(revealed_scorer, r, alone) for r, alone in variants]
    episodes = [(s, label, f) for label, f in zip(labels, scorers, strict=True) for s in pair_specs]
    rows += probe_episodes(out / "revealed_episodes.jsonl", episodes, jobs)
    print(f"validation pairs (seeds {first_seed}.., 30 offices + 30 houses): success, excess removed vs dynus [95 %]")
    print_removal(rows, ["dynus", "offline", "oracle", *labels])
    if eval_out is None:
        return
    # a measurement on the evaluation pairs, after the fact: nothing is chosen by it
    by_group, eval_pairs = eval_rows(eval_out, jobs)
    episodes = [
        (s, label, f) for label, f in zip(labels, scorers, strict=True) for ss in eval_pairs.values() for s in ss
    ]
    done = probe_episodes(out / "eval_revealed_episodes.jsonl", episodes, jobs)
    print_eval_removal(by_group, eval_pairs, done, ["structural", *labels])


def recorded_columns(view: PlanningView, settings: Settings, truth: Grid2D) -> np.ndarray:
    """What the probe records beside the features: :func:`context_features`, then
    :func:`revealed_routes`."""
    return np.hstack([context_features(view, settings), revealed_routes(view, settings, truth)])


def _with_features(episodes: list[dict], features_of) -> list[dict]:
    """The episodes with each record's features replaced by ``features_of(features,
    recorded columns)`` (both arrays ``(n_candidates, ...)``)."""
    return [
        {**ep, "records": [
            {"features": features_of(np.array(r["features"], float), np.asarray(r["context"], float)).tolist(),
             "true_m": r["true_m"]}
            for r in ep["records"]
        ]}
        for ep in episodes
    ]


def with_context(episodes: list[dict]) -> list[dict]:
    """The episodes with each record's context appended to its features."""
    return _with_features(episodes, lambda f, c: np.hstack([f, c[:, : len(CONTEXT_NAMES)]]))


def revealed(episodes: list[dict], j: int) -> list[dict]:
    """The episodes with each candidate's remaining route the one estimated on the map
    revealed ``REVEAL_M[j]`` further."""
    remaining = FEATURE_NAMES.index("remaining_m")

    def features_of(f, c):
        f[:, remaining] = c[:, len(CONTEXT_NAMES) + j]
        return f

    return _with_features(episodes, features_of)


def tree_regrets(train, held, unreachable_m: float) -> dict[str, float]:
    """Held-out pick regret of gradient-boosted trees (scikit-learn) on ``(features, true
    regret, usable)`` decisions: a regression of the true route beyond the estimate, and
    a classifier of "within 0.5 m of the best" weighted by what the decision is worth."""
    from sklearn.ensemble import HistGradientBoostingClassifier, HistGradientBoostingRegressor

    gi, ri = FEATURE_NAMES.index("geodesic_m"), FEATURE_NAMES.index("remaining_m")

    def rows(data):
        X, base, regret, decision = [], [], [], []
        for i, (f, t, usable) in enumerate(data):
            for c in np.flatnonzero(usable):
                X.append(np.where(np.isfinite(f[c]), f[c], 1e3))
                base.append(f[c, gi] + f[c, ri])
                regret.append(t[c])
                decision.append(i)
        return np.array(X), np.array(base), np.array(regret), np.array(decision)

    X, base, regret, decision = rows(train)
    spread = np.array([np.ptp(np.minimum(t[u], unreachable_m)) for _, t, u in train])[decision]
    # the regression's target: true route minus the estimate, up to each decision's best
    best_base = np.array([(f[u, gi] + f[u, ri]).min() for f, _, u in train])[decision]
    target = regret - (base - best_base)
    regressor = HistGradientBoostingRegressor(
        max_iter=400, learning_rate=0.05, min_samples_leaf=50, loss="absolute_error", random_state=0
    ).fit(X, target)
    classifier = HistGradientBoostingClassifier(
        max_iter=300, learning_rate=0.05, min_samples_leaf=50, random_state=0
    ).fit(X, (regret < 0.5).astype(int), sample_weight=spread)

    Xh, base_h, regret_h, decision_h = rows(held)
    cost = base_h + regressor.predict(Xh)
    good = classifier.predict_proba(Xh)[:, 1]
    out = {}
    for name, score in (("trees, regression", -cost), ("trees, classifier", good)):
        picks = [regret_h[decision_h == i][np.argmax(score[decision_h == i])] for i in range(len(held))]
        out[name] = float(np.mean(picks))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/probe-offline"))
    parser.add_argument("--offices", type=int, default=60)
    parser.add_argument("--houses", type=int, default=60)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--l2", type=float, default=1e-3)
    parser.add_argument("--unreachable-m", type=float, default=30.0)
    parser.add_argument("--episodes", action="store_true", help="also run the bound on whole episodes")
    parser.add_argument("--episode-reveal-m", type=float, nargs="+", default=[4.0])
    parser.add_argument("--first-seed", type=int, default=2000, help="validation seeds of --episodes")
    parser.add_argument(
        "--eval-out", type=Path, default=None,
        help="with --episodes, also run the bound on benchmarks/eval_offline.py's pairs (its results folder)",
    )
    args = parser.parse_args()

    args.out.mkdir(parents=True, exist_ok=True)
    cache = args.out / "decisions.jsonl"
    if not cache.exists():
        t0 = time.perf_counter()
        model = load_offline_model().model_dump()
        jobs = [
            (spec, "oracle" if i % 3 == 0 else "offline", model, recorded_columns)
            for i, spec in enumerate(specs(args.offices, args.houses))
        ]
        partial = cache.with_suffix(".partial")
        with multiprocessing.get_context("spawn").Pool(args.jobs) as pool, partial.open("w") as f:
            for ep in pool.imap_unordered(collect, jobs):
                f.write(json.dumps(ep) + "\n")
        partial.rename(cache)
        print(f"collected {len(jobs)} episodes in {time.perf_counter() - t0:.0f} s")
    episodes = sorted((json.loads(line) for line in cache.open()), key=lambda e: e["spec"]["world_spec"])

    try:
        import sklearn  # noqa: F401

        trees = True
    except ImportError:
        trees = False
        print("scikit-learn is not installed (pip install scikit-learn): trees are left out")

    worlds = sorted({e["spec"]["world_spec"] for e in episodes})
    rng = np.random.default_rng(0)
    fold_of = dict(zip(rng.permutation(worlds), np.arange(len(worlds)) % args.folds, strict=True))
    variants = [("", lambda eps: eps, trees), (" + context", with_context, trees)] + [
        (f", map revealed {r:g} m further", lambda eps, j=j: revealed(eps, j), False)
        for j, r in enumerate(REVEAL_M)
    ]
    results: dict[str, list[tuple[float, int]]] = {}
    for k in range(args.folds):
        train = [e for e in episodes if fold_of[e["spec"]["world_spec"]] != k]
        held = [e for e in episodes if fold_of[e["spec"]["world_spec"]] == k]
        for label, transform, with_trees in variants:
            data_train = decisions(transform(train), args.unreachable_m)
            data_held = decisions(transform(held), args.unreachable_m)
            width = data_train[0][0].shape[1]
            w, _, _ = fit_weights(data_train, np.zeros(width), 2.0, args.l2)
            got = {f"linear{label}": pick_regret(data_held, w)}
            if transform is not with_context:  # the context does not change the estimate
                got[f"route estimate alone{label}"] = pick_regret(data_held, np.zeros(width))
            if with_trees:
                got |= {f"{name}{label}": v for name, v in tree_regrets(data_train, data_held, args.unreachable_m).items()}
            for name, v in got.items():
                results.setdefault(name, []).append((v * len(data_held), len(data_held)))
    print(f"{len(episodes)} episodes, {args.folds}-fold by world; held-out regret per decision:")
    for name, v in results.items():
        total, n = (sum(x) for x in zip(*v, strict=True))
        print(f"  {name:48s} {total / n:.3f} m ({n} decisions)")
    if args.episodes:
        episode_bounds(args.out, args.episode_reveal_m, args.first_seed, args.jobs, args.eval_out)


if __name__ == "__main__":
    main()
