"""The per-frame loop: place bodies, ray-cast both cameras, apply sensor models, write images.

Image encoding runs in a small thread pool (OpenCV releases the GIL); every
file depends only on its own frame's data and per-frame random generators, so
the output is byte-identical whatever the scheduling.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from dynopets.geometry.se3 import inv_T
from dynopets.session.writer import PNG_FAST, depth_relpath, rgb_relpath, write_depth, write_mask, write_rgb
from dynopets.sim.config import SimParams
from dynopets.sim.render import Renderer, camera_dirs, centre_samples, downsample
from dynopets.sim.sensors import depth_sensor, rgb_sensor, sam2_mask

Arr = NDArray[np.float64]
GT_DEPTH_UNIT_M = 1e-4
# random-stream ids (np.random.default_rng([seed, STREAM, row]))
S_RGB, S_DEPTH, S_MASK, S_QUERY = 101, 102, 103, 104


@dataclass
class FrameJob:
    """Everything the loop needs, computed before it starts.

    Attributes
    ----------
    rows_index : ndarray, shape (N,)
        Frame indices (file names) of the rows of ``frames.csv``.
    T_c2m : ndarray, shape (N, 4, 4)
    body_poses : list of dict
        Per row, ``{body id: T_local2m}`` of the moving bodies.
    T_o2c : ndarray, shape (N, 4, 4) or None
    object_id : int or None
        Body id of the object (mask, tracks).
    hand_ids : tuple of int
        Body ids of the hand and forearm (pixel statistics).
    mask_mode : dict
        ``{row: "partial" | "missing"}``.
    """

    rows_index: NDArray[np.int64]
    T_c2m: Arr
    body_poses: list[dict[int, Arr]]
    T_d2c: Arr
    K_rgb: Arr
    K_depth: Arr
    size_rgb: tuple[int, int]
    size_depth: tuple[int, int]
    ss: int
    T_o2c: Arr | None = None
    object_id: int | None = None
    hand_ids: tuple[int, ...] = ()
    mask_mode: dict[int, str] = field(default_factory=dict)
    write_masks: bool = True


@dataclass
class FrameResults:
    """Per-row outputs of the loop.

    Attributes
    ----------
    rgb_files, depth_files : list of str
    uv_true : ndarray, shape (N, P, 2) or None
        True projections of the track query points.
    vis_true : ndarray, shape (N, P) or None
    points_o : ndarray, shape (P, 3) or None
        Query points in the object frame.
    object_px, hand_px : ndarray, shape (N,)
        Pixels of the exact object mask / of the hand in the RGB image.
    depth_holes : dict of ndarray, shape (N,)
    """

    rgb_files: list[str]
    depth_files: list[str]
    uv_true: Arr | None
    vis_true: NDArray[np.bool_] | None
    points_o: Arr | None
    object_px: NDArray[np.int64]
    hand_px: NDArray[np.int64]
    depth_holes: dict[str, NDArray[np.int64]]


def _project(K: Arr, T_o2c: Arr, pts: Arr) -> tuple[Arr, Arr]:
    """Pixels (P, 2) and camera-frame points (P, 3) of object-frame points."""
    pc = pts @ T_o2c[:3, :3].T + T_o2c[:3, 3]
    uv = (pc[:, :2] / pc[:, 2:3]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return uv, pc


def _visible(renderer: Renderer, T_c2m: Arr, pc: Arr, uv: Arr, size: tuple[int, int], obj: int, tol: float) -> NDArray[np.bool_]:
    """Which track points the RGB camera sees: inside the image, and the first surface on the camera ray
    through the point is the object, within ``tol`` of the point.

    The ray is cast through the point itself, not through the pixel it falls in: a z-buffer lookup needs a
    tolerance for the surface's slope across a pixel, and the one used before (4 mm + 1 % of z, 12.7 mm at
    0.87 m) called points behind a mug's 10 mm base or its walls visible.

    Parameters
    ----------
    renderer : Renderer
        Posed for the frame.
    T_c2m : ndarray, shape (4, 4)
        RGB camera pose.
    pc : ndarray, shape (P, 3)
        Points in the camera frame (m).
    uv : ndarray, shape (P, 2)
        Their projections (px).
    size : (int, int)
        ``(W, H)``.
    obj : int
        Body id of the object.
    tol : float
        Distance (m) between the first hit and the point (float32 ray casting: 1 mm is ample).
    """
    W, H = size
    z = pc[:, 2]
    inside = (uv[:, 0] >= -0.5) & (uv[:, 0] < W - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < H - 0.5) & (z > 0)
    vis = np.zeros(len(pc), bool)
    if inside.any():
        zh, g = renderer.first_hit(pc[inside], T_c2m)
        vis[inside] = (g == obj) & (np.abs(zh - z[inside]) < tol)
    return vis


def _write_gt_depth(path: Path, z: NDArray) -> None:
    q = np.where(np.isfinite(z), np.rint(z / GT_DEPTH_UNIT_M), 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.clip(q, 0, 65535).astype(np.uint16), PNG_FAST):
        raise OSError(f"could not write {path}")


def render_frames(root: Path, job: FrameJob, renderer: Renderer, p: SimParams, seed: int,
                  rows: Sequence[int] | None = None, tick: Callable[[], None] | None = None) -> FrameResults:
    """Render and write frames of a session.

    Parameters
    ----------
    root : Path
        Session folder being built.
    job : FrameJob
    renderer : Renderer
    p : SimParams
    seed : int
    rows : sequence of int, optional
        Rows of ``frames.csv`` to render (default all); the per-row arrays of the
        result are filled for these rows only, so several workers can share a session.
    tick : callable, optional
        Called after every frame (progress).

    Returns
    -------
    results : FrameResults
    """
    W, H = job.size_rgb
    Wd, Hd = job.size_depth
    ss = job.ss
    dirs_rgb = camera_dirs(job.K_rgb, W, H, ss)
    dirs_d = camera_dirs(job.K_depth, Wd, Hd, 1)
    n = len(job.rows_index)
    rows = range(n) if rows is None else rows
    track = job.object_id is not None and job.T_o2c is not None
    res = FrameResults([rgb_relpath(int(i), p.rgb_format) for i in job.rows_index],
                       [depth_relpath(int(i)) for i in job.rows_index], None, None, None,
                       np.zeros(n, np.int64), np.zeros(n, np.int64),
                       {k: np.zeros(n, np.int64) for k in ("grazing", "edge", "dropout")})

    def rgb_view(k: int):
        renderer.set_poses(job.body_poses[k])
        v = renderer.cast(dirs_rgb, job.T_c2m[k], shade=True)
        return v, centre_samples(v.z, ss), centre_samples(v.gid, ss)

    if track:  # query points come from the first frame, whichever rows this call renders
        _, z0, g0 = rgb_view(0)
        res.points_o = _sample_queries(g0 == job.object_id, z0, centre_samples(dirs_rgb, ss), job.T_o2c[0], p.ct_points,
                                       np.random.default_rng([seed, S_QUERY]))
        if res.points_o is not None:
            res.uv_true = np.zeros((n, len(res.points_o), 2))
            res.vis_true = np.zeros((n, len(res.points_o)), bool)
    pending: list[Future] = []
    with ThreadPoolExecutor(max_workers=p.write_workers) as pool:
        for k in rows:
            idx = int(job.rows_index[k])
            v_rgb, z_rgb, gid = rgb_view(k)
            v_d = renderer.cast(dirs_d, job.T_c2m[k] @ job.T_d2c, shade=False)
            rgb8 = rgb_sensor(downsample(v_rgb.rgb, ss), p, np.random.default_rng([seed, S_RGB, idx]))
            depth, stats = depth_sensor(v_d.z, v_d.cos, p, np.random.default_rng([seed, S_DEPTH, idx]))
            for key, val in stats.items():
                res.depth_holes[key][k] = val
            pending.append(pool.submit(write_rgb, root, idx, rgb8, p.rgb_format, p.jpeg_quality))
            pending.append(pool.submit(write_depth, root, idx, depth, p.depth_scale_m))
            if job.hand_ids:
                res.hand_px[k] = int(np.isin(gid, job.hand_ids).sum())
            if job.object_id is not None:
                exact = gid == job.object_id
                res.object_px[k] = int(exact.sum())
                if job.write_masks:
                    mode = job.mask_mode.get(k, "normal")
                    noisy = sam2_mask(exact, p, np.random.default_rng([seed, S_MASK, idx]), mode)
                    pending.append(pool.submit(write_mask, root / "masks", idx, noisy))
                    pending.append(pool.submit(write_mask, root / "ground_truth" / "masks", idx, exact))
                if res.points_o is not None:
                    uv, pc = _project(job.K_rgb, job.T_o2c[k], res.points_o)
                    res.uv_true[k] = uv
                    res.vis_true[k] = _visible(renderer, job.T_c2m[k], pc, uv, (W, H), job.object_id, p.ct_depth_tol_m)
            if p.write_gt_rgb_depth:
                pending.append(pool.submit(_write_gt_depth, root / "ground_truth" / "depth_rgb" / f"{idx:06d}.png", z_rgb))
            if len(pending) > 24:
                for f in pending:
                    f.result()
                pending = []
            if tick is not None:
                tick()
        for f in pending:
            f.result()
    return res


def merge_results(parts: list[tuple[Sequence[int], FrameResults]]) -> FrameResults:
    """Combine the results of workers that rendered disjoint rows of the same session."""
    out = parts[0][1]
    for rows, r in parts[1:]:
        rows = np.asarray(list(rows), dtype=np.int64)
        out.object_px[rows] = r.object_px[rows]
        out.hand_px[rows] = r.hand_px[rows]
        for k in out.depth_holes:
            out.depth_holes[k][rows] = r.depth_holes[k][rows]
        if out.uv_true is not None:
            out.uv_true[rows] = r.uv_true[rows]
            out.vis_true[rows] = r.vis_true[rows]
    return out


def _sample_queries(exact: NDArray[np.bool_], z: NDArray, dirs: NDArray, T_o2c: Arr, n: int,
                    rng: np.random.Generator) -> Arr | None:
    """Query points: random object pixels of the first frame, lifted to the object frame, shape (n, 3).

    Each is lifted along the very ray whose hit gave its depth (``dirs``: the pixels' centre-sample
    directions, z = 1), so it lies on the surface and :func:`_visible` can test it exactly.
    """
    v, u = np.nonzero(exact)
    if len(u) == 0:
        return None
    pick = rng.choice(len(u), size=n, replace=len(u) < n)
    u, v = u[pick], v[pick]
    pc = dirs[v, u].astype(np.float64) * z[v, u].astype(np.float64)[:, None]
    Tinv = inv_T(T_o2c)
    return pc @ Tinv[:3, :3].T + Tinv[:3, 3]
