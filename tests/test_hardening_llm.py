"""The LLM client against hostile servers on 127.0.0.1: a total deadline, no redirects, bounded replies, a linear
parser."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from phyplan.core import make_planner
from phyplan.plugins.planners.llm import _PAIR, MAX_REPLY_BYTES, OpenAIClient


class _Hostile:
    """A server whose handler is ``behave(handler)``; records the headers it was sent."""

    def __init__(self, behave):
        self.headers: list[dict[str, str]] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                outer.headers.append(dict(self.headers))
                self.rfile.read(int(self.headers.get("Content-Length", 0)))
                with contextlib.suppress(OSError):
                    behave(self)

            def log_message(self, *args):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()
        self.url = f"http://127.0.0.1:{self.httpd.server_port}/v1"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()


def _reply(text: str) -> bytes:
    return json.dumps({"choices": [{"message": {"content": text}}]}).encode()


def _send(handler, body: bytes, status: int = 200, extra: dict[str, str] | None = None) -> None:
    handler.send_response(status)
    for k, v in (extra or {}).items():
        handler.send_header(k, v)
    handler.send_header("Content-Length", str(len(body)))
    handler.end_headers()
    handler.wfile.write(body)


def test_a_trickling_server_is_cut_off_at_the_deadline():
    def trickle(h):
        h.send_response(200)
        h.send_header("Content-Length", "100000")
        h.end_headers()
        for _ in range(200):
            h.wfile.write(b" ")
            h.wfile.flush()
            time.sleep(0.05)  # one byte every 50 ms: every single read is fast, the whole reply is not

    with _Hostile(trickle) as server:
        client = OpenAIClient(server.url, "m", timeout=0.5)
        start = time.monotonic()
        with pytest.raises(TimeoutError, match="deadline"):
            client.complete([{"role": "user", "content": "hi"}])
        assert time.monotonic() - start < 1.5


def test_slow_headers_are_cut_off_too():
    def slow_headers(h):
        for byte in b"HTTP/1.1 200 OK\r\n" * 50:
            h.wfile.write(bytes([byte]))
            h.wfile.flush()
            time.sleep(0.02)

    with _Hostile(slow_headers) as server:
        start = time.monotonic()
        with pytest.raises(TimeoutError):
            OpenAIClient(server.url, "m", timeout=0.4).complete([{"role": "user", "content": "hi"}])
        assert time.monotonic() - start < 1.5


def test_the_planner_with_a_trickling_server_keeps_its_deadline(tasks):
    def trickle(h):
        h.send_response(200)
        h.end_headers()
        for _ in range(100):
            h.wfile.write(b" ")
            h.wfile.flush()
            time.sleep(0.05)

    with _Hostile(trickle) as server:
        planner = make_planner("llm", tasks["launch"], client="openai", base_url=server.url, timeout=0.3, retries=1)
        planner.start(tasks["launch"].context(0, 0))
        start = time.monotonic()
        planner.propose(np.random.default_rng(0))
        assert time.monotonic() - start < 2.0  # (retries + 1) × timeout, plus slack
        assert "deadline" in planner.report.notes and "random action" in planner.report.notes


def test_redirects_are_not_followed_and_the_key_stays_home():
    with _Hostile(lambda h: _send(h, _reply("ACTION: phi=0.1, theta=0.9"))) as other:

        def redirect(h):
            _send(h, b"", 302, {"Location": other.url + "/chat/completions"})

        with _Hostile(redirect) as home:
            client = OpenAIClient(home.url, "m", api_key="secret-key", timeout=2)
            with pytest.raises(ConnectionError, match="redirect"):
                client.complete([{"role": "user", "content": "hi"}])
            assert home.headers[0]["Authorization"] == "Bearer secret-key"
            assert other.headers == []  # nothing, and no key, went to the other origin


def test_a_huge_reply_is_refused():
    with _Hostile(lambda h: _send(h, b"x" * (MAX_REPLY_BYTES + 10))) as server, pytest.raises(ValueError, match="long"):
        OpenAIClient(server.url, "m", timeout=5).complete([{"role": "user", "content": "hi"}])


def test_a_huge_reply_without_length_is_refused():
    def endless(h):
        h.send_response(200)
        h.end_headers()
        for _ in range(MAX_REPLY_BYTES // 4096 + 4):
            h.wfile.write(b"y" * 4096)

    with _Hostile(endless) as server, pytest.raises(ValueError, match="longer than"):
        OpenAIClient(server.url, "m", timeout=5).complete([{"role": "user", "content": "hi"}])


@pytest.mark.parametrize("text", ["a" * (1 << 20), "ab " * 300_000, "a=" * 300_000, "x" * 40_000 + "=" * 40_000])
def test_the_reply_parser_is_linear(text):
    start = time.perf_counter()
    _PAIR.findall(text)
    assert time.perf_counter() - start < 1.0


def test_a_megabyte_reply_word_parses_fast(tasks):
    planner = make_planner("llm", tasks["launch"])
    start = time.perf_counter()
    action, _notes = planner.parse("a" * (1 << 20) + " phi=0.5, theta=1.0")
    assert time.perf_counter() - start < 1.0 and action is None  # beyond the parsed prefix: not read at all
    action, _ = planner.parse("b" * 40_000 + " phi=0.5, theta=1.0")
    assert np.allclose(action, [0.5, 1.0])


def test_connection_refused_is_a_bad_reply_not_a_crash(tasks):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    planner = make_planner("llm", tasks["launch"], client="openai", base_url=f"http://127.0.0.1:{port}/v1", retries=0)
    planner.start(tasks["launch"].context(0, 0))
    planner.propose(np.random.default_rng(0))
    assert "random action" in planner.report.notes
