"""Robust smoother on synthetic trajectories with known truth."""

import numpy as np
import pytest
from scipy.stats import chi2

from dynopets.absolute.config import SmootherParams
from dynopets.absolute.errors import AbsoluteError
from dynopets.absolute.estimates import AbsoluteEstimates
from dynopets.absolute.rts import log3
from dynopets.absolute.smoother import Flag, measurement_cov, noise_model, smooth_estimates
from dynopets.absolute.symmetry import SymmetryGroup
from dynopets.absolute.synthetic import corrupt, simulate_cv, smooth_motion
from dynopets.geometry import make_T, matrix_to_quat_xyzw, so3_exp, so3_log


def errors(T, G):
    """Translation (m) and rotation (deg) error per frame."""
    te = np.linalg.norm(T[:, :3, 3] - G[:, :3, 3], axis=1)
    re = np.degrees(np.linalg.norm(so3_log(np.swapaxes(G[:, :3, :3], 1, 2) @ T[:, :3, :3]), axis=1))
    return te, re


def rpe_rot(T, G):
    """Mean rotation error of frame-to-frame increments (deg)."""
    dT = np.swapaxes(T[:-1, :3, :3], 1, 2) @ T[1:, :3, :3]
    dG = np.swapaxes(G[:-1, :3, :3], 1, 2) @ G[1:, :3, :3]
    return np.degrees(np.linalg.norm(so3_log(np.swapaxes(dG, 1, 2) @ dT), axis=1)).mean()


def _est(t, Tm):
    v = np.isfinite(Tm[:, 0, 0])
    return AbsoluteEstimates(np.arange(len(t)), t, Tm, np.ones(len(t)), v, "synthetic")


P_SYN = SmootherParams(sigma_acc=0.3, sigma_ang_acc=1.0, meas_corr_time_s=0.0, meas_sigma_rot_deg=1.0,
                       meas_sigma_t_m=(0.002, 0.002, 0.004))  # matches corrupt()'s white-noise defaults


@pytest.mark.parametrize("tau", [0.0, 0.4])
def test_nees_of_smoothed_states_is_consistent(tau):
    """Data drawn exactly from the model (white, or with the correlated estimator error):
    the mean NEES of the smoothed pose lies within the 95% chi-square band for 6 dof."""
    p = SmootherParams(sigma_acc=0.3, sigma_ang_acc=1.0, meas_sigma_t_m=(0.002, 0.003, 0.005),
                       meas_sigma_rot_deg=1.5, init_sigma_v=0.1, init_sigma_w=0.5, gate_prob=0.99999,
                       meas_corr_time_s=tau, meas_white_frac=0.3)
    Rm = measurement_cov(np.ones(1), p)[0]
    nm = noise_model(p)
    nees = []
    for s in range(20):
        sy = simulate_cv(100, 1 / 15, p.sigma_ang_acc**2, p.sigma_acc**2, Rm, s, sigma_w0=0.5, sigma_v0=0.1,
                         drop=0.1, tau=tau, Sb=nm.Sb)
        r = smooth_estimates(_est(sy.t, sy.T_meas), p)
        for k in range(100):
            e = np.r_[log3(r.T_refined[k, :3, :3].T @ sy.T_true[k, :3, :3]), sy.T_true[k, :3, 3] - r.T_refined[k, :3, 3]]
            nees.append(e @ np.linalg.solve(r.cov[k, :6, :6], e))
    n = len(nees)
    lo, hi = chi2.ppf([0.025, 0.975], 6 * n) / n
    assert lo <= np.mean(nees) <= hi, (np.mean(nees), lo, hi)


@pytest.mark.parametrize("tau", [0.0, 0.4])
def test_nees_of_smoothed_motion_is_consistent(tau):
    """The frame-to-frame increments' covariance (from the RTS cross-covariances) is consistent:
    mean NEES of ``Log(inv(D_s) @ D_true)``, ``D = T_k @ inv(T_k+1)``, within the 95% band for 6 dof,
    and far below what the marginals alone (errors assumed independent in time) would give."""
    from dynopets.absolute.smoother import motion_covariance
    from dynopets.geometry.se3 import inv_T, se3_log

    p = SmootherParams(sigma_acc=0.3, sigma_ang_acc=1.0, meas_sigma_t_m=(0.002, 0.003, 0.005),
                       meas_sigma_rot_deg=1.5, init_sigma_v=0.1, init_sigma_w=0.5, gate_prob=0.99999,
                       meas_corr_time_s=tau, meas_white_frac=0.3)
    Rm = measurement_cov(np.ones(1), p)[0]
    nm = noise_model(p)
    nees, nees_indep = [], []
    for s in range(20):
        sy = simulate_cv(100, 1 / 15, p.sigma_ang_acc**2, p.sigma_acc**2, Rm, s, sigma_w0=0.5, sigma_v0=0.1,
                         drop=0.1, tau=tau, Sb=nm.Sb)
        r = smooth_estimates(_est(sy.t, sy.T_meas), p)
        C = motion_covariance(r.T_refined, r.cov_pose_gtsam, r.cov_cross_gtsam)
        T, G = r.T_refined, sy.T_true
        d = se3_log(inv_T(T[:-1] @ inv_T(T[1:])) @ (G[:-1] @ inv_T(G[1:])))
        nees += list(np.einsum("ni,ni->n", d, np.linalg.solve(C, d[..., None])[..., 0]))
        C0 = motion_covariance(T, r.cov_pose_gtsam, np.zeros_like(r.cov_cross_gtsam))  # cross terms ignored
        nees_indep += list(np.einsum("ni,ni->n", d, np.linalg.solve(C0, d[..., None])[..., 0]))
    n = len(nees)
    lo, hi = chi2.ppf([0.025, 0.975], 6 * n) / n
    assert lo <= np.mean(nees) <= hi, (np.mean(nees), lo, hi)
    assert np.mean(nees_indep) < 0.5 * lo, np.mean(nees_indep)  # ignoring the correlation overstates the increments' noise


def test_outliers_and_bursts_are_flagged_and_jitter_reduced():
    t, G = smooth_motion(300, 15.0, seed=1)
    Tm, ev = corrupt(G, seed=2, n_outliers=8, n_bursts=3, burst_len=6, missing=0.03)
    r = smooth_estimates(_est(t, Tm), P_SYN)
    inj = set(ev["outlier"] + ev["burst"])
    flagged = set(np.flatnonzero(r.flags & Flag.REJECTED).tolist())
    assert len(inj & flagged) / len(inj) >= 0.95
    assert len(inj & flagged) / len(flagged) >= 0.90
    assert set(np.flatnonzero(r.flags & Flag.NO_MEASUREMENT)) == set(ev["missing"])
    good = np.isfinite(Tm[:, 0, 0]) & ~np.isin(np.arange(len(t)), list(inj))
    te_raw, re_raw = errors(np.where(good[:, None, None], Tm, G), G)
    te, re = errors(r.T_refined, G)
    assert te[good].mean() <= 0.7 * te_raw[good].mean()
    assert re[good].mean() <= 0.7 * re_raw[good].mean()
    assert rpe_rot(r.T_refined, G) <= 0.5 * rpe_rot(np.where(good[:, None, None], Tm, G), G)


def test_correlated_jitter_and_smooth_bursts():
    """AR(1) jitter (as FoundationPose's, a = 0.85 per frame) and bursts that drift away smoothly:
    the default (coloured-noise) model finds them and does not flag frames for jitter."""
    t, G = smooth_motion(400, 15.0, seed=17, scale=0.3)
    Tm, ev = corrupt(G, seed=18, sigma_rot_deg=0.5, sigma_t=(0.0015, 0.0015, 0.003), corr=0.85, n_outliers=6,
                     n_bursts=3, burst_len=10, smooth_bursts=True, outlier_t=0.03, outlier_deg=15.0)
    inj = set(ev["outlier"] + ev["burst"])
    r = smooth_estimates(_est(t, Tm), SmootherParams())
    flagged = set(np.flatnonzero(r.flags & Flag.REJECTED).tolist())
    assert len(inj & flagged) / len(inj) >= 0.95 and len(inj & flagged) / len(flagged) >= 0.90
    good = ~np.isin(np.arange(len(t)), list(inj))
    te, re = errors(r.T_refined, G)
    te0, re0 = errors(Tm, G)
    assert te[good].mean() < te0[good].mean() and rpe_rot(r.T_refined, G) <= 0.5 * rpe_rot(np.where(good[:, None, None], Tm, G), G)


def test_long_burst_does_not_capture_the_filter():
    """A 15-frame burst with one consistent wrong pose, right after the start."""
    t, G = smooth_motion(150, 15.0, seed=3)
    Tm, _ = corrupt(G, seed=4)
    burst = np.arange(5, 20)
    Tm[burst] = Tm[burst] @ make_T(so3_exp([0.0, 0.0, 0.6]), [0.04, 0.0, 0.0])
    r = smooth_estimates(_est(t, Tm), P_SYN)
    rej = np.flatnonzero(r.flags & Flag.REJECTED)
    assert set(burst) <= set(rej) and len(rej) <= len(burst) + 2
    te, re = errors(r.T_refined, G)
    out = ~np.isin(np.arange(150), burst)
    assert te[out].max() < 0.008 and re[out].max() < 2.5
    # inside the 1 s gap the constant-velocity interpolation is far better than the burst (4 cm, 34 deg)
    assert te[burst].max() < 0.03 and re[burst].max() < 6.0


def test_rotation_through_two_turns_and_quaternion_sign():
    t, G = smooth_motion(240, 15.0, seed=5, spin_turns=2.0)
    total = np.degrees(sum(np.linalg.norm(log3(G[k, :3, :3].T @ G[k + 1, :3, :3])) for k in range(239)))
    assert total > 720
    Tm, _ = corrupt(G, seed=6)
    # quaternions in the input flip sign freely; the filter must not care
    r = smooth_estimates(_est(t, Tm), P_SYN)
    assert r.count(Flag.REJECTED) <= 2
    te, re = errors(r.T_refined, G)
    # interior frames (the first/last are constrained from one side only)
    assert re[3:-3].max() < 2.0 and te[3:-3].max() < 0.01 and re.mean() < 0.7 * errors(Tm, G)[1].mean()
    q = matrix_to_quat_xyzw(r.T_refined[:, :3, :3])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", r.T_refined[:, :3, :3], r.T_refined[:, :3, :3]),
                               np.tile(np.eye(3), (240, 1, 1)), atol=1e-9)


def test_discrete_symmetry_flips_are_remapped_not_rejected():
    flip = make_T(so3_exp([0.0, np.pi, 0.0]), [0.0, 0.0, 0.0])
    sym = SymmetryGroup(np.stack([np.eye(4), flip]))
    t, G = smooth_motion(200, 15.0, seed=7)
    Tm, ev = corrupt(G, seed=8, n_flips=12, flip=flip, n_outliers=4)
    r = smooth_estimates(_est(t, Tm), P_SYN, sym)
    rem = set(np.flatnonzero(r.flags & Flag.REMAPPED))
    assert set(ev["flip"]) <= rem
    assert not (set(ev["flip"]) & set(np.flatnonzero(r.flags & Flag.REJECTED)))
    assert set(ev["outlier"]) <= set(np.flatnonzero(r.flags & Flag.REJECTED))
    te, re = errors(r.T_refined, G)
    assert re.max() < 3.0 and re.mean() < 1.0  # no in-between pose
    # without the symmetry group the flips are outliers
    r0 = smooth_estimates(_est(t, Tm), P_SYN)
    assert set(ev["flip"]) <= set(np.flatnonzero(r0.flags & Flag.REJECTED))


def test_continuous_symmetry_spin_is_removed():
    """A can: every measurement spun by a random angle about y; the refined pose is smooth and right modulo spin."""
    sym = SymmetryGroup(np.eye(4)[None], axis=np.array([0.0, 1.0, 0.0]))
    t, G = smooth_motion(150, 15.0, seed=9)
    Tm, _ = corrupt(G, seed=10)
    rng = np.random.default_rng(11)
    Tm = Tm @ sym.continuous(rng.uniform(-np.pi, np.pi, len(t)))
    r = smooth_estimates(_est(t, Tm), P_SYN, sym)
    assert r.count(Flag.REJECTED) <= 2
    te, re = sym.min_error(r.T_refined, G)
    assert re.max() < 2.0 and te.max() < 0.008
    # the symmetry axis itself (the observable part) is tracked
    ay = np.einsum("nij,j->ni", r.T_refined[:, :3, :3], [0, 1.0, 0])
    gy = np.einsum("nij,j->ni", G[:, :3, :3], [0, 1.0, 0])
    assert np.degrees(np.arccos(np.clip((ay * gy).sum(1), -1, 1))).max() < 2.0


def test_all_measurements_inconsistent_fails_loudly():
    rng = np.random.default_rng(12)
    n = 60
    t = np.arange(n) / 15.0
    Tm = make_T(so3_exp(rng.normal(size=(n, 3)) * 2), rng.normal(size=(n, 3)))
    with pytest.raises(AbsoluteError, match="consistent with the motion model"):
        smooth_estimates(_est(t, Tm), P_SYN)


def test_no_valid_estimate_fails():
    t = np.arange(10) / 15.0
    with pytest.raises(AbsoluteError, match="no frame has an estimate"):
        smooth_estimates(_est(t, np.full((10, 4, 4), np.nan)), P_SYN)


def test_dropped_frames_use_real_timestamps():
    """Irregular frame times: the refined pose at a frame after a gap is right (constant velocity over the gap)."""
    t_full, G_full = smooth_motion(200, 15.0, seed=13)
    keep = np.ones(200, bool)
    keep[[50, 51, 52, 53, 100, 101, 150]] = False
    t, G = t_full[keep], G_full[keep]
    Tm, _ = corrupt(G, seed=14, missing=0.05)
    r = smooth_estimates(_est(t, Tm), P_SYN)
    te, re = errors(r.T_refined, G)
    assert te.max() < 0.008 and re.max() < 2.5
    assert r.count(Flag.REJECTED) <= 2


def test_deterministic():
    t, G = smooth_motion(100, 15.0, seed=15)
    Tm, _ = corrupt(G, seed=16, n_outliers=3)
    a = smooth_estimates(_est(t, Tm), P_SYN)
    b = smooth_estimates(_est(t, Tm), P_SYN)
    assert np.array_equal(a.T_refined, b.T_refined) and np.array_equal(a.flags, b.flags)


def test_gate_is_scipy_chi2_ppf_exactly():
    """The gate's chi-square quantile (6 dof), computed without importing scipy.stats, is scipy's value."""
    from scipy.stats import chi2

    from dynopets.absolute.smoother import _chi2_6_ppf

    for p in (0.5, 0.9, 0.95, 0.99, 0.9995, 0.99999, 1 - 1e-9):
        assert _chi2_6_ppf(p) == float(chi2.ppf(p, 6)), p
