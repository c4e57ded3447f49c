"""``phyplan export DIR``: one row per trial, every field of the trial record, as CSV or Parquet.

Nested fields are flattened: ``action`` to ``action.<name>`` (the task's parameter names), ``realised_action`` to
``realised_action.<name>``, ``landing`` and ``goal`` to ``landing_x``/``_y``/``_z`` and ``goal_x``/``_y``/``_z``.
Tasks with different action names share one table; a column a task lacks is empty.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from phyplan.core.errors import PhyPlanError
from phyplan.run.results import TrialRecord

FORMATS = ("csv", "parquet")
_AXES = ("x", "y", "z")


def flatten(record: TrialRecord) -> dict[str, Any]:
    """One trial record as a flat row."""
    row: dict[str, Any] = {}
    for f in dataclasses.fields(TrialRecord):
        value = getattr(record, f.name)
        if value is not None or f.name != "realised_action":
            _flatten_into(row, f.name, value)
    return row


def _flatten_into(row: dict[str, Any], name: str, value: Any) -> None:
    """Dicts to ``name.key`` (recursively), points to ``name_x``/``_y``/``_z``; an empty dict leaves an empty
    column, and any other list (e.g. the chain's out-of-range queries) is kept as JSON text."""
    if isinstance(value, dict) and value:
        for k, v in value.items():
            _flatten_into(row, f"{name}.{k}", v)
    elif isinstance(value, dict):
        row[name] = None
    elif isinstance(value, list) and value and all(isinstance(v, int | float) for v in value):
        row.update({f"{name}_{_AXES[i] if i < 3 else i}": v for i, v in enumerate(value)})
    elif isinstance(value, list):
        row[name] = json.dumps(value)
    else:
        row[name] = value


def rows(records: Iterable[TrialRecord]) -> tuple[list[str], list[dict[str, Any]]]:
    """The columns (in first-seen order) and flat rows of ``records``."""
    flat = [flatten(r) for r in records]
    seen = list(dict.fromkeys(k for row in flat for k in row))
    order = {f.name: i for i, f in enumerate(dataclasses.fields(TrialRecord))}

    def field_of(column: str) -> int:  # a flattened column sorts with the field it came from
        name = column.split(".")[0]
        return order.get(name, order.get(name.rsplit("_", 1)[0], len(order)))

    columns = sorted(seen, key=lambda c: (field_of(c), seen.index(c)))
    return columns, flat


def export(directory: str | Path, fmt: str = "csv", out: str | Path | None = None) -> Path:
    """Write every trial of the results folder ``directory`` to ``out`` (default ``DIR/trials.<fmt>``)."""
    from phyplan.bench.results import load_results

    if fmt not in FORMATS:
        raise PhyPlanError(f"export format {fmt!r}: expected one of {', '.join(FORMATS)}")
    results = load_results(directory)
    path = Path(out) if out is not None else Path(directory) / f"trials.{fmt}"
    columns, flat = rows(results.records)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "csv":
        with path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns)
            writer.writeheader()
            writer.writerows(flat)
    else:
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise PhyPlanError("Parquet export needs pyarrow: pip install pyarrow (rerun-sdk installs it)") from None
        pq.write_table(pa.table({c: [row.get(c) for row in flat] for c in columns}), path)
    return path
