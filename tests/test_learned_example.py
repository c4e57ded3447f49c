"""The learned-skill example in examples/phyplan-learned-skill: installed as pip would, it trains, passes the
conformance checks with its task's chain, and PhyPlan plans its task with it."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "phyplan-learned-skill"
SKILL_FILE = EXAMPLE / "phyplan_roll" / "skill.py"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--target",
         str(target), str(EXAMPLE)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    return target


def _env(site: Path, **extra: str) -> dict[str, str]:
    path = os.pathsep.join([str(site), str(ROOT), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path, **extra}


def _run(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, timeout=600)


def _regrets(stdout: str) -> dict[int, float]:
    return {int(ln.split()[0]): float(ln.split()[2]) for ln in stdout.splitlines() if ln.strip()[:1].isdigit()}


def test_the_skill_file_is_at_most_25_lines_of_code():
    source = SKILL_FILE.read_text()
    tree = ast.parse(source)
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef) and ast.get_docstring(node) is not None:
            docs.update(range(node.body[0].lineno, node.body[0].end_lineno + 1))
    code = [
        line
        for i, line in enumerate(source.splitlines(), 1)
        if line.strip() and not line.strip().startswith("#") and i not in docs
    ]
    assert len(code) <= 25, len(code)


def test_skills_train_writes_weights_a_run_finds_on_the_search_path(site, tmp_path):
    weights = tmp_path / "weights"
    env = _env(site)
    result = _run(env, "-m", "phyplan", "skills", "train", "--skill", "roll", "--out", str(weights), "--variant",
                  "pinn", "--rollouts", "20", "--steps", "150", "--lbfgs-steps", "0")  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert f"PHYPLAN_SKILL_WEIGHTS={weights}" in result.stdout
    meta = json.loads((weights / "roll-pinn.pt.json").read_text())
    assert meta["config"]["training"]["adam_steps"] == 150 and meta["config"]["training"]["rollouts"] == 20
    code = "from phyplan.core import make_skill; s = make_skill('roll'); print(s.training['adam_steps'])"
    found = _run(_env(site, PHYPLAN_SKILL_WEIGHTS=str(weights)), "-c", code)
    assert found.returncode == 0 and found.stdout.split() == ["150"], found.stderr
    shipped = _run(env, "-c", code)  # without the search path: the weights/ folder beside the skill's module
    assert shipped.returncode == 0 and shipped.stdout.split() == ["800"], shipped.stderr


def test_the_shipped_skill_is_conformant_in_its_chain_and_its_learning_matters(site):
    code = (
        "from phyplan.core import make_skill\n"
        "from phyplan.taskfile.task import load_task\n"
        "from phyplan.conformance import check_skill\n"
        "from phyplan.pinn import relative_l2, validation_data\n"
        "from phyplan.pinn.ablation import zeroed\n"
        "skill = make_skill('roll')\n"
        "check_skill(skill, task=load_task('roll_off'))\n"
        "val, _ = validation_data(type(skill), 20)\n"
        "print(relative_l2(skill, val), relative_l2(zeroed(skill), val))\n"
    )
    result = _run(_env(site), "-c", code)
    assert result.returncode == 0, result.stderr
    learned, formula = map(float, result.stdout.split())
    assert learned < 0.06 and formula > 5 * learned, (learned, formula)


def test_phyplan_plans_the_example_task_and_beats_random(site, tmp_path):
    rows = {}
    for planner in ("phyplan", "random"):
        result = _run(_env(site), "-m", "phyplan", "run", "roll_off", "--planner", planner, "--contexts", "3",
                      "--trials", "3", "--seed", "0", "--out", str(tmp_path / planner), "--no-log")  # fmt: skip
        assert result.returncode == 0, result.stderr
        rows[planner] = _regrets(result.stdout)
    assert rows["phyplan"][3] < 0.03, rows
    assert rows["phyplan"][3] < rows["random"][3] / 3, rows
