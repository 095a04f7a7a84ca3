"""Which axis convention do imported poses use? A hint for poses that do not fit the CAD model.

FoundationPose (or any external estimator) reports ``T_x2c`` for the mesh it was given. When that mesh
is the raw scan or another export of the object, its frame ``x`` is not the CAD stage's canonical
frame ``o``; typically the two differ by a rotation that permutes and flips the axes (the canonical
frame's semantic axes against the exporter's). The depth check then finds the model contradicting the
depth everywhere. This module tests the 24 rotations of the cube group, ``T_o2x = [R | 0]``, scoring
the posed model ``T_x2c @ T_o2x`` against the frames' depth, and names the best one, so the error
message can say how the frames differ. Nothing is converted: the fix is to give the estimator the
CAD stage's ``model/model.obj`` (or to convert the poses with the printed ``R``).
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import permutations, product

import numpy as np
from numpy.typing import NDArray


def cube_rotations() -> NDArray[np.float64]:
    """The 24 proper rotations that map the coordinate axes onto signed coordinate axes, shape (24, 3, 3)."""
    out = []
    for perm in permutations(range(3)):
        for signs in product((1.0, -1.0), repeat=3):
            R = np.zeros((3, 3))
            R[np.arange(3), perm] = signs
            if np.linalg.det(R) > 0:
                out.append(R)
    return np.array(out)


def axes_text(R: NDArray[np.float64]) -> str:
    """``R`` (frame o -> frame x) as an axis mapping, e.g. ``x_o = -y_x, y_o = +z_x, z_o = -x_x``."""
    names = "xyz"
    parts = []
    for a in range(3):
        b = int(np.argmax(np.abs(R[:, a])))
        parts.append(f"{names[a]}_o = {'+' if R[b, a] > 0 else '-'}{names[b]}_x")
    return ", ".join(parts)


def frame_hint(
    score_fn: Callable[[NDArray[np.float64], int], list[float]], T_x2c: NDArray[np.float64], rows: NDArray[np.int64],
    max_frames: int = 15,
) -> tuple[NDArray[np.float64], float, float]:
    """The cube rotation under which the imported poses fit the depth best.

    Parameters
    ----------
    score_fn : callable
        ``score_fn(T_o2c, k)`` with ``T_o2c`` of shape (M, 4, 4): the contradicted fraction of the model
        posed by each ``T_o2c[m]`` at estimate row ``k`` (NaN when not judged; lower is better), so that
        a frame's images are read once for all candidates.
    T_x2c : ndarray, shape (N, 4, 4)
        Imported poses.
    rows : ndarray of int
        Rows to test (judged frames); at most ``max_frames``, evenly spread, are used.
    max_frames : int

    Returns
    -------
    R : ndarray, shape (3, 3)
        Best ``R`` of ``T_o2x = [R | 0]``.
    best : float
        Its median score.
    identity : float
        The median score of ``R = I`` on the same frames.
    """
    rows = np.asarray(rows, dtype=np.int64)
    if len(rows) > max_frames:
        rows = rows[np.linspace(0, len(rows) - 1, max_frames).round().astype(int)]
    Rs = cube_rotations()
    T_o2x = np.tile(np.eye(4), (len(Rs), 1, 1))
    T_o2x[:, :3, :3] = Rs
    s = np.array([score_fn(T_x2c[k] @ T_o2x, int(k)) for k in rows], dtype=np.float64).reshape(len(rows), len(Rs))
    judged = np.isfinite(s).any(axis=0)
    meds = np.full(len(Rs), np.inf)
    meds[judged] = np.nanmedian(s[:, judged], axis=0)
    ident = int(np.argmax([np.allclose(R, np.eye(3)) for R in Rs]))
    b = int(np.argmin(meds))
    return Rs[b], float(meds[b]), float(meds[ident])
