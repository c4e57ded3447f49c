"""The LLM planner of the paper: describe the scene in words, ask for an action, say how the trial went, repeat.

The language model sits behind :class:`ChatClient`. Two clients are built in: ``stub``, offline and deterministic
(a simple rule on the feedback, answering in the same text protocol, so the whole prompt → reply → parse → feedback
loop runs without a network), and ``openai``, an OpenAI-compatible chat endpoint (a local llama.cpp, vLLM or Ollama
server) configured by ``PHYPLAN_LLM_BASE_URL``, ``PHYPLAN_LLM_MODEL`` and ``PHYPLAN_LLM_API_KEY`` or by options.

The reply is untrusted input. A reply without a number for every parameter, or with a non-finite one, is re-asked
up to ``retries`` times, then replaced by a uniformly random action; an out-of-bounds value is clamped and the model
is told so; a client error or timeout counts as a bad reply. Every such event is kept in the trial's plan report.

The HTTP client holds each request to a total deadline of ``timeout`` seconds (connecting, sending, the headers and
the whole body: a server that trickles bytes is cut off), reads at most :data:`MAX_REPLY_BYTES`, follows no
redirect (so the API key is sent to the configured server and nowhere else), and parses replies in linear time.
"""

from __future__ import annotations

import contextlib
import http.client
import json
import math
import os
import re
import socket
import threading
import time
import urllib.parse
from typing import Any, Literal, Protocol

import numpy as np
from pydantic import Field

from phyplan.core.options import PluginOptions
from phyplan.core.planner import Planner
from phyplan.core.task import Task
from phyplan.core.types import Context, Observation, PlanReport

# `name = number`; a name starts only where no name character precedes it, so every position of a long word is not
# a fresh start (that made the match quadratic), and `\s*` runs are bounded: linear time in the reply's length
_PAIR = re.compile(
    r"(?<![a-z0-9_])([a-z][a-z0-9_]*)[ \t]{0,16}=[ \t]{0,16}([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan|inf|-inf)",
    re.I,
)
MAX_REPLY_BYTES = 1 << 18  # an ACTION line is a few hundred bytes; a longer reply is refused, not parsed
MAX_PARSED_CHARS = 1 << 16  # the text of a reply that is searched for the action


class ChatClient(Protocol):
    def complete(self, messages: list[dict[str, str]]) -> str: ...


_STRENGTH_MODES = ("release_angle", "release_velocity", "z", "vx", "vy", "vz")


def action_text(names: tuple[str, ...], action: np.ndarray) -> str:
    return ", ".join(f"{n}={v:.4f}" for n, v in zip(names, action, strict=True))


class StubClient:
    """Offline and deterministic: starts at the middle of every range, then nudges the first parameter (aim) on
    LEFT/RIGHT feedback and the strength parameter (a release angle or height; else the last) on SHORT/OVERSHOT, from
    the action the feedback names, by a step that halves each time."""

    def __init__(self, task: Task):
        self.space = task.action_space
        modes = [p.mode for p in self.space.params]
        self.strength = next((i for i, m in enumerate(modes) if m in _STRENGTH_MODES), len(modes) - 1)

    def complete(self, messages: list[dict[str, str]]) -> str:
        lo, hi = self.space.low, self.space.high
        action, step, k = (lo + hi) / 2, 0.25, self.strength
        for m in messages:
            text = m["content"]
            if m["role"] != "user" or not text.startswith("FEEDBACK"):
                continue
            found = dict(_PAIR.findall(text.split(":", 2)[1] if text.count(":") >= 2 else ""))
            if all(n in found for n in self.space.names):
                action = np.array([float(found[n]) for n in self.space.names])
            if "LEFT" in text:
                action[0] -= step * (hi[0] - lo[0])
            elif "RIGHT" in text:
                action[0] += step * (hi[0] - lo[0])
            if "SHORT" in text:
                action[k] += step * (hi[k] - lo[k])
            elif "OVERSHOT" in text:
                action[k] -= step * (hi[k] - lo[k])
            step /= 2
        return "ACTION: " + action_text(self.space.names, np.clip(action, lo, hi))


class OpenAIClient:
    """POST {base_url}/chat/completions on an OpenAI-compatible server, within a total deadline of ``timeout`` s."""

    def __init__(
        self, base_url: str | None = None, model: str | None = None, api_key: str | None = None, timeout: float = 30.0
    ):
        self.base_url = (base_url or os.environ.get("PHYPLAN_LLM_BASE_URL", "http://127.0.0.1:8080/v1")).rstrip("/")
        self.model = model or os.environ.get("PHYPLAN_LLM_MODEL", "default")
        self.api_key = api_key or os.environ.get("PHYPLAN_LLM_API_KEY", "")
        if not (isinstance(timeout, int | float) and math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"timeout must be a positive number of seconds, got {timeout!r}")
        self.timeout = float(timeout)
        url = urllib.parse.urlsplit(self.base_url)
        if url.scheme not in ("http", "https") or not url.hostname:
            raise ValueError(f"base_url must be an http:// or https:// URL, got {self.base_url!r}")
        self._url = url

    def complete(self, messages: list[dict[str, str]]) -> str:
        body = json.dumps({"model": self.model, "messages": messages, "temperature": 0}).encode()
        headers = {"Content-Type": "application/json", "Content-Length": str(len(body))}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        raw = self._post(f"{self._url.path}/chat/completions", body, headers)
        data = json.loads(raw)
        content = data["choices"][0]["message"]["content"]
        if not isinstance(content, str):
            raise ValueError(f"the reply's content is a {type(content).__name__}, not text")
        return content

    def _post(self, path: str, body: bytes, headers: dict[str, str]) -> bytes:
        """The body of a 200 reply, read within the deadline; a watchdog closes the socket when time is up."""
        url = self._url
        kind = http.client.HTTPSConnection if url.scheme == "https" else http.client.HTTPConnection
        conn = kind(url.hostname or "", url.port, timeout=self.timeout)  # never empty: checked when built
        deadline = time.monotonic() + self.timeout
        expired = threading.Event()

        def cut() -> None:
            expired.set()
            sock = conn.sock
            if sock is not None:
                with contextlib.suppress(OSError):  # already closed
                    sock.shutdown(socket.SHUT_RDWR)

        watchdog = threading.Timer(self.timeout, cut)
        watchdog.daemon = True
        watchdog.start()
        try:
            conn.request("POST", path, body=body, headers=headers)
            response = conn.getresponse()
            if 300 <= response.status < 400:
                raise ConnectionError(
                    f"the server answered {response.status} (a redirect to {response.getheader('Location', '?')!r});"
                    " redirects are not followed, so the API key goes to the configured server only"
                )
            if response.status != 200:
                raise ConnectionError(f"the server answered HTTP {response.status} {response.reason}")
            chunks, size = [], 0
            while True:
                if time.monotonic() > deadline:
                    raise TimeoutError
                chunk = response.read1(1 << 16)
                if not chunk:
                    break
                size += len(chunk)
                if size > MAX_REPLY_BYTES:
                    raise ValueError(f"the reply is longer than {MAX_REPLY_BYTES} bytes")
                chunks.append(chunk)
            if expired.is_set():
                raise TimeoutError
            return b"".join(chunks)
        except (OSError, http.client.HTTPException) as exc:
            if expired.is_set() or isinstance(exc, TimeoutError):
                raise TimeoutError(f"no complete reply within the {self.timeout:g} s deadline") from None
            raise
        finally:
            watchdog.cancel()
            conn.close()


def describe(task: Task, context: Context) -> str:
    """The scene, the actions and the goal in words, from the task spec."""
    spec = task.spec
    lines = [f"Task: {spec.description.strip() or spec.name}", "Objects:"]
    for obj in spec.objects:
        where = getattr(obj, "position", None) or getattr(obj, "pivot", None)
        at = f" at ({', '.join(f'{v:.3f}' for v in where)})" if where is not None and obj.name != spec.goal else ""
        lines.append(f"- {obj.name}: a {obj.type}{at}")
    lines.append(
        f"The piece to deliver is '{spec.piece}'. The goal is at ({context.goal[0]:.3f}, {context.goal[1]:.3f})."
    )
    lines.append("Action parameters:")
    for p in task.action_space.params:
        lines.append(
            f"- {p.name}: {p.description or p.mode + ' of ' + p.object}, in [{p.low:.4f}, {p.high:.4f}] {p.unit}"
        )
    names = ", ".join(f"{n}=<number>" for n in task.action_space.names)
    lines.append(f"Answer with one line: ACTION: {names}")
    return "\n".join(lines)


def feedback(context: Context, landing: tuple[float, float, float], success: bool, tol: float = 0.02) -> str:
    """How a trial went, in the plane of the table: wrong half, left or right by d, short or overshot by d, or goal."""
    if success:
        return "FEEDBACK: GOAL"
    start = np.array(context.piece_start[:2])
    to_goal, to_land = np.array(context.goal[:2]) - start, np.array(landing[:2]) - start
    d = float(np.hypot(*(to_land - to_goal)))
    if float(to_goal @ to_land) < 0:
        return f"FEEDBACK: WRONG HALF, {d:.3f} m from the goal"
    unit = to_goal / max(float(np.hypot(*to_goal)), 1e-9)
    lateral = float(unit[0] * to_land[1] - unit[1] * to_land[0])  # > 0: the piece went left of the goal's line
    along = float(to_land @ unit) - float(np.hypot(*to_goal))
    parts = []
    if abs(lateral) > tol:
        parts.append(f"{'LEFT' if lateral > 0 else 'RIGHT'} by {abs(lateral):.3f} m")
    if abs(along) > tol:
        parts.append(f"{'OVERSHOT' if along > 0 else 'FELL SHORT'} by {abs(along):.3f} m")
    return "FEEDBACK: " + (", ".join(parts) if parts else f"CLOSE, {d:.3f} m from the goal")


class LLMPlanner(Planner):
    """Asks a language model for each action; ``client`` is ``stub`` or ``openai``."""

    id = "llm"

    class Options(PluginOptions):
        client: Literal["stub", "openai"] = Field(
            "stub", description="the offline stub, or an OpenAI-compatible chat endpoint"
        )
        retries: int = Field(2, ge=0, le=100, description="re-asks after a reply without a valid action")
        timeout: float = Field(30.0, gt=0, le=3600, description="openai: the deadline of one request (s)")
        base_url: str | None = Field(None, description="openai: the endpoint (default: $PHYPLAN_LLM_BASE_URL)")
        model: str | None = Field(None, description="openai: the model name (default: $PHYPLAN_LLM_MODEL)")

    def __init__(self, task: Task, **options: Any):
        super().__init__(task)
        o = self.options = self.Options(**options)
        if o.client == "openai":
            self.client: ChatClient = OpenAIClient(o.base_url, o.model, timeout=o.timeout)
        else:
            self.client = StubClient(task)
        self.retries = o.retries
        self.messages: list[dict[str, str]] = []

    def _start(self, context: Context) -> None:
        self.messages = [
            {"role": "system", "content": "You plan physical actions. Reply with exactly one ACTION line."},
            {"role": "user", "content": describe(self.task, context)},
        ]

    def parse(self, reply: str) -> tuple[np.ndarray | None, list[str]]:
        """The action in a reply, clamped to the bounds, or None; and what was wrong with it."""
        space, notes = self.task.action_space, []
        found = {k.lower(): v for k, v in _PAIR.findall(reply[:MAX_PARSED_CHARS])}
        missing = [n for n in space.names if n not in found]
        if missing:
            return None, [f"the reply gives no number for {missing}"]
        values = np.array([float(found[n]) for n in space.names])
        if not np.all(np.isfinite(values)):
            return None, ["the reply has a non-finite value"]
        clamped = np.clip(values, space.low, space.high)
        for n, v, c in zip(space.names, values, clamped, strict=True):
            if v != c:
                notes.append(f"{n}={v:.4g} is out of bounds; clamped to {c:.4g}")
        return clamped, notes

    def _propose(self, rng: np.random.Generator) -> np.ndarray:
        events: list[str] = []
        action = None
        for attempt in range(self.retries + 1):
            try:
                reply = self.client.complete(self.messages)
            except Exception as exc:  # the model's side is untrusted: any failure is a bad reply
                events.append(f"attempt {attempt + 1}: no usable reply ({type(exc).__name__}: {exc})")
                continue
            action, notes = self.parse(reply)
            shown = "ACTION: " + action_text(self.task.action_space.names, action) if action is not None else reply
            self.messages.append({"role": "assistant", "content": shown[:2000]})
            events += [f"attempt {attempt + 1}: {n}" for n in notes]
            if action is not None:
                if notes:
                    self.messages.append({"role": "user", "content": "NOTE: " + "; ".join(notes)})
                break
            self.messages.append(
                {
                    "role": "user",
                    "content": "Your reply could not be used: " + "; ".join(notes) + ". Answer with one ACTION line.",
                }
            )
        if action is None:
            action = self.task.action_space.sample(rng)
            events.append("no usable reply: a uniformly random action instead")
        self.report = PlanReport(
            candidates=action[None],
            values=np.array([math.nan]),
            chosen=0,
            predicted_reward=math.nan,
            notes="; ".join(events),
        )
        return action

    def _observe(self, observation: Observation) -> None:
        assert self.context is not None
        text = feedback(self.context, observation.outcome.landing, observation.score.success)
        done = action_text(self.task.action_space.names, observation.action)  # what ran, which may not be the reply
        self.messages.append({"role": "user", "content": text.replace("FEEDBACK:", f"FEEDBACK for ACTION: {done}:", 1)})
