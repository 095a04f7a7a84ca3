"""Synchronise a capture session with its Mocap stream and map every frame to ``T_c2m``.

1. Masked RGB-D visual odometry (:mod:`dynopets.calib.vo`) gives relative camera
   motions for frame pairs at the lags ``calib.sync.pair_lags``.
2. Coarse offset: cross-correlation of the VO and Mocap angular-speed profiles.
3. Refinement: offset (and drift) minimising the rotational misalignment of VO
   and Mocap relative rotations (:func:`dynopets.calib.timesync.refine_offset`),
   conjugated by the calibrated hand-eye rotation (``align: handeye``, default)
   or by the Horn alignment (``align: horn``, independent of the hand-eye). The
   Horn rotation at the optimum is reported against the hand-eye rotation as a
   consistency check.
4. ``t_mocap = t_device + offset + drift * t_device``; the Mocap stream is
   smoothed (:mod:`dynopets.calib.mocap_smooth`) and interpolated;
   ``T_c2m = T_cb2m(t_mocap) @ T_c2cb`` for every frame; frames outside the
   Mocap coverage or inside a Mocap gap wider than ``max_gap_s`` are invalid
   (identity pose, ``valid = False``), never extrapolated.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from dynopets.calib.calib_session import progress_bar
from dynopets.calib.config import CalibParams
from dynopets.calib.errors import CalibError
from dynopets.calib.handeye import jsonable, stats
from dynopets.calib.mocap_smooth import smooth_poses
from dynopets.calib.offset_refine import refine_offset
from dynopets.calib.timesync import CoarseOffset, RelRotations, clean_stream, coarse_offset
from dynopets.calib.vo import relative_pose
from dynopets.calib.vo_stream import feature_stream
from dynopets.geometry import interpolate_poses, inv_T, pose_to_tum_row, rot_angle_deg
from dynopets.io import atomic_dir, atomic_write_text, write_tum
from dynopets.session import Session


@dataclass
class RelPoses:
    """Relative camera motions from VO: ``T[k] = T_j2i`` for frame rows ``i[k] < j[k]``."""

    i: NDArray[np.int64]
    j: NDArray[np.int64]
    T: NDArray[np.float64]
    n_inliers: NDArray[np.int64]

    def rotations(self, t: NDArray, weighted: bool = False) -> RelRotations:
        """Relative rotations on the clock ``t`` (frame rows); ``weighted``: information ~ inlier count.

        A pair's rotation is estimated from ``n`` features with independent pixel noise, so its
        variance falls as ``1 / n`` (same geometry): weight ``n / median(n)``.
        """
        w = None
        if weighted and len(self.n_inliers) and np.median(self.n_inliers) > 0:
            w = self.n_inliers / float(np.median(self.n_inliers))
        return RelRotations(t[self.i], t[self.j], self.T[:, :3, :3], self.j - self.i, w)


@dataclass
class SyncResult:
    """Clock map and per-frame camera poses in the Mocap world.

    Attributes
    ----------
    offset_s, drift : float
        ``t_mocap = t_device + offset_s + drift * t_device``.
    frame_index, t_device, t_mocap : ndarray, shape (N,)
    T_c2m : ndarray, shape (N, 4, 4)
        Identity where invalid.
    valid : ndarray of bool, shape (N,)
    quality : dict
        Correlation peak, rotation residual after alignment, hand-eye consistency, VO coverage.
    coarse : CoarseOffset
    """

    offset_s: float
    drift: float
    frame_index: NDArray[np.int64]
    t_device: NDArray[np.float64]
    t_mocap: NDArray[np.float64]
    T_c2m: NDArray[np.float64]
    valid: NDArray[np.bool_]
    quality: dict = field(default_factory=dict)
    coarse: CoarseOffset | None = None

    def summary(self) -> dict:
        """JSON-ready summary (non-finite figures become null)."""
        return jsonable({"time_offset_s": self.offset_s, "clock_drift": self.drift,
                "map": "t_mocap = t_device + time_offset_s + clock_drift * t_device",
                "n_frames": int(len(self.valid)), "n_valid": int(self.valid.sum()), "quality": self.quality})


def vo_pairs(session: Session, params: CalibParams, seed: int = 0, progress: bool = False) -> RelPoses:
    """Masked VO relative motions of a session for all frame pairs ``(i, i + lag)``.

    The frames' features come from ``calib.sync.workers`` processes (:mod:`dynopets.calib.vo_stream`); the
    pairs are solved here in frame order with one generator, so the result does not depend on it.
    """
    vp, lags = params.vo, params.sync.pair_lags
    rng = np.random.default_rng(seed)
    feats: dict[int, object] = {}
    out_i, out_j, out_T, out_n = [], [], [], []
    N = session.n_frames
    with progress_bar(progress) as bar:
        task = bar.add_task("visual odometry", total=N) if bar else None
        for j, fj in enumerate(feature_stream(session, params, params.sync.workers)):
            feats[j] = fj
            for L in lags:
                i = j - L
                if i < 0:
                    continue
                T, n = relative_pose(feats[i], feats[j], session.K_rgb, vp, rng)
                if T is not None:
                    out_i.append(i)
                    out_j.append(j)
                    out_T.append(T)
                    out_n.append(n)
            feats.pop(j - max(lags), None)
            if bar:
                bar.advance(task)
    return RelPoses(np.asarray(out_i, np.int64), np.asarray(out_j, np.int64), np.asarray(out_T).reshape(-1, 4, 4),
                    np.asarray(out_n, np.int64))


def synchronise(rel: RelPoses, frame_index: NDArray, t_device: NDArray, t_body: NDArray, T_cb2m: NDArray,
                T_c2cb: NDArray, params: CalibParams, estimate_drift: bool | None = None) -> SyncResult:
    """Clock offset from VO relative motions and the frame-to-Mocap mapping.

    Parameters
    ----------
    rel : RelPoses
        VO relative motions between frame rows.
    frame_index, t_device : ndarray, shape (N,)
    t_body, T_cb2m : ndarray, shapes (M,), (M, 4, 4)
        Mocap camera body (NaN rows = dropouts).
    T_c2cb : ndarray, shape (4, 4)
        Hand-eye transform.
    params : CalibParams
    estimate_drift : bool, optional

    Returns
    -------
    result : SyncResult
    """
    sp = params.sync
    t_body, T_cb2m = clean_stream(t_body, T_cb2m, "Mocap camera body")
    T_cb2m = smooth_poses(t_body, T_cb2m, sp.mocap_smooth_s)
    t_device = np.asarray(t_device, dtype=np.float64)
    if len(rel.i) < 10:
        raise CalibError(f"not enough data: visual odometry registered only {len(rel.i)} frame pairs; "
                         "the background needs texture and valid depth outside the object mask")
    rr = rel.rotations(t_device, weighted=sp.weight_by_inliers)
    co = coarse_offset(rr, t_body, T_cb2m, sp)
    X = np.asarray(T_c2cb, float)[:3, :3] if sp.align == "handeye" else None
    ro = refine_offset(rr, t_body, T_cb2m, co.offset_s, sp, estimate_drift=estimate_drift, X=X)
    t_m = t_device + ro.offset_s + ro.drift * t_device
    Tb, valid = interpolate_poses(t_body, T_cb2m, t_m, max_gap=sp.max_gap_s)
    T_c2m = Tb @ T_c2cb
    T_c2m[~valid] = np.eye(4)
    res = ro.residual_deg[np.isfinite(ro.residual_deg)]
    q = {"coarse_offset_s": co.offset_s, "peak_ncc": co.peak_ncc, "peak_ratio": co.peak_ratio, "peak_fwhm_s": co.fwhm_s,
         "rotation_residual_deg": stats(res), "n_vo_pairs": int(len(rel.i)),
         "handeye_rotation_disagreement_deg": float(rot_angle_deg(ro.R_c2cb.T @ T_c2cb[:3, :3]))}
    ok = valid[rel.i] & valid[rel.j]
    if ok.any():  # VO translation vs Mocap-derived camera motion, through the hand-eye transform
        M = inv_T(T_c2m[rel.i[ok]]) @ T_c2m[rel.j[ok]]
        q["vo_translation_residual_m"] = stats(np.linalg.norm(M[:, :3, 3] - rel.T[ok, :3, 3], axis=1))
    # unmodelled drift: offsets of time windows along a line; clock error at the session ends if ignored
    q["window_drift"], q["n_drift_windows"] = ro.window_drift, ro.n_windows
    q["window_drift_clock_error_s"] = abs(ro.window_drift - ro.drift) * 0.5 * float(np.ptp(t_device))
    warn = []
    if co.peak_ratio is not None and co.peak_ratio < sp.min_peak_ratio:
        warn.append(f"ambiguous correlation peak (ratio {co.peak_ratio:.2f} < {sp.min_peak_ratio}); check the offset")
    # two windows (captures under 12 s) have no redundancy: their offsets scatter by 1-2 ms (measured), no warning
    if ro.n_windows >= 3 and q["window_drift_clock_error_s"] > sp.drift_warn_s:
        warn.append(f"clock drift: the offsets of time windows drift by {ro.window_drift:.2e} s/s, a clock error of "
                    f"{q['window_drift_clock_error_s'] * 1e3:.1f} ms at the session ends with drift {ro.drift:.2e}; "
                    "enable calib.sync.estimate_drift")
    if warn:
        q["warning"] = "; ".join(warn)
    return SyncResult(ro.offset_s, ro.drift, np.asarray(frame_index, np.int64), t_device, t_m, T_c2m, valid, q, co)


def synchronise_session(root: str | os.PathLike, T_c2cb: NDArray, params: CalibParams, seed: int = 0,
                        estimate_drift: bool | None = None, progress: bool = False) -> SyncResult:
    """VO + :func:`synchronise` for a capture session folder."""
    s = Session(root)
    if s.mocap_camera is None:
        raise CalibError(f"{s.root}/session.yaml: no mocap.camera_body stream; nothing to synchronise with")
    with threadpool_limits(1, user_api="blas"):
        rel = vo_pairs(s, params, seed, progress)
        mc = s.mocap_camera
        return synchronise(rel, s.frame_ids, s.timestamps, mc.t, mc.T, np.asarray(T_c2cb, float), params, estimate_drift)


def write_sync(out: str | os.PathLike, res: SyncResult, source: dict | None = None) -> Path:
    """Write the folder ``out`` atomically (replacing it): ``sync.json``, ``camera_poses.csv``,
    ``T_c2m.txt`` (TUM, valid frames, device clock) and ``sync_profiles.png``."""
    from dynopets.calib.plots import plot_sync

    out = Path(out)
    with atomic_dir(out, replaces=("sync.json",)) as tmp:  # the folder appears complete or not at all
        atomic_write_text(tmp / "sync.json", json.dumps(res.summary() | {"source": jsonable(source or {})}, indent=2, allow_nan=False) + "\n")
        rows = ["frame,t_device,t_mocap,valid,x,y,z,qx,qy,qz,qw"]
        tum = pose_to_tum_row(res.T_c2m)
        for k in range(len(res.valid)):
            vals = ",".join(f"{v:.9f}" for v in tum[k]) if res.valid[k] else ",,,,,,"
            rows.append(f"{res.frame_index[k]},{res.t_device[k]:.9f},{res.t_mocap[k]:.9f},{int(res.valid[k])},{vals}")
        atomic_write_text(tmp / "camera_poses.csv", "\n".join(rows) + "\n")
        write_tum(tmp / "T_c2m.txt", res.t_device[res.valid], res.T_c2m[res.valid])
        if res.coarse is not None:
            plot_sync(tmp / "sync_profiles.png", res.coarse, res.offset_s, res.drift)
    return out
