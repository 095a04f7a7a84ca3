"""Checkerboard detection and pose against rendered boards with known poses; calibration sessions end to end."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from dynopets.calib.board import board_points, detect_board
from dynopets.calib.calib_session import calibrate_session, read_calibration
from dynopets.calib.config import BoardParams, CalibParams
from dynopets.calib.errors import CalibError
from dynopets.cli import app
from dynopets.geometry import inv_T, make_T, rot_angle_deg, so3_exp
from tests.calib_synth import K_matrix, make_calibration_session, render_board

K = K_matrix(610, 320.7, 238.9)


def _poses(rng, n, cols, rows, sq):
    c = np.array([(cols - 1) * sq / 2, (rows - 1) * sq / 2, 0])
    for _ in range(n):
        R = so3_exp(rng.normal(0, 0.3, 3))
        yield make_T(R, R @ -c + [0, 0, rng.uniform(0.4, 0.7)])  # board centre ~0.4-0.7 m in front


@pytest.mark.parametrize("detector", ["sb", "classic"])
@pytest.mark.parametrize("cols,rows", [(8, 5), (9, 6)])
def test_board_pose_accuracy_and_frame_convention(detector, cols, rows):
    rng = np.random.default_rng(cols + 10 * rows)
    sq = 0.03
    for T_t2c in _poses(rng, 4, cols, rows, sq):
        img = render_board(K, T_t2c, 480, 640, cols, rows, sq, rng)
        d = detect_board(img, K, np.zeros(5), cols, rows, sq, BoardParams(detector=detector))
        assert d is not None
        # asymmetric boards: the documented (colour-defined) frame, never the 180-degree-turned one
        assert rot_angle_deg(d.T_t2c[:3, :3].T @ T_t2c[:3, :3]) < 0.6
        assert np.linalg.norm(d.T_t2c[:3, 3] - T_t2c[:3, 3]) < 0.004
        assert d.reproj_rms_px < 0.6


def test_symmetric_board_keeps_a_consistent_frame():
    cols, rows, sq = 8, 6, 0.03  # cols + rows even: 180-degree ambiguous
    rng = np.random.default_rng(1)
    T0 = next(_poses(rng, 1, cols, rows, sq))
    prev, first = None, None
    for k in range(6):
        T = T0 @ make_T(so3_exp([0.02 * k, -0.03 * k, 0.25 * k]), [0.005 * k, 0, 0])  # turns 75 deg about the normal
        d = detect_board(render_board(K, T, 480, 640, cols, rows, sq, rng), K, np.zeros(5), cols, rows, sq, BoardParams(), prev)
        assert d is not None
        first = inv_T(T) @ d.T_t2c if first is None else first
        np.testing.assert_allclose(inv_T(T) @ d.T_t2c, first, atol=0.01)  # same frame choice throughout
        prev = d.T_t2c


def test_reprojection_threshold_rejects_detections():
    cols, rows, sq = 8, 5, 0.03
    rng = np.random.default_rng(2)
    T = next(_poses(rng, 1, cols, rows, sq))
    img = render_board(K, T, 480, 640, cols, rows, sq, rng)
    K_wrong = K.copy()
    K_wrong[0, 0] *= 1.08  # wrong intrinsics: the planar model no longer fits
    assert detect_board(img, K_wrong, np.array([0.3, 0, 0, 0, 0]), cols, rows, sq, BoardParams(max_reproj_px=0.05)) is None
    assert detect_board(np.full((480, 640, 3), 128, np.uint8), K, np.zeros(5), cols, rows, sq, BoardParams()) is None


def test_board_points_layout():
    P = board_points(3, 2, 0.1)
    np.testing.assert_allclose(P[:4], [[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0, 0.1, 0]])


@pytest.fixture(scope="module")
def calib_session(tmp_path_factory):
    root = tmp_path_factory.mktemp("cal") / "calib"
    return root, make_calibration_session(root, n_frames=100, offset=0.95, seed=3)


@pytest.mark.slow
def test_calibration_session_end_to_end_with_cli(calib_session, tmp_path):
    root, truth = calib_session
    out = tmp_path / "he.json"
    r = CliRunner().invoke(app, ["calibrate", "session", str(root), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    X, Z = truth["T_c2cb"], truth["T_t2m"]
    Xe, Ze = np.asarray(d["T_c2cb"]), np.asarray(d["T_t2m"])
    assert rot_angle_deg(Xe[:3, :3].T @ X[:3, :3]) <= 0.2 and np.linalg.norm(Xe[:3, 3] - X[:3, 3]) <= 0.002
    assert rot_angle_deg(Ze[:3, :3].T @ Z[:3, :3]) <= 0.2 and np.linalg.norm(Ze[:3, 3] - Z[:3, 3]) <= 0.003
    assert abs(d["time_offset_s"] - truth["offset"]) <= 0.002
    assert d["method"].endswith("+refine") and d["quality"]["board"]["accepted"] >= 90
    assert d["quality"]["reprojection_rms_px"]["median"] < 0.5
    he = read_calibration(out)
    np.testing.assert_allclose(he["T_c2cb"], Xe)
    # the corner-reprojection refinement (option) meets the same accuracy
    p = CalibParams()
    p = p.model_copy(update={"board": p.board.model_copy(update={"refine_reprojection": True})})
    res, _ = calibrate_session(root, p)
    assert res.method.endswith("+reproj")
    assert rot_angle_deg(res.T_c2cb[:3, :3].T @ X[:3, :3]) <= 0.2 and np.linalg.norm(res.T_c2cb[:3, 3] - X[:3, 3]) <= 0.002


def test_too_few_board_detections_is_not_enough_data(tmp_path):
    root = tmp_path / "calib_away"
    make_calibration_session(root, n_frames=20, seed=4, visible=False)  # board visible in 8 frames only
    with pytest.raises(CalibError, match="not enough data: the board was accepted in 8 of 20"):
        calibrate_session(root, CalibParams())


def test_read_calibration_errors(tmp_path):
    with pytest.raises(CalibError, match="not found"):
        read_calibration(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(CalibError, match="not valid JSON"):
        read_calibration(tmp_path / "bad.json")
    (tmp_path / "rot.json").write_text(json.dumps({"T_c2cb": (2 * np.eye(4)).tolist()}))
    with pytest.raises(CalibError, match="rigid"):
        read_calibration(tmp_path / "rot.json")
