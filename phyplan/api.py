"""The short Python entry point: :func:`solve` runs a planner on a task and returns its trials as a :class:`Table`.

    import phyplan
    table = phyplan.solve("bridge", planner="phyplan", contexts=5, trials=5, seed=0)
    table.summary()            # regret (mean ± 95% CI) and fraction solved after each trial
    table.column("regret")     # one value per trial
    table.to_pandas()          # with pandas installed
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from phyplan.run.results import TrialRecord


class Table:
    """Trial records, one row per trial, with flat columns (``action.<name>``, ``landing_x``, ...)."""

    def __init__(self, records: list[TrialRecord]):
        from phyplan.bench.export import rows

        self.records = list(records)
        self.columns, self.rows = rows(self.records)

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(self.rows)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.rows[i]

    def column(self, name: str) -> list[Any]:
        """Every row's value of ``name`` (None where a row lacks it)."""
        if name not in self.columns:
            raise KeyError(f"no column {name!r}; columns: {', '.join(self.columns)}")
        return [row.get(name) for row in self.rows]

    def summary(self) -> str:
        """The table ``phyplan run`` prints: regret (mean ± 95% CI) and the fraction solved after each trial."""
        from phyplan.run.stats import format_table, summarize

        return format_table(summarize(self.records), "")

    def to_pandas(self) -> Any:
        """A ``pandas.DataFrame`` of the rows (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.rows, columns=self.columns)

    def __repr__(self) -> str:
        return f"Table({len(self)} trials, columns {self.columns})"


def solve(
    task: str | Path,
    planner: str = "phyplan",
    *,
    contexts: int = 5,
    trials: int = 5,
    seed: int = 0,
    simulator: str = "pybullet",
    options: Mapping[str, Any] | None = None,
    simulator_options: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    log: bool = False,
) -> Table:
    """Run ``planner`` on ``task`` (a plugin id or a task file) for ``contexts`` seeded contexts of ``trials`` real
    trials each, as ``phyplan run`` does, and return every trial.

    ``out`` keeps the results folder (``run.json``, ``results.jsonl`` and, with ``log=True``, Rerun recordings);
    without it the results go to a temporary folder that is removed.
    """
    from phyplan.run.runner import RunConfig, run

    def config(directory: Path) -> RunConfig:
        return RunConfig(
            task=str(task),
            planner=planner,
            out=directory,
            contexts=contexts,
            trials=trials,
            seed=seed,
            simulator=simulator,
            planner_options=dict(options or {}),
            simulator_options=dict(simulator_options or {}),
            log=log,
        )

    if out is not None:
        return Table(run(config(Path(out))))
    with tempfile.TemporaryDirectory(prefix="phyplan-") as tmp:
        return Table(run(config(Path(tmp) / "run")))
