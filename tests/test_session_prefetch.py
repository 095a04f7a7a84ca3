"""dynopets.session.prefetch: same values, same order as the plain loop; bounded; errors in place."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from dynopets.session.prefetch import prefetched


@pytest.mark.parametrize("ahead,workers", [(0, 1), (1, 1), (4, 1), (4, 2), (1, 3)])
def test_same_values_in_order_as_plain_loop(ahead, workers):
    rng = np.random.default_rng(3)
    data = [rng.random(5) for _ in range(23)]
    idx = [5, 0, 22, 7, 7, 1]
    got = list(prefetched(lambda i: data[i] * 2, idx, ahead=ahead, workers=workers))
    assert [i for i, _ in got] == idx
    for i, v in got:
        np.testing.assert_array_equal(v, data[i] * 2)


def test_runs_ahead_on_another_thread_but_bounded():
    main = threading.get_ident()
    seen, lock = [], threading.Lock()

    def fn(i):
        with lock:
            seen.append((i, threading.get_ident()))
        return i

    it = prefetched(fn, range(100), ahead=3)
    assert next(it) == (0, 0)
    time.sleep(0.2)  # the worker fills the look-ahead while the caller is busy
    with lock:
        n = len(seen)
        threads = {t for _, t in seen}
    assert 2 <= n <= 5, n  # frame 0, up to `ahead` + 1 more in flight; never the whole range
    assert main not in threads
    assert [i for i, _ in it] == list(range(1, 100))


def test_error_raised_at_its_index():
    def fn(i):
        if i == 4:
            raise ValueError("frame 4 unreadable")
        return i

    got = []
    with pytest.raises(ValueError, match="frame 4"):
        for i, v in prefetched(fn, range(10), ahead=2):
            got.append(v)
    assert got == [0, 1, 2, 3]
