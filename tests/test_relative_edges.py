"""Edge building, rejection reasons, Rel-Pose chaining and edge errors on synthetic observations."""

import numpy as np
import pytest

from dynopets.geometry.se3 import inv_T, make_T, se3_exp
from dynopets.relative.build import build_edges_from_obs
from dynopets.relative.chain import chain_rel_pose
from dynopets.relative.config import RelativeParams
from dynopets.relative.edges import RelativeEdges
from dynopets.relative.errors import RelativeError
from dynopets.relative.evaluate import edge_errors, trajectory_drift
from dynopets.relative.solve import FrameObs

K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])


def _trajectory(T=12, rate=(0.03, 0.02, -0.01, 0.004, -0.002, 0.001)):
    """Object poses T_o2c: a smooth motion at 0.5 m."""
    T0 = make_T(np.eye(3), [0.0, 0.0, 0.5])
    out = [T0]
    for _ in range(T - 1):
        out.append(out[-1] @ se3_exp(np.asarray(rate)))
    return np.array(out)


def _observations(T_o2c, rng, n=150, noise=0.0005, outlier_frac=0.0, drop=None):
    """Per frame: object points seen in the camera (ids fixed), with noise and optional outliers."""
    P_o = rng.uniform(-0.05, 0.05, size=(n, 3))
    obs = []
    for r, T in enumerate(T_o2c):
        X = P_o @ T[:3, :3].T + T[:3, 3] + rng.normal(scale=noise, size=(n, 3))
        bad = rng.random(n) < outlier_frac
        X[bad] += rng.normal(scale=0.03, size=(bad.sum(), 3))
        ids = np.arange(n, dtype=np.int64)
        keep = np.ones(n, bool) if drop is None else drop(r, n)
        S = np.tile(np.eye(3) * noise**2, (n, 1, 1))
        uv = (X[:, :2] / X[:, 2:] * 500 + [320, 240])
        obs.append(FrameObs(r, ids[keep], X[keep], S[keep], uv[keep]))
    return obs


def test_edges_are_accurate_with_outliers_and_cover_consecutive_and_skips(tmp_path):
    rng = np.random.default_rng(0)
    T_o2c = _trajectory()
    obs = _observations(T_o2c, rng, outlier_frac=0.15)  # per frame: ~28 % of the pairs are outliers
    ids = np.arange(100, 112)
    res = build_edges_from_obs(lambda r: obs[r], ids, np.arange(12) / 15.0, RelativeParams(skips=[2, 5]), seed=[0, 1])
    e = res.edges
    pairs = set(zip(e.i.tolist(), e.j.tolist()))
    assert pairs == {(100 + a, 100 + a + k) for k in (1, 2, 5) for a in range(12 - k)}
    assert e.accepted.all()
    err = edge_errors(e, ids, T_o2c)
    # (0.5 mm noise, 150 points in a 10 cm cube: ~0.13 deg expected; 3 cm outliers unrejected would give degrees)
    assert np.median(err.rot_deg) < 0.3 and np.median(err.trans_obj_mm) < 0.5
    assert np.all(e.n_inliers < 150 * 0.85)  # the outliers were rejected
    # Z is the between-factor measurement inv(X_i) X_j with X = inv(T_o2c)
    k = int(np.nonzero((e.i == 100) & (e.j == 101))[0][0])
    Z_true = T_o2c[0] @ inv_T(T_o2c[1])
    M_true = T_o2c[1] @ inv_T(T_o2c[0])
    assert np.abs(e.Z[k] - Z_true).max() < 1e-2 < 3e-2 < np.abs(e.Z[k] - M_true).max()
    # saving and loading keeps everything
    back = RelativeEdges.load(e.save(tmp_path / "edges.npz"))
    np.testing.assert_array_equal(back.Z, e.Z)
    assert back.reason == e.reason


def test_same_input_gives_identical_edges():
    T_o2c = _trajectory(6)
    obs = _observations(T_o2c, np.random.default_rng(1), outlier_frac=0.2)
    run = lambda: build_edges_from_obs(lambda r: obs[r], np.arange(6), np.arange(6) / 15.0, RelativeParams(), seed=[3])  # noqa: E731
    a, b = run().edges, run().edges
    np.testing.assert_array_equal(a.Z, b.Z)
    np.testing.assert_array_equal(a.info, b.info)


def test_rejection_reasons():
    rng = np.random.default_rng(2)
    T_o2c = _trajectory(8)
    # frame 3 sees only 10 tracks: every edge touching it lacks common tracks
    obs = _observations(T_o2c, rng, drop=lambda r, n: np.arange(n) < (10 if r == 3 else n))
    # frame 6: 70 % of the points are corrupted (inlier ratio too low)
    X6 = obs[6].X.copy()
    X6[:105] += rng.normal(scale=0.05, size=(105, 3))
    obs[6] = FrameObs(6, obs[6].ids, X6, obs[6].S, obs[6].uv)
    res = build_edges_from_obs(lambda r: obs[r], np.arange(8), np.arange(8) / 15.0, RelativeParams(skips=[2]))
    reason = {(i, j): r for i, j, r in zip(res.edges.i, res.edges.j, res.edges.reason)}
    assert reason[(2, 3)].startswith("few_common") and reason[(3, 5)].startswith("few_common")
    assert reason[(5, 6)].startswith("low_inlier_ratio") or reason[(5, 6)].startswith("few_inliers")
    assert reason[(0, 1)] == ""
    assert res.edges.info[res.edges.i == 2][0].max() == 0.0  # rejected edges carry no information
    assert res.reason_counts()["few_common"] >= 3


def test_implausible_motion_is_rejected():
    rng = np.random.default_rng(3)
    fast = _trajectory(4, rate=(0.0, 0.0, 0.0, 0.2, 0.0, 0.0))  # 20 cm per frame at 15 Hz = 3 m/s
    obs = _observations(fast, rng)
    res = build_edges_from_obs(lambda r: obs[r], np.arange(4), np.arange(4) / 15.0, RelativeParams(skips=[]), require_accepted=False)
    assert all(r.startswith("implausible_speed") for r in res.edges.reason)
    spin = _trajectory(4, rate=(0.7, 0.0, 0.0, 0.0, 0.0, 0.0))  # 40 deg per frame = 600 deg/s
    obs = _observations(spin, rng)
    res = build_edges_from_obs(lambda r: obs[r], np.arange(4), np.arange(4) / 15.0, RelativeParams(skips=[]), require_accepted=False)
    assert all(r.startswith("implausible_rotation") for r in res.edges.reason)
    # the same motion over a longer interval is plausible
    res = build_edges_from_obs(lambda r: obs[r], np.arange(4), np.arange(4) * 2.0, RelativeParams(skips=[]))
    assert res.edges.accepted.all()


def test_all_edges_rejected_is_a_clear_failure():
    obs = _observations(_trajectory(5, rate=(0, 0, 0, 0.3, 0, 0)), np.random.default_rng(4))
    with pytest.raises(RelativeError, match=r"all 4 relative edges were rejected.*implausible_speed"):
        build_edges_from_obs(lambda r: obs[r], np.arange(5), np.arange(5) / 15.0, RelativeParams(skips=[]))


def test_no_depth_under_any_track_is_a_clear_failure():
    empty = FrameObs(0, np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 2)))
    with pytest.raises(RelativeError, match="no valid depth under any track"):
        build_edges_from_obs(lambda r: empty, np.arange(4), np.arange(4) / 15.0, RelativeParams())


def test_chain_reproduces_the_trajectory_and_bridges_a_missing_edge():
    rng = np.random.default_rng(5)
    T_o2c = _trajectory(10)
    obs = _observations(T_o2c, rng, noise=1e-6)
    res = build_edges_from_obs(lambda r: obs[r], np.arange(10), np.arange(10) / 15.0, RelativeParams(skips=[2]))
    T, src = chain_rel_pose(res.edges, np.arange(10), T_o2c[0])
    rot, trans = trajectory_drift(T, T_o2c)
    assert rot.max() < 1e-3 and trans.max() < 1e-3
    assert src.tolist() == [-1] + list(range(9))
    # reject (4, 5): frame 5 is reached through the skip edge (3, 5)
    e = res.edges
    reason = list(e.reason)
    k = int(np.nonzero((e.i == 4) & (e.j == 5))[0][0])
    reason[k] = "few_inliers: test"
    cut = RelativeEdges(e.i, e.j, e.Z, e.info, e.n_inliers, e.rmse, reason)
    T2, src2 = chain_rel_pose(cut, np.arange(10), T_o2c[0])
    assert src2[5] == 3
    assert trajectory_drift(T2, T_o2c)[1].max() < 1e-3
    # nothing reaches a frame: the pose is held and flagged
    only = [r if not (j == 7) else "few_common: test" for j, r in zip(e.j, reason)]
    T3, src3 = chain_rel_pose(RelativeEdges(e.i, e.j, e.Z, e.info, e.n_inliers, e.rmse, only), np.arange(10), T_o2c[0])
    assert src3[7] == -2 and np.allclose(T3[7], T3[6])


def test_params_yaml_lists_every_relative_field():
    import yaml

    from dynopets.config.params import DEFAULT_PARAMS
    from dynopets.relative.config import NoiseParams, TrackerParams

    raw = yaml.safe_load(DEFAULT_PARAMS.read_text())["relative"]
    assert set(raw) == set(RelativeParams.model_fields)
    assert set(raw["tracker"]) == set(TrackerParams.model_fields)
    assert set(raw["noise"]) == set(NoiseParams.model_fields)


def test_long_edges_need_more_inliers():
    """An edge spanning at least long_edge_frames rows needs long_min_inliers; shorter ones min_inliers."""
    rng = np.random.default_rng(5)
    T_o2c = _trajectory(T=12)
    obs = _observations(T_o2c, rng, n=22)  # 22 clean tracks per frame
    p = RelativeParams(skips=[2, 10], min_inliers=15, long_edge_frames=10, long_min_inliers=30)
    e = build_edges_from_obs(lambda r: obs[r], np.arange(12), np.arange(12) / 15.0, p).edges
    long_ = (e.j - e.i) >= 10
    assert long_.sum() == 2 and not e.accepted[long_].any()
    # 22 common tracks cannot give 30 inliers: not solved at all
    assert all(str(r).startswith("few_common: 22 ") and str(r).endswith(" < 30") for r in np.asarray(e.reason)[long_])
    assert e.accepted[~long_].all()
    e2 = build_edges_from_obs(lambda r: obs[r], np.arange(12), np.arange(12) / 15.0,
                              p.model_copy(update={"long_min_inliers": 15})).edges
    assert e2.accepted.all()
