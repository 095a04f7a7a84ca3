"""Small rerun helpers shared by every stage's diagnostics.

All rerun code of the project lives under :mod:`dynopets.viz`. Recordings are
written to ``.rrd`` files; a stage adds entities under its own path prefix.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike

from dynopets.geometry.quat import matrix_to_quat_xyzw


def open_recording(name: str, out: str | os.PathLike, spawn: bool = False) -> rr.RecordingStream:
    """Create a recording that streams to ``out`` (and a viewer if ``spawn``).

    Parameters
    ----------
    name : str
        Recording name; the recording id is derived from it, so re-logging the
        same session gives the same id.
    out : path
        ``.rrd`` file to write.
    spawn : bool
        Also open the native viewer.
    """
    rec = rr.RecordingStream("dynopets", recording_id=str(uuid.uuid5(uuid.NAMESPACE_URL, name)))
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    rec.save(str(out))
    if spawn:
        rec.spawn(connect=False)  # viewer process; the file sink keeps recording
    return rec


def set_frame(rec: rr.RecordingStream, frame: int, t: float | None = None) -> None:
    """Set the ``frame`` timeline (and ``device_time`` if ``t`` is given)."""
    rec.set_time("frame", sequence=int(frame))
    if t is not None:
        rec.set_time("device_time", duration=float(t))


def transform(T: ArrayLike) -> rr.Transform3D:
    """Rerun transform of a child frame pose ``T_child2parent``, shape (4, 4)."""
    T = np.asarray(T, dtype=np.float64)
    return rr.Transform3D(translation=T[:3, 3], quaternion=rr.Quaternion(xyzw=matrix_to_quat_xyzw(T[:3, :3])))


def trajectory(T: ArrayLike, color: tuple[int, int, int], radius: float = 0.002) -> rr.LineStrips3D:
    """A polyline through the positions of poses, shape (N, 4, 4); NaN poses break the line."""
    T = np.asarray(T, dtype=np.float64)
    p = T[:, :3, 3]
    ok = np.isfinite(p).all(axis=1)
    strips, cur = [], []
    for pi, oki in zip(p, ok):
        if oki:
            cur.append(pi)
        elif cur:
            strips.append(np.array(cur))
            cur = []
    if cur:
        strips.append(np.array(cur))
    return rr.LineStrips3D(strips, colors=[color], radii=radius)


def box_lines(size: ArrayLike) -> np.ndarray:
    """The 12 edges of a centred box of ``size`` (3,), as segments, shape (12, 2, 3)."""
    s = np.asarray(size, dtype=np.float64) / 2
    c = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    return np.array([[c[a], c[b]] for a, b in edges])


_JPEG_SOI = b"\xff\xd8\xff"


def rgb_image(s, i: int, rgb: np.ndarray | None, jpeg_quality: int):
    """Frame ``i``'s RGB of session ``s`` for rerun: a JPEG file's own bytes (no decoding, no re-encoding), else
    the decoded image (``rgb``, shape (H, W, 3), if the caller has it) compressed to JPEG at ``jpeg_quality``."""
    blob = s.rgb_path(i).read_bytes()
    if blob.startswith(_JPEG_SOI):
        return rr.EncodedImage(contents=blob, media_type="image/jpeg")
    return rr.Image(s.rgb(i) if rgb is None else rgb).compress(jpeg_quality=jpeg_quality)


def rrd_summary(path: str | os.PathLike) -> dict[str, int]:
    """Entity paths of an ``.rrd`` file and their row counts (for tests and reports).

    Parameters
    ----------
    path : path

    Returns
    -------
    rows : dict
        ``{"/world/camera": 500, ...}``.
    """
    from rerun.chunk import RrdReader

    store = RrdReader(path).stream().collect()
    out: dict[str, int] = {}
    for line in store.summary().splitlines():
        parts = line.split()
        if parts and parts[0].startswith("/") and len(parts) > 1 and parts[1].startswith("rows="):
            out[parts[0]] = out.get(parts[0], 0) + int(parts[1][5:])
    return out
