"""``params.yaml`` section ``sim``: the synthetic capture-session simulator.

Every number the simulator uses (sensor models, error models of the simulated
external estimators, motion ranges, rates, offsets) is a field here. Ranges are
``[low, high]`` pairs sampled uniformly from the session seed.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from dynopets.config.base import Section

Range = tuple[float, float]


class SimParams(Section):
    """Simulator parameters (see ``docs/simulator.md``)."""

    # ---------------------------------------------------------------- frames and cameras
    frames: int = Field(500, gt=0, description="default number of frames")
    rig_seed: int | None = Field(
        None, description="seed of the sensor rig (intrinsics, T_d2c, hand-eye); set it to share one rig between a "
        "calibration session and capture sessions; None = the session seed")
    width: int = Field(640, gt=0, description="RGB width (px)")
    height: int = Field(480, gt=0, description="RGB height (px)")
    fps: float = Field(15.0, gt=0, description="nominal frame rate (Hz)")
    object: str = Field("mug", description="default built-in object")
    rgb_hfov_deg: float = Field(60.0, gt=10, lt=150, description="RGB horizontal field of view")
    rgb_principal_jitter_px: float = Field(4.0, ge=0, description="principal point offset from the centre, max (px at 640 wide)")
    depth_hfov_deg: float = Field(68.0, gt=10, lt=150, description="depth camera horizontal field of view")
    depth_size_factor: float = Field(0.75, gt=0.1, le=2.0, description="depth image size = factor x RGB size")
    depth_baseline_m: Range = Field((0.02, 0.04), description="|t_d2c| range (m)")
    depth_rot_deg: Range = Field((0.3, 1.5), description="rotation angle of T_d2c (deg)")
    depth_scale_m: float = Field(0.001, gt=0, description="metres per depth PNG unit")
    sensor_model: str = Field("dynopets-sim RGB-D", description="sensor.model text")

    # ---------------------------------------------------------------- depth sensor effects
    depth_noise_k: float = Field(0.0025, ge=0, description="depth noise sigma = k * z^2 (k in 1/m)")
    depth_min_m: float = Field(0.15, gt=0, description="no depth nearer than this")
    depth_max_m: float = Field(3.0, gt=0, description="no depth beyond this")
    depth_edge_thresh_m: float = Field(0.02, gt=0, description="a neighbour depth jump above this (times z) is an edge")
    depth_edge_hole_prob: float = Field(0.7, ge=0, le=1, description="probability an edge pixel is a hole")
    depth_grazing_cos: float = Field(0.2, ge=0, lt=1, description="holes where |cos(incidence)| is below this")
    depth_dropout_prob: float = Field(0.002, ge=0, lt=1, description="random single-pixel dropouts")

    # ---------------------------------------------------------------- RGB sensor effects
    rgb_format: Literal["jpg", "png"] = "jpg"
    jpeg_quality: int = Field(95, ge=50, le=100)
    rgb_noise_sigma: float = Field(2.0, ge=0, description="Gaussian RGB noise (8-bit levels)")
    rgb_blur_sigma_px: float = Field(0.6, ge=0, description="optical blur (Gaussian sigma, px)")
    ambient: float = Field(0.38, ge=0, description="ambient light")
    key_light: float = Field(0.55, ge=0, description="directional light strength")
    head_light: float = Field(0.22, ge=0, description="light from the camera")
    light_dir: tuple[float, float, float] = Field((0.3, -0.4, 1.0), description="direction towards the key light (Mocap world)")
    supersample: int = Field(1, ge=1, le=4, description="rays per pixel side for capture/scan sessions")
    calib_supersample: int = Field(2, ge=1, le=4, description="rays per pixel side for calibration sessions")

    # ---------------------------------------------------------------- clocks
    device_t0_s: Range = Field((20.0, 200.0), description="first device timestamp (s)")
    timestamp_jitter_s: float = Field(0.0008, ge=0, description="device timestamp jitter sigma (s)")
    dropped_frames: int = Field(2, ge=0, description="frames missing from frames.csv")
    clock_offset_s: Range = Field((0.15, 0.6), description="|Mocap clock offset| range (s); the sign is random")
    clock_drift: Range = Field((-2e-5, 2e-5), description="linear clock drift range (s/s)")

    # ---------------------------------------------------------------- Mocap
    mocap_rate_hz: float = Field(120.0, gt=0)
    mocap_pad_s: float = Field(1.5, gt=0, description="Mocap starts this long before the first frame and ends after the last")
    mocap_pos_noise_m: float = Field(0.0002, ge=0, description="Mocap position noise sigma (m)")
    mocap_rot_noise_deg: float = Field(0.03, ge=0, description="Mocap rotation noise sigma (deg)")
    mocap_dropouts: int = Field(6, ge=0, description="number of short Mocap gaps")
    mocap_dropout_rows: tuple[int, int] = Field((1, 6), description="rows removed per gap (at 120 Hz, 6 rows = 58 ms gap)")
    hand_eye_trans_m: Range = Field((0.03, 0.08), description="|t_c2cb| range (m); rotation is uniform random")
    object_body_trans_m: Range = Field((0.02, 0.06), description="|t_o2ob| range (m) (validation)")

    # ---------------------------------------------------------------- object and scan
    scan_units: Literal["m", "cm", "mm"] = Field("mm", description="units of the stored raw scan")
    scan_trans_m: float = Field(0.3, ge=0, description="max |t| of the random scan frame (m)")
    mesh_max_triangles: int = Field(60000, gt=100, description="--mesh inputs are decimated above this")
    mesh_texture_size: int = Field(2048, ge=64, description="--mesh textures are area-resampled to at most this edge (px)")

    # ---------------------------------------------------------------- scene
    clutter_count: int = Field(4, ge=0, le=12, description="static textured objects on the desk")
    hand: bool = Field(True, description="render the hand occluder in capture sessions")

    # ---------------------------------------------------------------- motion (capture)
    rest_s: float = Field(0.8, ge=0, description="object rests on the desk before the lift (s)")
    lift_s: float = Field(1.5, gt=0, description="duration of the lift (s)")
    lift_height_m: Range = Field((0.14, 0.22), description="lift of the centre above the bounding radius (m)")
    object_trans_amp_m: float = Field(0.06, ge=0, description="amplitude of hand translation while held (m)")
    object_rot_amp_deg: Range = Field((150.0, 200.0), description="amplitude of the main tumbling rotation (deg)")
    object_rot2_amp_deg: float = Field(60.0, ge=0, description="amplitude of the secondary rotations (deg)")
    object_freq_hz: Range = Field((0.025, 0.06), description="frequencies of the object motion (Hz)")
    cam_dist_m: Range = Field((0.4, 0.9), description="camera distance to the look-at point (m)")
    cam_elev_deg: Range = Field((15.0, 60.0), description="camera elevation range (deg)")
    cam_azim_amp_deg: float = Field(55.0, ge=0, description="azimuth sweep amplitude (deg)")
    cam_freq_hz: Range = Field((0.02, 0.07), description="frequencies of the camera motion (Hz)")
    cam_roll_deg: float = Field(12.0, ge=0, description="roll amplitude about the optical axis (deg)")
    cam_aim_deg: float = Field(3.0, ge=0, description="slow pointing error (deg)")
    shake_pos_m: float = Field(0.0015, ge=0, description="hand-shake amplitude (m)")
    shake_rot_deg: float = Field(0.25, ge=0, description="hand-shake rotation amplitude (deg)")
    shake_freq_hz: Range = Field((0.7, 2.5), description="hand-shake frequencies (Hz)")
    scan_orbits: float = Field(1.15, gt=0, description="camera orbits in a scan session")
    scan_dist_m: Range = Field((0.42, 0.6), description="scan camera distance (m)")
    scan_elev_deg: Range = Field((20.0, 60.0), description="scan camera elevation (deg)")

    # ---------------------------------------------------------------- calibration target
    board_cols: int = Field(9, gt=1, description="inner corners along the board x axis")
    board_rows: int = Field(6, gt=1, description="inner corners along the board y axis")
    board_square_m: float = Field(0.03, gt=0, description="square edge (m)")
    board_margin_squares: float = Field(1.0, ge=0.3, description="white border width (squares)")
    calib_dist_m: Range = Field((0.55, 0.9), description="camera distance to the board (m)")
    calib_tilt_deg: float = Field(40.0, ge=0, description="max viewing angle off the board normal (deg)")
    calib_roll_deg: float = Field(30.0, ge=0, description="roll amplitude about the optical axis (deg)")

    # ---------------------------------------------------------------- masks (SAM2-like)
    mask_bias_px: float = Field(1.2, ge=0, description="sigma of the per-frame erosion(-)/dilation(+) (px)")
    mask_rough_px: float = Field(1.0, ge=0, description="amplitude of the smooth boundary noise (px)")
    mask_partial_frames: int = Field(3, ge=0, description="frames whose mask covers only part of the object")
    mask_missing_frames: int = Field(0, ge=0, description="frames with an empty mask (a check defect)")

    # ---------------------------------------------------------------- FoundationPose-like estimates
    fp_rot_sigma_deg: float = Field(0.5, ge=0, description="stationary rotation jitter sigma per axis (deg)")
    fp_trans_sigma_m: tuple[float, float, float] = Field((0.0015, 0.0015, 0.003), description="translation jitter sigma, camera x y z (m)")
    fp_ar_coeff: float = Field(0.85, ge=0, lt=1, description="AR(1) coefficient of the slow (wander) part of the error (per frame)")
    fp_white_frac: float = Field(
        0.7, ge=0, le=1, description="fraction of the error variance that is white frame-to-frame jitter (the rest is the AR(1) wander)")
    fp_outlier_rate: float = Field(0.01, ge=0, le=0.2, description="fraction of isolated gross outliers")
    fp_outlier_rot_deg: Range = Field((15.0, 180.0), description="outlier rotation error range (deg)")
    fp_outlier_trans_m: Range = Field((0.02, 0.10), description="outlier translation error range (m)")
    fp_bursts: int = Field(2, ge=0, description="bursts of consecutive bad frames per 500 frames (at least 1 if > 0)")
    fp_burst_len: tuple[int, int] = Field((5, 14), description="burst length range (frames)")
    fp_burst_rot_deg: Range = Field((8.0, 40.0), description="peak rotation error in a burst (deg)")
    fp_burst_trans_m: Range = Field((0.01, 0.05), description="peak translation error in a burst (m)")
    fp_flip_segments: int = Field(3, ge=0, description="runs of symmetry-equivalent flips per 500 frames (symmetric objects; at least 1 if > 0)")
    fp_flip_len: tuple[int, int] = Field((1, 15), description="flip run length range (frames)")

    # ---------------------------------------------------------------- CoTracker-like tracks
    ct_points: int = Field(256, gt=0, description="query points on the object in the first frame")
    ct_noise_px: float = Field(0.4, ge=0, description="per-frame white noise sigma (px)")
    ct_drift_px: float = Field(0.04, ge=0, description="random-walk drift step sigma per frame (px)")
    ct_occluded_drift_px: float = Field(0.6, ge=0, description="random-walk step while occluded (px)")
    ct_recover: float = Field(0.7, ge=0, le=1, description="fraction of the occlusion error kept per frame after re-appearing")
    ct_vis_flip_prob: float = Field(0.02, ge=0, le=0.5, description="probability of a wrong visibility flag")
    ct_depth_tol_m: float = Field(
        0.001, gt=0, description="visibility of a track point: the first surface on the camera ray through it is the object, "
        "at most this far from the point (m)",
    )

    # ---------------------------------------------------------------- outputs
    write_gt_rgb_depth: bool = Field(False, description="write ground_truth/depth_rgb/ (uint16, 0.1 mm, RGB camera)")
    write_workers: int = Field(2, ge=1, le=16, description="threads encoding images (per render process)")
    render_workers: int = Field(2, ge=1, le=16, description="processes rendering frames in parallel (output is identical)")
    parallel_min_frames: int = Field(60, ge=1, description="sessions shorter than this render in one process")

    @model_validator(mode="after")
    def _ranges(self) -> "SimParams":
        for name, f in type(self).model_fields.items():
            v = getattr(self, name)
            if isinstance(v, tuple) and len(v) == 2 and f.annotation in (Range, tuple[int, int]) and v[0] > v[1]:
                raise ValueError(f"sim.{name}: range [low, high] has low > high: {list(v)}")
        if self.depth_min_m >= self.depth_max_m:
            raise ValueError("sim.depth_min_m must be below sim.depth_max_m")
        return self
