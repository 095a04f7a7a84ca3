"""Depth consistency of absolute estimates: does the posed model agree with the measured depth and mask?

A smooth burst of wrong estimates (a slowly growing offset) passes any motion-model test, and where the
hand covers the object the relative edges that could contradict it are missing too. The images can: the
model, placed at the estimated pose, must lie on the measured surface. This is the check the paper's
annotators made by eye, as a number.

Per frame, for points ``p`` sampled uniformly on the model surface:

1. ``p_c = T_o2c p``; keep the points that project into the RGB image and are visible: not behind the
   model itself, by a point z-buffer of the model's vertices on a grid of ``zbuffer_cell_px`` pixels
   (independent of the mesh's triangle winding, and right for concave shapes such as a mug's inside);
2. look the point up in the raw depth camera (``T_c2d p_c``, depth intrinsics; no registration needed) and
   in the object mask (RGB camera); ``r = z_measured - z_model``;
3. a point *inside* the mask contradicts the pose if ``|r| > tol``; a point *outside* the mask contradicts
   it if the depth there is behind the model by more than ``tol`` (the camera sees background where the
   object should be). A point outside the mask with depth in front of it is occluded (the hand) and
   does not count either way;
4. the score is the contradicted fraction of the counted points (``support``); fewer than
   ``min_support`` counted points give NaN (not judged).

A frame is vetoed when its score exceeds ``max(floor, m + z * 1.4826 * MAD)``, with ``m`` the median of
the judged scores within ``baseline_window`` frames around it and MAD over the whole session, and so are
the consecutive frames around it above the weaker ``max(weak_floor, m + weak_z * 1.4826 * MAD)``
(hysteresis: a burst's ramps go with its peak). Without masks every in-view point is counted as "inside".

The model must be in the poses' object frame. For the built-in estimator it is by construction; imported
poses are in the frame of the mesh FoundationPose was given, which should be the CAD stage's
``model/model.obj``. When the session's median score exceeds ``max_median`` the model evidently does
not fit the poses at all (a different object frame), and the check vetoes nothing and says so
(:attr:`DepthCheck.note`) instead of rejecting every frame.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from dynopets.absolute.config import DepthCheckParams
from dynopets.absolute.errors import AbsoluteError
from dynopets.geometry.se3 import inv_T

MAD_TO_SIGMA = 1.4826


@dataclass
class DepthCheck:
    """Per-frame depth consistency (rows as in the estimates).

    Attributes
    ----------
    score : ndarray, shape (N,)
        Contradicted fraction of the counted model points (NaN: no estimate or too few points).
    support : ndarray of int, shape (N,)
        Counted points.
    median_mm : ndarray, shape (N,)
        Median ``|z_measured - z_model|`` of the in-mask points (mm; NaN without any).
    threshold : ndarray, shape (N,)
        The veto threshold each frame was held to (relative to its local median; NaN where not judged).
    veto : ndarray of bool, shape (N,)
    note : str
        Why nothing was vetoed although frames were judged ('' otherwise).
    """

    score: NDArray[np.float64]
    support: NDArray[np.int64]
    median_mm: NDArray[np.float64]
    threshold: NDArray[np.float64]
    veto: NDArray[np.bool_]
    note: str = ""


def surface_samples(vertices: NDArray[np.float64], triangles: NDArray[np.int64], n: int, seed: int
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Area-uniform points on a triangle mesh with their face normals.

    Parameters
    ----------
    vertices : ndarray, shape (V, 3)
    triangles : ndarray of int, shape (F, 3)
        Counter-clockwise seen from outside.
    n : int
    seed : int

    Returns
    -------
    points, normals : ndarray, shape (n, 3)
    """
    V, F = np.asarray(vertices, np.float64), np.asarray(triangles, np.int64)
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    cr = np.cross(e1, e2)
    area = 0.5 * np.linalg.norm(cr, axis=1)
    if not np.isfinite(area).all() or area.sum() <= 0:
        raise AbsoluteError("model mesh has no surface area; cannot sample points for the depth check")
    rng = np.random.default_rng(seed)
    tri = rng.choice(len(F), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    pts = V[F[tri, 0]] + u[:, None] * e1[tri] + v[:, None] * e2[tri]
    nrm = cr[tri] / np.maximum(2 * area[tri], 1e-300)[:, None]
    return pts, nrm


def frame_consistency(
    T_o2c: NDArray[np.float64], depth: NDArray[np.float32], mask: NDArray[np.bool_] | None,
    K_rgb: NDArray[np.float64], rgb_shape: tuple[int, int], K_depth: NDArray[np.float64], T_c2d: NDArray[np.float64],
    pts: NDArray[np.float64], occ: NDArray[np.float64], tol: float, cell_px: int = 4,
) -> tuple[float, int, float]:
    """Contradicted fraction, counted points and in-mask median residual of one posed model.

    Parameters
    ----------
    T_o2c : ndarray, shape (4, 4)
    depth : ndarray, shape (Hd, Wd)
        Metres in the depth camera, 0 = none.
    mask : ndarray of bool, shape (H, W), or None
    K_rgb : ndarray, shape (3, 3)
    rgb_shape : (int, int)
        ``(H, W)`` of the RGB image.
    K_depth : ndarray, shape (3, 3)
    T_c2d : ndarray, shape (4, 4)
        RGB camera to depth camera.
    pts : ndarray, shape (M, 3)
        Model points to test (object frame).
    occ : ndarray, shape (K, 3)
        Model points that may hide them (the z-buffer; object frame).
    tol : float
        Metres; also the visibility margin behind the z-buffer.
    cell_px : int
        Z-buffer cell size (RGB pixels).

    Returns
    -------
    score : float
        NaN when no point is counted.
    support : int
    median_mm : float
    """
    R, t = T_o2c[:3, :3], T_o2c[:3, 3]
    H, W = rgb_shape
    gh, gw = -(-H // cell_px), -(-W // cell_px)

    def project(P):
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = P @ K_rgb.T
            u, v = np.floor(uv[:, 0] / uv[:, 2]), np.floor(uv[:, 1] / uv[:, 2])
        ok = (P[:, 2] > 1e-3) & (u >= 0) & (v >= 0) & (u < W) & (v < H)
        return u, v, ok

    po = occ @ R.T + t
    uo, vo, oko = project(po)
    zbuf = np.full(gh * gw, np.inf)
    cell_o = (vo[oko] // cell_px).astype(np.int64) * gw + (uo[oko] // cell_px).astype(np.int64)
    np.minimum.at(zbuf, cell_o, po[oko, 2])
    pc = pts @ R.T + t
    u, v, ok = project(pc)
    idx = np.flatnonzero(ok)
    cell = (v[idx] // cell_px).astype(np.int64) * gw + (u[idx] // cell_px).astype(np.int64)
    idx = idx[pc[idx, 2] <= zbuf[cell] + tol]  # visible: not behind the model's own front surface
    pd = pc[idx] @ T_c2d[:3, :3].T + T_c2d[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        q = pd @ K_depth.T
        qu, qv = np.round(q[:, 0] / q[:, 2]), np.round(q[:, 1] / q[:, 2])
    Hd, Wd = depth.shape
    ind = (pd[:, 2] > 1e-3) & (qu >= 0) & (qv >= 0) & (qu < Wd) & (qv < Hd)
    idx, pd, qu, qv = idx[ind], pd[ind], qu[ind].astype(np.int64), qv[ind].astype(np.int64)
    z = depth[qv, qu].astype(np.float64)
    has = z > 0
    idx, pd, z = idx[has], pd[has], z[has]
    r = z - pd[:, 2]
    inside = np.ones(len(idx), bool) if mask is None else mask[v[idx].astype(np.int64), u[idx].astype(np.int64)]
    counted = inside | (r > tol)  # outside the mask: background behind the model contradicts; an occluder in front is excused
    bad = (inside & (np.abs(r) > tol)) | (~inside & (r > tol))
    n = int(counted.sum())
    score = float(bad.sum() / n) if n else float("nan")
    med = float(np.median(np.abs(r[inside])) * 1e3) if inside.any() else float("nan")
    return score, n, med


def session_consistency(
    session, frame_index: NDArray[np.int64], T_o2c: NDArray[np.float64], valid: NDArray[np.bool_],
    mesh_path: str | os.PathLike, p: DepthCheckParams, progress: bool = False,
) -> DepthCheck:
    """Depth consistency of every estimate of a session.

    Parameters
    ----------
    session : dynopets.session.Session
    frame_index : ndarray of int, shape (N,)
        Frames of the estimates.
    T_o2c : ndarray, shape (N, 4, 4)
    valid : ndarray of bool, shape (N,)
        Rows with an estimate.
    mesh_path : path
        Canonical model (frame ``o``, metres).
    p : DepthCheckParams
    progress : bool

    Returns
    -------
    check : DepthCheck
    """
    import open3d as o3d

    m = o3d.io.read_triangle_mesh(str(mesh_path))
    if len(m.triangles) == 0:
        raise AbsoluteError(f"{mesh_path}: no triangles; the depth check needs the canonical model mesh")
    V = np.asarray(m.vertices)
    pts, _ = surface_samples(V, np.asarray(m.triangles), p.n_points, p.seed)
    rng = np.random.default_rng(p.seed + 1)
    occ = np.concatenate([V if len(V) <= p.zbuffer_points else V[rng.choice(len(V), p.zbuffer_points, replace=False)], pts])
    row = {int(f): k for k, f in enumerate(session.frame_ids)}
    n = len(frame_index)
    score, med = np.full(n, np.nan), np.full(n, np.nan)
    support = np.zeros(n, np.int64)
    T_c2d = inv_T(session.T_d2c)
    rgb_shape = (int(session.meta.sensor.rgb.height), int(session.meta.sensor.rgb.width))
    todo = [k for k in range(n) if valid[k] and int(frame_index[k]) in row]

    def images(k: int):
        i = row[int(frame_index[k])]
        return session.depth(i), session.mask(i)

    def consistency(T, depth, mask):
        return frame_consistency(T, depth, mask, session.K_rgb, rgb_shape, session.K_depth, T_c2d, pts, occ, p.tol_m,
                                 p.zbuffer_cell_px)

    bar = None
    if progress:
        from rich.progress import Progress

        bar = Progress(transient=True)
        bar.start()
        task = bar.add_task("depth check", total=len(todo))
    try:
        for k in todo:
            score[k], support[k], med[k] = consistency(T_o2c[k], *images(k))
            if bar is not None:
                bar.advance(task)
    finally:
        if bar is not None:
            bar.stop()
    judged = np.isfinite(score) & (support >= p.min_support)
    score[~judged] = np.nan
    s = score[judged]
    strong, note = np.full(n, np.nan), ""
    veto = np.zeros(n, bool)
    if len(s):
        mad = float(np.median(np.abs(s - np.median(s))))
        base = _local_median(score, p.baseline_window)
        strong = np.where(judged, np.maximum(p.floor, base + p.z_threshold * MAD_TO_SIGMA * mad), np.nan)
        if float(np.median(s)) > p.max_median:
            note = (f"{Path(mesh_path).name}: the model contradicts the measured depth at the median frame ({np.median(s):.2f} of its "
                    f"points, > {p.max_median}): it is not in the poses' object frame (give FoundationPose the CAD stage's "
                    f"model/model.obj), so the depth check vetoes nothing")
            def scores(Ts, k):  # the frame's images read once for all candidate poses
                depth, mask = images(k)
                return [consistency(T, depth, mask)[0] for T in Ts]

            note += _hint_text(scores, T_o2c, np.flatnonzero(judged), p)
        else:
            weak = np.maximum(p.weak_floor, base + p.weak_z * MAD_TO_SIGMA * mad)
            veto = _hysteresis(score, judged, strong, weak)
    return DepthCheck(score, support, med, strong, veto, note)


def _hint_text(score_fn, T_o2c, rows, p: DepthCheckParams) -> str:
    """The frame hint (:mod:`dynopets.absolute.framehint`) as a sentence for the note ('' when none fits)."""
    from dynopets.absolute.framehint import axes_text, frame_hint

    R, best, ident = frame_hint(score_fn, T_o2c, rows)
    if not best <= p.max_median or np.allclose(R, np.eye(3)):
        return ""
    return (f". The poses fit the model with its axes rotated ({axes_text(R)}: median contradicted {best:.2f} against "
            f"{ident:.2f}), i.e. T_o2c = T_x2c @ [[R, 0], [0, 1]] with R = {np.round(R).astype(int).tolist()}: the estimator's "
            "mesh uses other axes than the CAD stage's model")


def smooth_with_depth_check(est, params, sym, session=None, mesh_path=None, progress: bool = False):
    """The smooth stage's work: the depth check (when ``session`` and ``mesh_path`` are given and it is
    enabled), then :func:`~dynopets.absolute.smoother.smooth_estimates` with its vetoes.

    Parameters
    ----------
    est : AbsoluteEstimates
    params : AbsoluteParams
        ``depth_check`` and ``smoother`` are used.
    sym : SymmetryGroup or None
    session : dynopets.session.Session, optional
    mesh_path : path, optional
        Model in the estimates' object frame.
    progress : bool

    Returns
    -------
    result : SmoothResult
    check : DepthCheck or None
    """
    from dynopets.absolute.smoother import smooth_estimates

    check = None
    if session is not None and mesh_path is not None and params.depth_check.enabled:
        check = session_consistency(session, est.frame_index, est.T_o2c, est.valid, mesh_path, params.depth_check, progress)
    res = smooth_estimates(est, params.smoother, sym, progress=progress, veto=None if check is None else check.veto)
    return res, check


def _local_median(score: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """Median of the judged scores within ``window`` rows around each row (NaN-aware), shape (N,).

    Some stretches score higher than others although their poses are right (the object far away or seen
    edge-on, where more of its points lie near the silhouette); a burst, shorter than the window, does not
    move the local median much.
    """
    import warnings

    from numpy.lib.stride_tricks import sliding_window_view

    h = window // 2
    pad = np.concatenate([np.full(h, np.nan), score, np.full(h, np.nan)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows
        out = np.nanmedian(sliding_window_view(pad, 2 * h + 1), axis=1)
    return np.where(np.isfinite(out), out, np.nanmedian(score))


def _hysteresis(score: NDArray[np.float64], judged: NDArray[np.bool_], strong, weak) -> NDArray[np.bool_]:
    """Frames above ``strong``, grown along consecutive rows above ``weak`` (a burst's ramps with it).

    ``strong`` and ``weak`` are scalars or per-row arrays.

    Vetoing only the worst frames of a smooth burst leaves its ramps, which then pass the smoother's motion
    test as a short consistent segment; hysteresis (as in Canny's edge linking) takes the ramps too.
    """
    veto = judged & (score > strong)
    above = judged & (score > np.minimum(weak, strong))
    n = len(score)
    for k in np.flatnonzero(veto):
        for step in (-1, 1):
            j = k + step
            while 0 <= j < n and above[j] and not veto[j]:
                veto[j] = True
                j += step
    return veto
