"""Tests of the executors: results in task order, a Dask sweep equal to a local one, lost workers retried."""

import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from analysis.survival.executors import DaskExecutor, ProcessExecutor, SerialExecutor, make_executor, run_tasks
from analysis.survival.plan import make_plan
from analysis.survival.results import run_sweep
from relaxhover.errors import InputError


def _work(i, sleep_s, log_dir=None, crash_first=False, wait_for=None):
    """A deterministic float computation of task ``i``; logs each attempt as ``<i>-<pid>-<n>`` in ``log_dir``.

    ``wait_for``: ``(folder, pattern)`` of a file to wait for (up to 60 s) before computing.
    """
    if wait_for is not None:
        t_end = time.monotonic() + 60.0
        while not list(Path(wait_for[0]).glob(wait_for[1])) and time.monotonic() < t_end:
            time.sleep(0.02)
    if log_dir is not None:
        d = Path(log_dir)
        n = len(list(d.glob(f"{i}-*")))
        (d / f"{i}-{os.getpid()}-{n}").write_text("")
        if crash_first and n == 0:
            os._exit(3)  # the worker process dies without a Python exception
    time.sleep(sleep_s)
    rng = np.random.default_rng(i)
    a = rng.normal(size=(20, 20))
    return float(np.linalg.slogdet(a @ a.T + np.eye(20))[1]), np.cumsum(rng.normal(size=7))


def _args(n, sleep=(0.0,), **kw):
    return [(i, sleep[i % len(sleep)], *kw.values()) for i in range(n)]


def _same(a, b):
    assert len(a) == len(b)
    for (x, u), (y, v) in zip(a, b, strict=True):
        assert x == y  # bitwise: same float, not just close
        assert_array_equal(u, v)


def test_serial_and_process_pool_give_task_order(tmp_path):
    ref = run_tasks(_work, _args(6), SerialExecutor())
    order = []
    # task 0 waits until task 5 has started (logged its attempt): the other worker runs tasks 1-5 meanwhile,
    # so task 1 finishes first; the result list is still in task order
    args = [(0, 0.0, None, False, (str(tmp_path), "5-*"))] + [(i, 0.0) for i in range(1, 5)]
    args.append((5, 0.0, str(tmp_path)))
    with ProcessExecutor(2) as ex:
        got = run_tasks(_work, args, ex, on_result=lambda i, *_: order.append(i))
    _same(ref, got)
    assert sorted(order) == list(range(6))
    assert order.index(1) < order.index(0)


def test_process_pool_rebuilt_after_a_worker_dies(tmp_path):
    ref = run_tasks(_work, _args(4), SerialExecutor())
    with ProcessExecutor(2, retries=2) as ex:
        got = run_tasks(_work, [(i, 0.0, str(tmp_path), i == 1) for i in range(4)], ex)
    _same(ref, got)
    assert len(list(tmp_path.glob("1-*"))) == 2  # task 1: one crashed attempt, one that finished


def test_make_executor_and_bad_scheduler():
    assert isinstance(make_executor(1), SerialExecutor)
    with pytest.raises(InputError):
        make_executor(0)
    pytest.importorskip("distributed")
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="cannot connect"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=1.0)
    assert time.perf_counter() - t0 < 60  # safety net only: the connect timeout is 1 s


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    import cloudpickle

    # the workers are separate processes that cannot import this test module: send its functions by value
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, host="127.0.0.1", processes=True, dashboard_address=None
    ) as c:
        yield c
    cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def test_dask_results_in_task_order(cluster):
    ref = run_tasks(_work, _args(6), SerialExecutor())
    with DaskExecutor(cluster.scheduler_address) as ex:
        assert ex.workers == 2
        got = run_tasks(_work, _args(6, sleep=(0.5, 0.0)), ex)
    _same(ref, got)


def test_dask_killed_worker_task_is_retried(cluster, tmp_path):
    distributed = pytest.importorskip("distributed")
    ref = run_tasks(_work, _args(6), SerialExecutor())
    killed, finished = {}, set()

    def attempts():
        out = {}
        for f in tmp_path.iterdir():
            i, pid, _ = f.name.split("-")
            out.setdefault(int(i), []).append(int(pid))
        return out

    with distributed.Client(cluster.scheduler_address, set_as_default=False) as client:
        pids = set(client.run(os.getpid).values())

        def kill_a_running_task(i, res, n_done, n_total):
            # SIGKILL the worker process of a task that has started (logged its attempt) and not finished
            finished.add(i)
            if killed:
                return
            running = [(t, p[-1]) for t, p in sorted(attempts().items()) if t not in finished and p[-1] in pids]
            if running:
                killed.update(task=running[0][0], pid=running[0][1])
                os.kill(killed["pid"], signal.SIGKILL)

        ex = DaskExecutor(client, retries=2)
        got = run_tasks(_work, _args(6, sleep=(1.5,), log_dir=str(tmp_path)), ex, on_result=kill_a_running_task)
        client.wait_for_workers(2, timeout=60)  # the nanny restarts the killed worker
    _same(ref, got)
    # the task that was running on the killed worker was run again on another worker process
    assert killed, attempts()
    pids_of_task = attempts()[killed["task"]]
    assert killed["pid"] in pids_of_task and len(set(pids_of_task)) == 2, (killed, attempts())


_TINY = {"vary": ["delay=0.3,0.7", "damping=0.0016,0.0022"], "duration": 2.8, "chunk_size": 1}


def test_dask_sweep_equals_local_bit_for_bit(cluster, tmp_path):
    plan = make_plan(**_TINY)
    local = run_sweep(plan, executor=SerialExecutor(), out=tmp_path / "local", progress="off")
    with DaskExecutor(cluster.scheduler_address) as ex:
        dask = run_sweep(plan, executor=ex, out=tmp_path / "dask", progress="off")
    assert dask.meta["executor"]["kind"] == "dask"
    for k, v in local.columns.items():
        assert_array_equal(dask.columns[k], v)
    for name in ("sweep.csv", "summary.json"):
        assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "dask" / name).read_bytes()


def _submit_chain(ex):
    a = ex.submit(_work, 0, 0.2)
    b = ex.submit(_work, 1, 0.0)
    done, pending = ex.wait_first([a, b])
    assert done and not (done & pending)
    if pending:  # a timeout returns with nothing new done instead of blocking
        d2, p2 = ex.wait_first(pending, timeout=0.01)
        assert d2 | p2 == pending and not (d2 & p2)
    while pending:
        _, pending = ex.wait_first(pending)
    c = ex.submit(_work, int(a.result()[0] > b.result()[0]) + 2, 0.0)  # a task that depends on both
    return [a.result(), b.result(), c.result()]


def test_submit_and_wait_first_for_task_graphs(cluster):
    ref = _submit_chain(SerialExecutor())
    with ProcessExecutor(2) as ex:
        _same(ref, _submit_chain(ex))
    with DaskExecutor(cluster.scheduler_address) as ex:
        _same(ref, _submit_chain(ex))


def test_cli_sweep_on_the_cluster_equals_local(cluster, tmp_path, capsys):
    from relaxhover.cli import main

    argv = ["sweep", "--vary", "delay=0.3,0.7", "--duration", "2.8", "--chunk-size", "1", "--json", "--no-jit"]
    assert main([*argv, "--workers", "1", "--out", str(tmp_path / "a")]) == 0
    local = capsys.readouterr().out
    assert main([*argv, "--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().out == local
    assert (tmp_path / "a" / "sweep.csv").read_bytes() == (tmp_path / "b" / "sweep.csv").read_bytes()
