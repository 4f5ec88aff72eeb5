"""Fit the subgoal network on recorded decisions (PyTorch, the ``train`` extra).

The network of :mod:`vlmnav.scoring.learned.network`, built in PyTorch from the same
layer list, is fitted to the labels of :mod:`vlmnav.training.labels`:

* the probability that a candidate leads to the goal, by binary cross-entropy;
* for the candidates that do, the log of the cost on over the route estimate
  (:func:`~vlmnav.scoring.learned.scorer.success_base_m`), by a Huber loss;
* for those that do not, ``log(1 + explore_m)``, by a Huber loss;
* for every candidate, the log of the true distance on to the goal (through any space,
  the oracle's number) over the route estimate, by a Huber loss.

The inputs go through :func:`~vlmnav.scoring.learned.inputs.network_input`, the very
function the scorer uses, and are mirrored across the goal's axis at random (a
mirrored building is a building). The fitted weights go back into a
:class:`~vlmnav.scoring.learned.network.SubgoalModel` for numpy to run.

PyTorch is imported inside the functions that need it, so that this module's helpers
(the data, the metrics) work without it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vlmnav.errors import ConfigError
from vlmnav.scoring.learned.inputs import SCALAR_NAMES, InputSpec, network_input
from vlmnav.scoring.learned.network import Layers, SubgoalModel
from vlmnav.scoring.learned.scorer import decision_costs as scorer_costs
from vlmnav.scoring.learned.scorer import interpret_outputs, success_base_m
from vlmnav.scoring.offline import fit_belief_temperature, softmax_beliefs
from vlmnav.settings import LearnedScorerSettings

#: The shipped architecture: about 160 000 weights, 5 ms for 8 candidates on one core.
DEFAULT_LAYERS: Layers = {
    "local": [["patch", 3, 16], ["relu"], ["conv", 16, 16], ["relu"], ["pool"],
              ["conv", 16, 32], ["relu"], ["pool"], ["conv", 32, 64], ["relu"], ["pool"]],
    "wide": [["patch", 3, 16], ["relu"], ["conv", 16, 32], ["relu"], ["pool"],
             ["conv", 32, 32], ["relu"], ["pool"]],
    "head": [["linear", 64 * 9 + 32 * 9 + len(SCALAR_NAMES), 128], ["relu"],
             ["linear", 128, 64], ["relu"], ["linear", 64, 4]],
}

_LEFT = SCALAR_NAMES.index("robot_left_m")
#: A choice's regret counts at most this much (a candidate with no true way counts this).
MAX_REGRET_M = 30.0
#: The true distance on of a candidate with no true way to the goal, for the to-go target.
NO_WAY_M = 200.0


@dataclass
class Dataset:
    """Recorded candidates (``n``) and decisions (``d``), concatenated over episode files."""

    local: np.ndarray
    wide: np.ndarray
    scalars: np.ndarray
    success: np.ndarray
    success_m: np.ndarray
    explore_m: np.ndarray
    true_route_m: np.ndarray
    decision: np.ndarray  # (n,) the decision each candidate belongs to, 0..d-1
    between_m: np.ndarray  # (d, k, k)
    structural_pick: np.ndarray  # (d,) the structural scorer's choice (index in its decision), -1: none
    episodes: list[dict[str, Any]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.scalars)

    @property
    def decisions(self) -> int:
        return len(self.between_m)


def load_dataset(files: list[Path]) -> Dataset:
    """The records of the episode files (``.npz`` of :func:`~vlmnav.training.collect.run_job`)."""
    parts: dict[str, list[np.ndarray]] = {k: [] for k in (
        "local", "wide", "scalars", "success", "success_m", "explore_m", "true_route_m", "decision",
        "between_m", "structural_pick")}
    episodes, offset = [], 0
    for path in files:
        with np.load(path, allow_pickle=False) as data:
            summary = json.loads(str(data["summary"]))
            episodes.append(summary)
            if "decision" not in data.files:
                continue
            for key in parts:
                value = data[key]
                if key == "decision":
                    value = value + offset
                parts[key].append(value)
            offset += len(data["between_m"])
    if not parts["local"]:
        raise ConfigError(f"no decisions recorded in {len(files)} episode files")
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    return Dataset(**arrays, episodes=episodes)


def targets(data: Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(success, log cost ratio, log(1 + explore), log to-go ratio)`` per candidate
    (``float32``; a candidate with no true way on counts :data:`NO_WAY_M`)."""
    base = success_base_m(data.scalars)
    to_go = true_to_go_m(data)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(data.success, np.log(np.maximum(data.success_m, 1e-3) / base), 0.0)
    return (
        data.success.astype(np.float32),
        np.clip(ratio, -1.0, 4.0).astype(np.float32),
        np.log1p(np.where(data.success, 0.0, data.explore_m)).astype(np.float32),
        np.clip(np.log(np.maximum(to_go, 0.1) / base), -3.0, 4.0).astype(np.float32),
    )


def true_to_go_m(data: Dataset) -> np.ndarray:
    """The true distance on from each candidate to the goal (its true route less its
    known geodesic), :data:`NO_WAY_M` where there is none."""
    geo = data.scalars[:, SCALAR_NAMES.index("geodesic_m")].astype(float)
    to_go = data.true_route_m.astype(float) - geo
    return np.where(np.isfinite(to_go), to_go, NO_WAY_M)


def torch_network(layers: Layers):
    """The PyTorch module of ``layers`` (its parameter names are the ``.npz`` keys)."""
    import torch
    from torch import nn

    def seq(items):
        mods = []
        for layer in items:
            kind = layer[0]
            if kind == "conv":
                mods.append(nn.Conv2d(layer[1], layer[2], 3, padding=1))
            elif kind == "patch":
                mods.append(nn.Conv2d(layer[1], layer[2], 2, stride=2))
            elif kind == "relu":
                mods.append(nn.ReLU())
            elif kind == "pool":
                mods.append(nn.MaxPool2d(2))
            elif kind == "linear":
                mods.append(nn.Linear(layer[1], layer[2]))
            else:
                raise ConfigError(f"unknown layer {kind!r}")
        return nn.Sequential(*mods)

    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            self.local = seq(layers["local"])
            self.wide = seq(layers["wide"])
            self.head = seq(layers["head"])

        def forward(self, local, wide, scalars):
            a = self.local(local).flatten(1)
            b = self.wide(wide).flatten(1)
            return self.head(torch.cat([a, b, scalars], dim=1))

    return Net()


def batch_inputs(data: Dataset, idx: np.ndarray, spec: InputSpec, mirror: np.ndarray | None = None):
    """Float inputs of the candidates ``idx``, mirrored across the goal's axis where
    ``mirror`` is set (the crops' second axis reversed, the robot's side negated)."""
    local, wide, scalars = data.local[idx], data.wide[idx], data.scalars[idx]
    if mirror is not None and mirror.any():
        local, wide, scalars = local.copy(), wide.copy(), scalars.copy()
        local[mirror] = local[mirror][..., ::-1]
        wide[mirror] = wide[mirror][..., ::-1]
        scalars[mirror, _LEFT] = -scalars[mirror, _LEFT]
    return network_input(local, wide, scalars, spec)


def fit_network(
    train: Dataset,
    spec: InputSpec,
    layers: Layers = DEFAULT_LAYERS,
    epochs: int = 12,
    batch: int = 64,
    lr: float = 2e-3,
    seed: int = 0,
    log=print,
    choice_weight: float = 0.2,
    choice_temperature_m: float = 2.0,
) -> dict[str, np.ndarray]:
    """Fit the network on ``train``; its weights as numpy arrays (the ``.npz`` keys).

    Batches hold ``batch`` whole decisions, so that besides each candidate's own losses
    (module docstring) the choice between a decision's candidates is fitted too: with a
    fourth output, the expected regret (metres, at most :data:`MAX_REGRET_M`) of a
    softmax over ``geodesic + predicted distance on`` at ``choice_temperature_m``,
    weighted ``choice_weight``. It is what the ``to_go`` decision minimises, and what the
    oracle's choice has none of.
    """
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = torch_network(layers)
    y_p, y_s, y_e, y_t = targets(train)
    base = torch.from_numpy(success_base_m(train.scalars).astype(np.float32))
    geo = torch.from_numpy(train.scalars[:, SCALAR_NAMES.index("geodesic_m")].astype(np.float32))
    regret = torch.from_numpy(candidate_regrets(train).astype(np.float32))
    groups = _groups(train.decision, train.decisions)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * math.ceil(len(groups) / batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.1)
    bce = torch.nn.BCEWithLogitsLoss()
    huber = torch.nn.SmoothL1Loss(reduction="none")
    for epoch in range(epochs):
        order = rng.permutation(len(groups))
        net.train()
        total, count = 0.0, 0
        for start in range(0, len(order), batch):
            chosen = [groups[d] for d in np.sort(order[start : start + batch])]
            idx = np.concatenate(chosen)
            local, wide, scalars = batch_inputs(train, idx, spec, rng.random(len(idx)) < 0.5)
            out = net(torch.from_numpy(local), torch.from_numpy(wide), torch.from_numpy(scalars))
            p, s, e, to_go = (torch.from_numpy(v[idx]) for v in (y_p, y_s, y_e, y_t))
            loss = bce(out[:, 0], p)
            ok = p > 0.5
            loss = loss + (huber(out[:, 1], s) * ok).sum() / ok.sum().clamp(min=1)
            loss = loss + 0.5 * (huber(out[:, 2], e) * ~ok).sum() / (~ok).sum().clamp(min=1)
            if out.shape[1] > 3:
                loss = loss + huber(out[:, 3], to_go).mean()
                if choice_weight:
                    cost = geo[idx] + base[idx] * torch.exp(out[:, 3].clamp(-3.0, 4.0))
                    loss = loss + choice_weight * _expected_regret(torch, cost, regret[idx], chosen, choice_temperature_m)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
            count += len(idx)
        log(f"  epoch {epoch + 1}/{epochs}: loss {total / count:.4f}")
    return {k: v.detach().numpy().astype(np.float32) for k, v in net.state_dict().items()}


def _expected_regret(torch, cost, regret, chosen: list[np.ndarray], temperature_m: float):
    """Mean over the batch's decisions of ``sum_c softmax(-cost / T)_c regret_c``."""
    sizes = [len(c) for c in chosen]
    k = max(sizes)
    rows = torch.full((len(sizes), k), float("inf"))
    regrets = torch.zeros((len(sizes), k))
    at = 0
    for i, n in enumerate(sizes):
        rows[i, :n] = cost[at : at + n]
        regrets[i, :n] = regret[at : at + n]
        at += n
    weights = torch.softmax(-rows / temperature_m, dim=1)
    return (weights * regrets).sum(dim=1).mean()


def candidate_regrets(data: Dataset) -> np.ndarray:
    """Per candidate, its true route over its decision's fastest (metres, at most
    :data:`MAX_REGRET_M`; a candidate with no true way, or a decision with none, the cap)."""
    out = np.full(len(data), MAX_REGRET_M)
    for idx in _groups(data.decision, data.decisions):
        t = data.true_route_m[idx].astype(float)
        if np.isfinite(t).any():
            out[idx] = np.minimum(np.nan_to_num(t - t[np.isfinite(t)].min(), nan=MAX_REGRET_M, posinf=MAX_REGRET_M), MAX_REGRET_M)
    return out


def predict(model: SubgoalModel, data: Dataset, batch: int = 1024) -> np.ndarray:
    """Raw network outputs ``(n, 3)`` on the recorded candidates (numpy, as the scorer runs)."""
    out = []
    for start in range(0, len(data), batch):
        idx = np.arange(start, min(start + batch, len(data)))
        out.append(model.outputs(*batch_inputs(data, idx, model.spec)))
    return np.concatenate(out)


def decision_costs(data: Dataset, raw: np.ndarray, settings: LearnedScorerSettings | None = None) -> list[np.ndarray]:
    """Per decision, each candidate's cost as the scorer reckons it (metres): the scorer's
    own :func:`~vlmnav.scoring.learned.scorer.decision_costs`, with ``settings``."""
    settings = settings or LearnedScorerSettings()
    costs = []
    for d, idx in enumerate(_groups(data.decision, data.decisions)):
        n = len(idx)
        costs.append(scorer_costs(raw[idx], data.scalars[idx], data.between_m[d, :n, :n], settings).cost_m)
    return costs


def _groups(decision: np.ndarray, count: int) -> list[np.ndarray]:
    """Candidate indices of each decision (``decision`` is sorted)."""
    bounds = np.searchsorted(decision, np.arange(count + 1))
    return [np.arange(bounds[i], bounds[i + 1]) for i in range(count)]


def padded(costs: list[np.ndarray], values: list[np.ndarray], fill: float) -> tuple[np.ndarray, np.ndarray]:
    """Ragged per-decision rows as two ``(d, k)`` arrays, padded with ``inf`` / ``fill``."""
    k = max(len(c) for c in costs)
    a = np.full((len(costs), k), np.inf)
    b = np.full((len(costs), k), fill)
    for i, (c, v) in enumerate(zip(costs, values, strict=True)):
        a[i, : len(c)] = c
        b[i, : len(v)] = v
    return a, b


def fastest_sets(data: Dataset, within_m: float = 0.5) -> list[np.ndarray]:
    """Per decision, which candidates' true ways are within ``within_m`` of the fastest."""
    out = []
    for idx in _groups(data.decision, data.decisions):
        t = data.true_route_m[idx].astype(float)
        best = np.min(t) if np.isfinite(t).any() else np.inf
        out.append(np.isfinite(t) & (t <= best + within_m))
    return out


def calibrate(
    data: Dataset, raw: np.ndarray, settings: LearnedScorerSettings | None = None, within_m: float = 0.5
) -> float:
    """The temperature (metres) of the beliefs ``softmax(-cost / T)`` (the costs as
    ``settings`` reckon them) that maximises the likelihood of the fastest candidates on
    ``data``'s decisions of two or more candidates."""
    costs, fastest = decision_costs(data, raw, settings), fastest_sets(data, within_m)
    keep = [i for i, c in enumerate(costs) if len(c) > 1 and fastest[i].any() and not fastest[i].all()]
    c, f = padded([costs[i] for i in keep], [fastest[i].astype(float) for i in keep], 0.0)
    return fit_belief_temperature(c, f > 0.5)


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve (the chance that a positive outscores a negative; ties half).

    >>> roc_auc(np.array([0.1, 0.4, 0.35, 0.8]), np.array([0, 0, 1, 1]))
    0.75
    """
    scores, labels = np.asarray(scores, float), np.asarray(labels, bool)
    pos, neg = labels.sum(), (~labels).sum()
    if pos == 0 or neg == 0:
        return float("nan")
    from scipy.stats import rankdata

    ranks = rankdata(scores)
    return float((ranks[labels].sum() - pos * (pos + 1) / 2) / (pos * neg))


def reliability(prob: np.ndarray, outcome: np.ndarray, bins: int = 10) -> tuple[float, list[dict[str, float]]]:
    """Expected calibration error and a reliability table of probabilities against outcomes.

    >>> ece, table = reliability(np.array([0.1, 0.1, 0.9, 0.9]), np.array([0, 0, 1, 1]), bins=2)
    >>> round(ece, 3), [row["observed"] for row in table]
    (0.1, [0.0, 1.0])
    """
    prob, outcome = np.asarray(prob, float), np.asarray(outcome, float)
    edges = np.linspace(0, 1, bins + 1)
    which = np.clip(np.digitize(prob, edges[1:-1]), 0, bins - 1)
    table, ece = [], 0.0
    for b in range(bins):
        sel = which == b
        if not sel.any():
            continue
        mean_p, observed = float(prob[sel].mean()), float(outcome[sel].mean())
        ece += sel.mean() * abs(mean_p - observed)
        table.append({"bin": f"{edges[b]:.1f}-{edges[b + 1]:.1f}", "count": int(sel.sum()),
                      "predicted": round(mean_p, 3), "observed": round(observed, 3)})
    return float(ece), table


def evaluate(
    model: SubgoalModel, data: Dataset, settings: LearnedScorerSettings | None = None, within_m: float = 0.5
) -> dict[str, Any]:
    """What the model card reports on ``data``: the probability's AUC, log-loss and
    calibration; the cost estimates' errors; the beliefs' calibration; the regret per
    decision of the model's choice (as ``settings`` has it decide), of the structural
    scorer's and of straight on."""
    settings = settings or LearnedScorerSettings()
    raw = predict(model, data)
    base = success_base_m(data.scalars)
    p, success, explore = interpret_outputs(raw, base)
    ok = data.success.astype(bool)
    eps = 1e-6
    logloss = float(-np.mean(np.where(ok, np.log(np.maximum(p, eps)), np.log(np.maximum(1 - p, eps)))))
    ece, table = reliability(p, ok)
    s_err = success[ok] - data.success_m[ok]
    e_err = explore[~ok] - data.explore_m[~ok]
    costs = decision_costs(data, raw, settings)
    fastest = fastest_sets(data, within_m)
    groups = _groups(data.decision, data.decisions)
    proj = SCALAR_NAMES.index("projection")
    regrets = {"learned": [], "structural": [], "straight_on": [], "oracle": []}
    top, hit = [], []
    for d, idx in enumerate(groups):
        t = data.true_route_m[idx].astype(float)
        if len(idx) < 2 or not np.isfinite(t).any():
            continue
        regret = np.minimum(t - t[np.isfinite(t)].min(), MAX_REGRET_M)  # no true way: the cap
        regrets["learned"].append(float(regret[int(np.argmin(costs[d]))]))
        regrets["oracle"].append(0.0)
        sp = int(data.structural_pick[d])
        regrets["structural"].append(float(regret[sp]) if sp >= 0 else math.nan)
        straight = np.flatnonzero(data.scalars[idx, proj] > 0.5)
        regrets["straight_on"].append(float(regret[straight[0]]) if len(straight) else math.nan)
        b = softmax_beliefs(costs[d], model.temperature_m)
        top.append(float(b.max()))
        hit.append(bool(fastest[d][int(np.argmax(b))]))
    belief_ece, belief_table = reliability(np.array(top), np.array(hit))
    summary = {k: {"mean_m": round(float(np.nanmean(v)), 3), "over_5m": round(float(np.nanmean(np.array(v) > 5.0)), 3),
                   "decisions": int(np.sum(np.isfinite(v)))} for k, v in regrets.items()}
    return {
        "candidates": int(len(data)),
        "decisions": int(data.decisions),
        "episodes": len(data.episodes),
        "share_leading_to_goal": round(float(ok.mean()), 3),
        "p_success": {"auc": round(roc_auc(p, ok), 3), "log_loss": round(logloss, 4), "ece": round(ece, 3),
                      "reliability": table},
        "success_m_error": {"mae": round(float(np.abs(s_err).mean()), 2), "median_abs": round(float(np.median(np.abs(s_err))), 2),
                            "mean": round(float(s_err.mean()), 2),
                            "mae_route_estimate": round(float(np.abs(base[ok] - data.success_m[ok]).mean()), 2)},
        "explore_m_error": {"mae": round(float(np.abs(e_err).mean()), 2) if len(e_err) else None,
                            "median_abs": round(float(np.median(np.abs(e_err))), 2) if len(e_err) else None},
        "to_go_m_error": _to_go_error(data, raw, base),
        "beliefs": {"temperature_m": model.temperature_m, "top_belief_ece": round(belief_ece, 3),
                    "reliability": belief_table},
        "regret_per_decision": summary,
    }


def _to_go_error(data: Dataset, raw: np.ndarray, base: np.ndarray) -> dict[str, float] | None:
    """The predicted true distance on against the truth (a model with that output), beside
    the route estimate's error, over the candidates with a true way on."""
    if raw.shape[1] < 4:
        return None
    truth = data.true_route_m.astype(float) - data.scalars[:, SCALAR_NAMES.index("geodesic_m")]
    ok = np.isfinite(truth)
    predicted = base * np.exp(np.clip(raw[:, 3], -3.0, 4.0))
    err = predicted[ok] - truth[ok]
    return {"mae": round(float(np.abs(err).mean()), 2), "median_abs": round(float(np.median(np.abs(err))), 2),
            "mae_route_estimate": round(float(np.abs(base[ok] - truth[ok]).mean()), 2)}
