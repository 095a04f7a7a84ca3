"""Content-addressed stage outputs and the matching Prefect cache keys.

A stage task is a function ``fn(out, **inputs)`` that writes its artifacts
into the folder ``out``. :func:`stage_task` turns it into a Prefect task
``task(store=..., **inputs) -> Path`` that

1. computes a key from the task name, its version and the *contents* of its
   inputs (files and folders are hashed; parameter sections by their values;
   outputs of upstream stages by their own keys),
2. returns ``store/<name>/<key>`` at once if that folder is complete (so a
   re-run after changing one parameter recomputes only what depends on it),
3. otherwise builds it atomically (a crash leaves nothing half-written).

Prefect's own cache uses the same key, so finished tasks show as ``Cached``.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
import os
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import BaseModel

import tasks  # noqa: F401  (Prefect environment)
from dynopets.io.atomic import atomic_dir

COMPLETE = ".complete"
TIMING = ".timing.json"  # compute time of the run that built the folder (hidden: not part of digests)
_DIGESTS: dict[tuple[str, int, int], str] = {}
_BUILDING: dict[str, threading.Lock] = {}  # one lock per stage folder: a folder is built once per process
_BUILDING_GUARD = threading.Lock()


def _build_lock(dest: Path) -> threading.Lock:
    with _BUILDING_GUARD:
        return _BUILDING.setdefault(str(dest), threading.Lock())


def _digest_stat(path: str, st: os.stat_result) -> str:
    """sha256 of the file at ``path`` (absolute), memoised on (path, mtime, size)."""
    k = (path, st.st_mtime_ns, st.st_size)
    if k not in _DIGESTS:
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        _DIGESTS[k] = h.hexdigest()
    return _DIGESTS[k]


def digest_file(p: Path) -> str:
    """sha256 of a file's contents, memoised on (path, mtime, size)."""
    return _digest_stat(str(Path(p).resolve()), Path(p).stat())


def _walk_files(root: str, rel: tuple[str, ...], out: list) -> None:
    """Non-hidden files under ``root`` as ``Path.rglob`` finds them: ``(rel parts, abs path, stat)``.

    Like ``rglob``, symlinked directories are not entered; symlinked files count.
    """
    with os.scandir(root) as it:
        for e in it:
            if e.name.startswith("."):
                continue
            if e.is_dir():
                if not e.is_symlink():
                    _walk_files(e.path, (*rel, e.name), out)
            elif e.is_file():
                out.append(((*rel, e.name), e.path, e.stat()))


def digest_path(p: str | os.PathLike) -> str:
    """Content digest of a file or folder (names relative to it, and contents).

    A completed stage folder is identified by its own key (cheap, and
    equivalent because stage outputs are deterministic in their key).
    Hidden files are ignored except the completion marker. Files are visited
    in the order of their relative path's parts (``Path`` ordering) with one
    ``scandir`` walk; each file's hash is memoised on (path, mtime, size), so
    hashing a session again (every stage that reads it) costs one directory walk.
    """
    p = Path(p)
    if not p.exists():
        raise FileNotFoundError(f"{p}: input of a pipeline stage does not exist")
    if p.is_file():
        return digest_file(p)
    marker = p / COMPLETE
    if marker.exists():
        return "stage:" + marker.read_text().strip()
    files: list = []
    _walk_files(str(p.resolve()), (), files)
    files.sort(key=lambda f: f[0])
    h = hashlib.sha256()
    for parts, path, st in files:
        h.update("/".join(parts).encode())
        h.update(_digest_stat(path, st).encode())
    return h.hexdigest()


def digest_value(v: Any) -> Any:
    """JSON-able content fingerprint of a task input."""
    if isinstance(v, Path):
        return {"path_digest": digest_path(v)}
    if isinstance(v, BaseModel):
        return {"model": type(v).__name__, "values": v.model_dump(mode="json")}
    if isinstance(v, (list, tuple)):
        return [digest_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): digest_value(x) for k, x in sorted(v.items())}
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    raise TypeError(f"stage input of type {type(v).__name__} cannot be fingerprinted")


def stage_key(name: str, version: str, inputs: dict[str, Any]) -> str:
    """Cache key of a stage run from its inputs' contents."""
    blob = json.dumps({"stage": name, "version": version, "inputs": {k: digest_value(v) for k, v in sorted(inputs.items())}}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def store_tag(store: Path) -> str:
    """Short digest of a store's absolute path, part of Prefect's cache key (not of the content key)."""
    return hashlib.sha256(str(Path(store).resolve()).encode()).hexdigest()[:12]


def stage_task(name: str, version: str = "1", **task_kwargs: Any) -> Callable[[Callable[..., None]], Any]:
    """Decorate ``fn(out: Path, **inputs) -> None`` into a cached Prefect task.

    The task's signature is ``(store: Path, **inputs) -> Path``; ``store`` is
    the root of the content-addressed store and is not part of the key.
    """
    from prefect import task

    def deco(fn: Callable[..., None]) -> Any:
        sig = inspect.signature(fn)
        params = [p for p in sig.parameters.values() if p.name != "out"]
        store_param = inspect.Parameter("store", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=Path)
        new_sig = sig.replace(parameters=[store_param, *params], return_annotation=Path)

        def _inputs(bound: dict[str, Any]) -> dict[str, Any]:
            return {k: v for k, v in bound.items() if k != "store"}

        def body(*args: Any, **kwargs: Any) -> Path:
            bound = new_sig.bind(*args, **kwargs)
            bound.apply_defaults()
            values = dict(bound.arguments)
            store = Path(values["store"])
            inputs = _inputs(values)
            key = stage_key(name, version, inputs)
            dest = store / name / key
            if (dest / COMPLETE).exists():
                return dest
            # a second caller in this process (e.g. the flow's task while run_annotate pre-builds the
            # same stage during the server's boot) waits for the first one and reuses its folder
            with _build_lock(dest):
                if (dest / COMPLETE).exists():
                    return dest
                with atomic_dir(dest) as tmp:
                    t0, u0 = time.perf_counter(), time.time()
                    fn(tmp, **inputs)
                    (tmp / TIMING).write_text(json.dumps({"stage": name, "compute_s": time.perf_counter() - t0,
                                                          "started": u0, "ended": time.time()}) + "\n")
                    (tmp / COMPLETE).write_text(key)
            return dest

        functools.update_wrapper(body, fn, assigned=("__module__", "__name__", "__qualname__", "__doc__"), updated=())
        body.__signature__ = new_sig  # type: ignore[attr-defined]

        def cache_key_fn(context: Any, parameters: dict[str, Any]) -> str:
            store = Path(parameters["store"])
            key = stage_key(name, version, _inputs(parameters))
            if (store / name / key / COMPLETE).exists():
                # the cached result is a folder of this store: two stores that share Prefect's result storage
                # (a release run's shared API) must not get each other's folders
                return f"{name}-{key}-{store_tag(store)}"
            return f"{name}-{key}-pending-{uuid.uuid4().hex}"  # output missing: never reuse a stale record

        t = task(body, name=name, version=version, cache_key_fn=cache_key_fn, persist_result=True, **task_kwargs)
        t.stage_fn = fn  # the plain function, for tests
        return t

    return deco


def stage_built_since(folder: Path, since: float) -> bool:
    """True if the stage folder was built at or after ``since`` (Unix time), by this run or its pre-build."""
    p = Path(folder) / TIMING
    try:
        return float(json.loads(p.read_text())["ended"]) >= since
    except (OSError, ValueError, KeyError):
        return False


def stage_timing(folder: Path) -> float | None:
    """Compute time (s) recorded when a stage folder was built, or None."""
    p = Path(folder) / TIMING
    if not p.exists():
        return None
    return float(json.loads(p.read_text())["compute_s"])
