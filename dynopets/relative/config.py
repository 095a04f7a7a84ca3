"""``params.yaml`` section ``relative``: tracker, back-projection, registration, noise model."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from dynopets.config.base import Section


class TrackerParams(Section):
    """Built-in pyramidal Lucas-Kanade tracker (``relative.tracker``)."""

    max_tracks: int = Field(800, ge=10, description="number of live tracks the tracker aims at")
    reseed_frac: float = Field(0.7, gt=0, le=1, description="seed new queries when live tracks < reseed_frac * max_tracks")
    corner_quality: float = Field(0.005, gt=0, lt=1, description="goodFeaturesToTrack qualityLevel")
    corner_frac: float = Field(0.5, ge=0, le=1, description="share of new queries taken from corners (rest: grid)")
    min_distance_px: float = Field(5.0, gt=0, description="minimum spacing between a new query and any live track")
    grid_step_px: int = Field(7, ge=2, description="grid spacing for grid queries (low-texture objects)")
    min_grid_step_px: int = Field(3, ge=1, description="the grid gets denser, down to this, when the mask is too small for the queries needed")
    min_eig_ratio: float = Field(
        0.12, ge=0, lt=1, description="queries need lambda_min / lambda_max of the structure tensor above this (no edges/stripes)"
    )
    drop_eig_ratio: float = Field(
        0.06, ge=0, lt=1, description="a live track is dropped when its lambda_min / lambda_max falls below this (0 = off)"
    )
    win_px: int = Field(11, ge=5, description="LK window size (odd)")
    pyr_levels: int = Field(3, ge=0, le=6, description="LK pyramid levels above the base")
    max_iter: int = Field(15, ge=1, description="LK iterations per level")
    eps_px: float = Field(0.02, gt=0, description="LK convergence threshold")
    min_eig: float = Field(1e-4, gt=0, description="LK minEigThreshold: drop points whose gradient matrix is too weak")
    fb_max_px: float = Field(0.5, gt=0, description="forward-backward error above which a track is dropped")
    seed_erode_px: int = Field(
        6, ge=0, description="queries are seeded in the mask eroded by this (about half the LK window: windows off the object bias LK)"
    )
    keep_margin_px: int = Field(
        -3, description="a track is dropped when it leaves the mask grown by this (negative: shrunk, i.e. too close to the boundary)"
    )
    mask_fail_frac: float = Field(
        0.4, ge=0, lt=1, description="a mask below this fraction of the recent median area is treated as failed: no dropping, no seeding"
    )


class NoiseParams(Section):
    """Per-point noise model (``relative.noise``); only its shape matters, its scale is re-estimated per edge."""

    track_px: float = Field(0.15, gt=0, description="1-sigma 2D track error per frame, isotropic model (pixels)")
    structure_tensor: Literal["builtin", "always", "never"] = Field(
        "never", description="aperture-aware 2D track covariance from the image structure tensor: for built-in LK tracks, all, none"
    )
    image_sigma: float = Field(2.0, gt=0, description="image noise for the structure-tensor model (grey levels)")
    track_floor_px: float = Field(0.05, ge=0, description="isotropic floor added to the structure-tensor covariance (pixels)")
    depth_a_m: float = Field(0.0005, ge=0, description="depth sigma = a + b * z^2: constant part (m)")
    depth_b_per_m: float = Field(0.0025, ge=0, description="depth sigma = a + b * z^2: quadratic part (1/m)")


class RelativeParams(Section):
    """Parameters of the relative stage."""

    tracker: TrackerParams = TrackerParams()
    noise: NoiseParams = NoiseParams()
    # back-projection
    depth_min_m: float = Field(0.05, gt=0, description="depth below this is invalid")
    depth_max_m: float = Field(5.0, gt=0, description="depth above this is invalid")
    depth_sampler: Literal["plane", "bilinear", "nearest"] = Field(
        "plane", description="depth at a track: local plane fit in a window, bilinear, or nearest pixel"
    )
    depth_window_px: int = Field(7, ge=3, description="odd window for the plane fit and the discontinuity check")
    depth_min_valid: int = Field(12, ge=3, description="plane fit needs at least this many valid pixels in the window")
    disc_max_m: float = Field(
        0.006, gt=0, description="reject a point when valid depths in the window deviate from the local plane by more than this (m)"
    )
    disc_window_px: int = Field(
        7, ge=3, description="odd window of the discontinuity test, if larger than depth_window_px (e.g. the LK window)"
    )
    disc_sigmas: float = Field(4.0, gt=0, description="... or by more than this many depth sigmas, whichever is larger")
    depth_band_factor: float = Field(
        1.0, gt=0, description="object depth band = factor x scan bounding-box diagonal (points outside are background)"
    )
    depth_band_m: float = Field(0.3, gt=0, description="object depth band when the session has no readable scan (m)")
    use_mask: bool = Field(True, description="use a track in a frame only inside the (dilated) object mask")
    mask_dilate_px: int = Field(3, ge=0, description="dilation of the mask for the edge stage")
    # edges
    skips: list[int] = Field(default_factory=lambda: [2, 5, 10, 20], description="skip edges (i, i+k) besides consecutive ones")
    workers: int = Field(2, ge=1, description="worker processes for the edges (row ranges; identical result)")
    min_rows_per_worker: int = Field(100, ge=1, description="sessions shorter than workers x this run in-process")
    chunks_per_worker: int = Field(3, ge=1, description="row ranges per worker process, taken in turn (evens out the load)")
    chunk_taper: float = Field(1.0, ge=1.0, description="the first row range is this many times as long as the last (shrinking linearly)")
    ransac_iters: int = Field(200, ge=1, description="3-point RANSAC samples drawn per edge (the most hypotheses scored)")
    ransac_min_iters: int = Field(50, ge=1, description="RANSAC hypotheses scored before the first early-stop test, and per block after it")
    ransac_confidence: float = Field(
        0.9999, gt=0, le=1, description="RANSAC stops once an all-inlier sample was drawn with this probability (1 = score all ransac_iters)")
    ransac_inlier_m: float = Field(0.005, gt=0, description="RANSAC inlier threshold on |R p + t - q| (m)")
    ransac_min_side_m: float = Field(0.01, gt=0, description="a 3-point sample needs all sides and its height above this (m)")
    min_inliers: int = Field(15, ge=3, description="reject an edge with fewer inliers")
    long_edge_frames: int = Field(10, ge=1, description="edges spanning at least this many frames are long")
    long_min_inliers: int = Field(30, ge=3, description="reject a long edge with fewer inliers")
    min_inlier_ratio: float = Field(0.5, ge=0, le=1, description="reject an edge with a lower inlier ratio")
    refine_iters: int = Field(10, ge=0, description="Gauss-Newton iterations of the Mahalanobis refinement (0 = Kabsch only)")
    refine_step_tol: float = Field(
        1e-6, gt=0, description="Gauss-Newton stops after a step whose largest component is below this (rad / m)")
    huber: bool = Field(True, description="Huber-reweight the refinement (IRLS)")
    huber_k: float = Field(2.5, gt=0, description="Huber threshold on the scale-normalised Mahalanobis distance")
    inlier_chi2: float = Field(16.27, gt=0, description="final inliers: normalised squared Mahalanobis distance below this (chi2_3, 0.999)")
    variance_floor: float = Field(
        0.05, gt=0, description="lower bound on the estimated variance factor (guards noise-free or tiny residuals)"
    )
    correlated_errors: bool = Field(True, description="estimate the spatial correlation of point errors and use it in the information")
    corr_lengths_px: list[float] = Field(
        default_factory=lambda: [3.0, 12.0, 40.0], description="decay lengths of the correlation basis exp(-d / ell) (px)"
    )
    corr_bin_edges_px: list[float] = Field(
        default_factory=lambda: [0.0, 3.0, 6.0, 10.0, 15.0, 22.0, 32.0, 48.0, 72.0],
        description="lower edges of the pair-distance bins of the correlation fit (px; the last bin is open)",
    )
    corr_max_points: int = Field(300, ge=10, description="tracks per edge used in the correlation fit (subsample)")
    max_speed_mps: float = Field(1.5, gt=0, description="implausible: object centroid moving faster than this (m/s)")
    max_angular_speed_dps: float = Field(360.0, gt=0, description="implausible: rotating faster than this (deg/s)")
