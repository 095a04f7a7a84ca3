"""Visual odometry on hand-built feature sets: slowly moving points must not bias the relative pose."""

import numpy as np
import pytest

from dynopets.calib.config import VOParams
from dynopets.calib.vo import FrameFeatures, relative_pose
from dynopets.geometry import inv_T, make_T, rot_angle_deg, so3_exp

K = np.array([[563.0, 0, 320.0], [0, 563.0, 240.0], [0, 0, 1]])


def _observe(P_c, desc, rng, k_noise=0.0025, px_noise=0.2):
    """Features of points P_c (camera frame): noisy pixels, noisy depth (sigma = k z^2), back-projected."""
    uv = P_c[:, :2] / P_c[:, 2:] * K[[0, 1], [0, 1]] + K[:2, 2] + rng.normal(0, px_noise, (len(P_c), 2))
    z = P_c[:, 2] + rng.normal(0, 1, len(P_c)) * k_noise * P_c[:, 2] ** 2
    P = np.stack([(uv[:, 0] - K[0, 2]) / K[0, 0] * z, (uv[:, 1] - K[1, 2]) / K[1, 1] * z, z], axis=1)
    return FrameFeatures(uv.astype(np.float32), desc.astype(np.float32), P)


def _scene(seed, n_static=300, n_moving=90):
    """Frames i, j of a static scene plus a slowly moving rigid patch (a forearm near the camera).

    The patch moves 7 mm and turns 0.8 deg between the frames: inside the 3D RANSAC threshold
    (2 cm x max(z^2, 1/4) at 0.8-1 m), but several pixels off the static motion.
    """
    rng = np.random.default_rng(seed)
    T_j2i = make_T(so3_exp(np.radians([1.5, -3.0, 1.0])), np.array([0.03, -0.01, 0.02]))
    S_i = np.stack([rng.uniform(-1.2, 1.2, n_static), rng.uniform(-0.9, 0.9, n_static), rng.uniform(1.5, 3.0, n_static)], 1)
    M_i = np.stack([rng.uniform(-0.35, -0.05, n_moving), rng.uniform(0.0, 0.25, n_moving), rng.uniform(0.8, 1.0, n_moving)], 1)
    D = make_T(so3_exp(np.radians([0.0, 0.8, 0.0])), np.array([0.006, 0.003, 0.0]))  # patch motion, frame-i coordinates
    M_i2 = M_i @ D[:3, :3].T + D[:3, 3]
    T_i2j = inv_T(T_j2i)
    Pi = np.vstack([S_i, M_i])
    Pj = np.vstack([S_i, M_i2]) @ T_i2j[:3, :3].T + T_i2j[:3, 3]
    desc = rng.normal(0, 1, (len(Pi), 128))
    fi = _observe(Pi, desc, rng)
    fj = _observe(Pj, desc + rng.normal(0, 0.05, desc.shape), rng)
    return fi, fj, T_j2i, n_static


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_slow_movers_inside_the_3d_threshold_are_rejected_in_pixels(seed):
    fi, fj, T_true, n_static = _scene(seed)
    p = VOParams()
    T, n = relative_pose(fi, fj, K, p, np.random.default_rng(seed))
    T0, n0 = relative_pose(fi, fj, K, p.model_copy(update={"pnp_ransac_px": 0.0, "reproj_iters": 0}), np.random.default_rng(seed))
    # oracle: the same estimator on the static points only
    st = FrameFeatures(fi.uv[:n_static], fi.desc[:n_static], fi.P[:n_static])
    sj = FrameFeatures(fj.uv[:n_static], fj.desc[:n_static], fj.P[:n_static])
    Ts, _ = relative_pose(st, sj, K, p, np.random.default_rng(seed))
    err = lambda A: rot_angle_deg(A[:3, :3].T @ T_true[:3, :3])  # noqa: E731
    assert n0 > n_static + 30, "the scene must put movers inside the 3D threshold (else it tests nothing)"
    assert err(T0) > 0.05, "without the pixel re-selection the movers must bias the rotation"
    assert n <= n_static + 3  # movers dropped (a few may sit on the static motion by chance)
    assert err(T) < max(2 * err(Ts), 0.01)
    assert np.linalg.norm(T[:3, 3] - T_true[:3, 3]) < 0.002


def test_reselection_keeps_a_static_scene():
    fi, fj, T_true, n_static = _scene(5, n_moving=0)
    T, n = relative_pose(fi, fj, K, VOParams(), np.random.default_rng(0))
    assert n >= 0.95 * n_static  # 3 robust sigmas of the pixel noise drop almost nothing
    assert rot_angle_deg(T[:3, :3].T @ T_true[:3, :3]) < 0.01
