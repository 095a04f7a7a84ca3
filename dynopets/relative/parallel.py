"""Relative edges in parallel worker processes, split by contiguous row ranges.

Each chunk solves the edges ending in its range ``[lo, hi)``, observing the ``max skip`` rows
before ``lo`` again for its sliding window. There are ``chunks_per_worker`` chunks per worker
process (at least ``2 x max skip`` rows each), taken in turn, which evens out the load. Every
edge's RANSAC seed depends only on ``(seed, i, j)``, and the chunks are concatenated in row
order, so the result is identical to the sequential loop of
:func:`dynopets.relative.build.edge_loop` (tested).
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import NDArray

from dynopets.io.procpool import shared_pool
from dynopets.relative.config import RelativeParams
from dynopets.relative.solve import EdgeResult
from dynopets.relative.tracks import Tracks


def chunk_bounds(n_rows: int, chunks: int, taper: float = 1.0) -> list[tuple[int, int]]:
    """Contiguous ``[lo, hi)`` row ranges covering ``n_rows`` rows once, at most ``chunks`` of them (empty ones dropped).

    With ``taper == 1`` they are of near-equal length; with ``taper > 1`` their lengths shrink linearly,
    the first being ``taper`` times as long as the last (guided scheduling: the pool takes them in
    order, so the last ones, short, fill the end and the workers finish close together).
    """
    weights = np.linspace(float(taper), 1.0, chunks) if chunks > 1 else np.ones(1)
    cuts = np.round(np.concatenate([[0.0], np.cumsum(weights)]) / weights.sum() * n_rows).astype(int)
    cuts[-1] = n_rows
    return [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _chunk(root: str, frames: str | None, tracks: Tracks, params: RelativeParams, base: list[int], extent: float | None,
           lo: int, hi: int) -> tuple[list[EdgeResult], list[tuple[int, int]], NDArray[np.int64]]:
    from dynopets.relative.build import edge_loop, session_obs_fn
    from dynopets.session.loader import Session

    s = Session(root, frames=frames)
    obs_fn = session_obs_fn(s, tracks, params, extent)
    return edge_loop(obs_fn, s.frame_ids, s.timestamps, params, base, lo, hi)


def parallel_edge_loop(
    root: str | os.PathLike,
    tracks: Tracks,
    params: RelativeParams,
    base: list[int],
    extent: float | None,
    workers: int,
    frames: str | os.PathLike | None = None,
) -> tuple[list[EdgeResult], list[tuple[int, int]], NDArray[np.int64]]:
    """:func:`~dynopets.relative.build.edge_loop` over all rows of the session at ``root``, in ``workers`` processes.

    ``frames``: the session's frame cache folder (:class:`~dynopets.session.loader.Session`), or None.

    Returns
    -------
    results, rows, n_points
        As :func:`~dynopets.relative.build.edge_loop` for ``lo = 0, hi = T``.
    """
    from dynopets.relative.build import edge_steps
    from dynopets.session.loader import Session

    n = Session(root).n_frames
    # more chunks than workers, taken in turn by the pool: the cost per row varies along a session (tracks,
    # rejections), and two halves took 5.8 and 8.7 s on the 498-frame benchmark; each extra chunk observes
    # the max-skip rows before it once more
    reach = edge_steps(params)[-1]
    bounds = chunk_bounds(n, max(workers, min(workers * params.chunks_per_worker, n // (2 * reach))), params.chunk_taper)
    # the process-wide pool (workers forked from a fork server, kept warm for the fusion's depth anchors)
    ex = shared_pool(workers)
    futs = [ex.submit(_chunk, str(root), None if frames is None else str(frames), tracks, params, base, extent, lo, hi) for lo, hi in bounds]
    parts = [f.result() for f in futs]
    results = [r for p in parts for r in p[0]]
    rows = [r for p in parts for r in p[1]]
    n_points = np.concatenate([p[2] for p in parts]) if parts else np.zeros(0, np.int64)
    return results, rows, n_points
