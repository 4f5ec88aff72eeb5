"""Would a map completion learned on *real* buildings make the offline scorer better on real ones?

``research/probe_map_completion.py`` found that a U-Net learned on procedural buildings
tells walls in unseen space apart in procedural buildings but not in the 17 real ones,
and so did not help there. This probe asks whether the missing piece is data of the
right kind: the same net, trained on real buildings only, each evaluated building held
out (``--folds`` groups of buildings, leave one group out), in three stages kept in
``OUT`` (a second run goes on from what is there):

1. ``snapshots.npz``: at every fourth decision of episodes on the 17 buildings of
   ``benchmarks/eval_offline.py``, on pairs sampled by the same rule as the evaluation's
   but with another seed (``--pairs`` per building; every third episode driven by the
   oracle, the others by the shipped scorer), the route region of the robot's map and of
   the truth, with the building's index.
2. ``fold<F>.pt``: for each fold, the net trained on the snapshots of the buildings *not*
   in that fold (:func:`probe_map_completion.train`'s loss and schedule); the precision
   and recall of its walls on the fold's buildings are printed.
3. Episodes on the evaluation's own pairs of the 17 buildings: the offline scorer with
   the completion costs of ``probe_map_completion`` (``1 + LAMBDA p``, LAMBDA chosen
   there on procedural pairs), each building with the net that never saw it, beside
   ``dynus`` and the shipped scorer (read from, or run into, ``--eval-out``).

Nothing here is built into vlmnav: it needs PyTorch (``pip install torch``).

    python research/probe_real_completion.py --out runs/probe-real-completion \\
        [--eval-out runs/eval-offline] [--pairs 8] [--folds 4] [--run-folds K] [--jobs 2]
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import time
from pathlib import Path

import _benchmarks_path  # noqa: F401  (benchmarks/ on sys.path, for eval_offline)
import numpy as np
from eval_offline import BUDGETS, DEV_MAPS, MIN_GEODESIC_M, eval_rows
from probe_map_completion import (
    EPOCHS,
    LAMBDA,
    completion_scorer,
    make_net,
    near_unknown,
    planes,
    snapshot_episode,
    torch_or_exit,
    train_step,
    wall_quality,
)
from probe_offline_features import print_removal, probe_episodes

from vlmnav.bench.suite import Suite, expand_suite
from vlmnav.errors import ConfigError
from vlmnav.maps.grid import OCCUPIED, UNKNOWN

#: The evaluation samples its pairs with seed 0; the training pairs use this one.
TRAINING_SAMPLE_SEED = 1


def training_pairs(pairs: int) -> list[dict]:
    """``pairs`` start/goal pairs per building, by the evaluation's rule with another seed."""
    out = []
    for name in DEV_MAPS:
        for min_geodesic_m in MIN_GEODESIC_M:
            suite = Suite.model_validate({
                "name": "train-real",
                "budgets": BUDGETS,
                "worlds": [{"map": name, "sample": {
                    "count": pairs, "seed": TRAINING_SAMPLE_SEED, "min_detour_ratio": 1.3,
                    "min_geodesic_m": min_geodesic_m}}],
                "planners": [{"name": "dynus"}],
            })
            try:
                out += [s.model_dump() for s in expand_suite(suite)]
            except ConfigError:
                continue
            break
    return out


def fold_of(building: str, folds: int) -> int:
    return DEV_MAPS.index(building) % folds


def collect(path: Path, pairs: int, jobs: int) -> None:
    t0 = time.perf_counter()
    specs = training_pairs(pairs)
    work = [(s, "oracle" if i % 3 == 0 else "offline") for i, s in enumerate(specs)]
    observed, truth, building = [], [], []
    with multiprocessing.get_context("spawn").Pool(jobs) as pool:
        for spec, kept in zip(specs, pool.imap(snapshot_episode, work), strict=True):
            for o, t in kept:
                observed.append(o)
                truth.append(t)
                building.append(DEV_MAPS.index(spec["world"]))
    np.savez_compressed(
        path, observed=np.array(observed, dtype=object), truth=np.array(truth, dtype=object),
        building=np.array(building),
    )
    print(f"{len(observed)} snapshots of {len(work)} episodes in {time.perf_counter() - t0:.0f} s", flush=True)


def train_on(observed: list[np.ndarray], truth: list[np.ndarray], model_path: Path) -> None:
    """:func:`probe_map_completion.train` on regions of several sizes (batches of one size)."""
    torch = torch_or_exit()
    torch.manual_seed(0)
    by_shape: dict[tuple[int, int], list[int]] = {}
    for i, o in enumerate(observed):
        by_shape.setdefault(o.shape, []).append(i)
    tensors = {}
    for shape, idx in by_shape.items():
        x = np.stack([planes(observed[i]) for i in idx])
        y = np.stack([(truth[i] == OCCUPIED) for i in idx]).astype(np.float32)
        m = np.stack([near_unknown(observed[i])[0] & (truth[i] != UNKNOWN) for i in idx]).astype(np.float32)
        tensors[shape] = tuple(torch.tensor(a) for a in (x, y, m))
    net = make_net(torch)
    optimiser = torch.optim.Adam(net.parameters(), 1e-3)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for epoch in range(EPOCHS):
        batches = [(shape, j) for shape, (xt, _, _) in tensors.items()
                   for j in torch.randperm(len(xt)).split(32)]
        total = 0.0
        for b in rng.permutation(len(batches)):
            shape, j = batches[b]
            xt, yt, mt = tensors[shape]
            total += train_step(torch, net, optimiser, xt[j], yt[j], mt[j])
        print(f"  epoch {epoch}: loss {total:.2f} ({time.perf_counter() - t0:.0f} s)", flush=True)
    torch.save(net.state_dict(), model_path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/probe-real-completion"))
    parser.add_argument("--eval-out", type=Path, default=Path("runs/eval-offline"))
    parser.add_argument("--pairs", type=int, default=8, help="training pairs per building")
    parser.add_argument("--folds", type=int, default=4, help="groups of buildings held out in turn")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument(
        "--run-folds", type=int, default=None, metavar="K",
        help="train and evaluate only the first K folds (their buildings' pairs): a quicker look",
    )
    args = parser.parse_args()
    run_folds = args.folds if args.run_folds is None else min(args.run_folds, args.folds)
    torch_or_exit()
    args.out.mkdir(parents=True, exist_ok=True)
    snapshots = args.out / "snapshots.npz"
    if not snapshots.exists():
        collect(snapshots, args.pairs, args.jobs)
    data = np.load(snapshots, allow_pickle=True)
    observed, truth, building = list(data["observed"]), list(data["truth"]), data["building"]
    fold = np.array([b % args.folds for b in building])
    for f in range(run_folds):
        path = args.out / f"fold{f}.pt"
        train_idx = np.flatnonzero(fold != f)
        if not path.exists():
            print(f"fold {f}: training on {len(train_idx)} snapshots of "
                  f"{len(set(building[train_idx]))} buildings", flush=True)
            train_on([observed[i] for i in train_idx], [truth[i] for i in train_idx], path)
        held = np.flatnonzero(fold == f)
        names = ", ".join(DEV_MAPS[b] for b in sorted(set(building[held])))
        wall_quality(f"fold {f} held out ({len(held)} snapshots: {names})", path,
                     [observed[i] for i in held], [truth[i] for i in held])

    by_group, eval_pairs = eval_rows(args.eval_out, args.jobs)
    label = f"offline, real completion costs 1 + {LAMBDA:g} p"
    work = [
        (s, label, functools.partial(completion_scorer, str(args.out / f"fold{fold_of(s['world'], args.folds)}.pt")))
        for s in eval_pairs["dev"]
        if fold_of(s["world"], args.folds) < run_folds
    ]
    done = probe_episodes(args.out / "eval_episodes.jsonl", work, args.jobs)
    held = {s["world"] for s, _, _ in work}
    print(f"dev maps ({len(held)} of the 17 real buildings, folds 0..{run_folds - 1}), each with the net "
          "that never saw it: success, excess removed vs dynus [95 %]")
    print_removal([r for r in by_group["dev"] + done if r["world"] in held], ["structural", label])


if __name__ == "__main__":
    main()
