"""Where study points run: a local process pool (default, no Dask needed) or a Dask cluster.

``--scheduler`` values:

* none (default): a :class:`~concurrent.futures.ProcessPoolExecutor` with
  ``--jobs`` processes (1: in this process);
* ``local`` / ``local:N``: a ``dask.distributed.LocalCluster`` of N worker
  processes (default ``--jobs``, else the core count), one thread each, bound
  to 127.0.0.1 with the dashboard off;
* ``tcp://HOST:PORT``: the scheduler of an existing Dask cluster.

Every backend runs a top-level function on argument tuples and gives back
``(position, result)`` as results arrive; a worker that dies or a task that
raises comes back as an exception object in place of the result.
"""
from __future__ import annotations

import logging
import os
import re
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as futures_completed
from typing import Any, Callable, Iterator, Sequence

from ..config import ConfigError

_LOCAL = re.compile(r"^local(?::(\d+))?$")
_TCP = re.compile(r"^tcp://[^:/\s]+:\d+$")


class Backend:
    """Runs ``fn(*args)`` for each args tuple; see the module docstring."""

    name = "serial"
    workers = 1

    def as_completed(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        for i, args in enumerate(tasks):
            try:
                yield i, fn(*args)
            except Exception as exc:  # noqa: BLE001 - reported per task
                yield i, exc

    def map(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> list[Any]:
        """Results in task order (exceptions in place of failed ones)."""
        out: list[Any] = [None] * len(tasks)
        for i, r in self.as_completed(fn, tasks):
            out[i] = r
        return out

    def close(self) -> None:
        pass

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class ProcessBackend(Backend):
    """A local process pool of ``jobs`` processes."""

    name = "processes"

    def __init__(self, jobs: int, initializer: Callable[..., Any] | None = None,
                 initargs: tuple = ()) -> None:
        self.workers = jobs
        self.initializer = initializer
        self.initargs = initargs
        self._pool: ProcessPoolExecutor | None = None

    def as_completed(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers, initializer=self.initializer,
                                             initargs=self.initargs)
        futures = {self._pool.submit(fn, *args): i for i, args in enumerate(tasks)}
        try:
            # as_completed waits on every future once (wait() per result would be O(n^2))
            for f in futures_completed(futures):
                exc = f.exception()
                yield futures[f], exc if exc is not None else f.result()
        finally:
            for f in futures:
                f.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskBackend(Backend):
    """Points as tasks of a ``dask.distributed`` client (a LocalCluster or a remote scheduler)."""

    name = "dask"

    def __init__(self, scheduler: str, jobs: int | None) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ConfigError("--scheduler", scheduler, "needs dask.distributed "
                              "(pip install 'dask[distributed]')") from None
        self._cluster = None
        m = _LOCAL.match(scheduler)
        if m:
            n = int(m.group(1)) if m.group(1) else (jobs or os.cpu_count() or 1)
            if n < 1:
                raise ConfigError("--scheduler", scheduler, "needs at least 1 worker")
            self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                         host="127.0.0.1", dashboard_address=None,
                                         silence_logs=logging.ERROR)
            self.client = Client(self._cluster)
            self.address = self._cluster.scheduler_address
        else:
            try:
                self.client = Client(scheduler, timeout=30)
            except (OSError, TimeoutError) as exc:
                raise ConfigError("--scheduler", scheduler, f"cannot reach the Dask scheduler: {exc}") from None
            self.address = scheduler
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def as_completed(self, fn: Callable[..., Any], tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        from distributed import as_completed
        futures = [self.client.submit(fn, *args, pure=False) for args in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for f in as_completed(futures):
                i = index[f.key]
                try:
                    yield i, f.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker
                    yield i, exc
                f.release()
        finally:
            for f in futures:
                if not f.done():
                    f.cancel()

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def forks() -> bool:
    """True if a process pool forks its workers (they inherit this process's state, e.g. a warm-up)."""
    import multiprocessing
    return multiprocessing.get_start_method(allow_none=False) == "fork"


def open_backend(scheduler: str | None, jobs: int | None, initializer: Callable[..., Any] | None = None,
                 initargs: tuple = ()) -> Backend:
    """The backend for ``--scheduler`` / ``--jobs`` (ConfigError for a bad scheduler).

    ``initializer(*initargs)`` runs once in each process-pool worker when it starts.
    """
    if scheduler:
        s = scheduler.strip()
        if not (_LOCAL.match(s) or _TCP.match(s)):
            raise ConfigError("--scheduler", scheduler, "expected local, local:N or tcp://HOST:PORT")
        return DaskBackend(s, jobs)
    if jobs is not None and jobs < 1:
        raise ConfigError("--jobs", str(jobs), "must be >= 1")
    n = jobs or os.cpu_count() or 1
    return ProcessBackend(n, initializer, initargs) if n > 1 else Backend()
