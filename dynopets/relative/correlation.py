"""Spatially correlated point errors: session-level estimate and the sandwich information.

Nearby tracks share image evidence (overlapping LK windows, overlapping depth windows, smooth
low-texture regions), so their errors are correlated and ``A / s^2`` overstates the information of
an edge. Model, in whitened units (``Lam_k = L_k L_k^T``, ``u_k = L_k^T r_k / s``): the true pair
errors have ``Cov(u) = (theta_0 I + sum_m theta_m R_m) (x) I_3`` with ``R_m(k, l) = exp(-d_kl / ell_m)``
over the pixel distance of two tracks (``ell_m``: short, medium, object-wide), ``theta >= 0``.

**Estimation (absorption-aware moment matching).** The rigid fit absorbs the shared part of the
errors: the residuals are ``u_res = (I - P) u`` with ``P`` the hat matrix of the whitened
Jacobian, so ``E[u_res u_res^T] = (I - P) Cov(u) (I - P)``: far-apart residuals even anti-correlate.
Per edge (on at most ``max_points`` tracks) the observed sums of ``u_k . u_l / 3`` over the diagonal
and over pair-distance bins are recorded with their predictions under each basis matrix; the
session's ``theta`` is the non-negative least-squares fit of the pooled observations.

**Sandwich.** With ``U_k = w_k J_k^T L_k`` (so that the estimate's first-order error is
``-A^-1 sum_k U_k u_k s``)::

    B = s^2 ( (theta_0 + sum_m theta_m) sum_k U_k U_k^T + sum_m theta_m sum_{k != l} R_m(k, l) U_k U_l^T )
    Cov(xi) = A^-1 B A^-1,      info = A B^-1 A

which is ``A / s^2`` for ``theta = (1, 0, ...)`` and unit weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls
from scipy.spatial.distance import cdist

from dynopets.relative.information import normal_equations, residual_jacobian


@dataclass
class CorrelationMoments:
    """Per-edge sums (see the module docstring).

    Attributes
    ----------
    A : ndarray, shape (6, 6)
    s2 : float
    Bm : ndarray, shape (M + 1, 6, 6)
        ``sum_k U_k U_k^T`` and, per basis m, ``sum_{k != l} R_m(k, l) U_k U_l^T``.
    obs : ndarray, shape (nb + 1,)
        Observed ``sum |u_k|^2 / 3`` and pair-bin sums of ``u_k . u_l / 3`` (subsample).
    pred : ndarray, shape (nb + 1, M + 1)
        Their expectations under ``I`` and each ``R_m``, absorption by the fit included.
    """

    A: NDArray
    s2: float
    Bm: NDArray
    obs: NDArray
    pred: NDArray


def _bins(d: NDArray, edges_px: NDArray) -> NDArray:
    return np.clip(np.searchsorted(edges_px, d, side="right") - 1, 0, len(edges_px) - 1)


def correlation_moments(
    M: NDArray,
    p: NDArray,
    q: NDArray,
    Lam: NDArray,
    w: NDArray,
    s2: float,
    uv: NDArray,
    lengths_px: list[float],
    bin_edges_px: NDArray,
    max_points: int,
    rng: np.random.Generator,
) -> CorrelationMoments:
    """Sums of one edge for :func:`fit_theta` and :func:`sandwich_information`.

    Parameters
    ----------
    M : ndarray, shape (4, 4)
        The fitted ``M_ij``.
    p, q : ndarray, shape (n, 3)
        Inlier pairs.
    Lam : ndarray, shape (n, 3, 3)
        Residual information per pair.
    w : ndarray, shape (n,)
        IRLS weights.
    s2 : float
        Variance factor.
    uv : ndarray, shape (n, 2)
        Pixel positions of the inliers (frame j).
    lengths_px : list of float
        Decay lengths ``ell_m`` of the basis.
    bin_edges_px : ndarray, shape (nb,)
        Lower edges of the pair-distance bins (the last bin is open-ended), starting at 0.
    max_points : int
        Subsample size for the observed/predicted sums (cost ``O(n^2)``).
    rng : numpy Generator

    Returns
    -------
    moments : CorrelationMoments
    """
    n = len(p)
    A, _ = normal_equations(M, p, q, Lam, w)
    J = residual_jacobian(M, p)
    L = np.linalg.cholesky(Lam)
    r = p @ M[:3, :3].T + M[:3, 3] - q
    u = np.matmul(L.transpose(0, 2, 1), r[:, :, None])[:, :, 0] / np.sqrt(s2)  # L_k^T r_k / s
    JtL = np.matmul(J.transpose(0, 2, 1), L)  # (n, 6, 3) = J_k^T L_k
    U = w[:, None, None] * JtL
    D = cdist(uv, uv)
    ells = np.asarray(lengths_px, np.float64)
    Rs = np.exp(-D[None] / ells[:, None, None])  # (M, n, n): correlation bases R_m(k, l), diagonal 1
    Uf = U.transpose(1, 0, 2).reshape(6, 3 * n)
    B0 = Uf @ Uf.T
    Ua = np.ascontiguousarray(U.transpose(2, 1, 0))  # (3, 6, n)
    UR = (Ua.reshape(18, n) @ Rs).reshape(len(ells), 3, 6, n)
    Bm = np.concatenate([B0[None], (UR @ Ua.transpose(0, 2, 1)).sum(axis=1) - B0])  # k = l taken out
    # absorption-aware prediction (on a subsample when n is large): with the whitened Jacobian
    # Jw (3m x 6), H = Jw G^-1, G = Jw^T Jw, the residual covariance under K = R (x) I_3 is
    # (I - P) K (I - P), P = H Jw^T; only its 3x3 block traces are needed, all O(m^2)
    sub = np.arange(n) if n <= max_points else np.sort(rng.choice(n, max_points, replace=False))
    m = len(sub)
    Jw3 = np.sqrt(w[sub])[:, None, None] * JtL[sub].transpose(0, 2, 1)  # (m, 3, 6)
    Jf = Jw3.reshape(m, 18)
    G = Jw3.reshape(-1, 6).T @ Jw3.reshape(-1, 6)
    try:
        H3 = Jw3 @ np.linalg.inv(G)
    except np.linalg.LinAlgError:
        H3 = np.zeros_like(Jw3)
    Hf = H3.reshape(m, 18)
    full = m == n
    Ds = D if full else D[np.ix_(sub, sub)]
    nb = len(bin_edges_px)
    K = np.concatenate([np.eye(m)[None], Rs if full else np.exp(-Ds[None] / ells[:, None, None])])  # (nk, m, m)
    nk = len(K)
    S = Jf.T @ K  # (nk, 18, m): J_a^T R stacked over a
    HS = Hf @ S  # sum_a H_a J_a^T R
    Y = (S.reshape(nk, 3, 6, m) @ Jw3.transpose(1, 0, 2)).sum(axis=1)  # (nk, 6, 6) = sum_a J_a^T R J_a
    HYH = (H3[None] @ Y[:, None]).reshape(nk, m, 18) @ Hf.T  # sum_a H_a Y H_a^T
    us = u[sub]
    # the residual covariance's block traces are T = K - (HS + HS^T - HYH) / 3 per basis; only their
    # trace and pair-bin sums are needed, and those are linear with the bin of (k, l) that of (l, k): so
    # HS + HS^T sums as 2 HS, and the sum over pairs k < l is half that over the whole matrix without
    # its diagonal (d = 0: bin 0). One bincount for the observed u u^T and every basis.
    X = np.concatenate([(us @ us.T)[None], K - (2.0 * HS - HYH) / 3.0])  # obs, then pred per basis
    b = _bins(Ds.reshape(-1), bin_edges_px)
    sums = np.bincount((b[None] + nb * np.arange(nk + 1)[:, None]).reshape(-1), weights=X.reshape(-1),
                       minlength=nb * (nk + 1)).reshape(nk + 1, nb)
    diag = np.trace(X, axis1=1, axis2=2)
    sums[:, 0] -= diag
    tab = np.concatenate([diag[:, None], 0.5 * sums], axis=1)  # (nk + 1, nb + 1)
    obs = tab[0] / 3.0
    pred = tab[1:].T
    return CorrelationMoments(A=A, s2=float(s2), Bm=Bm, obs=obs, pred=pred)


def fit_theta(moments: list[CorrelationMoments]) -> NDArray:
    """Non-negative least-squares ``theta`` from the pooled observations of a session.

    Parameters
    ----------
    moments : list of CorrelationMoments

    Returns
    -------
    theta : ndarray, shape (M + 1,)
        ``theta_0`` (independent part) and one weight per basis; ``(1, 0, ...)`` without data.
    """
    if not moments:
        return np.array([1.0])
    obs = np.sum([m.obs for m in moments], axis=0)
    pred = np.sum([m.pred for m in moments], axis=0)
    theta, _ = nnls(pred, obs)
    if not np.isfinite(theta).all() or theta.sum() <= 0:
        theta = np.zeros(pred.shape[1])
        theta[0] = 1.0
    return theta


def sandwich_information(m: CorrelationMoments, theta: NDArray) -> NDArray:
    """``info = A B^-1 A`` (module docstring); ``A / s^2``-like fallback if ``B`` is not positive definite.

    Parameters
    ----------
    m : CorrelationMoments
    theta : ndarray, shape (M + 1,)

    Returns
    -------
    info : ndarray, shape (6, 6)
    """
    B = theta.sum() * m.Bm[0] + np.einsum("m,mij->ij", theta[1:], m.Bm[1:])
    B = m.s2 * 0.5 * (B + B.T)
    try:
        np.linalg.cholesky(B)
        info = m.A @ np.linalg.solve(B, m.A)
    except np.linalg.LinAlgError:
        return m.A / (m.s2 * max(theta.sum(), 1e-12))
    return 0.5 * (info + info.T)
