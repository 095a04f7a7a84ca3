"""Process-parallel edges equal the sequential loop exactly (seeds per edge, row-ordered merge)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dynopets.config import load_params
from dynopets.relative.build import build_edges, session_seed
from dynopets.relative.parallel import chunk_bounds
from dynopets.relative.tracks import import_tracks
from dynopets.session import Session


def test_chunk_bounds_cover_rows_once():
    for n, w in ((10, 3), (7, 7), (5, 8), (1000, 2)):
        b = chunk_bounds(n, w)
        assert b[0][0] == 0 and b[-1][1] == n
        assert all(x[1] == y[0] for x, y in zip(b[:-1], b[1:]))
        assert all(hi > lo for lo, hi in b)
    # equal lengths (to one row), or shrinking linearly from taper times the last one's length
    assert {hi - lo for lo, hi in chunk_bounds(1000, 8)} == {125}
    t = [hi - lo for lo, hi in chunk_bounds(1000, 8, taper=3.0)]
    assert sum(t) == 1000 and all(a > b for a, b in zip(t[:-1], t[1:]))
    assert abs(t[0] / t[-1] - 3.0) < 0.1


@pytest.mark.slow
def test_parallel_edges_identical_to_sequential(tmp_path: Path):
    from dynopets.sim.simulate import simulate_session

    P = load_params()
    sp = P.sim.model_copy(update={"width": 320, "height": 240})
    root = simulate_session(tmp_path / "s", sp, frames=40, seed=5, object_name="box")
    s = Session(root)
    size = (s.meta.sensor.rgb.width, s.meta.sensor.rgb.height)
    tr = import_tracks(s.root / s.meta.estimates.cotracker, "cotracker", size, size)
    seed = session_seed(P.seed, s.name)
    seq = build_edges(s, tr, P.relative.model_copy(update={"workers": 1}), seed=seed)
    par = build_edges(s, tr, P.relative.model_copy(update={"workers": 3, "min_rows_per_worker": 5}), seed=seed)
    # the default depth (registered only around each row's tracks) against the full warp of every frame
    from dynopets.calib.depth_registration import register_depth

    H, W = s.meta.sensor.rgb.height, s.meta.sensor.rgb.width
    whole = build_edges(s, tr, P.relative.model_copy(update={"workers": 1}), seed=seed,
                        depth_fn=lambda r: register_depth(s.depth(r), s.K_depth, s.T_d2c, s.K_rgb, (H, W)))
    a = seq.edges
    assert len(a.i) > 0 and a.reason.count("") > 0
    for other in (par, whole):
        b = other.edges
        assert np.array_equal(a.i, b.i) and np.array_equal(a.j, b.j)
        assert np.array_equal(a.Z, b.Z) and np.array_equal(a.info, b.info)
        assert a.reason == b.reason
        assert np.array_equal(seq.n_points, other.n_points)
    # more chunks than workers (4 chunks of 10 rows for 2 processes with skips up to 5)
    from dynopets.relative import parallel

    short = P.relative.model_copy(update={"skips": [2, 5]})
    assert len(parallel.chunk_bounds(40, max(2, min(2 * 3, 40 // (2 * 5))))) == 4
    one = build_edges(s, tr, short.model_copy(update={"workers": 1}), seed=seed)
    many = build_edges(s, tr, short.model_copy(update={"workers": 2, "min_rows_per_worker": 5, "chunks_per_worker": 3, "chunk_taper": 3.0}),
                       seed=seed)
    a, b = one.edges, many.edges
    assert len(a.i) > 0 and np.array_equal(a.i, b.i) and np.array_equal(a.j, b.j)
    assert np.array_equal(a.Z, b.Z) and np.array_equal(a.info, b.info) and a.reason == b.reason
