"""Reference text generated from the code: the CLI from its argparse parser, the file formats and the plugins'
options as JSON schema, the options as table rows.

The docs site builds its CLI and schema pages from these (``docs/hooks.py``), and ``phyplan schema`` prints the
schemas for editors, so neither can drift from the code.
"""

from __future__ import annotations

import argparse
import json
import os
import types
import typing
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import annotated_types as at
from pydantic import BaseModel

from phyplan.core.errors import PluginLoadError
from phyplan.core.factory import options_of
from phyplan.core.options import defaults
from phyplan.core.registry import Registry, get_registry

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


def cli_reference(parser: Callable[[], argparse.ArgumentParser]) -> str:
    """Markdown: every command's help, as ``phyplan CMD --help`` prints it (``parser``: :func:`phyplan.cli.parser`,
    passed in so that the CLI and this module do not import each other)."""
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


def _type_name(annotation: Any) -> str:
    """``int``, ``'a' | 'b'``, ``str | None``: a type as a user writes it."""
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is typing.Literal:
        return " | ".join(repr(a) for a in args)
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in args)
    if annotation is type(None):
        return "None"
    if isinstance(annotation, type) and not args:
        return annotation.__name__
    return str(annotation).replace("typing.", "")


_BOUNDS = ((at.Ge, "ge", ">="), (at.Gt, "gt", ">"), (at.Le, "le", "<="), (at.Lt, "lt", "<"))


def _range(metadata: list[Any]) -> str:
    parts = [f"{sign} {getattr(m, attr)}" for m in metadata for cls, attr, sign in _BOUNDS if isinstance(m, cls)]
    return ", ".join(parts)


def describe(model: type[BaseModel], preset: Mapping[str, Any] | None = None) -> list[dict[str, str]]:
    """One row per option: name, type, default (a preset's, if it sets one), range and description."""
    given = defaults(model) | dict(preset or {})
    return [
        {
            "name": name,
            "type": _type_name(f.annotation),
            "default": repr(given[name]) if name in given else "(required)",
            "range": _range(f.metadata),
            "doc": f.description or "",
        }
        for name, f in model.model_fields.items()
    ]


def json_schema(model: type[BaseModel], preset: Mapping[str, Any] | None = None, title: str = "") -> dict[str, Any]:
    """The options as JSON schema, with a preset's defaults in place of the class's."""
    try:
        schema = model.model_json_schema()
    except Exception as exc:  # a derived model with a type JSON schema cannot express
        return {"title": title, "type": "object", "description": f"not expressible as JSON schema: {exc}"}
    schema["title"] = title or schema.get("title", "")
    for name, value in (preset or {}).items():
        prop = schema.get("properties", {}).get(name)
        if prop is not None:
            prop["default"] = json.loads(json.dumps(value, default=str))
    return schema


def options_schemas(registry: Registry | None = None) -> dict[str, dict[str, Any]]:
    """JSON schema of every plugin's options, by kind and id, with each preset's defaults (tasks take none)."""
    reg = registry or get_registry()
    out: dict[str, dict[str, Any]] = {}
    for info in reg.all():
        if info.kind == "task":
            continue
        try:
            model = options_of(info.kind, info.id, reg)
        except PluginLoadError as exc:  # listed, not hidden: the schema says why it is missing
            out.setdefault(info.kind, {})[info.id] = {"title": f"{info.kind} {info.id}", "description": str(exc)}
            continue
        out.setdefault(info.kind, {})[info.id] = json_schema(model, info.options, f"{info.kind} {info.id} options")
    return out
