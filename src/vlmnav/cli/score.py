"""``vlmnav score``: one decision by a vision-language model, explained.

``vlmnav score MAP --robot X Y --goal X Y --model SPEC [--samples N]
[--format image|string] [--observed-radius R] [--out DIR] [--json] [--config FILE]``

Builds the planning view (map options as for ``vlmnav candidates``), asks the
model ``--samples`` times at once, aggregates, and prints the decision: the
subgoal, every candidate's belief, MAD and justifications, where the decision
came from (vlm, fallback or direct) and why, latency and tokens. With ``--out``
it writes ``map.png`` (the map the model saw; ``map.txt`` too with the string
format), ``decision.png`` (the map, beliefs and MADs), ``decision.json`` and,
unless the settings name another, the request transcript ``transcript.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from vlmnav.candidates.view import build_planning_view
from vlmnav.cli.candidates import add_map_arguments, load_occupancy, settings_from_args
from vlmnav.errors import ConfigError
from vlmnav.planner.decision import Decision
from vlmnav.planner.planner import Planner
from vlmnav.scoring.vlm import VLMScorer


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "score",
        help="one decision by a vision-language model",
        description="Ask a VLM which candidate subgoal reaches the goal fastest (n samples, "
        "median and MAD) and show why.",
    )
    add_map_arguments(p)
    p.add_argument(
        "--model",
        metavar="SPEC",
        help="provider:name, e.g. openai:gpt-4.1-2025-04-14, openai-responses:NAME, "
        "anthropic:NAME, gemini:NAME, replay:TRANSCRIPT.jsonl (default: vlm.model of --config)",
    )
    p.add_argument("--samples", type=int, metavar="N", help="samples, sent concurrently (default 3)")
    p.add_argument("--format", choices=("image", "string"), help="map format sent to the model")
    p.add_argument("--out", type=Path, metavar="DIR", help="write map, decision figure and JSON here")
    p.add_argument("--json", action="store_true", help="print the decision as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    vlm: dict = {}
    if args.model:
        vlm["model"] = args.model
    if args.samples is not None:
        if args.samples < 1:
            raise ConfigError(f"--samples must be at least 1, got {args.samples}")
        vlm["samples"] = args.samples
    if args.out is not None and settings.vlm.transcript is None:
        vlm["transcript"] = str(args.out / "transcript.jsonl")
    render = {"format": args.format} if args.format else {}
    settings = settings.updated(vlm=vlm, render=render)
    if not settings.vlm.model:
        raise ConfigError("no model: pass --model SPEC (e.g. openai:gpt-4.1-2025-04-14)")

    t0 = time.perf_counter()
    occupancy = load_occupancy(args, settings)
    view = build_planning_view(occupancy, tuple(args.robot), tuple(args.goal), settings)
    t1 = time.perf_counter()
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)  # before tokens are spent: a bad --out fails free
    planner = Planner(settings, scorer=VLMScorer(settings))
    decision = planner.decide_view(view)
    decision.timings["perception_s"] = t1 - t0
    decision.timings["total_s"] = time.perf_counter() - t0

    if args.out is not None:
        write_outputs(decision, args.out)
    if args.json:
        json.dump(decision.to_dict(), sys.stdout, indent=2)
        print()
    else:
        print_decision(decision)
        if args.out is not None:
            written = f"{args.out}/map.png, decision.png, decision.json"
            transcript = Path(settings.vlm.transcript) if settings.vlm.transcript else None
            if transcript is not None and transcript.exists():
                written += f"; transcript {transcript}"
            print(f"written: {written}")
    return 0


def write_outputs(decision: Decision, out: Path) -> None:
    """``map.png`` (and ``map.txt``), ``decision.png`` and ``decision.json`` in ``out``."""
    from vlmnav.render.figure import decision_figure
    from vlmnav.render.image import render_window_png
    from vlmnav.render.text import render_window_string

    view = decision.view
    out.mkdir(parents=True, exist_ok=True)
    (out / "decision.json").write_text(json.dumps(decision.to_dict(), indent=2) + "\n", encoding="utf-8")
    if view is None:
        return
    settings = view.settings
    (out / "map.png").write_bytes(render_window_png(view, settings.render.image_px))
    if settings.render.format == "string":
        (out / "map.txt").write_text(render_window_string(view) + "\n", encoding="utf-8")
    decision_figure(view, decision.scores, out / "decision.png")


def print_decision(decision: Decision) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    x, y = decision.subgoal_xy
    head = f"subgoal {decision.label or '(goal)'} at ({x:.2f}, {y:.2f}) m, source {decision.source}"
    if decision.scorer and decision.scorer != decision.source:
        head += f" ({decision.scorer})"
    console.print(head, markup=False)
    if decision.fallback_reason:
        console.print(f"fallback reason: {decision.fallback_reason}", markup=False)
    if decision.goal_note:
        console.print(f"note: {decision.goal_note}", markup=False)
    if decision.scores:
        table = Table(title_justify="left")
        for col in ("label", "belief", "MAD", "samples", "justification (first sample)"):
            table.add_column(col, justify="right" if col in ("belief", "MAD") else "left")
        for s in decision.scores:
            mark = " *" if s.label == decision.label else ""
            table.add_row(
                s.label + mark,
                f"{s.belief:.3f}",
                f"{s.mad:.3f}",
                " ".join(f"{p:.2f}" for p in s.samples),
                s.justifications[0] if s.justifications else "",
            )
        console.print(table)
    console.print(
        f"samples {decision.samples_ok}/{decision.samples_requested} usable; tokens "
        f"{decision.input_tokens} in, {decision.output_tokens} out; cost "
        f"{'unknown (no price in vlm.prices_per_mtok)' if decision.cost_usd is None else f'${decision.cost_usd:.4f}'}; "
        f"{decision.timings.get('total_s', 0.0):.2f} s",
        markup=False,
    )
    for failure in decision.failures:
        console.print(f"  failed: {failure}", markup=False)
