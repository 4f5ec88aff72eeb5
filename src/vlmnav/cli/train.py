"""``vlmnav train --floorplans DIR --out DIR``: train the learned subgoal model.

Runs episodes in training worlds (HouseExpo floor plans, procedural offices and
houses), records every decision with its true labels, fits the network with PyTorch
(``pip install 'vlmnav[train]'``), optionally drives more episodes with it (``--rounds``,
DAgger), and calibrates its beliefs on validation worlds never trained on. The same seed
gives the same episodes; a killed run resumes where it stopped. With the defaults it
takes about an hour and a half on two cores.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vlmnav.cli import plain_help
from vlmnav.errors import ConfigError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train the learned subgoal model on floor plans (needs PyTorch)",
        description=plain_help(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from vlmnav.training.pipeline import TrainingPlan

    d = TrainingPlan("", "")
    parser.add_argument("--floorplans", type=Path, required=True, metavar="DIR",
                        help="the HouseExpo corpus folder (index.tsv and png/)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="working folder (resumable)")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--houses", type=int, default=d.houses, help="HouseExpo training plans")
    parser.add_argument("--offices", type=int, default=d.offices, help="procedural training offices")
    parser.add_argument("--procedural-houses", type=int, default=d.procedural_houses)
    parser.add_argument("--validation-houses", type=int, default=d.validation_houses)
    parser.add_argument("--validation-offices", type=int, default=d.validation_offices)
    parser.add_argument("--rounds", type=int, default=d.rounds, help="DAgger rounds after the first")
    parser.add_argument("--dagger-every", type=int, default=d.dagger_every,
                        help="DAgger rounds drive in every N-th training world")
    parser.add_argument("--epochs", type=int, default=d.epochs)
    parser.add_argument("--jobs", type=int, default=d.jobs, help="parallel episodes")
    parser.add_argument("--write", type=Path, metavar="NPZ", help="also write the model here")
    parser.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from vlmnav.training.pipeline import TrainingPlan, train

    if not (args.floorplans / "index.tsv").is_file():
        raise ConfigError(f"no floor-plan index at {args.floorplans / 'index.tsv'}")
    for name in ("houses", "offices", "procedural_houses", "validation_houses", "validation_offices",
                 "rounds", "dagger_every", "epochs", "jobs"):
        least = 1 if name in ("dagger_every", "epochs", "jobs") else 0
        if getattr(args, name) < least:
            raise ConfigError(f"--{name.replace('_', '-')} must be at least {least}")
    plan = TrainingPlan(
        floorplans=str(args.floorplans), out=str(args.out), seed=args.seed, houses=args.houses,
        offices=args.offices, procedural_houses=args.procedural_houses,
        validation_houses=args.validation_houses, validation_offices=args.validation_offices,
        rounds=args.rounds, dagger_every=args.dagger_every, epochs=args.epochs, jobs=args.jobs,
    )
    train(plan, str(args.write) if args.write else None)
    return 0
