"""How precisely the relative chain carries a neighbour's pose to frame i (the chain criterion's predictors).

The chain criterion (:func:`dynopets.fusion.residuals.chain_disagreement`) predicts frame i's absolute pose
from each neighbour k's absolute pose carried along the relative-only trajectory. That prediction is only as
good as the relative edges between i and k. Where the point tracks constrain a direction weakly (the object
leaving the view, few or nearly collinear tracks), the edges' information says so, and the chain's
disagreement in that direction is noise, not evidence against frame i's absolute pose. Using it anyway blames
correct absolute poses, which are then down-weighted and replaced by the weak chain.

:func:`chain_precision` computes, for every frame i and neighbour row k in ``|k - i| <= window``, the standard
deviation of the chain prediction (rotation about the object origin, deg; translation of the object origin,
mm; the largest over directions), from the relative edges' information alone:

* the local subgraph of the window's frames (edges with both ends inside; leaving out the outside edges only
  loses information, so the figure is conservative), linearised at the relative-only solution. For GTSAM's
  between-factor error ``e = Log(inv(Z) inv(X_a) X_b)`` with ``X -> X exp(delta)``,
  ``e ~ e0 + delta_b - Ad(inv(X_a) X_b)^-1 delta_a`` (first order), so the Jacobians are
  ``J_a = -Ad(inv(X_b) X_a)`` and ``J_b = I``, and ``H = sum J^T L J``;
* gauge: frame i is held fixed (its block removed), so ``inv(H_reduced)``'s block k is the covariance of
  ``delta_k`` *relative to frame i* (a tiny ``gauge_eps`` on the diagonal keeps frames that no edge inside the
  window reaches finite, with standard deviations of ~1/sqrt(eps), i.e. unusable);
* the prediction ``X_abs_k inv(X_rel_k) X_rel_i`` then moves by ``-Ad(inv(X_rel_i) X_rel_k) delta_k`` in frame
  i's node tangent; the node tangent of ``X = T_c2o`` maps to the object-frame right perturbation of
  ``T_o2c`` by ``eta = -Ad(X_i) delta`` (docs/fusion.md, information frames).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dynopets.fusion.config import ReliabilityParams
from dynopets.geometry.se3 import adjoint, inv_T


def _edge_blocks(X: NDArray[np.float64], pa: NDArray[np.int64], pb: NDArray[np.int64], L: NDArray[np.float64]):
    """Hessian blocks of every edge: (E, 6, 6) each for aa, ab, ba, bb."""
    Ja = -adjoint(inv_T(X[pb]) @ X[pa])
    JaT = np.swapaxes(Ja, 1, 2)
    return JaT @ L @ Ja, JaT @ L, L @ Ja, L


def chain_precision(
    X_rel: NDArray[np.float64], pa: NDArray[np.int64], pb: NDArray[np.int64], info: NDArray[np.float64],
    used: NDArray[np.bool_], window: int, block: int = 16, gauge_eps: float = 1e-3,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Standard deviation of the chain prediction of frame i by each neighbour row k.

    Parameters
    ----------
    X_rel : ndarray, shape (N, 4, 4)
        Relative-only solution as node values ``T_c2o`` (rows = nodes).
    pa, pb : ndarray of int, shape (E,)
        Row of each edge's endpoints (accepted edges).
    info : ndarray, shape (E, 6, 6)
        Edge information, ``[omega, v]`` local tangent of ``Z``.
    used : ndarray of bool, shape (N,)
        Rows in at least one edge (others get infinite deviations).
    window : int
        Neighbour rows each side, as in :func:`dynopets.fusion.residuals.chain_disagreement`.
    block : int
        Frames i sharing one local system (rows ``b - window .. b + block + window``).
    gauge_eps : float
        Diagonal of rows no edge of the local system reaches (keeps the system invertible).

    Returns
    -------
    sigma_deg, sigma_mm : ndarray, shape (N, 2 * window)
        Largest standard deviation over directions of the predicted rotation (about the object origin, deg)
        and translation (object origin, mm), neighbours ordered ``i-w .. i-1, i+1 .. i+w`` (the order of
        ``residuals._windows``); ``inf`` for rows out of range, without edges, or not linked to frame i by
        edges inside the local system.
    """
    from threadpoolctl import threadpool_limits

    # the many small dense inverses are fastest single-threaded (BLAS threads contend on a loaded machine)
    with threadpool_limits(1, user_api="blas"):
        return _chain_precision(X_rel, pa, pb, info, used, window, block, gauge_eps)


def _chain_precision(X_rel, pa, pb, info, used, window, block, gauge_eps):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n, w = len(X_rel), int(window)
    sig_deg = np.full((n, 2 * w), np.inf)
    sig_mm = np.full((n, 2 * w), np.inf)
    if len(pa) == 0 or n == 0:
        return sig_deg, sig_mm
    blocks = _edge_blocks(X_rel, pa, pb, info)
    off = np.concatenate([np.arange(-w, 0), np.arange(1, w + 1)])
    r6 = np.arange(6)
    for b0 in range(0, n, block):
        lo, hi = max(0, b0 - w), min(n, b0 + block + w)
        m = hi - lo
        sel = np.flatnonzero((np.minimum(pa, pb) >= lo) & (np.maximum(pa, pb) < hi))
        la, lb = pa[sel] - lo, pb[sel] - lo
        M = 6 * m
        H = np.zeros(M * M)
        for blk, (ra, rb) in zip(blocks, ((la, la), (la, lb), (lb, la), (lb, lb))):
            flat = (6 * ra[:, None, None] + r6[None, :, None]) * M + 6 * rb[:, None, None] + r6[None, None, :]
            H += np.bincount(flat.ravel(), weights=blk[sel].ravel(), minlength=M * M)
        H = H.reshape(M, M)
        _, lab = connected_components(coo_matrix((np.ones(len(sel)), (la, lb)), shape=(m, m)), directed=False)
        deg = np.bincount(np.r_[la, lb], minlength=m)
        lab[deg == 0] = -1
        _, first = np.unique(np.where(lab >= 0, lab, -1), return_index=True)
        gauge = [g for g in first if lab[g] >= 0]  # one fixed node per local component
        free = np.ones(M, bool)
        for g in gauge:
            free[6 * g:6 * g + 6] = False
        H[np.arange(M), np.arange(M)] += np.where(np.repeat(deg == 0, 6), gauge_eps, 0.0)
        C = np.zeros((M, M))
        fi = np.flatnonzero(free)
        C[np.ix_(fi, fi)] = np.linalg.inv(0.5 * (H[np.ix_(fi, fi)] + H[np.ix_(fi, fi)].T))
        rows = np.arange(b0, min(n, b0 + block))
        for q, d in enumerate(off):
            k = rows + d
            ok = (k >= lo) & (k < hi)
            ii, kk = rows[ok], k[ok]
            li, lk = ii - lo, kk - lo
            ok2 = used[ii] & used[kk] & (lab[li] == lab[lk]) & (lab[li] >= 0)
            ii, kk, li, lk = ii[ok2], kk[ok2], li[ok2], lk[ok2]
            if len(ii) == 0:
                continue
            bi, bk = 6 * li[:, None] + r6, 6 * lk[:, None] + r6
            Cii = C[bi[:, :, None], bi[:, None, :]]
            Ckk = C[bk[:, :, None], bk[:, None, :]]
            Cik = C[bi[:, :, None], bk[:, None, :]]
            A = adjoint(inv_T(X_rel[ii]) @ X_rel[kk])  # tangent of inv(X_k) X_i: delta_i - A delta_k
            AT = np.swapaxes(A, 1, 2)
            S = Cii - Cik @ AT - A @ np.swapaxes(Cik, 1, 2) + A @ Ckk @ AT
            B = adjoint(X_rel[ii])  # node tangent -> object-frame right perturbation (eta = -Ad(X) delta)
            S = B @ S @ np.swapaxes(B, 1, 2)
            ev_r = np.linalg.eigvalsh(0.5 * (S[:, :3, :3] + np.swapaxes(S[:, :3, :3], 1, 2)))[:, -1]
            ev_t = np.linalg.eigvalsh(0.5 * (S[:, 3:, 3:] + np.swapaxes(S[:, 3:, 3:], 1, 2)))[:, -1]
            sig_deg[ii, q] = np.degrees(np.sqrt(np.maximum(ev_r, 0.0)))
            sig_mm[ii, q] = np.sqrt(np.maximum(ev_t, 0.0)) * 1e3
    return sig_deg, sig_mm


def chain_sigmas(
    frames: NDArray[np.int64], T_o2c_rel: NDArray[np.float64], comp: NDArray[np.int64], ei: NDArray[np.int64],
    ej: NDArray[np.int64], Z: NDArray[np.float64], info: NDArray[np.float64], rp: ReliabilityParams,
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Chain-prediction deviations (deg, mm) per frame and neighbour, or None when ``chain_sigma_z`` is 0.

    See :func:`dynopets.fusion.precision.chain_precision`; shapes (N, 2 * chain_window). The deviations are
    scaled by :func:`unit_weight_sigma` of the relative-only adjustment (at least 1), which corrects an
    over-confident information.
    """
    if rp.chain_sigma_z <= 0 or len(ei) == 0:
        return None
    pa, pb = np.searchsorted(frames, ei), np.searchsorted(frames, ej)
    X = inv_T(T_o2c_rel)
    sd, sm = chain_precision(X, pa, pb, info, comp >= 0, rp.chain_window)
    used = comp >= 0
    s0 = unit_weight_sigma(X, pa, pb, Z, info, int(used.sum()), int(len(np.unique(comp[used]))))
    return sd * s0, sm * s0


def unit_weight_sigma(X: NDArray[np.float64], pa: NDArray[np.int64], pb: NDArray[np.int64], Z: NDArray[np.float64],
                      info: NDArray[np.float64], n_used: int, n_comp: int) -> float:
    """Robust a-posteriori standard deviation of unit weight of the relative-only adjustment.

    ``s0^2 = median(r_e^T L_e r_e) / (5.348 * redundancy)`` with ``r_e = Log(inv(Z) inv(X_a) X_b)`` the edge
    residuals at the solution (GTSAM's between error), 5.348 the median of a chi-square with 6 degrees of
    freedom, and the mean redundancy ``1 - (n_used - n_comp) / E`` (unknowns minus gauges over observations,
    in 6-vectors). About 1 when the information is consistent with the edges' scatter; the median keeps a few
    wrong edges from inflating it. Never below 1: residuals smaller than the information predicts can mean an
    under-confident information, but also errors shared by neighbouring edges (edges built from the same
    point tracks; on the simulator sessions s0 is 0.33-0.42 although the edges' errors against the truth
    match their information), which redundancy cannot reveal. Only an over-confidence is corrected. 1
    without redundancy.
    """
    from dynopets.geometry.se3 import se3_log

    E = len(pa)
    red = 1.0 - (n_used - n_comp) / max(E, 1)
    if E == 0 or red <= 1e-3:
        return 1.0
    r = se3_log(inv_T(Z) @ inv_T(X[pa]) @ X[pb])
    w2 = np.einsum("ni,nij,nj->n", r, info, r)
    return float(max(1.0, np.sqrt(max(float(np.median(w2)), 0.0) / (5.348 * red))))


def chain_thresholds(s, thr, rp: ReliabilityParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-frame chain thresholds ``sqrt(thr^2 + z^2 max(0, sigma_i^2 - sigma_typ^2))`` (mm, deg), shape (N,).

    ``thr`` (the session's robust threshold) covers the typical absolute noise and the typical chain noise,
    whose deviation is ``sigma_typ`` (the median of the frames' chain deviations). A frame whose predictors
    reach it through a chain less precise than that (``sigma_i``, the median over its predictors) needs a
    correspondingly larger disagreement before it is blamed: only the excess variance widens the threshold,
    so a uniform scale error of the edges' information (e.g. an isotropic 1e2) does not change detection.
    ``z`` is ``chain_sigma_z``.
    """
    import warnings

    out = []
    for base, sig in ((thr.chain_mm, s.chain_sigma_mm), (thr.chain_deg, s.chain_sigma_deg)):
        b = np.full(len(s.chain_mm), base)
        if sig is not None and rp.chain_sigma_z > 0 and np.isfinite(sig).any():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                typ = float(np.nanmedian(sig))
            excess = np.maximum(np.nan_to_num(sig, nan=typ) ** 2 - typ**2, 0.0)
            b = np.sqrt(b**2 + rp.chain_sigma_z**2 * excess)
        out.append(b)
    return out[0], out[1]
