"""Latency of one VLM decision against n, with a local server that takes a fixed time.

The server (tests/vlm_servers.py, OpenAI Chat Completions wire protocol on 127.0.0.1)
answers every request after ``--delay`` seconds. Sent one after another, n samples
would take n x delay; sent concurrently, as the scorer does, about one delay plus the
client's overhead (prompt rendering, SDK). Prints the median decision time per n
over ``--repeat`` decisions with the real ``openai`` client.

    python benchmarks/bench_vlm_concurrency.py [--delay 0.5] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from vlm_servers import VLMServer, answer, junction_view  # noqa: E402

from vlmnav.scoring.vlm import VLMScorer  # noqa: E402
from vlmnav.settings import Settings  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--delay", type=float, default=0.5, help="server time per request [s]")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--samples", type=int, nargs="+", default=[1, 3, 5, 8])
    args = parser.parse_args()
    os.environ.setdefault("OPENAI_API_KEY", "sk-local-benchmark-key")
    server = VLMServer("chat").start()
    labels = junction_view(Settings()).labels  # the answer names the view's own candidates
    server.script = [answer(dict(zip(labels, (0.2, 0.5, 0.3), strict=True)), delay_s=args.delay)]
    try:
        print(f"server delay {args.delay:g} s per request; median of {args.repeat} decisions")
        print(f"{'n':>3} {'decision [s]':>13} {'sequential would be [s]':>24} {'in flight':>10}")
        for n in args.samples:
            s = Settings().updated(vlm={"model": "openai:gpt-4.1", "base_url": server.base_url, "samples": n})
            scorer = VLMScorer(s)
            view = junction_view(s)
            scorer.score(view)  # warm-up: fonts, SDK modules
            server.max_in_flight = 0
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                result = scorer.score(view)
                times.append(time.perf_counter() - t0)
                assert result.samples_ok == n, result.failures
            print(f"{n:>3} {statistics.median(times):>13.3f} {n * args.delay:>24.1f} {server.max_in_flight:>10}")
    finally:
        server.stop()


if __name__ == "__main__":
    main()
