"""Hostile task and experiment files: each ends in one clear error naming the file, never a traceback or a blow-up."""

from __future__ import annotations

import resource
import time

import pytest

from phyplan.bench.experiment import load_experiment
from phyplan.cli import main
from phyplan.core import TaskFileError
from phyplan.taskfile.safeyaml import MAX_BYTES, parse_yaml
from phyplan.taskfile.task import load_task

from .test_taskspec import GOOD


def bomb(levels: int = 9) -> str:
    lines = ["a0: &a0 [" + ", ".join(['"lol"'] * 9) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels + 1)]
    return "\n".join(lines) + f"\nname: *a{levels}\n"


def errors_of(tmp_path, text: str | bytes, loader=load_task) -> TaskFileError:
    path = tmp_path / "hostile.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(TaskFileError) as info:
        loader(path)
    assert str(path) in str(info.value)
    assert len(str(info.value)) < 2000  # the message never expands the input
    return info.value


@pytest.mark.parametrize("loader", [load_task, load_experiment])
def test_alias_bomb_is_refused_fast_and_small(tmp_path, loader):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    err = errors_of(tmp_path, bomb(), loader)
    assert "expands to more than" in str(err)
    assert time.perf_counter() - start < 2.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # KiB


def test_small_alias_use_still_works():
    assert parse_yaml("a: &x [1, 2]\nb: *x\n", "f") == {"a": [1, 2], "b": [1, 2]}


@pytest.mark.parametrize(
    "text, words",
    [
        ("[" * 5000 + "]" * 5000, "nesting deeper"),
        ("a: " + "{b: " * 3000 + "1" + "}" * 3000, "nesting deeper"),
        ("name: a\nname: b\n", "duplicate key 'name'"),
        ("a: &a [*a]\n", "recursive alias"),
        ("name: " + "x" * 20_000, "longer than"),
        ("name: [unclosed", "not valid YAML"),
        (b"name: caf\xe9\n", "not UTF-8"),
        (b"\xff\xfe" + "name: x".encode("utf-16-le"), "not UTF-8"),
        ("a: " + "9" * 5000, "not valid YAML"),
    ],
)
@pytest.mark.parametrize("libyaml", [True, False])
def test_hostile_yaml_gets_one_error(tmp_path, monkeypatch, text, words, libyaml):
    import yaml

    monkeypatch.setattr(yaml, "__with_libyaml__", libyaml and yaml.__with_libyaml__)
    assert words in str(errors_of(tmp_path, text))


@pytest.mark.parametrize(
    "text",
    [
        "a: [" + ",".join(["1"] * 400_000) + "]",  # wide
        "b: &b " + "x" * 9000 + "\nskills: [" + ", ".join(["*b"] * 99_000) + "]",  # long values, aliased
        "[" * (MAX_BYTES - 10),  # deep
        "a: " + "\n  ".join(f"- k{i}: v" for i in range(60_000)),  # many small mappings
    ],
    ids=["wide", "aliased", "deep", "mappings"],
)
def test_a_megabyte_of_hostile_yaml_is_refused_quickly_in_bounded_memory(tmp_path, text):
    assert len(text) <= MAX_BYTES
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    with pytest.raises(TaskFileError):
        path = tmp_path / "big.yaml"
        path.write_text(text)
        load_task(path)
    assert time.perf_counter() - start < 5.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 1_000_000  # KiB: under 1 GB


def test_size_limit(tmp_path):
    err = errors_of(tmp_path, "# " + "x" * MAX_BYTES)
    assert "larger than" in str(err)


def test_duplicate_key_in_experiment_file(tmp_path):
    err = errors_of(
        tmp_path, "name: a\ntasks: [launch]\nplanners: [random]\ncontexts: 1\ncontexts: 2\n", load_experiment
    )
    assert "duplicate key 'contexts'" in str(err)


@pytest.mark.parametrize(
    "old, new, path, words",
    [
        ("mass: 0.03", "mass: 1" + "0" * 400, "objects[1].mass", "magnitude at most"),
        ("mass: 0.03", "mass: 1e-300", "objects[1].mass", "expected a mass in"),
        ("mass: 0.03", "mass: 1e300", "objects[1].mass", "magnitude at most"),
        ("radius: 0.02", "radius: 5000", "objects[1].radius", "expected a size in"),
        ("radius: 0.02", "radius: '" + "+".join(["1"] * 3000) + "'", "objects[1].radius", "short expression"),
        ("radius: 0.02", "radius: '" + "(" * 90 + "5000" + ")" * 90 + "'", "objects[1].radius", "expected a size"),
        ("name: mini", "name: mini\nphysics: {timestep: 1e-9}", "physics.timestep", "expected a timestep in"),
        ("name: mini", "name: mini\nphysics: {max_time: 1e6}", "physics.max_time", "expected a max_time in"),
        ("name: mini", "name: mini\nphysics: {timestep: 0.05, max_time: 0.2}", "physics", "steps per rollout"),
        ("name: mini", "name: mini\nphysics: {timestep: 1e-5, max_time: 100}", "physics", "steps per rollout"),
        ("name: mini", "name: mini\nphysics: {gravity: .inf}", "physics.gravity", "finite"),
    ],
)
def test_physical_sanity_limits_name_the_yaml_path(tmp_path, old, new, path, words):
    err = errors_of(tmp_path, GOOD.replace(old, new, 1))
    assert any(p == path and words in m for p, m in err.problems), err.problems


@pytest.mark.slow
def test_huge_value_in_error_is_shortened(tmp_path):
    err = errors_of(tmp_path, GOOD.replace("mass: 0.03", "mass: [" + ", ".join(["7"] * 50_000) + "]"))
    assert err.problems[0][0] == "objects[1].mass"


def test_cli_check_hostile_file_exits_cleanly(tmp_path, capsys):
    path = tmp_path / "bomb.yaml"
    path.write_text(bomb())
    assert main(["check", str(path)]) == 1
    err = capsys.readouterr().err
    assert "expands to more than" in err and "Traceback" not in err
