"""Motion edges: the smoother's own frame-to-frame motion as between-factors.

The smoothed absolute poses' errors are strongly correlated from one frame to the next (the RTS
smoother's cross-covariances), so their *increments* are known much better than two independent
priors of the same marginal covariance say (``tests/test_absolute_smoother.py``: NEES of the
increments 6.0 with the cross terms, 1.0-2.3 without them). A between-factor per pair of consecutive
frames carries that: ``Z_k = T_k @ inv(T_k+1)`` (the fusion's ``inv(X_k) @ X_k+1``) with the information
``inv(Cov(delta_k))`` of :func:`dynopets.absolute.smoother.motion_covariance`. Without them the relative
edges' noise (0.3-0.6 deg per edge on the simulator) enters the fused frame-to-frame rotation unopposed.

:func:`fuse` uses a motion edge only while each end is ``reliable`` or was judged by the smoother alone
(its refined pose there is the motion model's interpolation): where the mask flags, an override or the
automatic checks down-weight a prior, the smoother may have followed a wrong measurement, and so may its
motion. For a continuous symmetry the rotation about the axis is unobservable to the absolute estimator;
that direction is removed from the information (its Schur complement, up to a small floor), so the
relative edges alone decide it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dynopets.absolute.smoother import motion_covariance
from dynopets.absolute.symmetry import SymmetryGroup
from dynopets.fusion.inputs import AbsolutePoses
from dynopets.geometry.se3 import adjoint, inv_T

FREE_FLOOR = 1e-6  # relative information kept about a continuous symmetry axis (see free_direction_removed)
MAX_INFORMATION = 1e10  # eigenvalue cap (1/rad^2, 1/m^2): 10 urad / 10 um, far below any real increment noise


@dataclass
class MotionEdges:
    """Candidate motion edges between consecutive absolute rows.

    Attributes
    ----------
    i, j : ndarray of int, shape (M,)
        Frame indices of the ends.
    pa, pb : ndarray of int, shape (M,)
        Node rows of the ends.
    Z : ndarray, shape (M, 4, 4)
        ``T_o2c[i] @ inv(T_o2c[j])`` of the (aligned) priors.
    info : ndarray, shape (M, 6, 6)
    """

    i: NDArray[np.int64]
    j: NDArray[np.int64]
    pa: NDArray[np.int64]
    pb: NDArray[np.int64]
    Z: NDArray[np.float64]
    info: NDArray[np.float64]


def free_direction_removed(info: NDArray[np.float64], u: NDArray[np.float64], floor: float = 0.0) -> NDArray[np.float64]:
    """Information with the direction ``u`` made (almost) uninformative (Schur complement).

    ``L' = L - (L u)(L u)^T / (u^T L u) + floor * tr(L) * u u^T / |u|^2``: with ``floor = 0``,
    ``L' u = 0`` and nothing else is lost.

    Parameters
    ----------
    info : ndarray, shape (M, 6, 6)
    u : ndarray, shape (M, 6)
    floor : float
        Relative information left along ``u``. GTSAM's Levenberg-Marquardt handles an exactly
        rank-deficient factor badly (on the can session it stalled at 6.6x the error it reaches
        with ``floor = 1e-6``, or made no step at all), so :func:`motion_edges` keeps ``1e-6``.

    Returns
    -------
    info : ndarray, shape (M, 6, 6)
    """
    Lu = np.einsum("nij,nj->ni", info, u)
    q = np.einsum("ni,ni->n", u, Lu)
    out = info - np.einsum("ni,nj->nij", Lu, Lu) / np.maximum(q, 1e-300)[:, None, None]
    if floor > 0:
        un = u / np.linalg.norm(u, axis=1)[:, None]
        out = out + floor * np.trace(info, axis1=1, axis2=2)[:, None, None] * np.einsum("ni,nj->nij", un, un)
    return 0.5 * (out + np.swapaxes(out, 1, 2))


def motion_edges(
    ap: AbsolutePoses, frames: NDArray[np.int64], T_abs: NDArray[np.float64], sym: SymmetryGroup | None, scale: float,
) -> MotionEdges | None:
    """Motion edges between consecutive rows of ``ap``, or None without the smoother's covariances.

    Parameters
    ----------
    ap : AbsolutePoses
        With ``cov`` and ``cov_cross`` (the smoother's, in the rows' order).
    frames : ndarray of int, shape (N,)
        Node frame indices (sorted, containing ``ap.frame_index``).
    T_abs : ndarray, shape (N, 4, 4)
        Prior per node (after any symmetry alignment: the increments' covariance, in the
        camera-frame tangent, is the same for the aligned poses).
    sym : SymmetryGroup or None
    scale : float
        Information scale.

    Returns
    -------
    edges : MotionEdges or None
    """
    if ap.cov is None or ap.cov_cross is None or len(ap.frame_index) < 2:
        return None
    C = motion_covariance(ap.T_o2c, ap.cov, ap.cov_cross)
    w, V = np.linalg.eigh(C)
    lam = 1.0 / np.clip(w, 1.0 / MAX_INFORMATION, None)
    L = scale * np.einsum("nik,nk,njk->nij", V, lam, V)
    if sym is not None and sym.axis is not None:
        twist = np.r_[sym.axis, np.cross(sym.offset, sym.axis)]
        L = free_direction_removed(L, adjoint(ap.T_o2c[1:]) @ twist, FREE_FLOOR)
    i, j = ap.frame_index[:-1], ap.frame_index[1:]
    pa, pb = np.searchsorted(frames, i), np.searchsorted(frames, j)
    return MotionEdges(i, j, pa, pb, T_abs[pa] @ inv_T(T_abs[pb]), L)
