"""Forward EKF pass and Rauch-Tung-Striebel backward pass on the manifold.

The RTS gain is the paper's ``G_k = P_k|k F_k+1^T P_k+1|k^-1`` with the
*predicted* covariance (Rauch, Tung, Striebel 1965; Sarkka, "Bayesian Filtering
and Smoothing", 2013, thm. 8.2). On the manifold every covariance lives in the
tangent space at its own mean, so the backward step is

1. ``D = x_s,k+1 (-) x_k+1|k`` (the smoothed correction, in the tangent at the prediction);
2. ``P_s,k+1`` is moved into that tangent with ``A = blockdiag(Jr^-1(D_theta), I)``;
3. ``c = G_k D``, ``P = P_k|k + G_k (A P_s,k+1 A^T - P_k+1|k) G_k^T``;
4. ``x_s,k = x_k|k (+) c`` and ``P_s,k = B P B^T`` with ``B = blockdiag(Jr(c_theta), I)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dynopets.absolute.ekf import Noise, State, innovation_d2, jr, jr_inv, log3, predict, residual, update
from dynopets.absolute.symmetry import SymmetryGroup

Array = NDArray[np.float64]


@dataclass
class FilterRun:
    """Everything the backward pass needs; arrays have length N (frames).

    ``Xf``/``Pf`` are filtered, ``Xp``/``Pp`` predicted (``Xp[0]`` is the prior),
    ``F[k]`` maps the tangent at ``Xf[k-1]`` to that at ``Xp[k]``. ``d2`` is the
    innovation's squared Mahalanobis distance (NaN where no measurement was
    tested), ``accepted`` marks the measurements used, ``Tz`` the measurements
    after the symmetry remap and ``turned_deg`` how far the remap turned them.
    """

    Xf: list[State]
    Pf: Array
    Xp: list[State]
    Pp: Array
    F: Array
    d2: Array
    accepted: NDArray[np.bool_]
    Tz: Array
    turned_deg: Array


def measured_pose(x: State) -> Array:
    """The pose the estimator is expected to report, ``(R Exp(b_theta), p + b_p)``, shape (4, 4)."""
    T = np.eye(4)
    if x.b is None:
        T[:3, :3], T[:3, 3] = x.R, x.p
    else:
        from dynopets.absolute.ekf import exp3

        T[:3, :3], T[:3, 3] = x.R @ exp3(x.b[0:3]), x.p + x.b[3:6]
    return T


def poses_of(X: list[State]) -> Array:
    """Stack states into ``T_o2c`` matrices, shape (N, 4, 4)."""
    T = np.zeros((len(X), 4, 4))
    for i, x in enumerate(X):
        T[i, :3, :3] = x.R
        T[i, :3, 3] = x.p
        T[i, 3, 3] = 1.0
    return T


def velocities_of(X: list[State]) -> Array:
    """Stack ``[w (body), v (camera)]``, shape (N, 6)."""
    return np.array([np.concatenate([x.w, x.v]) for x in X]).reshape(len(X), 6)


def run_filter(
    t: Array,
    T_z: Array,
    Rm: Array,
    use: NDArray[np.bool_],
    x0: State,
    P0: Array,
    nm: Noise,
    gate: float | None = None,
    sym: SymmetryGroup | None = None,
    sym_gate: float = 0.0,
) -> FilterRun:
    """Forward error-state EKF over all frames.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Strictly increasing timestamps (s); gaps (dropped frames) are real ``dt``.
    T_z : ndarray, shape (N, 4, 4)
        Measured ``T_o2c`` (anything where ``use`` is False).
    Rm : ndarray, shape (N, 6, 6)
        Measurement covariance of ``[dtheta (body), dp (camera)]``.
    use : ndarray of bool, shape (N,)
        Measurements to consider.
    x0, P0 : State, ndarray (n, n)
        Prior at ``t[0]`` (``n = nm.dim``).
    nm : Noise
        Process noise and the optional correlated-error model.
    gate : float, optional
        Reject a measurement whose innovation ``d2`` exceeds this (chi-square, 6 dof).
    sym : SymmetryGroup, optional
        A measurement whose innovation ``d2`` exceeds ``sym_gate`` is replaced by its
        symmetry-equivalent pose nearest the prediction (if that is nearer). The
        measurement is kept as it is otherwise, so that an estimator's meaningful
        rotation about a continuous symmetry axis (texture) is not thrown away.
    sym_gate : float
        Chi-square threshold of that test (0 = always take the nearest equivalent).

    Returns
    -------
    run : FilterRun
    """
    n = len(t)
    Xf: list[State] = []
    Xp: list[State] = []
    m = nm.dim
    Pf = np.zeros((n, m, m))
    Pp = np.zeros((n, m, m))
    F = np.tile(np.eye(m), (n, 1, 1))
    d2 = np.full(n, np.nan)
    acc = np.zeros(n, bool)
    Tz = T_z.copy()
    turned = np.zeros(n)
    x, P = x0.copy(), P0.copy()
    for k in range(n):
        if k > 0:
            x, P, F[k] = predict(x, P, float(t[k] - t[k - 1]), nm)
        Xp.append(x)
        Pp[k] = P
        if use[k]:
            y, H = residual(x, T_z[k, :3, :3], T_z[k, :3, 3])
            d2[k], S = innovation_d2(P, y, H, Rm[k])
            if sym is not None and not sym.trivial and d2[k] > sym_gate:
                # the measurement as it is disagrees with the prediction: try its symmetry equivalents
                Tm, tr = sym.nearest_one(T_z[k], measured_pose(x), np.linalg.inv(S))
                ym, Hm = residual(x, Tm[:3, :3], Tm[:3, 3])
                d2m, Sm = innovation_d2(P, ym, Hm, Rm[k])
                if d2m < d2[k]:
                    Tz[k], turned[k], y, H, d2[k], S = Tm, tr, ym, Hm, d2m, Sm
            if gate is None or d2[k] <= gate:
                x, P = update(x, P, y, H, Rm[k], S)
                acc[k] = True
        Xf.append(x)
        Pf[k] = P
    return FilterRun(Xf, Pf, Xp, Pp, F, d2, acc, Tz, turned)


def rts(run: FilterRun) -> tuple[list[State], Array, Array]:
    """Rauch-Tung-Striebel backward pass (see the module docstring).

    Returns
    -------
    Xs : list of State, length N
    Ps : ndarray, shape (N, n, n)
        Smoothed covariances, each in the tangent at its own smoothed mean (n = 12 or 18).
    Pc : ndarray, shape (N - 1, n, n)
        Smoothed cross-covariances ``Cov(e_k, e_k+1)`` of consecutive states, each error in
        the tangent at its own smoothed mean: ``B_k G_k A_k+1 Ps_k+1`` (Sarkka 2013, eq. 8.31,
        ``Cov = G_k P_s,k+1``, moved into the smoothed tangents with the steps' ``A`` and ``B``).
    """
    n = len(run.Xf)
    m = run.Pf.shape[1]
    Xs: list[State] = [None] * n  # type: ignore[list-item]
    Ps = np.zeros((n, m, m))
    Pc = np.zeros((max(n - 1, 0), m, m))
    Xs[-1], Ps[-1] = run.Xf[-1], run.Pf[-1]
    for k in range(n - 2, -1, -1):
        xp, xs1 = run.Xp[k + 1], Xs[k + 1]
        D = xs1.boxminus(xp)
        A = np.eye(m)
        A[0:3, 0:3] = jr_inv(D[0:3])
        Ps1 = A @ Ps[k + 1] @ A.T
        # G = Pf F^T Pp^-1  <=>  G^T = Pp^-1 F Pf   (Pp, Pf symmetric)
        G = np.linalg.solve(run.Pp[k + 1], run.F[k + 1] @ run.Pf[k]).T
        c = G @ D
        P = run.Pf[k] + G @ (Ps1 - run.Pp[k + 1]) @ G.T
        B = np.eye(m)
        B[0:3, 0:3] = jr(c[0:3])
        P = B @ P @ B.T
        Xs[k] = run.Xf[k].boxplus(c)
        Ps[k] = 0.5 * (P + P.T)
        Pc[k] = B @ G @ A @ Ps[k + 1]
    return Xs, Ps, Pc


def residuals_to(X: list[State], T_z: Array) -> tuple[Array, Array]:
    """Measurement residuals and Jacobians (:func:`dynopets.absolute.ekf.residual`) for all frames.

    Returns
    -------
    y : ndarray, shape (N, 6)
        NaN rows where ``T_z`` is NaN.
    H : ndarray, shape (N, 6, n)
    """
    n = len(X)
    m = 12 if X[0].b is None else 18
    y = np.full((n, 6), np.nan)
    Hs = np.zeros((n, 6, m))
    for k, x in enumerate(X):
        if np.isfinite(T_z[k, 0, 0]):
            y[k], Hs[k] = residual(x, T_z[k, :3, :3], T_z[k, :3, 3])
    return y, Hs


__all__ = ["FilterRun", "run_filter", "rts", "poses_of", "measured_pose", "velocities_of", "residuals_to", "log3"]
