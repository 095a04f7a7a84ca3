"""Decoded depth and masks of a checked session, for the stages that read every frame again.

The check decodes every depth and mask PNG of a session. Four later stages
(smooth's depth check, relative edges, the fusion's depth anchors and the
diagnostics) read them all again, and 16-bit PNG decoding is most of their I/O:
about 4 ms per 480x360 depth frame, against 0.05 ms to read the same raw bytes
back. So the check can keep what it decoded, in its own (content-addressed)
stage folder:

``depth_raw.u16``
    All depth frames, raw ``uint16`` little-endian, C order, shape (N, Hd, Wd).
``masks.bits``
    All masks (``png > 127``), :func:`numpy.packbits` per frame, shape
    (N, ceil(H * W / 8)); absent when the session has no masks.
``frames.json``
    ``{"format": 1, "n_frames", "depth_shape", "mask_shape"}``.

A :class:`dynopets.session.loader.Session` opened with ``frames=<folder>``
returns exactly the arrays it would decode (same dtype, shape and values): one
positioned read per frame, no memory map, so memory stays flat in session
length. Disk: 0.38 MB per 480x360 depth frame plus 38 KB per 640x480 mask (about
190 MB per 500 frames), in the stage store only. ``check.frame_cache: false``
turns it off; every stage then decodes the PNGs as before.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

DEPTH_FILE = "depth_raw.u16"
MASK_FILE = "masks.bits"
META_FILE = "frames.json"
FORMAT = 1


class FrameCacheWriter:
    """Append decoded frames, in frame order, to the cache files of ``folder``.

    Parameters
    ----------
    folder : path
        An existing folder (the check stage's, itself written atomically).
    n_frames : int
    depth_shape : (int, int)
        ``(Hd, Wd)``.
    mask_shape : (int, int) or None
        ``(H, W)``, or None when the session has no masks.
    """

    def __init__(self, folder: str | os.PathLike, n_frames: int, depth_shape: tuple[int, int], mask_shape: tuple[int, int] | None):
        self.folder = Path(folder)
        self.n = int(n_frames)
        self.depth_shape = (int(depth_shape[0]), int(depth_shape[1]))
        self.mask_shape = None if mask_shape is None else (int(mask_shape[0]), int(mask_shape[1]))
        self.written = 0
        self._d = open(self.folder / DEPTH_FILE, "wb")
        self._m = open(self.folder / MASK_FILE, "wb") if self.mask_shape is not None else None

    def append(self, depth_raw: NDArray[np.uint16], mask: NDArray[np.bool_] | None) -> None:
        """Write the next frame (shapes as declared; the caller has checked them)."""
        if depth_raw.shape != self.depth_shape or depth_raw.dtype != np.uint16:
            raise ValueError(f"frame cache: depth frame {self.written} is {depth_raw.dtype} {depth_raw.shape}, expected uint16 {self.depth_shape}")
        self._d.write(np.ascontiguousarray(depth_raw, dtype="<u2").tobytes())
        if self._m is not None:
            if mask is None or mask.shape != self.mask_shape:
                raise ValueError(f"frame cache: mask of frame {self.written} has shape {None if mask is None else mask.shape}, "
                                 f"expected {self.mask_shape}")
            self._m.write(np.packbits(mask.ravel()).tobytes())
        self.written += 1

    def close(self, complete: bool) -> None:
        """Close the files; with ``complete`` (every frame written) publish ``frames.json``, else remove them."""
        self._d.close()
        if self._m is not None:
            self._m.close()
        if complete and self.written == self.n:
            meta = {"format": FORMAT, "n_frames": self.n, "depth_shape": list(self.depth_shape),
                    "mask_shape": None if self.mask_shape is None else list(self.mask_shape)}
            (self.folder / META_FILE).write_text(json.dumps(meta) + "\n")
        else:
            for name in (DEPTH_FILE, MASK_FILE):
                (self.folder / name).unlink(missing_ok=True)

    def __enter__(self) -> FrameCacheWriter:
        return self

    def __exit__(self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close(complete=et is None)


class FrameCache:
    """Read access to the cache files of ``folder`` (see the module docstring).

    Parameters
    ----------
    folder : path
    n_frames : int
        The session's frame count; a cache of another length is refused.

    Raises
    ------
    ValueError
        No complete cache in ``folder`` (use :func:`open_frame_cache` to get None instead),
        or one that does not fit the session.
    """

    def __init__(self, folder: str | os.PathLike, n_frames: int):
        self.folder = Path(folder)
        meta_path = self.folder / META_FILE
        meta = json.loads(meta_path.read_text())
        if meta.get("format") != FORMAT or int(meta["n_frames"]) != int(n_frames):
            raise ValueError(f"{meta_path}: frame cache of format {meta.get('format')} with {meta.get('n_frames')} frames; "
                             f"the session has {n_frames} (rebuild it: delete the check stage folder {self.folder})")
        self.n = int(n_frames)
        self.depth_shape = tuple(int(x) for x in meta["depth_shape"])
        self.mask_shape = None if meta["mask_shape"] is None else tuple(int(x) for x in meta["mask_shape"])
        self._depth_count = self.depth_shape[0] * self.depth_shape[1]
        self._mask_bytes = 0 if self.mask_shape is None else (self.mask_shape[0] * self.mask_shape[1] + 7) // 8
        sizes = {DEPTH_FILE: self.n * self._depth_count * 2, MASK_FILE: self.n * self._mask_bytes}
        for name, want in sizes.items():
            p = self.folder / name
            if want and (not p.exists() or p.stat().st_size != want):
                raise ValueError(f"{p}: frame cache file missing or of the wrong size (expected {want} bytes); "
                                 f"delete the check stage folder {self.folder} to rebuild it")

    @property
    def has_masks(self) -> bool:
        return self.mask_shape is not None

    def depth_raw(self, i: int) -> NDArray[np.uint16]:
        """Raw depth of row ``i``, shape (Hd, Wd), uint16."""
        a = np.fromfile(self.folder / DEPTH_FILE, dtype="<u2", count=self._depth_count, offset=int(i) * self._depth_count * 2)
        return a.astype(np.uint16, copy=False).reshape(self.depth_shape)

    def mask(self, i: int) -> NDArray[np.bool_]:
        """Mask of row ``i``, shape (H, W), bool."""
        assert self.mask_shape is not None
        b = np.fromfile(self.folder / MASK_FILE, dtype=np.uint8, count=self._mask_bytes, offset=int(i) * self._mask_bytes)
        h, w = self.mask_shape
        return np.unpackbits(b, count=h * w).reshape(h, w).view(np.bool_)


def open_frame_cache(folder: str | os.PathLike | None, n_frames: int) -> FrameCache | None:
    """The frame cache of ``folder``, or None when there is none (``check.frame_cache: false``, or no folder)."""
    if folder is None or not (Path(folder) / META_FILE).exists():
        return None
    return FrameCache(folder, n_frames)


__all__ = ["FrameCache", "FrameCacheWriter", "open_frame_cache", "DEPTH_FILE", "MASK_FILE", "META_FILE"]
