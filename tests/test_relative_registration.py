"""Registration, information matrix and the pose-graph measurement convention, on synthetic point sets."""

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dynopets.geometry.se3 import inv_T, make_T, se3_exp, se3_log, skew
from dynopets.relative.config import RelativeParams
from dynopets.relative.information import inv_sym3, mahalanobis2, median, normal_equations, point_information, residual_jacobian
from dynopets.relative.registration import kabsch, ransac_rigid, refine
from dynopets.relative.solve import FrameObs, solve_edge


def _object_points(rng, n, centre=(0.02, -0.01, 0.5), radius=0.05):
    """Front half of a sphere (the visible side of an object) in camera coordinates (m)."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[:, 2] = -np.abs(d[:, 2])
    return d * radius + np.asarray(centre)


def _cov(X, spx=0.3, f=500.0, a=0.0005, b=0.0025):
    """Anisotropic camera noise: lateral from pixel error, along the ray from depth (grows with z^2)."""
    z = X[:, 2]
    r = X / z[:, None]
    S = np.zeros((len(X), 3, 3))
    S[:, 0, 0] = S[:, 1, 1] = (z / f * spx) ** 2
    return S + ((a + b * z**2) ** 2)[:, None, None] * r[:, :, None] * r[:, None, :]


def _noisy(rng, X, S):
    return X + np.einsum("nij,nj->ni", np.linalg.cholesky(S), rng.normal(size=X.shape))


M_TRUE = se3_exp(np.array([0.03, -0.04, 0.02, 0.006, 0.002, -0.004]))


def test_kabsch_exact_and_matches_scipy_align_vectors():
    rng = np.random.default_rng(1)
    p = _object_points(rng, 50)
    q = p @ M_TRUE[:3, :3].T + M_TRUE[:3, 3]
    R, t = kabsch(p, q)
    np.testing.assert_allclose(make_T(R, t), M_TRUE, atol=1e-12)
    # weighted, noisy: against SciPy's independent weighted Wahba solver on centred points
    qn = q + rng.normal(scale=0.002, size=q.shape)
    w = rng.uniform(0.2, 2.0, len(p))
    R, t = kabsch(p, qn, w)
    pm, qm = (w[:, None] * p).sum(0) / w.sum(), (w[:, None] * qn).sum(0) / w.sum()
    rot, _ = Rotation.align_vectors(qn - qm, p - pm, weights=w)
    np.testing.assert_allclose(R, rot.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(t, qm - R @ pm, atol=1e-9)
    # batched equals one by one
    Rb, tb = kabsch(np.stack([p, p[::-1]]), np.stack([qn, qn[::-1]]))
    np.testing.assert_allclose(Rb[0], kabsch(p, qn)[0], atol=1e-12)
    assert np.linalg.det(Rb).min() > 0.999


def test_kabsch_never_returns_a_reflection():
    rng = np.random.default_rng(2)
    p = rng.normal(size=(10, 3))
    q = p * np.array([1, 1, -1.0])  # mirror image: the best proper rotation, not the reflection
    R, _ = kabsch(p, q)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_ransac_recovers_motion_with_40_percent_outliers_and_is_reproducible():
    rng = np.random.default_rng(3)
    p = _object_points(rng, 200)
    q = p @ M_TRUE[:3, :3].T + M_TRUE[:3, 3] + rng.normal(scale=0.0005, size=p.shape)
    out = rng.random(200) < 0.4
    q[out] += rng.normal(scale=0.05, size=(out.sum(), 3))
    R, t, inl = ransac_rigid(p, q, np.random.default_rng(7), 200, 0.004, 0.01)
    assert inl[~out].mean() > 0.98 and inl[out].mean() < 0.05
    # as good as an oracle that knows the outliers
    R_o, t_o = kabsch(p[~out], q[~out])
    assert np.abs(make_T(R, t) - make_T(R_o, t_o)).max() < 2e-4
    assert np.abs(make_T(R, t) - M_TRUE).max() < 5e-3
    R2, t2, inl2 = ransac_rigid(p, q, np.random.default_rng(7), 200, 0.004, 0.01)
    assert np.array_equal(R, R2) and np.array_equal(inl, inl2)


def test_ransac_trials_needed_is_the_textbook_count_and_holds_its_confidence():
    """N = log(1 - p) / log(1 - eps^3) (Hartley & Zisserman sec. 4.7.1: eps 0.5, p 0.99 -> 35 samples), and
    drawing N samples leaves an all-inlier one undrawn with probability 1 - p (Monte Carlo)."""
    from dynopets.relative.registration import ransac_trials_needed

    assert np.ceil(ransac_trials_needed(0.5, 0.99)) == 35
    assert ransac_trials_needed(0.5, 1.0) == np.inf and ransac_trials_needed(0.0, 0.9) == np.inf
    assert ransac_trials_needed(1.0, 0.9999) == 1.0
    rng = np.random.default_rng(5)
    eps, conf = 0.6, 0.95
    N = int(np.ceil(ransac_trials_needed(eps, conf)))
    miss = (rng.random((20000, N, 3)) >= eps).any(axis=2).all(axis=1).mean()  # no sample all inliers
    assert miss <= 1 - conf + 0.006 and miss > 0.5 * (1 - conf), miss


def test_ransac_early_stop_scores_fewer_hypotheses_with_the_same_answer_and_random_stream(monkeypatch):
    """Clean points: the search stops after the first block, finds the same inliers as scoring all 200,
    leaves the generator where the full search does, and scoring in blocks without a stop is bit-identical."""
    import dynopets.relative.registration as reg

    rng = np.random.default_rng(8)
    p = _object_points(rng, 150)
    q = p @ M_TRUE[:3, :3].T + M_TRUE[:3, 3] + rng.normal(scale=0.0005, size=p.shape)
    out = rng.random(150) < 0.15
    q[out] += rng.normal(scale=0.05, size=(out.sum(), 3))
    scored = []
    kabsch_ = reg.kabsch
    monkeypatch.setattr(reg, "kabsch", lambda a, b, w=None: (scored.append(a.shape[0] if a.ndim == 3 else 0), kabsch_(a, b, w))[1])
    runs = {}
    for name, kw in {"all": {}, "blocks": dict(min_iters=25, confidence=1.0), "stop": dict(min_iters=25, confidence=0.9999)}.items():
        g = np.random.default_rng(7)
        scored.clear()
        runs[name] = (*ransac_rigid(p, q, g, 200, 0.004, 0.01, **kw), sum(scored), g.random())
    R, t, inl, n_all, nxt = runs["all"]
    assert n_all > 150 and runs["blocks"][3] == n_all and runs["stop"][3] == 25
    assert np.array_equal(runs["blocks"][0], R) and np.array_equal(runs["blocks"][2], inl)
    assert np.array_equal(runs["stop"][2], inl) and np.abs(runs["stop"][0] - R).max() < 1e-9
    assert runs["stop"][4] == nxt == runs["blocks"][4]  # the caller's next draw does not depend on the stop
    assert inl[~out].mean() > 0.98 and inl[out].mean() < 0.05


def test_ransac_reports_degenerate_collinear_points():
    p = np.zeros((30, 3))
    p[:, 0] = np.linspace(0, 0.1, 30)
    p[:, 2] = 0.5
    _, _, inl = ransac_rigid(p, p.copy(), np.random.default_rng(0), 100, 0.004, 0.01)
    assert not inl.any()


def test_jacobian_matches_numerical_derivative_in_the_between_factor_tangent():
    rng = np.random.default_rng(4)
    p = _object_points(rng, 20)
    q = p @ M_TRUE[:3, :3].T + M_TRUE[:3, 3] + rng.normal(scale=0.001, size=p.shape)
    Z = inv_T(M_TRUE)

    def resid(xi):
        Zx = gtsam.Pose3(Z).compose(gtsam.Pose3.Expmap(xi)).matrix()  # GTSAM's own retraction
        Mx = inv_T(Zx)
        return p @ Mx[:3, :3].T + Mx[:3, 3] - q

    J = residual_jacobian(M_TRUE, p)
    h = 1e-6
    Jn = np.stack([(resid(h * e) - resid(-h * e)) / (2 * h) for e in np.eye(6)], axis=-1)
    np.testing.assert_allclose(J, Jn, atol=1e-8)
    # normal equations equal the explicit sums
    S = _cov(p)
    Lam = point_information(M_TRUE[:3, :3], S, S)
    A, b = normal_equations(M_TRUE, p, q, Lam, np.ones(len(p)))
    r = resid(np.zeros(6))
    A2 = sum(J[k].T @ Lam[k] @ J[k] for k in range(len(p)))
    b2 = sum(J[k].T @ Lam[k] @ r[k] for k in range(len(p)))
    np.testing.assert_allclose(A, A2, rtol=1e-10)
    np.testing.assert_allclose(b, b2, rtol=1e-10, atol=1e-12)


def test_fast_kernels_match_their_textbook_forms():
    """The adjugate inverse, the batched Mahalanobis distance and the BLAS normal equations against
    np.linalg.inv and explicit per-point sums."""
    rng = np.random.default_rng(3)
    n = 40
    B = rng.normal(size=(n, 3, 3))
    C = B @ B.transpose(0, 2, 1) + 0.1 * np.eye(3)
    np.testing.assert_allclose(inv_sym3(C), np.linalg.inv(C), rtol=1e-9, atol=1e-9)
    r = rng.normal(size=(n, 3))
    Lam = np.linalg.inv(C)
    np.testing.assert_allclose(mahalanobis2(r, Lam), [r[k] @ Lam[k] @ r[k] for k in range(n)], rtol=1e-12)
    M = make_T(Rotation.from_rotvec(rng.normal(size=3) * 0.3).as_matrix(), rng.normal(size=3) * 0.1)
    p, q, w = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.uniform(0.2, 1.0, n)
    A, b = normal_equations(M, p, q, Lam, w)
    J = residual_jacobian(M, p)
    res = p @ M[:3, :3].T + M[:3, 3] - q
    A_ref = sum(w[k] * J[k].T @ Lam[k] @ J[k] for k in range(n))
    b_ref = sum(w[k] * J[k].T @ Lam[k] @ res[k] for k in range(n))
    np.testing.assert_allclose(A, A_ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(b, b_ref, rtol=1e-10, atol=1e-10)
    # J_k = [[y_k]_x, -I]: the flat-index construction against skew(), per point
    y = p @ M[:3, :3].T + M[:3, 3]
    for k in range(n):
        np.testing.assert_array_equal(J[k], np.hstack([skew(y[k]), -np.eye(3)]))
    # the median of the GN scale: np.median's value exactly, odd and even lengths, and NaN
    for m in (1, 2, 7, 40):
        x = rng.normal(size=m) ** 2
        assert median(x) == float(np.median(x))
    assert np.isnan(median(np.array([1.0, np.nan, 2.0])))
    # the adjugate reads only the upper triangle (C may be asymmetric by rounding)
    Cu = np.triu(C) + np.triu(C, 1).transpose(0, 2, 1)
    Cl = Cu.copy()
    Cl[:, 1, 0] += 1.0
    Cl[:, 2, 0] -= 2.0
    Cl[:, 2, 1] += 3.0
    np.testing.assert_array_equal(inv_sym3(Cl), inv_sym3(Cu))


def test_refine_minimises_the_mahalanobis_cost():
    rng = np.random.default_rng(5)
    p0 = _object_points(rng, 100)
    S = _cov(p0)
    p, q = _noisy(rng, p0, S), _noisy(rng, p0 @ M_TRUE[:3, :3].T + M_TRUE[:3, 3], S)
    res = refine(make_T(*kabsch(p, q)), p, q, S, S, np.ones(100, bool), 20, None, np.inf, 1e-9)
    Lam = point_information(res.M[:3, :3], S, S)
    _, b = normal_equations(res.M, p, q, Lam, np.ones(100))
    assert np.abs(b).max() < 1e-6 * np.abs(np.diag(res.info * res.s2)).max() ** 0.5

    def cost(M):
        r = p @ M[:3, :3].T + M[:3, 3] - q
        return np.einsum("ni,nij,nj->", r, point_information(M[:3, :3], S, S), r)

    c0 = cost(res.M)
    for k in range(12):
        d = np.zeros(6)
        d[k % 6] = 1e-4 * (1 if k < 6 else -1)
        assert cost(se3_exp(d) @ res.M) >= c0


def test_refine_step_tolerance_of_the_pipeline_stops_within_it_of_the_minimum():
    """relative.refine_step_tol (1e-6) against a tight 1e-12, from a start 1 deg / 3 mm off, with Huber weights
    and outliers (the pipeline's case): the same inliers, M within the tolerance, the information within 1e-5
    (a tolerance of 1e-4 leaves M 1.2e-6 off)."""
    rng = np.random.default_rng(12)
    p0 = _object_points(rng, 120)
    S = _cov(p0)
    p, q = _noisy(rng, p0, S), _noisy(rng, p0 @ M_TRUE[:3, :3].T + M_TRUE[:3, 3], S)
    out = rng.random(120) < 0.1
    q[out] += rng.normal(scale=0.02, size=(out.sum(), 3))
    start = se3_exp(np.array([0.02, -0.01, 0.015, 0.002, -0.003, 0.001])) @ make_T(*kabsch(p[~out], q[~out]))
    P = RelativeParams()
    tight = refine(start, p, q, S, S, ~out, 50, P.huber_k, P.inlier_chi2, P.variance_floor, step_tol=1e-12)
    loose = refine(start, p, q, S, S, ~out, 50, P.huber_k, P.inlier_chi2, P.variance_floor, step_tol=P.refine_step_tol)
    assert P.refine_step_tol == 1e-6
    assert np.array_equal(tight.inliers, loose.inliers)
    assert np.abs(se3_log(inv_T(tight.M) @ loose.M)).max() < P.refine_step_tol
    np.testing.assert_allclose(loose.info, tight.info, rtol=1e-5, atol=1e-5 * np.abs(tight.info).max())


@pytest.mark.slow
def test_information_matches_monte_carlo_spread():
    """Noise on both point sets, anisotropic; the covariance predicted by the information is the spread."""
    rng = np.random.default_rng(6)
    n, trials = 150, 300
    p0 = _object_points(rng, n)
    q0 = p0 @ M_TRUE[:3, :3].T + M_TRUE[:3, 3]
    # the true noise is 3x the model's scale: the variance factor must absorb it
    Sp, Sq = _cov(p0), _cov(q0)
    Z_true = inv_T(M_TRUE)
    es, chi2, infos = [], [], []
    for _ in range(trials):
        p, q = _noisy(rng, p0, 9 * Sp), _noisy(rng, q0, 9 * Sq)
        R, t, inl = ransac_rigid(p, q, rng, 100, 0.01, 0.01)
        res = refine(make_T(R, t), p, q, Sp, Sq, inl, 10, 2.5, 16.27, 1e-6)
        e = se3_log(inv_T(inv_T(res.M)) @ Z_true)
        es.append(e)
        chi2.append(e @ res.info @ e)
        infos.append(res.info)
    es, chi2 = np.array(es), np.array(chi2)
    C_mc = np.cov(es.T)
    C_pred = np.linalg.inv(np.mean(infos, axis=0))
    ratio = np.sqrt(np.diag(C_mc) / np.diag(C_pred))
    assert np.all((ratio > 0.85) & (ratio < 1.15)), ratio
    assert 5.2 < chi2.mean() < 6.8, chi2.mean()
    # whitened errors are uncorrelated: the full matrix shape is right, not only the diagonal
    L = np.linalg.cholesky(np.linalg.inv(C_pred))
    W = np.cov((es @ L).T)
    assert np.abs(W - np.eye(6)).max() < 0.3


def _obs(row, X, S):
    ids = np.arange(len(X), dtype=np.int64)
    return FrameObs(row=row, ids=ids, X=X, S=S, uv=np.zeros((len(X), 2)))


def test_three_frame_graph_from_edges_returns_true_poses_exactly():
    """The measurement convention: X_i = inv(T_o2c[i]), BetweenFactorPose3(i, j, Z_ij) with our info."""
    rng = np.random.default_rng(8)
    T_o2c = [
        make_T(Rotation.from_rotvec([0.1, 0.2, -0.1]).as_matrix(), [0.01, -0.02, 0.5]),
        make_T(Rotation.from_rotvec([0.2, 0.35, -0.05]).as_matrix(), [0.02, -0.015, 0.52]),
        make_T(Rotation.from_rotvec([0.35, 0.4, 0.05]).as_matrix(), [0.035, -0.01, 0.55]),
    ]
    P_o = rng.uniform(-0.05, 0.05, size=(80, 3))  # points on the object, object frame
    obs = []
    for k, T in enumerate(T_o2c):
        X = P_o @ T[:3, :3].T + T[:3, 3]
        obs.append(_obs(k, X, _cov(X)))
    params = RelativeParams()
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPose3(0, gtsam.Pose3(inv_T(T_o2c[0])), gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)))
    for i, j in [(0, 1), (1, 2), (0, 2)]:
        res = solve_edge(obs[i], obs[j], 0.0667 * (j - i), params, np.random.default_rng([0, i, j]))
        assert res.reason == ""
        assert np.all(np.linalg.eigvalsh(res.info) > 0)
        graph.add(gtsam.BetweenFactorPose3(i, j, gtsam.Pose3(res.Z), gtsam.noiseModel.Gaussian.Information(res.info)))
    init = gtsam.Values()
    for k, T in enumerate(T_o2c):
        init.insert(k, gtsam.Pose3(inv_T(T) @ se3_exp(rng.normal(scale=0.05, size=6))))
    sol = gtsam.LevenbergMarquardtOptimizer(graph, init, gtsam.LevenbergMarquardtParams()).optimize()
    for k, T in enumerate(T_o2c):
        np.testing.assert_allclose(sol.atPose3(k).matrix(), inv_T(T), atol=1e-9)


@pytest.mark.slow
def test_correlated_errors_sandwich_information_is_honest_where_independent_is_not():
    """Errors correlated between nearby tracks (rho = 0.7 exp(-d / 4 px) in the image): the pooled,
    absorption-aware fit finds the correlation and the sandwich information gives chi2 ~ 6;
    assuming independence does not. Without correlation the fit finds none."""
    from dynopets.relative.correlation import correlation_moments, fit_theta, sandwich_information

    rng = np.random.default_rng(9)
    n, trials = 120, 120
    p0 = _object_points(rng, n, radius=0.04)
    q0 = p0 @ M_TRUE[:3, :3].T + M_TRUE[:3, 3]
    uv = q0[:, :2] / q0[:, 2:] * 500.0  # pixel positions (f = 500)
    d = np.linalg.norm(uv[:, None] - uv[None], axis=-1)
    Sq = _cov(q0)
    Sp = np.tile(np.eye(3) * 1e-12, (n, 1, 1))
    Sh = np.linalg.cholesky(Sq)
    Z_true = inv_T(M_TRUE)
    lengths, edges = [3.0, 12.0, 40.0], np.array([0.0, 3, 6, 10, 15, 22, 32, 48, 72])
    for c_true in (0.7, 0.0):
        Lr = np.linalg.cholesky(c_true * np.exp(-d / 4.0) + (1 - c_true) * np.eye(n))
        ms, es, naive = [], [], []
        for _ in range(trials):
            u = Lr @ rng.normal(size=(n, 3))  # correlated across points, independent across axes
            q = q0 + np.einsum("nij,nj->ni", Sh, u) * 2.0  # scale 2: the variance factor absorbs it
            res = refine(make_T(*kabsch(p0, q)), p0, q, Sp, Sq, np.ones(n, bool), 10, None, np.inf, 1e-9)
            Lam = point_information(res.M[:3, :3], Sp, Sq)
            ms.append(correlation_moments(res.M, p0, q, Lam, np.ones(n), res.s2, uv, lengths, edges, 300, rng))
            es.append(se3_log(res.M @ Z_true))  # Log(inv(Z_est) Z_true) with Z_est = inv(M)
            naive.append(es[-1] @ res.info @ es[-1])
        theta = fit_theta(ms)
        chi2 = np.array([e @ sandwich_information(m, theta) @ e for e, m in zip(es, ms)])
        assert 4.5 < chi2.mean() < 8.0, (c_true, theta, chi2.mean())
        if c_true > 0:
            assert np.mean(naive) > 10.0  # independence is overconfident here
            assert theta[1:].sum() > 0.5
        else:
            assert theta[0] > 0.9 and theta[1:].sum() < 0.1, theta
            m0 = ms[0]  # theta = (1, 0, ...) is A / s^2
            np.testing.assert_allclose(sandwich_information(m0, np.array([1.0, 0, 0, 0])), m0.A / m0.s2, rtol=1e-9)


def test_correlation_moments_match_their_dense_definition():
    """The per-edge sums of the correlation fit against the module docstring's formulas written out with
    dense 3n x 3n matrices: ``E = (I - P) (R (x) I_3) (I - P)``, ``P = Jw (Jw^T Jw)^-1 Jw^T``, its 3x3 block
    traces summed per pair-distance bin, the observed ``u_k . u_l`` likewise, and the sandwich's ``Bm``."""
    from dynopets.relative.correlation import correlation_moments

    rng = np.random.default_rng(21)
    n = 40
    p = _object_points(rng, n, radius=0.04)
    q0 = p @ M_TRUE[:3, :3].T + M_TRUE[:3, 3]
    Sp, Sq = _cov(p), _cov(q0)
    q = _noisy(rng, q0, Sq)
    uv = q0[:, :2] / q0[:, 2:] * 500.0
    w = rng.uniform(0.3, 1.0, n)
    lengths, edges = [3.0, 12.0, 40.0], np.array([0.0, 3, 6, 10, 15, 22, 32, 48, 72])
    M = se3_exp(np.array([1e-3, -2e-3, 5e-4, 1e-4, 2e-4, -1e-4])) @ M_TRUE
    Lam = point_information(M[:3, :3], Sp, Sq)
    s2 = 1.7
    m = correlation_moments(M, p, q, Lam, w, s2, uv, lengths, edges, 300, rng)

    L = np.linalg.cholesky(Lam)
    J = residual_jacobian(M, p)
    r = p @ M[:3, :3].T + M[:3, 3] - q
    u = np.stack([L[k].T @ r[k] for k in range(n)]) / np.sqrt(s2)
    Jw = np.concatenate([np.sqrt(w[k]) * L[k].T @ J[k] for k in range(n)])  # (3n, 6)
    P = Jw @ np.linalg.inv(Jw.T @ Jw) @ Jw.T
    I = np.eye(3 * n)
    d = np.linalg.norm(uv[:, None] - uv[None], axis=-1)
    iu = np.triu_indices(n, 1)
    b = np.digitize(d[iu], edges) - 1
    for k, R in enumerate([np.eye(n)] + [np.exp(-d / ell) for ell in lengths]):
        E = (I - P) @ np.kron(R, np.eye(3)) @ (I - P)
        T = np.trace(E.reshape(n, 3, n, 3), axis1=1, axis2=3) / 3.0
        assert m.pred[0, k] == pytest.approx(np.trace(T), rel=1e-10)
        np.testing.assert_allclose(m.pred[1:, k], [T[iu][b == j].sum() for j in range(len(edges))], rtol=1e-9, atol=1e-12)
    assert m.obs[0] == pytest.approx((u**2).sum() / 3.0, rel=1e-12)
    uu = u @ u.T / 3.0
    np.testing.assert_allclose(m.obs[1:], [uu[iu][b == j].sum() for j in range(len(edges))], rtol=1e-9, atol=1e-12)
    U = np.stack([w[k] * J[k].T @ L[k] for k in range(n)])  # (n, 6, 3)
    np.testing.assert_allclose(m.Bm[0], sum(U[k] @ U[k].T for k in range(n)), rtol=1e-12)
    for j, ell in enumerate(lengths):
        Bj = sum(np.exp(-d[k, l] / ell) * U[k] @ U[l].T for k in range(n) for l in range(n) if k != l)
        np.testing.assert_allclose(m.Bm[1 + j], Bj, rtol=1e-9, atol=1e-12 * np.abs(Bj).max())
    np.testing.assert_allclose(m.A, Jw.T @ Jw, rtol=1e-10)


def test_edge_angle_matches_the_rotation_log():
    """The motion test's single-matrix angle agrees with rot_angle_deg (the quaternion log) from 0 to 180 deg."""
    from dynopets.geometry.se3 import rot_angle_deg
    from dynopets.relative.solve import _angle_deg

    rng = np.random.default_rng(11)
    for ang in (0.0, 1e-9, 1e-4, 0.05, 1.0, 2.0, 3.0, np.pi - 1e-6, np.pi):
        axis = rng.normal(size=3)
        R = Rotation.from_rotvec(axis / np.linalg.norm(axis) * ang).as_matrix()
        assert abs(_angle_deg(R) - rot_angle_deg(R)) < 1e-9, ang
        assert abs(_angle_deg(R) - np.degrees(ang)) < 1e-6, ang
