"""The LLM planner: the prompt → reply → parse → feedback loop, untrusted replies, and the HTTP client."""

from __future__ import annotations

import contextlib
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, HTTPServer

import numpy as np
import pytest

from phyplan.core import make_planner
from phyplan.core.types import Context
from phyplan.plugins.planners.llm import feedback
from phyplan.run.runner import RunConfig, run


def test_the_stub_loop_runs_and_improves(tmp_path):
    records = run(
        RunConfig("launch", "llm", tmp_path / "r", contexts=2, trials=4, seed=0, log=False, simulator="pybullet")
    )
    assert len(records) == 8
    for c in (0, 1):
        regrets = [r.regret for r in records if r.context == c]
        assert regrets[-1] < regrets[0]


def test_feedback_is_computed_in_the_plane():
    ctx = Context(0, goal=(-1.0, 0.0, 0.1), piece_start=(0.0, 0.0, 0.4), init_distance=1.0)
    assert feedback(ctx, (0.5, 0.0, 0.1), False).startswith("FEEDBACK: WRONG HALF")
    assert "FELL SHORT by 0.400" in feedback(ctx, (-0.6, 0.0, 0.1), False)
    assert "OVERSHOT by 0.300" in feedback(ctx, (-1.3, 0.0, 0.1), False)
    # looking from the start toward the goal (-x), a landing at -y lies to the left
    assert "LEFT by 0.200" in feedback(ctx, (-1.0, -0.2, 0.1), False)
    assert "RIGHT by 0.200" in feedback(ctx, (-1.0, 0.2, 0.1), False)
    assert feedback(ctx, (-1.0, 0.0, 0.1), True) == "FEEDBACK: GOAL"


@pytest.mark.parametrize(
    ("reply", "expect"),
    [
        ("ACTION: phi=0.5, theta=1.0", [0.5, 1.0]),
        ("Sure! I think phi = 0.25 and THETA=0.9.", [0.25, 0.9]),
        ("ACTION: phi=9, theta=1.0", [np.pi / 2, 1.0]),
        ("ACTION: phi=nan, theta=1.0", None),
        ("I cannot help with that.", None),
        ("ACTION: phi=0.5", None),
    ],
)
def test_replies_are_parsed_as_untrusted_input(tasks, reply, expect):
    planner = make_planner("llm", tasks["launch"])
    action, notes = planner.parse(reply)
    if expect is None:
        assert action is None and notes
    else:
        assert np.allclose(action, expect)
        assert ("clamped" in " ".join(notes)) == (reply == "ACTION: phi=9, theta=1.0")


class _Server:
    """A fake OpenAI-compatible server on 127.0.0.1 that plays back a script of replies."""

    def __init__(self, script):
        self.script, self.requests = list(script), []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                outer.requests.append(json.loads(self.rfile.read(int(self.headers["Content-Length"]))))
                kind, text = outer.script.pop(0) if outer.script else ("good", "ACTION: phi=0.5, theta=1.0")
                if kind == "slow":
                    time.sleep(1.0)
                body = (
                    json.dumps({"choices": [{"message": {"content": text}}]}) if kind != "broken" else "not json"
                ).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                with contextlib.suppress(BrokenPipeError):
                    self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.httpd = HTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/v1"

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


def _plan(tasks, script, retries=2):
    server = _Server(script)
    try:
        task = tasks["launch"]
        planner = make_planner(
            "llm", task, client="openai", base_url=server.url, model="m", timeout=0.3, retries=retries
        )
        planner.start(task.context(0, 0))
        action = planner.propose(np.random.default_rng(0))
        return action, planner.report.notes, server.requests
    finally:
        server.close()


@pytest.mark.slow
def test_the_http_client_with_good_bad_and_slow_replies(tasks):
    action, notes, requests = _plan(tasks, [("good", "ACTION: phi=0.3, theta=0.8")])
    assert np.allclose(action, [0.3, 0.8]) and notes == ""
    assert requests[0]["model"] == "m" and requests[0]["messages"][1]["role"] == "user"
    action, notes, requests = _plan(tasks, [("broken", ""), ("good", "no numbers here"), ("good", "phi=0.2 theta=0.7")])
    assert np.allclose(action, [0.2, 0.7]) and len(requests) == 3
    assert "no usable reply" in notes and "gives no number" in notes
    action, notes, _ = _plan(tasks, [("slow", "ACTION: phi=0.3, theta=0.8")] * 3, retries=1)
    assert "uniformly random action instead" in notes and tasks["launch"].action_space.check(action) is not None


def test_a_resumed_llm_run_repeats_the_same_actions(tmp_path):
    full = run(
        RunConfig("bridge", "llm", tmp_path / "full", contexts=1, trials=5, seed=0, log=False, simulator="pybullet")
    )
    run(RunConfig("bridge", "llm", tmp_path / "part", contexts=1, trials=2, seed=0, log=False, simulator="pybullet"))
    resumed = run(
        RunConfig(
            "bridge",
            "llm",
            tmp_path / "part",
            contexts=1,
            trials=5,
            seed=0,
            log=False,
            resume=True,
            simulator="pybullet",
        )
    )
    assert [r.action for r in resumed] == [r.action for r in full]


def test_odd_json_replies_fall_back_without_a_crash(tasks):
    _, notes, _ = _plan(tasks, [("good", None)] * 3, retries=2)
    assert "uniformly random action instead" in notes
