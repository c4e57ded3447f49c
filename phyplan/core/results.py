"""The results directory of a run: ``run.json`` (what was run) and ``results.jsonl`` (one line per trial).

Each trial is appended and synced as soon as it finishes, so a killed run loses at most the trial in flight,
and ``--resume`` continues where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
import os
import warnings
from pathlib import Path
from typing import Any

from phyplan.core.errors import ResultsError
from phyplan.core.types import TrialRecord
from phyplan.core.weights import atomic_write

RUN_FILE = "run.json"
RESULTS_FILE = "results.jsonl"
_FIELDS = set(TrialRecord.__dataclass_fields__)
_REQUIRED = {n for n, f in TrialRecord.__dataclass_fields__.items() if f.default is dataclasses.MISSING}


class ResultsStore:
    """Reads, checks and appends the results of one run.

    ``identity`` holds what must not change between a run and its resumption (task, planner, seed, ...);
    ``provenance`` (versions, commit, start time, ...) is written beside it, and a resumption's is appended to
    ``resumed``.
    """

    def __init__(
        self, directory: str | Path, identity: dict[str, Any], *, resume: bool, provenance: dict[str, Any] | None = None
    ):
        self.directory = Path(directory)
        self.results_path = self.directory / RESULTS_FILE
        run_path = self.directory / RUN_FILE
        self.records: list[TrialRecord] = []
        if run_path.exists() or self.results_path.exists():
            if not resume:
                raise ResultsError(
                    f"{self.directory} already holds a run; pass --resume to continue it, or choose another --out"
                )
            saved = self._check_identity(run_path, identity)
            self.records = self._read()
            if provenance is not None:
                saved["resumed"] = [*saved.get("resumed", []), provenance]
                _write_json(run_path, saved)
        else:
            self.directory.mkdir(parents=True, exist_ok=True)
            _write_json(run_path, {**identity, **({"provenance": provenance} if provenance is not None else {})})

    def amend_provenance(self, **fields: Any) -> None:
        """Update this session's provenance in ``run.json`` (e.g. weight files read after the run began)."""
        run_path = self.directory / RUN_FILE
        saved = json.loads(run_path.read_text())
        entry = saved["resumed"][-1] if saved.get("resumed") else saved.get("provenance")
        if entry is None:
            return
        entry.update(fields)
        _write_json(run_path, saved)

    def _check_identity(self, run_path: Path, identity: dict[str, Any]) -> dict[str, Any]:
        try:
            saved = json.loads(run_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ResultsError(f"{run_path}: cannot read the run description ({exc})") from None
        changed = {k: (saved.get(k), v) for k, v in identity.items() if saved.get(k) != v}
        if changed:
            detail = "; ".join(f"{k}: was {old!r}, now {new!r}" for k, (old, new) in changed.items())
            raise ResultsError(f"{self.directory}: cannot resume a different run ({detail})")
        return saved

    def _read(self) -> list[TrialRecord]:
        if not self.results_path.exists():
            return []
        raw = self.results_path.read_bytes()
        lines = raw.split(b"\n")
        records = []
        for i, line in enumerate(lines):
            if not line.strip():
                continue
            try:
                data = json.loads(line)
                if not set(data) <= _FIELDS or _REQUIRED - set(data):
                    raise ValueError(f"fields {sorted(set(data) ^ _FIELDS)} differ from a trial record")
                records.append(TrialRecord(**data))
            except (json.JSONDecodeError, ValueError, TypeError) as exc:
                if i == len(lines) - 1:  # a half-written last line from a killed run: drop it
                    warnings.warn(f"{self.results_path}: dropping an incomplete last line", stacklevel=2)
                    self._truncate(len(raw) - len(line))
                    break
                raise ResultsError(f"{self.results_path}, line {i + 1}: corrupt trial record ({exc})") from None
        else:
            if raw and not raw.endswith(b"\n"):  # killed between a record and its newline: end the line
                with open(self.results_path, "ab") as fh:
                    fh.write(b"\n")
        return records

    def _truncate(self, keep: int) -> None:
        with open(self.results_path, "r+b") as fh:
            fh.truncate(keep)

    def append(self, record: TrialRecord) -> None:
        """Write one trial record and sync it to disk."""
        with open(self.results_path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(record.to_json(), sort_keys=True) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        self.records.append(record)

    def by_context(self) -> dict[int, list[TrialRecord]]:
        out: dict[int, list[TrialRecord]] = {}
        for r in self.records:
            out.setdefault(r.context, []).append(r)
        for recs in out.values():
            recs.sort(key=lambda r: r.trial)
        return out


def _write_json(path: Path, data: dict[str, Any]) -> None:
    atomic_write(path, lambda fh: fh.write(json.dumps(data, indent=2, sort_keys=True).encode()))


def read_results(directory: str | Path) -> list[TrialRecord]:
    """The trial records of a results directory."""
    path = Path(directory) / RESULTS_FILE
    if not path.exists():
        raise ResultsError(f"{path}: no results here")
    return [TrialRecord(**json.loads(line)) for line in path.read_text().splitlines() if line.strip()]
