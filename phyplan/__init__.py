"""PhyPlan: physical task planning with physics-informed skill networks.

``phyplan.solve(task, planner=..., contexts=..., trials=..., seed=...)`` runs a planner and returns its trial
records as a table; the command line (``phyplan --help``) and the plugin interfaces in :mod:`phyplan.core` do the
rest. The library logs to ``logging.getLogger("phyplan")`` (silent unless configured; ``phyplan -v`` turns it on).
"""

from __future__ import annotations

import logging

from phyplan import _quiet
from phyplan.run.provenance import version

__version__ = version()
__all__ = ["Table", "__version__", "solve"]

logging.getLogger("phyplan").addHandler(logging.NullHandler())
_quiet.install()


def __getattr__(name: str):  # the solve API imports the runner (torch, pybullet) only when used
    if name in ("solve", "Table"):
        from phyplan import api

        return getattr(api, name)
    raise AttributeError(f"module 'phyplan' has no attribute {name!r}")
