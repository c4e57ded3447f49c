"""Serving recordings to a browser: Rerun's web viewer, bound to the loopback interface.

Research machines are mostly headless; ``phyplan replay DIR --web`` runs ``rerun --serve-web`` on 127.0.0.1 (the
web viewer on ``port``, its gRPC data server on ``port + 1``), so nothing is exposed beyond the machine, and
prints the address and the SSH tunnel that reaches it from a laptop.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

from phyplan.core.errors import PhyPlanError

HOST = "127.0.0.1"
DEFAULT_PORT = 9090


def web_command(files: Sequence[Path], port: int = DEFAULT_PORT) -> list[str]:
    """The ``rerun`` command serving ``files``: the web viewer on ``port``, gRPC on ``port + 1``, loopback only."""
    rerun = shutil.which("rerun")
    if rerun is None:
        raise PhyPlanError("the `rerun` command is not on PATH (it comes with rerun-sdk: pip install rerun-sdk)")
    return [
        rerun, "--serve-web", "--bind", HOST, "--web-viewer-port", str(port), "--port", str(port + 1),
        *map(str, files),
    ]  # fmt: skip


def url(port: int = DEFAULT_PORT) -> str:
    """The address to open in a browser: the viewer, pointed at its data server."""
    return f"http://{HOST}:{port}/?url=rerun%2Bhttp%3A%2F%2F{HOST}%3A{port + 1}%2Fproxy"


def tunnel_hint(port: int = DEFAULT_PORT) -> str:
    """The SSH command that forwards both ports from a laptop to this machine."""
    host = socket.gethostname()
    return f"ssh -N -L {port}:{HOST}:{port} -L {port + 1}:{HOST}:{port + 1} {host}"


def check_ports(port: int) -> None:
    """Fail clearly if ``port`` or ``port + 1`` is taken on the loopback interface."""
    if not 1 <= port <= 65534:
        raise PhyPlanError(f"--port {port}: expected a port in 1..65534 (the viewer uses it and the next one)")
    for p in (port, port + 1):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a closed connection's TIME_WAIT is no user
            try:
                s.bind((HOST, p))
            except OSError:
                raise PhyPlanError(f"port {p} on {HOST} is in use; choose another with --port") from None


def serve(files: Sequence[Path], port: int = DEFAULT_PORT) -> subprocess.Popen:
    """Start serving ``files`` in a process group of its own; end it with :func:`stop`.

    The ``rerun`` command may be a launcher that starts the native viewer as its child, so the whole group is
    signalled, or the child would outlive it holding the ports.
    """
    check_ports(port)
    return subprocess.Popen(
        web_command(files, port), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )


def stop(process: subprocess.Popen, timeout: float = 10.0) -> None:
    """End a :func:`serve` process and its children, and wait until the whole group is gone."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            break
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            process.poll()  # reap the launcher
            try:
                os.killpg(process.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.05)
    process.wait(timeout=timeout)
