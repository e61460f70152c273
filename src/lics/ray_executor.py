"""Benchmark trials, recordings and bag reading on a Ray cluster (one machine or many).

:class:`RayExecutor` implements :class:`lics.executor.Executor` on Ray tasks: ``fn`` is shipped once to the
object store, every task runs ``fn(task)`` on one CPU of some node, and results come back in completion order.
Ray retries a task whose worker process or node died (``max_retries``), so a killed worker costs that trial's
time, never the trial; an exception raised *by* ``fn`` is not retried (it would fail again) and is raised here
as :class:`~lics.executor.ExecutorError`.

Ray is a development dependency, imported only when this executor is built; without it the error names the
``pip install`` command.

Every node must see the package (the same Python environment), the world folder, model files and the output
folder at the same paths (a shared file system): tasks carry paths, not data, so a 250-world recording does not
push gigabytes of bags through the driver, and bags keep being written write-then-rename where the user pointed.
"""

from __future__ import annotations

import logging
import os
from typing import Any, Callable, Dict, Iterator, Optional, Sequence, Tuple

from lics.executor import ExecutorError

__all__ = ["RAY_PIP", "RayExecutor", "import_ray"]

LOG = logging.getLogger(__name__)

RAY_PIP = "pip install 'ray==2.61.0'"


def import_ray() -> Any:
    """The ``ray`` module, or an :class:`ExecutorError` that says how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ExecutorError("--executor ray needs Ray, which is not installed here (%s); install it with: %s"
                            % (exc, RAY_PIP)) from None
    return ray


def _ray_call(fn: Callable[[Any], Any], task: Any) -> Any:
    """The body of every Ray task (module level, so Ray pickles it by reference)."""
    return fn(task)


class RayExecutor:
    """Runs tasks as Ray tasks on a local or remote Ray cluster.

    Args:
        address: ``""`` starts a local cluster of ``workers`` CPUs (every core when ``workers`` is None);
            ``"auto"`` joins the cluster this node belongs to (``ray start`` ran here); ``"HOST:6379"`` or
            ``"ray://HOST:10001"`` joins that cluster. When Ray is already initialised in this process it is used
            as it is.
        workers: tasks in flight at most (None: two per CPU of the cluster, so no CPU waits for the driver).
        max_retries: re-runs of a task whose worker process or node died.
        log_to_driver: forward the workers' stdout / stderr (warnings of a trial) to this process.
    """

    def __init__(self, address: str = "", workers: Optional[int] = None, max_retries: int = 3,
                 log_to_driver: bool = True) -> None:
        if workers is not None and workers < 1:
            raise ExecutorError("workers=%r must be ≥ 1 (or None: every CPU of the cluster)" % (workers,))
        if max_retries < 0:
            raise ExecutorError("max_retries=%r must be ≥ 0" % (max_retries,))
        self._ray = import_ray()  # a missing Ray fails here, before any work
        self._address = address
        self._workers = int(workers) if workers else None
        self._max_retries = int(max_retries)
        self._log_to_driver = bool(log_to_driver)
        self._owns = False
        self._remote: Any = None
        self.cpus = 0
        self._in_flight = 0

    @property
    def workers(self) -> int:
        """Tasks in flight at most (starts or joins the cluster to count its CPUs when not given)."""
        if self._workers:
            return self._workers
        self._start()
        return self.cpus

    def _start(self) -> None:
        """Starts or joins the cluster (on the first task, so a run with nothing to do costs nothing)."""
        if self._remote is not None:
            return
        ray = self._ray
        if not ray.is_initialized():
            kwargs: Dict[str, Any] = {"log_to_driver": self._log_to_driver, "logging_level": logging.WARNING}
            if self._address:
                kwargs["address"] = self._address
            else:  # "local": a new cluster even where `ray start` ran (ray.init() would join that one)
                kwargs.update(address="local", num_cpus=int(self._workers or os.cpu_count() or 1),
                              include_dashboard=False)
            try:
                ray.init(**kwargs)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise ExecutorError("cannot start or reach the Ray cluster (address %r): %s; start one with "
                                    "`ray start --head` or leave --ray-address empty for a local cluster"
                                    % (self._address, exc)) from None
            self._owns = True
        self.cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._in_flight = self._workers or 2 * self.cpus
        self._remote = ray.remote(num_cpus=1, max_retries=self._max_retries, retry_exceptions=False)(_ray_call)
        LOG.info("Ray executor: %d CPUs in the cluster, %d tasks in flight", self.cpus, self._in_flight)

    def run(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[Tuple[int, Any]]:
        """Yields ``(i, fn(tasks[i]))`` in completion order; at most ``workers`` tasks are queued at a time."""
        if not tasks:
            return
        self._start()
        ray = self._ray
        fn_ref = ray.put(fn)
        pending: Dict[Any, int] = {}
        next_i = 0
        try:
            while next_i < len(tasks) or pending:
                while next_i < len(tasks) and len(pending) < self._in_flight:
                    pending[self._remote.remote(fn_ref, tasks[next_i])] = next_i
                    next_i += 1
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    i = pending.pop(ref)
                    try:
                        value = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:
                        LOG.info("task %d: the worker's traceback:\n%s", i, exc)
                        cause = getattr(exc, "cause", None) or exc
                        raise ExecutorError("task %d failed in a Ray worker: %s: %s"
                                            % (i, type(cause).__name__, cause)) from None
                    except ray.exceptions.RayError as exc:  # worker or node lost more than max_retries times
                        raise ExecutorError("task %d was lost (%s: %s); the results so far are kept"
                                            % (i, type(exc).__name__, exc)) from None
                    yield i, value
        finally:
            for ref in pending:  # interrupted (Ctrl-C, an error): do not leave the cluster busy
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - best effort; the task may have finished meanwhile
                    pass

    def close(self) -> None:
        """Shuts down the local cluster this executor started (a joined cluster keeps running)."""
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns = False
        self._remote = None

    def __enter__(self) -> RayExecutor:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
