"""SE(3) helpers against GTSAM's independent implementation."""

import gtsam
import numpy as np
import pytest

from dynopets.geometry import (
    adjoint,
    canonical_quat_xyzw,
    check_poses,
    GeometryError,
    interpolate_poses,
    inv_T,
    matrix_to_quat_xyzw,
    quat_xyzw_to_matrix,
    se3_exp,
    se3_log,
    so3_exp,
    so3_log,
)


def _rand_xi(rng, n):
    xi = rng.normal(size=(n, 6))
    xi[:, :3] *= rng.uniform(0, 3.0, size=(n, 1)) / np.linalg.norm(xi[:, :3], axis=1, keepdims=True)
    return xi


def test_se3_exp_log_match_gtsam():
    rng = np.random.default_rng(0)
    xi = _rand_xi(rng, 50)
    T = se3_exp(xi)
    for x, Ti in zip(xi, T):
        G = gtsam.Pose3.Expmap(x).matrix()
        np.testing.assert_allclose(Ti, G, atol=1e-12)
        np.testing.assert_allclose(se3_log(Ti), gtsam.Pose3.Logmap(gtsam.Pose3(G)), atol=1e-9)


def test_single_vector_exp_is_the_batched_formula_bit_for_bit():
    """se3_exp's fast path for one (6,) vector gives exactly what the batched expressions give, for
    zero, tiny (both small-angle branches), ordinary and large angles; and matches GTSAM."""
    from dynopets.geometry.se3 import _left_jacobian_so3, make_T

    rng = np.random.default_rng(5)
    for k in range(4000):
        xi = rng.normal(size=6) * 10 ** rng.uniform(-12, 0.6)
        if k % 7 == 0:
            xi[:3] = 0.0
        elif k % 7 == 1:
            xi[:3] *= 1e-7 / np.linalg.norm(xi[:3])  # between the 1e-8 and 1e-6 branch thresholds
        w, v = xi[:3], xi[3:]
        ref = make_T(so3_exp(w), np.einsum("...ij,...j->...i", _left_jacobian_so3(w), v))
        got = se3_exp(xi)
        assert np.array_equal(got, ref), (k, xi, np.abs(got - ref).max())
        if k % 50 == 0:
            np.testing.assert_allclose(got, gtsam.Pose3.Expmap(xi).matrix(), atol=1e-12)


def test_adjoint_matches_gtsam_and_identity():
    rng = np.random.default_rng(1)
    T = se3_exp(_rand_xi(rng, 10))
    xi = _rand_xi(rng, 10) * 0.1
    for Ti, x in zip(T, xi):
        np.testing.assert_allclose(adjoint(Ti), gtsam.Pose3(Ti).AdjointMap(), atol=1e-12)
        np.testing.assert_allclose(Ti @ se3_exp(x) @ inv_T(Ti), se3_exp(adjoint(Ti) @ x), atol=1e-10)


def test_so3_log_near_pi_and_zero():
    for ang in [0.0, 1e-10, 1e-4, np.pi - 1e-7, np.pi]:
        w = np.array([0.3, -0.5, 0.81])
        w = w / np.linalg.norm(w) * ang
        w2 = so3_log(so3_exp(w))
        np.testing.assert_allclose(so3_exp(w2), so3_exp(w), atol=1e-9)


def test_quaternion_roundtrip_and_sign():
    rng = np.random.default_rng(2)
    q = rng.normal(size=(20, 4))
    q = canonical_quat_xyzw(q)
    assert (q[:, 3] >= 0).all()
    np.testing.assert_allclose(matrix_to_quat_xyzw(quat_xyzw_to_matrix(q)), q, atol=1e-12)
    # gtsam takes w,x,y,z
    R = quat_xyzw_to_matrix(q[0])
    G = gtsam.Rot3.Quaternion(q[0, 3], q[0, 0], q[0, 1], q[0, 2]).matrix()
    np.testing.assert_allclose(R, G, atol=1e-12)


def test_check_poses_names_bad_index():
    T = np.tile(np.eye(4), (3, 1, 1))
    T[1, 0, 0] = np.nan
    with pytest.raises(GeometryError, match="pose 1"):
        check_poses(T, "x.txt")
    T[1] = np.eye(4)
    T[2, :3, :3] *= 1.1
    with pytest.raises(GeometryError, match="pose 2 has a non-orthonormal"):
        check_poses(T, "x.txt")


def test_interpolate_gap_and_coverage():
    t = np.array([0.0, 1.0, 2.0, 5.0])
    from dynopets.geometry import make_T

    R = so3_exp(np.array([[0, 0, 0], [0, 0, 1.0], [0, 0, 2.0], [0, 0, 2.0]]))
    T = make_T(R, np.array([[0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [5.0, 0, 0]]))
    Tq, ok = interpolate_poses(t, T, [0.5, 1.5, 3.0, -1, 6], max_gap=1.5)
    assert ok.tolist() == [True, True, False, False, False]
    np.testing.assert_allclose(so3_log(Tq[0, :3, :3]), [0, 0, 0.5], atol=1e-12)
    np.testing.assert_allclose(Tq[1, :3, 3], [1.5, 0, 0], atol=1e-12)
    np.testing.assert_allclose(so3_log(Tq[1, :3, :3]), [0, 0, 1.5], atol=1e-12)
    np.testing.assert_allclose(Tq[2], np.eye(4))
