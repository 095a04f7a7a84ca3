"""Depth anchors: absolute poses from aligning the CAD model to the frame's own masked depth.

Where the absolute estimator failed (a burst the smoother rejected and interpolated) and the
tracker lost the object too (fast motion: no relative edge), nothing in the pose graph
observes the frame; its fused pose is the smoother's constant-velocity interpolation. The
frame's depth still observes the object. A depth anchor aligns the canonical model to the
masked depth of that frame with point-to-plane ICP (:func:`align_degeneracy_aware`: no step
along directions the visible surface leaves free), starting from the fused pose and from the
absolute prior, and :mod:`dynopets.fusion.anchoring` adds the better fit as one more prior
factor with the information of the alignment itself.

Information. At the aligned pose the point-to-plane cost is
``E(delta) = sum_i (n_i . (Exp(delta) X x_i - q_i))^2`` with the left perturbation ``delta =
[omega, nu]`` of ``X = T_c2o`` (object frame; ``dr_i/d delta = [(x'_i x n_i)^T, n_i^T]``, Low
2004). With residual variance ``sigma^2`` (the inliers' mean squared residual) the
Gauss-Newton information is ``H = J^T J / sigma^2`` (Censi, "An accurate closed-form estimate
of ICP's covariance", ICRA 2007, for the same first-order argument). The scene points of one
frame are not independent (voxel averages of one depth image, systematic scan-vs-sensor
differences), so ``H`` is scaled by ``information_scale``. The pose-graph node ``X`` is
perturbed on the right, ``X Exp(xi)``; ``Exp(delta) X = X Exp(Ad(X^-1) delta)``, so the node
information is ``Ad(X)^T H Ad(X)``. Directions the surface does not constrain (the axis of a
can, the axis of a mug whose handle is hidden) get (nearly) zero information, as they should;
eigenvalues are floored at ``min_eigenvalue`` so that LM's linear systems stay determinate.

Gates: enough scene points, ICP fitness and RMSE, and a correction from the fused pose no larger than
``max_correction_mm`` / ``max_correction_deg`` (a larger one is another basin of the cost, not a
refinement). Which frames are anchored, the model-frame check and the depth witness are in
:mod:`dynopets.fusion.anchoring`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from dynopets.absolute.cloud import Camera, downsample, masked_cloud
from dynopets.absolute.ekf import exp3
from dynopets.absolute.model import ModelCloud, load_model_cloud
from dynopets.fusion.config import AnchorParams
from dynopets.geometry.se3 import adjoint, inv_T, rot_angle_deg

if TYPE_CHECKING:
    from dynopets.session.loader import Session

Array = NDArray[np.float64]


@dataclass
class Anchor:
    """One frame's depth alignment.

    Attributes
    ----------
    frame : int
        Frame index.
    T_c2o : ndarray, shape (4, 4)
        Aligned node value ``inv(T_o2c)``.
    info : ndarray, shape (6, 6)
        Information in the node tangent ``[omega, v]`` (1/rad^2, 1/m^2).
    n_points : int
        Scene points after voxel averaging.
    fitness, rmse_mm : float
        ICP inlier fraction and point-to-plane RMS residual (mm).
    correction_mm, correction_deg : float
        Move of the object (its origin in the camera frame) and its rotation, from the initial
        (fused) pose to the aligned one.
    used : bool
    reason : str
        Why it is not used ('' when used).
    """

    frame: int
    T_c2o: Array
    info: Array
    n_points: int
    fitness: float
    rmse_mm: float
    correction_mm: float
    correction_deg: float
    used: bool
    reason: str


def _point_to_plane(src: Array, model: ModelCloud, T_c2o: Array, max_dist: float) -> tuple[Array, Array]:
    """Residuals ``n . (x' - q)`` (K,) and Jacobians ``[(x' x n)^T, n^T]`` (K, 6) of the scene points with a
    model point within ``max_dist`` at ``T_c2o`` (left perturbation, object frame)."""
    x = src @ T_c2o[:3, :3].T + T_c2o[:3, 3]
    d, j = model.nearest(x, max_dist)
    ok = np.isfinite(d)
    xo, q, nq = x[ok], model.points[j[ok]], model.normals[j[ok]]
    return ((xo - q) * nq).sum(axis=1), np.hstack([np.cross(xo, nq), nq])


def _floor_eigenvalues(L: Array, min_eig: float) -> Array:
    """The symmetric part of ``L`` with its eigenvalues raised to at least ``min_eig``."""
    w, V = np.linalg.eigh(0.5 * (L + L.T))
    return (V * np.maximum(w, min_eig)) @ V.T


def alignment_information(src: Array, model: ModelCloud, T_c2o: Array, max_dist: float) -> tuple[Array, float, int]:
    """Gauss-Newton information of a point-to-plane alignment, in the left perturbation of ``T_c2o``.

    Parameters
    ----------
    src : ndarray, shape (P, 3)
        Scene points, camera frame (m).
    model : ModelCloud
    T_c2o : ndarray, shape (4, 4)
        The aligned pose.
    max_dist : float
        Correspondence distance (m).

    Returns
    -------
    H : ndarray, shape (6, 6)
        ``J^T J / sigma^2`` for ``Exp(delta) T_c2o``, ``delta = [omega, nu]`` (zero with fewer than 6 inliers).
    sigma2 : float
        Mean squared point-to-plane residual of the inliers (m^2).
    n : int
        Inliers.
    """
    r, J = _point_to_plane(src, model, T_c2o, max_dist)
    if len(r) < 6:
        return np.zeros((6, 6)), float("nan"), len(r)
    sigma2 = float(np.mean(r * r))
    return J.T @ J / max(sigma2, 1e-12), sigma2, len(r)


def align_degeneracy_aware(
    src: Array, model: ModelCloud, X0: Array, max_dist: float, iterations: int, huber: float, tol: float,
    min_ratio: float,
) -> tuple[Array, float]:
    """Point-to-plane ICP that does not move along directions the surface leaves unconstrained.

    Gauss-Newton on ``sum w_i (n_i . (Exp(delta) X x_i - q_i))^2`` (Huber weights ``w_i``), as
    :func:`dynopets.absolute.icp.icp`, except for the step: with the rotation columns of the
    Jacobian divided by the model's radius ``rho`` (so both blocks are in metres), the normal
    matrix is eigen-decomposed and the step is taken only along eigenvectors whose eigenvalue is
    at least ``min_ratio`` times the largest (the "solution remapping" of Zhang, Kaess and Singh,
    "On degeneracy of optimization-based state estimation problems", ICRA 2016). The side of a
    cylinder constrains neither the rotation about nor the slide along its axis; plain
    Gauss-Newton random-walks there (tens of mm in a few iterations at an unchanged RMSE).

    Parameters
    ----------
    src : ndarray, shape (P, 3)
        Scene points, camera frame (m).
    model : ModelCloud
    X0 : ndarray, shape (4, 4)
        Initial ``T_c2o``.
    max_dist : float
        Correspondence distance (m); twice this during the first half of the iterations.
    iterations : int
    huber : float
        Huber scale of the residual (m).
    tol : float
        Stop when the (scaled) update is below this.
    min_ratio : float
        Eigenvalue ratio below which a direction gets no step.

    Returns
    -------
    X : ndarray, shape (4, 4)
        Aligned ``T_c2o``.
    fitness : float
        Fraction of scene points with a model point within ``max_dist`` at ``X``.
    """
    X = np.asarray(X0, dtype=np.float64).copy()
    rho = max(0.5 * model.diameter, 1e-3)
    S = np.r_[np.full(3, 1.0 / rho), np.ones(3)]  # delta = S * delta_scaled
    for it in range(iterations):
        r, J = _point_to_plane(src, model, X, 2.0 * max_dist if it < iterations // 2 else max_dist)
        if len(r) < 6:
            break
        w = np.where(np.abs(r) <= huber, 1.0, huber / np.maximum(np.abs(r), 1e-12))
        J = J * S
        A = (J * w[:, None]).T @ J
        b = -(J * w[:, None]).T @ r
        ev, V = np.linalg.eigh(A)
        keep = ev >= min_ratio * ev[-1]
        step = V[:, keep] @ ((V[:, keep].T @ b) / ev[keep])
        delta = S * step
        dT = np.eye(4)
        dT[:3, :3], dT[:3, 3] = exp3(delta[:3]), delta[3:]
        X = dT @ X
        if np.linalg.norm(step) < tol:
            break
    x = src @ X[:3, :3].T + X[:3, 3]
    d, _ = model.nearest(x, max_dist)
    return X, float(np.isfinite(d).mean()) if len(src) else 0.0


def node_information(H: Array, T_c2o: Array, scale: float, min_eig: float) -> Array:
    """Information of the left-perturbation ``H`` moved to the node's right tangent, scaled and floored.

    ``Exp(delta) X = X Exp(Ad(X^-1) delta)`` gives ``Lambda = scale * Ad(X)^T H Ad(X)``; its
    eigenvalues are then raised to at least ``min_eig``.

    Returns
    -------
    info : ndarray, shape (6, 6)
    """
    A = adjoint(T_c2o)
    return _floor_eigenvalues(scale * (A.T @ H @ A), min_eig)


def position_information(L: Array, T_o2c: Array, min_eig: float) -> Array:
    """Keep only what an anchor says about the object's position: its rotation is marginalised out.

    With the node tangent ``xi = [omega, v]`` (``T_true = Exp(xi) T_o2c`` about the camera origin),
    the object origin ``p`` moves by ``dp = v + omega x p``; in the coordinates ``[omega, dp]``,
    ``xi = M [omega; dp]`` with ``M = [[I, 0], [skew(p), I]]``. The information ``M^T L M`` is
    reduced to ``dp`` by the Schur complement (the rotation treated as unknown) and mapped back:
    ``M^-T diag(0, S) M^-1``, eigenvalues floored at ``min_eig``.

    Parameters
    ----------
    L : ndarray, shape (6, 6)
        Node-tangent information.
    T_o2c : ndarray, shape (4, 4)
        The pose it was computed at.
    min_eig : float

    Returns
    -------
    info : ndarray, shape (6, 6)
    """
    from dynopets.geometry.se3 import skew

    M = np.eye(6)
    M[3:, :3] = skew(T_o2c[:3, 3])
    Lp = M.T @ L @ M
    S = Lp[3:, 3:] - Lp[3:, :3] @ np.linalg.solve(Lp[:3, :3], Lp[:3, 3:])
    Mi = np.linalg.inv(M)
    B = np.zeros((6, 6))
    B[3:, 3:] = 0.5 * (S + S.T)
    return _floor_eigenvalues(Mi.T @ B @ Mi, min_eig)


class DepthAnchors:
    """Aligns the model to a session's masked depth (callable by :func:`dynopets.fusion.fuse.fuse`).

    Parameters
    ----------
    session : path or Session
        Session folder (depth, masks, sensor), or an open session (e.g. with a frame cache).
    model_path : path
        Canonical mesh (frame o, metres).
    params : AnchorParams
    """

    def __init__(self, session: str | os.PathLike | Session, model_path: str | os.PathLike, params: AnchorParams):
        from dynopets.session.loader import as_session

        self.s = as_session(session)
        self.p = params
        self.row = {int(f): r for r, f in enumerate(self.s.frame_ids)}
        # nearest-point grid: cells of grid_cell_m, reaching the ICP's widest correspondence distance
        self.model = load_model_cloud(model_path, params.model_points, params.model_voxel_m, params.seed, params.grid_cell_m,
                                      2 * params.max_dist_factor * params.voxel_m)
        sen = self.s.meta.sensor
        self.cam_c = Camera(sen.rgb.K, np.asarray(sen.rgb.distortion), sen.rgb.width, sen.rgb.height)
        self.cam_d = Camera(sen.depth.K, np.asarray(sen.depth.distortion), sen.depth.width, sen.depth.height)

    def _strided(self, depth: NDArray[np.float32]) -> tuple[NDArray[np.float32], Camera]:
        """Every s-th depth pixel (s from ``max_depth_pixels``) and the matching intrinsics.

        Pixel ``(u', v')`` of the strided image is pixel ``(s u', s v')``, so ``f' = f / s`` and
        ``c' = c / s`` exactly (distortion acts on normalised coordinates and is unchanged). The
        4 mm voxels hold several pixels at 640x480 either way.
        """
        h, w = depth.shape
        s = max(1, int(np.ceil(np.sqrt(h * w / self.p.max_depth_pixels))))
        if s == 1:
            return depth, self.cam_d
        K = self.cam_d.K.copy()
        K[:2] /= s
        return depth[::s, ::s], Camera(K, self.cam_d.dist, (w + s - 1) // s, (h + s - 1) // s)

    @property
    def available(self) -> bool:
        """False when the session has no masks (nothing says which depth is the object)."""
        return self.s.meta.masks is not None

    def align_all(self, frames: list[int], T_o2c: list[Array], T_o2c_alt: list[Array | None]) -> list[Anchor]:
        """:meth:`align` over many frames, on ``params.workers`` processes (results in input order).

        Each alignment is independent and deterministic, so the result does not depend on the
        number of workers (tested). The alignment is many small numpy operations that hold the
        GIL (two threads were no faster than one), so the frames go, interleaved in
        ``4 x workers`` chunks, to the process-wide pool (:mod:`dynopets.io.procpool`), whose
        workers the relative edges have usually started already.
        """
        if self.p.workers <= 1 or len(frames) < 2 * self.p.workers:
            return [self.align(f, T, A) for f, T, A in zip(frames, T_o2c, T_o2c_alt)]
        from dynopets.io.procpool import shared_pool

        self.model.nearest(np.zeros((1, 3)), 0.0)  # build the (lazily filled) lookup grid once, before pickling
        n = len(frames)
        k = min(n, 4 * self.p.workers)
        pool = shared_pool(self.p.workers)
        futs = [pool.submit(_align_chunk, self, frames[c::k], T_o2c[c::k], T_o2c_alt[c::k]) for c in range(k)]
        out: list[Anchor | None] = [None] * n
        for c, f in enumerate(futs):
            out[c::k] = f.result()
        return out  # type: ignore[return-value]

    def align(self, frame: int, T_o2c: Array, T_o2c_alt: Array | None = None) -> Anchor:
        """Align frame ``frame`` starting from ``T_o2c`` (and ``T_o2c_alt``) and apply the gates.

        Parameters
        ----------
        frame : int
            Frame index (``frames.csv``).
        T_o2c : ndarray, shape (4, 4)
            Initial pose (the fused one); the gates measure the correction from it.
        T_o2c_alt : ndarray, shape (4, 4), optional
            A second start (the absolute prior): the alignment with the smaller point-to-plane
            RMSE is kept. A fused pose pulled off by wrong relative edges can start the ICP in
            a biased basin along the surface's weak directions; the prior may not.

        Returns
        -------
        anchor : Anchor
        """
        p = self.p
        T_o2c = np.asarray(T_o2c, dtype=np.float64)
        X0 = inv_T(T_o2c)
        i = self.row[int(frame)]
        mask = self.s.mask(i)
        pts = np.zeros((0, 3))
        if mask is not None and mask.any():
            depth, cam_d = self._strided(self.s.depth(i))
            pts, _ = masked_cloud(depth, cam_d, self.s.T_d2c, self.cam_c, mask, None, p.depth_min_m, p.depth_max_m, p.mask_erode_px)
            pts, _ = downsample(pts, None, p.voxel_m)
        nothing = Anchor(int(frame), X0, np.zeros((6, 6)), len(pts), 0.0, float("nan"), float("nan"), float("nan"), False, "")
        if len(pts) < p.min_points:
            nothing.reason = f"{len(pts)} masked depth points < {p.min_points}"
            return nothing
        max_dist = p.max_dist_factor * p.voxel_m
        best = None
        starts = [X0]
        if T_o2c_alt is not None:
            Ta = np.asarray(T_o2c_alt, dtype=np.float64)
            if (np.linalg.norm(Ta[:3, 3] - T_o2c[:3, 3]) > 5e-4
                    or rot_angle_deg((Ta[:3, :3].T @ T_o2c[:3, :3])) > 0.1):  # a distinct second start
                starts.append(inv_T(Ta))
        for S in starts:
            X, fitness = align_degeneracy_aware(pts, self.model, S, max_dist, p.iterations, p.voxel_m, p.tolerance, p.degenerate_ratio)
            H, sigma2, _ = alignment_information(pts, self.model, X, max_dist)
            if best is None or (np.isfinite(sigma2) and not sigma2 >= best[3]):
                best = (X, fitness, H, sigma2)
        X, fitness, H, sigma2 = best
        T_new = inv_T(X)
        info = node_information(H, X, p.information_scale, p.min_eigenvalue)
        if not p.use_rotation:
            info = position_information(info, T_new, p.min_eigenvalue)
        a = Anchor(int(frame), X, info, len(pts), fitness,
                   float(np.sqrt(sigma2) * 1e3) if np.isfinite(sigma2) else float("nan"),
                   float(np.linalg.norm(T_new[:3, 3] - T_o2c[:3, 3]) * 1e3), float(rot_angle_deg((T_o2c @ X)[:3, :3])), True, "")
        why = []
        if a.fitness < p.min_fitness:
            why.append(f"fitness {a.fitness:.2f} < {p.min_fitness}")
        if not a.rmse_mm <= p.max_rmse_mm:
            why.append(f"rmse {a.rmse_mm:.2f} mm > {p.max_rmse_mm}")
        if a.correction_mm > p.max_correction_mm or a.correction_deg > p.max_correction_deg:
            why.append(f"correction {a.correction_mm:.1f} mm / {a.correction_deg:.1f} deg > {p.max_correction_mm} / {p.max_correction_deg}")
        if why:
            a.used, a.reason, a.info = False, "; ".join(why), np.zeros((6, 6))
        return a


def _align_chunk(anchors: DepthAnchors, frames: list[int], T_o2c: list[Array], T_o2c_alt: list[Array | None]) -> list[Anchor]:
    """:meth:`DepthAnchors.align` of some frames, in a worker process."""
    return [anchors.align(f, T, A) for f, T, A in zip(frames, T_o2c, T_o2c_alt)]
