"""Running a sweep: the rows its search asks for, planned in this process (``--workers 0``) or on
Dask's distributed scheduler (a ``LocalCluster`` of one single-threaded worker process per
core by default, or an existing cluster at ``--scheduler``), through one loop.

Dask is imported here only, and only when a pool is opened: without the ``sweep`` extra the
rest of swmr (and ``--workers 0``) works. Points are independent: one planner per point, one
thread per worker process (the interpreter lock makes threads share a core). A worker that
dies while planning a point has that point retried once on another (the scheduler's
``allowed-failures`` = 1 of the local cluster; an existing cluster keeps its own setting, Dask's
default 3), then the row is recorded as ``lost`` and the sweep goes on.
"""

from __future__ import annotations

import logging
import os
import signal
import uuid
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any, Protocol

from ..errors import SwmrError
from .store import Store
from .task import Task, plan_task

#: How to get Dask.
INSTALL = "pip install 'swmr[sweep]'"

#: Rows handed to the pool ahead of the ones running, per worker thread (enough to keep every
#: worker busy, few enough that Ctrl-C or a lost worker has little in flight).
AHEAD = 2


class Search(Protocol):
    """What decides which rows to plan (:class:`.target.GridSearch`, ``RefineSearch``)."""

    expected: int

    def ready(self, limit: int) -> list[Task]: ...

    def take(self, row: dict[str, Any]) -> None: ...


class Pool(Protocol):
    """Where rows are planned."""

    #: Worker threads (for how many rows to keep in flight).
    threads: int

    def submit(self, task: Task) -> None: ...

    def finished(self) -> Iterator[tuple[Task, dict[str, Any]]]: ...

    def close(self) -> None: ...


class Serial:
    """Rows planned one after the other in this process (no Dask)."""

    threads = 1

    def __init__(self) -> None:
        self._queue: deque[Task] = deque()

    def submit(self, task: Task) -> None:
        self._queue.append(task)

    def finished(self) -> Iterator[tuple[Task, dict[str, Any]]]:
        """Each submitted task with its row, also those submitted while this runs."""
        while self._queue:
            task = self._queue.popleft()
            yield task, plan_task(task)

    def close(self) -> None:
        self._queue.clear()


def _distributed() -> Any:
    """The ``distributed`` package, or a one-line error naming the extra."""
    try:
        import distributed
    except ImportError:
        raise SwmrError(
            f"Dask is not installed; install the sweep extra: {INSTALL} (or pass --workers 0 "
            "to plan in this process)",
            field="swmr sweep",
        ) from None
    # the scheduler's and workers' own logs are not this command's output: a lost worker is
    # a row's error, a cluster that cannot start an error of its own
    logging.getLogger("distributed").setLevel(logging.ERROR)
    return distributed


class DaskPool:
    """Rows planned on a Dask cluster, in the order they finish.

    Args:
        workers: Worker processes of a local cluster (None: one per core).
        scheduler: The address of an existing cluster's scheduler (``tcp://host:port``);
            ``workers`` is then not used.

    Raises:
        SwmrError: Dask missing, or the scheduler cannot be reached.
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        dd = _distributed()
        import dask

        self._dd = dd
        self._cluster: Any = None
        self._run = uuid.uuid4().hex[:8]  # keys of this run apart from another's on a cluster
        if scheduler is None:
            self._cluster = _local_cluster(dd, dask, workers or os.cpu_count() or 1)
            self.client = dd.Client(self._cluster)
            from .quiet_workers import IgnoreInterrupt

            self.client.register_plugin(IgnoreInterrupt())
        else:
            try:
                self.client = dd.Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as err:
                raise SwmrError(
                    f"cannot reach the Dask scheduler ({err}); check the address, or start one "
                    "with: dask scheduler",
                    source=scheduler,
                    field="--scheduler",
                ) from None
        info = self.client.scheduler_info()
        self.threads = max(1, sum(w.get("nthreads", 1) for w in info["workers"].values()))
        self._futures: Any = dd.as_completed()
        self._tasks: dict[str, Task] = {}
        self._live: dict[str, Any] = {}  # key -> future, until its row is taken

    def submit(self, task: Task) -> None:
        key = f"swmr-plan-{task.key}-{self._run}"
        self._tasks[key] = task
        future = self.client.submit(plan_task, task, key=key, pure=False)
        self._live[key] = future
        self._futures.add(future)

    def finished(self) -> Iterator[tuple[Task, dict[str, Any]]]:
        """Each submitted task with its row as it finishes (a lost one as a ``lost`` row)."""
        from distributed.scheduler import KilledWorker

        for future in self._futures:
            task = self._tasks.pop(future.key)
            try:
                row = future.result()
            except KilledWorker:
                row = task.row(
                    "lost",
                    "the worker planning it died, and the one it was "
                    "retried on too; the rest of the sweep went on",
                )
            except Exception as e:  # the cluster's failure, not the point's
                row = task.row("failed", f"Dask: {type(e).__name__}: {e}")
            del self._live[future.key]
            future.release()
            yield task, row

    def worker_notes(self, version: str, plugins: str | None) -> list[str]:
        """One line per worker whose swmr version or ``SWMR_PLUGINS`` differs from this
        process's (rows would not be what this swmr plans)."""
        from .task import worker_facts

        facts = self.client.run(worker_facts)
        if not facts:
            return ["the scheduler has no workers yet; the sweep starts when some connect"]
        out = []
        for address, (theirs, their_plugins) in sorted(facts.items()):
            if theirs != version or their_plugins != plugins:
                out.append(
                    f"worker {address} runs swmr {theirs} with SWMR_PLUGINS={their_plugins!r}; "
                    f"this swmr is {version} with {plugins!r}: install the same on every worker"
                )
        return out

    def close(self) -> None:
        """Cancel what is still queued or running, and stop the client (and a local
        cluster)."""
        try:
            if self._live:
                self.client.cancel(list(self._live.values()))
            self.client.close()
            if self._cluster is not None:
                self._cluster.close()
        except Exception:  # the cluster is going away anyway; the rows are safe
            pass


def _local_cluster(dd: Any, dask: Any, workers: int) -> Any:
    """A local cluster of ``workers`` single-threaded worker processes, retrying a point once
    after its worker died; its workers start with SIGINT ignored (an ignored signal stays
    ignored across exec: see :mod:`.quiet_workers`), so Ctrl-C in the terminal reaches only
    this process, which stops them."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        # one point per worker at a time: a worker that dies takes only its running point
        # with it (a point queued behind it would count a death it had no part in)
        settings = {
            "distributed.scheduler.allowed-failures": 1,
            "distributed.scheduler.worker-saturation": 1.0,
        }
        with dask.config.set(settings):
            return dd.LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,  # no dashboard; its HTTP routes on a free port
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                worker_dashboard_address=None,
                silence_logs=logging.ERROR,
            )
    finally:
        signal.signal(signal.SIGINT, previous)


def open_pool(workers: int | None, scheduler: str | None) -> Serial | DaskPool:
    """``--workers 0``: this process; otherwise a Dask pool (local, or ``scheduler``)."""
    if workers == 0 and scheduler is None:
        return Serial()
    return DaskPool(workers, scheduler)


#: Told about every row as it is decided: the row, and whether an earlier run planned it.
Report = Callable[[dict[str, Any], bool], None]


def run_sweep(search: Search, pool: Pool, store: Store, report: Report) -> None:
    """Plan what ``search`` asks for on ``pool``, rows from an earlier run taken from ``store``
    instead; every finished row goes to the store (journal first) and then to ``report``.

    The pool is closed on the way out, also on Ctrl-C (the rows so far are in the store).
    """
    waiting: dict[str, list[Task]] = {}  # key -> tasks sharing it (the same plan)
    limit = AHEAD * pool.threads

    def feed() -> None:
        while len(waiting) < limit:
            batch = search.ready(limit - len(waiting))
            if not batch:
                return
            for task in batch:
                old = store.previous.get(task.key)
                if old is not None:  # planned by an earlier run: the point's names are ours
                    row = {**old, **task.row(old["status"], old.get("error"))}
                    store.keep(row)
                    search.take(row)
                    report(row, True)
                elif task.key in waiting:
                    waiting[task.key].append(task)
                else:
                    waiting[task.key] = [task]
                    pool.submit(task)

    try:
        feed()
        for task, row in pool.finished():
            for each in waiting.pop(task.key, [task]):
                mine = {**row, **each.row(row["status"], row.get("error"))}
                store.append(mine)
                search.take(mine)
                report(mine, False)
            feed()
    finally:
        pool.close()
