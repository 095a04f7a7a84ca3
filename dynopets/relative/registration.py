"""Rigid 3D-3D registration: weighted Kabsch, 3-point RANSAC, Mahalanobis Gauss-Newton with Huber IRLS.

The registration finds ``M = (R, t)`` with ``q_k ~ R p_k + t`` where ``p_k`` are camera-frame points of
frame i and ``q_k`` those of frame j, i.e. ``M = M_ij = T_o2c[j] @ inv(T_o2c[i])``
(docs/conventions.md). The refinement is parametrised exactly as the pose-graph measurement
``Z = inv(M)`` is perturbed, ``Z(xi) = Z @ exp(xi)``, i.e. ``M(xi) = exp(-xi) @ M``, so its normal
matrix is the information of ``Z`` in GTSAM's local ``[omega, v]`` tangent (see
:mod:`dynopets.relative.information` and docs/relative.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dynopets.geometry.se3 import make_T, se3_exp
from dynopets.relative.information import CHI2_3_MEDIAN, mahalanobis2, median, normal_equations_at, point_information


def kabsch(p: NDArray, q: NDArray, w: NDArray | None = None) -> tuple[NDArray, NDArray]:
    """Least-squares rigid transform ``q ~ R p + t`` (weighted), batched.

    Closed form of Arun, Huang & Blostein (1987) / Umeyama (1991) without scale: SVD of the weighted
    cross-covariance, with the reflection fix ``diag(1, 1, det(V U^T))``.

    Parameters
    ----------
    p, q : ndarray, shape (..., n, 3)
        Corresponding points, n >= 3 (metres).
    w : ndarray, shape (..., n), optional
        Non-negative weights (default 1).

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
    t : ndarray, shape (..., 3)
    """
    p = np.asarray(p, np.float64)
    q = np.asarray(q, np.float64)
    if w is None:
        pm, qm = p.mean(axis=-2), q.mean(axis=-2)
    else:
        w = np.asarray(w, np.float64)
        ws = w.sum(axis=-1, keepdims=True)
        pm = (w[..., None] * p).sum(axis=-2) / ws
        qm = (w[..., None] * q).sum(axis=-2) / ws
    pc, qc = p - pm[..., None, :], q - qm[..., None, :]
    H = np.swapaxes(pc if w is None else w[..., None] * pc, -1, -2) @ qc
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)))
    d = np.where(d == 0, 1.0, d)
    Vt = Vt.copy()
    Vt[..., 2, :] *= d[..., None]  # V diag(1, 1, d) = (diag(1, 1, d) V^T)^T
    R = np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)
    t = qm - np.einsum("...ij,...j->...i", R, pm)
    return R, t


def _residual_norms(R: NDArray, t: NDArray, p: NDArray, q: NDArray) -> NDArray:
    """|R_h p_k + t_h - q_k| for hypotheses h, shape (H, n).

    One ``(n, 3) x (3, 3 H)`` product, then the squared norm summed per coordinate on ``(n, H)`` blocks
    (a broadcast matmul and an einsum over the 3-axis cost 2-3x more)."""
    X = R.transpose(2, 1, 0).reshape(3, -1)  # X[j, i H + h] = R[h, i, j]
    Y = (p @ X).reshape(len(p), 3, len(R))  # Y[k, i, h] = (R_h p_k)_i
    s = np.zeros((len(p), len(R)))
    for i in range(3):
        di = Y[:, i, :] + (t[:, i][None, :] - q[:, i][:, None])
        s += di * di
    return np.sqrt(s).T


def ransac_rigid(
    p: NDArray,
    q: NDArray,
    rng: np.random.Generator,
    iters: int,
    thresh: float,
    min_side: float,
    min_iters: int | None = None,
    confidence: float = 1.0,
) -> tuple[NDArray, NDArray, NDArray[np.bool_]]:
    """3-point RANSAC (MSAC scoring) for a rigid transform, hypotheses scored in vectorised blocks.

    Samples are drawn with replacement and degenerate ones discarded: all three sides and the smallest
    triangle height must exceed ``min_side``. The winner (lowest truncated squared residual sum,
    Torr & Zisserman 2000) is refitted on its inliers twice (Kabsch).

    With ``confidence < 1`` the search stops early (Fischler & Bolles 1981; Hartley & Zisserman,
    *Multiple View Geometry*, 2nd ed., sec. 4.7.1): after the first ``min_iters`` non-degenerate
    hypotheses, and then after each further block of ``min_iters``, it stops once it has scored
    ``N = log(1 - confidence) / log(1 - eps^3)`` of them, ``eps`` being the inlier ratio of the best
    hypothesis so far: the probability that none of them was drawn from inliers only is then below
    ``1 - confidence``. All ``iters`` samples are drawn up front, so the random stream (and the
    caller's later draws) do not depend on where it stops, and ``confidence = 1`` scores every one.

    Parameters
    ----------
    p, q : ndarray, shape (n, 3)
    rng : numpy Generator
    iters : int
        Number of samples drawn (the most hypotheses scored).
    thresh : float
        Inlier threshold on ``|R p + t - q|`` (metres).
    min_side : float
        Degeneracy threshold (metres).
    min_iters : int, optional
        Hypotheses scored before the first stopping test, and per block after it (default: ``iters``).
    confidence : float
        In (0, 1]; 1 = no early stop.

    Returns
    -------
    R : ndarray, shape (3, 3)
    t : ndarray, shape (3,)
    inliers : ndarray of bool, shape (n,)
        All False if no non-degenerate sample was found.
    """
    n = len(p)
    idx = rng.integers(0, n, size=(iters, 3))
    a, b, c = p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]
    sides = np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1)], 1)
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    height = area2 / np.maximum(sides.max(axis=1), 1e-12)
    ok = (sides.min(axis=1) > min_side) & (height > min_side)
    if not ok.any():
        return np.eye(3), np.zeros(3), np.zeros(n, bool)
    idx = idx[ok]
    block = len(idx) if min_iters is None else max(int(min_iters), 1)
    best_cost, start = np.inf, 0
    while start < len(idx):
        stop = min(start + block, len(idx))
        Rh, th = kabsch(p[idx[start:stop]], q[idx[start:stop]])
        r = _residual_norms(Rh, th, p, q)
        cost = (np.minimum(r, thresh) ** 2).sum(axis=1)
        j = int(np.argmin(cost))
        if cost[j] < best_cost:  # strictly lower: the first of equal costs wins, as one argmin over all would
            best_cost, R, t, inl = cost[j], Rh[j], th[j], r[j] < thresh
        start = stop
        if confidence < 1.0 and start >= ransac_trials_needed(float(inl.mean()), confidence):
            break
    for _ in range(2):
        if inl.sum() < 3:
            break
        R, t = kabsch(p[inl], q[inl])
        inl = np.linalg.norm(p @ R.T + t - q, axis=1) < thresh
    return R, t, inl


def ransac_trials_needed(inlier_ratio: float, confidence: float, sample_size: int = 3) -> float:
    """Hypotheses after which an all-inlier sample has been drawn with probability ``confidence``,
    ``log(1 - confidence) / log(1 - eps^s)`` (inf when ``eps = 0`` or ``confidence = 1``; 1 when ``eps = 1``)."""
    good = inlier_ratio**sample_size
    if confidence >= 1.0 or good <= 0.0:
        return np.inf
    if good >= 1.0:
        return 1.0
    return float(np.log1p(-confidence) / np.log1p(-good))


@dataclass
class Refined:
    """Result of :func:`refine`.

    Attributes
    ----------
    M : ndarray, shape (4, 4)
        ``M_ij`` (frame-i camera points to frame-j camera points).
    info : ndarray, shape (6, 6)
        Information of ``Z = inv(M)`` in the local ``[omega, v]`` tangent (see information.py).
    s2 : float
        Variance factor (residual chi^2 per degree of freedom), floored.
    inliers : ndarray of bool, shape (n,)
        Final inliers (normalised Mahalanobis test).
    weights : ndarray, shape (n,)
        Final IRLS weights (0 for outliers).
    rmse : float
        Inlier RMSE of ``|R p + t - q|`` (metres).
    """

    M: NDArray
    info: NDArray
    s2: float
    inliers: NDArray[np.bool_]
    weights: NDArray
    rmse: float


def refine(
    M: NDArray,
    p: NDArray,
    q: NDArray,
    Sp: NDArray,
    Sq: NDArray,
    inliers: NDArray[np.bool_],
    iters: int,
    huber_k: float | None,
    inlier_chi2: float,
    variance_floor: float,
    step_tol: float = 1e-8,
) -> Refined:
    """Gauss-Newton on the Mahalanobis cost ``sum_k w_k r_k^T (R Sp_k R^T + Sq_k)^-1 r_k``.

    Huber IRLS weights (threshold ``huber_k`` on ``d_k / s``, with ``s^2 = median(d^2) / 2.366``, the
    chi^2_3 median) when ``huber_k`` is given. After convergence the inliers are re-selected among all
    points with ``d_k^2 / s^2 < inlier_chi2`` and the fit is repeated (at most 3 rounds) until the set
    is stable.

    Parameters
    ----------
    M : ndarray, shape (4, 4)
        Initial ``M_ij``.
    p, q : ndarray, shape (n, 3)
    Sp, Sq : ndarray, shape (n, 3, 3)
        Point covariances (model shape; the scale is estimated).
    inliers : ndarray of bool, shape (n,)
        Initial inliers (e.g. from RANSAC).
    iters : int
        Gauss-Newton iterations per round.
    huber_k : float or None
    inlier_chi2 : float
    variance_floor : float
    step_tol : float
        A round's iterations stop after a step whose largest component is below this (rad / m).

    Returns
    -------
    result : Refined
    """
    last: list = []  # (M, values) of the latest evaluation: a new round and the final pass start where one ended

    def residuals(M: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Pair information, transformed points ``R p + t``, residuals and squared Mahalanobis distances
        at ``M`` (read-only arrays)."""
        if last and np.array_equal(last[0], M):
            return last[1]
        Lam = point_information(M[:3, :3], Sp, Sq)
        y = p @ M[:3, :3].T + M[:3, 3]
        r = y - q
        last[:] = [M.copy(), (Lam, y, r, mahalanobis2(r, Lam))]
        return last[1]

    def huber(w: NDArray, d2: NDArray, s2: float) -> NDArray:
        d = np.sqrt(d2 / s2)
        return w * np.where(d <= huber_k, 1.0, huber_k / np.maximum(d, 1e-300))

    M = np.array(M, np.float64)
    inl = np.asarray(inliers, bool).copy()
    w = inl.astype(np.float64)
    s2 = 1.0
    for _round in range(3 if iters > 0 else 0):
        for _ in range(iters):
            Lam, y, r, d2 = residuals(M)
            if inl.sum() < 3:
                break
            s2 = max(median(d2[inl]) / CHI2_3_MEDIAN, 1e-300)
            w = inl.astype(np.float64)
            if huber_k is not None:
                w = huber(w, d2, s2)
            A, b = normal_equations_at(y, r, Lam, w)
            try:
                delta = -np.linalg.solve(A, b)
            except np.linalg.LinAlgError:
                break
            M = se3_exp(-delta) @ M
            if np.abs(delta).max() < step_tol:
                break
        Lam, y, r, d2 = residuals(M)
        if inl.sum() < 3:
            break
        s2 = max(median(d2[inl]) / CHI2_3_MEDIAN, 1e-300)
        new = d2 / s2 < inlier_chi2
        if np.array_equal(new, inl) or new.sum() < 3:
            break
        inl = new
    w = inl.astype(np.float64)
    Lam, y, r, d2 = residuals(M)
    if huber_k is not None and inl.sum() >= 3:
        w = huber(w, d2, s2)
    n = int(inl.sum())
    dof = 3 * n - 6
    s2_final = float((w * d2).sum() / dof) if dof > 0 else np.inf
    s2_final = max(s2_final, variance_floor)
    A, _ = normal_equations_at(y, r, Lam, w)
    rmse = float(np.sqrt(np.mean(np.sum(r[inl] ** 2, axis=1)))) if n else np.inf
    return Refined(M=M, info=A / s2_final, s2=s2_final, inliers=inl, weights=w, rmse=rmse)


def rigid_M(R: NDArray, t: NDArray) -> NDArray:
    """Homogeneous ``M`` from ``R, t``, shape (4, 4)."""
    return make_T(R, t)
