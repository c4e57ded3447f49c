"""Calling a plugin from the code that hosts it (the runner; the coarse simulator calling its skills): whatever the
plugin's call raises becomes one :class:`~phyplan.core.errors.PluginError` naming the plugin and the call."""

from __future__ import annotations

from typing import Any

from phyplan.core.errors import PhyPlanError, PluginError, ResultsError, TaskFileError


def plugin_call(who: str, what: str, function: Any, *args: Any, **kwargs: Any) -> Any:
    """``function(*args, **kwargs)``, with any failure of it turned into one PluginError naming ``who`` and ``what``.

    A plugin's sys.exit(), RecursionError or MemoryError is its failure, not the program's. What passes through
    unchanged: KeyboardInterrupt, and the errors a plugin raises about the user's input (TaskFileError: a task the
    plugin cannot run; ResultsError), which already say what to fix."""
    try:
        return function(*args, **kwargs)
    except (PluginError, TaskFileError, ResultsError):
        raise
    except (Exception, SystemExit) as exc:
        detail = str(exc) if isinstance(exc, PhyPlanError) else f"{type(exc).__name__}: {exc}"
        if len(detail) > 2000:
            detail = detail[:1997] + "..."
        raise PluginError(f"{who} failed in {what}(): {detail}") from exc
