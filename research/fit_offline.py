"""Fit the offline scorer's detour model on procedural buildings that no evaluation uses.

The offline scorer estimates each candidate's cost as ``geodesic + remaining route
+ features . weights`` (metres; :mod:`vlmnav.scoring.offline`). This script fits the
weights and the softmax temperature of the beliefs:

1. **Data.** Episodes on procedural offices (``procedural:SEED``) and procedural
   houses (``procedural-house:SEED:WxH``), seeds from 1000 on (evaluation uses office
   seeds 1..10, house seeds 1..10 and the real maps, which fitting never sees), one
   sampled start/goal pair each. At every decision the candidates' features are
   recorded with each candidate's *true* route (known geodesic + true shortest path
   to the goal, the oracle's number). Decisions are taken by a behaviour planner:
   the oracle in some episodes, the current model in others (the states the model
   itself leads to, as DAgger does); ``--rounds`` repeats the collection with each
   newly fitted model.
2. **Fit.** The weights minimise the expected regret of the softmax choice,
   ``mean over decisions of sum_c belief_c (T_c - min T)`` (metres), plus a small
   L2 penalty, with L-BFGS (scipy). Candidates with no true route count
   ``--unreachable-m`` beyond the best.
3. **Beliefs.** The regret is lowest for the plain lowest-cost pick (the fitted
   temperature runs to its floor), so the softmax temperature that the written model
   keeps is fitted apart, after the weights: the one that maximises the likelihood of
   the candidates whose true way is within ``--best-within-m`` of the fastest
   (:func:`calibrate_temperature`). It changes no choice, only what a belief says:
   the chance that the candidate is (one of) the fastest.
4. **Straight on.** The per-decision regret does not see what a change of direction
   costs over a whole episode: heading straight on (the P/K candidate, which hands
   DYNUS the goal itself) is worth more than one decision shows. ``--projection-weight``
   replaces the fitted weight of the ``projection`` feature in the model that drives
   the collection rounds and in the written model; its value is chosen on whole
   episodes with ``research/tune_offline.py`` on other seeds (2000..).

    python research/fit_offline.py --offices 60 --houses 60 --rounds 2 --jobs 2 \\
        --projection-weight -5 --out runs/fit-offline --write src/vlmnav/data/offline_model.json

Prints the mean regret per decision (metres) of the hand-set prior, of the
greedy choice (lowest ``geodesic + remaining``) and of the fitted model, on the
data and on a held-out fifth of the episodes.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize
from tune_offline import FIRST_TUNING_SEED, procedural_worlds, sampled_suite

from vlmnav.bench.suite import expand_suite
from vlmnav.errors import ConfigError
from vlmnav.planner.planner import Planner
from vlmnav.scoring.offline import (
    FEATURE_NAMES,
    OfflineModel,
    OfflineScorer,
    candidate_evidence,
    candidate_features,
    fit_belief_temperature,
    load_offline_model,
    softmax_beliefs,
)
from vlmnav.scoring.oracle import OracleScorer
from vlmnav.settings import Settings
from vlmnav.sim.episode import run_episode
from vlmnav.sim.planners import SubgoalPlanner
from vlmnav.sim.worlds import load_world


class RecordingScorer:
    """Scores with ``behaviour`` and records every view's features and true routes, and
    with ``context`` (a function of the view, the settings and the true map, one row per
    candidate) more columns under ``"context"``: evidence a scorer could use, or bounds
    that only the truth gives (``research/probe_offline_features.py``)."""

    name = "recording"

    def __init__(self, behaviour, oracle: OracleScorer, settings: Settings, context=None) -> None:
        self.behaviour, self.oracle, self.settings = behaviour, oracle, settings
        self.context = context
        self.records: list[dict[str, Any]] = []

    def score(self, view):
        if view.candidates:
            p = self.settings.offline
            features = candidate_features(view, candidate_evidence(view, p), p)
            routes = self.oracle.true_route_m(view)
            record = {
                "features": features.tolist(),
                "true_m": [routes[c.label] for c in view.candidates],
            }
            if self.context is not None:
                rows = self.context(view, self.settings, self.oracle.truth)
                record["context"] = np.asarray(rows, float).tolist()
            self.records.append(record)
        return self.behaviour.score(view)


def specs(offices: int, houses: int) -> list[dict[str, Any]]:
    """The fitting episodes: the tuning script's procedural worlds from seed 1000 on."""
    out = []
    for worlds, min_geodesic_m in procedural_worlds(offices, houses, FIRST_TUNING_SEED).values():
        if not worlds:
            continue
        for spec in expand_suite(sampled_suite("fit", worlds, min_geodesic_m, [{"name": "dynus"}])):
            out.append({"world_spec": spec.world_spec, "start": spec.start, "goal": spec.goal, "seed": spec.seed})
    return out


def collect(job: tuple[dict[str, Any], str, dict, Any]) -> dict[str, Any]:
    """Run one episode with the behaviour planner (``"oracle"``, or the offline scorer
    with ``model``); its decisions' records, with ``context`` columns when it is given."""
    spec, behaviour, model, context = job
    settings = Settings()
    world = load_world(spec["world_spec"], settings)
    oracle = OracleScorer(world.truth_2d, settings)
    if behaviour == "oracle":
        scorer = oracle
    else:
        scorer = OfflineScorer(settings, OfflineModel.model_validate(model))
    recorder = RecordingScorer(scorer, oracle, settings, context)
    planner = SubgoalPlanner("fit", Planner(settings, scorer=recorder))
    result = run_episode(world, spec["start"], spec["goal"], planner, settings, seed=spec["seed"])
    return {
        "spec": spec,
        "behaviour": behaviour,
        "success": result.success,
        "path_m": result.path_length_m,
        "optimal_m": result.optimal_length_m,
        "records": recorder.records,
    }


def decisions(episodes: list[dict[str, Any]], unreachable_m: float):
    """Per decision: (features (n, F) with infinities, true costs (n,), finite remaining mask)."""
    out = []
    for ep in episodes:
        for rec in ep["records"]:
            f = np.asarray(rec["features"], float)
            t = np.asarray(rec["true_m"], float)
            if len(t) < 2 or not np.isfinite(t).any():
                continue
            best = t[np.isfinite(t)].min()
            t = np.where(np.isfinite(t), t, best + unreachable_m) - best
            usable = np.isfinite(f[:, FEATURE_NAMES.index("remaining_m")])
            if usable.sum() < 2 or np.ptp(t[usable]) == 0:
                continue
            out.append((f, t, usable))
    return out


def pack(data):
    """Stack decisions into padded arrays for a vectorised loss (features: columns of
    ``FEATURE_NAMES`` first, any extra columns after them)."""
    n = max(len(t) for _, t, _ in data)
    d = len(data)
    F = np.zeros((d, n, data[0][0].shape[1]))
    base = np.zeros((d, n))
    regret = np.zeros((d, n))
    mask = np.zeros((d, n), bool)
    gi, ri = FEATURE_NAMES.index("geodesic_m"), FEATURE_NAMES.index("remaining_m")
    for i, (f, t, usable) in enumerate(data):
        m = len(t)
        F[i, :m] = np.where(np.isfinite(f), f, 0.0)
        base[i, :m] = np.where(usable, f[:, gi] + np.where(usable, f[:, ri], 0.0), 0.0)
        regret[i, :m] = t
        mask[i, :m] = usable
    return F, base, regret, mask


def expected_regret(params, F, base, regret, mask, l2, scale):
    """Mean expected regret of the softmax over costs, and its gradient."""
    w, log_t = params[:-1], params[-1]
    temp = math.exp(log_t)
    cost = base + F @ (w * scale)
    z = np.where(mask, -cost / temp, -np.inf)
    z = z - z.max(axis=1, keepdims=True)
    e = np.where(mask, np.exp(z), 0.0)
    p = e / e.sum(axis=1, keepdims=True)
    r = (p * regret).sum(axis=1)
    loss = r.mean() + l2 * float(w @ w)
    # d r / d cost_c = -p_c (regret_c - r) / temp
    dcost = -p * (regret - r[:, None]) / temp / len(r)
    grad_w = np.einsum("dn,dnf->f", dcost, F) * scale + 2 * l2 * w
    grad_log_t = float(-(dcost * cost).sum())
    return loss, np.append(grad_w, grad_log_t)


def fit_weights(data, weights, temperature_m: float, l2: float) -> tuple[np.ndarray, float, float]:
    """Weights and temperature that minimise :func:`expected_regret` from a start point,
    for decisions with any number of feature columns; and the loss."""
    F, base, regret, mask = pack(data)
    scale = np.maximum(np.abs(F).reshape(-1, F.shape[2]).max(axis=0), 1e-6)
    scale = 1.0 / scale  # weights are fitted per unit of each feature's range
    x0 = np.append(np.asarray(weights) / scale, math.log(temperature_m))
    res = minimize(
        expected_regret, x0, args=(F, base, regret, mask, l2, scale), jac=True, method="L-BFGS-B",
        bounds=[(None, None)] * F.shape[2] + [(math.log(0.05), math.log(20.0))],
    )
    return res.x[:-1] * scale, float(math.exp(res.x[-1])), float(res.fun)


def fit(data, init: OfflineModel, l2: float) -> tuple[OfflineModel, float]:
    w, temperature_m, loss = fit_weights(data, init.weights, init.temperature_m, l2)
    model = OfflineModel(features=FEATURE_NAMES, weights=tuple(float(v) for v in w),
                         temperature_m=temperature_m)
    return model, loss


def calibrate_temperature(
    data, model: OfflineModel, best_within_m: float, temperature_m: float | None = None
) -> tuple[float, dict[str, Any]]:
    """The beliefs' temperature (metres) for ``model``'s costs:
    :func:`~vlmnav.scoring.offline.fit_belief_temperature` with the candidates whose true
    way is within ``best_within_m`` of the fastest as the fastest (or ``temperature_m``
    as given, to measure it on other data); and what it gives: the mean negative
    log-likelihood per decision there and at the temperature floor (0.05 m, the plain
    lowest-cost pick), and a reliability table (the top belief, binned, against how often
    the top candidate is one of the fastest). Decisions whose fastest candidates all
    have no route estimate (no temperature gives them belief) are left out and counted.
    """
    F, base, regret, mask = pack(data)
    cost = np.where(mask, base + F @ np.asarray(model.weights), np.inf)
    fastest = (regret <= best_within_m) & mask
    keep = fastest.any(axis=1)
    cost, fastest = cost[keep], fastest[keep]
    if temperature_m is None:
        temperature_m = fit_belief_temperature(cost, fastest)

    def nll(t: float) -> float:
        p = (softmax_beliefs(cost, t) * fastest).sum(axis=1)
        return float(-np.log(np.maximum(p, 1e-300)).mean())

    p = softmax_beliefs(cost, temperature_m)
    top = p.max(axis=1)
    hit = fastest[np.arange(len(p)), p.argmax(axis=1)]
    bins = []
    for lo, hi in ((0.0, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 0.95), (0.95, 1.01)):
        sel = (top >= lo) & (top < hi)
        if sel.any():
            bins.append({"top_belief": f"{lo:g}-{min(hi, 1.0):g}", "decisions": int(sel.sum()),
                         "mean_top_belief": round(float(top[sel].mean()), 3),
                         "top_is_fastest": round(float(hit[sel].mean()), 3)})
    report = {
        "best_within_m": best_within_m,
        "decisions": int(keep.sum()),
        "left_out": int((~keep).sum()),
        "nll_per_decision": round(nll(temperature_m), 4),
        "nll_at_floor": round(nll(0.05), 4),
        "reliability": bins,
    }
    return temperature_m, report


def pick_regret(data, weights) -> float:
    """Mean regret per decision of the lowest-cost pick (``base + features . weights``)."""
    F, base, regret, mask = pack(data)
    cost = np.where(mask, base + F @ np.asarray(weights), np.inf)
    pick = cost.argmin(axis=1)
    return float(regret[np.arange(len(pick)), pick].mean())


def mean_regret(data, model: OfflineModel | None) -> float:
    """Mean regret per decision of the model's choice, its lowest-cost candidate (the planner
    takes the highest belief; a temperature changes no choice), or the greedy pick's (``None``)."""
    weights = np.zeros(data[0][0].shape[1]) if model is None else np.asarray(model.weights)
    return pick_regret(data, weights)


def with_projection_weight(model: OfflineModel, weight: float | None) -> OfflineModel:
    """``model`` with the ``projection`` feature's weight replaced by ``weight`` (``None``: as is)."""
    if weight is None:
        return model
    weights = list(model.weights)
    weights[FEATURE_NAMES.index("projection")] = weight
    return model.model_copy(update={"weights": tuple(weights)})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--offices", type=int, default=60)
    parser.add_argument("--houses", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=2, help="collections with the newest model")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--l2", type=float, default=1e-3)
    parser.add_argument("--unreachable-m", type=float, default=30.0)
    parser.add_argument("--out", type=Path, default=Path("runs/fit-offline"))
    parser.add_argument("--write", type=Path, help="write the fitted model here")
    parser.add_argument(
        "--projection-weight", type=float, default=None,
        help="weight of the projection feature (metres added to a P/K candidate's cost) in the model "
        "that drives the rounds and in the written one, instead of the fitted weight",
    )
    parser.add_argument(
        "--best-within-m", type=float, default=0.5,
        help="a candidate whose true way is within this of the fastest counts as the fastest when the "
        "beliefs' temperature is calibrated",
    )
    args = parser.parse_args()

    args.out.mkdir(parents=True, exist_ok=True)
    episodes_spec = specs(args.offices, args.houses)
    # every fit starts from zero weights (the route estimate alone), so that the same
    # command gives the same model; the bundled model is printed beside it as the prior
    model = OfflineModel(features=FEATURE_NAMES, weights=(0.0,) * len(FEATURE_NAMES), temperature_m=2.0)
    try:
        prior = load_offline_model()
    except ConfigError as exc:  # the bundled model has other features
        print(f"no prior to compare with: {exc}")
        prior = model
    episodes: list[dict[str, Any]] = []
    ctx = multiprocessing.get_context("spawn")
    for round_ in range(args.rounds + 1):
        behaviour = "oracle" if round_ == 0 else "offline"
        cache = args.out / f"round{round_}.jsonl"
        if cache.exists():
            got = [json.loads(line) for line in cache.open()]
        else:
            t0 = time.perf_counter()
            drives = with_projection_weight(model, args.projection_weight)
            jobs = [(s, behaviour, drives.model_dump(), None) for s in episodes_spec]
            with ctx.Pool(args.jobs) as pool, cache.open("w") as f:
                got = []
                for ep in pool.imap_unordered(collect, jobs):
                    f.write(json.dumps(ep) + "\n")
                    got.append(ep)
            print(f"round {round_}: {len(got)} episodes with {behaviour} in {time.perf_counter() - t0:.0f} s")
        got.sort(key=lambda e: e["spec"]["world_spec"])  # the same order, whatever the pool did
        ok = sum(e["success"] for e in got)
        ratio = np.mean([e["path_m"] / e["optimal_m"] for e in got if e["success"] and e["optimal_m"]])
        print(f"round {round_} behaviour {behaviour}: success {ok}/{len(got)}, mean ratio {ratio:.3f}")
        episodes += got
        held = [e for e in episodes if zlib.crc32(e["spec"]["world_spec"].encode()) % 5 == 0]
        train = [e for e in episodes if e not in held]
        data_train = decisions(train, args.unreachable_m)
        data_held = decisions(held, args.unreachable_m)
        model, loss = fit(data_train, model, args.l2)
        for name, data in (("fitted on", data_train), ("held out", data_held)):
            if data:
                print(
                    f"  {name} {len(data)} decisions: regret per decision greedy "
                    f"{mean_regret(data, None):.2f} m, prior {mean_regret(data, prior):.2f} m, "
                    f"fitted {mean_regret(data, model):.2f} m"
                )
    for name, w in zip(FEATURE_NAMES, model.weights, strict=True):
        print(f"  {name:20s} {w:+.4f}")
    print(f"  temperature_m {model.temperature_m:.3f}")
    if args.write:
        data_all = decisions(episodes, args.unreachable_m)
        final, _ = fit(data_all, model, args.l2)
        fitted = {
            "how": "research/fit_offline.py: expected regret of the softmax choice against the true "
            "routes, L-BFGS",
            "command": f"python research/fit_offline.py --offices {args.offices} --houses {args.houses} "
            f"--rounds {args.rounds} --l2 {args.l2} --unreachable-m {args.unreachable_m}",
            "worlds": f"procedural offices and houses, seeds {FIRST_TUNING_SEED}..{FIRST_TUNING_SEED + max(args.offices, args.houses) - 1}",
            "decisions": len(data_all),
            "regret_per_decision_m (before --projection-weight)": {
                "greedy": round(mean_regret(data_all, None), 3),
                "prior": round(mean_regret(data_all, prior), 3),
                "fitted": round(mean_regret(data_all, final), 3),
            },
        }
        if args.projection_weight is not None:
            fitted["projection_weight"] = (
                f"{args.projection_weight:g} m, set by --projection-weight (fitted: "
                f"{final.weights[FEATURE_NAMES.index('projection')]:.3f} m)"
            )
            fitted["command"] += f" --projection-weight {args.projection_weight:g}"
        final = with_projection_weight(final, args.projection_weight)
        # the beliefs' temperature: calibrated on the training part and measured on the
        # held-out fifth for the report; calibrated on all for the written model
        train_t, _ = calibrate_temperature(data_train, final, args.best_within_m)
        _, held = calibrate_temperature(data_held, final, args.best_within_m, train_t)
        temperature_m, report = calibrate_temperature(data_all, final, args.best_within_m)
        print(f"  beliefs: temperature {temperature_m:.2f} m; held out (at the training part's "
              f"{train_t:.2f} m): negative log-likelihood per decision {held['nll_per_decision']:.3f} "
              f"(at the floor, 0.05 m: {held['nll_at_floor']:.3f})")
        for row in held["reliability"]:
            print(f"    top belief {row['top_belief']:>9s}: {row['decisions']:5d} decisions, mean "
                  f"{row['mean_top_belief']:.3f}, top candidate the fastest in {row['top_is_fastest']:.3f}")
        report["held_out"] = {"temperature_m": round(train_t, 3), **{k: held[k] for k in (
            "decisions", "nll_per_decision", "nll_at_floor", "reliability")}}
        fitted["beliefs"] = {"how": "temperature of maximum likelihood of the fastest candidates "
                             "(calibrate_temperature), after the weights", **report}
        fitted["command"] += f" --best-within-m {args.best_within_m:g}"
        final = final.model_copy(update={"fitted": fitted, "temperature_m": temperature_m})
        args.write.write_text(json.dumps(final.model_dump(), indent=1) + "\n")
        print(f"wrote {args.write}")


if __name__ == "__main__":
    main()
