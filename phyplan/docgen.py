"""Reference text generated from the code: the CLI from its argparse parser, the file formats as JSON schema.

The docs site builds its CLI and schema pages from these (``docs/hooks.py``), and ``phyplan schema`` prints the
schemas for editors, so neither can drift from the code.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from typing import Any

HELP_WIDTH = 100
EXPRESSION = {"type": "string", "pattern": r"^[0-9+\-*/(). pie]+$", "description": "arithmetic on pi, e.g. pi/2"}


def commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Any]]:
    """Every (sub)command as (words after ``phyplan``, its parser), depth first, in the parser's order."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                sub._phyplan_help = helps.get(name, "")  # the one-line help its parent lists
                yield (*path, name), sub
                yield from commands(sub, (*path, name))


def cli_reference() -> str:
    """Markdown: every command's help, as ``phyplan CMD --help`` prints it."""
    from phyplan.cli import parser

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = str(HELP_WIDTH)  # argparse wraps to the terminal; the docs must not depend on it
    try:
        top = parser()
        parts = ["## phyplan", "", "```text", top.format_help().rstrip(), "```", ""]
        for path, sub in commands(top):
            name = " ".join(("phyplan", *path))
            parts += [f"{'#' * min(2 + len(path) - 1, 4)} {name}", "", sub._phyplan_help or "", ""]
            parts += ["```text", sub.format_help().rstrip(), "```", ""]
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(parts)


def _allow_expressions(node: Any) -> Any:
    """Task files accept arithmetic on ``pi`` wherever a number goes; say so in the schema, or editors flag it."""
    if isinstance(node, dict):
        node = {k: _allow_expressions(v) for k, v in node.items()}
        if node.get("type") == "number":
            number = {k: v for k, v in node.items() if k not in ("title", "description", "default")}
            keep = {k: v for k, v in node.items() if k in ("title", "description", "default")}
            return {**keep, "anyOf": [number, EXPRESSION]}
        return node
    if isinstance(node, list):
        return [_allow_expressions(v) for v in node]
    return node


# Models that a "before" validator also lets be written in a shorter form, which pydantic's schema cannot see.
_SHORT_FORMS: dict[str, dict[str, Any]] = {
    "Range": {
        "type": "array",
        "minItems": 2,
        "maxItems": 2,
        "items": {"anyOf": [{"type": "number"}, EXPRESSION]},
        "description": "[low, high]",
    },
    "PlannerEntry": {"type": "string", "description": "a planner plugin id"},
}


def _short_forms(schema: dict[str, Any]) -> dict[str, Any]:
    defs = schema.get("$defs", {})
    for name, short in _SHORT_FORMS.items():
        if name in defs:
            model = defs[name]
            keep = {k: model[k] for k in ("title", "description") if k in model}
            defs[name] = {**keep, "anyOf": [{k: v for k, v in model.items() if k not in keep}, short]}
    return schema


def schemas() -> dict[str, dict[str, Any]]:
    """JSON schemas (draft 2020-12) of the task file and the experiment file, by name."""
    from phyplan.bench.experiment import Experiment
    from phyplan.taskfile.schema import TaskSpec

    out = {}
    for name, model in (("task", TaskSpec), ("experiment", Experiment)):
        schema = model.model_json_schema()
        schema = _short_forms(_allow_expressions(schema) if name == "task" else schema)
        out[name] = {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}
    return out
