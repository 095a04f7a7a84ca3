"""The process-wide worker pool: forked from a fork server that preloaded the workers' modules."""

from __future__ import annotations

import multiprocessing as mp
import os
import sys

import pytest

from dynopets.io import procpool


def _loaded(names: list[str]) -> tuple[int, list[str]]:
    """In a worker: its pid and which of ``names`` were imported before this call ran."""
    return os.getpid(), [n for n in names if n in sys.modules]


@pytest.mark.skipif("forkserver" not in mp.get_all_start_methods(), reason="no fork server on this platform")
def test_workers_come_preloaded_and_the_fork_server_is_waited_for():
    procpool.shutdown_pools()
    pool = procpool.shared_pool(2)
    assert procpool.shared_pool(2) is pool  # one pool per size and process
    pid, loaded = pool.submit(_loaded, procpool.PRELOAD).result()
    assert pid != os.getpid()
    assert loaded == procpool.PRELOAD  # imported by the fork server, not on demand by this call
    from multiprocessing import forkserver

    server = forkserver._forkserver._forkserver_pid
    assert server is not None
    procpool.shutdown_pools()
    assert forkserver._forkserver._forkserver_pid is None  # stopped and reaped (its CPU counts as ours)
    with pytest.raises(ChildProcessError):
        os.waitpid(server, os.WNOHANG)
    # a new request starts a new pool (and fork server)
    pid2, _ = procpool.shared_pool(2).submit(_loaded, []).result()
    assert pid2 != pid
    procpool.shutdown_pools()


def _blas_threads() -> list[int]:
    """In a worker: the thread count of every BLAS / OpenMP library loaded there (numpy's OpenBLAS at least)."""
    import numpy as np  # noqa: F401  (loads OpenBLAS)
    from threadpoolctl import threadpool_info

    return [int(d["num_threads"]) for d in threadpool_info()]


def test_workers_run_one_blas_thread():
    """One worker per core: BLAS threads inside the workers would only oversubscribe the cores (their
    spinning took 19 % more CPU in the edge solve). On a machine of one core this cannot tell."""
    procpool.shutdown_pools()
    counts = procpool.shared_pool(2).submit(_blas_threads).result()
    procpool.shutdown_pools()
    assert counts and all(c == 1 for c in counts), counts


def test_ctrl_c_does_not_reach_the_fork_server_or_its_workers():
    """A terminal's Ctrl-C goes to the whole foreground group; the fork server (while it imports its
    preload modules) and the workers must survive it, leaving the interrupt to the parent."""
    import signal

    import psutil

    import threading
    import time

    procpool.shutdown_pools()
    pool = procpool.shared_pool(1)
    first: list = []
    threading.Thread(target=lambda: first.append(pool.submit(int)), daemon=True).start()  # starts the fork server
    servers: list = []
    for _ in range(200):
        servers = [c for c in psutil.Process().children() if "forkserver" in " ".join(c.cmdline())]
        if servers:
            break
        time.sleep(0.01)
    assert len(servers) == 1, servers
    servers[0].send_signal(signal.SIGINT)  # during its preload imports (about 1 s)
    try:
        assert pool.submit(int).result(timeout=120) == 0
        assert first and first[0].result(timeout=120) == 0
        worker = next(iter(pool._processes.values()))
        worker_proc = psutil.Process(worker.pid)
        worker_proc.send_signal(signal.SIGINT)
        assert pool.submit(abs, -3).result(timeout=120) == 3
        assert worker_proc.is_running()
    finally:
        procpool.shutdown_pools()
