# dynopets parameters. Every tunable number lives here and is validated once
# (dynopets.config.Params). Sections are owned by the stage of the same name.
seed: 0

sim:
  rig_seed: null
  frames: 500  # default number of frames
  width: 640  # RGB width (px)
  height: 480  # RGB height (px)
  fps: 15.0  # nominal frame rate (Hz)
  object: mug  # default built-in object
  rgb_hfov_deg: 60.0  # RGB horizontal field of view
  rgb_principal_jitter_px: 4.0  # principal point offset from the centre, max (px at 640 wide)
  depth_hfov_deg: 68.0  # depth camera horizontal field of view
  depth_size_factor: 0.75  # depth image size = factor x RGB size
  depth_baseline_m: [0.02, 0.04]  # |t_d2c| range (m)
  depth_rot_deg: [0.3, 1.5]  # rotation angle of T_d2c (deg)
  depth_scale_m: 0.001  # metres per depth PNG unit
  sensor_model: dynopets-sim RGB-D  # sensor.model text
  depth_noise_k: 0.0025  # depth noise sigma = k * z^2 (k in 1/m)
  depth_min_m: 0.15  # no depth nearer than this
  depth_max_m: 3.0  # no depth beyond this
  depth_edge_thresh_m: 0.02  # a neighbour depth jump above this (times z) is an edge
  depth_edge_hole_prob: 0.7  # probability an edge pixel is a hole
  depth_grazing_cos: 0.2  # holes where |cos(incidence)| is below this
  depth_dropout_prob: 0.002  # random single-pixel dropouts
  rgb_format: jpg
  jpeg_quality: 95
  rgb_noise_sigma: 2.0  # Gaussian RGB noise (8-bit levels)
  rgb_blur_sigma_px: 0.6  # optical blur (Gaussian sigma, px)
  ambient: 0.38  # ambient light
  key_light: 0.55  # directional light strength
  head_light: 0.22  # light from the camera
  light_dir: [0.3, -0.4, 1.0]  # direction towards the key light (Mocap world)
  supersample: 1  # rays per pixel side for capture/scan sessions
  calib_supersample: 2  # rays per pixel side for calibration sessions
  device_t0_s: [20.0, 200.0]  # first device timestamp (s)
  timestamp_jitter_s: 0.0008  # device timestamp jitter sigma (s)
  dropped_frames: 2  # frames missing from frames.csv
  clock_offset_s: [0.15, 0.6]  # |Mocap clock offset| range (s); the sign is random
  clock_drift: [-2.0e-05, 2.0e-05]  # linear clock drift range (s/s)
  mocap_rate_hz: 120.0
  mocap_pad_s: 1.5  # Mocap starts this long before the first frame and ends after the last
  mocap_pos_noise_m: 0.0002  # Mocap position noise sigma (m)
  mocap_rot_noise_deg: 0.03  # Mocap rotation noise sigma (deg)
  mocap_dropouts: 6  # number of short Mocap gaps
  mocap_dropout_rows: [1, 6]  # rows removed per gap (at 120 Hz, 6 rows = 58 ms gap)
  hand_eye_trans_m: [0.03, 0.08]  # |t_c2cb| range (m); rotation is uniform random
  object_body_trans_m: [0.02, 0.06]  # |t_o2ob| range (m) (validation)
  scan_units: mm  # units of the stored raw scan
  scan_trans_m: 0.3  # max |t| of the random scan frame (m)
  mesh_max_triangles: 60000  # --mesh inputs are decimated above this
  mesh_texture_size: 2048  # --mesh textures are area-resampled to at most this edge (px)
  clutter_count: 4  # static textured objects on the desk
  hand: true  # render the hand occluder in capture sessions
  rest_s: 0.8  # object rests on the desk before the lift (s)
  lift_s: 1.5  # duration of the lift (s)
  lift_height_m: [0.14, 0.22]  # lift of the centre above the bounding radius (m)
  object_trans_amp_m: 0.06  # amplitude of hand translation while held (m)
  object_rot_amp_deg: [150.0, 200.0]  # amplitude of the main tumbling rotation (deg)
  object_rot2_amp_deg: 60.0  # amplitude of the secondary rotations (deg)
  object_freq_hz: [0.025, 0.06]  # frequencies of the object motion (Hz)
  cam_dist_m: [0.4, 0.9]  # camera distance to the look-at point (m)
  cam_elev_deg: [15.0, 60.0]  # camera elevation range (deg)
  cam_azim_amp_deg: 55.0  # azimuth sweep amplitude (deg)
  cam_freq_hz: [0.02, 0.07]  # frequencies of the camera motion (Hz)
  cam_roll_deg: 12.0  # roll amplitude about the optical axis (deg)
  cam_aim_deg: 3.0  # slow pointing error (deg)
  shake_pos_m: 0.0015  # hand-shake amplitude (m)
  shake_rot_deg: 0.25  # hand-shake rotation amplitude (deg)
  shake_freq_hz: [0.7, 2.5]  # hand-shake frequencies (Hz)
  scan_orbits: 1.15  # camera orbits in a scan session
  scan_dist_m: [0.42, 0.6]  # scan camera distance (m)
  scan_elev_deg: [20.0, 60.0]  # scan camera elevation (deg)
  board_cols: 9  # inner corners along the board x axis
  board_rows: 6  # inner corners along the board y axis
  board_square_m: 0.03  # square edge (m)
  board_margin_squares: 1.0  # white border width (squares)
  calib_dist_m: [0.55, 0.9]  # camera distance to the board (m)
  calib_tilt_deg: 40.0  # max viewing angle off the board normal (deg)
  calib_roll_deg: 30.0  # roll amplitude about the optical axis (deg)
  mask_bias_px: 1.2  # sigma of the per-frame erosion(-)/dilation(+) (px)
  mask_rough_px: 1.0  # amplitude of the smooth boundary noise (px)
  mask_partial_frames: 3  # frames whose mask covers only part of the object
  mask_missing_frames: 0  # frames with an empty mask (a check defect)
  fp_rot_sigma_deg: 0.5  # stationary rotation jitter sigma per axis (deg)
  fp_trans_sigma_m: [0.0015, 0.0015, 0.003]  # translation jitter sigma, camera x y z (m)
  fp_ar_coeff: 0.85  # AR(1) coefficient of the slow wander part of the error (per frame)
  fp_white_frac: 0.7  # fraction of the error variance that is white jitter (the rest is the AR(1) wander)
  fp_outlier_rate: 0.01  # fraction of isolated gross outliers
  fp_outlier_rot_deg: [15.0, 180.0]  # outlier rotation error range (deg)
  fp_outlier_trans_m: [0.02, 0.1]  # outlier translation error range (m)
  fp_bursts: 2  # bursts of consecutive bad frames per 500 frames (at least 1 if > 0)
  fp_burst_len: [5, 14]  # burst length range (frames)
  fp_burst_rot_deg: [8.0, 40.0]  # peak rotation error in a burst (deg)
  fp_burst_trans_m: [0.01, 0.05]  # peak translation error in a burst (m)
  fp_flip_segments: 3  # runs of symmetry-equivalent flips per 500 frames (symmetric objects; at least 1 if > 0)
  fp_flip_len: [1, 15]  # flip run length range (frames)
  ct_points: 256  # query points on the object in the first frame
  ct_noise_px: 0.4  # per-frame white noise sigma (px)
  ct_drift_px: 0.04  # random-walk drift step sigma per frame (px)
  ct_occluded_drift_px: 0.6  # random-walk step while occluded (px)
  ct_recover: 0.7  # fraction of the occlusion error kept per frame after re-appearing
  ct_vis_flip_prob: 0.02  # probability of a wrong visibility flag
  ct_depth_tol_m: 0.001  # a track point is visible when its camera ray first hits the object within this of it (m)
  write_gt_rgb_depth: false  # write ground_truth/depth_rgb/ (uint16, 0.1 mm, RGB camera)
  write_workers: 2  # threads encoding images (per render process)
  render_workers: 2  # processes rendering frames in parallel (output is identical)
  parallel_min_frames: 60  # sessions shorter than this render in one process

check:
  mocap_max_gap_s: 0.1
  frame_gap_factor: 3.0
  min_mask_pixels: 1
  frame_cache: true  # annotate: keep the decoded depth and masks in the check's stage folder (~190 MB / 500 frames)

view:
  every_nth_frame: 1
  jpeg_quality: 85  # RGB images that are not JPEG files are compressed to JPEG at this quality (JPEG files are logged as they are)

cad:
  # units and cleaning (docs/cad.md)
  object_min_size_m: 0.005        # plausible bounding-box diagonal of an object, for unit detection
  object_max_size_m: 3.0
  weld_tol_m: 1.0e-06             # vertices closer than this are one vertex for topology
  min_triangle_area_m2: 1.0e-14   # smaller = degenerate
  min_triangles: 50
  max_nonmanifold_fraction: 0.05
  min_thickness_ratio: 0.01       # a flat sheet is not an object
  attach_gap_m: 0.002             # pieces closer than this to the object are parts, farther are debris
  cut_support_plane: false        # remove a table remnant (never for boxes)
  support_plane_dist_m: 0.001
  support_plane_min_area_frac: 0.05
  # canonical frame
  seed: 0                         # surface sampling
  n_samples: 20000
  box_up: longest                 # box category: +y is the longest | shortest box axis, or the support rule
  sign_tol: 0.02                  # |third moment| below this: geometry cannot pick a sign, use texture
  texture_sign_tol: 0.01          # |luminance correlation| below this: undetermined
  opening_tol: 0.02               # rotational: end depths within this fraction of the height = alike
  handle_min_offset: 0.03         # mug: radial first moment / radius above this = handle
  aniso_tol: 0.05                 # rotational: elongated cross-section if eigenvalue ratio - 1 above this
  camera_top_tol_m: 0.002
  refine_points: 1000
  axis_refine_max_cost_m: 0.002   # refine the symmetry axis only for nearly rotational objects
  axis_refine_iters: 60
  # symmetry detection (self-registration residuals)
  sym_tol_abs_m: 0.0015           # mean distance: max(abs, rel * diameter)
  sym_tol_rel: 0.008
  sym_max_order: 6
  sym_tol_p95_abs_m: 0.003        # 95th percentile: max(abs, rel * diameter)
  sym_tol_p95_rel: 0.025
  sym_tol_p99_abs_m: 0.005        # 99th percentile: max(abs, rel * diameter); catches a mug handle
  sym_tol_p99_rel: 0.04
  sym_texture_tol: 0.08
  sym_continuous_angles_deg: [23.0, 61.0, 97.0, 143.0, 191.0, 253.0, 307.0]
  png_points: 6000
  # manual rotations applied after the automatic frame, per object name or id, e.g.
  #   mustard: {axis_angle_deg: [0, 1, 0, 90], note: "label towards +z"}
  #   "5": {euler_deg: {order: "xyz", angles: [0, 180, 0]}}
  overrides: {}
  reconstruct:
    voxel_m: 0.0015               # TSDF voxel
    sdf_trunc_m: 0.006
    depth_max_m: 1.5
    weight_threshold: 2.0         # voxels observed fewer times are not meshed
    block_count: 4000             # initial TSDF hash capacity (8^3-voxel blocks, grows)
    mask_erode_px: 2              # keep mixed-depth silhouette pixels out
    occlusion_tol_m: 0.01
    every_nth_frame: 1
    pose_source: mocap            # mocap | odometry | file (TUM T_c2w, e.g. a turntable)
    max_pose_gap_s: 0.1           # pose-file gap without poses
    odometry_max_depth_diff_m: 0.03
    odometry_depth_max_m: 3.0     # odometry tracks the whole scene (background helps)
    odometry_max_jump_deg: 15.0   # reject results this far from the constant-velocity prediction
    odometry_max_jump_m: 0.08
    loop_every: 5                 # odometry: extra edges this many frames back
    loop_stride: 3                # odometry: loop-closure candidates every 3rd frame
    loop_max_angle_deg: 25.0
    loop_max_dist_m: 0.12
    desk_plane: true              # do not fuse the desk under the object
    plane_margin_m: 0.003
    plane_tol_m: 0.004
    plane_ransac_iters: 300
    seed: 0

calib:
  # depth-to-RGB registration (dynopets/calib/depth_registration.py)
  registration:
    splat: footprint
    footprint_margin_px: 0.05
    min_depth_m: 0.0001
    slope_correction: true
    slope_max_pixels: 200000
    slope_edge_rel: 0.05
    bleed_filter: edge
    bleed_kernel: 3
    bleed_gap_abs_m: 0.02
    bleed_gap_rel: 0.03
    false_error_m: 0.01
  # checkerboard detection, board pose, corner-reprojection refinement
  board:
    detector: classic
    sb_accurate: false
    every_nth: 1
    subpix_window: 5
    max_reproj_px: 0.8
    min_detections: 15
    refine_reprojection: false
    reproj_loss: 3.0
    reproj_clock: true
  # hand-eye calibration T_c2cb / T_t2m with the clock offset
  handeye:
    max_gap_s: 0.05
    mocap_smooth_s: 0.06
    estimate_offset: true
    min_pair_angle_deg: 8.0
    max_pairs: 3000
    max_solver_poses: 60
    ransac_iters: 300
    ransac_rot_deg: 0.5
    ransac_trans_m: 0.005
    outlier_rot_deg: 1.0
    outlier_trans_m: 0.01
    sigma_rot_deg: 0.1
    sigma_trans_m: 0.001
    loss: huber
    loss_scale: 3.0
    min_axis_spread: 0.05
    min_poses: 10
  # clock offset device -> Mocap, per-frame T_c2m
  sync:
    max_offset_s: 1.5
    grid_hz: 100.0
    smooth_s: 0.1
    min_overlap_s: 3.0
    pair_lags: [1, 8, 16, 32]
    refine_min_lag: 8
    align: handeye
    refine_window_s: 0.2
    estimate_drift: false
    max_drift: 0.001
    drift_prior: 0.0001
    drift_warn_s: 0.002
    max_gap_s: 0.05
    mocap_smooth_s: 0.06
    robust_scale_deg: 0.5
    weight_by_inliers: true
    min_peak_ratio: 1.2
    workers: 2               # processes computing the VO's frame features (the pool of the relative edges; the result does not depend on it)
  # masked RGB-D visual odometry used by sync
  vo:
    detector: sift
    n_features: 1000
    mask_dilate_px: 25
    ratio_test: 0.8
    min_depth_m: 0.1
    max_depth_m: 6.0
    ransac_iters: 300
    inlier_m: 0.02
    min_inliers: 25
    refine_pnp: true
    pnp_ransac_px: 1.0
    pnp_ransac_iters: 100
    reproj_iters: 3
    reproj_sigmas: 3.0
    reproj_min_px: 0.5

absolute:
  imports:
    orth_tol: 0.0001
    quat_norm_tol: 0.001
    time_tol_s: 0.005
  smoother:
    sigma_acc: 0.07
    sigma_ang_acc: 0.3
    meas_sigma_t_m: [0.0015, 0.0015, 0.003]
    meas_sigma_rot_deg: 0.5
    meas_corr_time_s: 0.4
    meas_white_frac: 0.7  # matches the simulator (sim.fp_white_frac); tune to the estimator at hand
    score_power: 0.0
    score_min: 0.05
    init_sigma_v: 0.5
    init_sigma_w: 2.0
    gate_prob: 0.9995
    segment_gate_prob: 0.99999
    max_open_segments: 6
    segment_max_gap_s: 2.0
    regate_iters: 6
    min_inliers: 3
    min_inlier_fraction: 0.2
    symmetry_flag_deg: 10.0
  estimator:
    seed: 0
    model_points: 20000
    model_voxel_m: 0.002
    voxel_m: 0.004
    depth_min_m: 0.1
    depth_max_m: 3.0
    mask_erode_px: 2
    min_points: 50
    fpfh_radius_factor: 5.0
    normal_radius_factor: 2.5
    ransac_iters: 5000
    rotation_hypotheses: 60
    refine_hypotheses: 16
    keep_hypotheses: 3
    spin_steps: 24
    spin_starts: 2
    spin_check_every: 5
    spin_check_deg: 30.0
    spin_check_step_deg: 10.0
    spin_check_gain: 1.02
    hyp_keep_ratio: 0.9
    hyp_max_frames: 5
    icp_tol: 1.0e-05
    icp_max_dist_factor: 2.5
    icp_iters: 30
    colored_icp: true
    color_weight: 0.001
    reinit_fitness: 0.5
    reinit_rmse_factor: 1.2
  depth_check:                # veto estimates whose posed model contradicts the depth and mask (docs/absolute.md)
    enabled: true
    n_points: 400
    seed: 0
    tol_m: 0.02               # gross errors only (1 cm also vetoed 5-8 mm jitter tails: precision 0.85 vs 0.98)
    zbuffer_points: 6000
    zbuffer_cell_px: 4
    min_support: 30
    z_threshold: 4.0
    floor: 0.35
    baseline_window: 61       # thresholds relative to the median score of this many frames around (longer than a burst)
    weak_z: 2.0               # hysteresis: consecutive frames next to a vetoed one go too above this ...
    weak_floor: 0.25          # ... and this
    max_median: 0.5           # above: the model is not in the poses' object frame; veto nothing and say so

relative:
  # built-in CPU tracker (pyramidal Lucas-Kanade, forward-backward check), docs/relative.md
  tracker:
    max_tracks: 800          # live tracks aimed at
    reseed_frac: 0.7         # keyframe (new queries) when live tracks < reseed_frac * max_tracks
    corner_quality: 0.005    # goodFeaturesToTrack qualityLevel
    corner_frac: 0.5         # share of new queries from corners; the rest from a grid
    min_distance_px: 5.0     # spacing of a new query from live tracks
    grid_step_px: 7
    min_grid_step_px: 3      # denser grid (down to this) on small objects
    min_eig_ratio: 0.12      # queries need lambda_min/lambda_max >= this (no edges/stripes: aperture problem)
    drop_eig_ratio: 0.06     # live tracks are dropped below this
    win_px: 11               # LK window
    pyr_levels: 3
    max_iter: 15
    eps_px: 0.02
    min_eig: 0.0001          # LK minEigThreshold (OpenCV's default)
    fb_max_px: 0.5           # forward-backward error limit
    seed_erode_px: 6         # seed inside the mask eroded by this
    keep_margin_px: -3       # drop a track once it is within 3 px of the mask boundary
    mask_fail_frac: 0.4      # a mask below 40 % of the recent median area is a failed mask
  # per-point noise model (shape only; the scale is re-estimated per edge)
  noise:
    track_px: 0.15           # 2D track error (px), isotropic model
    structure_tensor: never  # builtin | always | never: aperture-aware track covariance (sigma_I^2 G^-1)
    image_sigma: 2.0         # image noise of that model (grey levels)
    track_floor_px: 0.05     # isotropic floor added to it (px)
    depth_a_m: 0.0005        # depth sigma = a + b z^2
    depth_b_per_m: 0.0025
  # back-projection with the depth registered into the RGB camera
  depth_min_m: 0.05
  depth_max_m: 5.0
  depth_sampler: plane       # plane | bilinear | nearest
  depth_window_px: 7         # plane fit and discontinuity window
  depth_min_valid: 12
  disc_max_m: 0.006          # discontinuity: deviation from the local plane above max(disc_max_m, disc_sigmas * sigma_z)
  disc_sigmas: 4.0
  disc_window_px: 7          # a larger discontinuity window (e.g. the LK window) was not better on the simulator
  depth_band_factor: 1.0     # object depth band = factor x scan bounding-box diagonal
  depth_band_m: 0.3          # ... when the session has no readable scan
  use_mask: true
  mask_dilate_px: 3
  # edges and registration
  skips: [2, 5, 10, 20]      # skip edges (i, i+k) besides the consecutive ones; 10 and 20 span the estimator's wander (docs/fusion.md)
  workers: 2                 # worker processes for the edges (row ranges; the result is identical)
  min_rows_per_worker: 100   # shorter sessions run in-process (process start-up ~2 s)
  chunks_per_worker: 4       # row ranges per worker, taken in turn: evens out the load (the result is identical)
  chunk_taper: 3.0           # the first range is 3x as long as the last: the short last ones even out the finish
  ransac_iters: 200          # samples drawn per edge: the most hypotheses scored
  ransac_min_iters: 50       # scored before the first early-stop test, and per block after it
  ransac_confidence: 0.9999  # stop once an all-inlier sample was drawn with this probability (1 = score all 200)
  ransac_inlier_m: 0.005
  ransac_min_side_m: 0.01
  min_inliers: 15
  long_edge_frames: 10        # edges spanning at least this many frames are long ...
  long_min_inliers: 30        # ... and need this many inliers (at 320x240 14-19 % of the long edges under 30 were > 3 deg wrong)
  min_inlier_ratio: 0.5
  refine_iters: 10           # Mahalanobis Gauss-Newton iterations (0 = Kabsch only)
  refine_step_tol: 1.0e-6    # ... stopping after a step under 1 urad / 1 um (the edges' noise is 0.1-1 mm)
  huber: true
  huber_k: 2.5
  inlier_chi2: 16.27         # chi2_3 at 0.999 on the scale-normalised Mahalanobis distance
  variance_floor: 0.05
  correlated_errors: true    # spatially correlated point errors, estimated per session (docs/relative.md, section 4)
  corr_lengths_px: [3.0, 12.0, 40.0]   # correlation basis exp(-d / ell)
  corr_bin_edges_px: [0.0, 3.0, 6.0, 10.0, 15.0, 22.0, 32.0, 48.0, 72.0]
  corr_max_points: 300       # tracks per edge in the fit (subsample)
  max_speed_mps: 1.5         # motion plausibility (object centroid speed)
  max_angular_speed_dps: 360.0

fusion:
  compute_marginals: true
  graph:                      # information = diagonal of a 6x6 matrix, 1/rad^2 and 1/m^2
    reliable_information: 100000.0
    unreliable_information: 1000.0
    outlier_information: 100.0
    flag_level: {accepted: reliable, symmetry_remapped: reliable, rejected_outlier: unreliable, no_measurement: outlier}  # rejected: refined = smoother's interpolation
    rejected_smoother_information: true  # rejected frames: information from the smoother's own covariance (clipped)
    motion_edges: true        # the smoother's frame-to-frame motion as between-factors (RTS cross-covariance information)
    motion_information_scale: 2.5   # the smoother's increments are 2.2-2.4x better than its covariance says (NEES, docs/fusion.md)
    symmetry_align: true      # continuous symmetry: rotate the priors about the axis into the relative edges' angle
    symmetry_huber_deg: 2.0
    prior_frame: object       # object: about the object origin | camera: GTSAM node tangent of T_c2o
    prior_rotation_scale: 0.3 # rotation block of the priors' information / translation block (1 = the paper's isotropic 1e5)
    robust_kernel: none       # none | huber | cauchy (absolute priors)
    robust_k: 3.0
    relative_robust_kernel: cauchy   # wrong edges with few tracks (hand occlusion) claim high information; see docs/fusion.md
    relative_robust_k: 5.0          # whitened units of a 6-dof factor (typical norm sqrt(6) = 2.45; chi2_6(0.999) = 4.74^2)
  lm:
    max_iterations: 100
    relative_error_tol: 1.0e-10
    absolute_error_tol: 1.0e-10
    error_tol: 0.0
    lambda_initial: 1.0e-05
    lambda_factor: 10.0
    lambda_upper_bound: 100000.0
    lambda_lower_bound: 0.0
    diagonal_damping: false
  reliability:
    enabled: true
    max_rounds: 6
    z_threshold: 4.0
    severe_factor: 3.0
    chain_window: 15
    chain_min_support: 4
    chain_floor_mm: 6.0
    chain_floor_deg: 2.5
    chain_sigma_z: 3.0        # chain threshold grows with the predictors' chain deviation (0 = off)
    box_window: 4
    box_degree: 2
    box_min_support: 5
    box_floor_px: 4.0
    box_irls_iterations: 3
    edge_check: true          # reject relative edges disagreeing with the absolute poses at both ends (both pass the box test)
    edge_floor_mm: 8.0
    edge_floor_deg: 3.0
    edge_frame_min_suspect: 3 # a frame disagreeing with most (and >= 3) of its edges is blamed itself: its edges stay
    edge_segment_min_edges: 3 # ... unless they cut off a segment its own edges corroborate (a burst of bad absolute poses)
    use_residual: true
    residual_floor_mm: 6.0
    residual_floor_deg: 2.5
    mask_flag_level: unreliable
  anchors:                    # depth anchors: the model aligned to the frame's masked depth (docs/fusion.md)
    enabled: true
    frames: uncovered_or_unreliable   # uncovered (no relative edge) | uncovered_or_unreliable (also down-weighted priors)
    information_scale: 0.1    # of J^T J / sigma^2: one depth image's points are not independent
    use_rotation: true        # false: the anchor informs the object's position only (rotation marginalised out)
    min_eigenvalue: 1.0       # floor of the information's eigenvalues (unconstrained directions, e.g. a can's axis)
    robust_kernel: cauchy
    robust_k: 5.0
    voxel_m: 0.004
    max_dist_factor: 2.5
    iterations: 15             # 30 gave the same figures on the simulator sessions
    tolerance: 1.0e-06
    degenerate_ratio: 0.1     # no ICP step along directions this much weaker than the best (a cylinder's axis)
    model_points: 20000
    model_voxel_m: 0.002
    grid_cell_m: 0.002        # nearest-point lookup grid cell (m); 3 mm lost accuracy on the mug
    seed: 0
    depth_min_m: 0.1
    depth_max_m: 3.0
    mask_erode_px: 2
    max_depth_pixels: 80000   # larger depth images: every s-th pixel (640x480 -> every 2nd) before back-projection
    min_points: 40
    min_fitness: 0.8
    max_rmse_mm: 4.0
    max_correction_mm: 20.0
    max_correction_deg: 10.0
    workers: 2                # worker processes aligning anchors, the pool of the relative edges (results do not depend on it)
    check_frames: 8           # reliable frames aligned first; most failing = model not in the poses' frame: no anchors
    witness: true             # a reliable prior blamed only by chain/residual stays when its depth corroborates it
    every_n: 5                # also anchor every n-th frame (0 = only the frames the graph barely observes)
    anchor_witnessed: true    # corroborated priors also get their depth anchor
    witness_fraction: 0.75    # corroborated = depth moves the prior by <= this fraction of the criterion's threshold
  masks:
    binary_threshold: 0
    min_area_px: 20
    area_window: 3
    area_jump_ratio: 1.6
    min_component_px: 10
    max_components: 3
    min_largest_ratio: 0.85
    depth_edge_m: 0.02
    depth_edge_radius_px: 3
    depth_min_boundary_px: 30
    depth_max_unsupported: 0.45

metrics:
  traj:                    # ATE / RPE, evo-compatible (docs/metrics.md)
    max_diff_s: 0.01       # association tolerance (evo --t_max_diff)
    offset_s: 0.0          # added to the estimate's timestamps (evo --t_offset)
    sync: nearest          # nearest | interpolation
    align: none            # none | se3 | sim3 (object poses in the camera frame: none)
    delta: 1.0             # RPE pair distance
    delta_unit: frames     # frames | s
    delta_tol: 0.1         # relative tolerance on delta for unit s
    all_pairs: false       # consecutive non-overlapping pairs, as evo
  pose:                    # ADD(-S), AUC, COPE (NOCS)
    auc_max_m: 0.1
    auc_step_m: 0.001      # FoundationPose's 1 mm trapezoid grid
    auc_method: trapz      # trapz (FoundationPose) | vocap (YCB-Video toolbox)
    add_diameter_frac: 0.1 # ADD(S)-0.1d
    iou_variant: exact     # exact | legacy (NOCS compute_3d_iou_new)
    iou_thresholds: [0.25, 0.5, 0.75]
    degree_thresholds: [5.0, 10.0]
    shift_thresholds_cm: [2.0, 5.0]
    nocs_sym_steps: 20
    symmetric_categories: [bottle, bowl, can]
  bop:                     # BOP 2019 protocol
    vsd_delta_mm: 15.0
    vsd_taus: [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
    vsd_thresholds: [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
    mssd_thresholds: [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
    mspd_thresholds_px: [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0]
    mspd_ref_width_px: 640.0
    max_sym_disc_step: 0.01
    visib_gt_min: 0.1
    n_top: -1
  validation:              # Mocap validation (T_o2ob)
    max_gap_s: 0.05
    mad_gate: 3.0
    max_iter: 20
    tol: 1.0e-12
    rot_scale_m: 0.1
    max_init_samples: 400
    reference_source: pgo
    rpe_delta_frames: 1
  report:
    decimals: 2
    plot_dpi: 120

release:
  bop_split: test
  bop_depth_scale_mm: 0.1
  visib_method: hysteresis
  visib_delta_mm: 15.0
  visib_delta_low_mm: 5.0
  visib_hole_radius_px: 6.0
  visib_self_radius_px: 0
  visib_occluder_min_px: 8
  visib_hole_ray_test: true
  visib_bleed_filter: "off"
  visib_mode: bop19
  render_canvas_factor: 3
  rgb_copy: true
  io_threads: 2
  png_compression: 1
  pose_time_tol_s: 0.001
  mocap_max_gap_s: 0.05
  model_diameter_rtol: 0.05
  tum_digits: 17
  cope_categories: [bottle, bowl, camera, can, laptop, mug]
  split_test_ratio: 0.3
  split_seed: 0

flow:
  cache_dir: .dynopets-cache
  artifacts_dir: artifacts
  absolute_source: auto
  tracks_source: auto
  task_threads: 2  # threads of the per-session task runner (release runs with one core per session: 1)
  write_rrd: true
  write_video: true
  video_preset: ultrafast  # x264 preset of overlay.mp4 (ultrafast encodes 3.5x faster than veryfast; docs/flow.md)
  video_crf: 20  # x264 constant rate factor (lower = better, larger): with ultrafast about the size veryfast gave at 15

dataset:  # the sessions of a release: read by dvc.yaml (foreach) and `dynopets dataset ...`
  sessions_dir: data/sessions  # raw sessions (DVC-tracked): <sessions_dir>/<name>
  build_dir: build  # DVC outputs: calibration.json, cad/, annotations/, release/
  rig_seed: 0  # sensor rig shared by the calibration and the capture sessions
  width: 320  # RGB width of simulated sessions (px)
  height: 240  # RGB height (px)
  calibration:  # checkerboard session of the rig
    name: calib
    seed: 100
    frames: 120  # fewer frames can leave the hand-eye unobservable (single rotation axis)
  sessions:  # name -> simulator settings; DVC stages annotate@<name>
    mug_00: {object: mug, seed: 1, frames: 60, validation: false}  # >= 3 s: calib.sync.min_overlap_s
    bottle_00: {object: bottle, seed: 2, frames: 60, validation: false}
