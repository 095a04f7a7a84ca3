"""Per-session accuracy of every pose source against simulator ground truth.

This is evaluation code: it is allowed to read ``ground_truth/``. Errors are
plain ATE/RPE (no alignment: object poses in the camera frame; for a symmetric
object each estimate is first mapped to its symmetry-equivalent pose nearest the
truth, as BOP does) with the statistics of the paper's supplementary tables (mean, median, max; mm, deg).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from dynopets.geometry.se3 import inv_T, rot_angle_deg

if TYPE_CHECKING:
    from dynopets.absolute.symmetry import SymmetryGroup


def _stats(x: NDArray[np.float64]) -> dict[str, float]:
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"mean": float("nan"), "median": float("nan"), "max": float("nan")}
    return {"mean": float(np.mean(x)), "median": float(np.median(x)), "max": float(np.max(x))}


def pose_errors(T_est: NDArray[np.float64], T_gt: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-frame translation (mm) and rotation (deg) errors; NaN where the estimate is missing.

    Parameters
    ----------
    T_est, T_gt : ndarray, shape (N, 4, 4)

    Returns
    -------
    e_t_mm, e_r_deg : ndarray, shape (N,)
    """
    ok = np.isfinite(T_est).all(axis=(1, 2))
    e_t = np.full(len(T_est), np.nan)
    e_r = np.full(len(T_est), np.nan)
    e_t[ok] = np.linalg.norm(T_est[ok, :3, 3] - T_gt[ok, :3, 3], axis=1) * 1000.0
    if ok.any():
        e_r[ok] = np.atleast_1d(rot_angle_deg(np.swapaxes(T_est[ok, :3, :3], 1, 2) @ T_gt[ok, :3, :3]))
    return e_t, e_r


def rpe_errors(T_est: NDArray[np.float64], T_gt: NDArray[np.float64], delta: int = 1) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """RPE over consecutive rows: ``E = inv(inv(Q_i) Q_j) inv(P_i) P_j`` (mm, deg).

    Parameters
    ----------
    T_est, T_gt : ndarray, shape (N, 4, 4)
    delta : int

    Returns
    -------
    e_t_mm, e_r_deg : ndarray, shape (N - delta,)
    """
    a, b = np.arange(len(T_est) - delta), np.arange(delta, len(T_est))
    ok = np.isfinite(T_est[a]).all(axis=(1, 2)) & np.isfinite(T_est[b]).all(axis=(1, 2))
    e_t = np.full(len(a), np.nan)
    e_r = np.full(len(a), np.nan)
    if ok.any():
        a, b = a[ok], b[ok]
        dQ = inv_T(T_gt[a]) @ T_gt[b]
        dP = inv_T(T_est[a]) @ T_est[b]
        E = inv_T(dQ) @ dP
        e_t[ok] = np.linalg.norm(E[:, :3, 3], axis=1) * 1000.0
        e_r[ok] = np.atleast_1d(rot_angle_deg(E[:, :3, :3]))
    return e_t, e_r


def nearest_to_truth(T_est: NDArray[np.float64], T_gt: NDArray[np.float64], sym: "SymmetryGroup | None") -> NDArray[np.float64]:
    """Each estimate's symmetry-equivalent pose nearest the ground truth in rotation (BOP convention).

    Parameters
    ----------
    T_est, T_gt : ndarray, shape (N, 4, 4)
        NaN rows of ``T_est`` stay NaN.
    sym : SymmetryGroup or None
        None or a trivial group returns ``T_est`` unchanged.

    Returns
    -------
    T_mapped : ndarray, shape (N, 4, 4)
    """
    if sym is None or sym.trivial:
        return T_est
    out = np.array(T_est, dtype=np.float64)
    ok = np.isfinite(out).all(axis=(1, 2))
    if ok.any():
        out[ok] = sym.nearest_in_rotation(out[ok], T_gt[ok])
    return out


def evaluate_sources(
    sources: dict[str, NDArray[np.float64]], T_gt: NDArray[np.float64], sym: "SymmetryGroup | None" = None
) -> dict[str, dict]:
    """ATE/RPE tables for several sources against one ground truth.

    Parameters
    ----------
    sources : dict
        Name -> ``T_o2c`` per frame, shape (N, 4, 4) (NaN rows = no pose).
    T_gt : ndarray, shape (N, 4, 4)
    sym : SymmetryGroup, optional
        The object's symmetries: each estimate is first mapped to its equivalent nearest
        the truth (:func:`nearest_to_truth`), so a symmetric object's free angle is no error.

    Returns
    -------
    table : dict
        ``{source: {"ate_mm": {mean, median, max}, "ate_deg": ..., "rpe_mm": ..., "rpe_deg": ..., "n": int}}``.
    """
    out: dict[str, dict] = {}
    for name, T in sources.items():
        T = nearest_to_truth(T, T_gt, sym)
        et, er = pose_errors(T, T_gt)
        rt, rr = rpe_errors(T, T_gt)
        out[name] = {
            "ate_mm": _stats(et), "ate_deg": _stats(er), "rpe_mm": _stats(rt), "rpe_deg": _stats(rr),
            "n": int(np.isfinite(et).sum()),
        }
    return out


def ground_truth_in_model_frame(session: str | os.PathLike, frame_index: NDArray[np.int64], T_s2o_model: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
    """Ground-truth ``T_o2c`` per frame, expressed in the pipeline's object frame.

    The pipeline's object frame is the CAD stage's canonical frame ``o'``
    (``T_s2o_model``); the simulator's is ``o`` (``gt.T_s2o``). Then
    ``T_o'2c = T_o2c @ T_o'2o`` with ``T_o'2o = T_s2o_gt @ inv(T_s2o_model)``.
    Pass ``T_s2o_model=None`` when the poses are in the simulator's frame
    (imported estimates made with the ground-truth model).

    Returns
    -------
    T_gt : ndarray, shape (N, 4, 4), or None without ground truth
    """
    from dynopets.session.ground_truth import GT_DIR, load_ground_truth

    if not (Path(session) / GT_DIR / "gt.yaml").exists():
        return None
    gt = load_ground_truth(session)
    row = {int(f): k for k, f in enumerate(gt.frame_index)}
    T = np.stack([gt.T_o2c[row[int(f)]] for f in frame_index])
    if T_s2o_model is not None and gt.T_s2o is not None:
        T = T @ (gt.T_s2o @ inv_T(T_s2o_model))
    return T
