"""Does a map completion learned on procedural buildings make the offline scorer better on real ones?

``research/probe_offline_features.py`` found that, on the procedural validation pairs,
the scorer would meet its target if it knew the walls 2-4 m beyond what the robot has
seen. This probe tries the obvious way to guess them, before anything is built into
vlmnav, in three stages, each kept in
``OUT`` (a second run goes on from what is there):

1. ``snapshots.npz``: at every fourth decision of the fitting episodes (procedural
   offices and houses, seeds from 1000 on, as ``research/fit_offline.py``; every
   third driven by the oracle, the others by the bundled model), the route region
   (:func:`~vlmnav.scoring.offline.route_region`, 0.4 m blocks) of the robot's map and
   of the truth.
2. ``completion.pt``: a small U-Net (PyTorch, CPU; ``pip install torch``, nothing in
   vlmnav needs it) trained to tell which unknown blocks within ``REACH_BLOCKS`` of seen
   ones are walls, one world in five held out; their precision and recall by distance
   from seen space are printed.
3. Episodes: the offline scorer, unchanged but for its route estimate, which now
   charges a block of unknown space ``1 + LAMBDA p`` times its length (``p`` the
   U-Net's wall probability; :class:`CompletionScorer`, through the ``route_costs`` of
   :func:`~vlmnav.scoring.offline.candidate_evidence`), on
   ``research/tune_offline.py``'s validation pairs (procedural, seeds 2000 on) and on
   ``benchmarks/eval_offline.py``'s pairs (17 real buildings, procedural offices and
   houses), beside ``dynus`` and the shipped ``offline``; their rows are read from (or
   run into) ``--validation-out`` and ``--eval-out``, so that the runs of those scripts
   are reused. Beside them, the U-Net's precision and recall on snapshots of the real
   buildings (the shipped scorer's episodes on the eval's dev-map pairs, a measurement).

    python research/probe_map_completion.py --out runs/probe-completion [--jobs 2] \\
        [--validation-out runs/probe-offline] [--eval-out runs/eval-offline]
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import sys
import time
from pathlib import Path

import _benchmarks_path  # noqa: F401  (benchmarks/ on sys.path, for eval_offline)
import numpy as np
from eval_offline import eval_rows
from fit_offline import specs
from probe_offline_features import (
    print_eval_removal,
    print_removal,
    probe_episodes,
    validation_rows,
)
from scipy import ndimage

from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN
from vlmnav.perception.window import downsample
from vlmnav.planner.planner import Planner
from vlmnav.scoring.offline import OfflineScorer, candidate_evidence, route_region
from vlmnav.scoring.oracle import OracleScorer
from vlmnav.settings import Settings
from vlmnav.sim.episode import run_episode
from vlmnav.sim.planners import SubgoalPlanner
from vlmnav.sim.worlds import load_world

#: Unknown blocks this many blocks (0.4 m) from seen ones or nearer are predicted.
REACH_BLOCKS = 10
#: A block of unknown space with wall probability p costs 1 + LAMBDA p its length.
LAMBDA = 5.0
SNAPSHOT_EVERY = 4
EPOCHS = 10


def torch_or_exit():
    try:
        import torch
    except ImportError:
        sys.exit("this probe trains a network with PyTorch: pip install torch")
    return torch


def planes(states: np.ndarray) -> np.ndarray:
    """The network's input: free, occupied and unknown as three 0/1 planes."""
    return np.stack([states == FREE, states == OCCUPIED, states == UNKNOWN], 0).astype(np.float32)


def make_net(torch, width: int = 24):
    """A three-level U-Net with dilated convolutions at the bottom (about 130 000 weights)."""
    nn, F = torch.nn, torch.nn.functional

    def block(cin, cout, dilations=(1, 1)):
        layers = []
        for d in dilations:
            layers += [nn.Conv2d(cin, cout, 3, padding=d, dilation=d), nn.ReLU()]
            cin = cout
        return nn.Sequential(*layers)

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            c = width
            self.e1, self.e2, self.e3 = block(3, c), block(c, 2 * c), block(2 * c, 2 * c, (2, 4))
            self.d2 = block(4 * c, 2 * c, (1,))
            self.d1 = nn.Sequential(block(3 * c, c, (1,)), nn.Conv2d(c, 1, 1))

        def forward(self, x):
            a = self.e1(x)
            b = self.e2(F.max_pool2d(a, 2))
            c = self.e3(F.max_pool2d(b, 2))
            b = self.d2(torch.cat([b, F.interpolate(c, size=b.shape[-2:])], 1))
            return self.d1(torch.cat([a, F.interpolate(b, size=a.shape[-2:])], 1))[:, 0]

    return Net()


class SnapshotScorer:
    """Scores with ``inner`` and keeps the route region of the view and of the truth at
    every ``SNAPSHOT_EVERY``-th decision (reads the truth: for collecting data only)."""

    name = "snapshot"

    def __init__(self, inner, truth, settings: Settings) -> None:
        self.inner, self.truth, self.settings, self.calls, self.kept = inner, truth, settings, 0, []

    def score(self, view):
        if self.calls % SNAPSHOT_EVERY == 0:
            region = route_region(view, self.settings.offline.region_m)
            truth = downsample(self.truth, region.cell0, region.k, region.size_cells, free_fraction=1.0 / region.k**2)
            self.kept.append((region.grid.states.copy(), truth.grid.states.copy()))
        self.calls += 1
        return self.inner.score(view)


def snapshot_episode(job: tuple[dict, str]) -> list[tuple[np.ndarray, np.ndarray]]:
    spec, behaviour = job
    settings = Settings.model_validate(spec.get("settings") or {})
    world = load_world(spec["world_spec"], settings)
    inner = OracleScorer(world.truth_2d, settings) if behaviour == "oracle" else OfflineScorer(settings)
    scorer = SnapshotScorer(inner, world.truth_2d, settings)
    run_episode(world, spec["start"], spec["goal"], SubgoalPlanner("fit", Planner(settings, scorer=scorer)), settings, seed=spec["seed"])
    return scorer.kept


def collect_snapshots(path: Path, offices: int, houses: int, jobs: int) -> None:
    t0 = time.perf_counter()
    work = [(s, "oracle" if i % 3 == 0 else "offline") for i, s in enumerate(specs(offices, houses))]
    observed, truth, world = [], [], []
    with multiprocessing.get_context("spawn").Pool(jobs) as pool:
        for i, kept in enumerate(pool.imap(snapshot_episode, work)):
            for o, t in kept:
                observed.append(o)
                truth.append(t)
                world.append(i)
    np.savez_compressed(path, observed=np.array(observed), truth=np.array(truth), world=np.array(world))
    print(f"{len(observed)} snapshots of {len(work)} episodes in {time.perf_counter() - t0:.0f} s")


def near_unknown(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unknown blocks within ``REACH_BLOCKS`` of a seen one, and their distance (blocks)."""
    unknown = states == UNKNOWN
    distance = ndimage.distance_transform_edt(unknown)
    return unknown & (distance <= REACH_BLOCKS), distance


def wall_quality(title: str, model_path: Path, observed, truth) -> None:
    """Print, for thresholds of the net's wall probability, the precision and recall of
    the unknown blocks said to be walls, by distance from seen space (maps of any sizes)."""
    net = load_net(model_path)
    counts: dict[tuple[float, int], np.ndarray] = {}
    for o, t in zip(observed, truth, strict=True):
        p = wall_probability(net, o)
        near, distance = near_unknown(o)
        walls, cared = t == OCCUPIED, near & (t != UNKNOWN)  # truth unknown: outside
        for threshold in (0.5, 0.7, 0.9):
            said = p >= threshold
            for lo in (0, REACH_BLOCKS // 2):
                s = cared & (distance > lo) & (distance <= lo + REACH_BLOCKS // 2)
                c = counts.setdefault((threshold, lo), np.zeros(4))
                c += (np.count_nonzero(walls[s] & said[s]), np.count_nonzero(said[s]),
                      np.count_nonzero(walls[s]), np.count_nonzero(s))
    print(f"{title}: walls among unknown blocks, by distance from seen space")
    for (threshold, lo), (hits, said, walls, n) in counts.items():
        hi = lo + REACH_BLOCKS // 2
        print(
            f"  p >= {threshold}: {lo * 0.4:.0f}-{hi * 0.4:.0f} m precision {hits / max(said, 1):.2f} "
            f"recall {hits / max(walls, 1):.2f} (walls {walls / max(n, 1):.2f})"
        )


def train(snapshots: Path, model_path: Path) -> None:
    """Fit the U-Net on four worlds in five (masked cross-entropy on the near unknown
    blocks, flips and transposes) and save it."""
    torch = torch_or_exit()
    torch.manual_seed(0)
    data = np.load(snapshots)
    observed, truth, world = data["observed"], data["truth"], data["world"]
    x = np.stack([planes(o) for o in observed])
    y = (truth == OCCUPIED).astype(np.float32)
    near = np.array([near_unknown(o)[0] for o in observed])
    mask = (near & (truth != UNKNOWN)).astype(np.float32)  # truth unknown: outside
    held = world % 5 == 0
    net = make_net(torch)
    optimiser = torch.optim.Adam(net.parameters(), 1e-3)
    xt, yt, mt = (torch.tensor(a[~held]) for a in (x, y, mask))
    t0 = time.perf_counter()
    for epoch in range(EPOCHS):
        order = torch.randperm(len(xt))
        total = 0.0
        for i in range(0, len(xt), 32):
            j = order[i : i + 32]
            total += train_step(torch, net, optimiser, xt[j], yt[j], mt[j])
        print(f"  epoch {epoch}: loss {total:.2f} ({time.perf_counter() - t0:.0f} s)", flush=True)
    torch.save(net.state_dict(), model_path)


def train_step(torch, net, optimiser, xb, yb, mb) -> float:
    """One step on a batch (planes, walls, mask), randomly flipped and transposed: the
    masked cross-entropy, which it returns."""
    for dims, flip in (((-1,), True), ((-2,), True), (None, False)):
        if torch.rand(1) < 0.5:
            if flip:
                xb, yb, mb = xb.flip(dims), yb.flip(dims), mb.flip(dims)
            else:
                xb, yb, mb = (t.transpose(-1, -2) for t in (xb, yb, mb))
    loss = torch.nn.functional.binary_cross_entropy_with_logits(net(xb), yb, reduction="none")
    loss = (loss * mb).sum() / mb.sum().clamp(min=1)
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    return loss.item()


def held_out_quality(snapshots: Path, model_path: Path) -> None:
    """:func:`wall_quality` on the fitting worlds :func:`train` held out."""
    data = np.load(snapshots)
    held = data["world"] % 5 == 0
    observed, truth = data["observed"][held], data["truth"][held]
    wall_quality(f"held-out fitting worlds ({held.sum()} snapshots)", model_path, observed, truth)


def wall_probability(net, states: np.ndarray) -> np.ndarray:
    """The U-Net's wall probability for every block of ``states`` (a route region)."""
    torch = torch_or_exit()
    with torch.no_grad():
        return torch.sigmoid(net(torch.tensor(planes(states)[None])))[0].numpy().astype(float)


def load_net(model_path: str | Path):
    torch = torch_or_exit()
    net = make_net(torch)
    net.load_state_dict(torch.load(model_path))
    return net.eval()


def real_wall_quality(path: Path, dev_pairs: list[dict], model_path: Path, jobs: int) -> None:
    """The same precision and recall on snapshots of the real buildings: the shipped
    scorer's episodes on the eval's dev-map pairs (a measurement; nothing is fitted on them)."""
    if not path.exists():
        observed, truth = [], []
        with multiprocessing.get_context("spawn").Pool(jobs) as pool:
            for kept in pool.imap(snapshot_episode, [(s, "offline") for s in dev_pairs]):
                observed += [o for o, _ in kept]
                truth += [t for _, t in kept]
        # regions differ in size with the maps' resolutions: object arrays
        np.savez_compressed(path, observed=np.array(observed, dtype=object), truth=np.array(truth, dtype=object))
    data = np.load(path, allow_pickle=True)
    observed, truth = list(data["observed"]), list(data["truth"])
    wall_quality(f"the 17 real buildings ({len(observed)} snapshots)", model_path, observed, truth)


@functools.cache
def worker_net(model_path: str):
    """The net, loaded once per episode worker process, on one thread (the workers fill
    the cores)."""
    torch_or_exit().set_num_threads(1)
    return load_net(model_path)


class CompletionScorer(OfflineScorer):
    """The offline scorer whose route estimate charges unknown blocks by the U-Net's
    wall probability (``1 + LAMBDA p``)."""

    def __init__(self, model_path: str, settings: Settings) -> None:
        super().__init__(settings)
        self.model_path = model_path

    def evidence(self, view):
        states = route_region(view, self.settings.offline.region_m).grid.states
        p = wall_probability(worker_net(self.model_path), states)
        near, _ = near_unknown(states)
        costs = 1.0 + LAMBDA * np.where(near, p, 0.0)
        return candidate_evidence(view, self.settings.offline, route_costs=costs)


def completion_scorer(model_path: str, world, settings: Settings) -> CompletionScorer:
    return CompletionScorer(model_path, settings)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/probe-completion"))
    parser.add_argument("--offices", type=int, default=120, help="fitting offices (seeds 1000..)")
    parser.add_argument("--houses", type=int, default=120, help="fitting houses (seeds 1000..)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--first-seed", type=int, default=2000, help="validation seeds")
    parser.add_argument("--validation-out", type=Path, default=Path("runs/probe-offline"))
    parser.add_argument("--eval-out", type=Path, default=Path("runs/eval-offline"))
    args = parser.parse_args()
    torch_or_exit()
    args.out.mkdir(parents=True, exist_ok=True)
    snapshots, model_path = args.out / "snapshots.npz", args.out / "completion.pt"
    if not snapshots.exists():
        collect_snapshots(snapshots, args.offices, args.houses, args.jobs)
    if not model_path.exists():
        train(snapshots, model_path)
    held_out_quality(snapshots, model_path)
    label = f"offline, completion costs 1 + {LAMBDA:g} p"
    scorer = functools.partial(completion_scorer, str(model_path))

    rows, pair_specs = validation_rows(args.validation_out, args.first_seed, args.jobs)
    rows += probe_episodes(args.out / "validation_episodes.jsonl", [(s, label, scorer) for s in pair_specs], args.jobs)
    print(f"validation pairs (seeds {args.first_seed}.., 30 offices + 30 houses): success, excess removed vs dynus [95 %]")
    print_removal(rows, ["offline", label])

    by_group, eval_pairs = eval_rows(args.eval_out, args.jobs)
    real_wall_quality(args.out / "real_snapshots.npz", eval_pairs["dev"], model_path, args.jobs)
    work = [(s, label, scorer) for ss in eval_pairs.values() for s in ss]
    done = probe_episodes(args.out / "eval_episodes.jsonl", work, args.jobs)
    print_eval_removal(by_group, eval_pairs, done, ["structural", label])


if __name__ == "__main__":
    main()
