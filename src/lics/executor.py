"""Where benchmark tasks run: a small executor interface, in-process, on local processes or on a Ray cluster.

The benchmark hands an executor a list of picklable tasks and a module-level function; the executor yields
``(index, result)`` pairs as they finish, in any order (the caller sorts). The trial code never knows where it
runs, so a cluster engine (Ray, Dask, SLURM array jobs, ...) plugs in by implementing :class:`Executor`:

    class MyClusterExecutor:
        def run(self, fn, tasks):
            futures = [cluster.submit(fn, t) for t in tasks]
            for i, f in as_completed_with_index(futures):
                yield i, f.result()
        def close(self): ...

:class:`lics.ray_executor.RayExecutor` is that for Ray (``--executor ray``); :func:`add_executor_arguments`
and :func:`executor_from_args` give every subcommand the same ``--executor`` / ``--ray-address`` options.
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
from typing import Any, Callable, Iterator, Optional, Sequence, Tuple

try:
    from typing import Protocol
except ImportError:  # pragma: no cover
    Protocol = object  # type: ignore[assignment,misc]

__all__ = [
    "EXECUTORS", "Executor", "ExecutorError", "LocalProcessExecutor", "SerialExecutor", "add_executor_arguments",
    "executor_from_args", "make_executor",
]

EXECUTORS = ("local", "ray")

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


def make_executor(workers: int, kind: str = "local", ray_address: str = "") -> Any:
    """The executor for ``--executor KIND --workers N``.

    ``local``: :class:`SerialExecutor` for one worker, else a :class:`LocalProcessExecutor` (capped at the CPU
    count). ``ray``: a :class:`lics.ray_executor.RayExecutor` on ``ray_address`` (empty: a local cluster), with
    at most ``workers`` tasks in flight when ``workers`` ≥ 2, else every CPU of the cluster busy.
    """
    if kind not in EXECUTORS:
        raise ExecutorError("executor %r: use one of %s" % (kind, ", ".join(EXECUTORS)))
    if kind == "ray":
        from lics.ray_executor import RayExecutor

        return RayExecutor(ray_address or "", workers=workers if workers and workers > 1 else None)
    if ray_address:
        raise ExecutorError("--ray-address %r is given but --executor is local; add --executor ray" % ray_address)
    if workers is None or workers <= 1:
        return SerialExecutor()
    cap = os.cpu_count() or 1
    if workers > cap:
        LOG.warning("workers=%d exceeds the %d CPUs; using %d", workers, cap, cap)
        workers = cap
    return LocalProcessExecutor(workers) if workers > 1 else SerialExecutor()


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds ``--executor`` and ``--ray-address`` (``--workers`` stays the subcommand's own option)."""
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="where tasks run: local processes (default) or a Ray cluster")
    parser.add_argument("--ray-address", default="",
                        help="with --executor ray: 'auto' (the cluster this node joined), HOST:6379, "
                             "ray://HOST:10001, or empty (default) for a local cluster of --workers CPUs "
                             "(every core without --workers); a given --workers N >= 2 caps the tasks in flight")


def _given(args: argparse.Namespace, option: str) -> bool:
    """Whether ``option`` was on the command line (``lics.cli.main`` keeps it in ``args._argv``)."""
    argv = getattr(args, "_argv", None)
    if argv is None:
        return True
    return any(a == option or a.startswith(option + "=") for a in argv)


def executor_from_args(args: argparse.Namespace) -> Any:
    """:func:`make_executor` of ``args.workers``, ``args.executor`` and ``args.ray_address``.

    With Ray, only a ``--workers`` given on the command line caps the tasks in flight: the subcommands' defaults
    (e.g. the local core count for ``lics record``) must not throttle a cluster of many nodes.
    """
    kind = getattr(args, "executor", "local")
    workers = getattr(args, "workers", 1)
    if kind == "ray" and not _given(args, "--workers"):
        workers = 1
    return make_executor(workers, kind, getattr(args, "ray_address", "") or "")
