"""Frame-to-Mocap synchronisation from VO relative motions (synthetic), and end-to-end on a rendered session."""

import json

import numpy as np
import pytest

from dynopets.calib.config import CalibParams, SyncParams
from dynopets.calib.errors import CalibError
from dynopets.calib.sync import RelPoses, synchronise, write_sync
from dynopets.geometry import inv_T, rot_angle_deg
from tests.calib_synth import make_capture_session, pose_noise, random_rig, smooth_trajectory


def vo_streams(seed, offset, drift=0.0, n=300, lags=(1, 2, 4, 8), vo_rot_deg=0.1, vo_trans_m=0.002, gap=None, mocap_end=None):
    rng = np.random.default_rng(seed)
    X = random_rig(rng)
    t = 30.0 + np.arange(n) / 15.0
    tau = t + offset + drift * t
    tb = np.arange(tau[0] - 2.0, tau[-1] + 2.0, 1 / 120.0)
    traj = lambda s: smooth_trajectory(s, np.random.default_rng(seed + 50), rot_amp=0.5, trans_amp=0.2)  # noqa: E731
    Tc = traj(tau)
    Tb = pose_noise(traj(tb) @ inv_T(X), rng, np.radians(0.03), 0.0002)
    keep = np.ones(len(tb), bool)
    if gap is not None:
        keep &= ~((tb > gap[0]) & (tb < gap[1]))
    if mocap_end is not None:
        keep &= tb < mocap_end
    i = np.concatenate([np.arange(n - L) for L in lags])
    j = np.concatenate([np.arange(L, n) for L in lags])
    M = pose_noise(inv_T(Tc[i]) @ Tc[j], rng, np.radians(vo_rot_deg), vo_trans_m)
    return RelPoses(i, j, M, np.full(len(i), 100)), t, tb[keep], Tb[keep], X, Tc


@pytest.mark.parametrize("seed,offset", [(0, -0.9), (1, 0.3), (2, 0.95)])
def test_offset_and_T_c2m_per_frame(seed, offset):
    rel, t, tb, Tb, X, Tc = vo_streams(seed, offset)
    r = synchronise(rel, np.arange(len(t)), t, tb, Tb, X, CalibParams())
    assert abs(r.offset_s - offset) <= 0.002
    assert r.valid.all()
    er = rot_angle_deg(np.swapaxes(r.T_c2m[:, :3, :3], 1, 2) @ Tc[:, :3, :3])
    et = np.linalg.norm(r.T_c2m[:, :3, 3] - Tc[:, :3, 3], axis=1)
    assert np.median(er) <= 0.1 and np.median(et) <= 0.001
    np.testing.assert_allclose(r.t_mocap, t + offset, atol=0.002)
    q = r.quality
    assert (q["peak_ratio"] is None or q["peak_ratio"] > 1) and q["handeye_rotation_disagreement_deg"] < 0.3
    assert q["rotation_residual_deg"]["median"] < 0.5


def test_drift_recovered_in_sync():
    drift = 4e-4
    rel, t, tb, Tb, X, _ = vo_streams(3, 0.2, drift=drift, n=400)
    p = CalibParams(sync=SyncParams(estimate_drift=True))
    r = synchronise(rel, np.arange(len(t)), t, tb, Tb, X, p)
    assert abs(r.drift - drift) * (t[-1] - t[0]) < 0.001
    np.testing.assert_allclose(r.t_mocap, t + 0.2 + drift * t, atol=0.002)


@pytest.mark.parametrize("drift", [0.0, 4e-4])
def test_drift_check_flags_an_unmodelled_drift(drift):
    rel, t, tb, Tb, X, _ = vo_streams(4, -0.5, drift=drift, n=300)  # 20 s: 4 time windows
    r = synchronise(rel, np.arange(len(t)), t, tb, Tb, X, CalibParams())
    q = r.quality
    assert q["n_drift_windows"] >= 3
    assert abs(q["window_drift"] - drift) * np.ptp(t) < 0.002  # the window slope itself
    assert ("clock drift" in q.get("warning", "")) == (drift > 0)


def test_frames_in_dropouts_or_outside_coverage_are_invalid():
    offset = 0.4
    gap = (30.0 + offset + 5.0, 30.0 + offset + 5.4)  # 0.4 s Mocap dropout in Mocap time
    end = 30.0 + offset + 17.0  # Mocap stops 3 s before the last frame
    rel, t, tb, Tb, X, Tc = vo_streams(4, offset, gap=gap, mocap_end=end)
    r = synchronise(rel, np.arange(len(t)), t, tb, Tb, X, CalibParams())
    tm = t + offset
    inside_gap = (tm > gap[0]) & (tm < gap[1])  # no Mocap row there: never interpolated across
    assert inside_gap.sum() >= 5 and not r.valid[inside_gap].any()
    assert not r.valid[tm > end].any()
    near_gap = (tm > gap[0] - 1 / 60) & (tm < gap[1] + 1 / 60)
    ok = ~near_gap & (tm < end - 1 / 60)
    assert r.valid[ok].all()
    assert np.all(r.T_c2m[~r.valid] == np.eye(4))
    et = np.linalg.norm(r.T_c2m[r.valid, :3, 3] - Tc[r.valid, :3, 3], axis=1)
    assert np.median(et) <= 0.001


def test_too_few_vo_pairs_is_not_enough_data():
    rel, t, tb, Tb, X, _ = vo_streams(5, 0.0, n=40)
    few = RelPoses(rel.i[:5], rel.j[:5], rel.T[:5], rel.n_inliers[:5])
    with pytest.raises(CalibError, match="not enough data"):
        synchronise(few, np.arange(len(t)), t, tb, Tb, X, CalibParams())


def test_write_sync_outputs(tmp_path):
    rel, t, tb, Tb, X, _ = vo_streams(6, -0.3, n=200, gap=(30 - 0.3 + 4.0, 30 - 0.3 + 4.5))
    r = synchronise(rel, np.arange(len(t)) + 7, t, tb, Tb, X, CalibParams())
    write_sync(tmp_path / "out", r, {"session": "x"})
    d = json.loads((tmp_path / "out" / "sync.json").read_text())
    assert abs(d["time_offset_s"] + 0.3) < 0.002 and d["n_valid"] == int(r.valid.sum())
    rows = (tmp_path / "out" / "camera_poses.csv").read_text().splitlines()
    assert rows[0].startswith("frame,t_device,t_mocap,valid") and len(rows) == len(t) + 1
    bad = [x for x in rows[1:] if x.split(",")[3] == "0"]
    assert len(bad) == int((~r.valid).sum()) > 0 and bad[0].endswith(",,,,,,")
    assert (tmp_path / "out" / "sync_profiles.png").stat().st_size > 10_000


def test_masked_vo_on_rendered_frames(tmp_path):
    """VO relative motions of an exactly rendered room with a moving, masked ball."""
    from dynopets.calib.sync import vo_pairs
    from dynopets.session import Session

    truth = make_capture_session(tmp_path / "s", n_frames=9, offset=0.0, seed=3)
    rel = vo_pairs(Session(tmp_path / "s"), CalibParams(sync=SyncParams(pair_lags=[1, 4])))
    assert len(rel.i) >= 11
    G = inv_T(truth["T_c2m"][rel.i]) @ truth["T_c2m"][rel.j]
    er = rot_angle_deg(np.swapaxes(G[:, :3, :3], 1, 2) @ rel.T[:, :3, :3])
    et = np.linalg.norm(G[:, :3, 3] - rel.T[:, :3, 3], axis=1)
    assert np.median(er) < 0.15 and np.median(et) < 0.005


def test_vo_features_on_workers_give_the_same_pairs(tmp_path):
    """The frames' features from two worker processes, streamed in order: the same relative motions, bit for bit,
    as computing them in this process."""
    from dynopets.calib.sync import vo_pairs
    from dynopets.io.procpool import shutdown_pools
    from dynopets.session import Session

    make_capture_session(tmp_path / "s", n_frames=12, offset=0.0, seed=5)
    s = Session(tmp_path / "s")
    out = {}
    try:
        for w in (1, 2):
            out[w] = vo_pairs(s, CalibParams(sync=SyncParams(pair_lags=[1, 4], workers=w)), seed=7)
    finally:
        shutdown_pools()
    a, b = out[1], out[2]
    assert len(a.i) >= 11
    for f in ("i", "j", "T", "n_inliers"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
