"""Simulated external estimators: FoundationPose-like poses and CoTracker-like tracks.

Both are *clearly simulated*: they are computed from the ground truth with the
error models below (parameters in :class:`~dynopets.sim.config.SimParams`), and
written in the real tools' formats.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dynopets.geometry.se3 import make_T, so3_exp
from dynopets.sim.config import SimParams

Arr = NDArray[np.float64]


def _unit(rng: np.random.Generator, n: int = 1) -> Arr:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def ar1(rng: np.random.Generator, n: int, sigma: Arr, a: float) -> Arr:
    """Stationary AR(1) process ``e_k = a e_{k-1} + sqrt(1 - a^2) sigma n_k``.

    Parameters
    ----------
    rng : Generator
    n : int
        Length.
    sigma : ndarray, shape (D,)
        Stationary standard deviation per component.
    a : float
        Lag-one correlation.

    Returns
    -------
    e : ndarray, shape (n, D)
    """
    sigma = np.asarray(sigma, dtype=np.float64)
    w = rng.normal(size=(n, len(sigma))) * sigma
    e = np.empty_like(w)
    e[0] = w[0]
    b = np.sqrt(1 - a * a)
    for k in range(1, n):
        e[k] = a * e[k - 1] + b * w[k]
    return e


def per_500(count: int, n: int) -> int:
    """Scale a per-500-frames event count to ``n`` frames (at least 1 when ``count > 0``)."""
    return 0 if count <= 0 else max(1, int(round(count * n / 500)))


def _pick_runs(rng: np.random.Generator, free: NDArray[np.bool_], count: int, lengths: tuple[int, int],
               weight: Arr | None = None, pad: int = 2) -> list[NDArray[np.int64]]:
    """Choose non-overlapping runs of rows among ``free`` rows (``pad`` free rows between runs)."""
    runs = []
    n = len(free)
    for _ in range(count):
        for _attempt in range(200):
            L = int(rng.integers(lengths[0], lengths[1] + 1))
            if L > n:
                break
            w = np.ones(n - L + 1) if weight is None else np.convolve(weight, np.ones(L), "valid") + 1e-9
            s = int(rng.choice(n - L + 1, p=w / w.sum()))
            lo, hi = max(0, s - pad), min(n, s + L + pad)
            if free[lo:hi].all():
                free[lo:hi] = False
                runs.append(np.arange(s, s + L))
                break
    return runs


def foundationpose(T_o2c: Arr, speed: Arr, p: SimParams, rng: np.random.Generator, sym_continuous: list[dict],
                   sym_discrete: list[Arr]) -> tuple[Arr, dict[str, list[int]]]:
    """FoundationPose-like per-frame absolute poses.

    Error model, per frame ``k`` (rows of ``frames.csv``):
    ``T_est = [exp(w_k) R_k, t_k + v_k] (@ S)``, with ``(w, v)`` (camera axes) an
    AR(1) process of stationary sigma ``fp_rot_sigma_deg`` / ``fp_trans_sigma_m``;
    *bursts* (tracking loss, placed preferably where the object turns fast) add
    a smooth error profile up to a peak of ``fp_burst_rot_deg`` /
    ``fp_burst_trans_m`` (never below half of it); *outliers* are isolated frames
    with a gross error (``fp_outlier_rot_deg``, ``fp_outlier_trans_m``); *flips*
    (symmetric objects only) are runs where the estimate is composed with a
    symmetry ``S`` of the object (rotation about a continuous-symmetry axis by
    30..330 deg, or a discrete symmetry), i.e. geometrically equivalent.

    Parameters
    ----------
    T_o2c : ndarray, shape (N, 4, 4)
        Ground truth.
    speed : ndarray, shape (N,)
        Object angular speed relative to the camera (rad/s), used to place bursts.
    p : SimParams
    rng : Generator
    sym_continuous : list of dict
        ``{"axis", "offset"}`` (metres).
    sym_discrete : list of ndarray, shape (4, 4)

    Returns
    -------
    T_est : ndarray, shape (N, 4, 4)
    events : dict
        Rows (not frame indices) of ``fp_outlier``, ``fp_burst``, ``fp_flip``.
    """
    n = len(T_o2c)
    sig = np.r_[np.full(3, np.radians(p.fp_rot_sigma_deg)), p.fp_trans_sigma_m]
    # white jitter + AR(1) wander with the same total stationary sigma (lag-1 correlation (1 - f) a)
    jit = np.sqrt(p.fp_white_frac) * rng.normal(size=(n, 6)) * sig + np.sqrt(1.0 - p.fp_white_frac) * ar1(rng, n, sig, p.fp_ar_coeff)
    w, v = jit[:, :3].copy(), jit[:, 3:].copy()
    free = np.ones(n, bool)
    free[0] = False  # the first frame registers cleanly
    events: dict[str, list[int]] = {"fp_outlier": [], "fp_burst": [], "fp_flip": []}
    for run in _pick_runs(rng, free, per_500(p.fp_bursts, n), p.fp_burst_len, weight=speed**2, pad=3):
        L = len(run)
        prof = 0.5 + 0.5 * np.sin(np.pi * (np.arange(L) + 1) / (L + 1))
        ax, dv = _unit(rng)[0], _unit(rng)[0]
        ang, dist = np.radians(rng.uniform(*p.fp_burst_rot_deg)), rng.uniform(*p.fp_burst_trans_m)
        w[run] += prof[:, None] * ang * ax
        v[run] += prof[:, None] * dist * dv
        events["fp_burst"] += run.tolist()
    n_out = int(round(p.fp_outlier_rate * n))
    for run in _pick_runs(rng, free, n_out, (1, 1), pad=1):
        k = int(run[0])
        ang = np.radians(rng.uniform(*p.fp_outlier_rot_deg))
        w[k] = _unit(rng)[0] * min(ang, np.pi - 1e-3)
        v[k] += _unit(rng)[0] * rng.uniform(*p.fp_outlier_trans_m)
        events["fp_outlier"].append(k)
    T_est = make_T(so3_exp(w) @ T_o2c[:, :3, :3], T_o2c[:, :3, 3] + v)
    if sym_continuous or sym_discrete:
        for run in _pick_runs(rng, free, per_500(p.fp_flip_segments, n), p.fp_flip_len, pad=1):
            if sym_continuous:
                s = sym_continuous[int(rng.integers(len(sym_continuous)))]
                ax = np.asarray(s["axis"], dtype=np.float64)
                off = np.asarray(s["offset"], dtype=np.float64)
                R = so3_exp(ax / np.linalg.norm(ax) * np.radians(rng.uniform(30, 330)))
                S = make_T(R, off - R @ off)
            else:
                S = sym_discrete[int(rng.integers(len(sym_discrete)))]
            T_est[run] = T_est[run] @ S
            events["fp_flip"] += run.tolist()
    return T_est, {k: sorted(v_) for k, v_ in events.items()}


def cotracker(uv_true: NDArray[np.float32], vis_true: NDArray[np.bool_], p: SimParams,
              rng: np.random.Generator) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """CoTracker-like 2D tracks from the true projections.

    Error model: white noise ``ct_noise_px``; a per-track random-walk drift
    (step ``ct_drift_px`` per frame); while a point is occluded its error grows
    as a random walk of step ``ct_occluded_drift_px`` and, once visible again,
    shrinks by ``ct_recover`` per frame (re-acquisition); visibility flags are
    wrong with probability ``ct_vis_flip_prob``. The query frame (row 0) is exact.

    Parameters
    ----------
    uv_true : ndarray, shape (T, N, 2)
        True projections (x, y pixels).
    vis_true : ndarray, shape (T, N)
        True visibility.
    p : SimParams
    rng : Generator

    Returns
    -------
    tracks : ndarray, shape (T, N, 2), float32
    visibility : ndarray, shape (T, N), bool
    """
    T, N = vis_true.shape
    drift = np.cumsum(rng.normal(0, p.ct_drift_px, size=(T, N, 2)), axis=0)
    drift -= drift[0]
    occ_err = np.zeros((T, N, 2))
    e = np.zeros((N, 2))
    steps = rng.normal(0, p.ct_occluded_drift_px, size=(T, N, 2))
    for k in range(1, T):
        occ = ~vis_true[k]
        e = np.where(occ[:, None], e + steps[k], e * p.ct_recover)
        occ_err[k] = e
    noise = rng.normal(0, p.ct_noise_px, size=(T, N, 2))
    noise[0] = 0.0
    tracks = (uv_true + drift + occ_err + noise).astype(np.float32)
    flip = rng.random((T, N)) < p.ct_vis_flip_prob
    flip[0] = False
    return tracks, vis_true ^ flip
