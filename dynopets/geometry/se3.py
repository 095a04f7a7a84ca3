"""SE(3) and SO(3) maps in GTSAM's convention.

Tangent vectors are ``xi = [omega (3), v (3)]`` (rotation first), in the local
(body) frame: ``T_perturbed = T @ se3_exp(xi)``. This matches ``gtsam.Pose3``'s
``Expmap``/``Logmap``/``AdjointMap`` so information matrices can be handed to
GTSAM unchanged. Functions accept a single pose ``(4, 4)`` or a batch
``(N, 4, 4)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dynopets.geometry.quat import matrix_to_quat_xyzw, quat_xyzw_to_matrix


class GeometryError(ValueError):
    """Invalid geometric input (NaN, non-orthonormal rotation, bad shape)."""


def skew(w: ArrayLike) -> NDArray[np.float64]:
    """Skew-symmetric matrix of vector(s).

    Parameters
    ----------
    w : array-like, shape (3,) or (N, 3)

    Returns
    -------
    W : ndarray, shape (3, 3) or (N, 3, 3)
        ``W @ x == cross(w, x)``.
    """
    w = np.asarray(w, dtype=np.float64)
    W = np.zeros(w.shape[:-1] + (3, 3))
    W[..., 0, 1], W[..., 0, 2] = -w[..., 2], w[..., 1]
    W[..., 1, 0], W[..., 1, 2] = w[..., 2], -w[..., 0]
    W[..., 2, 0], W[..., 2, 1] = -w[..., 1], w[..., 0]
    return W


def make_T(R: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Assemble homogeneous transform(s).

    Parameters
    ----------
    R : array-like, shape (3, 3) or (N, 3, 3)
    t : array-like, shape (3,) or (N, 3)

    Returns
    -------
    T : ndarray, shape (4, 4) or (N, 4, 4)
    """
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def inv_T(T: ArrayLike) -> NDArray[np.float64]:
    """Inverse of rigid transform(s), exact for orthonormal ``R``.

    Parameters
    ----------
    T : array-like, shape (4, 4) or (N, 4, 4)

    Returns
    -------
    T_inv : ndarray, same shape
    """
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    t = T[..., :3, 3]
    return make_T(Rt, -np.einsum("...ij,...j->...i", Rt, t))


def so3_exp(w: ArrayLike) -> NDArray[np.float64]:
    """Rodrigues exponential.

    Parameters
    ----------
    w : array-like, shape (3,) or (N, 3)
        Rotation vector(s), radians.

    Returns
    -------
    R : ndarray, shape (3, 3) or (N, 3, 3)
    """
    w = np.asarray(w, dtype=np.float64)
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    W = skew(w)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    A = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    B = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    eye = np.broadcast_to(np.eye(3), W.shape)
    return eye + A * W + B * (W @ W)


def so3_log(R: ArrayLike) -> NDArray[np.float64]:
    """Logarithm of rotation matrices, robust near 0 and pi.

    Parameters
    ----------
    R : array-like, shape (3, 3) or (N, 3, 3)

    Returns
    -------
    w : ndarray, shape (3,) or (N, 3)
        Rotation vector(s) with norm in [0, pi].
    """
    R = np.asarray(R, dtype=np.float64)
    q = matrix_to_quat_xyzw(R)  # w >= 0
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 3])
    small = s < 1e-12
    scale = np.where(small, 2.0, angle / np.where(small, 1.0, s))
    return v * scale[..., None]


def _left_jacobian_so3(w: NDArray[np.float64]) -> NDArray[np.float64]:
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    W = skew(w)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    B = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    C = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    eye = np.broadcast_to(np.eye(3), W.shape)
    return eye + B * W + C * (W @ W)


def se3_exp(xi: ArrayLike) -> NDArray[np.float64]:
    """SE(3) exponential, GTSAM ``Pose3.Expmap`` convention.

    Parameters
    ----------
    xi : array-like, shape (6,) or (N, 6)
        ``[omega, v]``; radians and metres.

    Returns
    -------
    T : ndarray, shape (4, 4) or (N, 4, 4)
    """
    xi = np.asarray(xi, dtype=np.float64)
    if xi.shape == (6,):
        return _se3_exp_one(xi)
    w, v = xi[..., :3], xi[..., 3:]
    R = so3_exp(w)
    t = np.einsum("...ij,...j->...i", _left_jacobian_so3(w), v)
    return make_T(R, t)


def _se3_exp_one(xi: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`se3_exp` of one ``(6,)`` vector: the same floating-point results as the batched path
    (bit-identical, tested) without its broadcasting and branch masks, which cost 80 us a call.
    Gauss-Newton loops call it once per iteration."""
    w, v = xi[:3], xi[3:]
    th = np.linalg.norm(w, axis=-1)
    th2 = th * th  # what ``th**2`` gives on arrays (a scalar's ``**2`` goes through pow and may round differently)
    W = skew(w)
    WW = W @ W
    eye = np.eye(3)
    if th < 1e-8:
        A, B = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        A, B = np.sin(th) / th, (1.0 - np.cos(th)) / th2
    if th < 1e-6:
        B2, C = 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    else:  # the cube on a 0-d array: numpy's array power loop, as the batched path (a scalar's differs)
        B2, C = (1.0 - np.cos(th)) / th2, (th - np.sin(th)) / np.power(np.asarray(th), 3)
    T = np.zeros((4, 4))
    T[:3, :3] = eye + A * W + B * WW
    T[:3, 3] = np.einsum("...ij,...j->...i", eye + B2 * W + C * WW, v)
    T[3, 3] = 1.0
    return T


def se3_log(T: ArrayLike) -> NDArray[np.float64]:
    """SE(3) logarithm, GTSAM ``Pose3.Logmap`` convention.

    Parameters
    ----------
    T : array-like, shape (4, 4) or (N, 4, 4)

    Returns
    -------
    xi : ndarray, shape (6,) or (N, 6)
        ``[omega, v]``.
    """
    T = np.asarray(T, dtype=np.float64)
    w = so3_log(T[..., :3, :3])
    J = _left_jacobian_so3(w)
    v = np.linalg.solve(J, T[..., :3, 3][..., None])[..., 0]
    return np.concatenate([w, v], axis=-1)


def adjoint(T: ArrayLike) -> NDArray[np.float64]:
    """Adjoint of SE(3) in ``[omega, v]`` order (as ``gtsam.Pose3.AdjointMap``).

    ``T @ exp(xi) @ inv(T) == exp(adjoint(T) @ xi)``.

    Parameters
    ----------
    T : array-like, shape (4, 4) or (N, 4, 4)

    Returns
    -------
    Ad : ndarray, shape (6, 6) or (N, 6, 6)
    """
    T = np.asarray(T, dtype=np.float64)
    R, t = T[..., :3, :3], T[..., :3, 3]
    Ad = np.zeros(T.shape[:-2] + (6, 6))
    Ad[..., :3, :3] = R
    Ad[..., 3:, 3:] = R
    Ad[..., 3:, :3] = skew(t) @ R
    return Ad


def rot_angle_deg(R: ArrayLike) -> NDArray[np.float64] | float:
    """Rotation angle of rotation matrices, degrees.

    Parameters
    ----------
    R : array-like, shape (3, 3) or (N, 3, 3)

    Returns
    -------
    angle : float or ndarray, shape (N,)
    """
    R = np.asarray(R, dtype=np.float64)
    ang = np.degrees(np.linalg.norm(so3_log(R), axis=-1))
    return float(ang) if np.ndim(ang) == 0 else ang


def trans_dist(T_a: ArrayLike, T_b: ArrayLike) -> NDArray[np.float64] | float:
    """Euclidean distance between the translations of two transforms (metres).

    Parameters
    ----------
    T_a, T_b : array-like, shape (4, 4) or (N, 4, 4)

    Returns
    -------
    d : float or ndarray, shape (N,)
    """
    d = np.linalg.norm(np.asarray(T_a)[..., :3, 3] - np.asarray(T_b)[..., :3, 3], axis=-1)
    return float(d) if np.ndim(d) == 0 else d


def is_rotation(R: ArrayLike, tol: float = 1e-6) -> NDArray[np.bool_] | bool:
    """Whether matrices are proper rotations (orthonormal, det +1) within ``tol``.

    Parameters
    ----------
    R : array-like, shape (3, 3) or (N, 3, 3)
    tol : float

    Returns
    -------
    ok : bool or ndarray of bool, shape (N,)
    """
    R = np.asarray(R, dtype=np.float64)
    eye = np.eye(3)
    orth = np.abs(np.swapaxes(R, -1, -2) @ R - eye).max(axis=(-1, -2)) < tol
    det = np.abs(np.linalg.det(R) - 1.0) < tol
    ok = orth & det & np.isfinite(R).all(axis=(-1, -2))
    return bool(ok) if np.ndim(ok) == 0 else ok


def check_poses(T: ArrayLike, what: str = "poses", tol: float = 1e-5) -> NDArray[np.float64]:
    """Validate a batch of homogeneous transforms; raise naming the bad index.

    Parameters
    ----------
    T : array-like, shape (N, 4, 4)
    what : str
        Name used in the error message (a file name, for instance).
    tol : float
        Orthonormality tolerance.

    Returns
    -------
    T : ndarray, shape (N, 4, 4)

    Raises
    ------
    GeometryError
        On NaN/inf, non-orthonormal rotation or a bad last row.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise GeometryError(f"{what}: expected shape (N, 4, 4), got {T.shape}")
    finite = np.isfinite(T).all(axis=(1, 2))
    if not finite.all():
        i = int(np.argmin(finite))
        raise GeometryError(f"{what}: pose {i} contains NaN or inf")
    ok = is_rotation(T[:, :3, :3], tol)
    ok = np.atleast_1d(ok)
    if not ok.all():
        i = int(np.argmin(ok))
        raise GeometryError(f"{what}: pose {i} has a non-orthonormal rotation (tolerance {tol})")
    last = np.abs(T[:, 3, :] - np.array([0, 0, 0, 1.0])).max(axis=1) > 1e-9
    if last.any():
        i = int(np.argmax(last))
        raise GeometryError(f"{what}: pose {i} last row is not [0 0 0 1]")
    return T


def pose_to_tum_row(T: ArrayLike) -> NDArray[np.float64]:
    """Transforms to ``tx ty tz qx qy qz qw`` rows.

    Parameters
    ----------
    T : array-like, shape (4, 4) or (N, 4, 4)

    Returns
    -------
    row : ndarray, shape (7,) or (N, 7)
    """
    T = np.asarray(T, dtype=np.float64)
    return np.concatenate([T[..., :3, 3], matrix_to_quat_xyzw(T[..., :3, :3])], axis=-1)


def tum_row_to_pose(row: ArrayLike) -> NDArray[np.float64]:
    """``tx ty tz qx qy qz qw`` rows to transforms.

    Parameters
    ----------
    row : array-like, shape (7,) or (N, 7)

    Returns
    -------
    T : ndarray, shape (4, 4) or (N, 4, 4)
    """
    row = np.asarray(row, dtype=np.float64)
    return make_T(quat_xyzw_to_matrix(row[..., 3:7]), row[..., :3])
