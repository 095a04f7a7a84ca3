"""Per-frame reliability scores of absolute poses (batched numpy).

Three measurements, all per frame and in interpretable units:

* :func:`absolute_residuals`: the prior's residual against a fused solution, in mm
  (object origin, camera frame), degrees, and whitened (Mahalanobis) units;
* :func:`chain_disagreement`: how frame i's absolute pose disagrees with its
  neighbours' absolute poses carried to frame i along the relative chain;
* :func:`box_jitter`: the paper's visual criterion as a number, the pixel
  deviation of the reprojected 3D box from a robust local fit of the
  neighbours' box corners in time.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray

from dynopets.geometry.se3 import inv_T, se3_log, so3_log

MAD_TO_SIGMA = 1.4826  # sigma of a Gaussian = 1.4826 * median absolute deviation


def absolute_residuals(
    T_o2c_prior: NDArray[np.float64], T_o2c_fused: NDArray[np.float64], info: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]]:
    """Residual of each absolute prior at a fused solution.

    Parameters
    ----------
    T_o2c_prior, T_o2c_fused : ndarray, shape (N, 4, 4)
    info : ndarray, shape (N, 6, 6)
        Information used for the whitened norm (node tangent).

    Returns
    -------
    res : dict
        ``trans_mm`` (N,): distance of the object origin, camera frame;
        ``rot_deg`` (N,): rotation angle of ``R_prior^T R_fused``;
        ``whitened`` (N,): ``sqrt(r^T info r)`` with ``r = Log(inv(P) @ X)``,
        ``P = inv(T_o2c_prior)``, ``X = inv(T_o2c_fused)`` (GTSAM's prior error).
    """
    r = se3_log(T_o2c_prior @ inv_T(T_o2c_fused))  # inv(P) @ X
    trans = np.linalg.norm(T_o2c_prior[:, :3, 3] - T_o2c_fused[:, :3, 3], axis=1) * 1e3
    dR = np.swapaxes(T_o2c_prior[:, :3, :3], 1, 2) @ T_o2c_fused[:, :3, :3]
    rot = np.degrees(np.linalg.norm(so3_log(dR), axis=1))
    white = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", r, info, r), 0.0))
    return {"trans_mm": trans, "rot_deg": rot, "whitened": white}


def _windows(n: int, w: int) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Row indices ``i-w .. i+w`` without ``i``: (N, 2w) indices (clipped) and in-range mask."""
    off = np.concatenate([np.arange(-w, 0), np.arange(1, w + 1)])
    idx = np.arange(n)[:, None] + off[None, :]
    ok = (idx >= 0) & (idx < n)
    return np.clip(idx, 0, max(n - 1, 0)), ok


def chain_disagreement(
    T_o2c_abs: NDArray[np.float64], T_o2c_rel: NDArray[np.float64], comp: NDArray[np.int64],
    trusted: NDArray[np.bool_], window: int, sigma_deg: NDArray[np.float64] | None = None,
    sigma_mm: NDArray[np.float64] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Disagreement of each absolute pose with its neighbours through the relative chain.

    ``T_o2c_rel`` is a relative-only trajectory (relative edges plus one gauge
    prior per component): locally exact up to a constant object-frame offset.
    The offset seen by frame k is ``D_k = inv(T_o2c_abs[k]) @ T_o2c_rel[k]``
    (object frame of the relative trajectory to object frame of the absolute
    pose); with an absolute error ``T_o2c_abs = T_o2c_true @ exp(eta)`` it is
    ``exp(-eta_k) @ G_k`` where ``G_k`` is the slowly varying relative drift. The
    prediction of frame i by neighbour k differs from frame i's pose by
    ``D_i^-1 @ D_k``; the component-wise median of these (rotation vector and
    translation) over trusted neighbours k in ``|k - i| <= window`` (rows of the
    arrays, same component) estimates frame i's own error.

    Parameters
    ----------
    T_o2c_abs, T_o2c_rel : ndarray, shape (N, 4, 4)
    comp : ndarray of int, shape (N,)
        Relative-graph component per frame; -1 = in no relative edge.
    trusted : ndarray of bool, shape (N,)
        Frames whose absolute poses may serve as predictors.
    window : int
    sigma_deg, sigma_mm : ndarray, shape (N, 2 * window), optional
        Standard deviation of each neighbour's chain prediction
        (:func:`dynopets.fusion.precision.chain_precision`); neighbours with an
        infinite one are not used.

    Returns
    -------
    res : dict
        ``trans_mm`` (N,), ``rot_deg`` (N,) (NaN where there is no predictor),
        ``support`` (N,): number of predictors used; ``sigma_mm``, ``sigma_deg`` (N,):
        median chain deviation of the predictors used (NaN without ``sigma_*``).
    """
    n = len(T_o2c_abs)
    D = inv_T(T_o2c_abs) @ T_o2c_rel
    idx, ok = _windows(n, window)
    ok &= trusted[idx] & (comp[idx] == comp[:, None]) & (comp[:, None] >= 0)
    if sigma_deg is not None and sigma_mm is not None:
        ok &= np.isfinite(sigma_deg) & np.isfinite(sigma_mm)
    rel = inv_T(D)[:, None] @ D[idx]  # (N, 2w, 4, 4)
    w = so3_log(rel[..., :3, :3].reshape(-1, 3, 3)).reshape(n, -1, 3)
    t = rel[..., :3, 3]
    w[~ok] = np.nan
    t[~ok] = np.nan
    support = ok.sum(axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows give NaN
        wm = np.nanmedian(w, axis=1)
        tm = np.nanmedian(t, axis=1)
        sd = np.full(n, np.nan) if sigma_deg is None else np.nanmedian(np.where(ok, sigma_deg, np.nan), axis=1)
        sm = np.full(n, np.nan) if sigma_mm is None else np.nanmedian(np.where(ok, sigma_mm, np.nan), axis=1)
    return {
        "trans_mm": np.linalg.norm(tm, axis=1) * 1e3,
        "rot_deg": np.degrees(np.linalg.norm(wm, axis=1)),
        "support": support.astype(np.float64),
        "sigma_mm": sm,
        "sigma_deg": sd,
    }


def box_corners(half_extent: NDArray[np.float64], center: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """The 8 corners of an axis-aligned box in the object frame.

    Parameters
    ----------
    half_extent : array-like, shape (3,)
        Half sizes (m).
    center : array-like, shape (3,), optional

    Returns
    -------
    corners : ndarray, shape (8, 3)
    """
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    c = np.zeros(3) if center is None else np.asarray(center, dtype=np.float64)
    return c + s * np.asarray(half_extent, dtype=np.float64)


def project_corners(T_o2c: NDArray[np.float64], K: NDArray[np.float64], corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """Pinhole projection of object-frame points for every frame.

    Parameters
    ----------
    T_o2c : ndarray, shape (N, 4, 4)
    K : ndarray, shape (3, 3)
    corners : ndarray, shape (M, 3)
        Object frame, metres.

    Returns
    -------
    uv : ndarray, shape (N, M, 2)
        Pixels; NaN for points at or behind the camera plane.
    """
    p = np.einsum("nij,mj->nmi", T_o2c[:, :3, :3], corners) + T_o2c[:, None, :3, 3]
    z = p[..., 2:3]
    q = np.einsum("ij,nmj->nmi", K, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = q[..., :2] / z
    uv[(z[..., 0] <= 1e-6)] = np.nan
    return uv


def _wls(V: NDArray, wts: NDArray, C: NDArray) -> NDArray:
    """Batched weighted least squares ``argmin sum_k w_k ||V_k c - C_k||^2``: (N, d+1, 2M)."""
    A = np.einsum("nkp,nk,nkq->npq", V, wts, V) + 1e-9 * np.eye(V.shape[-1])
    b = np.einsum("nkp,nk,nkc->npc", V, wts, C)
    return np.linalg.solve(A, b)


def _corner_residuals(V: NDArray, coef: NDArray, C: NDArray, m: int) -> NDArray:
    """Mean corner distance (px) of every neighbour to a fit: (N, 2w)."""
    fit = np.einsum("nkp,npc->nkc", V, coef)
    return np.linalg.norm((C - fit).reshape(C.shape[0], C.shape[1], m, 2), axis=-1).mean(axis=-1)


def _nanmedian_rows(e: NDArray, ok: NDArray) -> NDArray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(np.where(ok, e, np.nan), axis=1)


def box_jitter(
    uv: NDArray[np.float64], t: NDArray[np.float64], trusted: NDArray[np.bool_], window: int, degree: int,
    min_support: int, irls_iterations: int = 3,
) -> dict[str, NDArray[np.float64]]:
    """Deviation of each frame's reprojected box from a robust local fit of its neighbours.

    For frame i, every corner coordinate of the trusted neighbours within
    ``window`` rows (frame i itself excluded) is fitted by a polynomial of
    ``degree`` in time; the fit evaluated at ``t_i`` is frame i's expected
    box and the score is the mean corner distance in pixels. A polynomial in
    time follows steady motion without the lag a moving median has when a
    neighbour is missing.

    Robustness (``irls_iterations > 0``): the fit starts from the best of the
    drop-one least-squares fits (smallest median neighbour residual; this
    removes a single high-leverage outlier at the window's edge, which plain
    IRLS would follow), then Tukey biweight IRLS on each neighbour's mean corner
    residual (c = 4.685 * 1.4826 * median residual, at least 0.5 px scale).
    With ``irls_iterations == 0`` it is plain least squares.

    Parameters
    ----------
    uv : ndarray, shape (N, M, 2)
        Corner pixels per frame (NaN = not visible).
    t : ndarray, shape (N,)
        Timestamps (s).
    trusted : ndarray of bool, shape (N,)
    window, degree, min_support : int
        ``min_support`` is raised to ``degree + 2`` if lower.
    irls_iterations : int

    Returns
    -------
    res : dict
        ``px`` (N,): mean corner deviation (NaN if unsupported); ``support`` (N,):
        neighbours with non-zero final weight.
    """
    n, m, _ = uv.shape
    idx, ok = _windows(n, window)
    valid = np.isfinite(uv).all(axis=(1, 2))
    ok &= trusted[idx] & valid[idx]
    ok[~valid] = False
    C = np.nan_to_num(uv.reshape(n, m * 2))[idx]  # (N, 2w, 2M)
    span = max(float(np.median(np.diff(t))) * window, 1e-9) if n > 1 else 1.0
    dt = (t[idx] - t[:, None]) / span  # (N, 2w)
    V = dt[..., None] ** np.arange(degree + 1)  # (N, 2w, d+1)
    wts = ok.astype(np.float64)
    need = max(min_support, degree + 2)
    coef = _wls(V, wts, C)
    if irls_iterations > 0:
        best = _nanmedian_rows(_corner_residuals(V, coef, C, m), ok)
        best = np.where(np.isfinite(best), best, np.inf)
        for j in range(V.shape[1]):
            w_j = wts.copy()
            w_j[:, j] = 0.0
            ok_j = ok.copy()
            ok_j[:, j] = False
            cj = _wls(V, w_j, C)
            med = _nanmedian_rows(_corner_residuals(V, cj, C, m), ok_j)
            better = (ok_j.sum(axis=1) >= need) & np.isfinite(med) & (med < best)
            coef[better], best[better] = cj[better], med[better]
    for _ in range(irls_iterations):
        e = _corner_residuals(V, coef, C, m)
        scale = MAD_TO_SIGMA * _nanmedian_rows(e, ok)
        c = 4.685 * np.maximum(np.nan_to_num(scale, nan=1.0), 0.5)
        u = e / c[:, None]
        wts = np.where(ok & (u < 1), (1 - u**2) ** 2, 0.0)
        coef = _wls(V, wts, C)
    support = (wts > 0).sum(axis=1)
    pred = coef[:, 0, :].reshape(n, m, 2)
    px = np.linalg.norm(uv - pred, axis=-1).mean(axis=1)
    px[(support < need) | ~valid] = np.nan
    return {"px": px, "support": support.astype(np.float64)}


def robust_threshold(scores: NDArray[np.float64], use: NDArray[np.bool_], z: float, floor: float) -> float:
    """``max(floor, median + z * 1.4826 * MAD)`` over the finite scores of ``use`` frames.

    Parameters
    ----------
    scores : ndarray, shape (N,)
    use : ndarray of bool, shape (N,)
    z, floor : float

    Returns
    -------
    threshold : float
        ``floor`` when no score is usable.
    """
    s = scores[use & np.isfinite(scores)]
    if len(s) == 0:
        return float(floor)
    med = float(np.median(s))
    mad = float(np.median(np.abs(s - med)))
    return float(max(floor, med + z * MAD_TO_SIGMA * mad))
