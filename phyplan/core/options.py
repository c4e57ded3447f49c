"""Declared plugin options: each plugin's options are a pydantic model, checked before the plugin is built.

A plugin declares its options as a class attribute ``Options``, a :class:`PluginOptions` subclass whose fields carry
a type, a default, a range and a description::

    class MyPlanner(Planner):
        class Options(PluginOptions):
            depth: int = Field(3, ge=1, description="tree levels")

        def __init__(self, task: Task, **options: Any):
            super().__init__(task)
            self.options = self.Options(**options)

A plugin without an ``Options`` model (a third-party one written before this) gets one derived from its
constructor's keyword parameters (following ``**kwargs`` up the class hierarchy), typed by their annotations.

Whichever way it comes, the model refuses an unknown name (naming the closest declared one), a value of the wrong
type (an int given 2.5; a float given nan or inf unless its field says ``allow_inf_nan=True``; a bool or a string
where a number is declared) and a value outside its range. The same model lists the options
(``phyplan plugins --options``) and exports them as JSON schema (``phyplan schema options``): see
:mod:`phyplan.docgen`.
"""

from __future__ import annotations

import difflib
import inspect
import typing
from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError, ValidatorFunctionWrapHandler, create_model, field_validator
from pydantic_core import PydanticCustomError, PydanticUndefined

from phyplan.core.errors import short_repr

MAX_INT = 10**15  # larger integers are a typo, and some would take seconds to print in an error message


class PluginOptions(BaseModel):
    """The base of a plugin's ``Options``: no unknown names, no nan or inf, no bool or text for a number."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, arbitrary_types_allowed=True)

    @field_validator("*", mode="wrap")
    @classmethod
    def _as_declared(cls, value: Any, handler: ValidatorFunctionWrapHandler) -> Any:
        out = handler(value)
        number = isinstance(out, int | float) and not isinstance(out, bool)
        if number and isinstance(value, bool | str):
            raise PydanticCustomError("number_type", "expected a number")
        if number and isinstance(out, int) and abs(out) > MAX_INT:
            raise PydanticCustomError("int_magnitude", f"expected an integer of magnitude at most {MAX_INT:.0e}")
        return out


# the interfaces' own constructors, which take no options (set by the factory: planners take the task first)
_POSITIONAL = {"planner": 1}


def options_model(cls: type, kind: str, bases: tuple[type, ...] = ()) -> type[BaseModel]:
    """The options model of plugin class ``cls``: its ``Options``, else one derived from its constructor."""
    declared = getattr(cls, "Options", None)
    if isinstance(declared, type) and issubclass(declared, BaseModel):
        return declared
    fields: dict[str, Any] = {}
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        if klass is object or klass in bases:
            break
        try:
            params = list(inspect.signature(init).parameters.values())[1 + _POSITIONAL.get(kind, 0) :]
        except (TypeError, ValueError):
            break
        try:
            hints = typing.get_type_hints(init, include_extras=True)
        except Exception:  # an annotation that cannot be resolved here: that parameter is unchecked
            hints = {}
        for p in params:
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in fields:
                fields[p.name] = (hints.get(p.name, Any), ... if p.default is p.empty else p.default)
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            break
    model: type[BaseModel] = create_model(f"{cls.__name__}Options", __base__=PluginOptions, **fields)
    return model


def option_problems(model: type[BaseModel], options: Mapping[str, Any]) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    """The validated options (only those given), and (option, message) for each that is wrong."""
    declared = sorted(model.model_fields)
    problems: list[tuple[str, str]] = []
    for name in options:
        if name not in model.model_fields:
            close = difflib.get_close_matches(name, declared, n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}? " if close else ""
            listed = f"its options are: {', '.join(declared)}" if declared else "it takes no options"
            problems.append((name, f"unknown option; {hint}{listed}"))
    known = {k: v for k, v in options.items() if k in model.model_fields}
    try:
        values = model.model_validate(known)
    except ValidationError as exc:
        for err in exc.errors():
            if err["type"] == "extra_forbidden":
                continue
            where = ".".join(map(str, err["loc"])) or "?"
            if err["type"] == "missing":
                problems.append((where, "a required option is missing"))
            else:
                problems.append((where, f"{err['msg']}, found {short_repr(err.get('input'))}"))
        return {}, problems
    return {k: getattr(values, k) for k in known}, problems


def defaults(model: type[BaseModel]) -> dict[str, Any]:
    """Each option's default (the required ones left out)."""
    out = {}
    for name, f in model.model_fields.items():
        if f.default is not PydanticUndefined:
            out[name] = f.default
        elif f.default_factory is not None:
            out[name] = f.default_factory()  # type: ignore[call-arg]
    return out
