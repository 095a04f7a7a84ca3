"""Clock offset between a camera stream and a Mocap body stream, from rotations only.

Model. The camera (RGB optical frame ``c``) and the Mocap body ``cb`` are rigidly
attached: ``R_c2w(t) = R_cb2m(t + delta) @ X`` up to a constant world rotation,
with ``X = R_c2cb`` (the hand-eye rotation) and ``delta`` the clock offset
(``t_mocap = t_device + delta``; with drift, ``delta(t) = offset + drift * t``).
For a pair of camera instants ``(t_i, t_j)`` the relative rotations

    dR_c = R_c2w(t_i)^T R_c2w(t_j)            (camera frame, e.g. from VO or a board)
    dR_b = R_cb2m(t_i + delta)^T R_cb2m(t_j + delta)   (body frame, interpolated Mocap)

satisfy ``dR_b = X dR_c X^T``: the unknown world frames cancel, and the unknown
hand-eye rotation enters only as a conjugation. Two consequences:

1. Rotation angles are conjugation invariant, so the angular-speed profiles
   ``|omega_c(t)|`` and ``|omega_b(t + delta)|`` are equal: their normalised
   cross-correlation gives a coarse ``delta`` with no knowledge of ``X``.
2. With rotation vectors ``r = log(dR)``, ``r_b = X r_c``. For a trial
   ``delta`` the best ``X`` is the orthogonal Procrustes / Horn solution
   (Kabsch SVD of ``sum r_b r_c^T``), and the residuals
   ``log(dR_b^T X dR_c X^T)`` measure how well the two rotation histories
   agree. Minimising their robust sum over ``delta`` (and drift), with ``X``
   re-solved in closed form at each evaluation (variable projection), gives a
   continuous, sub-frame offset (:mod:`dynopets.calib.offset_refine`). Mocap
   rotations are SLERP-interpolated at the shifted times; pairs with a Mocap
   gap longer than ``max_gap_s`` are dropped.

This module: relative rotations, angular-speed profiles and the coarse offset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d

from dynopets.calib.config import SyncParams
from dynopets.calib.errors import CalibError
from dynopets.geometry import interpolate_poses, so3_log


@dataclass
class RelRotations:
    """Relative camera rotations between instant pairs (device/camera clock).

    Attributes
    ----------
    t_i, t_j : ndarray, shape (P,)
        Times of the pair (s), ``t_i < t_j``.
    R : ndarray, shape (P, 3, 3)
        ``R_c2w(t_i)^T R_c2w(t_j)``: frame j's orientation in frame i.
    lag : ndarray of int, shape (P,)
        Frame lag ``j - i`` (1 = consecutive frames).
    weight : ndarray, shape (P,), optional
        Relative information of each pair's rotation (residuals are scaled by ``sqrt(weight)`` in the
        offset refinement; normalise to a median of 1 so robust scales keep their units); None = equal.
    """

    t_i: NDArray[np.float64]
    t_j: NDArray[np.float64]
    R: NDArray[np.float64]
    lag: NDArray[np.int64]
    weight: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return len(self.t_i)

    def subset(self, m: NDArray[np.bool_]) -> "RelRotations":
        w = None if self.weight is None else self.weight[m]
        return RelRotations(self.t_i[m], self.t_j[m], self.R[m], self.lag[m], w)


def clean_stream(t: NDArray, T: NDArray, what: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Drop rows with NaN, sort by time and drop duplicate timestamps.

    Parameters
    ----------
    t : array-like, shape (N,)
    T : array-like, shape (N, 4, 4)
    what : str
        Stream name for error messages.

    Returns
    -------
    t, T : ndarray, shapes (M,), (M, 4, 4)
    """
    t = np.asarray(t, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(T).all(axis=(1, 2))
    t, T = t[ok], T[ok]
    order = np.argsort(t, kind="stable")
    t, T = t[order], T[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, T = t[keep], T[keep]
    if len(t) < 2:
        raise CalibError(f"{what}: fewer than 2 valid (non-NaN) poses; nothing to calibrate")
    return t, T


def relative_rotations(t: NDArray, T: NDArray, lags: list[int], max_dt: float | None = None) -> RelRotations:
    """Relative rotations of an absolute pose stream for frame lags ``lags``.

    Parameters
    ----------
    t : ndarray, shape (N,)
    T : ndarray, shape (N, 4, 4)
        Camera poses in any fixed world (e.g. ``T_c2t``).
    lags : list of int
    max_dt : float, optional
        Drop pairs further apart in time than this (detection gaps).

    Returns
    -------
    rel : RelRotations
    """
    R = T[:, :3, :3]
    out = []
    for L in lags:
        if L >= len(t):
            continue
        i = np.arange(len(t) - L)
        j = i + L
        m = np.ones(len(i), bool) if max_dt is None else (t[j] - t[i]) <= max_dt * L
        out.append((t[i][m], t[j][m], np.swapaxes(R[i][m], 1, 2) @ R[j][m], np.full(m.sum(), L)))
    if not out:
        return RelRotations(np.zeros(0), np.zeros(0), np.zeros((0, 3, 3)), np.zeros(0, np.int64))
    return RelRotations(*(np.concatenate(x) for x in zip(*out)))


def _smooth(x: NDArray, v: NDArray, sigma: float) -> NDArray:
    """Masked (normalised) Gaussian smoothing; sigma in samples."""
    if sigma <= 0:
        return x
    num = gaussian_filter1d(np.where(v, x, 0.0), sigma, mode="constant")
    den = gaussian_filter1d(v.astype(np.float64), sigma, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 1e-3, num / den, 0.0)


def body_speed(t_b: NDArray, T_b: NDArray, grid: NDArray, max_gap: float) -> tuple[NDArray, NDArray]:
    """Angular speed (rad/s) of the body stream on ``grid`` by central differences of SLERP-interpolated rotations.

    Returns
    -------
    speed, valid : ndarray, shape (G,)
    """
    h = 0.5 * (grid[1] - grid[0]) if len(grid) > 1 else 0.005
    q = np.concatenate([grid - h, grid + h])
    Tq, ok = interpolate_poses(t_b, T_b, q, max_gap=max_gap)
    G = len(grid)
    dR = np.swapaxes(Tq[:G, :3, :3], 1, 2) @ Tq[G:, :3, :3]
    return np.linalg.norm(so3_log(dR), axis=1) / (2 * h), ok[:G] & ok[G:]


def camera_speed(rel: RelRotations, grid: NDArray) -> tuple[NDArray, NDArray]:
    """Angular speed (rad/s) from lag-1 relative rotations, linearly interpolated onto ``grid``.

    A grid point is valid when its bracketing samples are at most 3 median frame intervals apart.
    """
    one = rel.subset(rel.lag == 1)
    if len(one) < 2:
        return np.zeros(len(grid)), np.zeros(len(grid), bool)
    tm = 0.5 * (one.t_i + one.t_j)
    sp = np.linalg.norm(so3_log(one.R), axis=1) / (one.t_j - one.t_i)
    order = np.argsort(tm)
    tm, sp = tm[order], sp[order]
    dt_med = float(np.median(np.diff(tm))) if len(tm) > 2 else float(one.t_j[0] - one.t_i[0])
    s = np.interp(grid, tm, sp)
    k = np.clip(np.searchsorted(tm, grid), 1, len(tm) - 1)
    valid = (grid >= tm[0]) & (grid <= tm[-1]) & ((tm[k] - tm[k - 1]) <= 3 * dt_med)
    return s, valid


@dataclass
class CoarseOffset:
    """Cross-correlation of angular-speed profiles.

    Attributes
    ----------
    offset_s : float
        ``t_body = t_camera + offset_s`` at the correlation peak (sub-sample).
    peak_ncc : float
        Normalised cross-correlation at the peak (1 = identical profiles).
    peak_ratio : float or None
        Peak NCC over the best other local maximum outside the main lobe (> 1; close to 1 =
        ambiguous); None when the search range holds no other peak.
    fwhm_s : float
        Width of the peak at half its height above the median NCC.
    lags_s, ncc : ndarray, shape (L,)
        The correlation curve (NaN where the overlap is too short).
    grid, speed_cam, speed_body_aligned : ndarray, shape (G,)
        Camera-clock grid and both speed profiles (body shifted by ``offset_s``), for plots.
    """

    offset_s: float
    peak_ncc: float
    peak_ratio: float | None
    fwhm_s: float
    lags_s: NDArray
    ncc: NDArray
    grid: NDArray
    speed_cam: NDArray
    speed_body_aligned: NDArray


def coarse_offset(rel: RelRotations, t_b: NDArray, T_b: NDArray, p: SyncParams) -> CoarseOffset:
    """Coarse clock offset by normalised cross-correlation of angular speeds.

    Parameters
    ----------
    rel : RelRotations
        Camera relative rotations (lag-1 pairs are used), camera clock.
    t_b : ndarray, shape (M,)
        Body timestamps (Mocap clock), NaN-free, increasing.
    T_b : ndarray, shape (M, 4, 4)
        ``T_cb2m``.
    p : SyncParams

    Returns
    -------
    coarse : CoarseOffset

    Raises
    ------
    CalibError
        The streams do not overlap for at least ``min_overlap_s`` at any offset
        within ``+-max_offset_s``, or the camera barely moves.
    """
    dt = 1.0 / p.grid_hz
    one = rel.subset(rel.lag == 1)
    if len(one) < 3:
        raise CalibError("camera stream: fewer than 3 consecutive relative rotations; not enough data to synchronise")
    t0, t1 = float(one.t_i.min()), float(one.t_j.max())
    grid = np.arange(t0, t1 + 1e-9, dt)
    n_lag = int(round(p.max_offset_s / dt))
    grid_b = t0 - n_lag * dt + dt * np.arange(len(grid) + 2 * n_lag)
    if t_b[-1] < grid_b[0] + p.min_overlap_s or t_b[0] > grid_b[-1] - p.min_overlap_s:
        raise CalibError(
            f"streams do not overlap in time: camera t in [{t0:.3f}, {t1:.3f}] s, body t in [{t_b[0]:.3f}, {t_b[-1]:.3f}] s, "
            f"search range +-{p.max_offset_s} s (calib.sync.max_offset_s); check that both files come from the same recording")
    sa, va = camera_speed(rel, grid)
    sb, vb = body_speed(t_b, T_b, grid_b, p.max_gap_s)
    sig = p.smooth_s / dt
    sa, sb = _smooth(sa, va, sig), _smooth(sb, vb, sig)
    a = np.where(va, sa, 0.0)
    fa = va.astype(np.float64)
    Wb = sliding_window_view(np.where(vb, sb, 0.0), len(grid))
    Wv = sliding_window_view(vb.astype(np.float64), len(grid))
    n = Wv @ fa
    Sa, Saa = Wv @ a, Wv @ (a * a)
    Sb, Sbb, Sab = Wb @ fa, (Wb * Wb) @ fa, Wb @ a
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = Sab - Sa * Sb / n
        var = (Saa - Sa**2 / n) * (Sbb - Sb**2 / n)
        ncc = cov / np.sqrt(np.maximum(var, 1e-30))
    ncc[(n * dt < p.min_overlap_s) | (var <= 1e-18)] = np.nan
    lags = -n_lag * dt + dt * np.arange(len(ncc))
    if not np.isfinite(ncc).any():
        if np.nanmax(n, initial=0) * dt < p.min_overlap_s:
            raise CalibError(
                f"streams do not overlap in time for {p.min_overlap_s} s at any offset within +-{p.max_offset_s} s "
                f"(camera [{t0:.3f}, {t1:.3f}] s, body [{t_b[0]:.3f}, {t_b[-1]:.3f}] s)")
        raise CalibError("angular-speed profiles are flat (the camera does not rotate); cannot synchronise")
    k = int(np.nanargmax(ncc))
    off = lags[k]
    if 0 < k < len(ncc) - 1 and np.isfinite(ncc[k - 1]) and np.isfinite(ncc[k + 1]):
        den = ncc[k - 1] - 2 * ncc[k] + ncc[k + 1]
        if den < 0:
            off += dt * 0.5 * (ncc[k - 1] - ncc[k + 1]) / den
    base = np.nanmedian(ncc)
    half = base + 0.5 * (ncc[k] - base)
    lo, hi = k, k
    while lo > 0 and np.isfinite(ncc[lo - 1]) and ncc[lo - 1] > half:
        lo -= 1
    while hi < len(ncc) - 1 and np.isfinite(ncc[hi + 1]) and ncc[hi + 1] > half:
        hi += 1
    fwhm = (hi - lo + 1) * dt
    # secondary peak: the best local maximum outside the main lobe (where NCC falls monotonically from the peak)
    fin = np.isfinite(ncc)
    a, b = k, k
    while a > 0 and fin[a - 1] and ncc[a - 1] <= ncc[a]:
        a -= 1
    while b < len(ncc) - 1 and fin[b + 1] and ncc[b + 1] <= ncc[b]:
        b += 1
    c = np.where(fin, ncc, -np.inf)
    left = np.concatenate([[-np.inf], c[:-1]])
    right = np.concatenate([c[1:], [-np.inf]])
    locmax = fin & (c >= left) & (c >= right)
    locmax[a:b + 1] = False
    second = float(np.max(ncc[locmax])) if locmax.any() else None
    ratio = float(ncc[k] / second) if second is not None and second > 1e-6 else None
    sb_al = np.interp(grid, grid_b - off, np.where(vb, sb, np.nan))
    return CoarseOffset(float(off), float(ncc[k]), ratio, float(fwhm), lags, ncc, grid, np.where(va, sa, np.nan), sb_al)
