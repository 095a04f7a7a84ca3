"""Atomic file and folder writes: readers never see a partial artifact.

Files are written to a temporary sibling and ``os.replace``d into place.
Folders are built under a temporary sibling and renamed when complete; on
any exception the temporary is removed and the destination is untouched.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``dest``; move it onto ``dest`` on success.

    Parameters
    ----------
    dest : path
        Final file path.

    Yields
    ------
    tmp : Path
        Write the file here (same suffix as ``dest``, so writers that pick a
        format by extension work).
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    for stale in dest.parent.glob(f".{dest.stem}.*.tmp{dest.suffix}"):
        stale.unlink(missing_ok=True)  # left by a killed writer of the same destination
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.stem}.", suffix=f".tmp{dest.suffix}", dir=dest.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp creates 0600; artifacts get the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, dest)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_bytes(dest: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``dest`` atomically.

    Parameters
    ----------
    dest : path
    data : bytes

    Returns
    -------
    dest : Path
    """
    with atomic_path(dest) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    return Path(dest)


def atomic_write_text(dest: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``dest`` atomically.

    Parameters
    ----------
    dest : path
    text : str

    Returns
    -------
    dest : Path
    """
    return atomic_write_bytes(dest, text.encode("utf-8"))


def replace_refusal(dest: str | os.PathLike, owned: Callable[[Path], bool]) -> str | None:
    """Why a folder the user named must not be replaced as a whole: ``"file"`` (it is not a folder),
    ``"foreign"`` (not empty, and ``owned(dest)`` is false), or None (missing, empty, or owned)."""
    dest = Path(dest)
    if not dest.exists() and not dest.is_symlink():
        return None
    if not dest.is_dir():
        return "file"
    if not any(dest.iterdir()) or owned(dest):
        return None
    return "foreign"


def check_replaceable(dest: str | os.PathLike, replaces: tuple[str, ...]) -> None:
    """Raise ``FileExistsError`` unless ``dest`` is missing, empty, or holds one of ``replaces`` (see :func:`atomic_dir`).

    No check when ``replaces`` is empty.
    """
    if not replaces:
        return
    why = replace_refusal(dest, lambda d: any((d / name).exists() for name in replaces))
    if why == "file":
        raise FileExistsError(f"{dest}: exists and is not a folder; choose another output folder")
    if why == "foreign":
        raise FileExistsError(f"{dest}: the output folder is not empty and is no earlier output of this command (no "
                              f"{' or '.join(replaces)}); it would be replaced as a whole: choose an empty or new folder")


@contextlib.contextmanager
def atomic_dir(dest: str | os.PathLike, overwrite: bool = True, replaces: tuple[str, ...] = ()) -> Iterator[Path]:
    """Build a folder under a temporary name; rename it onto ``dest`` on success.

    Parameters
    ----------
    dest : path
        Final folder.
    overwrite : bool
        Replace an existing ``dest``. If False and it exists, raise
        ``FileExistsError`` before doing any work.
    replaces : tuple of str
        For a folder the user names: an existing, non-empty ``dest`` is replaced only if it holds
        one of these names (an earlier output of the same writer); anything else raises
        ``FileExistsError`` before any work, so ``--out ~/data`` is never deleted. Empty: no check.

    Yields
    ------
    tmp : Path
        Empty folder to fill.
    """
    dest = Path(dest)
    if dest.exists() and not overwrite:
        raise FileExistsError(f"{dest} exists; pass overwrite to replace it")
    check_replaceable(dest, replaces)
    dest.parent.mkdir(parents=True, exist_ok=True)
    for stale in dest.parent.glob(f".{dest.name}.*.partial"):
        shutil.rmtree(stale, ignore_errors=True)  # left by a killed writer of the same destination
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".partial", dir=dest.parent))
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        yield tmp
        if dest.exists():
            old = dest.with_name(f".{dest.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(dest, old)
            os.replace(tmp, dest)
            shutil.rmtree(old)
        else:
            os.replace(tmp, dest)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
