"""Absolute-pose input of the fusion: per-frame ``T_o2c`` plus the smoother's flags.

Accepted files (documented in docs/fusion.md, 'Inputs'):

* ``.npz`` with ``T_o2c`` (N, 4, 4) and optionally ``frame_index`` (N,) int,
  ``t`` or ``t_device`` (N,) seconds, ``flags`` (N,) strings;
* a TUM text file ``t tx ty tz qx qy qz qw`` of ``T_o2c``.

Flags may also come from a separate file (``--flags``), which then wins:

* CSV with a header containing ``index`` and ``flag`` (optional ``t``);
* JSON: a list of ``{"index": int, "flag": str}`` records, or ``{"index": [...], "flag": [...]}``,
  or a mapping ``{"<index>": "<flag>"}``.

Frames are identified by their ``frames.csv`` index: taken from the npz's
``frame_index``, else from the flags file (matched by timestamp when it has a
``t`` column, else row by row), else from ``frames`` (a session's frame table,
matched by timestamp), else the row number.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dynopets.fusion.errors import FusionError
from dynopets.geometry.se3 import GeometryError, check_poses
from dynopets.io.tum import TumError, read_tum

FLAGS = ("accepted", "rejected_outlier", "symmetry_remapped", "no_measurement")
_T_TOL = 1e-4  # s, timestamp matching tolerance


def normalise_flag(flag: str, where: str) -> str:
    """Canonical flag name (``rejected-outlier`` -> ``rejected_outlier``).

    Raises
    ------
    FusionError
        Unknown flag; names ``where``.
    """
    f = str(flag).strip().lower().replace("-", "_").replace(" ", "_")
    if f not in FLAGS:
        raise FusionError(f"{where}: unknown flag {flag!r}; expected one of {', '.join(FLAGS)}")
    return f


@dataclass
class AbsolutePoses:
    """Refined absolute poses of a session.

    Attributes
    ----------
    frame_index : ndarray of int, shape (N,)
        Strictly increasing frame indices.
    t : ndarray, shape (N,)
        Timestamps (s).
    T_o2c : ndarray, shape (N, 4, 4)
    flags : list of str, length N
        One of :data:`FLAGS` per frame.
    source : str
        File(s) read, for the report.
    cov : ndarray, shape (N, 6, 6), optional
        The smoother's per-frame covariance, ``[omega, v]`` of the object-frame right perturbation
        (``refined.npz`` ``cov_pose_gtsam``), rad^2 and m^2.
    cov_cross : ndarray, shape (N - 1, 6, 6), optional
        Cross-covariance of consecutive rows in the same tangents (``cov_cross_gtsam``); with
        ``cov`` it gives the smoother's motion edges (:func:`dynopets.absolute.smoother.motion_covariance`).
    """

    frame_index: NDArray[np.int64]
    t: NDArray[np.float64]
    T_o2c: NDArray[np.float64]
    flags: list[str]
    source: str = ""
    cov: NDArray[np.float64] | None = None
    cov_cross: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        n = len(self.frame_index)
        if np.shape(self.T_o2c) != (n, 4, 4) or len(self.t) != n or len(self.flags) != n:
            raise FusionError(f"{self.source}: frame_index, t, T_o2c and flags must have the same length {n}")
        if n and np.any(np.diff(self.frame_index) <= 0):
            k = int(np.argmax(np.diff(self.frame_index) <= 0)) + 1
            raise FusionError(f"{self.source}: frame indices must be strictly increasing (row {k}: {self.frame_index[k]})")
        try:
            check_poses(self.T_o2c, self.source or "absolute poses")
        except GeometryError as e:
            raise FusionError(str(e)) from None
        self.flags = [normalise_flag(f, f"{self.source}: frame {int(i)}") for f, i in zip(self.flags, self.frame_index)]
        if self.cov is not None:
            c = np.asarray(self.cov, dtype=np.float64)
            if c.shape != (n, 6, 6) or not np.isfinite(c).all():
                raise FusionError(f"{self.source}: cov_pose_gtsam must be finite with shape ({n}, 6, 6), got {c.shape}")
            self.cov = c
        if self.cov_cross is not None:
            c = np.asarray(self.cov_cross, dtype=np.float64)
            if self.cov is None or c.shape != (max(n - 1, 0), 6, 6) or not np.isfinite(c).all():
                raise FusionError(f"{self.source}: cov_cross_gtsam must be finite with shape ({n - 1}, 6, 6) "
                                  f"next to cov_pose_gtsam, got {c.shape}")
            self.cov_cross = c


def _read_flags(path: Path) -> tuple[NDArray[np.int64], NDArray[np.float64] | None, list[str]]:
    if not path.exists():
        raise FusionError(f"{path}: flags file not found")
    if path.suffix.lower() == ".json":
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as e:
            raise FusionError(f"{path}: JSON syntax error: {e}") from None
        if isinstance(doc, dict) and "index" in doc and "flag" in doc:
            recs = [{"index": i, "flag": f, **({"t": doc["t"][k]} if "t" in doc else {})} for k, (i, f) in enumerate(zip(doc["index"], doc["flag"]))]
        elif isinstance(doc, dict):
            recs = [{"index": int(k), "flag": v} for k, v in doc.items()]
        elif isinstance(doc, list):
            recs = doc
        else:
            raise FusionError(f"{path}: expected a list of {{index, flag}} records or a mapping index -> flag")
        try:
            idx = np.array([int(r["index"]) for r in recs], dtype=np.int64)
            flags = [normalise_flag(r["flag"], f"{path}: record {k}") for k, r in enumerate(recs)]
            t = np.array([float(r["t"]) for r in recs]) if recs and all("t" in r for r in recs) else None
        except (KeyError, TypeError, ValueError) as e:
            raise FusionError(f"{path}: every record needs 'index' (int) and 'flag' ({e})") from None
        return idx, t, flags
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise FusionError(f"{path}: empty flags file")
    head = [h.strip() for h in rows[0]]
    if "index" not in head or "flag" not in head:
        raise FusionError(f"{path}: line 1: header must contain 'index' and 'flag' columns, got {head}")
    ci, cf = head.index("index"), head.index("flag")
    ct = head.index("t") if "t" in head else None
    idx, ts, flags = [], [], []
    for ln, r in enumerate(rows[1:], 2):
        if not r:
            continue
        try:
            idx.append(int(r[ci]))
            if ct is not None:
                ts.append(float(r[ct]))
        except (ValueError, IndexError):
            raise FusionError(f"{path}: line {ln}: bad index or t in {r}") from None
        flags.append(normalise_flag(r[cf], f"{path}: line {ln}"))
    return np.array(idx, dtype=np.int64), (np.array(ts) if ct is not None else None), flags


def _match_times(t_src: NDArray[np.float64], t_ref: NDArray[np.float64], what: str) -> NDArray[np.int64]:
    """Row of ``t_ref`` nearest to each ``t_src``; error beyond the tolerance."""
    order = np.argsort(t_ref, kind="stable")
    tr = t_ref[order]
    k = np.clip(np.searchsorted(tr, t_src), 1, len(tr) - 1) if len(tr) > 1 else np.zeros(len(t_src), np.int64)
    left = np.maximum(k - 1, 0)
    pick = np.where(np.abs(tr[left] - t_src) <= np.abs(tr[k] - t_src), left, k)
    bad = np.abs(tr[pick] - t_src) > _T_TOL
    if bad.any():
        r = int(np.argmax(bad))
        raise FusionError(f"{what}: row {r + 1}: timestamp {t_src[r]:.6f} s matches no frame (tolerance {_T_TOL} s)")
    return order[pick]


def read_absolute(
    path: str | os.PathLike, flags_path: str | os.PathLike | None = None,
    frames: tuple[NDArray[np.int64], NDArray[np.float64]] | None = None,
) -> AbsolutePoses:
    """Read refined absolute poses and their flags.

    Parameters
    ----------
    path : path
        ``.npz`` or TUM text (see module docstring).
    flags_path : path, optional
        CSV or JSON flags; frames missing from it are an error.
    frames : (index, t_device), optional
        A session's frame table, to map TUM timestamps to frame indices.

    Returns
    -------
    abs_poses : AbsolutePoses

    Raises
    ------
    FusionError
        Unreadable file, bad poses, unknown flags, unmatched frames.
    """
    p = Path(path)
    if not p.exists():
        raise FusionError(f"{p}: absolute pose file not found")
    idx = None
    flags: list[str] | None = None
    cov = cross = None
    if p.suffix.lower() == ".npz":
        z = np.load(p)
        if "T_o2c" not in z.files:
            raise FusionError(f"{p}: npz needs an array 'T_o2c' (N, 4, 4); it has {sorted(z.files)}")
        T = np.asarray(z["T_o2c"], dtype=np.float64)
        idx = np.asarray(z["frame_index"], dtype=np.int64) if "frame_index" in z.files else None
        tk = "t" if "t" in z.files else ("t_device" if "t_device" in z.files else None)
        t = np.asarray(z[tk], dtype=np.float64) if tk else None
        if "flags" in z.files:
            flags = [str(f) for f in z["flags"]]
        if "cov_pose_gtsam" in z.files:
            cov = np.asarray(z["cov_pose_gtsam"], dtype=np.float64)
        if "cov_cross_gtsam" in z.files:
            cross = np.asarray(z["cov_cross_gtsam"], dtype=np.float64)
    else:
        try:
            t, T = read_tum(p)
        except TumError as e:
            raise FusionError(str(e)) from None
    n = len(T)
    source = str(p)
    if flags_path is not None:
        fp = Path(flags_path)
        fi, ft, ff = _read_flags(fp)
        source += f" + {fp}"
        if len(fi) != n:
            raise FusionError(f"{fp}: {len(fi)} flag rows for {n} poses in {p}; give one flag per pose")
        if idx is None and ft is not None and t is not None:
            order = _match_times(t, ft, str(fp))
            idx, flags = fi[order], [ff[k] for k in order]
        elif idx is None:
            idx, flags = fi, ff
        else:
            pos = {int(f): k for k, f in enumerate(fi)}
            missing = [int(f) for f in idx if int(f) not in pos]
            if missing:
                raise FusionError(f"{fp}: no flag for frames {missing[:10]} of {p}")
            flags = [ff[pos[int(f)]] for f in idx]
    if idx is None and frames is not None and t is not None:
        idx = frames[0][_match_times(t, frames[1], str(p))]
    if idx is None:
        idx = np.arange(n, dtype=np.int64)
    if t is None:
        t = idx.astype(np.float64) if frames is None else np.interp(idx, frames[0], frames[1])
    if flags is None:
        flags = ["accepted"] * n
    if cov is not None and flags_path is not None and "frame_index" not in np.load(p).files:
        cov = cross = None  # rows may have been re-ordered by the flags file
    if cov is None:
        cross = None
    return AbsolutePoses(np.asarray(idx, np.int64), np.asarray(t, np.float64), T, flags, source, cov, cross)


def box_from_model(path: str | os.PathLike, scale: float = 1.0) -> NDArray[np.float64]:
    """Tight axis-aligned box of a canonical mesh (object frame), as 8 corners.

    Parameters
    ----------
    path : path
        OBJ/PLY/... readable by Open3D, in the object frame ``o``.
    scale : float
        Multiplies the coordinates (to metres).

    Returns
    -------
    corners : ndarray, shape (8, 3)

    Raises
    ------
    FusionError
        Unreadable file or no vertices.
    """
    import open3d as o3d

    from dynopets.fusion.residuals import box_corners

    p = Path(path)
    if not p.exists():
        raise FusionError(f"{p}: object model not found")
    mesh = o3d.io.read_triangle_mesh(str(p))
    v = np.asarray(mesh.vertices)
    if len(v) == 0:
        v = np.asarray(o3d.io.read_point_cloud(str(p)).points)
    if len(v) == 0 or not np.isfinite(v).all():
        raise FusionError(f"{p}: no (finite) vertices; give a mesh of the canonical model in metres")
    v = v * scale
    lo, hi = v.min(axis=0), v.max(axis=0)
    return box_corners((hi - lo) / 2, (hi + lo) / 2)
