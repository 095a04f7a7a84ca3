"""Where a depth camera sees what lands in a region of another camera (pinhole, no distortion).

Used to cut depth images down to the pixels that can matter before a warp into the
RGB camera (:func:`dynopets.calib.depth_registration.register_depth` with a region
of interest, :func:`dynopets.absolute.cloud.masked_cloud`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def slab_box_in_depth(
    K_c: NDArray[np.float64],
    K_d: NDArray[np.float64],
    T_d2c: NDArray[np.float64],
    u_range: tuple[float, float],
    v_range: tuple[float, float],
    z_range: tuple[float, float],
    shape_d: tuple[int, int],
) -> tuple[int, int, int, int] | None:
    """Depth-image box holding the image of every point projecting into an RGB rectangle at RGB depths in a range.

    The points ``X`` (RGB camera frame) with ``K_c``-projection in ``u_range x v_range`` and
    ``z_range[0] <= Z <= z_range[1]`` form a convex frustum slab (linear constraints for ``Z > 0``);
    a pinhole projection maps it, when it lies in front of the depth camera, to a convex set whose
    extreme points are images of the slab's 8 vertices. The box of those 8 images, grown by one pixel
    before and two after (floor/ceil and rounding), holds it.

    Parameters
    ----------
    K_c, K_d : ndarray, shape (3, 3)
        RGB and depth intrinsics.
    T_d2c : ndarray, shape (4, 4)
        Depth camera frame -> RGB camera frame.
    u_range, v_range : (float, float)
        RGB pixel rectangle (continuous coordinates).
    z_range : (float, float)
        RGB depths, ``0 < z_range[0] <= z_range[1]``.
    shape_d : (int, int)
        Depth image ``(Hd, Wd)``; the box is clipped to it.

    Returns
    -------
    box : (r0, r1, c0, c1) or None
        Rows ``[r0, r1)`` and columns ``[c0, c1)`` (possibly empty); None when the slab reaches
        behind the depth camera (no box holds its image).
    """
    T = np.asarray(T_d2c, dtype=np.float64)
    Kci = np.linalg.inv(np.asarray(K_c, dtype=np.float64))
    X = np.array([z * (Kci @ [u, v, 1.0]) for z in z_range for u in u_range for v in v_range]) - T[:3, 3]
    Xd = X @ T[:3, :3]  # R^T (X_c - t), row-wise
    if Xd[:, 2].min() <= 1e-6:
        return None
    ud = K_d[0, 0] * Xd[:, 0] / Xd[:, 2] + K_d[0, 2]
    vd = K_d[1, 1] * Xd[:, 1] / Xd[:, 2] + K_d[1, 2]
    hd, wd = shape_d
    c0, c1 = max(0, int(np.floor(ud.min())) - 1), min(wd, int(np.ceil(ud.max())) + 2)
    r0, r1 = max(0, int(np.floor(vd.min())) - 1), min(hd, int(np.ceil(vd.max())) + 2)
    return r0, max(r0, r1), c0, max(c0, c1)


__all__ = ["slab_box_in_depth"]
