"""Robust smoothing of absolute estimates: segments, EKF + RTS, leave-one-out re-gating.

:func:`smooth_estimates` is the entry point. The scheme (docs/absolute.md):

1. initial inliers from consistent segments chained by dynamic programming
   (:mod:`dynopets.absolute.segments`), so a burst cannot capture the filter;
2. forward EKF over all frames using the inliers, RTS backward pass;
3. every measurement is re-tested against the smoothed trajectory *without
   itself*: for a used measurement the leave-one-out innovation covariance is
   ``Rm - H P_s H^T`` (for a linear-Gaussian model ``r^T (Rm - H P_s H^T)^-1 r``
   equals the prediction test ``e^T S^-1 e`` against all other measurements),
   for an unused one ``Rm + H P_s H^T``; measurements with ``d2 <= chi2_6(p)``
   are the new inliers; 2-3 repeat until the set is stable.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntFlag

import numpy as np
from numpy.typing import NDArray
from scipy.special import gammaincinv

from dynopets.absolute.config import SmootherParams
from dynopets.absolute.ekf import Noise
from dynopets.absolute.errors import AbsoluteError
from dynopets.absolute.estimates import AbsoluteEstimates
from dynopets.absolute.rts import measured_pose, poses_of, residuals_to, rts, run_filter, velocities_of
from dynopets.absolute.segments import build_segments, chain_segments, prior_cov, state_from
from dynopets.absolute.symmetry import SymmetryGroup

Array = NDArray[np.float64]


class Flag(IntFlag):
    """Per-frame outcome (a bit set)."""

    ACCEPTED = 1
    REJECTED = 2
    REMAPPED = 4
    NO_MEASUREMENT = 8
    DEPTH_VETO = 16


def flag_names(f: int) -> str:
    """``accepted|remapped`` style text of a flag value."""
    return "|".join(m.name.lower().replace("_", "-") for m in Flag if int(f) & m) or "none"


def flag_label(f: int) -> str:
    """One label per frame, as the fusion stage reads them.

    ``no_measurement``, else ``rejected_outlier``, else ``symmetry_remapped``, else ``accepted``.
    """
    f = int(f)
    if f & Flag.NO_MEASUREMENT:
        return "no_measurement"
    if f & Flag.REJECTED:
        return "rejected_outlier"
    if f & Flag.REMAPPED:
        return "symmetry_remapped"
    return "accepted"



def _chi2_6_ppf(p: float) -> float:
    """``scipy.stats.chi2.ppf(p, 6)`` by its own formula ``2 P^-1(3, p)`` (the same value, tested), without
    importing scipy.stats (0.8 s of the flow's start-up)."""
    return float(2.0 * gammaincinv(3.0, p))

@dataclass
class SmoothResult:
    """Raw and refined trajectories with diagnostics, one row per frame.

    Attributes
    ----------
    frame_index, t : ndarray, shape (N,)
    T_raw : ndarray, shape (N, 4, 4)
        Input estimates (NaN where none).
    T_refined : ndarray, shape (N, 4, 4)
        Smoothed ``T_o2c``.
    velocity : ndarray, shape (N, 6)
        Smoothed ``[w (rad/s, object frame), v (m/s, camera frame)]``.
    cov : ndarray, shape (N, n, n)
        Smoothed error-state covariance ``[dtheta (object), dp (camera), dw, dv[, db]]``, n = 12 or 18.
    cov_pose_gtsam : ndarray, shape (N, 6, 6)
        Pose covariance in GTSAM Pose3's local tangent ``[omega, v]`` (both object frame).
    cov_cross_gtsam : ndarray, shape (N - 1, 6, 6)
        Cross-covariance of consecutive poses in the same tangents, ``Cov(eta_k, eta_k+1)``
        (the smoother's errors are correlated in time; :func:`motion_covariance`).
    flags : ndarray of int, shape (N,)
        :class:`Flag` bits.
    d2 : ndarray, shape (N,)
        Leave-one-out squared Mahalanobis distance of each measurement (NaN: none).
    innovation : ndarray, shape (N, 6)
        Measurement minus refined pose ``[Log(R_s^T R_z) (rad), p_z - p_s (m)]`` after the remap.
    turned_deg : ndarray, shape (N,)
        Rotation applied by the symmetry remap (deg).
    gate : float
        The chi-square threshold used.
    iterations : int
        Re-gating iterations run.
    """

    frame_index: NDArray[np.int64]
    t: Array
    T_raw: Array
    T_refined: Array
    velocity: Array
    cov: Array
    cov_pose_gtsam: Array
    cov_cross_gtsam: Array
    flags: NDArray[np.int64]
    d2: Array
    innovation: Array
    turned_deg: Array
    gate: float
    iterations: int

    def count(self, flag: Flag) -> int:
        """Number of frames carrying ``flag``."""
        return int(np.count_nonzero(self.flags & int(flag)))


def measurement_cov(score: Array, p: SmootherParams) -> Array:
    """Per-frame covariance of the *white* measurement noise ``[dtheta, dp]``, shape (N, 6, 6).

    The total estimator error has ``diag(sigma_rot^2 (x3), sigma_tx^2, sigma_ty^2, sigma_tz^2)``;
    with ``meas_corr_time_s > 0`` a fraction ``meas_white_frac`` of it is white and
    the rest is the correlated bias (:func:`noise_model`). The white part is scaled by
    ``(1 / clip(score, score_min, 1))^(2 * score_power)``.
    """
    w = p.meas_white_frac if p.meas_corr_time_s > 0 else 1.0
    s = np.clip(np.nan_to_num(np.asarray(score, dtype=np.float64), nan=1.0), p.score_min, 1.0)
    return w * _total_cov(p)[None] * (1.0 / s ** (2.0 * p.score_power))[:, None, None]


def _total_cov(p: SmootherParams) -> Array:
    return np.diag(np.r_[np.full(3, np.radians(p.meas_sigma_rot_deg)) ** 2, np.asarray(p.meas_sigma_t_m) ** 2])


def noise_model(p: SmootherParams) -> Noise:
    """The filter's :class:`~dynopets.absolute.ekf.Noise` from the parameters."""
    if p.meas_corr_time_s <= 0:
        return Noise(p.sigma_ang_acc**2, p.sigma_acc**2)
    return Noise(p.sigma_ang_acc**2, p.sigma_acc**2, p.meas_corr_time_s, (1.0 - p.meas_white_frac) * _total_cov(p))


def _loo_d2(y: Array, H: Array, Ps: Array, Rm: Array, used: NDArray[np.bool_]) -> Array:
    """Leave-one-out Mahalanobis distances, vectorised over frames, shape (N,)."""
    n = len(y)
    d2 = np.full(n, np.nan)
    ok = np.isfinite(y[:, 0])
    if not ok.any():
        return d2
    HPH = H @ Ps @ np.swapaxes(H, 1, 2)
    C = np.where(used[:, None, None], Rm - HPH, Rm + HPH)
    # a used measurement's C is positive definite in theory; clip round-off
    w, V = np.linalg.eigh(C[ok])
    w = np.maximum(w, 1e-3 * np.min(np.diagonal(Rm[ok], axis1=1, axis2=2), axis=1)[:, None])
    z = np.einsum("nji,nj->ni", V, y[ok])
    d2[ok] = np.sum(z**2 / w, axis=1)
    return d2


def nm_bias(nm: Noise) -> Array:
    """Stationary bias covariance (zeros without the bias state), shape (6, 6)."""
    return np.zeros((6, 6)) if nm.Sb is None else nm.Sb


def _to_body(T: Array) -> Array:
    """``blockdiag(I, R^T)``: the error ``[dtheta, dp]`` to GTSAM's body ``[omega, v]``, shape (N, 6, 6)."""
    A = np.zeros((len(T), 6, 6))
    A[:, :3, :3] = np.eye(3)
    A[:, 3:, 3:] = np.swapaxes(T[:, :3, :3], 1, 2)
    return A


def _gtsam_cov(T: Array, cov: Array) -> Array:
    """Pose block of ``cov`` in GTSAM's ``[omega, v]`` body frame: ``v = R^T dp``."""
    A = _to_body(T)
    return A @ cov[:, :6, :6] @ np.swapaxes(A, 1, 2)


def _gtsam_cross(T: Array, cross: Array) -> Array:
    """Pose blocks of consecutive cross-covariances in the body frames, shape (N - 1, 6, 6)."""
    A = _to_body(T)
    return A[:-1] @ cross[:, :6, :6] @ np.swapaxes(A[1:], 1, 2)


def motion_covariance(T_o2c: Array, cov: Array, cross: Array) -> Array:
    """Covariance of the smoothed frame-to-frame motion, as a pose-graph between-factor sees it.

    With the right perturbations ``T_true = T @ exp(eta)`` of :attr:`SmoothResult.cov_pose_gtsam`,
    the increment ``D_k = T_k @ inv(T_k+1)`` (``inv(X_k) @ X_k+1`` of the fusion's nodes
    ``X = T_c2o``) is perturbed as ``D_true = D @ exp(delta)`` with
    ``delta = Ad(T_k+1) (eta_k - eta_k+1)`` to first order, so
    ``Cov(delta) = Ad(T_k+1) (P_k + P_k+1 - C_k - C_k^T) Ad(T_k+1)^T``.

    Parameters
    ----------
    T_o2c : ndarray, shape (N, 4, 4)
        Smoothed poses.
    cov : ndarray, shape (N, 6, 6)
        ``cov_pose_gtsam``.
    cross : ndarray, shape (N - 1, 6, 6)
        ``cov_cross_gtsam``.

    Returns
    -------
    cov_delta : ndarray, shape (N - 1, 6, 6)
        In the ``[omega, v]`` tangent of the increment (rad^2, m^2).
    """
    from dynopets.geometry.se3 import adjoint

    S = cov[:-1] + cov[1:] - cross - np.swapaxes(cross, 1, 2)
    Ad = adjoint(T_o2c[1:])
    C = Ad @ S @ np.swapaxes(Ad, 1, 2)
    return 0.5 * (C + np.swapaxes(C, 1, 2))


def smooth_estimates(
    est: AbsoluteEstimates, p: SmootherParams, sym: SymmetryGroup | None = None, progress: bool = False,
    veto: NDArray[np.bool_] | None = None,
) -> SmoothResult:
    """Outlier-gated, symmetry-aware EKF + RTS smoothing of absolute estimates.

    Parameters
    ----------
    est : AbsoluteEstimates
        Per-frame ``T_o2c`` with scores; the frame timestamps drive the dynamics.
    p : SmootherParams
    sym : SymmetryGroup, optional
        The object's symmetry group (BOP models_info); None = asymmetric.
    progress : bool
        Unused (the smoother takes well under a second); kept for the CLI contract.
    veto : ndarray of bool, shape (N,), optional
        Measurements never to use (the depth check, :mod:`dynopets.absolute.depthcheck`):
        flagged ``rejected`` and ``depth-veto``; the trajectory is interpolated through them.

    Returns
    -------
    result : SmoothResult

    Raises
    ------
    AbsoluteError
        No valid estimate, or too few accepted measurements (all rejected).
    """
    n_valid = int(est.valid.sum())
    if n_valid == 0:
        raise AbsoluteError(f"estimates ({est.source}): no frame has an estimate; nothing to smooth")
    sym = sym if sym is not None else SymmetryGroup()
    t, Tz, valid = est.t, est.T_o2c, est.valid
    vetoed = np.zeros(len(t), bool) if veto is None else (np.asarray(veto, bool) & valid)
    usable = valid & ~vetoed
    Rm = measurement_cov(est.score, p)
    nm = noise_model(p)
    gate = _chi2_6_ppf(p.gate_prob)
    segs = build_segments(
        t, Tz, Rm, usable, nm, p.init_sigma_w, p.init_sigma_v,
        _chi2_6_ppf(p.segment_gate_prob), p.max_open_segments, p.segment_max_gap_s, sym,
    )
    rows = chain_segments(segs, t, Tz, Rm, nm, p.init_sigma_w, p.init_sigma_v,
                          _chi2_6_ppf(p.segment_gate_prob), sym)
    used = np.zeros(len(t), bool)
    used[rows] = True
    need = max(p.min_inliers, int(np.ceil(p.min_inlier_fraction * n_valid)))
    it = 0
    while True:
        if used.sum() < need:
            raise AbsoluteError(
                f"estimates ({est.source}): only {int(used.sum())} of {n_valid} measurements are consistent with "
                f"the motion model (need {need}); the estimates are unusable or the noise parameters "
                f"(absolute.smoother.meas_sigma_*, sigma_acc) are far too small. Refusing to output a trajectory."
            )
        k0 = int(np.argmax(used))
        x0 = state_from(Tz[k0], nm)
        run = run_filter(t, Tz, Rm, used, x0, prior_cov(Rm[k0], p.init_sigma_w, p.init_sigma_v, nm, 1e4), nm, None,
                         sym, gate)
        Xs, Ps, Pc = rts(run)
        Ts = poses_of(Xs)
        Tm, turned = Tz.copy(), np.zeros(len(t))
        y, H = residuals_to(Xs, Tm)
        d2 = _loo_d2(y, H, Ps, Rm, used)
        far = valid & (d2 > gate)
        if not sym.trivial and far.any():
            # measurements that disagree as they are: try their symmetry equivalents nearest the trajectory
            Tpred = np.stack([measured_pose(Xs[k]) for k in np.flatnonzero(far)])
            W = np.linalg.inv(Ps[far, :6, :6] + Rm[far] + nm_bias(nm))
            Tf, tf = sym.nearest(Tz[far], Tpred, W)
            yf, Hf = residuals_to([Xs[k] for k in np.flatnonzero(far)], Tf)
            d2f = _loo_d2(yf, Hf, Ps[far], Rm[far], used[far])
            better = d2f < d2[far]
            idx = np.flatnonzero(far)[better]
            Tm[idx], turned[idx], y[idx], d2[idx] = Tf[better], tf[better], yf[better], d2f[better]
        new = usable & (d2 <= gate)
        if np.array_equal(new, used) or it >= p.regate_iters:
            break
        used, it = new, it + 1
    flags = np.zeros(len(t), np.int64)
    flags[~valid] |= Flag.NO_MEASUREMENT
    flags[used] |= Flag.ACCEPTED
    flags[valid & ~used] |= Flag.REJECTED
    flags[valid & (turned > p.symmetry_flag_deg)] |= Flag.REMAPPED
    flags[vetoed] |= Flag.DEPTH_VETO
    return SmoothResult(
        frame_index=est.frame_index, t=t, T_raw=Tz, T_refined=Ts, velocity=velocities_of(Xs), cov=Ps,
        cov_pose_gtsam=_gtsam_cov(Ts, Ps), cov_cross_gtsam=_gtsam_cross(Ts, Pc), flags=flags, d2=d2, innovation=y, turned_deg=turned,
        gate=gate, iterations=it,
    )
