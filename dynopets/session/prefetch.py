"""Read frames ahead on a background thread, in order.

Image decoding (OpenCV's ``imread``) releases the GIL, so decoding frame ``i + 1``
on a second thread while the caller processes frame ``i`` uses the other core.
Results come back in index order and exactly as ``fn`` returns them, so a loop
over :func:`prefetched` gives the same output as the plain loop.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")


def prefetched(fn: Callable[[int], T], indices: Iterable[int], ahead: int = 4, workers: int = 1) -> Iterator[tuple[int, T]]:
    """Yield ``(i, fn(i))`` for each index, computing up to ``ahead`` results in advance on ``workers`` threads.

    Parameters
    ----------
    fn : callable
        ``fn(i)``: loads frame ``i`` (must be thread-safe: it runs on the worker thread).
    indices : iterable of int
        Frame indices, in the order wanted.
    ahead : int
        Results computed in advance (bounds the memory: ``ahead`` frames). 0: no thread.
    workers : int
        Threads computing them (2: decode two frames at once while the caller works).

    Yields
    ------
    i, value
        In the order of ``indices``. An exception raised by ``fn(i)`` is raised here when
        ``i``'s turn comes (later frames already in flight are discarded).
    """
    if ahead <= 0:
        for i in indices:
            yield i, fn(i)
        return
    it = iter(indices)
    pending: deque[tuple[int, Future[T]]] = deque()
    with ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="prefetch") as ex:
        try:
            for i in it:
                pending.append((i, ex.submit(fn, i)))
                if len(pending) > ahead:
                    break
            while pending:
                i, fut = pending.popleft()
                nxt = next(it, None)
                if nxt is not None:
                    pending.append((nxt, ex.submit(fn, nxt)))
                yield i, fut.result()
        finally:
            for _, fut in pending:
                fut.cancel()
