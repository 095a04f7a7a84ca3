"""Jacobian and information matrix of a 3D-3D registration, in the pose graph's tangent convention.

Measurement ``Z = inv(M)``, perturbed as GTSAM does, ``Z(xi) = Z @ exp(xi)``, ``xi = [omega, v]``
(local frame). Then ``M(xi) = inv(Z(xi)) = exp(-xi) @ M`` and the residual of point pair k,
``r_k(xi) = M(xi) p_k - q_k``, has the Jacobian at ``xi = 0`` (with ``y_k = R p_k + t``)::

    J_k = d r_k / d xi = [ [y_k]_x , -I_3 ]            (3 x 6)

since ``exp(-xi) y ~ y - omega x y - v = y + [y]_x omega - v``. With the point-pair covariance
``C_k = R Sp_k R^T + Sq_k`` (noise on both point sets) and weights ``w_k``, Gauss-Newton's normal
matrix is ``A = sum_k w_k J_k^T C_k^-1 J_k`` and the information of ``Z`` is ``A / s^2``, ``s^2`` being
the variance factor estimated from the inlier residuals, ``sum_k w_k r_k^T C_k^-1 r_k / (3 n - 6)``
(independent errors; spatially correlated errors: :mod:`dynopets.relative.correlation`).
The full derivation is in docs/relative.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dynopets.geometry.se3 import skew

#: median of the chi-square distribution with 3 degrees of freedom
CHI2_3_MEDIAN = 2.365973884375338


def point_information(R: NDArray, Sp: NDArray, Sq: NDArray) -> NDArray:
    """Inverse covariance of the residual ``R p + t - q`` of each pair.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
    Sp, Sq : ndarray, shape (n, 3, 3)
        Covariances of ``p_k`` (frame i) and ``q_k`` (frame j), m^2.

    Returns
    -------
    Lam : ndarray, shape (n, 3, 3)
    """
    C = R @ Sp @ R.T + Sq
    return inv_sym3(C)


def inv_sym3(C: NDArray) -> NDArray:
    """Inverses of symmetric 3x3 matrices by the adjugate (several times faster than ``np.linalg.inv``
    on many small matrices; the same to rounding for well-conditioned ones).

    Parameters
    ----------
    C : ndarray, shape (n, 3, 3)
        Symmetric positive definite (only the upper triangle is read).

    Returns
    -------
    Cinv : ndarray, shape (n, 3, 3)
    """
    F = C.reshape(-1, 9)
    # cofactors A, B, G, D, E, F (same products and differences as written out: d f - e e, c e - b f, ...)
    cof = F[:, _COF_L1] * F[:, _COF_L2] - F[:, _COF_R1] * F[:, _COF_R2]
    det = F[:, 0] * cof[:, 0] + F[:, 1] * cof[:, 1] + F[:, 2] * cof[:, 2]
    return (cof[:, _COF_SYM] / det[:, None]).reshape(-1, 3, 3)


# flat indices of a 3x3 (a b c / . d e / . . f = 0 1 2 / . 4 5 / . . 8): the six cofactors
# A = d f - e e, B = c e - b f, G = b e - c d, D = a f - c c, E = b c - a e, F = a d - b b
_COF_L1, _COF_L2 = np.array([4, 2, 1, 0, 1, 0]), np.array([8, 5, 5, 8, 2, 4])
_COF_R1, _COF_R2 = np.array([5, 1, 2, 2, 0, 1]), np.array([5, 8, 4, 2, 5, 1])
_COF_SYM = np.array([0, 1, 2, 1, 3, 4, 2, 4, 5])  # [A B G; B D E; G E F]


def mahalanobis2(r: NDArray, Lam: NDArray) -> NDArray:
    """``r_k^T Lam_k r_k`` per row, shape (n,), for ``r`` (n, 3) and ``Lam`` (n, 3, 3)."""
    return np.einsum("ni,ni->n", np.matmul(Lam, r[:, :, None])[:, :, 0], r)


def residual_jacobian(M: NDArray, p: NDArray) -> NDArray:
    """Jacobian of ``r_k = exp(-xi) M p_k - q_k`` with respect to ``xi = [omega, v]`` at 0.

    Parameters
    ----------
    M : ndarray, shape (4, 4)
    p : ndarray, shape (n, 3)

    Returns
    -------
    J : ndarray, shape (n, 3, 6)
    """
    return jacobian_at(p @ M[:3, :3].T + M[:3, 3])


#: flat positions in a 3 x 6 ``J_k`` of ``[y]_x`` (from ``y[_SKEW_SRC] * _SKEW_SIGN``) and of ``-I``
_SKEW_POS = np.array([1, 2, 6, 8, 12, 13])
_SKEW_SRC = np.array([2, 1, 2, 0, 1, 0])
_SKEW_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])
_MINUS_I_POS = np.array([3, 10, 17])


def jacobian_at(y: NDArray) -> NDArray:
    """``J_k = [[y_k]_x, -I_3]`` for the transformed points ``y_k = R p_k + t``, shape (n, 3, 6)."""
    J = np.zeros((len(y), 18))
    J[:, _SKEW_POS] = y[:, _SKEW_SRC] * _SKEW_SIGN
    J[:, _MINUS_I_POS] = -1.0
    return J.reshape(-1, 3, 6)


def normal_equations(M: NDArray, p: NDArray, q: NDArray, Lam: NDArray, w: NDArray) -> tuple[NDArray, NDArray]:
    """Gauss-Newton normal matrix and gradient, ``A = sum w J^T Lam J``, ``b = sum w J^T Lam r``.

    Parameters
    ----------
    M : ndarray, shape (4, 4)
    p, q : ndarray, shape (n, 3)
    Lam : ndarray, shape (n, 3, 3)
        Residual information per pair.
    w : ndarray, shape (n,)
        IRLS weights.

    Returns
    -------
    A : ndarray, shape (6, 6)
    b : ndarray, shape (6,)
    """
    y = p @ M[:3, :3].T + M[:3, 3]
    return normal_equations_at(y, y - q, Lam, w)


def normal_equations_at(y: NDArray, r: NDArray, Lam: NDArray, w: NDArray) -> tuple[NDArray, NDArray]:
    """:func:`normal_equations` from the transformed points ``y = R p + t`` (n, 3) and residuals ``r = y - q``."""
    J = jacobian_at(y)
    WLJ = (w[:, None, None] * np.matmul(Lam, J)).reshape(-1, 6)  # (3 n, 6): w_k Lam_k J_k stacked
    A = J.reshape(-1, 6).T @ WLJ
    b = WLJ.T @ r.reshape(-1)
    return 0.5 * (A + A.T), b


def median(x: NDArray) -> float:
    """``np.median`` of a 1-D array (the same value, bit for bit), without its generality's overhead."""
    n = len(x)
    if n == 0 or not np.isfinite(x).all():
        return float(np.median(x))
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, [k - 1, k])
    return float((part[k - 1] + part[k]) / 2.0)
