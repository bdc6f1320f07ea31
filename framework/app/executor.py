"""Where the runs of a sweep or a campaign execute: serially, in a process pool, or on Ray.

One interface (:class:`Executor`): ``run(fn, items)`` calls the picklable top-level function
``fn`` on every item and yields ``(item, result)`` as each finishes, in completion order (the
caller orders them). Each item is independent and seeded from its own config, so the results
are the same whichever executor ran them.

* ``serial`` — in this process (``--workers 1``).
* ``pool`` — a standard-library process pool of ``workers`` processes (default: the number of
  cores), started with ``spawn``: each worker imports stiffcast once and so loads the compiled
  kernels once, not once per run.
* ``ray`` — each item a Ray task, on a local Ray started here (``num_cpus=workers``, no
  dashboard) or on an existing cluster at ``address``. Ray is the optional extra ``ray``.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Protocol

from framework.core.errors import StiffcastError

EXECUTORS = ("pool", "ray")


class Executor(Protocol):
    """Runs ``fn(item)`` for every item; yields ``(item, result)`` as each completes."""

    workers: int

    def run(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[tuple[Any, Any]]: ...


class SerialExecutor:
    """Every item in this process, in order."""

    workers = 1

    def run(self, fn, items):
        for item in items:
            yield item, fn(item)


class PoolExecutor:
    """A process pool (``spawn``) of ``workers`` processes."""

    def __init__(self, workers: int):
        self.workers = workers

    def run(self, fn, items):
        items = list(items)
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            max_workers=min(self.workers, max(1, len(items))), mp_context=context
        ) as pool:
            pending = {pool.submit(fn, item): item for item in items}
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield pending.pop(future), future.result()


class RayExecutor:
    """Each item a Ray task; a local Ray (loopback only) unless ``address`` names a cluster."""

    def __init__(self, workers: int, address: str | None = None):
        try:
            import ray
        except ImportError:
            raise StiffcastError(
                "--executor ray needs Ray: pip install 'stiffcast[ray]' (or ray==2.60.0)"
            ) from None
        self._ray = ray
        self.workers = workers
        self._started_here = not ray.is_initialized()
        if self._started_here:
            if address is None:
                ray.init(
                    num_cpus=workers,
                    include_dashboard=False,
                    log_to_driver=False,
                    configure_logging=False,
                )
            else:
                ray.init(address=address, log_to_driver=False, configure_logging=False)

    def run(self, fn, items):
        ray = self._ray
        task = ray.remote(fn)
        pending = {task.remote(item): item for item in items}
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    yield pending.pop(ref), ray.get(ref)
        finally:
            if self._started_here:
                ray.shutdown()


def make_executor(
    kind: str = "pool", workers: int | None = None, address: str | None = None
) -> Executor:
    """The executor of ``--executor``/``--workers``/``--address`` (``workers`` default: cores)."""
    workers = workers if workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise StiffcastError(f"--workers must be at least 1, got {workers}")
    if kind == "ray":
        return RayExecutor(workers, address)
    if address is not None:
        raise StiffcastError("--address is for --executor ray")
    if kind != "pool":
        raise StiffcastError(f"unknown executor {kind!r}; available: {', '.join(EXECUTORS)}")
    return SerialExecutor() if workers == 1 else PoolExecutor(workers)
