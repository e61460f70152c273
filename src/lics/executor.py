"""Where benchmark tasks run: a small executor interface, in-process or on local worker processes.

The benchmark hands an executor a list of picklable tasks and a module-level function; the executor yields
``(index, result)`` pairs as they finish, in any order (the caller sorts). The trial code never knows where it
runs, so a cluster engine (Ray, Dask, SLURM array jobs, ...) plugs in by implementing :class:`Executor`:

    class MyClusterExecutor:
        def run(self, fn, tasks):
            futures = [cluster.submit(fn, t) for t in tasks]
            for i, f in as_completed_with_index(futures):
                yield i, f.result()
        def close(self): ...
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from typing import Any, Callable, Iterator, Optional, Sequence, Tuple

try:
    from typing import Protocol
except ImportError:  # pragma: no cover
    Protocol = object  # type: ignore[assignment,misc]

__all__ = ["Executor", "ExecutorError", "LocalProcessExecutor", "SerialExecutor", "make_executor"]

LOG = logging.getLogger(__name__)


class ExecutorError(RuntimeError):
    """Invalid executor settings, or a task that failed in a worker."""


class Executor(Protocol):
    """Runs ``fn(task)`` for every task and yields ``(task index, result)`` as results arrive."""

    def run(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Tuple[int, Any]]:
        """Yields ``(i, fn(tasks[i]))`` for every ``i``, in completion order."""

    def close(self) -> None:
        """Releases workers."""


class SerialExecutor:
    """Runs every task in this process, in order (debugging, one core, tests)."""

    workers = 1

    def run(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Tuple[int, Any]]:
        for i, task in enumerate(tasks):
            yield i, fn(task)

    def close(self) -> None:
        pass


def _call_indexed(payload: Tuple[Callable[[Any], Any], int, Any]) -> Tuple[int, Any]:
    fn, i, task = payload
    return i, fn(task)


def _worker_init(level: int) -> None:
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger().setLevel(level)


class LocalProcessExecutor:
    """Runs tasks on ``workers`` local processes (``multiprocessing``, spawn start method).

    Spawned workers import the package afresh (no inherited threads or open files), so results do not depend
    on what the parent process did before. ``fn`` must be a module-level function and tasks picklable.
    """

    def __init__(self, workers: int, log_level: int = logging.WARNING, start_method: str = "spawn") -> None:
        if workers < 1:
            raise ExecutorError("workers=%r must be ≥ 1" % (workers,))
        self.workers = int(workers)
        self._ctx = multiprocessing.get_context(start_method)
        self._pool: Optional[Any] = None
        self._log_level = log_level

    def run(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Tuple[int, Any]]:
        if not tasks:
            return
        if self._pool is None:
            self._pool = self._ctx.Pool(self.workers, initializer=_worker_init, initargs=(self._log_level,))
        payload = [(fn, i, t) for i, t in enumerate(tasks)]
        yield from self._pool.imap_unordered(_call_indexed, payload, chunksize=1)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None

    def __enter__(self) -> LocalProcessExecutor:
        return self

    def __exit__(self, *exc: Any) -> None:
        if exc and exc[0] is not None and self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None
        self.close()


def make_executor(workers: int) -> Any:
    """``SerialExecutor`` for one worker, else a :class:`LocalProcessExecutor` (capped at the CPU count)."""
    if workers is None or workers <= 1:
        return SerialExecutor()
    cap = os.cpu_count() or 1
    if workers > cap:
        LOG.warning("workers=%d exceeds the %d CPUs; using %d", workers, cap, cap)
        workers = cap
    return LocalProcessExecutor(workers) if workers > 1 else SerialExecutor()
