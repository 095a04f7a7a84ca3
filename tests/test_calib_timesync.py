"""Clock offset from rotations: coarse cross-correlation and Horn-aligned refinement, on synthetic streams."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dynopets.calib.config import SyncParams
from dynopets.calib.errors import CalibError
from dynopets.calib.offset_refine import kabsch_rotation, refine_offset
from dynopets.calib.timesync import coarse_offset, relative_rotations
from dynopets.geometry import interpolate_poses, rot_angle_deg
from tests.calib_synth import pose_noise, random_rig, smooth_trajectory


def streams(seed, offset, drift=0.0, cam_noise_deg=0.1, duration=22.0):
    """Mocap body at 120 Hz (Mocap clock) and camera poses at 15 Hz (device clock), rigidly attached."""
    rng = np.random.default_rng(seed)
    X = random_rig(rng)
    tb = 50.0 + np.arange(0, duration + 6, 1 / 120.0)
    Tb = smooth_trajectory(tb, rng, rot_amp=0.8, trans_amp=0.3)
    tc = 50.0 + np.arange(2.5, duration, 1 / 15.0)
    A, ok = interpolate_poses(tb, Tb, tc + offset + drift * tc)
    assert ok.all()
    Tc = pose_noise(A @ X, rng, np.radians(cam_noise_deg), 0.001)
    return tc, Tc, tb, pose_noise(Tb, rng, np.radians(0.02), 0.0002), X


@pytest.mark.parametrize("seed,offset", [(0, -0.9), (1, 0.3), (2, 0.95), (3, 0.0)])
def test_offset_recovered_to_sub_ms(seed, offset):
    tc, Tc, tb, Tb, X = streams(seed, offset)
    p = SyncParams()
    rel = relative_rotations(tc, Tc, p.pair_lags)
    co = coarse_offset(rel, tb, Tb, p)
    assert abs(co.offset_s - offset) < 0.02  # coarse: a couple of grid steps
    assert co.peak_ncc > 0.9 and (co.peak_ratio is None or co.peak_ratio > 1.0)
    ro = refine_offset(rel, tb, Tb, co.offset_s, p)
    assert abs(ro.offset_s - offset) < 0.002  # acceptance: 2 ms
    # the Horn alignment recovers the hand-eye rotation as a by-product
    assert rot_angle_deg(ro.R_c2cb.T @ X[:3, :3]) < 0.2
    # residuals match the injected camera noise: relative rotation noise 0.1 deg * sqrt(2) per axis
    med = np.nanmedian(ro.residual_deg)
    assert 0.7 * 1.54 * 0.1 * np.sqrt(2) < med < 1.3 * 1.54 * 0.1 * np.sqrt(2)


def test_drift_recovered():
    offset, drift = 0.3, 5e-4
    tc, Tc, tb, Tb, _ = streams(4, offset, drift, duration=30.0)
    p = SyncParams(estimate_drift=True)
    rel = relative_rotations(tc, Tc, p.pair_lags)
    ro = refine_offset(rel, tb, Tb, coarse_offset(rel, tb, Tb, p).offset_s, p)
    assert abs(ro.drift - drift) * (tc.max() - tc.min()) < 0.001
    t = tc.mean()
    assert abs((ro.offset_s + ro.drift * t) - (offset + drift * t)) < 0.002


def test_coarse_is_independent_of_handeye_rotation():
    tc, Tc, tb, Tb, X = streams(5, 0.4, cam_noise_deg=0.0)
    p = SyncParams()
    a = coarse_offset(relative_rotations(tc, Tc, [1]), tb, Tb, p).offset_s
    Y = random_rig(np.random.default_rng(99))
    b = coarse_offset(relative_rotations(tc, Tc @ Y, [1]), tb, Tb, p).offset_s  # another rig rotation
    assert abs(a - b) < 1e-4


def test_kabsch_rotation_matches_scipy_align_vectors():
    rng = np.random.default_rng(0)
    b = rng.normal(size=(50, 3))
    R = Rotation.random(random_state=1).as_matrix()
    a = b @ R.T + rng.normal(0, 0.01, (50, 3))
    mine = kabsch_rotation(a, b)
    ref, _ = Rotation.align_vectors(a, b)
    assert rot_angle_deg(mine.T @ ref.as_matrix()) < 1e-6


def test_streams_that_do_not_overlap_are_a_clear_error():
    tc, Tc, tb, Tb, _ = streams(6, 0.0)
    rel = relative_rotations(tc + 100.0, Tc, [1])
    with pytest.raises(CalibError, match="do not overlap"):
        coarse_offset(rel, tb, Tb, SyncParams())


def test_camera_without_rotation_is_a_clear_error():
    tc, Tc, tb, Tb, _ = streams(7, 0.0, cam_noise_deg=0.0)
    Tc[:, :3, :3] = np.eye(3)
    with pytest.raises(CalibError, match="flat|do not rotate"):
        coarse_offset(relative_rotations(tc, Tc, [1]), tb, Tb, SyncParams())


def test_periodic_motion_gives_an_ambiguous_peak_ratio():
    """A single-frequency motion repeats every period: secondary correlation peaks nearly as high as the main one."""
    rng = np.random.default_rng(8)
    tb = np.arange(0, 30, 1 / 120.0)
    w = np.zeros((len(tb), 3))
    w[:, 0] = 0.4 * np.sin(2 * np.pi * 1.0 * tb)
    w[:, 1] = 0.3 * np.sin(2 * np.pi * 1.0 * tb + 1.0)
    from dynopets.geometry import make_T, so3_exp

    Tb = make_T(so3_exp(w), np.zeros((len(tb), 3)))
    tc = np.arange(3, 26, 1 / 15.0)
    A, _ = interpolate_poses(tb, Tb, tc + 0.2)
    co = coarse_offset(relative_rotations(tc, pose_noise(A, rng, 0.001, 0.0), [1]), tb, Tb, SyncParams())
    assert co.peak_ratio is not None and co.peak_ratio < SyncParams().min_peak_ratio


def test_pair_weights_downweight_biased_pairs():
    """A third of the pairs is measured 8 ms late (as a biased VO would): weighted by their (low)
    information the refinement ignores them; with equal weights it follows them by about 1/3 of 8 ms."""
    from dynopets.calib.timesync import RelRotations

    rng = np.random.default_rng(7)
    X = random_rig(rng)
    offset, late = 0.25, 0.008
    tb = 50.0 + np.arange(0, 28, 1 / 120.0)
    Tb = smooth_trajectory(tb, rng, rot_amp=0.8, trans_amp=0.3)
    tc = 50.0 + np.arange(2.5, 22.0, 1 / 15.0)
    p = SyncParams()
    rel = relative_rotations(tc, np.tile(np.eye(4), (len(tc), 1, 1)), p.pair_lags)  # pairs and times only
    bad = rng.random(len(rel)) < 1 / 3
    shift = np.where(bad, late, 0.0)
    A, ok = interpolate_poses(tb, Tb, np.concatenate([rel.t_i, rel.t_j]) + offset + np.tile(shift, 2))
    assert ok.all()
    C = (A @ X)[:, :3, :3]
    P = len(rel)
    R = np.swapaxes(C[:P], 1, 2) @ C[P:]
    w = np.where(bad, 0.02, 1.0)
    w = w / np.median(w)
    Tb_noisy = pose_noise(Tb, rng, np.radians(0.02), 0.0002)
    eq = RelRotations(rel.t_i, rel.t_j, R, rel.lag)
    wt = RelRotations(rel.t_i, rel.t_j, R, rel.lag, w)
    e_eq = refine_offset(eq, tb, Tb_noisy, offset + 0.01, p).offset_s - offset
    e_wt = refine_offset(wt, tb, Tb_noisy, offset + 0.01, p).offset_s - offset
    assert e_eq > 0.001, "equal weights must follow the late pairs (else the test shows nothing)"
    assert abs(e_wt) < 0.0005
