"""The command line: its output, and one clear error (no traceback) for bad input."""

from __future__ import annotations

import pytest

from phyplan.cli import main


def test_plugins_lists_kind_id_distribution_version_source_summary(capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].split() == ["kind", "id", "distribution", "version", "source", "summary"]
    assert any(line.split()[:3] == ["simulator", "pybullet", "phyplan"] for line in out.splitlines())


def test_run_prints_the_table(tmp_path, capsys):
    out = tmp_path / "r"
    assert (
        main(
            ["run", "launch", "--planner", "random", "--contexts", "3", "--trials", "2", "--out", str(out), "--no-log"]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "regret (mean ± 95% CI)" in text and "solved" in text
    rows = [line.split() for line in text.splitlines() if line.strip().startswith(("1 ", "2 "))]
    assert [r[0] for r in rows] == ["1", "2"] and all(r[1] == "3" for r in rows)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "lanch", "--planner", "random"], "unknown task 'lanch'. Did you mean 'launch'?"),
        (["run", "launch", "--planner", "randm"], "unknown planner 'randm'. Did you mean 'random'?"),
        (["run", "launch", "--planner", "random", "--simulator", "pybulet"], "Did you mean 'pybullet'?"),
        (["run", "launch", "--planner", "random", "--option", "speed=2"], "takes no options"),
        (["run", "launch", "--planner", "random", "--option", "oops"], "expected KEY=VALUE"),
        (["run", "launch", "--planner", "random", "--sim-option", "workers=0"], "'workers': Input should be greater"),
        (["run", "launch", "--planner", "random", "--seed", "-1"], "--seed must be a non-negative integer"),
        (["run", "launch", "--planner", "random", "--contexts", "0"], "--contexts must be a positive integer"),
        (["run", "launch", "--planner", "phyplan", "--option", "ucb=["], "is not valid YAML"),
        (["run", "launch", "--planner", "phyplan", "--option", "samples=1"], "greater than or equal to 2"),
    ],
)
def test_bad_input_gives_one_clear_error(tmp_path, capsys, argv, message):
    assert main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "x").exists(), "nothing is written before the run can start"


def test_replay_prints_the_viewer_command_without_a_display(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "r"
    assert main(["run", "bounce", "--planner", "random", "--contexts", "2", "--trials", "2", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["replay", str(out), "--context", "1", "--trial", "0"]) == 0
    command = capsys.readouterr().out.strip()
    layout = f"{out}/recordings/blueprint.rbl"  # the run's viewer layout, shared by its trial files
    assert command == f"rerun {out}/recordings/context-001/trial-00.rrd {layout}"
    assert main(["replay", str(out), "--context", "1"]) == 0
    trials = [f"{out}/recordings/context-001/trial-0{k}.rrd" for k in (0, 1)]
    assert capsys.readouterr().out.split()[1:] == [*trials, layout]
    assert main(["replay", str(out), "--trial", "7"]) == 2
    assert "no recording matches" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "nothing")]) == 2


def test_options_are_typed():
    from phyplan.cli import _options

    assert _options(["refine=1e-3", "samples=10", "correct=reward", "adapt=false"]) == {
        "refine": 0.001,
        "samples": 10,
        "correct": "reward",
        "adapt": False,
    }
