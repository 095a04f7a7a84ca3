"""Reprojected 3D boxes and axes drawn on RGB frames (the paper's jitter video).

Pure numpy + OpenCV; used for the MP4 overlay and for the rerun image overlay.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

# 8 corners as (x, y, z) signs, and the 12 edges between them
_SIGNS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]

#: the object's x, y, z axes: segments from the origin (point 0) to points 1-3 of :func:`axis_points`, and their colors
AXIS_PAIRS = [(0, 1), (0, 2), (0, 3)]
AXIS_COLORS = [(255, 0, 0), (0, 255, 0), (0, 0, 255)]

SOURCE_COLORS: dict[str, tuple[int, int, int]] = {
    "raw": (230, 60, 60),
    "refined": (255, 170, 0),
    "rel": (160, 90, 255),
    "fused": (40, 220, 90),
    "gt": (255, 255, 255),
}


def box_corners(size: NDArray[np.float64], center: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Corners of an axis-aligned box in the object frame.

    Parameters
    ----------
    size : ndarray, shape (3,)
        Edge lengths (m).
    center : ndarray, shape (3,), optional

    Returns
    -------
    corners : ndarray, shape (8, 3)
    """
    c = np.zeros(3) if center is None else np.asarray(center, dtype=np.float64)
    return c + _SIGNS * np.asarray(size, dtype=np.float64) / 2


def axis_points(size: NDArray[np.float64]) -> NDArray[np.float64]:
    """The origin and the tips of the x, y, z axes, half the box's largest edge long, shape (4, 3)."""
    L = float(np.max(size)) / 2
    return np.array([[0, 0, 0], [L, 0, 0], [0, L, 0], [0, 0, L]], dtype=np.float64)


def project(points_o: NDArray[np.float64], T_o2c: NDArray[np.float64], K: NDArray[np.float64]) -> NDArray[np.float64]:
    """Project object-frame points with ``T_o2c`` and ``K``.

    Parameters
    ----------
    points_o : ndarray, shape (M, 3)
    T_o2c : ndarray, shape (4, 4)
    K : ndarray, shape (3, 3)

    Returns
    -------
    uv : ndarray, shape (M, 2)
        Pixels; NaN for points behind the camera.
    """
    p = points_o @ T_o2c[:3, :3].T + T_o2c[:3, 3]
    z = p[:, 2:3]
    uv = (p @ K.T)[:, :2] / np.where(z > 1e-6, z, np.nan)
    return uv


def draw_pose(img: NDArray[np.uint8], T_o2c: NDArray[np.float64], K: NDArray[np.float64], size: NDArray[np.float64],
              color: tuple[int, int, int], axes: bool = True, thickness: int = 1) -> NDArray[np.uint8]:
    """Draw the reprojected box (and object axes) of one pose, in place.

    Parameters
    ----------
    img : ndarray, shape (H, W, 3), uint8, RGB
    T_o2c : ndarray, shape (4, 4)
        NaN = nothing drawn.
    K : ndarray, shape (3, 3)
    size : ndarray, shape (3,)
    color : (r, g, b)
    axes : bool
        Draw x (red), y (green), z (blue) axes at the origin, half the box size long.

    Returns
    -------
    img : ndarray
    """
    if not np.isfinite(T_o2c).all():
        return img
    uv = project(box_corners(size), T_o2c, K)
    if not np.isfinite(uv).all():
        return img
    pts = np.round(uv).astype(np.int32)
    for a, b in EDGES:
        cv2.line(img, tuple(pts[a]), tuple(pts[b]), color, thickness, cv2.LINE_AA)
    if axes:
        ax = project(axis_points(size), T_o2c, K)
        if np.isfinite(ax).all():
            for (a, b), c in zip(AXIS_PAIRS, AXIS_COLORS):
                cv2.line(img, tuple(np.round(ax[a]).astype(np.int32)), tuple(np.round(ax[b]).astype(np.int32)), c, thickness + 1,
                         cv2.LINE_AA)
    return img


def overlay_frame(rgb: NDArray[np.uint8], poses: dict[str, NDArray[np.float64]], K: NDArray[np.float64],
                  size: NDArray[np.float64], label: str = "") -> NDArray[np.uint8]:
    """RGB frame with the box of every source drawn and a legend.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3), uint8
    poses : dict
        Source name -> ``T_o2c`` (4, 4) of this frame.
    K : ndarray, shape (3, 3)
    size : ndarray, shape (3,)
    label : str
        Text in the top-left corner (frame number, flags).

    Returns
    -------
    img : ndarray, shape (H, W, 3), uint8
    """
    img = np.ascontiguousarray(rgb.copy())
    for k, (name, T) in enumerate(poses.items()):
        col = SOURCE_COLORS.get(name, (200, 200, 200))
        draw_pose(img, T, K, size, col, axes=(name == "fused"), thickness=2 if name == "fused" else 1)
        cv2.putText(img, name, (8, 36 + 16 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, col, 1, cv2.LINE_AA)
    if label:
        cv2.putText(img, label, (8, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return img
