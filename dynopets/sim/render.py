"""CPU ray casting of the scene with Open3D's ``RaycastingScene`` (Embree, headless).

Per frame the bodies are placed in the Mocap world (static ones once), the BVH
is rebuilt (milliseconds for the ~10-50k triangles of a scene) and one ray per
pixel (or ``ss x ss`` for supersampling) is cast per camera. Ray directions are
``R_c2m K^-1 [u, v, 1]`` with pixel centres at integer coordinates (OpenCV), so
the returned ``t_hit`` *is* the z-depth in that camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import open3d as o3d
from numpy.typing import NDArray

from dynopets.sim.bodies import Body

F32 = NDArray[np.float32]
NO_HIT = -1


def camera_dirs(K: NDArray, width: int, height: int, ss: int = 1) -> F32:
    """Camera-frame ray directions with z = 1, shape (H*ss, W*ss, 3).

    Sub-pixel sample ``(a, b)`` of pixel ``(u, v)`` is at ``u + (a + 0.5)/ss - 0.5``.
    """
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    us = (np.arange(width * ss) + 0.5) / ss - 0.5
    vs = (np.arange(height * ss) + 0.5) / ss - 0.5
    u, v = np.meshgrid(us, vs)
    d = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], -1)
    return d.astype(np.float32)


@dataclass
class View:
    """Ray-cast result of one camera.

    Attributes
    ----------
    z : ndarray, shape (H, W), float32
        z-depth in the camera (m); inf where nothing was hit.
    gid : ndarray, shape (H, W), int32
        Body index hit (``NO_HIT`` = -1).
    cos : ndarray, shape (H, W), float32
        |cos| of the angle between the ray and the geometric surface normal.
    rgb : ndarray, shape (H, W, 3), float32 or None
        Shaded colour in [0, 1] (before sensor effects).
    """

    z: F32
    gid: NDArray[np.int32]
    cos: F32
    rgb: F32 | None


class Renderer:
    """Ray caster for a fixed list of bodies.

    Parameters
    ----------
    bodies : list of Body
        Index in the list = body id (``View.gid``).
    static_poses : dict
        ``{body id: T_local2m}`` of bodies that never move (placed once).
    ambient, key, head : float
        Light strengths (ambient, directional key light, light at the camera).
    light_dir : array-like, shape (3,)
        Direction towards the key light, world frame.
    nthreads : int
        Ray-casting threads (0 = all cores).
    """

    def __init__(self, bodies: list[Body], static_poses: dict[int, NDArray], ambient: float, key: float, head: float,
                 light_dir, nthreads: int = 0):
        self.nthreads = int(nthreads)
        self.bodies = bodies
        self.static = {i: self._place(bodies[i], T) for i, T in static_poses.items()}
        self.ambient, self.key, self.head = np.float32(ambient), np.float32(key), np.float32(head)
        L = np.asarray(light_dir, dtype=np.float64)
        self.L = (L / np.linalg.norm(L)).astype(np.float32)
        self.poses: dict[int, NDArray] = dict(static_poses)
        self.scene: o3d.t.geometry.RaycastingScene | None = None
        self._dir_cache: dict[int, tuple[F32, F32]] = {}

    @staticmethod
    def _place(body: Body, T: NDArray) -> F32:
        R, t = T[:3, :3].astype(np.float32), T[:3, 3].astype(np.float32)
        return np.ascontiguousarray(body.vertices @ R.T + t)

    def set_poses(self, poses: dict[int, NDArray]) -> None:
        """Place the moving bodies (``{body id: T_local2m}``) and rebuild the BVH.

        Bodies missing from ``poses`` and from the static set are hidden.
        """
        self.poses = {**{i: self.poses[i] for i in self.static}, **poses}
        sc = o3d.t.geometry.RaycastingScene()
        self._gid_map = np.full(len(self.bodies) + 1, NO_HIT, dtype=np.int32)
        for k, i in enumerate(sorted(self.poses)):
            V = self.static[i] if i in self.static else self._place(self.bodies[i], self.poses[i])
            gid = sc.add_triangles(o3d.core.Tensor(V), o3d.core.Tensor(self.bodies[i].triangles))
            self._gid_map[gid] = i
        self.scene = sc

    def cast(self, dirs_c: F32, T_c2m: NDArray, shade: bool) -> View:
        """Cast the rays of one camera.

        Parameters
        ----------
        dirs_c : ndarray, shape (H, W, 3)
            Camera-frame directions with z = 1 (:func:`camera_dirs`).
        T_c2m : ndarray, shape (4, 4)
            Camera pose in the world.
        shade : bool
            Also compute the shaded colour.

        Returns
        -------
        view : View
        """
        H, W = dirs_c.shape[:2]
        key = id(dirs_c)
        if key not in self._dir_cache:
            flat = np.ascontiguousarray(dirs_c.reshape(-1, 3), dtype=np.float32)
            self._dir_cache[key] = (flat, (1.0 / np.sqrt(np.einsum("ij,ij->i", flat, flat))).astype(np.float32))
        flat, inv_len = self._dir_cache[key]
        R = T_c2m[:3, :3].astype(np.float32)
        o = T_c2m[:3, 3].astype(np.float32)
        d = flat @ R.T
        res, gid = self._cast_rays(o, d)
        z = res["t_hit"].numpy()
        hit = gid >= 0
        fn = res["primitive_normals"].numpy()
        fdot = np.einsum("ij,ij->i", fn, d) * inv_len
        cos = np.abs(fdot)
        rgb = None
        if shade:
            rgb = np.empty((len(d), 3), np.float32)
            rgb[:] = np.array([0.25, 0.27, 0.3], np.float32)
            prim = res["primitive_ids"].numpy()
            bary = res["primitive_uvs"].numpy()
            counts = np.bincount(gid[hit], minlength=len(self.bodies))
            for g in np.flatnonzero(counts):
                sel = np.flatnonzero(gid == g)
                rgb[sel] = self._shade(int(g), sel, o, d, inv_len, z, fn, fdot, prim, bary)
        return View(z.reshape(H, W), gid.reshape(H, W), cos.reshape(H, W), None if rgb is None else rgb.reshape(H, W, 3))

    def first_hit(self, points_c: NDArray, T_c2m: NDArray) -> tuple[NDArray, NDArray]:
        """First surface on the camera ray through each camera-frame point.

        Parameters
        ----------
        points_c : ndarray, shape (N, 3)
            Points in the camera frame (m), ``z > 0``.
        T_c2m : ndarray, shape (4, 4)
            Camera pose in the world.

        Returns
        -------
        z : ndarray, shape (N,), float32
            z-depth of the first hit (inf where none).
        gid : ndarray, shape (N,), int32
            Body id hit first (``NO_HIT`` where none).
        """
        pc = np.asarray(points_c, dtype=np.float64)
        d = (pc / pc[:, 2:3]) @ T_c2m[:3, :3].T  # z = 1 in the camera: t_hit is the z-depth
        res, gid = self._cast_rays(T_c2m[:3, 3], d)
        return res["t_hit"].numpy(), gid

    def _cast_rays(self, o: NDArray, d: NDArray) -> tuple[dict, NDArray]:
        """Open3D's ray cast from origin ``o`` (3,) along ``d`` (N, 3) (as float32), and the body id hit per ray."""
        rays = np.empty((len(d), 6), np.float32)
        rays[:, :3] = o
        rays[:, 3:] = d
        res = self.scene.cast_rays(o3d.core.Tensor(rays), nthreads=self.nthreads)
        # Embree's invalid id (2^32 - 1) is clipped onto the last LUT entry, which is NO_HIT
        gid = self._gid_map[np.minimum(res["geometry_ids"].numpy(), np.uint32(len(self._gid_map) - 1))]
        return res, gid

    def _shade(self, g: int, sel, o, d, inv_len, z, fn, fdot, prim, bary) -> F32:
        """Lambert + ambient + head light for the hits ``sel`` on body ``g``, shape (len(sel), 3)."""
        b = self.bodies[g]
        T = self.poses[g]
        Rb = T[:3, :3].astype(np.float32)
        ds = d[sel]
        p_loc = (o - T[:3, 3].astype(np.float32) + z[sel, None] * ds) @ Rb
        front = fdot[sel] <= 0
        need_tri = b.needs_triangles
        t_ = prim[sel].astype(np.int64) if need_tri else None
        w = bary[sel] if need_tri else None
        if b.smooth:
            corners = b.triangles[t_]
            w0 = (1.0 - w[:, 0] - w[:, 1])[:, None]
            n = w0 * b.normals[corners[:, 0]] + w[:, 0:1] * b.normals[corners[:, 1]] + w[:, 1:2] * b.normals[corners[:, 2]]
            n = n @ Rb.T
            n *= (1.0 / np.maximum(np.sqrt(np.einsum("ij,ij->i", n, n)), 1e-9))[:, None]
        else:
            n = fn[sel].copy()
        # vertex and face normals share the winding; turn both towards the camera (two-sided shading)
        n[~front] *= -1.0
        alb = b.albedo(t_, w, p_loc)
        lam = self.ambient + self.key * np.maximum(n @ self.L, 0.0)
        lam += self.head * np.maximum(-np.einsum("ij,ij->i", n, ds) * inv_len[sel], 0.0)
        return alb * lam[:, None]


def downsample(img: NDArray, ss: int) -> NDArray:
    """Box-filter an image rendered at ``ss`` x resolution back to the nominal size."""
    if ss == 1:
        return img
    h, w = img.shape[0] // ss, img.shape[1] // ss
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)


def centre_samples(a: NDArray, ss: int) -> NDArray:
    """Pick one sub-sample per pixel (index ``ss // 2``) from a supersampled buffer."""
    return a if ss == 1 else a[ss // 2::ss, ss // 2::ss]
