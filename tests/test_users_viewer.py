"""Recordings share what every trial would repeat (the blueprint, a robot's meshes), the viewer's metric panels
group like scales, and ``phyplan replay --web`` serves on the loopback interface only."""

from __future__ import annotations

import subprocess
import time
import urllib.request

import psutil
import pytest
import rerun as rr

from phyplan import viewer
from phyplan.cli import main
from phyplan.run.recording import ASSETS_FILE, BLUEPRINT_FILE, metric_panel, recording_files, recording_path


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "run"
    assert main(["run", "bounce", "--planner", "phyplan", "--contexts", "2", "--trials", "2", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_one_blueprint_per_run_and_none_in_the_trial_files(run):
    layout = run / "recordings" / BLUEPRINT_FILE
    assert layout.stat().st_size > 1000
    verify = subprocess.run(["rerun", "rrd", "verify", str(layout)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    for path in (recording_path(run, c, k) for c in (0, 1) for k in (0, 1)):
        printed = subprocess.run(["rerun", "rrd", "print", str(path)], capture_output=True, text=True).stdout
        assert "/viewport" not in printed and "ViewBlueprint" not in printed, f"{path} repeats the blueprint"
        assert "/world/piece" in set(rr.chunk.RrdReader(path).store().schema().entity_paths())
    files = recording_files(run, 1)
    assert files == [recording_path(run, 1, 0), recording_path(run, 1, 1), layout]


def test_metrics_of_like_scales_share_a_panel():
    assert metric_panel("reward") == metric_panel("regret") == metric_panel("gp_mean")
    assert metric_panel("model_evaluations") != metric_panel("reward")
    assert metric_panel("plan_seconds") != metric_panel("reward")
    assert metric_panel("latents/table.friction/estimate") == metric_panel("latents/table.friction/truth")
    assert len({metric_panel(n) for n in ("reward", "model_evaluations", "plan_seconds", "latents/x")}) == 4


@pytest.mark.slow
def test_a_robot_runs_meshes_are_written_once_per_context(tmp_path):
    out = tmp_path / "robot"
    # Launch steps at 1/240 s: a trial's animation is smaller than the arm and scene meshes, so the sizes show sharing
    argv = ["run", "launch", "--planner", "random", "--robot", "--contexts", "1", "--trials", "2", "--out", str(out)]
    assert main(argv) == 0
    assets = out / "recordings" / "context-000" / ASSETS_FILE
    trials = [recording_path(out, 0, k) for k in (0, 1)]
    printed = subprocess.run(["rerun", "rrd", "print", str(assets)], capture_output=True, text=True).stdout
    assert "Asset3D" in printed
    for path in trials:
        text = subprocess.run(["rerun", "rrd", "print", str(path)], capture_output=True, text=True).stdout
        assert "Asset3D" not in text and "/world/robots/" in text  # animated, meshes shared
        assert path.stat().st_size < assets.stat().st_size
    assert recording_files(out, 0)[0] == assets


def _free_port() -> int:
    for port in range(19090, 19990, 2):
        try:
            viewer.check_ports(port)
            return port
        except Exception:
            continue
    raise RuntimeError("no free port pair")


@pytest.mark.slow
def test_replay_web_serves_on_loopback_only_and_stops(run, capsys):
    port = _free_port()
    process = viewer.serve(recording_files(run, 0), port)
    try:
        deadline = time.monotonic() + 30
        body = b""
        while time.monotonic() < deadline and not body:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as response:
                    body = response.read()
            except OSError:
                time.sleep(0.3)
        assert b"<html" in body.lower() or b"rerun" in body.lower(), "the web viewer did not answer in 30 s"
        parent = psutil.Process(process.pid)  # `rerun` may be a launcher of the native viewer: look at both
        listening = {
            c.laddr
            for p in (parent, *parent.children(recursive=True))
            for c in p.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        }
        assert {a.port for a in listening} >= {port, port + 1}
        assert {a.ip for a in listening} == {"127.0.0.1"}, f"listening beyond loopback: {listening}"
        with pytest.raises(Exception, match="in use"):
            viewer.check_ports(port)
        children = parent.children(recursive=True)
    finally:
        viewer.stop(process)
    assert process.returncode is not None
    assert not any(c.is_running() and c.status() != psutil.STATUS_ZOMBIE for c in children), "a viewer lives on"
    viewer.check_ports(port)  # free again
    assert f"127.0.0.1:{port}" in viewer.url(port) and f"-L {port + 1}:127.0.0.1:{port + 1}" in viewer.tunnel_hint(port)


@pytest.mark.slow
def test_the_replay_command_prints_the_address_and_a_tunnel_and_stops_on_ctrl_c(run):
    import os
    import signal
    import sys
    from pathlib import Path

    port = _free_port()
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    cli = subprocess.Popen(
        [sys.executable, "-m", "phyplan", "replay", str(run), "--context", "0", "--web", "--port", str(port)],
        stdout=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        lines = [cli.stdout.readline() for _ in range(3)]
        assert f"http://127.0.0.1:{port}/?url=" in lines[0] and "3 file(s)" in lines[0]
        assert f"ssh -N -L {port}:127.0.0.1:{port} -L {port + 1}:127.0.0.1:{port + 1}" in lines[1]
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2).close()
                break
            except OSError:
                time.sleep(0.3)
        else:
            pytest.fail("the web viewer did not answer in 30 s")
        cli.send_signal(signal.SIGINT)
        assert cli.wait(timeout=30) == 0
    finally:
        if cli.poll() is None:
            cli.kill()
    viewer.check_ports(port)  # the viewer went with it
