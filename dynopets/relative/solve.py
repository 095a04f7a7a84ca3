"""One relative edge: 3D-3D correspondences of two frames -> ``Z_ij``, information, or a rejection reason."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dynopets.geometry.se3 import inv_T, make_T
from dynopets.relative.config import RelativeParams
from dynopets.relative.correlation import CorrelationMoments, correlation_moments
from dynopets.relative.information import point_information
from dynopets.relative.registration import ransac_rigid, refine


@dataclass
class FrameObs:
    """Back-projected tracks of one frame.

    Attributes
    ----------
    row : int
        Row of ``frames.csv``.
    ids : ndarray, shape (n,), int64
        Track ids (sorted) with a valid 3D point.
    X : ndarray, shape (n, 3)
        Camera-frame points (m).
    S : ndarray, shape (n, 3, 3)
        Their covariances (m^2).
    uv : ndarray, shape (n, 2)
        Their pixel positions.
    """

    row: int
    ids: NDArray[np.int64]
    X: NDArray[np.float64]
    S: NDArray[np.float64]
    uv: NDArray[np.float64]


@dataclass
class EdgeResult:
    """Outcome of :func:`solve_edge` (``reason == ""`` when accepted).

    Attributes
    ----------
    M : ndarray, shape (4, 4)
        ``M_ij`` (identity if nothing could be estimated).
    info : ndarray, shape (6, 6)
        Information of ``Z_ij = inv(M_ij)``; zeros when rejected.
    n_inliers : int
    rmse : float
        Inlier RMSE (m); inf when nothing was estimated.
    reason : str
        ``"<code>: details"``; codes: ``few_common``, ``degenerate``, ``few_inliers``,
        ``low_inlier_ratio``, ``implausible_speed``, ``implausible_rotation``.
    ids : ndarray, shape (m,)
        Common track ids used.
    inliers : ndarray of bool, shape (m,)
    residual : ndarray, shape (m,)
        ``|R p + t - q|`` per common track (m).
    s2 : float
        Variance factor.
    moments : CorrelationMoments or None
        Sums for the correlated-error information; the session builder pools them and replaces
        ``info`` (:func:`dynopets.relative.build.build_edges_from_obs`).
    """

    M: NDArray[np.float64]
    info: NDArray[np.float64]
    n_inliers: int
    rmse: float
    reason: str
    ids: NDArray[np.int64]
    inliers: NDArray[np.bool_]
    residual: NDArray[np.float64]
    s2: float = np.nan
    moments: CorrelationMoments | None = None

    @property
    def Z(self) -> NDArray[np.float64]:
        return inv_T(self.M)


def _reject(reason: str, ids: NDArray, M: NDArray | None = None, **kw) -> EdgeResult:
    m = len(ids)
    return EdgeResult(
        M=np.eye(4) if M is None else M, info=np.zeros((6, 6)), n_inliers=int(kw.get("n_inliers", 0)),
        rmse=float(kw.get("rmse", np.inf)), reason=reason, ids=ids, inliers=kw.get("inliers", np.zeros(m, bool)),
        residual=kw.get("residual", np.full(m, np.nan)), s2=float(kw.get("s2", np.nan)),
    )


def _angle_deg(R: NDArray) -> float:
    """Rotation angle of one rotation matrix (degrees), ``atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2)``: robust at
    0 and 180 deg, and a tenth of the cost of the batched :func:`~dynopets.geometry.se3.rot_angle_deg`."""
    s = 0.5 * np.sqrt((R[2, 1] - R[1, 2]) ** 2 + (R[0, 2] - R[2, 0]) ** 2 + (R[1, 0] - R[0, 1]) ** 2)
    return float(np.degrees(np.arctan2(s, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0))))


def solve_edge(a: FrameObs, b: FrameObs, dt: float, params: RelativeParams, rng: np.random.Generator) -> EdgeResult:
    """Register the common tracks of two frames and decide whether the edge is usable.

    Parameters
    ----------
    a, b : FrameObs
        Frames i and j (i before j).
    dt : float
        ``t_j - t_i`` (s), for the motion plausibility test.
    params : RelativeParams
    rng : numpy Generator

    Returns
    -------
    result : EdgeResult

    Notes
    -----
    Motion plausibility: the speed is that of the inlier centroid ``c`` of frame i,
    ``|R c + t - c| / dt``, and the angular speed is ``angle(R) / dt``.
    """
    ids, ia, ib = np.intersect1d(a.ids, b.ids, assume_unique=True, return_indices=True)
    n = len(ids)
    # an edge cannot have more inliers than common tracks: one with fewer than its inlier minimum is not solved
    # (every edge needs min_inliers common tracks, and a long one long_min_inliers inliers)
    min_k = params.long_min_inliers if b.row - a.row >= params.long_edge_frames else params.min_inliers
    need = max(params.min_inliers, min_k, 3)
    if n < need:
        return _reject(f"few_common: {n} tracks with depth in both frames < {need}", ids)
    p, q, Sp, Sq = a.X[ia], b.X[ib], a.S[ia], b.S[ib]
    R, t, inl = ransac_rigid(p, q, rng, params.ransac_iters, params.ransac_inlier_m, params.ransac_min_side_m,
                             params.ransac_min_iters, params.ransac_confidence)
    if inl.sum() < 3:
        return _reject("degenerate: no non-degenerate 3-point sample with inliers", ids)
    if params.refine_iters > 0:
        res = refine(
            make_T(R, t), p, q, Sp, Sq, inl, params.refine_iters, params.huber_k if params.huber else None,
            params.inlier_chi2, params.variance_floor, params.refine_step_tol,
        )
        M, info, inl, rmse, s2 = res.M, res.info, res.inliers, res.rmse, res.s2
    else:  # Kabsch only: information with the same Jacobian and unit weights
        res = refine(make_T(R, t), p, q, Sp, Sq, inl, 0, None, np.inf, params.variance_floor)
        M, info, rmse, s2 = res.M, res.info, res.rmse, res.s2
    resid = np.linalg.norm(p @ M[:3, :3].T + M[:3, 3] - q, axis=1)
    k = int(inl.sum())
    kw = dict(n_inliers=k, rmse=rmse, inliers=inl, residual=resid, s2=s2)
    if k < min_k:
        return _reject(f"few_inliers: {k} < {min_k} (of {n} common tracks)", ids, M, **kw)
    ratio = k / n
    if ratio < params.min_inlier_ratio:
        return _reject(f"low_inlier_ratio: {ratio:.2f} < {params.min_inlier_ratio:.2f} ({k} of {n})", ids, M, **kw)
    dt = max(float(dt), 1e-9)
    c = p[inl].mean(axis=0)
    speed = float(np.linalg.norm(M[:3, :3] @ c + M[:3, 3] - c)) / dt
    if speed > params.max_speed_mps:
        return _reject(f"implausible_speed: {speed:.2f} m/s > {params.max_speed_mps:.2f} m/s over {dt:.3f} s", ids, M, **kw)
    omega = _angle_deg(M[:3, :3]) / dt
    if omega > params.max_angular_speed_dps:
        return _reject(
            f"implausible_rotation: {omega:.0f} deg/s > {params.max_angular_speed_dps:.0f} deg/s over {dt:.3f} s", ids, M, **kw
        )
    moments = None  # only accepted edges take part in the session's correlation fit (the last use of rng)
    if params.correlated_errors and k >= 3:
        Lam = point_information(M[:3, :3], Sp[inl], Sq[inl])
        moments = correlation_moments(
            M, p[inl], q[inl], Lam, res.weights[inl], s2, b.uv[ib][inl], list(params.corr_lengths_px),
            np.asarray(params.corr_bin_edges_px, np.float64), params.corr_max_points, rng,
        )
    return EdgeResult(
        M=M, info=info, n_inliers=k, rmse=rmse, reason="", ids=ids, inliers=inl, residual=resid, s2=s2, moments=moments
    )
