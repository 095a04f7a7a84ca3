"""Pose graph: measurement convention, information frames, constraints, marginals."""

import gtsam
import numpy as np
import pytest

from dynopets.fusion.config import FusionParams, GraphParams, LMParams
from dynopets.fusion.errors import FusionError
from dynopets.fusion.graph import (
    build_graph,
    check_constrained,
    initial_values,
    marginal_covariances,
    prior_information,
    solve,
)
from dynopets.geometry import inv_T, make_T, se3_exp, se3_log, so3_exp

GP = GraphParams()
LM = LMParams()


def _three_poses():
    return np.stack([
        make_T(so3_exp([0.1, -0.2, 0.3]), [0.02, -0.01, 0.5]),
        make_T(so3_exp([0.5, 0.1, -0.4]), [0.05, 0.03, 0.6]),
        make_T(so3_exp([-0.3, 0.9, 0.2]), [-0.04, 0.02, 0.45]),
    ])


def _solve_chain(T_o2c, Z, prior_frames=(0,)):
    """Prior on frame 0 only (the truth), edges 0-1, 1-2, 0-2; start far from the truth."""
    frames = np.arange(3)
    has = np.isin(frames, prior_frames)
    info = prior_information(T_o2c, np.where(has, 1e6, 0.0), "camera")
    ei, ej = np.array([0, 1, 0]), np.array([1, 2, 2])
    L = np.tile(np.eye(6) * 1e4, (3, 1, 1))
    g = build_graph(frames, inv_T(T_o2c), info, has, ei, ej, Z, L, GP)
    X0 = inv_T(T_o2c) @ se3_exp(np.array([[0, 0, 0, 0, 0, 0], [0.2, -0.1, 0.1, 0.05, 0.02, -0.03], [-0.1, 0.2, 0.1, -0.02, 0.04, 0.01]]))
    res = solve(g, frames, X0, LM.model_copy(update={"relative_error_tol": 0, "absolute_error_tol": 0}))
    return inv_T(res.X), res


def test_convention_Z_recovers_truth():
    T = _three_poses()
    pairs = [(0, 1), (1, 2), (0, 2)]
    Z = np.stack([T[i] @ inv_T(T[j]) for i, j in pairs])  # Z_ij = T_o2c[i] @ inv(T_o2c[j])
    T_hat, res = _solve_chain(T, Z)
    np.testing.assert_allclose(T_hat, T, atol=1e-9)
    assert res.final_error < 1e-12


def test_convention_M_would_fail():
    """The camera-frame increment M_ij = T_o2c[j] @ inv(T_o2c[i]) is NOT the measurement: using it (or
    its inverse) must give a different, wrong solution."""
    T = _three_poses()
    pairs = [(0, 1), (1, 2), (0, 2)]
    M = np.stack([T[j] @ inv_T(T[i]) for i, j in pairs])
    for wrong in (M, inv_T(np.stack([inv_T(T[i]) @ T[j] for i, j in pairs]))):
        T_hat, _ = _solve_chain(T, wrong)
        assert np.abs(T_hat[1:] - T[1:]).max() > 1e-2


def test_convention_matches_relative_contract():
    """RelativeEdges.M is the camera-frame increment: M @ T_o2c[i] == T_o2c[j]."""
    from dynopets.relative.edges import RelativeEdges

    T = _three_poses()
    Z = np.stack([T[0] @ inv_T(T[1])])
    e = RelativeEdges(np.array([0]), np.array([1]), Z, np.eye(6)[None], np.array([1]), np.array([0.0]))
    np.testing.assert_allclose(e.M[0] @ T[0], T[1], atol=1e-12)


def test_prior_information_object_frame_matches_sampling():
    """Object-frame isotropic information mapped to the node tangent equals the inverse covariance of
    node-tangent samples of object-frame perturbations (independent Monte Carlo check)."""
    rng = np.random.default_rng(0)
    T = _three_poses()[1:2]
    sig = 0.01
    eta = rng.normal(size=(20000, 6)) * sig
    T_pert = T[0] @ se3_exp(eta)  # T_o2c_true = T_o2c @ exp(eta)
    xi = se3_log(T[0] @ inv_T(T_pert))  # X_true = X @ exp(xi), X = inv(T_o2c)
    cov_mc = np.cov(xi.T)
    L = prior_information(T, np.array([1.0 / sig**2]), "object")[0]
    np.testing.assert_allclose(np.linalg.inv(L), cov_mc, atol=0.08 * np.abs(cov_mc).max())
    Lc = prior_information(T, np.array([1.0 / sig**2]), "camera")[0]
    assert np.abs(np.linalg.inv(Lc) - cov_mc).max() > 0.2 * np.abs(cov_mc).max()  # the frames differ


def test_prior_rotation_scale_matches_sampling():
    """A rotation block scaled by s is the information of object-frame perturbations whose rotation sigma is
    the translation sigma / sqrt(s) (Monte Carlo, as above); the isotropic matrix is not."""
    rng = np.random.default_rng(1)
    T = _three_poses()[1:2]
    sig_t, s = 0.004, 0.3
    sig_r = sig_t / np.sqrt(s)
    eta = rng.normal(size=(40000, 6)) * np.r_[np.full(3, sig_r), np.full(3, sig_t)]
    xi = se3_log(T[0] @ inv_T(T[0] @ se3_exp(eta)))
    cov_mc = np.cov(xi.T)
    L = prior_information(T, np.array([1.0 / sig_t**2]), "object", rot_scale=s)[0]
    np.testing.assert_allclose(np.linalg.inv(L), cov_mc, atol=0.05 * np.abs(cov_mc).max())
    L1 = prior_information(T, np.array([1.0 / sig_t**2]), "object")[0]
    assert np.abs(np.linalg.inv(L1) - cov_mc).max() > 0.3 * np.abs(cov_mc).max()
    Lc = prior_information(T, np.array([2.0]), "camera", rot_scale=s)[0]
    np.testing.assert_allclose(Lc, np.diag([0.6, 0.6, 0.6, 2, 2, 2]), atol=1e-15)


def test_single_prior_marginal_is_inverse_information():
    T = _three_poses()[:1]
    for frame in ("object", "camera"):
        L = prior_information(T, np.array([1e5]), frame)
        g = build_graph(np.array([7]), inv_T(T), L, np.array([True]), np.zeros(0, int), np.zeros(0, int),
                        np.zeros((0, 4, 4)), np.zeros((0, 6, 6)), GP)
        res = solve(g, np.array([7]), inv_T(T), LM)
        cov = marginal_covariances(g, res.values, np.array([7]))
        np.testing.assert_allclose(cov[0], np.linalg.inv(L[0]), rtol=1e-6, atol=1e-14)


def test_marginals_match_dense_information():
    """Marginal covariance of a linear-ish chain equals the block of the inverse of the dense
    Gauss-Newton information built by hand (noise-free measurements: Jacobians at the solution)."""
    T = _three_poses()
    Z = np.stack([T[0] @ inv_T(T[1]), T[1] @ inv_T(T[2])])
    frames = np.arange(3)
    lam = np.array([1e4, 0.0, 1e3])
    info = prior_information(T, lam, "camera")
    L = np.stack([np.diag([1e3, 2e3, 3e3, 1e5, 2e5, 3e5])] * 2)
    g = build_graph(frames, inv_T(T), info, lam > 0, np.array([0, 1]), np.array([1, 2]), Z, L, GP)
    res = solve(g, frames, inv_T(T), LM)
    cov = marginal_covariances(g, res.values, frames)
    # at the exact solution the between error's Jacobians are d/dxi_i = -Ad(inv(X_j) X_i), d/dxi_j = I
    H = np.zeros((18, 18))
    for k in (0, 2):
        H[6 * k:6 * k + 6, 6 * k:6 * k + 6] += info[k]
    X = inv_T(T)
    for e, (i, j) in enumerate([(0, 1), (1, 2)]):
        J = np.zeros((6, 18))
        J[:, 6 * i:6 * i + 6] = -gtsam.Pose3(inv_T(X[j]) @ X[i]).AdjointMap()
        J[:, 6 * j:6 * j + 6] = np.eye(6)
        H += J.T @ L[e] @ J
    C = np.linalg.inv(H)
    for k in range(3):
        np.testing.assert_allclose(cov[k], C[6 * k:6 * k + 6, 6 * k:6 * k + 6], rtol=1e-6, atol=1e-15)


def test_under_constrained_lonely_frame_named():
    with pytest.raises(FusionError, match=r"no prior and no relative edge: 5"):
        check_constrained(np.array([3, 4, 5]), np.array([True, True, False]), np.array([3]), np.array([4]))


def test_under_constrained_component_named():
    frames = np.arange(10)
    has = np.array([True] * 5 + [False] * 5)
    ei, ej = np.array([0, 1, 2, 3, 5, 6, 7, 8]), np.array([1, 2, 3, 4, 6, 7, 8, 9])
    with pytest.raises(FusionError, match=r"without any prior: 5-9"):
        check_constrained(frames, has, ei, ej)
    check_constrained(frames, has, np.r_[ei, 4], np.r_[ej, 5])  # one bridging edge fixes it


def test_initial_values_propagate_along_edges():
    T = _three_poses()
    Z = np.stack([T[0] @ inv_T(T[1]), T[1] @ inv_T(T[2])])
    X0 = initial_values(np.arange(3), inv_T(T) * np.array([1, 0, 0])[:, None, None] + np.eye(4) * np.array([0, 1, 1])[:, None, None],
                        np.array([True, False, False]), np.array([0, 1]), np.array([1, 2]), Z)
    np.testing.assert_allclose(X0, inv_T(T), atol=1e-12)


def test_robust_kernel_limits_outlier_pull():
    """With a Cauchy kernel a gross prior outlier moves the fused pose less than with a Gaussian."""
    n = 20
    T = np.stack([make_T(so3_exp([0.02 * k, 0, 0]), [0.01 * k, 0, 0.5]) for k in range(n)])
    T_abs = T.copy()
    T_abs[10] = T[10] @ se3_exp([0.3, 0, 0, 0.05, 0, 0])
    Z = np.stack([T[k] @ inv_T(T[k + 1]) for k in range(n - 1)])
    L = np.tile(np.eye(6) * 1e5, (n - 1, 1, 1))
    frames = np.arange(n)
    info = prior_information(T_abs, np.full(n, 1e5), "object")
    err = {}
    for kern in ("none", "cauchy"):
        g = build_graph(frames, inv_T(T_abs), info, np.ones(n, bool), frames[:-1], frames[1:], Z, L,
                        GP.model_copy(update={"robust_kernel": kern, "robust_k": 2.0, "relative_robust_kernel": "none"}))
        res = solve(g, frames, inv_T(T_abs), LM)
        err[kern] = np.linalg.norm(inv_T(res.X)[10, :3, 3] - T[10, :3, 3])
    assert err["cauchy"] < 0.5 * err["none"]


def test_lm_params_are_applied():
    from dynopets.fusion.graph import lm_params

    lp = lm_params(LMParams(max_iterations=7, relative_error_tol=1e-3, lambda_initial=0.5))
    assert lp.getMaxIterations() == 7 and lp.getRelativeErrorTol() == 1e-3 and lp.getlambdaInitial() == 0.5


def test_fusion_params_reject_bad_flag_levels():
    with pytest.raises(ValueError, match="flag_level"):
        FusionParams.model_validate({"graph": {"flag_level": {"accepted": "reliable"}}})


def test_gtsam_factor_errors_are_the_documented_logs():
    """PriorFactorPose3 error = Log(inv(P) X), BetweenFactorPose3 error = Log(inv(Z) inv(X_i) X_j) (expmap chart)."""
    T = _three_poses()
    X = inv_T(T)
    P = X[0] @ se3_exp([0.05, -0.02, 0.03, 0.01, 0.0, -0.02])
    Z = X[0] @ se3_exp([0.1, 0, 0, 0, 0.02, 0])
    v = gtsam.Values()
    v.insert(0, gtsam.Pose3(X[0]))
    v.insert(1, gtsam.Pose3(X[1]))
    unit = gtsam.noiseModel.Unit.Create(6)
    fp = gtsam.PriorFactorPose3(0, gtsam.Pose3(P), unit)
    np.testing.assert_allclose(fp.unwhitenedError(v), se3_log(inv_T(P) @ X[0]), atol=1e-10)
    fb = gtsam.BetweenFactorPose3(0, 1, gtsam.Pose3(Z), unit)
    np.testing.assert_allclose(fb.unwhitenedError(v), se3_log(inv_T(Z) @ inv_T(X[0]) @ X[1]), atol=1e-10)
