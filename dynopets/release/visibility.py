"""BOP ground-truth meta information by ray casting: silhouettes, visibility, ``scene_gt_info``.

Definitions follow the BOP toolkit (``scripts/calc_gt_info.py`` and
``bop_toolkit_lib/visibility.py``; Hodan et al., "On Evaluation of 6D Object
Pose Estimation", ECCVW 2016, eq. 14; BOP Challenge 2019 visibility):

- The model is rendered in its annotated pose; ``d_model`` is its depth.
- Depth images are turned into *distance* images (along the ray):
  ``dist = z * sqrt(1 + x_n^2 + y_n^2)`` with normalised coordinates
  ``x_n = (u - cx) / fx``, ``y_n = (v - cy) / fy``.
- A model pixel is visible if the model surface is not behind the measured
  scene: ``dist_model - dist_scene <= delta``. In mode ``bop19`` pixels
  without a measurement (``d_scene == 0``) count as visible; in ``bop18`` as not.
- ``px_count_all`` counts the whole silhouette, including the part outside
  the image (rendered on a canvas ``factor`` times the image, as BOP's 3x);
  ``px_count_valid`` the in-image silhouette pixels with depth;
  ``px_count_visib`` the visible ones; ``visib_fract = visib / all``.
- ``bbox_obj`` (whole silhouette, may extend past the image) and
  ``bbox_visib`` are ``[x, y, w, h]`` with ``w = x_max - x_min`` as in
  ``bop_toolkit_lib.misc.calc_2d_bbox``; both are ``[-1, -1, -1, -1]`` when
  nothing is visible.

Rendering is one Open3D ``RaycastingScene.cast_rays`` call per frame over
the pixels of the model's projected bounding box only. The BVH is built once
in the object frame; rays are moved into it, so nothing is rebuilt per frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dynopets.release.config import ReleaseParams
from dynopets.release.model import ObjectModel
from dynopets.release.occlusion import hole_state_from_depth_camera, ray_norm, visible_bop, visible_hysteresis


@dataclass(frozen=True)
class GtInfo:
    """Per-annotation meta information and masks.

    Attributes
    ----------
    info : dict
        The ``scene_gt_info.json`` entry.
    mask : ndarray, shape (H, W), bool
        In-image silhouette.
    mask_visib : ndarray, shape (H, W), bool
        Visible part.
    render : Render
        The silhouette (model depth at its pixels).
    """

    info: dict[str, Any]
    mask: NDArray[np.bool_]
    mask_visib: NDArray[np.bool_]
    render: "Render"


def bbox_xywh(xs: NDArray, ys: NDArray) -> list[int]:
    """BOP 2D box ``[x, y, w, h]`` of pixel coordinates (``w = x_max - x_min``)."""
    if len(xs) == 0:
        return [-1, -1, -1, -1]
    x0, y0, x1, y1 = int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())
    return [x0, y0, x1 - x0, y1 - y0]


class ModelRenderer:
    """Depth renderer of one object model by ray casting.

    Parameters
    ----------
    model : ObjectModel
        Mesh in frame ``o``, metres.
    """

    def __init__(self, model: ObjectModel):
        import open3d as o3d

        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(model.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(model.faces, dtype=np.uint32)),
        )
        self._o3d = o3d
        self.vertices = np.asarray(model.vertices, dtype=np.float64)

    def _region(self, T_o2c: NDArray, K: NDArray, canvas: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        """Pixel box ``(u0, v0, u1, v1)`` (inclusive-exclusive) of the model's projection, within the canvas."""
        p = self.vertices @ T_o2c[:3, :3].T + T_o2c[:3, 3]
        cu0, cv0, cu1, cv1 = canvas
        if (p[:, 2] <= 1e-6).any():  # crosses the camera plane: projection is unbounded, use the canvas
            return canvas
        u = K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]
        v = K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]
        u0 = max(int(np.floor(u.min())) - 1, cu0)
        v0 = max(int(np.floor(v.min())) - 1, cv0)
        u1 = min(int(np.ceil(u.max())) + 2, cu1)
        v1 = min(int(np.ceil(v.max())) + 2, cv1)
        return u0, v0, max(u1, u0), max(v1, v0)

    def render(self, T_o2c: NDArray, K: NDArray, size: tuple[int, int], factor: int = 3) -> Render:
        """Ray cast the model's z-depth.

        Parameters
        ----------
        T_o2c : ndarray, shape (4, 4)
            Object -> camera, metres.
        K : ndarray, shape (3, 3)
        size : (int, int)
            Image ``(H, W)``.
        factor : int
            Canvas size in images (odd: the image is centred in it).

        Returns
        -------
        render : Render
        """
        H, W = size
        m = (factor - 1) // 2
        canvas = (-m * W, -m * H, (m + 1) * W, (m + 1) * H)
        T_o2c = np.asarray(T_o2c, dtype=np.float64)
        u0, v0, u1, v1 = self._region(T_o2c, K, canvas)
        empty = np.zeros(0, np.int64)
        if u1 <= u0 or v1 <= v0:
            return Render(empty, empty, np.zeros(0, np.float32), 0, [-1, -1, -1, -1], (H, W))
        uu, vv = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
        uu, vv = uu.ravel(), vv.ravel()
        xn = (uu - K[0, 2]) / K[0, 0]
        yn = (vv - K[1, 2]) / K[1, 1]
        R_c2o = T_o2c[:3, :3].T
        rays = np.empty((len(uu), 6), np.float32)
        rays[:, :3] = -R_c2o @ T_o2c[:3, 3]
        # direction (xn, yn, 1) in the camera: the ray parameter t_hit is then the z-depth
        rays[:, 3:] = xn[:, None] * R_c2o[:, 0] + yn[:, None] * R_c2o[:, 1] + R_c2o[:, 2]
        t = self._scene.cast_rays(self._o3d.core.Tensor(rays))["t_hit"].numpy()
        hit = np.isfinite(t) & (t > 0)
        us, vs, t = uu[hit], vv[hit], t[hit]
        inside = (us >= 0) & (us < W) & (vs >= 0) & (vs < H)
        return Render(us[inside], vs[inside], t[inside], int(hit.sum()), bbox_xywh(us, vs), (H, W))


@dataclass(frozen=True)
class Render:
    """Ray-cast silhouette of a model.

    Attributes
    ----------
    u, v : ndarray, shape (M,), int64
        In-image silhouette pixels (column, row).
    z : ndarray, shape (M,), float32
        Model z-depth there (m).
    px_count_all : int
        Silhouette pixels on the whole canvas (including outside the image).
    bbox_obj : list of int
        ``[x, y, w, h]`` of the whole silhouette (image coordinates).
    size : (int, int)
        Image ``(H, W)``.
    """

    u: NDArray[np.int64]
    v: NDArray[np.int64]
    z: NDArray[np.float32]
    px_count_all: int
    bbox_obj: list[int]
    size: tuple[int, int]

    def depth(self) -> NDArray[np.float32]:
        """Model z-depth image (m), 0 off the model, shape (H, W)."""
        d = np.zeros(self.size, np.float32)
        d[self.v, self.u] = self.z
        return d


def gt_info(
    renderer: ModelRenderer,
    T_o2c: NDArray,
    K: NDArray,
    depth_scene: NDArray,
    params: ReleaseParams,
    depth_unit_mm: float = 1.0,
    depth_camera: tuple[NDArray, NDArray, NDArray] | None = None,
) -> GtInfo:
    """``scene_gt_info`` entry and masks of one annotation (work proportional to the silhouette).

    Parameters
    ----------
    renderer : ModelRenderer
    T_o2c : ndarray, shape (4, 4)
        Annotated pose, metres.
    K : ndarray, shape (3, 3)
    depth_scene : ndarray, shape (H, W)
        Measured depth in the RGB camera, 0 = none, in units of ``depth_unit_mm``;
        use the values as written to the release (after quantisation), as
        BOP's script reads them.
    params : ReleaseParams
        ``visib_method``, ``visib_delta_mm``, ``visib_delta_low_mm``,
        ``visib_hole_radius_px``, ``visib_mode``, ``render_canvas_factor``.
    depth_unit_mm : float
        mm per unit of ``depth_scene`` (the BOP ``depth_scale`` for a raw PNG).
    depth_camera : (depth_d_mm, K_d, T_d2c), optional
        Raw depth (mm, depth camera), its matrix and the depth -> RGB extrinsic (m): holes of the
        registered depth are then tested along the depth camera's ray
        (:func:`~dynopets.release.occlusion.hole_state_from_depth_camera`, ``hysteresis`` only).

    Returns
    -------
    info : GtInfo
    """
    H, W = depth_scene.shape
    r = renderer.render(T_o2c, K, (H, W), params.render_canvas_factor)
    d_s = depth_scene[r.v, r.u].astype(np.float64) * depth_unit_mm
    d_m = r.z.astype(np.float64) * 1000.0
    norm = ray_norm(K, (H, W))[r.v, r.u]
    if params.visib_method == "bop":
        vis = visible_bop(d_s, d_m, norm, params.visib_delta_mm, params.visib_mode)
    else:
        hs = None
        if depth_camera is not None and params.visib_hole_ray_test:
            hole = d_s <= 0
            hs = np.full(len(d_s), -1, np.int8)
            hs[hole] = hole_state_from_depth_camera(r.u[hole], r.v[hole], d_m[hole], K, depth_camera[0], depth_camera[1],
                                                    depth_camera[2], params.visib_delta_low_mm, params.visib_delta_mm)
        vis = visible_hysteresis(r.u, r.v, d_s, d_m, norm, params.visib_delta_mm, params.visib_delta_low_mm,
                                 params.visib_hole_radius_px, params.visib_mode == "bop19",
                                 params.visib_self_radius_px, params.visib_occluder_min_px, hs)
    mask = np.zeros((H, W), bool)
    mask[r.v, r.u] = True
    mask_visib = np.zeros((H, W), bool)
    mask_visib[r.v[vis], r.u[vis]] = True
    n_visib = int(vis.sum())
    info = {
        "bbox_obj": r.bbox_obj if n_visib > 0 else [-1, -1, -1, -1],
        "bbox_visib": bbox_xywh(r.u[vis], r.v[vis]),
        "px_count_all": r.px_count_all,
        "px_count_valid": int((d_s > 0).sum()),
        "px_count_visib": n_visib,
        "visib_fract": float(n_visib / r.px_count_all) if r.px_count_all > 0 else 0.0,
    }
    return GtInfo(info, mask, mask_visib, r)
