"""``params.yaml`` section ``calib``: depth registration, board detection,
hand-eye calibration, clock synchronisation and visual odometry."""

from typing import Literal

from pydantic import Field

from dynopets.config.base import Section


class RegistrationParams(Section):
    """Depth-to-RGB registration (``calib.registration``)."""

    splat: Literal["footprint", "point"] = Field(
        "footprint", description="footprint: each depth pixel fills the RGB pixels its square covers; point: nearest pixel only")
    footprint_margin_px: float = Field(0.05, ge=0, le=0.5, description="footprint half-width enlargement (RGB px) closing tiling gaps")
    min_depth_m: float = Field(1e-4, gt=0, description="points nearer than this to the RGB camera are dropped")
    slope_correction: bool = Field(True, description="first-order depth at each covered pixel (local depth gradient)")
    slope_max_pixels: int = Field(
        200_000, ge=0, description="apply the slope correction only to RGB images of at most this many pixels (speed at 640x480)")
    slope_edge_rel: float = Field(0.05, gt=0, description="no gradient across a neighbour depth jump above this fraction of z")
    bleed_filter: Literal["edge", "opening", "off"] = Field(
        "edge", description="edge: zero far pixels next to a much nearer one; opening: only far specks narrower than the kernel")
    bleed_kernel: int = Field(3, ge=3, le=15, description="neighbourhood size (px) of the bleeding filter (odd)")
    bleed_gap_abs_m: float = Field(0.02, ge=0, description="a pixel farther than the opening by this plus bleed_gap_rel*depth is bleeding")
    bleed_gap_rel: float = Field(0.03, ge=0, description="relative part of the bleeding threshold")
    false_error_m: float = Field(0.01, gt=0, description="evaluation: a registered value off by more than this is 'false'")


class BoardParams(Section):
    """Checkerboard detection and per-frame board pose (``calib.board``)."""

    detector: Literal["sb", "classic"] = Field(
        "classic", description="classic: findChessboardCorners + cornerSubPix (more accurate on simulated sessions); sb: findChessboardCornersSB")
    sb_accurate: bool = Field(False, description="SB detector with EXHAUSTIVE|ACCURACY flags (about 4x slower, slightly more accurate)")
    every_nth: int = Field(1, ge=1, description="detect the board in every n-th frame of a calibration session")
    subpix_window: int = Field(5, ge=1, description="cornerSubPix half window (px), classic detector")
    max_reproj_px: float = Field(0.8, gt=0, description="reject a detection whose solvePnP RMS reprojection error exceeds this")
    min_detections: int = Field(15, ge=3, description="fewer accepted board poses than this is 'not enough data'")
    refine_reprojection: bool = Field(False, description="final hand-eye refinement on corner reprojection errors instead of the pose-based one")
    reproj_loss: float = Field(3.0, gt=0, description="Huber scale of the reprojection refinement, in sigmas")
    reproj_clock: bool = Field(True, description="also refine the clock offset on reprojection errors (else keep the pose-based one)")


class HandEyeParams(Section):
    """Hand-eye calibration T_c2cb / T_t2m (``calib.handeye``)."""

    max_gap_s: float = Field(0.05, gt=0, description="no interpolated Mocap pose inside a gap wider than this")
    mocap_smooth_s: float = Field(0.06, ge=0, description="local quadratic smoothing half-window of the Mocap stream (s); 0 = off")
    estimate_offset: bool = Field(True, description="estimate the camera-to-Mocap clock offset (else assume 0)")
    min_pair_angle_deg: float = Field(8.0, ge=0, description="motion pairs rotating less than this are not used by the linear solvers")
    max_pairs: int = Field(3000, ge=10, description="at most this many motion pairs (random subset) for RANSAC scoring")
    max_solver_poses: int = Field(60, ge=3, description="poses (evenly spread) passed to the OpenCV solvers")
    ransac_iters: int = Field(300, ge=1, description="RANSAC hypotheses (3 poses each)")
    ransac_rot_deg: float = Field(0.5, gt=0, description="RANSAC: motion-pair rotation residual threshold")
    ransac_trans_m: float = Field(0.005, gt=0, description="RANSAC: motion-pair translation residual threshold")
    outlier_rot_deg: float = Field(1.0, gt=0, description="a pose farther than this (rotation) from the refined model is an outlier")
    outlier_trans_m: float = Field(0.01, gt=0, description="a pose farther than this (translation) from the refined model is an outlier")
    sigma_rot_deg: float = Field(0.1, gt=0, description="refinement: expected per-pose rotation noise (residual weight)")
    sigma_trans_m: float = Field(0.001, gt=0, description="refinement: expected per-pose translation noise (residual weight)")
    loss: Literal["linear", "huber", "soft_l1", "cauchy"] = Field("huber", description="robust loss of the joint refinement")
    loss_scale: float = Field(3.0, gt=0, description="robust loss scale, in units of sigma")
    min_axis_spread: float = Field(0.05, gt=0, lt=1,
                                   description="second eigenvalue of the motion-axis scatter below this = one rotation axis only (degenerate)")
    min_poses: int = Field(10, ge=3, description="fewer associated poses than this is 'not enough data'")


class SyncParams(Section):
    """Clock offset between device frames and Mocap (``calib.sync``)."""

    max_offset_s: float = Field(1.5, gt=0, description="search |offset| up to this (s)")
    grid_hz: float = Field(100.0, gt=0, description="angular-speed profiles are resampled on this grid for cross-correlation")
    smooth_s: float = Field(0.1, ge=0, description="Gaussian smoothing (sigma, s) of angular-speed profiles before correlation")
    min_overlap_s: float = Field(3.0, gt=0, description="shortest overlap of the two streams accepted")
    pair_lags: list[int] = Field(default_factory=lambda: [1, 8, 16, 32],
                                 description="frame lags of the relative rotations (lag 1: coarse speed profile)")
    refine_min_lag: int = Field(8, ge=1, description="the refinement uses pairs at least this many frames apart (short-lag VO is biased)")
    align: Literal["handeye", "horn"] = Field(
        "handeye", description="sync refinement: conjugate by the calibrated hand-eye rotation, or by the Horn alignment")
    refine_window_s: float = Field(0.2, gt=0, description="refinement searches +- this around the coarse offset")
    estimate_drift: bool = Field(False, description="also estimate a linear clock drift (t_mocap = t + offset + drift * t)")
    max_drift: float = Field(1e-3, ge=0, description="bound on |drift| (s/s)")
    drift_prior: float = Field(1e-4, ge=0, description="sigma (s/s) of a zero-mean Gaussian prior on the drift (real clocks: 1e-5 to 1e-4); 0 = none")
    drift_warn_s: float = Field(0.002, gt=0, description="warn when time-window offsets imply a clock error above this at the session ends")
    max_gap_s: float = Field(0.05, gt=0, description="frames in a Mocap gap wider than this get no pose (invalid)")
    mocap_smooth_s: float = Field(0.06, ge=0, description="local quadratic smoothing half-window of the Mocap stream (s); 0 = off")
    robust_scale_deg: float = Field(0.5, gt=0, description="soft-L1 scale of the rotation residuals in the refinement")
    weight_by_inliers: bool = Field(
        True, description="weight each VO pair's rotation residual by its inlier count (information ~ n; normalised to median 1)")
    min_peak_ratio: float = Field(1.2, gt=1, description="correlation peak over the best secondary peak below this = ambiguous (warning)")
    workers: int = Field(2, ge=1, description="processes computing the VO's frame features (the result does not depend on it)")


class VOParams(Section):
    """Masked RGB-D visual odometry used for synchronisation (``calib.vo``)."""

    detector: Literal["sift", "orb"] = Field("sift", description="features: sift (accurate) or orb (about 3x faster)")
    n_features: int = Field(1000, ge=50, description="features per frame")
    mask_dilate_px: int = Field(25, ge=0, description="object mask dilation (px) before excluding features (covers the hand)")
    ratio_test: float = Field(0.8, gt=0, lt=1, description="Lowe ratio test")
    min_depth_m: float = Field(0.1, gt=0)
    max_depth_m: float = Field(6.0, gt=0)
    ransac_iters: int = Field(300, ge=10, description="RANSAC iterations of the 3D-3D rigid fit")
    inlier_m: float = Field(0.02, gt=0, description="3D inlier threshold (scaled with depth^2 / 1 m^2, floored at 1/4 of it)")
    min_inliers: int = Field(25, ge=3, description="a pair with fewer inliers gives no relative pose")
    refine_pnp: bool = Field(True, description="refine the Kabsch fit by the reprojection error of frame j's points in frame i")
    pnp_ransac_px: float = Field(
        1.0, ge=0, description="after the 3D fit: RANSAC PnP (EPnP) threshold (px) selecting the static consensus in pixels; 0 = off")
    pnp_ransac_iters: int = Field(100, ge=1, description="RANSAC PnP iterations")
    reproj_iters: int = Field(
        3, ge=0, description="PnP refinement rounds that re-select inliers by reprojection error (moving forearm/hand features); 0 = off")
    reproj_sigmas: float = Field(3.0, gt=0, description="reprojection inlier threshold in robust pixel-noise sigmas")
    reproj_min_px: float = Field(0.5, gt=0, description="floor of the reprojection inlier threshold (px)")


class CalibParams(Section):
    """Parameters of the calib stage."""

    registration: RegistrationParams = RegistrationParams()
    board: BoardParams = BoardParams()
    handeye: HandEyeParams = HandEyeParams()
    sync: SyncParams = SyncParams()
    vo: VOParams = VOParams()
