"""Executors: run independent tasks in this process, in a local process pool or on a Dask cluster.

Every executor takes a picklable top-level function and a list of argument tuples (one per task), runs the
tasks and yields ``(task index, result)`` as they finish (completion order) (``imap_unordered``); for task
graphs whose tasks depend on earlier results, ``submit(fn, *args)`` returns a future (``.result()``) and
``wait_first(futures)`` returns the ``(done, pending)`` sets once one of them has finished. :func:`run_tasks` puts the
results back in task order, so what a caller builds from them never depends on where or in which order the
tasks ran: a sweep on a Dask cluster gives the same bytes as a local run when the workers run the same
software on the same kind of CPU.

* :class:`SerialExecutor`: in this process (debugging, tests, ``workers=1``).
* :class:`ProcessExecutor`: a ``concurrent.futures`` process pool (``spawn`` start method), the default;
  no extra dependency. The pool lives until :meth:`ProcessExecutor.close` (several sweeps reuse its
  processes and their CasADi builds). If a worker process dies (killed, out of memory), the pool is rebuilt
  and the tasks that had not finished are submitted again, up to ``retries`` times.
* :class:`DaskExecutor`: a ``distributed.Client`` connected to a scheduler (``tcp://HOST:8786``) or an
  existing client (e.g. a ``dask_jobqueue.SLURMCluster``'s); install with ``pip install 'relaxhover[distributed]'``.
  Tasks are submitted with ``retries=retries`` (a task that raises is run again) and streamed back with
  ``distributed.as_completed``; a task whose worker is lost is rescheduled by the scheduler on another
  worker (up to the scheduler's ``distributed.scheduler.allowed-failures`` times, default 3).
"""

from __future__ import annotations

import os
import uuid
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

from relaxhover.errors import InputError

__all__ = ["SerialExecutor", "ProcessExecutor", "DaskExecutor", "make_executor", "run_tasks", "LostWorkersError"]


class LostWorkersError(RuntimeError):
    """Worker processes kept dying: the tasks could not be completed within the retry budget."""


class SerialExecutor:
    """Run the tasks one after the other in this process."""

    name = "serial"
    workers = 1

    def __enter__(self):  # noqa: D105 - context manager protocol
        return self

    def __exit__(self, *exc):  # noqa: D105 - closes the executor
        self.close()

    def close(self):
        """Nothing to release."""

    def imap_unordered(self, fn, arglist):
        """Yield ``(index, fn(*args))`` for every task, in task order.

        Parameters
        ----------
        fn : callable
            The task function.
        arglist : iterable of tuple
            Positional arguments of each task.

        Yields
        ------
        index : int
            Position of the task in ``arglist``.
        result : object
            ``fn(*args)``.
        """
        for i, args in enumerate(arglist):
            yield i, fn(*args)

    def submit(self, fn, *args):
        """Run ``fn(*args)`` now; returns a finished ``concurrent.futures.Future``.

        Parameters
        ----------
        fn : callable
            The task function.
        *args
            Its positional arguments.

        Returns
        -------
        concurrent.futures.Future
            Done: holds the result, or the exception ``fn`` raised.
        """
        fut = Future()
        try:
            fut.set_result(fn(*args))
        except Exception as exc:  # noqa: BLE001 - delivered through the future, as in a pool
            fut.set_exception(exc)
        return fut

    def wait_first(self, futures, timeout=None):
        """``(done, pending)`` sets: every future of this executor is already done (``timeout`` unused).

        Parameters
        ----------
        futures : iterable of concurrent.futures.Future
            Futures of :meth:`submit`.
        timeout : float, optional
            s (unused: nothing is waited for).

        Returns
        -------
        done, pending : set
            All of ``futures``, and the empty set.
        """
        return set(futures), set()

    def describe(self) -> dict:
        """Kind and size of the executor, for meta.json."""
        return {"kind": self.name, "workers": 1}


class ProcessExecutor:
    """A local process pool (``spawn``) with resubmission of the unfinished tasks when a worker dies.

    Parameters
    ----------
    workers : int, optional
        Worker processes (default: the CPU count).
    retries : int
        How often the pool may be rebuilt after a worker died.
    """

    name = "local"

    def __init__(self, workers: int | None = None, retries: int = 2):
        self.workers = int(workers or os.cpu_count() or 1)
        if self.workers < 1:
            raise InputError(f"--workers must be >= 1, got {workers}")
        self.retries = int(retries)
        self._pool = None

    def __enter__(self):  # noqa: D105 - context manager protocol
        return self

    def __exit__(self, exc_type, *exc):  # noqa: D105 - closes the executor; stops the workers on an error
        if exc_type is None:
            self.close()
        else:
            self.terminate()

    def _new_pool(self):
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=get_context("spawn"))

    def terminate(self):
        """Stop the worker processes now (running tasks are lost), e.g. after Ctrl-C."""
        if self._pool is not None:
            procs = list((getattr(self._pool, "_processes", None) or {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                p.terminate()
            self._pool = None

    def close(self):
        """Shut the pool down (pending tasks are cancelled)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def imap_unordered(self, fn, arglist):
        """Yield ``(index, result)`` as tasks finish.

        The pool stays up between calls (its processes keep their CasADi builds) until :meth:`close`.

        Parameters
        ----------
        fn : callable
            Picklable top-level task function.
        arglist : iterable of tuple
            Picklable positional arguments of each task.

        Yields
        ------
        index : int
            Position of the task in ``arglist``.
        result : object
            ``fn(*args)``. A task whose pool broke is run again; after ``retries`` rebuilt pools
            :class:`LostWorkersError` is raised.
        """
        arglist = list(arglist)
        todo = set(range(len(arglist)))
        attempts = 0
        while todo:
            if self._pool is None:
                self._pool = self._new_pool()
            futures = {self._pool.submit(fn, *arglist[i]): i for i in sorted(todo)}
            broken = False
            pending = set(futures)
            try:
                while pending and not broken:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in sorted(done, key=futures.get):
                        try:
                            res = fut.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        todo.discard(futures[fut])
                        yield futures[fut], res
            except KeyboardInterrupt:
                self.terminate()
                raise
            except BaseException:
                for fut in pending:
                    fut.cancel()
                raise
            if broken:
                self.close()
                attempts += 1
                if attempts > self.retries:
                    raise LostWorkersError(
                        f"a worker process died {attempts} times; {len(todo)} of {len(arglist)} tasks unfinished"
                    )

    def submit(self, fn, *args):
        """Submit one task (for dynamic task graphs); returns a ``concurrent.futures.Future``.

        Unlike :meth:`imap_unordered` a task submitted here is not resubmitted if its worker dies: its future
        raises ``BrokenProcessPool``.

        Parameters
        ----------
        fn : callable
            Picklable top-level task function.
        *args
            Its picklable positional arguments.

        Returns
        -------
        concurrent.futures.Future
            The pending task.
        """
        if self._pool is None:
            self._pool = self._new_pool()
        return self._pool.submit(fn, *args)

    def wait_first(self, futures, timeout=None):
        """Block until at least one of ``futures`` is done, or ``timeout`` s; ``(done, pending)`` sets.

        Parameters
        ----------
        futures : iterable of concurrent.futures.Future
            Futures of :meth:`submit`.
        timeout : float, optional
            Longest wait, s (None: until one is done).

        Returns
        -------
        done, pending : set
            The futures that are done and those that are not.
        """
        return wait(list(futures), timeout=timeout, return_when=FIRST_COMPLETED)

    def describe(self) -> dict:
        """Kind and size of the executor, for meta.json."""
        return {"kind": self.name, "workers": self.workers}


class DaskExecutor:
    """Tasks on a Dask cluster.

    Parameters
    ----------
    scheduler : str or distributed.Client
        Scheduler address (``tcp://HOST:8786``) or a connected client (not closed by :meth:`close`).
    retries : int
        ``retries`` of every submitted task.
    timeout : float
        s, to connect to the scheduler.
    """

    name = "dask"

    def __init__(self, scheduler, retries: int = 3, timeout: float = 10.0):
        try:
            import distributed
        except ImportError:
            raise InputError("--scheduler needs dask.distributed: pip install 'relaxhover[distributed]'") from None
        self._distributed = distributed
        self.retries = int(retries)
        if isinstance(scheduler, distributed.Client):
            self.client, self._own = scheduler, False
        else:
            addr = str(scheduler)
            try:
                self.client = distributed.Client(addr, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"--scheduler {addr}: cannot connect ({type(exc).__name__}: {exc})") from None
            self._own = True
        self.address = self.client.scheduler.address
        self._futures = []

    @property
    def workers(self) -> int:
        """Workers currently connected."""
        return len(self.client.scheduler_info().get("workers", {}))

    def __enter__(self):  # noqa: D105 - context manager protocol
        return self

    def __exit__(self, *exc):  # noqa: D105 - closes the executor
        self.close()

    def close(self):
        """Cancel unfinished tasks; close the client if this executor opened it."""
        if self._futures:
            self.client.cancel([f for f in self._futures if not f.done()])
            self._futures = []
        if self._own:
            self.client.close()

    def imap_unordered(self, fn, arglist):
        """Submit every task and yield ``(index, result)`` as they finish (``distributed.as_completed``).

        Parameters
        ----------
        fn : callable
            Picklable top-level task function (installed on the workers).
        arglist : iterable of tuple
            Picklable positional arguments of each task.

        Yields
        ------
        index : int
            Position of the task in ``arglist``.
        result : object
            ``fn(*args)``.
        """
        prefix = f"relaxhover-{getattr(fn, '__name__', 'task')}-{uuid.uuid4().hex[:12]}"
        self._futures = [
            self.client.submit(fn, *args, key=f"{prefix}-{i}", pure=False, retries=self.retries)
            for i, args in enumerate(arglist)
        ]
        index = {f.key: i for i, f in enumerate(self._futures)}
        for fut in self._distributed.as_completed(self._futures, loop=self.client.loop):
            res = fut.result()
            yield index[fut.key], res
            fut.release()
        self._futures = []

    def submit(self, fn, *args):
        """Submit one task (for dynamic task graphs) with ``retries``; returns a ``distributed.Future``.

        Parameters
        ----------
        fn : callable
            Picklable top-level task function.
        *args
            Its picklable positional arguments.

        Returns
        -------
        distributed.Future
            The pending task.
        """
        return self.client.submit(fn, *args, pure=False, retries=self.retries)

    def wait_first(self, futures, timeout=None):
        """Block until at least one of ``futures`` is done, or ``timeout`` s; ``(done, pending)`` sets.

        Parameters
        ----------
        futures : iterable of distributed.Future
            Futures of :meth:`submit`.
        timeout : float, optional
            Longest wait, s (None: until one is done).

        Returns
        -------
        done, pending : set
            The futures that are done and those that are not.
        """
        futures = list(futures)
        try:
            next(iter(self._distributed.as_completed(futures, loop=self.client.loop, timeout=timeout)))
        except TimeoutError:
            pass
        done = {f for f in futures if f.done()}
        return done, set(futures) - done

    def describe(self) -> dict:
        """Kind and size of the executor, for meta.json."""
        return {"kind": self.name, "scheduler": self.address, "workers": self.workers, "retries": self.retries}


def make_executor(workers: int | None = None, scheduler=None, retries: int = 3):
    """Executor for ``--workers`` / ``--scheduler``: Dask if a scheduler is given, else local processes.

    ``workers=1`` runs in this process; ``None`` uses every CPU.

    Parameters
    ----------
    workers : int, optional
        Local worker processes (>= 1; ignored with a scheduler).
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``tcp://HOST:8786``) or connected client.
    retries : int
        Rebuilt pools (:class:`ProcessExecutor`) or task retries (:class:`DaskExecutor`).

    Returns
    -------
    SerialExecutor, ProcessExecutor or DaskExecutor
        The executor (a context manager; close it after use).

    Raises
    ------
    InputError
        If ``workers`` is below 1, or the scheduler cannot be reached or dask.distributed is not installed.
    """
    if scheduler is not None:
        return DaskExecutor(scheduler, retries=retries)
    if workers is not None and int(workers) < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    if workers == 1:
        return SerialExecutor()
    return ProcessExecutor(workers, retries=retries)


def run_tasks(fn, arglist, executor, on_result=None) -> list:
    """Run ``fn(*args)`` for every ``args`` of ``arglist`` on ``executor``; results in task order.

    Parameters
    ----------
    fn : callable
        Picklable top-level task function.
    arglist : iterable of tuple
        Positional arguments of each task.
    executor : SerialExecutor, ProcessExecutor or DaskExecutor
        Where the tasks run (left open).
    on_result : callable, optional
        ``on_result(index, result, n_done, n_total)`` after each finished task (progress, streaming).

    Returns
    -------
    list
        ``fn(*args)`` of every task, in the order of ``arglist``.

    Raises
    ------
    LostWorkersError
        If a task returned no result.
    """
    arglist = list(arglist)
    out = [None] * len(arglist)
    got = [False] * len(arglist)
    n_done = 0
    for i, res in executor.imap_unordered(fn, arglist):
        if got[i]:
            continue  # a resubmitted task that had finished before its pool broke
        out[i], got[i] = res, True
        n_done += 1
        if on_result is not None:
            on_result(i, res, n_done, len(arglist))
    missing = [i for i, g in enumerate(got) if not g]
    if missing:
        raise LostWorkersError(f"{len(missing)} tasks returned no result (first: task {missing[0]})")
    return out
