"""The errors PhyPlan raises. Each message names what was wrong, where, and what was expected."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any


def short_repr(value: Any, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (for error messages)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class PhyPlanError(Exception):
    """Base class of every error PhyPlan raises on purpose."""


class TaskFileError(PhyPlanError):
    """A task file (or an experiment file) does not match its schema.

    ``problems`` holds one ``(yaml_path, message)`` pair per problem found.
    """

    def __init__(self, file: str, problems: list[tuple[str, str]], kind: str = "task file"):
        self.file = file
        self.problems = problems
        lines = [f"{file}: {len(problems)} problem(s) in {kind}"]
        lines += [f"  {path or '<top level>'}: {msg}" for path, msg in problems]
        super().__init__("\n".join(lines))


class UnknownPluginError(PhyPlanError, KeyError):
    """No plugin of that kind has that id."""

    def __init__(self, kind: str, name: str, known: Iterable[str]):
        known = sorted(known)
        self.kind, self.name, self.known = kind, name, known
        close = difflib.get_close_matches(str(name), known, n=1, cutoff=0.5)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        listed = ", ".join(known) if known else "(none)"
        super().__init__(
            f"unknown {kind} {name!r}.{hint} Installed {kind}s: {listed}. Run `phyplan plugins` to see them all."
        )

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class PluginLoadError(PhyPlanError):
    """A plugin could not be imported, registered or constructed."""


class PluginError(PhyPlanError):
    """A plugin's call failed: it raised (anything, SystemExit included) or returned something it must not."""


class ActionError(PhyPlanError, ValueError):
    """An action has the wrong shape, a non-finite value, or a value outside its bounds."""


class SimulationError(PhyPlanError):
    """A simulator could not turn an action into an outcome."""


class PerceptionError(PhyPlanError):
    """A camera cannot see an object it was asked to locate, or a frame cannot be read."""


class WeightsError(PhyPlanError):
    """A weights file is missing, corrupt, or does not match the code that loads it."""


class ResultsError(PhyPlanError):
    """A results directory cannot be resumed (different run, or a corrupt line)."""


class ConformanceError(PhyPlanError, AssertionError):
    """A plugin does not behave as its interface promises (raised by ``phyplan.conformance``)."""
