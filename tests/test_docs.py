"""The docs: every hook, plugin kind and CLI command is documented; the README is short, keeps the two set-up
commands, and its plugin works; the generated schemas accept the shipped files."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from phyplan.cli import parser
from phyplan.conformance import check_planner
from phyplan.core import hookspecs
from phyplan.core.registry import get_registry
from phyplan.docgen import cli_reference, commands, schemas
from phyplan.taskfile.task import load_task

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = (ROOT / "README.md").read_text()
SET_UP = (
    'pip install -c constraints.txt -e . && phyplan demo',
    'pip install -c constraints.txt -e ".[test]" && python -m pytest',
)


def _narrative() -> str:
    """Every hand-written page (the generated CLI reference excluded) and the README."""
    pages = [p.read_text() for p in DOCS.rglob("*.md") if p != DOCS / "reference" / "cli.md"]
    return "\n".join([README, *pages])


def test_every_hook_and_plugin_kind_is_documented():
    hooks_page = (DOCS / "reference" / "hooks.md").read_text()
    hooks = [name for name in dir(hookspecs) if name.startswith("phyplan_")]
    assert len(hooks) >= 5
    kinds = {info.kind for info in get_registry().all()}
    assert {"task", "skill", "simulator", "planner"} <= kinds
    for hook in hooks:
        assert f"| `{hook}` |" in hooks_page, f"hook {hook} missing from the hooks table"
    for kind in kinds:
        assert f"| `{kind}` |" in hooks_page, f"plugin kind {kind} missing from the hooks table"


def test_every_cli_command_is_in_the_reference_and_used_in_the_docs():
    reference = cli_reference(parser)
    text = _narrative()
    paths = [path for path, _ in commands(parser())]
    assert ("skills", "train") in paths and ("export",) in paths
    for path in paths:
        name = " ".join(("phyplan", *path))
        assert re.search(rf"^#+ {re.escape(name)}$", reference, re.M), f"{name} missing from the CLI reference"
        assert f"usage: {name}" in reference
        assert name in text, f"no page shows `{name}`"


def test_every_page_is_in_the_nav():
    config = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=yaml.BaseLoader)  # plain text; no !tags here

    def pages(node):
        if isinstance(node, str):
            yield node
        elif isinstance(node, list):
            for item in node:
                yield from pages(item)
        elif isinstance(node, dict):
            for value in node.values():
                yield from pages(value)

    listed = set(pages(config["nav"]))
    present = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert present - listed == set(), "pages missing from mkdocs.yml's nav"
    assert listed - present == set(), "nav entries without a page"


def test_the_readme_is_short_and_keeps_the_two_set_up_commands():
    assert len(README.splitlines()) <= 200
    for command in SET_UP:
        assert f"```bash\n{command}\n```" in README
    assert "benchmarks/skills.png" in README and (ROOT / "benchmarks" / "skills.png").exists()
    for link in re.findall(r"\]\(([^)#]+)\)", README):
        if not link.startswith("http"):
            assert (ROOT / link).exists(), f"README links to a missing {link}"


def test_the_readme_plugin_is_a_working_planner(sim):
    source = re.search(r"```python\n(# my_planner/plugin.py\n.*?)```", README, re.S).group(1)
    namespace: dict = {}
    exec(compile(source, "README.md", "exec"), namespace)
    spec = namespace["phyplan_planners"]()[0]
    assert spec.id == "jitter" and spec.target.endswith(":Jitter")
    task = load_task("launch")
    check_planner(namespace["Jitter"], task, sim)


@pytest.mark.parametrize("name", ["launch", "slide", "bounce", "bridge"])
@pytest.mark.slow
def test_the_task_schema_accepts_the_shipped_task_files(name):
    jsonschema = pytest.importorskip("jsonschema")
    data = yaml.safe_load(Path(get_registry().load("task", name)).read_text())
    jsonschema.validate(data, schemas()["task"])
    bad = {**data, "objects": [{**data["objects"][0], "colour": [1, 2, 3]}, *data["objects"][1:]]}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schemas()["task"])


def test_the_experiment_schema_accepts_the_shipped_experiments():
    jsonschema = pytest.importorskip("jsonschema")
    for path in (ROOT / "experiments").glob("*.yaml"):
        jsonschema.validate(yaml.safe_load(path.read_text()), schemas()["experiment"])
