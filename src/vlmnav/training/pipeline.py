"""``vlmnav train``: the one seeded command that makes the learned subgoal model.

1. **Worlds.** Training: HouseExpo plans of the ``train`` split
   (:func:`~vlmnav.training.floorplans.plan_split`), procedural offices and procedural
   houses with seeds from 1000 on. Validation, never trained on: HouseExpo plans of the
   ``validation`` split and procedural offices with seeds from 2000 on. The 17
   development buildings, the Willow Garage office and the evaluation's procedural
   seeds (1 to 10) are neither: they are for the benchmarks.
2. **Round 0.** One episode per training world, driven in turn by the oracle (a random
   candidate at 30 % of the decisions) and by the structural offline scorer (15 %).
3. **Fit** the network on every round so far (:mod:`vlmnav.training.fit`).
4. **Rounds 1 ..** One episode in every ``dagger_every``-th training world with the model
   just fitted driving (10 %): the states it leads itself into, as DAgger collects them.
   Fit again, on every round.
5. **Validation.** Episodes on the validation worlds with the structural scorer and
   with the final model driving; the beliefs' temperature is calibrated there, and the
   model card's figures are measured there.

Everything lands in ``OUT``: the episode files of each round (a second run skips the
episodes already there, so a killed run resumes), each round's model (kept too: run
again, only what is missing is done, and the temperature and card are made again with
the decision rule of the settings of the time), ``card.json``, the final
``subgoal_model.npz`` and ``minutes.json`` (each run's wall time: the card's minutes are
their total, so a resumed training counts whole).
"""

from __future__ import annotations

import json
import multiprocessing
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vlmnav.errors import ConfigError
from vlmnav.scoring.learned.inputs import InputSpec
from vlmnav.scoring.learned.network import SubgoalModel, load_subgoal_model
from vlmnav.settings import Settings
from vlmnav.training.collect import EpisodeJob, run_job
from vlmnav.training.floorplans import PREFIX, choose_plans, read_index

FIRST_TRAINING_SEED = 1000
FIRST_VALIDATION_SEED = 2000
OFFICE_SIZES = ((40, 30), (60, 40), (30, 24), (80, 50))
HOUSE_SIZES = ("20x15", "16x12", "24x16")


@dataclass(frozen=True)
class TrainingPlan:
    """How much of everything (the command's options)."""

    floorplans: str
    out: str
    seed: int = 0
    houses: int = 1200
    offices: int = 250
    procedural_houses: int = 100
    validation_houses: int = 60
    validation_offices: int = 20
    rounds: int = 0
    dagger_every: int = 2
    epochs: int = 10
    jobs: int = 2
    min_floor_m2: float = 50.0


def training_worlds(plan: TrainingPlan, split: str) -> list[tuple[str, tuple[float, ...]]]:
    """``(world spec, pair distances)`` of the training or validation worlds."""
    plans = read_index(plan.floorplans)
    if split == "train":
        houses = choose_plans(plans, "train", plan.houses, plan.min_floor_m2, plan.seed)
        offices, proc_houses, first = plan.offices, plan.procedural_houses, FIRST_TRAINING_SEED
    else:
        houses = choose_plans(plans, "validation", plan.validation_houses, plan.min_floor_m2, plan.seed)
        offices, proc_houses, first = plan.validation_offices, 0, FIRST_VALIDATION_SEED
    worlds = [(PREFIX + p.id, (10.0, 6.0)) for p in houses]
    for i in range(offices):
        w, h = OFFICE_SIZES[i % len(OFFICE_SIZES)]
        worlds.append((f"procedural:{first + i}:{w}x{h}", (15.0, 10.0)))
    for i in range(proc_houses):
        worlds.append((f"procedural-house:{first + i}:{HOUSE_SIZES[i % len(HOUSE_SIZES)]}", (10.0, 6.0)))
    return worlds


def _seed(*parts: Any) -> int:
    return zlib.crc32(json.dumps(parts).encode())


def collection(
    plan: TrainingPlan, folder: str, worlds, behaviours, model: str | None, each: bool = True
) -> list[EpisodeJob]:
    """The jobs of one collection: each world with each ``(behaviour, epsilon)``, or
    (``each=False``) with one of them in turn."""
    jobs = []
    for i, (world, distances) in enumerate(worlds):
        for behaviour, epsilon in (behaviours if each else [behaviours[i % len(behaviours)]]):
            seed = _seed(plan.seed, folder, world, behaviour)
            name = f"{zlib.crc32(f'{world}/{behaviour}'.encode()):08x}.npz"
            jobs.append(EpisodeJob(
                world=world, seed=seed, behaviour=behaviour, epsilon=epsilon,
                out=str(Path(plan.out) / folder / name), distances_m=distances,
                floorplans=plan.floorplans, model=model if behaviour == "learned" else None,
            ))
    return jobs


def run_collection(jobs: list[EpisodeJob], processes: int, log=print, label: str = "") -> list[Path]:
    """Run the jobs whose files are missing; the files of all of them."""
    todo = [j for j in jobs if not Path(j.out).exists()]
    t0 = time.perf_counter()
    if todo:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(processes) as pool:
            for i, _ in enumerate(pool.imap_unordered(run_job, todo, chunksize=1), 1):
                if i % 50 == 0 or i == len(todo):
                    rate = (time.perf_counter() - t0) / i
                    log(f"  {label}: {i}/{len(todo)} episodes, {rate:.1f} s each, "
                        f"{rate * (len(todo) - i) / 60:.0f} min to go")
    return [Path(j.out) for j in jobs]


def train(plan: TrainingPlan, write: str | None = None, log=print) -> SubgoalModel:
    """Run the whole pipeline (module docstring); the final model."""
    from vlmnav.training.fit import (
        DEFAULT_LAYERS,
        calibrate,
        evaluate,
        fit_network,
        load_dataset,
        predict,
    )

    try:
        import torch  # noqa: F401
    except ImportError:
        raise ConfigError(
            "vlmnav train needs PyTorch: pip install 'vlmnav[train]' (on a CPU-only machine "
            "pip install torch --index-url https://download.pytorch.org/whl/cpu first)"
        ) from None
    out = Path(plan.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(json.dumps(plan.__dict__, indent=1))
    spec = InputSpec()
    settings = Settings()  # the scorer's decision rule, as the model is calibrated and measured with
    t_start = time.perf_counter()
    train_worlds = training_worlds(plan, "train")
    log(f"{len(train_worlds)} training worlds")
    files: list[Path] = []
    model_path: Path | None = None
    model: SubgoalModel | None = None
    for r in range(plan.rounds + 1):
        behaviours = [("oracle", 0.3), ("structural", 0.15)] if r == 0 else [("learned", 0.1)]
        worlds = train_worlds if r == 0 else train_worlds[r % plan.dagger_every :: plan.dagger_every]
        jobs = collection(plan, f"round{r}", worlds, behaviours, str(model_path) if model_path else None, each=False)
        files += run_collection(jobs, plan.jobs, log, f"round {r}")
        model_path = out / f"model_round{r}.npz"
        if model_path.exists():  # fitted by an earlier run of the same plan
            model = load_subgoal_model(model_path)
            continue
        data = load_dataset(files)
        log(f"round {r}: {data.decisions} decisions, {len(data)} candidates from {len(files)} episodes")
        weights = fit_network(data, spec, DEFAULT_LAYERS, plan.epochs, seed=plan.seed + r, log=log)
        model = SubgoalModel(spec, DEFAULT_LAYERS, weights, 2.0, {})
        model.save(model_path)
        del data
    assert model is not None and model_path is not None
    val_worlds = training_worlds(plan, "validation")
    jobs = collection(plan, "validation", val_worlds, [("structural", 0.0), ("learned", 0.0)], str(model_path))
    val = load_dataset(run_collection(jobs, plan.jobs, log, "validation"))
    model.temperature_m = calibrate(val, predict(model, val), settings.learned)
    card = evaluate(model, val, settings.learned)
    card["validation_episodes"] = _episode_summary(val.episodes)
    minutes = _add_minutes(out, (time.perf_counter() - t_start) / 60)
    model.meta = {
        "how": "vlmnav train: Learning over Subgoals Planning labels from the truth of training "
        "worlds, a CNN fitted with PyTorch (binary cross-entropy, Huber and expected-regret losses), "
        f"{plan.rounds} DAgger round{'' if plan.rounds == 1 else 's'} after the first",
        "command": _command(plan),
        "training_worlds": {
            "houseexpo_plans": plan.houses, "procedural_offices": plan.offices,
            "procedural_houses": plan.procedural_houses, "first_seed": FIRST_TRAINING_SEED,
        },
        "validation_worlds": {
            "houseexpo_plans": plan.validation_houses, "procedural_offices": plan.validation_offices,
            "first_seed": FIRST_VALIDATION_SEED,
        },
        "validation": card,
        "minutes": round(minutes, 1),  # every run on OUT until now: a resumed training counts whole
    }
    final = model.save(out / "subgoal_model.npz")
    (out / "card.json").write_text(json.dumps(model.meta, indent=1))
    log(f"wrote {final} ({minutes:.0f} min); temperature {model.temperature_m:.2f} m")
    if write:
        model.save(write)
        log(f"wrote {write}")
    return model


def _add_minutes(out: Path, minutes: float) -> float:
    """Record one run's wall time in ``OUT/minutes.json``; the total of every run on ``OUT``."""
    path = out / "minutes.json"
    runs = json.loads(path.read_text())["runs"] if path.exists() else []
    runs.append(round(minutes, 1))
    path.write_text(json.dumps({"runs": runs}))
    return sum(runs)


def _episode_summary(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for behaviour in sorted({e["behaviour"] for e in episodes}):
        mine = [e for e in episodes if e["behaviour"] == behaviour and e.get("optimal_length_m")]
        ok = [e for e in mine if e["success"]]
        out[behaviour] = {
            "episodes": len(mine),
            "success": len(ok),
            "mean_ratio": round(sum(e["path_length_m"] / e["optimal_length_m"] for e in ok) / max(len(ok), 1), 3),
        }
    return out


def _command(plan: TrainingPlan) -> str:
    return (
        f"vlmnav train --floorplans FLOORPLANS --out OUT --seed {plan.seed} --houses {plan.houses} "
        f"--offices {plan.offices} --procedural-houses {plan.procedural_houses} "
        f"--validation-houses {plan.validation_houses} --validation-offices {plan.validation_offices} "
        f"--rounds {plan.rounds} --dagger-every {plan.dagger_every} --epochs {plan.epochs}"
    )
