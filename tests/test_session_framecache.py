"""The check's decoded frame cache: the same arrays as PNG decoding, nothing left after a defect."""

from __future__ import annotations

import numpy as np
import pytest

from dynopets.session import Session
from dynopets.session.check import check_session
from dynopets.session.framecache import DEPTH_FILE, MASK_FILE, META_FILE, FrameCache, FrameCacheWriter, open_frame_cache


def test_cached_frames_equal_decoded_frames(tiny_session, tmp_path):
    root, data = tiny_session
    cache = tmp_path / "cache"
    cache.mkdir()
    rep = check_session(root, frame_cache=cache)
    assert rep.ok, rep.errors
    assert {p.name for p in cache.iterdir()} == {DEPTH_FILE, MASK_FILE, META_FILE}
    png, fast = Session(root), Session(root, frames=cache)
    assert fast._cache is not None and png._cache is None
    for i in range(png.n_frames):
        for name in ("depth_raw", "depth", "mask"):
            a, b = getattr(png, name)(i), getattr(fast, name)(i)
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), (name, i)
        # and both equal what the session writer was given (independent of the PNG decoder)
        assert np.array_equal(fast.mask(i), data["mask"][i])
        assert np.allclose(fast.depth(i), data["depth"][i], atol=1e-6)


def test_no_cache_after_a_defect(tiny_session, tmp_path):
    root, _ = tiny_session
    bad = sorted((root / "depth").glob("*.png"))[3]
    bad.write_bytes(b"not a png")
    cache = tmp_path / "cache"
    cache.mkdir()
    rep = check_session(root, frame_cache=cache)
    assert not rep.ok and any(str(bad) in e for e in rep.errors)
    assert list(cache.iterdir()) == [], "a failed check must leave no cache file"
    assert open_frame_cache(cache, 6) is None
    assert Session(root, frames=cache)._cache is None, "no cache: the session decodes its PNGs"


def test_odd_mask_size_and_refusals(tmp_path):
    rng = np.random.default_rng(3)
    depth = [rng.integers(0, 65535, (5, 7), dtype=np.uint16) for _ in range(4)]
    masks = [rng.random((3, 5)) > 0.5 for _ in range(4)]  # 15 bits: not a whole number of bytes
    with FrameCacheWriter(tmp_path, 4, (5, 7), (3, 5)) as w:
        for d, m in zip(depth, masks):
            w.append(d, m)
    c = FrameCache(tmp_path, 4)
    for i in (2, 0, 3, 1):  # any order
        assert np.array_equal(c.depth_raw(i), depth[i]) and c.depth_raw(i).dtype == np.uint16
        assert np.array_equal(c.mask(i), masks[i]) and c.mask(i).dtype == np.bool_
    with pytest.raises(ValueError, match="the session has 5"):
        FrameCache(tmp_path, 5)
    with open(tmp_path / DEPTH_FILE, "r+b") as fh:
        fh.truncate(10)
    with pytest.raises(ValueError, match="wrong size"):
        FrameCache(tmp_path, 4)


def test_incomplete_writer_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with FrameCacheWriter(tmp_path, 3, (2, 2), None) as w:
            w.append(np.zeros((2, 2), np.uint16), None)
            raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []
    w = FrameCacheWriter(tmp_path, 3, (2, 2), None)
    w.append(np.zeros((2, 2), np.uint16), None)
    w.close(complete=True)  # two frames short of n_frames: not published
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="expected uint16"):
        FrameCacheWriter(tmp_path, 1, (2, 2), None).append(np.zeros((2, 3), np.uint16), None)
