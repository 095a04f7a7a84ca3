"""Acceptance checks on small simulated sessions (the full-size figures: benchmarks/bench_calib_acceptance.py).

One rig (seed): a calibration session and a capture session share ``T_c2cb``. The capture's clock
offset magnitude is set through ``SimParams.clock_offset_s``.
"""

import json
from unittest import mock

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from dynopets.calib.calib_session import calibrate_session
from dynopets.calib.depth_registration import register_depth
import dynopets.calib.sync as sync_module
from dynopets.calib.sync import synchronise, vo_pairs
from dynopets.cli import app
from dynopets.config import load_params
from dynopets.geometry import inv_T, rot_angle_deg, tum_row_to_pose
from dynopets.session import Session
from dynopets.session.ground_truth import load_ground_truth
from dynopets.sim.simulate import simulate_session

pytestmark = pytest.mark.slow
SEED = 2
SIM_DRIFT = 2e-5  # upper end of params.yaml sim.clock_drift (s/s)


def _sim(root, kind, frames, **upd):
    p = load_params().sim.model_copy(update={"width": 320, "height": 240, **upd})
    return simulate_session(root, p, frames=frames, seed=SEED, kind=kind)


@pytest.fixture(scope="module")
def calib(tmp_path_factory):
    # 640x480: at 320x240 the 3 cm squares of the board 0.55-0.9 m away are 9-15 px and 120 frames give
    # hand-eye rotation errors of 0.14-0.20 deg, at the limit (measured)
    root = _sim(tmp_path_factory.mktemp("simcal") / "calib", "calibration", 120, width=640, height=480)
    res, track = calibrate_session(root, load_params().calib)
    return root, res, track


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    """Simulated capture, synchronised through the CLI with the ground-truth hand-eye (sync isolated).

    300 frames (20 s): a drift is observable over 20 s, not over 10 s (tests below). The CLI's visual
    odometry is kept (same call, recorded) for the drift tests.
    """
    tmp = tmp_path_factory.mktemp("simcap")
    # |offset| 0.95 s (near the +-1 s limit) and the largest drift of the simulator's range
    root = _sim(tmp / "capture", "capture", 300, write_gt_rgb_depth=True, clock_offset_s=(0.95, 0.95),
                clock_drift=(SIM_DRIFT, SIM_DRIFT))
    gt = load_ground_truth(root)
    (tmp / "he.json").write_text(json.dumps({"T_c2cb": gt.T_c2cb.tolist()}))
    seen = []

    def recorded(*a, **k):
        seen.append(vo_pairs(*a, **k))
        return seen[-1]

    with mock.patch.object(sync_module, "vo_pairs", recorded):
        r = CliRunner().invoke(app, ["calibrate", "sync", str(root), "--handeye", str(tmp / "he.json"), "--out",
                                     str(tmp / "sync"), "--json"])
    assert r.exit_code == 0, r.output
    assert len(seen) == 1
    return root, gt, json.loads(r.stdout), tmp / "sync", seen[0]


def _read_poses(folder):
    rows = [x.split(",") for x in (folder / "camera_poses.csv").read_text().splitlines()[1:]]
    frame = np.array([int(x[0]) for x in rows])
    t_dev = np.array([float(x[1]) for x in rows])
    valid = np.array([x[3] == "1" for x in rows])
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[valid] = tum_row_to_pose(np.array([[float(v) for v in x[4:]] for x, ok in zip(rows, valid) if ok]))
    return frame, t_dev, valid, T


def test_handeye_from_simulated_calibration_session(calib):
    root, res, track = calib
    gt = load_ground_truth(root)
    assert rot_angle_deg(res.T_c2cb[:3, :3].T @ gt.T_c2cb[:3, :3]) <= 0.2
    assert np.linalg.norm(res.T_c2cb[:3, 3] - gt.T_c2cb[:3, 3]) <= 0.002
    assert rot_angle_deg(res.T_t2m[:3, :3].T @ gt.T_t2m[:3, :3]) <= 0.2  # same target frame convention as the simulator
    tm = np.median(track.t)
    assert abs((res.time_offset_s + res.clock_drift * tm) - (gt.clock_offset_s + gt.clock_drift * tm)) <= 0.002
    assert res.quality["reprojection_rms_px"]["median"] < 0.5


def test_sync_offset_and_T_c2m_on_simulated_capture(capture):
    root, gt, d, out, _ = capture
    assert abs(abs(gt.clock_offset_s) - 0.95) < 1e-9
    frame, t_dev, v, T = _read_poses(out)
    tm = np.median(t_dev)
    assert abs((d["time_offset_s"] + d["clock_drift"] * tm) - (gt.clock_offset_s + gt.clock_drift * tm)) <= 0.002
    idx = {int(f): k for k, f in enumerate(gt.frame_index)}
    G = gt.T_c2m[[idx[int(f)] for f in frame]]
    assert v.mean() > 0.9 and d["n_valid"] == int(v.sum())
    er = rot_angle_deg(np.swapaxes(T[v, :3, :3], 1, 2) @ G[v, :3, :3])
    et = np.linalg.norm(T[v, :3, 3] - G[v, :3, 3], axis=1)
    assert np.median(er) <= 0.1 and np.median(et) <= 0.001
    assert (out / "sync_profiles.png").exists() and (out / "T_c2m.txt").exists()


def test_T_c2m_through_the_calibrated_handeye(calib, capture):
    _, he, _ = calib
    root, gt, d, out, _ = capture
    assert np.allclose(load_ground_truth(calib[0]).T_c2cb, gt.T_c2cb)  # one rig
    frame, _, v, T = _read_poses(out)
    T = T @ inv_T(gt.T_c2cb) @ he.T_c2cb  # same Mocap poses, calibrated hand-eye
    idx = {int(f): k for k, f in enumerate(gt.frame_index)}
    G = gt.T_c2m[[idx[int(f)] for f in frame]]
    er = rot_angle_deg(np.swapaxes(T[v, :3, :3], 1, 2) @ G[v, :3, :3])
    et = np.linalg.norm(T[v, :3, 3] - G[v, :3, 3], axis=1)
    assert np.median(er) <= 0.2 and np.median(et) <= 0.002  # small session; full-size figures in the benchmark


def test_vo_adds_little_to_the_offset_error(capture):
    """The sync with the VO pairs against the sync with the ground-truth camera motions of the same pairs.

    The difference is the VO's share of the offset error. On this session the holder's forearm (outside the
    object mask) leaked into the VO and made it 1.28 ms before the pixel-space consensus of ``vo.py``.
    """
    root, gt, _, _, rel = capture
    s, cp = Session(root), load_params().calib
    mc = s.mocap_camera
    G = inv_T(gt.T_c2m[rel.i]) @ gt.T_c2m[rel.j]
    r_vo = synchronise(rel, s.frame_ids, s.timestamps, mc.t, mc.T, gt.T_c2cb, cp)
    r_gt = synchronise(sync_module.RelPoses(rel.i, rel.j, G, np.ones_like(rel.n_inliers)), s.frame_ids, s.timestamps, mc.t, mc.T,
                       gt.T_c2cb, cp)
    tm = float(np.median(s.timestamps))
    off = lambda r: r.offset_s + r.drift * tm  # noqa: E731
    truth = gt.clock_offset_s + gt.clock_drift * tm
    assert abs(off(r_gt) - truth) <= 0.0005  # the estimator itself, on exact camera motions
    assert abs(off(r_vo) - off(r_gt)) <= 0.0005


def _depth_errors(root, k_noise, every=15):
    """|error| on pixels valid in both, the wrong-surface count, the reference count and the noise-floor median."""
    s = Session(root)
    size = (s.meta.sensor.rgb.height, s.meta.sensor.rgb.width)
    rng = np.random.default_rng(0)
    errs, floor, wrong, ref_n = [], [], 0, 0
    for i in range(0, s.n_frames, every):
        g = cv2.imread(str(root / "ground_truth/depth_rgb" / f"{int(s.frame_ids[i]):06d}.png"), cv2.IMREAD_UNCHANGED) * 1e-4
        out = register_depth(s.depth(i), s.K_depth, s.T_d2c, s.K_rgb, size)
        ref = g > 0
        both = ref & (out > 0)
        e = np.abs(out - g)[both]
        errs.append(e)
        floor.append(np.abs(rng.normal(size=e.size)) * k_noise * g[both] ** 2)
        wrong += int((e > np.maximum(0.01, 4 * k_noise * g[both] ** 2)).sum())
        ref_n += int(ref.sum())  # coverage is the sensor's (range limit, edge/grazing holes), not asserted
    return np.concatenate(errs), wrong, ref_n, float(np.median(np.concatenate(floor)))


def test_depth_registration_against_rgb_frame_depth(capture):
    """Noisy simulated sensor: the median error is set by the depth noise (sigma = k z^2), so compare with that floor."""
    k = load_params().sim.depth_noise_k
    e, wrong, ref_n, floor = _depth_errors(capture[0], k)
    assert np.median(e) <= 0.002  # acceptance: median <= 2 mm (here including the simulated sensor noise)
    assert np.median(e) <= floor + 0.0005  # and little above what that noise alone gives on the same pixels
    assert wrong < 0.01 * ref_n  # values that cannot be the reference surface plus sensor noise


def test_depth_registration_on_noise_free_depth(tmp_path):
    root = _sim(tmp_path / "nonoise", "capture", 16, write_gt_rgb_depth=True, depth_noise_k=0.0)
    e, _, ref_n, _ = _depth_errors(root, 0.0, every=5)
    assert np.median(e) <= 0.002  # acceptance: median <= 2 mm
    assert (e > 0.01).sum() < 0.01 * ref_n  # acceptance: < 1 % false values


def _clock_errors(r, t, offset, drift):
    """Clock-map error (s) at the frame times ``t``: estimated minus true ``offset + drift * t``."""
    return (r.offset_s + r.drift * t) - (offset + drift * t)


def test_drift_recovered_when_enabled(capture):
    """Simulator drift (top of its range) estimated with the default prior: every frame within 2 ms.

    The requirement is a clock error <= 2 ms at every frame; with the offset error e0 at the median time and
    a drift error de over a session of duration D that is |e0| + |de| D / 2 <= 2 ms. Disabled, the same
    session must not raise the drift warning (the drift is 0.2 ms over the session).
    """
    root, gt, _, _, rel = capture
    s = Session(root)
    assert gt.clock_drift == pytest.approx(SIM_DRIFT)
    t, mc, p = s.timestamps, s.mocap_camera, load_params().calib
    r = synchronise(rel, s.frame_ids, t, mc.t, mc.T, gt.T_c2cb, p, estimate_drift=True)
    tm, D = np.median(t), np.ptp(t)
    e0 = _clock_errors(r, tm, gt.clock_offset_s, gt.clock_drift)
    assert abs(e0) + abs(r.drift - gt.clock_drift) * D / 2 <= 0.002
    assert np.abs(_clock_errors(r, t, gt.clock_offset_s, gt.clock_drift)).max() <= 0.002
    off = synchronise(rel, s.frame_ids, t, mc.t, mc.T, gt.T_c2cb, p, estimate_drift=False)
    assert "clock drift" not in off.quality.get("warning", "")


@pytest.mark.parametrize("extra", [4e-4, -4e-4])
def test_unmodelled_drift_is_worse_and_flagged(capture, extra):
    """A drift far beyond real clocks (+-4e-4 s/s: +-4 ms at the ends of this 20 s session), made by re-stamping
    the same Mocap stream: ignoring it puts the end frames > 2 ms off and raises the warning; estimating it
    (no prior: the default 1e-4 prior is for real oscillators) meets the 2 ms bound.

    Re-stamping ``t_b' = t_b + extra (t_b - o) / (1 + d)`` maps ``t_b = o + (1 + d) t`` to
    ``o + (1 + d + extra) t`` exactly.
    """
    root, gt, _, _, rel = capture
    s = Session(root)
    t, mc, p = s.timestamps, s.mocap_camera, load_params().calib
    p = p.model_copy(update={"sync": p.sync.model_copy(update={"drift_prior": 0.0})})
    o, d = gt.clock_offset_s, gt.clock_drift + extra
    tb = mc.t + extra * (mc.t - o) / (1 + gt.clock_drift)
    off = synchronise(rel, s.frame_ids, t, tb, mc.T, gt.T_c2cb, p, estimate_drift=False)
    on = synchronise(rel, s.frame_ids, t, tb, mc.T, gt.T_c2cb, p, estimate_drift=True)
    e_off = np.abs(_clock_errors(off, t, o, d)).max()
    e_on = np.abs(_clock_errors(on, t, o, d)).max()
    assert e_off > 0.002 and "clock drift" in off.quality.get("warning", "")
    assert e_on <= 0.002 and e_on < 0.5 * e_off
    assert "clock drift" not in on.quality.get("warning", "")
