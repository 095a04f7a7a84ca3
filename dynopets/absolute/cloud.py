"""Object point clouds from masked depth, in the RGB camera frame ``c``.

Depth lives in the depth camera ``d`` and masks in the RGB camera ``c``. Every
valid depth pixel is back-projected in ``d`` (undistorted with the depth
intrinsics), moved to ``c`` with ``T_d2c`` and projected into the RGB image
(with its distortion). A point is kept when it lands inside the eroded mask
and is not hidden, in the RGB view, behind a nearer point of the same pixel
block (a z-buffer that removes background seen past the object's edge by the
depth camera). Its colour is the RGB pixel it lands on.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from dynopets.absolute.model import voxel_thin
from dynopets.geometry.frustum import slab_box_in_depth

Array = NDArray[np.float64]


@dataclass
class Camera:
    """Pinhole camera with OpenCV distortion.

    Attributes
    ----------
    K : ndarray, shape (3, 3)
    dist : ndarray, shape (D,)
    width, height : int
    """

    K: Array
    dist: Array
    width: int
    height: int


def _pixels_to_rays(cam: Camera, u: Array, v: Array) -> Array:
    if not np.any(cam.dist):
        return np.stack([(u - cam.K[0, 2]) / cam.K[0, 0], (v - cam.K[1, 2]) / cam.K[1, 1]], axis=1)
    pts = np.stack([u, v], axis=1).reshape(-1, 1, 2).astype(np.float64)
    return cv2.undistortPoints(pts, cam.K, cam.dist).reshape(-1, 2)


def _project(cam: Camera, X: Array) -> Array:
    if not np.any(cam.dist):
        return np.stack([cam.K[0, 0] * X[:, 0] / X[:, 2] + cam.K[0, 2], cam.K[1, 1] * X[:, 1] / X[:, 2] + cam.K[1, 2]], 1)
    uv, _ = cv2.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.dist)
    return uv.reshape(-1, 2)


def _depth_window(m: NDArray[np.uint8], b: int, shape_d: tuple[int, int], cam_d: Camera, T_d2c: Array, cam_c: Camera,
                  depth_min: float, depth_max: float) -> tuple[int, int, int, int] | None:
    """Depth-image rows ``[r0, r1)`` and columns ``[c0, c1)`` holding every pixel that can land in a z-buffer block of the mask.

    A point is kept only on a mask pixel, and compared only with the points of its ``b x b`` block,
    so points projecting outside the blocks that hold mask pixels change nothing. With both cameras
    pinhole (no distortion) the window is :func:`dynopets.geometry.frustum.slab_box_in_depth` of the
    block-aligned mask box at the valid pixels' RGB depths; ``zc`` of a valid pixel is
    ``z_d (r_3 . ray) + t_z``, whose factor is extreme at the image corners. None (use the whole
    image) with distortion, an empty mask, or a slab that reaches behind a camera.
    """
    if np.any(cam_d.dist) or np.any(cam_c.dist):
        return None
    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    if len(rows) == 0:
        return None
    # block-aligned pixel range, then the continuous projections that round into it (+ 0.5 px of margin)
    u0, u1 = (cols[0] // b) * b - 1.0, (cols[-1] // b) * b + b - 1 + 1.0
    v0, v1 = (rows[0] // b) * b - 1.0, (rows[-1] // b) * b + b - 1 + 1.0
    R, t = np.asarray(T_d2c, dtype=np.float64)[:3, :3], np.asarray(T_d2c, dtype=np.float64)[:3, 3]
    Kd = cam_d.K
    hd, wd = shape_d
    cu = (np.array([0.0, wd - 1.0]) - Kd[0, 2]) / Kd[0, 0]
    cv = (np.array([0.0, hd - 1.0]) - Kd[1, 2]) / Kd[1, 1]
    f = np.array([R[2, 0] * x + R[2, 1] * y + R[2, 2] for x in cu for y in cv])
    if f.min() <= 0:
        return None
    zlo, zhi = max(depth_min * f.min() + t[2], 1e-3), depth_max * f.max() + t[2]
    if zhi <= zlo:
        return None
    return slab_box_in_depth(cam_c.K, Kd, T_d2c, (u0, u1), (v0, v1), (zlo, zhi), shape_d)


def masked_cloud(
    depth_d: NDArray[np.float32], cam_d: Camera, T_d2c: Array, cam_c: Camera, mask_c: NDArray[np.bool_],
    rgb: NDArray[np.uint8] | None, depth_min: float, depth_max: float, erode_px: int, zbuf_block_px: int = 2,
    zbuf_tol_m: float = 0.02, crop: bool = True,
) -> tuple[Array, Array | None]:
    """Object points in the RGB camera frame from masked depth.

    Parameters
    ----------
    depth_d : ndarray, shape (Hd, Wd)
        Metres in the depth camera; 0 = none.
    cam_d, cam_c : Camera
        Depth and RGB cameras.
    T_d2c : ndarray, shape (4, 4)
    mask_c : ndarray of bool, shape (H, W)
        Object mask in the RGB image.
    rgb : ndarray, shape (H, W, 3), optional
    depth_min, depth_max : float
        Valid depth range (m).
    erode_px : int
        Mask erosion (pixels) before use.
    zbuf_block_px, zbuf_tol_m : int, float
        Pixel block size and depth tolerance of the occlusion test.
    crop : bool
        Back-project only the depth window that can reach the mask (:func:`_depth_window`; the same
        points in the same order). False: the whole image (the reference it is tested against).

    Returns
    -------
    points : ndarray, shape (P, 3)
        Metres, frame ``c``.
    colors : ndarray, shape (P, 3) or None
        RGB in [0, 1].
    """
    m = mask_c.astype(np.uint8)
    if erode_px > 0:
        m = cv2.erode(m, np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8))
    valid = (depth_d > depth_min) & (depth_d < depth_max)
    b = max(1, zbuf_block_px)
    win = _depth_window(m, b, depth_d.shape, cam_d, T_d2c, cam_c, depth_min, depth_max) if crop else None
    if win is None:
        vv, uu = np.nonzero(valid)
    else:  # only pixels that can land in a z-buffer block holding mask pixels; row-major, as over the whole image
        r0, r1, c0, c1 = win
        vv, uu = np.nonzero(valid[r0:r1, c0:c1])
        vv += r0
        uu += c0
        if len(uu) == 0 and valid.any():  # what the whole image gives: no point on the mask
            return np.zeros((0, 3)), None if rgb is None else np.zeros((0, 3))
    if len(uu) == 0:
        return np.zeros((0, 3)), None
    z = depth_d[vv, uu].astype(np.float64)
    ray = _pixels_to_rays(cam_d, uu.astype(np.float64), vv.astype(np.float64))
    Xd = np.c_[ray * z[:, None], z]
    Xc = Xd @ T_d2c[:3, :3].T + T_d2c[:3, 3]
    front = Xc[:, 2] > 1e-3
    Xc = Xc[front]
    uv = np.round(_project(cam_c, Xc)).astype(np.int64)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < cam_c.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam_c.height)
    Xc, uv = Xc[inside], uv[inside]
    # z-buffer on pixel blocks: drop points far behind the nearest one of their block
    bw = cam_c.width // b + 1
    key = (uv[:, 1] // b) * bw + uv[:, 0] // b
    zmin = np.full((cam_c.height // b + 1) * bw, np.inf)
    np.minimum.at(zmin, key, Xc[:, 2])
    vis = Xc[:, 2] <= zmin[key] + zbuf_tol_m
    sel = vis & (m[uv[:, 1], uv[:, 0]] > 0)
    Xc, uv = Xc[sel], uv[sel]
    colors = None if rgb is None else rgb[uv[:, 1], uv[:, 0]].astype(np.float64) / 255.0
    return Xc, colors


def downsample(points: Array, colors: Array | None, voxel: float) -> tuple[Array, Array | None]:
    """Voxel-grid averaging (positions and colours), deterministic.

    Parameters
    ----------
    points : ndarray, shape (P, 3)
    colors : ndarray, shape (P, 3) or (P,), or None
    voxel : float

    Returns
    -------
    points : ndarray, shape (Q, 3)
    colors : ndarray, shape (Q, 3) or (Q,), or None
    """
    if len(points) == 0:
        return points, colors
    keys = np.floor(points / voxel).astype(np.int64)
    _, inv, cnt = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    out = np.zeros((len(cnt), 3))
    for j in range(3):
        out[:, j] = np.bincount(inv, points[:, j], len(cnt)) / cnt
    if colors is None:
        return out, None
    c = np.asarray(colors, dtype=np.float64)
    cols = c[:, None] if c.ndim == 1 else c
    g = np.stack([np.bincount(inv, cols[:, j], len(cnt)) / cnt for j in range(cols.shape[1])], axis=1)
    return out, (g[:, 0] if c.ndim == 1 else g)


__all__ = ["Camera", "masked_cloud", "downsample", "voxel_thin"]
