"""One pool of worker processes per process, shared by the stages that fan work out.

Spawning a worker and importing numpy, OpenCV, SciPy and the library in it costs about 1 s of
CPU. The relative edges spawn their workers first; the depth anchors of the fusion, a few
seconds later, reuse the same warm processes instead of spawning their own. Workers are
started with ``spawn`` (the caller may run in a thread pool, e.g. Prefect's, and forking a
threaded process is unsafe) and live until this process exits. A pool broken by a dead worker
is replaced on the next request.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import threading
from concurrent.futures import ProcessPoolExecutor

_POOLS: dict[int, ProcessPoolExecutor] = {}
_LOCK = threading.Lock()


def shared_pool(workers: int) -> ProcessPoolExecutor:
    """The process pool of ``workers`` workers of this process (created on first use).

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
            pool = _POOLS[workers] = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
        return pool


def shutdown_pools() -> None:
    """Stop every shared pool's workers (also run at exit)."""
    with _LOCK:
        pools = list(_POOLS.values())
        _POOLS.clear()
    for pool in pools:
        pool.shutdown(wait=True, cancel_futures=True)


atexit.register(shutdown_pools)
