"""The learned subgoal model's card figures, measured on buildings it was never trained on.

Episodes on the 17 real development buildings (two pairs each, sampled by the
evaluation's rule with another seed than ``eval_offline.py``'s, so that these are not
the suite's episodes) and on validation worlds, driven once by the structural offline
scorer and once by the learned one; every decision is labelled from the truth
(:mod:`vlmnav.training.labels`). Per group it prints:

* the probability that a candidate leads to the goal: ROC AUC, log-loss, calibration;
* the cost estimates' errors (metres), beside the route estimate's own;
* the beliefs' calibration (the top belief against how often it names the fastest way);
* the regret per decision (metres: the true cost of the choice over the best
  candidate's) of the learned choice, the structural one, straight on and the oracle.

Nothing is fitted or chosen here.

    python benchmarks/eval_subgoal_model.py --out runs/eval-subgoal-model [--model NPZ] [--jobs 2]

Episode files are kept in ``OUT``; a second run only prints (``--json`` also writes
``OUT/card.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vlmnav.scoring.learned.network import load_subgoal_model
from vlmnav.training.collect import EpisodeJob
from vlmnav.training.fit import evaluate, load_dataset
from vlmnav.training.pipeline import run_collection

sys.path.insert(0, str(Path(__file__).parent))
from eval_offline import DEV_MAPS  # noqa: E402

PAIR_SEED = 7


def jobs(out: Path, model: str | None) -> dict[str, list[EpisodeJob]]:
    groups: dict[str, list[EpisodeJob]] = {"dev": []}
    for name in DEV_MAPS:
        for pair in range(2):
            for behaviour in ("structural", "learned"):
                groups["dev"].append(EpisodeJob(
                    world=name, seed=PAIR_SEED * 100 + pair, behaviour=behaviour, epsilon=0.0,
                    out=str(out / "dev" / f"{name}-{pair}-{behaviour}.npz"), distances_m=(15.0, 10.0, 6.0),
                    model=model,
                ))
    return groups


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/eval-subgoal-model"))
    parser.add_argument("--model", help="a trained model (default: the bundled one)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", action="store_true", help="also write OUT/card.json")
    args = parser.parse_args()
    model = load_subgoal_model(args.model)
    cards = {}
    for group, group_jobs in jobs(args.out, args.model).items():
        data = load_dataset(run_collection(group_jobs, args.jobs, label=group))
        cards[group] = evaluate(model, data)
    for group, card in cards.items():
        print(f"## {group}: {card['episodes']} episodes, {card['decisions']} decisions, {card['candidates']} candidates "
              f"({card['share_leading_to_goal']:.0%} lead to the goal)")
        p = card["p_success"]
        print(f"  leads to the goal: AUC {p['auc']:.3f}, log-loss {p['log_loss']:.3f}, ECE {p['ece']:.3f}")
        for row in p["reliability"]:
            print(f"    predicted {row['bin']}: {row['count']:6d} candidates, mean {row['predicted']:.2f}, "
                  f"observed {row['observed']:.2f}")
        s, e = card["success_m_error"], card["explore_m_error"]
        print(f"  cost on if it does (m): MAE {s['mae']:.2f} (route estimate {s['mae_route_estimate']:.2f}), "
              f"median |error| {s['median_abs']:.2f}, mean error {s['mean']:+.2f}")
        print(f"  cost of exploring if not (m): MAE {e['mae']}, median |error| {e['median_abs']}")
        b = card["beliefs"]
        print(f"  beliefs (temperature {b['temperature_m']:.2f} m): top-belief ECE {b['top_belief_ece']:.3f}")
        for row in b["reliability"]:
            print(f"    top belief {row['bin']}: {row['count']:5d} decisions, mean {row['predicted']:.2f}, "
                  f"the fastest {row['observed']:.2f}")
        print("  regret per decision (m; share over 5 m):")
        for name, r in card["regret_per_decision"].items():
            print(f"    {name:<12} {r['mean_m']:.2f}  ({r['over_5m']:.1%} over 5 m, {r['decisions']} decisions)")
    if args.json:
        (args.out / "card.json").write_text(json.dumps(cards, indent=1))


if __name__ == "__main__":
    main()
