"""`phyplan check` searches whether the task's actions can land the piece in its goal, and refuses a task whose goal
is out of reach in at least half the sampled contexts, naming the YAML path that limits it and the goal band that
keeps the goals it reached."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from phyplan.cli import main
from phyplan.compose.check import analyse
from phyplan.compose.reach import findings, reachability
from phyplan.taskfile.task import load_task


def throw_task(tmp_path, goal_x: tuple[float, float], goal_y: tuple[float, float] = (-0.001, 0.001)) -> str:
    """A ball on a 0.5 m ledge, thrown along x by its initial speed vx in [0.3, 2.5] m/s: it lands 0.1..0.8 m out."""
    data = {
        "name": "reach_throw",
        "objects": [
            {"name": "floor", "type": "plane", "height": 0.0},
            {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.03, "position": [0, 0, 0.5]},
            {"name": "goal", "type": "goal", "size": [0.1, 0.1], "z": 0.0, "wall_height": 0.02},
        ],
        "piece": "ball",
        "goal": "goal",
        "actions": [{"name": "vx", "object": "ball", "mode": "vx", "low": 0.3, "high": 2.5, "unit": "m/s"}],
        "context": {"goal": {"regions": [{"x": list(goal_x), "y": list(goal_y)}]}},
        "skills": ["throw"],
        "scoring": {"landing_surfaces": ["floor", "goal"]},
    }
    path = tmp_path / "throw.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_a_goal_beyond_the_actions_reach_is_refused_naming_the_bound_that_limits_it(tmp_path, capsys):
    path = throw_task(tmp_path, (2.0, 3.0))
    assert main(["check", path]) == 1
    captured = capsys.readouterr()
    err = [line for line in captured.err.splitlines() if "out of reach" in line]
    assert len(err) == 1, captured.err
    line = err[0]
    assert line.startswith(f"  error: {path}: actions[0].high: the goal is out of reach in 12 of 12 sampled contexts")
    assert "'vx' at its upper bound 2.5 m/s" in line
    # the figures: the closest landings lie >= 1.1 m short of goals 2..3 m out (the ball lands at most ~0.8 m out)
    closest = float(line.split("the closest landing is ")[1].split(" m")[0])
    assert 1.0 < closest < 2.3
    assert "best reward" in line and "reachability over 12 contexts" in captured.out


def test_a_goal_off_the_actions_plane_is_refused_naming_the_goal_sampler(tmp_path, capsys):
    path = throw_task(tmp_path, (0.4, 0.6), (0.5, 0.6))  # the ball flies in the plane y = 0
    assert main(["check", path]) == 1
    err = capsys.readouterr().err
    assert f"error: {path}: context.goal.regions: the goal is out of reach in 12 of 12" in err
    assert "unreachable by region: regions[0] 12 of 12" in err


def test_a_partly_reachable_goal_is_a_warning_naming_the_share_and_the_band_that_keeps_it_in_reach(tmp_path, capsys):
    path = throw_task(tmp_path, (0.3, 1.0))
    assert main(["check", path]) == 0
    out = capsys.readouterr().out
    warning = next(line for line in out.splitlines() if "out of reach" in line)
    assert warning.startswith(f"  warning: {path}: actions[0].high: the goal is out of reach in ")
    lost = int(warning.split("out of reach in ")[1].split(" of 12")[0])
    assert 1 <= lost <= 5  # goals beyond ~0.83 m (about a quarter of the region) are out of reach
    # the suggested band, written into the file, leaves no goal out of reach
    band = warning.split("distance: [")[1].split("]")[0]
    low, high = (float(v) for v in band.split(","))
    assert 0.3 <= low < high <= 0.9
    file = Path(path)
    data = yaml.safe_load(file.read_text())
    data["context"]["goal"]["within"] = {"origin": [0, 0], "distance": [low, high]}
    file.write_text(yaml.safe_dump(data))
    assert main(["check", path]) == 0
    assert "out of reach" not in capsys.readouterr().out


def test_a_goal_out_of_reach_in_most_contexts_is_refused(tmp_path, capsys):
    path = throw_task(tmp_path, (0.3, 1.6))  # beyond ~0.83 m of 0.3..1.6: about 60% out of reach
    assert main(["check", path]) == 1
    err = capsys.readouterr().err
    assert "refused from 50%" in err and "context.goal.within" in err


def test_a_reachable_goal_says_nothing_and_both_simulators_reach_it(tmp_path):
    task = load_task(throw_task(tmp_path, (0.3, 0.7)))
    reach = reachability(task, contexts=4)
    assert all(c.coarse_hit and c.fine_hit for c in reach.contexts)
    assert findings(task, reach) == []
    assert len(reach.errors) == 4 * 3 and max(reach.errors) < 0.03  # a free flight is modelled to the cm


def test_a_modelling_error_is_not_taken_for_unreachability(tmp_path):
    """Where the chain misses the goal but the fine simulator's tries reach it, the goal is reachable: a context is
    unreachable only when both miss."""
    from phyplan.compose.chain import coarse_simulator

    class Off:  # a chain whose every landing is 1 m long: it never reaches the goal itself
        def __init__(self) -> None:
            self.sim = coarse_simulator()

        def landings(self, task, context, actions):
            out = np.array(self.sim.landings(task, context, actions), dtype=float)
            out[:, 0] += 1.0
            return out

    task = load_task(throw_task(tmp_path, (0.3, 0.7)))
    reach = reachability(task, contexts=3, confirm=3, coarse=Off())
    assert not any(c.coarse_hit for c in reach.contexts)
    assert all(c.fine_hit and c.reached for c in reach.contexts) and not reach.unreachable
    assert not any(level == "error" for level, _, _ in findings(task, reach))
    alone = reachability(task, contexts=3, actions=32, confirm=0, coarse=Off())  # no fine confirmation
    assert len(alone.unreachable) == 3
    assert not any("where the fine simulator's" in m for _, _, m in findings(task, alone))  # no tries, no claim
    assert all("the fine simulator was not run" in m for lv, _, m in findings(task, alone) if lv == "error")


def test_the_refusal_share_is_an_option(tmp_path, capsys):
    path = throw_task(tmp_path, (0.3, 1.2))
    assert main(["check", path, "--refuse-share", "0.1"]) == 1
    assert "refused from 10%" in capsys.readouterr().err
    assert main(["check", path, "--reach", "0"]) == 0
    assert "out of reach" not in capsys.readouterr().out


def test_the_search_is_deterministic(tmp_path):
    task = load_task(throw_task(tmp_path, (0.3, 1.2)))
    a, b = analyse(task, reach_contexts=4), analyse(task, reach_contexts=4)
    assert a.lines() == b.lines()


@pytest.mark.slow
def test_the_builtin_tasks_goals_are_reachable():
    for name in ("launch", "slide", "bridge"):
        report = analyse(load_task(name), samples=64)
        assert not report.errors, report.lines()
        assert report.reach.share <= 0.1, report.reach.line()
    report = analyse(load_task("bounce"), samples=64)  # its goal regions' far corners lie beyond the wedge's reach
    assert not report.errors and report.reach.share <= 0.25, report.reach.line()


def test_a_small_share_is_not_printed_as_zero():
    from phyplan.compose.check import share

    assert share(0.001) == "<1%" and share(0.0) == "0%" and share(0.25) == "25%"


def test_the_benchmark_writes_a_table_with_refusals_and_targets(tmp_path):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "generalization", Path(__file__).parent.parent / "benchmarks/generalization.py"
    )
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert len(bench.variants()) >= 40
    good = {"name": "a", "accepted": True, "median": 0.01, "p90": 0.02, "unreach": 0.0, "reach": 0.0, "pp1": 0.1,
            "pp5": 0.02, "pp5_reached": 0.02, "r1": 0.5, "r5": 0.3, "pps": 1.0, "rs": 0.0, "warnings": 0}  # fmt: skip
    bad = {**good, "name": "b", "median": 0.05, "pp5": 0.4, "r5": 0.3, "unreach": 0.5}
    refused = {
        "name": "c",
        "accepted": False,
        "path": "actions[0].high",
        "reason": "the goal is out of reach in 12 of 12",
    }
    path = tmp_path / "t.md"
    bench.write_table([good, bad, refused], path, "python benchmarks/generalization.py", 5)
    text = path.read_text()
    assert "| a | accepted | 0% | 1.0 cm | 2.0 cm | 0.000 | 0.100 | 0.020 | 0.020 | 0.300 | 100% | 0% | yes |" in text
    assert "| c | refused | actions[0].high: the goal is out of reach in 12 of 12 |" in text
    assert "PhyPlan worse than random after 5 trials: 1 ['b']" in text
    assert "regret@5 <= 0.05 and median <= 3 cm and p90 <= 8 cm: 1 of 2 (50%" in text


def test_the_suggested_band_is_round_the_task_s_own_within_origin_and_inside_its_band(tmp_path):
    from phyplan.compose.reach import suggested_within

    file = Path(throw_task(tmp_path, (0.3, 1.6)))
    data = yaml.safe_load(file.read_text())
    data["context"]["goal"]["within"] = {"origin": [0.1, 0.0], "distance": [0.15, 1.4]}
    file.write_text(yaml.safe_dump(data))
    task = load_task(str(file))
    found = suggested_within(task, reachability(task, contexts=12, confirm=1))
    assert found is not None
    within, dropped = found
    assert within["origin"] == [0.1, 0.0] and dropped >= 1
    low, high = within["distance"]
    assert 0.15 <= low < high <= 1.4 and high < 0.8  # reached goals lie within ~0.73 m of (0.1, 0)
