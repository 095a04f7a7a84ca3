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
