"""One pool of worker processes per process, shared by the stages that fan work out.

Starting a worker and importing numpy, OpenCV, SciPy and the library in it costs about 0.7 s
of CPU. The relative edges start the workers first; the depth anchors of the fusion, a few
seconds later, reuse the same warm processes instead of starting their own. Workers live until
this process exits. A pool broken by a dead worker is replaced on the next request.

The workers come from a ``forkserver`` (the caller may run in a thread pool, e.g. Prefect's,
and forking a threaded process is unsafe; the fork server is a fresh single-threaded
interpreter). The fork server imports the workers' modules (:data:`PRELOAD`) once, and every
worker is a fork of it, so those imports are paid once instead of once per worker (``spawn``
imported them in each). Where ``forkserver`` does not exist (Windows, macOS before fork was
safe), ``spawn`` is used.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import threading
from concurrent.futures import ProcessPoolExecutor

_POOLS: dict[int, ProcessPoolExecutor] = {}
_LOCK = threading.Lock()

#: modules the fork server imports before forking workers: what the edge chunks and the depth anchors run
PRELOAD = ["dynopets.relative.parallel", "dynopets.relative.build", "dynopets.session.loader", "dynopets.fusion.anchors"]


def _context() -> mp.context.BaseContext:
    """``forkserver`` preloading :data:`PRELOAD` where it exists, else ``spawn``."""
    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def _init_worker() -> None:
    """Worker initializer: one BLAS / OpenMP thread per worker, and Ctrl-C left to the parent.

    The pools run one worker per core, so BLAS threads inside a worker only oversubscribe the cores:
    OpenBLAS's threads spin while they wait, and the edge solve's small products took 19 % more CPU
    with them (11.7-11.9 against 9.4-9.9 s on the 498-frame benchmark).

    A terminal's Ctrl-C reaches every process of the foreground group. Workers ignore it (an idle one
    would die with a traceback of its own); the parent's ``KeyboardInterrupt`` stops the pool
    (:func:`shutdown_pools`, at exit).
    """
    import signal

    from threadpoolctl import threadpool_limits

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threadpool_limits(1)


def shared_pool(workers: int) -> ProcessPoolExecutor:
    """The process pool of ``workers`` workers of this process (created on first use), each limited to one
    BLAS thread.

    Parameters
    ----------
    workers : int
        Number of worker processes (>= 1).

    Returns
    -------
    pool : ProcessPoolExecutor
    """
    with _LOCK:
        pool = _POOLS.get(workers)
        if pool is None or getattr(pool, "_broken", False):
            if pool is not None:
                pool.shutdown(wait=False, cancel_futures=True)
            ctx = _context()
            if ctx.get_start_method() == "forkserver":
                _start_forkserver_deaf_to_ctrl_c()
            pool = _POOLS[workers] = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)
        return pool


def _start_forkserver_deaf_to_ctrl_c() -> None:
    """Start the fork server (if it is not running) with SIGINT blocked, so that it and every worker forked
    from it never receive a terminal's Ctrl-C.

    The fork server imports :data:`PRELOAD` before it ignores SIGINT itself; a Ctrl-C then killed it with a
    ``KeyboardInterrupt`` traceback of an import. A blocked signal stays blocked across fork and exec.
    """
    import signal
    from multiprocessing import forkserver, resource_tracker

    # the fork server starts the resource tracker first, which blocks SIGINT for its own start and then
    # unblocks it: start it before blocking, so that the fork server is spawned with SIGINT still blocked
    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def shutdown_pools() -> None:
    """Stop every shared pool's workers, then the fork server (also run at exit).

    The fork server is waited for, so its CPU time and its workers' (which it reaped) count in
    this process's ``RUSAGE_CHILDREN``, as spawned workers' did.
    """
    with _LOCK:
        pools = list(_POOLS.values())
        _POOLS.clear()
    for pool in pools:
        pool.shutdown(wait=True, cancel_futures=True)
    if pools:
        from multiprocessing import forkserver

        stop = getattr(getattr(forkserver, "_forkserver", None), "_stop", None)  # CPython's own (its tests use it)
        if stop is not None:
            stop()


atexit.register(shutdown_pools)
