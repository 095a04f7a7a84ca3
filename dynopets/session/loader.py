"""Lazy session loader.

Only ``session.yaml``, ``frames.csv`` and the Mocap CSVs are read eagerly (they
are small); images are read one frame at a time, so memory does not grow with
session length. Ground truth is not reachable from here: see
:mod:`dynopets.session.ground_truth` (evaluation code only).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray
from pydantic import ValidationError

from dynopets.geometry.se3 import tum_row_to_pose
from dynopets.session.schema import SessionMeta

SESSION_YAML = "session.yaml"
FRAMES_CSV = "frames.csv"
FRAMES_HEADER = ["index", "t_device", "rgb", "depth"]
MOCAP_HEADER = ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]


class SessionError(ValueError):
    """A defect in a session; the message names the file, the frame and the fix."""


@dataclass(frozen=True)
class Frame:
    """One RGB-D frame.

    Attributes
    ----------
    index : int
    t : float
        Device timestamp (s).
    rgb : ndarray, shape (H, W, 3), uint8, RGB order
    depth : ndarray, shape (Hd, Wd), float32
        Metres in the depth camera frame; 0 = no measurement.
    mask : ndarray, shape (H, W), bool, or None
    """

    index: int
    t: float
    rgb: NDArray[np.uint8]
    depth: NDArray[np.float32]
    mask: NDArray[np.bool_] | None


@dataclass(frozen=True)
class MocapStream:
    """Poses of one Mocap body, Mocap clock.

    Attributes
    ----------
    name : str
    t : ndarray, shape (N,)
        Mocap timestamps (s).
    T : ndarray, shape (N, 4, 4)
        ``T_body2m`` in metres. Rows with NaN are kept as NaN.
    """

    name: str
    t: NDArray[np.float64]
    T: NDArray[np.float64]


def load_meta(root: str | os.PathLike) -> SessionMeta:
    """Parse and validate ``session.yaml``.

    Parameters
    ----------
    root : path
        Session folder.

    Returns
    -------
    meta : SessionMeta

    Raises
    ------
    SessionError
        Missing file, YAML syntax error, or schema violation (field path named).
    """
    path = Path(root) / SESSION_YAML
    if not path.exists():
        raise SessionError(f"{path}: not found. Is {root} a session folder? Create one with `dynopets simulate`.")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as e:
        raise SessionError(f"{path}: YAML syntax error: {e}") from None
    try:
        return SessionMeta.model_validate(raw)
    except ValidationError as e:
        msgs = []
        for err in e.errors():
            loc = ".".join(str(x) for x in err["loc"])
            msgs.append(f"  field '{loc}': {err['msg']} (got {err.get('input')!r})")
        raise SessionError(f"{path}: invalid session metadata; fix these fields:\n" + "\n".join(msgs)) from None


def read_mocap_csv(path: Path, name: str, unit_to_m: float = 1.0) -> MocapStream:
    """Read a Mocap CSV ``t,x,y,z,qx,qy,qz,qw``; empty cells become NaN.

    Parameters
    ----------
    path : Path
    name : str
        Body name.
    unit_to_m : float
        Scale of positions to metres.

    Returns
    -------
    stream : MocapStream
    """
    if not path.exists():
        raise SessionError(f"{path}: Mocap file not found (listed in session.yaml)")
    rows = []
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or [h.strip() for h in header] != MOCAP_HEADER:
            raise SessionError(f"{path}: line 1: header must be {','.join(MOCAP_HEADER)}, got {header}")
        for lineno, r in enumerate(reader, 2):
            if len(r) != 8:
                raise SessionError(f"{path}: line {lineno}: expected 8 columns, got {len(r)}")
            try:
                rows.append([float(x) if x.strip() not in ("", "nan", "NaN") else np.nan for x in r])
            except ValueError:
                raise SessionError(f"{path}: line {lineno}: non-numeric value in {r}") from None
    arr = np.asarray(rows, dtype=np.float64).reshape(-1, 8)
    T = np.full((len(arr), 4, 4), np.nan)
    ok = np.isfinite(arr[:, 1:]).all(axis=1) & (np.linalg.norm(np.nan_to_num(arr[:, 4:]), axis=1) > 1e-9)
    if ok.any():
        T[ok] = tum_row_to_pose(arr[ok, 1:])
        T[ok, :3, 3] *= unit_to_m
    return MocapStream(name=name, t=arr[:, 0], T=T)


def as_session(session: str | os.PathLike | Session) -> Session:
    """``session`` itself if it is a :class:`Session` (e.g. one with a frame cache), else ``Session(session)``."""
    return session if isinstance(session, Session) else Session(session)


def _imread(p: Path, flags: int) -> NDArray | None:
    """``cv2.imread``, or None for a path that is not a file without asking OpenCV (which would print a
    ``findDecoder`` warning on stderr before the caller's own error names the file and the fix)."""
    return cv2.imread(str(p), flags) if p.is_file() else None


class Session:
    """A capture session folder, read lazily.

    Parameters
    ----------
    root : path
        Session folder containing ``session.yaml``.
    frames : path, optional
        A folder holding the session's decoded frame cache (the check stage's,
        :mod:`dynopets.session.framecache`): depth and masks are then read from it
        (the same arrays, without PNG decoding). None, or a folder without a cache:
        the PNGs are decoded.
    """

    def __init__(self, root: str | os.PathLike, frames: str | os.PathLike | None = None):
        from dynopets.session.framecache import open_frame_cache

        self.root = Path(root)
        self.meta: SessionMeta = load_meta(self.root)
        self._index, self._t, self._rgb_files, self._depth_files = self._read_frames_csv()
        self.frames_dir = None if frames is None else Path(frames)
        self._cache = open_frame_cache(frames, self.n_frames)

    # ----------------------------------------------------------------- frames
    def _read_frames_csv(self) -> tuple[NDArray[np.int64], NDArray[np.float64], list[str], list[str]]:
        path = self.root / FRAMES_CSV
        if not path.exists():
            raise SessionError(f"{path}: not found; every session needs a frame table ({','.join(FRAMES_HEADER)})")
        idx, ts, rgb, dep = [], [], [], []
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None or [h.strip() for h in header] != FRAMES_HEADER:
                raise SessionError(f"{path}: line 1: header must be {','.join(FRAMES_HEADER)}, got {header}")
            for lineno, r in enumerate(reader, 2):
                if len(r) != 4:
                    raise SessionError(f"{path}: line {lineno}: expected 4 columns, got {len(r)}")
                try:
                    idx.append(int(r[0]))
                    ts.append(float(r[1]))
                except ValueError:
                    raise SessionError(f"{path}: line {lineno}: bad index or timestamp {r[:2]}") from None
                rgb.append(r[2].strip())
                dep.append(r[3].strip())
        return np.asarray(idx, dtype=np.int64), np.asarray(ts, dtype=np.float64), rgb, dep

    @property
    def name(self) -> str:
        return self.meta.name

    @property
    def n_frames(self) -> int:
        return len(self._t)

    @property
    def frame_ids(self) -> NDArray[np.int64]:
        """Frame indices as written in ``frames.csv``, shape (N,)."""
        return self._index

    @property
    def timestamps(self) -> NDArray[np.float64]:
        """Device timestamps (s), shape (N,)."""
        return self._t

    @property
    def K_rgb(self) -> NDArray[np.float64]:
        return self.meta.sensor.rgb.K

    @property
    def K_depth(self) -> NDArray[np.float64]:
        return self.meta.sensor.depth.K

    @property
    def T_d2c(self) -> NDArray[np.float64]:
        return self.meta.sensor.T_d2c_array

    def rgb_path(self, i: int) -> Path:
        return self.root / self._rgb_files[i]

    def depth_path(self, i: int) -> Path:
        return self.root / self._depth_files[i]

    def mask_path(self, i: int) -> Path | None:
        if self.meta.masks is None:
            return None
        return self.root / self.meta.masks / f"{int(self._index[i]):06d}.png"

    def rgb(self, i: int) -> NDArray[np.uint8]:
        """RGB image of frame ``i`` (row ``i`` of ``frames.csv``), shape (H, W, 3), RGB order."""
        p = self.rgb_path(i)
        img = _imread(p, cv2.IMREAD_COLOR)
        if img is None:
            raise self._rgb_error(i, "missing or unreadable")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def rgb_size(self, i: int) -> tuple[int, int]:
        """``(height, width)`` of frame ``i``'s RGB file from its header, without decoding it.

        Raises
        ------
        SessionError
            Missing file, not PNG/JPEG, or truncated (no end marker): :func:`dynopets.session.imageheader.image_size`.
        """
        from dynopets.session.imageheader import ImageHeaderError, image_size

        try:
            return image_size(self.rgb_path(i))
        except OSError:
            raise self._rgb_error(i, "missing or unreadable") from None
        except ImageHeaderError as e:
            raise self._rgb_error(i, f"unreadable: {e}") from None

    def _rgb_error(self, i: int, what: str) -> SessionError:
        return SessionError(f"{self.rgb_path(i)}: frame {int(self._index[i])}: RGB image {what}; re-export the frame or drop it from {FRAMES_CSV}")

    def depth_raw(self, i: int) -> NDArray[np.uint16]:
        """Raw uint16 depth of frame ``i`` in the depth camera, shape (Hd, Wd)."""
        if self._cache is not None:
            return self._cache.depth_raw(i)
        p = self.depth_path(i)
        img = _imread(p, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise SessionError(f"{p}: frame {int(self._index[i])}: depth image missing or unreadable; re-export the frame or drop it from {FRAMES_CSV}")
        if img.dtype != np.uint16 or img.ndim != 2:
            raise SessionError(f"{p}: frame {int(self._index[i])}: depth must be a single-channel uint16 PNG, got {img.dtype} with shape {img.shape}")
        return img

    def depth(self, i: int) -> NDArray[np.float32]:
        """Depth of frame ``i`` in metres (depth camera frame), 0 = none, shape (Hd, Wd)."""
        return self.depth_raw(i).astype(np.float32) * np.float32(self.meta.sensor.depth_scale_m)

    def mask(self, i: int) -> NDArray[np.bool_] | None:
        """Imported object mask of frame ``i`` (RGB camera), shape (H, W), or None if the session has none."""
        p = self.mask_path(i)
        if p is None:
            return None
        if self._cache is not None and self._cache.has_masks:
            return self._cache.mask(i)
        img = _imread(p, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise SessionError(f"{p}: frame {int(self._index[i])}: mask missing or unreadable; re-import masks with `dynopets import-masks`")
        return img > 127

    def frame(self, i: int) -> Frame:
        """Load frame ``i`` (all images)."""
        return Frame(int(self._index[i]), float(self._t[i]), self.rgb(i), self.depth(i), self.mask(i))

    def iter_frames(self, start: int = 0, stop: int | None = None) -> Iterator[Frame]:
        """Yield frames one at a time; nothing is cached.

        Parameters
        ----------
        start, stop : int
            Row range of ``frames.csv``.
        """
        stop = self.n_frames if stop is None else min(stop, self.n_frames)
        for i in range(start, stop):
            yield self.frame(i)

    # ------------------------------------------------------------------ mocap
    def _mocap(self, which: str) -> MocapStream | None:
        m = self.meta.mocap
        if m is None:
            return None
        body = getattr(m, which)
        if body is None:
            return None
        return read_mocap_csv(self.root / body.file, body.name, m.units.to_m)

    @cached_property
    def mocap_camera(self) -> MocapStream | None:
        """Camera rigid body ``T_cb2m`` on the Mocap clock, or None."""
        return self._mocap("camera_body")

    @cached_property
    def mocap_object(self) -> MocapStream | None:
        """Object rigid body ``T_ob2m`` on the Mocap clock, or None."""
        return self._mocap("object_body")

    # -------------------------------------------------------------------- cad
    @property
    def scan_path(self) -> Path | None:
        """Raw scan file (frame ``s``), or None."""
        if self.meta.object is None:
            return None
        return self.root / self.meta.object.scan

    @property
    def scan_unit_to_m(self) -> float:
        """Scale from scan units to metres (1.0 if no object)."""
        return 1.0 if self.meta.object is None else self.meta.object.scan_units.to_m
