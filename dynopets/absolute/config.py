"""``params.yaml`` section ``absolute``: estimate import, the built-in estimator, the smoother."""

from __future__ import annotations

from pydantic import Field

from dynopets.config.base import Section


class ImportParams(Section):
    """Importers of external absolute estimates."""

    orth_tol: float = Field(1e-4, gt=0, description="max |R^T R - I| and |det R - 1| accepted in imported matrices")
    quat_norm_tol: float = Field(1e-3, gt=0, description="max |‖q‖ - 1| accepted in imported TUM quaternions")
    time_tol_s: float = Field(0.005, gt=0, description="TUM rows are matched to frames whose timestamp is this close (s)")


class SmootherParams(Section):
    """Error-state EKF + RTS smoother with innovation gating (see docs/absolute.md)."""

    sigma_acc: float = Field(0.07, gt=0, description="white-noise linear acceleration density, m/s^2/sqrt(Hz), camera frame")
    sigma_ang_acc: float = Field(0.3, gt=0, description="white-noise angular acceleration density, rad/s^2/sqrt(Hz), body frame")
    meas_sigma_t_m: tuple[float, float, float] = Field(
        (0.0015, 0.0015, 0.003), description="measurement std of the translation along camera x, y, z (m)"
    )
    meas_sigma_rot_deg: float = Field(0.5, gt=0, description="measurement std of the rotation, each body axis (deg)")
    meas_corr_time_s: float = Field(0.4, ge=0, description="correlation time of the estimator's error (s); 0 = white noise")
    meas_white_frac: float = Field(0.7, gt=0, le=1, description="fraction of the error variance that is white (the rest is correlated)")
    score_power: float = Field(0.0, ge=0, description="measurement covariance x (1/score)^(2*power); 0 = ignore scores")
    score_min: float = Field(0.05, gt=0, le=1, description="scores are clipped to [score_min, 1] before scaling")
    init_sigma_v: float = Field(0.5, gt=0, description="prior std of the initial linear velocity (m/s)")
    init_sigma_w: float = Field(2.0, gt=0, description="prior std of the initial angular velocity (rad/s)")
    gate_prob: float = Field(0.9995, gt=0.5, lt=1, description="chi-square (6 dof) probability of the innovation gate")
    segment_gate_prob: float = Field(0.99999, gt=0.5, lt=1, description="gate that splits the sequence into consistent segments")
    max_open_segments: int = Field(6, ge=1, description="segments a new measurement may be appended to")
    segment_max_gap_s: float = Field(2.0, gt=0, description="a segment not extended for this long is closed (s)")
    regate_iters: int = Field(6, ge=0, description="iterations of smoothing + leave-one-out re-gating")
    min_inliers: int = Field(3, ge=1, description="fewer accepted measurements than this is a failure")
    min_inlier_fraction: float = Field(0.2, ge=0, le=1, description="fewer accepted (fraction of valid) is a failure")
    symmetry_flag_deg: float = Field(10.0, gt=0, description="a symmetry remap that turns the rotation more is flagged")


class EstimatorParams(Section):
    """Built-in CPU model-based estimator (masked depth + CAD model registration)."""

    seed: int = Field(0, description="seed of RANSAC and model sampling")
    model_points: int = Field(20000, gt=100, description="points sampled on the CAD model surface")
    model_voxel_m: float = Field(0.002, gt=0, description="the model samples are thinned to one per voxel of this size (m)")
    voxel_m: float = Field(0.004, gt=0, description="voxel size of the scene point clouds (m)")
    depth_min_m: float = Field(0.1, gt=0, description="depth below this is ignored (m)")
    depth_max_m: float = Field(3.0, gt=0, description="depth above this is ignored (m)")
    mask_erode_px: int = Field(2, ge=0, description="mask erosion before back-projection (pixels), drops mixed edge pixels")
    min_points: int = Field(50, ge=3, description="a frame with fewer object points gets no estimate")
    fpfh_radius_factor: float = Field(5.0, gt=0, description="FPFH radius = factor x voxel")
    normal_radius_factor: float = Field(2.5, gt=0, description="normal estimation radius = factor x voxel")
    ransac_iters: int = Field(5000, gt=0, description="RANSAC iterations of the global initialisation")
    rotation_hypotheses: int = Field(60, ge=0, description="extra uniformly spread rotation hypotheses for initialisation")
    refine_hypotheses: int = Field(16, ge=1, description="best coarse hypotheses refined by full (coloured) ICP at initialisation")
    keep_hypotheses: int = Field(3, ge=1, description="distinct hypotheses kept after initialisation")
    spin_steps: int = Field(24, ge=0, description="textured models: spins about each principal/canonical axis tried at initialisation")
    spin_starts: int = Field(2, ge=1, description="best coarse hypotheses that are spun")
    spin_check_every: int = Field(5, ge=0, description="textured models: every n-th tracked frame, try small spins (0 = never)")
    spin_check_deg: float = Field(30.0, gt=0, description="largest spin tried by the tracking spin check (deg)")
    spin_check_step_deg: float = Field(10.0, gt=0, description="spin step of the tracking spin check (deg)")
    spin_check_gain: float = Field(1.02, ge=1, description="a spin replaces the tracked pose when its score is this much better")
    hyp_keep_ratio: float = Field(0.9, gt=0, le=1, description="an alternative hypothesis survives while its score >= ratio x best")
    hyp_max_frames: int = Field(5, ge=0, description="alternative hypotheses are tracked at most this many frames after an initialisation")
    icp_tol: float = Field(1e-5, gt=0, description="ICP stops when its update is below this (rad, m)")
    icp_max_dist_factor: float = Field(2.5, gt=0, description="ICP correspondence distance = factor x voxel")
    icp_iters: int = Field(30, gt=0, description="ICP iterations per frame")
    colored_icp: bool = Field(True, description="use coloured ICP when the model and frame have texture")
    color_weight: float = Field(1e-3, ge=0, lt=1, description="weight of the photometric ICP term (1 - Park's lambda)")
    reinit_fitness: float = Field(0.5, ge=0, le=1, description="re-initialise globally when tracking fitness falls below")
    reinit_rmse_factor: float = Field(1.2, gt=0, description="... or inlier RMSE exceeds factor x voxel")


class DepthCheckParams(Section):
    """Depth/mask consistency veto of absolute estimates (docs/absolute.md)."""

    enabled: bool = Field(True, description="veto estimates whose posed model contradicts the depth and mask")
    n_points: int = Field(400, ge=20, description="points sampled on the model surface")
    seed: int = Field(0, description="seed of the surface sampling")
    tol_m: float = Field(0.02, gt=0, description="a model point more than this off the measured depth contradicts the pose (m); gross errors only, finer ones are the smoother's job")
    zbuffer_points: int = Field(6000, ge=100, description="model vertices in the self-occlusion z-buffer")
    zbuffer_cell_px: int = Field(4, ge=1, description="z-buffer cell size (RGB pixels)")
    min_support: int = Field(30, ge=1, description="frames with fewer counted points are not judged")
    z_threshold: float = Field(4.0, gt=0, description="veto threshold = median + z x 1.4826 x MAD of the judged scores")
    floor: float = Field(0.35, gt=0, lt=1, description="the threshold is at least this contradicted fraction")
    baseline_window: int = Field(61, ge=3, description="frames of the local median the thresholds are relative to (longer than a burst)")
    weak_z: float = Field(2.0, gt=0, description="frames next to a vetoed one are vetoed above median + weak_z x 1.4826 x MAD")
    weak_floor: float = Field(0.25, gt=0, lt=1, description="... and above this contradicted fraction")
    max_median: float = Field(0.5, gt=0, le=1, description="a session median above this means the model is not in the poses' frame: no veto")


class AbsoluteParams(Section):
    """Parameters of the absolute stage."""

    imports: ImportParams = ImportParams()
    smoother: SmootherParams = SmootherParams()
    estimator: EstimatorParams = EstimatorParams()
    depth_check: DepthCheckParams = DepthCheckParams()
