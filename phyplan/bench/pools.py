"""Where episodes run: ``inline`` (this process), ``local`` (a process pool, one worker per core) or ``ray``.

Every executor runs :func:`phyplan.bench.sweep.safe_run_episode`, which returns a failed result instead of
raising; a worker process that dies is reported as a failed result too. Each worker keeps its own pybullet
client and runs each episode with one torch thread and one BLAS thread (so results do not depend on the
executor).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

from phyplan.core.errors import PhyPlanError

EXECUTORS = ("inline", "local", "ray")


def _watch_parent(parent: int) -> None:
    """In a worker: exit as soon as the sweep's process is gone (killed with -9, say), leaving no orphan."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(70)

    threading.Thread(target=watch, name="phyplan-parent-watch", daemon=True).start()


def check_workers(workers: int | None) -> None:
    """Refuse a worker count below 1 (None: one per core)."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise PhyPlanError(f"--workers must be a whole number >= 1 (leave it out for one per core), got {workers!r}")


def _failed(episode: Any, error: str) -> dict[str, Any]:
    return {"key": episode.key, "status": "failed", "error": error}


class Executor(ABC):
    """Runs episodes asynchronously: :meth:`submit` returns a handle, :meth:`wait` returns finished ones."""

    name = ""

    def __init__(self, workers: int):
        self.workers = workers

    @abstractmethod
    def submit(self, episode: Any) -> Any: ...

    @abstractmethod
    def wait(self, handles: list[Any]) -> list[tuple[Any, dict[str, Any]]]:
        """Block until at least one handle is finished; return (handle, result) for the finished ones."""

    def close(self) -> None:
        """Release workers. Safe to call twice."""


class InlineExecutor(Executor):
    """Runs each episode in this process when it is submitted: no parallelism, easy to debug."""

    name = "inline"

    def __init__(self, workers: int = 1):
        super().__init__(1)
        self._results: dict[int, dict[str, Any]] = {}

    def submit(self, episode: Any) -> int:
        from phyplan.bench.sweep import safe_run_episode

        handle = len(self._results)
        self._results[handle] = safe_run_episode(episode)
        return handle

    def wait(self, handles: list[int]) -> list[tuple[int, dict[str, Any]]]:
        return [(h, self._results.pop(h)) for h in handles]


class LocalExecutor(Executor):
    """A pool of ``workers`` processes (spawned: no state inherited from the parent). A pool whose worker
    dies is replaced; the episodes it held come back as failed results."""

    name = "local"

    def __init__(self, workers: int | None = None, function: Callable[[Any], dict[str, Any]] | None = None):
        super().__init__(workers or os.cpu_count() or 1)
        self._function = function  # what runs an episode: safe_run_episode unless a test says otherwise
        self._pool: cf.ProcessPoolExecutor | None = None
        self._episodes: dict[cf.Future, Any] = {}

    def _live_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            context = multiprocessing.get_context("spawn")
            self._pool = cf.ProcessPoolExecutor(
                self.workers, mp_context=context, initializer=_watch_parent, initargs=(os.getpid(),)
            )
        return self._pool

    def submit(self, episode: Any) -> cf.Future:
        from phyplan.bench.sweep import safe_run_episode

        function = self._function or safe_run_episode
        try:
            future = self._live_pool().submit(function, episode)
        except cf.process.BrokenProcessPool:
            self._replace_pool()
            future = self._live_pool().submit(function, episode)
        self._episodes[future] = episode
        return future

    def _replace_pool(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def wait(self, handles: list[cf.Future]) -> list[tuple[cf.Future, dict[str, Any]]]:
        done, _ = cf.wait(handles, return_when=cf.FIRST_COMPLETED)
        out = []
        for future in done:
            episode = self._episodes.pop(future)
            try:
                out.append((future, future.result()))
            except cf.process.BrokenProcessPool as exc:
                self._replace_pool()
                out.append((future, _failed(episode, f"worker process died ({exc})")))
        return out

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class RayExecutor(Executor):
    """Episodes as Ray tasks, on the cluster at ``address`` or on a local Ray instance started here."""

    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None):
        try:
            import ray
        except ImportError:
            raise PhyPlanError('the ray executor needs Ray: pip install "phyplan[ray]"') from None
        from phyplan.bench.sweep import safe_run_episode

        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address:
                ray.init(address=address, **options)
            else:
                # Ray starts its workers at nice 15; a sweep is the machine's main job, so run them at normal priority
                os.environ.setdefault("RAY_worker_niceness", "0")
                ray.init(num_cpus=workers or os.cpu_count() or 1, **options)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        super().__init__(workers or cpus)
        # no Ray-level retries: the sweep retries once, the same way for every executor
        self._remote = ray.remote(num_cpus=1, max_retries=0)(safe_run_episode)
        self._episodes: dict[Any, Any] = {}

    def submit(self, episode: Any) -> Any:
        ref = self._remote.remote(episode)
        self._episodes[ref] = episode
        return ref

    def wait(self, handles: list[Any]) -> list[tuple[Any, dict[str, Any]]]:
        ready, _ = self._ray.wait(handles, num_returns=1)
        out = []
        for ref in ready:
            episode = self._episodes.pop(ref)
            try:
                out.append((ref, self._ray.get(ref)))
            except self._ray.exceptions.RayError as exc:
                out.append((ref, _failed(episode, f"Ray task failed ({type(exc).__name__}: {exc})")))
        return out

    def close(self) -> None:
        if self._started and self._ray.is_initialized():
            self._ray.shutdown()
            self._started = False


def make_executor(name: str, workers: int | None = None, **options: Any) -> Executor:
    """An executor by name: inline, local or ray (``address=`` for an existing Ray cluster)."""
    check_workers(workers)
    if name == "inline":
        return InlineExecutor()
    if name == "local":
        return LocalExecutor(workers)
    if name == "ray":
        return RayExecutor(workers, **options)
    raise PhyPlanError(f"unknown executor {name!r}; expected one of {', '.join(EXECUTORS)}")
