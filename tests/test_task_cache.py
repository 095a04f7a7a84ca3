"""Stage-task caching: keys from contents and parameter values, not paths."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from dynopets.config.base import Section


class _P(Section):
    gain: float = 1.0


@pytest.fixture(scope="module")
def stages(tmp_path_factory):
    root = tmp_path_factory.mktemp("cache")
    from tasks.cache import stage_task

    calls = root / "calls.jsonl"

    @stage_task("t_first")
    def first(out: Path, src: Path, params: _P) -> None:
        with open(calls, "a") as fh:
            fh.write(json.dumps({"stage": "first"}) + "\n")
        (out / "v.txt").write_text(str(float(src.read_text()) * params.gain))

    @stage_task("t_second")
    def second(out: Path, upstream: Path, params: _P) -> None:
        with open(calls, "a") as fh:
            fh.write(json.dumps({"stage": "second"}) + "\n")
        (out / "v.txt").write_text(str(float((upstream / "v.txt").read_text()) + params.gain))

    return root, first, second, calls


def _count(calls: Path) -> dict:
    out = {"first": 0, "second": 0}
    if calls.exists():
        for line in calls.read_text().splitlines():
            out[json.loads(line)["stage"]] += 1
    return out


def test_content_keys_and_downstream_only(stages, tmp_path):
    root, first, second, calls = stages
    from prefect import flow

    @flow
    def pipe(src: Path, p1: _P, p2: _P) -> float:
        a = first(store=root / "store", src=src, params=p1)
        b = second(store=root / "store", upstream=a, params=p2)
        return float((b / "v.txt").read_text())

    src = tmp_path / "in.txt"
    src.write_text("2")
    assert pipe(src, _P(gain=3.0), _P(gain=1.0)) == 7.0
    assert _count(calls) == {"first": 1, "second": 1}
    # same content under another path: everything cached
    other = tmp_path / "elsewhere" / "copy.txt"
    other.parent.mkdir()
    shutil.copy(src, other)
    assert pipe(other, _P(gain=3.0), _P(gain=1.0)) == 7.0
    assert _count(calls) == {"first": 1, "second": 1}
    # change only the downstream parameter: only the second stage runs
    assert pipe(src, _P(gain=3.0), _P(gain=2.0)) == 8.0
    assert _count(calls) == {"first": 1, "second": 2}
    # change the input contents: both run
    src.write_text("5")
    assert pipe(src, _P(gain=3.0), _P(gain=2.0)) == 17.0
    assert _count(calls) == {"first": 2, "second": 3}
    # a deleted output is rebuilt, never served stale
    shutil.rmtree(root / "store" / "t_second")
    assert pipe(src, _P(gain=3.0), _P(gain=2.0)) == 17.0
    assert _count(calls) == {"first": 2, "second": 4}


def test_prefect_cache_key_names_the_store(stages, tmp_path):
    """Prefect's cached result of a stage is a folder of one store, so its cache key names the store: two
    stores holding the same stage (same content key) never share a record. They did, and a release
    benchmark run whose Prefect result storage outlived an earlier run's store got that store's (deleted)
    folders: "input of a pipeline stage does not exist"."""
    _, first, _, _ = stages
    src = tmp_path / "in.txt"
    src.write_text("3")
    a, b = tmp_path / "store_a", tmp_path / "store_b"
    pa, pb = ({"store": st, "src": src, "params": _P(gain=4.0)} for st in (a, b))
    fa, fb = first.fn(**pa), first.fn(**pb)  # the task's body without a task run (as the CLI's pre-build)
    assert fa.name == fb.name and fa.parent.parent == a and fb.parent.parent == b
    ka, kb = first.cache_key_fn(None, pa), first.cache_key_fn(None, pb)
    assert ka != kb and "pending" not in ka + kb
    assert first.cache_key_fn(None, dict(pa)) == ka  # stable for one store: re-runs are cached


def test_concurrent_callers_build_a_stage_once(stages, tmp_path):
    """Two threads asking for the same stage folder (the flow's task while the CLI pre-builds it): one build."""
    import threading
    import time

    root, *_ = stages
    from tasks.cache import stage_task

    calls = []

    @stage_task("t_slow")
    def slow(out: Path, x: int) -> None:
        calls.append(x)
        time.sleep(0.3)
        (out / "v.txt").write_text(str(x))

    got = []
    threads = [threading.Thread(target=lambda: got.append(slow.fn(store=root / "store", x=7))) for _ in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert calls == [7]
    assert len(set(got)) == 1 and (got[0] / "v.txt").read_text() == "7"
    assert slow.fn(store=root / "store", x=8) != got[0] and calls == [7, 8]  # another key: its own build


def test_failed_stage_leaves_nothing(stages, tmp_path):
    root, *_ = stages
    from tasks.cache import stage_task

    @stage_task("t_fail")
    def boom(out: Path, x: int) -> None:
        (out / "partial.txt").write_text("half")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        boom.stage_fn  # plain function exists
        boom.fn(store=root / "store", x=1)
    assert not (root / "store" / "t_fail").exists() or not any((root / "store" / "t_fail").iterdir())


def _reference_digest(p: Path) -> str:
    """The folder digest written the obvious way (Path.rglob, sorted Paths), to check the fast walk against."""
    import hashlib

    h = hashlib.sha256()
    for f in sorted(x for x in p.rglob("*") if x.is_file() and not any(part.startswith(".") for part in x.relative_to(p).parts)):
        h.update(str(f.relative_to(p)).encode())
        h.update(hashlib.sha256(f.read_bytes()).hexdigest().encode())
    return h.hexdigest()


def test_folder_digest_matches_reference_walk_and_sees_every_change(tmp_path):
    from tasks.cache import digest_path

    root = tmp_path / "sess"
    files = {"a/b": "1", "a-c": "2", "a/b2/c.txt": "3", "z.bin": "4", "A": "5", ".hidden/x": "6", "d/.h": "7", "d/e": "8"}
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    (root / "linkdir").symlink_to(root / "a", target_is_directory=True)  # rglob does not enter it
    (root / "linkfile").symlink_to(root / "z.bin")  # but counts a symlinked file
    d0 = digest_path(root)
    assert d0 == _reference_digest(root)
    # hidden files do not count; any visible content, name or new file does
    (root / ".hidden" / "x").write_text("changed")
    assert digest_path(root) == d0
    (root / "a" / "b2" / "c.txt").write_text("33")
    d1 = digest_path(root)
    assert d1 != d0 and d1 == _reference_digest(root)
    (root / "a-c").rename(root / "a-d")
    d2 = digest_path(root)
    assert d2 != d1 and d2 == _reference_digest(root)
    (root / "new").write_text("")
    assert digest_path(root) not in (d0, d1, d2)
    assert digest_path(root) == _reference_digest(root)
