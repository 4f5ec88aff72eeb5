"""``replay:PATH``: answers served from a recorded transcript, offline.

Every sample the scorer recorded ends in one *final* transcript line (its
answer, or why it failed). Replay indexes those lines by (prompt hash, sample
index) and serves them back in the recorded order: the k-th time a prompt is
asked for sample j, it gets the k-th recorded outcome of that key (the last
one again once they run out). A recorded failure is replayed as the same
failure, so a recorded experiment re-runs to identical decisions, with no
network and no waiting. Tokens are the recorded ones, those of billed failures
(refusals) included, and an answer the recorded run had from its cache replays
as cached, so reports of the re-run show what the experiment cost. Each outcome
also brings back when its sample was done, so that a simulated clock advances
by what the recorded decision took, retries, waits and deadline included.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from contextlib import nullcontext
from pathlib import Path

from vlmnav.scoring.backends.base import RequestFailed, VLMRequest, VLMResponse
from vlmnav.scoring.transcript import read_transcript


class ReplayBackend:
    """Serves the final outcomes recorded in the transcript at ``path``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.spec = f"replay:{self.path}"
        self._outcomes: dict[tuple[str, int], list[dict]] = defaultdict(list)
        models: Counter[str] = Counter()
        for record in read_transcript(self.path):
            if not record.get("final") or "prompt_hash" not in record:
                continue
            self._outcomes[(record["prompt_hash"], int(record["sample_index"]))].append(record)
            if record.get("model"):
                models[record["model"]] += 1
        # the recorded model, so that costs come out as in the recorded run
        self.model = models.most_common(1)[0][0] if models else "replay"
        self._served: Counter[tuple[str, int]] = Counter()

    def __len__(self) -> int:
        return sum(len(v) for v in self._outcomes.values())

    def client(self):
        return nullcontext(None)

    def parameters(self, request: VLMRequest) -> dict:
        return {"replay_of": str(self.path)}

    def fingerprint(self) -> dict:
        return {}  # the spec names the transcript, which decides every answer

    async def complete(self, client, request: VLMRequest) -> VLMResponse:
        key = (request.prompt_hash, request.sample_index)
        outcomes = self._outcomes.get(key)
        if not outcomes:
            raise RequestFailed(
                f"replay: {self.path.name} has no answer for prompt {request.prompt_hash[:12]} "
                f"sample {request.sample_index}",
                retryable=False,
            )
        k = self._served[key]
        self._served[key] += 1
        record = outcomes[min(k, len(outcomes) - 1)]
        elapsed = record.get("elapsed_s")  # absent from transcripts of older versions
        recorded = VLMResponse(
            text=record["text"] if record.get("text") is not None else "",
            input_tokens=int(record.get("input_tokens") or 0),
            output_tokens=int(record.get("output_tokens") or 0),
            latency_s=float(record.get("latency_s") or 0.0),
            model=record.get("response_model") or self.model,
            request_id=record.get("request_id"),
            finish_reason=record.get("finish_reason"),
            cached=bool(record.get("cached")),
            elapsed_s=float(elapsed) if elapsed is not None else None,
        )
        if record.get("text") is None:
            raise RequestFailed(
                record.get("failure") or "recorded failure", retryable=False, response=recorded
            )
        return recorded
