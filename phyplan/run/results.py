"""The results directory of a run: ``run.json`` (what was run) and ``results.jsonl`` (one line per trial).

Each trial is appended and synced as soon as it finishes, so a killed run loses at most the trial in flight,
and ``--resume`` continues where it stopped. On resume every record is checked: its fields have their types and
finite values, it belongs to this run, each context's trials are numbered 0, 1, 2, ... once each, and the derived
fields (``regret``, ``solved``) agree with the rewards and successes; the runner then replays each record through
the simulator and checks what it says happened. A damaged file is refused with the line and what is wrong.

While a run or a sweep writes a folder it holds :class:`OutputLock` on it: a second writer is refused.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from phyplan.core.errors import ResultsError
from phyplan.core.types import Context, LandingEvent, Outcome, Score
from phyplan.core.weights import atomic_write

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; one writer per folder is then the user's care
    fcntl = None  # type: ignore[assignment]

RUN_FILE = "run.json"
RESULTS_FILE = "results.jsonl"
@dataclass(frozen=True, slots=True)
class TrialRecord:
    """One line of ``results.jsonl``."""

    task: str
    planner: str
    seed: int
    context: int
    trial: int
    action: dict[str, float]
    reward: float
    regret: float  # best-so-far regret after this trial: 1 - max_{i<=k} r_i
    success: bool
    solved: bool  # success at this or any earlier trial of the context
    distance: float
    landing: list[float]
    event: str
    goal: list[float]
    plan_seconds: float  # propose(): the search for this trial's action
    sim_seconds: float  # the real trial in the fine simulator
    adapt_seconds: float = 0.0  # observe(): learning from the outcome (GP refit, latent inference)
    notes: str = ""  # what the planner reported while planning (e.g. a fallback), empty if nothing
    realised_action: dict[str, float] | None = None  # the action as the robot carried it out (``--robot``)
    estimates: dict[str, float] = field(default_factory=dict)  # the planner's latent estimates it planned with
    max_penetration_m: float | None = None  # ``--robot``: the deepest an arm or carried tool went into anything
    min_clearance_m: float | None = None  # ``--robot``: the closest it came to anything (measured up to 5 cm)
    execution_error: str | None = None  # why the action was not carried out (``--robot``: no path), None if it was
    # the skill chain's prediction of the action before the trial: landing, event, reward, out_of_range, handed_on
    predicted: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


_FIELDS = set(TrialRecord.__dataclass_fields__)
_REQUIRED = {
    n
    for n, f in TrialRecord.__dataclass_fields__.items()
    if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
}
LOCK_FILE = ".lock"
_INTS = ("seed", "context", "trial")
_FLOATS = ("reward", "regret", "distance", "plan_seconds", "sim_seconds", "adapt_seconds")
_BOOLS = ("success", "solved")
_TOL = 1e-9


def check_out_dir(directory: str | Path, what: str = "--out") -> Path:
    """The results folder ``directory``, created if needed; a clear ResultsError if it cannot be one."""
    text = str(directory)
    if not text.strip():
        raise ResultsError(f"{what} is empty; expected the path of a results folder")
    path = Path(directory)
    for parent in [path, *path.parents]:
        if parent.exists() and not parent.is_dir():
            where = "is a file" if parent == path else f"is under {parent}, which is a file"
            raise ResultsError(f"{what} {text} {where}; expected a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ResultsError(f"{what} {text}: cannot write there ({exc.strerror or exc})") from None
    return path


class OutputLock:
    """An exclusive advisory lock on a results folder while one process writes it (released when the process ends,
    even by kill -9)."""

    def __init__(self, directory: str | Path):
        self.path = Path(directory) / LOCK_FILE
        self._fh: Any = None

    def __enter__(self) -> OutputLock:
        try:
            self._fh = open(self.path, "a+")  # held until __exit__
        except OSError as exc:
            raise ResultsError(f"{self.path.parent}: cannot write there ({exc.strerror or exc})") from None
        if fcntl is not None:
            try:
                fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                self._fh.seek(0)
                holder = self._fh.read().strip() or "?"
                self._fh.close()
                raise ResultsError(
                    f"{self.path.parent} is being written by another phyplan process (pid {holder}); wait for it to "
                    "finish, or choose another --out"
                ) from None
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(str(os.getpid()))
        self._fh.flush()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fh is not None:
            self._fh.close()  # closing releases the lock
            self._fh = None


def _bad(where: str, problem: str) -> ResultsError:
    return ResultsError(f"{where}: {problem}; the results file was changed or damaged (restore it, or start afresh)")


def append_line(path: Path, data: Any, what: str) -> None:
    """Append ``data`` as one JSON line and sync it; on a full disk (or any write error) nothing of it is kept."""
    try:
        line = (json.dumps(data, sort_keys=True, allow_nan=False) + "\n").encode()
    except ValueError:
        raise ResultsError(f"{path}: {what} holds NaN or infinity, which is never written") from None
    try:
        fh = open(path, "ab", buffering=0)  # noqa: SIM115 - unbuffered: a failed write leaves nothing to flush
    except OSError as exc:
        raise ResultsError(f"{path}: cannot write {what} ({exc.strerror or exc})") from None
    with fh:
        size = fh.tell()
        try:
            view = memoryview(line)
            while view:
                view = view[fh.write(view) :]
            os.fsync(fh.fileno())
        except OSError as exc:
            with contextlib.suppress(OSError):
                fh.truncate(size)
            raise ResultsError(
                f"{path}: cannot write {what} ({exc.strerror or exc}); everything before it is saved: free space and "
                "resume with --resume"
            ) from None


def check_record(data: Any, where: str) -> TrialRecord:
    """A trial record from one parsed line, its fields of the right types and finite; ResultsError if not."""
    if not isinstance(data, dict):
        raise _bad(where, f"expected a JSON object, found {type(data).__name__}")
    if not set(data) <= _FIELDS or _REQUIRED - set(data):
        raise _bad(where, f"fields {sorted(set(data) ^ _FIELDS)} differ from a trial record")

    def number(value: Any) -> bool:
        return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)

    for name in _INTS:
        if not (isinstance(data[name], int) and not isinstance(data[name], bool) and data[name] >= 0):
            raise _bad(where, f"{name} is {data[name]!r}; expected an integer >= 0")
    for name in _FLOATS:
        if name in data and not number(data[name]):
            raise _bad(where, f"{name} is {data[name]!r}; expected a finite number")
    for name in _BOOLS:
        if not isinstance(data[name], bool):
            raise _bad(where, f"{name} is {data[name]!r}; expected true or false")
    for name in ("landing", "goal"):
        v = data[name]
        if not (isinstance(v, list) and len(v) == 3 and all(map(number, v))):
            raise _bad(where, f"{name} is {v!r}; expected 3 finite numbers")
    for name in ("action", "realised_action"):
        v = data.get(name)
        if name == "realised_action" and v is None:
            continue
        if not (isinstance(v, dict) and all(isinstance(k, str) and number(x) for k, x in v.items())):
            raise _bad(where, f"{name} is {v!r}; expected {{name: finite number}}")
    if not isinstance(data["event"], str) or data["event"] not in {e.value for e in LandingEvent}:
        raise _bad(where, f"event is {data['event']!r}; expected one of {[e.value for e in LandingEvent]}")
    for name in ("task", "planner", "notes", "execution_error"):
        if name in data and not isinstance(data[name], str) and not (name == "execution_error" and data[name] is None):
            raise _bad(where, f"{name} is {data[name]!r}; expected text")
    return TrialRecord(**data)


def check_contexts(records: list[TrialRecord], where: str) -> None:
    """Each context's trials numbered 0..k-1 once each, and regret and solved as the rewards and successes say."""
    by: dict[int, list[TrialRecord]] = {}
    for r in records:
        by.setdefault(r.context, []).append(r)
    for c, recs in sorted(by.items()):
        numbers = [r.trial for r in recs]
        if numbers != list(range(len(recs))):
            raise _bad(where, f"context {c} has trials {numbers}; expected 0..{len(recs) - 1} in order, each once")
        best, solved = -math.inf, False
        for r in recs:
            best, solved = max(best, r.reward), solved or r.success
            if not math.isclose(r.regret, 1.0 - best, rel_tol=_TOL, abs_tol=_TOL):
                raise _bad(where, f"context {c} trial {r.trial}: regret {r.regret!r} is not 1 - best reward so far")
            if r.solved != solved:
                raise _bad(where, f"context {c} trial {r.trial}: solved is {r.solved}, but the successes say {solved}")


def execution_failure(outcome: Outcome) -> str:
    """Why the simulator could not carry the action out (its execution record's ``failure``: robots that found no
    path), or "". Such a trial is scored as its outcome says (the piece where it started) and recorded with the
    reason; the planner is not shown it, since no physics was observed to learn from."""
    return str(getattr(outcome.execution, "failure", "") or "")


def check_replay(record: TrialRecord, context: Context, outcome: Outcome, score: Score, where: str) -> None:
    """A resumed record against its replay through the (deterministic) simulator: what it says happened must."""

    def close(a: float, b: float) -> bool:
        return math.isclose(a, b, rel_tol=_TOL, abs_tol=1e-12)

    failure = execution_failure(outcome) or None
    checks = [
        ("goal", list(context.goal), record.goal, all(map(close, context.goal, record.goal))),
        ("reward", score.reward, record.reward, close(score.reward, record.reward)),
        ("distance", score.distance, record.distance, close(score.distance, record.distance)),
        ("success", score.success, record.success, score.success == record.success),
        ("landing", list(outcome.landing), record.landing, all(map(close, outcome.landing, record.landing))),
        ("event", outcome.event.value, record.event, outcome.event.value == record.event),
        ("execution error", failure, record.execution_error, failure == record.execution_error),
    ]
    for name, replayed, saved, ok in checks:
        if not ok:
            raise ResultsError(
                f"{where}: context {context.index} trial {record.trial} replays to {name} {replayed!r}, but the record "
                f"says {saved!r}; the record was edited, or the simulator or task changed since the run began"
            )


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
        self.identity = identity
        self.records: list[TrialRecord] = []
        empty = not self.results_path.exists() or self.results_path.stat().st_size == 0
        if (run_path.exists() or self.results_path.exists()) and (resume or not empty):
            if not resume:
                raise ResultsError(
                    f"{self.directory} already holds a run; pass --resume to continue it, or choose another --out"
                )
            saved = self._check_identity(run_path, identity)
            self.records = self._read()
            if provenance is not None:
                saved["resumed"] = [*saved.get("resumed", []), provenance]
                _write_json(run_path, saved)
        else:  # a new run, or one that ended before its first trial (nothing to lose): describe it afresh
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
            saved = json.loads(run_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{run_path}: cannot read the run description ({exc})") from None
        if not isinstance(saved, dict):
            raise ResultsError(f"{run_path}: cannot read the run description (expected a JSON object)")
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
            where = f"{self.results_path}, line {i + 1}"
            try:
                data = json.loads(line)
            except ValueError as exc:  # JSON, or text that is not UTF-8
                if i == len(lines) - 1:  # a half-written last line from a killed run: drop it
                    warnings.warn(f"{self.results_path}: dropping an incomplete last line", stacklevel=2)
                    self._truncate(len(raw) - len(line))
                    break
                raise ResultsError(f"{where}: corrupt trial record ({exc})") from None
            record = check_record(data, where)
            for key in ("task", "planner", "seed"):
                if key in self.identity and getattr(record, key) != self.identity[key]:
                    raise _bad(where, f"{key} is {getattr(record, key)!r}, but this run's is {self.identity[key]!r}")
            records.append(record)
        else:
            if raw and not raw.endswith(b"\n"):  # killed between a record and its newline: end the line
                with open(self.results_path, "ab") as fh:
                    fh.write(b"\n")
        check_contexts(records, str(self.results_path))
        return records

    def _truncate(self, keep: int) -> None:
        with open(self.results_path, "r+b") as fh:
            fh.truncate(keep)

    def append(self, record: TrialRecord) -> None:
        """Write one trial record and sync it to disk; on a full disk nothing of it is kept."""
        data = record.to_json()
        check_record(data, f"{self.results_path}: the new record of context {record.context} trial {record.trial}")
        append_line(self.results_path, data, "the trial record")
        self.records.append(record)

    def by_context(self) -> dict[int, list[TrialRecord]]:
        out: dict[int, list[TrialRecord]] = {}
        for r in self.records:
            out.setdefault(r.context, []).append(r)
        for recs in out.values():
            recs.sort(key=lambda r: r.trial)
        return out


def _write_json(path: Path, data: dict[str, Any]) -> None:
    try:
        atomic_write(path, lambda fh: fh.write(json.dumps(data, indent=2, sort_keys=True).encode()))
    except OSError as exc:
        raise ResultsError(f"{path}: cannot write the run description ({exc.strerror or exc})") from None


def read_results(directory: str | Path) -> list[TrialRecord]:
    """The trial records of a results directory, each checked (:func:`check_record`, :func:`check_contexts`)."""
    path = Path(directory) / RESULTS_FILE
    if not path.is_file():
        raise ResultsError(f"{path}: no results here")
    records = []
    for i, line in enumerate(path.read_bytes().split(b"\n")):
        if line.strip():
            try:
                data = json.loads(line)
            except ValueError as exc:
                raise ResultsError(f"{path}, line {i + 1}: corrupt trial record ({exc})") from None
            records.append(check_record(data, f"{path}, line {i + 1}"))
    check_contexts(records, str(path))
    return records
