"""The paper's scorer: ask a vision-language model, n times at once, and aggregate.

One decision (docs/how-it-works.md, stages 5-7):

1. build the prompt (the paper's developer prompt, the map as an image or a
   string, robot, goal or projection and candidates) and the answer schema;
2. send ``vlm.samples`` requests **concurrently** (never one after another),
   at most ``vlm.max_concurrency`` in flight, each bounded by
   ``vlm.request_timeout_s``;
3. retry a request on 429, 5xx, timeouts and lost connections with
   exponential backoff and full jitter, waiting at least what ``retry-after``
   (or ``retry-after-ms``) asks, at most ``vlm.max_retries`` times, and never
   when the wait would pass the decision deadline;
4. at ``vlm.decision_deadline_s`` use whatever has arrived and cancel the rest;
5. parse every answer (renormalised, rejected when unusable), count the
   failures, aggregate the good ones with median and MAD.

Nothing a server or a network does raises: when no sample is usable the
result has no scores and a ``fallback_reason``, and the planner's fallback
decides. Every attempt is appended to the transcript (``vlm.transcript``);
answers are reused from the cache (``vlm.cache_dir``) when present.
"""

from __future__ import annotations

import asyncio
import dataclasses
import hashlib
import json
import random
import time
import uuid
import warnings
from collections.abc import Coroutine
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, TypeVar

from vlmnav.candidates.view import PlanningView
from vlmnav.scoring.aggregate import AggregationError, aggregate
from vlmnav.scoring.backends import make_backend
from vlmnav.scoring.backends.base import Backend, RequestFailed, VLMRequest, VLMResponse
from vlmnav.scoring.backends.replay import ReplayBackend
from vlmnav.scoring.base import ScoreResult
from vlmnav.scoring.cache import AnswerCache, cache_key
from vlmnav.scoring.cost import cost_usd
from vlmnav.scoring.prompt import build_prompt
from vlmnav.scoring.schema import (
    SCHEMA_NAME,
    AnswerError,
    ParsedAnswer,
    answer_schema,
    parse_answer,
)
from vlmnav.scoring.transcript import Transcript, redact
from vlmnav.settings import Settings

T = TypeVar("T")

#: Finish reasons of an answer the output token limit cut off (OpenAI Chat, Responses,
#: Anthropic, Gemini): an unparsable answer with one is said to be cut, not malformed.
_CUT_SHORT = ("length", "incomplete", "max_tokens", "MAX_TOKENS")


@dataclass
class _Sample:
    """How one sample went: its attempts, its answer, or why it has none.

    ``responses`` holds every reply the provider billed (a refusal's too, and in a
    replay the recorded accounting of a failure), ``answer`` the one whose text was
    parsed. ``elapsed_s``: when the sample was done, in seconds from the start of its
    decision (in a replay: when the recorded one was).
    """

    index: int
    attempts: int = 0
    responses: list[VLMResponse] = field(default_factory=list)
    answer: VLMResponse | None = None
    parsed: ParsedAnswer | None = None
    failure: str | None = None
    cached: bool = False
    in_flight: bool = False
    finished: bool = False
    elapsed_s: float | None = None


def _run_blocking(coro: Coroutine[Any, Any, T]) -> T:
    """Run ``coro`` on an event loop of its own, like :func:`asyncio.run` except that it
    does not wait for the loop's default executor.

    The SDKs resolve host names in that executor's threads, which no cancellation
    stops: a resolver that hangs would hold ``asyncio.run`` long past the decision
    deadline. So the loop gets an executor of its own that is shut down without
    waiting (and with queued lookups cancelled); a stuck thread ends when its lookup
    does, and its result goes nowhere.
    """
    loop = asyncio.new_event_loop()
    executor = ThreadPoolExecutor(thread_name_prefix="vlmnav-lookup")
    loop.set_default_executor(executor)
    try:
        return loop.run_until_complete(coro)
    finally:
        try:
            leftovers = asyncio.all_tasks(loop)
            for task in leftovers:
                task.cancel()
            if leftovers:  # gather() of nothing would look for the thread's current loop
                loop.run_until_complete(asyncio.gather(*leftovers, return_exceptions=True))
            loop.run_until_complete(loop.shutdown_asyncgens())
        finally:
            executor.shutdown(wait=False, cancel_futures=True)
            loop.close()


def backoff_s(attempt: int, initial_s: float, max_s: float, rng: random.Random) -> float:
    """Wait before retry ``attempt`` (1, 2, ...): full jitter over an exponential cap,
    ``uniform(0, min(max_s, initial_s * 2**(attempt - 1)))``, so that samples that
    failed together do not retry together.

    >>> b = [backoff_s(a, 0.5, 8.0, random.Random(0)) for a in (1, 2, 6)]
    >>> 0 <= b[0] <= 0.5 and 0 <= b[1] <= 1.0 and 0 <= b[2] <= 8.0
    True
    """
    return rng.uniform(0.0, min(max_s, initial_s * 2 ** (attempt - 1)))


class VLMScorer:
    """Scores candidates by sampling a vision-language model (the paper's method).

    Raises :class:`~vlmnav.errors.BackendError` at construction when the model spec is
    invalid, an optional SDK is missing or no credentials are set: those are the
    user's to fix. After that, ``score`` never raises for what a server does.

    Parameters
    ----------
    settings
        ``settings.vlm`` configures sampling, timeouts, retries, transcript and cache;
        ``settings.render`` the map format and image size.
    backend
        The provider; default: from the model spec ``settings.vlm.model``.

    Examples
    --------
    A replay of an empty transcript has no answer for any prompt: the result has no
    scores and says why, so that the planner's fallback takes over.

    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from vlmnav.candidates.view import build_planning_view
    >>> from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D
    >>> from vlmnav.scoring.backends.replay import ReplayBackend
    >>> s = np.full((200, 40), UNKNOWN, np.uint8); s[:100, 5:35] = FREE
    >>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
    >>> empty = pathlib.Path(tempfile.mkdtemp()) / "empty.jsonl"; _ = empty.write_text("")
    >>> result = VLMScorer(Settings(), backend=ReplayBackend(empty)).score(view)
    >>> result.scores, result.samples_failed, result.fallback_reason[:43]
    ([], 3, 'no usable VLM answer: 3 of 3 samples failed')
    """

    name = "vlm"

    def __init__(self, settings: Settings | None = None, backend: Backend | None = None) -> None:
        self.settings = settings or Settings()
        self.backend = backend if backend is not None else make_backend(self.settings.vlm)
        vlm = self.settings.vlm
        self.transcript = Transcript(vlm.transcript) if vlm.transcript else None
        self.cache = AnswerCache(vlm.cache_dir) if vlm.cache_dir else None
        self._rng = random.Random()

    # -- entry points ----------------------------------------------------------

    def score(self, view: PlanningView) -> ScoreResult:
        """Blocking :meth:`ascore`, back by the deadline even when a name lookup hangs (see
        :func:`_run_blocking`); inside a running event loop it runs in a worker thread (with
        its own loop) so that it neither blocks on nor nests in the caller's loop."""
        try:
            asyncio.get_running_loop()
        except RuntimeError:
            return _run_blocking(self.ascore(view))
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="vlmnav-vlm") as pool:
            return pool.submit(_run_blocking, self.ascore(view)).result()

    async def ascore(self, view: PlanningView) -> ScoreResult:
        """One decision's beliefs, returned by the decision deadline whatever happens."""
        t0 = time.perf_counter()
        vlm = self.settings.vlm
        loop = asyncio.get_running_loop()
        deadline = loop.time() + vlm.decision_deadline_s
        if not view.candidates:
            return ScoreResult(scores=[], source=self.name, fallback_reason="no candidates to score")
        prompt = build_prompt(view, self.settings.render.format, self.settings.render.image_px)
        labels = list(prompt.labels)
        schema = answer_schema(labels)
        requests = [
            VLMRequest(
                model=self.backend.model,
                developer=prompt.developer,
                user_text=prompt.user_text,
                image_png=prompt.image_png,
                schema=schema,
                schema_name=SCHEMA_NAME,
                temperature=vlm.temperature,
                max_output_tokens=vlm.max_output_tokens,
                timeout_s=vlm.request_timeout_s,
                prompt_hash=prompt.content_hash,
                sample_index=j,
            )
            for j in range(vlm.samples)
        ]
        context = {
            "decision": uuid.uuid4().hex[:12],
            "spec": self.backend.spec,
            "model": self.backend.model,
            "prompt_hash": prompt.content_hash,
            "image_sha256": prompt.image_sha256,
            "map_format": prompt.map_format,
            "labels": labels,
        }
        samples = [_Sample(j) for j in range(vlm.samples)]
        limit = asyncio.Semaphore(vlm.max_concurrency)
        try:
            async with self.backend.client() as client:
                tasks = [
                    asyncio.create_task(self._guarded(
                        self._run_sample(client, r, s, labels, limit, deadline, t0, context), r, s, t0, context
                    ))
                    for r, s in zip(requests, samples, strict=True)
                ]
                try:
                    _, pending = await asyncio.wait(tasks, timeout=max(deadline - loop.time(), 0.0))
                except asyncio.CancelledError:
                    # the caller gave the decision up (a newer map, its own timeout): its
                    # samples go too, unrecorded, not on against a client about to close
                    for task in tasks:
                        task.cancel()
                    await asyncio.gather(*tasks, return_exceptions=True)
                    raise
                for task in pending:
                    task.cancel()
                if pending:
                    await asyncio.gather(*pending, return_exceptions=True)
        except Exception as exc:  # opening or closing the SDK client: a backend problem
            for s in samples:
                if not s.finished:
                    s.failure = f"client error: {type(exc).__name__}: {exc}"
                    self._finish(s, t0)
                    self._record(context, requests[s.index], s, final=True)
        for s in samples:
            if not s.finished:
                if s.attempts == 0:
                    cut = f"never sent: waiting for one of vlm.max_concurrency's {vlm.max_concurrency} slots"
                elif s.in_flight:
                    earlier = f"; attempt {s.attempts - 1}: {s.failure}" if s.failure else ""
                    cut = f"cut during attempt {s.attempts}{earlier}"
                else:
                    cut = f"cut waiting to retry; attempt {s.attempts}: {s.failure}"
                s.failure = f"deadline: no answer within {vlm.decision_deadline_s:g} s ({cut})"
                self._finish(s, t0)
                self._record(context, requests[s.index], s, final=True)
        return self._result(samples, labels, time.perf_counter() - t0)

    # -- one sample ------------------------------------------------------------

    async def _guarded(
        self, run: Coroutine[Any, Any, None], request: VLMRequest, sample: _Sample, started: float, context: dict
    ) -> None:
        """``run`` (a sample's :meth:`_run_sample`), with any exception it lets out (a bug)
        turned into the sample's recorded failure, named, instead of a task that dies unrecorded."""
        try:
            await run
        except Exception as exc:
            if sample.finished:  # only the record of a finished sample failed: nothing to add
                raise
            sample.failure = f"internal error: {type(exc).__name__}: {exc}"
            self._finish(sample, started)
            self._record(context, request, sample, final=True)

    async def _run_sample(
        self,
        client,
        request: VLMRequest,
        sample: _Sample,
        labels: list[str],
        limit: asyncio.Semaphore,
        deadline: float,
        started: float,
        context: dict,
    ) -> None:
        vlm = self.settings.vlm
        loop = asyncio.get_running_loop()
        key = None
        if self.cache is not None:
            key = self._cache_key(request)
            cached = self.cache.get(key)
            if cached is not None:
                sample.cached = True
                self._accept(sample, cached, labels)
                self._finish(sample, started)
                self._record(context, request, sample, final=True, reply=cached)
                return
        while True:
            response: VLMResponse | None = None
            async with limit:
                sample.attempts += 1
                sample.in_flight = True
                try:
                    response = await asyncio.wait_for(
                        self.backend.complete(client, request), timeout=vlm.request_timeout_s
                    )
                except RequestFailed as exc:
                    failure = exc
                except TimeoutError:
                    failure = RequestFailed(f"timeout after {vlm.request_timeout_s:g} s", retryable=True)
                except Exception as exc:  # a backend bug or an SDK surprise: count it, go on
                    failure = RequestFailed(f"{type(exc).__name__}: {exc}", retryable=False)
                # (not in a finally: a sample cut by the deadline is cut in flight)
                sample.in_flight = False
            if response is not None:
                self._accept(sample, response, labels)
                self._finish(sample, started)
                # only an answer that parsed: a rejected one would fail again from the cache
                if key is not None and sample.parsed is not None:
                    try:
                        self.cache.put(key, sample.answer)
                    except OSError as exc:  # the answer stands; only the cache misses it
                        warnings.warn(f"vlm.cache_dir: answer not stored ({exc})", RuntimeWarning, stacklevel=1)
                self._record(context, request, sample, final=True, reply=sample.answer)
                return
            if failure.response is not None:  # no answer, but billed (a refusal)
                self._count(sample, failure.response)
            retries_left = sample.attempts <= vlm.max_retries
            wait = backoff_s(sample.attempts, vlm.backoff_initial_s, vlm.backoff_max_s, self._rng)
            if failure.retry_after_s is not None:
                wait = max(wait, failure.retry_after_s)
            if not failure.retryable:
                sample.failure = failure.reason
            elif not retries_left:
                sample.failure = f"{failure.reason} (after {sample.attempts} attempts)"
            elif loop.time() + wait >= deadline:
                sample.failure = f"{failure.reason} (no retry: a {wait:.2g} s wait would pass the deadline)"
            else:
                sample.failure = failure.reason
                self._record(context, request, sample, final=False, reply=failure.response)
                await asyncio.sleep(wait)
                continue
            self._finish(sample, started)
            self._record(context, request, sample, final=True, reply=failure.response)
            return

    def _count(self, sample: _Sample, reply: VLMResponse) -> None:
        """Add a billed reply to the sample's accounting; a replayed one that the recorded
        run had from its cache makes the sample a cached one (it cost nothing)."""
        sample.responses.append(reply)
        sample.cached = sample.cached or reply.cached
        if reply.elapsed_s is not None:
            sample.elapsed_s = reply.elapsed_s

    def _accept(self, sample: _Sample, response: VLMResponse, labels: list[str]) -> None:
        # a server that echoes what it was sent puts the key in the answer itself; the
        # text goes on to the cache, the transcript, the analysis and the justifications
        if isinstance(response.text, str):
            response = dataclasses.replace(response, text=redact(response.text))
        self._count(sample, response)
        sample.answer = response
        try:
            sample.parsed = parse_answer(response.text, labels)
            sample.failure = None
        except AnswerError as exc:
            sample.failure = str(exc)
            if response.finish_reason in _CUT_SHORT:
                sample.failure = f"cut short by the output limit (finish reason {response.finish_reason!r}): {exc}"
        except Exception as exc:  # a parser bug costs this answer, named, not the sample's record
            sample.failure = f"answer not parsed ({type(exc).__name__}: {exc})"

    def _finish(self, sample: _Sample, started: float) -> None:
        """Mark the sample done: now, or when the recorded one was if it was replayed.

        A cache hit is done now too (at once): a decision that mixed hits with live calls
        took its wall time, which a replay reproduces as its slowest sample's.
        """
        sample.finished = True
        if sample.elapsed_s is not None:  # replayed, with the time recorded
            return
        if isinstance(self.backend, ReplayBackend) and sample.responses:
            # a transcript of an older version, which kept no time: the calls' latencies
            sample.elapsed_s = sum(r.latency_s for r in sample.responses)
        else:
            sample.elapsed_s = time.perf_counter() - started

    def _cache_key(self, request: VLMRequest) -> str:
        schema_hash = hashlib.sha256(json.dumps(request.schema, sort_keys=True).encode()).hexdigest()
        parameters = {**self.backend.parameters(request), "schema_sha256": schema_hash}
        # the endpoint, role and image detail change the answer as much as the parameters
        parameters["backend"] = self.backend.fingerprint()
        return cache_key(self.backend.spec, parameters, request.prompt_hash, request.sample_index)

    # -- accounting ------------------------------------------------------------

    def _record(
        self,
        context: dict,
        request: VLMRequest,
        sample: _Sample,
        final: bool,
        reply: VLMResponse | None = None,
    ) -> None:
        """Append one attempt to the transcript; ``reply`` is what the provider billed for it
        (the answer, or a refusal), whose accounting goes along."""
        if self.transcript is None:
            return
        try:
            self._append(context, request, sample, final, reply)
        except OSError as exc:  # a full disk, say: the answers stand, only the record is lost
            warnings.warn(f"vlm.transcript: record not written ({exc})", RuntimeWarning, stacklevel=1)

    def _append(
        self, context: dict, request: VLMRequest, sample: _Sample, final: bool, reply: VLMResponse | None
    ) -> None:
        # a final record with an answer: the text arrived (parsed, or rejected by the parser)
        answered = final and sample.answer is not None
        record = {
            **context,
            "event": "answer" if answered else ("failure" if final else "retry"),
            "final": final,
            "sample_index": request.sample_index,
            "attempt": sample.attempts,
            "cached": sample.cached,
            "parameters": {**self.backend.parameters(request), "timeout_s": request.timeout_s},
            "user_text": request.user_text,
            "text": sample.answer.text if answered else None,
            "beliefs": sample.parsed.beliefs if (final and sample.parsed) else None,
            "failure": sample.failure,
        }
        if final:
            # what a replay reports as this sample's time, retries, waits and deadline included
            record["elapsed_s"] = sample.elapsed_s
        if reply is not None:
            record.update(
                latency_s=reply.latency_s,
                input_tokens=reply.input_tokens,
                output_tokens=reply.output_tokens,
                cost_usd=None
                if sample.cached
                else cost_usd(
                    self.backend.model,
                    reply.input_tokens,
                    reply.output_tokens,
                    self.settings.vlm.prices_per_mtok,
                ),
                request_id=reply.request_id,
                response_model=reply.model,
                finish_reason=reply.finish_reason,
            )
        self.transcript.append(record)

    def _model_latency(self, samples: list[_Sample], wall_s: float) -> float:
        """The decision's latency for a simulated clock, so that a replayed episode runs on
        the recorded timeline: when every answer came from the cache (now, or in the
        recorded run), the slowest one's latency when it was first asked; in a replay, when
        the last recorded sample was done; ``wall_s`` for live calls."""
        if all(s.cached and s.answer is not None for s in samples):
            return max(s.answer.latency_s for s in samples)
        if isinstance(self.backend, ReplayBackend):
            return max(s.elapsed_s or 0.0 for s in samples)
        return wall_s

    def _result(self, samples: list[_Sample], labels: list[str], latency_s: float) -> ScoreResult:
        good = [s for s in samples if s.parsed is not None]
        # an error body may echo what it was sent: keep credentials out of the result too
        failures = [redact(f"sample {s.index}: {s.failure}") for s in samples if s.parsed is None]
        spent = [r for s in samples if not s.cached for r in s.responses]
        input_tokens = sum(r.input_tokens for r in spent)
        output_tokens = sum(r.output_tokens for r in spent)
        cost = cost_usd(self.backend.model, input_tokens, output_tokens, self.settings.vlm.prices_per_mtok)
        result = ScoreResult(
            scores=[],
            source=self.name,
            model_latency_s=self._model_latency(samples, latency_s),
            samples_requested=len(samples),
            samples_ok=len(good),
            samples_failed=len(samples) - len(good),
            failures=failures,
            latency_s=latency_s,
            input_tokens=input_tokens,
            output_tokens=output_tokens,
            cost_usd=cost if spent else 0.0,  # None: tokens spent at no known price
        )
        if not good:
            result.fallback_reason = (
                f"no usable VLM answer: {len(samples)} of {len(samples)} samples failed ("
                + "; ".join(failures)
                + ")"
            )
            return result
        try:
            scores = aggregate([s.parsed.beliefs for s in good], labels)
        except AggregationError as exc:
            result.fallback_reason = f"VLM answers unusable: {exc}"
            return result
        for score in scores:
            score.justifications = [s.parsed.justifications.get(score.label, "") for s in good]
        result.scores = scores
        result.analysis = "\n\n".join(f"[sample {s.index}] {s.parsed.analysis}" for s in good)
        return result
