"""Local HTTP servers that speak the real wire protocols of VLM providers.

``VLMServer(protocol)`` answers OpenAI Chat Completions (``/v1/chat/completions``),
OpenAI Responses (``/v1/responses``) or Anthropic Messages (``/v1/messages``) on
127.0.0.1 with an OS-chosen port. Every request is recorded (headers without
credentials, the JSON body, when it arrived and when its answer finished) and
answered by the next scripted :class:`Behaviour` (the last one repeats): an answer
built from a belief dict, raw text, an HTTP error with ``retry-after``, a hang,
a reset connection, or a body trickled out byte by byte.

Fixtures that start and stop these servers live in ``conftest_vlm.py``.
"""

from __future__ import annotations

import dataclasses
import json
import socket
import struct
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

OPENAI_TEST_KEY = "sk-test-0123456789abcdefSECRET"
ANTHROPIC_TEST_KEY = "sk-ant-test-0123456789SECRET"
CREDENTIAL_HEADERS = {"authorization", "x-api-key", "api-key"}


@dataclass
class Behaviour:
    """What the server does with one request.

    ``kind``: ``answer`` (a 200 with ``text`` as the model's output), ``favour``
    (all belief to the label ``text``, for the labels of the request's schema), ``status``
    (an error ``status`` with ``headers``; with ``echo_credentials`` its message
    repeats the credential header it received, as careless servers do, and an answer
    puts it in place of ``{credentials}`` in its text), ``hang`` (say nothing until the server
    stops), ``reset`` (drop the connection with a TCP RST), ``trickle`` (a 200 whose
    body arrives one byte every ``trickle_s``). ``delay_s`` waits before acting.
    ``finish_reason`` is a Chat Completions answer's; the token counts are sent as
    given, even when they are no numbers.
    """

    kind: str = "answer"
    text: str = ""
    delay_s: float = 0.0
    status: int = 200
    headers: dict = field(default_factory=dict)
    trickle_s: float = 0.05
    input_tokens: int = 1000
    output_tokens: int = 200
    echo_credentials: bool = False
    message: str = ""
    content: object = None
    finish_reason: str = "stop"


def answer_text(beliefs: dict, analysis: str = "The corridor leads on.") -> str:
    """The JSON the answer schema asks for, justification before belief."""
    body = {"analysis": analysis}
    for label, belief in beliefs.items():
        body[label] = {"justification": f"why {label}", "belief": belief}
    return json.dumps(body)


def answer(beliefs: dict, delay_s: float = 0.0, **kw) -> Behaviour:
    return Behaviour("answer", answer_text(beliefs), delay_s=delay_s, **kw)


def raw(text: str, delay_s: float = 0.0) -> Behaviour:
    return Behaviour("answer", text, delay_s=delay_s)


def status(code: int, retry_after: str | None = None, retry_after_ms: str | None = None) -> Behaviour:
    headers = {}
    if retry_after is not None:
        headers["retry-after"] = retry_after
    if retry_after_ms is not None:
        headers["retry-after-ms"] = retry_after_ms
    return Behaviour("status", status=code, headers=headers)


def favour(label: str) -> Behaviour:
    """All belief to ``label``, the others 0, for whatever candidates the request's
    schema lists (for views whose labels the test does not fix)."""
    return Behaviour("favour", label)


def refuse() -> Behaviour:
    return Behaviour("refuse")


def content(value: object) -> Behaviour:
    """A Chat Completions answer whose ``message.content`` is ``value`` (not a string)."""
    return Behaviour("content", content=value)


def hang() -> Behaviour:
    return Behaviour("hang")


def reset() -> Behaviour:
    return Behaviour("reset")


def trickle(beliefs: dict, trickle_s: float = 0.05) -> Behaviour:
    return Behaviour("trickle", answer_text(beliefs), trickle_s=trickle_s)


@dataclass
class Recorded:
    path: str
    headers: dict
    body: dict
    had_credentials: bool
    t_arrived: float
    t_done: float | None = None


def _total(*counts) -> object:
    """A usage body's total, when its counts are numbers."""
    return sum(counts) if all(isinstance(c, int) for c in counts) else None


def _wire_body(protocol: str, b: Behaviour, n: int) -> dict:
    """A success body as the provider sends it."""
    if protocol == "chat":
        return {
            "id": f"chatcmpl-{n}",
            "object": "chat.completion",
            "created": int(time.time()),
            "model": "fake-model-2025-01-01",
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": b.text, "refusal": None},
                    "finish_reason": b.finish_reason,
                    "logprobs": None,
                }
            ],
            "usage": {
                "prompt_tokens": b.input_tokens,
                "completion_tokens": b.output_tokens,
                "total_tokens": _total(b.input_tokens, b.output_tokens),
            },
        }
    if protocol == "responses":
        return {
            "id": f"resp_{n}",
            "object": "response",
            "created_at": int(time.time()),
            "model": "fake-model-2025-01-01",
            "status": "completed",
            "output": [
                {
                    "type": "message",
                    "id": f"msg_{n}",
                    "status": "completed",
                    "role": "assistant",
                    "content": [{"type": "output_text", "text": b.text, "annotations": []}],
                }
            ],
            "parallel_tool_calls": True,
            "tool_choice": "auto",
            "tools": [],
            "usage": {
                "input_tokens": b.input_tokens,
                "output_tokens": b.output_tokens,
                "total_tokens": b.input_tokens + b.output_tokens,
                "input_tokens_details": {"cached_tokens": 0},
                "output_tokens_details": {"reasoning_tokens": 0},
            },
        }
    return {
        "id": f"msg_{n}",
        "type": "message",
        "role": "assistant",
        "model": "fake-claude-2025-01-01",
        "content": [{"type": "text", "text": b.text}],
        "stop_reason": "end_turn",
        "stop_sequence": None,
        "usage": {"input_tokens": b.input_tokens, "output_tokens": b.output_tokens},
    }


REFUSAL = "I can't help with that."


def _refusal_body(protocol: str, b: Behaviour, n: int) -> dict:
    """A success body in which the model refuses; the provider bills it all the same."""
    body = _wire_body(protocol, b, n)
    if protocol == "chat":
        body["choices"][0]["message"].update(content=None, refusal=REFUSAL)
    elif protocol == "responses":
        body["output"][0]["content"] = [{"type": "refusal", "refusal": REFUSAL}]
    else:
        body.update(content=[], stop_reason="refusal")
    return body


def _schema_labels(protocol: str, body: dict) -> list[str]:
    """The candidate labels the answer schema of a request requires."""
    if protocol == "chat":
        schema = body["response_format"]["json_schema"]["schema"]
    elif protocol == "responses":
        schema = body["text"]["format"]["schema"]
    else:
        schema = body["output_config"]["format"]["schema"]
    return [k for k in schema["required"] if k != "analysis"]


def _error_body(protocol: str, code: int, echo: str = "", prefix: str = "") -> dict:
    message = f"scripted {code}{prefix}" + (f" for {echo}" if echo else "")
    if protocol == "anthropic":
        return {"type": "error", "error": {"type": "api_error", "message": message}}
    return {"error": {"message": message, "type": "server_error", "code": None}}


class _Listener(ThreadingHTTPServer):
    # socketserver's default backlog of 5 makes the 6th simultaneous connection wait
    # for a SYN retransmission (1 s): far more than any test's concurrency here
    request_queue_size = 64
    daemon_threads = True


class VLMServer:
    """A scripted provider on 127.0.0.1 (see the module docstring)."""

    PATHS = {"chat": "/v1/chat/completions", "responses": "/v1/responses", "anthropic": "/v1/messages"}

    def __init__(self, protocol: str) -> None:
        self.protocol = protocol
        # by default an answer for the junction map's three candidates
        self.script: list[Behaviour] = [answer({"C1": 0.2, "P": 0.5, "C2": 0.3})]
        self.requests: list[Recorded] = []
        self.in_flight = 0
        self.max_in_flight = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._current = threading.local()  # the request each handler thread serves
        self._served = 0
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args):  # keep test output clean
                pass

            def do_POST(self):
                server._handle(self)

        self.httpd = _Listener(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.05,), daemon=True)

    @property
    def port(self) -> int:
        return self.httpd.server_address[1]

    @property
    def base_url(self) -> str:
        """What the SDK's ``base_url`` should be (OpenAI's includes ``/v1``, Anthropic's not)."""
        root = f"http://127.0.0.1:{self.port}"
        return root if self.protocol == "anthropic" else root + "/v1"

    def start(self) -> VLMServer:
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self.httpd.shutdown()
        self.httpd.server_close()

    def play(self, script: list[Behaviour]) -> None:
        """Answer the next requests with ``script`` from its start."""
        with self._lock:
            self.script = list(script)
            self._served = 0

    def _next(self) -> tuple[int, Behaviour]:
        with self._lock:
            n = self._served
            self._served += 1
            return n, self.script[min(n, len(self.script) - 1)]

    def _handle(self, h: BaseHTTPRequestHandler) -> None:
        length = int(h.headers.get("content-length") or 0)
        data = h.rfile.read(length)
        try:
            body = json.loads(data)
        except json.JSONDecodeError:
            body = {"_unparsed": data.decode("utf-8", "replace")}
        headers = {k.lower(): v for k, v in h.headers.items() if k.lower() not in CREDENTIAL_HEADERS}
        had_credentials = any(k.lower() in CREDENTIAL_HEADERS for k in h.headers)
        rec = Recorded(h.path, headers, body, had_credentials, time.perf_counter())
        self._current.rec = rec
        with self._lock:
            self.requests.append(rec)
            self.in_flight += 1
            self.max_in_flight = max(self.max_in_flight, self.in_flight)
        try:
            n, b = self._next()
            if b.delay_s and self._stop.wait(b.delay_s):
                return
            if h.path != self.PATHS[self.protocol]:
                self._send(h, 404, {"error": {"message": f"no route {h.path}"}})
            elif b.kind == "answer":
                if b.echo_credentials:
                    echo = h.headers.get("authorization") or h.headers.get("x-api-key") or ""
                    b = dataclasses.replace(b, text=b.text.replace("{credentials}", echo))
                self._send(h, 200, _wire_body(self.protocol, b, n))
            elif b.kind == "favour":
                labels = _schema_labels(self.protocol, body)
                beliefs = {label: float(label == b.text) for label in labels}
                self._send(h, 200, _wire_body(self.protocol, Behaviour(text=answer_text(beliefs)), n))
            elif b.kind == "status":
                echo = ""
                if b.echo_credentials:
                    echo = h.headers.get("authorization") or h.headers.get("x-api-key") or ""
                body = _error_body(self.protocol, b.status, echo, b.message)
                self._send(h, b.status, body, b.headers)
            elif b.kind == "refuse":
                self._send(h, 200, _refusal_body(self.protocol, b, n))
            elif b.kind == "content":
                wire = _wire_body(self.protocol, b, n)
                wire["choices"][0]["message"]["content"] = b.content
                self._send(h, 200, wire)
            elif b.kind == "hang":
                self._stop.wait(30.0)
                h.close_connection = True
            elif b.kind == "reset":
                # SO_LINGER with a zero timeout: close() sends RST instead of FIN
                h.connection.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                h.close_connection = True
            elif b.kind == "trickle":
                payload = json.dumps(_wire_body(self.protocol, b, n)).encode()
                h.send_response(200)
                h.send_header("content-type", "application/json")
                h.send_header("content-length", str(len(payload)))
                h.end_headers()
                h.wfile.flush()
                for i in range(len(payload)):
                    if self._stop.wait(b.trickle_s):
                        break
                    try:
                        h.wfile.write(payload[i : i + 1])
                        h.wfile.flush()
                    except OSError:  # the client gave up
                        break
                h.close_connection = True
        finally:
            self._leave(rec)

    def _leave(self, rec: Recorded) -> None:
        """The request ``rec`` is no longer in flight (once)."""
        with self._lock:
            if rec.t_done is None:
                self.in_flight -= 1
                rec.t_done = time.perf_counter()

    def _send(self, h: BaseHTTPRequestHandler, code: int, body: dict, headers: dict | None = None) -> None:
        payload = json.dumps(body).encode()
        # out of flight before the client can read the reply and send its next request on
        # the slot it frees, which would otherwise be counted in flight beside this one
        self._leave(self._current.rec)
        try:
            h.send_response(code)
            h.send_header("content-type", "application/json")
            h.send_header("content-length", str(len(payload)))
            h.send_header("x-request-id", f"req_{code}_{len(payload)}")
            for k, v in (headers or {}).items():
                h.send_header(k, v)
            h.end_headers()
            h.wfile.write(payload)
            h.wfile.flush()
        except OSError:  # the client went away (cancelled at its deadline)
            h.close_connection = True


# -- a small hand-made map for the VLM tests ----------------------------------------------


def junction_map():
    """A plus-shaped junction of 2 m corridors (0.1 m cells, 20 x 20 m), walled, whose
    north, east and south ends open onto unknown space; the west end is closed.

    From the robot at (5, 10) the candidates are the frontiers C1 at the north end
    (9.95, 15.95) and C2 at the south end (9.95, 4.05), and straight on, P, at the east
    end (15.95, 10.05): the goal (19, 10.5) is beyond the window and its projection on
    the window border lies in unknown space, so P is where the way toward it enters
    unknown space.
    """
    import numpy as np

    from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D

    s = np.full((200, 200), UNKNOWN, np.uint8)
    s[39:161, 89:111] = OCCUPIED
    s[89:111, 39:161] = OCCUPIED
    s[40:160, 90:110] = FREE
    s[90:110, 40:160] = FREE
    s[160, 90:110] = UNKNOWN  # east end open
    s[90:110, 160] = UNKNOWN  # north end open
    s[90:110, 39] = UNKNOWN  # south end open
    return Grid2D(s, 0.1)


ROBOT = (5.0, 10.0)
GOAL = (19.0, 10.5)


def junction_view(settings=None, robot=ROBOT):
    from vlmnav.candidates.view import build_planning_view

    return build_planning_view(junction_map(), robot, GOAL, settings)
