"""Sub-frame clock offset (and drift) from rotations, after Horn alignment.

See :mod:`dynopets.calib.timesync` for the model: for camera pair rotations
``dR_c`` and interpolated Mocap body rotations ``dR_b``, ``dR_b = X dR_c X^T``
with ``X = R_c2cb``. With rotation vectors ``r = log(dR)``, ``r_b = X r_c``; for a
trial offset the best ``X`` is the orthogonal Procrustes / Horn solution (Kabsch
SVD of ``sum r_b r_c^T``), and the residuals ``log(dR_b^T X dR_c X^T)`` measure
the misalignment. Their robust sum is minimised over the offset (and drift),
``X`` re-solved in closed form at each evaluation (variable projection), or
fixed to a known hand-eye rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from dynopets.calib.config import SyncParams
from dynopets.calib.errors import CalibError
from dynopets.calib.timesync import RelRotations
from dynopets.geometry import interpolate_poses, so3_log


def kabsch_rotation(a: NDArray, b: NDArray, w: NDArray | None = None) -> NDArray[np.float64]:
    """Rotation ``X`` minimising ``sum w ||a - X b||^2`` (Horn / Kabsch SVD).

    Parameters
    ----------
    a, b : ndarray, shape (P, 3)
    w : ndarray, shape (P,), optional

    Returns
    -------
    X : ndarray, shape (3, 3)
    """
    w = np.ones(len(a)) if w is None else w
    H = (a * w[:, None]).T @ b
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    return U @ D @ Vt


@dataclass
class RefinedOffset:
    """Result of the rotation-only offset refinement.

    Attributes
    ----------
    offset_s, drift : float
        ``t_body = t_cam + offset_s + drift * t_cam``.
    R_c2cb : ndarray, shape (3, 3)
        Hand-eye rotation from the Horn alignment at the optimum.
    residual_deg : ndarray, shape (P,)
        Per-pair rotation misalignment after alignment (NaN where the body pose is missing).
    window_drift : float
        Drift (s/s) of a weighted line through the offsets of 2-6 time windows: the start of the
        joint fit when the drift is estimated, a check for an unmodelled drift when it is not.
    span_s : float
        Time spanned by the refinement pairs (camera clock).
    n_windows : int
        Time windows behind ``window_drift``.
    """

    offset_s: float
    drift: float
    R_c2cb: NDArray[np.float64]
    residual_deg: NDArray[np.float64]
    window_drift: float = float("nan")
    span_s: float = float("nan")
    n_windows: int = 0


def rotation_residuals(rel: RelRotations, t_b: NDArray, T_b: NDArray, offset: float, drift: float, max_gap: float,
                       X: NDArray | None = None, weighted: bool = True) -> tuple[NDArray, NDArray, NDArray]:
    """Residual rotation vectors ``log(dR_b^T X dR_c X^T)`` for given clock parameters.

    ``X`` is solved by (weighted) Horn alignment unless given. With ``weighted`` and ``rel.weight`` the
    residuals are scaled by ``sqrt(weight)`` (least squares weighted by each pair's information).
    Returns residuals (P, 3) (0 where invalid), valid (P,), X.
    """
    P = len(rel)
    tq = np.concatenate([rel.t_i, rel.t_j])
    Tq, ok = interpolate_poses(t_b, T_b, tq + offset + drift * tq, max_gap=max_gap)
    Rb = np.swapaxes(Tq[:P, :3, :3], 1, 2) @ Tq[P:, :3, :3]
    valid = ok[:P] & ok[P:]
    w = rel.weight if weighted and rel.weight is not None else None
    if X is None:
        X = (kabsch_rotation(so3_log(Rb[valid]), so3_log(rel.R[valid]), None if w is None else w[valid])
             if valid.sum() >= 2 else np.eye(3))
    E = np.swapaxes(Rb, 1, 2) @ X @ rel.R @ X.T
    r = so3_log(E)
    r[~valid] = 0.0
    if w is not None:
        r = r * np.sqrt(w)[:, None]
    return r, valid, X


def _windowed_start(sub: RelRotations, t_b, T_b, off_ref: float, t_ref: float, span: float, p: SyncParams,
                    X: NDArray | None) -> tuple[NDArray, int]:
    """``[offset at t_ref, drift * span]`` from a weighted line through the offsets of 2-6 time windows,
    and the number of windows used (0 when fewer than two had enough pairs: no drift information)."""
    n_win = int(np.clip(span // 4.0, 2, 6))
    tm = 0.5 * (sub.t_i + sub.t_j)
    edges = np.quantile(tm, np.linspace(0, 1, n_win + 1))
    ts, offs, ws = [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        w = sub.subset((tm >= a) & (tm <= b))
        if len(w) < 10:
            continue

        def f(x, w=w):
            return rotation_residuals(w, t_b, T_b, x[0], 0.0, p.max_gap_s, X)[0].ravel()

        r = least_squares(f, [off_ref], loss="soft_l1", f_scale=np.radians(p.robust_scale_deg), diff_step=1e-6,
                          x_scale=[0.01], bounds=([off_ref - 0.05], [off_ref + 0.05]))
        ts.append(float(np.median(np.concatenate([w.t_i, w.t_j]))))
        offs.append(float(r.x[0]))
        J = r.jac[:, 0]
        ws.append(float(J @ J))  # information of the window's offset
    if len(ts) < 2:
        return np.array([off_ref, 0.0]), 0
    ts, offs, ws = np.array(ts), np.array(offs), np.array(ws)
    A = np.stack([np.ones_like(ts), ts - t_ref], axis=1) * np.sqrt(ws)[:, None]
    c, *_ = np.linalg.lstsq(A, offs * np.sqrt(ws), rcond=None)
    return np.array([c[0], c[1] * span]), len(ts)


def refine_offset(rel: RelRotations, t_b: NDArray, T_b: NDArray, offset0: float, p: SyncParams,
                  estimate_drift: bool | None = None, X: NDArray | None = None) -> RefinedOffset:
    """Sub-frame clock offset (and drift) minimising the rotational misalignment.

    Parameters
    ----------
    rel : RelRotations
        Camera relative rotations at several lags (camera clock).
    t_b, T_b : ndarray, shapes (M,), (M, 4, 4)
        Body stream ``T_cb2m`` (Mocap clock), NaN-free, increasing.
    offset0 : float
        Starting offset (from :func:`coarse_offset`).
    p : SyncParams
    estimate_drift : bool, optional
        Defaults to ``p.estimate_drift``.
    X : ndarray, shape (3, 3), optional
        Known hand-eye rotation ``R_c2cb``: used instead of the Horn alignment
        (better conditioned when the motion barely excites all axes).

    Returns
    -------
    refined : RefinedOffset
        ``R_c2cb`` is always the Horn alignment at the optimum (a consistency check when ``X`` is given).
    """
    drift_on = p.estimate_drift if estimate_drift is None else estimate_drift
    long = rel.lag >= p.refine_min_lag
    if long.sum() >= 10:  # short-lag pairs only feed the coarse profile (see docs/calibration.md)
        rel = rel.subset(long)
    t_ref = float(np.median(np.concatenate([rel.t_i, rel.t_j])))
    span = max(float(rel.t_j.max() - rel.t_i.min()), 1e-3)
    # fix the pair set: pairs with a body pose over the whole search window
    ok = np.ones(len(rel), bool)
    for d in (-p.refine_window_s, 0.0, p.refine_window_s):
        ok &= rotation_residuals(rel, t_b, T_b, offset0 + d, 0.0, p.max_gap_s, np.eye(3))[1]
    if ok.sum() < 10:
        ok = rotation_residuals(rel, t_b, T_b, offset0, 0.0, p.max_gap_s, np.eye(3))[1]
    if ok.sum() < 10:
        raise CalibError(f"only {int(ok.sum())} camera motion pairs overlap the Mocap stream; not enough data to refine the offset")
    sub = rel.subset(ok)

    def params(x):
        drift = x[1] / span if drift_on else 0.0
        return x[0] - drift * t_ref, drift  # offset at t=0, drift

    def fun(x):
        off, dr = params(x)
        return rotation_residuals(sub, t_b, T_b, off, dr, p.max_gap_s, X)[0].ravel()

    # a coarse scan first (the cost is piecewise smooth in the offset), then least squares
    dts = np.linspace(-p.refine_window_s, p.refine_window_s, 17)
    costs = [np.sum(np.log1p((fun(np.array([offset0 + d, 0.0])) / np.radians(p.robust_scale_deg)) ** 2)) for d in dts]
    x0 = np.array([offset0 + dts[int(np.argmin(costs))], 0.0])
    lb = [offset0 - p.refine_window_s, -p.max_drift * span if drift_on else -1e-12]
    ub = [offset0 + p.refine_window_s, p.max_drift * span if drift_on else 1e-12]
    res = least_squares(lambda x: fun(np.array([x[0], 0.0])), x0[:1], bounds=(lb[:1], ub[:1]), loss="soft_l1",
                        f_scale=np.radians(p.robust_scale_deg), diff_step=1e-6, x_scale=[0.01])
    x = np.array([res.x[0], 0.0])
    # line through per-window offsets: the start of the joint fit (its cost is shallow along the drift),
    # or, without drift, a check that the clock does not drift
    xw, n_win = _windowed_start(sub, t_b, T_b, x[0], t_ref, span, p, X)
    if drift_on:
        x0 = np.clip(xw, np.array(lb) + 1e-9, np.array(ub) - 1e-9)
        # Gaussian prior drift ~ N(0, drift_prior^2), in the units of the data: a residual sigma_r * drift / prior
        # with sigma_r the robust (MAD) scale of the residual components at the offset-only optimum
        sig_r = 1.4826 * float(np.median(np.abs(fun(x)))) if p.drift_prior > 0 else 0.0

        def fun_d(x):
            f = fun(x)
            return np.append(f, sig_r * x[1] / span / p.drift_prior) if p.drift_prior > 0 else f

        res = least_squares(fun_d, x0, bounds=(lb, ub), loss="soft_l1", f_scale=np.radians(p.robust_scale_deg),
                            diff_step=1e-6, x_scale=[0.01, 0.01])
        x = res.x
    off, dr = params(x)
    r, valid, X_horn = rotation_residuals(rel, t_b, T_b, off, dr, p.max_gap_s)
    r, valid, _ = rotation_residuals(rel, t_b, T_b, off, dr, p.max_gap_s, X_horn if X is None else X, weighted=False)
    resid = np.degrees(np.linalg.norm(r, axis=1))
    resid[~valid] = np.nan
    return RefinedOffset(float(off), float(dr), X_horn, resid, float(xw[1] / span), span, n_win)
